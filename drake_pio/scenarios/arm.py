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
from pydrake.systems.analysis import Simulator

from .._validation import as_real
from ..builders.arm import CASES, ArmLoopConfig, make_arm_diagram, set_loop_state
from ..errors import NonFiniteError, SingularDecouplingError
from ..plotting import new_figure, save_figure
from ..simulation import log_arrays, run_simulation
from ..systems.flexible_joint_arm import FlexibleJointArmParameters, lumped_disturbance
from .base import ScenarioResult, register_scenario, rms, save_arrays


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

    With the reference at ``r = reference_step``: ``x* = [r, 0, r + (MgL sin r - M_ex)/k, 0]``
    (link at the reference; the spring holds gravity and the torque), observer
    ``ẑ* = T(x*) = [r, 0, z3*, 0]`` and ``d̂* = -z3* = d(x*)`` (so ``ṽ* = 0``).  ``x1* = r``:
    zero steady-state error, provided the rest point is stable (:func:`linearized_spectrum`
    with ``at=``).
    """
    from ..systems.flexible_joint_arm import thesis_transformation
    p = FlexibleJointArmParameters()
    r, m_ex = float(config.reference_step), float(config.external_torque)
    x = np.array([r, 0.0, r + (p.MgL * np.sin(r) - m_ex) / p.stiffness, 0.0])
    z = thesis_transformation(p, x)
    return x, np.concatenate([z, [-z[2]]])


def linearized_spectrum(config: ArmEflScenario, case: str, *, at=None, time: float = 0.0
                        ) -> np.ndarray:
    """Eigenvalues of the closed loop's Jacobian at the origin (all states 0, t = 0), or at
    ``at = (x_plant, z_observer)`` and ``time``.

    Central finite differences of the diagram's time derivatives (the Python systems are not
    scalar-convertible).  The origin is an equilibrium when the reference step and the
    torque come after t = 0 (the defaults), also with ``I_real != I`` (``sin 0 = 0``).
    """
    built = make_arm_diagram(config, case)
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
    return ev[np.argsort(-ev.real)]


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
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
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
                d_true=d_true, K=ctrl.K, L=ctrl.L)


def case_metrics(config: ArmEflScenario, r: dict) -> dict:
    t, e = r["t"], r["x"][:, 0] - r["ref"]
    T = t[-1] if len(t) else 0.0
    finished = r["status"] == "ok"
    tail = t >= T - config.steady_state_window
    after = t >= config.external_torque_time
    row = {"case": f"{config.label}, {r['case']}", "status": r["status"],
           "int_e2": float(np.trapezoid(e ** 2, t)) if len(t) > 1 else float("nan"),
           "int_u2": float(np.trapezoid(r["u"] ** 2, t)) if len(t) > 1 else float("nan"),
           "steady_state_error": float(np.mean(np.abs(e[tail]))) if finished else float("nan"),
           "max_abs_e_after_torque": float(np.max(np.abs(e[after]))) if after.any() else
           float("nan"),
           "rms_d_hat_error": rms(r["d_hat"] - r["d_true"])
           if config.controller == "pio" and len(t) else float("nan"),
           "d_true_end": float(r["d_true"][-1]) if len(t) else float("nan"),
           "d_hat_end": float(r["d_hat"][-1]) if len(t) else float("nan"),
           "max_re_eig_at_origin": float(r["spectrum"][0].real),
           "wall_s": r["wall"]}
    return row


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
    """The thesis's claims of §3.4.1 checked against the disturbed case's metrics."""
    out = []
    for row in result.metrics:
        label = row["case"]
        if not label.endswith("disturbed"):
            continue
        sse, st = row["steady_state_error"], row["status"]
        if label.startswith("EFL-Lue"):
            out.append(dict(
                claim="Fig. 3.3(b): with the unknown effects EFL-Lue cannot stabilise the arm",
                measured=f"status {st}, steady-state error {sse:.3g} rad, max |e| after the "
                         f"torque {row['max_abs_e_after_torque']:.3g} rad",
                verdict=("holds" if st != "ok" else
                         "partly: the loop stays stable but leaves a large steady offset"
                         if sse > 0.1 else "does not hold")))
        else:
            out.append(dict(
                claim=f"{label.split(',')[0]}: tracks the unit step with zero steady-state error "
                      "under the external torque and estimates the unknown effects (Fig. 3.4)",
                measured=f"status {st}, steady-state error {sse:.3g} rad, RMS(d̂ - d) "
                         f"{row['rms_d_hat_error']:.3g} rad/s², max Re eig {row['max_re_eig_at_origin']:.3g}",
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
    return ScenarioResult(name=name, metrics=metrics, figures=_figures(config, name, runs, out_dir),
                          data=data, notes=notes)
