"""Input checks shared by every layer: one place, so every message reads the same.

All helpers raise before any work is done and name the object, the expected and the
actual value (docs/decisions/reliability.md, "Validation where users write").

Parameter dataclasses declare each field once with :func:`param` — default, unit, source
(thesis table or equation) and range side by side — and :func:`check_fields` derives their
validation from the declaration; :func:`parameter_table` renders the declaration
(docs/decisions/parameters.md).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import numbers

import numpy as np

from .errors import DimensionError


#: Up to this many entries :func:`all_finite` sums a Python list (1.9 µs on 41 entries against
#: 2.8 µs for ``np.isfinite(v).all()``; 12 µs against 3.3 µs on 527 entries).
SUM_TEST_MAX = 64


def all_finite(values) -> bool:
    """True when every entry of the float array ``values`` is finite (no NaN, no ±inf).

    The hot-path check of the systems, the guards and the simulation monitor.  A 1-D array of
    at most :data:`SUM_TEST_MAX` entries is tested by the Python ``sum`` of its entries: NaN
    and inf propagate through it, it raises no numpy warning, and a sum that overflows on
    finite entries falls to the per-entry test.  Otherwise ``np.isfinite(values).all()`` (the
    array method skips the dispatch of ``np.all``: 2.8 µs against 4.7 µs on 21 entries,
    docs/decisions/reproduce-speed.md).
    """
    if values.ndim == 1 and values.size <= SUM_TEST_MAX and math.isfinite(sum(values.tolist())):
        return True
    return bool(np.isfinite(values).all())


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


def _interval(low, high, low_open: bool, high_open: bool) -> str:
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    return f"{lo_b}{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}{hi_b}"


def _unit_text(unit: str) -> str:
    """`` kg`` after a range in a message; nothing for a pure number (``"-"``) or no unit."""
    return f" {unit}" if unit and unit != "-" else ""


def as_real(name: str, value, *, low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False, unit: str = "") -> float:
    """Return ``value`` as a float in the interval given by ``low``/``high``.

    ``unit``, when given, follows the interval in the message (``"mass must be in (0, inf]
    kg, got -1.0"``).  Raises ``TypeError`` for a non-number (including bool and complex) and
    ``ValueError`` with the range for NaN, infinity, an out-of-range value or an int too large
    for a float.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf if value > 0 else -math.inf
    ok = math.isfinite(x)
    if ok and low is not None:
        ok = x > low if low_open else x >= low
    if ok and high is not None:
        ok = x < high if high_open else x <= high
    if not ok:
        interval = _interval(low, high, low_open, high_open) + _unit_text(unit)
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


def as_integer(name: str, value, *, low: int | None = None, high: int | None = None,
               unit: str = "") -> int:
    """Return ``value`` as an int in ``[low, high]``.

    Raises ``TypeError`` for a non-integer (including bool and a float such as ``2.0``) and
    ``ValueError`` outside the range.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__} {value!r}")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        want = (f">= {low}" if high is None else f"<= {high}" if low is None
                else f"in [{low}, {high}]")
        raise ValueError(f"{name} must be an integer {want}{_unit_text(unit)}, got {v}")
    return v


def as_bool(name: str, value) -> bool:
    """Return ``value`` as a bool; anything but ``bool`` / ``numpy.bool_`` is a ``TypeError``."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__} {value!r}")
    return bool(value)


def as_choice(name: str, value, choices) -> str:
    """Return ``value`` when it is one of the strings ``choices``; ``TypeError``/``ValueError`` otherwise."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a str (one of {tuple(choices)}), got "
                        f"{type(value).__name__} {value!r}")
    if choices is not None and value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}, got {value!r}")
    return value


# --------------------------------------------------------------------------------------------
# Declared parameter fields (docs/decisions/parameters.md)
# --------------------------------------------------------------------------------------------

#: The ``kind`` of a declared field that holds a vector of reals (a YAML list).
VECTOR = "vector"

_KINDS = (float, int, bool, str, VECTOR)


def param(default=dataclasses.MISSING, unit: str = "", source: str = "", *,
          low=None, high=None, low_open: bool = False, high_open: bool = False,
          kind=float, choices=None, size: int | None = None, doc: str | None = None):
    """A dataclass field declared once: default, unit, source and admissible range.

    Parameters
    ----------
    default
        The default value; ``dataclasses.MISSING`` for a required field, ``None`` for a field
        that may be absent (``Optional[...]``; YAML ``null``).  A list default becomes a
        ``default_factory`` (each instance gets its own copy).
    unit : str
        SI (or the model's) unit, ``"-"`` for a pure number.
    source : str
        Where the value comes from: the thesis table or equation, or ``"assumed"``.
    low, high, low_open, high_open
        The admissible interval; open ends exclude the bound.  For ``kind=VECTOR`` the
        interval applies to every entry.
    kind
        ``float`` (:func:`as_real`), ``int`` (:func:`as_integer`), ``bool`` (:func:`as_bool`),
        ``str`` (:func:`as_choice`, with ``choices``) or :data:`VECTOR` (:func:`as_vector`,
        with ``size`` entries when given).
    doc : str, optional
        A one-line meaning, shown by :func:`parameter_table`.

    Returns
    -------
    dataclasses.Field
        Its ``metadata`` holds ``unit``, ``source``, ``doc`` and the ``check``
        (:func:`check_fields` reads it).
    """
    if kind not in _KINDS:
        raise ValueError(f"param: kind must be one of float, int, bool, str, VECTOR, got {kind!r}")
    check = dict(kind=kind, low=low, high=high, low_open=low_open, high_open=high_open,
                 choices=None if choices is None else tuple(choices), size=size,
                 optional=default is None)
    metadata = {"unit": unit, "source": source, "doc": doc, "check": check}
    if isinstance(default, (list, dict, np.ndarray)):
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _check_value(name: str, value, unit: str, check: dict):
    kind, low, high = check["kind"], check["low"], check["high"]
    if kind is float:
        as_real(name, value, low=low, high=high, low_open=check["low_open"],
                high_open=check["high_open"], unit=unit)
    elif kind is int:
        as_integer(name, value, low=low, high=high, unit=unit)
    elif kind is bool:
        as_bool(name, value)
    elif kind is str:
        as_choice(name, value, check["choices"])
    else:
        v = as_vector(name, value, check["size"])
        bad = np.zeros(v.shape, bool)
        if low is not None:
            bad |= v <= low if check["low_open"] else v < low
        if high is not None:
            bad |= v >= high if check["high_open"] else v > high
        if bad.any():
            lo_op, hi_op = (">" if check["low_open"] else ">="), ("<" if check["high_open"] else "<=")
            want = (f"{lo_op} {low:g}" if high is None else f"{hi_op} {high:g}" if low is None
                    else f"in {_interval(low, high, check['low_open'], check['high_open'])}")
            raise ValueError(f"{name} must be {want} in every entry{_unit_text(unit)}, "
                             f"got {v.tolist()} (entry {int(np.flatnonzero(bad)[0])})")


def check_fields(obj, prefix: str = ""):
    """Check every :func:`param`-declared field of the dataclass ``obj``; return ``obj``.

    Each declared field is checked against its declared kind and range, the message naming
    ``prefix + field``, the range and the unit (``"mass must be in (0, inf] kg, got -1.0"``).
    A ``None`` in a field declared with default ``None`` is accepted (the field is absent).
    A field holding a dataclass is walked too (prefix ``"simulator."``), and its own
    ``validate()`` runs after, for its cross-field checks.  Nothing is converted or changed.

    Raises
    ------
    TypeError
        ``obj`` is not a dataclass instance, or a field has the wrong type.
    ValueError
        A field outside its range (or not finite).
    """
    if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        raise TypeError(f"check_fields: expected a dataclass instance, got {type(obj).__name__}")
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = f"{prefix}{f.name}"
        check = f.metadata.get("check")
        if check is not None:
            if value is None and check["optional"]:
                continue
            _check_value(name, value, f.metadata["unit"], check)
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            check_fields(value, f"{name}.")
            if callable(getattr(value, "validate", None)):
                value.validate()
    return obj


def _range_text(check: dict) -> str:
    kind = check["kind"]
    if kind is bool:
        return "bool"
    if kind is str:
        return "one of " + ", ".join(check["choices"]) if check["choices"] else "str"
    low, high = check["low"], check["high"]
    if low is None and high is None:
        text = "any"
    elif kind is int:
        text = _interval(low, high, False, False)
    else:
        text = _interval(low, high, check["low_open"], check["high_open"])
    if kind is int:
        text = f"integer {text}" if text != "any" else "integer"
    elif kind == VECTOR:
        text = f"{check['size'] or 'n'} entries, each {text}"
    return text


def parameter_table(cls) -> list[tuple[str, str, str, str, str, str]]:
    """The declaration of a parameter dataclass as rows ``(field, default, unit, range, source, doc)``.

    Only :func:`param`-declared fields are listed, in declaration order; a required field
    shows default ``"required"``, a field that may be absent ``"None"``.  docs/decisions/
    parameters.md shows the table of
    :class:`~drake_pio.systems.flexible_joint_arm.FlexibleJointArmParameters`.
    """
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"parameter_table: expected a dataclass, got {cls!r}")
    rows = []
    for f in dataclasses.fields(cls):
        check = f.metadata.get("check")
        if check is None:
            continue
        if f.default is not dataclasses.MISSING:
            default = f"{f.default!r}" if not isinstance(f.default, float) else f"{f.default:g}"
        elif f.default_factory is not dataclasses.MISSING:
            default = repr(f.default_factory())
        else:
            default = "required"
        rows.append((f.name, default, f.metadata["unit"], _range_text(check), f.metadata["source"],
                     f.metadata["doc"] or ""))
    return rows
