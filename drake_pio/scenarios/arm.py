"""Flexible-joint arm under EFL-PIO and EFL-Lue (thesis §3.4.1, Figs. 3.3–3.4).

Kind ``arm_efl``.  Each run simulates one controller for the cases ``nominal`` (plant = model,
no torque) and ``disturbed`` (the truth of §3.4.1: ``I_real = 0.75 I`` and ``M_ex = 3 N·mm``
for ``t >= 3 s``), with a unit step of the link-angle reference, and reports per case:
``∫e² dt``, ``∫u² dt``, the steady-state error (mean ``|e|`` over the last
``steady_state_window`` s), the largest ``|e|`` after the torque starts, the RMS error of
``d̂`` against the true ``d = x2'_true - f_2(x)`` along the true trajectory (PIO only), and the
run's status (a diverging loop is recorded with its error, not raised).  The loop is
:func:`drake_pio.builders.arm.make_arm_diagram`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorConfig

from .._validation import as_real
from ..builders.arm import CASES, ArmLoopConfig, make_arm_diagram, set_loop_state
from ..errors import DivergenceError, NonFiniteError, RiccatiError, SingularDecouplingError
from ..plotting import new_figure, save_figure
from ..simulation import SimulatorSettings, log_arrays, run_simulation
from ..systems.flexible_joint_arm import FlexibleJointArmParameters, lumped_disturbance
from .base import ScenarioResult, register_scenario, rms, run_family, save_arrays


@dataclass
class ArmEflScenario(ArmLoopConfig):
    """One closed loop of §3.4.1 (:class:`~drake_pio.builders.arm.ArmLoopConfig`), run per case.

    Attributes (the report's, besides the loop's)
    ----------
    cases : subset of ("nominal", "disturbed").
    steady_state_window : s at the end over which the steady-state error is averaged.
    """

    cases: list[str] = field(default_factory=lambda: ["nominal", "disturbed"])
    steady_state_window: float = 0.5

    def validate(self) -> "ArmEflScenario":
        super().validate()
        bad = [c for c in self.cases if c not in CASES]
        if bad or not self.cases:
            raise ValueError(f"ArmEflScenario.cases must be a non-empty subset of {CASES}, got "
                             f"{self.cases!r}")
        as_real("ArmEflScenario.steady_state_window", self.steady_state_window, low=0.0,
                low_open=True)
        return self


def disturbed_equilibrium(config: ArmEflScenario):
    """The EFL-PIO loop's rest point under the constant torque, ``(x*, z0*)``.

    At rest the spring holds gravity and the torque, so ``z3* = -M_ex / I`` and
    ``d̂* = d = -z3*`` whatever ``x1*``; ``ṽ* = 0`` fixes ``x1*``:

    * ``disturbance_rejection`` (``ṽ = -K(ẑ - z_ref) - K_3 d̂``): ``x1* = r``, zero
      steady-state error;
    * without the ``K_3 d̂`` term: ``x1* = r - K_3 z3* / K_1 = r + K_3 M_ex / (I K_1)``, the
      offset that term removes (1.33 rad for ``(s + 10)^4`` and 3 N·mm).

    ``x* = [x1*, 0, x1* + (MgL sin x1* - M_ex)/k, 0]``, observer ``ẑ* = T(x*)`` with ``d̂*``.
    The rest point's stability is :func:`linearized_spectrum` with ``at=``.
    """
    from ..design.placement import chain_feedback_gain
    from ..systems.flexible_joint_arm import thesis_transformation
    p = FlexibleJointArmParameters()
    r, m_ex = float(config.reference_step), float(config.external_torque)
    if not config.disturbance_rejection:
        K = chain_feedback_gain(list(config.controller_poles))[0]
        r += K[2] * m_ex / (p.link_inertia * K[0])
    x = np.array([r, 0.0, r + (p.MgL * np.sin(r) - m_ex) / p.stiffness, 0.0])
    z = thesis_transformation(p, x)
    return x, np.concatenate([z, [-z[2]]])


def linearized_spectrum(config: ArmEflScenario, case: str, *, at=None, time: float = 0.0,
                        return_jacobian: bool = False):
    """Eigenvalues of the closed loop's Jacobian at the origin (all states 0, t = 0), or at
    ``at = (x_plant, z_observer)`` and ``time`` (sorted by decreasing real part; with
    ``return_jacobian`` also the Jacobian).

    Central finite differences of the diagram's time derivatives (the Python systems are not
    scalar-convertible).  The origin is an equilibrium when the reference step and the
    torque come after t = 0 (the defaults), also with ``I_real != I`` (``sin 0 = 0``).
    """
    # native=False: the C++ maps' constant states would add zero eigenvalues to the spectrum
    built = make_arm_diagram(config, case, metrics=False, native=False)
    diagram = built.diagram
    ctx = diagram.CreateDefaultContext()
    ctx.SetTime(time)
    n = ctx.num_continuous_states()
    x0 = np.zeros(n)
    if at is not None:
        set_loop_state(built, ctx, *at)
        x0 = ctx.get_continuous_state_vector().CopyToVector()

    def F(x):
        ctx.SetContinuousState(x)
        return diagram.EvalTimeDerivatives(ctx).CopyToVector()

    J = np.zeros((n, n))
    for i in range(n):
        e = np.zeros(n); e[i] = 1e-7 * max(1.0, abs(x0[i]))
        J[:, i] = (F(x0 + e) - F(x0 - e)) / (2 * e[i])
    ev = np.linalg.eigvals(J)
    ev = ev[np.argsort(-ev.real)]
    return (ev, J) if return_jacobian else ev


def simulate_case(config: ArmEflScenario, case: str, *, initial_state=None) -> dict:
    """Run one case; never raises on divergence (status holds the error).

    ``initial_state = (x_plant, z_observer)`` starts the loop there (default: all zero).
    """
    built = make_arm_diagram(config, case)
    diagram, logs = built.diagram, built.loggers
    ctrl, truth = built.parts["controller"], built.parts["truth"]
    sim = Simulator(diagram)
    status = "ok"
    t0 = time.perf_counter()
    init = None if initial_state is None else \
        (lambda ctx: set_loop_state(built, ctx, *initial_state))
    try:
        run_simulation(diagram, config.simulator, simulator=sim, set_initial_conditions=init)
    except (NonFiniteError, SingularDecouplingError, TimeoutError, RuntimeError) as e:
        status = f"{type(e).__name__} at t = {sim.get_context().get_time():.4g} s"
        if isinstance(e, DivergenceError):
            status += f": {str(e).split(': ', 1)[-1]}"
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
    integrals = {k: v.value(ctx) for k, v in built.parts["integrals"].items()}
    out = {k: log_arrays(s, ctx) for k, s in logs.items()}
    t, X = out["x"]
    n = min(len(t), *(len(v[0]) for v in out.values()))
    arr = {k: v[1][:n] for k, v in out.items()}
    t = t[:n]
    nominal = FlexibleJointArmParameters()
    d_true = lumped_disturbance(nominal, truth, arr["x"], arr["m_ex"][:, 0]) if n else np.zeros(0)
    return dict(case=case, status=status, wall=wall, spectrum=linearized_spectrum(config, case),
                t=t, x=arr["x"], u=arr["u"][:, 0],
                d_hat=arr["d_hat"][:, 0], z_hat=arr["z_hat"], ref=arr["ref"][:, 0],
                d_true=d_true, K=ctrl.K, L=ctrl.L, t_end=float(ctx.get_time()), **integrals)


def case_metrics(config: ArmEflScenario, r: dict) -> dict:
    t, e = r["t"], r["x"][:, 0] - r["ref"]
    T = t[-1] if len(t) else 0.0
    finished = r["status"] == "ok"
    tail = t >= T - config.steady_state_window
    after = t >= config.external_torque_time
    row = {"case": f"{config.label}, {r['case']}", "status": r["status"],
           "int_e2": r["int_e2"], "int_u2": r["int_u2"],
           "steady_state_error": float(np.mean(np.abs(e[tail]))) if finished else float("nan"),
           "max_abs_e_after_torque": float(np.max(np.abs(e[after]))) if after.any() else
           float("nan"),
           "rms_d_hat_error": rms(r["d_hat"] - r["d_true"])
           if config.controller == "pio" and len(t) else float("nan"),
           "d_true_end": float(r["d_true"][-1]) if len(t) else float("nan"),
           "d_hat_end": float(r["d_hat"][-1]) if len(t) else float("nan"),
           "max_re_eig_at_origin": float(r["spectrum"][0].real),
           "disturbance_rejection": bool(config.disturbance_rejection),
           "offset_predicted": float(disturbed_equilibrium(config)[0][0] - config.reference_step)
           if r["case"] == "disturbed" else 0.0,
           "gains": f"K: poles {_poles_text(config.controller_poles)}; observer: "
                    + (f"Riccati q = {config.observer_q:g}" if config.observer_q > 0
                       and config.controller == "pio" else
                       f"poles {_poles_text(config.observer_poles)}"),
           "wall_s": r["wall"]}
    return row


def _poles_text(poles) -> str:
    return "(" + ", ".join(f"{p:g}" for p in poles) + ")"


def _figures(config, name, runs, out_dir):
    figs = []
    fig, ax = new_figure(len(runs), 1, sharex=True)
    for k, r in enumerate(runs):
        a = ax[k, 0]
        a.plot(r["t"], r["ref"], "k--", lw=1, label="reference")
        a.plot(r["t"], r["x"][:, 0], label=f"{config.label}: x1")
        a.set_ylabel("link angle x1 / rad")
        a.set_title(f"Fig. 3.3({'ab'[CASES.index(r['case'])]}): {r['case']}"
                    + ("" if r["status"] == "ok" else f" — {r['status']}"))
        lim = 3 * max(1.0, abs(config.reference_step))
        a.set_ylim(-lim, lim)
        a.legend(loc="best", fontsize=8)
    ax[-1, 0].set_xlabel("t / s")
    figs.append(save_figure(fig, out_dir, f"fig3_3_{name}"))
    dist = [r for r in runs if r["case"] == "disturbed"]
    if config.controller == "pio" and dist:
        r = dist[0]
        fig, ax = new_figure(1, 1)
        ax[0, 0].plot(r["t"], r["d_true"], "k", lw=1, label="true d (3.19)")
        ax[0, 0].plot(r["t"], r["d_hat"], "--", label="PI-Observer estimate d̂")
        ax[0, 0].set_xlabel("t / s"); ax[0, 0].set_ylabel("d / (rad/s²)")
        ax[0, 0].set_title(f"Fig. 3.4: estimation of the unknown effects ({config.label})")
        ax[0, 0].legend(fontsize=8)
        figs.append(save_figure(fig, out_dir, f"fig3_4_{name}"))
    return figs


def claims(result: ScenarioResult) -> list[dict]:
    """The thesis's claims of §3.4.1 checked against the disturbed case's numbers (``result.values``)."""
    out = []
    for row in result.values.get("cases", []):
        if row["case"] != "disturbed":
            continue
        sse, st, label = row["steady_state_error"], row["status"], row["label"]
        if row["controller"] == "luenberger":
            out.append(dict(
                claim="Fig. 3.3(b): with the unknown effects EFL-Lue cannot stabilise the arm",
                measured=f"status {st}, steady-state error {sse:.3g} rad, max |e| after the "
                         f"torque {row['max_abs_e_after_torque']:.3g} rad, with "
                         f"{row.get('gains', 'the scenario gains')} "
                         "(the thesis gives neither K nor the Luenberger poles; the verdict "
                         "depends on them)",
                verdict=("holds" if st != "ok" else
                         "partly: the loop stays stable but leaves a large steady offset"
                         if sse > 0.1 else "does not hold")))
        elif not row.get("disturbance_rejection", True):
            pred = row["offset_predicted"]
            out.append(dict(
                claim=f"{label} without the -K3·d̂ term: a steady offset "
                      "K3·M_ex/(I·K1) remains and the loop stays stable",
                measured=f"status {st}, steady-state error {sse:.4g} rad against "
                         f"K3·M_ex/(I·K1) = {pred:.4g} rad, RMS(d̂ - d) "
                         f"{row['rms_d_hat_error']:.3g} rad/s², with {row.get('gains', 'the scenario gains')}",
                verdict="holds" if st == "ok" and abs(sse - abs(pred)) < 0.05 * abs(pred)
                else "does not hold"))
        else:
            out.append(dict(
                claim=f"{label}: tracks the unit step with zero steady-state error "
                      "under the external torque and estimates the unknown effects (Fig. 3.4)",
                measured=f"status {st}, steady-state error {sse:.3g} rad, RMS(d̂ - d) "
                         f"{row['rms_d_hat_error']:.3g} rad/s², max Re eig {row['max_re_eig_at_origin']:.3g}, "
                         f"with {row.get('gains', 'the scenario gains')}",
                verdict="holds" if st == "ok" and sse < 1e-3 else "does not hold"))
    return out


@register_scenario("arm_efl", ArmEflScenario, claims=claims)
def run(config: ArmEflScenario, out_dir: Path) -> ScenarioResult:
    """Flexible-joint arm, §3.4.1: EFL-PIO or EFL-Lue, nominal and disturbed (Figs. 3.3, 3.4)."""
    config.validate()
    out_dir = Path(out_dir)
    name = f"arm_efl_{config.controller}" + ("" if config.controller == "luenberger"
                                             else f"_{config.observer_design}")
    runs = [simulate_case(config, c) for c in config.cases]
    metrics = [case_metrics(config, r) for r in runs]
    data = []
    for r in runs:
        data += save_arrays(out_dir, f"{name}_{r['case']}", t=r["t"], x=r["x"], u=r["u"],
                            reference=r["ref"], d_hat=r["d_hat"], d_true=r["d_true"],
                            z_hat=r["z_hat"],
                            units={"t": "s", "x": ["rad", "rad/s", "rad", "rad/s"], "u": "N m",
                                   "reference": "rad", "d_hat": "rad/s^2", "d_true": "rad/s^2",
                                   "z_hat": ["rad", "rad/s", "rad/s^2", "rad/s^3"]})
    notes = [f"K = {np.array2string(runs[0]['K'].ravel(), precision=4)}; "
             f"L = {np.array2string(runs[0]['L'].ravel(), precision=4)}"]
    values = {"cases": [dict(m, case=r["case"], controller=config.controller, label=config.label)
                        for r, m in zip(runs, metrics)]}
    return ScenarioResult(name=name, metrics=metrics, figures=_figures(config, name, runs, out_dir),
                          data=data, notes=notes, values=values)


# --- the q map of the PI-Observer designs ---------------------------------------------------

#: q = 1, 10, ..., 1e30 (every decade of the range of (2.21)).
DECADES = [float(10.0 ** k) for k in range(31)]


def arm_q_point(design: str, q: float, simulate: bool = False, duration: float = 10.0,
                controller_poles=(-10.0, -10.0, -10.0, -10.0)) -> dict:
    """One point of the q map: the EFL-PIO arm loop with the Riccati gain ``L(q)`` (2.21) of
    ``design`` ("thesis" or "loop", :func:`~drake_pio.builders.arm.arm_observer_model`).

    Plain parameters in, plain numbers out (picklable, for ``run_family`` / ``sweep``).
    ``max_re_nominal``: the largest real part of the loop's eigenvalues at the origin
    (nominal plant); ``max_re_disturbed``: at the rest point under the torque
    (:func:`disturbed_equilibrium`, ``I_real = 0.75 I``, ``t = 5 s``).  With ``simulate``
    the disturbed case runs for ``duration`` s (runge_kutta5, accuracy 1e-7:
    docs/decisions/integrators.md) and the row holds its
    ``status``, ``steady_state_error`` (mean ``|e|`` over the last 0.5 s, rad) and
    ``max_abs_e_after_torque`` (rad); otherwise those are NaN and ``status`` "not simulated".
    ``jacobian_norm`` (1/s) is ``‖J‖₂`` at the origin: eigenvalues of the finite-difference
    Jacobian are resolved to no better than about ``1e-16 ‖J‖₂`` (≈ 1/s at q = 1e30, where
    ``L2 = √q``), so the map is read with the simulated runs there.
    """
    cfg = ArmEflScenario(controller="pio", observer_design=design, observer_q=float(q),
                         controller_poles=[float(p) for p in controller_poles],
                         cases=["disturbed"], simulator=SimulatorSettings(
                             duration=float(duration), wall_clock_limit=300.0,
                             config=SimulatorConfig(integration_scheme="runge_kutta5", accuracy=1e-7,
                                                    max_step_size=1e-2))).validate()
    t0 = time.perf_counter()
    try:
        nominal, J = linearized_spectrum(cfg, "nominal", return_jacobian=True)
    except RiccatiError as e:      # e.g. the loop design's badly scaled weights at q >= 1e24
        return dict(design=design, q=float(q), max_re_nominal=float("nan"),
                    max_re_disturbed=float("nan"), jacobian_norm=float("nan"),
                    status=f"no Riccati gain: {str(e)[:80]}", steady_state_error=float("nan"),
                    max_abs_e_after_torque=float("nan"), wall=time.perf_counter() - t0)
    disturbed = linearized_spectrum(cfg, "disturbed", at=disturbed_equilibrium(cfg), time=5.0)
    row = dict(design=design, q=float(q), max_re_nominal=float(nominal[0].real),
               max_re_disturbed=float(disturbed[0].real),
               jacobian_norm=float(np.linalg.norm(J, 2)), status="not simulated",
               steady_state_error=float("nan"), max_abs_e_after_torque=float("nan"))
    if simulate:
        m = case_metrics(cfg, simulate_case(cfg, "disturbed"))
        row.update(status=m["status"], steady_state_error=m["steady_state_error"],
                   max_abs_e_after_torque=m["max_abs_e_after_torque"])
    row["wall"] = time.perf_counter() - t0
    return row


@dataclass
class ArmQMapScenario:
    """Stability and steady error of the arm's EFL-PIO over ``q`` (§3.4.1, (2.21), Fig. 3.3(b)).

    Attributes
    ----------
    kind : "arm_q_map".
    description : one line for ``drake-pio list``.
    designs : observer designs mapped, a subset of ("thesis", "loop")
        (:func:`~drake_pio.builders.arm.arm_observer_model`), each with the Riccati gain of q.
    q_values : the q of every eigenvalue point (default every decade 1 … 1e30).
    simulate_thesis, simulate_loop : the q (of ``q_values``) whose disturbed run is also
        simulated, per design.
    duration : s of each simulated run.
    controller_poles : 4 poles of ``A - b K`` (1/s).
    """

    kind: str = "arm_q_map"
    description: str = ""
    designs: list[str] = field(default_factory=lambda: ["thesis", "loop"])
    q_values: list[float] = field(default_factory=lambda: list(DECADES))
    simulate_thesis: list[float] = field(default_factory=lambda: [1e12, 1e16])
    simulate_loop: list[float] = field(default_factory=list)
    duration: float = 10.0
    controller_poles: list[float] = field(default_factory=lambda: [-10.0, -10.0, -10.0, -10.0])

    def validate(self) -> "ArmQMapScenario":
        name = type(self).__name__
        bad = [d for d in self.designs if d not in ("thesis", "loop")]
        if bad or not self.designs:
            raise ValueError(f"{name}.designs must be a non-empty subset of ('thesis', 'loop'), "
                             f"got {self.designs!r}")
        if not self.q_values:
            raise ValueError(f"{name}.q_values must not be empty")
        for q in self.q_values:
            as_real(f"{name}.q_values entry", q, low=1.0, high=1e30)
        for field_name in ("simulate_thesis", "simulate_loop"):
            extra = [q for q in getattr(self, field_name) if q not in self.q_values]
            if extra:
                raise ValueError(f"{name}.{field_name} must be q of q_values, got {extra}")
        as_real(f"{name}.duration", self.duration, low=0.0, low_open=True)
        ArmLoopConfig(controller_poles=list(self.controller_poles)).validate()
        return self


def stable_bands(rows: list[dict]) -> list[tuple[float, float, bool | None]]:
    """``(q_first, q_last, stable)`` runs of consecutive q (sorted) of one design, stable when
    both the nominal and the disturbed largest real parts are negative (``None``: no gain,
    the Riccati equation had no verified solution)."""
    pts = sorted(rows, key=lambda r: r["q"])
    bands = []
    for r in pts:
        re = (r["max_re_nominal"], r["max_re_disturbed"])
        s = None if not np.all(np.isfinite(re)) else bool(re[0] < 0 and re[1] < 0)
        if bands and bands[-1][2] == s:
            bands[-1] = (bands[-1][0], r["q"], s)
        else:
            bands.append((r["q"], r["q"], s))
    return bands


def _band_text(bands) -> str:
    word = {True: "stable", False: "UNSTABLE", None: "no Riccati gain"}
    return "; ".join(f"{word[s]} for q = {a:.0e}" + ("" if a == b else f" … {b:.0e}")
                     for a, b, s in bands)


def _q_map_figure(rows, out_dir, stem):
    fig, ax = new_figure(2, 1, sharex=True, figsize=(7, 6))
    colors = {"thesis": "C0", "loop": "C1"}
    for design in ("thesis", "loop"):
        pts = sorted([r for r in rows if r["design"] == design], key=lambda r: r["q"])
        if not pts:
            continue
        lq = np.log10([r["q"] for r in pts])
        ax[0, 0].plot(lq, [r["max_re_nominal"] for r in pts], "o-", color=colors[design], ms=3,
                      label=f"{design} design, nominal (origin)")
        ax[0, 0].plot(lq, [r["max_re_disturbed"] for r in pts], "s--", color=colors[design],
                      ms=3, label=f"{design} design, 0.75 I and M_ex (rest point)")
        sim = [r for r in pts if r["status"] != "not simulated"
               and not r["status"].startswith("no Riccati gain")]
        ok = [r for r in sim if r["status"] == "ok"]
        if ok:
            ax[1, 0].semilogy(np.log10([r["q"] for r in ok]),
                              [max(r["steady_state_error"], 1e-16) for r in ok], "o",
                              color=colors[design], label=f"{design} design, run ok")
        failed = [r for r in sim if r["status"] != "ok"]
        if failed:
            ax[1, 0].semilogy(np.log10([r["q"] for r in failed]), [1.0] * len(failed), "x",
                              color=colors[design], ms=9, label=f"{design} design, diverged (at 1)")
    ax[0, 0].axhline(0.0, color="k", lw=0.8)
    ax[0, 0].set_ylim(-25, 10)
    ax[0, 0].set_ylabel("max Re λ / (1/s)")
    ax[0, 0].set_title("Arm EFL-PIO: closed-loop stability over q (Riccati gain (2.21))")
    ax[0, 0].legend(fontsize=7)
    ax[1, 0].set_ylabel("steady-state |e| at 10 s / rad")
    ax[1, 0].set_xlabel("log10 q")
    ax[1, 0].legend(fontsize=7)
    return save_figure(fig, out_dir, stem)


def q_map_claims(result: ScenarioResult) -> list[dict]:
    """The stability range of the thesis's observer design, read from the q map."""
    out = []
    for design in ("thesis", "loop"):
        rows = [r for r in result.metrics if r.get("design") == design]
        if not rows:
            continue
        bands = stable_bands(rows)
        ok = [r for r in rows if r["status"] == "ok"]
        sims = ", ".join(f"q = {r['q']:.0e}: {r['steady_state_error']:.2g} rad" for r in ok)
        bad = ", ".join(f"q = {r['q']:.0e}: {r['status'][:60]}" for r in rows
                        if r["status"] not in ("ok", "not simulated")
                        and not r["status"].startswith("no Riccati gain"))
        unstable = [b for b in bands if b[2] is False]
        out.append(dict(
            claim=f"EFL-PIO ({design} observer design) stabilises the arm under I_real = 0.75 I "
                  "and M_ex and leaves no steady error",
            reference="Figs. 3.3(b), 3.4, §3.4.1", figure="fig3_3_arm_q_map",
            measured=f"{_band_text(bands)} (max Re λ at the origin and at the rest point under the "
                     f"torque); disturbed runs, mean |e| over 9.5-10 s: {sims or 'none'}"
                     + (f"; failed: {bad}" if bad else ""),
            verdict=("holds for every q" if not unstable else
                     f"holds outside q = {unstable[0][0]:.0e} … {unstable[-1][1]:.0e}"
                     if len(unstable) == 1 else "holds only in the stable bands listed")))
    return out


def q_map_families(config: ArmQMapScenario) -> list:
    """The family of :func:`run_q_map`: :func:`arm_q_point` per design and q."""
    config.validate()
    sims = {"thesis": set(config.simulate_thesis), "loop": set(config.simulate_loop)}
    return [(arm_q_point, [dict(design=d, q=float(q), simulate=q in sims[d], duration=float(config.duration),
                                controller_poles=[float(p) for p in config.controller_poles])
                           for d in config.designs for q in config.q_values])]


@register_scenario("arm_q_map", ArmQMapScenario, claims=q_map_claims, families=q_map_families)
def run_q_map(config: ArmQMapScenario, out_dir: Path) -> ScenarioResult:
    """Flexible-joint arm, §3.4.1: stability and steady error of EFL-PIO over q = 1 … 1e30."""
    out_dir = Path(out_dir)
    (job, cases), = q_map_families(config)
    rows = run_family(job, cases, description="arm q map")
    metrics = [dict(case=f"{r['design']} design, q = {r['q']:.0e}", **r) for r in rows]
    data = []
    for d in config.designs:
        pts = sorted([r for r in rows if r["design"] == d], key=lambda r: r["q"])
        data += save_arrays(out_dir, f"arm_q_map_{d}", q=np.array([r["q"] for r in pts]),
                            max_re_nominal=np.array([r["max_re_nominal"] for r in pts]),
                            max_re_disturbed=np.array([r["max_re_disturbed"] for r in pts]),
                            steady_state_error=np.array([r["steady_state_error"] for r in pts]),
                            units={"q": "1 (design weight (2.22))", "max_re_nominal": "1/s",
                                   "max_re_disturbed": "1/s", "steady_state_error": "rad"})
    notes = [f"{d} design: {_band_text(stable_bands([r for r in rows if r['design'] == d]))}"
             for d in config.designs]
    notes.append(f"wall time of the points: {sum(r['wall'] for r in rows):.0f} s in total")
    return ScenarioResult(name="arm_q_map", metrics=metrics,
                          figures=[_q_map_figure(rows, out_dir, "fig3_3_arm_q_map")], data=data,
                          notes=notes)
