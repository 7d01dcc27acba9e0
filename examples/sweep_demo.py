"""One sweep, three engines: serial, 2 local processes, a 2-worker dask LocalCluster on 127.0.0.1.

The sweep is the toy Drake closed loop of ``tests/support/toy.py`` (a Python LeafSystem
mass-spring-damper under state feedback, seeded measurement noise) over 20 pole locations
× 2 disturbance cases, the criterion ``P_K = [∫u², ∫e²]`` recorded per case. The script
checks that the three engines give identical numbers and prints wall times and speed-ups;
``--kill`` also shows that a sweep whose driver is killed half way resumes without redoing
finished cases, and that a dask worker killed mid-sweep does not lose the sweep.

    PYTHONPATH=. python examples/sweep_demo.py --out out/sweep_demo            # all three
    PYTHONPATH=. python examples/sweep_demo.py --engines serial process --kill

The toy loop is test support, not part of the shipped package: this script puts
``tests/support`` on its own path and on the ``PYTHONPATH`` its workers inherit.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from drake_pio.sweep import dask_executor, load_results, local_process_pool, sweep

SUPPORT = str(Path(__file__).resolve().parents[1] / "tests" / "support")
sys.path.insert(0, SUPPORT)
os.environ["PYTHONPATH"] = os.pathsep.join(
    [SUPPORT] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
from toy import toy_closed_loop  # noqa: E402 - after the path is set


def make_cases(duration: float, n_poles: int = 20) -> list[dict]:
    """20 double-pole locations × {no disturbance, a 2 N step}, each seeded from its index."""
    cases = []
    for i, pole in enumerate(np.linspace(1.0, 6.0, n_poles)):
        for j, d in enumerate((0.0, 2.0)):
            cases.append({"id": f"pole={pole:.4g},d={d:g}", "pole": float(pole), "disturbance": d,
                          "duration": duration, "seed": 2 * i + j})
    return cases


def load() -> str:
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def run_engine(engine: str, cases: list[dict], out: Path, workers: int = 2):
    """``(values, wall, start-up, concurrency)``: the sweep's wall time with warm workers, the
    start-up (making the pool or cluster, importing pydrake in each worker) paid before it, and
    the sum of the cases' wall times over the sweep's (how many cases ran at once on average:
    the speed-up the engine would give on an idle machine)."""
    path = out / f"{engine}.jsonl"
    path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    if engine == "serial":
        executor = None
    elif engine == "process":
        executor = local_process_pool(workers)
    else:
        executor = dask_executor(local_workers=workers)
    try:
        if executor is not None:
            warm = [executor.submit(toy_closed_loop, duration=0.01) for _ in range(2 * workers)]
            [f.result() for f in warm]
        startup = time.perf_counter() - t0
        start = time.perf_counter()
        res = sweep(toy_closed_loop, cases, executor=executor, results=path, description=engine)
        wall = time.perf_counter() - start
    finally:
        if executor is not None:
            executor.shutdown(wait=True)
    assert not res.failed, [r["error"] for r in res.failed]
    busy = sum(r["wall_time"] for r in res.records)
    cpu = sum(r["cpu_time"] for r in res.records)
    per_worker: dict[str, float] = {}
    for r in res.records:
        per_worker[r["worker"]] = per_worker.get(r["worker"], 0.0) + r["cpu_time"]
    print(f"{engine}: the cases got {100 * cpu / busy:.0f} % of a core on average "
          f"(CPU {cpu:.1f} s in {busy:.1f} s of case wall time); CPU per worker "
          f"{', '.join(f'{v:.1f} s' for v in per_worker.values())}")
    return res.values, wall, startup, busy / wall, cpu, max(per_worker.values())


_KILLED = """
import sys
from drake_pio.sweep import local_process_pool, sweep
from toy import toy_closed_loop
sys.path.insert(0, {examples!r})
from sweep_demo import make_cases
with local_process_pool(2) as pool:
    sweep(toy_closed_loop, make_cases({duration}), executor=pool, results=sys.argv[1], progress=False)
"""


def kill_and_resume(out: Path, duration: float) -> None:
    """Kill a 2-process sweep (its driver, SIGKILL) half way; resume it; check nothing is lost."""
    path = out / "killed.jsonl"
    path.unlink(missing_ok=True)
    cases = make_cases(duration)
    code = _KILLED.format(examples=str(Path(__file__).parent), duration=duration)
    proc = subprocess.Popen([sys.executable, "-c", code, str(path)],
                            env=dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), SUPPORT])),
                            start_new_session=True)
    while not path.exists() or len(path.read_text().splitlines()) < len(cases) // 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)       # the driver and its pool, mid-sweep
    proc.wait()
    before = load_results(path)
    print(f"killed the sweep after {len(before)}/{len(cases)} cases")
    with local_process_pool(2) as pool:
        res = sweep(toy_closed_loop, cases, executor=pool, results=path, description="resume")
    redone = [cid for cid, rec in before.items() if res[cid]["finished"] != rec["finished"]]
    lines = sum(1 for _ in open(path))
    print(f"resumed: {res.resumed} cases kept, {len(res.records) - res.resumed} run, "
          f"{len(res.failed)} failed, finished cases redone: {len(redone)}, lines in file: {lines}")


def dask_worker_kill(out: Path, cases: list[dict], reference: dict) -> None:
    """Kill one dask worker process (SIGKILL) once a third of the cases are done."""
    path = out / "dask_killed.jsonl"
    path.unlink(missing_ok=True)
    ex = dask_executor(local_workers=2)
    try:
        pids = ex.worker_pids()
        victim = sorted(pids.items())[0]

        def killer():
            while not path.exists() or len(path.read_text().splitlines()) < len(cases) // 3:
                time.sleep(0.05)
            os.kill(victim[1], signal.SIGKILL)
            print(f"\nkilled dask worker {victim[0]} (pid {victim[1]}) mid-sweep")

        t = threading.Thread(target=killer, daemon=True)
        t.start()
        res = sweep(toy_closed_loop, cases, executor=ex, results=path, description="dask+kill")
        t.join(timeout=5)
        after = ex.worker_pids()
    finally:
        ex.shutdown()
    same = res.values == reference
    print(f"dask with a killed worker: {len(res.ok)}/{len(cases)} ok, identical to serial: {same}, "
          f"workers before {sorted(pids.values())}, after {sorted(after.values())}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/sweep_demo")
    parser.add_argument("--duration", type=float, default=3.0,
                        help="simulated seconds per case (3 s is ~0.3-0.4 s of wall time)")
    parser.add_argument("--engines", nargs="+", default=["serial", "process", "dask"],
                        choices=["serial", "process", "dask"])
    parser.add_argument("--kill", action="store_true", help="also the kill-and-resume demos")
    parser.add_argument("--repeat", type=int, default=1,
                        help="interleaved rounds; each engine's best round is reported")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cases = make_cases(args.duration)
    print(f"{len(cases)} cases; load average before: {load()} ({os.cpu_count()} cores)")
    values, walls, startups, conc, cpus, critical = {}, {}, {}, {}, {}, {}
    for round_ in range(args.repeat):          # interleaved rounds; the best of each engine
        for engine in args.engines:
            v, w, st, cc, cp, cr = run_engine(engine, cases, out)
            print(f"round {round_ + 1}: {engine:8s} {w:7.2f} s (+ {st:.2f} s start-up)   "
                  f"load average {load()}")
            if engine in values and v != values[engine]:
                raise AssertionError(f"{engine}: round {round_ + 1} gave other numbers")
            if engine not in walls or w < walls[engine]:
                values[engine], walls[engine], startups[engine] = v, w, st
                conc[engine], cpus[engine], critical[engine] = cc, cp, cr
    first = args.engines[0]
    rows = []
    for engine in args.engines:
        same = values[engine] == values[first]
        speed = walls["serial"] / walls[engine] if "serial" in walls else float("nan")
        cold = (walls["serial"] / (walls[engine] + startups[engine]) if "serial" in walls
                else float("nan"))
        # On an idle machine the wall time is the busiest worker's CPU time.
        idle = cpus["serial"] / critical[engine] if "serial" in cpus else float("nan")
        rows.append({"engine": engine, "wall_s": walls[engine], "startup_s": startups[engine],
                     "speedup": speed, "speedup_with_startup": cold, "concurrency": conc[engine],
                     "cpu_s": cpus[engine], "busiest_worker_cpu_s": critical[engine],
                     "speedup_cpu_estimate": idle, f"identical_to_{first}": same})
        print(f"{engine:8s} wall {walls[engine]:7.2f} s  start-up {startups[engine]:5.2f} s  "
              f"speed-up {speed:5.2f}x ({cold:5.2f}x with start-up)  concurrency "
              f"{conc[engine]:4.2f}  CPU {cpus[engine]:5.1f} s, busiest worker "
              f"{critical[engine]:5.1f} s -> {idle:4.2f}x on an idle machine  "
              f"identical to {first}: {same}")
    print(f"load average after: {load()}")
    (out / "timings.json").write_text(json.dumps(rows, indent=2))
    if args.kill:
        kill_and_resume(out, args.duration)
        reference = values.get("serial") or values[first]
        dask_worker_kill(out, cases, reference)
    return 0 if all(r[f"identical_to_{first}"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
