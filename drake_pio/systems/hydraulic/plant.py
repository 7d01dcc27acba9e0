r"""The Drake systems of the hydraulic differential cylinder (4.1) and its proportional valve (thesis §4.1).

:class:`HydraulicCylinder_` (the plant), :class:`ProportionalValve_` (dead zone, square law,
saturation) and :class:`ValveInverse_` (a controller's opening to the valve voltage).  The
model they evaluate, its parameters (Table 4.1) and the decisions behind it are in
:mod:`drake_pio.systems.hydraulic.model`.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector_, LeafSystem_

from ..._validation import as_real
from ...errors import NonFiniteError
from ..conventions import (ALL_SCALAR_TYPES, define_template_system, document_template_constructor,
                           system_ports)
from ..naming import apply_name, system_label
from .model import (NUM_STATES, PRESSURE_STATE_SCALE, _STATE_SCALE, EndStopParameters,
                    HydraulicCylinderParameters, PassiveCylinderDynamics, _max0, bulk_modulus,
                    passive_cylinder_rates,
                    chamber_volumes, cylinder_vector_fields, disturbance_force, moving_mass,
                    validate_cylinder_state, valve_flows, valve_opening, valve_voltage_for_opening)

@define_template_system("HydraulicCylinder_")
def HydraulicCylinder_(T):
    """Template over float, AutoDiffXd and Expression; use :data:`HydraulicCylinder` for float."""

    @system_ports(
        inputs=("valve_opening", "external_force"),
        outputs=("state", "measured_output", "valve_flows", "disturbance_force"),
        optional={"external_force": "built without external_force_input=True"},
        name="HydraulicCylinder",
        aliases=("measured_output",),
    )
    class Impl(LeafSystem_[T]):
        r"""The full nonlinear differential cylinder (4.1) with friction, ``f_syn`` and end stops.

        .. pydrake_system:: @system_ports

        The context's continuous state is ``[x1, x2, p_A/1e6, p_B/1e6]`` (pressures in MPa, see
        :data:`PRESSURE_STATE_SCALE`); use :meth:`set_initial_state` / :meth:`get_state` (SI).
        ``valve_opening`` is ``u = x_v,effect / x_v,max`` (``[-1, 1]``; not clipped here — the
        :class:`ProportionalValve_` saturates); ``state`` ``[x1, x2, x3, x4]`` (m, m/s, Pa, Pa);
        ``measured_output`` ``[x1, x3, x4]``; ``valve_flows`` ``[Q_A u, Q_B u]`` (m³/s, into the
        chambers; direct feedthrough of ``u``); ``disturbance_force`` ``f_d`` (N), for logging.

        Parameters
        ----------
        parameters : HydraulicCylinderParameters, optional
            Table 4.1 (default).
        friction : FrictionParameters or None
            Friction (default: none).
        passive_cylinder : PassiveCylinderParameters or None
            The opposing passive cylinder ``f_syn`` (default: none).
        end_stops : EndStopParameters or None
            End stops (default: ``EndStopParameters()``; ``None`` removes them, for the derivation).
        added_mass : float
            Mass uncertainty ``Δm`` carried by the real cart, kg (Table 4.2: 0 or 150).
        external_force_input : bool
            Declare an ``external_force`` input port (N, added to ``f_d``), e.g. for a
            :class:`PassiveCylinder_` with its own dynamics as ``f_syn`` (default False).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        ValueError
            Non-finite or out-of-range parameters (at construction); out-of-stroke position or
            negative pressure in :meth:`set_initial_state`.
        NonFiniteError
            (float) when the state or the input is NaN/inf during a simulation, naming t and x.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, friction=None, passive_cylinder=None,
                       end_stops=EndStopParameters(), added_mass=0.0, external_force_input=False,
                       *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            apply_name(self, name, "HydraulicCylinder")
            self._p = (parameters if parameters is not None else HydraulicCylinderParameters()).validate()
            self._friction = friction.validate() if friction is not None else None
            self._passive = passive_cylinder.validate() if passive_cylinder is not None else None
            self._stops = end_stops.validate() if end_stops is not None else None
            self._added_mass = as_real("HydraulicCylinder added_mass", added_mass, low=-self._p.basic_mass,
                                       low_open=True)
            self._u = self.DeclareVectorInputPort("valve_opening", 1)
            self._external = bool(external_force_input)
            self._f_ext = self.DeclareVectorInputPort("external_force", 1) if self._external else None
            self.DeclareContinuousState(1, 1, 2)          # q = x1, v = x2, z = [p_A, p_B]
            xc = {self.xc_ticket()}
            self._state = self.DeclareVectorOutputPort("state", NUM_STATES, self._calc_state,
                                                       prerequisites_of_calc=xc)
            self._measured = self.DeclareVectorOutputPort("measured_output", 3, self._calc_measured,
                                                          prerequisites_of_calc=xc)
            self._flows = self.DeclareVectorOutputPort("valve_flows", 2, self._calc_flows)
            self._force = self.DeclareVectorOutputPort("disturbance_force", 1, self._calc_force,
                                                       prerequisites_of_calc=xc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, other._friction, other._passive, other._stops,
                            other._added_mass, other._external, converter=converter)

        # read-only views ------------------------------------------------------------------
        @property
        def parameters(self) -> HydraulicCylinderParameters:
            return self._p

        @property
        def friction(self):
            return self._friction

        @property
        def passive_cylinder(self):
            return self._passive

        @property
        def end_stops(self):
            return self._stops

        @property
        def added_mass(self) -> float:
            return self._added_mass

        def get_external_force_input_port(self):
            """The ``external_force`` input (N, added to ``f_d``); only with ``external_force_input=True``."""
            if self._f_ext is None:
                raise ValueError(f"{self.get_name()}: built without external_force_input=True, so it has "
                                 f"no external_force port")
            return self._f_ext

        def set_initial_state(self, context, x0):
            """Set ``x(0)`` (SI units) in this plant's or the root context after checking it
            (:func:`validate_cylinder_state`)."""
            x0 = validate_cylinder_state(x0, self._p, f"{system_label(self)} initial state")
            self.GetMyMutableContextFromRoot(context).SetContinuousState(x0 / _STATE_SCALE)

        def get_state(self, context) -> np.ndarray:
            """The state in SI units ``[m, m/s, Pa, Pa]`` from this plant's (or the root) context."""
            return self.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector() * _STATE_SCALE

        def _x(self, context):
            x = context.get_continuous_state_vector().CopyToVector()
            if T is float:
                return x * _STATE_SCALE
            return np.array([x[0], x[1], x[2] * PRESSURE_STATE_SCALE, x[3] * PRESSURE_STATE_SCALE])

        # dynamics --------------------------------------------------------------------------
        def _xdot(self, x, u):
            """``x'`` in SI units (4.1): ``f + g u`` with the branch of ``sgn u``, plus ``f_d / m``."""
            if isinstance(u, float):
                # A float u selects its branch here: one set of flow gains, volumes and
                # bulk moduli per call (the generic path below evaluates both branches).
                f, g = cylinder_vector_fields(x, self._p, 1 if u >= 0.0 else -1,
                                              added_mass=self._added_mass, clamp_pressure=True)
                fd = disturbance_force(x, self._p, self._friction, self._passive, self._stops)
                m = moving_mass(x[0], self._p, self._added_mass)
                return [f[0], f[1] + fd / m, f[2] + g[2] * u, f[3] + g[3] * u]
            f, _ = cylinder_vector_fields(x, self._p, 1, added_mass=self._added_mass, clamp_pressure=True)
            qa, qb = valve_flows(x[2], x[3], u, self._p)
            va, vb = chamber_volumes(x[0], self._p)
            m = moving_mass(x[0], self._p, self._added_mass)
            fd = disturbance_force(x, self._p, self._friction, self._passive, self._stops)
            ea = bulk_modulus(_max0(x[2]), self._p)
            eb = bulk_modulus(_max0(x[3]), self._p)
            return [f[0], f[1] + fd / m, f[2] + ea / va * qa, f[3] + eb / vb * qb]

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self._x(context)
            u = self._u.Eval(context)[0]
            f_ext = self._f_ext.Eval(context)[0] if self._f_ext is not None else None
            if T is float:
                x, u = x.tolist(), float(u)        # python floats: the fast path of the model functions
                if not (all(map(math.isfinite, x)) and math.isfinite(u)):
                    raise NonFiniteError(f"{system_label(self)}: non-finite state or input at t = "
                                         f"{context.get_time():.6g} s: x = {x}, u = {u}")
            xdot = self._xdot(x, u)
            if f_ext is not None:
                xdot[1] = xdot[1] + f_ext / moving_mass(x[0], self._p, self._added_mass)
            if T is float and not all(map(math.isfinite, xdot)):
                raise NonFiniteError(f"{system_label(self)}: non-finite derivative at t = "
                                     f"{context.get_time():.6g} s: x = {x}, u = {u}, xdot = {xdot}")
            derivatives.get_mutable_vector().SetFromVector(
                np.array([xdot[0], xdot[1], xdot[2] / PRESSURE_STATE_SCALE, xdot[3] / PRESSURE_STATE_SCALE]))


        def _calc_state(self, context, output):
            output.SetFromVector(self._x(context))

        def _calc_measured(self, context, output):
            x = self._x(context)
            output.SetFromVector(np.array([x[0], x[2], x[3]]))

        def _calc_flows(self, context, output):
            x = self._x(context)
            qa, qb = valve_flows(x[2], x[3], self._u.Eval(context)[0], self._p)
            output.SetFromVector(np.array([qa, qb]))

        def _calc_force(self, context, output):
            x = self._x(context)
            output.SetFromVector(np.array([disturbance_force(x, self._p, self._friction, self._passive,
                                                             self._stops)]))

    return Impl


HydraulicCylinder = HydraulicCylinder_[None]
document_template_constructor(HydraulicCylinder_)
"""The float instantiation of :func:`HydraulicCylinder_`."""

@define_template_system("PassiveCylinder_")
def PassiveCylinder_(T):
    """Template of the passive cylinder with dynamics; use :data:`PassiveCylinder` for float."""

    @system_ports(inputs=("cart_state",), outputs=("force",), name="PassiveCylinder")
    class Impl(LeafSystem_[T]):
        r"""The opposing passive cylinder ``f_syn`` with its own states (:class:`PassiveCylinderDynamics`).

        .. pydrake_system:: @system_ports

        ``cart_state`` is the driven cylinder's ``state`` ``[x1, x2, p_A, p_B]`` (only ``x2`` is
        used); the continuous state is ``[p_1, p_2]`` in MPa (:data:`PRESSURE_STATE_SCALE`), starting
        at the precharge; ``force`` is ``f_syn`` (N), a function of the state only (no feedthrough).

        Parameters
        ----------
        parameters : PassiveCylinderDynamics, optional
            The passive cylinder's accumulator, throttle and oil-spring data (default
            :class:`PassiveCylinderDynamics`).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            apply_name(self, name, "PassiveCylinder")
            self._p = (parameters if parameters is not None else PassiveCylinderDynamics()).validate()
            self._x = self.DeclareVectorInputPort("cart_state", NUM_STATES)
            p0 = self._p.precharge_pressure / PRESSURE_STATE_SCALE
            self.DeclareContinuousState(BasicVector_[T]([p0, p0]))
            self._force = self.DeclareVectorOutputPort("force", 1, self._calc_force,
                                                       prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, converter=converter)

        @property
        def parameters(self) -> PassiveCylinderDynamics:
            return self._p

        def _pressures(self, context):
            z = context.get_continuous_state_vector().CopyToVector()
            return [z[0] * PRESSURE_STATE_SCALE, z[1] * PRESSURE_STATE_SCALE]

        def DoCalcTimeDerivatives(self, context, derivatives):
            pr = self._pressures(context)
            if T is float:
                pr = [float(v) for v in pr]
            d1, d2, _ = passive_cylinder_rates(pr, self._x.Eval(context)[1], self._p)
            derivatives.get_mutable_vector().SetFromVector(
                np.array([d1 / PRESSURE_STATE_SCALE, d2 / PRESSURE_STATE_SCALE]))

        def _calc_force(self, context, output):
            pr = self._pressures(context)
            if T is float:
                pr = [float(v) for v in pr]
            output.SetFromVector(np.array([passive_cylinder_rates(pr, 0.0 * pr[0], self._p)[2]]))

    return Impl


document_template_constructor(PassiveCylinder_)
PassiveCylinder = PassiveCylinder_[None]
"""The float instantiation of :func:`PassiveCylinder_`."""

@define_template_system("ProportionalValve_")
def ProportionalValve_(T):
    """Template of the valve's static map; use :data:`ProportionalValve` for float."""

    @system_ports(inputs=("valve_voltage",), outputs=("valve_opening",), name="ProportionalValve")
    class Impl(LeafSystem_[T]):
        r"""The proportional valve: voltage -> opening, dead zone, square law, saturation (below (4.1)).

        .. pydrake_system:: @system_ports

        ``valve_opening = valve_opening(valve_voltage)`` (:func:`valve_opening`), direct
        feedthrough, no state (perfect electrodynamics, as the thesis assumes).

        Parameters
        ----------
        parameters : HydraulicCylinderParameters, optional
            Table 4.1 (default): the valve's dead zone, voltage range and ``x_v,max``.
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            apply_name(self, name, "ProportionalValve")
            self._p = (parameters if parameters is not None else HydraulicCylinderParameters()).validate()
            self._uv = self.DeclareVectorInputPort("valve_voltage", 1)
            self._out = self.DeclareVectorOutputPort("valve_opening", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, converter=converter)

        def _calc(self, context, output):
            output.SetFromVector(np.array([valve_opening(self._uv.Eval(context)[0], self._p)]))

    return Impl


ProportionalValve = ProportionalValve_[None]
document_template_constructor(ProportionalValve_)


@define_template_system("ValveInverse_")
def ValveInverse_(T):
    """Template of the dead-zone inverse; use :data:`ValveInverse` for float."""

    @system_ports(
        inputs=("valve_opening_command",),
        outputs=("valve_voltage",),
        name="ValveInverse",
    )
    class Impl(LeafSystem_[T]):
        r"""The dead-zone inverse of the valve: commanded opening ``u`` -> voltage ``u_v``.

        .. pydrake_system:: @system_ports

        ``valve_voltage = valve_voltage_for_opening(u)`` (:func:`valve_voltage_for_opening`),
        direct feedthrough; ``ProportionalValve ∘ ValveInverse = clip(u, -1, 1)``.

        Parameters
        ----------
        parameters : HydraulicCylinderParameters, optional
            Table 4.1 (default): the valve's dead zone, voltage range and ``x_v,max``.
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        NonFiniteError
            (float) when the command is NaN/inf, naming t.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            apply_name(self, name, "ValveInverse")
            self._p = (parameters if parameters is not None else HydraulicCylinderParameters()).validate()
            self._u = self.DeclareVectorInputPort("valve_opening_command", 1)
            self._out = self.DeclareVectorOutputPort("valve_voltage", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, converter=converter)

        def _calc(self, context, output):
            u = self._u.Eval(context)[0]
            if T is float and not np.isfinite(u):
                raise NonFiniteError(f"{system_label(self)}: non-finite opening command u = {u} at t = "
                                     f"{context.get_time():.6g} s")
            output.SetFromVector(np.array([valve_voltage_for_opening(u, self._p)]))

    return Impl


ValveInverse = ValveInverse_[None]
document_template_constructor(ValveInverse_)
