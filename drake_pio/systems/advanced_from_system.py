r"""The Advanced PI-Observer (thesis §2.4, Fig. 2.3) whose bank members run a Drake System's
own nonlinear model — the adaptive-q counterpart of
:func:`~drake_pio.systems.from_system.pi_observer_from_system`.

Each member ``i ∈ {l, m, r}`` is the nonlinear PI-Observer of ``from_system`` with the gain
of its q on the lattice of :func:`~drake_pio.design.q_lattice`:

.. math::  \dot z_i = \begin{bmatrix} f(\hat x_i, u, \hat d_i) \\ V \hat d_i \end{bmatrix}
           + L(q_i)\,(y - \hat y_i),\qquad \hat y_i = C h(\hat x_i, u),

(discrete: ``z_i[k+1] = Φ_T(z_i[k], u[k]) + K(q_i) (y[k] − ŷ_i[k])``), the gains designed
once per lattice point on the linearisation at the given context
(:class:`~drake_pio.design.ObserverGainGrid`; discrete: the discrete Riccati predictor gain
of :func:`~drake_pio.design.discrete_pi_observer`).  Every ``h`` the costs (2.41)
``J_i = μ/h ∫ e_i^T e_i + q_i`` (:func:`~drake_pio.design.api_cost`) select the new main q
with :func:`~drake_pio.design.select_design_parameter` and all members are re-seeded from the
accepted estimate.  As in the continuous linear realisation, a step is not re-integrated: q
moves at most one triple step per ``h`` (``max_evaluations = 1``), in discrete time too (the
linear discrete bank's redo needs the linear ZOH matrices; docs/decisions/own_plant.md §5).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.framework import BasicVector, LeafSystem

from .._validation import all_finite, as_vector, reject_unknown
from ..design import (ObserverGainGrid, api_cost, discrete_pi_observer, q_lattice,
                      select_design_parameter, validate_api_parameters)
from ..design.riccati import Q_MAX, Q_MIN
from ..errors import NonFiniteError
from .conventions import FLOAT_ONLY, observer_ports
from .from_system import ExtendedPlant
from .naming import apply_name, system_label

#: Layout of the bookkeeping vector: main lattice index, (J_l, J_m, J_r), rejected, switches.
_K, _J, _REJ, _SW = 0, slice(1, 4), 4, 5


@observer_ports("advanced")
class NonlinearAdvancedPIObserver(LeafSystem):
    r"""Advanced PI-Observer (§2.4) whose three members run the plant's own model.

    .. math::  \dot z_i = [f(\hat x_i, u, \hat d_i);\ V \hat d_i] + L(q_i)(y - \hat y_i),\quad
               J_i = \mu \frac{1}{h}\int e_i^T e_i + q_i\ \ (2.41)

    Build it with :func:`advanced_pi_observer_from_system`.

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists when the plant has a known input.  The estimates are the
    main member's; no output has direct feedthrough except ``estimated_output`` when the
    plant's own output has.  A non-finite ``y`` skips the correction (the members follow the
    model) and, at an adaptation instant, keeps q and counts in ``rejected_measurements``.

    Float only (:attr:`scalar_types`): the selection of q branches on the costs' values, and
    the members evaluate the model through a float context; ``ToAutoDiffXd()`` and
    ``ToSymbolic()`` raise ``RuntimeError`` (docs/decisions/drake-conventions.md).

    This class is the discrete realisation (``time_period > 0``); the continuous one, built by
    :func:`advanced_pi_observer_from_system` for ``time_period = 0``, is a subclass that alone
    overrides ``DoCalcTimeDerivatives`` (as
    :class:`~drake_pio.systems.advanced_observer.ContinuousAdvancedPIObserver`).

    Parameters
    ----------
    extended : ExtendedPlant
        The extended model ``[f(x, u, d); V d]``, ``y = C h(x, u)`` built from the plant.
    params : APIParameters
        The checked parameters of :func:`~drake_pio.design.validate_api_parameters`
        (``mu``, ``alpha``, ``beta``, ``q_range``, ``time_period``, ``adaptation_period``, …).
    lattice : QLattice
        The reachable q values, :func:`~drake_pio.design.q_lattice` of ``params``.
    gains : sequence of ndarray, shape (n+r, m) each
        One gain per lattice point: ``L(q)`` of (2.21)–(2.24), or the discrete predictor gain
        ``K(q)`` of :func:`~drake_pio.design.discrete_pi_observer` when ``time_period > 0``.
    name : str, optional
        System name; None (default) leaves Drake's unique default
        (:func:`~drake_pio.systems.naming.apply_name`).

    Raises
    ------
    ValueError
        ``params.time_period = 0`` on this class (the continuous realisation is built by
        :func:`advanced_pi_observer_from_system`), or not one gain per lattice point.
    """

    #: Float only (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY
    #: Whether this realisation integrates the bank (overrides ``DoCalcTimeDerivatives``).
    _continuous = False

    def __init__(self, extended: ExtendedPlant, params, lattice, gains, *, name=None):
        """Constructor of NonlinearAdvancedPIObserver; its parameters are listed in
        help(NonlinearAdvancedPIObserver) (the class docstring)."""
        super().__init__()
        label = apply_name(self, name, "NonlinearAdvancedPIObserver")
        if (params.time_period == 0) != self._continuous:
            raise ValueError(
                f"{label}: time_period = {params.time_period:g} s needs the "
                f"{'continuous' if params.time_period == 0 else 'discrete'} realisation; "
                f"build the observer with advanced_pi_observer_from_system")
        if len(gains) != len(lattice):
            raise ValueError(f"{label}: one gain per lattice point expected "
                             f"({len(lattice)}), got {len(gains)}")
        self._ext, self._params, self._lattice = extended, params, lattice
        self._gains = gains                       # one (n+r, m) gain per lattice point
        n, r, m, p = extended.n, extended.r, extended.m, extended.p
        self._nz, self._n, self._m, self._p = n + r, n, m, p
        T = params.time_period
        if T > 0:
            self._model = DiscreteTimeApproximation(extended.diagram, T)
        else:
            self._model = extended.diagram
        self._model_ctx = self._model.CreateDefaultContext()
        if p:
            self._model.get_input_port(0).FixValue(self._model_ctx, extended.u0)
        self._u_port = self.DeclareVectorInputPort("observed_system_input", p) if p else None
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        nz = self._nz
        book = np.zeros(6)
        book[_K] = lattice.initial_index
        book[_J] = self._q_terms(lattice.initial_index)
        self._book = self.DeclareDiscreteState(BasicVector(book))
        if T > 0:
            # members z_l, z_m, z_r and the step's cost sums, one discrete group
            self._bank = self.DeclareDiscreteState(3 * nz + 3)
            self.DeclarePeriodicDiscreteUpdateEvent(T, 0.0, self._sample)
            self._steps = params.samples_per_step
            self._sample_count = self.DeclareDiscreteState(1)
            bank = lambda c: c.get_discrete_state(self._bank).get_value()  # noqa: E731
            ticket = {self.discrete_state_ticket(self._bank)}
        else:
            self.DeclareContinuousState(3 * nz + 3)
            h = params.adaptation_period
            self.DeclarePeriodicUnrestrictedUpdateEvent(h, h, self._adapt_continuous)
            bank = lambda c: c.get_continuous_state_vector().get_value()  # noqa: E731
            ticket = {self.xc_ticket()}
        self._bank_of = bank
        book_of = lambda c: c.get_discrete_state(self._book).get_value()  # noqa: E731
        bt = {self.discrete_state_ticket(self._book)}
        self.DeclareVectorOutputPort("estimated_state", n,
                                     lambda c, o: o.SetFromVector(bank(c)[nz:nz + n]),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("estimated_disturbance", r,
                                     lambda c, o: o.SetFromVector(bank(c)[nz + n:2 * nz]),
                                     prerequisites_of_calc=ticket)
        yhat_deps = ticket | ({self._u_port.ticket()} if p and self._model.HasDirectFeedthrough(0, 0)
                              else set())
        self.DeclareVectorOutputPort(
            "estimated_output", m,
            lambda c, o: o.SetFromVector(self._evaluate(bank(c)[nz:2 * nz], self._u(c))[1]),
            prerequisites_of_calc=yhat_deps)
        self.DeclareVectorOutputPort(
            "design_parameter", 1,
            lambda c, o: o.SetAtIndex(0, lattice.values[int(book_of(c)[_K])]),
            prerequisites_of_calc=bt)
        self.DeclareVectorOutputPort("costs", 3, lambda c, o: o.SetFromVector(book_of(c)[_J]),
                                     prerequisites_of_calc=bt)
        self.DeclareVectorOutputPort("rejected_measurements", 1,
                                     lambda c, o: o.SetAtIndex(0, book_of(c)[_REJ]),
                                     prerequisites_of_calc=bt)

    # ------------------------------------------------------------------ the model
    def _u(self, context):
        return self._u_port.Eval(context) if self._p else None

    def _evaluate(self, z, u):
        """``(flow, ŷ)`` of the model at ``z``: its derivative (continuous) or its state one
        period later (discrete), and its output."""
        ctx = self._model_ctx
        if u is not None:
            self._model.get_input_port(0).FixValue(ctx, u)
        if self._params.time_period > 0:
            ctx.SetDiscreteState(z)
            flow = self._model.EvalUniquePeriodicDiscreteUpdate(ctx).value()
        else:
            ctx.SetContinuousState(z)
            flow = self._model.EvalTimeDerivatives(ctx).CopyToVector()
        return flow, np.asarray(self._model.get_output_port(0).Eval(ctx), dtype=float).copy()

    def _members(self, bank, u, y, k):
        """``(next or derivative of the three members, their squared output errors)``."""
        nz = self._nz
        tri = self._lattice.triple_of(k)
        finite = all_finite(y)
        out = np.empty(3 * nz)
        errs = np.zeros(3)
        for i, kk in enumerate(tri):
            flow, yhat = self._evaluate(bank[i * nz:(i + 1) * nz], u)
            if finite:
                e = y - yhat
                out[i * nz:(i + 1) * nz] = flow + self._gains[kk] @ e
                errs[i] = float(e @ e)
            else:
                out[i * nz:(i + 1) * nz] = flow
        if not all_finite(out):
            raise NonFiniteError(f"{system_label(self)}: non-finite model evaluation at z = {bank}")
        return out, errs

    def _q_terms(self, k):
        p = self._params
        tri = self._lattice.triple_of(k)
        return np.array([api_cost(0.0, p.adaptation_period, self._lattice.values[kk], p.mu,
                                  criterion=p.criterion, log_weight=p.log_weight,
                                  q_min=p.q_range[0]) for kk in tri])

    def _select(self, book, bank, finite_y):
        """The selection rule on the step's integrals; returns the new bank (re-seeded)."""
        nz = self._nz
        k = int(book[_K])
        if not finite_y:
            book[_REJ] += 1.0
            z = bank[nz:2 * nz]
        else:
            p = self._params
            tri = self._lattice.triple_of(k)
            local = {tri[i]: float(bank[3 * nz + i]) for i in (0, 2, 1)}

            def cost(kk):
                return api_cost(local[kk], p.adaptation_period, self._lattice.values[kk], p.mu,
                                criterion=p.criterion, log_weight=p.log_weight,
                                q_min=p.q_range[0])
            sel = select_design_parameter(k, cost, self._lattice.triple_of, len(self._lattice),
                                          max_evaluations=1)
            member = tri.index(sel.index) if sel.index != k else 1
            z = bank[member * nz:(member + 1) * nz]
            if sel.index != k:
                book[_SW] += 1.0
            book[_K], book[_J] = sel.index, sel.costs
        return np.concatenate([np.tile(z, 3), np.zeros(3)])

    # ------------------------------------------------------------------ continuous
    def _adapt_continuous(self, context, state):
        book = context.get_discrete_state(self._book).get_value().copy()
        bank = context.get_continuous_state_vector().CopyToVector()
        y = self._y_port.Eval(context)
        new = self._select(book, bank, all_finite(y))
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(new)
        state.get_mutable_discrete_state(self._book).SetFromVector(book)

    # ------------------------------------------------------------------ discrete
    def _sample(self, context, discrete_state):
        nz = self._nz
        book = context.get_discrete_state(self._book).get_value().copy()
        bank = context.get_discrete_state(self._bank).get_value().copy()
        count = int(context.get_discrete_state(self._sample_count).get_value()[0])
        y = self._y_port.Eval(context)
        nxt, errs = self._members(bank, self._u(context), y, int(book[_K]))
        bank[:3 * nz] = nxt
        bank[3 * nz:] += self._params.time_period * errs
        count += 1
        if count >= self._steps:
            bank = self._select(book, bank, all_finite(y))
            count = 0
        discrete_state.get_mutable_vector(self._bank).SetFromVector(bank)
        discrete_state.get_mutable_vector(self._book).SetFromVector(book)
        discrete_state.get_mutable_vector(self._sample_count).SetFromVector([count])

    # ------------------------------------------------------------------ accessors
    @property
    def lattice(self):
        return self._lattice

    @property
    def gains(self) -> list:
        """The gain of each lattice point (copies)."""
        return [g.copy() for g in self._gains]

    @property
    def extended_plant(self) -> ExtendedPlant:
        return self._ext

    @property
    def parameters(self):
        return self._params

    def set_initial_estimate(self, root_context, z0) -> None:
        """Set every member's estimate to ``z0 = [x̂0; d̂0]`` in ``root_context``."""
        z0 = as_vector(f"{system_label(self)} initial estimate", z0, self._nz,
                       meaning="[x_hat0; d_hat0]")
        ctx = self.GetMyMutableContextFromRoot(root_context)
        bank = np.concatenate([np.tile(z0, 3), np.zeros(3)])
        if self._params.time_period > 0:
            ctx.SetDiscreteState(self._bank, bank)
        else:
            ctx.SetContinuousState(bank)


class _ContinuousNonlinearAdvancedPIObserver(NonlinearAdvancedPIObserver):
    """The continuous realisation: only it overrides ``DoCalcTimeDerivatives``."""

    _continuous = True

    def DoCalcTimeDerivatives(self, context, derivatives):
        nz = self._nz
        bank = context.get_continuous_state_vector().CopyToVector()
        k = int(context.get_discrete_state(self._book).get_value()[_K])
        flows, errs = self._members(bank, self._u(context), self._y_port.Eval(context), k)
        derivatives.get_mutable_vector().SetFromVector(np.concatenate([flows, errs]))


def advanced_pi_observer_from_system(system, context, *, mu, q_initial=1.0, alpha=0.1,
                                     beta=10.0, adaptation_period=None, q_range=(Q_MIN, Q_MAX),
                                     criterion="thesis", log_weight=1.0, input_port=None,
                                     disturbance_port=None, output_port=None, C=None, V=None,
                                     Q_x=None, R=None, time_period=0.0, name=None,
                                     **kwargs) -> NonlinearAdvancedPIObserver:
    """An Advanced PI-Observer (§2.4) whose members run ``system``'s own nonlinear model.

    Parameters
    ----------
    system, context, input_port, disturbance_port, output_port, C, V, Q_x, R, time_period
        As :func:`~drake_pio.systems.from_system.pi_observer_from_system`.
    mu, q_initial, alpha, beta, adaptation_period, q_range, criterion, log_weight
        As :class:`~drake_pio.systems.advanced_observer.AdvancedPIObserver` (checked by
        :func:`~drake_pio.design.validate_api_parameters`); ``criterion`` is ``"thesis"`` or
        ``"log"``.
    name : str, optional
        System name; None (default) leaves Drake's unique default.

    Returns
    -------
    NonlinearAdvancedPIObserver

    Raises
    ------
    TypeError, ValueError
        Bad parameters, ports or options (``criterion="innovation"`` is the linear bank's).
    ObservabilityError, RiccatiError
        From the designs.
    """
    reject_unknown("advanced_pi_observer_from_system", kwargs)
    if criterion == "innovation":
        raise ValueError("advanced_pi_observer_from_system: criterion='innovation' runs every "
                         "lattice point as a free observer, which the linear AdvancedPIObserver "
                         "offers; use 'thesis' or 'log'")
    params = validate_api_parameters(q_initial=q_initial, alpha=alpha, beta=beta, mu=mu,
                                     time_period=time_period,
                                     adaptation_period=adaptation_period, q_range=q_range,
                                     criterion=criterion, log_weight=log_weight)
    extended = ExtendedPlant(system, context, input_port=input_port,
                             disturbance_port=disturbance_port, output_port=output_port, C=C, V=V)
    lin = extended.linearization()
    lattice = q_lattice(params.q_initial, params.alpha, params.beta, params.q_range)
    if params.is_discrete:
        gains = [discrete_pi_observer(lin.A, lin.B, lin.C, lin.N, q, params.time_period,
                                      V=lin.V, Q_x=Q_x, R=R)[1] for q in lattice.values]
    else:
        grid = ObserverGainGrid(lin.A, lin.C, lin.N, lattice.values, V=lin.V, Q_x=Q_x, R=R)
        gains = [g.L for g in grid.gains]
    cls = NonlinearAdvancedPIObserver if params.is_discrete else \
        _ContinuousNonlinearAdvancedPIObserver
    return cls(extended, params, lattice, gains, name=name)


# help() of the continuous realisation shows the public class's ports and parameters.
_ContinuousNonlinearAdvancedPIObserver.__doc__ = (
    "The continuous realisation (``time_period = 0``) of NonlinearAdvancedPIObserver: only it\n"
    "    overrides ``DoCalcTimeDerivatives``.  The public class's docstring follows.\n\n    "
    + NonlinearAdvancedPIObserver.__doc__)

__all__ = ["NonlinearAdvancedPIObserver", "advanced_pi_observer_from_system"]
