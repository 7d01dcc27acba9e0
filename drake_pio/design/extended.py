"""The extended model of the PI-Observer and its design checks — thesis (2.5)–(2.13).

Pure numpy: no pydrake here, so the design math can be tested and reused on its own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_matrix, as_real
from ..errors import DimensionError, ObservabilityError


@dataclass(frozen=True)
class ExtendedModel:
    r"""The extended model (2.5)–(2.8) of a plant with unknown inputs.

    .. math::

        \begin{bmatrix}\dot x\\ \dot d\end{bmatrix} =
        \underbrace{\begin{bmatrix}A & N\\ 0 & V\end{bmatrix}}_{A_e}
        \begin{bmatrix}x\\ d\end{bmatrix} +
        \underbrace{\begin{bmatrix}B\\ 0\end{bmatrix}}_{B_e} u,\qquad
        y = \underbrace{\begin{bmatrix}C & 0\end{bmatrix}}_{C_e}\begin{bmatrix}x\\ d\end{bmatrix}

    Attributes
    ----------
    A_e, B_e, C_e : ndarray
        ``(n+r, n+r)``, ``(n+r, p)``, ``(m, n+r)``.
    A, B, C, N, V : ndarray
        The plant matrices it was built from (``V`` is the ``(r, r)`` disturbance model;
        zero for the thesis's PI-Observer, ``f_design`` for the virtual sensor of §4.2).
    n, r, m, p : int
        Number of states, unknown inputs, measurements and known inputs.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    N: np.ndarray
    V: np.ndarray
    A_e: np.ndarray
    B_e: np.ndarray
    C_e: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def r(self) -> int:
        return self.N.shape[1]

    @property
    def m(self) -> int:
        return self.C.shape[0]

    @property
    def p(self) -> int:
        return self.B.shape[1]

    @property
    def has_constant_disturbance_model(self) -> bool:
        """True when ``V = 0`` (the thesis's PI-Observer): then identity (2.31) is exact."""
        return not np.any(self.V)


def extended_model(A, B, C, N, V=None) -> ExtendedModel:
    """Build the extended model (2.5)–(2.8).

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix of the plant (2.1).
    B : array_like, shape (n, p)
        Known-input matrix. ``p = 0`` is allowed (an ``(n, 0)`` array).
    C : array_like, shape (m, n)
        Measurement matrix (2.2).
    N : array_like, shape (n, r)
        Unknown-input (disturbance) matrix; a 1-D array is one column.
    V : array_like, shape (r, r), optional
        Disturbance dynamics ``d' = V d`` (2.5); default 0 (piecewise-constant ``d``, (2.7)).

    Returns
    -------
    ExtendedModel

    Raises
    ------
    DimensionError
        When a matrix has the wrong shape; the message names it and both shapes.
    ValueError
        When a matrix holds NaN or infinity.
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise DimensionError(f"A must be square, got {A.shape}")
    B = np.zeros((n, 0)) if B is None else as_matrix("B", B, rows=n, rows_meaning="states of A")
    C = as_matrix("C", C, cols=n, cols_meaning="states of A")
    N = as_matrix("N", N, rows=n, rows_meaning="states of A")
    r = N.shape[1]
    if r == 0:
        raise DimensionError("N must have at least one column (one unknown input), got (n, 0)")
    V = np.zeros((r, r)) if V is None else as_matrix("V", V, rows=r, cols=r,
                                                       rows_meaning="unknown inputs, columns of N",
                                                       cols_meaning="unknown inputs, columns of N")
    m = C.shape[0]
    A_e = np.block([[A, N], [np.zeros((r, n)), V]])
    B_e = np.vstack([B, np.zeros((r, B.shape[1]))])
    C_e = np.hstack([C, np.zeros((m, r))])
    return ExtendedModel(A=A, B=B, C=C, N=N, V=V, A_e=A_e, B_e=B_e, C_e=C_e)


def _distinct_eigenvalues(M: np.ndarray) -> np.ndarray:
    """Eigenvalues of ``M`` with clusters merged into their mean.

    A Jordan block of size k is computed as a ring of radius ~eps^(1/k); the mean of the
    ring is accurate to round-off, so the PBH test is done at the mean.
    """
    lam = np.linalg.eigvals(M)
    scale = max(1.0, np.abs(lam).max())
    tol = 1e-4 * scale
    remaining = list(lam)
    reps = []
    while remaining:
        seed = remaining.pop(0)
        cluster = [seed] + [z for z in remaining if abs(z - seed) < tol]
        remaining = [z for z in remaining if abs(z - seed) >= tol]
        reps.append(np.mean(cluster))
    return np.array(reps)


def check_pi_observability(A, C, N, V=None, *, tol: float = 1e-9) -> ExtendedModel:
    """Check that the extended pair ``(A_e, C_e)`` is observable — the PBH test (2.11).

    The test is scaled: ``A_e`` is balanced by a diagonal similarity (observability is
    invariant under it) and ``C_e`` is normalised, then for each distinct eigenvalue
    ``λ`` the smallest singular value of ``[λI - A_e; C_e]`` is compared with
    ``tol · max(1, ||A_e||)``.

    With a constant disturbance model (``V = 0``) the pair cannot be observable when
    ``r > m`` (at λ = 0 the PBH matrix has rank at most ``n + m``), and that is reported
    first; with a general ``V`` (a harmonic disturbance: r = 2 states for one measured sine)
    only the PBH test decides.

    Parameters
    ----------
    A, C, N, V : array_like
        As in :func:`extended_model`.
    tol : float
        Relative rank tolerance, finite and in ``(0, 1)``.

    Returns
    -------
    ExtendedModel
        The extended model (built once, so callers need not build it again).

    Raises
    ------
    ObservabilityError
        When ``V = 0`` and ``r > m`` (more constant unknown inputs than measurements) or a
        mode is unobservable; the message names the mode ``λ`` and the states it lives on.
    TypeError, ValueError
        ``tol`` not a number, NaN or outside ``(0, 1)``.
    """
    tol = as_real("check_pi_observability tol", tol, low=0.0, high=1.0, low_open=True,
                  high_open=True)
    A = as_matrix("A", A)
    model = extended_model(A, np.zeros((A.shape[0], 0)), C, N, V)
    if model.r > model.m and model.has_constant_disturbance_model:
        raise ObservabilityError(
            f"the extended pair (A_e, C_e) cannot be observable with a constant disturbance "
            f"model (V = 0), r = {model.r} unknown inputs and only m = {model.m} measurements "
            f"(need r <= m, or a disturbance model V)")
    Ae, Ce = model.A_e, model.C_e
    from scipy.linalg import matrix_balance
    Ab, (scaling, _perm) = matrix_balance(Ae, permute=False, separate=True)
    Cb = Ce * scaling[np.newaxis, :]
    norm_A = max(1.0, np.linalg.norm(Ab, 2))
    norm_C = np.linalg.norm(Cb, 2)
    if norm_C == 0:
        raise ObservabilityError("C is zero: no mode of the extended pair (A_e, C_e) is observable")
    Cb = Cb * (norm_A / norm_C)
    ne = Ae.shape[0]
    for lam in _distinct_eigenvalues(Ab):
        M = np.vstack([lam * np.eye(ne) - Ab, Cb])
        _, s, Vh = np.linalg.svd(M)
        if s[-1] <= tol * norm_A:
            mode = Vh[-1].conj() * scaling
            mode = mode / np.abs(mode).max()
            states = [f"{'x' if i < model.n else 'd'}{(i if i < model.n else i - model.n) + 1}"
                      for i in np.flatnonzero(np.abs(mode) > 1e-6)]
            lam_s = f"{lam.real:.6g}" if abs(lam.imag) < 1e-12 * norm_A else f"{lam:.6g}"
            raise ObservabilityError(
                f"the extended pair (A_e, C_e) is not observable: mode λ = {lam_s} "
                f"(on {', '.join(states)}) is not seen by C; PBH rank test (2.11) failed with "
                f"σ_min = {s[-1]:.3g} <= {tol:g}·||A_e||")
    return model


def convergence_condition(A, C, N) -> dict:
    """Evaluate the necessary convergence condition (2.13), ``C A^(k-1) N = 0`` for k = 2…n.

    A design diagnostic, not a check: it is reported, never raised.  As printed it fails
    at ``k = n`` on the integrator chains of Chapters 3–4 (``C A^(n-1) N = 1``), whose
    PI-Observers converge — so it cannot be a necessary condition in this literal form;
    the extracted text is likely garbled.  It is kept for the report only.

    Returns
    -------
    dict
        ``{"holds": bool, "violations": [k, ...], "norms": {k: ||C A^(k-1) N||}}`` with the
        norms relative to ``||C|| ||N|| max(1, ||A||)^(k-1)``.
    """
    A = as_matrix("A", A)
    n = A.shape[0]
    C = as_matrix("C", C, cols=n, cols_meaning="states of A")
    N = as_matrix("N", N, rows=n, rows_meaning="states of A")
    normA = max(1.0, np.linalg.norm(A, 2))
    base = max(np.linalg.norm(C, 2) * np.linalg.norm(N, 2), np.finfo(float).tiny)
    norms, violations = {}, []
    Ak = np.eye(n)
    for k in range(2, n + 1):
        Ak = Ak @ A
        rel = np.linalg.norm(C @ Ak @ N, 2) / (base * normA ** (k - 1))
        norms[k] = float(rel)
        if rel > 1e-12:
            violations.append(k)
    return {"holds": not violations, "violations": violations, "norms": norms}
