r"""Riccati design of PI-Observer and Luenberger gains, exact over q ∈ [1, 1e30] — thesis (2.21)–(2.31).

The observer Riccati equation (2.21)

.. math::  A_e P + P A_e^T + Q - P C_e^T R^{-1} C_e P = 0,\qquad L = P C_e^T R^{-1}

with ``Q = diag(Q_x, q I_r)`` (2.22) spans up to 30 decades.  A plain
``scipy.linalg.solve_continuous_are`` call loses accuracy on 20-state systems from
q ≈ 1e16 and fails at 1e30 (docs/decisions/pydrake.md §1).  Here every solve is made on
a diagonally scaled problem

.. math::  z = S\tilde z,\quad \tilde A = S^{-1} A_e S,\quad \tilde C = C_e S,\quad
           \tilde Q = S^{-1} Q S^{-1},\quad P = S \tilde P S,

an exact similarity, with ``S = diag(sqrt(diag(P_prev)))`` taken from a continuation in q
(×100 a step from q = 1), followed by one Newton–Kleinman step (a Lyapunov solve).  Every
result is verified — relative residual, Hurwitz observer, and, when ``V = 0``, the exact
identity of Theorem 1 (i), the (2,2) block of (2.21):

.. math::  q I_r - L_2 R L_2^T = 0 \;\Rightarrow\; \|L_2\|_F = \sqrt{r q}\ \text{for}\ R = I. \quad (2.31)

A failed verification raises :class:`~drake_pio.errors.RiccatiError`; nothing returns a
silently wrong gain.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, as_real, symmetric
from ..errors import RiccatiError
from .extended import ExtendedModel, check_pi_observability

Q_MIN, Q_MAX = 1.0, 1e30
"""The range of the design parameter q (thesis §2.3)."""

#: A verified solve has a scaled relative residual and identity error below these.
RESIDUAL_TOLERANCE = 1e-9
IDENTITY_TOLERANCE = 1e-9
_CONTINUATION_FACTOR = 100.0


@dataclass(frozen=True)
class RiccatiSolution:
    """A verified solution of the observer Riccati equation, kept in scaled form."""

    P: np.ndarray
    L: np.ndarray
    scaling: np.ndarray = field(repr=False)
    residual: float
    max_real_pole: float


def _scaled_residual(As, Cs, Qs, Rinv, Ps) -> float:
    PC = Ps @ Cs.T
    quad = PC @ Rinv @ PC.T
    AP = As @ Ps
    res = AP + AP.T + Qs - quad
    den = 2 * np.linalg.norm(AP) + np.linalg.norm(Qs) + np.linalg.norm(quad)
    return float(np.linalg.norm(res) / max(den, np.finfo(float).tiny))


def _solve_scaled(A, C, Q, R, Rinv, s, *, what: str) -> RiccatiSolution:
    """One scaled CARE solve plus a Newton–Kleinman refinement, verified."""
    As = A * (1.0 / s)[:, None] * s[None, :]
    Cs = C * s[None, :]
    Qs = Q / np.outer(s, s)
    try:
        Ps = sla.solve_continuous_are(As.T, Cs.T, Qs, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise RiccatiError(f"{what}: the Riccati equation (2.21) has no stabilising solution "
                           f"(scipy: {e})") from e
    Ps = 0.5 * (Ps + Ps.T)
    # Newton–Kleinman: P+ solves (A - L C) P+ + P+ (A - L C)^T + Q + L R L^T = 0.
    Ls = Ps @ Cs.T @ Rinv
    F = As - Ls @ Cs
    if np.linalg.eigvals(F).real.max() < 0:
        try:
            Pn = sla.solve_continuous_lyapunov(F, -(Qs + Ls @ R @ Ls.T))
            Pn = 0.5 * (Pn + Pn.T)
            if _scaled_residual(As, Cs, Qs, Rinv, Pn) <= _scaled_residual(As, Cs, Qs, Rinv, Ps):
                Ps = Pn
        except (np.linalg.LinAlgError, ValueError):
            pass
    residual = _scaled_residual(As, Cs, Qs, Rinv, Ps)
    Ls = Ps @ Cs.T @ Rinv
    max_real = float(np.linalg.eigvals(As - Ls @ Cs).real.max())
    P = Ps * np.outer(s, s)
    L = Ls * s[:, None]
    return RiccatiSolution(P=P, L=L, scaling=s, residual=residual, max_real_pole=max_real)


def _scaling_from(P: np.ndarray | None, size: int) -> np.ndarray:
    if P is None:
        return np.ones(size)
    d = np.sqrt(np.abs(np.diag(P)))
    d[~(d > 0)] = 1.0
    return d


def solve_observer_riccati(A, C, Q, R, *, scaling_from: np.ndarray | None = None,
                           what: str = "observer Riccati equation",
                           refine_unless=None) -> RiccatiSolution:
    """Solve and verify ``A P + P A^T + Q - P C^T R^-1 C P = 0`` on a diagonally scaled problem.

    Parameters
    ----------
    A, C, Q, R : ndarray
        Already validated matrices (``Q`` PSD, ``R`` PD).
    scaling_from : ndarray, optional
        A previous solution ``P`` whose diagonal sets the scaling (continuation).
    what : str
        Names the problem in error messages.
    refine_unless : callable, optional
        ``refine_unless(solution) -> bool``; when it returns False the solve is repeated
        with the solution's own scaling (used for the identity (2.31) check).

    Raises
    ------
    RiccatiError
        When scipy finds no solution, the residual exceeds ``RESIDUAL_TOLERANCE``, or
        ``A - L C`` is not Hurwitz.
    """
    Rinv = np.linalg.inv(R)
    sol = _solve_scaled(A, C, Q, R, Rinv, _scaling_from(scaling_from, A.shape[0]), what=what)
    # Re-solve once with the solution's own scaling when the first solve is not at
    # round-off: a self-consistent S balances the blocks of P, which brings identity
    # (2.31) from ~1e-9 to ~1e-15 on lightly damped 20-state plants (measured on the
    # 10-mass chain at q = 1, where the residual alone read 5e-12).
    if sol.residual > 1e-13 or not sol.max_real_pole < 0 or (
            refine_unless is not None and not refine_unless(sol)):
        try:
            again = _solve_scaled(A, C, Q, R, Rinv, _scaling_from(sol.P, A.shape[0]), what=what)
            if again.residual <= sol.residual or not sol.max_real_pole < 0:
                sol = again
        except RiccatiError:
            pass
    if not sol.residual <= RESIDUAL_TOLERANCE:
        raise RiccatiError(f"{what}: relative residual {sol.residual:.3g} exceeds "
                           f"{RESIDUAL_TOLERANCE:g}")
    if not sol.max_real_pole < 0:
        raise RiccatiError(f"{what}: observer A - L C is not Hurwitz "
                           f"(max Re λ = {sol.max_real_pole:.3g}); is the pair detectable?")
    return sol


@dataclass(frozen=True)
class PIObserverGain:
    """A verified PI-Observer gain ``L = [L1; L2]`` for one value of q (2.21)–(2.24).

    Attributes
    ----------
    q : float
        Design parameter (weight on the unknown inputs in ``Q = diag(Q_x, q I_r)``).
    L : ndarray, shape (n+r, m)
        Observer gain; ``L1 = L[:n]`` (proportional), ``L2 = L[n:]`` (integral).
    P : ndarray, shape (n+r, n+r)
        Riccati solution.
    model : ExtendedModel
        The extended pair used for the design; it carries no known input (``p = 0``), so
        build the observer's model with :func:`extended_model` from ``A, B, C, N``.
    Q, R : ndarray
        The weights used.
    residual : float
        Scaled relative residual of (2.21).
    identity_error : float or None
        ``| ||L2 R^(1/2)||_F - sqrt(tr Q22) | / sqrt(tr Q22)`` — (2.31); None when ``V ≠ 0``.
    """

    q: float
    L: np.ndarray
    P: np.ndarray
    model: ExtendedModel = field(repr=False)
    Q: np.ndarray = field(repr=False)
    R: np.ndarray = field(repr=False)
    residual: float
    identity_error: float | None
    max_real_pole: float

    @property
    def L1(self) -> np.ndarray:
        return self.L[: self.model.n]

    @property
    def L2(self) -> np.ndarray:
        return self.L[self.model.n:]

    @property
    def observer_matrix(self) -> np.ndarray:
        """``A_e - L C_e``, the closed-loop observer (error dynamics of (2.12))."""
        return self.model.A_e - self.L @ self.model.C_e

    @property
    def observer_poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.observer_matrix)

    @property
    def delta(self) -> float:
        """``δ = ||L2||_F / ||L1||_F`` of Theorem 1 (ii) (not monotone in q in general)."""
        return float(np.linalg.norm(self.L2) / np.linalg.norm(self.L1))


def _checked_weights(model: ExtendedModel, Q_x, R) -> tuple[np.ndarray, np.ndarray]:
    """``(Q_x, R)`` validated once per design: defaults ``I``, symmetric, ``Q_x`` PSD, ``R`` PD."""
    n, m = model.n, model.m
    Qx = np.eye(n) if Q_x is None else symmetric(
        "Q_x", as_matrix("Q_x", Q_x, rows=n, cols=n, rows_meaning="states of A",
                         cols_meaning="states of A"), psd=True)
    Rm = np.eye(m) if R is None else symmetric(
        "R", as_matrix("R", R, rows=m, cols=m, rows_meaning="measurements, rows of C",
                       cols_meaning="measurements, rows of C"), pd=True)
    return Qx, Rm


def _extended_weight(Qx: np.ndarray, q: float, r: int) -> np.ndarray:
    """``Q = diag(Q_x, q I_r)`` (2.22)."""
    n = Qx.shape[0]
    Q = np.zeros((n + r, n + r))
    Q[:n, :n] = Qx
    Q[n:, n:] = q * np.eye(r)
    return Q


def _identity_error(model: ExtendedModel, L: np.ndarray, Q: np.ndarray, R: np.ndarray):
    if not model.has_constant_disturbance_model:
        return None
    L2 = L[model.n:]
    target = np.sqrt(np.trace(Q[model.n:, model.n:]))
    got = np.sqrt(np.trace(L2 @ R @ L2.T))
    return float(abs(got - target) / target)


def _checked_q(q) -> float:
    return as_real("q", q, low=Q_MIN, high=Q_MAX)


def _continuation_path(q: float, start: float = Q_MIN,
                       factor: float = _CONTINUATION_FACTOR) -> list[float]:
    path = [start]
    while path[-1] * factor < q:
        path.append(path[-1] * factor)
    if path[-1] != q:
        path.append(q)
    return path


#: Verified gains already computed in this process, keyed by every input of :func:`_gain_at`
#: (docs/decisions/reproduce-speed.md, "One Riccati solve per distinct problem").
_GAIN_MEMO: "OrderedDict[tuple, PIObserverGain]" = OrderedDict()
_GAIN_MEMO_SIZE = 2048


def clear_gain_memo() -> None:
    """Forget every gain :func:`_gain_at` has kept, so that the next designs are solved afresh
    (the benchmarks time the solves, not the memo)."""
    _GAIN_MEMO.clear()


def _memo_key(model, q, Qx, Rm, scaling_from) -> tuple:
    def arr(a):
        return None if a is None else (a.shape, np.ascontiguousarray(a, dtype=float).tobytes())
    return (arr(model.A_e), arr(model.C_e), model.n, model.r, float(q), arr(Qx), arr(Rm), arr(scaling_from))


def _gain_at(model, q, Qx, Rm, scaling_from):
    """The verified gain at ``q`` (scaled by ``scaling_from``), from the memo when this process
    has solved the same problem: the result depends on these inputs only, so a hit is the
    identical gain (its arrays are read-only)."""
    key = _memo_key(model, q, Qx, Rm, scaling_from)
    hit = _GAIN_MEMO.get(key)
    if hit is not None:
        _GAIN_MEMO.move_to_end(key)
        return hit
    gain = _solve_gain_at(model, q, Qx, Rm, scaling_from)
    gain = replace(gain, R=np.array(gain.R))     # its own R: the caller's array stays writable
    for a in (gain.L, gain.P, gain.Q, gain.R):
        a.setflags(write=False)
    _GAIN_MEMO[key] = gain
    if len(_GAIN_MEMO) > _GAIN_MEMO_SIZE:
        _GAIN_MEMO.popitem(last=False)
    return gain


def _solve_gain_at(model, q, Qx, Rm, scaling_from):
    Q = _extended_weight(Qx, q, model.r)

    def identity_at_round_off(s):
        err = _identity_error(model, s.L, Q, Rm)
        return err is None or err <= 1e-12

    sol = solve_observer_riccati(model.A_e, model.C_e, Q, Rm, scaling_from=scaling_from,
                                 what=f"PI-Observer Riccati equation (2.21) at q = {q:g}",
                                 refine_unless=identity_at_round_off)
    ident = _identity_error(model, sol.L, Q, Rm)
    if ident is not None and not ident <= IDENTITY_TOLERANCE:
        raise RiccatiError(f"PI-Observer Riccati equation (2.21) at q = {q:g}: identity (2.31) "
                           f"||L2||_F = sqrt(r q) violated by {ident:.3g} (relative); "
                           f"residual {sol.residual:.3g}")
    return PIObserverGain(q=q, L=sol.L, P=sol.P, model=model, Q=Q, R=Rm, residual=sol.residual,
                          identity_error=ident, max_real_pole=sol.max_real_pole)


def _warm_start(model, q, Qx, Rm) -> np.ndarray | None:
    """The solution ``P`` at the continuation step below ``q`` (×100 steps from q = 1), whose
    diagonal scales the solve at ``q``; None when ``q`` is the first step."""
    P = None
    for qk in _continuation_path(q)[:-1]:
        P = _gain_at(model, qk, Qx, Rm, P).P
    return P


def pi_observer_gain(A, C, N, q, V=None, Q_x=None, R=None) -> PIObserverGain:
    r"""PI-Observer gain from the Riccati design (2.21)–(2.24), verified, for q ∈ [1, 1e30].

    This is the steady-state Kalman gain of the extended model (2.5)–(2.8): process noise
    covariance ``W = diag(Q_x, q I_r)`` on ``[x; d]`` (q is the intensity of the white noise
    driving the unknown input, Q_x that of the model error), measurement noise covariance
    ``V = R``.  It equals Drake's ``SteadyStateKalmanFilter(A_e, C_e, W, R)`` wherever Drake's
    solver succeeds (pendulum linearisation: 1e-15 … 5.6e-9 relative for q = 1e2 … 1e14;
    Drake's solver fails from q = 1e16 with "The system is not detectable"), and holds to
    q = 1e30 here.  So Q_x and R can be chosen as noise covariances.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Plant state matrix (2.1).
    C : array_like, shape (m, n)
        Measurement matrix.
    N : array_like, shape (n, r)
        Unknown-input matrix.
    q : float
        Design parameter in ``[1, 1e30]``: ``Q = diag(Q_x, q I_r)`` (2.22).
    V : array_like, shape (r, r), optional
        Disturbance model of (2.5); default 0.
    Q_x : array_like, shape (n, n), optional
        State weight, PSD; default ``I_n``.
    R : array_like, shape (m, m), optional
        Measurement weight, PD; default ``I_m``.

    Returns
    -------
    PIObserverGain

    Raises
    ------
    TypeError, ValueError
        q not a number or outside ``[1, 1e30]``; non-finite, asymmetric or indefinite weights.
    DimensionError
        Wrong shapes.
    ObservabilityError
        ``(A_e, C_e)`` not observable (2.11).
    RiccatiError
        The solution does not verify (residual, Hurwitz, identity (2.31)).

    Examples
    --------
    >>> import numpy as np, drake_pio as dp
    >>> A = np.array([[0., 1.], [0., 0.]]); C = [[1., 0.]]; N = [[0.], [1.]]
    >>> g = dp.pi_observer_gain(A, C, N, q=1e30)
    >>> bool(abs(np.linalg.norm(g.L2) / 1e15 - 1) < 1e-9)
    True
    """
    q = _checked_q(q)
    model = check_pi_observability(A, C, N, V)
    Qx, Rm = _checked_weights(model, Q_x, R)
    return _gain_at(model, q, Qx, Rm, _warm_start(model, q, Qx, Rm))


class ObserverGainGrid:
    """PI-Observer gains designed once on a grid of q and looked up by q — the API-Observer's cache.

    The grid is solved in increasing q, each solve scaled by the previous solution, so a
    31-point grid 1 … 1e30 costs 31 verified solves.

    Parameters
    ----------
    A, C, N, V, Q_x, R
        As in :func:`pi_observer_gain` (``B`` is not needed for the gain).
    q_values : array_like
        The grid; each value in ``[1, 1e30]``; sorted and de-duplicated here.

    Attributes
    ----------
    q_values : ndarray
    gains : list of PIObserverGain
    """

    def __init__(self, A, C, N, q_values, V=None, Q_x=None, R=None):
        qs = np.unique(np.asarray([_checked_q(q) for q in np.atleast_1d(q_values)], dtype=float))
        if qs.size == 0:
            raise ValueError("ObserverGainGrid: q_values must hold at least one value, got none")
        self.model = check_pi_observability(A, C, N, V)
        self.q_values = qs
        self.gains: list[PIObserverGain] = []
        Qx, Rm = _checked_weights(self.model, Q_x, R)
        P = _warm_start(self.model, qs[0], Qx, Rm)
        for qk in qs:
            g = _gain_at(self.model, qk, Qx, Rm, P)
            self.gains.append(g)
            P = g.P

    def __len__(self) -> int:
        return len(self.gains)

    def index_of(self, q: float) -> int:
        """Index of the grid point nearest to ``q`` in log scale."""
        return int(np.argmin(np.abs(np.log10(self.q_values) - np.log10(q))))

    def gain(self, q: float) -> PIObserverGain:
        """The cached gain at the grid point nearest to ``q`` (log scale)."""
        return self.gains[self.index_of(q)]


def luenberger_gain_lqr(A, C, Q=None, R=None) -> np.ndarray:
    """Luenberger observer gain from the observer Riccati equation (the "Lue" baseline, LQR form).

    ``A P + P A^T + Q - P C^T R^-1 C P = 0``, ``L = P C^T R^-1``, solved and verified as in
    :func:`solve_observer_riccati`.  Defaults: ``Q = I``, ``R = I``.
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    C = as_matrix("C", C, cols=n, cols_meaning="states of A")
    Qm = np.eye(n) if Q is None else symmetric("Q", as_matrix("Q", Q, rows=n, cols=n), psd=True)
    Rm = np.eye(C.shape[0]) if R is None else symmetric(
        "R", as_matrix("R", R, rows=C.shape[0], cols=C.shape[0]), pd=True)
    return solve_observer_riccati(A, C, Qm, Rm, what="Luenberger observer Riccati equation").L
