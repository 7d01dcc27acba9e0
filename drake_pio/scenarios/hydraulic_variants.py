r"""EFL-PIO against P in variants of the cylinder loops of §4.1.5 (Table 4.2, Fig. 4.2), by ``P_K`` (3.32).

With ``u`` = valve opening and step references the cylinder is an integrator, so a P controller is
the LQ optimum of (3.32) and an ideal ``(s + λ)³`` loop needs ``99/64 = 1.547`` times P's ``∫u²``
at equal ``∫e²`` (:func:`~drake_pio.scenarios.hydraulic.lq_bound_claims`).  This scenario asks
whether a choice the thesis leaves open moves EFL-PIO below P's ``P_K`` trajectory.  Each variant
is a Table 4.2 case file (``base``, default ``diagrams/hydraulic_case_3.yaml``) with one change:

* **P on the valve voltage** (``reference: p_voltage``): the P law ``u_v = K_p e`` without the
  dead-zone inverse.  Its energy is the valve *opening*'s ``∫u²``, as for EFL-PIO: both are
  compared in the same physical quantity (docs/decisions/hydraulic-variants.md).
* **a sine load** (``load_amplitude`` N, ``load_frequency`` Hz): ``F sin(2π f t)`` added to
  ``f_d`` on top of ``f_syn`` — a disturbance whose ``d~ = ḋ`` (4.2) does not vanish.
* **flow or velocity energy** (``energy_signal``): the energy component of ``P_K`` is
  ``∫Q_A² dt`` or ``∫ẋ_1² dt`` instead of ``∫u² dt``, each an integrator state of the diagram
  (:func:`~drake_pio.builders.hydraulic.add_hydraulic_metrics`).
* **a faster observer** (``observer_q``): EFL-PIO's PI-Observer at a larger q.
* **another case file** (``base``), e.g. ``hydraulic_case_3_dynamic_fsyn`` (``f_syn`` with its own
  states).

Per variant the measured number is ``∫w²(EFL-PIO) / ∫w²(P)`` at equal ``∫e²``
(:func:`~drake_pio.scenarios.hydraulic.energy_ratio_at_equal_error`).  A variant's loops are the
base file's own loops where the variant changes nothing they read (a P loop ignores the
observer), so ``drake-pio reproduce`` computes a loop that a case file runs too only once
(:func:`~drake_pio.scenarios.base.run_family`); the file adds 27 loops (the whole file: 59 s of
wall time on a loaded 2-core machine, the loops in C++).

Measured (``drake-pio run hydraulic_efl_pio_variants``; EFL-PIO / P at equal ``∫e²``, min / median /
max over the common ``∫e²`` range): as shipped 1.57 / 1.69 / 2.36; P on the valve voltage 1.40 /
1.49 / 3.26; sine load 1.5 kN at 1.5 Hz 1.56 / 1.70 / 2.38; ``∫Q_A²`` 1.55 / 1.65 / 2.19; ``∫ẋ²``
1.51 / 1.61 / 2.16; faster observer (q = 1e14) 1.59 / 1.75 / 2.84; dynamic ``f_syn`` 1.61 / 1.72 /
2.41.  EFL-PIO stays above P in every variant.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.ticker import NullFormatter

from ..builders.hydraulic import ENERGY_SIGNALS, _to_plain
from ..plotting import new_figure, save_figure
from .base import ScenarioResult, family_key, register_scenario, run_family, save_arrays
from .hydraulic import COLORS, LABELS, HydraulicCase, energy_ratio_at_equal_error, hydraulic_loop_job

__all__ = ["EflPioVariant", "HydraulicEflPioVariants", "variants_families", "variants_claims",
           "run_hydraulic_efl_pio_variants", "ENERGY_SYMBOLS", "ENERGY_UNITS"]

#: Symbol and units of ``∫w² dt`` per :data:`~drake_pio.builders.hydraulic.ENERGY_SIGNALS` entry.
ENERGY_SYMBOLS = {"opening": "u", "flow": "Q_A", "velocity": "ẋ"}
ENERGY_UNITS = {"opening": "s", "flow": "m^6/s", "velocity": "m^2/s"}
REFERENCES = ("p", "p_voltage")


@dataclass
class EflPioVariant:
    """One variant: a case file with one change, EFL-PIO against a P law over their gain families.

    Attributes
    ----------
    label : str
        Unique name of the variant (rows, figure panels, claims).
    base : str
        The ``hydraulic_case`` scenario file the loops start from ("" = the study's ``base``).
    reference : str
        The P law EFL-PIO is compared against: ``"p"`` (with the dead-zone inverse) or
        ``"p_voltage"`` (on the valve voltage, without it).
    energy_signal : str
        ``w`` of the energy ``∫w² dt`` (:data:`~drake_pio.builders.hydraulic.ENERGY_SIGNALS`;
        "" = the base file's).
    load_amplitude : float
        ``F`` of the sine load ``F sin(2π f t)`` added to ``f_d``, N (0: the base file's load).
    load_frequency : float
        ``f``, Hz.
    observer_q : float
        q of EFL-PIO's PI-Observer (2.21) (0: the base file's ``observer_q``); a larger q gives a
        faster observer.
    reference_gains : list of float
        Gains of the P law (``K_p`` in 1/m for ``"p"``, V/m for ``"p_voltage"``; empty = the base
        file's ``p_gains`` / ``p_voltage_gains``).
    efl_poles : list of float
        EFL-PIO's triple poles ``λ``, 1/s (empty = the base file's).
    """

    label: str = "as shipped"
    base: str = ""
    reference: str = "p"
    energy_signal: str = ""
    load_amplitude: float = 0.0
    load_frequency: float = 0.0
    observer_q: float = 0.0
    reference_gains: list[float] = field(default_factory=list)
    efl_poles: list[float] = field(default_factory=list)


@dataclass
class HydraulicEflPioVariants:
    """EFL-PIO against P in each of ``variants`` (see the module docstring).

    ``base`` is the ``hydraulic_case`` scenario file the variants start from.
    """

    kind: str = "hydraulic_efl_pio_variants"
    description: str = ""
    base: str = "hydraulic_case_3"
    variants: list[EflPioVariant] = field(default_factory=lambda: [EflPioVariant()])

    def validate(self) -> "HydraulicEflPioVariants":
        name = type(self).__name__
        if not self.variants:
            raise ValueError(f"{name}.variants: expected at least one variant, got none")
        labels = [v.label for v in self.variants]
        if len(set(labels)) != len(labels):
            raise ValueError(f"{name}.variants: labels must be unique, got {labels}")
        for v in self.variants:
            where = f"{name} variant {v.label!r}"
            if v.reference not in REFERENCES:
                raise ValueError(f"{where}: reference must be one of {REFERENCES}, got {v.reference!r}")
            if v.energy_signal and v.energy_signal not in ENERGY_SIGNALS:
                raise ValueError(f"{where}: energy_signal must be one of {ENERGY_SIGNALS} (or \"\" for the "
                                 f"base file's), got {v.energy_signal!r}")
            case = self.case_of(v)
            for ctl in (v.reference, "efl_pio"):
                gains = self.gains_of(v, ctl, case)
                if len(gains) < 2 or any(not g > 0.0 for g in gains):
                    raise ValueError(f"{where}: {ctl} needs at least 2 gains > 0 for a P_K trajectory, "
                                     f"got {gains}")
        return self

    def case_of(self, v: EflPioVariant, controller: str = "efl_pio") -> HydraulicCase:
        """The base case file of ``v`` with ``v``'s change applied (only the fields it sets) for
        ``controller``'s loops; ``observer_q`` is left to the base file for a P law, which has no
        observer, so that its loops are the file's own."""
        from .base import load_scenario
        stem = v.base or self.base
        kind, case = load_scenario(stem)
        if not isinstance(case, HydraulicCase) or kind != "hydraulic_case":
            raise ValueError(f"{type(self).__name__} variant {v.label!r}: base {stem!r} must be a "
                             f"hydraulic_case scenario file, got kind {kind!r}")
        changes = {}
        if v.energy_signal:
            changes["energy_signal"] = v.energy_signal
        if v.load_amplitude:
            changes.update(load_amplitude=float(v.load_amplitude), load_frequency=float(v.load_frequency))
        if v.observer_q and controller == "efl_pio":
            changes["observer_q"] = float(v.observer_q)
        return dataclasses.replace(case, **changes).validate()

    @staticmethod
    def gains_of(v: EflPioVariant, controller: str, case: HydraulicCase) -> list[float]:
        if controller == "efl_pio":
            return [float(g) for g in (v.efl_poles or case.efl_poles)]
        default = case.p_voltage_gains if controller == "p_voltage" else case.p_gains
        return [float(g) for g in (v.reference_gains or default)]

    def loops(self) -> list[tuple[str, dict]]:
        """``(variant label, {"config", "controller", "gain"})`` for every loop of every variant."""
        out = []
        for v in self.variants:
            for ctl in (v.reference, "efl_pio"):
                case = self.case_of(v, ctl)
                plain = _to_plain(case)
                out += [(v.label, {"config": plain, "controller": ctl, "gain": g})
                        for g in self.gains_of(v, ctl, case)]
        return out


def variants_families(config: HydraulicEflPioVariants) -> list:
    """The family of :func:`run_hydraulic_efl_pio_variants`: :func:`hydraulic_loop_job` once per
    distinct loop (two variants that share a loop share its point)."""
    seen, cases = set(), []
    for _, case in config.validate().loops():
        key = family_key(hydraulic_loop_job, case)
        if key not in seen:
            seen.add(key)
            cases.append(case)
    return [(hydraulic_loop_job, cases)]


def _variant_ratio(rows: list[dict], variant: dict) -> dict:
    """EFL-PIO / reference ``∫w²`` at equal ``∫e²`` of one variant's rows (``rows`` of that variant)."""
    med, mx, ov, ratios = energy_ratio_at_equal_error(rows, rows[0]["case"] if rows else 0, "efl_pio",
                                                      variant["reference"], full=True)
    return {"median": med, "max": mx, "min": float(ratios.min()) if ratios.size else float("nan"),
            "overlap": ov}


def variants_claims(result: ScenarioResult) -> list[dict]:
    """Whether EFL-PIO stays above P's ``P_K`` trajectory in every variant, and the thesis's reading.

    Read from ``result.values``: ``"variants"`` (``label``, ``reference``, ``energy_signal``) and
    ``"loops"`` (per loop ``variant``, ``case``, ``controller``, ``gain``, ``input_energy``,
    ``error_energy``, ``valid``).
    """
    from ..systems.hydraulic.analysis import ideal_chain_energy_ratio
    variants = result.values.get("variants", [])
    loops = result.values.get("loops", [])
    if not variants:
        return []
    bound = ideal_chain_energy_ratio(3)
    parts, above, below, untestable, cheaper = [], [], [], [], []
    for v in variants:
        rows = [r for r in loops if r["variant"] == v["label"]]
        q = _variant_ratio(rows, v)
        if q["max"] < 1.0:
            cheaper.append(v["label"])
        invalid = sum(1 for r in rows if not r.get("valid", True))
        flag = f", {invalid} invalid loops" if invalid else ""
        if q["overlap"] is None:
            untestable.append(v["label"])
            parts.append(f"{v['label']}: no common ∫e² range{flag}")
            continue
        (above if q["min"] > 1.0 else below).append(v["label"])
        parts.append(f"{v['label']} (∫{ENERGY_SYMBOLS[v['energy_signal']]}², vs {LABELS[v['reference']]}): min {q['min']:.3g}, "
                     f"median {q['median']:.3g}, max {q['max']:.3g}{flag}")
    measured = ("EFL-PIO / P energy at equal ∫e²: " + "; ".join(parts)
                + f" (ideal (s+λ)³ bound {bound:.4g})")
    if below:
        verdict = f"does not hold: at or below P's trajectory in {', '.join(below)}"
    elif untestable:
        verdict = f"partly: above P in {len(above)} variants, not testable in {', '.join(untestable)}"
    else:
        verdict = f"holds: above P's trajectory in all {len(above)} variants"
    ref = "(3.32), §4.1.5, Fig. 4.2"
    out = [{"claim": "EFL-PIO stays above P's P_K trajectory (more energy at equal error) in every variant: "
                     "P is the LQ optimum of (3.32) on the integrating cylinder",
            "measured": measured, "verdict": verdict, "reference": ref, "figure": "hydraulic_efl_pio_variants"}]
    if cheaper and len(cheaper) == len(variants):
        thesis = "holds in every variant"
    elif cheaper:
        thesis = f"partly: holds in {', '.join(cheaper)} only"
    else:
        thesis = "does not hold in any variant" + (f" ({', '.join(untestable)}: not testable)" if untestable else "")
    out.append({"claim": "with f_syn acting EFL-PIO requires less input energy than P at the same control "
                         "error, whatever the variant (the thesis's reading of Fig. 4.2)",
                "measured": "variants with EFL-PIO below P over the whole common ∫e² range: "
                            f"{', '.join(cheaper) or 'none'} of {len(variants)}",
                "verdict": thesis, "reference": ref, "figure": "hydraulic_efl_pio_variants"})
    return out


def plot_variants(loops: list[dict], variants: list[dict], out_dir: Path, stem: str) -> Path:
    """One panel per variant: the ``P_K`` trajectories of EFL-PIO and its reference P law."""
    n = len(variants)
    cols = min(n, 3)
    rows_n = -(-n // cols)
    fig, axes = new_figure(rows_n, cols, figsize=(4.6 * cols, 3.6 * rows_n))
    for i, v in enumerate(variants):
        ax = axes[i // cols, i % cols]
        for ctl in (v["reference"], "efl_pio"):
            pts = sorted((r for r in loops if r["variant"] == v["label"] and r["controller"] == ctl),
                         key=lambda r: r["gain"])
            ax.plot([r["input_energy"] for r in pts], [r["error_energy"] for r in pts], "o-",
                    color=COLORS[ctl], label=LABELS[ctl])
        ax.set_xlabel(f"∫{ENERGY_SYMBOLS[v['energy_signal']]}² dt ({ENERGY_UNITS[v['energy_signal']]})")
        ax.set_ylabel("∫e² dt (m² s)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_title(v["label"], fontsize=9)
        ax.legend(fontsize=7)
    for j in range(n, rows_n * cols):
        axes[j // cols, j % cols].set_visible(False)
    return save_figure(fig, out_dir, stem)


@register_scenario("hydraulic_efl_pio_variants", HydraulicEflPioVariants, claims=variants_claims,
                   families=variants_families)
def run_hydraulic_efl_pio_variants(config: HydraulicEflPioVariants, out_dir: Path) -> ScenarioResult:
    """EFL-PIO against P in variants of case III (P on the voltage, sine load, flow / velocity energy)."""
    c = config.validate()
    out_dir = Path(out_dir)
    (job, cases), = variants_families(c)
    points = dict(zip((family_key(job, k) for k in cases),
                      run_family(job, cases, description="EFL-PIO variants")))
    keys = ("case", "controller", "gain", "input_energy", "error_energy", "opening_energy", "final_error", "valid")
    loops = [{"variant": label, **{k: points[family_key(job, case)][k] for k in keys}}
             for label, case in c.loops()]
    variants = [{"label": v.label, "reference": v.reference, "energy_signal": c.case_of(v).energy_signal}
                for v in c.variants]
    metrics = []
    for v in variants:
        q = _variant_ratio([r for r in loops if r["variant"] == v["label"]], v)
        metrics.append({"variant": v["label"], "reference": LABELS[v["reference"]],
                        "energy": f"∫{ENERGY_SYMBOLS[v['energy_signal']]}² ({ENERGY_UNITS[v['energy_signal']]})",
                        "ratio_min": q["min"], "ratio_median": q["median"], "ratio_max": q["max"],
                        "int_e2_range": "" if q["overlap"] is None else f"{q['overlap'][0]:.3g}..{q['overlap'][1]:.3g}"})
    name = "hydraulic_efl_pio_variants"
    fig = plot_variants(loops, variants, out_dir, name)
    data = save_arrays(out_dir, name, variant=np.array([r["variant"] for r in loops]),
                       controller=np.array([r["controller"] for r in loops]),
                       gain=np.array([r["gain"] for r in loops]),
                       input_energy=np.array([r["input_energy"] for r in loops]),
                       error_energy=np.array([r["error_energy"] for r in loops]),
                       opening_energy=np.array([r["opening_energy"] for r in loops]),
                       units={"variant": "-", "controller": "-", "gain": "1/m (p) | V/m (p_voltage) | 1/s (EFL)",
                              "input_energy": "∫w² of the variant's energy signal (s | m^6/s | m^2/s)",
                              "error_energy": "m^2 s", "opening_energy": "s"})
    result = ScenarioResult(name=name, metrics=metrics, figures=[fig], data=data,
                            values={"variants": variants, "loops": loops})
    result.notes = [f"{k['claim']}: {k['measured']} -> {k['verdict']}" for k in variants_claims(result)]
    return result
