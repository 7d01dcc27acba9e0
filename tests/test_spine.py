"""The scenario spine and the CLI: typed YAML, clear loader errors, simulation faults, the demo run."""

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem

import drake_pio as dp
from drake_pio.cli import main
from drake_pio.scenarios.base import format_table, list_scenarios, load_scenario, save_arrays
from drake_pio.simulation import (SharedLogger, SimulatorSettings, add_gaussian_noise, add_logger,
                                  add_measurement_noise, log_arrays, run_simulation)

DEMO = """kind: pi_observer_demo
q: 1.0e+6
simulator:
  duration: 3.0
  seed: 4
"""


def test_load_typed_scenario(tmp_path):
    f = tmp_path / "demo.yaml"
    f.write_text(DEMO)
    kind, cfg = load_scenario(f)
    assert kind == "pi_observer_demo" and cfg.q == 1e6
    assert cfg.simulator.duration == 3.0 and cfg.simulator.seed == 4
    config = cfg.simulator.config
    assert isinstance(config, SimulatorConfig), "the simulator block holds Drake's SimulatorConfig"
    assert (config.integration_scheme, config.accuracy, config.max_step_size,
            config.use_error_control) == ("runge_kutta3", 1e-6, 1e-3, True), \
        "unspecified fields keep their defaults"


def test_simulator_config_block_uses_drakes_field_names(tmp_path):
    f = tmp_path / "demo.yaml"
    f.write_text(DEMO + "  config: {integration_scheme: radau3, max_step_size: 2.0e-3,\n"
                        "           use_error_control: false}\n")
    _, cfg = load_scenario(f)
    config = cfg.simulator.config
    assert (config.integration_scheme, config.max_step_size, config.use_error_control) == \
        ("radau3", 2e-3, False)
    assert config.accuracy == 1e-6, "a field the block leaves out keeps the scenario's default"
    assert cfg.simulator.seed == 4 and cfg.simulator.duration == 3.0


@pytest.mark.parametrize("text, match", [
    (DEMO + "qq: 3\n", r"demo.yaml: .*\['qq'\] were unknown"),
    (DEMO.replace("duration", "duraton"), r"demo.yaml: .*\['duraton'\] were unknown"),
    ("q: 1.0\n", r"demo.yaml: must be a mapping with a 'kind' field"),
    ("kind: no_such_scenario\n", r"demo.yaml: unknown kind 'no_such_scenario'"),
    (DEMO.replace("q: 1.0e+6", "q: [1, 2]"), r"demo.yaml: "),
    (DEMO + "  config: {integrator: radau3}\n", r"demo.yaml: .*\['integrator'\] were unknown"),
    (DEMO + "  integrator: radau3\n", r"demo.yaml: .*\['integrator'\] were unknown"),
    (DEMO + "  config: {max_step: 1.0e-3}\n", r"demo.yaml: .*\['max_step'\] were unknown"),
])
def test_loader_errors_name_the_file_and_key(tmp_path, text, match):
    f = tmp_path / "demo.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_scenario(f)


def test_missing_scenario_file():
    with pytest.raises(FileNotFoundError, match="scenario file nowhere.yaml not found"):
        load_scenario("nowhere.yaml")


def test_every_shipped_scenario_loads():
    rows = list_scenarios()
    assert rows, "diagrams/ holds scenarios"
    for path, kind, _ in rows:
        k, cfg = load_scenario(path)
        assert k == kind and cfg.kind == kind


def test_cli_run_demo_prints_metrics_and_writes_files(tmp_path, capsys):
    f = tmp_path / "demo.yaml"
    f.write_text(DEMO)
    assert main(["run", str(f), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "PI-Observer q=1e+06" in out and "Luenberger" in out
    assert (tmp_path / "out" / "demo" / "demo_pi_observer.png").is_file()
    data = np.load(tmp_path / "out" / "demo" / "demo_pi_observer.npz")
    late = data["t"] > 2.5
    # The PI-Observer sees the load; the Luenberger observer's state estimate is biased by it.
    e_pio = np.abs(data["x_pio"][late, 1] - data["x"][late, 1]).mean()
    e_lue = np.abs(data["x_lue"][late, 1] - data["x"][late, 1]).mean()
    assert e_pio < e_lue / 3, (e_pio, e_lue)


def test_cli_list_and_bad_file(capsys):
    assert main(["list"]) == 0
    assert "demo_pi_observer" in capsys.readouterr().out
    assert main(["run", "no_such_file.yaml"]) == 2
    assert "not found" in capsys.readouterr().err


def _nan_after_one_second():
    b = DiagramBuilder()
    from drake_pio.signals import add_piecewise_constant
    src = add_piecewise_constant(b, [0.0, 1.0], [[1.0, np.nan]], "bad_source")
    sys = b.AddNamedSystem("integrator_fed_nan", LinearSystem([[0.0]], [[1.0]], [[1.0]], [[0.0]],
                                                              time_period=0.01))
    b.Connect(src, sys.get_input_port())
    return b.Build()


def test_monitor_stops_on_non_finite_state():
    with pytest.raises(dp.NonFiniteError, match=r"at t = 1.0\d* s in integrator_fed_nan"):
        run_simulation(_nan_after_one_second(), SimulatorSettings(duration=2.0))


def test_monitor_enforces_wall_clock_budget():
    b = DiagramBuilder()
    sys = b.AddSystem(LinearSystem([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(), sys.get_input_port())
    with pytest.raises(TimeoutError, match="wall-clock budget of 1e-06 s exceeded"):
        run_simulation(b.Build(), SimulatorSettings(duration=1e4, wall_clock_limit=1e-6))


@pytest.mark.parametrize("field, value, match", [
    ("duration", -1.0, r"simulator.duration must be in \(0, inf\]"),
    ("seed", -1, r"simulator.seed must be a non-negative integer"),
    ("wall_clock_limit", 0.0, r"simulator.wall_clock_limit must be in \(0, inf\]"),
])
def test_bad_simulator_settings(field, value, match):
    with pytest.raises(ValueError, match=match):
        SimulatorSettings(**{field: value}).validate()


@pytest.mark.parametrize("field, value, match", [
    ("integration_scheme", "rk4", r"simulator.config.integration_scheme must be one of"),
    ("accuracy", 0.0, r"simulator.config.accuracy must be in \(0, inf\], got 0.0"),
    ("max_step_size", -1e-3, r"simulator.config.max_step_size must be in \(0, inf\]"),
    ("target_realtime_rate", -1.0, r"simulator.config.target_realtime_rate must be in \[0, inf\]"),
])
def test_bad_simulator_config(field, value, match):
    with pytest.raises(ValueError, match=match):
        SimulatorSettings(config=SimulatorConfig(**{field: value})).validate()
    with pytest.raises(ValueError, match=match):
        run_simulation(_nan_after_one_second(), SimulatorConfig(**{field: value}), duration=1.0)


def test_simulator_config_must_be_drakes():
    with pytest.raises(TypeError, match="simulator.config must be a pydrake SimulatorConfig, got dict"):
        SimulatorSettings(config={"integration_scheme": "radau3"}).validate()


def test_simulator_settings_pickle_and_compare_by_value():
    import pickle
    a = SimulatorSettings(duration=2.0, config=SimulatorConfig(integration_scheme="radau3",
                                                               max_step_size=1e-2))
    b = pickle.loads(pickle.dumps(a))
    assert b == a and b.config is not a.config, "pickled field by field: process pools take it"
    assert b.config.integration_scheme == "radau3" and b.config.max_step_size == 1e-2
    b.config.max_step_size = 1e-3
    assert b != a


def test_start_time_shifts_the_run():
    b = DiagramBuilder()
    sys = b.AddSystem(LinearSystem([[0.0]], [[1.0]], [[1.0]], [[0.0]]))
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(), sys.get_input_port())
    sim = run_simulation(b.Build(), SimulatorSettings(duration=0.5, config=SimulatorConfig(
        start_time=2.0, accuracy=1e-6, max_step_size=1e-2)))
    assert sim.get_context().get_time() == pytest.approx(2.5), "duration counts from start_time"
    np.testing.assert_allclose(sim.get_context().get_continuous_state_vector().CopyToVector(), [0.5])


def test_noise_is_seeded_and_reproducible():
    def once(seed):
        b = DiagramBuilder()
        src = b.AddSystem(ConstantVectorSource([0.0, 0.0]))
        noisy = add_measurement_noise(b, src.get_output_port(), [1.0, 2.0], 1e-2)
        log = add_logger(b, noisy, "noise", 1e-2)
        d = b.Build()
        sim = run_simulation(d, SimulatorSettings(duration=5.0, seed=seed))
        return log_arrays(log, sim.get_context())[1]
    a, b_, c = once(1), once(1), once(2)
    np.testing.assert_array_equal(a, b_)
    assert not np.allclose(a, c)
    np.testing.assert_allclose(a.std(axis=0), [1.0, 2.0], rtol=0.15)


def test_gaussian_noise_alone_is_the_noise_of_measurement_noise_on_zero():
    """The beam builder's h(t) of (2.44): the same samples as the noise added to a zero signal."""
    def once(alone):
        b = DiagramBuilder()
        if alone:
            h = add_gaussian_noise(b, [4.5e-3], 1e-3, name="h")
        else:
            zero = b.AddSystem(ConstantVectorSource([0.0]))
            h = add_measurement_noise(b, zero.get_output_port(), [4.5e-3], 1e-3, name="h")
        log = add_logger(b, h, "h", 1e-3)
        sim = run_simulation(b.Build(), SimulatorSettings(duration=0.1, seed=5))
        return log_arrays(log, sim.get_context())[1]
    np.testing.assert_array_equal(once(True), once(False))
    for bad in ([0.0], [-1e-3, 1e-3]):
        with pytest.raises(ValueError, match=r"h std must be >= 0 with one entry > 0, got \["):
            add_gaussian_noise(DiagramBuilder(), bad, 1e-3, name="h")


@pytest.mark.parametrize("period", [2e-2, 0.0], ids=["periodic", "every step"])
def test_shared_logger_logs_what_one_sink_per_port_logs(period):
    """One sink through a multiplexer: the same times and samples as a sink per port."""
    def once(shared):
        b = DiagramBuilder()
        src = b.AddSystem(ConstantVectorSource([0.0, 0.0, 0.0]))
        a = add_measurement_noise(b, src.get_output_port(), [1.0, 2.0, 3.0], 1e-2, name="a")
        c = b.AddSystem(LinearSystem([[-1.0]], [[1.0, 0.0, 0.0]], [[1.0]], [[0.0, 0.0, 0.0]]))
        b.Connect(a, c.get_input_port())
        if shared:
            log = SharedLogger(b, period)
            signals = {"a": log.add(a, "a"), "c": log.add(c.get_output_port(), "c")}
            log.finish()
        else:
            signals = {"a": add_logger(b, a, "a", period),
                       "c": add_logger(b, c.get_output_port(), "c", period)}
        sim = run_simulation(b.Build(), SimulatorSettings(duration=1.0, seed=3))
        return {k: log_arrays(v, sim.get_context()) for k, v in signals.items()}
    one, many = once(True), once(False)
    for k in ("a", "c"):
        np.testing.assert_array_equal(one[k][0], many[k][0])
        np.testing.assert_array_equal(one[k][1], many[k][1])
    if period:
        assert one["a"][1].shape == (51, 3) and one["c"][1].shape == (51, 1)
    else:
        assert one["a"][1].shape[0] > 100, "a sample after every step"


def test_shared_logger_misuse_is_a_clear_error():
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource([1.0]))
    log = SharedLogger(b, 0.1, name="logs")
    signal = log.add(src.get_output_port(), "x")
    with pytest.raises(RuntimeError, match="'logs': read before finish"):
        signal.FindLog(None)
    log.finish()
    with pytest.raises(RuntimeError, match=r"'logs': add\('y'\) after finish"):
        log.add(src.get_output_port(), "y")
    with pytest.raises(RuntimeError, match=r"finish\(\) called twice"):
        log.finish()
    with pytest.raises(RuntimeError, match="no port added"):
        SharedLogger(DiagramBuilder(), 0.1).finish()
    with pytest.raises(ValueError, match="publish_period"):
        SharedLogger(DiagramBuilder(), -0.1)


def test_save_arrays_and_table(tmp_path):
    paths = save_arrays(tmp_path, "x", t=np.arange(3.0), X=np.ones((3, 2)),
                        units={"t": "s", "X": ["m", "m/s"]})
    assert [p.suffix for p in paths] == [".npz", ".csv"]
    assert (tmp_path / "x.csv").read_text().splitlines()[0] == "t,X[0],X[1]"
    table = format_table([{"a": "row", "b": 1.23456}])
    assert "1.235" in table


def test_every_public_name_resolves():
    import drake_pio
    for name in drake_pio._LAZY:
        assert getattr(drake_pio, name) is not None, name
    assert "PIObserver" in dir(drake_pio)
    with pytest.raises(AttributeError, match="has no attribute 'NoSuchThing'"):
        drake_pio.NoSuchThing  # noqa: B018


def test_drake_pio_sweep_is_callable_as_the_spec_names_it():
    import drake_pio
    import drake_pio.sweep
    from faults import sleeps
    result = drake_pio.sweep(sleeps, [{"id": "a", "seconds": 0.0, "value": 3}], progress=False)
    assert [(r["id"], r["status"], r["value"]) for r in result.records] == [("a", "ok", 3)]


def test_riccati_identity_example_runs(capsys):
    import runpy
    from pathlib import Path
    runpy.run_path(str(Path(__file__).parents[1] / "examples" / "riccati_identity.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "10-mass chain, r = 2" in out and "counterexample" in out


def test_readme_own_plant_snippet_runs():
    """The README's "Your own plant" example: the nonlinear PI-Observer on Drake's pendulum
    recovers the unknown torque after a 1 rad swing (its own assert checks 1e-6 N·m)."""
    import re
    from pathlib import Path
    text = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"## Your own plant\n\n.*?```python\n(.*?)```", text, re.S).group(1)
    namespace = {}
    exec(code, namespace)  # noqa: S102 - the README's own example
    assert abs(namespace["d_hat"] - 0.3) < 1e-6


def test_readme_snippet_runs():
    import re
    from pathlib import Path
    text = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"## Using the blocks\n\n```python\n(.*?)```", text, re.S).group(1)
    namespace = {}
    exec(code, namespace)  # noqa: S102 - the README's own example
    assert namespace["obs"].get_estimated_disturbance_output_port().size() == 1


@pytest.mark.parametrize("shape", ["fastest", "butterworth", "real"])
def test_demo_builder_places_the_matched_luenberger_poles(shape):
    """make_demo_diagram: one verb, a BuiltDiagram; its Luenberger observer has the poles of the
    matched rule of its config's shape (default "fastest": the demo's published baseline)."""
    from drake_pio.builders.base import BuiltDiagram
    from drake_pio.builders.demo import PIObserverDemo, _plant_matrices, make_demo_diagram
    from drake_pio.design.placement import matched_luenberger_poles
    cfg = PIObserverDemo(luenberger_shape=shape)
    built = make_demo_diagram(cfg)
    assert isinstance(built, BuiltDiagram) and built.config is cfg
    assert set(built.loggers) == {"x", "d", "x_pio", "d_pio", "x_lue"}
    A, _, C, _ = _plant_matrices(cfg)
    L = built.parts["luenberger_observer"].L
    want = matched_luenberger_poles(built.gain, 2, shape=shape)
    # characteristic polynomials: the eigenvalues of a double pole are only sqrt(eps)-accurate
    np.testing.assert_allclose(np.poly(A - L @ C), np.poly(want).real, rtol=1e-12)
    if shape == "fastest":
        fastest = sorted(built.gain.observer_poles, key=abs)[-2:]
        np.testing.assert_allclose(np.sort_complex(want), np.sort_complex(fastest))
    with pytest.raises(ValueError, match="luenberger_shape must be one of"):
        make_demo_diagram(PIObserverDemo(luenberger_shape="slow"))


def family_pid_job(tag):
    """A family member that reports where it ran (module level: pickled by reference)."""
    import os
    from drake_pio.sweep.executors import in_sweep_worker
    return {"tag": tag, "pid": os.getpid(), "worker": in_sweep_worker()}


def family_nested_job(tag):
    """A family member that runs a family of its own (as a scenario inside a sweep does)."""
    import os
    from drake_pio.scenarios.base import run_family
    return {"pid": os.getpid(),
            "inner": run_family(family_pid_job, [{"tag": f"{tag}.0"}, {"tag": f"{tag}.1"}])}


def test_run_family_uses_a_pool_outside_and_runs_serially_inside_a_sweep_worker():
    import os
    from drake_pio.scenarios.base import run_family
    assert run_family(family_pid_job, []) == []
    one = run_family(family_pid_job, [{"tag": "a"}])
    assert one == [{"tag": "a", "pid": os.getpid(), "worker": False}], "one case: in this process"
    outer = run_family(family_nested_job, [{"tag": "a"}, {"tag": "b"}], workers=2)
    assert all(o["pid"] != os.getpid() for o in outer), "two cases: on the local pool"
    for o in outer:
        assert [i["tag"] for i in o["inner"]] in (["a.0", "a.1"], ["b.0", "b.1"])
        assert all(i["pid"] == o["pid"] and i["worker"] for i in o["inner"]), \
            "nested family: serial in the sweep worker, no pool per worker"
    with pytest.raises(RuntimeError, match=r"family: case \{'size': 1\} failed: TypeError"):
        run_family(family_pid_job, [{"size": 1}])


def test_a_command_runs_with_one_blas_thread_unless_the_user_set_one(monkeypatch):
    from threadpoolctl import threadpool_info
    from drake_pio.cli import _one_blas_thread
    from drake_pio.sweep.executors import BLAS_THREAD_VARS

    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    for var in BLAS_THREAD_VARS:
        monkeypatch.delenv(var, raising=False)
    before = blas_threads()
    with _one_blas_thread():
        assert blas_threads() == {1}
    assert blas_threads() == before, "the limit is restored after the command"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with _one_blas_thread():
        assert blas_threads() == before, "a count the user set is left alone"
