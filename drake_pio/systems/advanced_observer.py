r"""The Advanced PI-Observer (API-Observer) as Drake systems — thesis §2.4, Fig. 2.3.

Two realisations share :class:`AdvancedPIObserverBase` (parameters, q lattice, gain grid, ports
and accessors): :class:`DiscreteAdvancedPIObserver` (one periodic discrete update per sample
runs the whole rule) and :class:`ContinuousAdvancedPIObserver` (members integrated by the
simulator, a periodic unrestricted update per step ``h``).  :func:`AdvancedPIObserver` returns
the one ``time_period`` selects, as Drake's ``SteadyStateKalmanFilter`` returns a system
(docs/decisions/advanced-observer.md); for ``time_period = 0``, ``implementation="drake"``
gives the same continuous observer in Drake primitives,
:class:`~drake_pio.systems.advanced_native.ContinuousAdvancedPIObserverNative` (this
module's class is the default, ``implementation="python"``).  The design math (cost (2.41), triple, q lattice,
selection rule) is :mod:`drake_pio.design.advanced`, the discrete banks'
arithmetic :mod:`drake_pio.design.advanced_bank`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem, System_

from .._validation import all_finite, as_real, as_vector
from ..design.advanced import (CRITERIA, q_lattice, select_design_parameter,
                               validate_api_parameters)
from ..design.advanced_bank import consecutive_layout, make_bank
from ..design.discrete import lattice_discrete_designs, warn_if_lattice_zoh_inaccurate
from ..design.extended import extended_model
from ..design.riccati import Q_MAX, Q_MIN, ObserverGainGrid
from ..errors import NonFiniteError
from .conventions import FLOAT_ONLY, observer_ports, own_context
from .naming import apply_name, system_label
from .observers import IMPLEMENTATIONS   # the same choice as the linear observers' core


class APIDesign(NamedTuple):
    """What every realisation of the Advanced PI-Observer is built from (:func:`advanced_design`)."""

    params: object          # APIParameters
    model: object           # ExtendedModel (2.5)-(2.8)
    lattice: object         # QLattice
    grid: ObserverGainGrid  # Riccati gains (2.21)-(2.24) of every lattice point
    weights: tuple          # (Q_x, R) as given
    z0: np.ndarray          # default estimate [x_hat0; d_hat0]


def advanced_design(label, A, B, C, N, *, q_initial=1.0, alpha=0.1, beta=10.0, mu=None,
                    time_period=0.0, adaptation_period=None, q_range=(Q_MIN, Q_MAX),
                    criterion="thesis", log_weight=1.0, V=None, Q_x=None, R=None,
                    max_redos=None, initial_estimate=None, kind="AdvancedPIObserver",
                    **kwargs) -> APIDesign:
    """Check the parameters of an Advanced PI-Observer named ``label`` (class ``kind``) and
    design its lattice and gains: the constructor's first half, shared by every realisation.

    Raises
    ------
    TypeError
        ``mu`` omitted for a criterion that uses it, an unknown keyword.
    ValueError, DimensionError, ObservabilityError, RiccatiError
        As :func:`~drake_pio.design.advanced.validate_api_parameters`, the model and the gains.
    """
    rule = CRITERIA.get(criterion) if isinstance(criterion, str) else None
    if mu is None:
        if rule is None or rule.uses_mu:
            raise TypeError(f"{kind}: mu (the normalisation of the cost (2.41), > 0) must be "
                            f"given")
        mu = 1.0                   # not used by this criterion (Criterion.uses_mu is False)
    params = validate_api_parameters(q_initial=q_initial, alpha=alpha, beta=beta, mu=mu,
                                     time_period=time_period,
                                     adaptation_period=adaptation_period, q_range=q_range,
                                     criterion=criterion, log_weight=log_weight,
                                     max_redos=max_redos, name=kind, **kwargs)
    model = extended_model(A, B, C, N, V)
    lattice = q_lattice(params.q_initial, params.alpha, params.beta, params.q_range)
    grid = ObserverGainGrid(model.A, model.C, model.N, lattice.values, V=V, Q_x=Q_x, R=R)
    if grid.q_values.size != len(lattice):
        raise ValueError(f"{label}: q lattice points are not distinct: {lattice.values}")
    nz = model.n + model.r
    z0 = np.zeros(nz) if initial_estimate is None else as_vector(
        f"{label} initial_estimate", initial_estimate, nz, meaning="[x_hat0; d_hat0]")
    return APIDesign(params, model, lattice, grid, (Q_x, R), z0)


def triple_flow_matrix(model, gains, triple) -> np.ndarray:
    """``[[blkdiag(F_i), 1⊗B_e, L_i]; [-blkdiag(C_e), 0, 1⊗I_m]]`` of the members ``triple``.

    One product with ``[z_l; z_m; z_r; u; y]`` gives the three members' derivatives (2.9),
    ``F_i = A_e - L_i C_e``, and their output errors ``e_i = y - C_e z_i``; ``gains`` are the
    lattice's :class:`~drake_pio.design.riccati.ObserverGain` and ``triple`` three indices.
    """
    nz, m, p = model.n + model.r, model.m, model.p
    M = np.zeros((3 * nz + 3 * m, 3 * nz + p + m))
    for i, kk in enumerate(triple):
        rows = slice(i * nz, (i + 1) * nz)
        M[rows, rows] = gains[kk].observer_matrix
        M[rows, 3 * nz:3 * nz + p] = model.B_e
        M[rows, 3 * nz + p:] = gains[kk].L
        erows = slice(3 * nz + i * m, 3 * nz + (i + 1) * m)
        M[erows, rows] = -model.C_e
        M[erows, 3 * nz + p:] = np.eye(m)
    return M


def adaptation_move(lattice, params, k: int, integrals) -> tuple:
    """One move of the continuous rule (``max_evaluations = 1``) from the step's cost integrals.

    ``integrals`` are ``∫ e_{y,i}^T e_{y,i} dτ`` of the triple of ``k`` over the last step
    ``h``; the costs (2.41) are compared and ``q_m`` moves to the argmin of the triple.
    Returns ``(k_new, costs, member)``: the accepted main index, ``(J_l, J_m, J_r)`` and the
    member (0, 1, 2) whose estimate is accepted (the argmin member's: the estimate the redo
    with the new ``q_m`` would produce).
    """
    tri = lattice.triple_of(k)
    # at a bound two members share an index: the main's values win
    local = {tri[i]: float(integrals[i]) for i in (0, 2, 1)}
    h, q, rule = params.adaptation_period, lattice.values, params.rule
    sel = select_design_parameter(k, lambda kk: rule.cost(local[kk] / h, q[kk], params.mu),
                                  lattice.triple_of, len(lattice), max_evaluations=1)
    member = tri.index(sel.index) if sel.index != k else 1
    return sel.index, sel.costs, member


class AdvancedDesignAccessors:
    """The read-only design of an Advanced PI-Observer, shared by every realisation: the
    checked parameters, the extended model, the q lattice and its gains (attributes
    ``_params``, ``_model``, ``_lattice``, ``_grid`` set by the constructor)."""

    @property
    def parameters(self):
        """The checked :class:`~drake_pio.design.advanced.APIParameters`."""
        return self._params

    @property
    def model(self):
        """The extended model (2.5)–(2.8) the members run."""
        return self._model

    @property
    def lattice(self):
        """The :class:`~drake_pio.design.advanced.QLattice` of reachable q (the members' q)."""
        return self._lattice

    @property
    def gain_grid(self) -> ObserverGainGrid:
        """The Riccati gains (2.21)–(2.24) of every lattice point."""
        return self._grid

    @property
    def q_values(self) -> np.ndarray:
        """The lattice's q values (a copy)."""
        return self._lattice.values.copy()


@observer_ports("advanced", name="AdvancedPIObserver")
class AdvancedPIObserverBase(AdvancedDesignAccessors, LeafSystem):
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
    :mod:`drake_pio.design.advanced`).  If ``J_m`` is the smallest
    the main estimate is accepted; otherwise ``q_m = argmin J``, the triple is rebuilt around
    it and the step is redone from the same starting estimate, until the main one is the
    smallest or a bound of ``q_range`` is reached.  The estimate outputs are the main
    member's.  q moves on the lattice ``q_initial ρ^k`` of :func:`~drake_pio.design.advanced.q_lattice`,
    whose gains are designed once (:class:`~drake_pio.design.ObserverGainGrid`) and cached.

    **How "redo the step" is realised.**

    * *Discrete* (``time_period = T > 0``): every member is a discrete PI-Observer
      ``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)`` of its lattice point's ``discrete_design``
      (the ZOH (4.10) by default), with ``A_d, B_d, L_d`` cached per lattice point.  One periodic discrete update per sample runs the whole rule as a plain loop
      (:class:`~drake_pio.design.advanced_bank.DiscreteAPIBank`): the step is ``M = h / T`` samples; its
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
    * *``criterion="predicted_mse"``*: every lattice point runs as a free
      PI-Observer (4.10); per sample the member of least predicted mean-square error of
      ``d̂``, ``J_j = (s_j σ̂)² + b_j² Â²`` (Fig. 2.2's compromise: noise gain ``s_j`` and
      tracking loss ``b_j`` at ``ω_p`` from the design, noise level ``σ̂`` and disturbance
      power ``Â²`` measured online), is selected and its ``ẑ_j(k+1)`` is output
      (:mod:`drake_pio.design.predicted_mse`, docs/decisions/predicted_mse.md).  There is
      no triple search, no ``μ`` and no q penalty; the lattice (``q_initial``, ``α``, ``β``,
      ``q_range``) is the bank.  The online statistics (running median window, last
      innovation, EWMA, ``σ̂``, ``Â²``) are discrete state, so a cloned context reproduces a
      run.  With ``time_period = 0`` the factory :func:`AdvancedPIObserver` returns
      :class:`~drake_pio.systems.advanced_predicted_mse.ContinuousPredictedMSEObserver`
      (continuous members in one C++ ``LinearSystem``, a discrete selector of period ``h``;
      :class:`ContinuousAdvancedPIObserver` refuses the criterion).

    **Non-finite measurements.**  A sample of ``y`` with a NaN or infinite entry is rejected:
    the correction ``L (y - C_e z)`` is skipped (the members follow the model's prediction),
    the sample adds nothing to the costs, and it is counted in the output
    ``rejected_measurements`` (discrete: samples; continuous: adaptation events at which
    ``y`` was non-finite — a derivative evaluation cannot count).  A step without evidence
    about q does not adapt it: discrete, when no cost sample or no corrected advance of the
    step was finite (the members then ran the same prediction); continuous, when ``y`` is
    non-finite at the event.  A non-finite known input ``u`` is a fault:
    :class:`~drake_pio.errors.NonFiniteError`.

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists only when ``B`` has columns (as for
    :class:`~drake_pio.systems.observers.PIObserver`).  ``design_parameter`` is ``q_m`` (1),
    ``costs`` is ``(J_l, J_m, J_r)`` of the last adaptation (size 3; before the first one,
    the q terms only) — for ``criterion="predicted_mse"`` the predicted errors ``J_j`` of
    every lattice point (size ``len(q_values)``, units of ``d²``; inf until the noise window
    is full) — and ``rejected_measurements`` the count above.  No output depends directly on an input
    (no algebraic loop with a controller).  After the discrete update at ``t_k`` the estimate
    outputs are the main member's prediction ``z_m(k+1)``, made with the ``q_m`` chosen at
    ``t_k`` (the information pattern of the fixed-q :class:`~drake_pio.systems.observers.PIObserver`).

    **Counters.**  :meth:`switch_count` is, in both realisations, the number of adaptations at
    which the accepted ``q_m`` differs from the previous one.  :meth:`redo_count` is the number
    of triples evaluated beyond the first, summed over the steps (discrete; always 0 in the
    continuous realisation, which cannot redo a step).

    **Scalar types.**  The API-Observer switches between gains by comparing costs (an
    ``argmin``), which is not differentiable and not symbolic: it supports ``float`` only.
    ``ToAutoDiffXd()`` and ``ToSymbolic()`` raise ``RuntimeError`` (Drake's refusal for a
    system without a scalar converter); use a fixed-q
    :class:`~drake_pio.systems.observers.PIObserver` to linearise a loop.

    Build one with the factory :func:`AdvancedPIObserver` (it picks the realisation from
    ``time_period``) or with :class:`DiscreteAdvancedPIObserver` /
    :class:`ContinuousAdvancedPIObserver` directly (docs/decisions/advanced-observer.md).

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
    criterion : {"thesis", "log", "innovation", "predicted_mse"}
        The literal cost (2.41), the log-q penalty with re-seeded members, the log-q
        penalty on free-running members' innovation means, or the predicted mean-square
        error of ``d̂`` on free-running members (see above).
    log_weight : float
        Price ``w`` of one decade of q for ``"log"`` and ``"innovation"`` (default 1).
    V, Q_x, R : array_like, optional
        Disturbance model and Riccati weights, as :func:`~drake_pio.design.pi_observer_gain`.
    max_redos : int, optional
        Discrete: redos allowed per step — None (default) redoes until the main member is
        the smallest (the thesis); 0 accepts the best of the triple and moves one triple
        step per step (no redo; what the continuous realisation always does).
    reseed : {"accepted", "own"}
        Discrete ``"thesis"`` / ``"log"``: ``"accepted"`` (default; Fig. 2.3 as written, every
        member restarts from the accepted estimate) or ``"own"``: every lattice point also
        runs free, and after a move of ``q_m`` down by more than one triple step the bank
        restarts from the new q's own estimate — a low-q member that inherits an estimate
        keeps it almost for ever (docs/decisions/advanced-observer.md).
    noise_gains : array_like, shape (m,), optional
        ``"predicted_mse"``: ``C_h`` of (2.44), how the one noise signal enters the
        measurements (default all ones).
    bandwidth : float
        ``"predicted_mse"`` (required): ``ω_p``, rad/s, the frequency at which the tracking
        loss is taken (about π over the expected pulse length).
    noise_member_q : float, optional
        ``"predicted_mse"``: q of the member whose innovation measures ``σ̂`` (a lattice
        point; default the highest).
    power_member_q : float
        ``"predicted_mse"`` (required): q of the member whose ``d̂`` measures ``Â²`` (a
        lattice point of moderate q).
    noise_window : int
        ``"predicted_mse"``: ``W``, samples of the running median (default 501).
    power_time_constant : float, optional
        ``"predicted_mse"``: ``τ`` of the EWMA of ``d̂_ref²``, s (default 5 sampling periods).
        ``mu`` is not used (and may be omitted).  Settings chosen for the beam and the
        two-mass plant: docs/decisions/predicted_mse.md.
    initial_estimate : array_like, shape (n+r,), optional
        Default estimate ``[x_hat0; d_hat0]`` of every member (zero when omitted).
    discrete_design : {"zoh", "riccati"}
        Discrete realisation: the design of every lattice point's member
        (docs/decisions/observers.md).  ``"zoh"`` (default, the thesis) — (4.10), the ZOH of
        the continuous closed loop with ``L(q_j)``, exact when ``u`` and ``y`` are constant
        over the sample; one :class:`~drake_pio.design.discrete.ZOHAccuracyWarning` names the
        lattice points whose ``ρ T`` exceeds
        :data:`~drake_pio.design.discrete.ZOH_SAMPLING_INDEX_LIMIT` and the worst q.
        ``"riccati"`` — the discrete Riccati design at each ``q_j`` with the same ``Q_x, R``
        (:func:`~drake_pio.design.discrete.discrete_pi_observer_grid`), exact for a held
        ``u`` and a ``d`` constant over the sample; refused by the continuous realisation
        and by ``criterion="predicted_mse"``.  The designs are :attr:`lattice_designs`.
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default (type and address), so
        any number of unnamed instances go into one builder (:func:`~drake_pio.systems.naming.apply_name`).

    Raises
    ------
    TypeError, ValueError
        Bad parameters (:func:`~drake_pio.design.advanced.validate_api_parameters`).
    DimensionError, ObservabilityError, RiccatiError
        From the model and the gain design.
    """

    #: Float only: the switching of q branches on values (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, A, B, C, N, *, q_initial=1.0, alpha=0.1, beta=10.0, mu=None,
                 time_period=0.0, adaptation_period=None, q_range=(Q_MIN, Q_MAX),
                 criterion="thesis", log_weight=1.0, V=None, Q_x=None, R=None,
                 max_redos=None, initial_estimate=None, name=None, **kwargs):
        super().__init__()
        name = apply_name(self, name, type(self).__name__)
        design = advanced_design(name, A, B, C, N, q_initial=q_initial, alpha=alpha, beta=beta,
                                 mu=mu, time_period=time_period,
                                 adaptation_period=adaptation_period, q_range=q_range,
                                 criterion=criterion, log_weight=log_weight, V=V, Q_x=Q_x, R=R,
                                 max_redos=max_redos, initial_estimate=initial_estimate,
                                 kind=type(self).__name__, **kwargs)
        self._params, self._model, self._lattice, self._grid = design[:4]
        self._weights, self._z0 = design[4:]
        model = self._model
        n, r, m, p = model.n, model.r, model.m, model.p
        self._n, self._nz, self._p = n, n + r, p
        self._no_u = np.zeros(0)
        # As PIObserver: the known-input port exists only when B has columns.
        self._u_port = self.DeclareVectorInputPort("observed_system_input", p) if p else None
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        self._declare_state_and_outputs()

    # ------------------------------------------------------------------ shared helpers
    def _u(self, context):
        """The known input; a non-finite ``u`` is a fault."""
        if self._u_port is None:
            return self._no_u
        u = self._u_port.Eval(context)
        if not all_finite(u):
            self._non_finite_input(context, u)
        return u

    def _non_finite_input(self, context, u):
        raise NonFiniteError(f"{system_label(self)}: known input u is not finite at "
                             f"t = {context.get_time():g}: {u}")

    def _declare_outputs(self, estimate_ticket, adaptation_ticket, estimate, output, k_of,
                         costs_of, rejected_of, costs_size=3):
        """Declare the six outputs from functions of the context: the estimates depend on
        ``estimate_ticket``, q, the costs and the count on ``adaptation_ticket``; the
        ``costs`` port has ``costs_size`` entries."""
        n, nz, m, r = self._n, self._nz, self._model.m, self._model.r
        q = self._lattice.values
        pre, ada = {estimate_ticket}, {adaptation_ticket}
        self._x_port = self.DeclareVectorOutputPort(
            "estimated_state", n, lambda c, o: o.SetFromVector(estimate(c)[:n]),
            prerequisites_of_calc=pre)
        self._d_port = self.DeclareVectorOutputPort(
            "estimated_disturbance", r, lambda c, o: o.SetFromVector(estimate(c)[n:nz]),
            prerequisites_of_calc=pre)
        self._yhat_port = self.DeclareVectorOutputPort(
            "estimated_output", m, lambda c, o: o.SetFromVector(output(c)),
            prerequisites_of_calc=pre)
        self._q_port = self.DeclareVectorOutputPort(
            "design_parameter", 1, lambda c, o: o.SetAtIndex(0, q[k_of(c)]),
            prerequisites_of_calc=ada)
        self._J_port = self.DeclareVectorOutputPort(
            "costs", costs_size, lambda c, o: o.SetFromVector(costs_of(c)),
            prerequisites_of_calc=ada)
        self._rej_port = self.DeclareVectorOutputPort(
            "rejected_measurements", 1, lambda c, o: o.SetAtIndex(0, rejected_of(c)),
            prerequisites_of_calc=ada)

    def _initial_costs(self) -> np.ndarray:
        """``(J_l, J_m, J_r)`` before the first adaptation: the q terms of the initial triple."""
        tri = self._lattice.triple_of(self._lattice.initial_index)
        return np.asarray(self._params.rule.penalty(self._lattice.values[list(tri)]), dtype=float)

    # ------------------------------------------------------------------ initial conditions
    def set_initial_estimate(self, context, z0) -> None:
        """Set every member to ``z0 = [x_hat0; d_hat0]``, ``q_m`` to ``q_initial``, counters to 0.

        ``context`` may be this system's context or the root context of a diagram holding it
        (``GetMyMutableContextFromRoot``): only this observer's state is written.
        """
        z0 = as_vector(f"{system_label(self)}: z0", z0, self._nz,
                       meaning=f"n + r = {self._n} + {self._nz - self._n}")
        self._write_initial_state(own_context(self, context, mutable=True), z0)

    def switch_count(self, context) -> int:
        """Adaptations so far at which the accepted ``q_m`` differed from the previous one
        (``context``: this system's or the root context)."""
        return int(self._counter(own_context(self, context), "switches"))

    def redo_count(self, context) -> int:
        """Triples evaluated beyond the first, summed over the steps (continuous: always 0)."""
        return int(self._counter(own_context(self, context), "redos"))

@observer_ports("advanced")
class DiscreteAdvancedPIObserver(AdvancedPIObserverBase):
    r"""The discrete realisation (``time_period = T > 0``) of :class:`AdvancedPIObserverBase`.

    Every member is the discrete PI-Observer of ``discrete_design`` (default the ZOH (4.10));
    one periodic discrete update per sample runs the whole rule in the bank :func:`~drake_pio.design.advanced_bank.make_bank` chooses
    (:class:`~drake_pio.design.advanced_bank.DiscreteAPIBank` for the thesis's rule,
    :class:`~drake_pio.design.advanced_bank.InnovationBank` for ``criterion="innovation"``).
    The discrete state is the bank's flat state; its slices are ``bank.layout``.  Parameters,
    ports and errors: :class:`AdvancedPIObserverBase` (``time_period`` > 0 required).

    .. pydrake_system:: @system_ports

    """

    def __init__(self, A, B, C, N, *, time_period, **kwargs):
        T = as_real("DiscreteAdvancedPIObserver: time_period (use ContinuousAdvancedPIObserver "
                    "for 0)", time_period, low=0.0, low_open=True)
        super().__init__(A, B, C, N, time_period=T, **kwargs)

    @property
    def bank(self):
        """The per-sample engine (read-only use: its ``layout`` names the state's slices)."""
        return self._bank

    @property
    def lattice_designs(self) -> list:
        """The :class:`~drake_pio.design.DiscreteObserver` of every lattice point, in
        ``q_values`` order (``method`` is the ``discrete_design``)."""
        return list(self._lattice_designs)

    def _declare_state_and_outputs(self):
        T, model, (Q_x, R) = self._params.time_period, self._model, self._weights
        observers = lattice_discrete_designs(model, [g.L for g in self._grid.gains],
                                             self._grid.q_values, T, self._params.discrete_design,
                                             Q_x=Q_x, R=R)
        warn_if_lattice_zoh_inaccurate(observers, self._grid.q_values, system_label(self),
                                       stacklevel=5)
        self._lattice_designs = tuple(observers)
        self._bank = bank = make_bank(model, observers, self._lattice, self._params,
                                      gains=[g.L for g in self._grid.gains])
        self._state_index = idx = self.DeclareDiscreteState(
            BasicVector(bank.initial_state(self._z0)))
        L, est, out = bank.layout, bank.main_estimate, bank.main_output
        ks, rj, costs = L.k.start, L.rejected.start, bank.costs
        get = lambda c: c.get_discrete_state(idx).get_value()  # noqa: E731
        ticket = self.discrete_state_ticket(idx)
        self._declare_outputs(ticket, ticket, lambda c: get(c)[est],
                              lambda c: get(c)[out], lambda c: int(get(c)[ks]),
                              lambda c: costs(get(c)), lambda c: get(c)[rj],
                              costs_size=L.costs.stop - L.costs.start)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=T, offset_sec=0.0,
                                                update=self._update_function())

    def _update_function(self):
        """The per-sample update as a closure: two port evaluations, one bank step in place.

        No state check here: with finite u, finite gains and y screened by the bank, the
        state stays finite (Schur-stable members; open-loop prediction only while y is
        rejected).  run_simulation's monitor checks every state anyway.
        """
        step, y_port, ix = self._bank.step, self._y_port, int(self._state_index)
        if self._u_port is None:
            no_u = self._no_u

            def update(context, discrete_state):
                step(discrete_state.get_mutable_value(ix), no_u, y_port.Eval(context))
            return update
        u_port, isfinite, fault = self._u_port, math.isfinite, self._non_finite_input
        if u_port.size() == 1:
            # One known input: reading its entry costs 0.2 µs inside the Simulator, the sum of
            # the list 0.8 µs (side by side, docs/decisions/benchmarks.md).
            def update(context, discrete_state):
                u = u_port.Eval(context)
                if not isfinite(u[0]):
                    fault(context, u)
                step(discrete_state.get_mutable_value(ix), u, y_port.Eval(context))
            return update

        def update(context, discrete_state):
            u = u_port.Eval(context)
            if not all_finite(u):
                fault(context, u)
            step(discrete_state.get_mutable_value(ix), u, y_port.Eval(context))

        return update

    def _write_initial_state(self, context, z0):
        context.get_mutable_discrete_state(self._state_index).SetFromVector(
            self._bank.initial_state(z0))

    def _counter(self, context, name):
        return context.get_discrete_state(self._state_index).get_value()[
            getattr(self._bank.layout, name).start]


def _inherit_parameters_section(cls) -> None:
    """Append the base class's ``Parameters``/``Raises`` sections to ``cls.__doc__``, so that
    ``help()`` of each realisation lists its constructor parameters."""
    base = AdvancedPIObserverBase.__doc__
    cls.__doc__ = cls.__doc__.rstrip() + "\n\n" + base[base.index("    Parameters\n    ----------"):]


_inherit_parameters_section(DiscreteAdvancedPIObserver)


class AdaptationLayout(NamedTuple):
    """Slices of the continuous realisation's discrete state: ``k`` (main lattice index),
    ``costs`` (J_l, J_m, J_r of the last adaptation), ``rejected`` (events with a non-finite
    y), ``switches``; ``size`` the total.  (No redo counter: a continuous step is not redone.)"""

    k: slice
    costs: slice
    rejected: slice
    switches: slice
    size: int


@observer_ports("advanced")
class ContinuousAdvancedPIObserver(AdvancedPIObserverBase):
    r"""The continuous realisation (``time_period = 0``) of :class:`AdvancedPIObserverBase`.

    Continuous state: the members ``[z_l; z_m; z_r]`` (3 n_z) and the cost integrals
    ``∫ e_{y,i}^T e_{y,i} dτ`` (3), integrated by the simulator.  Discrete state: the
    :class:`AdaptationLayout` (``k, costs, rejected, switches``).  A periodic
    unrestricted update with period ``h`` (first at ``t = h``; the event at ``t = 0`` is a
    no-op) runs one move of the rule.
    Parameters, ports and errors: :class:`AdvancedPIObserverBase` (``adaptation_period``
    required).

    It is the only realisation that overrides ``DoCalcTimeDerivatives``: Drake calls a Python
    override on every derivative evaluation of the diagram, even for a system without
    continuous state, so the discrete realisation does not pay that call.
    :func:`AdvancedPIObserver` returns it for ``time_period = 0`` (its default
    ``implementation="python"``); ``implementation="drake"`` returns
    :class:`~drake_pio.systems.advanced_native.ContinuousAdvancedPIObserverNative`, the same
    observer with no Python call per derivative evaluation (same q sequence, estimates equal
    to round-off), which does not hold a non-finite ``y`` as this class does
    (docs/decisions/advanced-observer.md).

    .. pydrake_system:: @system_ports

    """

    layout = consecutive_layout(AdaptationLayout, dict(k=1, costs=3, rejected=1, switches=1))

    def __init__(self, A, B, C, N, **kwargs):
        if "time_period" in kwargs:
            raise TypeError("ContinuousAdvancedPIObserver takes no time_period (it is 0); use "
                            "DiscreteAdvancedPIObserver or AdvancedPIObserver(time_period=T)")
        if kwargs.get("criterion") == "predicted_mse":
            raise ValueError("ContinuousAdvancedPIObserver: criterion 'predicted_mse' is realised "
                             "by ContinuousPredictedMSEObserver (AdvancedPIObserver(time_period=0) "
                             "returns it)")
        super().__init__(A, B, C, N, time_period=0.0, **kwargs)

    def _declare_state_and_outputs(self):
        model, nz, m = self._model, self._nz, self._model.m
        self._Be, self._Ce, self._Ae = model.B_e, model.C_e, model.A_e
        self._flow_cache = {}
        self._ones_m = np.ones(m)
        self._ones_out = np.ones(3 * nz + 3)
        self.DeclareContinuousState(BasicVector(self._initial_continuous(self._z0)))
        self._disc_index = idx = self.DeclareDiscreteState(BasicVector(self._initial_discrete()))
        h = self._params.adaptation_period
        # Offset 0 (the event at t <= 0 is a no-op: no step has run), so that the events fall
        # on exactly the times k h of other period-h events (e.g. Drake's RandomSource):
        # offset h gives h + (k-1) h, which can differ from k h by one ulp and then costs the
        # integrator an extra, tiny step at every such event.
        self.DeclarePeriodicUnrestrictedUpdateEvent(h, 0.0, self._adapt)
        L = self.layout
        ks, cs, rj = L.k.start, L.costs, L.rejected.start
        xv = lambda c: c.get_continuous_state_vector().CopyToVector()  # noqa: E731
        dv = lambda c: c.get_discrete_state(idx).get_value()  # noqa: E731
        self._declare_outputs(self.xc_ticket(), self.discrete_state_ticket(idx),
                              lambda c: xv(c)[nz:2 * nz], lambda c: self._Ce @ xv(c)[nz:2 * nz],
                              lambda c: int(dv(c)[ks]), lambda c: dv(c)[cs],
                              lambda c: dv(c)[rj])

    def _initial_continuous(self, z0) -> np.ndarray:
        return np.concatenate([np.tile(z0, 3), np.zeros(3)])

    def _initial_discrete(self) -> np.ndarray:
        d = np.zeros(self.layout.size)
        d[self.layout.k] = self._lattice.initial_index
        d[self.layout.costs] = self._initial_costs()
        return d

    def _write_initial_state(self, context, z0):
        context.SetContinuousState(self._initial_continuous(z0))
        context.get_mutable_discrete_state(self._disc_index).SetFromVector(
            self._initial_discrete())

    def _counter(self, context, name):
        if name == "redos":
            return 0
        return context.get_discrete_state(self._disc_index).get_value()[
            getattr(self.layout, name).start]

    def _flow_matrix(self, k: int) -> np.ndarray:
        """Cached :func:`triple_flow_matrix` of the triple of ``k``."""
        M = self._flow_cache.get(k)
        if M is None:
            M = self._flow_cache[k] = triple_flow_matrix(self._model, self._grid.gains,
                                                         self._lattice.triple_of(k))
        return M

    def DoCalcTimeDerivatives(self, context, derivatives):
        nz3, m = 3 * self._nz, self._model.m
        x = context.get_continuous_state_vector().CopyToVector()
        u = self._u(context)
        y = self._y_port.Eval(context)
        yl = y.tolist()
        if math.isfinite(sum(yl)):
            # GetAtIndex: a float, not a numpy view (k is entry 0 of AdaptationLayout)
            k = int(context.get_discrete_state(self._disc_index).GetAtIndex(0))
            r = self._flow_matrix(k) @ np.concatenate((x[:nz3], u, y))
            e = r[nz3:].tolist()
            out = r[:nz3 + 3]      # the members' derivatives, then the three e_i^T e_i
            for i in range(3):
                acc = 0.0
                for v in e[i * m:(i + 1) * m]:
                    acc += v * v
                out[nz3 + i] = acc
        else:                      # rejected sample: the members follow the model's prediction
            out = np.zeros(nz3 + 3)
            out[:nz3] = (x[:nz3].reshape(3, -1) @ self._Ae.T + self._Be @ u).reshape(-1)
        # NaN and inf propagate through the dot product (cheaper than out.sum()); a product
        # that overflows falls to the per-entry test
        if not math.isfinite(out @ self._ones_out) and not np.isfinite(out).all():
            raise NonFiniteError(f"{system_label(self)}: non-finite derivative at "
                                 f"t = {context.get_time():g}, x = {x}")
        derivatives.get_mutable_vector().SetFromVector(out)

    def _adapt(self, context, state):
        """One move of the rule (``max_evaluations = 1``) and the re-seeding of the members."""
        if context.get_time() <= 0.0:
            return                 # no step has run yet: the state is left as it is
        nz, L, p = self._nz, self.layout, self._params
        x = context.get_continuous_state_vector().CopyToVector()
        d = context.get_discrete_state(self._disc_index).get_value().copy()
        k = int(d[L.k.start])
        y = self._y_port.Eval(context)
        if not np.isfinite(y).all():
            # no evidence about q: count, keep q_m, re-seed from the main member
            d[L.rejected] += 1.0
            z_acc = x[nz:2 * nz]
        else:
            k_new, costs, member = adaptation_move(self._lattice, p, k, x[3 * nz:])
            z_acc = x[member * nz:(member + 1) * nz]
            if k_new != k:
                d[L.switches] += 1.0
            d[L.k], d[L.costs] = k_new, costs
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(
            self._initial_continuous(z_acc))
        state.get_mutable_discrete_state(self._disc_index).SetFromVector(d)


_inherit_parameters_section(ContinuousAdvancedPIObserver)


def AdvancedPIObserver(A, B, C, N, *, time_period=0.0, implementation="python",
                       **kwargs) -> System_[float]:
    """The Advanced PI-Observer of the realisation ``time_period`` selects (thesis §2.4).

    As Drake's ``SteadyStateKalmanFilter`` returns a system, this factory returns a
    :class:`DiscreteAdvancedPIObserver` (``time_period > 0``) or, for ``time_period = 0`` (the
    default), the continuous realisation ``implementation`` names: ``"python"`` (default) the
    :class:`ContinuousAdvancedPIObserver` LeafSystem, or ``"drake"`` a
    :class:`~drake_pio.systems.advanced_native.ContinuousAdvancedPIObserverNative`, a Diagram
    of Drake C++ primitives with no Python call per derivative evaluation (2.8× faster on a
    small error-controlled loop, 1.2× on the noisy beam).  Both compute the same estimates
    (to round-off) and q sequence.  Only ``"python"`` skips a non-finite ``y`` and counts it,
    which is why it is the default: in ``"drake"`` a NaN reaches the members' state, and
    :func:`~drake_pio.simulation.run_simulation` stops with
    :class:`~drake_pio.errors.NonFiniteError`, but a user's own ``Simulator`` with Drake's
    default error-controlled RK3 never returns (its steps shrink for ever).  Choose
    ``"drake"``, as ``measurement_policy="trust"`` of ``PIObserver``, when ``y`` is known to
    be finite (docs/decisions/advanced-observer.md).  :class:`AdvancedPIObserverBase`'s docstring gives
    the equations, the ports and every parameter.  For ``criterion="predicted_mse"`` and
    ``time_period = 0`` it returns a
    :class:`~drake_pio.systems.advanced_predicted_mse.ContinuousPredictedMSEObserver` (a
    Diagram with the same ports and accessors; docs/decisions/predicted_mse.md).
    ``implementation`` selects only between the two continuous thesis/log realisations: the
    discrete and the predicted-MSE observers have one realisation each.

    Raises
    ------
    TypeError, ValueError
        A ``time_period`` that is not a real number ≥ 0, an ``implementation`` not in
        :data:`~drake_pio.systems.observers.IMPLEMENTATIONS`, and every error of the realisation.
    """
    T = as_real("AdvancedPIObserver: time_period", time_period, low=0.0)
    if implementation not in IMPLEMENTATIONS:
        raise ValueError(f"AdvancedPIObserver: implementation must be one of {IMPLEMENTATIONS}, "
                         f"got {implementation!r}")
    if T > 0.0:
        return DiscreteAdvancedPIObserver(A, B, C, N, time_period=T, **kwargs)
    if kwargs.get("criterion") == "predicted_mse":
        from .advanced_predicted_mse import ContinuousPredictedMSEObserver
        return ContinuousPredictedMSEObserver(A, B, C, N, **kwargs)
    if implementation == "drake":
        from .advanced_native import ContinuousAdvancedPIObserverNative
        return ContinuousAdvancedPIObserverNative(A, B, C, N, **kwargs)
    return ContinuousAdvancedPIObserver(A, B, C, N, **kwargs)
