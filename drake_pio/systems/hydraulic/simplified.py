r"""The PI-Observer virtual position sensor of thesis §4.2: the simplified model (4.8) and the design (4.9)–(4.10).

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
valve law (4.1) returns them (:func:`drake_pio.systems.hydraulic.model.valve_flows`; ``Q_B < 0``
while extending).  The printed ``B`` carries ``-E/V`` on ``Q_B``, i.e. ``Q_B`` counted *out of*
chamber B; the printed (4.10) (its ``B_ed`` velocity row ``[+, -]``) matches the into-chamber
convention used here (see :func:`compare_with_printed`).

**Valve flows.**  The thesis computes the flows from lookup tables of the valve (Figs. 4.5–4.6);
those tables are not available.
:class:`~drake_pio.systems.hydraulic.virtual_sensor.ValveFlowModel` stands in for them with the full
model's static valve law (dead zone, square law, saturation, orifice flows) evaluated at the
*measured* pressures and the commanded valve voltage — so the observer's flow input is exact
up to the pressure noise, which is more than the thesis's rig had.

This module holds the one implementation of (4.8) (:func:`simplified_cylinder_model`), the
design of the observer (:func:`design_virtual_sensor`) and the printed (4.10) with a
comparison (:data:`PRINTED_4_10`, :func:`compare_with_printed`); the reset rules and the sensor
system are in :mod:`drake_pio.systems.hydraulic.virtual_sensor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._validation import VECTOR, as_real, as_vector, check_fields
from ...design import (DiscreteObserver, ExtendedModel, PIObserverGain, discretize_observer,
                      extended_model, pi_observer_gain, zoh)
from ...design.discrete import DISCRETE_DESIGNS, discrete_pi_observer
from ...design.riccati import Q_MAX, Q_MIN
from .model import (_POSITIVE, HydraulicCylinderParameters, _p, bulk_modulus, chamber_volumes,
                    moving_mass)

NUM_OBSERVER_STATES = 4
"""``z = [v̂, p̂_A, p̂_B, f̂_d]`` (m/s, bar, bar, N)."""

PASCAL_PER_BAR = 1e5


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

    piston_area: float = _p(unit="m^2", source="Table 4.1 A_A", **_POSITIVE)
    ring_area: float = _p(unit="m^2", source="Table 4.1 A_B", **_POSITIVE)
    mass: float = _p(unit="kg", source="m(x1) of (4.1) at a chosen x1", **_POSITIVE)
    bulk_modulus: float = _p(unit="Pa", source="E(p) of (4.1) at a chosen p", **_POSITIVE)
    volume: float = _p(unit="m^3", source="(V_A + V_B)/2 of (4.1) at a chosen x1", **_POSITIVE)
    pressure_unit: float = _p(PASCAL_PER_BAR, "Pa/bar", "k_b2p of (4.9)", **_POSITIVE)
    sensor_gain: float = _p(1.0, "-", "c_coef of (4.8)", **_POSITIVE)

    def validate(self) -> "SimplifiedCylinderParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "SimplifiedCylinderParameters.")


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
    discrete_design : {"zoh", "riccati"}
        ``"zoh"`` (default, the thesis): (4.10), the ZOH of (4.9) with ``L``, exact when the
        flows and the pressures are constant over the sample.  ``"riccati"``: the discrete
        Riccati design on the ZOH of the extended model (4.8) with the same ``Q_x``, ``q``,
        ``R`` (:func:`~drake_pio.design.discrete_pi_observer`), exact for held flows and a
        force constant over the sample.  Not near-deadbeat, so the reset rules destabilise
        it and :class:`~drake_pio.systems.hydraulic.virtual_sensor.VirtualPositionSensor`
        refuses it with the rules on (docs/decisions/observers.md §7.6).

    The defaults give a near-deadbeat observer, as the printed (4.10) is: all four poles of
    (4.9) faster than 4000 rad/s, ``ρ(A_d) < 1e-12`` at 10 ms.  Its velocity is then the
    least-squares solution of the two flow balances at the held pressures (compressibility is
    not used).  Measured on ``diagrams/virtual_sensor.yaml``: virtual-position error 1.18 mm
    RMS; a moderate design (``Q_x = diag(1, 1e4, 1e4)``, ``q = 1e12``, poles 100–580 rad/s,
    ``ρ(A_d) = 0.37``) gave 2.65 mm RMS (2.69 mm with sensor noise against 1.21 mm).
    """

    q: float = _p(1e18, "-", "q of Q = diag(Q_x, q) (2.22)", low=Q_MIN, high=Q_MAX)
    state_weights: list[float] = _p([1.0, 1e8, 1e8], "(m/s)^2, bar^2, bar^2", "diag(Q_x) of (2.22)",
                                    kind=VECTOR, size=3, low=0.0, doc="[v, p_A, p_B]")
    f_design: float = _p(-1.0, "1/s", "f_design of the extended model (4.9) (value not printed)")
    period: float = _p(0.01, "s", "§4.2 T = 10 ms", **_POSITIVE)
    model_position: float = _p(0.25, "m", "x1 of (4.8)'s average m and V (mid-stroke)", low=0.0)
    model_pressure: float = _p(4.25e6, "Pa", "p of (4.8)'s average E_oil ((p_0 + p_t)/2)",
                               **_POSITIVE)
    discrete_design: str = _p("zoh", "", "(4.10) or the discrete Riccati design", kind=str,
                              choices=DISCRETE_DESIGNS)

    def validate(self) -> "VirtualSensorDesign":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "VirtualSensorDesign.")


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
        ``A_d, B_d, L_d`` at ``design.period``: (4.10), the ZOH of (4.9) (``method="zoh"``,
        with its ``zoh_sampling_index``), or the discrete Riccati design
        (``design.discrete_design="riccati"``, ``method="riccati"``).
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
    """Design the PI-Observer (4.9) on (4.8) and its discrete form (4.10) (or, with
    ``design.discrete_design="riccati"``, the discrete Riccati design).

    No :class:`~drake_pio.design.discrete.ZOHAccuracyWarning`: the default (4.10) design is
    near-deadbeat on purpose (``ρ T`` ≈ 101, ``ρ(A_d) < 1e-12``, as the printed (4.10)), and
    holding the pressures over the sample is what it is designed for; the index is kept as
    ``discrete.zoh_sampling_index``.  The two designs on ``diagrams/virtual_sensor.yaml``:
    docs/decisions/observers.md.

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
    if design.discrete_design == "riccati":
        disc = discrete_pi_observer(A, B, C, N, design.q, design.period, V=V,
                                    Q_x=np.diag(np.asarray(design.state_weights, float)))[0]
    else:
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
