r"""The Advanced PI-Observer (API-Observer) as a Drake system — thesis §2.4, Fig. 2.3.

The design math (cost (2.41), triple, q lattice, selection rule, the discrete bank's
arithmetic) lives in :mod:`drake_pio.design.api`; this module wires it into a ``LeafSystem``.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .._validation import as_vector
from ..design.api import DiscreteAPIBank, api_cost, q_lattice, select_design_parameter, \
    validate_api_parameters
from ..design.discrete import discretize_observer
from ..design.extended import extended_model
from ..design.riccati import Q_MAX, Q_MIN, ObserverGainGrid
from ..errors import NonFiniteError


def _is_zero(value) -> bool:
    try:
        return float(value) == 0.0
    except (TypeError, ValueError):
        return False            # validation in __init__ reports it


class AdvancedPIObserver(LeafSystem):
    r"""Advanced PI-Observer: a bank of three PI-Observers whose design parameter q adapts online.

    Each member ``i ∈ {l, m, r}`` is the PI-Observer (2.9) with the Riccati gain
    ``L(q_i)`` of (2.21)–(2.24), on the extended model (2.5)–(2.8):

    .. math::

        \dot z_i = A_e z_i + B_e u + L(q_i)\,(y - C_e z_i),\qquad
        z_i = [\hat x_i;\ \hat d_i],\qquad
        (q_l, q_m, q_r) = (\alpha q_m,\ q_m,\ \beta q_m)\ \text{clamped to}\ q_\text{range}.

    After each step of length ``h`` (``adaptation_period``) the costs (2.41)

    .. math::  J_i = \mu\,\frac{1}{h}\int_{t-h}^{t} e_{y,i}^T e_{y,i}\,d\tau + q_i,
               \qquad e_{y,i} = y - C_e z_i

    are compared (``criterion="thesis"``; ``criterion="log"`` replaces ``+ q_i`` by
    ``+ w log10(q_i / q_min)``; ``criterion="innovation"`` keeps that penalty but runs every
    lattice point as a free PI-Observer — no re-seeding — and compares the exponentially
    weighted means, time constant ``h``, of their own output errors; see
    :mod:`drake_pio.design.api`).  If ``J_m`` is the smallest
    the main estimate is accepted; otherwise ``q_m = argmin J``, the triple is rebuilt around
    it and the step is redone from the same starting estimate, until the main one is the
    smallest or a bound of ``q_range`` is reached.  The estimate outputs are the main
    member's.  q moves on the lattice ``q_initial ρ^k`` of :func:`~drake_pio.design.api.q_lattice`,
    whose gains are designed once (:class:`~drake_pio.design.ObserverGainGrid`) and cached.

    **How "redo the step" is realised.**

    * *Discrete* (``time_period = T > 0``): every member is the exact ZOH observer (4.10),
      ``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)``, with ``A_d, B_d, L_d`` cached per lattice
      point.  One periodic discrete update per sample runs the whole rule as a plain loop
      (:class:`~drake_pio.design.api.DiscreteAPIBank`): the step is ``M = h / T`` samples; its
      inputs ``u, y`` are buffered in the state, and a redo re-runs those ``M`` samples from
      the step's starting estimate for each newly needed q.  The redo is exact and complete
      (the search ends only when the main member is the smallest or at a bound).  The cost
      of a step sums ``T e_y^T e_y`` over the samples after its start (the ones that depend
      on q).  With a fixed q the estimate is exactly the discrete PI-Observer's: after the
      update at ``t_k`` the output is the prediction ``z(k+1)``.
    * *Continuous* (``time_period = 0``): the three members and the three integrals
      ``∫ e_{y,i}^T e_{y,i} dτ`` are continuous states, integrated by the simulator's
      integrator.  A periodic unrestricted-update event with period ``h`` (first at ``t = h``)
      evaluates the costs, moves ``q_m`` to the argmin of the triple, and re-seeds all three
      members from the accepted estimate (the argmin member's: the estimate the redo with the
      new ``q_m`` would produce, because that member already ran the step from the same
      start with that q) and the integrals to 0.  A continuous Drake system keeps no input
      history, so the step is **not** re-integrated: the search for the new triple's
      neighbours continues over the following steps — q moves at most one triple step per
      ``h`` instead of to the local minimum within one step.

    * *``criterion="innovation"``* (discrete only): every lattice point runs as a free
      PI-Observer; redoing the step with a new q_m is a look-up of the member that already
      ran it, so the rule walks to the local minimum of the costs at every sample.

    **Non-finite measurements.**  A sample of ``y`` with a NaN or infinite entry is rejected:
    the correction ``L (y - C_e z)`` is skipped (the members follow the model's prediction),
    the sample adds nothing to the costs, and it is counted in the output
    ``rejected_measurements`` (discrete: samples; continuous: adaptation events at which
    ``y`` was non-finite — a derivative evaluation cannot count).  A step without evidence
    about q does not adapt it: discrete, when no cost sample or no corrected advance of the
    step was finite (the members then ran the same prediction); continuous, when ``y`` is
    non-finite at the event.  A non-finite known input ``u`` is a fault:
    :class:`~drake_pio.errors.NonFiniteError`.

    .. pydrake_system::

        name: AdvancedPIObserver
        input_ports:
        - observed_system_input
        - observed_system_output
        output_ports:
        - estimated_state
        - estimated_disturbance
        - estimated_output
        - design_parameter
        - costs
        - rejected_measurements

    ``observed_system_input`` exists only when ``B`` has columns (as for
    :class:`~drake_pio.systems.observers.PIObserver`).  ``design_parameter`` is ``q_m`` (1), ``costs`` is ``(J_l, J_m, J_r)`` of the last
    adaptation (before the first one, the q terms only), ``rejected_measurements`` the count
    above.  No output depends directly on an input (no algebraic loop with a controller).

    Parameters
    ----------
    A, B, C, N : array_like
        Plant (2.1)–(2.2): ``(n, n)``, ``(n, p)`` (``None`` for ``p = 0``), ``(m, n)``, ``(n, r)``.
    q_initial : float
        Initial ``q_m``, in ``q_range`` (default 1).
    alpha, beta : float
        Triple factors, ``0 < α < 1 < β`` (defaults 0.1, 10: one decade).
    mu : float
        Normalisation of (2.41), > 0, in 1/(unit of y)²; the thesis suggests the inverse of
        the acceptable estimation error (squared, for a squared error).
    time_period : float
        0 (continuous) or the sampling period ``T_dis`` > 0 (s).
    adaptation_period : float
        Step ``h`` (s) over which the costs are compared.  Discrete: a multiple of
        ``time_period`` (default ``time_period``); continuous: required (the event period).
        For ``criterion="innovation"``: the time constant of the innovations' mean.
    q_range : (float, float)
        Bounds of q within ``[1, 1e30]`` (default the whole range).
    criterion : {"thesis", "log", "innovation"}
        The literal cost (2.41), the log-q penalty with re-seeded members, or the log-q
        penalty on free-running members' innovation means (see above).
    log_weight : float
        Price ``w`` of one decade of q for ``"log"`` and ``"innovation"`` (default 1).
    V, Q_x, R : array_like, optional
        Disturbance model and Riccati weights, as :func:`~drake_pio.design.pi_observer_gain`.
    max_redos : int, optional
        Discrete: redos allowed per step — None (default) redoes until the main member is
        the smallest (the thesis); 0 accepts the best of the triple and moves one triple
        step per step (no redo; what the continuous realisation always does).
    initial_estimate : array_like, shape (n+r,), optional
        Default estimate ``[x_hat0; d_hat0]`` of every member (zero when omitted).
    name : str
        System name.

    Raises
    ------
    TypeError, ValueError
        Bad parameters (:func:`~drake_pio.design.api.validate_api_parameters`).
    DimensionError, ObservabilityError, RiccatiError
        From the model and the gain design.
    """

    def __new__(cls, *args, time_period=0.0, **kwargs):
        # The continuous realisation is a subclass (it alone overrides DoCalcTimeDerivatives).
        if cls is AdvancedPIObserver and _is_zero(time_period):
            cls = _ContinuousAdvancedPIObserver
        return super().__new__(cls)

    def __init__(self, A, B, C, N, *, q_initial=1.0, alpha=0.1, beta=10.0, mu=None,
                 time_period=0.0, adaptation_period=None, q_range=(Q_MIN, Q_MAX),
                 criterion="thesis", log_weight=1.0, V=None, Q_x=None, R=None,
                 max_redos=None, initial_estimate=None, name="api_observer", **kwargs):
        if mu is None:
            raise TypeError("AdvancedPIObserver: mu (the normalisation of the cost (2.41), > 0) "
                            "must be given")
        params = validate_api_parameters(q_initial=q_initial, alpha=alpha, beta=beta, mu=mu,
                                         time_period=time_period,
                                         adaptation_period=adaptation_period, q_range=q_range,
                                         criterion=criterion, log_weight=log_weight,
                                         max_redos=max_redos, **kwargs)
        super().__init__()
        self.set_name(name)
        model = extended_model(A, B, C, N, V)
        lattice = q_lattice(params.q_initial, params.alpha, params.beta, params.q_range)
        grid = ObserverGainGrid(model.A, model.C, model.N, lattice.values, V=V, Q_x=Q_x, R=R)
        if grid.q_values.size != len(lattice):
            raise ValueError(f"{name}: q lattice points are not distinct: {lattice.values}")
        self._params, self._model, self._lattice, self._grid = params, model, lattice, grid
        n, r, m, p = model.n, model.r, model.m, model.p
        self._n, self._nz = n, n + r
        self._no_u = np.zeros(0)
        self._p = p
        self._z0 = np.zeros(n + r) if initial_estimate is None else as_vector(
            f"{name} initial_estimate", initial_estimate, n + r, meaning="[x_hat0; d_hat0]")
        # As PIObserver: the known-input port exists only when B has columns.
        self._u_port = self.DeclareVectorInputPort("observed_system_input", p) if p else None
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        if params.is_discrete:
            self._build_discrete()
        else:
            self._build_continuous()

    # ------------------------------------------------------------------ read-only accessors
    @property
    def parameters(self):
        """The checked :class:`~drake_pio.design.api.APIParameters`."""
        return self._params

    @property
    def model(self):
        return self._model

    @property
    def lattice(self):
        """The :class:`~drake_pio.design.api.QLattice` of reachable q (the gain grid)."""
        return self._lattice

    @property
    def gain_grid(self) -> ObserverGainGrid:
        return self._grid

    @property
    def q_values(self) -> np.ndarray:
        return self._lattice.values.copy()

    def get_observed_system_input_input_port(self):
        """The known input ``u`` (absent, ``None``, when ``B`` has no columns)."""
        return self._u_port

    def get_observed_system_output_input_port(self):
        return self._y_port

    def get_estimated_state_output_port(self):
        return self._x_port

    def get_estimated_disturbance_output_port(self):
        return self._d_port

    def get_estimated_output_output_port(self):
        return self._yhat_port

    def get_design_parameter_output_port(self):
        return self._q_port

    def get_costs_output_port(self):
        return self._J_port

    def get_rejected_measurements_output_port(self):
        return self._rej_port

    # ------------------------------------------------------------------ discrete realisation
    def _build_discrete(self):
        p, model, T = self._params, self._model, self._params.time_period
        observers = [discretize_observer(model, g.L, T) for g in self._grid.gains]
        self._bank = DiscreteAPIBank(model, observers, self._lattice, p)
        self._sl = sl = self._bank.layout()
        self._state_index = self.DeclareDiscreteState(BasicVector(self._bank.initial_state(self._z0)))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=T, offset_sec=0.0,
                                                update=self._discrete_update)
        ticket = {self.discrete_state_ticket(self._state_index)}
        n, nz, m = self._n, self._nz, model.m
        main = sl["bank"].start + nz
        ym = sl["yhat"].start + m
        idx = self._state_index
        get = lambda c: c.get_discrete_state(idx).get_value()  # noqa: E731
        self._x_port = self.DeclareVectorOutputPort(
            "estimated_state", n, lambda c, o: o.SetFromVector(get(c)[main:main + n]),
            prerequisites_of_calc=ticket)
        self._d_port = self.DeclareVectorOutputPort(
            "estimated_disturbance", model.r,
            lambda c, o: o.SetFromVector(get(c)[main + n:main + nz]), prerequisites_of_calc=ticket)
        self._yhat_port = self.DeclareVectorOutputPort(
            "estimated_output", m, lambda c, o: o.SetFromVector(get(c)[ym:ym + m]),
            prerequisites_of_calc=ticket)
        q = self._lattice.values
        ks, cs, rj = sl["k"].start, sl["costs"], sl["rejected"].start
        self._q_port = self.DeclareVectorOutputPort(
            "design_parameter", 1, lambda c, o: o.SetAtIndex(0, q[int(get(c)[ks])]),
            prerequisites_of_calc=ticket)
        self._J_port = self.DeclareVectorOutputPort(
            "costs", 3, lambda c, o: o.SetFromVector(get(c)[cs]), prerequisites_of_calc=ticket)
        self._rej_port = self.DeclareVectorOutputPort(
            "rejected_measurements", 1, lambda c, o: o.SetAtIndex(0, get(c)[rj]),
            prerequisites_of_calc=ticket)

    def _discrete_update(self, context, discrete_state):
        u = self._u(context)
        y = self._y_port.Eval(context)
        self._bank.step(discrete_state.get_mutable_vector(self._state_index).get_mutable_value(),
                        u, y)
        # No state check here: with finite u, finite gains and y screened by the bank, the
        # state stays finite (Schur-stable members; open-loop prediction only while y is
        # rejected).  run_simulation's monitor checks every state anyway.

    def _u(self, context):
        """The known input; a non-finite ``u`` is a fault (NaN/inf propagate through the sum)."""
        u = self._u_port.Eval(context) if self._u_port is not None else self._no_u
        if not math.isfinite(u[0] if self._p == 1 else u.sum()):
            raise NonFiniteError(f"{self.get_name()}: known input u is not finite at "
                                 f"t = {context.get_time():g}: {u}")
        return u

    # ------------------------------------------------------------------ continuous realisation
    def _build_continuous(self):
        model, nz, m = self._model, self._nz, self._model.m
        self._F = np.stack([g.observer_matrix for g in self._grid.gains])     # (K, nz, nz)
        self._L = np.stack([g.L for g in self._grid.gains])                    # (K, nz, m)
        self._Be, self._Ce, self._Ae = model.B_e, model.C_e, model.A_e
        self._flow_cache = {}
        self._ones_m = np.ones(model.m)
        self.DeclareContinuousState(BasicVector(np.concatenate([np.tile(self._z0, 3), np.zeros(3)])))
        k0 = self._lattice.initial_index
        tri = self._lattice.triple_of(k0)
        q = self._lattice.values
        costs0 = [self._cost(0.0, kk) for kk in tri]
        # discrete state: [k_m, J_l, J_m, J_r, rejected, switches]
        self._disc_index = self.DeclareDiscreteState(
            BasicVector(np.array([k0, *costs0, 0.0, 0.0], dtype=float)))
        h = self._params.adaptation_period
        self.DeclarePeriodicUnrestrictedUpdateEvent(h, h, self._adapt)
        xc = {self.xc_ticket()}
        dt = {self.discrete_state_ticket(self._disc_index)}
        n = self._n
        xv = lambda c: c.get_continuous_state_vector().CopyToVector()  # noqa: E731
        dv = lambda c: c.get_discrete_state(self._disc_index).get_value()  # noqa: E731
        self._x_port = self.DeclareVectorOutputPort(
            "estimated_state", n, lambda c, o: o.SetFromVector(xv(c)[nz:nz + n]),
            prerequisites_of_calc=xc)
        self._d_port = self.DeclareVectorOutputPort(
            "estimated_disturbance", model.r,
            lambda c, o: o.SetFromVector(xv(c)[nz + n:2 * nz]), prerequisites_of_calc=xc)
        self._yhat_port = self.DeclareVectorOutputPort(
            "estimated_output", m, lambda c, o: o.SetFromVector(self._Ce @ xv(c)[nz:2 * nz]),
            prerequisites_of_calc=xc)
        self._q_port = self.DeclareVectorOutputPort(
            "design_parameter", 1, lambda c, o: o.SetAtIndex(0, q[int(dv(c)[0])]),
            prerequisites_of_calc=dt)
        self._J_port = self.DeclareVectorOutputPort(
            "costs", 3, lambda c, o: o.SetFromVector(dv(c)[1:4]), prerequisites_of_calc=dt)
        self._rej_port = self.DeclareVectorOutputPort(
            "rejected_measurements", 1, lambda c, o: o.SetAtIndex(0, dv(c)[4]),
            prerequisites_of_calc=dt)

    def _cost(self, integral, k):
        p = self._params
        return api_cost(integral, p.adaptation_period, self._lattice.values[k], p.mu,
                        criterion=p.criterion, log_weight=p.log_weight, q_min=p.q_range[0])

    def _adapt(self, context, state):
        nz = self._nz
        x = context.get_continuous_state_vector().CopyToVector()
        d = context.get_discrete_state(self._disc_index).get_value().copy()
        k = int(d[0])
        y = self._y_port.Eval(context)
        if not np.isfinite(y).all():
            # no evidence about q: count, keep q_m, re-seed from the main member
            d[4] += 1.0
            newx = np.concatenate([np.tile(x[nz:2 * nz], 3), np.zeros(3)])
            state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(newx)
            state.get_mutable_discrete_state(self._disc_index).SetFromVector(d)
            return
        integrals = x[3 * nz:]
        tri = self._lattice.triple_of(k)
        # at a bound two members share an index: the main's values win
        local = {tri[i]: float(integrals[i]) for i in (0, 2, 1)}
        sel = select_design_parameter(k, lambda kk: self._cost(local[kk], kk),
                                      self._lattice.triple_of, len(self._lattice),
                                      max_evaluations=1)
        member = tri.index(sel.index) if sel.index != k else 1
        z_acc = x[member * nz:(member + 1) * nz]
        if sel.index != k:
            d[5] += 1.0
        d[0], d[1:4] = sel.index, sel.costs
        newx = np.concatenate([np.tile(z_acc, 3), np.zeros(3)])
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(newx)
        state.get_mutable_discrete_state(self._disc_index).SetFromVector(d)

    # ------------------------------------------------------------------ initial conditions
    def set_initial_estimate(self, context, z0) -> None:
        """Set every member of the bank to ``z0 = [x_hat0; d_hat0]`` and ``q_m`` to ``q_initial``."""
        z0 = as_vector(f"{self.get_name()}: z0", z0, self._nz,
                       meaning=f"n + r = {self._n} + {self._nz - self._n}")
        if self._params.is_discrete:
            context.get_mutable_discrete_state(self._state_index).SetFromVector(
                self._bank.initial_state(z0))
        else:
            context.SetContinuousState(np.concatenate([np.tile(z0, 3), np.zeros(3)]))
            k0 = self._lattice.initial_index
            tri = self._lattice.triple_of(k0)
            context.get_mutable_discrete_state(self._disc_index).SetFromVector(
                np.array([k0, *[self._cost(0.0, kk) for kk in tri], 0.0, 0.0]))

    def switch_count(self, context) -> int:
        """Continuous: q switches so far; discrete: redone steps (evaluations beyond the first)."""
        if self._params.is_discrete:
            return int(context.get_discrete_state(self._state_index).get_value()[
                self._sl["redos"].start])
        return int(context.get_discrete_state(self._disc_index).get_value()[5])


class _ContinuousAdvancedPIObserver(AdvancedPIObserver):
    """The continuous realisation: the only one that overrides ``DoCalcTimeDerivatives``.

    Drake calls a Python ``DoCalcTimeDerivatives`` override on every derivative evaluation
    of the diagram, even for a system without continuous state; keeping it off the discrete
    realisation saves that call on every step of a continuous plant.
    """

    def _flow_matrix(self, k: int) -> np.ndarray:
        """Cached ``[[blkdiag(F_i), 1⊗B_e, L_i]; [-blkdiag(C_e), 0, 1⊗I_m]]`` of the triple of k.

        One matmul with ``[z_l; z_m; z_r; u; y]`` gives the three members' derivatives and
        their output errors ``e_i = y - C_e z_i``.
        """
        M = self._flow_cache.get(k)
        if M is None:
            nz, m, p = self._nz, self._model.m, self._model.p
            M = np.zeros((3 * nz + 3 * m, 3 * nz + p + m))
            for i, kk in enumerate(self._lattice.triple_of(k)):
                rows = slice(i * nz, (i + 1) * nz)
                M[rows, rows] = self._F[kk]
                M[rows, 3 * nz:3 * nz + p] = self._Be
                M[rows, 3 * nz + p:] = self._L[kk]
                erows = slice(3 * nz + i * m, 3 * nz + (i + 1) * m)
                M[erows, rows] = -self._Ce
                M[erows, 3 * nz + p:] = np.eye(m)
            self._flow_cache[k] = M
        return M

    def DoCalcTimeDerivatives(self, context, derivatives):
        nz, m = self._nz, self._model.m
        x = context.get_continuous_state_vector().CopyToVector()
        u = self._u(context)
        y = self._y_port.Eval(context)
        out = np.empty_like(x)
        if math.isfinite(y.sum()):
            k = int(context.get_discrete_state(self._disc_index).get_value()[0])
            r = self._flow_matrix(k) @ np.concatenate((x[:3 * nz], u, y))
            out[:3 * nz] = r[:3 * nz]
            e = r[3 * nz:].reshape(3, m)
            out[3 * nz:] = (e * e) @ self._ones_m
        else:                      # rejected sample: the members follow the model's prediction
            out[:3 * nz] = (x[:3 * nz].reshape(3, nz) @ self._Ae.T + self._Be @ u).reshape(-1)
            out[3 * nz:] = 0.0
        if not math.isfinite(out.sum()):
            raise NonFiniteError(f"{self.get_name()}: non-finite derivative at "
                                 f"t = {context.get_time():g}, x = {x}")
        derivatives.get_mutable_vector().SetFromVector(out)
