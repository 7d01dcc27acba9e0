"""Every public drake_pio system drops into any diagram as Drake's own systems do.

One parametrized test over every public system class and factory of the package.  The rows are
DISCOVERED: every public ``System`` subclass and ``TemplateSystem`` defined in a drake_pio
module, every factory of ``drake_pio.systems.conventions.SYSTEM_FACTORIES`` and every public
function whose return annotation is a ``System``.  Each needs a construction recipe in
:data:`RECIPES`; a discovered row without one fails.  Conventions checked (record:
docs/decisions/drake-conventions.md):

* two unnamed instances in one builder build (Drake's unique default names) and simulate a step;
* the docstring's ``.. pydrake_system::`` block equals the declared ports, in order (a port
  marked ``(optional)`` may be absent), and ``help()`` shows it with the constructor's
  parameters;
* no direct feedthrough from any input to an ``estimated_*`` output;
* an accessor ``get_<port>_input_port()`` / ``get_<port>_output_port()`` per port, returning it;
* scalar conversion as the system's ``scalar_types`` declares: each declared type converts,
  an undeclared one raises a Python ``RuntimeError`` (pydrake reports a missing converter as
  one; no abort is possible on that path, so no subprocess is needed).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import typing
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, System_
from pydrake.systems.scalar_conversion import TemplateSystem

import drake_pio
from drake_pio.systems.conventions import SYSTEM_FACTORIES, declared_scalar_types

from conftest import port_block

# --- discovery ---------------------------------------------------------------------------------

_SYSTEM_BASES = (System_[float], System_[AutoDiffXd], System_[Expression])


def _is_system_class(obj) -> bool:
    return isinstance(obj, type) and issubclass(obj, _SYSTEM_BASES)


def _returns_system(func) -> bool:
    try:
        hint = typing.get_type_hints(func).get("return")
    except Exception:                                   # unresolvable annotation: not a factory
        return False
    return _is_system_class(hint)


def discover_public_systems() -> dict[str, object]:
    """Public name -> class, TemplateSystem or factory function, over every drake_pio module."""
    found: dict[str, object] = {}
    for info in pkgutil.walk_packages(drake_pio.__path__, "drake_pio."):
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if name.startswith("_"):
                continue
            if isinstance(obj, TemplateSystem):
                if obj[float].__module__ == module.__name__:
                    found[obj.name.rstrip("_")] = obj
            elif getattr(obj, "__module__", None) != module.__name__:
                continue
            elif _is_system_class(obj) and "𝓣" not in obj.__name__:
                found[name] = obj
            elif inspect.isfunction(obj) and _returns_system(obj):
                found[name] = obj
    for entry in SYSTEM_FACTORIES:
        module_name, func_name = entry.split(":")
        found[func_name] = getattr(importlib.import_module(module_name), func_name)
    return found


DISCOVERED = discover_public_systems()

# --- recipes -----------------------------------------------------------------------------------

# The observers' oscillator: x'' = -4x - 0.4x' + u + d, y = x.
A = np.array([[0.0, 1.0], [-4.0, -0.4]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
N = B.copy()


@dataclass
class Recipe:
    """How to make one unnamed instance, and what its inputs read (default: zeros)."""
    make: Callable[[], object]
    inputs: dict = field(default_factory=dict)
    prepare: Callable | None = None                # prepare(system, root context) before the step
    step: float = 1e-3


def _pio():
    from drake_pio.systems.observers import PIObserver
    return PIObserver(A, B, C, N, drake_pio.pi_observer_gain(A, C, N, 1e4).L)


def _pio_discrete():
    from drake_pio.systems.observers import make_pi_observer_from_q
    return make_pi_observer_from_q(A, B, C, N, 1e4, 1e-3)


def _luenberger():
    from drake_pio.systems.observers import LuenbergerObserver
    return LuenbergerObserver(A, B, C, drake_pio.luenberger_gain_place(A, C, [-5.0, -6.0]))


def _advanced(time_period=1e-2, q_range=(1.0, 1e6)):
    return drake_pio.AdvancedPIObserver(A, B, C, N, mu=1.0, time_period=time_period,
                                        q_range=q_range, q_initial=q_range[0])


def _advanced_continuous(implementation):
    return lambda: drake_pio.AdvancedPIObserver(A, B, C, N, mu=1.0, q_range=(1.0, 1e6),
                                                adaptation_period=1e-2,
                                                implementation=implementation)


def _advanced_pmse_continuous():
    from drake_pio.systems.advanced_predicted_mse import ContinuousPredictedMSEObserver
    return ContinuousPredictedMSEObserver(A, B, C, N, q_range=(1.0, 1e6), adaptation_period=1e-2,
                                          bandwidth=1.0, power_member_q=1e3)


def _beam():
    from drake_pio.systems.beam import ElasticBeam, beam_model
    return ElasticBeam(beam_model())


def _beam_native():
    from drake_pio.systems.beam import ElasticBeamNative, beam_model
    return ElasticBeamNative(beam_model())


def _arm():
    from drake_pio.systems.flexible_joint_arm import FlexibleJointArm
    return FlexibleJointArm()


def _arm_maps():
    from drake_pio.systems.flexible_joint_arm import ArmCoordinateMaps, FlexibleJointArmParameters
    return ArmCoordinateMaps(FlexibleJointArmParameters())


def _chain():
    from drake_pio.systems.spring_chain import SpringChain
    return SpringChain()


def _chain_maps():
    from drake_pio.systems.spring_chain import SpringChainEstimateMaps
    return SpringChainEstimateMaps()


def _efl_feedback():
    from drake_pio.systems.efl_feedback import ExactLinearizingFeedback
    from drake_pio.systems.flexible_joint_arm import arm_symbolic
    return ExactLinearizingFeedback(drake_pio.exact_feedback_linearization(*arm_symbolic()))


def _cylinder_rest(system, context):
    from drake_pio.systems.hydraulic import rest_state
    p = system.parameters
    system.set_initial_state(context, rest_state(0.5 * p.stroke, 0.0, p))


def _hydraulic(cls_name):
    def make():
        from drake_pio.systems import hydraulic
        return getattr(hydraulic, cls_name)()
    return make


_P_MID = np.array([5e6, 5e6])        # mid-range chamber pressures (Pa, Table 4.1 supply 10 MPa)


def _pendulum_at_rest():
    """The observed system of the own-plant observers: Drake's pendulum (input ``tau``, output
    ``state`` = [θ, θ']), its default context (at rest)."""
    from pydrake.examples import PendulumPlant
    plant = PendulumPlant()
    return plant, plant.CreateDefaultContext()


def _own_plant_pio(**kwargs):
    """``pi_observer_from_system`` on the pendulum, θ measured; continuous by default (Drake's
    C++ ``LuenbergerObserver`` core)."""
    plant, context = _pendulum_at_rest()
    return drake_pio.pi_observer_from_system(plant, context, q=1e4, C=[[1.0, 0.0]], **kwargs)


def _own_plant_api(**kwargs):
    """``advanced_pi_observer_from_system`` on the pendulum, θ measured, q adapted every 10 ms."""
    plant, context = _pendulum_at_rest()
    return drake_pio.advanced_pi_observer_from_system(
        plant, context, mu=1e6, C=[[1.0, 0.0]], adaptation_period=1e-2, q_initial=1e4,
        q_range=(1e2, 1e6), **kwargs)


def _half_sine_bursts():
    from drake_pio.systems.two_mass import HalfSineBursts
    return HalfSineBursts([0.0, 0.5], [0.2, 0.1], [1.0, -2.0])

RECIPES: dict[str, Recipe] = {
    # observers (their Drake-native fixes come from the observers branch)
    "PIObserver": Recipe(_pio),
    "LuenbergerObserver": Recipe(_luenberger),
    "MeasurementGuard": Recipe(lambda: importlib.import_module(
        "drake_pio.systems.observers").MeasurementGuard(1)),
    "make_pi_observer_from_q": Recipe(_pio_discrete),
    # the Advanced PI-Observer: a class here, a factory of two classes after its split
    "AdvancedPIObserver": Recipe(_advanced, step=2e-2),
    "AdvancedPIObserverBase": Recipe(_advanced, step=2e-2),
    "DiscreteAdvancedPIObserver": Recipe(_advanced, step=2e-2),
    "ContinuousAdvancedPIObserver": Recipe(_advanced_continuous("python"), step=2e-2),
    "ContinuousAdvancedPIObserverNative": Recipe(_advanced_continuous("drake"), step=2e-2),
    "ContinuousPredictedMSEObserver": Recipe(_advanced_pmse_continuous, step=2e-2),
    # plants
    "ElasticBeam": Recipe(_beam),
    "ElasticBeamNative": Recipe(_beam_native),
    "FlexibleJointArm": Recipe(_arm),
    "SpringChain": Recipe(_chain),
    "HydraulicCylinder": Recipe(_hydraulic("HydraulicCylinder"), prepare=_cylinder_rest),
    "HydraulicCylinderNative": Recipe(_hydraulic("HydraulicCylinderNative"), prepare=_cylinder_rest),
    "ProportionalValve": Recipe(_hydraulic("ProportionalValve")),
    "ValveInverse": Recipe(_hydraulic("ValveInverse")),
    "PassiveCylinder": Recipe(_hydraulic("PassiveCylinder")),
    # maps, feedbacks and the virtual sensor
    "ArmCoordinateMaps": Recipe(_arm_maps),
    # the C++ realisation of a Python system (docs/decisions/native-loops.md)
    "NativeSystem": Recipe(lambda: importlib.import_module("drake_pio.systems.native").native_system(_arm_maps())),
    "native_system": Recipe(lambda: importlib.import_module("drake_pio.systems.native").native_system(_arm_maps())),
    "StateBoundMonitor": Recipe(lambda: importlib.import_module(
        "drake_pio.systems.efl_feedback").StateBoundMonitor(2, 3.0)),
    "SpringChainEstimateMaps": Recipe(_chain_maps),
    "ExactLinearizingFeedback": Recipe(_efl_feedback, inputs={"plant_state": [0.1, 0.0, 0.1, 0.0]}),
    "HydraulicLinearizingFeedback": Recipe(
        _hydraulic("HydraulicLinearizingFeedback"),
        inputs={"plant_state": [0.25, 0.0, 5e6, 5e6]}),
    "VirtualPositionSensor": Recipe(_hydraulic("VirtualPositionSensor"),
                                    inputs={"measured_pressures": _P_MID}, step=2e-2),
    "ValveFlowModel": Recipe(_hydraulic("ValveFlowModel"), inputs={"measured_pressures": _P_MID}),
    # observers that run a Drake System's own model, and the second test plant's source
    "pi_observer_from_system": Recipe(_own_plant_pio),
    "NonlinearPIObserver": Recipe(lambda: _own_plant_pio(time_period=1e-3)),
    "advanced_pi_observer_from_system": Recipe(_own_plant_api, step=2e-2),
    "NonlinearAdvancedPIObserver": Recipe(lambda: _own_plant_api(time_period=1e-3), step=2e-2),
    "HalfSineBursts": Recipe(_half_sine_bursts),
}

# --- the checks --------------------------------------------------------------------------------


def _ports(system, kind):
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    return [get(i) for i in range(count)]


def _fix_inputs(system, context, recipe):
    for port in _ports(system, "input"):
        value = recipe.inputs.get(port.get_name(), np.zeros(port.size()))
        port.FixValue(context, np.asarray(value, dtype=float))


def _two_unnamed_in_one_builder(recipe):
    builder = DiagramBuilder()
    systems = [builder.AddSystem(recipe.make()) for _ in range(2)]
    names = [s.get_name() for s in systems]
    assert names[0] != names[1] and all("@" in n for n in names), \
        f"Drake's unique default names expected (Class@address), got {names}"
    for k, system in enumerate(systems):
        for port in _ports(system, "input"):
            builder.ExportInput(port, f"in{k}_{port.get_name()}")
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    for k, system in enumerate(systems):
        for port in _ports(system, "input"):
            value = recipe.inputs.get(port.get_name(), np.zeros(port.size()))
            diagram.GetInputPort(f"in{k}_{port.get_name()}").FixValue(
                root, np.asarray(value, dtype=float))
        if recipe.prepare is not None:
            recipe.prepare(system, root)
    simulator.AdvanceTo(recipe.step)
    assert root.get_time() == pytest.approx(recipe.step)


def _class_docstring(system):
    doc = type(system).__doc__ or ""
    assert ".. pydrake_system::" in doc, f"{type(system).__name__}: no port block in help()"
    assert "Parameters\n" in doc, f"{type(system).__name__}: help() lists no constructor parameters"
    return doc


def _ports_match_block(system):
    """The declared ports equal the port block in order; a port marked ``(optional)`` may be
    absent from an instance (e.g. a known input of zero columns), no other port may."""
    block = port_block(_class_docstring(system))
    for kind in ("input", "output"):
        declared = [p.get_name() for p in _ports(system, kind)]
        documented = [name for name in block[f"{kind}_ports"]
                      if name in declared or name not in block["optional"]]
        assert declared == documented, f"{kind} ports {declared} != port block {documented}"


def _estimates_have_no_feedthrough(system):
    for o, out in enumerate(_ports(system, "output")):
        if out.get_name().startswith("estimated_"):
            for i, inp in enumerate(_ports(system, "input")):
                assert not system.HasDirectFeedthrough(i, o), \
                    f"{out.get_name()} has direct feedthrough from {inp.get_name()}"


def _accessor_per_port(system):
    for kind in ("input", "output"):
        for port in _ports(system, kind):
            accessor = f"get_{port.get_name()}_{kind}_port"
            assert hasattr(system, accessor), f"{type(system).__name__} has no {accessor}()"
            got = getattr(system, accessor)()
            assert got.get_name() == port.get_name() and got.get_index() == port.get_index(), \
                f"{accessor}() returned port {got.get_name()!r}"


def _scalar_conversion_as_declared(system, recipe):
    """Each declared scalar type converts, keeps the ports and evaluates every output at the
    recipe's inputs; each undeclared one raises RuntimeError."""
    declared = declared_scalar_types(system)
    assert "float" in declared
    for scalar, convert, T in (("AutoDiffXd", system.ToAutoDiffXd, AutoDiffXd),
                               ("Expression", system.ToSymbolic, Expression)):
        if scalar in declared:
            converted = convert()
            assert [p.get_name() for p in _ports(converted, "input")] == \
                [p.get_name() for p in _ports(system, "input")]
            assert [p.get_name() for p in _ports(converted, "output")] == \
                [p.get_name() for p in _ports(system, "output")]
            context = converted.CreateDefaultContext()
            for port in _ports(converted, "input"):
                value = recipe.inputs.get(port.get_name(), np.zeros(port.size()))
                port.FixValue(context, np.array([T(float(v)) for v in np.ravel(value)]))
            for port in _ports(converted, "output"):
                assert port.Eval(context).shape == (port.size(),), f"{scalar} {port.get_name()}"
        else:
            with pytest.raises(RuntimeError, match="does not support scalar conversion"):
                convert()


def _help_shows_the_constructor(obj):
    """A template's ``help()`` shows the real signature and a constructor docstring."""
    if isinstance(obj, TemplateSystem):
        cls = obj[float]
        assert cls.__doc__ and ".. pydrake_system::" in cls.__doc__
        assert str(inspect.signature(cls)) != "(*args, **kwargs)", "constructor signature hidden"
        assert cls.__init__.__doc__, "no constructor docstring"


@pytest.mark.parametrize("public_name", sorted(DISCOVERED))
def test_public_system_conforms_to_drake_conventions(public_name):
    recipe = RECIPES.get(public_name)
    assert recipe is not None, (f"{public_name} is a public system of drake_pio without a "
                                "construction recipe in tests/test_conformance.py RECIPES")
    _help_shows_the_constructor(DISCOVERED[public_name])
    system = recipe.make()
    assert system.get_name() == "", f"default name should be empty, got {system.get_name()!r}"
    _ports_match_block(system)
    _accessor_per_port(system)
    _estimates_have_no_feedthrough(system)
    _scalar_conversion_as_declared(system, recipe)
    _two_unnamed_in_one_builder(recipe)


def _duffing_measured_through_a_sine():
    """A plant whose output is not affine in the state, ``y = sin x1`` (ẍ = −x − x³ + u): the
    observer's ŷ = C h(x̂, u) is then the Python output model."""
    from pydrake.symbolic import Variable, sin
    from pydrake.systems.primitives import SymbolicVectorSystem
    x1, x2, u = Variable("x1"), Variable("x2"), Variable("u")
    plant = SymbolicVectorSystem(state=[x1, x2], input=[u], dynamics=[x2, -x1 - x1 ** 3 + u],
                                 output=[sin(x1)])
    return plant, plant.CreateDefaultContext()


OWN_PLANT_VARIANTS = {
    # continuous, the Python model copy as core (float only)
    "pio_python_core": lambda: _own_plant_pio(implementation="python"),
    # measurement_policy="trust": no measurement_valid port
    "pio_trust": lambda: _own_plant_pio(measurement_policy="trust"),
    # the unknown input on the only input port: no known input, no observed_system_input
    "pio_no_known_input": lambda: _own_plant_pio(disturbance_port="tau"),
    "pio_non_affine_output": lambda: drake_pio.pi_observer_from_system(
        *_duffing_measured_through_a_sine(), q=1e4),
    "api_no_known_input": lambda: _own_plant_api(disturbance_port="tau"),
}


@pytest.mark.parametrize("variant", sorted(OWN_PLANT_VARIANTS))
def test_own_plant_observer_variants_conform(variant):
    """The own-plant observers' other realisations and port sets pass the same checks (the
    ``(optional)`` ports of their block may be absent, no other one)."""
    recipe = Recipe(OWN_PLANT_VARIANTS[variant], step=2e-2)
    system = recipe.make()
    assert system.get_name() == ""
    _ports_match_block(system)
    _accessor_per_port(system)
    _estimates_have_no_feedthrough(system)
    _scalar_conversion_as_declared(system, recipe)
    _two_unnamed_in_one_builder(recipe)


def test_own_plant_observers_declare_their_scalar_types():
    """The C++ core with an affine output model converts as the pendulum does (all three); the
    Python core, the Python output model and the Advanced PI-Observer are float only."""
    assert _own_plant_pio().scalar_types == ("float", "AutoDiffXd", "Expression")
    assert _own_plant_pio(time_period=1e-3).scalar_types == ("float",)
    assert _own_plant_pio(implementation="python").scalar_types == ("float",)
    assert drake_pio.pi_observer_from_system(*_duffing_measured_through_a_sine(),
                                             q=1e4).scalar_types == ("float",)
    assert _own_plant_api().scalar_types == ("float",)


def test_own_plant_observers_keep_a_given_name_and_refuse_a_bad_one():
    assert _own_plant_pio(name="pendulum_observer").get_name() == "pendulum_observer"
    assert _own_plant_api(name="pendulum_api").get_name() == "pendulum_api"
    for make in (_own_plant_pio, _own_plant_api):
        with pytest.raises(ValueError, match="non-empty"):
            make(name="")
        with pytest.raises(TypeError, match="must be a str or None"):
            make(name=3)


def test_nonlinear_advanced_observer_class_refuses_the_other_realisation():
    """The public class is the discrete realisation; continuous parameters on it would leave
    its continuous state without derivatives, so it refuses them and names the factory."""
    from drake_pio.systems.advanced_from_system import NonlinearAdvancedPIObserver
    discrete = _own_plant_api(time_period=1e-3)
    continuous = _own_plant_api()
    with pytest.raises(ValueError, match="continuous realisation.*advanced_pi_observer_from_system"):
        NonlinearAdvancedPIObserver(continuous.extended_plant, continuous.parameters,
                                    continuous.lattice, continuous.gains)
    with pytest.raises(ValueError, match="one gain per lattice point"):
        NonlinearAdvancedPIObserver(discrete.extended_plant, discrete.parameters,
                                    discrete.lattice, discrete.gains[:1])


def test_every_recipe_names_a_discovered_public_system():
    stale = sorted(set(RECIPES) - set(DISCOVERED))
    assert not stale, f"recipes for names the package does not export as systems: {stale}"


def test_discovery_finds_the_known_families():
    for name in ("ElasticBeam", "FlexibleJointArm", "SpringChain", "HydraulicCylinder",
                 "ProportionalValve", "ValveInverse", "ExactLinearizingFeedback",
                 "HydraulicLinearizingFeedback", "VirtualPositionSensor", "ValveFlowModel",
                 "ArmCoordinateMaps", "SpringChainEstimateMaps", "PIObserver",
                 "LuenbergerObserver", "make_pi_observer_from_q", "AdvancedPIObserver"):
        assert name in DISCOVERED, f"discovery missed {name}"


def test_a_user_name_is_kept_and_a_bad_one_refused():
    from drake_pio.systems.flexible_joint_arm import FlexibleJointArm
    assert FlexibleJointArm(name="arm").get_name() == "arm"
    assert FlexibleJointArm(name="arm").ToAutoDiffXd().get_name() == "arm"
    with pytest.raises(ValueError, match="non-empty"):
        FlexibleJointArm(name="")
    with pytest.raises(TypeError, match="must be a str or None"):
        FlexibleJointArm(name=3)


def test_efl_feedback_autodiff_matches_finite_differences():
    from pydrake.systems.primitives import Linearize
    fb = _efl_feedback()
    context = fb.CreateDefaultContext()
    x, v = np.array([0.1, 0.2, 0.3, 0.4]), np.array([0.5])
    fb.get_plant_state_input_port().FixValue(context, x)
    fb.get_linearized_input_input_port().FixValue(context, v)
    u = fb.get_control_output_port().Eval(context)
    D = Linearize(fb, context, equilibrium_check_tolerance=np.inf).D()
    eps = 1e-6
    for k in range(4):
        c2 = fb.CreateDefaultContext()
        fb.get_plant_state_input_port().FixValue(c2, x + eps * np.eye(4)[k])
        fb.get_linearized_input_input_port().FixValue(c2, v)
        fd = (fb.get_control_output_port().Eval(c2) - u) / eps
        assert fd[0] == pytest.approx(D[0, k], rel=1e-4, abs=1e-6)


def test_arm_external_torque_is_optional():
    arm = _arm()
    context = arm.CreateDefaultContext()
    arm.get_control_input_port().FixValue(context, [0.0])
    context.SetContinuousState([0.3, 0.0, 0.3, 0.0])
    unconnected = arm.EvalTimeDerivatives(context).CopyToVector()
    arm.get_external_torque_input_port().FixValue(context, [0.0])
    assert np.array_equal(arm.EvalTimeDerivatives(context).CopyToVector(), unconnected)
    arm.get_external_torque_input_port().FixValue(context, [1.0])
    assert arm.EvalTimeDerivatives(context).CopyToVector()[1] > unconnected[1]


def _extended_state_observer():
    """A plant-agnostic observer: the ADRC extended-state observer, a PIObserver on the double
    integrator y'' = u + d_total with every extended pole at -20 rad/s (d_total lumps the
    unknown dynamics -4y - 0.4y' and the load)."""
    from drake_pio.systems.observers import PIObserver
    A0, B0, C0 = np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]])
    model = drake_pio.extended_model(A0, B0, C0, B0)
    L = drake_pio.luenberger_gain_place(model.A_e, model.C_e, [-20.0] * 3)
    return PIObserver(A0, B0, C0, B0, L)


def test_five_unnamed_observers_of_mixed_kinds_on_one_plant():
    """PIObserver continuous and discrete, LuenbergerObserver, AdvancedPIObserver and a
    plant-agnostic extended-state observer, all unnamed, on one oscillator with a load."""
    from pydrake.systems.primitives import ConstantVectorSource, LinearSystem
    builder = DiagramBuilder()
    plant = builder.AddSystem(LinearSystem(A, np.hstack([B, N]), C, np.zeros((1, 2))))
    load = 0.5
    u = builder.AddSystem(ConstantVectorSource([0.0, load]))          # u = 0, d = 0.5
    builder.Connect(u.get_output_port(), plant.get_input_port())
    zero = builder.AddSystem(ConstantVectorSource([0.0]))
    # the adaptive observer's lattice kept where every member converges within the 5 s run
    observers = [_pio(), _pio_discrete(), _luenberger(), _advanced(q_range=(1e4, 1e8)),
                 _extended_state_observer()]
    for obs in observers:
        builder.AddSystem(obs)
        builder.Connect(zero.get_output_port(), obs.get_observed_system_input_input_port())
        builder.Connect(plant.get_output_port(), obs.get_observed_system_output_input_port())
    assert len({obs.get_name() for obs in observers}) == 5
    simulator = Simulator(builder.Build())
    simulator.AdvanceTo(5.0)
    root = simulator.get_context()
    x = plant.GetMyContextFromRoot(root).get_continuous_state_vector().CopyToVector()
    for k, obs in enumerate(observers):
        x_hat = obs.get_estimated_state_output_port().Eval(obs.GetMyContextFromRoot(root))
        if k == 2:      # the Luenberger observer has no d-state: the load biases its estimate
            assert np.all(np.isfinite(x_hat)) and not np.allclose(x_hat, x, atol=2e-2)
        else:
            assert np.allclose(x_hat, x, atol=2e-2), f"{type(obs).__name__}: {x_hat}, x = {x}"
    d_hat = [obs.get_estimated_disturbance_output_port().Eval(obs.GetMyContextFromRoot(root))[0]
             for obs in (observers[0], observers[1], observers[3])]
    assert np.allclose(d_hat, load, atol=5e-2), d_hat


def test_efl_loop_linearizes_to_an_integrator_chain():
    """Arm + linearizing feedback (3.3) as one diagram: Drake's Linearize (AutoDiffXd through the
    diagram's converter) at the rest state gives x' = A x + B v with A nilpotent (A^4 = 0: the
    chain of four integrators (3.2) in the coordinates z = T(x))."""
    from pydrake.systems.primitives import Linearize
    builder = DiagramBuilder()
    arm = builder.AddSystem(_arm())
    fb = builder.AddSystem(_efl_feedback())
    builder.Connect(arm.get_state_output_port(), fb.get_plant_state_input_port())
    builder.Connect(fb.get_control_output_port(), arm.get_control_input_port())
    builder.ExportInput(fb.get_linearized_input_input_port(), "v")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.get_input_port().FixValue(context, [0.0])
    linear = Linearize(diagram, context)
    A = linear.A()
    assert np.abs(np.linalg.matrix_power(A, 4)).max() < 1e-6 * max(1.0, np.abs(A).max()) ** 4
    assert np.linalg.matrix_rank(np.linalg.matrix_power(A, 3), tol=1e-6) == 1


@pytest.mark.parametrize("loop", ["arm", "chain", "hydraulic", "virtual_sensor", "demo"])
def test_the_library_builders_name_every_subsystem(loop):
    """The library's own diagrams keep readable names: no subsystem carries Drake's
    ``Class@address`` default (the builders pass names)."""
    module = importlib.import_module(f"drake_pio.builders.{loop}")
    config = {"arm": "ArmLoopConfig", "chain": "ChainLoopConfig", "hydraulic": "HydraulicLoopConfig",
              "virtual_sensor": "VirtualSensorLoopConfig", "demo": "PIObserverDemo"}[loop]
    built = getattr(module, f"make_{loop}_diagram")(getattr(module, config)())
    diagram = getattr(built, "diagram", built)

    def names(system):
        yield system.get_name()
        if hasattr(system, "GetSystems"):
            for sub in system.GetSystems():
                yield from names(sub)
    unnamed = [n for n in names(diagram) if "@" in n or not n]
    assert not unnamed, f"{loop}: subsystems with Drake's default name: {unnamed}"
