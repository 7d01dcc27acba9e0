r"""The eight cases of Table 4.2: P, EFL-Lue and EFL-PIO position control of the cylinder (§4.1.5).

Each file ``diagrams/hydraulic_case_<k>.yaml`` is one row of Table 4.2 (one panel of Fig. 4.2):
it runs the three controllers, each over a family of gains, on the full nonlinear cylinder (4.1)
and evaluates the criterion (3.32) ``P_K = [∫u², ∫e²]`` (B2's
:func:`~drake_pio.design.criterion.performance_criterion`) for every gain.  One file per *case*
rather than per closed loop, because the thesis's unit of comparison is the case: the three
``P_K`` trajectories of one panel share the plant, the disturbances and the noise seed, and a
file per loop would be 8 × 3 × (number of gains) copies of the same plant description.

``u`` is the plant's input of (4.1), the valve opening ``x_v,effect / x_v,max`` (dimensionless);
``e = r - x1`` (m, the true position).  Gain families: ``K_p`` (1/m) for P, the triple pole
``λ`` (1/s) of ``(s + λ)^3`` for both EFL controllers (the same ``K`` for both, the observers
fixed by ``observer_q``).

Fixed design choices: the observers use ``q = 1e10`` (PI-Observer poles ≈ -17.8 rad/s, the
Luenberger observer the same bandwidth) in every case, and ``λ <= 8`` keeps them at least twice
as fast as the controller; higher ``q`` amplifies the 2 % / 5 % noise until the loops fail
(measured: at ``q = 1e12`` case VII's EFL loops leave a 0.15 m RMS error).  Integration: fixed-step
RK3 at 1 ms, the noise's hold period (error-controlled RK3 at 1e-5 gives the same ``P_K`` to 5e-4).

Measured (``examples/hydraulic_cases.py``, all 8 cases, 120 loops, ~9 min on 2 busy cores):

* Cases I–IV (no noise): EFL-PIO and EFL-Lue coincide to ~1 % (the transformed disturbance of
  (4.2) is ``d~ = ḋ``: a constant force drops out of the chain, so the Luenberger loop rejects
  the preload of ``f_syn`` too); P reaches the same ``∫e²`` with 1.7× (median) less ``∫u²``.
  The change of the trajectories from I to III and II to IV (f_syn alone) is smallest for EFL-PIO
  (0.019 against Lue 0.023, P 0.031; all small).  With a 10× stiffer/damper f_syn the same holds
  and EFL-PIO needs 0.4 % less energy than EFL-Lue at equal error (median; max +1.4 %).
* Cases V–VIII (2 % / 5 % noise of full scale, σ = level·range/2): EFL-PIO needs 1.3–1.7× the
  energy of EFL-Lue and 2.6–24× that of P for the same error; at 5 % both EFL loops chatter the
  valve, leave centimetre errors and drive pressures below zero (cavitation, not modelled).  A
  lower ``q = 1e8`` makes all EFL loops work, with EFL-PIO still 6–35 % above EFL-Lue and ~2× above P.
* What breaks the EFL loops under noise is the *position* noise through the chain observers, not
  the pressures used in (4.3): case VII with the position channel's noise only (``noise_weights
  = [1, 0, 0]``) gives EFL-PIO λ = 8 (1.68, 0.0104) and EFL-Lue (0.77, 0.0057); with pressure
  noise only (``[0, 1, 1]``) both are back at the noise-free (0.41, 0.0033).
* The thesis's claims (EFL-PIO less input energy at equal error with f_syn acting; its trajectory
  changes least over III–VIII) do not reproduce with these models; P changes least (0.20 against
  Lue 0.85, PIO 1.34), because it ignores the noisy pressures and velocity estimate.

Per-case jobs are module-level functions of plain parameters (:func:`hydraulic_loop_job`), so a
sweep can run them on a process pool; :func:`run_hydraulic_case` runs them serially.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..builders.hydraulic import (CONTROLLERS, EXTRA_CONTROLLERS, TABLE_4_2, HydraulicLoopConfig,  # noqa: F401
                                  _from_plain, _to_plain, make_hydraulic_diagram)
from ..design.criterion import performance_criterion
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from ..systems.hydraulic import disturbance_force, rest_state
from .base import ScenarioResult, register_scenario, rms, save_arrays

ROMAN = {1: "I", 2: "II", 3: "III", 4: "IV", 5: "V", 6: "VI", 7: "VII", 8: "VIII"}


@dataclass
class HydraulicCase(HydraulicLoopConfig):
    """One case of Table 4.2: the three position controllers over their gain families.

    The plant, noise, reference and observer fields are those of
    :class:`~drake_pio.builders.hydraulic.HydraulicLoopConfig`; ``controller`` and ``gain`` are
    replaced for each loop of the families (docs/decisions/hydraulic-loops.md).
    """

    kind: str = "hydraulic_case"
    description: str = ""
    controllers: list[str] = field(default_factory=lambda: list(CONTROLLERS))
    p_gains: list[float] = field(default_factory=lambda: [2.0, 4.0, 8.0, 16.0, 32.0])        # 1/m
    p_voltage_gains: list[float] = field(default_factory=lambda: [8.0, 16.0, 32.0, 64.0, 128.0])  # V/m
    efl_poles: list[float] = field(default_factory=lambda: [1.0, 2.0, 4.0, 6.0, 8.0])        # 1/s
    window: float = 8.0                        # T of (3.32), s

    def validate(self) -> "HydraulicCase":
        unknown = [c for c in self.controllers if c not in CONTROLLERS + EXTRA_CONTROLLERS]
        if unknown:
            raise ValueError(f"HydraulicCase.controllers: unknown {unknown}; expected a subset of "
                             f"{CONTROLLERS + EXTRA_CONTROLLERS}")
        super().validate()
        if self.window > self.simulator.duration:
            raise ValueError(f"HydraulicCase.window = {self.window:g} s exceeds simulator.duration = "
                             f"{self.simulator.duration:g} s")
        return self


def simulate_hydraulic_loop(config: HydraulicCase, controller: str, gain: float, efl_branches=None):
    """Simulate one loop; returns a dict of arrays ``t, x, u, r, y_m`` (and ``d_hat``) and the P_K point."""
    c = config.validate()
    built = make_hydraulic_diagram(dataclasses.replace(c, controller=controller, gain=gain),
                                   efl_branches=efl_branches)
    diagram, plant, loggers = built.diagram, built.parts["plant"], built.loggers
    p = c.parameters
    f0 = 0.0
    if c.passive_cylinder_acting:
        f0 = float(disturbance_force([c.initial_position, 0.0], p, None, c.passive_cylinder, None))
    x0 = rest_state(c.initial_position, f0, p)
    sim = run_simulation(diagram, c.simulator, set_initial_conditions=lambda ctx: plant.set_initial_state(ctx, x0))
    ctx = sim.get_context()
    t, X = log_arrays(loggers["state"], ctx)
    _, U = log_arrays(loggers["u"], ctx)
    _, R = log_arrays(loggers["reference"], ctx)
    _, Y = log_arrays(loggers["measured"], ctx)
    out = {"t": t, "x": X, "u": U[:, 0], "r": R[:, 0], "y_m": Y}
    if "d_hat" in loggers:
        out["d_hat"] = log_arrays(loggers["d_hat"], ctx)[1][:, 0]
    e = out["r"] - X[:, 0]
    point = performance_criterion(t, out["u"], e, T=c.window)
    out["input_energy"], out["error_energy"] = point.input_energy, point.error_energy
    return out


def hydraulic_loop_job(config: dict, controller: str, gain: float) -> dict:
    """A sweep job (module-level, plain parameters): one loop's ``P_K`` point and summary numbers.

    ``config`` is ``dataclasses.asdict(HydraulicCase)``.  Returns plain floats: ``input_energy``
    (∫u², s), ``error_energy`` (∫e², m²·s), ``final_error`` (m), ``max_abs_error_after_settle`` (m).
    """
    c = _from_plain(config, HydraulicCase)
    out = simulate_hydraulic_loop(c, controller, float(gain))
    t, e = out["t"], out["r"] - out["x"][:, 0]
    late = t >= c.window - 1.0
    return {"case": int(c.case), "controller": controller, "gain": float(gain),
            "input_energy": float(out["input_energy"]), "error_energy": float(out["error_energy"]),
            "final_error": float(e[-1]), "rms_error_last_second": rms(e[late]),
            "min_pressure": float(out["x"][:, 2:].min()), "max_pressure": float(out["x"][:, 2:].max())}


def gains_of(config: HydraulicCase, controller: str) -> list[float]:
    if controller == "p_voltage":
        return list(config.p_voltage_gains)
    return list(config.p_gains if controller == "p" else config.efl_poles)


def case_jobs(config: HydraulicCase) -> list[dict]:
    """The plain-data sweep cases of one Table 4.2 row: ``{"id", "config", "controller", "gain"}``."""
    plain = _to_plain(config.validate())
    return [{"id": f"case{config.case}_{ctl}_{g:g}", "config": plain, "controller": ctl, "gain": float(g)}
            for ctl in config.controllers for g in gains_of(config, ctl)]


LABELS = {"p": "P", "efl_lue": "EFL-Lue", "efl_pio": "EFL-PIO", "p_voltage": "P on u_v (no inverse)"}


def plot_criterion(rows: list[dict], out_dir: Path, stem: str, title: str) -> Path:
    """One panel of Fig. 4.2: the P_K trajectories (∫u², ∫e²) of the controllers over their gains."""
    fig, axes = new_figure()
    ax = axes[0, 0]
    for ctl in CONTROLLERS + EXTRA_CONTROLLERS:
        pts = sorted((r for r in rows if r["controller"] == ctl), key=lambda r: r["gain"])
        if pts:
            ax.plot([r["input_energy"] for r in pts], [r["error_energy"] for r in pts], "o-", label=LABELS[ctl])
    ax.set_xlabel("input energy ∫u² dt (s)")
    ax.set_ylabel("control error energy ∫e² dt (m² s)")
    ax.set_yscale("log")
    ax.set_title(title)
    ax.legend()
    return save_figure(fig, out_dir, stem)


def _case_claims(result: ScenarioResult) -> list[dict]:
    """The per-case claims of §4.1.5 (Fig. 4.2) measured on one case's metrics rows."""
    rows = [{"case": m["case"], "controller": m["controller"], "gain": m["gain"],
             "input_energy": m["int_u2"], "error_energy": m["int_e2"]} for m in result.metrics]
    out = []
    for r in claims_table(rows):
        if r["case"] in ("III-VIII vs I", "III vs I, IV vs II", "II vs I"):
            continue
        if r["claim"].startswith("without"):
            measured = (f"EFL-PIO/P energy ratio at equal error {r['median_ratio']:.3g}, "
                        f"EFL-PIO/EFL-Lue {r['max_ratio']:.3g} (medians)")
        else:
            measured = (f"energy ratio median {r['median_ratio']:.3g}, max {r['max_ratio']:.3g} "
                        f"over ∫e² in {r['error_range'] or '(no overlap)'}")
        out.append({"claim": f"case {r['case']}: {r['claim']}", "measured": measured,
                    "verdict": r["verdict"], "reference": "§4.1.5, Fig. 4.2"})
    return out


#: Units of the criterion table (3.32) per loop: ``gain`` is K_p in 1/m (``p``), V/m
#: (``p_voltage``) or λ in 1/s (EFL); ``u`` is the normalized valve opening (V for ``p_voltage``).
CRITERION_UNITS = {"controller": "-", "gain": "1/m (p) | V/m (p_voltage) | 1/s (EFL)",
                   "input_energy": "s (V^2 s for p_voltage)", "error_energy": "m^2 s"}


@register_scenario("hydraulic_case", HydraulicCase, claims=_case_claims)
def run_hydraulic_case(config: HydraulicCase, out_dir: Path) -> ScenarioResult:
    """Table 4.2 case: P, EFL-Lue, EFL-PIO on the full cylinder; P_K (3.32) over each gain family."""
    c = config.validate()
    rows, data = [], []
    for job in case_jobs(c):
        row = hydraulic_loop_job(job["config"], job["controller"], job["gain"])
        rows.append(row)
    name = f"hydraulic_case_{c.case}"
    metrics = [{"loop": f"{LABELS[r['controller']]} gain={r['gain']:g}", "int_u2": r["input_energy"],
                "int_e2": r["error_energy"], "final_error_m": r["final_error"],
                "min_pressure_MPa": r["min_pressure"] / 1e6, "case": r["case"], "controller": r["controller"],
                "gain": r["gain"]} for r in rows]
    data += save_arrays(out_dir, f"{name}_criterion",
                        controller=np.array([r["controller"] for r in rows]),
                        gain=np.array([r["gain"] for r in rows]),
                        input_energy=np.array([r["input_energy"] for r in rows]),
                        error_energy=np.array([r["error_energy"] for r in rows]),
                        units=CRITERION_UNITS)
    fig = plot_criterion(rows, out_dir, f"{name}_criterion",
                         f"Case {ROMAN.get(c.case, c.case)}: Δm = {c.added_mass:g} kg, "
                         f"f_syn {'on' if c.passive_cylinder_acting else 'off'}, noise ±{100 * c.noise_level:g} %")
    notes = [f"{LABELS[r['controller']]} gain {r['gain']:g}: a chamber pressure fell to {r['min_pressure'] / 1e6:.2f} MPa "
             f"(below zero: cavitation, which the model does not describe; E is taken at max(p, 0))"
             for r in rows if r["min_pressure"] < 0.0]
    notes += [f"{c['claim']}: {c['measured']} -> {c['verdict']}" for c in _case_claims(ScenarioResult(name, metrics))]
    return ScenarioResult(name=name, metrics=metrics, figures=[fig], data=data, notes=notes)


# --------------------------------------------------------------------------------------------
# The thesis's readings of Figs. 4.2–4.3, as measurements on the P_K points
# --------------------------------------------------------------------------------------------

def _trajectory(rows, case, controller):
    pts = sorted((r for r in rows if r["case"] == case and r["controller"] == controller
                  and np.isfinite(r.get("input_energy", np.nan))), key=lambda r: r["gain"])
    return np.array([r["input_energy"] for r in pts]), np.array([r["error_energy"] for r in pts])


def energy_ratio_at_equal_error(rows, case, controller, other, samples: int = 20):
    """``∫u²(controller) / ∫u²(other)`` at equal ``∫e²``, over the overlap of their ``∫e²`` ranges.

    Each trajectory is interpolated as ``log ∫u²`` against ``log ∫e²`` (points sorted by ``∫e²``).
    Returns ``(median ratio, max ratio, overlap (lo, hi))``, or ``(nan, nan, None)`` when the
    ranges do not overlap.
    """
    ua, ea = _trajectory(rows, case, controller)
    ub, eb = _trajectory(rows, case, other)
    if ua.size < 2 or ub.size < 2:
        return float("nan"), float("nan"), None
    lo, hi = max(ea.min(), eb.min()), min(ea.max(), eb.max())
    if not lo < hi:
        return float("nan"), float("nan"), None
    grid = np.exp(np.linspace(np.log(lo), np.log(hi), samples))

    def interp(u, e):
        o = np.argsort(e)
        return np.exp(np.interp(np.log(grid), np.log(e[o]), np.log(u[o])))

    ratio = interp(ua, ea) / interp(ub, eb)
    return float(np.median(ratio)), float(ratio.max()), (float(lo), float(hi))


def trajectory_change(rows, case, controller, reference_case: int = 1):
    """Mean over the gain family of the log-distance of ``P_K`` in ``case`` from ``reference_case``.

    ``mean_K sqrt(ln²(∫u²_case/∫u²_ref) + ln²(∫e²_case/∫e²_ref))`` — "how much the trajectory
    moves" (Fig. 4.3's reading), per gain, then averaged.
    """
    ua, ea = _trajectory(rows, case, controller)
    ub, eb = _trajectory(rows, reference_case, controller)
    if ua.size == 0 or ua.size != ub.size:
        return float("nan")
    return float(np.mean(np.hypot(np.log(ua / ub), np.log(ea / eb))))


def claims_table(rows) -> list[dict]:
    """The thesis's claims of §4.1.5 measured on the sweep rows (all eight cases)."""
    out = []
    for case in sorted({r["case"] for r in rows}):
        ratios = {}
        for other in ("p", "efl_lue"):
            med, mx, ov = energy_ratio_at_equal_error(rows, case, "efl_pio", other)
            ratios[other] = med
            if case < 3:
                continue
            claim = "EFL-PIO less input energy at equal error than " + LABELS[other]
            if ov is None:
                ea, eb = _trajectory(rows, case, "efl_pio")[1], _trajectory(rows, case, other)[1]
                verdict = "no common error range"
                if ea.size and eb.size and ea.min() > eb.max():
                    verdict = f"does not hold (EFL-PIO's error exceeds {LABELS[other]}'s at every gain)"
            else:
                verdict = "holds" if mx < 1.0 else ("mixed: below 1 on the median only" if med < 1.0
                                                    else "does not hold")
            out.append({"case": ROMAN[case], "claim": claim, "median_ratio": med, "max_ratio": mx,
                        "error_range": "" if ov is None else f"{ov[0]:.3g}..{ov[1]:.3g}",
                        "verdict": verdict})
        if case < 3:
            worse = [LABELS[k] for k, v in ratios.items() if np.isfinite(v) and v > 1.0]
            out.append({"case": ROMAN[case], "claim": "without f_syn and noise EFL-PIO is not the most "
                                                      "input-energy-efficient",
                        "median_ratio": ratios["p"], "max_ratio": ratios["efl_lue"],
                        "error_range": "median ratios vs P, vs EFL-Lue",
                        "verdict": (f"holds ({', '.join(worse)} needs less)" if worse
                                    else "does not hold (EFL-PIO needs least)")})
    if {1, 2} <= {r["case"] for r in rows}:
        dm_change = {ctl: trajectory_change(rows, 2, ctl, 1) for ctl in CONTROLLERS}
        small = all(np.isfinite(v) and v < 0.05 for v in dm_change.values())
        out.append({"case": "II vs I", "claim": "the mass uncertainty has a small influence",
                    "median_ratio": max(dm_change.values()), "max_ratio": float("nan"),
                    "error_range": ", ".join(f"{LABELS[k]} {v:.3g}" for k, v in dm_change.items()),
                    "verdict": "holds (log-distance < 0.05 for all)" if small else "does not hold"})
    changes = {ctl: [trajectory_change(rows, k, ctl) for k in range(3, 9)] for ctl in CONTROLLERS}
    mean_change = {ctl: float(np.nanmean(v)) if np.any(np.isfinite(v)) else float("nan")
                   for ctl, v in changes.items()}
    best = min(mean_change, key=lambda k: mean_change[k] if np.isfinite(mean_change[k]) else np.inf)
    out.append({"case": "III-VIII vs I", "claim": "EFL-PIO's P_K trajectory changes least",
                "median_ratio": mean_change["efl_pio"], "max_ratio": float("nan"),
                "error_range": ", ".join(f"{LABELS[k]} {v:.3g}" for k, v in mean_change.items()),
                "verdict": "holds" if best == "efl_pio" else f"does not hold (least: {LABELS[best]})"})
    # the change due to f_syn alone (Fig. 4.3's reading): III against I and IV against II
    fs = {ctl: [trajectory_change(rows, 3, ctl, 1), trajectory_change(rows, 4, ctl, 2)] for ctl in CONTROLLERS}
    fs_mean = {ctl: float(np.nanmean(v)) if np.any(np.isfinite(v)) else float("nan") for ctl, v in fs.items()}
    if any(np.isfinite(v) for v in fs_mean.values()):
        best = min(fs_mean, key=lambda k: fs_mean[k] if np.isfinite(fs_mean[k]) else np.inf)
        out.append({"case": "III vs I, IV vs II", "claim": "f_syn changes EFL-PIO's P_K trajectory least",
                    "median_ratio": fs_mean["efl_pio"], "max_ratio": float("nan"),
                    "error_range": ", ".join(f"{LABELS[k]} {v:.3g}" for k, v in fs_mean.items()),
                    "verdict": "holds" if best == "efl_pio" else f"does not hold (least: {LABELS[best]})"})
    return out
