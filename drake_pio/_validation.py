"""Input checks shared by every layer: one place, so every message reads the same.

All helpers raise before any work is done and name the object, the expected and the
actual value (docs/decisions/reliability.md, "Validation where users write").
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import DimensionError

#: Largest seed Drake's ``RandomGenerator`` (a 32-bit Mersenne twister) keeps distinct.
SEED_MAX = 2 ** 32 - 1


def _refuse_complex(name: str, value, kind: str) -> None:
    """Raise ``TypeError`` for a complex array: a float cast would drop the imaginary part."""
    if np.iscomplexobj(value):
        raise TypeError(f"{name} must be a real {kind}, got a complex array "
                        f"(dtype {np.asarray(value).dtype}); casting would drop its imaginary "
                        f"part — pass .real explicitly if that is meant")


def as_matrix(name: str, value, rows: int | None = None, cols: int | None = None,
              *, rows_meaning: str = "", cols_meaning: str = "") -> np.ndarray:
    """Return ``value`` as a finite 2-D float array of the expected shape.

    A 1-D input is read as a column when ``cols == 1`` and as a row when ``rows == 1``.
    A complex array is a ``TypeError`` (never cast to its real part).
    """
    _refuse_complex(name, value, "matrix")
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real matrix, got {type(value).__name__}") from e
    if M.ndim == 0:
        M = M.reshape(1, 1)
    elif M.ndim == 1:
        M = M.reshape(-1, 1) if (cols == 1 or (rows is not None and rows == M.size and rows != 1)) \
            else M.reshape(1, -1)
    if M.ndim != 2:
        raise DimensionError(f"{name} must be a 2-D matrix, got an array of shape {M.shape}")
    if rows is not None and M.shape[0] != rows:
        why = f" ({rows_meaning})" if rows_meaning else ""
        raise DimensionError(f"{name} must have {rows} rows{why}, got {M.shape}")
    if cols is not None and M.shape[1] != cols:
        why = f" ({cols_meaning})" if cols_meaning else ""
        raise DimensionError(f"{name} must have {cols} columns{why}, got {M.shape}")
    require_finite(name, M)
    return M


def as_vector(name: str, value, size: int | None = None, *, meaning: str = "") -> np.ndarray:
    """Return ``value`` as a finite 1-D float array (of ``size`` entries when given).

    A complex array is a ``TypeError`` (never cast to its real part).
    """
    _refuse_complex(name, value, "vector")
    try:
        v = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be a real vector, got {type(value).__name__}") from e
    if size is not None and v.size != size:
        why = f" ({meaning})" if meaning else ""
        raise DimensionError(f"{name} must have {size} entries{why}, got {v.size}")
    require_finite(name, v)
    return v


def require_finite(name: str, M: np.ndarray) -> None:
    """Raise ``ValueError`` naming the first non-finite entry of ``M``."""
    bad = ~np.isfinite(M)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite; entry {idx if len(idx) > 1 else idx[0]} is {M[idx]}")


def as_real(name: str, value, *, low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False) -> float:
    """Return ``value`` as a float in the interval given by ``low``/``high``.

    Raises ``TypeError`` for a non-number (including bool and complex) and ``ValueError``
    with the range for NaN, infinity, an out-of-range value or an int too large for a float.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf if value > 0 else -math.inf
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    interval = f"{lo_b}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{hi_b}"
    ok = np.isfinite(x)
    if ok and low is not None:
        ok = x > low if low_open else x >= low
    if ok and high is not None:
        ok = x < high if high_open else x <= high
    if not ok:
        shown = (f"an integer of {len(str(abs(int(value))))} digits" if math.isinf(x)
                 and isinstance(value, numbers.Integral) else repr(value))
        raise ValueError(f"{name} must be in {interval}, got {shown}")
    return x


def as_seed(name: str, value) -> int:
    """Return ``value`` as a random seed in ``[0, SEED_MAX]``.

    Drake's ``RandomGenerator`` keeps a seed modulo 2**32, so seeds 0, 2**32 and 2**40 give
    the same noise; a larger seed is refused rather than silently aliased (hash it to 32
    bits yourself, e.g. ``seed % 2**32``, if that is what you mean).

    Raises ``TypeError`` for a non-integer (including bool) and ``ValueError`` outside the range.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be a non-negative integer, got {type(value).__name__} {value!r}")
    if not 0 <= int(value) <= SEED_MAX:
        raise ValueError(f"{name} must be a non-negative integer below 2**32 (Drake's "
                         f"RandomGenerator keeps 32 bits: a larger seed repeats the noise of "
                         f"seed mod 2**32), got {int(value)}")
    return int(value)


def symmetric(name: str, M: np.ndarray, *, psd: bool = False, pd: bool = False) -> np.ndarray:
    """Symmetrise ``M`` when its asymmetry is round-off; raise when it is not, or not (semi)definite."""
    if M.shape[0] != M.shape[1]:
        raise DimensionError(f"{name} must be square, got {M.shape}")
    scale = max(np.abs(M).max(), np.finfo(float).tiny)
    asym = np.abs(M - M.T).max() / scale
    if asym > 1e-10:
        raise ValueError(f"{name} must be symmetric; relative asymmetry is {asym:.3g}")
    S = 0.5 * (M + M.T)
    if psd or pd:
        # Scale-free test: the matrix may span 30 decades (Q = diag(I, 1e30 I)).
        d = np.sqrt(np.abs(np.diag(S)))
        d[d == 0] = 1.0
        w = np.linalg.eigvalsh(S / np.outer(d, d))
        tol = 1e-12 * max(1.0, np.abs(w).max())
        if pd and w.min() <= tol:
            raise ValueError(f"{name} must be positive definite; smallest scaled eigenvalue {w.min():.3g}")
        if psd and w.min() < -tol:
            raise ValueError(f"{name} must be positive semidefinite; smallest scaled eigenvalue {w.min():.3g}")
    return S


def reject_unknown(name: str, kwargs: dict) -> None:
    """Raise ``TypeError`` for unexpected keyword arguments (python-control's habit)."""
    if kwargs:
        raise TypeError(f"{name}() got unexpected keyword argument(s): {', '.join(sorted(kwargs))}")
