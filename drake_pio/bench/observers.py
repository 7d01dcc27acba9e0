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
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, MatrixGain, Multiplexer

from ..design import (ObserverGainGrid, discretize_observer, extended_model, luenberger_gain_lqr,
                      pi_observer_gain)
from ..design.discrete import zoh
from ..design.riccati import clear_gain_memo
from ..design.reference_models import linear_spring_chain
from ..simulation import SimulatorSettings, run_simulation
from ..systems.observers import LuenbergerObserver, PIObserver
from . import Target, timed


def spring_chain_model():
    """The 20-state benchmark plant (:func:`~drake_pio.design.reference_models.linear_spring_chain`):
    force input on mass 6, unknown force on the last mass, position of the first measured."""
    return linear_spring_chain(10, known_input_masses=(5,), unknown_input_masses=(-1,),
                               measured_masses=(0,))


class _PythonPassThrough(LeafSystem):
    """``y`` copied by a Python output (no check): the cost of any Python system on the path
    of ``y``, the floor of a guard written in Python."""

    def __init__(self, size):
        super().__init__()
        y = self.DeclareVectorInputPort("y", size)
        self.DeclareVectorOutputPort("y_out", size, lambda c, o: o.SetFromVector(y.Eval(c)),
                                     prerequisites_of_calc={y.ticket()})


def _symbolic_guard(size):
    """The hold guard ``y_g = y`` where finite, else ``ŷ``, in C++: a ``SymbolicVectorSystem``
    testing ``abs(y) < inf`` (also false for NaN), with the constant state a stateless one
    needs (:func:`~drake_pio.systems.native._static_svs`).  Input ``[y; ŷ]``.  It cannot raise
    on a non-finite ``u``, so it is the floor of a C++ guard, not a realisation of the policy."""
    from pydrake.symbolic import MakeVectorContinuousVariable, if_then_else
    from pydrake.symbolic import abs as symbolic_abs

    from ..systems.native import _static_svs
    y = MakeVectorContinuousVariable(size, "y")
    y_hat = MakeVectorContinuousVariable(size, "y_hat")
    return _static_svs(list(y) + list(y_hat),
                       [if_then_else(symbolic_abs(y[i]) < np.inf, y[i], y_hat[i])
                        for i in range(size)])


#: How ``y`` reaches the hand-built observer in each floor variant of the closed loops.
_Y_PATHS = {"hand-built": "direct", "hand-built/python y": "python",
            "hand-built/C++ guard y": "symbolic", "hand-built/in a Diagram": "direct"}


def _hand_built_observer(builder, F, G, C_e, n, p, period, y_path="direct", nested=False):
    """The observer ``z' = F z + G [u; y]`` (ZOH-discretised when ``period > 0``) built by hand
    from Drake primitives, ``x_hat`` its first ``n`` states: the reference of the closed loops.

    ``y_path``: ``"direct"``, ``"python"`` (through a :class:`_PythonPassThrough`, the floor of
    a Python guard) or ``"symbolic"`` (through :func:`_symbolic_guard`, the floor of a C++
    one).  ``nested``: the primitives inside a sub-``Diagram``, as the library's observers are
    built (the cost of being one block).  Returns the ``u`` and ``y`` inputs and ``x_hat``."""
    nz, nu = F.shape[0], G.shape[1]
    m = nu - p
    if period > 0:
        F, G = zoh(F, G, period)
    b = DiagramBuilder() if nested else builder
    core = b.AddSystem(LinearSystem(F, G, np.vstack([np.eye(nz), C_e]), np.zeros((nz + m, nu)),
                                    time_period=period))
    mux = b.AddSystem(Multiplexer([p, m]))
    b.Connect(mux.get_output_port(0), core.get_input_port())
    x_hat = b.AddSystem(MatrixGain(np.eye(nz + m)[:n]))
    b.Connect(core.get_output_port(), x_hat.get_input_port())
    y_in = mux.get_input_port(1)
    if y_path == "python":
        passing = b.AddSystem(_PythonPassThrough(m))
        b.Connect(passing.get_output_port(), y_in)
        y_in = passing.get_input_port()
    elif y_path == "symbolic":
        guard = b.AddSystem(_symbolic_guard(m))
        stack = b.AddSystem(Multiplexer([m, m]))
        y_hat = b.AddSystem(MatrixGain(np.eye(nz + m)[nz:]))
        b.Connect(core.get_output_port(), y_hat.get_input_port())
        b.Connect(y_hat.get_output_port(), stack.get_input_port(1))
        b.Connect(stack.get_output_port(0), guard.get_input_port())
        b.Connect(guard.get_output_port(), y_in)
        y_in = stack.get_input_port(0)
    ports = mux.get_input_port(0), y_in, x_hat.get_output_port()
    if not nested:
        return ports
    for port, name in zip(ports[:2], ("u", "y")):
        b.ExportInput(port, name)
    b.ExportOutput(ports[2], "x_hat")
    block = builder.AddSystem(b.Build())
    return block.get_input_port(0), block.get_input_port(1), block.get_output_port(0)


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
    if variant in _Y_PATHS:
        C_e = model.C_e if observer == "PIObserver" else C
        u_in, y_in, x_hat = _hand_built_observer(b, F, G, C_e, n, B.shape[1], period,
                                                 _Y_PATHS[variant],
                                                 nested=variant == "hand-built/in a Diagram")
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
#: default construction (drake/hold) is the one users get; its target is 1.2x.  The three
#: "hand-built/..." variants are its floors: y through a Python pass-through (any guard written
#: in Python), y through the C++ guard of :func:`_symbolic_guard`, and the hand-built observer
#: inside a sub-Diagram (the cost of being one block with named ports).
_VARIANTS = {"PIObserver": (("drake/hold", 1.2), ("drake/trust", None), ("python/trust", None),
                            ("hand-built/python y", None), ("hand-built/C++ guard y", None),
                            ("hand-built/in a Diagram", None)),
             "LuenbergerObserver": (("drake/hold", 1.2),)}

#: Row labels of the floor variants.
_FLOOR_LABELS = {
    "hand-built/python y": "hand-built LinearSystem, y through a Python pass-through (floor of a "
                           "Python guard)",
    "hand-built/C++ guard y": "hand-built LinearSystem, y through a C++ SymbolicVectorSystem "
                              "guard (floor of a C++ guard)",
    "hand-built/in a Diagram": "hand-built LinearSystem inside a sub-Diagram (floor of a block)"}


def closed_loop_rows(quick: bool = False) -> list[dict]:
    repeats = 2 if quick else 5
    rows = []
    settings = SimulatorSettings(duration=0.2 if quick else 1.0, config=SimulatorConfig(
        integration_scheme="radau3", accuracy=1e-6, max_step_size=1e-3))
    for period in (0.0, 1e-3):
        label = "continuous" if period == 0 else "discrete 1 ms"
        for observer, variants in _VARIANTS.items():
            # interleaved repeats, the minimum of each: the run least disturbed by other
            # processes, the same for every variant (docs/decisions/benchmarks.md)
            names = ("hand-built",) + tuple(v for v, _ in variants)
            diagrams = {v: _closed_loop(v, period, observer=observer) for v in names}
            samples = {v: [] for v in names}
            for _ in range(repeats):
                for v in names:
                    samples[v].append(timed(lambda: run_simulation(diagrams[v], settings), 1))
            times = {v: min(samples[v]) for v in names}
            ref = times["hand-built"]
            for variant, bound in variants:
                impl, policy = variant.split("/")
                default = " (default)" if variant == "drake/hold" else ""
                what = (f"{observer} {impl}, policy {policy}{default}" if impl != "hand-built" else
                        _FLOOR_LABELS[variant])
                rows.append(dict(
                    name=f"closed loop {label}: {what}",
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
        per = drake_per_sample(PIObserver(A, B, C, N, L, time_period=T, implementation=impl,
                                          measurement_policy=policy), u, y, samples, T, 3)
        rows.append(dict(name=f"discrete PIObserver per sample ({impl}, policy {policy}), 21 states",
                         value=per * 1e6, unit="us / sample", reference=ref * 1e6,
                         ratio=per / ref, target="informative (numpy loop)"))
    return rows


def drake_per_sample(observer, u, y, samples: int, period: float, repeats: int) -> float:
    """Seconds per sample of a discrete observer stepped by Drake's ``Simulator`` on constant
    ``u``, ``y`` (the minimum over ``repeats`` runs of ``samples`` samples)."""
    b = DiagramBuilder()
    obs = b.AddSystem(observer)
    b.Connect(b.AddSystem(ConstantVectorSource(u)).get_output_port(),
              obs.get_observed_system_input_input_port())
    b.Connect(b.AddSystem(ConstantVectorSource(y)).get_output_port(),
              obs.get_observed_system_output_input_port())
    diagram = b.Build()

    def run():
        sim = Simulator(diagram)
        sim.Initialize()
        sim.AdvanceTo(samples * period - period / 2)
    return timed(run, repeats) / samples


def gain_grid_rows(quick: bool = False) -> list[dict]:
    A, B, C, N = spring_chain_model()
    qs = np.logspace(0, 30, 31)
    def solve():
        clear_gain_memo()          # time the 31 solves, not the memo's hits
        return ObserverGainGrid(A, C, N, qs)

    t = timed(solve, 2 if quick else 5)
    return [dict(name="verified gains for a 31-point q grid 1..1e30, 21-state extended model",
                 value=t, unit="s", reference=None, ratio=None, target=Target("value", "<=", 1.0))]


def guard_per_call_rows(quick: bool = False) -> list[dict]:
    """One evaluation of the default guard's output (:class:`MeasurementGuard`, float, m = 1,
    p = 1) against Drake's C++ ``PassThrough``, inputs from ``Sine`` sources so that each new
    time recomputes it: the per-call cost the continuous closed loop pays at every derivative."""
    from pydrake.systems.primitives import PassThrough, Sine

    from ..systems.observers import MeasurementGuard
    calls, repeats = (2000, 3) if quick else (20000, 7)

    def per_call(system, port_name):
        b = DiagramBuilder()
        s = b.AddSystem(system)
        for i in range(s.num_input_ports()):
            src = b.AddSystem(Sine(1.0, 3.0, 0.1 * i, s.get_input_port(i).size()))
            b.Connect(src.get_output_port(0), s.get_input_port(i))
        b.ExportOutput(s.GetOutputPort(port_name), "out")
        diagram = b.Build()
        ctx, port = diagram.CreateDefaultContext(), diagram.get_output_port(0)

        def run():
            for k in range(calls):
                ctx.SetTime(k * 1e-6)
                port.Eval(ctx)
        return min(timed(run, 1) for _ in range(repeats)) / calls

    ref = per_call(PassThrough(1), "y")
    guard = per_call(MeasurementGuard(1, 1), "guarded_measurement")
    return [dict(name="MeasurementGuard per call (float, m = p = 1: u checked, y guarded)",
                 value=guard * 1e6, unit="us / call", reference=ref * 1e6, ratio=guard / ref,
                 target="informative (C++ PassThrough)")]
