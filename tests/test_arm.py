"""Flexible-joint arm (§3.4.1): plant, automatic derivation vs the thesis's closed forms, and
the EFL-PIO / EFL-Lue closed loops."""


import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.primitives import Linearize

from drake_pio.builders.arm import arm_observer_model
from drake_pio.design import check_pi_observability
from drake_pio.efl import exact_feedback_linearization, exact_feedback_linearization_from_system
from drake_pio.scenarios.arm import (ArmEflScenario, case_metrics, disturbed_equilibrium,
                                    linearized_spectrum, simulate_case)
from drake_pio.simulation import SimulatorSettings
from drake_pio.systems.flexible_joint_arm import (FlexibleJointArm, FlexibleJointArmParameters,
                                                  arm_derivatives, arm_symbolic,
                                                  disturbance_gain, inverse_transformation,
                                                  lumped_disturbance, thesis_decoupling,
                                                  thesis_drift, thesis_transformation)

P = FlexibleJointArmParameters()


def random_states(count=100, seed=0):
    return np.random.default_rng(seed).uniform([-np.pi, -5, -np.pi, -5], [np.pi, 5, np.pi, 5],
                                               size=(count, 4))


def test_plant_ports_and_dynamics_against_numpy():
    arm = FlexibleJointArm(P)
    assert [arm.get_input_port(i).get_name() for i in range(2)] == ["control", "external_torque"]
    assert [arm.get_output_port(i).get_name() for i in range(2)] == ["state", "measured_output"]
    ctx = arm.CreateDefaultContext()
    x = np.array([0.4, -1.0, 0.1, 2.0])
    ctx.SetContinuousState(x)
    arm.get_control_input_port().FixValue(ctx, [0.01])
    arm.get_external_torque_input_port().FixValue(ctx, [3e-3])
    I, J, k, MgL = 1.35e-4, 2.16e-3, 7.47, 0.2 * 9.81 * 0.02
    expected = [x[1], (-MgL * np.sin(x[0]) - k * (x[0] - x[2]) + 3e-3) / I, x[3],
                (k * (x[0] - x[2]) + 0.01) / J]        # corrected rotor sign (docs/decisions/thesis.md §6)
    np.testing.assert_allclose(arm.EvalTimeDerivatives(ctx).CopyToVector(), expected, rtol=1e-14)
    np.testing.assert_allclose(arm.get_measured_output_port().Eval(ctx), [0.4, 0.1])
    lin = Linearize(arm, ctx, input_port_index=arm.get_control_input_port().get_index(),
                    output_port_index=arm.get_state_output_port().get_index(),
                    equilibrium_check_tolerance=1e9)
    assert lin.B()[3, 0] == pytest.approx(1 / J), "scalar conversion (AutoDiffXd) works"


def test_automatic_derivation_equals_thesis_closed_forms():
    """a(x), k/(IJ) and T(x) of §3.4.1 at 100 random states, to 1e-9 relative."""
    efl = exact_feedback_linearization(*arm_symbolic(P))
    assert efl.relative_degrees == (4,)
    assert efl.internal_dimension == 0, "input-state linearizable"
    c = efl.compile()
    for x in random_states():
        G, b = c.decoupling_and_drift(x)
        assert G[0, 0] == pytest.approx(thesis_decoupling(P), rel=1e-9)
        assert b[0] == pytest.approx(thesis_drift(P, x), rel=1e-9)
        np.testing.assert_allclose(c.coordinates(x), thesis_transformation(P, x), rtol=1e-9,
                                   atol=1e-9 * np.abs(thesis_transformation(P, x)).max())
        np.testing.assert_allclose(inverse_transformation(P, thesis_transformation(P, x)), x,
                                   rtol=1e-9, atol=1e-12)


def test_derivation_from_the_drake_plant_matches():
    efl = exact_feedback_linearization_from_system(FlexibleJointArm(P), [0], input_port=0)
    c = efl.compile()
    for x in random_states(20, seed=4):
        G, b = c.decoupling_and_drift(x)
        assert G[0, 0] == pytest.approx(P.stiffness / (P.link_inertia * P.rotor_inertia), rel=1e-9)
        assert b[0] == pytest.approx(thesis_drift(P, x), rel=1e-9)


def test_printed_rotor_sign_breaks_the_closed_form():
    """With the thesis's printed x4' = -(k/J)(x1-x3) + u/J the printed a(x) does not hold."""
    from pydrake.symbolic import Expression, MakeVectorContinuousVariable, sin
    x = MakeVectorContinuousVariable(4, "x")
    a, b = P.MgL / P.link_inertia, P.stiffness / P.link_inertia
    f = [Expression(x[1]), -a * sin(x[0]) - b * (x[0] - x[2]), Expression(x[3]),
         -P.stiffness / P.rotor_inertia * (x[0] - x[2])]
    efl = exact_feedback_linearization(f, [0, 0, 0, 1 / P.rotor_inertia], [x[0]], x)
    xs = random_states(10, seed=9)
    errs = [abs(efl.compile().decoupling_and_drift(xv)[1][0] - thesis_drift(P, xv))
            / abs(thesis_drift(P, xv)) for xv in xs]
    assert max(errs) > 1e-3


def test_lumped_disturbance_is_the_thesis_formula():
    truth = P.with_link_inertia_factor(0.75)
    X = random_states(50, seed=2)
    d = lumped_disturbance(P, truth, X, 3e-3)
    ref = [-(1 / 3) * (P.MgL / P.link_inertia * np.sin(x[0])
                       + P.stiffness / P.link_inertia * (x[0] - x[2])) + 3e-3 / truth.link_inertia
           for x in X]
    np.testing.assert_allclose(d, ref, rtol=1e-9)


def test_disturbance_gain_gives_v_tilde():
    """z4' of the true (disturbed) arm = v - c(x) d with v = (k/(IJ)) u + a(x)."""
    truth = P.with_link_inertia_factor(0.75)
    for x in random_states(20, seed=5):
        u, m_ex = 0.01, 3e-3
        xdot = arm_derivatives(truth, x, u, m_ex)
        a, b = P.MgL / P.link_inertia, P.stiffness / P.link_inertia
        z4dot = (a * np.sin(x[0]) * x[1] ** 2 - a * np.cos(x[0]) * xdot[1]
                 - b * (xdot[1] - xdot[3]))
        v = thesis_decoupling(P) * u + thesis_drift(P, x)
        d = lumped_disturbance(P, truth, x, m_ex)
        assert z4dot == pytest.approx(v - disturbance_gain(P, x[0]) * d, rel=1e-9)


@pytest.mark.parametrize("design", ["thesis", "loop"])
def test_arm_observer_model_is_observable(design):
    A, b, C, N, Nd = arm_observer_model(P, design=design)
    check_pi_observability(A, C, Nd)
    np.testing.assert_allclose(N[:, 0], [0, 1, 0, 0])


def _short(controller, **kw):
    base = dict(controller=controller, reference_step_time=0.0, external_torque_time=0.6,
                steady_state_window=0.2, log_period=0.01,
                simulator=SimulatorSettings(duration=2.4, wall_clock_limit=300.0, config=SimulatorConfig(
                                                integration_scheme="runge_kutta3", accuracy=1e-4, max_step_size=1e-2)))
    if controller == "luenberger":
        base["observer_poles"] = [-40.0, -41.0, -42.0, -43.0]
    base.update(kw)
    return ArmEflScenario(**base).validate()


@pytest.mark.parametrize("design, q", [("loop", 0.0), ("thesis", 1e6)])
def test_efl_pio_rest_point_under_the_torque_has_zero_error_and_is_stable(design, q):
    """The true loop (I_real = 0.75 I, M_ex = 3 N·mm) rests at x1 = r with d̂ = d, and that
    rest point is asymptotically stable (Jacobian spectrum): zero steady-state error.
    (The full transients are the scenarios arm_efl_pio*.yaml; they run longer than CI allows.)"""
    cfg = _short("pio", observer_design=design, observer_q=q, external_torque_time=0.0,
                 cases=["disturbed"])
    cfg.simulator.duration = 0.3
    x_star, z_star = disturbed_equilibrium(cfg)
    r = simulate_case(cfg, "disturbed", initial_state=(x_star, z_star))
    assert r["status"] == "ok"
    # integration error (accuracy 1e-4) excites the thesis design's lightly damped joint mode
    # (-0.17 ± 278j): measured |x1 - r| <= 2.5e-7 and |d̂ - d| <= 5e-3 (loop design: 1e-13, 2e-7)
    np.testing.assert_allclose(r["x"][:, 0], 1.0, atol=1e-6)
    np.testing.assert_allclose(r["d_hat"], r["d_true"], rtol=1e-3)
    ev = linearized_spectrum(cfg, "disturbed", at=(x_star, z_star), time=0.1)
    assert ev[0].real < 0, ev[:3]


def test_efl_pio_transient_tracks_the_step_and_rejects_the_torque():
    """Full transient: unit step at 0, torque from 0.6 s, 2.4 s (measured: |e| = 1.6e-4 over
    the last 0.2 s and still decaying with the loop's -5.0 pole; |d̂ - d| = 3e-6 at the end)."""
    cfg = _short("pio", cases=["disturbed"])
    r = simulate_case(cfg, "disturbed")
    m = case_metrics(cfg, r)
    assert m["status"] == "ok"
    assert m["steady_state_error"] < 1e-3, m
    tail = r["t"] > 2.2
    np.testing.assert_allclose(r["d_hat"][tail], r["d_true"][tail], rtol=1e-4)


def test_efl_lue_under_the_torque_is_far_worse_than_efl_pio():
    cfg_l = _short("luenberger", cases=["disturbed"])
    m_l = case_metrics(cfg_l, simulate_case(cfg_l, "disturbed"))
    # measured (scenario arm_efl_lue.yaml): EFL-Lue stays stable but the torque leaves a
    # steady offset of about 1.57 rad
    assert m_l["status"] == "ok", m_l
    assert m_l["steady_state_error"] > 0.5, m_l


def test_scenario_config_errors():
    with pytest.raises(ValueError, match="controller must be 'pio' or 'luenberger'"):
        ArmEflScenario(controller="lqg").validate()
    with pytest.raises(ValueError, match="cases must be a non-empty subset"):
        ArmEflScenario(cases=["windy"]).validate()
    with pytest.raises(ValueError, match="observer_design must be"):
        ArmEflScenario(observer_design="magic").validate()


def test_claims_verdicts_follow_the_measured_values_not_the_labels():
    from drake_pio.scenarios.arm import claims
    from drake_pio.scenarios.base import ScenarioResult
    base = dict(max_abs_e_after_torque=2.0, rms_d_hat_error=0.5, max_re_eig_at_origin=-1.0)
    cases = [dict(case="disturbed", controller="luenberger", label="EFL-Lue", status="ok",
                  steady_state_error=1.57, **base),
             dict(case="nominal", controller="luenberger", label="EFL-Lue", status="ok",
                  steady_state_error=0.0, **base),
             dict(case="disturbed", controller="pio", label="EFL-PIO (loop design)", status="ok",
                  steady_state_error=0.02, **base)]
    # the table's labels are display text: relabelled rows cannot change a verdict
    rows = [dict(case="renamed row", status="ok", steady_state_error=0.0, **base)]
    verdicts = [c["verdict"] for c in claims(ScenarioResult(name="arm", metrics=rows,
                                                            values={"cases": cases}))]
    assert verdicts == ["partly: the loop stays stable but leaves a large steady offset",
                        "does not hold"]
    cases[2]["steady_state_error"] = 1e-5
    assert claims(ScenarioResult(name="arm", values={"cases": cases}))[1]["verdict"] == "holds"


def test_arm_builder_returns_a_built_diagram_and_checks_the_case():
    from drake_pio.builders.arm import ArmLoopConfig, make_arm_diagram
    from drake_pio.builders.base import BuiltDiagram
    built = make_arm_diagram(ArmLoopConfig(), "disturbed")
    assert isinstance(built, BuiltDiagram) and built.diagram.get_name() == "arm_pio_disturbed"
    assert built.parts["truth"].link_inertia == pytest.approx(0.75 * P.link_inertia)
    assert set(built.loggers) == {"x", "u", "d_hat", "z_hat", "ref", "m_ex"}
    assert "integrals" in built.parts
    with pytest.raises(ValueError, match="case must be one of"):
        make_arm_diagram(ArmLoopConfig(), "windy")


def test_without_k3_rejection_the_offset_appears_and_the_loop_stays_stable():
    """disturbance_rejection=False removes only K_3·d̂ (c(x̂)·d̂ stays): the loop rests at
    x1* = r + K_3 M_ex / (I K_1) = r + 1.333 rad for (s+10)^4, and that rest point is stable."""
    cfg = _short("pio", disturbance_rejection=False, external_torque_time=0.0,
                 cases=["disturbed"])
    cfg.simulator.duration = 0.3
    x_star, z_star = disturbed_equilibrium(cfg)
    assert x_star[0] - 1.0 == pytest.approx(600.0 * 3e-3 / (P.link_inertia * 1e4), rel=1e-12)
    r = simulate_case(cfg, "disturbed", initial_state=(x_star, z_star))
    assert r["status"] == "ok", r["status"]
    np.testing.assert_allclose(r["x"][:, 0], x_star[0], atol=1e-6)
    np.testing.assert_allclose(r["d_hat"], r["d_true"], rtol=1e-3), "d̂ still estimates d"
    ev = linearized_spectrum(cfg, "disturbed", at=(x_star, z_star), time=0.1)
    assert ev[0].real < 0, ev[:3]
    # with K_3·d̂ in the loop the same state is no rest point: the link moves back to r
    on = _short("pio", external_torque_time=0.0, cases=["disturbed"])
    on.simulator.duration = 0.3
    r_on = simulate_case(on, "disturbed", initial_state=(x_star, z_star))
    assert r_on["x"][-1, 0] < x_star[0] - 0.05, r_on["x"][-1, 0]


def test_a_diverging_run_ends_at_the_angle_bound_not_at_the_wall_clock_budget():
    """EFL-Lue with Luenberger poles -60 … -75 diverges (x1 ≈ 3 rad at 0.84 s): the angle
    bound ends it with DivergenceError, long before the 120 s budget."""
    import time
    cfg = _short("luenberger", cases=["disturbed"], observer_poles=[-60.0, -65.0, -70.0, -75.0],
                 reference_step_time=0.5)
    cfg.simulator.config.integration_scheme = "radau3"
    t0 = time.perf_counter()
    r = simulate_case(cfg, "disturbed")
    wall = time.perf_counter() - t0
    assert r["status"].startswith("DivergenceError at t = 0.8"), r["status"]
    assert "|x" in r["status"] and "exceeds the bound 3" in r["status"]
    assert wall < 0.5 * cfg.simulator.wall_clock_limit, wall
    assert np.isfinite(r["int_e2"]) and r["t_end"] < 1.0


def test_state_bound_monitor_rejects_bad_arguments_and_stops_a_simulation():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, Integrator
    from drake_pio.errors import DivergenceError
    from drake_pio.systems.efl_feedback import StateBoundMonitor
    with pytest.raises(ValueError, match=r"StateBoundMonitor.bound must be in \(0"):
        StateBoundMonitor(2, 0.0)
    with pytest.raises(ValueError, match="2 labels expected, got 1"):
        StateBoundMonitor(2, 1.0, labels=["a"])
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource([1.0]))
    integ = b.AddSystem(Integrator(1))
    mon = b.AddSystem(StateBoundMonitor(1, 0.5, labels=["s"], name="bound"))
    b.Connect(src.get_output_port(), integ.get_input_port())
    b.Connect(integ.get_output_port(), mon.get_input_port(0))
    sim = Simulator(b.Build())
    with pytest.raises(DivergenceError, match=r"bound: diverged at t = 0\.5\d* s: \|s\| = 0\.5\d* "
                                              r"exceeds the bound 0\.5"):
        sim.AdvanceTo(2.0)
    assert sim.get_context().get_time() < 0.6


def test_arm_integrals_are_diagram_states():
    from drake_pio.builders.arm import ArmLoopConfig, make_arm_diagram
    built = make_arm_diagram(ArmLoopConfig(), "nominal")
    assert set(built.parts["integrals"]) == {"int_e2", "int_u2"}
    n_with = built.diagram.CreateDefaultContext().num_continuous_states()
    n_without = make_arm_diagram(ArmLoopConfig(), "nominal", metrics=False).diagram \
        .CreateDefaultContext().num_continuous_states()
    assert n_with == n_without + 2


def test_q_map_point_and_bands():
    from drake_pio.scenarios.arm import ArmQMapScenario, arm_q_point, stable_bands
    hi, mid = arm_q_point("thesis", 1e16), arm_q_point("thesis", 1e10)
    # measured: -9.98 / -4.36 at 1e16 and +0.655 / +0.514 at 1e10
    assert hi["max_re_nominal"] < -5 and hi["max_re_disturbed"] < -3, hi
    assert mid["max_re_nominal"] > 0.3 and mid["max_re_disturbed"] > 0.3, mid
    assert hi["status"] == "not simulated" and np.isnan(hi["steady_state_error"])
    rows = [dict(q=q, max_re_nominal=v, max_re_disturbed=v) for q, v in
            ((1.0, -1.0), (1e9, 1.0), (1e14, -1.0), (1e15, -2.0))]
    rows[2]["max_re_disturbed"] = 0.5
    assert stable_bands(rows) == [(1.0, 1.0, True), (1e9, 1e14, False), (1e15, 1e15, True)]
    rows.append(dict(q=1e24, max_re_nominal=np.nan, max_re_disturbed=np.nan))
    assert stable_bands(rows)[-1] == (1e24, 1e24, None), "no Riccati gain is its own band"
    with pytest.raises(ValueError, match="simulate_thesis must be q of q_values"):
        ArmQMapScenario(q_values=[1.0], simulate_thesis=[2.0]).validate()
