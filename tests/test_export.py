"""The exported C and Structured Text against the Drake systems they come from.

The generated C is compiled with the system compiler under ``-std=c99 -Wall -Wextra -Werror
-pedantic`` and driven sample by sample (ctypes) next to the Drake system's own periodic
discrete update, over 10 000 samples of random inputs (with rejected NaN measurements where
the policy handles them).  Relative error: per estimate component, max |C - Drake| over the
run divided by max |Drake|; the worst component is reported.
"""

import re
import subprocess
import warnings

import numpy as np
import pytest

import drake_pio as dp
from drake_pio.design.discrete import ZOHAccuracyWarning
from drake_pio.export import describe, export_c, export_structured_text
from drake_pio.export.build import STRICT_FLAGS, compile_observer, drive_drake, find_compiler

needs_cc = pytest.mark.skipif(find_compiler() is None,
                              reason="no C compiler (cc, gcc or clang) on the PATH and no $CC")

SAMPLES = 10_000
T = 1e-3
A = np.array([[0.0, 1.0], [-1.0, 0.0]])      # mass on a spring, y = position, d on the velocity
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
N = np.array([[0.0], [1.0]])


def _inputs(nu, ny, seed, nan_fraction=0.0, structured=False):
    rng = np.random.default_rng(seed)
    U = rng.normal(size=(SAMPLES, nu))
    if structured:          # a load that switches on and off: makes the API's q move
        t = np.arange(SAMPLES) * T
        Y = (np.sin(3 * t) + (t % 2 > 1) * 0.5 * t)[:, None] + 1e-3 * rng.normal(size=(SAMPLES, ny))
    else:
        Y = rng.normal(size=(SAMPLES, ny))
    if nan_fraction:
        Y[rng.random(SAMPLES) < nan_fraction, 0] = np.nan
    return U, Y


def _relative_error(Zc, Zd) -> float:
    scale = np.abs(Zd).max(axis=0)
    return float((np.abs(Zc - Zd).max(axis=0) / np.where(scale > 0, scale, 1.0)).max())


def _compiled(observer, tmp_path, prefix="pio", real="double"):
    prog = describe(observer)
    return compile_observer(export_c(observer, prefix, real=real), tmp_path / f"{prefix}_{real}",
                            prefix=prefix, real=real, nu=prog.nu, ny=prog.ny, nz=prog.nz)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZOHAccuracyWarning)
        return fn(*args, **kwargs)


PIO_CASES = {
    "zoh q=1e8 hold": dict(q=1e8, policy="hold", design="zoh", nan=0.01),
    "zoh q=1e14 hold": dict(q=1e14, policy="hold", design="zoh", nan=0.01),
    "riccati q=1e12 hold": dict(q=1e12, policy="hold", design="riccati", nan=0.01),
    "zoh q=1e10 trust": dict(q=1e10, policy="trust", design="zoh", nan=0.0),
}


@needs_cc
@pytest.mark.parametrize("label", list(PIO_CASES))
def test_c_pi_observer_matches_drake(label, tmp_path):
    case = PIO_CASES[label]
    obs = _quiet(dp.make_pi_observer_from_q, A, B, C, N, case["q"], time_period=T,
                 measurement_policy=case["policy"], discrete_design=case["design"])
    U, Y = _inputs(1, 1, seed=1, nan_fraction=case["nan"])
    Zd, _ = drive_drake(obs, U, Y)
    assert np.isfinite(Zd).all()
    errors = {}
    for real in ("double", "float"):
        c = _compiled(obs, tmp_path, real=real)
        Zc, qc = c.run(U, Y)
        errors[real] = _relative_error(Zc, Zd)
        q_stored = float(np.float32(case["q"])) if real == "float" else case["q"]
        assert np.all(qc == q_stored), "pio_design_parameter is the observer's q (in pio_real)"
    print(f"\n{label}: {SAMPLES} samples, max relative error C double {errors['double']:.3g}, "
          f"float {errors['float']:.3g}")
    assert errors["double"] <= 1e-12
    assert errors["float"] <= 1e-3      # measured: about 1e-6 .. 1e-4 (printed above)


@needs_cc
def test_trust_policy_propagates_a_non_finite_measurement_like_drake(tmp_path):
    obs = dp.make_pi_observer_from_q(A, B, C, N, 1e8, time_period=T, measurement_policy="trust")
    U, Y = _inputs(1, 1, seed=2)
    Y[5] = np.nan
    Zd, _ = drive_drake(obs, U[:10], Y[:10])
    Zc, _ = _compiled(obs, tmp_path).run(U[:10], Y[:10])
    assert np.isfinite(Zc[:5]).all() and np.isnan(Zc[5:]).all() and np.isnan(Zd[5:]).all()


@needs_cc
def test_c_without_known_input_compiles_and_matches(tmp_path):
    # B = None: PIO_NU = 0, the u parameter is a pointer that is never read
    obs = dp.make_pi_observer_from_q(A, None, C, N, 1e8, time_period=T,
                                     initial_estimate=[0.1, -0.2, 0.3])
    files = export_c(obs)
    assert "#define PIO_NU 0" in files["pio.h"] and "u[PIO_NU]" not in files["pio.h"]
    U, Y = _inputs(0, 1, seed=3, nan_fraction=0.01)
    c = _compiled(obs, tmp_path)
    np.testing.assert_array_equal(c.estimate(), [0.1, -0.2, 0.3])
    Zc, _ = c.run(U, Y)
    Zd, _ = drive_drake(obs, U, Y)
    assert _relative_error(Zc, Zd) <= 1e-12


def _drake_ulp_sensitivity(observer, U, Y, Zd):
    """Relative change of Drake's own estimate when every finite y moves by one ulp: how far
    two correct implementations of the same arithmetic may drift apart on this run."""
    Zp, _ = drive_drake(observer, U, np.nextafter(Y, np.inf))
    return _relative_error(Zp, Zd)


API_CASES = {   # criterion, M, mu, q_max, options
    "thesis M=1": ("thesis", 1, 1e9, 1e16, {}),
    "thesis M=3": ("thesis", 3, 1e6, 1e16, {}),
    "thesis M=3 mu=1e12": ("thesis", 3, 1e12, 1e16, {}),
    "thesis M=3 riccati": ("thesis", 3, 1e6, 1e16, dict(discrete_design="riccati")),
    "log M=1": ("log", 1, 1e6, 1e12, {}),
    "log M=3": ("log", 3, 1e6, 1e12, {}),
    "innovation h=T": ("innovation", 1, 1e6, 1e12, dict(log_weight=0.1)),
    "innovation h=3T": ("innovation", 3, 1e6, 1e12, dict(log_weight=0.1)),
}


@needs_cc
@pytest.mark.parametrize("label", list(API_CASES))
def test_c_advanced_observer_matches_drake_with_identical_q(label, tmp_path):
    criterion, M, mu, q_max, options = API_CASES[label]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZOHAccuracyWarning)      # (4.10) at high q, as in the thesis
        api = dp.AdvancedPIObserver(A, B, C, N, mu=mu, time_period=T, adaptation_period=M * T,
                                    q_range=(1.0, q_max), initial_estimate=[0.0, 0.1, 0.0],
                                    criterion=criterion, **options)
    U, Y = _inputs(1, 1, seed=4, nan_fraction=0.01, structured=True)
    Zd, qd = drive_drake(api, U, Y)
    c = _compiled(api, tmp_path, prefix="api")
    Zc, qc = c.run(U, Y)
    changes = int(np.count_nonzero(np.diff(qd)))
    err = _relative_error(Zc, Zd)
    cf = _compiled(api, tmp_path, prefix="api", real="float")
    Zf, qf = cf.run(U, Y)
    print(f"\nAPI {label}: {SAMPLES} samples, {changes} q changes over "
          f"{len(np.unique(qd))} lattice points; C double: relative error {err:.3g}, q identical "
          f"{np.array_equal(qc, qd)}; float: relative error {_relative_error(Zf, Zd):.3g}, "
          f"q equal on {np.mean(qf == qd):.1%} of the samples")
    assert changes > 100, "the test must exercise the selection rule and its redo loop"
    np.testing.assert_array_equal(qc, qd)
    assert err <= 1e-12


@needs_cc
def test_c_log_criterion_over_the_whole_q_range_drifts_no_more_than_drake_itself(tmp_path):
    # q jumps between 1 and 1e16 (gains ~1e8): a one-ulp change of y moves Drake's own
    # estimate by ~1e-5 relative, so no other implementation can meet 1e-12 here; the C
    # keeps the q sequence and stays within Drake's own sensitivity (docs/decisions/export.md)
    api = dp.AdvancedPIObserver(A, B, C, N, mu=1e6, time_period=T, q_range=(1.0, 1e16),
                                initial_estimate=[0.0, 0.1, 0.0], criterion="log")
    U, Y = _inputs(1, 1, seed=4, nan_fraction=0.01, structured=True)
    Zd, qd = drive_drake(api, U, Y)
    Zc, qc = _compiled(api, tmp_path, prefix="api").run(U, Y)
    err, ulp = _relative_error(Zc, Zd), _drake_ulp_sensitivity(api, U, Y, Zd)
    print(f"\nlog criterion, q in [1, 1e16]: C vs Drake {err:.3g}; Drake vs Drake with y + 1 ulp "
          f"{ulp:.3g}")
    np.testing.assert_array_equal(qc, qd)
    assert ulp > 1e-9 and err <= ulp


@needs_cc
@pytest.mark.parametrize("window", [51, 50])
def test_c_predicted_mse_criterion_matches_drake_with_identical_q(window, tmp_path):
    # odd and even windows: the median is one middle value or the mean of two
    api = dp.AdvancedPIObserver(A, B, C, N, time_period=T, criterion="predicted_mse",
                                q_initial=1e4, alpha=10 ** -0.5, beta=10 ** 0.5,
                                q_range=(1e4, 1e12), bandwidth=10.0, noise_member_q=1e12,
                                power_member_q=1e8, noise_window=window,
                                initial_estimate=[0.0, 0.1, 0.0])
    rng = np.random.default_rng(5)
    U, Y = _inputs(1, 1, seed=6, nan_fraction=0.01, structured=True)
    Y += 1e-2 * rng.normal(size=Y.shape)
    Zd, qd = drive_drake(api, U, Y)
    Zc, qc = _compiled(api, tmp_path, prefix="pmse").run(U, Y)
    Zf, qf = _compiled(api, tmp_path, prefix="pmse", real="float").run(U, Y)
    err, changes = _relative_error(Zc, Zd), int(np.count_nonzero(np.diff(qd)))
    print(f"\npredicted_mse W={window}: {SAMPLES} samples, {changes} q changes over "
          f"{len(np.unique(qd))} members; C double: relative error {err:.3g}; float: "
          f"{_relative_error(Zf, Zd):.3g}, q equal on {np.mean(qf == qd):.1%} of the samples")
    assert changes > 100 and len(np.unique(qd)) > 3
    np.testing.assert_array_equal(qc, qd)
    assert err <= 1e-12


def test_export_rejects_what_it_cannot_export():
    cont = dp.make_pi_observer_from_q(A, B, C, N, 1e8)
    with pytest.raises(ValueError, match=r"only a discrete observer can be exported \(time_period > 0\)"):
        export_c(cont)
    with pytest.raises(TypeError, match="export needs a discrete PIObserver, AdvancedPIObserver "
                                        "or VirtualPositionSensor, got ndarray"):
        export_c(np.eye(2))
    disc = dp.make_pi_observer_from_q(A, B, C, N, 1e8, time_period=T)
    with pytest.raises(ValueError, match="prefix must be a C identifier"):
        export_c(disc, "9lives")
    with pytest.raises(ValueError, match=r"real must be one of \('double', 'float'\), got 'half'"):
        export_c(disc, real="half")
    with pytest.raises(ValueError, match="name must be an IEC 61131-3 identifier"):
        export_structured_text(disc, "two__underscores")
    own = dp.AdvancedPIObserver(A, B, C, N, mu=1.0, time_period=T, reseed="own")
    with pytest.raises(ValueError, match="export supports reseed='accepted' .*, got reseed='own'"):
        export_c(own)
    wide = dp.AdvancedPIObserver(A, B, C, N, time_period=T, criterion="predicted_mse",
                                 q_initial=1e4, q_range=(1e4, 1e12), bandwidth=10.0,
                                 noise_member_q=1e12, power_member_q=1e8, noise_window=5000)
    with pytest.raises(ValueError, match="noise_window of at most 4096 samples .*, got 5000"):
        export_c(wide)
    api_c = dp.AdvancedPIObserver(A, B, C, N, mu=1.0, adaptation_period=T)
    with pytest.raises(ValueError, match="only a discrete Advanced PI-Observer can be exported"):
        export_structured_text(api_c)


# ------------------------------------------------------------------- Structured Text
def _st_constants(tree) -> dict:
    """Name -> values of every VAR CONSTANT of the parsed function block."""
    out = {}
    for block in tree.items[0].declarations:
        if "CONSTANT" not in str(getattr(block, "attrs", "") or ""):
            continue
        for decl in block.items:
            name = str(decl.variables[0].variable.name)
            text = str(decl.init).split(":=", 1)[1]
            out[name] = np.array([float(x) for x in re.findall(r"-?\d\.\d+E[+-]\d+", text)])
    return out


def _c_constants(source: str, prefix: str) -> dict:
    out = {}
    for m in re.finditer(rf"static const \w+ {prefix}_(\w+)(?:\[\d+\])* = (.*?);", source, re.S):
        out[m.group(1)] = np.array([float(x) for x in re.findall(r"-?\d\.\d+E[+-]\d+", m.group(2))])
    return out


def assert_structured_text_parses_with_the_c_constants(observer, block: str) -> str:
    """blark parses the block of ``observer``; its VAR CONSTANT tables equal the C's and the
    description's, bit for bit.  Returns the Structured Text."""
    from blark import parse_source_code
    st = export_structured_text(observer, block)
    result = parse_source_code(st)
    assert result.exception is None, result.exception
    tree = result.transform()
    assert str(tree.items[0].name) == block
    st_consts = _st_constants(tree)
    c_consts = _c_constants(export_c(observer)["pio.c"], "pio")
    prog = describe(observer)
    assert set(st_consts) == set(c_consts) == set(prog.constants())
    for name, table in prog.constants().items():
        np.testing.assert_array_equal(st_consts[name], table.reshape(-1), err_msg=name)
        np.testing.assert_array_equal(c_consts[name], table.reshape(-1), err_msg=name)
    return st


@pytest.fixture(scope="module")
def blark():
    try:
        import blark
    except ImportError:
        pytest.skip("blark (an IEC 61131-3 parser; pip install blark, in the test extra) is not installed")
    return blark


@pytest.mark.parametrize("kind", ["pio", "api", "pmse"])
def test_structured_text_parses_and_carries_the_c_constants(kind, blark):
    from blark import parse_source_code
    if kind == "pio":
        obs = dp.make_pi_observer_from_q(A, B, C, N, 1e8, time_period=T)
    elif kind == "pmse":
        # the free-running bank with the running median (WHILE loops, SQRT, EXPT) on 3 members
        obs = dp.AdvancedPIObserver(A, B, C, N, time_period=T, criterion="predicted_mse",
                                    q_initial=1e4, alpha=10 ** -0.5, beta=10 ** 0.5,
                                    q_range=(1e4, 1e5), bandwidth=10.0, noise_member_q=1e5,
                                    power_member_q=1e4, noise_window=5)
    else:
        # a 3-point lattice: the program is the same for any lattice, and lark's Earley parser
        # takes ~13 s on it but minutes on the 13-point one (measured)
        obs = dp.AdvancedPIObserver(A, B, C, N, mu=1e6, time_period=T, adaptation_period=3 * T,
                                    q_range=(1.0, 1e2))
    st = assert_structured_text_parses_with_the_c_constants(obs, "PIO_" + kind.upper())
    # a broken block is rejected: the check can fail (shown on the small block: on the API's,
    # lark's Earley error recovery explores for many minutes before it gives up)
    if kind == "pio":
        assert parse_source_code(st.replace("END_FOR;", "END_FRO;", 1)).exception is not None


def test_structured_text_without_known_input_has_no_u():
    obs = dp.make_pi_observer_from_q(A, None, C, N, 1e8, time_period=T)
    st = export_structured_text(obs)
    assert re.search(r"^\s+u :", st, re.M) is None and re.search(r"^\s+y : ARRAY\[0\.\.0\] OF LREAL", st, re.M)
    assert "x_hat : ARRAY[0..1] OF LREAL" in st and "d_hat : ARRAY[0..0] OF LREAL" in st


# ------------------------------------------------------------------- command line
@needs_cc
def test_cli_export_writes_c_and_st_for_a_scenario_observer(tmp_path):
    from drake_pio.cli import main
    assert main(["export", "demo_pi_observer_discrete", "--list"]) == 0
    for lang, files in (("c", {"pi_observer.h", "pi_observer.c"}), ("st", {"pi_observer.st"})):
        out = tmp_path / lang
        assert main(["export", "demo_pi_observer_discrete", "--observer", "pi_observer",
                     "--lang", lang, "--out", str(out)]) == 0
        assert {p.name for p in out.iterdir()} == files
    res = subprocess.run([find_compiler(), *STRICT_FLAGS, "-c",
                          str(tmp_path / "c" / "pi_observer.c"), "-o", str(tmp_path / "o.o")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert main(["export", "demo_pi_observer_discrete", "--observer", "nope", "--lang", "c",
                 "--out", str(tmp_path)]) == 2
    # the continuous demo has nothing to export
    assert main(["export", "demo_pi_observer", "--observer", "pi_observer", "--lang", "c",
                 "--out", str(tmp_path)]) == 2


@needs_cc
def test_export_example_replays_a_logged_run(tmp_path):
    import runpy
    from pathlib import Path
    ns = runpy.run_path(str(Path(__file__).parents[1] / "examples" / "export_pi_observer.py"))
    diff = ns["main"](["--out", str(tmp_path), "--duration", "2"])
    assert diff <= 1e-12
    assert (tmp_path / "export_pi_observer.png").is_file()


@needs_cc
def test_cli_exports_the_virtual_sensor_and_an_api_of_each_criterion(tmp_path, capsys):
    from drake_pio.cli import main
    assert main(["export", "virtual_sensor", "--list"]) == 0
    assert "virtual_virtual_sensor" in capsys.readouterr().out.split()
    for lang, files in (("c", {"virtual_virtual_sensor.h", "virtual_virtual_sensor.c"}),
                        ("st", {"virtual_virtual_sensor.st"})):
        out = tmp_path / f"vs_{lang}"
        assert main(["export", "virtual_sensor", "--observer", "virtual_virtual_sensor",
                     "--lang", lang, "--out", str(out)]) == 0
        assert {p.name for p in out.iterdir()} == files
    st = (tmp_path / "vs_st" / "virtual_virtual_sensor.st").read_text()
    assert "FUNCTION_BLOCK VIRTUAL_VIRTUAL_SENSOR" in st and "position : LREAL;" in st
    # the noisy beam (discrete) has an Advanced PI-Observer of every criterion
    labels = {"API_thesis": "thesis", "API_log": "log", "API_innovation_1e10-1e16": "innovation",
              "API_predicted-MSE": "predicted_mse"}
    out = tmp_path / "api"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZOHAccuracyWarning)     # the beam's fixed-q observers
        argv = ["export", "beam_noisy_discrete", "--lang", "c", "--out", str(out)]
        for label in labels:
            argv += ["--observer", label]
        assert main(argv) == 0
    for path in [tmp_path / "vs_c" / "virtual_virtual_sensor.c", *sorted(out.glob("*.c"))]:
        res = subprocess.run([find_compiler(), *STRICT_FLAGS, "-c", str(path),
                              "-o", str(tmp_path / "o.o")], capture_output=True, text=True)
        assert res.returncode == 0, f"{path.name}: {res.stderr}"
    for label, criterion in labels.items():
        ident = re.sub(r"[^A-Za-z0-9]", "_", label)
        assert f"criterion '{criterion}'" in (out / f"{ident}.h").read_text()
