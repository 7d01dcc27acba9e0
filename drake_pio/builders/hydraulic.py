r"""Position loops of the hydraulic differential cylinder (thesis §4.1.3–4.1.5) as Drake diagrams.

Three controllers, each driving the valve through its dead-zone inverse (a controller computes the
opening ``u``; :class:`~drake_pio.systems.hydraulic.ValveInverse` turns it into the voltage
``u_v`` that the valve's dead zone and square law map back to ``u``):

* **P** — ``u = sat(K_p (r - y_m1))``.
* **EFL-PIO** (4.5)–(4.7) — a PI-Observer on the triple integrator ``y''' = v + d~`` (4.5) with the
  measured position (4.6), the state feedback with disturbance rejection
  ``v = -K (ζ̂ - [r, 0, 0]) - d̂`` (4.7) with ``K`` from ``(s + λ)^3``, and the linearizing
  feedback (4.2)–(4.3) evaluated at ``x̂ = [y_m1, ζ̂_2, y_m2, y_m3]`` ("all the states in the
  original coordinates are available from the measurements and ζ̂_2", §4.1.3).
* **EFL-Lue** — the same with a Luenberger observer on the chain (no ``d̂``).

Choices (the thesis is silent):

* The chain observers receive the *applied* ``v`` (after the valve's saturation,
  :class:`~drake_pio.systems.hydraulic.HydraulicLinearizingFeedback`), not the commanded one.
* The Luenberger poles are ``-ω_o`` (triple), ``ω_o`` the geometric mean of the PI-Observer's
  pole magnitudes at the same ``q`` — the same bandwidth, no disturbance state.

:func:`make_hydraulic_diagram` wires one closed loop of a Table 4.2 case
(:class:`HydraulicLoopConfig`: plant, noise, reference, one controller at one gain) into a Diagram.

B1's generic :func:`~drake_pio.builders.efl.add_efl_controller` is not used: the cylinder's
``g(x)`` depends on ``sgn u`` (two linearizations) and the valve saturates, which the generic
builder does not model; the parts (derivation, compiled evaluation, chain gains) are B1's.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, Saturation
from pydrake.systems.analysis import SimulatorConfig

from .._validation import as_real, as_vector, reject_unknown
from ..design import pi_observer_gain
from ..design.placement import (chain_feedback_gain, chain_observer_gain, integrator_chain,
                                matched_luenberger_poles)
from ..signals import add_piecewise_constant, add_sine, add_sum
from ..simulation import (SharedLogger, SimulatorSettings, add_measurement_noise,
                          simulator_config_fields)
from ..systems.hydraulic import (EndStopParameters, FrictionParameters, HydraulicCylinder,
                                 HydraulicCylinderParameters, HydraulicLinearizingFeedback, PassiveCylinder,
                                 PassiveCylinderDynamics, PassiveCylinderParameters, ProportionalValve, ValveInverse,
                                 cylinder_feedback_linearizations)
from ..systems.hydraulic.native import (HydraulicCylinderNative, _native_linearizing_feedback,
                                        _native_static_map)
from .base import BuiltDiagram

__all__ = ["HydraulicPlantParts", "HydraulicControllerParts", "CONTROLLERS", "add_hydraulic_plant",
           "measurement_noise_std", "add_p_controller", "add_hydraulic_efl_controller",
           "chain_observer_design", "TABLE_4_2", "HydraulicLoopConfig", "add_hydraulic_metrics",
           "make_hydraulic_diagram", "ENERGY_SIGNALS", "energy_signal_port"]

CONTROLLERS = ("p", "efl_lue", "efl_pio")
EXTRA_CONTROLLERS = ("p_voltage",)
"""``p_voltage``: a P law on the valve voltage without the dead-zone inverse (``u_v = K_p e``), as a
test-rig P controller is usually wired; not one of the thesis's three, offered for comparison."""


@dataclass
class HydraulicPlantParts:
    """What :func:`add_hydraulic_plant` added.

    Attributes
    ----------
    plant : HydraulicCylinderNative (``native=True``, default) or HydraulicCylinder
    valve : the ProportionalValve's map in C++ (``native=True``) or ProportionalValve
    valve_voltage : InputPort — the valve's voltage input (connect a controller's voltage here).
    measured_output : OutputPort (3) — ``[x1, p_A, p_B]`` with the measurement noise.
    state : OutputPort (4) — the true state (SI).
    valve_opening : OutputPort (1) — the opening ``u`` the plant receives.
    """

    plant: object
    valve: object
    valve_voltage: object
    measured_output: object
    state: object
    valve_opening: object


@dataclass
class HydraulicControllerParts:
    """What a controller builder added (``None`` where the controller has no such part).

    Attributes
    ----------
    control : OutputPort (1) — the commanded opening ``u`` in ``[-1, 1]``.
    valve_voltage : OutputPort (1) — ``u_v`` from the dead-zone inverse; connect to the valve.
    linearized_input, applied_linearized_input : OutputPort (1) or None — ``v`` of (4.7), and the
        ``v`` the saturated valve realises.
    chain_estimate : OutputPort (3) or None — ``ζ̂ = [ŷ, ŷ', ŷ'']``.
    disturbance_estimate : OutputPort (1) or None — ``d~̂`` (EFL-PIO only).
    observer, feedback : systems or None
    state_feedback_gain : (1, 3) array or None — ``K`` of (4.7); P: ``[[K_p]]``.
    observer_gain : array or None
    """

    control: object
    valve_voltage: object
    linearized_input: object = None
    applied_linearized_input: object = None
    chain_estimate: object = None
    disturbance_estimate: object = None
    observer: object = None
    feedback: object = None
    state_feedback_gain: np.ndarray | None = None
    observer_gain: np.ndarray | None = None


def measurement_noise_std(level: float, parameters: HydraulicCylinderParameters) -> np.ndarray:
    """Noise std of ``[x1, p_A, p_B]`` for a Table 4.2 level ("about ±2 %" -> ``level = 0.02``).

    Read as a band of ``±level`` of full scale (``H`` for the position, ``p_0`` for the
    pressures) holding 2σ of Gaussian noise: ``σ = level · full scale / 2``.
    """
    level = as_real("noise level", level, low=0.0, high=1.0)
    return 0.5 * level * np.array([parameters.stroke, parameters.supply_pressure, parameters.supply_pressure])


def add_hydraulic_plant(builder: DiagramBuilder, parameters: HydraulicCylinderParameters | None = None, *,
                        friction=None, passive_cylinder=None, end_stops=EndStopParameters(),
                        added_mass: float = 0.0, noise_std=(0.0, 0.0, 0.0), noise_period: float = 1e-3,
                        passive_dynamics: PassiveCylinderDynamics | None = None, load_force=None,
                        name: str = "cylinder", native: bool = True, **kwargs) -> HydraulicPlantParts:
    """Add valve + cylinder (+ measurement noise); see :class:`HydraulicPlantParts`.

    ``native=True`` (default) adds the C++ realisations of the same equations
    (:class:`~drake_pio.systems.hydraulic.native.HydraulicCylinderNative` and the valve's map),
    ``False`` the Python :class:`~drake_pio.systems.hydraulic.HydraulicCylinder` and
    :class:`~drake_pio.systems.hydraulic.ProportionalValve` with their own non-finite checks
    (docs/decisions/hydraulic-speed.md).

    ``passive_cylinder`` is the algebraic ``f_syn`` inside the plant; ``passive_dynamics`` adds a
    :class:`~drake_pio.systems.hydraulic.PassiveCylinder` with its own states on the plant's
    ``external_force`` input instead (give at most one of them).  ``load_force`` (an OutputPort
    of size 1, N) is an external load on the piston, added to ``f_d`` through the same input
    (e.g. a sine, :class:`HydraulicLoopConfig` ``load_amplitude``).
    """
    reject_unknown("add_hydraulic_plant", kwargs)
    p = (parameters or HydraulicCylinderParameters()).validate()
    if passive_cylinder is not None and passive_dynamics is not None:
        raise ValueError(f"{name}: give passive_cylinder (algebraic f_syn) or passive_dynamics, not both")
    if load_force is not None and (not hasattr(load_force, "size") or load_force.size() != 1):
        raise ValueError(f"{name}: load_force must be an OutputPort of size 1 (N), got "
                         f"{getattr(load_force, 'size', lambda: type(load_force).__name__)()}")
    external = []
    plant = builder.AddSystem((HydraulicCylinderNative if native else HydraulicCylinder)(
        p, friction, passive_cylinder, end_stops, added_mass,
        passive_dynamics is not None or load_force is not None))
    plant.set_name(name)
    if passive_dynamics is not None:
        passive = builder.AddSystem(PassiveCylinder(passive_dynamics))
        passive.set_name(f"{name}_passive_cylinder")
        builder.Connect(plant.get_state_output_port(), passive.get_cart_state_input_port())
        external.append(passive.get_force_output_port())
    if load_force is not None:
        external.append(load_force)
    if external:
        builder.Connect(add_sum(builder, external, f"{name}_external_force"), plant.get_external_force_input_port())
    valve = builder.AddSystem(_native_static_map(ProportionalValve(p)) if native else ProportionalValve(p))
    valve.set_name(f"{name}_valve")
    builder.Connect(valve.get_output_port(0), plant.get_valve_opening_input_port())
    std = as_vector(f"{name} noise_std", noise_std, 3, meaning="[x1 m, p_A Pa, p_B Pa]")
    y = add_measurement_noise(builder, plant.get_measured_output_port(), std, noise_period,
                              name=f"{name}_measurement_noise")
    return HydraulicPlantParts(plant=plant, valve=valve, valve_voltage=valve.get_input_port(0),
                               measured_output=y, state=plant.get_state_output_port(),
                               valve_opening=valve.get_output_port(0))


def _valve_inverse(builder, u_port, p, name, native=True):
    inv = builder.AddSystem(_native_static_map(ValveInverse(p)) if native else ValveInverse(p))
    inv.set_name(f"{name}_valve_inverse")
    builder.Connect(u_port, inv.get_input_port(0))
    return inv.get_output_port(0)


def add_p_controller(builder: DiagramBuilder, measured_output, reference, gain: float,
                     parameters: HydraulicCylinderParameters | None = None, *, invert_valve: bool = True,
                     name: str = "p_controller", native: bool = True) -> HydraulicControllerParts:
    """``u = sat_[-1,1](K_p (r - y_m1))`` and its dead-zone inverse (``K_p`` in 1/m).

    ``invert_valve=False``: ``u_v = sat(K_p (r - y_m1))`` directly on the voltage (``K_p`` in V/m,
    saturated where the valve saturates, ``|u_v| = dz + sqrt(x_v,max)``), no dead-zone inverse.
    ``native``: the dead-zone inverse in C++ (default) or the Python :class:`ValveInverse`.
    """
    p = (parameters or HydraulicCylinderParameters()).validate()
    kp = as_real(f"{name} gain", gain, low=0.0, low_open=True)
    if measured_output.size() != 3 or reference.size() != 1:
        raise ValueError(f"{name}: measured_output must have 3 entries and reference 1, got "
                         f"{measured_output.size()} and {reference.size()}")
    mux = builder.AddNamedSystem(f"{name}_inputs", Multiplexer([1, 3]))
    builder.Connect(reference, mux.get_input_port(0))
    builder.Connect(measured_output, mux.get_input_port(1))
    law = builder.AddNamedSystem(f"{name}_law", MatrixGain(np.array([[kp, -kp, 0.0, 0.0]])))
    limit = 1.0 if invert_valve else max(p.valve_dead_zone_positive, -p.valve_dead_zone_negative) \
        + float(np.sqrt(p.valve_max_opening))
    sat = builder.AddNamedSystem(f"{name}_saturation", Saturation([-limit], [limit]))
    builder.Connect(mux.get_output_port(0), law.get_input_port())
    builder.Connect(law.get_output_port(), sat.get_input_port())
    u = sat.get_output_port()
    if not invert_valve:
        return HydraulicControllerParts(control=u, valve_voltage=u, state_feedback_gain=np.array([[kp]]))
    return HydraulicControllerParts(control=u, valve_voltage=_valve_inverse(builder, u, p, name, native),
                                    state_feedback_gain=np.array([[kp]]))


def chain_observer_design(observer: str, q: float):
    """Gains of the chain observers at design weight ``q``: ``(L, poles)``.

    ``"pio"``: the PI-Observer (2.21)–(2.24) of the extended triple chain (4.6) (``Q = diag(I_3, q)``).
    ``"luenberger"``: the 3-chain with poles ``-ω_o`` (triple), ``ω_o`` the geometric mean of the
    PI-Observer's pole magnitudes at the same ``q``: the ``"real"`` shape of
    :func:`~drake_pio.design.placement.matched_luenberger_poles`
    (docs/decisions/luenberger-baseline.md).  Designed once per ``(observer, q)`` (copies are
    returned; docs/decisions/hydraulic-speed.md).
    """
    L, poles = _chain_observer_design(observer, float(q))
    return L.copy(), poles.copy()


@functools.lru_cache(maxsize=32)
def _chain_observer_design(observer: str, q: float):
    A, _, C, N = integrator_chain(3)
    gain = pi_observer_gain(A, C, N, q)
    if observer == "pio":
        return gain.L, np.asarray(gain.observer_poles)
    if observer == "luenberger":
        poles = matched_luenberger_poles(gain, 3, shape="real")
        return chain_observer_gain(poles), poles
    raise ValueError(f"observer must be 'pio' or 'luenberger', got {observer!r}")


def add_hydraulic_efl_controller(builder: DiagramBuilder, measured_output, reference,
                                 parameters: HydraulicCylinderParameters | None = None, *,
                                 controller_pole: float, observer: str = "pio", observer_q: float = 1e14,
                                 initial_position: float = 0.0, efl_branches=None,
                                 disturbance_rejection: bool = True,
                                 name: str | None = None, native: bool = True,
                                 **kwargs) -> HydraulicControllerParts:
    """EFL-PIO (``observer="pio"``) or EFL-Lue (``"luenberger"``) position control, (4.5)–(4.7).

    Parameters
    ----------
    measured_output : OutputPort (3)
        ``[x1, p_A, p_B]`` (noisy).
    reference : OutputPort (1)
        Position reference ``ς_1ref`` (m).
    controller_pole : float
        ``λ > 0``: ``K`` places ``A - B K`` at ``(s + λ)^3`` (1/s).
    observer_q : float
        PI-Observer weight ``q``; the Luenberger bandwidth is derived from it
        (:func:`chain_observer_design`).
    initial_position : float
        Initial estimate ``ζ̂(0) = [x1(0), 0, 0]`` (``d̂(0) = 0``).
    efl_branches : optional
        Pre-computed :func:`~drake_pio.systems.hydraulic.cylinder_feedback_linearizations`.
    disturbance_rejection : bool
        EFL-PIO: keep the ``-d̂`` term of (4.7) (True).  False removes only that term; the
        PI-Observer, its ``d̂`` output and ``K`` are unchanged.  Ignored by EFL-Lue (no ``d̂``).
    native : bool
        The linearizing feedback and the dead-zone inverse as C++ systems and the chain observer
        with ``measurement_policy="trust"`` (default), or the Python
        :class:`HydraulicLinearizingFeedback` (which also refuses a singular decoupling),
        :class:`ValveInverse` and the observer's measurement guard ("hold"): a non-finite
        measurement then stops the run as a non-finite state (docs/decisions/hydraulic-speed.md).
    """
    reject_unknown("add_hydraulic_efl_controller", kwargs)
    p = (parameters or HydraulicCylinderParameters()).validate()
    lam = as_real("controller_pole", controller_pole, low=0.0, low_open=True)
    q = as_real("observer_q", observer_q, low=1.0, high=1e30)
    name = name or ("efl_pio" if observer == "pio" else "efl_lue")
    if measured_output.size() != 3 or reference.size() != 1:
        raise ValueError(f"{name}: measured_output must have 3 entries and reference 1, got "
                         f"{measured_output.size()} and {reference.size()}")
    from ..systems.observers import LuenbergerObserver, PIObserver
    A, B, C, N = integrator_chain(3)
    K = chain_feedback_gain([-lam] * 3)
    L, _ = chain_observer_design(observer, q)
    x0 = float(initial_position)
    # native: measurement_policy "trust" — y is the loop's own measurement (finite noise), u the
    # feedback's v_applied, and run_simulation checks the state after every step
    # (docs/decisions/hydraulic-speed.md); the Python loop keeps the guard.
    policy = "trust" if native else "hold"
    if observer == "pio":
        obs = builder.AddSystem(PIObserver(A, B, C, N, L, initial_estimate=[x0, 0.0, 0.0, 0.0],
                                           measurement_policy=policy, name=f"{name}_observer"))
    else:
        obs = builder.AddSystem(LuenbergerObserver(A, B, C, L, initial_estimate=[x0, 0.0, 0.0],
                                                   measurement_policy=policy, name=f"{name}_observer"))
    pick_y = builder.AddNamedSystem(f"{name}_measured_position", MatrixGain(np.array([[1.0, 0.0, 0.0]])))
    builder.Connect(measured_output, pick_y.get_input_port())
    builder.Connect(pick_y.get_output_port(), obs.get_observed_system_output_input_port())
    zeta = obs.get_estimated_state_output_port()
    d_hat = obs.get_estimated_disturbance_output_port() if observer == "pio" else None

    # (4.7): v = -K (ζ̂ - [r, 0, 0]) - d̂   (without disturbance rejection: v = -K (ζ̂ - [r, 0, 0]))
    reject = d_hat is not None and bool(disturbance_rejection)
    sizes = [3, 1] + ([1] if reject else [])
    v_in = builder.AddNamedSystem(f"{name}_feedback_inputs", Multiplexer(sizes))
    builder.Connect(zeta, v_in.get_input_port(0))
    builder.Connect(reference, v_in.get_input_port(1))
    row = [-K[0, 0], -K[0, 1], -K[0, 2], K[0, 0]] + ([-1.0] if reject else [])
    if reject:
        builder.Connect(d_hat, v_in.get_input_port(2))
    law = builder.AddNamedSystem(f"{name}_state_feedback", MatrixGain(np.array([row])))
    builder.Connect(v_in.get_output_port(0), law.get_input_port())
    v = law.get_output_port()

    # x̂ = [y_m1, ζ̂_2, p_A, p_B]
    x_in = builder.AddNamedSystem(f"{name}_state_estimate_inputs", Multiplexer([3, 3]))
    builder.Connect(measured_output, x_in.get_input_port(0))
    builder.Connect(zeta, x_in.get_input_port(1))
    M = np.zeros((4, 6))
    M[0, 0], M[1, 4], M[2, 1], M[3, 2] = 1.0, 1.0, 1.0, 1.0
    x_hat = builder.AddNamedSystem(f"{name}_state_estimate", MatrixGain(M))
    builder.Connect(x_in.get_output_port(0), x_hat.get_input_port())

    branches = efl_branches if efl_branches is not None else cylinder_feedback_linearizations(p)
    fb_name = f"{name}_linearizing_feedback"
    fb = builder.AddSystem(_native_linearizing_feedback(p, branches, name=fb_name) if native
                           else HydraulicLinearizingFeedback(p, branches, name=fb_name))
    builder.Connect(x_hat.get_output_port(), fb.GetInputPort("plant_state"))
    builder.Connect(v, fb.GetInputPort("linearized_input"))
    v_applied = fb.GetOutputPort("applied_linearized_input")
    builder.Connect(v_applied, obs.get_observed_system_input_input_port())
    u = fb.GetOutputPort("control")
    return HydraulicControllerParts(
        control=u, valve_voltage=_valve_inverse(builder, u, p, name, native), linearized_input=v,
        applied_linearized_input=v_applied, chain_estimate=zeta,
        disturbance_estimate=d_hat, observer=obs, feedback=fb, state_feedback_gain=K, observer_gain=L)


# --------------------------------------------------------------------------------------------
# One closed loop of Table 4.2 as a diagram
# --------------------------------------------------------------------------------------------

PASSIVE_CYLINDER_MODELS = ("algebraic", "dynamic")

ENERGY_SIGNALS = ("opening", "flow", "velocity")
"""The signal ``w`` whose ``∫w² dt`` is the energy component of ``P_K`` (3.32) (``energy_signal``):
the valve opening ``u`` (s; the thesis's), the valve flow into chamber A ``Q_A`` (m⁶/s) or the
piston velocity ``ẋ_1`` (m²/s) (docs/decisions/hydraulic-variants.md)."""

TABLE_4_2 = {  # case: (Δm kg, f_syn acting, measurement error level)
    1: (0.0, False, 0.0), 2: (150.0, False, 0.0),
    3: (0.0, True, 0.0), 4: (150.0, True, 0.0),
    5: (0.0, True, 0.02), 6: (150.0, True, 0.02),
    7: (0.0, True, 0.05), 8: (150.0, True, 0.05),
}


@dataclass
class HydraulicLoopConfig:
    """One position loop of the cylinder (§4.1.5): the plant of a Table 4.2 case and one controller.

    ``controller`` and ``gain`` select the loop (``K_p`` in 1/m for ``"p"``, V/m for
    ``"p_voltage"``, the triple pole ``λ`` in 1/s for ``"efl_lue"`` / ``"efl_pio"``); a case
    that runs gain families replaces them per loop (docs/decisions/hydraulic-loops.md).

    ``plant_parameter_factors`` maps fields of :class:`HydraulicCylinderParameters` (Table 4.1)
    to factors applied to the *plant's* copy only, the controllers keeping ``parameters``:
    ``{"flow_coefficient": 1.1}`` is a real valve 10 % stronger than the model of (4.3).
    ``passive_cylinder_model = "dynamic"`` makes ``f_syn`` (when acting) a passive cylinder with its
    own states (``passive_cylinder_dynamics``) instead of the algebraic ``passive_cylinder`` law.
    ``disturbance_rejection = False`` removes only the ``-d̂`` of (4.7) from EFL-PIO (the observer
    and its ``d̂`` stay).  ``cavitation_pressure`` (Pa, absolute) is the floor below which a run
    is reported invalid, with the time it was first crossed (docs/decisions/hydraulic-loops.md,
    "Cavitation").  ``energy_signal`` (:data:`ENERGY_SIGNALS`) selects the ``w`` of the energy
    ``∫w² dt`` of ``P_K``; ``load_amplitude`` / ``load_frequency`` add a load
    ``F sin(2π f t)`` (N) to ``f_d`` (docs/decisions/hydraulic-variants.md).
    """

    case: int = 1                              # Table 4.2 row (1..8), for labels
    added_mass: float = 0.0                    # Δm, kg (0 or 150)
    passive_cylinder_acting: bool = False      # f_syn != 0
    noise_level: float = 0.0                   # "about ±level" of full scale (0, 0.02, 0.05)
    noise_period: float = 1e-3                 # s, hold period of the noise samples
    noise_weights: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0])  # per channel [x1, p_A, p_B]
    controller: str = "efl_pio"                # one of CONTROLLERS + EXTRA_CONTROLLERS
    gain: float = 4.0                          # K_p (1/m; p_voltage: V/m) or λ (1/s)
    observer_q: float = 1e10                   # PI-Observer q (2.21): poles ≈ 17.8 rad/s; Lue the same
    disturbance_rejection: bool = True         # EFL-PIO: keep the -d̂ term of (4.7) (False: only it goes)
    plant_parameter_factors: dict[str, float] = field(default_factory=dict)  # plant-only errors, see below
    cavitation_pressure: float = 0.0           # Pa absolute; a chamber below it marks the loop invalid
    energy_signal: str = "opening"             # ∫w² of P_K: "opening" (u), "flow" (Q_A) or "velocity" (ẋ_1)
    load_amplitude: float = 0.0                # N, a sine load F sin(2π f t) on the piston (added to f_d)
    load_frequency: float = 0.0                # Hz, its frequency f
    initial_position: float = 0.1              # m, at rest
    reference_times: list[float] = field(default_factory=lambda: [0.0, 0.5, 4.0])   # s
    reference_values: list[float] = field(default_factory=lambda: [0.1, 0.2, 0.15])  # m
    log_period: float = 5e-3                   # s
    parameters: HydraulicCylinderParameters = field(default_factory=HydraulicCylinderParameters)
    friction: FrictionParameters = field(default_factory=FrictionParameters)
    passive_cylinder: PassiveCylinderParameters = field(default_factory=PassiveCylinderParameters)
    passive_cylinder_model: str = "algebraic"  # f_syn: "algebraic" (passive_cylinder) or "dynamic"
    passive_cylinder_dynamics: PassiveCylinderDynamics = field(default_factory=PassiveCylinderDynamics)
    end_stops: EndStopParameters = field(default_factory=EndStopParameters)
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(
        duration=8.0, seed=1, wall_clock_limit=180.0,
        config=SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-5, max_step_size=1e-3,
                               use_error_control=False)))

    @classmethod
    def of_table(cls, case: int, **overrides):
        """The configuration of Table 4.2's row ``case`` (1..8)."""
        if case not in TABLE_4_2:
            raise ValueError(f"Table 4.2 has cases 1..8, got {case!r}")
        dm_, fsyn, level = TABLE_4_2[case]
        return dataclasses.replace(cls(case=case, added_mass=dm_, passive_cylinder_acting=fsyn,
                                       noise_level=level), **overrides)

    def validate(self):
        name = type(self).__name__
        if self.controller not in CONTROLLERS + EXTRA_CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS + EXTRA_CONTROLLERS}, got {self.controller!r}")
        if len(self.reference_times) != len(self.reference_values) or not self.reference_times:
            raise ValueError(f"{name}: reference_times and reference_values must have the same, "
                             f"non-zero length, got {len(self.reference_times)} and {len(self.reference_values)}")
        for r in self.reference_values:
            if not 0.0 <= r <= self.parameters.stroke:
                raise ValueError(f"{name}.reference_values: {r!r} m is outside the stroke "
                                 f"[0, {self.parameters.stroke:g}] m")
        known = {f.name for f in dataclasses.fields(HydraulicCylinderParameters)}
        for key, factor in self.plant_parameter_factors.items():
            if key not in known:
                raise ValueError(f"{name}.plant_parameter_factors: {key!r} is not a field of "
                                 f"HydraulicCylinderParameters (one of {sorted(known)})")
            as_real(f"{name}.plant_parameter_factors[{key!r}]", factor, low=0.0, low_open=True)
        as_real(f"{name}.cavitation_pressure", self.cavitation_pressure)
        if self.energy_signal not in ENERGY_SIGNALS:
            raise ValueError(f"{name}.energy_signal must be one of {ENERGY_SIGNALS}, got {self.energy_signal!r}")
        as_real(f"{name}.load_amplitude", self.load_amplitude)
        as_real(f"{name}.load_frequency", self.load_frequency, low=0.0)
        if self.passive_cylinder_model not in PASSIVE_CYLINDER_MODELS:
            raise ValueError(f"{name}.passive_cylinder_model must be one of {PASSIVE_CYLINDER_MODELS}, "
                             f"got {self.passive_cylinder_model!r}")
        self.passive_cylinder_dynamics.validate()
        if not isinstance(self.disturbance_rejection, bool):
            raise TypeError(f"{name}.disturbance_rejection must be a bool, got "
                            f"{type(self.disturbance_rejection).__name__}")
        if len(self.noise_weights) != 3 or any(not (w >= 0.0) for w in self.noise_weights):
            raise ValueError(f"{name}.noise_weights must be 3 factors >= 0 ([x1, p_A, p_B]), "
                             f"got {self.noise_weights!r}")
        self.parameters.validate()
        self.plant_parameters().validate()
        return self

    def plant_parameters(self) -> HydraulicCylinderParameters:
        """The plant's Table 4.1 parameters: ``parameters`` with ``plant_parameter_factors`` applied."""
        p = self.parameters
        return dataclasses.replace(p, **{k: getattr(p, k) * float(f)
                                         for k, f in self.plant_parameter_factors.items()})


def _to_plain(config: HydraulicLoopConfig) -> dict:
    """The config as plain data (picklable, JSON-able: the sweep's cases), Drake's
    ``SimulatorConfig`` as the dict of its fields."""
    d = dataclasses.asdict(config)
    d["simulator"]["config"] = simulator_config_fields(config.simulator.config)
    return d


def _from_plain(d: dict, cls: type = HydraulicLoopConfig):
    """Inverse of :func:`_to_plain` for ``cls`` (a :class:`HydraulicLoopConfig` or a subclass)."""
    d = dict(d)
    d["parameters"] = HydraulicCylinderParameters(**d["parameters"])
    d["friction"] = FrictionParameters(**d["friction"])
    d["passive_cylinder"] = PassiveCylinderParameters(**d["passive_cylinder"])
    d["passive_cylinder_dynamics"] = PassiveCylinderDynamics(**d["passive_cylinder_dynamics"])
    d["end_stops"] = EndStopParameters(**d["end_stops"])
    sim = dict(d["simulator"])
    if isinstance(sim.get("config"), dict):
        sim["config"] = SimulatorConfig(**sim["config"])
    d["simulator"] = SimulatorSettings(**sim)
    return cls(**d)


def energy_signal_port(plant: HydraulicPlantParts, energy_signal: str = "opening"):
    """``(port, matrix)`` whose ``M w`` is the signal ``energy_signal`` of :data:`ENERGY_SIGNALS`:
    the valve opening ``u``, the flow ``Q_A`` (first entry of the plant's ``valve_flows``) or the
    velocity ``x_2`` (second entry of ``state``)."""
    if energy_signal == "opening":
        return plant.valve_opening, None
    if energy_signal == "flow":
        return plant.plant.get_valve_flows_output_port(), [[1.0, 0.0]]
    if energy_signal == "velocity":
        return plant.state, [[0.0, 1.0, 0.0, 0.0]]
    raise ValueError(f"energy_signal must be one of {ENERGY_SIGNALS}, got {energy_signal!r}")


def add_hydraulic_metrics(builder: DiagramBuilder, plant: HydraulicPlantParts, reference, *,
                          energy_signal: str = "opening") -> dict:
    r"""The criterion (3.32) and the pressure extrema of one loop as parts of its diagram.

    ``"int_u2"``: ``∫u² dt`` of the valve opening (s); ``"int_e2"``: ``∫(r - x_1)² dt`` with the
    true position (m²·s) (:func:`~drake_pio.builders.metrics.add_square_integral`);
    ``"pressure_extrema"``: ``[p_A, p_B]`` after every integrator step
    (:func:`~drake_pio.builders.metrics.add_step_extrema`).  With ``energy_signal`` ``"flow"`` or
    ``"velocity"`` also ``"int_energy"``: ``∫Q_A² dt`` (m⁶/s) or ``∫ẋ_1² dt`` (m²/s), the energy
    component of ``P_K`` in that variant (docs/decisions/hydraulic-variants.md).
    """
    from .metrics import add_square_integral, add_step_extrema
    int_u2 = add_square_integral(builder, plant.valve_opening, "int_u2")
    int_e2 = add_square_integral(builder, [reference, plant.state], "int_e2",
                                 matrix=[[1.0, -1.0, 0.0, 0.0, 0.0]])
    pick = builder.AddNamedSystem("chamber_pressures", MatrixGain(np.eye(4)[2:]))
    builder.Connect(plant.state, pick.get_input_port())
    out = {"int_u2": int_u2, "int_e2": int_e2,
           "pressure_extrema": add_step_extrema(builder, pick.get_output_port(), "pressure_steps")}
    if energy_signal != "opening":
        port, matrix = energy_signal_port(plant, energy_signal)
        out["int_energy"] = add_square_integral(builder, port, "int_energy", matrix=matrix)
    return out


def make_hydraulic_diagram(config: HydraulicLoopConfig, *, efl_branches=None, native: bool = True) -> BuiltDiagram:
    """One closed loop of ``config``: its ``controller`` at its ``gain`` on the case's plant.

    Parameters
    ----------
    config : HydraulicLoopConfig
    efl_branches : optional
        Pre-computed :func:`~drake_pio.systems.hydraulic.cylinder_feedback_linearizations` of
        ``config.parameters`` (derived when omitted; EFL controllers only).
    native : bool
        Plant, valve, dead-zone inverse and linearizing feedback as C++ systems (default; the
        same numbers to rounding, about 3× faster) or as the Python systems
        (docs/decisions/hydraulic-speed.md).

    Returns
    -------
    BuiltDiagram
        ``loggers``: ``"state"``, ``"u"`` (valve opening), ``"reference"``, ``"measured"``,
        ``"int_u2"``, ``"int_e2"`` (the integrals' outputs), with ``energy_signal`` other than
        ``"opening"`` ``"energy_signal"`` (``Q_A`` or ``ẋ_1``) and ``"int_energy"``, and,
        with EFL-PIO, ``"d_hat"``; ``parts``: ``"plant"``, ``"valve"``, the exact metrics of
        :func:`add_hydraulic_metrics` (``"int_u2"``, ``"int_e2"``, ``"pressure_extrema"``,
        ``"int_energy"``) and,
        with an EFL controller, ``"observer"`` and ``"feedback"``.

    Raises
    ------
    TypeError, ValueError
        Bad configuration (before anything is built).
    """
    if not isinstance(config, HydraulicLoopConfig):
        raise TypeError(f"make_hydraulic_diagram: config must be a HydraulicLoopConfig, "
                        f"got {type(config).__name__}")
    c = config.validate()
    controller, gain = c.controller, c.gain
    p = c.parameters
    b = DiagramBuilder()
    parts = add_hydraulic_plant(
        b, c.plant_parameters(), friction=c.friction,
        passive_cylinder=c.passive_cylinder if c.passive_cylinder_acting and c.passive_cylinder_model == "algebraic"
        else None,
        passive_dynamics=c.passive_cylinder_dynamics if c.passive_cylinder_acting and c.passive_cylinder_model == "dynamic"
        else None,
        end_stops=c.end_stops, added_mass=c.added_mass,
        noise_std=measurement_noise_std(c.noise_level, p) * np.asarray(c.noise_weights, dtype=float),
        noise_period=c.noise_period, native=native,
        load_force=add_sine(b, c.load_amplitude, c.load_frequency, name="sine_load") if c.load_amplitude else None)
    ref = add_piecewise_constant(b, c.reference_times, c.reference_values, name="position_reference")
    if controller in ("p", "p_voltage"):
        ctrl = add_p_controller(b, parts.measured_output, ref, gain, p, invert_valve=controller == "p",
                                name="p_controller" if controller == "p" else "p_voltage_controller",
                                native=native)
    else:
        ctrl = add_hydraulic_efl_controller(
            b, parts.measured_output, ref, p, controller_pole=gain,
            observer="pio" if controller == "efl_pio" else "luenberger", observer_q=c.observer_q,
            initial_position=c.initial_position, efl_branches=efl_branches,
            disturbance_rejection=c.disturbance_rejection, name=controller, native=native)
    b.Connect(ctrl.valve_voltage, parts.valve_voltage)
    metrics = add_hydraulic_metrics(b, parts, ref, energy_signal=c.energy_signal)
    log = SharedLogger(b, c.log_period)
    loggers = {"state": log.add(parts.state, "state"),
               "u": log.add(parts.valve_opening, "u"),
               "reference": log.add(ref, "reference"),
               "measured": log.add(parts.measured_output, "measured"),
               "int_u2": log.add(metrics["int_u2"].output_port, "int_u2"),
               "int_e2": log.add(metrics["int_e2"].output_port, "int_e2")}
    if "int_energy" in metrics:
        port, matrix = energy_signal_port(parts, c.energy_signal)
        pick = b.AddNamedSystem("energy_signal", MatrixGain(np.asarray(matrix, dtype=float)))
        b.Connect(port, pick.get_input_port())
        loggers["energy_signal"] = log.add(pick.get_output_port(), "energy_signal")
        loggers["int_energy"] = log.add(metrics["int_energy"].output_port, "int_energy")
    if ctrl.disturbance_estimate is not None:
        loggers["d_hat"] = log.add(ctrl.disturbance_estimate, "d_hat")
    log.finish()
    diagram = b.Build()
    diagram.set_name(f"hydraulic_case_{c.case}_{controller}")
    systems = {"plant": parts.plant, "valve": parts.valve, **metrics}
    systems.update({k: v for k, v in (("observer", ctrl.observer), ("feedback", ctrl.feedback)) if v is not None})
    return BuiltDiagram(diagram=diagram, config=c, loggers=loggers, parts=systems)
