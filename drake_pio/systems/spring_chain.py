r"""The nonlinear 3-mass spring chain of thesis §3.4.2, equation (3.22).

.. math::

    m\ddot x_1 &= k(-2x_1 + x_2) + k_p[-x_1^3 + (x_2 - x_1)^3] + u_1 + d_1, \\
    m\ddot x_2 &= k(x_1 - 2x_2 + x_3) + k_p[(x_3 - x_2)^3 - (x_2 - x_1)^3] + u_2 + d_2, \\
    m\ddot x_3 &= k(x_2 - x_3) + k_p(x_2 - x_3)^3 + d_3,

measured ``y_meas = [x1, x2, x3]``, controlled ``y = [x1, x3]``.  The state is ordered as the
thesis's (3.18), positions first: ``x = [x1, x2, x3, x1', x2', x3']`` (m, m/s).

Each force enters the mass of the same index: ``d1`` and ``u1`` act on mass 1, ``d2`` and ``u2``
on mass 2, ``d3`` (unactuated) on mass 3.  The truth disturbances (§3.4.2) are
``d1 = 5 N``, ``d2 = 10 sin(5t) N``, ``d3 = 20 sin(10t) N``.

Exact feedback linearization of the nominal model (``d = 0``) gives the relative degrees 2 (for
``y1 = x1``) and 4 (for ``y2 = x3``), a diagonal decoupling matrix
``Γ(x) = diag(1/m, (k + 3 k_p (x2 - x3)^2)/m^2)`` and the thesis's laws (3.25)–(3.26).
``Σ r_i = 6 = n``: there are **no** internal dynamics.  The thesis's "remaining zero dynamics
ẍ2 = …" are not internal: ``δ = x2 - x3`` follows from ``y2'' = (k δ + k_p δ^3)/m`` (monotone
in ``δ``) and ``δ'`` from ``y2'''``, so ``ξ = [y1, y1', y2, y2', y2'', y2''']`` is a full
coordinate change.  Two errata (docs/decisions/thesis.md §7):

* (3.23) reads ``y1' = v1 + d1/m``; it is ``y1'' = v1 + d1/m`` (the print lost a dot).
* (3.24) gives ``η2 = [k/m + 3k_p/m (x2 - x3)^2] (d2 - d3)/m``; the true transformed disturbance
  also holds ``d3''/m`` (``y2 = x3`` is differentiated four times and ``d3`` enters ``x3''``).
  :func:`true_transformed_disturbances` computes the full one.

This module holds the one implementation of (3.22) (:func:`spring_chain_accelerations`),
used by the Drake plant, by the symbolic ``f, g, h`` (:func:`spring_chain_symbolic`) and by the
true transformed disturbances, plus the thesis's hand-derived closed forms (3.25)–(3.26)
(:func:`thesis_linearizing_control`) as the independent reference for the automatic derivation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pydrake.math as dm
from pydrake.symbolic import Expression, Jacobian, MakeVectorContinuousVariable
from pydrake.systems.framework import LeafSystem_

from .._validation import all_finite, as_matrix, as_vector, check_fields, param
from ..errors import NonFiniteError
from .conventions import (ALL_SCALAR_TYPES, define_template_system, document_template_constructor,
                          system_ports)
from .naming import apply_name, system_label

NUM_MASSES = 3
NUM_STATES = 6
NUM_INPUTS = 2


@dataclass
class SpringChainParameters:
    """Physical parameters of the chain (thesis §3.4.2, text below (3.22)).

    Attributes
    ----------
    mass : float
        Mass of each of the three bodies ``m``, kg (0.5).
    stiffness : float
        Linear spring stiffness ``k``, N/m (217.0).
    cubic_stiffness : float
        Cubic spring coefficient ``k_p``, N/m³ (63.5).
    """

    mass: float = param(0.5, "kg", "§3.4.2 m, below (3.22)", low=0.0, low_open=True)
    stiffness: float = param(217.0, "N/m", "§3.4.2 k, below (3.22)", low=0.0, low_open=True)
    cubic_stiffness: float = param(63.5, "N/m^3", "§3.4.2 k_p, below (3.22)", low=0.0)

    def validate(self) -> "SpringChainParameters":
        """Check every field against its declaration (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "SpringChainParameters.")


@dataclass
class SpringChainDisturbances:
    r"""The truth disturbance forces ``d_i(t)`` on the three masses (thesis §3.4.2).

    ``d1 = d1_offset``, ``d2 = d2_amplitude sin(d2_frequency t)``,
    ``d3 = d3_amplitude sin(d3_frequency t)`` (N; frequencies in rad/s).  Unknown to every
    controller; :meth:`none` is the nominal case (Fig. 3.6).
    """

    d1_offset: float = param(5.0, "N", "§3.4.2 d1 = 5")
    d2_amplitude: float = param(10.0, "N", "§3.4.2 d2 = 10 sin(5t)")
    d2_frequency: float = param(5.0, "rad/s", "§3.4.2 d2 = 10 sin(5t)")
    d3_amplitude: float = param(20.0, "N", "§3.4.2 d3 = 20 sin(10t)")
    d3_frequency: float = param(10.0, "rad/s", "§3.4.2 d3 = 20 sin(10t)")

    @staticmethod
    def none() -> "SpringChainDisturbances":
        """All disturbances zero (the perfect nominal model of Fig. 3.6)."""
        return SpringChainDisturbances(0.0, 0.0, 0.0, 0.0, 0.0)

    def validate(self) -> "SpringChainDisturbances":
        """Check every field is a finite number (docs/decisions/parameters.md); return ``self``."""
        return check_fields(self, "SpringChainDisturbances.")

    def value(self, t):
        """``[d1, d2, d3]`` at time ``t`` (float, array of times, AutoDiffXd or Expression)."""
        sin = dm.sin if not isinstance(t, np.ndarray) else np.sin
        return [self.d1_offset + 0.0 * t,
                self.d2_amplitude * sin(self.d2_frequency * t),
                self.d3_amplitude * sin(self.d3_frequency * t)]

    def second_derivative(self, t):
        """``[d1'', d2'', d3'']`` at time ``t`` (N/s²)."""
        sin = dm.sin if not isinstance(t, np.ndarray) else np.sin
        return [0.0 * t,
                -self.d2_amplitude * self.d2_frequency ** 2 * sin(self.d2_frequency * t),
                -self.d3_amplitude * self.d3_frequency ** 2 * sin(self.d3_frequency * t)]


def spring_chain_accelerations(x, u, d, parameters: SpringChainParameters):
    """Accelerations ``[x1'', x2'', x3'']`` of (3.22) — the one implementation of the model.

    ``x`` holds at least the three positions; ``u = [u1, u2]`` (N) and ``d = [d1, d2, d3]`` (N).
    Works on any scalar type (float, numpy arrays of samples, AutoDiffXd, Expression).
    """
    m, k, kp = parameters.mass, parameters.stiffness, parameters.cubic_stiffness
    x1, x2, x3 = x[0], x[1], x[2]
    a1 = (k * (-2 * x1 + x2) + kp * (-x1 ** 3 + (x2 - x1) ** 3) + u[0] + d[0]) / m
    a2 = (k * (x1 - 2 * x2 + x3) + kp * ((x3 - x2) ** 3 - (x2 - x1) ** 3) + u[1] + d[1]) / m
    a3 = (k * (x2 - x3) + kp * (x2 - x3) ** 3 + d[2]) / m
    return [a1, a2, a3]


@define_template_system("SpringChain_")
def SpringChain_(T):
    """Template over float, AutoDiffXd and Expression; use :data:`SpringChain` for float."""

    @system_ports(
        inputs=("control",),
        outputs=("state", "measured_output", "controlled_output", "disturbance"),
        name="SpringChain",
        aliases=("measured_output", "controlled_output"),
    )
    class Impl(LeafSystem_[T]):
        r"""The 3-mass nonlinear spring chain (3.22) with its truth disturbances.

        .. pydrake_system:: @system_ports

        ``control`` is ``u = [u1, u2]`` (N); ``state`` is ``[x1, x2, x3, x1', x2', x3']``;
        ``measured_output`` ``[x1, x2, x3]`` (m); ``controlled_output`` ``[x1, x3]`` (m);
        ``disturbance`` the truth ``[d1, d2, d3](t)`` (N), for logging only.  No output has
        direct feedthrough.

        Parameters
        ----------
        parameters : SpringChainParameters, optional
            ``m, k, k_p`` (defaults: the thesis's values).
        disturbances : SpringChainDisturbances, optional
            The truth disturbance forces (default: none, the nominal plant).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        NonFiniteError
            (float instantiation) when the state or the input is NaN/inf, naming t and x.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, disturbances=None, *, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            apply_name(self, name, "SpringChain")
            self._parameters = (parameters or SpringChainParameters()).validate()
            self._disturbances = (disturbances or SpringChainDisturbances.none()).validate()
            self._control = self.DeclareVectorInputPort("control", NUM_INPUTS)
            self.DeclareContinuousState(NUM_MASSES, NUM_MASSES, 0)
            xc = {self.xc_ticket()}
            self._state = self.DeclareVectorOutputPort(
                "state", NUM_STATES, self._calc_state, prerequisites_of_calc=xc)
            self._measured = self.DeclareVectorOutputPort(
                "measured_output", NUM_MASSES, self._calc_measured, prerequisites_of_calc=xc)
            self._controlled = self.DeclareVectorOutputPort(
                "controlled_output", 2, self._calc_controlled, prerequisites_of_calc=xc)
            self._disturbance = self.DeclareVectorOutputPort(
                "disturbance", NUM_MASSES, self._calc_disturbance,
                prerequisites_of_calc={self.time_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._parameters, other._disturbances, converter=converter)

        @property
        def parameters(self) -> SpringChainParameters:
            return self._parameters

        @property
        def disturbances(self) -> SpringChainDisturbances:
            return self._disturbances

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().CopyToVector()
            u = self._control.Eval(context)
            t = context.get_time()
            if T is float and not (all_finite(x) and all_finite(u)):
                raise NonFiniteError(f"{system_label(self)}: non-finite state or control at t = {t:.6g} s: "
                                     f"x = {x}, u = {u}")
            a = spring_chain_accelerations(x, u, self._disturbances.value(t), self._parameters)
            derivatives.get_mutable_vector().SetFromVector(np.array([x[3], x[4], x[5], *a]))

        def _calc_state(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector())

        def _calc_measured(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[:3])

        def _calc_controlled(self, context, output):
            x = context.get_continuous_state_vector().CopyToVector()
            output.SetFromVector(np.array([x[0], x[2]]))

        def _calc_disturbance(self, context, output):
            output.SetFromVector(np.array(self._disturbances.value(context.get_time())))

    return Impl


SpringChain = SpringChain_[None]
document_template_constructor(SpringChain_)
"""The float instantiation of :func:`SpringChain_`."""

def spring_chain_symbolic(parameters: SpringChainParameters | None = None):
    r"""The nominal model (``d = 0``) as symbolic ``f(x), g(x), h(x)`` for exact feedback linearization.

    Returns
    -------
    f : (6,) ndarray of Expression
        Drift ``[x1', x2', x3', a1(x, 0), a2(x, 0), a3(x, 0)]`` of (3.22).
    g : (6, 2) ndarray of Expression
        Input matrix (constant: ``1/m`` on rows 4 and 5).
    h : (2,) ndarray of Expression
        Controlled output ``[x1, x3]``.
    x : (6,) ndarray of Variable
        The state variables ``x(0) … x(5)``.
    """
    p = (parameters or SpringChainParameters()).validate()
    x = MakeVectorContinuousVariable(NUM_STATES, "x")
    u = MakeVectorContinuousVariable(NUM_INPUTS, "u")
    xe = np.array([Expression(xi) for xi in x])
    a = spring_chain_accelerations(xe, [Expression(u[0]), Expression(u[1])], [0.0, 0.0, 0.0], p)
    xdot = np.array([xe[3], xe[4], xe[5], *a])
    g = Jacobian(xdot, u)
    zero_u = {ui: Expression(0.0) for ui in u}
    f = np.array([e.Substitute(zero_u).Expand() for e in xdot])
    h = np.array([xe[0], xe[2]])
    return f, g, h, x


def _coupling(x, p: SpringChainParameters):
    """``k/m + 3 k_p/m (x2 - x3)^2`` — the factor of (3.24) and (3.26)."""
    return p.stiffness / p.mass + 3 * p.cubic_stiffness / p.mass * (x[1] - x[2]) ** 2


def thesis_linearizing_control(x, v, parameters: SpringChainParameters | None = None) -> np.ndarray:
    r"""The thesis's hand-derived linearizing inputs (3.25)–(3.26), transcribed as printed.

    .. math::

        u_1 &= m\,[v_1 - \tfrac{k}{m}(-2x_1 + x_2) - \tfrac{k_p}{m}(-x_1^3 + (x_2 - x_1)^3)], \\
        u_2 &= \frac{m}{c(x)}\Big\{v_2 - c(x)\big[\tfrac{k}{m}(x_1 - 3x_2 + 2x_3)
              + \tfrac{k_p}{m}(2(x_3 - x_2)^3 - (x_2 - x_1)^3)\big]
              - 6\tfrac{k_p}{m}(x_2 - x_3)(x_2' - x_3')^2\Big\},

    ``c(x) = k/m + 3k_p/m (x_2 - x_3)^2``.  The independent reference against which the
    automatic derivation is tested; not used by the controllers.

    Parameters
    ----------
    x : (6,) or (N, 6) array_like
        States ``[x1, x2, x3, x1', x2', x3']``.
    v : (2,) or (N, 2) array_like
        New inputs ``[v1, v2]`` of the linearized chain.

    Returns
    -------
    (2,) or (N, 2) ndarray
        ``[u1, u2]``, N.
    """
    p = (parameters or SpringChainParameters()).validate()
    X = np.atleast_2d(np.asarray(x, dtype=float))
    V = np.atleast_2d(np.asarray(v, dtype=float))
    m, k, kp = p.mass, p.stiffness, p.cubic_stiffness
    x1, x2, x3, x2d, x3d = X[:, 0], X[:, 1], X[:, 2], X[:, 4], X[:, 5]
    u1 = m * (V[:, 0] - k / m * (-2 * x1 + x2) - kp / m * (-x1 ** 3 + (x2 - x1) ** 3))
    c = _coupling(X.T, p)
    u2 = m / c * (V[:, 1]
                  - c * (k / m * (x1 - 3 * x2 + 2 * x3) + kp / m * (2 * (x3 - x2) ** 3 - (x2 - x1) ** 3))
                  - 6 * kp / m * (x2 - x3) * (x2d - x3d) ** 2)
    U = np.stack([u1, u2], axis=1)
    return U[0] if np.ndim(x) == 1 else U


def thesis_decoupling_matrix(x, parameters: SpringChainParameters | None = None) -> np.ndarray:
    """``Γ(x) = diag(1/m, c(x)/m)``, read off (3.25)–(3.26) (the factors multiplying ``u``)."""
    p = (parameters or SpringChainParameters()).validate()
    X = np.asarray(x, dtype=float)
    return np.diag([1.0 / p.mass, _coupling(X, p) / p.mass])


def third_observer_input(y_meas, u, parameters: SpringChainParameters | None = None):
    r"""The known input ``v3`` of the third PI-Observer (3.29), the nominal acceleration of mass 2.

    ``v3 = (1/m)[k(x1 - 2x2 + x3) + k_p((x3 - x2)^3 - (x2 - x1)^3) + u2]`` (docs/decisions/thesis.md §7; the print's
    leading ``k/m`` is a typo), from the measured positions and the applied input; the
    observer's unknown input is then ``η3 = d2/m``.  Rows of samples are accepted.
    """
    p = (parameters or SpringChainParameters()).validate()
    Y = np.atleast_2d(np.asarray(y_meas, dtype=float))
    U = np.atleast_2d(np.asarray(u, dtype=float))
    v3 = spring_chain_accelerations(Y.T, U.T, [0.0, 0.0, 0.0], p)[1]
    return v3[0] if np.ndim(y_meas) == 1 else v3


def true_transformed_disturbances(t, x, u, v, parameters: SpringChainParameters | None = None,
                                  disturbances: SpringChainDisturbances | None = None):
    r"""The true transformed disturbances ``η_i = y_i^(r_i) - v_i`` along a trajectory (Fig. 3.9).

    ``y1'' = x1''`` and ``y2^(4) = x3''''`` are computed exactly from the true state, the applied
    input and the truth disturbances:

    .. math::

        x_3^{(4)} = \tfrac{1}{m}\big[(k + 3k_p δ^2)(\ddot x_2 - \ddot x_3)
                    + 6k_p δ\,\dot δ^2 + \ddot d_3\big],\quad δ = x_2 - x_3,

    so ``η2`` includes the ``d3''/m`` term that (3.24) omits, and every part of ``v`` that the
    linearizing law fails to cancel (it runs on estimated velocities).  ``η3 = x2'' - v3``.

    Parameters
    ----------
    t : (N,) array_like
        Sample times, s.
    x : (N, 6) array_like
        True states.
    u : (N, 2) array_like
        Applied inputs, N.
    v : (N, 2) array_like
        The controller's new inputs ``[v1, v2]`` (m/s², m/s⁴).

    Returns
    -------
    eta : (N, 3) ndarray
        ``[η1, η2, η3]``.
    eta2_printed : (N,) ndarray
        (3.24)'s ``[k/m + 3k_p/m δ²](d2 - d3)/m``, for comparison.
    """
    p = (parameters or SpringChainParameters()).validate()
    dist = disturbances or SpringChainDisturbances.none()
    t = as_vector("t", t)
    n = t.size
    X = as_matrix("x", x, n, NUM_STATES, rows_meaning="one per sample of t",
                  cols_meaning="states [x1, x2, x3, x1', x2', x3']")
    U = as_matrix("u", u, n, NUM_INPUTS, rows_meaning="one per sample of t", cols_meaning="[u1, u2]")
    V = as_matrix("v", v, n, 2, rows_meaning="one per sample of t", cols_meaning="[v1, v2]")
    d = dist.value(t)
    d = [np.broadcast_to(di, t.shape) for di in d]
    dd3 = dist.second_derivative(t)[2]
    a = spring_chain_accelerations(X.T, U.T, d, p)
    m, k, kp = p.mass, p.stiffness, p.cubic_stiffness
    delta, delta_dot = X[:, 1] - X[:, 2], X[:, 4] - X[:, 5]
    y2_4 = ((k + 3 * kp * delta ** 2) * (a[1] - a[2]) + 6 * kp * delta * delta_dot ** 2 + dd3) / m
    v3 = third_observer_input(X[:, :3], U, p)
    eta = np.stack([a[0] - V[:, 0], y2_4 - V[:, 1], a[1] - v3], axis=1)
    eta2_printed = _coupling(X.T, p) * (d[1] - d[2]) / m
    return eta, eta2_printed


def recovered_disturbance_forces(x, eta_hat, parameters: SpringChainParameters | None = None):
    r"""The forces ``d1, d2, d3`` computed from the estimates ``η̂1, η̂2, η̂3`` (Fig. 3.9).

    The thesis "calculates the disturbances from the estimations" by inverting (3.23), (3.29)
    and (3.24):

    .. math::

        \hat d_1 = m\hat η_1,\qquad \hat d_2 = m\hat η_3,\qquad
        \hat d_3 = \hat d_2 - \frac{m^2\,\hat η_2}{k + 3k_p (x_2 - x_3)^2}.

    The last inversion inherits the erratum of (3.24): the true ``η2`` also holds ``d3''/m``
    (:func:`true_transformed_disturbances`), so for ``d3 = A sin ωt`` the recovered ``d̂3``
    is ``d3 (1 + m ω² / (k + 3k_p δ²))`` — 1.23 for ``ω = 10 rad/s`` (23 % too large); the
    measured factor is in :mod:`drake_pio.scenarios.spring_chain`.  ``d̂1`` and ``d̂2`` carry
    only the estimation error (docs/decisions/chapter3.md, "Fig. 3.9").

    Parameters
    ----------
    x : (N, 6) array_like
        States; only the measured positions ``x2, x3`` are used (m).
    eta_hat : (N, 3) array_like
        ``[η̂1, η̂2, η̂3]`` (m/s², m/s⁴, m/s²) from observers (3.27), (3.28), (3.29).
    parameters : SpringChainParameters, optional

    Returns
    -------
    (N, 3) ndarray
        ``[d̂1, d̂2, d̂3]``, N.
    """
    p = (parameters or SpringChainParameters()).validate()
    E = np.atleast_2d(np.asarray(eta_hat, dtype=float))
    if E.ndim != 2 or E.shape[1] != 3:
        raise ValueError(f"recovered_disturbance_forces: eta_hat must have shape (N, 3), got "
                         f"{np.shape(eta_hat)}")
    X = as_matrix("x", x, E.shape[0], NUM_STATES, rows_meaning="one per row of eta_hat",
                  cols_meaning="states [x1, x2, x3, x1', x2', x3']")
    m = p.mass
    d1, d2 = m * E[:, 0], m * E[:, 2]
    d3 = d2 - m * E[:, 1] / _coupling(X.T, p)
    return np.stack([d1, d2, d3], axis=1)


@define_template_system("SpringChainEstimateMaps_")
def SpringChainEstimateMaps_(T):
    """Template over float, AutoDiffXd and Expression; use :data:`SpringChainEstimateMaps`."""

    @system_ports(
        inputs=("measured_output", "chain_estimate", "second_mass_estimate", "control"),
        outputs=("state_estimate", "third_observer_input"),
        name="SpringChainEstimateMaps",
    )
    class Impl(LeafSystem_[T]):
        r"""The chain's state reconstruction and the third observer's input (§3.4.2, (3.29)).

        .. pydrake_system:: @system_ports

        Inputs (sizes): ``measured_output`` (3) ``[x1, x2, x3]`` in m, ``chain_estimate`` (6),
        ``second_mass_estimate`` (2), ``control`` (2) the applied ``u`` in N.  Outputs:

        * ``state_estimate`` ``x̂ = [x1, x2, x3, ŷ1', x̂2', ŷ2']`` — the measured positions, the
          velocity estimates of the first and second observers (3.27)–(3.28) (``chain_estimate``
          is ``[ŷ1, ŷ1', ŷ2, ŷ2', ŷ2'', ŷ2''']``, ``y = [x1, x3]``) and of the third (3.29)
          (``second_mass_estimate`` is ``[x̂2, x̂2']``).  This is what the linearizing laws
          (3.25)–(3.26) are evaluated at.
        * ``third_observer_input`` ``v3 = (1/m)[k(x1 - 2x2 + x3) + k_p((x3-x2)^3 - (x2-x1)^3) + u2]``
          (:func:`third_observer_input`), from the measured positions and the applied ``u``.

        Both outputs have direct feedthrough from the inputs they use.  Converts to AutoDiffXd and
        Expression (the non-finite check runs on float only).

        Parameters
        ----------
        parameters : SpringChainParameters, optional
            The nominal ``m, k, k_p`` (default: the thesis's values).
        name : str, optional
            System name; ``None`` (default) leaves Drake's unique default
            (docs/decisions/drake-conventions.md).

        Raises
        ------
        NonFiniteError
            When an output would be NaN/inf, naming t and the offending signal.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, parameters=None, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._parameters = (parameters or SpringChainParameters()).validate()
            apply_name(self, name, "SpringChainEstimateMaps")
            self._y = self.DeclareVectorInputPort("measured_output", NUM_MASSES)
            self._xi = self.DeclareVectorInputPort("chain_estimate", 6)
            self._c = self.DeclareVectorInputPort("second_mass_estimate", 2)
            self._u = self.DeclareVectorInputPort("control", NUM_INPUTS)
            self._x_hat = self.DeclareVectorOutputPort(
                "state_estimate", NUM_STATES, self._calc_state_estimate,
                prerequisites_of_calc={self._y.ticket(), self._xi.ticket(), self._c.ticket()})
            self._v3 = self.DeclareVectorOutputPort(
                "third_observer_input", 1, self._calc_v3,
                prerequisites_of_calc={self._y.ticket(), self._u.ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._parameters, converter=converter)

        def _checked(self, context, what, value):
            if T == float and not all_finite(value):
                raise NonFiniteError(f"{system_label(self)}: non-finite {what} at t = "
                                     f"{context.get_time():.6g} s: {np.asarray(value).tolist()}")
            return value

        def _calc_state_estimate(self, context, output):
            y, xi, c = self._y.Eval(context), self._xi.Eval(context), self._c.Eval(context)
            output.SetFromVector(self._checked(context, "state estimate",
                                               np.array([y[0], y[1], y[2], xi[1], c[1], xi[3]])))

        def _calc_v3(self, context, output):
            y, u = self._y.Eval(context), self._u.Eval(context)
            v3 = spring_chain_accelerations(y, u, (0.0, 0.0, 0.0), self._parameters)[1]
            output.SetFromVector(self._checked(context, "third observer input v3", np.array([v3])))

    return Impl


SpringChainEstimateMaps = SpringChainEstimateMaps_[None]
"""Float instantiation of :class:`SpringChainEstimateMaps_`."""
document_template_constructor(SpringChainEstimateMaps_)
