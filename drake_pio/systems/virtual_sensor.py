r"""The PI-Observer virtual position sensor of thesis §4.2, equations (4.8)–(4.10).

The cylinder's position is not measured: a discrete PI-Observer on a simplified linear model
estimates the piston velocity and the external force from the two chamber pressures, the
position is the integral of the estimated velocity, and reset rules correct it at the
attachment points (the end stops), where the pressures say where the piston is.

**Simplified model (4.8).**  States ``x = [v_cyl, p_A, p_B]``, inputs the flows into the
chambers ``u = [Q_A, Q_B]``, measured ``y = [p_A, p_B]`` (scaled by the sensor gain), unknown
input the external force ``f_d``:

.. math::

    \dot x = \underbrace{\begin{bmatrix} 0 & \frac{A_A k_{b2p}}{m} & -\frac{A_B k_{b2p}}{m} \\
             -\frac{A_A E}{V} & 0 & 0 \\ \frac{A_B E}{V} & 0 & 0 \end{bmatrix}}_{A} x
           + \underbrace{\begin{bmatrix} 0 & 0 \\ \frac{E}{V} & 0 \\ 0 & \frac{E}{V}\end{bmatrix}}_{B} u
           + \underbrace{\begin{bmatrix} \frac1m \\ 0 \\ 0 \end{bmatrix}}_{N} f_d,\qquad
    y = \underbrace{c_{coef}\begin{bmatrix} 0 & 1 & 0 \\ 0 & 0 & 1\end{bmatrix}}_{C} x.

Constant mass ``m``, volume ``V`` and bulk modulus ``E`` (the thesis's "average" values; here
those of the full model (4.1) at a chosen position and pressure, :func:`simplified_parameters`).
The observer works in bar: ``p_A, p_B`` and ``E`` in bar, ``k_b2p = 1e5 Pa/bar`` turns the
pressure difference into newtons in the velocity row — that is the printed ``A_e``'s factor.

**PI-Observer (4.9)** on the extended model with the disturbance dynamics ``V = f_design``:

.. math::

    A_e = \begin{bmatrix} A & N \\ 0 & f_{design} \end{bmatrix},\quad
    B_e = \begin{bmatrix} B \\ 0 \end{bmatrix},\quad C_e = [C\ 0],\quad
    \dot z = (A_e - L C_e) z + B_e u + L y,

``z = [v̂, p̂_A, p̂_B, f̂_d]``, ``L`` from the Riccati design (2.21)–(2.22) with
``Q = diag(Q_x, q)``.  **Discrete at 10 ms (4.10)**, the exact zero-order hold of (4.9)
(:func:`drake_pio.design.discretize_observer`): ``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)``.

Sign convention (a decision): the flows are those *into* the chambers, as the full model's
valve law (4.1) returns them (:func:`drake_pio.systems.hydraulic.valve_flows`; ``Q_B < 0``
while extending).  The printed ``B`` carries ``-E/V`` on ``Q_B``, i.e. ``Q_B`` counted *out of*
chamber B; the printed (4.10) (its ``B_ed`` velocity row ``[+, -]``) matches the into-chamber
convention used here (see :func:`compare_with_printed`).

**Valve flows.**  The thesis computes the flows from lookup tables of the valve (Figs. 4.5–4.6);
those tables are not available.  :class:`ValveFlowModel` stands in for them with the full
model's static valve law (dead zone, square law, saturation, orifice flows) evaluated at the
*measured* pressures and the commanded valve voltage — so the observer's flow input is exact
up to the pressure noise, which is more than the thesis's rig had.

This module holds the one implementation of (4.8) (:func:`simplified_cylinder_model`), the
design of the observer (:func:`design_virtual_sensor`), the reset rules
(:class:`ResetRules`, applied in :class:`VirtualPositionSensor`) and the printed (4.10) with a
comparison (:data:`PRINTED_4_10`, :func:`compare_with_printed`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .._validation import as_real, as_vector
from ..design import (DiscreteObserver, ExtendedModel, PIObserverGain, discretize_observer,
                      extended_model, pi_observer_gain, zoh)
from ..errors import DimensionError, NonFiniteError
from .hydraulic import (HydraulicCylinderParameters, _p, bulk_modulus, chamber_volumes,
                        moving_mass, valve_flows, valve_opening)

NUM_OBSERVER_STATES = 4
"""``z = [v̂, p̂_A, p̂_B, f̂_d]`` (m/s, bar, bar, N)."""

PASCAL_PER_BAR = 1e5


# --------------------------------------------------------------------------------------------
# The simplified model (4.8) and the observer design (4.9)-(4.10)
# --------------------------------------------------------------------------------------------

@dataclass
class SimplifiedCylinderParameters:
    """The constant parameters of the simplified model (4.8); build them with :func:`simplified_parameters`.

    Attributes
    ----------
    piston_area, ring_area : float
        ``A_A``, ``A_B``, m² (Table 4.1).
    mass : float
        Average moving mass ``m``, kg.
    bulk_modulus : float
        Average bulk modulus ``E_oil``, Pa.
    volume : float
        Average chamber volume ``V``, m³.
    pressure_unit : float
        ``k_b2p``, Pa per observer pressure unit (1e5: the observer works in bar).
    sensor_gain : float
        ``c_coef``, sensor reading per observer pressure unit (1: the sensors read bar;
        the printed ``L_d`` has unit pressure rows, which needs ``c_coef = 1``).
    """

    piston_area: float = field(metadata={"unit": "m^2", "source": "Table 4.1 A_A"})
    ring_area: float = field(metadata={"unit": "m^2", "source": "Table 4.1 A_B"})
    mass: float = field(metadata={"unit": "kg", "source": "m(x1) of (4.1) at a chosen x1"})
    bulk_modulus: float = field(metadata={"unit": "Pa", "source": "E(p) of (4.1) at a chosen p"})
    volume: float = field(metadata={"unit": "m^3", "source": "(V_A + V_B)/2 of (4.1) at a chosen x1"})
    pressure_unit: float = _p(PASCAL_PER_BAR, "Pa/bar", "k_b2p of (4.9)")
    sensor_gain: float = _p(1.0, "-", "c_coef of (4.8)")

    def validate(self) -> "SimplifiedCylinderParameters":
        for f in fields(self):
            as_real(f"SimplifiedCylinderParameters.{f.name}", getattr(self, f.name), low=0.0,
                    low_open=True)
        return self


def simplified_parameters(cylinder: HydraulicCylinderParameters | None = None, *,
                          position: float | None = None, pressure: float | None = None,
                          pressure_unit: float = PASCAL_PER_BAR,
                          sensor_gain: float = 1.0) -> SimplifiedCylinderParameters:
    """The "average" parameters of (4.8) from the full model (4.1) at one operating point.

    Parameters
    ----------
    cylinder : HydraulicCylinderParameters, optional
        Table 4.1 (default).
    position : float, optional
        Piston position ``x1`` (m) at which ``m(x1)`` and ``V = (V_A + V_B)/2`` are taken;
        default mid-stroke ``H/2``.
    pressure : float, optional
        Pressure (Pa) at which ``E(p)`` is taken; default ``(p_0 + p_t)/2``.
    pressure_unit, sensor_gain : float
        ``k_b2p`` and ``c_coef``.
    """
    c = (cylinder if cylinder is not None else HydraulicCylinderParameters()).validate()
    x1 = c.stroke / 2 if position is None else as_real("simplified_parameters position", position,
                                                       low=0.0, high=c.stroke)
    p = 0.5 * (c.supply_pressure + c.tank_pressure) if pressure is None else as_real(
        "simplified_parameters pressure", pressure, low=0.0, low_open=True, high=c.max_pressure)
    va, vb = chamber_volumes(x1, c)
    return SimplifiedCylinderParameters(
        piston_area=c.piston_area, ring_area=c.ring_area, mass=float(moving_mass(x1, c)),
        bulk_modulus=float(bulk_modulus(float(p), c)), volume=float(0.5 * (va + vb)),
        pressure_unit=pressure_unit, sensor_gain=sensor_gain).validate()


def simplified_cylinder_model(parameters: SimplifiedCylinderParameters):
    """The matrices ``A, B, C, N`` of (4.8) in observer units (m/s, bar, N; flows in m³/s).

    Returns
    -------
    A : (3, 3), B : (3, 2), C : (2, 3), N : (3, 1) ndarrays
    """
    p = parameters.validate()
    k, m, V = p.pressure_unit, p.mass, p.volume
    e = p.bulk_modulus / k                      # bulk modulus in observer pressure units
    AA, AB = p.piston_area, p.ring_area
    A = np.array([[0.0, AA * k / m, -AB * k / m],
                  [-AA * e / V, 0.0, 0.0],
                  [AB * e / V, 0.0, 0.0]])
    B = np.array([[0.0, 0.0], [e / V, 0.0], [0.0, e / V]])
    C = p.sensor_gain * np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    N = np.array([[1.0 / m], [0.0], [0.0]])
    return A, B, C, N


@dataclass
class VirtualSensorDesign:
    """Design choices of the virtual sensor's PI-Observer (4.9)–(4.10).

    Attributes
    ----------
    q : float
        Weight of the unknown force in ``Q = diag(Q_x, q)`` (2.22), in ``[1, 1e30]``.
    state_weights : list of float
        ``diag(Q_x)`` for ``[v, p_A, p_B]`` (units (m/s)², bar², bar²); ``R = I`` (bar²).
    f_design : float
        Disturbance dynamics ``f_d' = f_design f_d`` of the extended model, 1/s (the thesis's
        design parameter; its value is not printed).  ``-1`` forgets a stale force in ~1 s.
    period : float
        Sampling period ``T``, s (thesis: 10 ms).
    model_position : float
        ``x1`` (m) at which the average mass and volume of (4.8) are taken (mid-stroke).
    model_pressure : float
        Pressure (Pa) at which the average bulk modulus is taken (``(p_0 + p_t)/2``).

    The defaults give a near-deadbeat observer, as the printed (4.10) is: all four poles of
    (4.9) faster than 4000 rad/s, ``ρ(A_d) < 1e-12`` at 10 ms.  Its velocity is then the
    least-squares solution of the two flow balances at the held pressures (compressibility is
    not used).  Measured on ``diagrams/virtual_sensor.yaml``: virtual-position error 1.18 mm
    RMS; a moderate design (``Q_x = diag(1, 1e4, 1e4)``, ``q = 1e12``, poles 100–580 rad/s,
    ``ρ(A_d) = 0.37``) gave 2.65 mm RMS (2.69 mm with sensor noise against 1.21 mm).
    """

    q: float = 1e18
    state_weights: list[float] = field(default_factory=lambda: [1.0, 1e8, 1e8])
    f_design: float = -1.0
    period: float = 0.01
    model_position: float = 0.25
    model_pressure: float = 4.25e6

    def validate(self) -> "VirtualSensorDesign":
        as_real("VirtualSensorDesign.q", self.q, low=1.0, high=1e30)
        w = as_vector("VirtualSensorDesign.state_weights", self.state_weights, 3, meaning="[v, p_A, p_B]")
        if np.any(w < 0):
            raise ValueError(f"VirtualSensorDesign.state_weights must be >= 0, got {w.tolist()}")
        as_real("VirtualSensorDesign.f_design", self.f_design)
        as_real("VirtualSensorDesign.period", self.period, low=0.0, low_open=True)
        as_real("VirtualSensorDesign.model_position", self.model_position, low=0.0)
        as_real("VirtualSensorDesign.model_pressure", self.model_pressure, low=0.0, low_open=True)
        return self


@dataclass(frozen=True)
class VirtualSensorObserver:
    """The designed observer of the virtual sensor.

    Attributes
    ----------
    parameters : SimplifiedCylinderParameters
    design : VirtualSensorDesign
    model : ExtendedModel
        ``A_e, B_e, C_e`` of (4.9) (observer units).
    gain : PIObserverGain
        The continuous gain ``L``.
    discrete : DiscreteObserver
        ``A_d, B_d, L_d`` of (4.10), the exact ZOH of (4.9) at ``design.period``.
    prediction : tuple of ndarray
        ``(Φ, Γ)``, the ZOH of the extended model alone (no correction), used for samples whose
        pressures are rejected as non-finite.
    """

    parameters: SimplifiedCylinderParameters
    design: VirtualSensorDesign
    model: ExtendedModel
    gain: PIObserverGain
    discrete: DiscreteObserver
    prediction: tuple


def design_virtual_sensor(parameters: SimplifiedCylinderParameters | None = None,
                          design: VirtualSensorDesign | None = None) -> VirtualSensorObserver:
    """Design the PI-Observer (4.9) on (4.8) and discretise it exactly (4.10).

    Parameters
    ----------
    parameters : SimplifiedCylinderParameters, optional
        Default: :func:`simplified_parameters` of Table 4.1 at ``design.model_position`` and
        ``design.model_pressure``.
    design : VirtualSensorDesign, optional

    Raises
    ------
    ValueError, TypeError
        Bad design or parameter values (named).
    ObservabilityError, RiccatiError
        From the gain design (2.11), (2.21).
    """
    design = (design if design is not None else VirtualSensorDesign()).validate()
    if parameters is None:
        parameters = simplified_parameters(position=design.model_position, pressure=design.model_pressure)
    parameters.validate()
    A, B, C, N = simplified_cylinder_model(parameters)
    V = np.array([[float(design.f_design)]])
    model = extended_model(A, B, C, N, V)
    gain = pi_observer_gain(A, C, N, design.q, V=V, Q_x=np.diag(np.asarray(design.state_weights, float)))
    disc = discretize_observer(model, gain.L, design.period)
    prediction = zoh(model.A_e, model.B_e, design.period)
    return VirtualSensorObserver(parameters=parameters, design=design, model=model, gain=gain,
                                 discrete=disc, prediction=prediction)


# --------------------------------------------------------------------------------------------
# The printed (4.10) and a comparison
# --------------------------------------------------------------------------------------------

PRINTED_4_10 = {
    "A_ed": np.array([[-3.9809e-15, -6.4115e-21, 8.0812e-21, -9.4023e-22],
                      [1.0767e-14, 1.7341e-20, -2.1857e-20, 2.5430e-21],
                      [-1.3571e-14, -2.1857e-20, 2.7549e-20, -3.2053e-21],
                      [1.2939e-08, 2.4742e-14, -3.1186e-14, 2.4278e-15]]),
    "B_ed": np.array([[1.0162e3, -1.2809e3],
                      [4.3665e3, 3.4644e3],
                      [3.4644e3, 2.7486e3],
                      [-1.4362e0, -1.1466e0]]),
    "L_d": np.array([[5.2088e-17, 1.4441e-17],
                     [1.0000e0, -3.9050e-17],
                     [1.7757e-16, 1.0000e0],
                     [1.9007e-3, -2.3956e-3]]),
}
"""The matrices of (4.10) as printed in the thesis (T = 10 ms)."""


def deadbeat_flow_map_areas(B_d_velocity_row) -> np.ndarray:
    r"""The chamber areas implied by the velocity row of ``B_d`` of a near-deadbeat observer.

    When ``A_d ≈ 0`` the observer's velocity is the least-squares solution of the two flow
    balances ``Q_A = A_A v``, ``Q_B = -A_B v`` (the held pressures say ``p' = 0``):
    ``v = (A_A Q_A - A_B Q_B)/(A_A² + A_B²)``, so the row ``b = [b_A, b_B]`` gives
    ``A_A = b_A / |b|²`` and ``A_B = -b_B / |b|²``.
    """
    b = as_vector("B_d velocity row", B_d_velocity_row, 2)
    s = float(b @ b)
    return np.array([b[0] / s, -b[1] / s])


def compare_with_printed(observer: VirtualSensorObserver) -> list[dict]:
    """Rows comparing our (4.10) with the printed one (labels first, then printed / ours).

    Reported, not asserted: the printed values come from the rig's model, whose parameters
    are not all printed.
    """
    d = observer.discrete
    P = PRINTED_4_10
    p = observer.parameters
    ours_areas = deadbeat_flow_map_areas(d.B_d[0])
    printed_areas = deadbeat_flow_map_areas(P["B_ed"][0])
    rows = [
        {"quantity": "max |A_d| (near-deadbeat)", "printed": float(np.abs(P["A_ed"]).max()),
         "ours": float(np.abs(d.A_d).max())},
        {"quantity": "spectral radius of A_d", "printed": float(np.abs(np.linalg.eigvals(P["A_ed"])).max()),
         "ours": d.spectral_radius},
        {"quantity": "max |L_d[p rows] - I| (pressure rows = identity)",
         "printed": float(np.abs(P["L_d"][1:3] - np.eye(2)).max()),
         "ours": float(np.abs(d.L_d[1:3] * p.sensor_gain - np.eye(2)).max())},
        {"quantity": "max |L_d[v row]| (velocity from flows only)", "printed": float(np.abs(P["L_d"][0]).max()),
         "ours": float(np.abs(d.L_d[0]).max())},
        {"quantity": "B_d[v, Q_A] (m/s per m^3/s)", "printed": float(P["B_ed"][0, 0]), "ours": float(d.B_d[0, 0])},
        {"quantity": "B_d[v, Q_B] (m/s per m^3/s)", "printed": float(P["B_ed"][0, 1]), "ours": float(d.B_d[0, 1])},
        {"quantity": "A_A implied by B_d[v] (m^2)", "printed": float(printed_areas[0]), "ours": float(ours_areas[0])},
        {"quantity": "A_B implied by B_d[v] (m^2)", "printed": float(printed_areas[1]), "ours": float(ours_areas[1])},
        {"quantity": "A_A/A_B implied by B_d[v]", "printed": float(printed_areas[0] / printed_areas[1]),
         "ours": float(ours_areas[0] / ours_areas[1])},
        {"quantity": "A_A/A_B implied by L_d[f] (-L_d[f,A]/L_d[f,B])",
         "printed": float(-P["L_d"][3, 0] / P["L_d"][3, 1]), "ours": float(-d.L_d[3, 0] / d.L_d[3, 1])},
        {"quantity": "L_d[f, p_A] (N per pressure unit)", "printed": float(P["L_d"][3, 0]), "ours": float(d.L_d[3, 0])},
        {"quantity": "L_d[f, p_B] (N per pressure unit)", "printed": float(P["L_d"][3, 1]), "ours": float(d.L_d[3, 1])},
        {"quantity": "B_d[f, Q_A]", "printed": float(P["B_ed"][3, 0]), "ours": float(d.B_d[3, 0])},
        {"quantity": "B_d[f, Q_B]", "printed": float(P["B_ed"][3, 1]), "ours": float(d.B_d[3, 1])},
        {"quantity": "B_d[p_A, Q_A]", "printed": float(P["B_ed"][1, 0]), "ours": float(d.B_d[1, 0])},
        {"quantity": "B_d[p_A, Q_B]", "printed": float(P["B_ed"][1, 1]), "ours": float(d.B_d[1, 1])},
        {"quantity": "B_d[p_B, Q_B]", "printed": float(P["B_ed"][2, 1]), "ours": float(d.B_d[2, 1])},
    ]
    return rows


# --------------------------------------------------------------------------------------------
# Reset rules (§4.2.2) and the sensor system
# --------------------------------------------------------------------------------------------

@dataclass
class ResetRules:
    """The printed reset rules of §4.2.2 ("Correction of the calculated position").

    With the measured pressures ``p_A(k), p_B(k)`` (Pa), the valve command ``u(k)`` and the
    virtual position ``z_0``:

    1. position: ``z_0 := far_position`` when ``p_A >= 0.7 p_0`` and ``p_B <= 1.5 p_T``;
       ``z_0 := near_position`` when ``p_B >= 0.7 p_0`` and ``p_A <= 1.5 p_T``;
    2. velocity: ``v̂ := 0`` when ``z_0 >= 0.495`` and ``u >= 0``, or ``z_0 <= 0`` and ``u <= 0``;
    3. force: ``f̂ := -1250 N`` when ``z_0 >= 0.495`` or ``z_0 <= 0.05``, or ``p_A >= 0.7 p_0``
       or ``p_B >= 0.7 p_0``.

    Attributes
    ----------
    supply_pressure, tank_pressure : float
        ``p_0``, ``p_T`` (Pa, Table 4.1).
    far_position, near_position : float
        The attachment points, m (0.5, 0).
    high_pressure_fraction : float
        0.7 (of ``p_0``).
    low_pressure_factor : float
        1.5 (times ``p_T``).
    velocity_far_threshold, velocity_near_threshold : float
        0.495 m and 0 m.
    force_value : float
        -1250 N.
    force_far_threshold, force_near_threshold : float
        0.495 m and 0.05 m.
    enabled : bool
        False switches every rule off (pure integration of the estimated velocity).
    clamp_position : bool
        Not in the thesis (default off): clip ``z_0`` to ``[near_position, far_position]``.
    persistence_samples : int
        Not in the thesis (default 1 = the printed rule, immediate): rule 1 fires only after
        its pressure condition has held for this many consecutive samples.  A valve that
        reverses quickly (e.g. a P loop on a noisy position) makes pressure peaks that meet
        the printed condition in mid-stroke for a single sample.
    """

    supply_pressure: float = _p(8e6, "Pa", "Table 4.1 p_0")
    tank_pressure: float = _p(5e5, "Pa", "Table 4.1 p_t")
    far_position: float = _p(0.5, "m", "§4.2.2 far attachment point (= H)")
    near_position: float = _p(0.0, "m", "§4.2.2 near attachment point")
    high_pressure_fraction: float = _p(0.7, "-", "§4.2.2 70 % p_0")
    low_pressure_factor: float = _p(1.5, "-", "§4.2.2 150 % p_T")
    velocity_far_threshold: float = _p(0.495, "m", "§4.2.2")
    velocity_near_threshold: float = _p(0.0, "m", "§4.2.2")
    force_value: float = _p(-1250.0, "N", "§4.2.2")
    force_far_threshold: float = _p(0.495, "m", "§4.2.2")
    force_near_threshold: float = _p(0.05, "m", "§4.2.2")
    enabled: bool = True
    clamp_position: bool = False
    persistence_samples: int = 1

    @classmethod
    def for_cylinder(cls, cylinder: HydraulicCylinderParameters | None = None, **overrides) -> "ResetRules":
        """The rules with ``p_0``, ``p_T`` and ``far_position = H`` of the cylinder's Table 4.1."""
        c = cylinder if cylinder is not None else HydraulicCylinderParameters()
        kw = dict(supply_pressure=c.supply_pressure, tank_pressure=c.tank_pressure, far_position=c.stroke)
        kw.update(overrides)
        return cls(**kw).validate()

    def validate(self) -> "ResetRules":
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("enabled", "clamp_position"):
                if not isinstance(v, (bool, np.bool_)):
                    raise TypeError(f"ResetRules.{f.name} must be a bool, got {type(v).__name__} {v!r}")
            elif f.name == "persistence_samples":
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                    raise ValueError(f"ResetRules.persistence_samples must be an integer >= 1, got {v!r}")
            elif f.name in ("supply_pressure", "tank_pressure", "high_pressure_fraction", "low_pressure_factor"):
                as_real(f"ResetRules.{f.name}", v, low=0.0, low_open=True)
            else:
                as_real(f"ResetRules.{f.name}", v)
        if not self.tank_pressure < self.supply_pressure:
            raise ValueError(f"ResetRules: tank_pressure must be below supply_pressure, got "
                             f"{self.tank_pressure!r} >= {self.supply_pressure!r} Pa")
        if not self.near_position < self.far_position:
            raise ValueError(f"ResetRules: near_position must be below far_position, got "
                             f"{self.near_position!r} >= {self.far_position!r} m")
        return self

    # The three rules, one place each (used by the system and by the tests) ----------------
    def position_reset(self, p_A: float, p_B: float) -> float | None:
        """Rule 1 (one sample): the attachment point the pressures indicate, or None."""
        if not self.enabled:
            return None
        high, low = self.high_pressure_fraction * self.supply_pressure, self.low_pressure_factor * self.tank_pressure
        if p_A >= high and p_B <= low:
            return self.far_position
        if p_B >= high and p_A <= low:
            return self.near_position
        return None

    def velocity_reset(self, position: float, command: float) -> bool:
        """Rule 2: True when the estimated velocity is to be set to 0."""
        if not self.enabled:
            return False
        return bool((position >= self.velocity_far_threshold and command >= 0.0)
                    or (position <= self.velocity_near_threshold and command <= 0.0))

    def force_reset(self, position: float, p_A: float, p_B: float) -> bool:
        """Rule 3: True when the estimated force is to be set to ``force_value``."""
        if not self.enabled:
            return False
        high = self.high_pressure_fraction * self.supply_pressure
        return bool(position >= self.force_far_threshold or position <= self.force_near_threshold
                    or p_A >= high or p_B >= high)


class VirtualPositionSensor(LeafSystem):
    r"""The virtual position sensor: the discrete PI-Observer (4.10) plus the integrated position with resets.

    .. pydrake_system::

        name: VirtualPositionSensor
        input_ports:
        - measured_pressures
        - valve_flows
        - valve_command
        output_ports:
        - estimated_position
        - estimated_state
        - estimated_disturbance
        - reset_flags
        - rejected_samples

    A PLC-style discrete system of period ``T`` (10 ms).  At each sample ``k`` (``t = kT``) it
    reads the measured pressures ``p(k)`` (Pa), the flows into the chambers ``Q(k)`` (m³/s,
    :class:`ValveFlowModel`) and the valve command ``u(k)`` (only its sign is used), and updates

    .. math::

        z^+ &= A_d z(k) + B_d Q(k) + L_d y(k),\quad y(k) = c_{coef}\, p(k) / k_{b2p}  &(4.10)\\
        z^+_1 &:= 0 \text{ if rule 2 holds for } (z_0(k), u(k)) \\
        z_0(k+1) &= z_0(k) + T z^+_1 \quad\text{(the latest velocity estimate, held over the period)}\\
        z_0(k+1) &:= 0.5\,\text{m} \,/\, 0\,\text{m} \text{ if rule 1 holds for } p(k)
                    \text{ (for } N_p \text{ samples in a row; thesis } N_p = 1) \\
        z^+_4 &:= -1250\,\text{N} \text{ if rule 3 holds for } (z_0(k+1), p(k)),\qquad z(k+1) = z^+

    (rules of :class:`ResetRules`).  The outputs hold the updated state from ``kT`` to
    ``(k+1)T`` — no direct feedthrough, like a PLC that writes its outputs after computing.
    Timing: Drake makes all discrete updates of one instant together, so in a loop with a
    zero-order hold the command read at ``kT`` is the one applied over the previous period;
    the flows it gives at ``p(kT)`` are those at ``kT⁻`` and ``z_0(k+1)`` estimates ``x(kT)``
    (the integral over the past period).  Held until ``(k+1)T``, it lags a moving piston by
    up to one period (``v T``: 2.5 mm at full speed).  Outputs:

    * ``estimated_position`` ``z_0`` (m);
    * ``estimated_state`` ``[v̂ (m/s), p̂_A (Pa), p̂_B (Pa)]``;
    * ``estimated_disturbance`` ``f̂_d`` (N);
    * ``reset_flags`` ``[position, velocity, force]``: 1.0 where a rule fired at the last sample;
    * ``rejected_samples``: the number of samples rejected so far (see below).

    **Non-finite samples** (policy).  A sample with a NaN/inf pressure is rejected: the
    observer predicts with its model alone, ``z^+ = Φ z + Γ Q`` (the ZOH of ``A_e, B_e``: no
    correction), the position integrates the predicted velocity and the pressure rules are
    not evaluated.  If the flows or the command are non-finite too, the estimate is held
    (``z^+ = z``) and the position integrates the held velocity.  Either way the counter
    ``rejected_samples`` grows.  A non-finite state after an update (it cannot come from finite
    inputs) raises :class:`~drake_pio.errors.NonFiniteError` naming the system, ``t`` and the state.

    Parameters
    ----------
    observer : VirtualSensorObserver, optional
        From :func:`design_virtual_sensor` (default design).
    rules : ResetRules, optional
        Default :meth:`ResetRules.for_cylinder` of Table 4.1.
    initial_position : float
        ``z_0(0)`` (m), default 0 (the near attachment point).
    initial_force : float
        ``f̂_d(0)`` (N), default 0.
    name : str

    Raises
    ------
    TypeError, ValueError
        Bad observer, rules or initial values (named).
    """

    def __init__(self, observer: VirtualSensorObserver | None = None, rules: ResetRules | None = None,
                 initial_position: float = 0.0, initial_force: float = 0.0, name: str = "virtual_sensor"):
        super().__init__()
        if observer is None:
            observer = design_virtual_sensor()
        if not isinstance(observer, VirtualSensorObserver):
            raise TypeError(f"VirtualPositionSensor observer must be a VirtualSensorObserver (from "
                            f"design_virtual_sensor), got {type(observer).__name__}")
        self._obs = observer
        self._rules = (rules if rules is not None else ResetRules.for_cylinder()).validate()
        d = observer.discrete
        self._T = float(d.period)
        self._Ad, self._Bd, self._Ld = d.A_d.copy(), d.B_d.copy(), d.L_d.copy()
        self._Phi, self._Gam = (np.array(m, copy=True) for m in observer.prediction)
        par = observer.parameters
        self._k = float(par.pressure_unit)
        self._c = float(par.sensor_gain)
        x0 = as_real("VirtualPositionSensor initial_position", initial_position)
        f0 = as_real("VirtualPositionSensor initial_force", initial_force)

        self._p_in = self.DeclareVectorInputPort("measured_pressures", 2)
        self._q_in = self.DeclareVectorInputPort("valve_flows", 2)
        self._u_in = self.DeclareVectorInputPort("valve_command", 1)
        self._pos_idx = self.DeclareDiscreteState(BasicVector(np.array([x0])))
        self._z_idx = self.DeclareDiscreteState(BasicVector(np.array([0.0, 0.0, 0.0, f0])))
        self._flag_idx = self.DeclareDiscreteState(3)
        self._count_idx = self.DeclareDiscreteState(1)
        self._streak_idx = self.DeclareDiscreteState(2)     # consecutive samples of rule 1 (far, near)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._T, offset_sec=0.0, update=self._update)
        xd = {self.xd_ticket()}
        self._pos_out = self.DeclareStateOutputPort("estimated_position", self._pos_idx)
        self._x_out = self.DeclareVectorOutputPort("estimated_state", 3, self._calc_state,
                                                   prerequisites_of_calc=xd)
        self._d_out = self.DeclareVectorOutputPort("estimated_disturbance", 1, self._calc_force,
                                                   prerequisites_of_calc=xd)
        self._flag_out = self.DeclareStateOutputPort("reset_flags", self._flag_idx)
        self._count_out = self.DeclareStateOutputPort("rejected_samples", self._count_idx)
        self.set_name(name)

    # read-only views ------------------------------------------------------------------------
    @property
    def observer(self) -> VirtualSensorObserver:
        return self._obs

    @property
    def rules(self) -> ResetRules:
        return self._rules

    @property
    def period(self) -> float:
        return self._T

    def get_measured_pressures_input_port(self):
        return self._p_in

    def get_valve_flows_input_port(self):
        return self._q_in

    def get_valve_command_input_port(self):
        return self._u_in

    def get_estimated_position_output_port(self):
        return self._pos_out

    def get_estimated_state_output_port(self):
        return self._x_out

    def get_estimated_disturbance_output_port(self):
        return self._d_out

    def get_reset_flags_output_port(self):
        return self._flag_out

    def get_rejected_samples_output_port(self):
        return self._count_out

    # state access -----------------------------------------------------------------------------
    def set_initial_estimate(self, context, position: float, state=None, force: float | None = None):
        """Set ``z_0`` (m) and, optionally, ``[v̂ (m/s), p̂_A (Pa), p̂_B (Pa)]`` and ``f̂_d`` (N)."""
        pos = as_real(f"{self.get_name()} initial position", position)
        context.get_mutable_discrete_state(self._pos_idx).SetFromVector([pos])
        z = context.get_discrete_state(self._z_idx).CopyToVector()
        if state is not None:
            x = as_vector(f"{self.get_name()} initial state", state, 3, meaning="[v, p_A, p_B]")
            z[:3] = [x[0], x[1] / self._k, x[2] / self._k]
        if force is not None:
            z[3] = as_real(f"{self.get_name()} initial force", force)
        context.get_mutable_discrete_state(self._z_idx).SetFromVector(z)

    def observer_state(self, context) -> np.ndarray:
        """``z = [v̂ (m/s), p̂_A (bar), p̂_B (bar), f̂_d (N)]`` in observer units."""
        return context.get_discrete_state(self._z_idx).CopyToVector()

    # the update ------------------------------------------------------------------------------
    def step(self, position: float, z: np.ndarray, pressures, flows, command, streaks=(0.0, 0.0)):
        """One sample of the sensor on plain numbers.

        Returns ``(position⁺, z⁺, flags, rejected, streaks⁺)``; ``streaks`` counts the
        consecutive samples that met rule 1's far / near condition
        (:attr:`ResetRules.persistence_samples`).  The arithmetic of the periodic update.
        """
        z = np.asarray(z, dtype=float)
        p = np.asarray(pressures, dtype=float).reshape(-1)
        Q = np.asarray(flows, dtype=float).reshape(-1)
        u = float(np.asarray(command, dtype=float).reshape(-1)[0])
        r = self._rules
        p_ok = bool(np.all(np.isfinite(p)))
        qu_ok = bool(np.all(np.isfinite(Q)) and np.isfinite(u))
        if p_ok and qu_ok:
            zn = self._Ad @ z + self._Bd @ Q + self._Ld @ (self._c * p / self._k)
        elif qu_ok:
            zn = self._Phi @ z + self._Gam @ Q
        else:
            zn = z.copy()
        flags = np.zeros(3)
        if qu_ok and r.velocity_reset(position, u):
            zn[0] = 0.0
            flags[1] = 1.0
        pos = position + self._T * zn[0]
        far_n, near_n = 0.0, 0.0
        if p_ok:
            target = r.position_reset(p[0], p[1])
            far_n = streaks[0] + 1.0 if target is not None and target == r.far_position else 0.0
            near_n = streaks[1] + 1.0 if target is not None and target == r.near_position else 0.0
            if max(far_n, near_n) >= r.persistence_samples:
                pos = target
                flags[0] = 1.0
        if r.clamp_position:
            pos = min(max(pos, r.near_position), r.far_position)
        pa, pb = (p[0], p[1]) if p_ok else (-np.inf, -np.inf)   # rejected: position part only
        if r.force_reset(pos, pa, pb):
            zn[3] = r.force_value
            flags[2] = 1.0
        return pos, zn, flags, not (p_ok and qu_ok), np.array([far_n, near_n])

    def _update(self, context, discrete_state):
        pos = context.get_discrete_state(self._pos_idx).GetAtIndex(0)
        z = context.get_discrete_state(self._z_idx).CopyToVector()
        count = context.get_discrete_state(self._count_idx).GetAtIndex(0)
        streaks = context.get_discrete_state(self._streak_idx).CopyToVector()
        pos_n, zn, flags, rejected, streaks_n = self.step(pos, z, self._p_in.Eval(context),
                                                          self._q_in.Eval(context), self._u_in.Eval(context),
                                                          streaks)
        if not (np.isfinite(pos_n) and np.all(np.isfinite(zn))):
            raise NonFiniteError(f"{self.get_name()}: non-finite estimate at t = {context.get_time():.6g} s: "
                                 f"position = {pos_n}, z = {zn} (previous position {pos}, z = {z})")
        discrete_state.get_mutable_vector(self._pos_idx).SetAtIndex(0, pos_n)
        discrete_state.get_mutable_vector(self._z_idx).SetFromVector(zn)
        discrete_state.get_mutable_vector(self._flag_idx).SetFromVector(flags)
        discrete_state.get_mutable_vector(self._count_idx).SetAtIndex(0, count + (1.0 if rejected else 0.0))
        discrete_state.get_mutable_vector(self._streak_idx).SetFromVector(streaks_n)

    def _calc_state(self, context, output):
        z = context.get_discrete_state(self._z_idx).CopyToVector()
        output.SetFromVector(np.array([z[0], z[1] * self._k, z[2] * self._k]))

    def _calc_force(self, context, output):
        output.SetFromVector(context.get_discrete_state(self._z_idx).CopyToVector()[3:4])


class ValveFlowModel(LeafSystem):
    r"""The flows into the chambers from the measured pressures and the valve voltage.

    .. pydrake_system::

        name: ValveFlowModel
        input_ports:
        - measured_pressures
        - valve_voltage
        output_ports:
        - valve_flows

    ``valve_flows = [Q_A u, Q_B u]`` (m³/s, into the chambers) with
    ``u = valve_opening(u_v)`` and the flow law of (4.1)
    (:func:`drake_pio.systems.hydraulic.valve_opening`, :func:`~drake_pio.systems.hydraulic.valve_flows`),
    evaluated at the *measured* pressures.  This stands in for the valve's lookup tables of the
    thesis (Figs. 4.5–4.6), which are not available.  Direct feedthrough, no state.  Non-finite
    inputs give non-finite flows, which :class:`VirtualPositionSensor` rejects (its policy).

    Parameters
    ----------
    cylinder : HydraulicCylinderParameters, optional
        Table 4.1 (default).
    name : str
    """

    def __init__(self, cylinder: HydraulicCylinderParameters | None = None, name: str = "valve_flow_model"):
        super().__init__()
        self._p = (cylinder if cylinder is not None else HydraulicCylinderParameters()).validate()
        self._p_in = self.DeclareVectorInputPort("measured_pressures", 2)
        self._uv_in = self.DeclareVectorInputPort("valve_voltage", 1)
        self._out = self.DeclareVectorOutputPort("valve_flows", 2, self._calc)
        self.set_name(name)

    def get_measured_pressures_input_port(self):
        return self._p_in

    def get_valve_voltage_input_port(self):
        return self._uv_in

    def get_valve_flows_output_port(self):
        return self._out

    def flows(self, pressures, valve_voltage) -> np.ndarray:
        """``[Q_A, Q_B]`` (m³/s) for plain numbers (non-finite in, non-finite out)."""
        p = np.asarray(pressures, dtype=float).reshape(-1)
        if p.size != 2:
            raise DimensionError(f"{self.get_name()}: pressures must have 2 entries [p_A, p_B], got {p.size}")
        uv = float(np.asarray(valve_voltage, dtype=float).reshape(-1)[0])
        if not (np.all(np.isfinite(p)) and np.isfinite(uv)):
            return np.full(2, np.nan)
        u = float(valve_opening(uv, self._p))
        qa, qb = valve_flows(float(p[0]), float(p[1]), u, self._p)
        return np.array([float(qa), float(qb)])

    def _calc(self, context, output):
        output.SetFromVector(self.flows(self._p_in.Eval(context), self._uv_in.Eval(context)))
