r"""Pole placement, and the one rule for the Luenberger observer matched to a PI-Observer.

Everything here places the poles of ``A - L C`` (observers) or ``A - B K`` (state feedback)
at given locations, with numpy/scipy only:

* :func:`characteristic_polynomial` — the real coefficients of ``Π (s - p_j)``;
* :func:`luenberger_gain_place` — a Luenberger gain for any ``(A, C)``;
* :func:`integrator_chain` (3.10), :func:`chain_feedback_gain` (3.12),
  :func:`chain_observer_gain` — the integrator chains of the EFL loops (Chapter 3), placed
  exactly for repeated poles;
* :func:`butterworth_poles`, :func:`fastest_poles` — pole patterns;
* :func:`matched_luenberger_poles` — **the** rule that gives the Luenberger baseline of a
  PI-Observer design (EFL-Lue against EFL-PIO in §3.4 and §4.1, the Luenberger observer of
  the Chapter 2 demonstration), see docs/decisions/luenberger-baseline.md.

The matched rule
----------------
The thesis compares PI-Observers with Luenberger observers but gives no Luenberger gains.
The baseline here is the Luenberger observer of the same order-``n`` plant with the **same
speed** as the PI-Observer designed at ``q`` (its ``n + p`` poles ``λ_j`` of
``A_e - L C_e``, (2.9)), so that only the disturbance model differs.  ``shape`` states how
"the same speed" is read:

* ``"butterworth"`` — the ``n`` Butterworth poles of radius ``ω = (Π |λ_j|)^(1/(n+p))``,
  the geometric mean of the PI-Observer's pole magnitudes (the spring chain, §3.4.2);
* ``"real"`` — ``n`` real poles at ``-ω``, the same radius (the hydraulic cylinder, §4.1);
* ``"fastest"`` — the PI-Observer's ``n`` poles of largest magnitude, a conjugate pair split
  by the cut made real (the mass-spring-damper demonstration).
"""

from __future__ import annotations

import warnings
from typing import Sequence

import numpy as np

from .._validation import as_matrix, as_real
from .riccati import pi_observer_gain

__all__ = ["LUENBERGER_SHAPES", "butterworth_poles", "chain_feedback_gain", "chain_observer_gain",
           "characteristic_polynomial", "fastest_poles", "integrator_chain",
           "luenberger_gain_place", "luenberger_poles_matching", "matched_luenberger_poles"]

LUENBERGER_SHAPES = ("butterworth", "real", "fastest")
"""The shapes of :func:`matched_luenberger_poles`."""


def characteristic_polynomial(poles) -> np.ndarray:
    """Real coefficients ``[1, a_{k-1}, …, a_0]`` of ``Π (s - p_j)``.

    Raises
    ------
    ValueError
        When the poles are not closed under conjugation (the polynomial is not real).
    """
    coeffs = np.poly(np.asarray(poles, dtype=complex).reshape(-1))
    if np.abs(coeffs.imag).max() > 1e-9 * max(1.0, np.abs(coeffs.real).max()):
        raise ValueError(f"complex poles must come in conjugate pairs, got {poles!r}")
    return coeffs.real.copy()


def luenberger_gain_place(A, C, poles) -> np.ndarray:
    """Luenberger observer gain by pole placement: ``eig(A - L C) = poles``.

    One measurement: Ackermann's formula ``L = p(A) O^{-1} e_n`` on the observability matrix
    ``O``, exact for repeated poles (``scipy.signal.place_poles`` refuses a pole repeated more
    often than there are outputs).  Several measurements: ``place_poles`` on the dual pair
    ``(A^T, C^T)``.

    Raises
    ------
    ValueError
        When the poles do not number n, are not finite, lie in the closed right half-plane
        or are not closed under conjugation, or the pair is (numerically) unobservable.
    """
    from scipy.signal import place_poles
    A = as_matrix("A", A)
    n = A.shape[0]
    C = as_matrix("C", C, cols=n, cols_meaning="states of A")
    p = np.asarray(poles, dtype=complex).reshape(-1)
    if p.size != n:
        raise ValueError(f"poles must number {n} (states of A), got {p.size}")
    if not np.all(np.isfinite(p)) or np.any(p.real >= 0):
        raise ValueError(f"poles must be finite with negative real part, got {p}")
    coeffs = characteristic_polynomial(p)
    if C.shape[0] > 1:
        # place_poles warns when its robustness iteration (not the placement) stops early;
        # the placed spectrum is checked instead (relative 1e-6; distinct poles here, since
        # place_poles refuses a pole repeated more often than there are outputs).
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Convergence was not reached")
            L = place_poles(A.T, C.T, p).gain_matrix.T
        got = np.sort_complex(np.linalg.eigvals(A - L @ C))
        want = np.sort_complex(p)
        if np.max(np.abs(got - want)) > 1e-6 * np.max(np.abs(want)):
            raise ValueError(f"pole placement failed: asked {want.tolist()}, got {got.tolist()}")
        return L
    O = np.vstack([C @ np.linalg.matrix_power(A, k) for k in range(n)])
    if np.linalg.cond(O) > 1e12:
        raise ValueError(f"(A, C) is not observable enough for pole placement: cond(O) = "
                         f"{np.linalg.cond(O):.3g}")
    pA = sum(c * np.linalg.matrix_power(A, n - k) for k, c in enumerate(coeffs))
    return pA @ np.linalg.solve(O, np.eye(n)[:, [n - 1]])


def integrator_chain(r: int):
    """The per-channel integrator chain (3.10): ``A_i, B_i, C_i, N_i`` for relative degree r.

    ``A_i`` has ones on the superdiagonal, ``B_i = N_i = e_r`` (the unknown input enters the
    last state, like ``v_i``), ``C_i = e_1^T`` (the measured output ``y_i``).
    """
    r = int(r)
    if r < 1:
        raise ValueError(f"relative degree r must be >= 1, got {r}")
    A = np.eye(r, k=1)
    B = np.zeros((r, 1)); B[-1, 0] = 1.0
    C = np.zeros((1, r)); C[0, 0] = 1.0
    return A, B, C, B.copy()


def chain_feedback_gain(poles: Sequence[complex]) -> np.ndarray:
    """State feedback ``K^i`` (3.12) placing the poles of an integrator chain.

    For the chain (3.10) ``A_i - B_i K^i`` is a companion matrix, so
    ``K^i = [a_0, a_1, …, a_{r-1}]`` with ``s^r + a_{r-1} s^{r-1} + … + a_0 = Π (s - p_j)``
    (exact for repeated poles, unlike general pole placement).  Complex poles must come in
    conjugate pairs and lie in the open left half-plane (a right-half-plane root is refused,
    for the controller and for the observer gains of :func:`chain_observer_gain`).

    Returns
    -------
    (1, r) ndarray
    """
    p = np.asarray(poles, dtype=complex).reshape(-1)
    if p.size == 0 or not np.all(np.isfinite(p)):
        raise ValueError(f"poles must be a non-empty finite sequence, got {poles!r}")
    if np.any(p.real >= 0):
        raise ValueError(f"the closed-loop polynomial Π (s - p_j) has roots in the closed right "
                         f"half-plane {p[p.real >= 0].tolist()}: the linearized loop (3.12) "
                         f"would be unstable; poles must have negative real parts, got {poles!r}")
    return characteristic_polynomial(p)[1:][::-1].reshape(1, -1).copy()


def chain_observer_gain(poles: Sequence[complex]) -> np.ndarray:
    """Observer gain ``L`` placing the poles of ``A - L C`` for an integrator chain of length
    ``k = len(poles)`` measured at its first state (``C = e_1^T``).

    The extended model (3.11) of a chain (3.10) with ``N_i = e_{r_i}`` is itself a chain of
    length ``r_i + 1``, so this gives both the Luenberger (``k = r_i``) and the PI-Observer
    (``k = r_i + 1``, ``L = [L_1i; L_2i]``) gains, exactly for repeated poles (which
    ``scipy.signal.place_poles`` refuses with one output):
    ``det(sI - A + L C) = s^k + L_1 s^{k-1} + … + L_k = Π (s - p_j)``.

    Returns
    -------
    (k, 1) ndarray
    """
    return chain_feedback_gain(poles)[0, ::-1].reshape(-1, 1).copy()


def butterworth_poles(order: int, radius: float) -> np.ndarray:
    """The ``order`` stable Butterworth poles of radius ``radius`` (1/s), conjugates exact."""
    order = int(order)
    radius = as_real("radius", radius, low=0.0, low_open=True)
    k = np.arange(order // 2)
    ang = np.pi / 2 + np.pi * (2 * k + 1) / (2 * order)
    upper = radius * np.exp(1j * ang)
    poles = np.concatenate([upper, upper.conj()])
    if order % 2:
        poles = np.append(poles, -radius)
    return poles


def fastest_poles(poles, count: int) -> np.ndarray:
    """The ``count`` poles of largest magnitude; a conjugate pair split at the end is made real."""
    chosen = np.array(sorted(poles, key=lambda p: -abs(p))[:count])
    if abs(chosen.imag.sum()) > 1e-9 * abs(chosen).max():
        chosen[-1] = chosen[-1].real
    return chosen


def matched_luenberger_poles(pio_gain_or_poles, order: int, *,
                             shape: str = "butterworth") -> np.ndarray:
    """The poles of the Luenberger observer matched to a PI-Observer (module docstring).

    Parameters
    ----------
    pio_gain_or_poles : PIObserverGain or sequence of complex
        The PI-Observer's design (its ``observer_poles``, the eigenvalues of ``A_e - L C_e``
        of (2.9)), or those poles (1/s).
    order : int
        ``n``, the number of Luenberger poles (the plant's states).
    shape : {"butterworth", "real", "fastest"}
        How the PI-Observer's speed is carried over (docs/decisions/luenberger-baseline.md).

    Returns
    -------
    (order,) ndarray of complex (conjugates exact), for :func:`luenberger_gain_place` or
    :func:`chain_observer_gain`.

    Raises
    ------
    ValueError
        An unknown ``shape``, ``order < 1``, more poles asked than the PI-Observer has, or
        poles that are not finite and stable.
    """
    if shape not in LUENBERGER_SHAPES:
        raise ValueError(f"matched_luenberger_poles: shape must be one of {LUENBERGER_SHAPES}, "
                         f"got {shape!r}")
    poles = getattr(pio_gain_or_poles, "observer_poles", pio_gain_or_poles)
    p = np.asarray(poles, dtype=complex).reshape(-1)
    if isinstance(order, bool) or int(order) != order or not 1 <= order <= p.size:
        raise ValueError(f"matched_luenberger_poles: order must be an integer in [1, {p.size}] "
                         f"(the PI-Observer has {p.size} poles), got {order!r}")
    if not np.all(np.isfinite(p)) or np.any(p.real >= 0):
        raise ValueError(f"matched_luenberger_poles: the PI-Observer's poles must be finite and "
                         f"stable, got {p.tolist()}")
    order = int(order)
    if shape == "fastest":
        return fastest_poles(poles, order)
    radius = float(np.exp(np.mean(np.log(np.abs(p)))))
    if shape == "real":
        return np.full(order, -radius, dtype=complex)
    return butterworth_poles(order, radius)


def luenberger_poles_matching(r: int, q: float) -> np.ndarray:
    """The matched Luenberger poles (``shape="butterworth"``) of an ``r``-chain at ``q``.

    :func:`matched_luenberger_poles` of the PI-Observer (Riccati design (2.21),
    ``Q = diag(I, q)``, ``R = 1``) of the chain (3.10) of length ``r``.
    """
    A, _, C, N = integrator_chain(r)
    return matched_luenberger_poles(pi_observer_gain(A, C, N, q), r, shape="butterworth")
