"""The C++ realisations of the cylinder (4.1), its valve and the linearizing feedback (4.2)–(4.3)
compute what the Python systems compute (docs/decisions/hydraulic-speed.md)."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from drake_pio.builders.hydraulic import HydraulicLoopConfig, make_hydraulic_diagram
from drake_pio.simulation import SimulatorSettings, run_simulation
from drake_pio.systems.hydraulic import (
    EndStopParameters, FrictionParameters, HydraulicCylinder, HydraulicCylinderNative,
    HydraulicCylinderParameters, HydraulicLinearizingFeedback, PassiveCylinderParameters, ProportionalValve,
    ValveInverse, cylinder_feedback_linearizations, disturbance_force, rest_state)
from drake_pio.systems.hydraulic.feedback import PRESSURE_MARGIN
from drake_pio.systems.hydraulic.native import _native_linearizing_feedback, _native_static_map

P = HydraulicCylinderParameters()
PORTS = ("state", "measured_output", "valve_flows", "disturbance_force")


@pytest.fixture(scope="module")
def branches():
    return cylinder_feedback_linearizations(P)


def _states(rng, n):
    """States across the stroke and a little beyond it (end stops), pressures beyond [0, p_0]."""
    return np.column_stack([rng.uniform(-0.005, P.stroke + 0.005, n), rng.uniform(-0.5, 0.5, n),
                            rng.uniform(0.0, 9e6, n), rng.uniform(0.0, 9e6, n)])


def _rel(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


@pytest.mark.parametrize("external", [False, True])
def test_native_cylinder_equals_the_python_plant(external):
    args = (P, FrictionParameters(), PassiveCylinderParameters(), EndStopParameters(), 150.0, external)
    py, nat = HydraulicCylinder(*args), HydraulicCylinderNative(*args)
    assert [nat.get_input_port(i).get_name() for i in range(nat.num_input_ports())] == \
        [py.get_input_port(i).get_name() for i in range(py.num_input_ports())]
    assert nat.added_mass == 150.0 and nat.parameters == py.parameters
    rng = np.random.default_rng(4)
    for x in _states(rng, 100):
        u, f_ext = rng.uniform(-1.0, 1.0), rng.uniform(-3e3, 3e3)
        results = []
        for s in (py, nat):
            ctx = s.CreateDefaultContext()
            s.get_valve_opening_input_port().FixValue(ctx, [u])
            if external:
                s.get_external_force_input_port().FixValue(ctx, [f_ext])
            s.set_initial_state(ctx, x)
            np.testing.assert_allclose(s.get_state(ctx), x, rtol=1e-15)
            xdot = s.EvalTimeDerivatives(ctx).CopyToVector()[:4]
            results.append([xdot] + [s.GetOutputPort(n).Eval(ctx) for n in PORTS])
        for name, a, b in zip(("derivatives",) + PORTS, results[1], results[0]):
            # a few ulp of the largest term: x2' cancels forces of 1e4 N to 1e-2 N
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.max(np.abs(b)), err_msg=name)


def test_native_cylinder_refuses_autodiff_and_checks_its_initial_state():
    nat = HydraulicCylinderNative()
    with pytest.raises(RuntimeError, match="does not support scalar conversion"):
        nat.ToAutoDiffXd()
    assert nat.ToSymbolic().num_output_ports() == 4
    with pytest.raises(ValueError, match="out of stroke"):
        nat.set_initial_state(nat.CreateDefaultContext(), [0.6, 0.0, 1e6, 1e6])
    with pytest.raises(ValueError, match="external_force"):
        nat.get_external_force_input_port()


@pytest.mark.parametrize("cls", [ProportionalValve, ValveInverse])
def test_native_static_maps_equal_the_python_maps(cls):
    s = cls(P)
    n = _native_static_map(s, name="map")
    for value in np.linspace(-2.0, 2.0, 801):
        c1, c2 = s.CreateDefaultContext(), n.CreateDefaultContext()
        s.get_input_port(0).FixValue(c1, [value])
        n.get_input_port(0).FixValue(c2, [value])
        assert n.get_output_port(0).Eval(c2)[0] == s.get_output_port(0).Eval(c1)[0]


def test_native_feedback_equals_the_python_feedback(branches):
    py = HydraulicLinearizingFeedback(P, branches)
    nat = _native_linearizing_feedback(P, branches)
    rng = np.random.default_rng(5)
    saturated = 0
    for x in _states(rng, 300):
        v = rng.uniform(-400.0, 400.0)
        u, va, _, _ = py.control_at(x, v)
        ctx = nat.CreateDefaultContext()
        nat.GetInputPort("plant_state").FixValue(ctx, x)
        nat.GetInputPort("linearized_input").FixValue(ctx, [v])
        assert _rel(nat.GetOutputPort("control").Eval(ctx), [u]) <= 1e-12
        assert _rel(nat.GetOutputPort("applied_linearized_input").Eval(ctx), [va]) <= 1e-12
        saturated += abs(u) == 1.0
    assert 0 < saturated < 300, "the sample covers both the saturated and the linear range"


def test_decoupling_is_positive_on_the_clipped_box(branches):
    """The native feedback does not refuse a singular decoupling: on the box it evaluates
    ``L_g L_f^2 h`` on, both branches stay far above the Python system's default tolerance."""
    margin = PRESSURE_MARGIN * (P.supply_pressure - P.tank_pressure)
    lo, hi = P.tank_pressure + margin, P.supply_pressure - margin
    grid = np.array(np.meshgrid(np.linspace(0.0, P.stroke, 11), np.linspace(-0.5, 0.5, 5),
                                np.linspace(lo, hi, 15), np.linspace(lo, hi, 15))).reshape(4, -1).T
    x_mid = rest_state(0.5 * P.stroke, 0.0, P)
    gamma_mid = branches[0].compile().decoupling_and_drift(x_mid)[0][0, 0]
    for br in branches:
        fl = br.compile()
        gammas = np.array([fl.decoupling_and_drift(x)[0][0, 0] for x in grid])
        assert gammas.min() > 1e-3 * gamma_mid > 1e-6 * gamma_mid


def _loop(config, native, branches):
    built = make_hydraulic_diagram(config, efl_branches=branches, native=native)
    p = config.plant_parameters()
    f0 = float(disturbance_force([config.initial_position, 0.0], p, None, config.passive_cylinder, None)) \
        if config.passive_cylinder_acting and config.passive_cylinder_model == "algebraic" else \
        -config.passive_cylinder_dynamics.preload_force if config.passive_cylinder_acting else 0.0
    x0 = rest_state(config.initial_position, f0, p)
    sim = run_simulation(built.diagram, config.simulator,
                         set_initial_conditions=lambda ctx: built.parts["plant"].set_initial_state(ctx, x0))
    ctx = sim.get_context()
    return (built.parts["int_u2"].value(ctx), built.parts["int_e2"].value(ctx),
            float(built.parts["pressure_extrema"].minimum(ctx).min()),
            built.parts["plant"].get_state(ctx))


@pytest.mark.parametrize("controller, gain, model", [
    ("p", 8.0, "algebraic"), ("p_voltage", 40.0, "algebraic"), ("efl_lue", 2.0, "algebraic"),
    ("efl_pio", 4.0, "algebraic"), ("efl_pio", 4.0, "dynamic")])
def test_native_loop_gives_the_numbers_of_the_python_loop(branches, controller, gain, model):
    """Table 4.2 case 6 (Δm = 150 kg, f_syn, ±2 % noise), 2 s at the fixed 1 ms RK3 step."""
    config = HydraulicLoopConfig.of_table(
        6, controller=controller, gain=gain, passive_cylinder_model=model,
        reference_times=[0.0, 0.5], reference_values=[0.1, 0.2],
        simulator=SimulatorSettings(duration=2.0, seed=3, config=SimulatorConfig(
            integration_scheme="runge_kutta3", accuracy=1e-5, max_step_size=1e-3, use_error_control=False)))
    *native, x_native = _loop(config, True, branches)
    *python, x_python = _loop(dataclasses.replace(config), False, branches)
    for name, a, b in zip(("int_u2", "int_e2", "min pressure"), native, python):
        assert _rel(a, b) <= 1e-9, f"{controller}/{model} {name}: {a!r} != {b!r}"
    assert _rel(x_native, x_python) <= 1e-9
