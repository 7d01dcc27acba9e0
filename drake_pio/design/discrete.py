r"""Discrete-time PI-Observers — thesis §2.4.4 and (4.10).

The continuous closed-loop observer ``z' = (A_e - L C_e) z + [B_e, L] [u; y]`` discretised
exactly with a zero-order hold of period ``T``:

.. math::  z(k+1) = A_d z(k) + B_d u(k) + L_d y(k),\qquad
           \begin{bmatrix}A_d & [B_d\ L_d]\\ 0 & I\end{bmatrix} =
           \exp\!\left(\begin{bmatrix}A_e - L C_e & [B_e\ L]\\ 0 & 0\end{bmatrix} T\right).

Since ``A_e - L C_e`` is Hurwitz, ``|eig(A_d)| < 1`` for every gain and period; at high q
``A_d ≈ 0`` (a near-deadbeat observer, as (4.10) shows).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, as_real
from ..errors import RiccatiError
from .extended import ExtendedModel, check_pi_observability, extended_model
from .riccati import _checked_q, _checked_weights, _continuation_path, _extended_weight, _scaling_from


@dataclass(frozen=True)
class DiscreteObserver:
    """``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)``, ``y_hat(k) = C_e z(k)``; period ``T`` (s)."""

    A_d: np.ndarray
    B_d: np.ndarray
    L_d: np.ndarray
    C_e: np.ndarray
    period: float

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(np.linalg.eigvals(self.A_d)).max())


def zoh(F: np.ndarray, G: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation of ``x' = F x + G w``: returns ``(F_d, G_d)``."""
    nx, nw = F.shape[0], G.shape[1]
    M = np.zeros((nx + nw, nx + nw))
    M[:nx, :nx] = F
    M[:nx, nx:] = G
    E = sla.expm(M * period)
    return E[:nx, :nx], E[:nx, nx:]


def _checked_period(period) -> float:
    return as_real("period", period, low=0.0, low_open=True)


def discretize_observer(model: ExtendedModel, L, period) -> DiscreteObserver:
    """Exact ZOH discretisation of the continuous PI-Observer (4.10).

    Parameters
    ----------
    model : ExtendedModel
        From :func:`~drake_pio.extended_model`.
    L : array_like, shape (n+r, m)
        Continuous observer gain (e.g. ``pi_observer_gain(...).L``).
    period : float
        Sampling period ``T_dis`` in seconds, > 0.

    Returns
    -------
    DiscreteObserver
    """
    if not isinstance(model, ExtendedModel):
        raise TypeError(f"model must be an ExtendedModel (from extended_model), got {type(model).__name__}")
    T = _checked_period(period)
    L = as_matrix("L", L, rows=model.A_e.shape[0], cols=model.m,
                  rows_meaning="extended states n+r", cols_meaning="measurements m")
    F = model.A_e - L @ model.C_e
    Fd, Gd = zoh(F, np.hstack([model.B_e, L]), T)
    p = model.B_e.shape[1]
    return DiscreteObserver(A_d=Fd, B_d=Gd[:, :p], L_d=Gd[:, p:], C_e=model.C_e, period=T)


def discrete_pi_observer(A, B, C, N, q, period, V=None, Q_x=None, R=None) -> tuple[DiscreteObserver, np.ndarray]:
    r"""Discrete PI-Observer designed from the discrete Riccati equation (an option to (4.10)).

    The extended model is discretised with a ZOH, ``Φ = e^{A_e T}``, ``Γ = ∫ e^{A_e τ} dτ B_e``,
    and the predictor gain solves

    .. math::  P = Φ P Φ^T + Q - Φ P C_e^T (C_e P C_e^T + R)^{-1} C_e P Φ^T,\quad
               K = Φ P C_e^T (C_e P C_e^T + R)^{-1},

    giving ``z(k+1) = (Φ - K C_e) z(k) + Γ u(k) + K y(k)``.  ``Q = diag(Q_x, q I_r)`` as in
    (2.22).  Solved on a diagonally scaled problem with a continuation in q, and verified
    (residual, Schur stability).

    Returns
    -------
    (DiscreteObserver, K)
    """
    q = _checked_q(q)
    T = _checked_period(period)
    model = check_pi_observability(A, C, N, V)
    B_e = extended_model(A, B, C, N, V).B_e
    Phi, Gam = zoh(model.A_e, B_e, T)
    Ce = model.C_e
    Qx, Rm = _checked_weights(model, Q_x, R)
    P = None
    for qk in _continuation_path(q):
        Q = _extended_weight(Qx, qk, model.r)
        s = _scaling_from(P, Phi.shape[0])
        Phs = Phi * (1.0 / s)[:, None] * s[None, :]
        Cs = Ce * s[None, :]
        Qs = Q / np.outer(s, s)
        try:
            Ps = sla.solve_discrete_are(Phs.T, Cs.T, Qs, Rm)
        except (np.linalg.LinAlgError, ValueError) as e:
            raise RiccatiError(f"discrete PI-Observer Riccati equation at q = {qk:g}: {e}") from e
        Ps = 0.5 * (Ps + Ps.T)
        S_inn = Cs @ Ps @ Cs.T + Rm
        Ks = Phs @ Ps @ Cs.T @ np.linalg.inv(S_inn)
        res = Phs @ Ps @ Phs.T + Qs - Ks @ S_inn @ Ks.T - Ps
        rel = np.linalg.norm(res) / max(np.linalg.norm(Ps) + np.linalg.norm(Qs), 1e-300)
        rho = np.abs(np.linalg.eigvals(Phs - Ks @ Cs)).max()
        if not rel <= 1e-8 or not rho < 1:
            raise RiccatiError(f"discrete PI-Observer Riccati equation at q = {qk:g}: relative "
                               f"residual {rel:.3g}, spectral radius {rho:.6g}")
        P = Ps * np.outer(s, s)
        K = Ks * s[:, None]
    return DiscreteObserver(A_d=Phi - K @ Ce, B_d=Gam, L_d=K, C_e=Ce, period=T), K
