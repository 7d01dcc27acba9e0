"""Sweeps: plain-data cases, the guard, resumable results, broken pools, executors, scenario sweeps."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import faults      # tests/support, on the path by conftest.py
import toy
from drake_pio.sweep import (CaseTimeout, ResultsFileWarning, SerialExecutor, SweepError,
                             load_results, local_process_pool, run_case, sweep, validate_cases)
from drake_pio.scenarios.sweeps import (apply_overrides, load_sweep_config, parse_axis,
                                      scenario_cases)

REPO = Path(__file__).resolve().parents[1]
SUPPORT = REPO / "tests" / "support"


def _child_env() -> dict:
    """Environment of a driver subprocess: the worktree and the test support on its path."""
    return dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), str(SUPPORT)]))


def _records_on_disk(path: Path) -> list[dict]:
    """The complete record lines of a results file (not the started/interrupted markers)."""
    out = []
    for line in path.read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(rec, dict) and rec.get("status") not in ("started", "interrupted"):
            out.append(rec)
    return out


class CountingExecutor(SerialExecutor):
    """A serial executor that counts submissions (to show that bad input submits nothing)."""

    def __init__(self):
        super().__init__()
        self.submitted = 0

    def submit(self, fn, /, *args, **kwargs):
        self.submitted += 1
        return super().submit(fn, *args, **kwargs)


# ---- bad input: rejected before anything is submitted ----------------------------------

@pytest.mark.parametrize("bad, match", [
    ({"id": "a", "x": np.zeros(3)}, r"case 'a'\['x'\] must be plain data .*ndarray.*tolist"),
    ({"id": "a", "x": object()}, r"case 'a'\['x'\] must be plain data"),
    ({"id": "a", "x": [1, {"y": {1, 2}}]}, r"case 'a'\['x'\]\[1\]\['y'\] must be plain data"),
    ({"id": "a", "nested": {3: 1}}, r"keys of case parameters must be str"),
    ({"x": 1}, r"case 1 has no 'id' key"),
    ({"id": 1.5}, r"id must be a str or int"),
    ("not a mapping", r"case 1 must be a mapping"),
])
def test_non_plain_cases_rejected_before_submission(bad, match):
    ex = CountingExecutor()
    with pytest.raises(TypeError, match=match):
        sweep(faults.faulty, [{"id": "ok"}, bad], executor=ex, progress=False)
    assert ex.submitted == 0, "nothing may be submitted when a case is bad"


def test_pydrake_object_in_case_rejected():
    from pydrake.systems.primitives import ConstantVectorSource

    with pytest.raises(TypeError, match=r"ConstantVectorSource.*build pydrake objects inside the worker"):
        validate_cases([{"id": 0, "system": ConstantVectorSource([1.0])}])


def test_duplicate_ids_rejected_before_submission(tmp_path):
    ex = CountingExecutor()
    with pytest.raises(ValueError, match=r"duplicate case id '1' \(cases 0 and 2\)"):
        sweep(faults.faulty, [{"id": 1}, {"id": 2}, {"id": "1"}], executor=ex,
              results=tmp_path / "r.jsonl", progress=False)
    assert ex.submitted == 0
    assert not (tmp_path / "r.jsonl").exists()


def test_job_must_be_module_level():
    with pytest.raises(TypeError, match="module-level function"):
        sweep(lambda: 1, [{"id": 0}], progress=False)
    with pytest.raises(TypeError, match="unexpected keyword"):
        sweep(faults.faulty, [{"id": 0}], progres=False)


def test_numpy_scalars_are_plain_and_normalised():
    cases = validate_cases([{"id": 0, "q": np.float64(1e10), "t": (1, 2)}])
    assert cases == [{"id": "0", "params": {"q": 1e10, "t": [1, 2]}}]
    assert type(cases[0]["params"]["q"]) is float


# ---- the guard ---------------------------------------------------------------------------

def test_failing_case_recorded_with_message_while_others_complete(tmp_path):
    cases = [{"id": i, "mode": "raise" if i == 2 else "ok", "value": i} for i in range(5)]
    res = sweep(faults.faulty, cases, results=tmp_path / "r.jsonl", progress=False)
    assert [r["status"] for r in res.records] == ["ok", "ok", "failed", "ok", "ok"]
    bad = res["2"]
    assert bad["error_type"] == "ValueError"
    assert bad["error"] == "case with value 2 fails on purpose"
    assert "always_fails" in bad["traceback"]
    assert res.values == {"0": 0, "1": 1, "3": 3, "4": 4}
    on_disk = load_results(tmp_path / "r.jsonl")
    assert on_disk["2"]["error"] == "case with value 2 fails on purpose", "failure is on disk"


def test_system_exit_is_caught():
    rec = run_case(faults.faulty, "x", {"mode": "system_exit"})
    assert rec["status"] == "failed" and rec["error_type"] == "SystemExit"
    assert "DRAKE_DEMAND" in rec["error"]
    res = sweep(faults.faulty, [{"id": "a", "mode": "system_exit"}, {"id": "b", "value": 7}],
                progress=False)
    assert res["b"]["value"] == 7, "the sweep goes on after a SystemExit"


def test_non_finite_result_flagged():
    rec = run_case(faults.faulty, "x", {"mode": "nan", "value": 2})
    assert rec["status"] == "failed" and rec["error_type"] == "NonFiniteError"
    assert rec["error"] == "non-finite result: result['bad'][1] is nan"
    assert rec["value"]["ok"] == 2, "the value is kept for inspection"
    flagged = run_case(faults.faulty, "x", {"mode": "nan"}, non_finite="flag")
    assert flagged["status"] == "ok"
    assert flagged["warnings"] == ["non-finite result: result['bad'][1] is nan"]
    with pytest.raises(ValueError, match="non_finite must be 'fail' or 'flag', got 'skip'"):
        sweep(faults.faulty, [{"id": 0}], non_finite="skip", progress=False)


def test_wall_clock_limit_interrupts_serial_case():
    start = time.perf_counter()
    rec = run_case(faults.sleeps, "slow", {"seconds": 10.0}, wall_clock_limit=0.2)
    assert time.perf_counter() - start < 3.0, "the alarm must interrupt the job"
    assert rec["error_type"] == CaseTimeout.__name__
    assert "wall-clock limit of 0.2 s" in rec["error"]


def test_non_plain_result_is_a_failure():
    rec = run_case(faults.sleeps, "x", {"seconds": 0.0, "value": object()})
    assert rec["status"] == "failed" and rec["error_type"] == "TypeError"
    assert "not plain data at result" in rec["error"]


# ---- results survive interruption --------------------------------------------------------

_INTERRUPTED = textwrap.dedent("""
    import sys
    from drake_pio.sweep import sweep
    from faults import sleeps
    cases = [{"id": f"c{i}", "seconds": 0.25, "value": i} for i in range(12)]
    sweep(sleeps, cases, results=sys.argv[1], progress=False)
""")


def test_killed_sweep_resumes_without_redoing_finished_cases(tmp_path):
    path = tmp_path / "r.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", _INTERRUPTED, str(path)], env=_child_env())
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            if path.exists() and len(_records_on_disk(path)) >= 3:
                break
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    before = load_results(path)
    assert 3 <= len(before) < 12, f"killed mid-sweep: {len(before)} finished"
    with open(path, "a") as f:
        f.write('{"id": "c11", "status": "ok", "par')     # a line cut short by the kill
    cases = [{"id": f"c{i}", "seconds": 0.25, "value": i} for i in range(12)]
    with pytest.warns(ResultsFileWarning, match=r"line \d+: not a JSON record"):
        res = sweep(faults.sleeps, cases, results=path, progress=False)
    assert res.resumed == len(before)
    assert [r["value"] for r in res.records] == list(range(12))
    for cid, rec in before.items():
        assert res[cid]["finished"] == rec["finished"] and res[cid]["worker"] == rec["worker"], \
            f"{cid} finished before the kill and must not run again"
    lines = _records_on_disk(path)
    assert sorted(r["id"] for r in lines) == sorted(f"c{i}" for i in range(12)), \
        "one record per case on disk"


def test_results_file_of_another_sweep_refused(tmp_path):
    path = tmp_path / "r.jsonl"
    sweep(faults.faulty, [{"id": "a", "value": 1}], results=path, progress=False)
    with pytest.raises(ValueError, match=r"already holds case 'a' with other parameters"):
        sweep(faults.faulty, [{"id": "a", "value": 2}], results=path, progress=False)


def test_retry_failed_reruns_only_failures(tmp_path):
    path = tmp_path / "r.jsonl"
    sweep(faults.faulty, [{"id": "a"}, {"id": "b", "mode": "raise"}], results=path, progress=False)
    res = sweep(faults.faulty, [{"id": "a"}, {"id": "b", "mode": "raise"}], results=path,
                progress=False, retry_failed=True)
    assert res.resumed == 1 and res["b"]["status"] == "failed"
    assert len(_records_on_disk(tmp_path / "r.jsonl")) == 3, "b ran again, a did not"


# ---- executors -------------------------------------------------------------------------

TOY_CASES = [{"id": f"pole={p},d={d}", "pole": p, "disturbance": d, "duration": 0.2, "seed": i}
             for i, (p, d) in enumerate([(1.5, 0.0), (2.5, 0.0), (1.5, 2.0), (3.0, 2.0)])]


def test_serial_and_two_processes_identical_on_drake_loop(tmp_path):
    serial = sweep(toy.toy_closed_loop, TOY_CASES, results=tmp_path / "s.jsonl", progress=False)
    with local_process_pool(2) as pool:
        # Both workers up before the cases are handed out (a worker that spawned late once found
        # that the other had run all four short cases): each of two jobs waits for the other.
        up = [pool.submit(faults.wait_for_workers, str(tmp_path / "up"), 2) for _ in range(2)]
        assert len({f.result(timeout=180) for f in up}) == 2
        par = sweep(toy.toy_closed_loop, TOY_CASES, executor=pool, results=tmp_path / "p.jsonl",
                    progress=False)
    assert not serial.failed and not par.failed
    assert serial.values == par.values, "same seeds, same numbers, wherever they run"
    assert len({r["worker"] for r in par.records}) == 2, "both processes worked"
    assert serial["pole=1.5,d=2.0"]["value"]["int_e2"] != serial["pole=1.5,d=0.0"]["value"]["int_e2"]


def test_broken_process_pool_rebuilt_and_culprit_recorded(tmp_path):
    cases = [{"id": "a", "value": 1, "seconds": 0.2}, {"id": "killer", "mode": "os_exit"},
             {"id": "b", "value": 2}, {"id": "c", "mode": "os_exit_once",
                                       "marker": str(tmp_path / "once"), "value": 3},
             {"id": "d", "value": 4}, {"id": "slow", "seconds": 60.0}]
    # max_worker_deaths=2: "c" dies exactly once, and whether that death happens in a batch
    # or alone depends on which worker the killer took down first; with 2 allowed deaths
    # alone it completes either way (with 1 the test was order-dependent, seen failing in CI).
    with local_process_pool(2) as pool:
        res = sweep(faults.faulty, cases, executor=pool, results=tmp_path / "r.jsonl",
                    progress=False, max_worker_deaths=2, wall_clock_limit=1.0)
    assert res.values == {"a": 1, "b": 2, "c": 3, "d": 4}, "every other case completes"
    assert res["slow"]["error_type"] == "CaseTimeout", "the alarm works in pool workers too"
    killer = res["killer"]
    assert killer["status"] == "failed" and killer["error_type"] == "BrokenProcessPool"
    assert "worker process died 2 time(s) while running case 'killer' alone" in killer["error"]
    assert load_results(tmp_path / "r.jsonl")["killer"]["error_type"] == "BrokenProcessPool"
    assert res.pool_rebuilds >= 3


def test_local_process_pool_rejects_bad_workers():
    with pytest.raises(ValueError, match="positive integer, got 0"):
        local_process_pool(0)
    with pytest.raises(TypeError, match="positive integer, got float"):
        local_process_pool(2.0)


def test_dask_local_cluster(tmp_path):
    pytest.importorskip("distributed")
    from drake_pio.sweep import dask_executor

    with pytest.raises(ValueError, match="not both"):
        dask_executor("tcp://127.0.0.1:1", local_workers=2)
    ex = dask_executor(local_workers=1)     # one worker: its nanny restarts it after a death
    try:
        assert all(a.startswith("tcp://127.0.0.1:") for a in ex.worker_pids()), "127.0.0.1 only"
        assert ex.client.scheduler.address.startswith("tcp://127.0.0.1:")
        psutil = pytest.importorskip("psutil")
        for pid in [os.getpid(), *ex.worker_pids().values()]:
            listening = {c.laddr.ip for c in psutil.Process(pid).net_connections("tcp")
                         if c.status == psutil.CONN_LISTEN}
            assert listening <= {"127.0.0.1"}, f"process {pid} listens on {listening}"
        cases = [{"id": i, "value": i, "seconds": 0.05} for i in range(4)] + [
            {"id": "dies_once", "mode": "os_exit_once", "marker": str(tmp_path / "once"), "value": 5},
            {"id": "fails", "mode": "raise", "value": 6}]
        res = sweep(faults.faulty, cases, executor=ex, results=tmp_path / "d.jsonl", progress=False)
        assert res["dies_once"]["value"] == 5, "dask re-ran the task after its worker died"
        assert (tmp_path / "once").is_file(), "the first attempt did die"
        assert res.values == {"0": 0, "1": 1, "2": 2, "3": 3, "dies_once": 5}
        assert res["fails"]["error"] == "case with value 6 fails on purpose"
    finally:
        ex.shutdown()


def test_dask_missing_names_the_extra(monkeypatch):
    import builtins

    from drake_pio.sweep import executors

    real = builtins.__import__

    def fake(name, *a, **k):
        if name == "distributed":
            raise ImportError("no distributed")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(ImportError, match=r"optional 'dask' extra.*drake_pio\[dask\]"):
        executors.dask_executor(local_workers=1)


# ---- scenario sweeps -----------------------------------------------------------------

@pytest.mark.parametrize("spec, name, values", [
    ("simulator.seed=0,1,2", "simulator.seed", [0, 1, 2]),
    ("q=log:1e10:1e16:4", "q", [1e10, 1e12, 1e14, 1e16]),
    ("pole=lin:1:2:3", "pole", [1.0, 1.5, 2.0]),
    ("n=range:0:6:2", "n", [0, 2, 4]),
    ("flag=true,false", "flag", [True, False]),
    ("name=radau3,implicit_euler", "name", ["radau3", "implicit_euler"]),
])
def test_parse_axis(spec, name, values):
    assert parse_axis(spec) == (name, values)


@pytest.mark.parametrize("spec, match", [
    ("seed", r"must read NAME=VALUES"),
    ("=1,2", r"is not a \(dotted\) field name"),
    ("q=", r"has no values"),
    ("q=log:0:10:3", r"log spacing needs START, STOP > 0"),
    ("q=lin:1:2", r"expected lin:START:STOP:N"),
    ("q=1,,2", r"has an empty value"),
])
def test_parse_axis_errors(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_axis(spec)


def test_apply_overrides_nested_and_errors():
    cfg = toy.ToyLoopConfig()
    new = apply_overrides(cfg, {"simulator.seed": 3, "pole": 4, "simulator.duration": 1})
    assert new.simulator.seed == 3 and new.pole == 4.0 and type(new.pole) is float
    assert new.simulator.duration == 1.0 and cfg.simulator.seed == 0, "the original is untouched"
    with pytest.raises(ValueError, match=r"SimulatorSettings has no field 'sed' \(fields: duration"):
        apply_overrides(cfg, {"simulator.sed": 1})
    with pytest.raises(TypeError, match=r"override simulator.config.use_error_control: the field is a "
                                        r"bool, got int"):
        apply_overrides(cfg, {"simulator.config.use_error_control": 1})
    stepped = apply_overrides(cfg, {"simulator.config.max_step_size": 1e-4,
                                    "simulator.config.integration_scheme": "radau3"})
    assert (stepped.simulator.config.max_step_size, stepped.simulator.config.integration_scheme) \
        == (1e-4, "radau3"), "Drake's SimulatorConfig fields are sweep axes"
    assert (cfg.simulator.config.max_step_size, cfg.simulator.config.integration_scheme) == \
        (1e-3, "runge_kutta3"), "the original's SimulatorConfig is untouched"
    with pytest.raises(ValueError, match=r"SimulatorConfig has no field 'max_step' \(fields: "
                                         r"integration_scheme, max_step_size"):
        apply_overrides(cfg, {"simulator.config.max_step": 1e-4})
    with pytest.raises(TypeError, match=r"override pole.x: float is not a dataclass"):
        apply_overrides(cfg, {"pole.x": 1})
    with pytest.raises(ValueError, match="kind cannot be swept"):
        apply_overrides(cfg, {"kind": "other"})


def _toy_yaml(folder: Path, name="toy.yaml", duration=0.3) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / name
    p.write_text(f"kind: sweep_toy\npole: 2.0\nsimulator:\n  duration: {duration}\n"
                 f"  config: {{integration_scheme: runge_kutta3}}\n")
    return p


def _sweep_args(*argv):
    from drake_pio import sweep_cli as cli

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    return cli, parser.parse_args(list(argv))


def test_cli_scenario_sweep_and_bad_axis(tmp_path, capsys):
    scenario = _toy_yaml(tmp_path / "diagrams")
    out = tmp_path / "out"
    cli, args = _sweep_args(str(scenario), "--axis", "pole=2,3", "--axis", "simulator.seed=1",
                            "--workers", "1", "--out", str(out), "--no-progress")
    assert cli.run_from_args(args) == 0
    summary = (out / "summary.csv").read_text().splitlines()
    assert len(summary) == 3 and summary[0].startswith("case,pole,simulator.seed")
    assert (out / "cases" / "pole=3,simulator.seed=1" / "toy_response.png").is_file()
    assert len(load_results(out / "results.jsonl")) == 2
    assert "2/2 cases ok (0 resumed" in capsys.readouterr().out
    assert cli.run_from_args(args) == 0
    assert "2/2 cases ok (2 resumed" in capsys.readouterr().out, "a second run resumes"
    cli, bad = _sweep_args(str(scenario), "--axis", "simulator.sed=0", "--out", str(out))
    assert cli.run_from_args(bad) == 2
    assert "SimulatorSettings has no field 'sed'" in capsys.readouterr().err


def test_sweep_yaml(tmp_path):
    _toy_yaml(tmp_path / "diagrams")
    sweeps = tmp_path / "diagrams" / "sweeps"
    sweeps.mkdir()
    f = sweeps / "toy_poles.yaml"
    f.write_text("scenario: ../toy.yaml\naxes:\n  - pole=2,4\nexecutor: serial\n"
                 f"out: {tmp_path / 'sw'}\n")
    cfg, scenario = load_sweep_config(f)
    assert scenario == (tmp_path / "diagrams" / "toy.yaml").resolve() and cfg.executor == "serial"
    cli, args = _sweep_args(str(f), "--no-progress")
    assert cli.run_from_args(args) == 0
    assert sorted(load_results(tmp_path / "sw" / "results.jsonl")) == ["pole=2", "pole=4"]
    (sweeps / "bad.yaml").write_text("scenario: ../toy.yaml\naxis: [pole=1]\n")
    with pytest.raises(ValueError, match=r"sweep file .*bad.yaml.*axis"):
        load_sweep_config(sweeps / "bad.yaml")
    (sweeps / "bad2.yaml").write_text("scenario: ../toy.yaml\nexecutor: ray\n")
    with pytest.raises(ValueError, match=r"executor must be serial, process or dask, got 'ray'"):
        load_sweep_config(sweeps / "bad2.yaml")


def test_repository_sweep_files_load():
    folder = REPO / "diagrams" / "sweeps"
    for f in sorted(folder.glob("*.yaml")) if folder.is_dir() else []:
        cfg, scenario = load_sweep_config(f)
        assert scenario.is_file(), f"{f.name}: scenario {cfg.scenario} exists"
        scenario_cases(scenario, [parse_axis(a) for a in cfg.axes], "/tmp/unused")


# ---- faults that kill the driver, each in a subprocess ----------------------------------

_SERIAL_SEGFAULT = textwrap.dedent("""
    import sys
    from drake_pio.sweep import sweep
    from faults import faulty
    cases = [{"id": f"c{i}", "value": i, "mode": "segfault" if i == 3 else "ok"} for i in range(8)]
    sweep(faulty, cases, results=sys.argv[1], progress=False)
""")


def test_serial_sweep_with_a_segfaulting_case_completes_within_three_invocations(tmp_path):
    path = tmp_path / "r.jsonl"
    codes = []
    for _ in range(3):
        proc = subprocess.run([sys.executable, "-c", _SERIAL_SEGFAULT, str(path)], env=_child_env(),
                              capture_output=True, text=True, timeout=120)
        codes.append(proc.returncode)
        if proc.returncode == 0:
            break
    assert codes[:2] == [-signal.SIGSEGV, -signal.SIGSEGV], codes
    records = load_results(path)
    assert sorted(records) == [f"c{i}" for i in range(8)], "every case has a record"
    assert {cid for cid, r in records.items() if r["status"] == "ok"} == \
        {f"c{i}" for i in range(8)} - {"c3"}
    assert records["c3"]["error_type"] == "ProcessDied"
    assert "died each of the 2 time(s) it ran case 'c3' in-process" in records["c3"]["error"]
    assert codes == [-signal.SIGSEGV, -signal.SIGSEGV, 0], "the third invocation finishes"


def test_keyboard_interrupt_is_not_counted_as_a_crash(tmp_path, monkeypatch):
    path = tmp_path / "r.jsonl"
    calls = {"n": 0}

    def interrupting_submit(self, fn, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real_submit(self, fn, *args, **kwargs)

    real_submit = SerialExecutor.submit
    monkeypatch.setattr(SerialExecutor, "submit", interrupting_submit)
    cases = [{"id": i, "value": i} for i in range(3)]
    with pytest.raises(KeyboardInterrupt):
        sweep(faults.faulty, cases, results=path, progress=False)
    monkeypatch.setattr(SerialExecutor, "submit", real_submit)
    res = sweep(faults.faulty, cases, results=path, progress=False, max_worker_deaths=1)
    assert res.values == {"0": 0, "1": 1, "2": 2}, "the interrupted case ran again, not failed"


_POOL_DRIVER = textwrap.dedent("""
    import sys
    from drake_pio.sweep import local_process_pool, sweep
    from faults import sleeps
    cases = [{"id": f"c{i}", "seconds": 0.5, "value": i} for i in range(40)]
    with local_process_pool(2) as pool:
        sweep(sleeps, cases, executor=pool, results=sys.argv[1], progress=False)
""")


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_driver_killed_with_kill_9_leaves_no_process_behind(tmp_path):
    path = tmp_path / "r.jsonl"
    proc = subprocess.Popen([sys.executable, "-c", _POOL_DRIVER, str(path)], env=_child_env())
    try:
        deadline = time.time() + 90
        while time.time() < deadline and not (path.exists() and len(_records_on_disk(path)) >= 2):
            time.sleep(0.05)
        children = _children(proc.pid)
        assert len(children) >= 2, f"the pool's workers (and resource tracker): {children}"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    done_at_kill = len(_records_on_disk(path))
    deadline = time.time() + 15
    while time.time() < deadline and any(_alive(p) for p in children):
        time.sleep(0.1)
    left = [p for p in children if _alive(p)]
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, f"processes left behind by the killed driver: {left}"
    assert len(_records_on_disk(path)) <= done_at_kill + 2, "no orphan went on with the queue"


# ---- resume: NaN parameters, strict JSON, corrupt lines, a second sweep ------------------

def _strict_json(line: str):
    def refuse(token):
        raise ValueError(f"not strict JSON: {token}")
    return json.loads(line, parse_constant=refuse)


def test_nan_parameter_sweep_resumes_and_file_is_strict_json(tmp_path):
    path = tmp_path / "r.jsonl"
    cases = [{"id": "nan", "value": 1, "weights": [float("nan"), float("-inf"), 1.0]},
             {"id": "inf", "mode": "nan", "value": 2}, {"id": "ok", "value": 3}]
    first = sweep(_with_weights, cases, results=path, progress=False)
    again = sweep(_with_weights, cases, results=path, progress=False)
    assert again.resumed == 3 and [r["finished"] for r in again.records] == \
        [r["finished"] for r in first.records], "nothing ran again"
    lines = path.read_text().splitlines()
    assert all(_strict_json(line) for line in lines), "no NaN/Infinity tokens"
    rec = load_results(path)["nan"]
    assert math.isnan(rec["params"]["weights"][0]) and rec["params"]["weights"][1] == -math.inf
    bad = load_results(path)["inf"]
    assert bad["error_type"] == "NonFiniteError" and math.isnan(bad["value"]["bad"][1])


def _with_weights(weights=None, **params):
    return faults.faulty(**params)


def test_non_utf8_line_is_skipped_with_a_warning(tmp_path):
    path = tmp_path / "r.jsonl"
    cases = [{"id": i, "value": i} for i in range(4)]
    sweep(faults.faulty, cases[:2], results=path, progress=False)
    with open(path, "ab") as f:
        f.write(b"\xff\xfe\xfa garbage\n")
    with pytest.warns(ResultsFileWarning, match=r"line \d+: not UTF-8"):
        res = sweep(faults.faulty, cases, results=path, progress=False)
    assert res.resumed == 2 and res.values == {"0": 0, "1": 1, "2": 2, "3": 3}


def test_results_file_in_use_by_another_sweep_is_refused(tmp_path):
    import fcntl

    path = tmp_path / "r.jsonl"
    with open(path, "a") as other:
        fcntl.flock(other.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(SweepError, match=r"is in use by another sweep"):
            sweep(faults.faulty, [{"id": 0}], results=path, progress=False)
    assert sweep(faults.faulty, [{"id": 0}], results=path, progress=False).values == {"0": 0}


# ---- every BaseException but KeyboardInterrupt is a case failure --------------------------

@pytest.mark.parametrize("mode, error_type", [("base_exception", "CustomBaseException"),
                                              ("generator_exit", "GeneratorExit")])
def test_base_exceptions_are_recorded_serial_and_pool(tmp_path, mode, error_type):
    cases = [{"id": "bad", "mode": mode}, {"id": "after", "value": 7}]
    serial = sweep(faults.faulty, cases, progress=False)
    with local_process_pool(1) as pool:
        pooled = sweep(faults.faulty, cases, executor=pool, progress=False)
    for res in (serial, pooled):
        assert res["bad"]["status"] == "failed" and res["bad"]["error_type"] == error_type
        assert res["after"]["value"] == 7, "the sweep went on"


# ---- time limits on every executor ------------------------------------------------------

def test_time_limit_stops_a_busy_loop_off_the_main_thread():
    import threading

    out = {}
    thread = threading.Thread(target=lambda: out.update(
        rec=run_case(faults.busy_loop, "spin", {"seconds": 60.0}, wall_clock_limit=0.3)))
    start = time.perf_counter()
    thread.start()
    thread.join(timeout=30)
    assert not thread.is_alive() and time.perf_counter() - start < 10
    assert out["rec"]["error_type"] == "CaseTimeout"


def test_hard_backstop_ends_a_pool_worker_that_ignores_the_alarm(tmp_path):
    cases = [{"id": "stuck", "seconds": 600.0}]
    start = time.perf_counter()
    with local_process_pool(1) as pool:
        res = sweep(faults.ignores_alarm, cases, executor=pool, progress=False,
                    wall_clock_limit=0.2)
    elapsed = time.perf_counter() - start
    rec = res["stuck"]
    assert rec["error_type"] == "BrokenProcessPool"
    assert "ran 5 s past its wall-clock limit of 0.2 s and its worker was ended" in rec["error"]
    # three runs of limit + grace (5.2 s), one in the first batch and two alone
    assert elapsed < 60, elapsed


def test_dask_busy_loop_does_not_hang(tmp_path):
    pytest.importorskip("distributed")
    from drake_pio.sweep import dask_executor

    ex = dask_executor(local_workers=1)
    try:
        start = time.perf_counter()
        res = sweep(faults.busy_loop, [{"id": "spin", "seconds": 600.0}], executor=ex,
                    progress=False, wall_clock_limit=0.5)
        assert time.perf_counter() - start < 30
    finally:
        ex.shutdown()
    assert res["spin"]["error_type"] == "CaseTimeout", res["spin"]["error"]


# ---- bounded axes -------------------------------------------------------------------------

@pytest.mark.parametrize("spec", ["pole=lin:1:2:1000000000", "pole=log:1:2:1000000000",
                                  "simulator.seed=range:0:300000000"])
def test_huge_axis_refused_before_allocating(spec):
    start = time.perf_counter()
    with pytest.raises(ValueError, match=r"more than the 100000 an axis may hold"):
        parse_axis(spec)
    assert time.perf_counter() - start < 1.0


def test_too_many_cases_refused(tmp_path):
    scenario = _toy_yaml(tmp_path / "diagrams")
    axes = [parse_axis("pole=lin:1:2:1000"), parse_axis("simulator.seed=range:0:1000")]
    with pytest.raises(ValueError, match=r"make 1000000 cases, more than the 100000"):
        scenario_cases(scenario, axes, tmp_path / "out")


def test_scenario_sweep_of_a_kind_registered_outside_the_library_on_a_process_pool(tmp_path):
    from drake_pio.scenarios.sweeps import scenario_case

    scenario = _toy_yaml(tmp_path / "diagrams")
    cases = scenario_cases(scenario, [parse_axis("pole=2,3")], tmp_path / "out")
    assert [c["modules"] for c in cases] == [["toy"], ["toy"]], "the case names its kind's module"
    with local_process_pool(2) as pool:     # fresh workers: only the case makes them import toy
        res = sweep(scenario_case, cases, executor=pool, progress=False)
    assert not res.failed, [r["error"] for r in res.failed]
    assert {r["value"]["kind"] for r in res.records} == {"sweep_toy"}
    params = {k: v for k, v in cases[0].items() if k != "id"}
    rec = run_case(scenario_case, "bad", dict(params, modules=["no_such_module_xyz"]))
    assert rec["error_type"] == "ImportError"
    assert "registered by module 'no_such_module_xyz', which this worker cannot import" in rec["error"]
    library = scenario_cases(REPO / "diagrams" / "demo_pi_observer.yaml",
                             [parse_axis("q=1e6")], tmp_path / "out2")
    assert "modules" not in library[0], "library kinds: the case parameters are as before"


def test_sigterm_stops_a_cli_sweep_like_ctrl_c(tmp_path):
    scenario = tmp_path / "demo.yaml"
    scenario.write_text("kind: pi_observer_demo\nsimulator: {duration: 30.0}\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "drake_pio.cli", "sweep", str(scenario),
                             "--axis", "q=1e6,1e7", "--workers", "1", "--no-progress",
                             "--out", str(out)], env=_child_env(), stderr=subprocess.PIPE, text=True)
    path = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and not (path.exists() and "started" in path.read_text()):
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["drake-pio sweep: interrupted (SIGTERM)"], err
    markers = [json.loads(x)["status"] for x in path.read_text().splitlines()]
    assert markers[-2:] == ["started", "interrupted"], "not counted as a crash of the case"
