r"""The gain-based performance criterion ``P_K`` of thesis (3.32).

.. math::

    P_{\mathbf K} = \Big[\int_0^T \mathbf u^T\mathbf u\,dt,\ \int_0^T \mathbf e^T\mathbf e\,dt\Big]_{\mathbf K}

evaluated for each controller gain ``K`` of a family (pole placement at a swept pole location);
the points, drawn for increasing gain, form a trajectory in the (input energy, error energy)
plane (Figs. 3.8, 4.2–4.4).  "Closer to the origin" reads as more effective, "less change under
disturbance" as more robust (§3.4.2).

Pure numpy: the integrals come from sampled signals by the trapezoid rule.  Samples may repeat a
time (Drake logs do at a forced publish; a zero-length interval adds nothing) but must not go
back in time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_real, require_finite
from ..errors import DimensionError


@dataclass(frozen=True)
class CriterionPoint:
    """One point of ``P_K`` (3.32).

    Attributes
    ----------
    input_energy : float
        ``∫_0^T u^T u dt`` (input units² · s).
    error_energy : float
        ``∫_0^T e^T e dt`` (output units² · s).
    window : float
        The time window ``T``, s.
    """

    input_energy: float
    error_energy: float
    window: float

    def as_array(self) -> np.ndarray:
        """``[∫u², ∫e²]`` as in (3.32)."""
        return np.array([self.input_energy, self.error_energy])


def _samples(name: str, value, n: int) -> np.ndarray:
    try:
        S = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real array of samples, got {type(value).__name__}") from e
    if S.ndim == 1:
        S = S.reshape(-1, 1)
    if S.ndim != 2:
        raise DimensionError(f"{name} must be 1-D (one channel) or 2-D (samples × channels), "
                             f"got shape {S.shape}")
    if S.shape[0] != n:
        if S.shape[1] == n and S.shape[0] != n:
            hint = " (Drake's log.data() is channels × samples: pass its transpose)"
        else:
            hint = ""
        raise DimensionError(f"{name} must have {n} rows (one per sample of t), got {S.shape}{hint}")
    require_finite(name, S)
    return S


def _times(t) -> np.ndarray:
    try:
        t = np.array(t, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"t must be a real vector of sample times, got {type(t).__name__}") from e
    if t.ndim != 1:
        raise DimensionError(f"t must be a 1-D vector of sample times, got shape {t.shape}")
    if t.size < 2:
        raise DimensionError(f"t must hold at least 2 samples, got {t.size}")
    require_finite("t", t)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        i = int(back[0])
        raise ValueError(f"t must be non-decreasing; t[{i + 1}] = {t[i + 1]:g} < t[{i}] = {t[i]:g}")
    return t


def _window(t: np.ndarray, S: np.ndarray, T: float):
    """Samples on ``[t[0], T]``, the value at ``T`` interpolated linearly when needed."""
    keep = t <= T
    tw, Sw = t[keep], S[keep]
    if tw[-1] < T:
        j = int(np.searchsorted(t, T))
        w = (T - t[j - 1]) / (t[j] - t[j - 1])
        tw = np.append(tw, T)
        Sw = np.vstack([Sw, (1 - w) * S[j - 1] + w * S[j]])
    return tw, Sw


def _integral_of_square(t: np.ndarray, S: np.ndarray) -> float:
    return float(np.trapezoid(np.sum(S * S, axis=1), t))


def performance_criterion(t, u, e, T: float | None = None) -> CriterionPoint:
    r"""``P_K = [∫_0^T u^T u dt, ∫_0^T e^T e dt]`` of (3.32) from sampled signals (trapezoid rule).

    Parameters
    ----------
    t : (N,) array_like
        Sample times, s, non-decreasing, starting at 0 (the window's start).
    u : (N,) or (N, m) array_like
        Control input samples (one row per time).
    e : (N,) or (N, l) array_like
        Control error samples ``y - y_ref``.
    T : float, optional
        Window length, s (thesis: 10 s).  Default: the whole record ``t[-1] - t[0]``.  The
        record must cover ``[0, T]``; later samples are ignored, and the integrand at ``T`` is
        interpolated linearly between the neighbouring samples.

    Returns
    -------
    CriterionPoint

    Raises
    ------
    DimensionError
        Fewer than 2 samples, or ``u``/``e`` rows not matching ``t``.
    ValueError
        Non-finite samples, times going backwards, a record not starting at 0 or shorter than
        ``T``, ``T <= 0``.
    TypeError
        Non-numeric input.

    Examples
    --------
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> performance_criterion(t, np.ones_like(t), np.zeros_like(t), T=10.0).input_energy
    10.0
    """
    t = _times(t)
    U = _samples("u", u, t.size)
    E = _samples("e", e, t.size)
    scale = max(1.0, abs(t[-1]))
    if abs(t[0]) > 1e-9 * scale:
        raise ValueError(f"t must start at 0 (the start of the window of (3.32)), got t[0] = {t[0]:g}")
    if T is None:
        T = float(t[-1])
        if T <= 0:
            raise ValueError(f"t must span a positive time, got [{t[0]:g}, {t[-1]:g}]")
    else:
        T = as_real("T", T, low=0.0, low_open=True)
        if t[-1] < T * (1 - 1e-12):
            raise ValueError(f"the record must cover the window T = {T:g} s; it ends at t = {t[-1]:g} s")
        T = min(T, float(t[-1]))
    tw, Uw = _window(t, U, T)
    _, Ew = _window(t, E, T)
    return CriterionPoint(input_energy=_integral_of_square(tw, Uw),
                          error_energy=_integral_of_square(tw, Ew), window=T)
