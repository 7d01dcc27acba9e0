"""Shared command line of the own-plant examples: compare the observers, print, optionally plot."""

import argparse

import numpy as np

from drake_pio.builders.own_plant import CASES, compare_observers
from drake_pio.scenarios.base import format_table
from drake_pio.simulation import log_arrays


def main(name: str, description: str, argv=None):
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--q", type=float, default=1e8, help="design parameter q (2.22)")
    ap.add_argument("--out", default=None, help="directory for the d̂ figure (none: no plot)")
    args = ap.parse_args(argv)
    case = CASES[name]
    rows, built, ctx = compare_observers(name, args.q)
    print(f"{name}: unknown input {case.disturbance.tolist()}, q = {args.q:g}, errors over "
          f"t >= {case.transient:g} s of {case.duration:g} s")
    print(format_table(rows))
    if args.out:
        from drake_pio.plotting import new_figure, save_figure
        fig, ax = new_figure(1, 1)
        t, d = log_arrays(built.loggers["disturbance"], ctx)
        for label in built.observers:
            ts, z = log_arrays(built.loggers[f"{label}_estimate"], ctx)
            ax[0, 0].plot(ts, z[:, built.n], label=f"d̂, {label}")
        ax[0, 0].plot(t, d[:, 0], "k", lw=1, label="true d")
        ax[0, 0].set_xlabel("t [s]")
        ax[0, 0].set_ylabel("d, d̂ (first channel)")
        ax[0, 0].legend()
        print("saved", save_figure(fig, args.out, f"own_plant_{name}"))
    return rows
