r"""Single-link manipulator with a flexible joint (thesis §3.4.1, (3.19), Table 3.1).

.. math::

    I \ddot q_1 &= -M g L \sin q_1 - k (q_1 - q_2) + M_{ex}, \\
    J \ddot q_2 &= k (q_1 - q_2) + u,

state ``x = [q1, q1', q2, q2']`` (rad, rad/s): ``q1`` the link angle, ``q2`` the rotor angle,
``u`` the motor torque and ``M_ex`` an external torque on the link (N·m).  Measured
``[x1, x3]``, controlled ``y = x1``.

Erratum (docs/decisions/arm-loop.md): the thesis prints the rotor row as ``x4' = -(k/J)(x1 - x3) + u/J``; the
physics and the printed ``T(x)``, ``a(x)`` need ``x4' = +(k/J)(x1 - x3) + u/J``, used here.

With the nominal parameters, exact linearization of ``y = x1`` gives relative degree 4
(input-state linearization, no internal dynamics), the coordinates ``z = T(x)`` and
``z4' = v = (k/(I J)) u + a(x)`` with the thesis's closed forms (:func:`thesis_transformation`,
:func:`thesis_drift`, :func:`thesis_decoupling`).  The truth of §3.4.1 is
``I_real = 0.75 I`` and ``M_ex = 3 N·mm`` for ``t >= 3 s``; relative to the nominal model that
is ``x2' = f_2(x) + d`` with ``d = -(1/3)[MgL/I sin x1 + k/I (x1 - x3)] + M_ex/I_real``
(:func:`lumped_disturbance`).

One implementation of the dynamics, :func:`arm_derivatives`, serves the Drake plant (every
scalar type), the symbolic model and the disturbance.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pydrake.math as dm
from pydrake.symbolic import Expression, MakeVectorContinuousVariable
from pydrake.systems.framework import LeafSystem_

from .._validation import all_finite, as_real, check_fields, param
from ..errors import NonFiniteError
from .conventions import (ALL_SCALAR_TYPES, define_template_system, document_template_constructor,
                          system_ports)
from .naming import apply_name, system_label

__all__ = ["FlexibleJointArmParameters", "FlexibleJointArm_", "FlexibleJointArm",
           "arm_derivatives", "arm_symbolic", "thesis_transformation", "thesis_drift",
           "thesis_decoupling", "disturbance_gain", "inverse_transformation",
           "lumped_disturbance", "ArmCoordinateMaps_", "ArmCoordinateMaps"]

NUM_STATES = 4


@dataclass
class FlexibleJointArmParameters:
    """Parameters of the flexible-joint arm (thesis Table 3.1, SI units).

    Attributes
    ----------
    link_mass : float
        ``M``, kg (0.2).
    gravity : float
        ``g``, m/s² (9.81).
    center_of_mass : float
        ``L``, distance of the link's centre of mass from the joint, m (0.02).
    link_inertia : float
        ``I``, kg·m² (1.35e-4).
    rotor_inertia : float
        ``J``, kg·m² (2.16e-3).
    stiffness : float
        ``k``, joint stiffness, N·m/rad (7.47).
    """

    link_mass: float = param(0.2, "kg", "Table 3.1 M", low=0.0, low_open=True)
    gravity: float = param(9.81, "m/s^2", "Table 3.1 g", low=0.0)
    center_of_mass: float = param(0.02, "m", "Table 3.1 L", low=0.0, low_open=True)
    link_inertia: float = param(1.35e-4, "kg*m^2", "Table 3.1 I", low=0.0, low_open=True)
    rotor_inertia: float = param(2.16e-3, "kg*m^2", "Table 3.1 J", low=0.0, low_open=True)
    stiffness: float = param(7.47, "N*m/rad", "Table 3.1 k", low=0.0, low_open=True)

    def validate(self) -> "FlexibleJointArmParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "FlexibleJointArmParameters.")

    @property
    def MgL(self) -> float:
        """``M g L``, N·m."""
        return self.link_mass * self.gravity * self.center_of_mass

    def with_link_inertia_factor(self, factor: float) -> "FlexibleJointArmParameters":
        """A copy with ``I`` scaled (the truth of §3.4.1 is ``factor = 0.75``)."""
        factor = as_real("factor", factor, low=0.0, low_open=True)
        return replace(self, link_inertia=factor * self.link_inertia)


def arm_derivatives(p: FlexibleJointArmParameters, x, u, external_torque=0.0) -> np.ndarray:
    """``x'`` of the arm (corrected rotor sign) for any scalar type (float, AutoDiffXd,
    Expression)."""
    x1, x2, x3, x4 = x
    spring = p.stiffness * (x1 - x3)
    return np.array([x2,
                     (-p.MgL * dm.sin(x1) - spring + external_torque) / p.link_inertia,
                     x4,
                     (spring + u) / p.rotor_inertia])


@define_template_system("FlexibleJointArm_")
def FlexibleJointArm_(T):
    """Template over float, AutoDiffXd and Expression; use :data:`FlexibleJointArm` for float."""

    @system_ports(
        inputs=("control", "external_torque"),
        outputs=("state", "measured_output"),
        optional={"external_torque": "always declared; it may stay unconnected (0)"},
        name="FlexibleJointArm",
        aliases=("measured_output",),
    )
    class Impl(LeafSystem_[T]):
        """The flexible-joint arm (§3.4.1) as a Drake system templated on the scalar type.

        .. pydrake_system:: @system_ports

        ``control``: motor torque ``u`` (N·m); ``external_torque``: ``M_ex`` on the link (N·m;
        an unconnected port reads 0); ``state``: ``[q1, q1', q2, q2']``; ``measured_output``:
        ``[q1, q2]`` (rad).  Outputs depend on the state only.  Converts to AutoDiffXd and
        Expression.

        Parameters
        ----------
        params : FlexibleJointArmParameters, optional
            Default: the nominal parameters (the truth of §3.4.1 is
            ``params.with_link_inertia_factor(0.75)``).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        TypeError
            ``params`` is not a FlexibleJointArmParameters.
        NonFiniteError
            (float scalar) when the derivative becomes NaN/inf, naming t, x and u.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, params=None, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            params = FlexibleJointArmParameters() if params is None else params
            if not isinstance(params, FlexibleJointArmParameters):
                raise TypeError("params must be FlexibleJointArmParameters, got "
                                f"{type(params).__name__}")
            self.params = params.validate()
            self._name = name
            apply_name(self, name, "FlexibleJointArm")
            self._u = self.DeclareVectorInputPort("control", 1)
            self._m = self.DeclareVectorInputPort("external_torque", 1)
            self.DeclareContinuousState(NUM_STATES)
            self._x_out = self.DeclareVectorOutputPort(
                "state", NUM_STATES, self._calc_state, prerequisites_of_calc={self.xc_ticket()})
            self._y_out = self.DeclareVectorOutputPort(
                "measured_output", 2, self._calc_measured,
                prerequisites_of_calc={self.xc_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, other._name, converter=converter)

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self._u.Eval(context)[0]
            m_ex = self._m.Eval(context)[0] if self._m.HasValue(context) else 0.0
            xdot = arm_derivatives(self.params, x, u, m_ex)
            if T == float and not all_finite(xdot):
                raise NonFiniteError(f"{system_label(self)}: non-finite derivative at t = "
                                     f"{context.get_time()}, x = {x.tolist()}, u = {u}")
            derivatives.get_mutable_vector().SetFromVector(xdot)

        def _calc_state(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def _calc_measured(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(np.array([x[0], x[2]]))

    return Impl


FlexibleJointArm = FlexibleJointArm_[None]
"""Float instantiation of :class:`FlexibleJointArm_` (``FlexibleJointArm(params, name=None)``)."""
document_template_constructor(FlexibleJointArm_)


def arm_symbolic(p: FlexibleJointArmParameters | None = None):
    """Symbolic nominal model ``(f, g, h, x)`` for :func:`~drake_pio.efl.exact_feedback_linearization`
    (``h = x1``), from :func:`arm_derivatives`."""
    p = FlexibleJointArmParameters() if p is None else p.validate()
    x = MakeVectorContinuousVariable(NUM_STATES, "x")
    xe = [Expression(v) for v in x]
    f = arm_derivatives(p, xe, Expression(0.0))
    f1 = arm_derivatives(p, xe, Expression(1.0))
    g = np.array([[(a - b).Expand()] for a, b in zip(f1, f)], dtype=object)
    return f, g, [Expression(x[0])], x


# --- the thesis's hand-derived closed forms (§3.4.1), the independent reference -----------

def thesis_transformation(p: FlexibleJointArmParameters, x) -> np.ndarray:
    """``z = T(x)`` as printed in §3.4.1."""
    x1, x2, x3, x4 = x
    a, b = p.MgL / p.link_inertia, p.stiffness / p.link_inertia
    return np.array([x1, x2, -a * np.sin(x1) - b * (x1 - x3),
                     -a * np.cos(x1) * x2 - b * (x2 - x4)])


def inverse_transformation(p: FlexibleJointArmParameters, z) -> np.ndarray:
    """``x = T^-1(z)`` (``x̂ = T^-1 ẑ`` in §3.4.1)."""
    z1, z2, z3, z4 = z
    a, b = p.MgL / p.link_inertia, p.stiffness / p.link_inertia
    x3 = z1 + (z3 + a * np.sin(z1)) / b
    x4 = z2 + (z4 + a * np.cos(z1) * z2) / b
    return np.array([z1, z2, x3, x4])


def thesis_drift(p: FlexibleJointArmParameters, x) -> float:
    """``a(x)`` of ``v = (k/(I J)) u + a(x)`` as printed in §3.4.1 (= ``L_f^4 h``)."""
    x1, x2, x3, _ = x
    a = p.MgL / p.link_inertia
    kI, kJ = p.stiffness / p.link_inertia, p.stiffness / p.rotor_inertia
    return (a * np.sin(x1) * (x2 ** 2 + a * np.cos(x1) + kI)
            + kI * (x1 - x3) * (kI + kJ + a * np.cos(x1)))


def thesis_decoupling(p: FlexibleJointArmParameters) -> float:
    """``k/(I J)`` (= ``L_g L_f^3 h``, the 1 x 1 ``Γ``)."""
    return p.stiffness / (p.link_inertia * p.rotor_inertia)


def disturbance_gain(p: FlexibleJointArmParameters, x1) -> float:
    """``c(x) = MgL/I cos x1 + k/I``: ``z4' = v - c(x) d``, so ``ṽ = v - c(x) d`` (3.21)."""
    return p.MgL / p.link_inertia * np.cos(x1) + p.stiffness / p.link_inertia


def lumped_disturbance(nominal: FlexibleJointArmParameters, true: FlexibleJointArmParameters,
                       x, external_torque) -> np.ndarray:
    """The true ``d`` of (3.19): ``x2'_true - x2'_nominal`` along states ``x`` ((N, 4) or (4,)).

    For ``true = nominal.with_link_inertia_factor(0.75)`` it equals the thesis's
    ``-(1/3)[MgL/I sin x1 + k/I (x1 - x3)] + M_ex/I_real``.
    """
    X = np.atleast_2d(np.asarray(x, dtype=float))
    Mex = np.broadcast_to(np.asarray(external_torque, dtype=float), (X.shape[0],))
    d = np.array([arm_derivatives(true, xi, 0.0, m)[1] - arm_derivatives(nominal, xi, 0.0)[1]
                  for xi, m in zip(X, Mex)])
    return d if np.ndim(x) > 1 else d[0]


@define_template_system("ArmCoordinateMaps_")
def ArmCoordinateMaps_(T):
    """Template over float, AutoDiffXd and Expression; use :data:`ArmCoordinateMaps` for float."""

    @system_ports(
        inputs=("measured_angles", "estimated_z", "estimated_disturbance", "shifted_input"),
        outputs=("measured_z", "state_estimate", "linearized_input"),
        name="ArmCoordinateMaps",
    )
    class Impl(LeafSystem_[T]):
        """The nonlinear maps around the arm's observer (§3.4.1), one system.

        .. pydrake_system:: @system_ports

        Inputs (sizes): ``measured_angles`` (2) ``[x1, x3]`` in rad, ``estimated_z`` (4) the
        observer's ``ẑ``, ``estimated_disturbance`` (1) ``d̂``, ``shifted_input`` (1) ``ṽ``.
        Outputs:

        * ``measured_z = [z1, z3](x1, x3)`` — ``z1 = x1``, ``z3 = -MgL/I sin x1 - k/I (x1 - x3)``;
        * ``state_estimate = x̂ = T^-1(ẑ)``;
        * ``linearized_input = v = ṽ + c(x̂1) d̂`` (inverse of ``ṽ = v - c(x) d``, (3.21)),
          so ``u = (I J/k)[ṽ - a(x̂) + c(x̂1) d̂]`` once (3.3) is applied to ``v``.
        All with the nominal parameters.  Every output has direct feedthrough from the inputs it
        names.  Converts to AutoDiffXd and Expression (the maps are smooth; the non-finite check
        runs on float only).

        Parameters
        ----------
        params : FlexibleJointArmParameters
            The nominal parameters (Table 3.1).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        TypeError
            ``params`` is not a FlexibleJointArmParameters.
        NonFiniteError
            When an output would be NaN/inf, naming t and the offending signal.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, params, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            label = apply_name(self, name, "ArmCoordinateMaps")
            if not isinstance(params, FlexibleJointArmParameters):
                raise TypeError(f"{label}: params must be FlexibleJointArmParameters, got "
                                f"{type(params).__name__}")
            self.params = params
            self._y = self.DeclareVectorInputPort("measured_angles", 2)
            self._z = self.DeclareVectorInputPort("estimated_z", 4)
            self._d = self.DeclareVectorInputPort("estimated_disturbance", 1)
            self._vt = self.DeclareVectorInputPort("shifted_input", 1)
            self._zm_out = self.DeclareVectorOutputPort("measured_z", 2, self._calc_zm,
                                                        prerequisites_of_calc={self._y.ticket()})
            self._x_out = self.DeclareVectorOutputPort("state_estimate", 4, self._calc_x,
                                                       prerequisites_of_calc={self._z.ticket()})
            self._v_out = self.DeclareVectorOutputPort(
                "linearized_input", 1, self._calc_v,
                prerequisites_of_calc={self._z.ticket(), self._d.ticket(), self._vt.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other.params, converter=converter)

        def _check(self, context, what, val):
            if T == float and not all_finite(val):
                raise NonFiniteError(f"{system_label(self)}: non-finite {what} at t = "
                                     f"{context.get_time()}: {np.asarray(val).tolist()}")
            return val

        def _calc_zm(self, context, output):
            x1, x3 = self._y.Eval(context)
            z = thesis_transformation(self.params, [x1, 0.0, x3, 0.0])
            output.SetFromVector(self._check(context, "measured z", np.array([z[0], z[2]])))

        def _calc_x(self, context, output):
            output.SetFromVector(self._check(context, "state estimate",
                                             inverse_transformation(self.params,
                                                                              self._z.Eval(context))))

        def _calc_v(self, context, output):
            z1 = self._z.Eval(context)[0]
            v = self._vt.Eval(context)[0] + disturbance_gain(self.params, z1) * \
                self._d.Eval(context)[0]
            output.SetFromVector(self._check(context, "linearized input", np.array([v])))

    return Impl


ArmCoordinateMaps = ArmCoordinateMaps_[None]
"""Float instantiation of :class:`ArmCoordinateMaps_` (``ArmCoordinateMaps(params, name=None)``)."""
document_template_constructor(ArmCoordinateMaps_)
