"""Sweeps over scenarios: axes of dotted field overrides, the worker job, and sweep YAML files.

A scenario sweep takes one scenario file (``diagrams/X.yaml``) and axes such as
``simulator.seed=0,1,2`` or ``q=log:1e10:1e16:4``; every combination of axis values is a
case. In the worker, :func:`scenario_case` loads the file, overrides the fields of its
dataclass with :func:`dataclasses.replace` (dotted names reach nested dataclasses), runs
the registered run function into the case's own folder and returns the metrics rows, the
files written, the notes and the scenario's claims — plain data only.

Axis values (``NAME=VALUES``):

- ``a,b,c`` — a list; each item is read as int, float, ``true``/``false``, ``null`` or
  else a string;
- ``lin:START:STOP:N`` — N values evenly spaced from START to STOP;
- ``log:START:STOP:N`` — N values spaced evenly in log10 from START to STOP (both > 0);
- ``range:START:STOP[:STEP]`` — integers as Python's ``range``.

An axis holds at most :data:`MAX_AXIS_VALUES` values and a sweep at most :data:`MAX_CASES`
cases; beyond that is a ``ValueError`` before anything is allocated (an axis such as
``lin:1:2:1000000000`` would ask numpy for 7.45 GiB).

A scenario kind registered outside ``drake_pio.scenarios`` (a user's own module, or the
tests' toy) is unknown to a freshly started worker: the case then names the module that
registered it, and :func:`scenario_case` imports it in the worker before running
(docs/decisions/reliability.md). That module must be importable there (``PYTHONPATH``).

A sweep YAML (``diagrams/sweeps/*.yaml``) holds the same in a typed file (see
:class:`SweepConfig`).
"""

import copy
import dataclasses
import importlib
import itertools
import math
import re
from pathlib import Path

import numpy as np

from ..sweep.core import _to_plain_result

__all__ = ["MAX_AXIS_VALUES", "MAX_CASES", "SweepConfig", "apply_overrides", "case_folder",
           "load_sweep_config", "parse_axis", "scenario_case", "scenario_cases", "scenario_claims"]

#: Most values one axis may hold (``lin``/``log`` N, ``range`` length, a list).
MAX_AXIS_VALUES = 100_000
#: Most cases one scenario sweep may hold (the product of its axis sizes).
MAX_CASES = 100_000


def _check_axis_size(spec: str, n: int) -> None:
    if n > MAX_AXIS_VALUES:
        raise ValueError(f"axis {spec!r} has {n} values, more than the {MAX_AXIS_VALUES} an axis "
                         f"may hold; split the sweep")


# --------------------------------------------------------------------------------------
# Axes
# --------------------------------------------------------------------------------------

def _parse_scalar(text: str):
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    if low in ("null", "none", "~"):
        return None
    try:
        return int(t)
    except ValueError:
        pass
    try:
        return float(t)
    except ValueError:
        return t


def parse_axis(spec: str) -> tuple[str, list]:
    """``"NAME=VALUES"`` -> ``(name, values)`` (see the module docstring for VALUES).

    Raises
    ------
    ValueError
        No ``=``, an empty name or value list, a malformed range.
    """
    if not isinstance(spec, str) or "=" not in spec:
        raise ValueError(f"axis {spec!r} must read NAME=VALUES, e.g. simulator.seed=0,1,2")
    name, _, values = spec.partition("=")
    name, values = name.strip(), values.strip()
    if not re.fullmatch(r"[A-Za-z_]\w*(\.[A-Za-z_]\w*)*", name):
        raise ValueError(f"axis {spec!r}: {name!r} is not a (dotted) field name")
    if not values:
        raise ValueError(f"axis {spec!r} has no values")
    head, _, rest = values.partition(":")
    if head in ("lin", "log", "range") and rest:
        parts = rest.split(":")
        try:
            if head == "range":
                if len(parts) not in (2, 3):
                    raise ValueError
                values_range = range(*(int(p) for p in parts))
            elif len(parts) != 3:
                raise ValueError
            else:
                start, stop, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            form = "range:START:STOP[:STEP]" if head == "range" else f"{head}:START:STOP:N"
            raise ValueError(f"axis {spec!r}: expected {form}") from None
        if head == "range":
            _check_axis_size(spec, len(values_range))
            if not values_range:
                raise ValueError(f"axis {spec!r} has no values")
            return name, list(values_range)
        _check_axis_size(spec, n)
        if n < 1:
            raise ValueError(f"axis {spec!r}: N must be >= 1, got {n}")
        if head == "log":
            if start <= 0 or stop <= 0:
                raise ValueError(f"axis {spec!r}: log spacing needs START, STOP > 0")
            pts = np.logspace(math.log10(start), math.log10(stop), n)
        else:
            pts = np.linspace(start, stop, n)
        return name, [float(f"{p:.12g}") for p in pts]
    _check_axis_size(spec, values.count(",") + 1)
    items = [_parse_scalar(v) for v in values.split(",")]
    if any(v == "" for v in items):
        raise ValueError(f"axis {spec!r} has an empty value")
    return name, items


def _format_value(v) -> str:
    if isinstance(v, float):
        for digits in range(6, 18):     # the shortest form that reads back exactly
            text = format(v, f".{digits}g")
            if float(text) == v:
                return text
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def case_folder(case_id: str) -> str:
    """A file-system-safe folder name for a case id."""
    return re.sub(r"[^\w.=,+-]", "_", case_id) or "_"


# --------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------

def _coerce(name: str, current, new):
    """``new`` in the type of the field's ``current`` value (int -> float; exact types otherwise)."""
    if current is None or new is None:
        return new
    if isinstance(current, bool):
        if not isinstance(new, bool):
            raise TypeError(f"override {name}: the field is a bool, got {type(new).__name__} {new!r}")
        return new
    if isinstance(current, float):
        if isinstance(new, bool) or not isinstance(new, (int, float)):
            raise TypeError(f"override {name}: the field is a float, got {type(new).__name__} {new!r}")
        return float(new)
    if isinstance(current, int):
        if isinstance(new, float) and new.is_integer():
            return int(new)
        if isinstance(new, bool) or not isinstance(new, int):
            raise TypeError(f"override {name}: the field is an int, got {type(new).__name__} {new!r}")
        return new
    if isinstance(current, str):
        if not isinstance(new, str):
            raise TypeError(f"override {name}: the field is a str, got {type(new).__name__} {new!r}")
        return new
    if isinstance(current, (list, tuple)):
        if not isinstance(new, (list, tuple)):
            raise TypeError(f"override {name}: the field is a list, got {type(new).__name__} {new!r}")
        return type(current)(new)
    if dataclasses.is_dataclass(current):
        raise TypeError(f"override {name}: the field is a {type(current).__name__}; override its "
                        f"fields ({name}.<field>) instead")
    return new


def apply_overrides(config, overrides: dict):
    """A copy of the dataclass ``config`` with ``{"a.b.c": value}`` fields replaced.

    Raises
    ------
    ValueError
        An unknown field (naming the dataclass and its fields), or ``kind``.
    TypeError
        A value of the wrong type for its field; a path through a field that is not a dataclass.
    """
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if parts == ["kind"]:
            raise ValueError("override kind: the scenario kind cannot be swept")
        config = _replace_path(config, parts, value, dotted)
    return config


def _replace_path(obj, parts, value, dotted):
    drake_struct = not dataclasses.is_dataclass(obj) and hasattr(type(obj), "__fields__")
    if not dataclasses.is_dataclass(obj) and not drake_struct:
        raise TypeError(f"override {dotted}: {type(obj).__name__} is not a dataclass")
    # A pydrake struct with __fields__ (Drake's SimulatorConfig, docs/decisions/scenario-files.md)
    # is overridden on a copy, field by field, as a dataclass is.
    names = [f.name for f in (type(obj).__fields__ if drake_struct else dataclasses.fields(obj))]
    head = parts[0]
    if head not in names:
        raise ValueError(f"override {dotted}: {type(obj).__name__} has no field {head!r} "
                         f"(fields: {', '.join(names)})")
    current = getattr(obj, head)
    if len(parts) == 1:
        new = _coerce(dotted, current, value)
    else:
        new = _replace_path(current, parts[1:], value, dotted)
    if drake_struct:
        copied = copy.copy(obj)
        setattr(copied, head, new)
        return copied
    return dataclasses.replace(obj, **{head: new})


# --------------------------------------------------------------------------------------
# The worker job
# --------------------------------------------------------------------------------------

def scenario_claims(kind: str, result) -> list[dict]:
    """The claims of a scenario result (``claims=`` of its registration, else a module-level
    ``claims`` function beside the run function); ``[]`` when it has none."""
    import sys

    from .base import required_registration

    reg = required_registration(kind)
    fn = reg.claims
    if fn is None:
        fn = getattr(sys.modules.get(reg.run.__module__), "claims", None)
    if fn is None:
        return []
    rows = fn(result) or []
    plain = _to_plain_result(list(rows), "claims")
    for i, row in enumerate(plain):
        if not isinstance(row, dict) or not {"claim", "measured", "verdict"} <= set(row):
            raise TypeError(f"{kind}: claims(result)[{i}] must be a dict with keys claim, "
                            f"measured, verdict; got {row!r}")
    return plain


def _registering_module(kind: str) -> str | None:
    """The module that registered ``kind`` when it is not one of ``drake_pio.scenarios``."""
    from .base import required_registration

    module = required_registration(kind).run.__module__
    return None if module.startswith("drake_pio.scenarios.") else module


def scenario_case(scenario: str, overrides: dict, out_dir: str, modules: list | tuple = ()) -> dict:
    """Run one scenario file with ``overrides`` into ``out_dir`` (a sweep job: runs in the worker).

    ``modules`` are imported first: the modules that register a scenario kind defined
    outside ``drake_pio.scenarios`` (a fresh worker process knows only the library's kinds).

    Returns ``{"name", "kind", "metrics", "figures", "data", "notes", "claims"}``, plain data
    (paths as strings).

    Raises
    ------
    ImportError
        A module of ``modules`` cannot be imported in this worker (names it and the fix).
    """
    from .base import run_scenario

    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as e:
            raise ImportError(f"scenario {scenario}: its kind is registered by module {module!r}, "
                              f"which this worker cannot import ({e}); put its folder on the "
                              f"workers' PYTHONPATH") from e
    result = run_scenario(scenario, out_dir, configure=lambda c: apply_overrides(c, overrides))
    kind = result.kind
    return {"name": result.name, "kind": kind,
            "metrics": _to_plain_result(list(result.metrics), "metrics"),
            "figures": [str(p) for p in result.figures], "data": [str(p) for p in result.data],
            "notes": [str(n) for n in result.notes], "claims": scenario_claims(kind, result)}


def scenario_cases(scenario, axes: list[tuple[str, list]], out_dir) -> list[dict]:
    """Every combination of ``axes`` values as a sweep case of :func:`scenario_case`.

    The scenario is loaded and each override applied and validated here first
    (:func:`~drake_pio.scenarios.base.validate_config`), so a wrong field name, type or value
    fails before anything is submitted.
    """
    from .base import load_scenario, resolve_scenario_path, validate_config

    path = resolve_scenario_path(scenario).resolve()
    kind, config = load_scenario(path)
    names = [n for n, _ in axes]
    if len(set(names)) != len(names):
        raise ValueError(f"an axis is given twice: {names}")
    total = math.prod(len(values) for _, values in axes)
    if total > MAX_CASES:
        raise ValueError(f"the axes {names} make {total} cases, more than the {MAX_CASES} a sweep "
                         f"may hold; split the sweep")
    module = _registering_module(kind)
    extra = {"modules": [module]} if module else {}
    out = Path(out_dir).resolve()
    cases = []
    for combo in itertools.product(*(values for _, values in axes)) if axes else [()]:
        overrides = dict(zip(names, combo))
        cid = ",".join(f"{n}={_format_value(v)}" for n, v in overrides.items()) or path.stem
        validate_config(apply_overrides(config, overrides), f"scenario file {path}, case {cid}")
        cases.append({"id": cid, "scenario": str(path), "overrides": overrides,
                      "out_dir": str(out / "cases" / case_folder(cid)), **extra})
    return cases


# --------------------------------------------------------------------------------------
# Sweep YAML
# --------------------------------------------------------------------------------------

@dataclasses.dataclass
class SweepConfig:
    """A sweep file in ``diagrams/sweeps/``, read with ``yaml_load_typed`` (unknown keys rejected).

    Attributes
    ----------
    scenario : str
        The scenario file: a path relative to this file's folder, or a name in ``diagrams/``.
    axes : list of str
        ``NAME=VALUES`` axes, as on the command line.
    executor : str
        ``"serial"``, ``"process"`` (a local spawn pool of ``workers``) or ``"dask"`` (a
        scheduler at ``scheduler``, else a 127.0.0.1 LocalCluster of ``workers``).
    workers : int
        Local processes (or local dask workers).
    scheduler : str
        A dask scheduler address (``tcp://host:port``); empty for none.
    wall_clock_limit : float
        Per-case budget, s.
    out : str
        Output folder (empty: ``out/sweeps/<file stem>``).
    description : str
        One line for listings.
    """

    scenario: str = ""
    axes: list[str] = dataclasses.field(default_factory=list)
    executor: str = "process"
    workers: int = 2
    scheduler: str = ""
    wall_clock_limit: float = 600.0
    out: str = ""
    description: str = ""


def is_sweep_file(path) -> bool:
    """True for a YAML mapping with a ``scenario`` key and no ``kind`` (a sweep, not a scenario)."""
    from pydrake.common.yaml import yaml_load

    try:
        raw = yaml_load(filename=str(path))
    except Exception:  # noqa: BLE001 - not a sweep file then
        return False
    return isinstance(raw, dict) and "scenario" in raw and "kind" not in raw


def load_sweep_config(path) -> tuple[SweepConfig, Path]:
    """Load a sweep YAML; return it and the resolved scenario path.

    Raises
    ------
    FileNotFoundError
        The sweep file or its scenario does not exist.
    ValueError
        An unknown key or wrong type (naming the file), an unknown executor, a bad axis.
    """
    from pydrake.common.yaml import yaml_load_typed

    from .base import resolve_scenario_path

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file {path} not found")
    try:
        cfg = yaml_load_typed(schema=SweepConfig, filename=str(path))
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"sweep file {path}: {e}") from e
    if not cfg.scenario:
        raise ValueError(f"sweep file {path}: 'scenario' is required")
    if cfg.executor not in ("serial", "process", "dask"):
        raise ValueError(f"sweep file {path}: executor must be serial, process or dask, "
                         f"got {cfg.executor!r}")
    for a in cfg.axes:
        parse_axis(a)
    local = (path.parent / cfg.scenario)
    scenario = local if local.is_file() else resolve_scenario_path(cfg.scenario)
    return cfg, scenario.resolve()
