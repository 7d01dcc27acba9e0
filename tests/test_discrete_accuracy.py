"""Accuracy of the discrete PI-Observer designs at high q, and the (4.10) diagnostic.

The accuracy table (docs/decisions/export.md): a mass on a spring (m = 1 kg, k = 1 N/m,
``x'' = -x + u + d``) under a constant load ``d = 0.5`` m/s², started at rest at x = 0 so that it
oscillates about x = 0.5 m; position measured; ``u = 0``.  Drake simulates the continuous plant
and, in one diagram, the (4.10) ZOH observer and the discrete Riccati observer at T = 1 ms and the
continuous observer.  Reported: max |d̂ - d| over 5 s ≤ t ≤ 10 s.
"""

import warnings

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LinearSystem, LogVectorOutput

import drake_pio as dp
from drake_pio.design.discrete import ZOH_SAMPLING_INDEX_LIMIT, ZOHAccuracyWarning

A = np.array([[0.0, 1.0], [-1.0, 0.0]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
N = np.array([[0.0], [1.0]])
LOAD, T = 0.5, 1e-3


def constant_load_errors(q: float) -> dict:
    """max |d̂ - d| over the last 5 s of 10 s for the three observers."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem(A, np.hstack([B, N]), C, np.zeros((1, 2))))
    src = b.AddNamedSystem("u_and_d", ConstantVectorSource([0.0, LOAD]))
    b.Connect(src.get_output_port(), plant.get_input_port())
    zero = b.AddNamedSystem("u", ConstantVectorSource([0.0]))
    observers = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ZOHAccuracyWarning)
        observers["zoh (4.10)"] = dp.make_pi_observer_from_q(A, B, C, N, q, time_period=T, name="zoh")
    observers["riccati"] = dp.make_pi_observer_from_q(A, B, C, N, q, time_period=T,
                                                      discrete_design="riccati", name="riccati")
    observers["continuous"] = dp.make_pi_observer_from_q(A, B, C, N, q, name="continuous")
    logs = {}
    for label, obs in observers.items():
        b.AddSystem(obs)
        b.Connect(plant.get_output_port(), obs.get_observed_system_output_input_port())
        b.Connect(zero.get_output_port(), obs.get_observed_system_input_input_port())
        logs[label] = LogVectorOutput(obs.get_estimated_disturbance_output_port(), b, T)
    sim = Simulator(b.Build())
    sim.get_mutable_integrator().set_target_accuracy(1e-12)
    sim.AdvanceTo(10.0)
    out = {}
    for label, log in logs.items():
        lg = log.FindLog(sim.get_context())
        late = lg.sample_times() >= 5.0
        out[label] = float(np.abs(lg.data()[0, late] - LOAD).max())
    return out


@pytest.fixture(scope="module")
def table():
    rows = {q: constant_load_errors(q) for q in (1e8, 1e12, 1e14)}
    print("\nd_hat error, mass on a spring, d = 0.5, T = 1 ms (max over 5-10 s):")
    print(f"{'q':>8} {'zoh (4.10)':>12} {'riccati':>12} {'continuous':>12} {'rho*T':>8}")
    for q, r in rows.items():
        idx = dp.discretize_observer(dp.extended_model(A, B, C, N),
                                     dp.pi_observer_gain(A, C, N, q).L, T).zoh_sampling_index
        print(f"{q:8.0e} {r['zoh (4.10)']:12.3g} {r['riccati']:12.3g} {r['continuous']:12.3g} "
              f"{idx:8.3g}")
    return rows


def test_zoh_error_grows_as_sqrt_q_while_riccati_and_continuous_stay_accurate(table):
    zoh = np.array([table[q]["zoh (4.10)"] for q in (1e8, 1e12, 1e14)])
    # (4.10): 0.08 % of the load at 1e8, then x100 per x1e4 in q and x10 per x100 (sqrt q)
    assert 3e-4 < zoh[0] < 6e-4
    np.testing.assert_allclose(zoh[1] / zoh[0], 100.0, rtol=0.1)
    np.testing.assert_allclose(zoh[2] / zoh[1], 10.0, rtol=0.1)
    for q in (1e8, 1e12, 1e14):
        assert table[q]["riccati"] < 1e-6 * LOAD, (q, table[q])
        assert table[q]["continuous"] < 1e-6 * LOAD, (q, table[q])


def test_diagnostic_is_quiet_at_low_q_and_fires_where_zoh_degrades(table):
    model = dp.extended_model(A, B, C, N)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZOHAccuracyWarning)
        low = dp.make_pi_observer_from_q(A, B, C, N, 1e8, time_period=T)      # no warning
        dp.make_pi_observer_from_q(A, B, C, N, 1e14, time_period=T, discrete_design="riccati")
        dp.make_pi_observer_from_q(A, B, C, N, 1e14)                          # continuous
    assert low.discrete.method == "zoh" and low.discrete.zoh_sampling_index < ZOH_SAMPLING_INDEX_LIMIT
    assert table[1e8]["zoh (4.10)"] < 1e-3 * LOAD
    for q in (1e12, 1e14):
        with pytest.warns(ZOHAccuracyWarning, match=r"rho\*T = 0\.[12]\d* > 0\.05"):
            obs = dp.PIObserver(A, B, C, N, dp.pi_observer_gain(A, C, N, q).L, time_period=T)
        assert not obs.discrete.zoh_accurate
        assert table[q]["zoh (4.10)"] > 1e-2 * LOAD
    disc = dp.discretize_observer(model, dp.pi_observer_gain(A, C, N, 1e12).L, T)
    F = model.A_e - dp.pi_observer_gain(A, C, N, 1e12).L @ model.C_e
    # every pole of the spring's observer is moved by L: rho is the fastest one
    assert disc.zoh_sampling_index == pytest.approx(np.abs(np.linalg.eigvals(F)).max() * T)


def test_diagnostic_ignores_stiff_plant_modes_the_correction_does_not_move():
    from drake_pio.systems.beam import beam_model
    beam = beam_model()
    model = dp.extended_model(beam.A, beam.B, beam.C, beam.N)
    T_beam = 1e-4
    index = {}
    for q in (1e6, 1e10, 1e16):
        L = dp.pi_observer_gain(beam.A, beam.C, beam.N, q).L
        F = model.A_e - L @ model.C_e
        # the FEM beam's stiffest mode (about 2e5 rad/s) is an observer pole at every q ...
        assert np.abs(np.linalg.eigvals(F)).max() * T_beam > 20
        index[q] = dp.discretize_observer(model, L, T_beam).zoh_sampling_index
    # ... but the index follows the poles the correction adds, which speed up with q
    assert index[1e6] < ZOH_SAMPLING_INDEX_LIMIT < index[1e10] < index[1e16] < 1.0


def test_discrete_design_options():
    q = 1e10
    ric = dp.PIObserver(A, B, C, N, dp.pi_observer_gain(A, C, N, q).L, time_period=T,
                        discrete_design="riccati", q=q)
    ref, _ = dp.discrete_pi_observer(A, B, C, N, q, T)
    np.testing.assert_allclose(ric.discrete.A_d, ref.A_d, rtol=0, atol=0)
    assert ric.discrete.method == "riccati" and ric.discrete.zoh_sampling_index is None
    zoh = dp.PIObserver(A, B, C, N, dp.pi_observer_gain(A, C, N, q).L, time_period=T,
                        discrete_design="zoh")
    assert zoh.discrete.method == "zoh"
    L = dp.pi_observer_gain(A, C, N, q).L
    with pytest.raises(ValueError, match="discrete_design='riccati' needs the design parameter q"):
        dp.PIObserver(A, B, C, N, L, time_period=T, discrete_design="riccati")
    with pytest.raises(ValueError, match=r"discrete_design must be 'zoh', 'riccati' or a "
                                         r"DiscreteObserver, got 'tustin'"):
        dp.PIObserver(A, B, C, N, L, time_period=T, discrete_design="tustin")


def test_designs_order_continuous_then_riccati_then_zoh_at_every_q(table):
    """At every q of the table: continuous < riccati < (4.10), the riccati design at least 1e4
    times closer to the load than (4.10) (measured: 2.6e8 / 5.8e8 / 2.1e10 times)."""
    for q, r in table.items():
        assert r["continuous"] < r["riccati"] < r["zoh (4.10)"], (q, r)
        assert r["riccati"] * 1e4 < r["zoh (4.10)"], (q, r)


# ---- the Advanced PI-Observer's gain lattice ------------------------------------------------

def _api(**kw):
    from drake_pio.systems.advanced_observer import AdvancedPIObserver
    return AdvancedPIObserver(A, B, C, N, mu=1.0, time_period=T, alpha=0.01, beta=100.0, **kw)


def test_api_lattice_zoh_warns_once_naming_the_worst_q_and_riccati_is_quiet():
    with pytest.warns(ZOHAccuracyWarning) as rec:
        zoh = _api(q_initial=1e8, q_range=(1e4, 1e14))
    assert len(rec) == 1, [str(w.message) for w in rec]
    msg = str(rec[0].message)
    # rho*T of the lattice 1e4 ... 1e14 (x100) grows as q^(1/6) here: 0.046 at 1e10, above
    # 0.05 at 1e12 and 1e14 (0.100, 0.215: the table's values), worst at 1e14
    index = [d.zoh_sampling_index for d in zoh.lattice_designs]
    assert index[3] < ZOH_SAMPLING_INDEX_LIMIT < index[4] < index[5]
    assert "at 2 of 6 lattice points (the lowest at q = 1e+12)" in msg, msg
    assert "worst rho*T = 0.215 at q = 1e+14" in msg, msg
    assert [d.method for d in zoh.lattice_designs] == ["zoh"] * 6
    with warnings.catch_warnings():
        warnings.simplefilter("error", ZOHAccuracyWarning)
        low = _api(q_initial=1e4, q_range=(1.0, 1e8))               # every rho*T <= 0.0215
        ric = _api(q_initial=1e8, q_range=(1e4, 1e14), discrete_design="riccati")
    assert max(d.zoh_sampling_index for d in low.lattice_designs) < ZOH_SAMPLING_INDEX_LIMIT
    assert [d.method for d in ric.lattice_designs] == ["riccati"] * 6
    for q, d in zip(ric.q_values, ric.lattice_designs):
        ref, _ = dp.discrete_pi_observer(A, B, C, N, q, T)
        np.testing.assert_allclose(d.L_d, ref.L_d, rtol=1e-7, atol=0)
        np.testing.assert_allclose(d.A_d, ref.A_d, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(d.B_d, ref.B_d)


def test_api_on_a_one_point_riccati_lattice_is_the_riccati_pi_observer():
    """With one lattice point the API-Observer is that member: its estimate equals the discrete
    PIObserver with discrete_design='riccati' at that q, sample by sample."""
    q = 1e12
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem(A, np.hstack([B, N]), C, np.zeros((1, 2))))
    src = b.AddNamedSystem("u_and_d", ConstantVectorSource([0.0, LOAD]))
    b.Connect(src.get_output_port(), plant.get_input_port())
    zero = b.AddNamedSystem("u", ConstantVectorSource([0.0]))
    api = b.AddSystem(_api(q_initial=q, q_range=(q, q), discrete_design="riccati"))
    pio = b.AddSystem(dp.make_pi_observer_from_q(A, B, C, N, q, time_period=T,
                                                 discrete_design="riccati"))
    logs = []
    for obs in (api, pio):
        b.Connect(plant.get_output_port(), obs.get_observed_system_output_input_port())
        b.Connect(zero.get_output_port(), obs.get_observed_system_input_input_port())
        logs.append(LogVectorOutput(obs.get_estimated_disturbance_output_port(), b, T))
    sim = Simulator(b.Build())
    sim.AdvanceTo(0.5)
    d_api, d_pio = (lg.FindLog(sim.get_context()).data()[0] for lg in logs)
    assert np.abs(d_pio[-100:] - LOAD).max() < 1e-6 * LOAD
    np.testing.assert_allclose(d_api, d_pio, rtol=1e-9, atol=1e-12)


def test_api_discrete_design_is_validated_with_the_other_parameters():
    with pytest.raises(ValueError, match=r"discrete_design must be one of \('zoh', 'riccati'\), "
                                         r"got 'tustin'"):
        _api(q_initial=1e8, discrete_design="tustin")
    from drake_pio.systems.advanced_observer import AdvancedPIObserver
    with pytest.raises(ValueError, match="discrete_design='riccati' applies to the discrete "
                                         "realisation only"):
        AdvancedPIObserver(A, B, C, N, mu=1.0, adaptation_period=1e-3, discrete_design="riccati")
    with pytest.raises(ValueError, match="'predicted_mse' supports discrete_design='zoh' only"):
        _api(q_initial=1e8, q_range=(1e4, 1e12), criterion="predicted_mse", bandwidth=10.0,
             power_member_q=1e8, discrete_design="riccati")


# ---- the virtual sensor and the demo ---------------------------------------------------------

def test_virtual_sensor_design_options():
    from drake_pio.systems.hydraulic.simplified import (VirtualSensorDesign, design_virtual_sensor,
                                                        simplified_cylinder_model)
    from drake_pio.systems.hydraulic.virtual_sensor import VirtualPositionSensor
    zoh = design_virtual_sensor()
    assert zoh.discrete.method == "zoh" and zoh.discrete.zoh_sampling_index > 100
    ric = design_virtual_sensor(design=VirtualSensorDesign(discrete_design="riccati"))
    d = ric.design
    A_, B_, C_, N_ = simplified_cylinder_model(ric.parameters)
    ref, _ = dp.discrete_pi_observer(A_, B_, C_, N_, d.q, d.period, V=[[d.f_design]],
                                     Q_x=np.diag(d.state_weights))
    assert ric.discrete.method == "riccati"
    np.testing.assert_array_equal(ric.discrete.A_d, ref.A_d)
    np.testing.assert_array_equal(ric.discrete.L_d, ref.L_d)
    np.testing.assert_array_equal(ric.gain.L, zoh.gain.L)    # the continuous gain is kept
    # the reset rules hold v_hat and f_hat at an end stop: A_d with those rows zeroed must stay
    # Schur-stable.  (4.10) is near-deadbeat; the riccati design is not, and diverges there
    # (diagrams/virtual_sensor.yaml with it: position error 2e120 mm after 24 s)
    from drake_pio.systems.hydraulic.virtual_sensor import ResetRules
    with pytest.raises(ValueError, match=r"unstable under the reset rules .* v_hat \(rule 2\) and "
                                         r"f_hat \(rule 3\) reset .* spectral radius 1\.2"):
        VirtualPositionSensor(ric)
    VirtualPositionSensor(zoh)
    sensor = VirtualPositionSensor(ric, rules=ResetRules.for_cylinder(enabled=False))
    assert sensor.observer.discrete is ric.discrete
    with pytest.raises(ValueError, match="discrete_design"):
        design_virtual_sensor(design=VirtualSensorDesign(discrete_design="tustin"))


def test_demo_discrete_design_option():
    from drake_pio.builders.demo import PIObserverDemo, make_demo_diagram
    built = make_demo_diagram(PIObserverDemo(time_period=T, discrete_design="riccati"))
    pio = built.parts["pi_observer"]
    assert pio.discrete.method == "riccati"
    ref, _ = dp.discrete_pi_observer(pio.model.A, pio.model.B, pio.model.C, pio.model.N, 1e8, T)
    np.testing.assert_array_equal(pio.discrete.A_d, ref.A_d)
    assert make_demo_diagram(PIObserverDemo(time_period=T)).parts["pi_observer"] \
        .discrete.method == "zoh"
    with pytest.raises(ValueError, match="discrete_design"):
        PIObserverDemo(time_period=T, discrete_design="tustin").validate()
