"""Observers on a user's own Drake plant: the plants of the examples and one comparison loop.

:func:`make_observer_comparison_diagram` wires a Drake plant with a known input ``u``, a
constant unknown input ``d`` (matched: added to ``u``; or fed to another input port) and a
measurement ``y = C · output``, and feeds the same ``u`` and ``y`` to any number of observers,
logging the true state, the true ``d`` and every estimate.  The examples
(``examples/own_plant_*.py``), the tests and :mod:`drake_pio.bench.own_plant` share it.

The plants: Drake's ``PendulumPlant`` and ``AcrobotPlant``, a cart-pole ``MultibodyPlant``
parsed from :data:`CART_POLE_URDF`, and a Duffing oscillator as a ``SymbolicVectorSystem``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain

from .._validation import as_matrix, as_vector
from ..signals import add_piecewise_constant, add_sine, add_sum
from ..simulation import SharedLogger, log_arrays
from .base import BuiltDiagram

#: A cart (1 kg, rail x) carrying a pole (point mass 0.5 kg at 0.6 m, revolute θ about y, θ = 0
#: hanging down); the cart force is actuated.  Drake's cart-pole example, in one string.
CART_POLE_URDF = """<?xml version="1.0"?>
<robot name="cart_pole">
  <link name="world"/>
  <link name="cart">
    <inertial><mass value="1.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="pole">
    <inertial><origin xyz="0 0 -0.6"/><mass value="0.5"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="world"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit lower="-100" upper="100" effort="1000" velocity="1000"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="cart"/><child link="pole"/><axis xyz="0 1 0"/>
  </joint>
  <transmission type="SimpleTransmission" name="cart_force">
    <actuator name="force"/><joint name="x"/><mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
"""


def cart_pole_plant():
    """The continuous ``MultibodyPlant`` of :data:`CART_POLE_URDF` (state ``[x, θ, ẋ, θ̇]``)."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModelsFromString(CART_POLE_URDF, "urdf")
    plant.Finalize()
    plant.set_name("cart_pole")
    return plant


def duffing_plant():
    """A Duffing oscillator ``x0' = x1``, ``x1' = -x0 - x0³ - 0.2 x1 + u`` as a C++
    ``SymbolicVectorSystem`` whose output is its state."""
    from pydrake.symbolic import Variable
    from pydrake.systems.primitives import SymbolicVectorSystem
    x = [Variable("x0"), Variable("x1")]
    u = Variable("u")
    sys = SymbolicVectorSystem(state=x, input=[u], output=x,
                               dynamics=[x[1], -x[0] - x[0] ** 3 - 0.2 * x[1] + u])
    sys.set_name("duffing")
    return sys


def _pendulum():
    from pydrake.examples import PendulumPlant
    p = PendulumPlant()
    p.set_name("pendulum")
    return p


def _acrobot():
    from pydrake.examples import AcrobotPlant
    p = AcrobotPlant()
    p.set_name("acrobot")
    return p


@dataclass(frozen=True)
class OwnPlantCase:
    """One plant of the examples with its observation problem.

    Attributes
    ----------
    name : str
    make_plant : callable () -> System
    C : ndarray
        ``y = C · output``.
    disturbance : ndarray
        The constant unknown input, in the units of the port it enters (N·m, N).
    initial_state : ndarray
        The plant's state at t = 0 (rad, m, rad/s, m/s).
    input_port, disturbance_port, output_port : str or None
        As in :func:`~drake_pio.systems.from_system.pi_observer_from_system`.
    known_input_amplitude, known_input_frequency : float
        ``u = a sin(2π f t)`` on every known-input channel (input units; Hz).
    disturbance_onset : float
        Time the unknown input steps on, s.
    state_weight : float
        ``Q_x = state_weight · I`` of the design (2.22).  The acrobot needs 1e4: with
        ``Q_x = I`` its slowest observer mode stays at −0.55 ± 2.2j rad/s for every q
        (q buys speed on the disturbance channel only); with 1e4 it is −1.0 rad/s.
    duration, transient : float
        Simulated time and the transient excluded from the error, s.
    """

    name: str
    make_plant: Callable
    C: np.ndarray
    disturbance: np.ndarray
    initial_state: np.ndarray
    input_port: str | None = None
    disturbance_port: str | None = None
    output_port: str | None = None
    known_input_amplitude: float = 0.2
    known_input_frequency: float = 0.2
    disturbance_onset: float = 0.0
    state_weight: float = 1.0
    duration: float = 10.0
    transient: float = 3.0


#: The plants of the examples: a 1 rad pendulum swing with an unknown 0.3 N·m torque; the
#: acrobot with an unknown 0.2 N·m elbow torque (θ1, θ2 measured); the URDF cart-pole with an
#: unknown constant generalized force [0.1 N, 0.05 N·m] (x, θ measured); the Duffing oscillator.
CASES = {
    "pendulum": OwnPlantCase("pendulum", _pendulum, C=np.array([[1.0, 0.0]]),
                             disturbance=np.array([0.3]), initial_state=np.array([1.0, 0.0])),
    "acrobot": OwnPlantCase("acrobot", _acrobot, C=np.eye(2, 4), disturbance=np.array([0.2]),
                            initial_state=np.array([1.0, 0.5, 0.0, 0.0]), state_weight=1e4,
                            duration=20.0, transient=15.0),
    "cart_pole": OwnPlantCase("cart_pole", cart_pole_plant, C=np.eye(2, 4),
                              disturbance=np.array([0.1, 0.05]),
                              initial_state=np.array([0.0, 1.0, 0.0, 0.0]),
                              input_port="actuation",
                              disturbance_port="applied_generalized_force", output_port="state",
                              known_input_amplitude=1.0),
    "duffing": OwnPlantCase("duffing", duffing_plant, C=np.array([[1.0, 0.0]]),
                            disturbance=np.array([0.5]), initial_state=np.array([1.0, 0.0])),
}


@dataclass
class ObserverComparison(BuiltDiagram):
    """:class:`BuiltDiagram` of :func:`make_observer_comparison_diagram`.

    Attributes
    ----------
    n : int
        Plant states.
    case : OwnPlantCase
    observers : dict[str, System]
        The observers by label.
    """

    n: int = 0
    case: OwnPlantCase | None = None
    observers: dict = field(default_factory=dict)

    def set_initial_conditions(self, root_context) -> None:
        """The plant's :attr:`OwnPlantCase.initial_state`; the observers start at zero."""
        plant = self.parts["plant"]
        plant.GetMyMutableContextFromRoot(root_context).SetContinuousState(
            self.case.initial_state)

    def errors(self, root_context, t_from: float) -> dict:
        """``{label: {"d": max|d̂ − d|, "rms_d": rms(d̂ − d), "x": max|x̂ − x| per state}}``
        over ``t >= t_from`` (the transient excluded); ``"d"`` is None for a state observer."""
        t, x = log_arrays(self.loggers["state"], root_context)
        _, d = log_arrays(self.loggers["disturbance"], root_context)
        keep = t >= t_from
        out = {}
        for label in self.observers:
            _, z = log_arrays(self.loggers[f"{label}_estimate"], root_context)
            ex = np.abs(z[keep, :self.n] - x[keep]).max(axis=0)
            row = {"x": ex, "d": None, "rms_d": None}
            if z.shape[1] > self.n:
                ed = z[keep, self.n:] - d[keep]
                row["d"] = float(np.abs(ed).max())
                row["rms_d"] = float(np.sqrt(np.mean(ed ** 2)))
            out[label] = row
        return out


def _estimate_port(observer):
    """The port holding ``[x̂; d̂]`` (or ``x̂``): a drake_pio observer's state and disturbance
    estimates stacked, or output 0 of Drake's ``LuenbergerObserver``."""
    if hasattr(observer, "get_estimated_disturbance_output_port"):
        return None
    return observer.get_output_port(0)


def make_observer_comparison_diagram(case: OwnPlantCase, observers: dict,
                                     log_period: float = 1e-2) -> ObserverComparison:
    """The plant of ``case`` with its known and unknown inputs, and every observer on it.

    Parameters
    ----------
    case : OwnPlantCase
        Its output port must be the plant's full state (it is logged as the truth).
    observers : dict[str, callable]
        ``label -> factory(plant, plant_context) -> observer``; the observer has Drake's port
        names (``observed_system_input``/``observed_system_output`` inputs) — a drake_pio
        observer, or Drake's ``LuenbergerObserver`` on a model with input ``u`` and output ``y``.
        ``plant_context`` is the design point: the plant's default state with ``u = 0``.  A
        factory may return ``(observer, *objects)``: the objects are kept alive with the
        diagram (the model and context a Drake ``LuenbergerObserver`` only references).
    log_period : float
        Logging period, s.

    Returns
    -------
    ObserverComparison
        loggers ``"state"``, ``"disturbance"`` and ``"<label>_estimate"`` (``[x̂; d̂]``).
    """
    b = DiagramBuilder()
    plant = b.AddSystem(case.make_plant())
    plant_ctx = plant.CreateDefaultContext()
    n = plant_ctx.num_continuous_states()
    C = as_matrix(f"{case.name} C", case.C)
    d_true = as_vector(f"{case.name} disturbance", case.disturbance)
    from ..systems.from_system import _port
    u_port = _port(plant, case.input_port, "input", default_only=True)
    y_port = _port(plant, case.output_port, "output", default_only=True)
    u_port.FixValue(plant_ctx, np.zeros(u_port.size()))
    u = add_sine(b, case.known_input_amplitude, case.known_input_frequency, name="known_input",
                 size=u_port.size())
    d = add_piecewise_constant(b, [case.disturbance_onset], d_true.reshape(-1, 1),
                               name="unknown_input")
    if case.disturbance_port is None:
        b.Connect(add_sum(b, [u, d], name="plant_input"), u_port)
    else:
        b.Connect(u, u_port)
        b.Connect(d, _port(plant, case.disturbance_port, "input", default_only=False))
    meas = b.AddNamedSystem("measurement", MatrixGain(C))
    b.Connect(y_port, meas.get_input_port(0))
    y = meas.get_output_port(0)
    log = SharedLogger(b, log_period)
    loggers = {"state": log.add(y_port, "state"), "disturbance": log.add(d, "disturbance")}
    systems, keep_alive = {}, []
    for label, factory in observers.items():
        made = factory(plant, plant_ctx)
        obs, keep = (made[0], made[1:]) if isinstance(made, tuple) else (made, ())
        keep_alive.extend(keep)
        obs = b.AddSystem(obs)
        obs.set_name(label)
        b.Connect(y, obs.GetInputPort("observed_system_output"))
        b.Connect(u, obs.GetInputPort("observed_system_input"))
        port = _estimate_port(obs)
        if port is None:
            from pydrake.systems.primitives import Multiplexer
            mux = b.AddNamedSystem(f"{label}_stack", Multiplexer(
                [n, obs.get_estimated_disturbance_output_port().size()]))
            b.Connect(obs.get_estimated_state_output_port(), mux.get_input_port(0))
            b.Connect(obs.get_estimated_disturbance_output_port(), mux.get_input_port(1))
            port = mux.get_output_port(0)
        loggers[f"{label}_estimate"] = log.add(port, f"{label}_estimate")
        systems[label] = obs
    log.finish()
    diagram = b.Build()
    diagram.set_name(f"{case.name}_observers")
    return ObserverComparison(diagram=diagram, config=case, loggers=loggers,
                              parts={"plant": plant, "keep_alive": keep_alive}, n=n, case=case, observers=systems)


def standard_observers(case: OwnPlantCase, q: float = 1e8) -> dict:
    """The observers the examples compare on ``case``, as factories for
    :func:`make_observer_comparison_diagram`, all with ``Q = diag(Q_x, q I)``, ``R = I``:

    ``nonlinear_pio``
        :func:`~drake_pio.systems.from_system.pi_observer_from_system` (the plant's own model);
    ``linearised_pio``
        :class:`~drake_pio.systems.observers.PIObserver` on the linearisation at the design
        point (its d̂ absorbs the linearisation error);
    ``drake_sskf``
        Drake's ``SteadyStateKalmanFilter(system, context, W, V)`` — a C++
        ``LuenbergerObserver`` — on the extended diagram, built by hand as a Drake user would.
    """
    from pydrake.systems.estimators import SteadyStateKalmanFilter

    from ..design.riccati import pi_observer_gain
    from ..systems.from_system import ExtendedPlant, pi_observer_from_system
    from ..systems.observers import PIObserver

    kw = dict(input_port=case.input_port, disturbance_port=case.disturbance_port,
              output_port=case.output_port, C=case.C)

    def nonlinear(plant, ctx):
        return pi_observer_from_system(
            plant, ctx, q=q, Q_x=case.state_weight * np.eye(ctx.num_continuous_states()), **kw)

    def linearised(plant, ctx):
        m = ExtendedPlant(plant, ctx, **kw).linearization()
        gain = pi_observer_gain(m.A, m.C, m.N, q, Q_x=case.state_weight * np.eye(m.n))
        return PIObserver(m.A, m.B, m.C, m.N, gain.L)

    def drake_sskf(plant, ctx):
        ext = ExtendedPlant(plant, ctx, **kw)
        W = np.diag(np.r_[case.state_weight * np.ones(ext.n), q * np.ones(ext.r)])
        return SteadyStateKalmanFilter(ext.diagram, ext.context, W, np.eye(ext.m)), ext

    return {"nonlinear_pio": nonlinear, "linearised_pio": linearised, "drake_sskf": drake_sskf}


def compare_observers(name: str, q: float = 1e8, log_period: float = 1e-2):
    """Simulate ``CASES[name]`` with :func:`standard_observers` (Drake's default simulator).

    Returns
    -------
    (rows, built, context)
        ``rows``: one dict per observer (``observer``, ``max |d̂−d|``, ``rms(d̂−d)``,
        ``max |x̂−x|``) over ``t >= case.transient``; the :class:`ObserverComparison` and the
        simulated root context, for plots.
    """
    from pydrake.systems.analysis import Simulator
    case = CASES[name]
    built = make_observer_comparison_diagram(case, standard_observers(case, q), log_period)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.set_initial_conditions(ctx)
    sim.AdvanceTo(case.duration)
    rows = [{"observer": label, "max |d̂−d|": e["d"], "rms(d̂−d)": e["rms_d"],
             "max |x̂−x|": float(np.max(e["x"]))}
            for label, e in built.errors(ctx, case.transient).items()]
    return rows, built, ctx
