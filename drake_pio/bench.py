"""``drake-pio bench``: the library's diagrams against hand-built Drake and plain numpy.

Rows (issue 2):
(a) a closed loop — 20-state spring-chain plant, PI-Observer, state feedback — with the
    library's ``PIObserver`` against the same loop with the observer built by hand from
    Drake's ``LinearSystem``, continuous (radau3) and discrete (1 ms), as ratios;
(b) the discrete ``PIObserver`` per sample against a plain numpy loop doing the same
    arithmetic ``z ← A_d z + B_d u + L_d y``;
(c) the time to design verified gains for a 31-point q grid (1 … 1e30) on a 21-state
    extended model.
Other modules add rows through ``drake_pio/bench_<area>.py`` files exposing ``bench_rows()``.
This is a benchmark, not a test: numbers depend on the machine and its load.
"""

import importlib
import pkgutil
import statistics
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, MatrixGain, Multiplexer

from .design import ObserverGainGrid, discretize_observer, extended_model, pi_observer_gain
from .design.reference_models import linear_spring_chain
from .scenarios.base import format_table
from .simulation import SimulatorSettings, run_simulation
from .systems.observers import PIObserver


def spring_chain_model():
    """The 20-state benchmark plant (:func:`~drake_pio.design.reference_models.linear_spring_chain`):
    force input on mass 6, unknown force on the last mass, position of the first measured."""
    return linear_spring_chain(10, known_input_masses=(5,), unknown_input_masses=(-1,),
                               measured_masses=(0,))


def timed(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs, s."""
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _hand_built_observer(builder, model, L, period):
    """The PI-Observer built by hand from Drake primitives (the reference of row a)."""
    nz, m, p = model.A_e.shape[0], model.m, model.p
    if period > 0:
        d = discretize_observer(model, L, period)
        F, G = d.A_d, np.hstack([d.B_d, d.L_d])
    else:
        F, G = model.A_e - L @ model.C_e, np.hstack([model.B_e, L])
    core = builder.AddSystem(LinearSystem(F, G, np.eye(nz), np.zeros((nz, p + m)), time_period=period))
    mux = builder.AddSystem(Multiplexer([p, m]))
    builder.Connect(mux.get_output_port(0), core.get_input_port())
    x_hat = builder.AddSystem(MatrixGain(np.eye(nz)[: model.n]))
    builder.Connect(core.get_output_port(), x_hat.get_input_port())
    return mux.get_input_port(0), mux.get_input_port(1), x_hat.get_output_port()


def _closed_loop(variant: str, period: float, q: float = 1e10):
    A, B, C, N = spring_chain_model()
    model = extended_model(A, B, C, N)
    L = pi_observer_gain(A, C, N, q).L
    n = A.shape[0]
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
        u_in, y_in, x_hat = _hand_built_observer(b, model, L, period)
    else:
        impl, policy = variant.split("/")
        obs = b.AddSystem(PIObserver(A, B, C, N, L, time_period=period, implementation=impl,
                                     measurement_policy=policy))
        u_in, y_in = obs.get_observed_system_input_input_port(), obs.get_observed_system_output_input_port()
        x_hat = obs.get_estimated_state_output_port()
    b.Connect(ctrl.get_output_port(), u_in)
    b.Connect(plant.get_output_port(), y_in)
    b.Connect(x_hat, ctrl.get_input_port())
    return b.Build()


def closed_loop_rows(repeats: int) -> list[dict]:
    rows = []
    settings = SimulatorSettings(duration=1.0, integrator="radau3", accuracy=1e-6, max_step=1e-3)
    for period in (0.0, 1e-3):
        label = "continuous" if period == 0 else "discrete 1 ms"
        times = {}
        for variant in ("hand-built", "drake/trust", "drake/hold", "python/trust"):
            diagram = _closed_loop(variant, period)
            times[variant] = timed(lambda: run_simulation(diagram, settings), repeats)
        ref = times["hand-built"]
        for variant in ("drake/trust", "drake/hold", "python/trust"):
            impl, policy = variant.split("/")
            rows.append(dict(name=f"(a) closed loop {label}: PIObserver {impl}, policy {policy}",
                             value=times[variant] * 1e3, unit="ms / sim s",
                             reference=ref * 1e3, ratio=times[variant] / ref,
                             target="<= 1.5x hand-built LinearSystem"))
    return rows


def discrete_per_sample_rows(samples: int) -> list[dict]:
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
        rows.append(dict(name=f"(b) discrete PIObserver per sample ({impl}, policy {policy}), 21 states",
                         value=per * 1e6, unit="us / sample", reference=ref * 1e6,
                         ratio=per / ref, target="<= 2x numpy loop"))
    return rows


def gain_grid_rows(repeats: int) -> list[dict]:
    A, B, C, N = spring_chain_model()
    qs = np.logspace(0, 30, 31)
    t = timed(lambda: ObserverGainGrid(A, C, N, qs), repeats)
    return [dict(name="(c) verified gains for a 31-point q grid 1..1e30, 21-state extended model",
                 value=t, unit="s", reference=None, ratio=None, target="<= 1 s")]


def discovered_rows() -> list[dict]:
    import drake_pio
    rows = []
    for info in pkgutil.iter_modules(drake_pio.__path__):
        if info.name.startswith("bench_"):
            mod = importlib.import_module(f"drake_pio.{info.name}")
            try:
                rows += mod.bench_rows()
            except Exception as e:  # noqa: BLE001 - a broken row must not hide the others
                rows.append(dict(name=f"{info.name}: FAILED", value=None, unit="", reference=None,
                                 ratio=None, target=f"{type(e).__name__}: {e}"))
    return rows


def main(quick: bool = False, only: str | None = None) -> int:
    repeats = 2 if quick else 5
    groups = [("closed loop", lambda: closed_loop_rows(repeats)),
              ("discrete", lambda: discrete_per_sample_rows(2000 if quick else 10000)),
              ("gain grid", lambda: gain_grid_rows(repeats)),
              ("modules", discovered_rows)]
    rows = []
    for name, fn in groups:
        if only and only not in name:
            continue
        rows += fn()
    print(format_table([{"benchmark": r["name"], "value": r["value"], "unit": r["unit"],
                         "reference": r["reference"], "ratio": r["ratio"], "target": r["target"]}
                        for r in rows]))
    return 0
