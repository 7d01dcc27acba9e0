r"""The PI-Observer virtual position sensor of thesis §4.2: the reset rules of §4.2.2 and the Drake systems.

:class:`VirtualPositionSensor` runs the discrete PI-Observer (4.10) designed in
:mod:`drake_pio.systems.hydraulic.simplified` (the simplified model (4.8), the design
(4.9)–(4.10), the sign convention of the flows) and integrates its velocity estimate to the
virtual position, corrected by :class:`ResetRules`.  :class:`ValveFlowModel` gives it the flows
into the chambers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from ..._validation import as_real, as_vector, check_fields
from ...errors import DimensionError, NonFiniteError
from ..conventions import FLOAT_ONLY, system_ports, own_context
from ..naming import apply_name, system_label
from .model import _POSITIVE, HydraulicCylinderParameters, _p, valve_flows, valve_opening
from .simplified import VirtualSensorObserver, design_virtual_sensor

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

    supply_pressure: float = _p(8e6, "Pa", "Table 4.1 p_0", **_POSITIVE)
    tank_pressure: float = _p(5e5, "Pa", "Table 4.1 p_t", **_POSITIVE)
    far_position: float = _p(0.5, "m", "§4.2.2 far attachment point (= H)")
    near_position: float = _p(0.0, "m", "§4.2.2 near attachment point")
    high_pressure_fraction: float = _p(0.7, "-", "§4.2.2 70 % p_0", **_POSITIVE)
    low_pressure_factor: float = _p(1.5, "-", "§4.2.2 150 % p_T", **_POSITIVE)
    velocity_far_threshold: float = _p(0.495, "m", "§4.2.2")
    velocity_near_threshold: float = _p(0.0, "m", "§4.2.2")
    force_value: float = _p(-1250.0, "N", "§4.2.2")
    force_far_threshold: float = _p(0.495, "m", "§4.2.2")
    force_near_threshold: float = _p(0.05, "m", "§4.2.2")
    enabled: bool = _p(True, "", "§4.2.2 (False: pure integration)", kind=bool)
    clamp_position: bool = _p(False, "", "not in the thesis", kind=bool)
    persistence_samples: int = _p(1, "samples", "not in the thesis (1: the printed rule)", kind=int,
                                  low=1)

    @classmethod
    def for_cylinder(cls, cylinder: HydraulicCylinderParameters | None = None, **overrides) -> "ResetRules":
        """The rules with ``p_0``, ``p_T`` and ``far_position = H`` of the cylinder's Table 4.1."""
        c = cylinder if cylinder is not None else HydraulicCylinderParameters()
        kw = dict(supply_pressure=c.supply_pressure, tank_pressure=c.tank_pressure, far_position=c.stroke)
        kw.update(overrides)
        return cls(**kw).validate()

    def validate(self) -> "ResetRules":
        """Check every field against its declaration (docs/decisions/parameters.md), then
        ``p_T < p_0`` and ``near_position < far_position``; return ``self``."""
        check_fields(self, "ResetRules.")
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


#: The observer-state entries the reset rules set (rule 2: ``v̂``, rule 3: ``f̂_d``), alone and together.
_RESET_ENTRIES = ((0,), (3,), (0, 3))


def _check_reset_stability(discrete, name: str) -> None:
    """Raise ``ValueError`` when ``A_d`` with the entries of some reset rule held (the rows of
    ``z^+`` the rule overwrites zeroed) is not Schur-stable: the estimate then diverges while
    the rule keeps firing, e.g. with the piston at an end stop."""
    for entries in _RESET_ENTRIES:
        keep = np.ones(discrete.A_d.shape[0])
        keep[list(entries)] = 0.0
        rho = float(np.abs(np.linalg.eigvals(keep[:, None] * discrete.A_d)).max())
        if not rho < 1.0:
            which = " and ".join({0: "v_hat (rule 2)", 3: "f_hat (rule 3)"}[e] for e in entries)
            raise ValueError(
                f"{name}: the {discrete.method!r} discrete design is unstable under the reset rules "
                f"of §4.2.2: with {which} reset at every sample (an end stop) the sample map has "
                f"spectral radius {rho:.4g} >= 1, so the estimate diverges; use the (4.10) design "
                f"(discrete_design='zoh') or ResetRules(enabled=False)")


@system_ports(
    inputs=("measured_pressures", "valve_flows", "valve_command"),
    outputs=("estimated_position", "estimated_state", "estimated_disturbance", "reset_flags",
             "rejected_samples"),
)
class VirtualPositionSensor(LeafSystem):
    r"""The virtual position sensor: the discrete PI-Observer (4.10) plus the integrated position with resets.

    ``A_d, B_d, L_d`` are ``observer.discrete``: the ZOH (4.10) by default, or the discrete
    Riccati design with ``VirtualSensorDesign(discrete_design="riccati")``
    (:func:`~drake_pio.systems.hydraulic.simplified.design_virtual_sensor`); the update below
    is the same for both.  With the reset rules on, the design must stay Schur-stable with the
    reset estimates held (rules 2 and 3 at an end stop): the near-deadbeat (4.10) design does
    (spectral radius ≤ 1.4e-12); the riccati design of the default weights does not (1.20 with
    ``v̂`` and ``f̂`` reset: its estimate diverges at an end stop), and is refused
    (docs/decisions/observers.md §7.6).

    .. pydrake_system:: @system_ports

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

    Float only: the reset rules of §4.2.2 and the sample rejection branch on values, so the
    sensor has no scalar converter (``ToAutoDiffXd()`` raises ``RuntimeError``).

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
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).

    Raises
    ------
    TypeError, ValueError
        Bad observer, rules or initial values (named).
    """

    #: Scalar types this system supports (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, observer: VirtualSensorObserver | None = None, rules: ResetRules | None = None,
                 initial_position: float = 0.0, initial_force: float = 0.0, name: str | None = None):
        """Constructor of VirtualPositionSensor; its parameters are listed in
        help(VirtualPositionSensor)."""
        super().__init__()
        apply_name(self, name, "VirtualPositionSensor")
        if observer is None:
            observer = design_virtual_sensor()
        if not isinstance(observer, VirtualSensorObserver):
            raise TypeError(f"VirtualPositionSensor observer must be a VirtualSensorObserver (from "
                            f"design_virtual_sensor), got {type(observer).__name__}")
        self._obs = observer
        self._rules = (rules if rules is not None else ResetRules.for_cylinder()).validate()
        d = observer.discrete
        if self._rules.enabled:
            _check_reset_stability(d, system_label(self))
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

    # state access -----------------------------------------------------------------------------
    def set_initial_estimate(self, context, position: float, state=None, force: float | None = None):
        """Set ``z_0`` (m) and, optionally, ``[v̂ (m/s), p̂_A (Pa), p̂_B (Pa)]`` and ``f̂_d`` (N).

        ``context`` is this sensor's context or the root context of a diagram that contains it;
        only this sensor's state is written.
        """
        pos = as_real(f"{system_label(self)} initial position", position)
        context = own_context(self, context, mutable=True)
        context.get_mutable_discrete_state(self._pos_idx).SetFromVector([pos])
        z = context.get_discrete_state(self._z_idx).CopyToVector()
        if state is not None:
            x = as_vector(f"{system_label(self)} initial state", state, 3, meaning="[v, p_A, p_B]")
            z[:3] = [x[0], x[1] / self._k, x[2] / self._k]
        if force is not None:
            z[3] = as_real(f"{system_label(self)} initial force", force)
        context.get_mutable_discrete_state(self._z_idx).SetFromVector(z)

    def observer_state(self, context) -> np.ndarray:
        """``z = [v̂ (m/s), p̂_A (bar), p̂_B (bar), f̂_d (N)]`` in observer units (this sensor's
        context or the root context)."""
        return own_context(self, context, mutable=True).get_discrete_state(self._z_idx).CopyToVector()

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
            raise NonFiniteError(f"{system_label(self)}: non-finite estimate at t = {context.get_time():.6g} s: "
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


@system_ports(inputs=("measured_pressures", "valve_voltage"), outputs=("valve_flows",))
class ValveFlowModel(LeafSystem):
    r"""The flows into the chambers from the measured pressures and the valve voltage.

    .. pydrake_system:: @system_ports

    ``valve_flows = [Q_A u, Q_B u]`` (m³/s, into the chambers) with
    ``u = valve_opening(u_v)`` and the flow law of (4.1)
    (:func:`drake_pio.systems.hydraulic.valve_opening`, :func:`~drake_pio.systems.hydraulic.valve_flows`),
    evaluated at the *measured* pressures.  This stands in for the valve's lookup tables of the
    thesis (Figs. 4.5–4.6), which are not available.  Direct feedthrough, no state.  Non-finite
    inputs give non-finite flows, which :class:`VirtualPositionSensor` rejects (its policy).
    Float only (that NaN policy is a float branch; ``ToAutoDiffXd()`` raises ``RuntimeError``).

    A mismatched valve model (the sensor's error budget, docs/decisions/hydraulic-loops.md) is
    ``flow_scale = (s_+, s_-)``: the modelled flows are multiplied by ``s_+`` while the valve
    extends (``u > 0``) and by ``s_-`` while it retracts (``u < 0``); ``(1.05, 1.05)`` is a
    model 5 % stronger than the valve, ``(1.05, 0.95)`` an error that differs by direction.

    Parameters
    ----------
    cylinder : HydraulicCylinderParameters, optional
        Table 4.1 (default).
    flow_scale : (float, float)
        ``(s_+, s_-)`` > 0, dimensionless (default ``(1, 1)``: the plant's own law).
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).
    """

    #: Scalar types this system supports (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, cylinder: HydraulicCylinderParameters | None = None, name: str | None = None,
                 flow_scale=(1.0, 1.0)):
        """Constructor of ValveFlowModel; its parameters are listed in help(ValveFlowModel)."""
        super().__init__()
        apply_name(self, name, "ValveFlowModel")
        self._p = (cylinder if cylinder is not None else HydraulicCylinderParameters()).validate()
        scale = as_vector(f"{name} flow_scale", flow_scale, 2, meaning="[extending u > 0, retracting u < 0]")
        if not np.all(scale > 0.0):
            raise ValueError(f"{name}: flow_scale must be > 0 in both directions, got {scale.tolist()}")
        self._scale = (float(scale[0]), float(scale[1]))
        self._p_in = self.DeclareVectorInputPort("measured_pressures", 2)
        self._uv_in = self.DeclareVectorInputPort("valve_voltage", 1)
        self._out = self.DeclareVectorOutputPort("valve_flows", 2, self._calc)

    def flows(self, pressures, valve_voltage) -> np.ndarray:
        """``[Q_A, Q_B]`` (m³/s) for plain numbers (non-finite in, non-finite out)."""
        p = np.asarray(pressures, dtype=float).reshape(-1)
        if p.size != 2:
            raise DimensionError(f"{system_label(self)}: pressures must have 2 entries [p_A, p_B], got {p.size}")
        uv = float(np.asarray(valve_voltage, dtype=float).reshape(-1)[0])
        if not (np.all(np.isfinite(p)) and np.isfinite(uv)):
            return np.full(2, np.nan)
        u = float(valve_opening(uv, self._p))
        qa, qb = valve_flows(float(p[0]), float(p[1]), u, self._p)
        k = self._scale[0] if u > 0.0 else self._scale[1]
        return k * np.array([float(qa), float(qb)])

    def _calc(self, context, output):
        output.SetFromVector(self.flows(self._p_in.Eval(context), self._uv_in.Eval(context)))
