r"""The hydraulic differential cylinder of thesis §4.1, equation (4.1), and its proportional valve: the model.

States ``x = [x1, x2, x3, x4] = [x_cyl, x_cyl', p_A, p_B]`` (m, m/s, Pa, Pa):

.. math::

    \dot x_1 &= x_2, \\
    \dot x_2 &= \frac{A_A (x_3 - x_4/φ) + f_d}{m(x_1)}, \\
    \dot x_3 &= \frac{E(x_3)}{V_A(x_1)}\big(-A_A x_2 + Q_A(x_3)\,u\big), \\
    \dot x_4 &= \frac{E(x_4)}{V_B(x_1)}\big(\tfrac{A_A}{φ} x_2 + Q_B(x_4)\,u\big),

with ``m(x1) = m_basic + Δm + ρ_fl (V_A + V_B)``, ``V_A = V_cA + x1 A_A``,
``V_B = V_cB + (H - x1) A_B``, ``φ = A_A / A_B`` and the bulk modulus
``E(p) = ½ E_max log10(90 p / p_max + 3)``.  Measured ``y_m = [x1, x3, x4]``, controlled
``y = x1``.  Parameters: Table 4.1 in SI units (:class:`HydraulicCylinderParameters`).

Decisions (docs/decisions/thesis.md §8; the thesis is silent or garbled):

* **Units.** ``ρ_fl = 870 kg/m³`` (the table's kg/mm³ is a typo); areas are mm² and dead volumes
  cm³ in the table and are stored in m² / m³ here.
* **Valve opening.** The plant's input is the normalised effective valve opening
  ``u = x_v,effect / x_v,max`` in ``[-1, 1]``; ``u = 1`` passes ``B_v sqrt(Δp)`` m³/s.  This is the
  printed ``(B_v / x_v,max) sqrt(Δp) · x_v,effect``.
* **Flow law** (the "Q_A(x3)", "Q_B(x4)" of (4.1), per unit ``u``).  For ``u >= 0``
  ``Q_A = B_v s(p_0 - p_A)``, ``Q_B = -B_v s(p_B - p_t)``; for ``u < 0``
  ``Q_A = B_v s(p_A - p_t)``, ``Q_B = -B_v s(p_0 - p_B)``, with the orifice root
  ``s(Δp) = sgn(Δp) sqrt(|Δp|)`` of the thesis's own §4.2 flow law.  Inside the physical
  range ``p_t <= p <= p_0`` this is exactly (4.1)'s printed ``sqrt(|Δp|)``; outside it the
  orifice flow reverses (the printed ``|·|`` would keep pumping oil into a chamber that is
  above supply pressure).  Below ``|Δp| = 1 kPa`` a laminar cubic patch keeps the slope finite
  (:data:`LAMINAR_PRESSURE`).
* **Valve** (:class:`~drake_pio.systems.hydraulic.plant.ProportionalValve_`).  The voltage ``u_v`` (V) passes the printed dead
  zone and square law ``x_v,effect = ±(u_v ∓ 0.15)²`` (mm), saturated at ``x_v,max = 2 mm``
  (reached at ``|u_v| = 0.15 + √2 V``); the dead zone of Table 4.1 is read in volts.  A
  controller that computes ``u`` drives the valve through
  :class:`~drake_pio.systems.hydraulic.plant.ValveInverse_`
  (:func:`valve_voltage_for_opening`), the exact inverse on ``u ∈ [-1, 1] \ {0}``.
* **Disturbance force** ``f_d = f_fric + f_syn + f_stop`` (none of them known to the controllers):

  - friction ``f_fric = -(F_c tanh(x2 / v_s) + b x2)`` — Coulomb smoothed by ``tanh`` plus
    viscous (:class:`FrictionParameters`; values assumed, the thesis gives none);
  - the opposing passive cylinder ``f_syn = -(F_0 + k_s x1 + c_s x2)``
    (:class:`PassiveCylinderParameters`): a second cylinder whose chamber is held by a
    pre-charged accumulator (preload ``F_0``, gas stiffness ``k_s`` over the stroke) and
    whose flow passes a throttle (damping ``c_s``).  An assumed model: Fig. 4.1 shows the
    rig but the thesis gives neither a model nor data;
  - end stops at ``0`` and ``H``: a stiff one-sided spring-damper (Hunt–Crossley-like, it
    only pushes) :class:`EndStopParameters`, so the piston stops there.
* **Mass uncertainty** ``Δm`` (Table 4.2: 150 kg) is the plant's ``added_mass``; the
  controllers keep the nominal ``m_basic``.
* **Bulk modulus** is evaluated at ``max(p, 0)`` in the plant (cavitation is not modelled;
  this keeps ``E > 0`` if an overshoot drives a pressure below zero).

* **State scaling.** The context's continuous state holds the pressures in MPa
  (:data:`PRESSURE_STATE_SCALE`): Drake's error control is absolute, and in Pa an accuracy of
  1e-6 asked for µPa.  Ports,
  :meth:`~drake_pio.systems.hydraulic.plant.HydraulicCylinder_.set_initial_state` and ``get_state``
  are SI.

This module holds the one implementation of (4.1) (:func:`cylinder_vector_fields`), used by
the Drake plant (:mod:`drake_pio.systems.hydraulic.plant`) and by the symbolic ``f, g, h``
(:func:`hydraulic_symbolic`), plus the thesis's printed closed forms (4.3)
(:func:`thesis_lie_derivatives`) as the independent reference for the automatic derivation
(:mod:`drake_pio.systems.hydraulic.feedback`).  All model functions work on every scalar type
(float, numpy arrays of samples where noted, AutoDiffXd, Expression).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pydrake.math as dm
from pydrake.symbolic import Expression, MakeVectorContinuousVariable

from ..._validation import as_real, as_vector, check_fields
from ..._validation import param as _p
from ..scalar import ite

NUM_STATES = 4
LN10 = math.log(10.0)
PRESSURE_STATE_SCALE = 1e6
"""Pa per unit of the plant's internal pressure states: the continuous state holds ``p_A, p_B`` in
MPa, so Drake's absolute error control weighs 1 µm, 1 µm/s and 1 Pa alike (in Pa, an accuracy of
1e-6 asked for µPa and took ~1e5 steps per 0.2 s).  Every port and ``set_initial_state`` use Pa."""
_STATE_SCALE = np.array([1.0, 1.0, PRESSURE_STATE_SCALE, PRESSURE_STATE_SCALE])


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------

_POSITIVE = dict(low=0.0, low_open=True)
"""The range of a physical quantity that must be > 0 (masses, areas, pressures, volumes)."""


@dataclass
class HydraulicCylinderParameters:
    """Table 4.1 of the thesis in SI units (each field's metadata holds its unit and source).

    Attributes
    ----------
    basic_mass : float
        ``m_basic``, basic mass of the cart, kg (279.6).
    oil_density : float
        ``ρ_fl``, kg/m³ (870; the table's "kg/mm³" is a typo, docs/decisions/thesis.md §8).
    supply_pressure : float
        ``p_0``, Pa (8e6).
    tank_pressure : float
        ``p_t``, Pa (5e5).
    piston_area : float
        ``A_A``, m² (3117.2 mm²).
    ring_area : float
        ``A_B``, m² (1526.8 mm²).  ``φ = A_A/A_B = 2.0417`` (the table rounds to 2.042).
    flow_coefficient : float
        ``B_v``, flow resistance; ``B_v sqrt(Δp)`` is the flow in m³/s at ``u = 1`` (2.9e-7).
    max_bulk_modulus : float
        ``E_oil,max``, Pa (2e9).
    max_pressure : float
        ``p_max``, Pa (3.15e7).
    dead_volume_a, dead_volume_b : float
        ``V_cA``, ``V_cB``, pipeline and dead volumes, m³ (198.6 cm³, 297.8 cm³).
    stroke : float
        ``H``, m (0.5).
    valve_max_opening : float
        ``x_v,max``, mm (2).
    valve_dead_zone_positive, valve_dead_zone_negative : float
        ``x_v,deadzone±`` (±0.15), compared with the valve voltage ``u_v`` in V.
    """

    basic_mass: float = _p(279.6, "kg", "Table 4.1 m_basic", **_POSITIVE)
    oil_density: float = _p(870.0, "kg/m^3", "Table 4.1 rho_fl (the printed kg/mm^3 is a typo)",
                            **_POSITIVE)
    supply_pressure: float = _p(8e6, "Pa", "Table 4.1 p_0", **_POSITIVE)
    tank_pressure: float = _p(5e5, "Pa", "Table 4.1 p_t", **_POSITIVE)
    piston_area: float = _p(3117.2e-6, "m^2", "Table 4.1 A_A = 3117.2 mm^2", **_POSITIVE)
    ring_area: float = _p(1526.8e-6, "m^2", "Table 4.1 A_B = 1526.8 mm^2", **_POSITIVE)
    flow_coefficient: float = _p(2.9e-7, "m^3/s per sqrt(Pa) at u = 1", "Table 4.1 B_v",
                                 **_POSITIVE)
    max_bulk_modulus: float = _p(2e9, "Pa", "Table 4.1 E_oil,max", **_POSITIVE)
    max_pressure: float = _p(3.15e7, "Pa", "Table 4.1 p_max", **_POSITIVE)
    dead_volume_a: float = _p(198.6e-6, "m^3", "Table 4.1 V_cA = 198.6 cm^3", **_POSITIVE)
    dead_volume_b: float = _p(297.8e-6, "m^3", "Table 4.1 V_cB = 297.8 cm^3", **_POSITIVE)
    stroke: float = _p(0.5, "m", "Table 4.1 H", **_POSITIVE)
    valve_max_opening: float = _p(2.0, "mm", "Table 4.1 x_v,max", **_POSITIVE)
    valve_dead_zone_positive: float = _p(0.15, "V", "Table 4.1 x_v,deadzone+ (read in volts)", low=0.0)
    valve_dead_zone_negative: float = _p(-0.15, "V", "Table 4.1 x_v,deadzone- (read in volts)", high=0.0)

    @property
    def area_ratio(self) -> float:
        """``φ = A_A / A_B`` (Table 4.1: 2.042)."""
        return self.piston_area / self.ring_area

    def validate(self) -> "HydraulicCylinderParameters":
        """Check every field against its declaration (docs/decisions/parameters.md) and
        ``p_t < p_0 <= p_max``; return ``self``."""
        name = "HydraulicCylinderParameters"
        check_fields(self, f"{name}.")
        if not self.tank_pressure < self.supply_pressure:
            raise ValueError(f"{name}: tank_pressure must be below supply_pressure, got "
                             f"p_t = {self.tank_pressure!r} Pa >= p_0 = {self.supply_pressure!r} Pa")
        if not self.supply_pressure <= self.max_pressure:
            raise ValueError(f"{name}: supply_pressure must not exceed max_pressure, got "
                             f"{self.supply_pressure!r} > {self.max_pressure!r} Pa")
        return self


@dataclass
class FrictionParameters:
    """Friction between the cart and its bearing, ``f_fric = -(F_c tanh(x2/v_s) + b x2)``.

    Assumed values (the thesis names friction as an unknown input but gives no law or data;
    §4.2 resets the estimated external force to -1250 N at the stops, the order used here).

    Attributes
    ----------
    coulomb_force : float
        ``F_c``, N (400).
    viscous_coefficient : float
        ``b``, N·s/m (1000).
    smoothing_velocity : float
        ``v_s`` of the ``tanh`` smoothing of the Coulomb term, m/s (5e-3).
    """

    coulomb_force: float = _p(400.0, "N", "assumed", low=0.0)
    viscous_coefficient: float = _p(1000.0, "N*s/m", "assumed", low=0.0)
    smoothing_velocity: float = _p(5e-3, "m/s", "assumed (tanh smoothing)", **_POSITIVE)

    def validate(self) -> "FrictionParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "FrictionParameters.")


@dataclass
class PassiveCylinderParameters:
    """The opposing passive cylinder, ``f_syn = -(F_0 + k_s x1 + c_s x2)`` (assumed model).

    A second cylinder pushes against the cart: its chamber is held by a pre-charged
    accumulator (preload ``F_0`` at ``x1 = 0``, gas stiffness ``k_s`` over the stroke) and its
    flow passes a throttle (damping ``c_s``).  Values assumed: a strong force (up to 30 % of the
    cylinder's retracting force ``A_B p_0 = 12 kN``), as Table 4.2 calls it.

    Attributes
    ----------
    preload_force : float
        ``F_0``, N (2000).
    stiffness : float
        ``k_s``, N/m (4000).
    damping : float
        ``c_s``, N·s/m (3000).
    """

    preload_force: float = _p(2000.0, "N", "assumed")
    stiffness: float = _p(4000.0, "N/m", "assumed", low=0.0)
    damping: float = _p(3000.0, "N*s/m", "assumed", low=0.0)

    def validate(self) -> "PassiveCylinderParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "PassiveCylinderParameters.")


@dataclass
class PassiveCylinderDynamics:
    r"""A passive double-rod cylinder with its own dynamics as ``f_syn`` (the option of Table 4.2's "2nd
    hydraulic cylinder with passive dynamics acting oppositely"; assumed values).

    Its rod is coupled to the cart; its chambers 1, 2 (constant volumes ``V_s`` with the hoses,
    bulk modulus ``E_s``) exchange oil through a throttle:

    .. math::

        \dot p_1 = rac{E_s}{V_s}(-A_s x_2 - Q_t),\quad \dot p_2 = rac{E_s}{V_s}(A_s x_2 + Q_t),\quad
        Q_t = k_t\,s(p_1 - p_2),\quad f_{syn} = -ig(F_0 + A_s (p_2 - p_1)ig)

    (``s`` the orifice root of (4.1)'s flow law with its laminar patch), so the force is a state:
    a throttle damper at low frequency (≈ ``(A_s v / k_t)² A_s`` N) and an oil spring
    ``2 A_s² E_s / V_s`` at high frequency.  Default: 4 kN of throttle force at 0.2 m/s.

    Attributes
    ----------
    preload_force : float
        ``F_0``, N (2000, as :class:`PassiveCylinderParameters`).
    area : float
        ``A_s``, m² (1e-3).
    throttle_coefficient : float
        ``k_t``, m³/s per √Pa (1e-7).
    chamber_volume : float
        ``V_s``, m³ (5e-4).
    bulk_modulus : float
        ``E_s``, Pa (1.4e9).
    precharge_pressure : float
        Both chambers at rest, Pa (5e6).
    """

    preload_force: float = _p(2000.0, "N", "assumed")
    area: float = _p(1e-3, "m^2", "assumed")
    throttle_coefficient: float = _p(1e-7, "m^3/s per sqrt(Pa)", "assumed (4 kN at 0.2 m/s)")
    chamber_volume: float = _p(5e-4, "m^3", "assumed")
    bulk_modulus: float = _p(1.4e9, "Pa", "assumed")
    precharge_pressure: float = _p(5e6, "Pa", "assumed")

    def validate(self) -> "PassiveCylinderDynamics":
        as_real("PassiveCylinderDynamics.preload_force", self.preload_force)
        for name in ("area", "throttle_coefficient", "chamber_volume", "bulk_modulus", "precharge_pressure"):
            as_real(f"PassiveCylinderDynamics.{name}", getattr(self, name), low=0.0, low_open=True)
        return self


def passive_cylinder_rates(pressures, velocity, p: PassiveCylinderDynamics):
    """``(ṗ_1, ṗ_2, f_syn)`` of :class:`PassiveCylinderDynamics` (any scalar type)."""
    p1, p2 = pressures[0], pressures[1]
    qt = p.throttle_coefficient * _signed_root(p1 - p2)
    k = p.bulk_modulus / p.chamber_volume
    return (k * (p.area * velocity - qt), k * (-p.area * velocity + qt),
            -(p.preload_force + p.area * (p1 - p2)))


@dataclass
class EndStopParameters:
    """End stops at ``x1 = 0`` and ``x1 = H``: a one-sided spring-damper that only pushes.

    ``f_stop = max(0, -k x1 - c x2)`` below 0 and ``-max(0, k (x1 - H) + c x2)`` above ``H``.

    Attributes
    ----------
    stiffness : float
        ``k``, N/m (1e8: 0.1 mm under 10 kN).
    damping : float
        ``c``, N·s/m (3e5, about critical for 280 kg).
    """

    stiffness: float = _p(1e8, "N/m", "assumed", **_POSITIVE)
    damping: float = _p(3e5, "N*s/m", "assumed", low=0.0)

    def validate(self) -> "EndStopParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "EndStopParameters.")


# --------------------------------------------------------------------------------------------
# The model, one implementation, any scalar type
# --------------------------------------------------------------------------------------------

def chamber_volumes(x1, p: HydraulicCylinderParameters):
    """``V_A = V_cA + x1 A_A``, ``V_B = V_cB + (H - x1) A_B`` (m³)."""
    return p.dead_volume_a + x1 * p.piston_area, p.dead_volume_b + (p.stroke - x1) * p.ring_area


def moving_mass(x1, p: HydraulicCylinderParameters, added_mass: float = 0.0):
    """``m(x1) = m_basic + Δm + ρ_fl (V_A(x1) + V_B(x1))`` (kg)."""
    va, vb = chamber_volumes(x1, p)
    return p.basic_mass + added_mass + p.oil_density * (va + vb)


def bulk_modulus(pressure, p: HydraulicCylinderParameters):
    """``E(p) = ½ E_max log10(90 p / p_max + 3)`` (Pa), as printed below (4.1)."""
    arg = 90.0 * pressure / p.max_pressure + 3.0
    log = math.log(arg) if isinstance(arg, float) else np.log(arg) if isinstance(arg, np.ndarray) \
        else dm.log(arg)
    return 0.5 * p.max_bulk_modulus * log / LN10


def _max0(v):
    """``max(v, 0)`` on any scalar type."""
    if isinstance(v, float):
        return v if v > 0.0 else 0.0
    return np.maximum(v, 0.0) if isinstance(v, np.ndarray) else dm.max(v, 0.0)


LAMINAR_PRESSURE = 1e3
"""Pa: below this pressure drop the orifice root is replaced by an odd cubic (C¹ at the seam), so
the flow's slope stays finite at Δp = 0 — an implicit integrator's Newton iteration stalled at an
end stop with the valve open (p_A -> p_0), where sqrt has an infinite slope.  Exact above it."""


def _signed_root(dp):
    """``sgn(Δp) sqrt(|Δp|)`` (the orifice law of §4.2, equal to (4.1)'s ``sqrt(|Δp|)`` for Δp >= 0),
    with the laminar patch ``(Δp/√δ)(5/4 - (Δp/δ)²/4)`` for ``|Δp| < δ`` (:data:`LAMINAR_PRESSURE`)."""
    d = LAMINAR_PRESSURE
    if isinstance(dp, float):
        if abs(dp) >= d:
            return math.copysign(math.sqrt(abs(dp)), dp)
        return dp / math.sqrt(d) * (1.25 - 0.25 * (dp / d) ** 2)
    patch = dp / math.sqrt(d) * (1.25 - 0.25 * (dp / d) ** 2)
    if isinstance(dp, np.ndarray):
        return np.where(np.abs(dp) >= d, np.sign(dp) * np.sqrt(np.abs(dp)), patch)
    root = dm.sqrt(dm.abs(dp))
    return ite(dm.abs(dp) >= d, ite(dp >= 0.0, root, -root), patch)


def _principal_root(dp):
    """``sqrt(Δp)``: the flow law inside ``p_t <= p <= p_0`` without a branch (NaN outside)."""
    if isinstance(dp, float):
        return math.sqrt(dp) if dp >= 0.0 else float("nan")
    return np.sqrt(dp) if isinstance(dp, np.ndarray) else dm.sqrt(dp)


ROOTS = ("signed", "principal")


def valve_flow_gains(x3, x4, branch: int, p: HydraulicCylinderParameters, root: str = "signed"):
    """``(Q_A(x3), Q_B(x4))`` of (4.1): the chamber flows per unit valve opening (m³/s).

    ``branch = +1`` is ``u >= 0`` (A to supply, B to tank), ``-1`` is ``u < 0``.  ``root``:
    ``"signed"`` is the plant's ``sgn(Δp) sqrt(|Δp|)``; ``"principal"`` is ``sqrt(Δp)``, the
    same inside ``[p_t, p_0]`` and branch-free (for symbolic derivations; NaN outside).
    """
    if root not in ROOTS:
        raise ValueError(f"valve_flow_gains: root must be one of {ROOTS}, got {root!r}")
    s = _signed_root if root == "signed" else _principal_root
    bv = p.flow_coefficient
    if branch == 1:
        return bv * s(p.supply_pressure - x3), -bv * s(x4 - p.tank_pressure)
    if branch == -1:
        return bv * s(x3 - p.tank_pressure), -bv * s(p.supply_pressure - x4)
    raise ValueError(f"valve_flow_gains: branch must be +1 (u >= 0) or -1 (u < 0), got {branch!r}")


def valve_flows(x3, x4, u, p: HydraulicCylinderParameters):
    """The volumetric flows into chambers A and B, ``(Q_A u, Q_B u)`` (m³/s), branching on sgn u."""
    qa_p, qb_p = valve_flow_gains(x3, x4, 1, p)
    qa_n, qb_n = valve_flow_gains(x3, x4, -1, p)
    if isinstance(u, np.ndarray):
        pos = u >= 0
        return np.where(pos, qa_p, qa_n) * u, np.where(pos, qb_p, qb_n) * u
    pos = u >= 0.0
    return ite(pos, qa_p, qa_n) * u, ite(pos, qb_p, qb_n) * u


def cylinder_vector_fields(x, p: HydraulicCylinderParameters, branch: int, *, added_mass: float = 0.0,
                           clamp_pressure: bool = False, root: str = "signed"):
    r"""``f(x)`` and ``g(x)`` of (4.1) for one flow branch (``x' = f + g u + [0, f_d/m, 0, 0]``).

    Parameters
    ----------
    x : sequence of 4 scalars
        ``[x1, x2, x3, x4]`` (any scalar type).
    branch : {+1, -1}
        Sign of ``u`` that selects ``Q_A, Q_B``.
    added_mass : float
        ``Δm`` added to ``m_basic`` (kg).
    clamp_pressure : bool
        Evaluate ``E`` at ``max(p, 0)`` (the plant does; the derivation does not).
    root : {"signed", "principal"}
        Orifice root of the flows (:func:`valve_flow_gains`).

    Returns
    -------
    f, g : lists of 4 scalars
    """
    x1, x2, x3, x4 = x[0], x[1], x[2], x[3]
    phi = p.area_ratio
    va, vb = chamber_volumes(x1, p)
    m = moving_mass(x1, p, added_mass)
    p3, p4 = (_max0(x3), _max0(x4)) if clamp_pressure else (x3, x4)
    ea, eb = bulk_modulus(p3, p), bulk_modulus(p4, p)
    qa, qb = valve_flow_gains(x3, x4, branch, p, root)
    f = [x2 + 0.0 * x1,
         p.piston_area * (x3 - x4 / phi) / m,
         ea / va * (-p.piston_area * x2),
         eb / vb * (p.piston_area / phi * x2)]
    g = [0.0 * x1, 0.0 * x1, ea / va * qa, eb / vb * qb]
    return f, g


def disturbance_force(x, p: HydraulicCylinderParameters, friction: FrictionParameters | None = None,
                      passive_cylinder: PassiveCylinderParameters | None = None,
                      end_stops: EndStopParameters | None = None):
    """``f_d = f_fric + f_syn + f_stop`` (N): the external force on the piston, unknown to the controllers."""
    x1, x2 = x[0], x[1]
    total = 0.0 * x1
    if friction is not None:
        vs = friction.smoothing_velocity
        tanh = math.tanh if isinstance(x2, float) else np.tanh if isinstance(x2, np.ndarray) else dm.tanh
        total = total - (friction.coulomb_force * tanh(x2 / vs) + friction.viscous_coefficient * x2)
    if passive_cylinder is not None:
        total = total - (passive_cylinder.preload_force + passive_cylinder.stiffness * x1
                         + passive_cylinder.damping * x2)
    if end_stops is not None:
        k, c = end_stops.stiffness, end_stops.damping
        if isinstance(x1, float):
            lower = max(0.0, -k * x1 - c * x2) if x1 < 0.0 else 0.0
            upper = -max(0.0, k * (x1 - p.stroke) + c * x2) if x1 > p.stroke else 0.0
        elif isinstance(x1, np.ndarray):
            lower = np.where(x1 < 0, np.maximum(0.0, -k * x1 - c * x2), 0.0)
            upper = np.where(x1 > p.stroke, -np.maximum(0.0, k * (x1 - p.stroke) + c * x2), 0.0)
        else:
            lower = ite(x1 < 0.0, dm.max(0.0 * x1, -k * x1 - c * x2), 0.0 * x1)
            upper = ite(x1 > p.stroke, -dm.max(0.0 * x1, k * (x1 - p.stroke) + c * x2), 0.0 * x1)
        total = total + lower + upper
    return total


# --------------------------------------------------------------------------------------------
# Valve map and its inverse
# --------------------------------------------------------------------------------------------

def valve_opening(u_v, p: HydraulicCylinderParameters):
    """The valve's static map: voltage ``u_v`` (V) -> normalised opening ``u`` in ``[-1, 1]``.

    ``x_v,effect = (u_v - dz+)²`` for ``u_v >= dz+``, ``0`` in the dead zone,
    ``-(u_v - dz-)²`` for ``u_v <= dz-`` (mm, as printed below (4.1)), saturated at ``±x_v,max``;
    ``u = x_v,effect / x_v,max``.
    """
    dzp, dzn, xmax = p.valve_dead_zone_positive, p.valve_dead_zone_negative, p.valve_max_opening
    if isinstance(u_v, np.ndarray):
        xv = np.where(u_v >= dzp, (u_v - dzp) ** 2, np.where(u_v <= dzn, -(u_v - dzn) ** 2, 0.0))
        return np.clip(xv, -xmax, xmax) / xmax
    xv = ite(u_v >= dzp, (u_v - dzp) ** 2, ite(u_v <= dzn, -(u_v - dzn) ** 2, 0.0 * u_v))
    return dm.min(dm.max(xv, -xmax), xmax) / xmax


def valve_voltage_for_opening(u, p: HydraulicCylinderParameters):
    """The dead-zone inverse: the voltage that opens the valve to ``u`` (clipped to ``[-1, 1]``).

    ``u_v = dz+ + sqrt(u x_v,max)`` for ``u > 0``, ``dz- - sqrt(-u x_v,max)`` for ``u < 0`` and
    ``0`` for ``u = 0``; ``valve_opening(valve_voltage_for_opening(u)) == clip(u, -1, 1)``.
    """
    dzp, dzn, xmax = p.valve_dead_zone_positive, p.valve_dead_zone_negative, p.valve_max_opening
    if isinstance(u, np.ndarray):
        uc = np.clip(u, -1.0, 1.0)
        return np.where(uc > 0, dzp + np.sqrt(np.abs(uc) * xmax),
                        np.where(uc < 0, dzn - np.sqrt(np.abs(uc) * xmax), 0.0))
    uc = dm.min(dm.max(u, -1.0), 1.0)
    root = dm.sqrt(dm.abs(uc) * xmax)
    return ite(uc > 0.0, dzp + root, ite(uc < 0.0, dzn - root, 0.0 * uc))


# --------------------------------------------------------------------------------------------
# Hand computations: steady motion and the printed (4.3)
# --------------------------------------------------------------------------------------------

def steady_motion(u: float, force: float = 0.0, p: HydraulicCylinderParameters | None = None):
    r"""Steady motion at a constant opening ``u != 0`` against a constant force (hand computation).

    With ``x2' = x3' = x4' = 0`` and the flows inside ``[p_t, p_0]``: for ``u > 0``
    ``A_A v = B_v u sqrt(p_0 - p_A)`` and ``A_B v = B_v u sqrt(p_B - p_t)``, i.e.
    ``p_0 - p_A = φ² (p_B - p_t)``, and the force balance ``A_A p_A - A_B p_B + F = 0``, so

    .. math:: p_B = \frac{A_A (p_0 + φ^2 p_t) + F}{A_A φ^2 + A_B},\quad
              v = \frac{B_v u \sqrt{p_0 - p_A}}{A_A};

    for ``u < 0`` ``p_A - p_t = φ² (p_0 - p_B)``, ``p_B = (A_A(p_t + φ² p_0) + F)/(A_A φ² + A_B)``,
    ``v = -B_v |u| sqrt(p_A - p_t)/A_A``.  The limit ``u -> 0±`` gives the rest pressures
    reached after a motion.

    Returns
    -------
    v, p_A, p_B : float
        Velocity (m/s) and chamber pressures (Pa).

    Raises
    ------
    ValueError
        When the force drives a pressure outside ``[p_t, p_0]`` (no steady motion that way).
    """
    p = (p or HydraulicCylinderParameters()).validate()
    u = as_real("steady_motion u", u, low=-1.0, high=1.0)
    force = as_real("steady_motion force", force)
    phi2 = p.area_ratio ** 2
    AA, AB, p0, pt = p.piston_area, p.ring_area, p.supply_pressure, p.tank_pressure
    if u >= 0:
        pb = (AA * (p0 + phi2 * pt) + force) / (AA * phi2 + AB)
        pa = p0 - phi2 * (pb - pt)
        drop = p0 - pa
    else:
        pb = (AA * (pt + phi2 * p0) + force) / (AA * phi2 + AB)
        pa = pt + phi2 * (p0 - pb)
        drop = pa - pt
    for label, value in (("p_A", pa), ("p_B", pb)):
        if not (pt <= value <= p0):
            raise ValueError(f"steady_motion: force {force:g} N drives {label} = {value:.4g} Pa outside "
                             f"[p_t, p_0] = [{pt:g}, {p0:g}] Pa; no steady motion with u = {u:g}")
    v = math.copysign(p.flow_coefficient * abs(u) * math.sqrt(drop) / AA, u if u != 0 else 1.0)
    return v, pa, pb


def thesis_lie_derivatives(x, p: HydraulicCylinderParameters | None = None, branch: int = 1):
    r"""The thesis's printed closed forms (4.3): ``(L_f^3 h(x), L_g L_f^2 h(x))``, ``h = x1``.

    .. math::

        L_f^3 h &= \frac{A_A x_2}{φ^2 m^2 V_A V_B}\big[ρ_{fl}(A_B - A_A)(x_3 φ^2 V_A V_B
                   - x_4 φ V_A V_B) - A_A φ^2 m V_B E(x_3) - A_A m V_A E(x_4)\big], \\
        L_g L_f^2 h &= \frac{A_A}{φ m V_A V_B}\big[φ V_B E(x_3) Q_A(x_3) - V_A E(x_4) Q_B(x_4)\big]

    with the erratum of docs/decisions/thesis.md §8 (the print's last ``Q_A(x_4)`` is ``Q_B(x_4)``).  Transcribed as
    printed (nominal mass), the independent reference for the automatic derivation; arrays
    of states ``(N, 4)`` are accepted.
    """
    p = (p or HydraulicCylinderParameters()).validate()
    X = np.atleast_2d(np.asarray(x, dtype=float))
    x1, x2, x3, x4 = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
    AA, AB, rho, phi = p.piston_area, p.ring_area, p.oil_density, p.area_ratio
    va, vb = chamber_volumes(x1, p)
    m = moving_mass(x1, p)
    e3, e4 = bulk_modulus(x3, p), bulk_modulus(x4, p)
    qa, qb = valve_flow_gains(x3, x4, branch, p)
    lf3 = AA * x2 / (phi ** 2 * m ** 2 * va * vb) * (
        rho * (AB - AA) * (x3 * phi ** 2 * va * vb - x4 * phi * va * vb)
        - AA * phi ** 2 * m * vb * e3 - AA * m * va * e4)
    lglf2 = AA / (phi * m * va * vb) * (phi * vb * e3 * qa - va * e4 * qb)
    if np.ndim(x) == 1:
        return float(lf3[0]), float(lglf2[0])
    return lf3, lglf2


def hydraulic_symbolic(p: HydraulicCylinderParameters | None = None, branch: int = 1,
                       added_mass: float = 0.0, root: str = "principal"):
    """The nominal model (``f_d = 0``) of one flow branch as symbolic ``f(x), g(x), h(x)``.

    ``root="principal"`` (default) writes the flows as ``sqrt(Δp)`` — exactly the plant's law
    inside ``p_t <= p <= p_0`` and free of ``if_then_else`` (which ``Expand()`` cannot handle);
    ``"signed"`` gives the plant's ``sgn(Δp) sqrt(|Δp|)`` with ``if_then_else``.

    Returns
    -------
    f : (4,) ndarray of Expression
    g : (4, 1) ndarray of Expression
    h : (1,) ndarray of Expression — the controlled output ``x1``
    x : (4,) ndarray of Variable
    """
    p = (p or HydraulicCylinderParameters()).validate()
    x = MakeVectorContinuousVariable(NUM_STATES, "x")
    xe = [Expression(xi) for xi in x]
    f, g = cylinder_vector_fields(xe, p, branch, added_mass=added_mass, root=root)
    f = np.array([fi if isinstance(fi, Expression) else Expression(fi) for fi in f])
    g = np.array([[gi if isinstance(gi, Expression) else Expression(gi)] for gi in g])
    return f, g, np.array([xe[0]]), x


def validate_cylinder_state(x0, p: HydraulicCylinderParameters, name: str = "hydraulic cylinder x0"):
    """Check an initial state: finite, ``0 <= x1 <= H``, ``0 <= p_A, p_B <= p_max``; return it."""
    x0 = as_vector(name, x0, NUM_STATES, meaning="[x_cyl, x_cyl', p_A, p_B]")
    if not 0.0 <= x0[0] <= p.stroke:
        raise ValueError(f"{name}: initial position x1 = {x0[0]!r} m is out of stroke; expected "
                         f"0 <= x1 <= H = {p.stroke:g} m")
    for i, label in ((2, "p_A"), (3, "p_B")):
        if x0[i] < 0.0:
            raise ValueError(f"{name}: pressure {label} = {x0[i]!r} Pa is negative; expected an "
                             f"absolute pressure in [0, p_max = {p.max_pressure:g}] Pa")
        if x0[i] > p.max_pressure:
            raise ValueError(f"{name}: pressure {label} = {x0[i]!r} Pa exceeds p_max = "
                             f"{p.max_pressure:g} Pa")
    return x0


def rest_state(position: float, force: float = 0.0, p: HydraulicCylinderParameters | None = None,
               branch: int = 1) -> np.ndarray:
    """A state at rest at ``position`` with the pressures of :func:`steady_motion` as ``u -> 0±``."""
    p = (p or HydraulicCylinderParameters()).validate()
    _, pa, pb = steady_motion(1e-12 * branch, force, p)
    return validate_cylinder_state([position, 0.0, pa, pb], p, "rest_state")
