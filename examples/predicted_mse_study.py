"""The predicted-MSE criterion of the Advanced PI-Observer against the best fixed q (thesis §2.4–2.5).

On the beam (§2.5.1, discrete, T = 1e-4 s; and continuous, noise held 1e-4 s) and on the
two-mass burst plant, by replay of one
noise-free Drake run per plant (:mod:`drake_pio.scenarios.api_replay`) with seeded noise draws:

* a half-decade sweep of fixed q over the whole useful range;
* predicted-MSE variants (settings chosen on the tuning seeds 1–5 and the noise-free run only);
* the thesis's API (2.41) at a sweep of μ;

run through the library's sweep engine (:func:`drake_pio.sweep.sweep`, resumable JSON lines),
then reported on the fresh seeds 101–115, with the frontier figure (event error against
between-event noise)::

    PYTHONPATH=. python examples/predicted_mse_study.py --out out/predicted_mse
    PYTHONPATH=. python examples/predicted_mse_study.py --workers 2     # a local process pool
    PYTHONPATH=. python examples/predicted_mse_study.py --plants beam_continuous   # one plant

Decisions and the measured numbers: docs/decisions/predicted_mse.md.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib import ticker

from drake_pio.plotting import new_figure, save_figure
from drake_pio.scenarios import beam as beam_scenario
from drake_pio.scenarios import two_mass as two_mass_scenario
from drake_pio.scenarios.api_replay import half_decade_grid, replay_case
from drake_pio.scenarios.base import load_scenario
from drake_pio.sweep import local_process_pool, sweep

TUNING_SEEDS = list(range(1, 6))
FRESH_SEEDS = list(range(101, 116))
#: the full μ sweep of the thesis cost runs on these fresh seeds (and noise-free); the other
#: fresh seeds run its two main settings only (CPU budget of the shared machine)
MU_SWEEP_SEEDS = list(range(101, 106))


def _pmse(q_min, q_max, bandwidth, noise_q, power_q, window, tau):
    return dict(q_min=q_min, q_max=q_max, bandwidth=bandwidth, noise_member_q=noise_q,
                power_member_q=power_q, noise_window=window, power_time_constant=tau)


PLANTS = {
    "beam": dict(
        noisy="beam_noisy_discrete", noise_free="beam_noise_free_discrete", noise_std=4.5e-3,
        event="contact", fixed=half_decade_grid(8, 18),
        variants={"pmse w=500": _pmse(1e13, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=300": _pmse(1e13, 1e17, 300.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=800": _pmse(1e13, 1e17, 800.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=500 tau=1ms": _pmse(1e13, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 1e-3),
                  "pmse w=500 q>=1e12": _pmse(1e12, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 5e-4)},
        mu=[1e6, 1e14, 1e18, 1e20, 1e22], mu_main=[1e6, 1e20]),
    # the continuous realisation (ContinuousPredictedMSEObserver) on the continuous beam
    # scenarios: continuous members, noise held over the noise period (1e-4 s), the same
    # candidate settings, chosen again on the tuning seeds; no thesis rows (their continuous
    # realisation re-seeds at events, which the replay does not model)
    "beam_continuous": dict(
        noisy="beam_noisy", noise_free="beam_noise_free", noise_std=4.5e-3, event="contact",
        fixed=half_decade_grid(8, 22), members="continuous",
        # q_max as the discrete beam's (1e17) and higher: the continuous members have no
        # held-y ripple, and the noise-free error of the fixed-q sweep still falls at 1e20
        # (it was the top of sweeps to 1e18 and to 1e20); q_max is set by the noise-free run
        variants={"pmse w=500": _pmse(1e13, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=500 q<=1e19": _pmse(1e13, 1e19, 500.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=500 q<=1e21": _pmse(1e13, 1e21, 500.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=500 q<=1e22": _pmse(1e13, 1e22, 500.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=300": _pmse(1e13, 1e17, 300.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=800": _pmse(1e13, 1e17, 800.0, 1e16, 10 ** 14.5, 501, 5e-4),
                  "pmse w=500 tau=1ms": _pmse(1e13, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 1e-3),
                  "pmse w=500 q>=1e12": _pmse(1e12, 1e17, 500.0, 1e16, 10 ** 14.5, 501, 5e-4)},
        mu=[], mu_main=[]),
    "two_mass": dict(
        noisy="two_mass_bursts", noise_free="two_mass_bursts", noise_std=0.1, event="burst",
        fixed=half_decade_grid(4, 14),
        variants={"pmse w=157": _pmse(1e8, 10 ** 11.5, 157.0, 10 ** 11.5, 10 ** 9.5, 101, 2e-3),
                  "pmse w=100": _pmse(1e8, 10 ** 11.5, 100.0, 10 ** 11.5, 10 ** 9.5, 101, 2e-3),
                  "pmse w=250": _pmse(1e8, 10 ** 11.5, 250.0, 10 ** 11.5, 10 ** 9.5, 101, 2e-3),
                  "pmse w=157 tau=5ms": _pmse(1e8, 10 ** 11.5, 157.0, 10 ** 11.5, 10 ** 9.5, 101, 5e-3),
                  "pmse w=157 q>=1e6": _pmse(1e6, 10 ** 11.5, 157.0, 10 ** 11.5, 10 ** 9.5, 101, 2e-3)},
        mu=[1e2, 1e6, 1e10, 1e14], mu_main=[1e2, 1e6, 1e10, 1e14]),
}


def signals(out: Path, plants) -> dict:
    """One noise-free Drake run per plant and case (cached)."""
    files = {}
    for plant in plants:
        spec = PLANTS[plant]
        for case in ("noise_free", "noisy"):
            path = out / f"signals_{plant}_{case}.npz"
            if not path.is_file():
                _, cfg = load_scenario(spec[case])
                if spec.get("members") == "continuous":
                    # samples at the noise period (the observers do not act on the plant)
                    cfg = replace(cfg, time_period=cfg.noise_period)
                mod = two_mass_scenario if plant == "two_mass" else beam_scenario
                t0 = time.perf_counter()
                mod.replay_signals(cfg, path)
                print(f"signals {plant}/{case}: {time.perf_counter() - t0:.1f} s")
            files[(plant, case)] = str(path)
    return files


def cases(files: dict, plants) -> list[dict]:
    out = []
    for plant in plants:
        spec = PLANTS[plant]
        def thesis(mus):
            return {f"API thesis mu={mu:g}": {"mu": mu, "q_initial": 1e10 if plant == "beam" else 1e8}
                    for mu in mus}
        runs = [("noise_free", 0, 0.0)] + [("noisy", s, spec["noise_std"]) for s in TUNING_SEEDS + FRESH_SEEDS]
        for case, seed, sigma in runs:
            mus = [] if seed in TUNING_SEEDS else spec["mu"] if seed in MU_SWEEP_SEEDS + [0] \
                else spec["mu_main"]
            out.append({"id": f"{plant}/{case}/seed={seed}", "signals": files[(plant, case)],
                        "seed": seed, "noise_std": sigma, "fixed_q": spec["fixed"],
                        "predicted_mse": spec["variants"], "thesis": thesis(mus),
                        "members": spec.get("members", "discrete")})
    return out


class _Runs(dict):
    """{estimator: (n, 2) array of (rel_event, quiet_rms)}, ``seeds[estimator]`` its seeds."""

    def ratio(self, k, ref):
        """Per-seed ratio of rel_event of ``k`` to ``ref``, on the seeds ``k`` ran."""
        rs = self.seeds[ref]
        return self[k][:, 0] / self[ref][[rs.index(x) for x in self.seeds[k]], 0]


def _collect(values: dict, plant: str, case: str, seeds):
    out = {}
    for s in seeds:
        v = values[f"{plant}/{case}/seed={s}"]
        for k, m in [(f"q={k}", m) for k, m in v["fixed"].items()] + list(v["adaptive"].items()):
            out.setdefault(k, ([], []))
            out[k][0].append(s)
            out[k][1].append((m["rel_event"], m["quiet_rms"]))
    runs = _Runs()
    runs.seeds = {}
    for k, (ss, a) in out.items():
        runs[k] = np.array(a)
        runs.seeds[k] = ss
    return runs


def report(values: dict, out: Path, plants) -> None:
    for plant in plants:
        spec = PLANTS[plant]
        tune = _collect(values, plant, "noisy", TUNING_SEEDS)
        fresh = _collect(values, plant, "noisy", FRESH_SEEDS)
        free = _collect(values, plant, "noise_free", [0])
        fixed = [k for k in free if k.startswith("q=")]
        best_free = min(fixed, key=lambda k: free[k][0, 0])
        # choice of the variant: tuning seeds and the noise-free run only
        best_tune = min(fixed, key=lambda k: tune[k][:, 0].mean())
        ok = [v for v in spec["variants"] if free[v][0, 0] <= 1.15 * free[best_free][0, 0]]
        pool = ok or list(spec["variants"])
        chosen = min(pool, key=lambda v: tune[v][:, 0].mean())
        print(f"\n## {plant}: chosen on tuning seeds {TUNING_SEEDS} + noise-free: {chosen!r} "
              f"(tuning mean rel {tune[chosen][:, 0].mean():.4f} vs best fixed {best_tune} "
              f"{tune[best_tune][:, 0].mean():.4f})")
        best_fresh = min(fixed, key=lambda k: fresh[k][:, 0].mean())
        ratio = fresh.ratio(chosen, best_fresh)
        print(f"fresh seeds {FRESH_SEEDS[0]}-{FRESH_SEEDS[-1]} (best fixed q chosen on them, in "
              f"hindsight: {best_fresh}):")
        print("| estimator | seeds | rel_event mean (min-max) | quiet RMS mean | ratio to best fixed, mean (min-max) |")
        print("|---|---|---|---|---|")
        rows = [best_fresh, "q=" + best_tune[2:], chosen] + [v for v in spec["variants"] if v != chosen] \
            + [k for k in fresh if k.startswith("API")]
        for k in dict.fromkeys(rows):
            a = fresh[k]
            r = fresh.ratio(k, best_fresh)
            ss = fresh.seeds[k]
            print(f"| {k} | {ss[0]}-{ss[-1]} | {a[:, 0].mean():.4f} ({a[:, 0].min():.4f}-{a[:, 0].max():.4f}) | "
                  f"{a[:, 1].mean():.3g} | {r.mean():.3f} ({r.min():.3f}-{r.max():.3f}) |")
        print(f"{chosen}: wins {int((ratio < 1).sum())}/{ratio.size} fresh seeds; mean ratio "
              f"{ratio.mean():.4f}, range {ratio.min():.4f}-{ratio.max():.4f}")
        print(f"noise-free: best fixed {best_free} rel {free[best_free][0, 0]:.4f} (quiet "
              f"{free[best_free][0, 1]:.3g}); {chosen} rel {free[chosen][0, 0]:.4f} (quiet "
              f"{free[chosen][0, 1]:.3g}); ratio {free[chosen][0, 0] / free[best_free][0, 0]:.3f}")
        for k in free:
            if k.startswith("API"):
                print(f"noise-free {k}: rel {free[k][0, 0]:.4f}, quiet {free[k][0, 1]:.3g}")
        frontier(plant, spec, fresh, free, chosen, out)


def frontier(plant, spec, fresh, free, chosen, out: Path) -> Path:
    """Event error against between-event noise: fixed q as points, API variants on the same axes."""
    fig, axes = new_figure(1, 2, figsize=(12.0, 5.2))
    unit = "N" if plant == "two_mass" else "m/s²"
    for ax, data, title in ((axes[0, 0], fresh, f"noise: mean over fresh seeds {FRESH_SEEDS[0]}-{FRESH_SEEDS[-1]} "
                                                f"(bar: min-max of the chosen criterion)"),
                            (axes[0, 1], free, "no noise")):
        fx = [k for k in data if k.startswith("q=")]
        X = np.array([data[k][:, 1].mean() for k in fx])
        Y = np.array([data[k][:, 0].mean() for k in fx])
        keep = Y < 1.5
        ax.plot(X[keep], Y[keep], "o-", color="0.45", ms=4, lw=1.0, label="fixed q (half decades)")
        best = fx[int(np.argmin(Y))]
        for k, x, y, kp in zip(fx, X, Y, keep):
            whole = float(k[4:]).is_integer() if k.startswith("q=1e") else False
            if kp and (whole or k == best):
                ax.annotate(k[2:] + (" (best)" if k == best else ""), (x, y), fontsize=7,
                            xytext=(4, -9 if k == best else 3), textcoords="offset points")
        a = data[chosen]
        ax.errorbar(a[:, 1].mean(), a[:, 0].mean(),
                    yerr=[[a[:, 0].mean() - a[:, 0].min()], [a[:, 0].max() - a[:, 0].mean()]],
                    fmt="*", ms=15, color="C3", label=f"API predicted MSE, chosen ({chosen})", zorder=5)
        for i, k in enumerate(v for v in spec["variants"] if v != chosen):
            a = data[k]
            ax.plot(a[:, 1].mean(), a[:, 0].mean(), "^", ms=6, color=f"C{4 + i}", label=f"{k} (not chosen)")
        apis = [k for k in data if k.startswith("API")]
        cmap = __import__("matplotlib").colormaps["viridis"]
        for i, k in enumerate(apis):
            a = data[k]
            if a[:, 0].mean() < 1.5:
                ax.plot(a[:, 1].mean(), a[:, 0].mean(), "s", ms=7, mfc="none", mew=1.5,
                        color=cmap(i / max(1, len(apis) - 1)), label=k)
        ax.axhline(1.0, color="k", lw=0.6, ls=":")
        ax.text(0.01, 1.0, "d̂ ≡ 0", fontsize=7, va="bottom", transform=ax.get_yaxis_transform())
        ax.set_xscale("log")
        # plain tick labels at 1, 2, 5 per decade (the default minor labels overlap)
        ax.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(ticker.NullFormatter())
        ax.set_xlabel(f"RMS of d̂ between {spec['event']}s [{unit}] (log)")
        ax.set_ylabel(f"{spec['event']} error: RMS(d̂ − d) / RMS(d) in {spec['event']}s")
        ax.set_title(title, fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle(f"{plant}: frontier of fixed q, and the API variants (lower left is better; "
                 f"points above 1.5 left out)", fontsize=10)
    path = save_figure(fig, out, f"frontier_{plant}")
    print(f"figure: {path}")
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/predicted_mse")
    ap.add_argument("--workers", type=int, default=0, help="0: serial; n: a local process pool")
    ap.add_argument("--plants", nargs="+", choices=list(PLANTS), default=list(PLANTS),
                    help="the plants to run and report (default: all)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    t0 = time.perf_counter()
    files = signals(out, args.plants)
    t1 = time.perf_counter()
    cs = cases(files, args.plants)
    if args.workers:
        with local_process_pool(args.workers) as pool:
            res = sweep(replay_case, cs, executor=pool, results=out / "replay.jsonl", progress=False)
    else:
        res = sweep(replay_case, cs, results=out / "replay.jsonl", progress=False)
    if res.failed:
        for r in res.failed:
            print("FAILED", r["id"], r["error_type"], r["error"])
        return 1
    cpu = sum(r["cpu_time"] or 0.0 for r in res.records)
    print(f"signals {t1 - t0:.1f} s; sweep of {len(cs)} cases {res.wall_time:.1f} s wall, "
          f"{cpu:.1f} s CPU in the jobs ({res.resumed} resumed) [shared 2-core machine, loaded]")
    report(res.values, out, args.plants)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
