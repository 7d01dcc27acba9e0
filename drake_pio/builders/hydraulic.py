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

B1's generic :func:`~drake_pio.builders.efl.add_efl_controller` is not used: the cylinder's
``g(x)`` depends on ``sgn u`` (two linearizations) and the valve saturates, which the generic
builder does not model; the parts (derivation, compiled evaluation, chain gains) are B1's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain, Multiplexer, Saturation

from .._validation import as_real, as_vector, reject_unknown
from ..design import pi_observer_gain
from ..efl.derivation import chain_feedback_gain, chain_observer_gain, integrator_chain
from ..simulation import add_measurement_noise
from ..systems.hydraulic import (EndStopParameters, HydraulicCylinder, HydraulicCylinderParameters,
                                 HydraulicLinearizingFeedback, ProportionalValve, ValveInverse,
                                 cylinder_feedback_linearizations)

__all__ = ["HydraulicPlantParts", "HydraulicControllerParts", "CONTROLLERS", "add_hydraulic_plant",
           "measurement_noise_std", "add_p_controller", "add_hydraulic_efl_controller",
           "chain_observer_design"]

CONTROLLERS = ("p", "efl_lue", "efl_pio")
EXTRA_CONTROLLERS = ("p_voltage",)
"""``p_voltage``: a P law on the valve voltage without the dead-zone inverse (``u_v = K_p e``), as a
test-rig P controller is usually wired; not one of the thesis's three, offered for comparison."""


@dataclass
class HydraulicPlantParts:
    """What :func:`add_hydraulic_plant` added.

    Attributes
    ----------
    plant : HydraulicCylinder
    valve : ProportionalValve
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
                        name: str = "cylinder", **kwargs) -> HydraulicPlantParts:
    """Add valve + cylinder (+ measurement noise); see :class:`HydraulicPlantParts`."""
    reject_unknown("add_hydraulic_plant", kwargs)
    p = (parameters or HydraulicCylinderParameters()).validate()
    plant = builder.AddSystem(HydraulicCylinder(p, friction, passive_cylinder, end_stops, added_mass))
    plant.set_name(name)
    valve = builder.AddSystem(ProportionalValve(p))
    valve.set_name(f"{name}_valve")
    builder.Connect(valve.get_valve_opening_output_port(), plant.get_valve_opening_input_port())
    std = as_vector(f"{name} noise_std", noise_std, 3, meaning="[x1 m, p_A Pa, p_B Pa]")
    y = add_measurement_noise(builder, plant.get_measured_output_port(), std, noise_period,
                              name=f"{name}_measurement_noise")
    return HydraulicPlantParts(plant=plant, valve=valve, valve_voltage=valve.get_valve_voltage_input_port(),
                               measured_output=y, state=plant.get_state_output_port(),
                               valve_opening=valve.get_valve_opening_output_port())


def _valve_inverse(builder, u_port, p, name):
    inv = builder.AddSystem(ValveInverse(p))
    inv.set_name(f"{name}_valve_inverse")
    builder.Connect(u_port, inv.get_valve_opening_command_input_port())
    return inv.get_valve_voltage_output_port()


def add_p_controller(builder: DiagramBuilder, measured_output, reference, gain: float,
                     parameters: HydraulicCylinderParameters | None = None, *, invert_valve: bool = True,
                     name: str = "p_controller") -> HydraulicControllerParts:
    """``u = sat_[-1,1](K_p (r - y_m1))`` and its dead-zone inverse (``K_p`` in 1/m).

    ``invert_valve=False``: ``u_v = sat(K_p (r - y_m1))`` directly on the voltage (``K_p`` in V/m,
    saturated where the valve saturates, ``|u_v| = dz + sqrt(x_v,max)``), no dead-zone inverse.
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
    return HydraulicControllerParts(control=u, valve_voltage=_valve_inverse(builder, u, p, name),
                                    state_feedback_gain=np.array([[kp]]))


def chain_observer_design(observer: str, q: float):
    """Gains of the chain observers at design weight ``q``: ``(L, poles)``.

    ``"pio"``: the PI-Observer (2.21)–(2.24) of the extended triple chain (4.6) (``Q = diag(I_3, q)``).
    ``"luenberger"``: the 3-chain with poles ``-ω_o`` (triple), ``ω_o`` the geometric mean of the
    PI-Observer's pole magnitudes at the same ``q`` (:func:`~drake_pio.efl.derivation.chain_observer_gain`).
    """
    A, _, C, N = integrator_chain(3)
    gain = pi_observer_gain(A, C, N, q)
    if observer == "pio":
        return gain.L, np.asarray(gain.observer_poles)
    if observer == "luenberger":
        w = float(np.exp(np.mean(np.log(np.abs(gain.observer_poles)))))
        poles = [-w, -w, -w]
        return chain_observer_gain(poles), np.array(poles)
    raise ValueError(f"observer must be 'pio' or 'luenberger', got {observer!r}")


def add_hydraulic_efl_controller(builder: DiagramBuilder, measured_output, reference,
                                 parameters: HydraulicCylinderParameters | None = None, *,
                                 controller_pole: float, observer: str = "pio", observer_q: float = 1e14,
                                 initial_position: float = 0.0, efl_branches=None,
                                 name: str | None = None, **kwargs) -> HydraulicControllerParts:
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
    if observer == "pio":
        obs = builder.AddSystem(PIObserver(A, B, C, N, L, initial_estimate=[x0, 0.0, 0.0, 0.0],
                                           name=f"{name}_observer"))
    else:
        obs = builder.AddSystem(LuenbergerObserver(A, B, C, L, initial_estimate=[x0, 0.0, 0.0],
                                                   name=f"{name}_observer"))
    pick_y = builder.AddNamedSystem(f"{name}_measured_position", MatrixGain(np.array([[1.0, 0.0, 0.0]])))
    builder.Connect(measured_output, pick_y.get_input_port())
    builder.Connect(pick_y.get_output_port(), obs.GetInputPort("observed_system_output"))
    zeta = obs.GetOutputPort("estimated_state")
    d_hat = obs.GetOutputPort("estimated_disturbance") if observer == "pio" else None

    # (4.7): v = -K (ζ̂ - [r, 0, 0]) - d̂
    sizes = [3, 1] + ([1] if d_hat is not None else [])
    v_in = builder.AddNamedSystem(f"{name}_feedback_inputs", Multiplexer(sizes))
    builder.Connect(zeta, v_in.get_input_port(0))
    builder.Connect(reference, v_in.get_input_port(1))
    row = [-K[0, 0], -K[0, 1], -K[0, 2], K[0, 0]] + ([-1.0] if d_hat is not None else [])
    if d_hat is not None:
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

    fb = builder.AddSystem(HydraulicLinearizingFeedback(
        p, efl_branches if efl_branches is not None else cylinder_feedback_linearizations(p),
        name=f"{name}_linearizing_feedback"))
    builder.Connect(x_hat.get_output_port(), fb.get_plant_state_input_port())
    builder.Connect(v, fb.get_linearized_input_input_port())
    builder.Connect(fb.get_applied_linearized_input_output_port(), obs.GetInputPort("observed_system_input"))
    u = fb.get_control_output_port()
    return HydraulicControllerParts(
        control=u, valve_voltage=_valve_inverse(builder, u, p, name), linearized_input=v,
        applied_linearized_input=fb.get_applied_linearized_input_output_port(), chain_estimate=zeta,
        disturbance_estimate=d_hat, observer=obs, feedback=fb, state_feedback_gain=K, observer_gain=L)
