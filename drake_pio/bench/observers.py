"""Bench rows of the linear observers (thesis (2.9), (4.10)) against Drake primitives and numpy.

* closed loop — 20-state spring-chain plant, observer, state feedback — with the library's
  ``PIObserver`` / ``LuenbergerObserver`` against the same loop with the observer built by hand
  from Drake's ``LinearSystem``, continuous (radau3) and discrete (1 ms), as ratios; the
  defaults (``implementation="drake"``, ``measurement_policy="hold"``) have a target of 1.2x;
* the discrete ``PIObserver`` per sample against a plain numpy loop doing the same
  arithmetic ``z <- A_d z + B_d u + L_d y``;
* the time to design verified gains for a 31-point q grid (1 ... 1e30) on a 21-state
  extended model.
"""

import numpy as np
from pydrake.systems.analysis import Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, MatrixGain, Multiplexer

from ..design import (ObserverGainGrid, discretize_observer, extended_model, luenberger_gain_lqr,
                      pi_observer_gain)
from ..design.discrete import zoh
from ..design.reference_models import linear_spring_chain
from ..simulation import SimulatorSettings, run_simulation
from ..systems.observers import LuenbergerObserver, PIObserver
from . import Target, timed


def spring_chain_model():
    """The 20-state benchmark plant (:func:`~drake_pio.design.reference_models.linear_spring_chain`):
    force input on mass 6, unknown force on the last mass, position of the first measured."""
    return linear_spring_chain(10, known_input_masses=(5,), unknown_input_masses=(-1,),
                               measured_masses=(0,))


def _hand_built_observer(builder, F, G, n, p, period):
    """The observer ``z' = F z + G [u; y]`` (ZOH-discretised when ``period > 0``) built by hand
    from Drake primitives, ``x_hat`` its first ``n`` states: the reference of the closed loops."""
    nz, nu = F.shape[0], G.shape[1]
    if period > 0:
        F, G = zoh(F, G, period)
    core = builder.AddSystem(LinearSystem(F, G, np.eye(nz), np.zeros((nz, nu)),
                                          time_period=period))
    mux = builder.AddSystem(Multiplexer([p, nu - p]))
    builder.Connect(mux.get_output_port(0), core.get_input_port())
    x_hat = builder.AddSystem(MatrixGain(np.eye(nz)[:n]))
    builder.Connect(core.get_output_port(), x_hat.get_input_port())
    return mux.get_input_port(0), mux.get_input_port(1), x_hat.get_output_port()


def _closed_loop(variant: str, period: float, q: float = 1e10, observer: str = "PIObserver"):
    A, B, C, N = spring_chain_model()
    n = A.shape[0]
    if observer == "PIObserver":
        model, L = extended_model(A, B, C, N), pi_observer_gain(A, C, N, q).L
        F, G = model.A_e - L @ model.C_e, np.hstack([model.B_e, L])
    else:        # the Luenberger observer of the LQR form (pole placement is ill-conditioned
        L = luenberger_gain_lqr(A, C)      # for a 20-state chain with one output)
        F, G = A - L @ C, np.hstack([B, L])
    K = 0.5 * np.eye(n)[[15]]                   # damping feedback on the actuated mass
    b = DiagramBuilder()
    plant = b.AddSystem(LinearSystem(A, np.hstack([B, N]), C, np.zeros((1, 2))))
    load = b.AddSystem(ConstantVectorSource([1.0]))
    ctrl = b.AddSystem(MatrixGain(-K))
    mux = b.AddSystem(Multiplexer([1, 1]))
    b.Connect(ctrl.get_output_port(), mux.get_input_port(0))
    b.Connect(load.get_output_port(), mux.get_input_port(1))
    b.Connect(mux.get_output_port(0), plant.get_input_port())
    if variant == "hand-built":
        u_in, y_in, x_hat = _hand_built_observer(b, F, G, n, B.shape[1], period)
    else:
        impl, policy = variant.split("/")
        kw = dict(time_period=period, implementation=impl, measurement_policy=policy)
        obs = b.AddSystem(PIObserver(A, B, C, N, L, **kw) if observer == "PIObserver" else
                          LuenbergerObserver(A, B, C, L, **kw))
        u_in, y_in = obs.get_observed_system_input_input_port(), obs.get_observed_system_output_input_port()
        x_hat = obs.get_estimated_state_output_port()
    b.Connect(ctrl.get_output_port(), u_in)
    b.Connect(plant.get_output_port(), y_in)
    b.Connect(x_hat, ctrl.get_input_port())
    return b.Build()


#: Closed-loop variants timed per observer class: (implementation/policy, target).  The
#: default construction (drake/hold) is the one users get; its target is 1.2x.
_VARIANTS = {"PIObserver": (("drake/hold", 1.2), ("drake/trust", None), ("python/trust", None)),
             "LuenbergerObserver": (("drake/hold", 1.2),)}


def closed_loop_rows(quick: bool = False) -> list[dict]:
    repeats = 2 if quick else 5
    rows = []
    settings = SimulatorSettings(duration=0.2 if quick else 1.0, config=SimulatorConfig(
        integration_scheme="radau3", accuracy=1e-6, max_step_size=1e-3))
    for period in (0.0, 1e-3):
        label = "continuous" if period == 0 else "discrete 1 ms"
        for observer, variants in _VARIANTS.items():
            times = {}
            for variant in ("hand-built",) + tuple(v for v, _ in variants):
                diagram = _closed_loop(variant, period, observer=observer)
                times[variant] = timed(lambda: run_simulation(diagram, settings), repeats)
            ref = times["hand-built"]
            for variant, bound in variants:
                impl, policy = variant.split("/")
                default = " (default)" if variant == "drake/hold" else ""
                rows.append(dict(
                    name=f"closed loop {label}: {observer} {impl}, policy {policy}{default}",
                    value=times[variant] / settings.duration * 1e3, unit="ms / sim s",
                    reference=ref / settings.duration * 1e3, ratio=times[variant] / ref,
                    target=Target("ratio", "<=", bound, "hand-built LinearSystem")
                    if bound else "informative"))
    return rows


def discrete_per_sample_rows(quick: bool = False) -> list[dict]:
    samples = 2000 if quick else 10000
    A, B, C, N = spring_chain_model()
    model = extended_model(A, B, C, N)
    L = pi_observer_gain(A, C, N, 1e10).L
    T = 1e-3
    d = discretize_observer(model, L, T)
    u, y = np.array([0.3]), np.array([1e-3])

    def numpy_loop():
        z = np.zeros(d.A_d.shape[0])
        Ad, Bd, Ld = d.A_d, d.B_d, d.L_d
        for _ in range(samples):
            z = Ad @ z + Bd @ u + Ld @ y
        return z

    ref = timed(numpy_loop, 3) / samples
    rows = []
    for impl, policy in (("drake", "trust"), ("drake", "hold"), ("python", "trust")):
        b = DiagramBuilder()
        obs = b.AddSystem(PIObserver(A, B, C, N, L, time_period=T, implementation=impl,
                                     measurement_policy=policy))
        b.Connect(b.AddSystem(ConstantVectorSource(u)).get_output_port(),
                  obs.get_observed_system_input_input_port())
        b.Connect(b.AddSystem(ConstantVectorSource(y)).get_output_port(),
                  obs.get_observed_system_output_input_port())
        diagram = b.Build()

        def run():
            sim = Simulator(diagram)
            sim.Initialize()
            sim.AdvanceTo(samples * T - T / 2)
        per = timed(run, 3) / samples
        rows.append(dict(name=f"discrete PIObserver per sample ({impl}, policy {policy}), 21 states",
                         value=per * 1e6, unit="us / sample", reference=ref * 1e6,
                         ratio=per / ref, target="informative (numpy loop)"))
    return rows


def gain_grid_rows(quick: bool = False) -> list[dict]:
    A, B, C, N = spring_chain_model()
    qs = np.logspace(0, 30, 31)
    t = timed(lambda: ObserverGainGrid(A, C, N, qs), 2 if quick else 5)
    return [dict(name="verified gains for a 31-point q grid 1..1e30, 21-state extended model",
                 value=t, unit="s", reference=None, ratio=None, target=Target("value", "<=", 1.0))]
