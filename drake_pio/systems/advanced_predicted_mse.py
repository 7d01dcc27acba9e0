r"""The continuous realisation of the Advanced PI-Observer's predicted-MSE criterion (thesis §2.4).

:class:`ContinuousPredictedMSEObserver` is what :func:`~drake_pio.systems.advanced_observer.AdvancedPIObserver`
returns for ``criterion="predicted_mse"`` and ``time_period = 0``.  It is a Drake ``Diagram``
of two parts:

* the **bank** — every lattice point ``q_j`` a free-running continuous PI-Observer (2.9),
  never re-seeded, together one linear time-invariant system in C++ (Drake's
  ``LinearSystem``; the derivative path of a simulation calls no Python):

  .. math::  \dot z_j = (A_e - L_j C_e)\,z_j + B_e u + L_j y, \qquad j = 1 \dots K;

* the **selector** — a small discrete system that, every ``h`` (``adaptation_period``, first
  at ``t = h``), reads the noise member's innovation ``y − C_e z_noise`` and the power member's
  ``d̂_ref`` at that instant, advances the online statistics (``σ̂``, ``Â²``) of
  :class:`~drake_pio.design.predicted_mse.PredictedMSECriterion` kept in its discrete state,
  and selects ``j = argmin_j J_j``, ``J_j = (s_j σ̂)² + b_j² Â²``.  Its outputs are member
  ``j``'s ``z_j(t)`` (no direct feedthrough from ``y`` or ``u``: the bank has none).

The noise model of ``s_j`` and ``κ`` is a zero-order-held white sequence of period ``h``
(Drake's ``RandomSource`` with ``sampling_interval_sec = h``, its updates on the selector's
instants): at those instants a continuous member's noise path is exactly the ZOH recursion,
so ``s_j`` is the discrete Lyapunov solution of ``zoh(F_j, L_j, h)`` and ``κ`` that of
:func:`~drake_pio.design.predicted_mse.sampled_difference_noise_gain`
(``predicted_mse_design(..., members="continuous")``; derivation there and in
docs/decisions/predicted_mse.md).
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LinearSystem, MatrixGain, Multiplexer

from .._validation import as_vector
from ..design.advanced import q_lattice, validate_api_parameters
from ..design.extended import extended_model
from ..design.predicted_mse import PredictedMSECriterion, predicted_mse_design
from ..design.riccati import Q_MAX, Q_MIN, ObserverGainGrid
from .advanced_observer import AdvancedDesignAccessors
from .conventions import FLOAT_ONLY, observer_ports, own_context
from .naming import apply_name, system_label
from .observers import MEASUREMENT_POLICIES, MeasurementGuard

__all__ = ["ContinuousPredictedMSEObserver"]


class _Selector(LeafSystem):
    """The discrete selector of :class:`ContinuousPredictedMSEObserver` (see the module docstring).

    Discrete state ``[j, rejected, switches, criterion statistics…]``; inputs ``members`` (the
    bank's ``K n_z`` states) and ``observed_system_output`` (read at the events only).
    """

    def __init__(self, owner, criterion: PredictedMSECriterion, model, q_values, period: float):
        super().__init__()
        self.set_name("selector")
        self._owner, self._crit, self._q = owner, criterion, np.asarray(q_values, float)
        K, nz, n, m = len(q_values), model.n + model.r, model.n, model.m
        self._K, self._nz, self._n, self._Ce = K, nz, n, model.C_e
        design = criterion.design
        self._noise_rows = slice(design.noise_member * nz, (design.noise_member + 1) * nz)
        self._ref_d = design.power_member * nz + n
        self._w = design.projection
        self._z_port = self.DeclareVectorInputPort("members", K * nz)
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        self._idx = self.DeclareDiscreteState(BasicVector(self.initial_state()))
        state = {self.discrete_state_ticket(self._idx)}
        est = {self.input_port_ticket(self._z_port.get_index()),
               self.discrete_state_ticket(self._idx)}
        get = lambda c: c.get_discrete_state(self._idx).get_value()  # noqa: E731

        def member(c):
            j = int(get(c)[0])
            return self._z_port.Eval(c)[j * nz:(j + 1) * nz]

        self.DeclareVectorOutputPort("estimated_state", n,
                                     lambda c, o: o.SetFromVector(member(c)[:n]),
                                     prerequisites_of_calc=est)
        self.DeclareVectorOutputPort("estimated_disturbance", model.r,
                                     lambda c, o: o.SetFromVector(member(c)[n:]),
                                     prerequisites_of_calc=est)
        self.DeclareVectorOutputPort("estimated_output", m,
                                     lambda c, o: o.SetFromVector(self._Ce @ member(c)),
                                     prerequisites_of_calc=est)
        self.DeclareVectorOutputPort("design_parameter", 1,
                                     lambda c, o: o.SetAtIndex(0, self._q[int(get(c)[0])]),
                                     prerequisites_of_calc=state)
        self.DeclareVectorOutputPort(
            "costs", K, lambda c, o: o.SetFromVector(criterion.predicted_errors_of(get(c)[3:])),
            prerequisites_of_calc=state)
        self.DeclareVectorOutputPort("rejected_measurements", 1,
                                     lambda c, o: o.SetAtIndex(0, get(c)[1]),
                                     prerequisites_of_calc=state)
        # Offset 0 and a no-op at t <= 0 (no interval integrated yet), so that the events fall
        # on exactly the instants k h of a RandomSource of the same period.
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=period, offset_sec=0.0,
                                                update=self._update)

    def initial_state(self) -> np.ndarray:
        """``[j, rejected, switches, statistics…]`` of a run's start."""
        return np.concatenate([[0.0, 0.0, 0.0], self._crit.initial_state()])

    def _update(self, context, discrete_state):
        if context.get_time() <= 0.0:
            return
        y = self._y_port.Eval(context)
        s = discrete_state.get_mutable_value(int(self._idx))
        if not math.isfinite(sum(y.tolist())):
            s[1] += 1.0            # no evidence: count, keep the selection
            return
        z = self._z_port.Eval(context)
        st = s[3:]
        self._crit.feed(st, float(self._w @ (y - self._Ce @ z[self._noise_rows])),
                        float(z[self._ref_d]))
        j = self._crit.selected_of(st)
        if j != int(s[0]):
            s[2] += 1.0
        s[0] = j


@observer_ports("advanced")
class ContinuousPredictedMSEObserver(AdvancedDesignAccessors, Diagram):
    r"""Advanced PI-Observer, criterion ``"predicted_mse"``, continuous time (thesis §2.4, Fig. 2.2).

    Bank (C++ ``LinearSystem``, block-diagonal, ``K n_z`` states, no feedthrough)

    .. math::  \dot z_j = (A_e - L_j C_e)\,z_j + B_e u + L_j y, \qquad
               L_j = L(q_j)\ \text{of (2.21)–(2.24)},\quad q_j\ \text{the lattice},

    and a discrete selector of period ``h``: at ``t_k = k h`` (k ≥ 1) it feeds
    ``s(k) = wᵀ(y(t_k) − C_e z_noise(t_k))`` and ``d̂_ref(t_k)`` to the online statistics,
    ``J_j = (s_j σ̂)² + b_j² Â²``, and selects ``j(k) = argmin_j J_j`` (the lowest q until the
    noise window of ``W`` events is full).  For ``t ∈ (t_k, t_{k+1}]`` the estimate outputs are
    member ``j(k)``'s ``z_j(t)``; ``design_parameter`` is ``q_j(k)``; ``costs`` the ``K``
    predicted errors (units of ``d²``; inf until ``σ̂`` is known).  The constants ``s_j``,
    ``b_j``, ``κ``, ``|T_ref(iω_p)|²`` assume measurement noise held over ``h``
    (:func:`~drake_pio.design.predicted_mse.predicted_mse_design` with
    ``members="continuous"``; docs/decisions/predicted_mse.md).

    **Non-finite measurements** (``measurement_policy="hold"``, the default): a Python
    :class:`~drake_pio.systems.observers.MeasurementGuard` replaces a non-finite channel of
    ``y`` by each member's own ``ŷ_j = C_e z_j``, so its correction is skipped (the members
    follow the model's prediction); an event at which ``y`` is non-finite feeds nothing to
    the statistics, keeps the selection and is counted in ``rejected_measurements``; a
    non-finite ``u`` raises :class:`~drake_pio.errors.NonFiniteError`.  The guard is
    evaluated with every derivative evaluation (one Python call; the members' arithmetic
    stays in C++).  ``"trust"``: no guard, the caller guarantees finite ``y`` and ``u`` (a
    NaN derivative makes Drake's error-controlled integrators hang).
    :meth:`redo_count` is 0 (no step is redone).  Float only (the selection is an argmin):
    ``ToAutoDiffXd()`` / ``ToSymbolic()`` raise ``RuntimeError``; the bank alone
    (:attr:`bank`) converts.

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists only when ``B`` has columns.

    Parameters
    ----------
    A, B, C, N : array_like
        Plant (2.1)–(2.2), as :class:`~drake_pio.systems.advanced_observer.AdvancedPIObserverBase`
        (one unknown input, ``r = 1``).
    q_initial, alpha, beta, q_range : float
        The lattice ``q_initial ρ^k`` within ``q_range``: the bank's members (half decades:
        ``alpha = 10^-0.5``, ``beta = 10^0.5``, ``q_initial = q_min``).
    adaptation_period : float
        ``h``, s: the selector's period and the hold of the measurement noise (required).
    noise_gains, bandwidth, noise_member_q, power_member_q, noise_window, power_time_constant
        As :class:`~drake_pio.systems.advanced_observer.AdvancedPIObserverBase`
        (``noise_window`` counts events; ``power_time_constant`` defaults to ``5 h``).
    V, Q_x, R : array_like, optional
        Disturbance model and Riccati weights, as :func:`~drake_pio.design.pi_observer_gain`.
    initial_estimate : array_like, shape (n+r,), optional
        ``[x_hat0; d_hat0]`` of every member (zero when omitted).
    name : str, optional
        System name (``None``: Drake's unique default).
    measurement_policy : {"hold", "trust"}
        As :class:`~drake_pio.systems.observers.PIObserver` (see above).
    mu, criterion, log_weight
        Accepted for the factory's signature: ``criterion`` must be ``"predicted_mse"``;
        ``mu`` is not used.

    Raises
    ------
    TypeError, ValueError
        Bad parameters (:func:`~drake_pio.design.advanced.validate_api_parameters`), a
        criterion other than ``"predicted_mse"``, ``r != 1``.
    DimensionError, ObservabilityError, RiccatiError
        From the model and the gain design.
    """

    scalar_types = FLOAT_ONLY

    def __init__(self, A, B, C, N, *, q_initial=1.0, alpha=0.1, beta=10.0, mu=None,
                 adaptation_period=None, q_range=(Q_MIN, Q_MAX), criterion="predicted_mse",
                 log_weight=1.0, V=None, Q_x=None, R=None, initial_estimate=None, name=None,
                 measurement_policy="hold", **kwargs):
        kind = type(self).__name__
        if measurement_policy not in MEASUREMENT_POLICIES:
            raise ValueError(f"{kind}: measurement_policy must be one of {MEASUREMENT_POLICIES}, "
                             f"got {measurement_policy!r}")
        if criterion != "predicted_mse":
            raise ValueError(f"{kind}: criterion must be 'predicted_mse', got {criterion!r} "
                             f"(ContinuousAdvancedPIObserver realises the others)")
        params = validate_api_parameters(q_initial=q_initial, alpha=alpha, beta=beta,
                                         mu=1.0 if mu is None else mu, time_period=0.0,
                                         adaptation_period=adaptation_period, q_range=q_range,
                                         criterion=criterion, log_weight=log_weight, name=kind,
                                         **kwargs)
        super().__init__()
        label = apply_name(self, name, kind)
        model = extended_model(A, B, C, N, V)
        if model.r != 1:
            raise ValueError(f"{label}: criterion 'predicted_mse' needs one unknown input "
                             f"(r = 1), got r = {model.r}")
        lattice = q_lattice(params.q_initial, params.alpha, params.beta, params.q_range)
        grid = ObserverGainGrid(model.A, model.C, model.N, lattice.values, V=V, Q_x=Q_x, R=R)
        if grid.q_values.size != len(lattice):
            raise ValueError(f"{label}: q lattice points are not distinct: {lattice.values}")
        self._params, self._model, self._lattice, self._grid = params, model, lattice, grid
        nz, m, p, K = model.n + model.r, model.m, model.p, len(lattice)
        self._nz = nz
        z0 = np.zeros(nz) if initial_estimate is None else as_vector(
            f"{label} initial_estimate", initial_estimate, nz, meaning="[x_hat0; d_hat0]")
        h = params.adaptation_period
        F = np.stack([g.observer_matrix for g in grid.gains])
        L = np.stack([g.L for g in grid.gains])
        q = lattice.values
        c = np.ones(m) if params.noise_gains is None else np.asarray(params.noise_gains)
        if c.size != m:
            raise ValueError(f"{label}: noise_gains (C_h) must have one entry per measurement "
                             f"({m}), got {c.size}")
        design = predicted_mse_design(
            q, F, L, model.C_e, h, disturbance_index=model.n, noise_gains=c,
            bandwidth=params.bandwidth,
            noise_member_q=q[-1] if params.noise_member_q is None else params.noise_member_q,
            power_member_q=params.power_member_q, members="continuous")
        self._criterion = PredictedMSECriterion(
            design, noise_window=params.noise_window,
            power_time_constant=params.power_time_constant or 5.0 * h)
        b = DiagramBuilder()
        Ab = np.zeros((K * nz, K * nz))
        Bb = np.zeros((K * nz, p + K * m))       # input [u; y_1; …; y_K]
        Cy = np.zeros((K * m, K * nz))           # ŷ_j = C_e z_j
        for j in range(K):
            rows = slice(j * nz, (j + 1) * nz)
            Ab[rows, rows] = F[j]
            Bb[rows, :p] = model.B_e
            Bb[rows, p + j * m:p + (j + 1) * m] = L[j]
            Cy[j * m:(j + 1) * m, rows] = model.C_e
        bank = b.AddNamedSystem("bank", LinearSystem(Ab, Bb, np.eye(K * nz),
                                                     np.zeros((K * nz, p + K * m))))
        bank.configure_default_state(np.tile(z0, K))
        sel = b.AddSystem(_Selector(self, self._criterion, model, q, h))
        b.Connect(bank.get_output_port(), sel.get_input_port(0))
        # y to every member (C++ gain); under "hold" a Python guard replaces a non-finite
        # channel by the member's own ŷ_j, so its correction is skipped
        tile = b.AddNamedSystem("y_to_members", MatrixGain(np.tile(np.eye(m), (K, 1))))
        if p:                                    # ports in the order of the block above
            mux = b.AddNamedSystem("u_y", Multiplexer([p, K * m]))
            b.ExportInput(mux.get_input_port(0), "observed_system_input")
        b.ExportInput(tile.get_input_port(), "observed_system_output")
        b.ConnectInput("observed_system_output", sel.GetInputPort("observed_system_output"))
        y_members = tile.get_output_port()
        if measurement_policy == "hold":
            guard = b.AddNamedSystem("measurement_guard", MeasurementGuard(K * m, p))
            yhat = b.AddNamedSystem("member_outputs", MatrixGain(Cy))
            b.Connect(bank.get_output_port(), yhat.get_input_port())
            b.Connect(yhat.get_output_port(), guard.get_estimated_output_input_port())
            b.Connect(y_members, guard.get_measurement_input_port())
            y_members = guard.get_guarded_measurement_output_port()
        if p:
            if measurement_policy == "hold":
                b.ConnectInput("observed_system_input", guard.get_known_input_input_port())
            b.Connect(y_members, mux.get_input_port(1))
            b.Connect(mux.get_output_port(0), bank.get_input_port())
        else:
            b.Connect(y_members, bank.get_input_port())
        for port in ("estimated_state", "estimated_disturbance", "estimated_output",
                     "design_parameter", "costs", "rejected_measurements"):
            b.ExportOutput(sel.GetOutputPort(port), port)
        b.BuildInto(self)
        self._bank, self._selector, self._z0 = bank, sel, z0

    # ------------------------------------------------------------------ read-only accessors
    @property
    def criterion(self) -> PredictedMSECriterion:
        """The criterion's constants (``criterion.design``) and arithmetic."""
        return self._criterion

    @property
    def bank(self) -> LinearSystem:
        """The bank of free-running members (a C++ ``LinearSystem``, state ``[z_1; …; z_K]``)."""
        return self._bank

    # ------------------------------------------------------------------ state
    def set_initial_estimate(self, context, z0) -> None:
        """Every member at ``z0 = [x_hat0; d_hat0]``, the selector at its start (lowest q,
        statistics and counters 0); ``context``: this system's or the root context."""
        z0 = as_vector(f"{system_label(self)}: z0", z0, self._nz,
                       meaning=f"n + r = {self._model.n} + {self._model.r}")
        ctx = own_context(self, context, mutable=True)
        self.GetMutableSubsystemContext(self._bank, ctx).SetContinuousState(
            np.tile(z0, len(self._lattice)))
        self.GetMutableSubsystemContext(self._selector, ctx).SetDiscreteState(
            self._selector.initial_state())

    def _selector_state(self, context) -> np.ndarray:
        ctx = own_context(self, context, mutable=True)
        return self.GetSubsystemContext(self._selector, ctx).get_discrete_state(0).get_value()

    def selected_member(self, context) -> int:
        """Index of the selected member (into :attr:`q_values`)."""
        return int(self._selector_state(context)[0])

    def switch_count(self, context) -> int:
        """Events so far at which the selected member changed."""
        return int(self._selector_state(context)[2])

    def redo_count(self, context) -> int:
        """Always 0 (no step is redone)."""
        own_context(self, context, mutable=True)
        return 0
