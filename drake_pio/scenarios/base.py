"""The scenario spine: typed configs from YAML, a registry of run functions, and result files.

A scenario file is a YAML mapping whose fields are exactly those of the scenario's
dataclass, including ``kind`` (the registered name)::

    kind: pi_observer_demo
    simulator: {duration: 10.0, seed: 1, config: {integration_scheme: radau3}}
    q: 1.0e6

(the ``simulator`` block: :class:`~drake_pio.simulation.SimulatorSettings`, Drake's
``SimulatorConfig`` under ``config``; docs/decisions/scenario-files.md)

It is read with :func:`pydrake.common.yaml.yaml_load_typed`, which rejects unknown keys;
errors are re-raised naming the file. The loaded config is then checked by
:func:`validate_config` — its own ``validate()`` and the spine's cross-field rules — so a
bad value is refused at load time naming the file and the field, before any work
(docs/decisions/reliability.md).
"""

from __future__ import annotations

import contextlib
import contextvars
import csv
import dataclasses
import datetime
import functools
import hashlib
import importlib
import json
import os
import pickle
import pkgutil
import shlex
import subprocess
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.common.yaml import yaml_load, yaml_load_typed

from .._validation import as_real
# The tables of metrics rows live in one module; re-exported here for the scenarios' users.
from ..tables import format_cell, format_table, table_columns  # noqa: F401


@dataclass
class ScenarioResult:
    """What a scenario run gives back.

    Attributes
    ----------
    name : str
        Scenario name (the YAML file's stem, or the kind).
    metrics : list of dict
        Rows of the metrics table; the first key of each row is its label.
    figures, data : list of Path
        Files written (PNG; ``.npz`` / ``.csv``).
    notes : list of str
        Findings worth printing below the table (display text: never parsed).
    kind : str
        The registered scenario kind (set by :func:`run_scenario`).
    values : dict
        Measured values under machine keys (``"4.10/spectral_radius_A_d/ours"``, or plain
        records such as ``{"runs": [{"controller": "pio", "disturbed": True, ...}]}``) for the
        scenario's claims to read, so that renaming a table column, relabelling a row or
        rewording a note cannot change a verdict.
    """

    name: str
    metrics: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    data: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    kind: str = ""
    values: dict = field(default_factory=dict)


@dataclass(frozen=True)
class _Registration:
    kind: str
    config_type: type
    run: Callable
    claims: Callable | None
    summary: str
    families: Callable | None = None


_REGISTRY: dict[str, _Registration] = {}

#: ``drake-pio run`` with no argument runs the first of these that exists in diagrams/: the
#: noisy elastic-beam comparison (thesis Figs. 2.13–2.15) in discrete time, ~10x faster than
#: its continuous twin ``beam_noisy`` with the same observers.
DEFAULT_SCENARIOS = ("beam_noisy_discrete", "beam_noisy", "demo_pi_observer")


def _resolve_annotations(cls, seen=None) -> None:
    """Replace string field types (``from __future__ import annotations``) by real types.

    Drake's ``yaml_load_typed`` reads ``dataclasses.fields(cls)[i].type`` and misreads a
    postponed (string) annotation; resolving them here lets config modules use either style.
    """
    seen = set() if seen is None else seen
    if cls in seen or not dataclasses.is_dataclass(cls):
        return
    seen.add(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        f.type = hints.get(f.name, f.type)
        stack = [f.type]
        while stack:
            t = stack.pop()
            if dataclasses.is_dataclass(t):
                _resolve_annotations(t, seen)
            stack.extend(typing.get_args(t))


def register_scenario(kind: str, config_type: type, *, claims: Callable | None = None,
                      families: Callable | None = None):
    """Register ``run(config, out_dir) -> ScenarioResult`` for scenario files of ``kind``.

    Parameters
    ----------
    kind : str
        The value of the ``kind`` field of the YAML files that this function runs.
    config_type : type
        A dataclass with a ``kind: str`` field; the YAML's schema.
    claims : callable, optional
        ``claims(result) -> list[dict(claim=..., measured=..., verdict=...)]``, the thesis
        claims this scenario tests (used by ``drake-pio reproduce``).
    families : callable, optional
        ``families(config) -> [(job, cases), ...]``: the families of runs that ``run`` passes to
        :func:`run_family`, exactly (same job, same cases).  ``drake-pio reproduce`` runs their
        points on its pool before the scenario, which then reads them from
        :func:`family_cache` (docs/decisions/reproduce-speed.md).
    """
    if "kind" not in getattr(config_type, "__dataclass_fields__", {}):
        raise TypeError(f"register_scenario({kind!r}): config_type {config_type.__name__} must be "
                        f"a dataclass with a 'kind' field")
    _resolve_annotations(config_type)

    def decorator(run):
        if kind in _REGISTRY and _REGISTRY[kind].run.__qualname__ != run.__qualname__:
            raise ValueError(f"scenario kind {kind!r} is registered twice "
                             f"({_REGISTRY[kind].run.__module__} and {run.__module__})")
        summary = (run.__doc__ or config_type.__doc__ or kind).strip().splitlines()[0]
        _REGISTRY[kind] = _Registration(kind, config_type, run, claims, summary, families)
        return run

    return decorator


def discover() -> dict[str, _Registration]:
    """Import every module of ``drake_pio.scenarios`` (each registers its kinds) and return the registry."""
    package = importlib.import_module("drake_pio.scenarios")
    for info in pkgutil.iter_modules(package.__path__):
        if info.name not in ("base", "__init__"):
            importlib.import_module(f"drake_pio.scenarios.{info.name}")
    return dict(_REGISTRY)


def registration(kind: str) -> "_Registration | None":
    """The registration of ``kind``, importing only as many scenario modules as it takes.

    The modules whose name starts with the kind's first word (``beam`` for ``beam_comparison``)
    are imported first, then the others, one at a time; ``None`` when no module registers
    ``kind``.  A run of one scenario file thus skips the imports of the other plants (the
    default ``drake-pio run``: 0.8 s instead of 1.4 s of imports, docs/decisions/reproduce-speed.md).
    """
    if kind in _REGISTRY:
        return _REGISTRY[kind]
    package = importlib.import_module("drake_pio.scenarios")
    names = [info.name for info in pkgutil.iter_modules(package.__path__)
             if info.name not in ("base", "__init__")]
    head = kind.split("_")[0]
    for name in sorted(names, key=lambda n: not n.startswith(head)):
        importlib.import_module(f"drake_pio.scenarios.{name}")
        if kind in _REGISTRY:
            return _REGISTRY[kind]
    return None


def required_registration(kind: str) -> "_Registration":
    """:func:`registration` of ``kind``; ``KeyError`` naming the kind when no module registers it."""
    reg = registration(kind)
    if reg is None:
        raise KeyError(f"no scenario module registers the kind {kind!r}")
    return reg


def registered_kinds() -> list[str]:
    return sorted(discover())


def diagrams_dir() -> Path:
    """The scenario folder: ``$DRAKE_PIO_DIAGRAMS`` if set, else the files shipped with the package.

    The scenario files live in the repository's top-level ``diagrams/`` folder; the build maps
    that folder into the package as ``drake_pio.diagrams`` (package data, see ``pyproject.toml``),
    so an editable install reads the repository's folder and a wheel its own copy, from any
    working directory.
    """
    env = os.environ.get("DRAKE_PIO_DIAGRAMS")
    if env:
        if not Path(env).is_dir():
            raise FileNotFoundError(f"DRAKE_PIO_DIAGRAMS={env!r} is not a folder")
        return Path(env)
    package = Path(__file__).resolve().parents[1]
    candidates = (package / "diagrams",          # an installed wheel: the package data
                  package.parent / "diagrams")   # a source checkout or an editable install
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError(f"the scenario files are missing from this installation (looked in "
                            f"{', '.join(map(str, candidates))}); reinstall drake_pio or set "
                            f"DRAKE_PIO_DIAGRAMS to a folder of scenario files")


def resolve_scenario_path(name_or_path) -> Path:
    """A path as given, or a bare name (``beam_noisy`` / ``beam_noisy.yaml``) in :func:`diagrams_dir`."""
    p = Path(name_or_path)
    if p.is_file():
        return p
    stem = p.name if p.suffix == ".yaml" else f"{p.name}.yaml"
    q = diagrams_dir() / stem
    if q.is_file():
        return q
    raise FileNotFoundError(f"scenario file {name_or_path!s} not found (also looked for {q})")


def load_scenario(path):
    """Load a scenario file into its typed config: returns ``(kind, config)``.

    Raises
    ------
    FileNotFoundError
        Missing file.
    ValueError
        No ``kind`` field, an unregistered kind, an unknown key or a wrongly typed value;
        the message names the file (and the key, as Drake's loader reports it).
    """
    path = resolve_scenario_path(path)
    try:
        raw = yaml_load(filename=str(path))
    except Exception as e:  # noqa: BLE001 - re-raised with the file named
        raise ValueError(f"scenario file {path}: not valid YAML: {e}") from e
    if not isinstance(raw, dict) or "kind" not in raw:
        raise ValueError(f"scenario file {path}: must be a mapping with a 'kind' field naming the "
                         f"scenario type (one of {registered_kinds()})")
    kind = raw["kind"]
    reg = registration(kind) if isinstance(kind, str) else None
    if reg is None:
        raise ValueError(f"scenario file {path}: unknown kind {kind!r}; registered kinds: "
                         f"{registered_kinds()}")
    try:
        config = yaml_load_typed(schema=reg.config_type, filename=str(path))
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"scenario file {path}: {e}") from e
    validate_config(config, f"scenario file {path}")
    return kind, config


def validate_config(config, where: str):
    """Check a loaded scenario config; return it, or raise naming ``where`` (the file) and the field.

    Runs the config's own ``validate()`` when it has one, then the spine's cross-field rule:
    a config with a ``settle_time`` (s, metrics are taken after it) and a ``simulator``
    needs ``0 <= settle_time < simulator.duration`` (a shorter run has no samples to
    measure).

    Raises
    ------
    ValueError, TypeError
        The message starts with ``where``.
    """
    try:
        if callable(getattr(config, "validate", None)):
            config.validate()
        settle = getattr(config, "settle_time", None)
        simulator = getattr(config, "simulator", None)
        if settle is not None and simulator is not None:
            settle = as_real("settle_time", settle, low=0.0)
            duration = as_real("simulator.duration", simulator.duration, low=0.0, low_open=True)
            if settle >= duration:
                raise ValueError(f"settle_time ({settle:g} s) must be shorter than "
                                 f"simulator.duration ({duration:g} s): the metrics are taken "
                                 f"after settle_time")
    except TypeError as e:
        raise TypeError(f"{where}: {e}") from e
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from e
    return config


def run_scenario(path, out_dir, *, configure: Callable | None = None) -> ScenarioResult:
    """Load and run one scenario file, writing its figures and data under ``out_dir``.

    ``configure(config) -> config``, when given, edits the loaded config before the run
    (a sweep's overrides).  The result's ``kind`` is set to the file's kind.
    """
    path = resolve_scenario_path(path)
    kind, config = load_scenario(path)
    if configure is not None:
        config = validate_config(configure(config), f"scenario file {path} (as configured)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    token = _CURRENT_SCENARIO.set({"scenario": path.stem, "scenario_file": str(path.resolve())})
    try:
        result = _REGISTRY[kind].run(config, out)
    finally:
        _CURRENT_SCENARIO.reset(token)
    if not result.name:
        result.name = path.stem
    result.kind = kind
    return result


def list_scenarios(folder=None) -> list[tuple[Path, str, str]]:
    """``(path, kind, one-line description)`` of every scenario file in ``folder``."""
    folder = Path(folder) if folder else diagrams_dir()
    registry = discover()
    rows = []
    for p in sorted(folder.glob("*.yaml")):
        try:
            raw = yaml_load(filename=str(p))
            kind = raw.get("kind", "?") if isinstance(raw, dict) else "?"
            desc = raw.get("description") if isinstance(raw, dict) else None
        except Exception as e:  # noqa: BLE001 - listed, not raised
            kind, desc = "?", f"unreadable: {e}"
        if not desc:
            desc = registry[kind].summary if kind in registry else "(no registered scenario of this kind)"
        rows.append((p, kind, desc))
    return rows


#: The scenario being run (set by :func:`run_scenario`), for the provenance of its data files.
_CURRENT_SCENARIO: contextvars.ContextVar = contextvars.ContextVar("drake_pio_scenario",
                                                                 default=None)


@functools.lru_cache(maxsize=1)
def _git_commit() -> str:
    """The commit of the checkout this package runs from (``+modified`` when the tracked files
    differ from it), or ``unknown`` outside a git checkout or without git."""
    where = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "-C", str(where), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        dirty = subprocess.run(["git", "-C", str(where), "status", "--porcelain",
                                "--untracked-files=no"], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head.stdout.strip() + ("+modified" if dirty.stdout.strip() else "")


def provenance(**extra) -> dict[str, str]:
    """Where a data file comes from: scenario and its file, versions, commit, date, command line.

    Keys ``scenario``, ``scenario_file`` (inside :func:`run_scenario`; else ``none``),
    ``drake_pio``, ``drake`` (package versions), ``git_commit``, ``date`` (UTC, ISO 8601),
    ``command`` (this process's command line); ``extra`` adds or replaces entries.
    """
    from importlib.metadata import PackageNotFoundError, version
    from .._version import __version__

    try:
        drake_version = version("drake")
    except PackageNotFoundError:
        drake_version = "unknown"
    current = _CURRENT_SCENARIO.get() or {}
    info = {"scenario": current.get("scenario", "none"),
            "scenario_file": current.get("scenario_file", "none"),
            "drake_pio": __version__, "drake": drake_version, "git_commit": _git_commit(),
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": shlex.join(sys.argv)}
    info.update({k: str(v) for k, v in extra.items()})
    return info


def _column_units(stem: str, name: str, array: np.ndarray, unit) -> list[str]:
    """One unit per CSV column of ``array`` (a string for all columns, or one per column)."""
    columns = array.shape[1] if array.ndim == 2 else 1
    if isinstance(unit, str):
        return [unit] * columns
    if not isinstance(unit, (list, tuple)) or not all(isinstance(u, str) for u in unit):
        raise TypeError(f"save_arrays({stem!r}): the unit of {name!r} must be a string or a list "
                        f"of strings (one per column), got {unit!r}")
    if array.ndim != 2 or len(unit) != columns:
        raise ValueError(f"save_arrays({stem!r}): {name!r} has shape {array.shape}, so a list of "
                         f"units needs {columns if array.ndim == 2 else 'a 2-D array and one per'} "
                         f"column(s); got {len(unit)} units {list(unit)}")
    return list(unit)


def save_arrays(out_dir, stem: str, *, units: dict | None = None, provenance_extra: dict | None = None,
                **arrays) -> list[Path]:
    """Write ``arrays`` to ``stem.npz`` and, for 1-D/2-D arrays of one length, ``stem.csv``,
    each with the arrays' units and the run's :func:`provenance`.

    Parameters
    ----------
    out_dir : path
    stem : str
        File name without suffix.
    units : dict
        Required: for every array, its unit (``"s"``, ``"m/s^2"``; ``"1"`` dimensionless, ``"-"``
        a label or flag), or for a 2-D array one unit per column.
    provenance_extra : dict, optional
        Entries added to :func:`provenance`.
    **arrays : array_like
        The data, by name.

    The ``.npz`` holds the arrays and two strings, ``__units__`` and ``__provenance__`` (JSON
    of ``{name: unit or [units]}`` and of the provenance dict):
    ``json.loads(np.load(f)["__units__"].item())``.  The CSV's first line is the header of
    columns (``x[0], x[1], ...`` for a 2-D ``x``), then ``#`` lines: ``# units: `` the
    column units in column order (comma-separated as the header) and ``# key: value``
    provenance, then the rows; ``pandas.read_csv(f, comment="#")``,
    ``numpy.genfromtxt(f, delimiter=",", names=True)`` and ``numpy.loadtxt(f, delimiter=",",
    skiprows=1)`` read it as it is (docs/decisions/scenario-files.md).

    Raises
    ------
    ValueError
        ``units`` missing, or without an entry for an array, or with one for no array, or a
        list of units that does not match the columns.
    TypeError
        A unit that is not a string or a list of strings.
    """
    if units is None:
        raise ValueError(f"save_arrays({stem!r}): units= is required, a unit for every array "
                         f"({sorted(arrays)})")
    missing = [k for k in arrays if k not in units]
    unused = [k for k in units if k not in arrays]
    if missing or unused:
        raise ValueError(f"save_arrays({stem!r}): units must name exactly the arrays; "
                         f"missing for {missing}, given for no array {unused}")
    reserved = [k for k in arrays if k in ("__units__", "__provenance__")]
    if reserved:
        raise ValueError(f"save_arrays({stem!r}): array names {reserved} are reserved")
    arrs = {k: np.asarray(v) for k, v in arrays.items()}
    column_units = {k: _column_units(stem, k, a, units[k]) for k, a in arrs.items()}
    info = provenance(**(provenance_extra or {}))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    npz = out / f"{stem}.npz"
    np.savez_compressed(npz, **arrs, __units__=np.array(json.dumps(
        {k: (units[k] if isinstance(units[k], str) else list(units[k])) for k in arrs})),
        __provenance__=np.array(json.dumps(info)))
    paths = [npz]
    cols, header, header_units = [], [], []
    lengths = {a.shape[0] for a in arrs.values() if a.ndim in (1, 2) and a.size}
    if len(lengths) == 1:
        for k, a in arrs.items():
            if a.ndim == 1:
                cols.append(a[:, None]); header.append(k)
            elif a.ndim == 2:
                cols.append(a); header += [f"{k}[{j}]" for j in range(a.shape[1])]
            else:
                continue
            header_units += column_units[k]
        csv_path = out / f"{stem}.csv"
        with open(csv_path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            f.write("# units: " + ",".join(header_units) + "\n")
            for key, value in info.items():
                f.write(f"# {key}: {' '.join(value.splitlines())}\n")
            w.writerows(np.hstack(cols).tolist())
        paths.append(csv_path)
    return paths


#: The folder of finished family points (:func:`family_cache`), or None.
_FAMILY_CACHE: contextvars.ContextVar = contextvars.ContextVar("drake_pio_family_cache", default=None)


@contextlib.contextmanager
def family_cache(folder):
    """Within this block :func:`run_family` reads finished points from ``folder`` and stores new ones.

    A point is keyed by its job (module and name) and its case (:func:`family_key`); its file
    holds the job's value as :func:`run_family` returns it (plain data), so a point read from
    the cache is the point computed.  ``drake-pio reproduce`` fills the folder on its pool
    before it runs the scenarios (docs/decisions/reproduce-speed.md).
    """
    path = Path(folder)
    path.mkdir(parents=True, exist_ok=True)
    token = _FAMILY_CACHE.set(path)
    try:
        yield path
    finally:
        _FAMILY_CACHE.reset(token)


def _key_text(value) -> str:
    """A case entry that JSON does not know, as text: a dataclass by its fields, a pydrake
    value (``SimulatorConfig``) by its ``repr``, which names every field."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return json.dumps(dataclasses.asdict(value), sort_keys=True, default=_key_text)
    return f"{type(value).__module__}.{type(value).__qualname__}:{value!r}"


def family_key(job: Callable, case: dict) -> str:
    """The cache key of one family point: a digest of the job's module and name and the case."""
    from ..sweep.core import _encode_non_finite
    text = f"{job.__module__}:{job.__qualname__}\n" + json.dumps(
        _encode_non_finite(dict(case)), sort_keys=True, allow_nan=False, default=_key_text)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def cached_point(job: Callable, case: dict, folder=None):
    """``(True, value)`` of a point in the family cache (``folder`` or the active one), else ``(False, None)``."""
    folder = Path(folder) if folder is not None else _FAMILY_CACHE.get()
    if folder is None:
        return False, None
    f = folder / f"{family_key(job, case)}.pkl"
    if not f.is_file():
        return False, None
    with open(f, "rb") as fh:
        return True, pickle.load(fh)


def store_point(job: Callable, case: dict, value, folder=None) -> None:
    """Write one point's plain value into the family cache (``folder`` or the active one; none: no-op)."""
    folder = Path(folder) if folder is not None else _FAMILY_CACHE.get()
    if folder is None:
        return
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / f"{family_key(job, case)}.pkl"
    tmp = f.with_name(f"{f.name}.{os.getpid()}.tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(value, fh)
    os.replace(tmp, f)          # atomic: a reader sees the whole point or none


def scenario_families(kind: str, config) -> list[tuple[Callable, list[dict]]]:
    """The families of runs a scenario of ``kind`` declares for ``config`` (``[]`` when none)."""
    reg = required_registration(kind)
    return [(job, [dict(c) for c in cases]) for job, cases in (reg.families(config) if reg.families else [])]


def run_family(job: Callable, cases: list[dict], *, workers: int | None = None,
               description: str = "family") -> list:
    """Run a scenario's family of runs through the sweep engine; the jobs' values, in order.

    ``job(**case)`` for every case of ``cases`` (plain-data keyword arguments, no ``id``) with
    :func:`drake_pio.sweep.sweep`: serially when there is one case or when this process is
    already a sweep worker (:func:`drake_pio.sweep.executors.in_sweep_worker`; pools do not
    nest), otherwise on a :func:`~drake_pio.sweep.local_process_pool` of ``workers``
    processes (default: the number of cores, at most one per case), with a progress bar of
    cases inside a :func:`~drake_pio.simulation.simulation_progress` block (``drake-pio run``
    on a terminal); ``workers=1`` runs them in this process.  Non-finite numbers in a
    value are kept (a diverged run reports NaN energies).  Inside a :func:`family_cache` block
    the points found there are not run again and the new ones are stored.

    Raises
    ------
    RuntimeError
        A case whose job raised (the first one, with its error type and message).
    """
    from ..simulation import simulation_progress_active
    from ..sweep import SerialExecutor, local_process_pool, sweep
    from ..sweep.executors import in_sweep_worker
    cases = [dict(c) for c in cases]
    if not cases:
        return []
    values, todo = [None] * len(cases), []
    for i, c in enumerate(cases):
        found, value = cached_point(job, c)
        if found:
            values[i] = value
        else:
            todo.append(i)
    if not todo:
        return values
    serial = len(todo) == 1 or workers == 1 or in_sweep_worker()
    executor = SerialExecutor() if serial else \
        local_process_pool(min(workers or os.cpu_count() or 1, len(todo)))
    try:
        result = sweep(job, [dict(cases[i], id=str(i)) for i in todo], executor=executor,
                       progress=simulation_progress_active(), description=description,
                       non_finite="flag")
    finally:
        executor.shutdown(wait=True)
    if result.failed:
        bad = result.failed[0]
        raise RuntimeError(f"{description}: case {bad['params']!r} failed: "
                           f"{bad['error_type']}: {bad['error']}")
    for r in result.records:
        i = int(r["id"])
        values[i] = r["value"]
        store_point(job, cases[i], r["value"])
    return values


def rms(values) -> float:
    """Root mean square of all entries of ``values`` (the metrics tables' RMS errors)."""
    return float(np.sqrt(np.mean(np.square(values))))
