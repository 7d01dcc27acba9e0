"""The exportable observers of a scenario file, for ``drake-pio export`` (scenario layer).

A scenario's diagram is built (not simulated) with its kind's builder, and every discrete
PI-Observer and discrete Advanced PI-Observer with the thesis criterion in it is offered,
labelled by its system name.
"""

from __future__ import annotations

from pathlib import Path

from . import describe, export_c, export_structured_text


def _demo(config):
    from ..builders.demo import make_demo_diagram
    return make_demo_diagram(config).diagram


def _beam(config):
    from ..builders.beam import make_beam_comparison_diagram
    return make_beam_comparison_diagram(config).diagram


#: Scenario kind -> ``config -> Diagram`` (the kinds whose observers can be exported).
DIAGRAM_BUILDERS = {"pi_observer_demo": _demo, "beam_comparison": _beam}


def _subsystems(system):
    yield system
    if hasattr(system, "GetSystems"):
        for s in system.GetSystems():
            yield from _subsystems(s)


def scenario_observers(scenario) -> dict:
    """Label -> observer for every exportable observer of ``scenario`` (a path or a name).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing or bad scenario file; a kind without a diagram builder here.
    """
    from ..scenarios.base import load_scenario
    kind, config = load_scenario(scenario)
    if kind not in DIAGRAM_BUILDERS:
        raise ValueError(f"scenario {scenario}: kind {kind!r} has no exportable observers here "
                         f"(kinds with them: {sorted(DIAGRAM_BUILDERS)})")
    out = {}
    for s in _subsystems(DIAGRAM_BUILDERS[kind](config)):
        try:
            describe(s)
        except (TypeError, ValueError, AttributeError):
            continue
        out[s.get_name()] = s
    return out


def export_scenario_observer(scenario, label: str, lang: str, out_dir, *, real: str = "double") -> list:
    """Write the C (``<label>.h``, ``<label>.c``) or Structured Text (``<label>.st``) of one
    observer of ``scenario``; returns the written paths."""
    if lang not in ("c", "st"):
        raise ValueError(f"lang must be 'c' or 'st', got {lang!r}")
    observers = scenario_observers(scenario)
    if label not in observers:
        raise ValueError(f"scenario {scenario}: no exportable observer {label!r}; exportable: "
                         f"{sorted(observers) or 'none (only discrete observers export)'}")
    obs = observers[label]
    ident = "".join(ch if ch.isalnum() else "_" for ch in label)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if lang == "c":
        files = export_c(obs, ident, real=real)
    else:
        block = "_".join(p for p in ident.split("_") if p).upper()
        files = {f"{ident}.st": export_structured_text(obs, block)}
    paths = []
    for name, text in files.items():
        (out / name).write_text(text)
        paths.append(out / name)
    return paths
