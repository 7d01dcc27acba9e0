"""Bench rows for observers built from a user's own Drake plant, and the EFL derivation cost.

* the nonlinear PI-Observer (:func:`~drake_pio.systems.from_system.pi_observer_from_system`)
  per derivative evaluation, with its C++ core and with its Python core, against Drake's own
  ``LuenbergerObserver`` on the same extended diagram (the bare core, no guard or ports);
* the discrete (Python-core) observer per sample;
* whole simulated loops with one observer each, against Drake's ``SteadyStateKalmanFilter``;
* the EFL derivation (3.2)–(3.7) on a cubic spring chain of 1–5 masses.

Functions return rows (keys name, value, unit, reference, ratio, target).  This is a
benchmark, not a test: numbers depend on the machine and its load.
"""

from __future__ import annotations

import time

import numpy as np

from . import timed


def _median_us(fn, reps: int, rounds: int = 5) -> float:
    """Median over ``rounds`` of the mean time of ``fn()`` over ``reps`` calls, µs."""
    def batch():
        for _ in range(reps):
            fn()
    return timed(batch, rounds) / reps * 1e6


def _fixed_context(system, z, y, u, discrete=False):
    ctx = system.CreateDefaultContext()
    if discrete:
        ctx.SetDiscreteState(z)
    else:
        ctx.SetContinuousState(z)
    system.GetInputPort("observed_system_output").FixValue(ctx, y)
    system.GetInputPort("observed_system_input").FixValue(ctx, u)
    return ctx


def _fresh_derivative(system, context, z):
    """One derivative evaluation: setting the state first defeats Drake's cache."""
    context.SetContinuousState(z)
    return system.EvalTimeDerivatives(context)


def _fresh_update(context, system, z):
    context.SetDiscreteState(z)
    return system.EvalUniquePeriodicDiscreteUpdate(context)


def observer_rows(cases=("pendulum", "acrobot", "cart_pole"), reps: int = 2000) -> list[dict]:
    """Per-derivative and per-sample cost of the nonlinear PI-Observer on each plant, µs."""
    from pydrake.systems.estimators import LuenbergerObserver

    from ..builders.own_plant import CASES
    from ..systems.from_system import ExtendedPlant, pi_observer_from_system

    rows = []
    for name in cases:
        case = CASES[name]
        plant = case.make_plant()
        pctx = plant.CreateDefaultContext()
        kw = dict(input_port=case.input_port, disturbance_port=case.disturbance_port,
                  output_port=case.output_port, C=case.C)
        ext = ExtendedPlant(plant, pctx, **kw)
        rng = np.random.default_rng(0)
        z = rng.normal(size=ext.n + ext.r) * 0.3
        y, u = rng.normal(size=ext.m) * 0.3, rng.normal(size=ext.p)
        times = {}
        for impl, policy in (("drake", "hold"), ("python", "hold"), ("drake", "trust"),
                             ("python", "trust")):
            obs = pi_observer_from_system(plant, pctx, q=1e8, implementation=impl,
                                          measurement_policy=policy, **kw)
            ctx = obs.CreateDefaultContext()
            obs.set_initial_estimate(ctx, z)
            obs.get_observed_system_output_input_port().FixValue(ctx, y)
            obs.get_observed_system_input_input_port().FixValue(ctx, u)
            times[impl if policy == "hold" else f"{impl}_trust"] = _median_us(
                lambda: _fresh_derivative(obs, ctx, z), reps)
            L = obs.L
        bare = LuenbergerObserver(ext.diagram, ext.context, L)
        bctx = _fixed_context(bare, z, y, u)
        times["bare"] = _median_us(lambda: _fresh_derivative(bare, bctx, z), reps)
        disc = pi_observer_from_system(plant, pctx, q=1e8, time_period=1e-3, **kw)
        dctx = disc.CreateDefaultContext()
        disc.set_initial_estimate(dctx, z)
        disc.get_observed_system_output_input_port().FixValue(dctx, y)
        disc.get_observed_system_input_input_port().FixValue(dctx, u)
        times["sample"] = _median_us(lambda: _fresh_update(dctx, disc, z), max(reps // 20, 10))
        rows += [
            dict(name=f"{name}: nonlinear PI-Observer per derivative, C++ core vs Drake's "
                      f"LuenbergerObserver on the same extended diagram", value=times["drake"],
                 unit="µs", reference=times["bare"], ratio=times["drake"] / times["bare"],
                 target="(the wrapper's cost: NaN guard, split, ports)"),
            dict(name=f"{name}: nonlinear PI-Observer per derivative, Python core vs C++ core",
                 value=times["python"], unit="µs", reference=times["drake"],
                 ratio=times["python"] / times["drake"], target="(the measured choice)"),
            dict(name=f"{name}: the same with measurement_policy='trust' (no NaN guard), "
                      f"C++ core vs Drake's LuenbergerObserver", value=times["drake_trust"],
                 unit="µs", reference=times["bare"], ratio=times["drake_trust"] / times["bare"],
                 target="(the guard's cost)"),
            dict(name=f"{name}: measurement_policy='trust', Python core vs C++ core",
                 value=times["python_trust"], unit="µs", reference=times["drake_trust"],
                 ratio=times["python_trust"] / times["drake_trust"], target="(the measured choice)"),
            dict(name=f"{name}: discrete nonlinear PI-Observer (1 ms) per sample",
                 value=times["sample"], unit="µs", reference=times["drake"],
                 ratio=times["sample"] / times["drake"], target="(integrates one period)"),
        ]
    return rows


def cubic_spring_chain(num_masses: int):
    r"""A chain of ``N`` equal masses joined by springs ``k w + k_p w³`` (the thesis chain's
    law (3.22), parameters of :class:`~drake_pio.systems.spring_chain.SpringChainParameters`),
    the first tied to the wall, a force on the last, the first position measured.

    Returns ``(f, g, h, x)`` for :func:`~drake_pio.efl.exact_feedback_linearization`;
    the relative degree is ``2N``.
    """
    from pydrake.symbolic import Expression, MakeVectorContinuousVariable

    from ..systems.spring_chain import SpringChainParameters
    p = SpringChainParameters()
    N = int(num_masses)
    x = MakeVectorContinuousVariable(2 * N, "x")
    pos = [Expression(v) for v in x[:N]]

    def spring(w):
        return p.stiffness * w + p.cubic_stiffness * w ** 3

    acc = []
    for i in range(N):
        left = spring(pos[i] - (pos[i - 1] if i else 0.0))
        right = spring(pos[i + 1] - pos[i]) if i + 1 < N else 0.0
        acc.append((right - left) / p.mass)
    f = np.array([Expression(v) for v in x[N:]] + acc, dtype=object)
    g = np.array([Expression(0.0)] * (2 * N - 1) + [Expression(1.0 / p.mass)], dtype=object)
    return f, g, np.array([pos[0]], dtype=object), x


def loop_rows(cases=("pendulum", "cart_pole"), repeats: int = 3) -> list[dict]:
    """Wall time of one simulated loop (Drake's default simulator, the case's duration) with
    one observer at a time: the nonlinear PI-Observer (C++ core, Python core) against Drake's
    ``SteadyStateKalmanFilter(system, context, W, V)`` on the same extended diagram (the
    same gain, a bare C++ ``LuenbergerObserver``)."""
    from pydrake.systems.analysis import Simulator

    from ..builders.own_plant import CASES, make_observer_comparison_diagram, standard_observers
    from ..systems.from_system import pi_observer_from_system

    rows = []
    for name in cases:
        case = CASES[name]
        kw = dict(input_port=case.input_port, disturbance_port=case.disturbance_port,
                  output_port=case.output_port, C=case.C)
        q = 1e8

        def ours(implementation, policy):
            return lambda plant, ctx: pi_observer_from_system(
                plant, ctx, q=q, Q_x=case.state_weight * np.eye(ctx.num_continuous_states()),
                implementation=implementation, measurement_policy=policy, **kw)

        variants = {"drake_sskf": standard_observers(case, q)["drake_sskf"], "cpp_hold": ours("drake", "hold"),
                    "cpp_trust": ours("drake", "trust"), "python_hold": ours("python", "hold")}
        times = {}
        for label, factory in variants.items():
            built = make_observer_comparison_diagram(case, {label: factory})

            def run():
                sim = Simulator(built.diagram)
                built.set_initial_conditions(sim.get_mutable_context())
                sim.AdvanceTo(case.duration)
            times[label] = timed(run, repeats)
        ref = times["drake_sskf"]
        for label, text in (("cpp_hold", "C++ core, NaN guard (default)"),
                            ("cpp_trust", "C++ core, measurement_policy='trust'"),
                            ("python_hold", "Python core, NaN guard")):
            rows.append(dict(name=f"{name} loop, {case.duration:g} s: nonlinear PI-Observer, {text}, "
                                  f"vs Drake's SteadyStateKalmanFilter on the extended diagram",
                             value=times[label], unit="s", reference=ref,
                             ratio=times[label] / ref, target="(measured choice)"))
    return rows


def efl_chain_rows(max_masses: int = 5) -> list[dict]:
    """Time of :func:`~drake_pio.efl.exact_feedback_linearization` on a cubic spring chain
    of 1…``max_masses`` masses (force on the last, position of the first; ``r = 2N``)."""
    from ..efl import exact_feedback_linearization

    rows, prev = [], None
    for N in range(1, max_masses + 1):
        f, g, h, x = cubic_spring_chain(N)
        t0 = time.perf_counter()
        efl = exact_feedback_linearization(f, g, h, x)
        t = time.perf_counter() - t0
        assert efl.relative_degrees == (2 * N,)
        rows.append(dict(name=f"EFL derivation, cubic spring chain of {N} mass(es), r = {2 * N}",
                         value=t, unit="s", reference=prev, ratio=None if not prev else t / prev,
                         target="5 masses < 10 s"))
        prev = t
    return rows


def bench_rows(quick: bool = False) -> list[dict]:
    """Rows for ``drake-pio bench``: the observer rows and the EFL derivation on chains of 1–5
    masses (1–3 with ``quick``)."""
    if quick:
        return observer_rows(cases=("pendulum",), reps=100) + efl_chain_rows(3)
    return observer_rows(reps=500) + loop_rows(repeats=1) + efl_chain_rows(5)
