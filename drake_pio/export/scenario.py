"""The exportable observers of a scenario file, for ``drake-pio export`` (scenario layer).

A scenario's diagram is built (not simulated) with its kind's builder, and every discrete
PI-Observer, discrete Advanced PI-Observer (any criterion, ``reseed="accepted"``) and virtual
position sensor in it is offered, labelled by its system name.

:func:`virtual_sensor_samples` turns a logged hydraulic run (``diagrams/virtual_sensor.yaml``)
into the exported virtual sensor's inputs, for replaying it (tests, the example).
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


def _virtual_sensor(config):
    from ..builders.virtual_sensor import make_virtual_sensor_diagram
    return make_virtual_sensor_diagram(config).diagram


#: Scenario kind -> ``config -> Diagram`` (the kinds whose observers can be exported).
DIAGRAM_BUILDERS = {"pi_observer_demo": _demo, "beam_comparison": _beam,
                    "virtual_sensor": _virtual_sensor}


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
    return export_scenario_observers(scenario, [label], lang, out_dir, real=real)


def export_scenario_observers(scenario, labels, lang: str, out_dir, *, real: str = "double") -> list:
    """:func:`export_scenario_observer` for several labels, building the scenario's diagram once."""
    if lang not in ("c", "st"):
        raise ValueError(f"lang must be 'c' or 'st', got {lang!r}")
    observers = scenario_observers(scenario)
    missing = [label for label in labels if label not in observers]
    if missing:
        raise ValueError(f"scenario {scenario}: no exportable observer {missing[0]!r}; exportable: "
                         f"{sorted(observers) or 'none (only discrete observers export)'}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for label in labels:
        obs = observers[label]
        ident = "".join(ch if ch.isalnum() else "_" for ch in label)
        if lang == "c":
            files = export_c(obs, ident, real=real)
        else:
            block = "_".join(p for p in ident.split("_") if p).upper()
            files = {f"{ident}.st": export_structured_text(obs, block)}
        for name, text in files.items():
            (out / name).write_text(text)
            paths.append(out / name)
    return paths


def virtual_sensor_samples(loop_data, cylinder=None):
    """The virtual sensor's export inputs at the samples of one logged loop of a
    ``virtual_sensor`` run (:func:`~drake_pio.scenarios.virtual_sensor.simulate_virtual_sensor`,
    ``data[loop]``, logged at the sensor's period).

    ``Y = [p_A, p_B]`` (Pa) from the logged plant state ``x = [x, v, p_A, p_B]`` (no sensor
    noise in the log: the plant's pressures); ``U = [Q_A, Q_B, u_v]`` with ``u_v`` the dead-zone
    inverse of the logged valve command and the flows of
    :class:`~drake_pio.systems.hydraulic.ValveFlowModel` at those pressures.  The samples are
    the sensor's inputs up to the timing within a sample, so the replay is a hydraulic signal
    with the run's end stops and resets, not the run's own sensor history.

    Returns
    -------
    U : (N, 3) ndarray, Y : (N, 2) ndarray
    """
    import numpy as np
    from ..systems.hydraulic import (HydraulicCylinderParameters, ValveFlowModel,
                                     valve_voltage_for_opening)
    cyl = cylinder if cylinder is not None else HydraulicCylinderParameters()
    x = np.asarray(loop_data["x"], dtype=float)
    Y = x[:, 2:4].copy()
    uv = valve_voltage_for_opening(np.asarray(loop_data["u"], dtype=float)[:, 0], cyl)
    flows = ValveFlowModel(cyl)
    Q = np.array([flows.flows(p, v) for p, v in zip(Y, uv)])
    return np.column_stack([Q, uv]), Y
