"""Every route of a NaN/inf into Drake's integrators ends in NonFiniteError, never in a crash.

Drake's implicit integrators (radau3, implicit_euler) crash the process (SIGSEGV) when a
non-finite value reaches their finite-difference Jacobian at the first step, so each route
runs in its own subprocess: a segfault fails that test, not the suite.  A NaN derivative in
mid-run made them stop with "step smaller than minimum" and RK3 spin until the wall-clock
budget; both must now name the subsystem, the port and t (docs/decisions/observers.md).
"""

import subprocess
import sys
import textwrap

import pytest

PRELUDE = textwrap.dedent('''
    import numpy as np
    from pydrake.systems.analysis import Simulator, SimulatorConfig
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import ConstantVectorSource, LinearSystem
    import drake_pio as dp
    from drake_pio.signals import add_piecewise_constant
    from drake_pio.simulation import SimulatorSettings, run_simulation
    from drake_pio.systems.observers import LuenbergerObserver, make_pi_observer_from_q

    A = np.array([[0.0, 1.0], [-4.0, -0.4]]); B = np.array([[0.0], [1.0]])
    C = np.array([[1.0, 0.0]]); N = B.copy()

    def observer_loop(u_values, y_values, switch_time=0.0, kind="pio", **kw):
        """Observer fed u and y from piecewise-constant sources that switch at switch_time."""
        b = DiagramBuilder()
        if kind == "pio":
            obs = b.AddSystem(make_pi_observer_from_q(A, B, C, N, 1e8, name="obs", **kw))
        else:
            obs = b.AddSystem(LuenbergerObserver(A, B, C, dp.luenberger_gain_place(A, C, [-5, -6]),
                                                 name="obs", **kw))
        u = add_piecewise_constant(b, [0.0, switch_time], [[u_values[0], u_values[1]]], "u_source") \\
            if switch_time > 0 else b.AddNamedSystem("u_source", ConstantVectorSource([u_values[1]])).get_output_port()
        y = add_piecewise_constant(b, [0.0, switch_time], [[y_values[0], y_values[1]]], "y_source") \\
            if switch_time > 0 else b.AddNamedSystem("y_source", ConstantVectorSource([y_values[1]])).get_output_port()
        b.Connect(u, obs.get_observed_system_input_input_port())
        b.Connect(y, obs.get_observed_system_output_input_port())
        d = b.Build(); d.set_name("loop")
        return d

    class NanAfterHalf(LeafSystem):
        """A user's plant whose derivative becomes NaN from t = 0.5 s on."""
        def __init__(self):
            super().__init__()
            self.DeclareContinuousState(BasicVector([1.0]))
            self.DeclareVectorOutputPort("x", 1, lambda c, o: o.SetFromVector(
                c.get_continuous_state_vector().CopyToVector()), prerequisites_of_calc={self.xc_ticket()})
        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector().GetAtIndex(0)
            derivatives.get_mutable_vector().SetAtIndex(0, np.nan if context.get_time() >= 0.5 else -x)

    def plant_loop():
        b = DiagramBuilder()
        b.AddNamedSystem("user_plant", NanAfterHalf())
        d = b.Build(); d.set_name("loop")
        return d

    def run(d, integrator, duration=1.0, limit=60.0):
        try:
            run_simulation(d, SimulatorSettings(duration=duration, wall_clock_limit=limit,
                                                config=SimulatorConfig(integration_scheme=integrator,
                                                                       accuracy=1e-6, max_step_size=1e-3)))
            print("RESULT: no error")
        except dp.NonFiniteError as e:
            print("RESULT: NonFiniteError:", e)
''')


def _route(body: str, timeout: float = 240.0) -> str:
    proc = subprocess.run([sys.executable, "-c", PRELUDE + textwrap.dedent(body)],
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, (f"the process died (rc {proc.returncode}):\n"
                                  f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT:")]
    assert lines, proc.stdout + proc.stderr
    return lines[-1]


NAN_U_AT_0 = [(integ, policy, impl, bad) for integ in ("radau3", "implicit_euler")
              for policy, impl in (("hold", "drake"), ("trust", "drake"), ("hold", "python"),
                                   ("trust", "python"))
              for bad in ("nan",)] + [("radau3", "hold", "drake", "inf"), ("radau3", "trust", "drake", "-inf")]


@pytest.mark.parametrize("integrator, policy, implementation, bad", NAN_U_AT_0)
def test_non_finite_known_input_at_t0(integrator, policy, implementation, bad):
    out = _route(f'''
        run(observer_loop([1.0, float("{bad}")], [0.0, 0.0], measurement_policy="{policy}",
                          implementation="{implementation}"), "{integrator}")
    ''')
    assert "NonFiniteError" in out and "t = 0 s" in out, out
    if policy == "hold":
        assert "obs::measurement_guard: known input is not finite" in out, out
        assert "observed_system_input" in out, out
    else:
        assert "in obs::observer_core" in out and "non-finite input port(s): u0" in out, out


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler"])
@pytest.mark.parametrize("kind", ["pio", "lue"])
def test_non_finite_measurement_at_t0_under_trust(integrator, kind):
    out = _route(f'''
        run(observer_loop([0.0, 0.0], [0.0, float("nan")], kind="{kind}",
                          measurement_policy="trust"), "{integrator}")
    ''')
    assert "NonFiniteError" in out and "t = 0 s in obs::observer_core" in out, out


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler", "runge_kutta3"])
def test_non_finite_measurement_is_held_by_default(integrator):
    out = _route(f'''
        run(observer_loop([0.0, 0.0], [0.0, float("nan")]), "{integrator}")
    ''')
    assert out == "RESULT: no error", out


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler", "runge_kutta3"])
def test_nan_known_input_mid_run(integrator):
    out = _route(f'''
        run(observer_loop([0.0, float("nan")], [0.0, 0.0], switch_time=0.5), "{integrator}")
    ''')
    assert "known input is not finite at t = 0.5" in out, out


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler"])
def test_nan_known_input_mid_run_under_trust(integrator):
    out = _route(f'''
        run(observer_loop([0.0, float("nan")], [0.0, 0.0], switch_time=0.5,
                          measurement_policy="trust"), "{integrator}", limit=30.0)
    ''')
    assert "NonFiniteError" in out and "in obs::observer_core" in out, out
    assert "non-finite input port(s): u0" in out and "t = 0.5" in out, out


@pytest.mark.parametrize("policy, match", [
    ("hold", "known input is not finite at t = 0.5"),
    ("trust", "state became non-finite at t = 0.50"),
])
def test_nan_known_input_into_a_discrete_observer(policy, match):
    out = _route(f'''
        run(observer_loop([0.0, float("nan")], [0.0, 0.0], switch_time=0.5, time_period=1e-3,
                          measurement_policy="{policy}"), "radau3")
    ''')
    assert match in out, out


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler", "runge_kutta3"])
def test_nan_derivative_of_a_users_plant_mid_run(integrator):
    out = _route(f'''
        run(plant_loop(), "{integrator}", limit=20.0)
    ''')
    assert "NonFiniteError" in out and "in user_plant" in out, out
    assert "t = 0.5" in out and "own dynamics" in out, out
    assert "wall-clock budget" not in out, "found by the derivative probe, not by the budget"


@pytest.mark.parametrize("integrator", ["radau3", "implicit_euler"])
def test_users_own_simulator_with_the_default_policy(integrator):
    """Without run_simulation, the default observer's guard still stops a NaN u cleanly."""
    out = _route(f'''
        from pydrake.systems.analysis import ResetIntegratorFromFlags
        d = observer_loop([1.0, float("nan")], [0.0, 0.0])
        sim = Simulator(d)
        ResetIntegratorFromFlags(sim, "{integrator}", 1e-3)
        sim.get_mutable_context().SetAccuracy(1e-6)
        try:
            sim.AdvanceTo(0.1); print("RESULT: no error")
        except dp.NonFiniteError as e:
            print("RESULT: NonFiniteError:", e)
    ''')
    assert "known input is not finite at t = 0 s" in out, out


# --- run_simulation(simulator=...) keeps the user's state; SimulatorConfig -----------------

def _noisy_integrator_loop():
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LinearSystem
    from drake_pio.simulation import add_logger, add_measurement_noise
    b = DiagramBuilder()
    src = b.AddSystem(ConstantVectorSource([0.0]))
    noisy = add_measurement_noise(b, src.get_output_port(), [1.0], 1e-2)
    theta = b.AddNamedSystem("theta", LinearSystem([[0.0]], [[1.0]], [[1.0]], [[0.0]]))
    b.Connect(noisy, theta.get_input_port())
    log = add_logger(b, noisy, "noise", 1e-2)
    return b.Build(), theta, log


def test_state_set_on_the_simulators_context_survives_seeding():
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from drake_pio.simulation import SimulatorSettings, log_arrays, run_simulation
    d, theta, log = _noisy_integrator_loop()
    sim = Simulator(d)
    theta.GetMyMutableContextFromRoot(sim.get_mutable_context()).SetContinuousState([1.0])
    run_simulation(d, SimulatorSettings(duration=0.05, seed=4), simulator=sim)
    ref_sim = run_simulation(d, SimulatorSettings(duration=0.05, seed=4))
    noise = log_arrays(log, sim.get_context())[1]
    np.testing.assert_array_equal(noise, log_arrays(log, ref_sim.get_context())[1])  # seeded alike
    x_user = theta.GetMyContextFromRoot(sim.get_context()).get_continuous_state_vector()[0]
    x_ref = theta.GetMyContextFromRoot(ref_sim.get_context()).get_continuous_state_vector()[0]
    assert abs((x_user - x_ref) - 1.0) < 1e-9, "theta started at 1.0, not at the default 0.0"


def test_state_that_seeding_draws_is_refused_with_a_way_out():
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import RevoluteJoint, SpatialInertia
    from pydrake.symbolic import Variable
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from drake_pio.simulation import SimulatorSettings, run_simulation
    b = DiagramBuilder()
    plant = b.AddSystem(MultibodyPlant(0.0))
    body = plant.AddRigidBody("link", SpatialInertia.SolidCubeWithMass(1.0, 0.1) if hasattr(
        SpatialInertia, "SolidCubeWithMass") else SpatialInertia.SolidCubeWithDensity(1000.0, 0.1))
    joint = plant.AddJoint(RevoluteJoint("pin", plant.world_frame(), body.body_frame(), [0, 0, 1]))
    plant.Finalize()
    joint.set_random_angle_distribution(Variable("w", Variable.Type.RANDOM_UNIFORM) - 0.5)
    d = b.Build()
    sim = Simulator(d)
    plant.SetPositions(plant.GetMyMutableContextFromRoot(sim.get_mutable_context()), [0.3])
    with pytest.raises(ValueError, match=r"draws at random; set it after seeding instead: "
                                         r"run_simulation\(\.\.\., set_initial_conditions="):
        run_simulation(d, SimulatorSettings(duration=0.01), simulator=sim)
    sim2 = run_simulation(d, SimulatorSettings(duration=0.01), simulator=Simulator(d),
                          set_initial_conditions=lambda ctx: plant.SetPositions(
                              plant.GetMyMutableContextFromRoot(ctx), [0.3]))
    assert plant.GetPositions(plant.GetMyContextFromRoot(sim2.get_context()))[0] == pytest.approx(0.3)


def test_run_simulation_takes_drakes_simulator_config():
    from pydrake.systems.analysis import SimulatorConfig
    from drake_pio.simulation import SimulatorSettings, run_simulation
    d, theta, _ = _noisy_integrator_loop()
    sim = run_simulation(d, SimulatorConfig(integration_scheme="implicit_euler", accuracy=1e-3,
                                            max_step_size=1e-2), duration=0.2, seed=1)
    assert sim.get_context().get_time() == pytest.approx(0.2)
    from pydrake.systems.analysis import ExtractSimulatorConfig
    assert ExtractSimulatorConfig(sim).integration_scheme == "implicit_euler"
    with pytest.raises(TypeError, match="with a SimulatorConfig, pass duration="):
        run_simulation(d, SimulatorConfig())
    with pytest.raises(TypeError, match="settings must be a SimulatorSettings or a pydrake "
                                        "SimulatorConfig, got dict"):
        run_simulation(d, {"duration": 1.0})
    with pytest.raises(TypeError, match=r"\['duration'\] are fields of SimulatorSettings"):
        run_simulation(d, SimulatorSettings(), duration=2.0)


@pytest.mark.parametrize("size", [3, 200])
def test_per_step_state_check_reads_the_live_state(size):
    """The monitor's check (views of the leaf states, taken once) sees every later write to the
    state, in the small-state and the large-state form; finite entries whose sum overflows are
    finite, and no numpy warning is raised (the suite turns warnings into errors)."""
    import numpy as np
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LinearSystem

    from drake_pio.simulation import _finite_state_check

    b = DiagramBuilder()
    cont = b.AddSystem(LinearSystem(-np.eye(size), np.zeros((size, 1)), np.eye(size),
                                    np.zeros((size, 1))))
    disc = b.AddSystem(LinearSystem(0.5 * np.eye(2), np.zeros((2, 1)), np.eye(2),
                                    np.zeros((2, 1)), time_period=0.1))
    for s in (cont, disc):
        b.ExportInput(s.get_input_port())
    diagram = b.Build()
    root = diagram.CreateDefaultContext()
    check = _finite_state_check(diagram, root)
    assert check()
    xc = cont.GetMyMutableContextFromRoot(root)
    xc.SetContinuousState(np.full(size, 1e308))
    assert check()
    xc.SetContinuousState(np.r_[np.zeros(size - 1), np.nan])
    assert not check()
    xc.SetContinuousState(np.zeros(size))
    disc.GetMyMutableContextFromRoot(root).SetDiscreteState(np.array([0.0, -np.inf]))
    assert not check()
