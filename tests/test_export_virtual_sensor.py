"""The exported virtual position sensor (thesis §4.2: (4.10) on (4.8)–(4.9), reset rules of
§4.2.2) against the Drake ``VirtualPositionSensor``.

Compiled with the system C compiler under ``-std=c99 -Wall -Wextra -Werror -pedantic`` and
driven sample by sample next to the Drake system's own periodic discrete update on the logged
signals of a hydraulic run (``diagrams/virtual_sensor.yaml``, both loops, 50 s: 10 002
samples with end-stop resets) and on random inputs.  Relative error: per component, max |C -
Drake| over the run divided by max |Drake|; the worst component is reported.
"""

import re

import numpy as np
import pytest

from drake_pio.export import describe, export_c, export_structured_text
from drake_pio.export.build import compile_export, drive_drake, find_compiler
from drake_pio.systems.hydraulic import ResetRules, VirtualPositionSensor

needs_cc = pytest.mark.skipif(find_compiler() is None,
                              reason="no C compiler (cc, gcc or clang) on the PATH and no $CC")


def _relative_error(Zc, Zd) -> float:
    Zc, Zd = np.atleast_2d(Zc.T).T, np.atleast_2d(Zd.T).T
    scale = np.abs(Zd).max(axis=0)
    return float((np.abs(Zc - Zd).max(axis=0) / np.where(scale > 0, scale, 1.0)).max())


def _compare(sensor, U, Y, tmp_path, label):
    Zd, qd, od = drive_drake(sensor, U, Y, outputs=True)
    errors = {}
    for real in ("double", "float"):
        c = compile_export(sensor, tmp_path / real, prefix="vs", real=real)
        Zc, qc, oc = c.run(U, Y, outputs=True)
        errors[real] = (_relative_error(Zc, Zd), _relative_error(oc["position"], od["position"]))
        np.testing.assert_array_equal(oc["rejected_samples"], od["rejected_samples"])
        if real == "double":
            np.testing.assert_array_equal(qc, sensor.observer.design.q)
    print(f"\n{label}: {len(Y)} samples, {int(od['rejected_samples'][-1])} rejected; C double: "
          f"estimate {errors['double'][0]:.3g}, position {errors['double'][1]:.3g}; float: "
          f"estimate {errors['float'][0]:.3g}, position {errors['float'][1]:.3g} (relative)")
    assert errors["double"][0] <= 1e-12 and errors["double"][1] <= 1e-12
    return errors, od


@pytest.fixture(scope="module")
def logged_run():
    """Both loops of the virtual-sensor scenario over 50 s (the reference pattern twice)."""
    from drake_pio.export.scenario import virtual_sensor_samples
    from drake_pio.scenarios.base import load_scenario
    from drake_pio.scenarios.virtual_sensor import simulate_virtual_sensor
    _, c = load_scenario("virtual_sensor")
    c.reference_times = c.reference_times + [24.0 + t for t in c.reference_times]
    c.reference_positions = c.reference_positions * 2
    c.simulator.duration = 50.0
    t, data, _ = simulate_virtual_sensor(c)
    parts = [virtual_sensor_samples(data[loop]) for loop in ("measured", "virtual")]
    return np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts])


@needs_cc
@pytest.mark.slow          # a 50 s closed-loop hydraulic simulation: ~4 min under load
def test_c_virtual_sensor_matches_drake_on_a_logged_hydraulic_run(logged_run, tmp_path):
    U, Y = logged_run
    assert len(Y) >= 10_000
    sensor = VirtualPositionSensor(name="virtual_sensor")
    errors, od = _compare(sensor, U, Y, tmp_path, "virtual sensor, logged hydraulic run")
    Zd, _, _ = drive_drake(sensor, U, Y, outputs=True)
    # the run drives the piston into both end stops: the reset rules act
    assert np.count_nonzero(od["position"] == sensor.rules.far_position) > 10
    assert np.count_nonzero(od["position"][1:] == sensor.rules.near_position) > 10
    assert np.count_nonzero(Zd[:, 3] == sensor.rules.force_value) > 100
    assert errors["float"][1] <= 1e-3        # measured and printed above


@needs_cc
@pytest.mark.parametrize("rules", ["printed", "persistence 3 + clamp", "disabled"])
def test_c_virtual_sensor_matches_drake_on_random_inputs(rules, tmp_path):
    options = {"printed": {}, "persistence 3 + clamp": dict(persistence_samples=3, clamp_position=True),
               "disabled": dict(enabled=False)}[rules]
    sensor = VirtualPositionSensor(rules=ResetRules.for_cylinder(**options), initial_position=0.2,
                                   initial_force=-300.0, name="virtual_sensor")
    rng = np.random.default_rng(7)
    n = 10_000
    Y = 8e6 * rng.random((n, 2))
    U = np.column_stack([2e-4 * rng.normal(size=(n, 2)), rng.normal(size=n)])
    Y[rng.random(n) < 0.01, 0] = np.nan          # rejected pressures: prediction only
    U[rng.random(n) < 0.005, 2] = np.inf         # non-finite command: the estimate is held
    errors, od = _compare(sensor, U, Y, tmp_path, f"virtual sensor, random inputs, rules {rules}")
    assert od["rejected_samples"][-1] > 100


def test_virtual_sensor_interface_and_initial_state():
    sensor = VirtualPositionSensor(initial_position=0.2, initial_force=-300.0, name="vs")
    prog = describe(sensor)
    assert (prog.nu, prog.ny, prog.n, prog.r) == (3, 2, 3, 1)
    h = export_c(sensor, "vs")["vs.h"]
    for decl in ("#define VS_NU 3", "#define VS_NY 2", "#define VS_NZ 4",
                 "double vs_position(const vs_state *s);",
                 "double vs_rejected_samples(const vs_state *s);"):
        assert decl in h
    st = export_structured_text(sensor, "VIRTUAL_SENSOR")
    assert re.search(r"^\s+position : LREAL;", st, re.M)
    assert "pos : LREAL := 2.0000000000000001E-01;" in st


# ------------------------------------------------------------------- Structured Text
def test_virtual_sensor_structured_text_parses_and_carries_the_c_constants():
    pytest.importorskip("blark", reason="blark (an IEC 61131-3 parser) is in the test extra")
    from test_export import assert_structured_text_parses_with_the_c_constants
    st = assert_structured_text_parses_with_the_c_constants(VirtualPositionSensor(name="vs"),
                                                            "VIRTUAL_SENSOR")
    assert "IF ((p_ok <> 0) AND (qu_ok <> 0)) THEN" in st


@needs_cc
def test_export_virtual_sensor_example_replays_a_logged_run(tmp_path):
    import runpy
    from pathlib import Path
    ns = runpy.run_path(str(Path(__file__).parents[1] / "examples" / "export_virtual_sensor.py"))
    diff = ns["main"](["--out", str(tmp_path), "--duration", "3"])
    assert diff <= 1e-12
    assert (tmp_path / "export_virtual_sensor.png").is_file()
    data = np.load(tmp_path / "export_virtual_sensor.npz")
    assert len(data["t"]) == 301 and np.abs(data["position_c"] - data["x_measured"]).max() < 0.01
