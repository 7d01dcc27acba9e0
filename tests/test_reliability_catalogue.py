"""The reliability catalogue: bad inputs and faults -> the exact exception (or recorded failure).

One table, :data:`CATALOGUE`. Each row is a thunk, how its outcome is read, the expected
exception type and a fragment of its message:

- ``raise``: the thunk must raise that type with that message; returning is a *silent*
  result and fails the row;
- ``record``: the thunk runs a sweep and returns one case's record, which must be failed
  with that ``error_type`` and message (the sweep itself went on);
- ``cli``: the thunk runs ``drake-pio`` in a subprocess; it must exit non-zero (the given
  code) with exactly one stderr line ``drake-pio CMD: error: Type: message`` and no traceback;
- ``process``: the thunk runs a fault that kills a process in a subprocess and returns the
  record it leaves (read like ``record``).

Every row runs under a wall-clock guard (no hangs); process-killing rows never run in the
test process (no process deaths here). Rows for the other parts of the library are added
to the same table.

The second part is the design's limit, stated and tested: a property test over random
plants of growing size reports the fraction whose PI-Observer gain verifies up to
q = 1e30 and the largest q reached; every failure is a ``RiccatiError``, and every gain
returned is checked independently (Hurwitz observer, identity (2.31), residual of (2.21)).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

import faults  # tests/support, on the path by conftest.py
from drake_pio._validation import as_matrix, as_real, as_seed, as_vector
from drake_pio.design import Q_MAX, pi_observer_gain
from drake_pio.errors import ObservabilityError, RiccatiError
from drake_pio.simulation import SimulatorSettings
from drake_pio.sweep import (ResultsFileWarning, SweepError, local_process_pool, run_case, sweep)
from drake_pio.scenarios.sweeps import parse_axis, scenario_cases

REPO = Path(__file__).resolve().parents[1]
SUPPORT = REPO / "tests" / "support"
ROW_TIMEOUT = 120.0          # s per row: a row that takes longer is a hang


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(SUPPORT)]),
                MPLBACKEND="Agg")


def _tmp() -> Path:
    import tempfile

    return Path(tempfile.mkdtemp(prefix="catalogue_"))


def _demo_yaml(folder: Path, text: str) -> Path:
    p = folder / "demo.yaml"
    p.write_text("kind: pi_observer_demo\n" + textwrap.dedent(text))
    return p


def _beam_yaml(folder: Path, q_values: str) -> Path:
    src = (REPO / "diagrams" / "beam_noise_free.yaml").read_text().splitlines()
    lines = [f"q_values: {q_values}" if ln.startswith("q_values:") else ln for ln in src]
    assert any(ln.startswith("q_values:") for ln in lines)
    p = folder / "beam.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _toy_yaml(folder: Path) -> Path:
    p = folder / "toy.yaml"
    p.write_text("kind: sweep_toy\npole: 2.0\nsimulator:\n  duration: 0.2\n  config: {integration_scheme: runge_kutta3}\n")
    return p


# ---- sweep thunks ------------------------------------------------------------------------

def _record(job, params: dict, after: dict | None = None, **kwargs) -> dict:
    after = {"value": 1} if after is None else after
    res = sweep(job, [{"id": "x", **params}, {"id": "after", **after}], progress=False, **kwargs)
    assert res["after"]["status"] == "ok", "the sweep went on after the bad case"
    return res["x"]


def _nan_parameter_resumes() -> dict:
    path = _tmp() / "r.jsonl"
    cases = [{"id": "x", "value": float("nan")}]
    first = sweep(faults.faulty, cases, results=path, progress=False)["x"]
    again = sweep(faults.faulty, cases, results=path, progress=False)
    assert again.resumed == 1 and again["x"]["finished"] == first["finished"], "resumed, not re-run"
    return again["x"]


def _corrupt_line(data: bytes) -> None:
    """Two cases (two started lines, two records), then ``data`` as line 5."""
    path = _tmp() / "r.jsonl"
    sweep(faults.faulty, [{"id": 0}, {"id": 1}], results=path, progress=False)
    with open(path, "ab") as f:
        f.write(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ResultsFileWarning)
        sweep(faults.faulty, [{"id": 0}, {"id": 1}], results=path, progress=False)


def _locked_results() -> None:
    import fcntl

    path = _tmp() / "r.jsonl"
    with open(path, "a") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        sweep(faults.faulty, [{"id": 0}], results=path, progress=False)


def _other_sweeps_file() -> None:
    path = _tmp() / "r.jsonl"
    sweep(faults.faulty, [{"id": "a", "value": 1}], results=path, progress=False)
    sweep(faults.faulty, [{"id": "a", "value": 2}], results=path, progress=False)


def _off_main_thread(job, params, limit) -> dict:
    out = {}
    t = threading.Thread(target=lambda: out.update(rec=run_case(job, "x", params, limit)))
    t.start()
    t.join(timeout=30)
    assert not t.is_alive(), "the thread did not stop"
    return out["rec"]


def _pool_ignores_alarm() -> dict:
    with local_process_pool(1) as pool:
        return sweep(faults.ignores_alarm, [{"id": "x", "seconds": 600.0}], executor=pool,
                     progress=False, wall_clock_limit=0.2, max_worker_deaths=1)["x"]


def _dask_busy_loop() -> dict:
    pytest.importorskip("distributed")
    from drake_pio.sweep import dask_executor

    ex = dask_executor(local_workers=1)
    try:
        return sweep(faults.busy_loop, [{"id": "x", "seconds": 600.0}], executor=ex,
                     progress=False, wall_clock_limit=0.5)["x"]
    finally:
        ex.shutdown()


_SEGFAULT_DRIVER = textwrap.dedent("""
    import sys
    from drake_pio.sweep import sweep
    from faults import faulty
    cases = [{"id": "x", "mode": "segfault"}, {"id": "after", "value": 1}]
    sweep(faulty, cases, results=sys.argv[1], progress=False)
""")


def _serial_segfault() -> dict:
    from drake_pio.sweep import load_results

    path = _tmp() / "r.jsonl"
    for _ in range(3):
        rc = subprocess.run([sys.executable, "-c", _SEGFAULT_DRIVER, str(path)], env=_env(),
                            capture_output=True, timeout=120).returncode
        if rc == 0:
            break
    records = load_results(path)
    assert records["after"]["status"] == "ok"
    return records["x"]


# ---- CLI thunk ---------------------------------------------------------------------------

def _cli(*args: str, cwd: Path | None = None) -> dict:
    proc = subprocess.run([sys.executable, "-m", "drake_pio.cli", *map(str, args)], env=_env(),
                          cwd=cwd or _tmp(), capture_output=True, text=True, timeout=ROW_TIMEOUT)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    return {"rc": proc.returncode, "stderr": proc.stderr, "lines": lines}


def _cli_out_under_a_file() -> dict:
    folder = _tmp()
    (folder / "file").write_text("x")
    return _cli("run", _demo_yaml(folder, "simulator: {duration: 2.0}\n"), "--out", folder / "file" / "out")


def _cli_sweep_out_under_a_file() -> dict:
    folder = _tmp()
    (folder / "file").write_text("x")
    return _cli("sweep", _demo_yaml(folder, "simulator: {duration: 2.0}\n"), "--axis", "q=1e6",
                "--workers", "1", "--no-progress", "--out", folder / "file" / "out")


# ---- the design's limit ------------------------------------------------------------------

def random_plant(seed: int, n: int, m: int, r: int):
    """A stable random plant: ``A = randn/sqrt(n) - 1.5 I``, random ``C`` (m x n) and ``N`` (n x r)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
    return A, rng.standard_normal((m, n)), rng.standard_normal((n, r))


# ---- the table ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Row:
    id: str
    thunk: Callable
    how: str                 # raise | record | cli | process
    error: str | type        # the exception type (raise) or its name (record, cli, process)
    fragment: str
    rc: int | None = None    # cli: the exit status


CATALOGUE = [
    # -- sweeps: faults in a case are recorded, the others go on
    Row("sweep/serial segfault (3 invocations)", _serial_segfault, "process", "ProcessDied",
        "died each of the 2 time(s) it ran case 'x' in-process"),
    Row("sweep/custom BaseException", lambda: _record(faults.faulty, {"mode": "base_exception"}),
        "record", "CustomBaseException", "raises a BaseException"),
    Row("sweep/GeneratorExit", lambda: _record(faults.faulty, {"mode": "generator_exit"}),
        "record", "GeneratorExit", "raises GeneratorExit"),
    Row("sweep/SystemExit (DRAKE_DEMAND)", lambda: _record(faults.faulty, {"mode": "system_exit"}),
        "record", "SystemExit", "DRAKE_DEMAND"),
    Row("sweep/NaN in the result", lambda: _record(faults.faulty, {"mode": "nan"}),
        "record", "NonFiniteError", "result['bad'][1] is nan"),
    Row("sweep/NaN parameter resumes", _nan_parameter_resumes, "record", "NonFiniteError",
        "non-finite result: result is nan"),
    Row("sweep/busy loop, serial", lambda: _record(faults.busy_loop, {"seconds": 600.0},
                                                    {"seconds": 0.0}, wall_clock_limit=0.3),
        "record", "CaseTimeout", "exceeded the sweep's wall-clock limit of 0.3 s"),
    Row("sweep/busy loop, off the main thread", lambda: _off_main_thread(
        faults.busy_loop, {"seconds": 600.0}, 0.3),
        "record", "CaseTimeout", "exceeded the sweep's wall-clock limit of 0.3 s"),
    Row("sweep/C++-like loop ignoring the alarm, pool", _pool_ignores_alarm, "record",
        "BrokenProcessPool", "ran 5 s past its wall-clock limit of 0.2 s and its worker was ended"),
    Row("sweep/busy loop, dask", _dask_busy_loop, "record", "CaseTimeout",
        "exceeded the sweep's wall-clock limit of 0.5 s"),
    Row("sweep/non-UTF-8 results line", lambda: _corrupt_line(b"\xff\xfe\xfa\n"), "raise",
        ResultsFileWarning, "line 5: not UTF-8"),
    Row("sweep/truncated results line", lambda: _corrupt_line(b'{"id": "1", "sta'), "raise",
        ResultsFileWarning, "line 5: not a JSON record"),
    Row("sweep/results file locked by another sweep", _locked_results, "raise", SweepError,
        "is in use by another sweep"),
    Row("sweep/results file of another sweep", _other_sweeps_file, "raise", ValueError,
        "already holds case 'a' with other parameters"),
    Row("sweep/lambda job", lambda: sweep(lambda: 1, [{"id": 0}], progress=False), "raise",
        TypeError, "must be a module-level function"),
    Row("sweep/numpy array parameter", lambda: sweep(faults.faulty, [{"id": 0, "value": np.ones(2)}],
                                                      progress=False),
        "raise", TypeError, "must be plain data"),
    Row("sweep/axis of 1e9 values", lambda: parse_axis("pole=lin:1:2:1000000000"), "raise",
        ValueError, "has 1000000000 values, more than the 100000 an axis may hold"),
    Row("sweep/range axis of 3e8 values", lambda: parse_axis("seed=range:0:300000000"), "raise",
        ValueError, "has 300000000 values"),
    Row("sweep/1e6 cases", lambda: scenario_cases(
        _toy_yaml(_tmp()), [parse_axis("pole=lin:1:2:1000"), parse_axis("simulator.seed=range:0:1000")],
        _tmp()), "raise", ValueError, "make 1000000 cases, more than the 100000"),
    Row("sweep/override below settle_time", lambda: scenario_cases(
        _demo_yaml(_tmp(), ""), [parse_axis("simulator.duration=0.5")], _tmp()), "raise", ValueError,
        "case simulator.duration=0.5: settle_time (1 s) must be shorter than simulator.duration (0.5 s)"),
    # -- validation reachable by users
    Row("seed 2**32", lambda: SimulatorSettings(seed=2 ** 32).validate(), "raise", ValueError,
        "simulator.seed must be a non-negative integer below 2**32"),
    Row("seed 2**63", lambda: as_seed("seed", 2 ** 63), "raise", ValueError, "below 2**32"),
    Row("seed True", lambda: as_seed("seed", True), "raise", TypeError,
        "seed must be a non-negative integer, got bool"),
    Row("seed 1.5", lambda: SimulatorSettings(seed=1.5).validate(), "raise", TypeError,
        "simulator.seed must be a non-negative integer, got float"),
    Row("complex A", lambda: pi_observer_gain(np.array([[0, 1], [-1 + 1j, 0]]), [[1, 0]], [[0], [1]],
                                              1e6),
        "raise", TypeError, "A must be a real matrix, got a complex array (dtype complex128)"),
    Row("complex matrix", lambda: as_matrix("L", np.ones((2, 1), complex)), "raise", TypeError,
        "L must be a real matrix, got a complex array"),
    Row("complex vector", lambda: as_vector("x0", np.array([1j, 0])), "raise", TypeError,
        "x0 must be a real vector, got a complex array"),
    Row("q = 10**400", lambda: as_real("q", 10 ** 400, low=1, high=1e30), "raise", ValueError,
        "q must be in [1, 1e+30], got an integer of 401 digits"),
    Row("scenario duration < settle_time", lambda: __import__("drake_pio.scenarios.base").scenarios
        .base.load_scenario(_demo_yaml(_tmp(), "simulator: {duration: 0.5}\n")), "raise", ValueError,
        "demo.yaml: settle_time (1 s) must be shorter than simulator.duration (0.5 s)"),
    Row("beam q_values [-1]", lambda: __import__("drake_pio.scenarios.base").scenarios.base
        .load_scenario(_beam_yaml(_tmp(), "[-1.0]")), "raise", ValueError,
        "beam.yaml: q_values[0] must be in [1, 1e+30], got -1.0"),
    # -- the design's limit: a plant whose design does not verify at 1e30 is refused
    Row("design/random n = 20, m = 4, r = 2 at q = 1e30", lambda: pi_observer_gain(
        *random_plant(0, 20, 4, 2), 1e30), "raise", RiccatiError,
        "PI-Observer Riccati equation (2.21) at q = "),
    # -- the CLI: one line on stderr, a non-zero status
    Row("cli/missing scenario", lambda: _cli("run", "no_such_scenario"), "cli", "FileNotFoundError",
        "scenario file no_such_scenario not found", rc=2),
    Row("cli/--out under a regular file", _cli_out_under_a_file, "cli", "NotADirectoryError",
        "Not a directory", rc=2),
    Row("cli/sweep --out under a regular file", _cli_sweep_out_under_a_file, "cli",
        "NotADirectoryError", "Not a directory", rc=2),
    Row("cli/wall-clock budget", lambda: _cli("run", _demo_yaml(
        _tmp(), "simulator: {duration: 1.0e+9, wall_clock_limit: 1.0}\n")), "cli", "TimeoutError",
        "wall-clock budget of 1 s exceeded", rc=1),
    Row("cli/diverging fixed-step RK2", lambda: _cli("run", _demo_yaml(_tmp(), """\
        q: 1.0e+30
        simulator: {duration: 2.0, config: {integration_scheme: runge_kutta2, use_error_control: false, max_step_size: 1.0e-3}}
        """)), "cli", "NonFiniteError", "state became non-finite", rc=1),
    Row("cli/settle_time", lambda: _cli("run", _demo_yaml(_tmp(), "simulator: {duration: 0.5}\n")),
        "cli", "ValueError", "settle_time (1 s) must be shorter than simulator.duration", rc=2),
    Row("cli/unreachable dask scheduler", lambda: _cli(
        "sweep", _demo_yaml(_tmp(), "simulator: {duration: 2.0}\n"), "--axis", "q=1e6",
        "--scheduler", "tcp://127.0.0.1:1",
        "--no-progress"), "cli", "OSError", "Timed out trying to connect to tcp://127.0.0.1:1", rc=2),
]


@pytest.fixture
def row_guard():
    """End the test run with every thread's traceback if a row runs longer than
    :data:`ROW_TIMEOUT` (a hang), instead of hanging CI. ``faulthandler``, not ``SIGALRM``:
    the sweep's own time limit uses that signal."""
    import faulthandler

    faulthandler.dump_traceback_later(ROW_TIMEOUT, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


@pytest.mark.parametrize("row", CATALOGUE, ids=[r.id for r in CATALOGUE])
def test_catalogue(row: Row, row_guard):
    if row.how == "raise":
        with pytest.raises(row.error) as info:
            row.thunk()
        assert row.fragment in str(info.value), f"message: {info.value}"
        return
    outcome = row.thunk()
    if row.how in ("record", "process"):
        assert outcome["status"] == "failed", f"silently accepted: {outcome}"
        assert outcome["error_type"] == row.error, outcome
        assert row.fragment in outcome["error"], outcome["error"]
        return
    assert row.how == "cli", row.how
    assert outcome["rc"] == row.rc, outcome["stderr"]
    assert "Traceback" not in outcome["stderr"], outcome["stderr"]
    assert len(outcome["lines"]) == 1, f"one line on stderr, got: {outcome['stderr']}"
    line = outcome["lines"][0]
    assert ": error: " + row.error + ": " in line and row.fragment in line, line


def test_cli_debug_shows_the_traceback():
    out = _cli("--debug", "run", "no_such_scenario")
    assert out["rc"] != 0 and "Traceback" in out["stderr"] and "FileNotFoundError" in out["stderr"]
    out = _cli("run", "no_such_scenario", "--debug")
    assert "Traceback" in out["stderr"], "--debug after the command works too"


def test_catalogue_covers_every_class():
    prefixes = {r.id.split("/")[0] for r in CATALOGUE}
    assert {"sweep", "cli", "design"} <= prefixes
    assert {r.how for r in CATALOGUE} == {"raise", "record", "cli", "process"}


# ---- the design's limit: random plants of growing size -----------------------------------

def _verified_independently(A, C, N, gain) -> None:
    """Check a returned gain without the library's own verification: Hurwitz, (2.31), (2.21)."""
    n, r = A.shape[0], N.shape[1]
    Ae = np.block([[A, N], [np.zeros((r, n)), np.zeros((r, r))]])
    Ce = np.hstack([C, np.zeros((C.shape[0], r))])
    L, P, q = gain.L, gain.P, gain.q
    assert np.linalg.eigvals(Ae - L @ Ce).real.max() < 0, "observer not Hurwitz"
    ident = abs(np.linalg.norm(L[n:]) - np.sqrt(r * q)) / np.sqrt(r * q)   # (2.31), Q_x = I, R = I
    assert ident <= 1e-9, f"identity (2.31) error {ident:.3g}"
    assert np.allclose(L, P @ Ce.T, rtol=1e-9, atol=0), "L = P C_e^T R^-1 (2.23)"
    Q = np.diag(np.r_[np.ones(n), np.full(r, q)])
    s = np.sqrt(np.abs(np.diag(P)))
    S = np.diag(1.0 / s)                        # diagonal scaling: P spans up to 30 decades
    Ps, As, Cs = S @ P @ S, S @ Ae @ np.diag(s), Ce @ np.diag(s)
    terms = [As @ Ps, Ps @ As.T, Ps @ Cs.T @ Cs @ Ps, S @ Q @ S]
    res = terms[0] + terms[1] - terms[2] + terms[3]
    scale = sum(np.linalg.norm(t) for t in terms)
    assert np.linalg.norm(res) <= 1e-8 * scale, f"Riccati (2.21) residual {np.linalg.norm(res) / scale:.3g}"


def _largest_verified_exponent(A, C, N) -> int:
    """The largest k in 0..30 with a verified gain at q = 10**k (bisection; -1 if none)."""
    lo, hi = -1, 30
    while lo < hi:
        mid = (lo + hi + 1) // 2
        try:
            pi_observer_gain(A, C, N, 10.0 ** mid)
            lo = mid
        except RiccatiError:
            hi = mid - 1
    return lo


SIZES = [(2, 1, 1), (4, 1, 1), (8, 2, 1), (12, 2, 2), (16, 3, 2), (20, 4, 2)]
LIMIT_BUDGET = 50.0          # s of design work; the property test stays under a minute


def test_design_limit_on_random_plants(record_property):
    hypothesis = pytest.importorskip("hypothesis")
    from hypothesis import given, settings, strategies as st

    outcomes: dict[tuple, list] = {size: [] for size in SIZES}
    start = time.perf_counter()

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(hypothesis.HealthCheck))
    @given(size=st.sampled_from(SIZES), seed=st.integers(0, 2 ** 32 - 1))
    def one_plant(size, seed):
        if time.perf_counter() - start > LIMIT_BUDGET:
            return                                  # the time bound: no more designs
        A, C, N = random_plant(seed, *size)
        try:
            gain = pi_observer_gain(A, C, N, Q_MAX)
        except ObservabilityError:
            return                                  # not a design failure: (2.11) does not hold
        except RiccatiError as e:
            assert "(2.21)" in str(e) and "q = " in str(e), f"unclear RiccatiError: {e}"
            outcomes[size].append(_largest_verified_exponent(A, C, N))
            return
        _verified_independently(A, C, N, gain)     # never a wrong gain
        outcomes[size].append(30)

    one_plant()
    elapsed = time.perf_counter() - start
    lines = []
    for size, reached in outcomes.items():
        if reached:
            frac = sum(k == 30 for k in reached) / len(reached)
            lines.append(f"n={size[0]:2d} m={size[1]} r={size[2]}: {len(reached):2d} plants, "
                         f"{frac:.0%} verified to q = 1e30, largest q reached "
                         f"1e{max(reached)}, smallest 1e{min(reached)}")
    summary = "\n".join(lines)
    record_property("design_limit", summary)
    print(f"\ndesign limit on random plants ({elapsed:.1f} s):\n{summary}")
    assert sum(map(len, outcomes.values())) >= len(SIZES), "too few plants designed"
    assert elapsed < 60 + 30, f"the property test took {elapsed:.0f} s"
