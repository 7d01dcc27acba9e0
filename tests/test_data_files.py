"""Data files carry units and provenance that pandas and numpy read directly; `drake-pio run`
shows progress only on a terminal (docs/decisions/scenario-files.md)."""

import csv
import json
import shlex
import subprocess
import sys

import numpy as np
import pytest

import drake_pio
from drake_pio.cli import _SimulatedTimeBar, main
from drake_pio.scenarios.base import provenance, save_arrays
from drake_pio.simulation import SimulatorSettings, run_simulation, simulation_progress

DEMO = """kind: pi_observer_demo
q: 1.0e+6
simulator:
  duration: 1.5
  seed: 2
  config: {integration_scheme: radau3, accuracy: 1.0e-6, max_step_size: 1.0e-3}
"""

PROVENANCE_KEYS = {"scenario", "scenario_file", "drake_pio", "drake", "git_commit", "date",
                   "command"}


def _comment_lines(path):
    lines = path.read_text().splitlines()
    return lines[0], {k: v for k, _, v in (line[2:].partition(": ") for line in lines[1:]
                                          if line.startswith("# "))}


def test_save_arrays_writes_units_and_provenance(tmp_path):
    t = np.linspace(0.0, 1.0, 5)
    X = np.column_stack([t, 2 * t])
    paths = save_arrays(tmp_path, "signals", t=t, x=X, f=3 * t,
                        units={"t": "s", "x": ["m", "m/s"], "f": "N"},
                        provenance_extra={"note": "unit test"})
    npz_path, csv_path = paths
    header, comments = _comment_lines(csv_path)
    assert header == "t,x[0],x[1],f"
    assert next(csv.reader([comments["units"]])) == ["s", "m", "m/s", "N"], "one unit per column"
    assert PROVENANCE_KEYS <= set(comments) and comments["note"] == "unit test"
    assert comments["drake_pio"] == drake_pio.__version__
    assert comments["scenario"] == "none", "outside run_scenario no scenario is claimed"

    data = np.load(npz_path)          # no allow_pickle: the metadata are plain strings
    assert json.loads(data["__units__"].item()) == {"t": "s", "x": ["m", "m/s"], "f": "N"}
    npz_prov = json.loads(data["__provenance__"].item())
    assert npz_prov["command"] == comments["command"] and npz_prov["date"] == comments["date"]
    np.testing.assert_array_equal(data["x"], X)

    rows = np.genfromtxt(csv_path, delimiter=",", names=True)
    assert rows.dtype.names == ("t", "x0", "x1", "f")
    np.testing.assert_array_equal(rows["f"], 3 * t)
    np.testing.assert_array_equal(np.loadtxt(csv_path, delimiter=",", skiprows=1),
                                  np.column_stack([t, X, 3 * t]))
    try:
        import pandas as pd
    except ImportError:   # the csv module, skipping the '#' lines as documented
        with open(csv_path, newline="") as f:
            body = [r for r in csv.reader(f) if not r[0].startswith("#")]
        assert body[0] == ["t", "x[0]", "x[1]", "f"] and len(body) == 1 + len(t)
        np.testing.assert_array_equal(np.array(body[1:], dtype=float)[:, 3], 3 * t)
    else:
        frame = pd.read_csv(csv_path, comment="#")
        assert list(frame.columns) == ["t", "x[0]", "x[1]", "f"] and len(frame) == len(t)
        np.testing.assert_array_equal(frame["x[1]"].to_numpy(), 2 * t)


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(t=np.zeros(3)), ValueError, r"save_arrays\('s'\): units= is required.*\['t'\]"),
    (dict(t=np.zeros(3), x=np.zeros(3), units={"t": "s"}), ValueError,
     r"missing for \['x'\], given for no array \[\]"),
    (dict(t=np.zeros(3), units={"t": "s", "y": "m"}), ValueError, r"given for no array \['y'\]"),
    (dict(x=np.zeros((3, 2)), units={"x": ["m"]}), ValueError,
     r"'x' has shape \(3, 2\), so a list of units needs 2 column\(s\); got 1 units"),
    (dict(x=np.zeros(3), units={"x": 1.0}), TypeError, r"the unit of 'x' must be a string"),
])
def test_save_arrays_refuses_missing_or_wrong_units(tmp_path, kwargs, error, match):
    with pytest.raises(error, match=match):
        save_arrays(tmp_path, "s", **kwargs)
    assert not list(tmp_path.iterdir()), "nothing is written when the units are wrong"


def test_scenario_run_records_its_file_and_every_data_file_has_units(tmp_path):
    f = tmp_path / "demo_short.yaml"
    f.write_text(DEMO)
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    csv_path = tmp_path / "out" / "demo_short" / "demo_pi_observer.csv"
    header, comments = _comment_lines(csv_path)
    assert comments["scenario"] == "demo_short" and comments["scenario_file"] == str(f.resolve())
    units = next(csv.reader([comments["units"]]))
    assert len(units) == len(header.split(",")) and units[:3] == ["s", "m", "m/s"]
    assert comments["command"] == " ".join(shlex.quote(a) for a in sys.argv), "this process's command"
    assert comments["git_commit"] == "unknown" or len(comments["git_commit"].split("+")[0]) == 40


def test_provenance_has_every_key():
    info = provenance(extra="x")
    assert PROVENANCE_KEYS | {"extra"} == set(info) and all(isinstance(v, str) for v in info.values())


def test_simulation_progress_reports_simulated_time():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LinearSystem
    b = DiagramBuilder()
    sys_ = b.AddSystem(LinearSystem([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(), sys_.get_input_port())
    diagram = b.Build()
    diagram.set_name("progress_probe")
    calls = []
    with simulation_progress(lambda name, t, t_end: calls.append((name, t, t_end))):
        run_simulation(diagram, SimulatorSettings(duration=2.0))
    assert calls[0] == ("progress_probe", 0.0, 2.0) and calls[-1] == ("progress_probe", 2.0, 2.0)
    assert [c[1] for c in calls] == sorted(c[1] for c in calls), "simulated time only grows"
    before = len(calls)
    run_simulation(diagram, SimulatorSettings(duration=2.0))
    assert len(calls) == before, "outside the block nothing is reported"


def test_progress_bar_counts_simulated_time(capsys):
    bar = _SimulatedTimeBar(enabled=True)
    bar("loop", 0.0, 4.0)
    bar("loop", 1.5, 4.0)
    bar("loop", 4.0, 4.0)
    assert bar.bar.n == pytest.approx(4.0) and bar.bar.total == 4.0
    bar("other", 0.0, 2.0)
    assert bar.bar.desc.startswith("other") and bar.bar.n == 0.0, "a new run starts a new bar"
    bar.close()


def test_cli_run_without_a_terminal_prints_no_progress(tmp_path):
    f = tmp_path / "demo_short.yaml"
    f.write_text(DEMO)
    done = subprocess.run([sys.executable, "-m", "drake_pio.cli", "run", str(f), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=600,
                          stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    assert "PI-Observer q=1e+06" in done.stdout and "wall time" in done.stdout
    assert "sim-s" not in done.stderr and "\r" not in done.stderr, done.stderr


def test_hydraulic_case_data_file_has_units_for_every_column(tmp_path, monkeypatch):
    """The scenario's save_arrays wiring, without its 160 s of simulation: stand-in loop rows."""
    from drake_pio.scenarios import hydraulic
    from drake_pio.scenarios.base import load_scenario

    def fake_job(config, controller, gain):
        return {"controller": controller, "gain": gain, "input_energy": 0.1 * gain,
                "error_energy": 0.01 / gain, "final_error": 0.0, "min_pressure": 1e6,
                "case": config["case"]}
    # the family of loops runs through run_family: stand it in with the fake rows, in this process
    monkeypatch.setattr(hydraulic, "run_family", lambda job, cases, **kw: [fake_job(**c) for c in cases])
    _, config = load_scenario("hydraulic_case_1")
    result = hydraulic.run_hydraulic_case(config, tmp_path)
    csv_path = next(p for p in result.data if p.suffix == ".csv")
    header, comments = _comment_lines(csv_path)
    assert header == "controller,gain,input_energy,error_energy"
    assert next(csv.reader([comments["units"]]))[3] == "m^2 s"


def test_save_figure_draws_once_and_saves_what_tight_layout_saves(tmp_path):
    """One layout pass and one draw per figure, the same pixels as ``tight_layout`` + ``savefig``."""
    import matplotlib.pyplot as plt
    from PIL import Image
    from drake_pio.plotting import new_figure, save_figure

    def figure():
        fig, axes = new_figure(2, 1)
        for ax in axes[:, 0]:
            ax.plot(np.linspace(0, 1, 50), np.sin(np.linspace(0, 6, 50)), label="sin")
            ax.set_xlabel("t [s]")
            ax.set_ylabel("y [mm]")
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        return fig

    fig = figure()
    draws = []
    fig.canvas.mpl_connect("draw_event", lambda event: draws.append(event))
    ours = save_figure(fig, tmp_path, "ours")
    assert len(draws) == 1, "savefig draws a figure that still has a layout engine twice"
    reference = figure()
    reference.tight_layout()
    reference.savefig(tmp_path / "reference.png", dpi=110)
    plt.close(reference)
    np.testing.assert_array_equal(np.asarray(Image.open(ours)),
                                  np.asarray(Image.open(tmp_path / "reference.png")))
