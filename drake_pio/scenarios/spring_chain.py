r"""The MIMO mass-spring chain under EFL-PIO and EFL-Lue (thesis §3.4.2, Figs. 3.6–3.9).

Kind ``chain_efl``.  The plant is :class:`~drake_pio.systems.spring_chain.SpringChain` (3.22);
the controller is the generic EFL builder :func:`~drake_pio.builders.efl.add_efl_controller`
on the automatic derivation of the nominal chain, with

* observer 1 (3.27) on ``y1 = x1`` (relative degree 2) and observer 2 (3.28) on ``y2 = x3``
  (relative degree 4), PI-Observers (EFL-PIO) or Luenberger observers (EFL-Lue);
* observer 3 (3.29) on the measured ``x2`` with the known input ``v3`` (the nominal
  acceleration of mass 2) for the velocity ``x2'`` that (3.26) needs, of the same kind;
* the state feedback (3.30)–(3.31): poles ``-10, -10`` and ``(s + 50)^4``, the same ``K`` for
  both controllers, references ``x1 = 0.25 m``, ``x3 = 0.3 m`` (steps at ``t = 0``);
* the linearizing law (3.3) evaluated at ``x̂ = [x1, x2, x3, ŷ1', x̂2', ŷ2']``.

Two differences from the print, both deliberate: (3.30)–(3.31) use the measured ``x1``/``x3``
in the position term, the generic (3.12) uses the observers' ``ŷ`` (identical up to the output
estimation error: nothing for EFL-PIO, ``η1/l2 = 2e-4 m`` of bias for EFL-Lue); and the Luenberger gains, which the thesis
does not give, are chosen with the **same bandwidth** as the PI-Observer of the same channel:
Butterworth poles of order ``r`` at the geometric-mean radius of the PI-Observer's ``r + 1``
poles for the same ``q`` (:func:`~drake_pio.design.placement.matched_luenberger_poles`,
``shape="butterworth"``, the config's ``luenberger_shape``).  The loop itself is built by
:func:`~drake_pio.builders.chain.make_chain_diagram`.

The choice of ``q`` (default ``[1e14, 1e24, 1e14]``, one per observer).  The PI-Observer on a
chain of ``r`` integrators plus one unknown input has its ``r + 1`` poles on a Butterworth
circle of radius ``q^(1/(2(r+1)))`` (``Q = diag(I, q)``, ``R = 1``): ``q^(1/6)`` for the
2-integrator channels but only ``q^(1/10)`` for the 4-integrator channel.  That observer must be
faster than the ``(s + 50)^4`` loop it corrects.  Measured (10 s, ``∫e²`` disturbed / nominal,
EFL-PIO, ``q1 = q3 = 1e14``): ``q2 = 1e16`` (radius 40 rad/s) 3.9; ``1e20`` (100 rad/s) 1.00;
``1e24`` (251 rad/s) 0.98; ``1e28`` (631 rad/s) 0.98.  So ``q2 = 1e24``: five times the
controller's 50 rad/s, and still 2.5 times the fastest controller of the ``P_K`` family
(pole scale 2, 100 rad/s).  ``q1 = q3 = 1e14`` puts the 2-chain observers at 215 rad/s, 21
times the ``(s + 10)^2`` loop (``q1 = 1e10``, 46 rad/s, gives 0.90); higher values buy nothing
here and would force a smaller step of the explicit integration (:func:`check_explicit_step`).

Lower ``q2`` (measured the same way, ``∫e²`` disturbed / nominal): ``1e18`` (63 rad/s) EFL-PIO
1.19, EFL-Lue 13.7; ``1e16`` 3.9 vs 32; at ``1e12`` (16 rad/s) and ``1e8`` both loops diverge
under the disturbances (the run stops with the feedback's ``SingularDecouplingError`` once
the state has blown up).  So the robustness needs a high q.

Measured with ``diagrams/chain_efl_pio.yaml`` (10 s, fixed-step RK3 at 2 ms):

* ``∫e²`` with / without disturbances: EFL-PIO 0.0128 / 0.01304 = **0.98**; EFL-Lue
  0.1346 / 0.01304 = **10.3** (remaining error of x1 0.113 m against the reference 0.25 m:
  ``η1 (1/K1 + 1/l2 + K2 l1/(K1 l2))`` — the 0.1 m of (3.30) under ``d1/m`` plus the bias of the
  Luenberger velocity estimate).  The thesis's reading holds.
* ``P_K``: EFL-PIO's trajectories with and without disturbance agree to 0.98–1.01 in ``∫e²``
  over pole scales 0.4–2; EFL-Lue's move by 2.4 (scale 2) to 129 (scale 0.4).  Not reproduced:
  "without disturbance EFL-Lue is more effective (lower)": the nominal points of both coincide
  (to 1e-3), as they must with an exact model and exact initial estimates.
* Fig. 3.9: RMS estimate errors over ``t >= 0.5 s``: ``η1`` 8e-13 (of 10 m/s²), ``η3`` 0.66 (of
  an RMS 14 m/s²), ``η2`` 12 % of the true ``η2``; the printed (3.24) differs from the true
  ``η2`` by 17 % RMS (its missing ``d3''/m``), and the estimate is closer to the true one.
  The figure itself shows the forces recovered from ``η̂``
  (:func:`~drake_pio.systems.spring_chain.recovered_disturbance_forces`): RMS errors
  ``d̂1`` 5e-13 N, ``d̂2`` 0.33 N, ``d̂3`` 3.8 N; ``d̂3`` through (3.24) is 1.220 × ``d3``
  (least squares; (3.24)'s missing ``d3''/m`` predicts 1.230).
* ``P_K`` is integrated as states of the diagram (docs/decisions/chapter3.md): ``∫u²`` of
  EFL-PIO, nominal, 3.237e4 N²s at pole scale 1 and 1.597e6 at scale 2 (the trapezoid over
  the 2 ms log gave 3.302e4 and 1.923e6).
* EFL-Lue's x1 offset depends on its gains: 0.113 m with the matched Butterworth poles,
  0.244 m with ``(s+30)^2``, ``(s+150)^4`` (``lue_alternatives``), each equal to the closed
  form :func:`lue_offset_prediction`.

The criterion ``P_K`` (3.32) is evaluated over a family of gains: both controller pole sets
are scaled by a common factor ``s`` (poles ``-10 s, -10 s`` and ``(s_pole + 50 s)^4``), the
observers unchanged.  :func:`chain_pk_case` is one point of it as a module-level function of
plain parameters (it builds its own diagram), ready for process pools or dask; the scenario
runs the family with :func:`~drake_pio.scenarios.base.run_family`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from .._validation import as_real
from ..builders.chain import (CASES, CONTROLLERS, DEFAULT_Q, DEFAULT_STEP, ChainLoopConfig,
                              check_explicit_step, default_simulator, make_chain_diagram)
from ..design.criterion import performance_criterion
from ..errors import NonFiniteError, SingularDecouplingError
from ..plotting import new_figure, save_figure
from ..simulation import SimulatorSettings, log_arrays, run_simulation
from ..systems.spring_chain import (SpringChainDisturbances, SpringChainParameters,
                                    recovered_disturbance_forces, true_transformed_disturbances)
from .base import ScenarioResult, register_scenario, run_family, save_arrays

LABELS = {"pio": "EFL-PIO", "luenberger": "EFL-Lue"}


def simulate_chain_case(controller: str, disturbed: bool, *, pole_scale: float = 1.0,
                        observer_q=DEFAULT_Q, references=(0.25, 0.3), duration: float = 10.0,
                        log_period: float = DEFAULT_STEP, simulator: SimulatorSettings | None = None,
                        parameters: SpringChainParameters | None = None,
                        disturbances: SpringChainDisturbances | None = None,
                        luenberger_shape: str = "butterworth", luenberger_poles=()) -> dict:
    """Simulate one case and return plain arrays (never raises on divergence: see ``status``).

    The loop is :func:`~drake_pio.builders.chain.make_chain_diagram` of a
    :class:`~drake_pio.builders.chain.ChainLoopConfig` made of these arguments.

    Returns a dict with ``status`` ("ok" or the error), ``wall`` (s), ``t`` (N,), ``x`` (N, 6),
    ``u`` (N, 2), ``v`` (N, 2), ``e`` (N, 2) = ``[x1, x3] - ref``, ``eta`` (N, 3) the true
    transformed disturbances, ``eta2_printed`` (N,) (3.24) as printed, ``eta_hat`` (N, 3) the
    estimates (NaN for EFL-Lue), ``d`` (N, 3) the true forces and ``d_hat`` (N, 3) the forces
    recovered from ``eta_hat``
    (:func:`~drake_pio.systems.spring_chain.recovered_disturbance_forces`, N), ``K`` and
    ``L`` (the gains), ``int_u2`` and ``int_e2``: the
    two entries of ``P_K`` (3.32) over ``[0, t_end]``, integrated as states of the diagram
    (independent of ``log_period``), and ``t_end`` (s, where the run stopped).
    """
    settings = simulator or default_simulator(duration)
    dist = disturbances or SpringChainDisturbances()
    params = parameters or SpringChainParameters()
    loop = ChainLoopConfig(controller=controller, observer_q=list(observer_q),
                           luenberger_shape=luenberger_shape,
                           luenberger_poles=[float(w) for w in luenberger_poles],
                           references=list(references),
                           parameters=params, disturbances=dist, log_period=log_period,
                           simulator=settings)
    built = make_chain_diagram(loop, disturbed=disturbed, pole_scale=pole_scale)
    diagram, logs, ctrl = built.diagram, built.loggers, built.parts["controller"]
    sim = Simulator(diagram)
    status = "ok"
    t0 = time.perf_counter()
    try:
        run_simulation(diagram, settings, simulator=sim)
    except (NonFiniteError, SingularDecouplingError, TimeoutError, RuntimeError) as e:
        status = f"{type(e).__name__} at t = {sim.get_context().get_time():.4g} s: {e}"[:300]
    wall = time.perf_counter() - t0
    ctx = sim.get_context()
    integrals = {k: v.value(ctx) for k, v in built.parts["integrals"].items()}
    out = {k: log_arrays(s, ctx) for k, s in logs.items()}
    n = min(len(v[0]) for v in out.values())
    t = out["x"][0][:n]
    a = {k: v[1][:n] for k, v in out.items()}
    ref = a["ref"][:, [0, 2]]
    eta, eta2_printed = true_transformed_disturbances(
        t, a["x"], a["u"], a["v"], params, dist if disturbed else SpringChainDisturbances.none())
    eta_hat = np.hstack([a["eta_hat"], a["eta3_hat"]]) if controller == "pio" \
        else np.full((n, 3), np.nan)
    d_hat = recovered_disturbance_forces(a["x"], eta_hat, params)
    return dict(controller=controller, disturbed=bool(disturbed), pole_scale=float(pole_scale),
                status=status, wall=wall, t=t, x=a["x"], u=a["u"], v=a["v"],
                e=a["x"][:, [0, 2]] - ref, ref=ref, x_hat=a["x_hat"], xi_hat=a["xi_hat"],
                d=a["d"], eta=eta, eta2_printed=eta2_printed, eta_hat=eta_hat, d_hat=d_hat,
                K=[k.copy() for k in ctrl.state_feedback_gains],
                L=[np.asarray(g).copy() for g in ctrl.observer_gains],
                t_end=float(ctx.get_time()), **integrals)


def chain_pk_case(controller: str, disturbed: bool, pole_scale: float, observer_q=DEFAULT_Q,
                  window: float = 10.0, references=(0.25, 0.3), step: float = DEFAULT_STEP,
                  luenberger_shape: str = "butterworth") -> dict:
    """One point of ``P_K`` (3.32): plain parameters in, plain numbers out (picklable).

    Builds its own diagram (no pydrake object crosses a process boundary), simulates
    ``window`` seconds and returns ``dict(controller, disturbed, pole_scale, observer_q,
    input_energy, error_energy, status, wall)`` (the energies from the diagram's integrator
    states) and ``input_energy_log``, ``error_energy_log`` (the trapezoid of (3.32) over the
    ``step`` log, the former way, kept for comparison); a failed run has NaN energies and its
    error in ``status``.
    """
    r = simulate_chain_case(controller, disturbed, pole_scale=pole_scale, observer_q=observer_q,
                            references=references, log_period=step,
                            simulator=default_simulator(window, step),
                            luenberger_shape=luenberger_shape)
    row = dict(controller=controller, disturbed=bool(disturbed), pole_scale=float(pole_scale),
               observer_q=[float(q) for q in observer_q], status=r["status"], wall=r["wall"],
               input_energy=float("nan"), error_energy=float("nan"),
               input_energy_log=float("nan"), error_energy_log=float("nan"))
    if r["status"] == "ok":
        row.update(input_energy=r["int_u2"], error_energy=r["int_e2"])
        if len(r["t"]) > 1 and r["t"][-1] >= window - 1e-9:
            log = performance_criterion(r["t"], r["u"], r["e"], T=window)
            row.update(input_energy_log=log.input_energy, error_energy_log=log.error_energy)
    return row


def pk_cases(controllers, pole_scales, cases=CASES, observer_q=DEFAULT_Q, window=10.0,
             luenberger_shape: str = "butterworth") -> list[dict]:
    """The keyword arguments of every :func:`chain_pk_case` of a sweep (plain data).

    Run them with ``scenarios.base.run_family(chain_pk_case, cases)`` or
    ``drake_pio.sweep.sweep``."""
    return [dict(controller=c, disturbed=(case == "disturbed"), pole_scale=float(s),
                 observer_q=[float(q) for q in observer_q], window=float(window),
                 luenberger_shape=luenberger_shape)
            for c in controllers for case in cases for s in pole_scales]


# --- the scenario ---------------------------------------------------------------------------

@dataclass
class ChainEflScenario(ChainLoopConfig):
    """The chain of §3.4.2 under one controller, with a comparison and the ``P_K`` family.

    The loop's fields are those of :class:`~drake_pio.builders.chain.ChainLoopConfig`
    (``simulator.duration`` is the simulated time of Figs. 3.6–3.7); the report adds:

    Attributes
    ----------
    comparison : the other controller, drawn beside it in Figs. 3.6–3.7 ("" for none).
    pk_controllers : controllers of the ``P_K`` family (Fig. 3.8), ``[]`` for none; its runs
        go through ``scenarios.base.run_family`` (local processes, serial inside a sweep).
    pk_pole_scales : the family of gains: factors on the poles of (3.30)–(3.31).
    pk_window : ``T`` of (3.32), s.
    steady_state_window : s at the end over which the remaining error is measured.
    rms_start : s; the RMS error of the disturbance estimates is taken over ``t >= rms_start``.
    lue_alternatives : further EFL-Lue gain choices run in the disturbed case, each
        ``[w_a, w_b, w_c]`` (the ``luenberger_poles`` of
        :class:`~drake_pio.builders.chain.ChainLoopConfig`): EFL-Lue's remaining error depends
        on the Luenberger gains, which the thesis does not give.
    """

    comparison: str = "luenberger"
    pk_controllers: list[str] = field(default_factory=lambda: ["pio", "luenberger"])
    pk_pole_scales: list[float] = field(default_factory=lambda: [0.4, 0.6, 0.8, 1.0, 1.25, 1.6, 2.0])
    pk_window: float = 10.0
    steady_state_window: float = 1.0
    rms_start: float = 0.5
    lue_alternatives: list[list[float]] = field(default_factory=list)

    def validate(self) -> "ChainEflScenario":
        super().validate()
        if self.comparison not in ("",) + CONTROLLERS or self.comparison == self.controller:
            raise ValueError(f"ChainEflScenario.comparison must be '' or the other controller, "
                             f"got {self.comparison!r}")
        bad = [c for c in self.pk_controllers if c not in CONTROLLERS]
        if bad:
            raise ValueError(f"ChainEflScenario.pk_controllers must be a subset of {CONTROLLERS}, "
                             f"got {self.pk_controllers!r}")
        for s in self.pk_pole_scales:
            as_real("ChainEflScenario.pk_pole_scales entry", s, low=0.0, low_open=True)
        as_real("ChainEflScenario.pk_window", self.pk_window, low=0.0, low_open=True)
        as_real("ChainEflScenario.steady_state_window", self.steady_state_window, low=0.0,
                low_open=True)
        as_real("ChainEflScenario.rms_start", self.rms_start, low=0.0)
        for i, w in enumerate(self.lue_alternatives):
            ChainLoopConfig(luenberger_poles=list(w)).validate()
        return self


_NO_FORCE_METRICS = dict(rms_d1=float("nan"), rms_d2=float("nan"), rms_d3=float("nan"),
                         gain_d3=float("nan"))


def force_recovery_metrics(t, d, d_hat, start: float) -> dict:
    """RMS errors of the recovered forces over ``t >= start`` (N) and ``gain_d3``, the
    least-squares factor ``<d̂3, d3> / <d3, d3>`` (1 = unbiased; (3.24) predicts
    ``1 + m ω² / k``, see :func:`~drake_pio.systems.spring_chain.recovered_disturbance_forces`)."""
    late = np.asarray(t) >= start
    d, d_hat = np.asarray(d)[late], np.asarray(d_hat)[late]
    rms = np.sqrt(np.mean((d_hat - d) ** 2, axis=0))
    den = float(np.dot(d[:, 2], d[:, 2]))
    return dict(rms_d1=float(rms[0]), rms_d2=float(rms[1]), rms_d3=float(rms[2]),
                gain_d3=float(np.dot(d_hat[:, 2], d[:, 2]) / den) if den > 0 else float("nan"))


def case_metrics(config: ChainEflScenario, r: dict) -> dict:
    """Metrics of one run: ``∫e²``, ``∫u²`` (3.32), remaining error, disturbance-estimate RMS."""
    t, e = r["t"], r["e"]
    ok = r["status"] == "ok" and len(t) > 1
    label = f"{LABELS[r['controller']]}, {'disturbed' if r['disturbed'] else 'nominal'}"
    if r.get("alternative"):
        label += f", {_gain_label(r)}"
    row = {"case": label, "status": r["status"] if len(r["status"]) < 40 else r["status"][:37] + "..."}
    if ok:
        tail = t >= t[-1] - config.steady_state_window
        row.update(int_e2=r["int_e2"], int_u2=r["int_u2"],
                   ss_err_x1=float(np.max(np.abs(e[tail, 0]))),
                   ss_err_x3=float(np.max(np.abs(e[tail, 1]))))
        late = t >= config.rms_start
        if r["controller"] == "pio" and late.any():
            err = r["eta_hat"][late] - r["eta"][late]
            rms = np.sqrt(np.mean(err ** 2, axis=0))
            scale = np.sqrt(np.mean(r["eta"][late] ** 2, axis=0))
            row.update(rms_eta1=float(rms[0]), rms_eta2=float(rms[1]), rms_eta3=float(rms[2]),
                       rel_rms_eta2=float(rms[1] / scale[1]) if r["disturbed"] else float("nan"))
            row.update(force_recovery_metrics(r["t"], r["d"], r["d_hat"], config.rms_start)
                       if r["disturbed"] else _NO_FORCE_METRICS)
            p = config.parameters
            row["gain_d3_predicted"] = 1 + p.mass * config.disturbances.d3_frequency ** 2 / p.stiffness
        else:
            row.update(rms_eta1=float("nan"), rms_eta2=float("nan"), rms_eta3=float("nan"),
                       rel_rms_eta2=float("nan"), **_NO_FORCE_METRICS)
    else:
        row.update(int_e2=float("nan"), int_u2=float("nan"), ss_err_x1=float("nan"),
                   ss_err_x3=float("nan"), rms_eta1=float("nan"), rms_eta2=float("nan"),
                   rms_eta3=float("nan"), rel_rms_eta2=float("nan"), **_NO_FORCE_METRICS)
    if r["controller"] == "luenberger" and r["disturbed"]:
        row["lue_gains"] = _gain_label(r)
        eta1 = config.disturbances.d1_offset / config.parameters.mass
        row["x1_offset_closed_form"] = lue_offset_prediction(r, eta1)
        row["x1_offset_floor"] = eta1 / float(np.ravel(r["K"][0])[0])
    row["wall_s"] = r["wall"]
    return row


def _response_figure(runs, case, out_dir, stem, title):
    fig, ax = new_figure(2, 1, sharex=True, figsize=(7, 5))
    for k, (ch, lab) in enumerate([(0, "x1"), (1, "x3")]):
        a = ax[k, 0]
        first = True
        for r in runs:
            if r["disturbed"] != (case == "disturbed"):
                continue
            if first:
                a.plot(r["t"], r["ref"][:, ch], "k--", lw=1, label="reference")
                first = False
            a.plot(r["t"], r["e"][:, ch] + r["ref"][:, ch], label=LABELS[r["controller"]]
                   + (f", {_gain_label(r)}" if r.get("alternative") else "")
                   + ("" if r["status"] == "ok" else " (failed)"))
        a.set_ylabel(f"{lab} / m")
        a.legend(loc="best", fontsize=8)
    ax[0, 0].set_title(title)
    ax[-1, 0].set_xlabel("t / s")
    return save_figure(fig, out_dir, stem)


def _force_figure(r, params, omega3, out_dir, stem):
    """Fig. 3.9: the forces d1, d2, d3 recovered from the estimates, against the truth."""
    fig, ax = new_figure(3, 1, sharex=True, figsize=(7, 7))
    m, k = params.mass, params.stiffness
    for i in range(3):
        a = ax[i, 0]
        a.plot(r["t"], r["d"][:, i], "k", lw=1, label=f"true d{i + 1}")
        a.plot(r["t"], r["d_hat"][:, i], "--", label=f"recovered d̂{i + 1}"
               + (" via (3.24) (omits d3''/m)" if i == 2 else ""))
        a.set_ylabel(f"d{i + 1} / N")
        a.legend(loc="upper right", fontsize=7)
        late = r["t"] >= 0.5
        lim = 1.5 * max(np.max(np.abs(r["d"][late, i])), 1.0) if late.any() else None
        if lim and np.isfinite(lim):
            a.set_ylim(-lim, lim)
    ax[0, 0].set_title("Fig. 3.9: disturbance forces recovered from η̂ (EFL-PIO); "
                       f"(3.24) predicts d̂3/d3 = 1 + mω²/k = {1 + m * omega3 ** 2 / k:.3f}", fontsize=9)
    ax[-1, 0].set_xlabel("t / s")
    return save_figure(fig, out_dir, stem)


def _estimate_figure(r, out_dir, stem):
    fig, ax = new_figure(3, 1, sharex=True, figsize=(7, 7))
    names = ["η1 = y1'' - v1 (m/s²)", "η2 = y2⁽⁴⁾ - v2 (m/s⁴)", "η3 = x2'' - v3 (m/s²)"]
    for i in range(3):
        a = ax[i, 0]
        a.plot(r["t"], r["eta"][:, i], "k", lw=1, label="true (along the true trajectory)")
        if i == 1:
            a.plot(r["t"], r["eta2_printed"], ":", color="gray", lw=1, label="(3.24) as printed")
        a.plot(r["t"], r["eta_hat"][:, i], "--", label="PI-Observer estimate")
        a.set_ylabel(names[i], fontsize=8)
        a.legend(loc="upper right", fontsize=7)
        lim = 1.5 * np.max(np.abs(r["eta"][r["t"] >= 0.5, i])) if np.any(r["t"] >= 0.5) else None
        if lim and np.isfinite(lim) and lim > 0:
            a.set_ylim(-lim, lim)
    ax[0, 0].set_title("Estimates of the transformed disturbances η behind Fig. 3.9 (EFL-PIO)")
    ax[-1, 0].set_xlabel("t / s")
    return save_figure(fig, out_dir, stem)


def pk_figure(rows: list[dict], out_dir, stem: str = "fig3_8_chain_pk"):
    """Fig. 3.8: the ``P_K`` trajectories (log–log), one per controller and case."""
    fig, ax = new_figure(1, 1, figsize=(6.5, 5))
    a = ax[0, 0]
    styles = {("pio", False): "o-", ("pio", True): "o--", ("luenberger", False): "s-",
              ("luenberger", True): "s--"}
    for (c, d), sty in styles.items():
        pts = sorted([r for r in rows if r["controller"] == c and r["disturbed"] == d
                      and np.isfinite(r["input_energy"])], key=lambda r: r["pole_scale"])
        if not pts:
            continue
        U = [p["input_energy"] for p in pts]
        E = [p["error_energy"] for p in pts]
        a.loglog(U, E, sty, label=f"{LABELS[c]}, {'with' if d else 'without'} disturbance")
        a.annotate(f"×{pts[0]['pole_scale']:g}", (U[0], E[0]), fontsize=7)
        a.annotate(f"×{pts[-1]['pole_scale']:g}", (U[-1], E[-1]), fontsize=7)
    a.set_xlabel("∫ uᵀu dt / N²s")
    a.set_ylabel("∫ eᵀe dt / m²s")
    a.set_title("Fig. 3.8: criterion P_K (3.32), T = 10 s, poles scaled")
    a.legend(fontsize=8)
    return save_figure(fig, out_dir, stem)


def _runs(config: ChainEflScenario) -> list[dict]:
    ctrls = [config.controller] + ([config.comparison] if config.comparison else [])
    kw = dict(observer_q=list(config.observer_q), references=list(config.references),
              log_period=config.log_period, simulator=config.simulator,
              parameters=config.parameters, disturbances=config.disturbances,
              luenberger_shape=config.luenberger_shape)
    runs = [simulate_chain_case(c, case == "disturbed", **kw) for c in ctrls for case in CASES]
    for w in config.lue_alternatives:
        runs.append(dict(simulate_chain_case("luenberger", True, **dict(kw, luenberger_poles=w)),
                         alternative=[float(v) for v in w]))
    return runs


def lue_offset_prediction(r: dict, eta1: float) -> float:
    """EFL-Lue's steady ``x1`` error in closed form, ``η1 (1/K0 + 1/l2 + K1 l1 / (K0 l2))``.

    Channel 1 at rest under a constant ``η1 = d1/m``: the Luenberger observer (no integral
    action) rests with ``ŷ1 - y1 = -η1/l2`` and ``ŷ1' = -η1 l1/l2``, and (3.12) with ``ŷ1`` in
    the position term (``K = [K0, K1]``) needs ``K0 (ŷ1 - r) + K1 ŷ1' = η1``.
    """
    K0, K1 = (float(k) for k in np.ravel(r["K"][0])[:2])
    l1, l2 = (float(v) for v in np.ravel(r["L"][0])[:2])
    return eta1 * (1 / K0 + 1 / l2 + K1 * l1 / (K0 * l2))


def _gain_label(r: dict) -> str:
    w = r.get("alternative")
    if w:
        return f"poles (s+{w[0]:g})², (s+{w[1]:g})⁴, (s+{w[2]:g})²"
    return "matched poles"


def _ratio_notes(runs) -> list[str]:
    notes = []
    for c in CONTROLLERS:
        e = {r["disturbed"]: r for r in runs if r["controller"] == c and r["status"] == "ok"
             and not r.get("alternative")}
        if len(e) == 2:
            a, b = e[True]["int_e2"], e[False]["int_e2"]
            notes.append(f"{LABELS[c]}: ∫e² with disturbances / without = {a / b:.3g} "
                         f"({a:.4g} / {b:.4g} m²s)")
    return notes


#: Units of a run's data file: state (3.22) ``[x1, x2, x3, x1', x2', x3']``, inputs ``u`` (N),
#: new inputs ``[v1, v2]``, output errors ``[x1, x3] - reference`` and ``η = [η1, η2, η3]``.
_RUN_UNITS = {"t": "s", "x": ["m", "m", "m", "m/s", "m/s", "m/s"], "u": "N",
              "v": ["m/s^2", "m/s^4"], "e": "m", "eta": ["m/s^2", "m/s^4", "m/s^2"],
              "eta_hat": ["m/s^2", "m/s^4", "m/s^2"], "eta2_printed": "m/s^4",
              "d": ["N", "N", "N"], "d_hat": ["N", "N", "N"]}


def families(config: ChainEflScenario) -> list:
    """The family of :func:`run`: :func:`chain_pk_case` over :func:`pk_cases` (none without ``P_K``)."""
    if not (config.pk_controllers and config.pk_pole_scales):
        return []
    return [(chain_pk_case, pk_cases(config.pk_controllers, config.pk_pole_scales,
                                     observer_q=config.observer_q, window=config.pk_window,
                                     luenberger_shape=config.luenberger_shape))]


@register_scenario("chain_efl", ChainEflScenario, families=families)
def run(config: ChainEflScenario, out_dir: Path) -> ScenarioResult:
    """Mass-spring chain, §3.4.2: EFL-PIO vs EFL-Lue, nominal and disturbed, P_K (Figs. 3.6-3.9)."""
    config.validate()
    out_dir = Path(out_dir)
    name = "chain_efl_pio" if config.controller == "pio" else "chain_efl_lue"
    runs = _runs(config)
    rows = [row for job, cases in families(config)
            for row in run_family(job, cases, description="P_K family")]
    metrics = [case_metrics(config, r) for r in runs]
    data, figs = [], []
    for r in runs:
        stem = f"{name}_{r['controller']}_{'disturbed' if r['disturbed'] else 'nominal'}" + (
            "_poles_" + "_".join(f"{w:g}" for w in r["alternative"]) if r.get("alternative") else "")
        data += save_arrays(out_dir, stem, t=r["t"], x=r["x"], u=r["u"], v=r["v"], e=r["e"],
                            eta=r["eta"], eta_hat=r["eta_hat"], eta2_printed=r["eta2_printed"],
                            d=r["d"], d_hat=r["d_hat"], units=_RUN_UNITS)
    figs.append(_response_figure(runs, "nominal", out_dir, f"fig3_6_{name}",
                                 "Fig. 3.6: no disturbance (d1 = d2 = d3 = 0)"))
    figs.append(_response_figure(runs, "disturbed", out_dir, f"fig3_7_{name}",
                                 "Fig. 3.7: d1 = 5, d2 = 10 sin 5t, d3 = 20 sin 10t (N)"))
    pio_dist = [r for r in runs if r["controller"] == "pio" and r["disturbed"] and r["status"] == "ok"]
    if pio_dist:
        figs.append(_force_figure(pio_dist[0], config.parameters,
                                  config.disturbances.d3_frequency, out_dir, f"fig3_9_{name}"))
        figs.append(_estimate_figure(pio_dist[0], out_dir, f"fig3_9_eta_{name}"))
    notes = _ratio_notes(runs)
    if rows:
        figs.append(pk_figure(rows, out_dir, f"fig3_8_{name}"))
        cols = {k: np.array([r[k] for r in rows]) for k in ("pole_scale", "input_energy",
                                                            "error_energy")}
        data += save_arrays(out_dir, f"{name}_pk", controller=np.array([r["controller"] for r in rows]),
                            disturbed=np.array([r["disturbed"] for r in rows]), **cols,
                            units={"controller": "-", "disturbed": "-", "pole_scale": "1",
                                   "input_energy": "N^2 s", "error_energy": "m^2 s"})
        for r in rows:
            metrics.append({"case": f"P_K {LABELS[r['controller']]}, "
                                    f"{'disturbed' if r['disturbed'] else 'nominal'}, "
                                    f"poles x{r['pole_scale']:g}",
                            "status": r["status"][:37], "int_e2": r["error_energy"],
                            "int_u2": r["input_energy"], "wall_s": r["wall"]})
        notes += pk_notes(rows)
    notes.append("q = " + ", ".join(f"{q:.3g}" for q in config.observer_q)
                 + " (observers (3.27), (3.28), (3.29)); EFL-Lue: Butterworth poles at the same radius")
    return ScenarioResult(name=name, metrics=metrics, figures=figs, data=data, notes=notes,
                          values=claim_values(runs, metrics, rows))


def claim_values(runs: list[dict], metrics: list[dict], pk_rows: list[dict]) -> dict:
    """The numbers :func:`claims` reads, under machine keys (not the table's labels).

    ``"runs"``: per simulated run its ``controller``, ``disturbed``, ``alternative`` (the
    Luenberger poles of ``lue_alternatives``, ``None`` for the matched gains) and the numbers of
    :func:`case_metrics`; ``"pk"``: the ``P_K`` points of :func:`chain_pk_case` (``controller``,
    ``disturbed``, ``pole_scale``, ``input_energy``, ``error_energy``).
    """
    out = []
    for r, m in zip(runs, metrics):
        out.append({k: v for k, v in m.items() if k not in ("case", "status")}
                   | {"controller": r["controller"], "disturbed": bool(r["disturbed"]),
                      "alternative": r.get("alternative"), "ok": r["status"] == "ok"})
    pk = [{k: r[k] for k in ("controller", "disturbed", "pole_scale", "input_energy", "error_energy",
                             "input_energy_log", "error_energy_log")} for r in pk_rows]
    return {"runs": out, "pk": pk}


def pk_notes(rows: list[dict]) -> list[str]:
    """Per controller: how much the P_K trajectory moves under the disturbances (ratio of ∫e²)."""
    notes = []
    for c in CONTROLLERS:
        by = {}
        for r in rows:
            if r["controller"] == c and np.isfinite(r["error_energy"]):
                by.setdefault(r["pole_scale"], {})[r["disturbed"]] = r
        ratios = [(s, v[True]["error_energy"] / v[False]["error_energy"])
                  for s, v in sorted(by.items()) if len(v) == 2]
        if ratios:
            notes.append(f"P_K {LABELS[c]}: ∫e² disturbed/nominal per pole scale: "
                         + ", ".join(f"×{s:g}: {q:.3g}" for s, q in ratios))
    return notes


def claims(result: ScenarioResult) -> list[dict]:
    """The thesis's claims of §3.4.2 (Figs. 3.6–3.9), read from ``result.values`` (:func:`claim_values`)."""
    runs = result.values.get("runs", [])
    main = {(r["controller"], r["disturbed"]): r for r in runs if not r["alternative"]}
    out = []
    for c, lab in LABELS.items():
        a, b = main.get((c, False)), main.get((c, True))
        if not a or not b or not (np.isfinite(a["int_e2"]) and np.isfinite(b["int_e2"])):
            continue
        ratio = b["int_e2"] / a["int_e2"]
        if c == "pio":
            ok = 0.8 <= ratio <= 1.25
            out.append({"claim": "EFL-PIO: the control performance has almost not changed under "
                                 "the external disturbances",
                        "reference": "Figs. 3.6-3.7, §3.4.2", "figure": "fig3_7",
                        "measured": f"∫e² disturbed / nominal = {ratio:.3g} "
                                    f"({b['int_e2']:.4g} / {a['int_e2']:.4g} m²s); remaining |e| "
                                    f"x1 {b['ss_err_x1']:.2g} m, x3 {b['ss_err_x3']:.2g} m",
                        "verdict": "reproduced" if ok else "not reproduced"})
            if np.isfinite(b.get("rel_rms_eta2", np.nan)):
                out.append({"claim": "EFL-PIO gives plausible estimates of the disturbances",
                            "reference": "Fig. 3.9", "figure": "fig3_9_eta",
                            "measured": f"RMS error (t >= 0.5 s): η1 {b['rms_eta1']:.3g} m/s², "
                                        f"η2 {b['rms_eta2']:.3g} m/s⁴ ({100 * b['rel_rms_eta2']:.3g} % "
                                        f"of the true η2, which holds the d3''/m that (3.24) omits), "
                                        f"η3 {b['rms_eta3']:.3g} m/s²",
                            "verdict": "reproduced" if b["rel_rms_eta2"] < 0.25 else "partly reproduced"})
        else:
            alts = [r for r in runs if r["controller"] == c and r["disturbed"] and r["alternative"]
                    and np.isfinite(r.get("ss_err_x1", np.nan))]
            ok = ratio > 3.0 and all(r["ss_err_x1"] > 0.05 for r in [b] + alts)
            per_gain = "; ".join(f"{r['lue_gains']}: {r['ss_err_x1']:.3g} m (closed form "
                                 f"{r['x1_offset_closed_form']:.4g})" for r in [b] + alts)
            out.append({"claim": "EFL-Lue is strongly influenced by the disturbances and shows a "
                                 "large remaining control error",
                        "reference": "Fig. 3.7, §3.4.2", "figure": "fig3_7",
                        "measured": f"∫e² disturbed / nominal = {ratio:.3g} (matched poles); "
                                    f"remaining |e| x1 per Luenberger gain "
                                    f"choice — {per_gain}; x3 {b['ss_err_x3']:.3g} m.  The size "
                                    f"of the offset depends on the gains (the thesis gives none); "
                                    f"without integral action it is at least η1/K0 = "
                                    f"{b['x1_offset_floor']:.2g} m for every observer",
                        "verdict": "reproduced" if ok else "not reproduced"})
        if c == "pio" and np.isfinite(b.get("gain_d3", np.nan)):
            out.append({"claim": "the disturbances d1, d2, d3 are calculated from the estimations "
                                 "η̂1, η̂2, η̂3",
                        "reference": "Fig. 3.9, §3.4.2", "figure": "fig3_9",
                        "measured": f"RMS error (t >= 0.5 s): d̂1 {b['rms_d1']:.2g} N, "
                                    f"d̂2 {b['rms_d2']:.3g} N, d̂3 "
                                    f"{b['rms_d3']:.3g} N; d̂3 through (3.24) is "
                                    f"{b['gain_d3']:.3f} × d3 (least squares): (3.24) omits "
                                    f"d3''/m, which scales d3 by 1 + mω²/k = "
                                    f"{b['gain_d3_predicted']:.3f}; d1 and d2 are recovered, d3 is "
                                    f"over-estimated by {100 * (b['gain_d3'] - 1):.0f} % (erratum "
                                    f"of (3.24))",
                        "verdict": "partly reproduced" if b["gain_d3"] > 1.05 else "reproduced"})
    pk = result.values.get("pk", [])
    for c, lab in LABELS.items():
        pts = {}
        for r in pk:
            if r["controller"] == c and np.isfinite(r["error_energy"]):
                pts.setdefault(r["pole_scale"], {})[r["disturbed"]] = r["error_energy"]
        ratios = [v[True] / v[False] for v in pts.values() if len(v) == 2]
        if not ratios:
            continue
        worst = max(ratios, key=lambda q: abs(np.log(q)))
        if c == "pio":
            out.append({"claim": "P_K trajectories of EFL-PIO with and without disturbance are "
                                 "almost identical", "reference": "Fig. 3.8", "figure": "fig3_8",
                        "measured": f"∫e² disturbed / nominal over {len(ratios)} gains: "
                                    f"{min(ratios):.3g} … {max(ratios):.3g}",
                        "verdict": "reproduced" if abs(np.log(worst)) < np.log(1.25) else "not reproduced"})
        else:
            out.append({"claim": "P_K trajectories of EFL-Lue show a large influence of the disturbance",
                        "reference": "Fig. 3.8", "figure": "fig3_8",
                        "measured": f"∫e² disturbed / nominal over {len(ratios)} gains: "
                                    f"{min(ratios):.3g} … {max(ratios):.3g} (largest at the lowest gain)",
                        "verdict": "reproduced" if min(ratios) > 2.0 else "partly reproduced"})
    nominal = {c: {r["pole_scale"]: (r["input_energy"], r["error_energy"]) for r in pk
                   if r["controller"] == c and not r["disturbed"]} for c in LABELS}
    logged = [r for r in pk if np.isfinite(r["input_energy_log"]) and np.isfinite(r["input_energy"])]
    if logged:
        dev = {r_key: max(abs(r[f"{r_key}_log"] / r[r_key] - 1) for r in logged)
               for r_key in ("input_energy", "error_energy")}
        top = max(logged, key=lambda r: (r["controller"] == "pio", not r["disturbed"], r["pole_scale"]))
        out.append({"claim": "P_K (3.32) from the trapezoid over the 2 ms log agrees with the exact "
                             "integrals (integrator states of the diagram) to 1 %",
                    "reference": "(3.32), Fig. 3.8", "figure": "fig3_8",
                    "measured": f"largest deviation over {len(logged)} P_K points: ∫u² "
                                f"{100 * dev['input_energy']:.3g} %, ∫e² {100 * dev['error_energy']:.3g} %; "
                                f"{LABELS[top['controller']]}, "
                                f"{'disturbed' if top['disturbed'] else 'nominal'}, pole scale "
                                f"{top['pole_scale']:g}: ∫u² {top['input_energy']:.4g} N²s exact, "
                                f"{top['input_energy_log']:.4g} from the log",
                    "verdict": "holds" if max(dev.values()) <= 0.01 else
                    "does not hold: the figure and the claims use the exact integrals"})
    common = set(nominal["pio"]) & set(nominal["luenberger"])
    if common:
        dev = max(max(abs(nominal["pio"][s][i] / nominal["luenberger"][s][i] - 1) for i in (0, 1))
                  for s in common)
        out.append({"claim": "without disturbance EFL-Lue is more effective than EFL-PIO "
                             "(its P_K trajectory lies lower)", "reference": "Fig. 3.8",
                    "figure": "fig3_8",
                    "measured": f"nominal P_K points of both coincide to {dev:.2g} (relative): with "
                                f"an exact model and exact initial estimates both loops are the "
                                f"same linear loop",
                    "verdict": "not reproduced" if dev < 0.05 else "measured, see the figure"})
    return out
