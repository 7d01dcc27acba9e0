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

``P_K`` is read from integrator states of the diagram
(:func:`~drake_pio.builders.hydraulic.add_hydraulic_metrics`, docs/decisions/hydraulic-loops.md),
not from the logs; chamber-pressure extrema are taken after every integrator step and a loop
with a chamber below ``cavitation_pressure`` is reported invalid, with the time.

Why P wins (:mod:`drake_pio.systems.hydraulic.analysis`): with ``u`` = valve opening and step
references the cylinder is an integrator (``ẋ ≈ k_v u``, ``k_v = 0.245 m/s``), so a P controller is
the LQ optimum of (3.32) itself, and an ideal ``(s + λ)³`` loop needs ``99/64 = 1.547`` times P's
``∫u²`` at equal ``∫e²`` (:func:`lq_bound_claims` measures it per case).  ``Δm`` cancels in
``L_f³h / L_g L_f²h`` (up to the oil mass, ≤ 2.3e-6), so "the mass uncertainty has small influence"
is structural.  What the case set does not vary, and what decides the EFL loops in practice, is
the valve model: ``diagrams/hydraulic_sensitivity.yaml`` (:func:`run_hydraulic_sensitivity`;
case III plant, 78 loops, 5.0 min CPU).  Measured final errors: with the plant's ``B_v`` 5 % or
10 % above the model, or ``p_0`` 10 % above it, EFL-Lue and EFL-PIO at ``λ <= 2`` run into the end
stop (−349 mm; EFL-Lue λ = 2 at +5 %: −104 mm); at ``B_v`` −10 % EFL-PIO λ = 1 stalls 37.9 mm short
(−14.4 mm with the exact valve, a loop that has not settled by 8 s); ``λ = 6`` stays within 1.5 mm;
P (``K_p = 8``) within 0.28 mm on every plant; a faster PI-Observer (``q = 1e14``) is worse in 5 of 6
comparisons (λ = 6 at ``B_v`` +10 %: 23.2 mm against 1.5 mm).  ``E`` ±20 %, ``V_c`` ×0.5 / ×2 and
``Δm`` leave every loop as it was (``Δm``: ``∫e²`` within 0.02 %).  Across Table 4.2
(``diagrams/hydraulic_all_cases.yaml``, 48 loops, 3.1 min CPU) the noisy EFL loops of cases VII–VIII
drive a chamber to −1.3 … −1.8 MPa absolute and are reported invalid; with a passive cylinder
with its own dynamics as ``f_syn`` (``diagrams/hydraulic_case_3_dynamic_fsyn.yaml``) EFL-PIO needs
1.01× (max 1.03×) EFL-Lue's and 1.72× (min 1.61, max 2.41) P's energy at equal error.  P on the
valve voltage, a sine load, ``∫Q_A²`` or ``∫ẋ²`` as the energy leave EFL-PIO above P too (medians
1.49–1.70; :mod:`drake_pio.scenarios.hydraulic_variants`).  Fig. 4.4 (cases I and VIII, P
``K_p = 16``, EFL ``λ = 6``): from case I to VIII P's position moves 1.17 mm RMS, EFL-Lue's
21.8 mm, EFL-PIO's 36.9 mm (it ends a step 47 mm off, overshoots 18 %); :func:`fig_4_4_claims`.

Measured with the former 5 ms log trapezoid (which biased P's ``∫e²`` by up to +1.7 %, no verdict
changes; ``examples/hydraulic_cases.py``, all 8 cases, 120 loops, ~9 min on 2 busy cores):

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
sweep can run them on a process pool; :func:`run_hydraulic_case`, :func:`run_hydraulic_all_cases` and
:func:`run_hydraulic_sensitivity` run them with :func:`~drake_pio.scenarios.base.run_family` and
declare them as their families, which ``drake-pio reproduce`` spreads over its pool (the 48
loops of the all-cases figure are those of the case files, computed once;
docs/decisions/reproduce-speed.md).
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
from .base import ScenarioResult, register_scenario, rms, run_family, save_arrays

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
    """Simulate one loop; returns a dict of arrays ``t, x, u, r, y_m`` (and ``d_hat``) and its numbers.

    ``input_energy`` / ``error_energy`` are the P_K point (3.32) from the diagram's integrator
    states (:func:`~drake_pio.builders.hydraulic.add_hydraulic_metrics`), read at ``T = window``
    (``input_energy``: ``∫w²`` of the config's ``energy_signal``; ``opening_energy`` is ``∫u²`` of
    the valve opening whatever that signal);
    ``input_energy_log`` / ``error_energy_log`` are the same from the trapezoid over the
    ``log_period`` samples (the former way, kept for comparison).  ``min_pressure`` /
    ``max_pressure`` are over every integrator step; ``cavitation_time`` is the first step end
    with a chamber below ``cavitation_pressure`` (``nan`` if none) and ``valid`` its negation.
    """
    c = config.validate()
    built = make_hydraulic_diagram(dataclasses.replace(c, controller=controller, gain=gain),
                                   efl_branches=efl_branches)
    diagram, plant, loggers = built.diagram, built.parts["plant"], built.loggers
    p = c.plant_parameters()
    f0 = 0.0
    if c.passive_cylinder_acting and c.passive_cylinder_model == "dynamic":
        f0 = -c.passive_cylinder_dynamics.preload_force          # both chambers at the precharge
    elif c.passive_cylinder_acting:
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
    energy = "int_energy" if "int_energy" in loggers else "int_u2"
    w = log_arrays(loggers["energy_signal"], ctx)[1][:, 0] if energy == "int_energy" else out["u"]
    point = performance_criterion(t, w, e, T=c.window)
    out["input_energy_log"], out["error_energy_log"] = point.input_energy, point.error_energy
    out["input_energy"], out["error_energy"], out["opening_energy"] = (
        _integral_at(built.parts[k], loggers[k], ctx, c.window) for k in (energy, "int_e2", "int_u2"))
    extrema = built.parts["pressure_extrema"]
    out["min_pressure"] = float(extrema.minimum(ctx).min())
    out["max_pressure"] = float(extrema.maximum(ctx).max())
    out["cavitation_time"] = extrema.first_time_below(ctx, c.cavitation_pressure)
    out["valid"] = not np.isfinite(out["cavitation_time"])
    return out


def _integral_at(integral, sink, ctx, T: float) -> float:
    """``s(T)`` of a :class:`~drake_pio.builders.metrics.SquareIntegral`: its state at the end, or its
    log at ``T`` (exact when ``T`` is a log sample; ``s`` is monotone, linear in between)."""
    if abs(ctx.get_time() - T) <= 1e-9 * max(1.0, T):
        return integral.value(ctx)
    ts, S = log_arrays(sink, ctx)
    return float(np.interp(T, ts, S[:, 0]))


def hydraulic_loop_job(config: dict, controller: str, gain: float) -> dict:
    """A sweep job (module-level, plain parameters): one loop's ``P_K`` point and summary numbers.

    ``config`` is ``dataclasses.asdict(HydraulicCase)``.  Returns plain values: ``input_energy``
    (∫w² of the config's ``energy_signal``; ∫u², s, by default), ``opening_energy`` (∫u², s) and
    ``error_energy`` (∫e², m²·s) from the integrator states, the log-trapezoid
    ``input_energy_log`` / ``error_energy_log``, ``final_error`` (m), ``rms_error_last_second``
    (m), ``min_pressure`` / ``max_pressure`` over every step (Pa), ``min_pressure_log`` (Pa, the
    smallest chamber pressure of the ``log_period`` samples, the former way), ``cavitation_time``
    (s or ``None``), ``valid`` and ``hit_end_stop`` (:data:`END_STOP_MARGIN`).
    """
    c = _from_plain(config, HydraulicCase)
    out = simulate_hydraulic_loop(c, controller, float(gain))
    t, e = out["t"], out["r"] - out["x"][:, 0]
    late = t >= c.window - 1.0
    cav = out["cavitation_time"]
    return {"case": int(c.case), "controller": controller, "gain": float(gain),
            "input_energy": float(out["input_energy"]), "error_energy": float(out["error_energy"]),
            "opening_energy": float(out["opening_energy"]),
            "input_energy_log": float(out["input_energy_log"]), "error_energy_log": float(out["error_energy_log"]),
            "final_error": float(e[-1]), "rms_error_last_second": rms(e[late]),
            "min_pressure": out["min_pressure"], "max_pressure": out["max_pressure"],
            "min_pressure_log": float(out["x"][:, 2:4].min()) if len(t) else float("nan"),
            "cavitation_time": None if not np.isfinite(cav) else float(cav), "valid": bool(out["valid"]),
            "hit_end_stop": bool(out["x"][:, 0].min() <= END_STOP_MARGIN
                                 or out["x"][:, 0].max() >= c.parameters.stroke - END_STOP_MARGIN)}


END_STOP_MARGIN = 1e-3
"""m: a loop whose logged position comes this close to ``0`` or ``H`` has run into an end stop."""


def gains_of(config: HydraulicCase, controller: str) -> list[float]:
    if controller == "p_voltage":
        return list(config.p_voltage_gains)
    return list(config.p_gains if controller == "p" else config.efl_poles)


def case_jobs(config: HydraulicCase) -> list[dict]:
    """The plain-data sweep cases of one Table 4.2 row: ``{"id", "config", "controller", "gain"}``."""
    plain = _to_plain(config.validate())
    return [{"id": f"case{config.case}_{ctl}_{g:g}", "config": plain, "controller": ctl, "gain": float(g)}
            for ctl in config.controllers for g in gains_of(config, ctl)]


def _without_id(jobs: list[dict]) -> list[dict]:
    return [{k: v for k, v in j.items() if k != "id"} for j in jobs]


def case_families(config: HydraulicCase) -> list:
    """The family of :func:`run_hydraulic_case`: :func:`hydraulic_loop_job` over :func:`case_jobs`."""
    return [(hydraulic_loop_job, _without_id(case_jobs(config)))]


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


#: The numbers of a loop row (:func:`hydraulic_loop_job`) that the claims read.
PK_KEYS = ("case", "controller", "gain", "input_energy", "error_energy", "input_energy_log",
           "error_energy_log", "min_pressure", "min_pressure_log", "cavitation_time", "valid")


def pk_points(rows: list[dict]) -> list[dict]:
    """The ``P_K`` points the claims read: the :data:`PK_KEYS` of each loop row that has them."""
    return [{k: r[k] for k in PK_KEYS if k in r} for r in rows]


def integral_claims(rows) -> list[dict]:
    """Per case: the 5 ms log trapezoid of (3.32) against the exact integrals, and the chamber
    pressures (per integrator step and from the log) against zero absolute (no cavitation model)."""
    out = []
    for case in sorted({r["case"] for r in rows}):
        pts = [r for r in rows if r["case"] == case and "input_energy_log" in r
               and np.isfinite(r["input_energy"]) and np.isfinite(r["input_energy_log"])]
        if pts:
            parts, worst = [], 0.0
            for ctl in CONTROLLERS + EXTRA_CONTROLLERS:
                mine = [r for r in pts if r["controller"] == ctl]
                if not mine:
                    continue
                du = [100 * (r["input_energy_log"] / r["input_energy"] - 1) for r in mine]
                de = [100 * (r["error_energy_log"] / r["error_energy"] - 1) for r in mine]
                worst = max(worst, max(map(abs, du + de)))
                parts.append(f"{LABELS[ctl]} ∫u² {min(du):+.2f} … {max(du):+.2f} %, "
                             f"∫e² {min(de):+.2f} … {max(de):+.2f} %")
            out.append({"claim": f"case {ROMAN.get(case, case)}: P_K (3.32) from the trapezoid over the "
                                 f"5 ms log agrees with the exact integrals (integrator states) to 0.5 %",
                        "measured": "log / exact - 1 over the gains: " + "; ".join(parts),
                        "verdict": "holds" if worst <= 0.5 else
                        "does not hold: the figures and the claims use the exact integrals",
                        "reference": "(3.32), Fig. 4.2"})
        low = [r for r in rows if r["case"] == case and "min_pressure" in r]
        if low:
            parts = []
            for ctl in CONTROLLERS + EXTRA_CONTROLLERS:
                mine = [r for r in low if r["controller"] == ctl]
                if mine:
                    m = min(mine, key=lambda r: r["min_pressure"])
                    parts.append(f"{LABELS[ctl]} {m['min_pressure'] / 1e6:.3g} MPa at gain {m['gain']:g} "
                                 f"(5 ms log: {m.get('min_pressure_log', float('nan')) / 1e6:.3g} MPa)")
            invalid = [r for r in low if not r.get("valid", True)]
            first = min((r["cavitation_time"] for r in invalid if r.get("cavitation_time") is not None),
                        default=None)
            out.append({"claim": f"case {ROMAN.get(case, case)}: the chamber pressures stay above zero absolute "
                                 f"(the cylinder model (4.1) has no cavitation)",
                        "measured": "lowest chamber pressure per controller, over every integrator step: "
                                    + "; ".join(parts) + f"; {len(invalid)} of {len(low)} loops below the floor"
                                    + (f" (first at t = {first:.3g} s)" if first is not None else ""),
                        "verdict": "holds" if not invalid and min(r["min_pressure"] for r in low) >= 0.0
                        else "does not hold: those loops are marked invalid",
                        "reference": "(4.1), §4.1.5"})
    return out


def _case_claims(result: ScenarioResult) -> list[dict]:
    """The per-case claims of §4.1.5 (Fig. 4.2) measured on one case's ``P_K`` points
    (``result.values["loops"]``, :func:`pk_points`)."""
    rows = result.values.get("loops", [])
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
    out += lq_bound_claims(rows)
    out += integral_claims(rows)
    return out


def lq_bound_claims(rows) -> list[dict]:
    """Per case: P is the LQ optimum of (3.32) on the integrating cylinder, an ideal ``(s+λ)³`` loop
    costs ``99/64`` times P's ``∫u²`` at equal ``∫e²`` (:mod:`drake_pio.systems.hydraulic.analysis`)."""
    from ..systems.hydraulic.analysis import ideal_chain_energy_ratio
    bound = ideal_chain_energy_ratio(3)
    out = []
    for case in sorted({r["case"] for r in rows}):
        parts, lows = [], []
        for ctl in ("efl_lue", "efl_pio"):
            med, mx, ov, ratios = energy_ratio_at_equal_error(rows, case, ctl, "p", full=True)
            if ov is None:
                parts.append(f"{LABELS[ctl]}/P: no common error range")
                continue
            lows.append(float(ratios.min()))
            parts.append(f"{LABELS[ctl]}/P min {ratios.min():.3g}, median {med:.3g}, max {mx:.3g}")
        if not lows:
            verdict = "not testable (no common error range with P)"
        elif min(lows) >= bound * 0.98:
            verdict = "holds (every EFL loop at or above the ideal bound)"
        elif min(lows) > 1.0:
            verdict = "holds for the front (every EFL loop above P), below the ideal bound in places"
        else:
            verdict = "does not hold (an EFL loop is below P's front)"
        out.append({"claim": f"case {ROMAN.get(case, case)}: with u = valve opening and step references P is "
                             f"the LQ optimum of (3.32); an ideal (s+λ)³ loop needs {bound:.4g}× P's ∫u² at equal ∫e²",
                    "measured": "; ".join(parts) + " (energy ratios at equal ∫e²)", "verdict": verdict,
                    "reference": "(3.32), (4.7)"})
    return out


#: Units of the criterion table (3.32) per loop: ``gain`` is K_p in 1/m (``p``), V/m
#: (``p_voltage``) or λ in 1/s (EFL); ``u`` is the normalized valve opening for every controller (the
#: valve's output; ``p_voltage`` commands the voltage, its energy is still the opening's).
CRITERION_UNITS = {"controller": "-", "gain": "1/m (p) | V/m (p_voltage) | 1/s (EFL)",
                   "input_energy": "s (of the valve opening u; p_voltage too)", "error_energy": "m^2 s"}


@register_scenario("hydraulic_case", HydraulicCase, claims=_case_claims, families=case_families)
def run_hydraulic_case(config: HydraulicCase, out_dir: Path) -> ScenarioResult:
    """Table 4.2 case: P, EFL-Lue, EFL-PIO on the full cylinder; P_K (3.32) over each gain family."""
    c = config.validate()
    data = []
    (job, cases), = case_families(c)
    rows = run_family(job, cases, description=f"Table 4.2 case {c.case}")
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
    values = {"loops": pk_points(rows)}
    notes += [f"{c['claim']}: {c['measured']} -> {c['verdict']}"
              for c in _case_claims(ScenarioResult(name, metrics, values=values))]
    return ScenarioResult(name=name, metrics=metrics, figures=[fig], data=data, notes=notes, values=values)


# --------------------------------------------------------------------------------------------
# The thesis's readings of Figs. 4.2–4.3, as measurements on the P_K points
# --------------------------------------------------------------------------------------------

def _trajectory(rows, case, controller):
    pts = sorted((r for r in rows if r["case"] == case and r["controller"] == controller
                  and np.isfinite(r.get("input_energy", np.nan))), key=lambda r: r["gain"])
    return np.array([r["input_energy"] for r in pts]), np.array([r["error_energy"] for r in pts])


def energy_ratio_at_equal_error(rows, case, controller, other, samples: int = 20, full: bool = False):
    """``∫u²(controller) / ∫u²(other)`` at equal ``∫e²``, over the overlap of their ``∫e²`` ranges.

    Each trajectory is interpolated as ``log ∫u²`` against ``log ∫e²`` (points sorted by ``∫e²``).
    Returns ``(median ratio, max ratio, overlap (lo, hi))``, or ``(nan, nan, None)`` when the
    ranges do not overlap; ``full=True`` appends the ratios on the grid (an empty array then).
    """
    ua, ea = _trajectory(rows, case, controller)
    ub, eb = _trajectory(rows, case, other)
    none = (float("nan"), float("nan"), None) + ((np.array([]),) if full else ())
    if ua.size < 2 or ub.size < 2:
        return none
    lo, hi = max(ea.min(), eb.min()), min(ea.max(), eb.max())
    if not lo < hi:
        return none
    grid = np.exp(np.linspace(np.log(lo), np.log(hi), samples))

    def interp(u, e):
        o = np.argsort(e)
        return np.exp(np.interp(np.log(grid), np.log(e[o]), np.log(u[o])))

    ratio = interp(ua, ea) / interp(ub, eb)
    out = float(np.median(ratio)), float(ratio.max()), (float(lo), float(hi))
    return out + (ratio,) if full else out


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


# --------------------------------------------------------------------------------------------
# Sensitivity to the plant's valve and oil parameters (not in the thesis's case set)
# --------------------------------------------------------------------------------------------

@dataclass
class PlantVariation:
    """One plant that differs from the controllers' model (Table 4.1): a row of the sensitivity study.

    Attributes
    ----------
    label : str
    plant_parameter_factors : dict[str, float]
        Factors on the plant's :class:`~drake_pio.systems.hydraulic.HydraulicCylinderParameters`
        (``{"flow_coefficient": 1.1}``: the real valve passes 10 % more than (4.3) assumes).
    added_mass : float
        ``Δm`` of the plant, kg (the controllers keep ``m_basic``).
    observer_q : float
        ``q`` of the chain observers for this row (0: the study's ``observer_q``).
    loops : list of [controller, gain]
        The loops of this row (empty: the study's ``loops``).
    """

    label: str = "nominal"
    plant_parameter_factors: dict[str, float] = field(default_factory=dict)
    added_mass: float = 0.0
    observer_q: float = 0.0
    loops: list[list[str]] = field(default_factory=list)


@dataclass
class HydraulicSensitivity(HydraulicCase):
    """Each loop of ``loops`` on each plant of ``variations``, run with :func:`drake_pio.sweep.sweep`.

    ``loops`` are ``[controller, gain]`` pairs (the gain as text or number); the plant of each
    row is the case's plant with the row's factors and ``Δm``.  ``tolerance`` (m) is the final
    error under which a loop "keeps the reference".
    """

    kind: str = "hydraulic_sensitivity"
    loops: list[list[str]] = field(default_factory=lambda: [["p", "8"], ["efl_lue", "2"], ["efl_lue", "6"],
                                                            ["efl_pio", "1"], ["efl_pio", "2"], ["efl_pio", "6"]])
    variations: list[PlantVariation] = field(default_factory=lambda: [PlantVariation()])
    tolerance: float = 2e-3
    workers: int = 1

    def validate(self) -> "HydraulicSensitivity":
        super().validate()
        if not self.variations:
            raise ValueError("HydraulicSensitivity.variations: expected at least one plant, got none")
        labels = [v.label for v in self.variations]
        if len(set(labels)) != len(labels):
            raise ValueError(f"HydraulicSensitivity.variations: labels must be unique, got {labels}")
        for v in self.variations:
            for ctl, gain in self._loops_of(v):
                if ctl not in CONTROLLERS + EXTRA_CONTROLLERS:
                    raise ValueError(f"HydraulicSensitivity {v.label!r}: unknown controller {ctl!r}; "
                                     f"expected one of {CONTROLLERS + EXTRA_CONTROLLERS}")
                if not gain > 0.0:
                    raise ValueError(f"HydraulicSensitivity {v.label!r}: gain of {ctl} must be > 0, got {gain}")
            self._case_of(v).validate()
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"HydraulicSensitivity.workers must be an integer >= 1, got {self.workers!r}")
        return self

    def _loops_of(self, v: PlantVariation) -> list[tuple[str, float]]:
        loops = v.loops or self.loops
        for pair in loops:
            if len(pair) != 2:
                raise ValueError(f"HydraulicSensitivity {v.label!r}: a loop is [controller, gain], got {pair!r}")
        return [(str(c), float(g)) for c, g in loops]

    def _case_of(self, v: PlantVariation) -> HydraulicCase:
        base = {f.name: getattr(self, f.name) for f in dataclasses.fields(HydraulicCase)}
        base.update(kind="hydraulic_case", plant_parameter_factors=dict(v.plant_parameter_factors),
                    added_mass=float(v.added_mass), observer_q=float(v.observer_q or self.observer_q))
        return HydraulicCase(**base)

    def sweep_cases(self) -> list[dict]:
        """The plain-data cases of :func:`drake_pio.sweep.sweep` for :func:`hydraulic_loop_job`."""
        out = []
        for v in self.variations:
            plain = _to_plain(self._case_of(v))
            for ctl, g in self._loops_of(v):
                out.append({"id": f"{v.label}/{ctl}_{g:g}", "config": plain, "controller": ctl, "gain": g})
        return out


def _plant_key(v: PlantVariation) -> str:
    """The plant of a row as text (rows that differ only in the observer share it)."""
    factors = ", ".join(f"{k}×{f:g}" for k, f in sorted(v.plant_parameter_factors.items()))
    return f"{factors or 'nominal'}; Δm={v.added_mass:g}"


def _loop_label(ctl: str, gain: float, q: float, base_q: float) -> str:
    label = f"{LABELS[ctl]} {'K_p' if ctl.startswith('p') else 'λ'}={gain:g}"
    return label + (f" q={q:.0e}" if ctl != "p" and q != base_q else "")


def plot_sensitivity(rows: list[dict], config: HydraulicSensitivity, out_dir: Path, stem: str) -> Path:
    """Final position error of every loop on every plant: flow-coefficient scan and the other rows."""
    fig, axes = new_figure(1, 2, figsize=(15, 5.5), gridspec_kw={"width_ratios": [1, 1.3]})
    ax = axes[0, 0]
    scan = {}
    for r in rows:
        f = r["factors"]
        if set(f) <= {"flow_coefficient"} and not r["added_mass"]:
            scan.setdefault(r["loop"], []).append((f.get("flow_coefficient", 1.0), abs(r["final_error"])))
    for loop, pts in sorted(scan.items()):
        pts.sort()
        ax.semilogy([100 * (k - 1) for k, _ in pts], [max(1e3 * e, 1e-3) for _, e in pts], "o-", label=loop)
    ax.axhline(config.tolerance * 1e3, color="k", ls="--", lw=0.8, label=f"tolerance {config.tolerance * 1e3:g} mm")
    ax.set_xlabel("plant flow coefficient B_v against the model (%)")
    ax.set_ylabel("|final position error| (mm, floor 1e-3)")
    ax.set_title("valve-model error: which loops keep the reference")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    labels = [v.label for v in config.variations]
    loops = sorted({r["loop"] for r in rows})
    grid = np.full((len(loops), len(labels)), np.nan)
    for r in rows:
        grid[loops.index(r["loop"]), labels.index(r["variation"])] = abs(r["final_error"]) * 1e3
    im = ax.imshow(np.log10(np.maximum(grid, 1e-3)), cmap="RdYlGn_r", vmin=-2, vmax=2.5, aspect="auto")
    for i in range(len(loops)):
        for j in range(len(labels)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", fontsize=6)
    ax.set_xticks(range(len(labels)), labels, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(loops)), loops, fontsize=7)
    ax.set_title("|final error| (mm) per plant (columns) and loop (rows)")
    fig.colorbar(im, ax=ax, label="log10 |final error| / mm")
    return save_figure(fig, out_dir, stem)


def _sensitivity_claims(result: ScenarioResult) -> list[dict]:
    """The claims about valve-model errors (not in the thesis; they qualify the §4.1.5 verdict).

    Read from ``result.values["loops"]``: per loop its ``controller``, ``gain``, observer ``q``
    against the study's ``base_q``, the plant's ``factors`` and ``added_mass`` and the numbers;
    the loops are found by those, not by the rows' labels.
    """
    loops = result.values.get("loops", [])
    tol = loops[0]["tolerance_m"] if loops else 0.0

    def plant_is(m, factors=None, added_mass=0.0):
        return m["factors"] == (factors or {}) and m["added_mass"] == added_mass

    def find(controller, gain, **plant):
        return next((m for m in loops if plant_is(m, **plant) and m["controller"] == controller
                     and m["gain"] == gain and m["q"] == m["base_q"]), None)

    out = []
    strong = [m for m in loops if plant_is(m, {"flow_coefficient": 1.1}) and m["controller"] != "p"
              and m["gain"] <= 2 and m["q"] == m["base_q"]]
    if strong:
        stops = [m for m in strong if m["hit_end_stop"] or abs(m["final_error_m"]) > 0.05]
        out.append({"claim": "a plant valve 10 % stronger than modelled drives EFL-Lue and EFL-PIO at λ <= 2 "
                             "into the end stop",
                    "measured": "; ".join(f"{m['loop_label']}: final error {m['final_error_m'] * 1e3:.1f} mm, "
                                          f"end stop {'hit' if m['hit_end_stop'] else 'not hit'}" for m in strong),
                    "verdict": "holds" if len(stops) == len(strong) else
                    f"partly: {len(stops)} of {len(strong)} loops", "reference": "(4.3), §4.1.5"})
    weak = find("efl_pio", 1.0, factors={"flow_coefficient": 0.9})
    nom = find("efl_pio", 1.0)
    if weak and nom:
        extra = abs(weak["final_error_m"]) - abs(nom["final_error_m"])
        out.append({"claim": "a plant valve 10 % weaker than modelled makes EFL-PIO at λ = 1 stall short of the "
                             "reference (38 mm)",
                    "measured": f"final error {weak['final_error_m'] * 1e3:.1f} mm against "
                                f"{nom['final_error_m'] * 1e3:.1f} mm with the exact valve",
                    "verdict": "holds" if extra > 0.01 else "does not hold", "reference": "(4.3), §4.1.5"})
    p_rows = [m for m in loops if m["controller"] == "p"]
    if p_rows:
        worst = max(p_rows, key=lambda m: abs(m["final_error_m"]))
        nominal = {(m["controller"], m["gain"], m["q"]): m for m in loops if plant_is(m)}
        du = max(abs(m["int_u2"] / nominal[(m["controller"], m["gain"], m["q"])]["int_u2"] - 1)
                 for m in p_rows if (m["controller"], m["gain"], m["q"]) in nominal) if nominal else float("nan")
        out.append({"claim": "P keeps the reference on every plant of the study",
                    "measured": f"largest |final error| {abs(worst['final_error_m']) * 1e3:.2f} mm "
                                f"({worst['variation']}); ∫u² within {100 * du:.1f} % of nominal",
                    "verdict": "holds" if abs(worst["final_error_m"]) < tol else "does not hold",
                    "reference": "§4.1.5"})
    fast = [m for m in loops if m["controller"] == "efl_pio" and m["q"] > m["base_q"]]
    if fast:
        txt, worse = [], 0
        for m in fast:
            slow = next((o for o in loops if o["factors"] == m["factors"] and o["added_mass"] == m["added_mass"]
                         and o["controller"] == "efl_pio" and o["gain"] == m["gain"] and o["q"] == o["base_q"]),
                        None)
            if slow:
                txt.append(f"{m['variation']} λ={m['gain']:g}: {m['final_error_m'] * 1e3:.1f} mm at q={m['q']:.0e} "
                           f"against {slow['final_error_m'] * 1e3:.1f} mm at q={m['base_q']:.0e}")
                worse += abs(m["final_error_m"]) > abs(slow["final_error_m"])
        out.append({"claim": "under a valve-model error a faster PI-Observer does not help (it is worse)",
                    "measured": "; ".join(txt), "verdict": f"holds in {worse} of {len(txt)} comparisons",
                    "reference": "(4.6)"})
    dm = [(m, find(m["controller"], m["gain"])) for m in loops
          if plant_is(m, added_mass=150.0) and m["controller"] != "p" and m["q"] == m["base_q"]]
    dm = [(m, n) for m, n in dm if n is not None]
    if dm:
        out.append({"claim": "Δm = 150 kg does not move the EFL loops (it cancels in L_f^3h / L_gL_f^2h)",
                    "measured": "; ".join(f"{m['loop_label']}: final error {m['final_error_m'] * 1e3:.2f} mm "
                                          f"(nominal {n['final_error_m'] * 1e3:.2f}), ∫e² {m['int_e2'] / n['int_e2']:.4f}× "
                                          f"nominal" for m, n in dm),
                    "verdict": "holds" if all(abs(m["final_error_m"] - n["final_error_m"]) < tol
                                              and abs(m["int_e2"] / n["int_e2"] - 1) < 0.02 for m, n in dm)
                    else "does not hold", "reference": "(4.3), Table 4.2"})
    return out


def sensitivity_loop_job(config: dict, controller: str, gain: float) -> dict:
    """:func:`hydraulic_loop_job` for the sensitivity study: ``{"status": "ok", "value": row}``, or
    ``{"status": "failed", "error_type", "error"}`` when the loop raises or gives a non-finite
    number (the study reports such a loop and goes on)."""
    try:
        row = hydraulic_loop_job(config, controller, gain)
    except Exception as e:  # noqa: BLE001 - reported in the study's notes
        return {"status": "failed", "error_type": type(e).__name__, "error": str(e)}
    bad = [k for k, v in row.items() if isinstance(v, float) and not np.isfinite(v)]
    if bad:
        return {"status": "failed", "error_type": "NonFiniteResult", "error": f"non-finite {bad}"}
    return {"status": "ok", "value": row}


def sensitivity_families(config: HydraulicSensitivity) -> list:
    """The family of :func:`run_hydraulic_sensitivity`: :func:`sensitivity_loop_job` per plant and loop."""
    return [(sensitivity_loop_job, _without_id(config.sweep_cases()))]


@register_scenario("hydraulic_sensitivity", HydraulicSensitivity, claims=_sensitivity_claims,
                   families=sensitivity_families)
def run_hydraulic_sensitivity(config: HydraulicSensitivity, out_dir: Path) -> ScenarioResult:
    """Plant parameter errors (B_v, E, V, p_0, Δm) against P, EFL-Lue and EFL-PIO, on the sweep engine."""
    import time
    c = config.validate()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    ids = [case["id"] for case in c.sweep_cases()]
    (job, cases), = sensitivity_families(c)
    start = time.perf_counter()
    by_id = dict(zip(ids, run_family(job, cases, workers=c.workers, description="hydraulic sensitivity")))
    metrics, rows, loops = [], [], []
    notes = [f"sweep of {len(cases)} loops: {time.perf_counter() - start:.0f} s wall"]
    for v in c.variations:
        q = float(v.observer_q or c.observer_q)
        for ctl, g in c._loops_of(v):
            cid = f"{v.label}/{ctl}_{g:g}"
            rec = by_id.get(cid)
            if rec is None or rec.get("status") != "ok":
                notes.append(f"{cid}: failed ({(rec or {}).get('error_type')}: {str((rec or {}).get('error'))[:160]})")
                continue
            r = rec["value"]
            loop = _loop_label(ctl, g, q, c.observer_q)
            rows.append({**r, "variation": v.label, "loop": loop, "factors": dict(v.plant_parameter_factors),
                         "added_mass": v.added_mass})
            metrics.append({"loop": f"{v.label} | {loop}", "variation": v.label, "loop_label": loop,
                            "controller": ctl, "gain": g,
                            "q": q, "base_q": c.observer_q, "plant": _plant_key(v), "int_u2": r["input_energy"], "int_e2": r["error_energy"],
                            "final_error_m": r["final_error"], "hit_end_stop": r["hit_end_stop"],
                            "min_pressure_MPa": r["min_pressure"] / 1e6, "valid": r["valid"],
                            "keeps_reference": abs(r["final_error"]) < c.tolerance, "tolerance_m": c.tolerance})
            loops.append({k: metrics[-1][k] for k in ("variation", "loop_label", "controller", "gain", "q", "base_q",
                                                      "int_u2", "int_e2", "final_error_m", "hit_end_stop",
                                                      "tolerance_m")}
                         | {"factors": dict(v.plant_parameter_factors), "added_mass": float(v.added_mass)})
    fig = plot_sensitivity(rows, c, out_dir, "hydraulic_sensitivity")
    result_obj = ScenarioResult(name="hydraulic_sensitivity", metrics=metrics, figures=[fig], notes=notes,
                                values={"loops": loops})
    notes += [f"{k['claim']}: {k['measured']} -> {k['verdict']}" for k in _sensitivity_claims(result_obj)]
    return result_obj


# --------------------------------------------------------------------------------------------
# All eight cases together: Figs. 4.3 and 4.4 and the cross-case claims of §4.1.5
# --------------------------------------------------------------------------------------------

COLORS = {"p": "tab:blue", "efl_lue": "tab:orange", "efl_pio": "tab:green", "p_voltage": "tab:gray"}


def plot_all_cases(rows: list[dict], cases: list[int], out_dir: Path, stem: str = "fig_4_3_all_cases") -> Path:
    """Fig. 4.3: every case's P_K trajectories in one figure (darker = later case)."""
    fig, axes = new_figure(figsize=(8, 6))
    ax = axes[0, 0]
    for k in cases:
        for ctl in CONTROLLERS:
            pts = sorted((r for r in rows if r["case"] == k and r["controller"] == ctl), key=lambda r: r["gain"])
            if pts:
                ax.plot([r["input_energy"] for r in pts], [r["error_energy"] for r in pts], ".-",
                        color=COLORS[ctl], alpha=0.3 + 0.7 * (k - min(cases) + 1) / len(cases),
                        label=LABELS[ctl] if k == cases[0] else None)
    ax.set_xlabel("input energy ∫u² dt (s)")
    ax.set_ylabel("control error energy ∫e² dt (m² s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title(f"Fig. 4.3: cases {ROMAN[cases[0]]}–{ROMAN[cases[-1]]} (darker = later case)")
    return save_figure(fig, out_dir, stem)


def plot_responses(responses: dict, out_dir: Path, stem: str = "fig_4_4_responses") -> Path:
    """Fig. 4.4: position, valve opening and d̂ per case; ``responses[case][(controller, gain)] = loop output``."""
    cases = sorted(responses)
    fig, axes = new_figure(3, len(cases), figsize=(6 * len(cases), 9), sharex=True)
    for col, k in enumerate(cases):
        o = None
        for (ctl, g), o in sorted(responses[k].items()):
            axes[0, col].plot(o["t"], o["x"][:, 0], color=COLORS[ctl], label=f"{LABELS[ctl]} ({g:g})")
            axes[1, col].plot(o["t"], o["u"], color=COLORS[ctl], lw=0.6, label=LABELS[ctl])
            if "d_hat" in o:
                axes[2, col].plot(o["t"], o["d_hat"], color=COLORS[ctl], lw=0.6, label="EFL-PIO d̃ estimate")
        if o is not None:
            axes[0, col].plot(o["t"], o["r"], "k--", label="reference")
        axes[0, col].set_title(f"Fig. 4.4: case {ROMAN[k]}")
        axes[0, col].set_ylabel("x_cyl (m)")
        axes[1, col].set_ylabel("u (valve opening)")
        axes[2, col].set_ylabel("d̃ estimate (m/s³)")
        axes[2, col].set_xlabel("t (s)")
        for a in axes[:, col]:
            a.legend(fontsize=7)
    return save_figure(fig, out_dir, stem)


@dataclass
class HydraulicAllCases:
    """The eight case files of Table 4.2 at a reduced gain family, for Figs. 4.3, 4.4 and the cross-case claims.

    Each case is ``diagrams/hydraulic_case_<k>.yaml`` with ``p_gains`` / ``efl_poles`` replaced;
    Fig. 4.4 shows the loops at ``response_p_gain`` / ``response_efl_pole`` in ``response_cases``.
    """

    kind: str = "hydraulic_all_cases"
    description: str = ""
    cases: list[int] = field(default_factory=lambda: list(range(1, 9)))
    p_gains: list[float] = field(default_factory=lambda: [4.0, 16.0])
    efl_poles: list[float] = field(default_factory=lambda: [2.0, 6.0])
    response_cases: list[int] = field(default_factory=lambda: [1, 8])
    response_p_gain: float = 16.0
    response_efl_pole: float = 6.0

    def validate(self) -> "HydraulicAllCases":
        bad = [k for k in self.cases if k not in TABLE_4_2]
        if bad or not self.cases:
            raise ValueError(f"HydraulicAllCases.cases must be Table 4.2 rows 1..8, got {self.cases!r}")
        if not set(self.response_cases) <= set(self.cases):
            raise ValueError(f"HydraulicAllCases.response_cases {self.response_cases} must be among cases {self.cases}")
        if self.response_p_gain not in self.p_gains or self.response_efl_pole not in self.efl_poles:
            raise ValueError("HydraulicAllCases: response_p_gain / response_efl_pole must be in p_gains / efl_poles, "
                             f"got {self.response_p_gain} / {self.response_efl_pole}")
        return self

    def case_configs(self) -> dict[int, HydraulicCase]:
        from .base import load_scenario
        return {k: dataclasses.replace(load_scenario(f"hydraulic_case_{k}")[1], p_gains=list(self.p_gains),
                                       efl_poles=list(self.efl_poles), controllers=list(CONTROLLERS))
                for k in self.cases}

    def loop_cases(self) -> list[dict]:
        """Every loop: ``{"config", "controller", "gain"}`` of :func:`hydraulic_loop_job`, the config
        being the case file's own, so that a loop the case file runs too is the same point
        (:func:`~drake_pio.scenarios.base.run_family` computes it once)."""
        from .base import load_scenario
        out = []
        for k, cfg in self.case_configs().items():
            plain = _to_plain(load_scenario(f"hydraulic_case_{k}")[1].validate())
            out += [{"config": plain, "controller": ctl, "gain": float(g)}
                    for ctl in cfg.controllers for g in gains_of(cfg, ctl)]
        return out

    def response_loop_cases(self) -> list[dict]:
        """The loops of Fig. 4.4, for :func:`hydraulic_response_job`."""
        return [c for c in self.loop_cases() if c["config"]["case"] in self.response_cases
                and c["gain"] == (self.response_p_gain if c["controller"] == "p" else self.response_efl_pole)]


def hydraulic_response_job(config: dict, controller: str, gain: float) -> dict:
    """A sweep job: one loop's logged ``t``, ``x``, ``u``, ``r`` (and ``d_hat``), as plain lists (Fig. 4.4)."""
    c = _from_plain(config, HydraulicCase)
    o = simulate_hydraulic_loop(c, controller, float(gain))
    return {k: np.asarray(o[k]).tolist() for k in ("t", "x", "u", "r", "d_hat") if k in o}


def all_cases_families(config: HydraulicAllCases) -> list:
    """The families of :func:`run_hydraulic_all_cases`: the ``P_K`` loops and the loops of Fig. 4.4."""
    c = config.validate()
    return [(hydraulic_loop_job, c.loop_cases()), (hydraulic_response_job, c.response_loop_cases())]


SETTLING_BAND = 0.02
"""Fraction of a reference step within which a response counts as settled (Fig. 4.4's readings)."""


def step_response_metrics(t, x, r, band: float = SETTLING_BAND) -> list[dict]:
    """Per reference step of a logged response: overshoot, settling time and the error at its end.

    A step is where ``r`` changes between log samples; it lasts until the next step (or the end).
    ``overshoot`` is ``max((x - r_new) sgn Δ) / |Δ|`` over the step, clipped at 0 (fraction);
    ``settling_time`` is the time after the step from which ``|x - r_new| <= band |Δ|`` holds to
    the step's end (``nan``: not settled by then); ``end_error`` is ``r_new - x`` at the step's
    last sample (m).
    """
    t, x, r = (np.asarray(a, dtype=float) for a in (t, x, r))
    starts = np.flatnonzero(np.diff(r) != 0.0) + 1
    out = []
    for i, k in enumerate(starts):
        end = starts[i + 1] if i + 1 < starts.size else t.size
        delta = r[k] - r[k - 1]
        e = x[k:end] - r[k]
        outside = np.flatnonzero(np.abs(e) > band * abs(delta))
        if outside.size == 0:
            settle = 0.0
        elif outside[-1] == e.size - 1:
            settle = float("nan")
        else:
            settle = float(t[k + outside[-1] + 1] - t[k])
        out.append({"time": float(t[k]), "step": float(delta),
                    "overshoot": max(0.0, float(np.max(e * np.sign(delta)) / abs(delta))),
                    "settling_time": settle, "end_error": float(-e[-1])})
    return out


def response_metrics(responses: dict, band: float = SETTLING_BAND) -> list[dict]:
    """The readings of Fig. 4.4 per loop: ``responses[case][(controller, gain)]`` (arrays ``t, x, u, r``
    and ``d_hat``) -> rows ``{case, controller, gain, overshoot, settling_time, end_error,
    u_rms, d_hat_rms, deviation}`` (the worst step's overshoot and settling time, the largest
    ``|end_error|``; ``deviation``: RMS of ``x1`` against the same loop in the first case, m)."""
    cases = sorted(responses)
    rows = []
    for k in cases:
        for (ctl, g), o in sorted(responses[k].items()):
            steps = step_response_metrics(o["t"], o["x"][:, 0], o["r"], band)
            first = responses[cases[0]].get((ctl, g))
            dev = float("nan")
            if first is not None and first["x"].shape == o["x"].shape:
                dev = float(np.sqrt(np.mean((o["x"][:, 0] - first["x"][:, 0]) ** 2)))
            settle = [m["settling_time"] for m in steps]
            rows.append({"case": int(k), "controller": ctl, "gain": float(g),
                         "overshoot": max((m["overshoot"] for m in steps), default=float("nan")),
                         "settling_time": float("nan") if any(np.isnan(settle)) or not settle else max(settle),
                         "end_error": max((m["end_error"] for m in steps), key=abs, default=float("nan")),
                         "u_rms": float(np.sqrt(np.mean(np.square(o["u"])))),
                         "d_hat_rms": float(np.sqrt(np.mean(np.square(o["d_hat"])))) if "d_hat" in o else None,
                         "deviation": dev})
    return rows


def fig_4_4_claims(rows: list[dict]) -> list[dict]:
    """Fig. 4.4's reading: the "concrete view of the control performance" in cases I and VIII, read as
    §4.1.5 reads the figures ("EFL-PIO is the most robust"): EFL-PIO's step response changes least
    from the first to the last response case.  ``rows``: :func:`response_metrics`."""
    cases = sorted({r["case"] for r in rows})
    if len(cases) < 2:
        return []
    last = [r for r in rows if r["case"] == cases[-1] and np.isfinite(r["deviation"])]
    if not last:
        return []

    def step_text(r):
        settle = "not settled" if not np.isfinite(r["settling_time"]) else f"settles in {r['settling_time']:.2f} s"
        return (f"{ROMAN.get(r['case'], r['case'])}: overshoot {100 * r['overshoot']:.1f} %, {settle}, "
                f"end error {1e3 * r['end_error']:.1f} mm, u_rms {r['u_rms']:.2f}"
                + (f", d̂ RMS {r['d_hat_rms']:.3g} m/s³" if r.get("d_hat_rms") is not None else ""))

    parts = []
    for r in sorted(last, key=lambda r: CONTROLLERS.index(r["controller"]) if r["controller"] in CONTROLLERS else 9):
        mine = [o for o in rows if o["controller"] == r["controller"] and o["gain"] == r["gain"]]
        parts.append(f"{LABELS[r['controller']]} ({r['gain']:g}): x1 RMS deviation {1e3 * r['deviation']:.2f} mm; "
                     + "; ".join(step_text(o) for o in sorted(mine, key=lambda o: o["case"])))
    best = min(last, key=lambda r: r["deviation"])
    pio = [r for r in last if r["controller"] == "efl_pio"]
    if not pio:
        verdict = "not testable (no EFL-PIO response)"
    elif best["controller"] == "efl_pio":
        verdict = f"holds: EFL-PIO's response moves least ({1e3 * best['deviation']:.2f} mm RMS)"
    else:
        verdict = (f"does not hold: {LABELS[best['controller']]}'s response moves least "
                   f"({1e3 * best['deviation']:.2f} mm RMS against EFL-PIO's {1e3 * pio[0]['deviation']:.2f} mm)")
    span = f"{ROMAN.get(cases[0], cases[0])} to {ROMAN.get(cases[-1], cases[-1])}"
    return [{"claim": f"Fig. 4.4: the control performance holds from case {span}: EFL-PIO's step response "
                      f"changes least of the three controllers (the most robust, §4.1.5)",
             "measured": f"settling into ±{100 * SETTLING_BAND:g} % of the step, worst of the steps; "
                         + " | ".join(parts),
             "verdict": verdict, "reference": "§4.1.5, Fig. 4.4", "figure": "fig_4_4_responses"}]


def _all_cases_claims(result: ScenarioResult) -> list[dict]:
    """The cross-case claims of §4.1.5 (Figs. 4.2–4.3) on the aggregate's ``P_K`` points
    (``result.values["loops"]``, :func:`pk_points`), and Fig. 4.4's on its responses
    (``result.values["responses"]``, :func:`response_metrics`)."""
    rows = result.values.get("loops", [])
    out = []
    for r in claims_table(rows):
        if r["case"] not in ("III-VIII vs I", "III vs I, IV vs II", "II vs I"):
            continue
        out.append({"claim": f"{r['case']}: {r['claim']}", "measured": f"mean log-distance of P_K: {r['error_range']}",
                    "verdict": r["verdict"], "reference": "§4.1.5, Fig. 4.3", "figure": "fig_4_3_all_cases"})
    out += fig_4_4_claims(result.values.get("responses", []))
    return out


@register_scenario("hydraulic_all_cases", HydraulicAllCases, claims=_all_cases_claims, families=all_cases_families)
def run_hydraulic_all_cases(config: HydraulicAllCases, out_dir: Path) -> ScenarioResult:
    """All eight Table 4.2 cases (reduced gains): Fig. 4.3, Fig. 4.4 and the cross-case claims."""
    c = config.validate()
    out_dir = Path(out_dir)
    (loop_job, loop_cases), (response_job, response_cases) = all_cases_families(c)
    keys = ("case", "controller", "gain", "input_energy", "error_energy", "final_error", "min_pressure", "valid")
    rows = [{k: r[k] for k in keys} for r in run_family(loop_job, loop_cases, description="Table 4.2, all cases")]
    responses = {}
    for case, o in zip(response_cases, run_family(response_job, response_cases, description="Fig. 4.4")):
        responses.setdefault(case["config"]["case"], {})[(case["controller"], case["gain"])] = \
            {k: np.asarray(v) for k, v in o.items()}
    figures = [plot_all_cases(rows, list(c.cases), out_dir), plot_responses(responses, out_dir)]
    metrics = [{"loop": f"{ROMAN[r['case']]} {LABELS[r['controller']]} {r['gain']:g}", "case": r["case"],
                "controller": r["controller"], "gain": r["gain"], "int_u2": r["input_energy"],
                "int_e2": r["error_energy"], "final_error_m": r["final_error"],
                "min_pressure_MPa": r["min_pressure"] / 1e6, "valid": r["valid"]} for r in rows]
    data = save_arrays(out_dir, "hydraulic_all_cases", case=np.array([r["case"] for r in rows]),
                       controller=np.array([r["controller"] for r in rows]), gain=np.array([r["gain"] for r in rows]),
                       input_energy=np.array([r["input_energy"] for r in rows]),
                       error_energy=np.array([r["error_energy"] for r in rows]),
                       units={"case": "- (Table 4.2 case)", **CRITERION_UNITS})
    result = ScenarioResult(name="hydraulic_all_cases", metrics=metrics, figures=figures, data=data,
                            values={"loops": pk_points(rows), "responses": response_metrics(responses)})
    result.notes = [f"{k['claim']}: {k['measured']} -> {k['verdict']}" for k in _all_cases_claims(result)]
    return result
