"""What every scenario shares: simulator settings, seeded noise, logging, and a fault guard.

One place for the integrator choice, the seeding rule (seed first, then set initial
conditions; state set on a given simulator's context is kept) and the finiteness checks:
the per-step monitor, the derivative check after ``Initialize()`` and the probe after an
integrator failure (docs/decisions/observers.md).
"""


import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import (ApplySimulatorConfig, GetIntegrationSchemes, Simulator,
                                      SimulatorConfig)
from pydrake.systems.framework import Diagram, EventStatus, PortDataType
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, RandomSource

from ._validation import as_real, as_seed, as_vector
from .errors import NonFiniteError


@dataclass
class SimulatorSettings:
    """Simulator settings of a scenario (a nested field of every scenario dataclass).

    Attributes
    ----------
    duration : float
        Simulated time, s.
    integrator : str
        A Drake scheme name (``GetIntegrationSchemes()``).  Default ``runge_kutta3``, Drake's
        own default: measured faster than ``radau3`` on the stiff beam loop and on the pendulum
        at q = 1e12 and 1e20, and it does not stall at the thesis's highest q = 1e30, where
        ``radau3``'s step collapses (docs/decisions/observers.md).  Scenario files name their
        scheme explicitly.
    accuracy : float
        Target accuracy of error-controlled integration (set on the context, as Drake needs).
    max_step : float
        Largest step, s (and the step of fixed-step integration).
    fixed_step : bool
        Fixed-step integration when True.
    seed : int
        Seed of every random source in the diagram.
    wall_clock_limit : float
        Wall-clock budget, s; exceeded -> ``TimeoutError``.
    """

    duration: float = 1.0
    integrator: str = "runge_kutta3"
    accuracy: float = 1e-6
    max_step: float = 1e-3
    fixed_step: bool = False
    seed: int = 0
    wall_clock_limit: float = 600.0

    def validate(self) -> "SimulatorSettings":
        as_real("simulator.duration", self.duration, low=0.0, low_open=True)
        as_real("simulator.accuracy", self.accuracy, low=0.0, low_open=True)
        as_real("simulator.max_step", self.max_step, low=0.0, low_open=True)
        as_real("simulator.wall_clock_limit", self.wall_clock_limit, low=0.0, low_open=True)
        schemes = GetIntegrationSchemes()
        if self.integrator not in schemes:
            raise ValueError(f"simulator.integrator must be one of {sorted(schemes)}, "
                             f"got {self.integrator!r}")
        as_seed("simulator.seed", self.seed)
        return self


def _leaf_systems(system, root_context):
    """Every leaf system under ``system`` (nested diagrams walked) with its context in ``root_context``."""
    for sub in system.GetSystems():
        if isinstance(sub, Diagram):
            yield from _leaf_systems(sub, root_context)
        else:
            yield sub, sub.GetMyContextFromRoot(root_context)


def _path_in(diagram, sub) -> str:
    """``sub``'s path below ``diagram`` (``pi_observer::observer_core``)."""
    full, root = sub.GetSystemPathname(), diagram.GetSystemPathname()
    return full[len(root) + 2:] if full.startswith(root + "::") else full


def _non_finite_entries(values) -> list[int]:
    return np.flatnonzero(~np.isfinite(values))[:5].tolist()


def _vector_inputs(system, context):
    """``(name, value)`` of every connected vector input port of a leaf ``system``."""
    for i in range(system.num_input_ports()):
        port = system.get_input_port(i)
        if port.get_data_type() == PortDataType.kVectorValued and port.HasValue(context):
            yield port.get_name(), np.asarray(port.Eval(context), dtype=float)


def _first_non_finite_subsystem(diagram, context) -> str:
    """Name the subsystem whose state holds the first non-finite value (only on failure)."""
    for sub, sub_ctx in _leaf_systems(diagram, context):
        xc = sub_ctx.get_continuous_state_vector().CopyToVector()
        if xc.size and not np.all(np.isfinite(xc)):
            return f"{_path_in(diagram, sub)} (continuous state {_non_finite_entries(xc)})"
        for g in range(sub_ctx.num_discrete_state_groups()):
            xd = sub_ctx.get_discrete_state(g).CopyToVector()
            if xd.size and not np.all(np.isfinite(xd)):
                return f"{_path_in(diagram, sub)} (discrete state group {g})"
    return "unknown subsystem"


def non_finite_derivative_report(diagram, root_context) -> str | None:
    """Describe the first leaf system whose time derivative is NaN/inf at ``root_context``, or None.

    Names the system by its path, the non-finite derivative entries, the time, and every
    non-finite vector input port of that system (the port a NaN arrived through).  This is
    the check that keeps non-finite values away from Drake's implicit integrators, whose
    finite-difference Jacobian crashes on them (docs/decisions/observers.md).
    """
    t = root_context.get_time()
    for sub, sub_ctx in _leaf_systems(diagram, root_context):
        if sub_ctx.num_continuous_states() == 0:
            continue
        xdot = sub.EvalTimeDerivatives(sub_ctx).CopyToVector()
        if np.all(np.isfinite(xdot)):
            continue
        bad_inputs = [f"{name} = {value.tolist()}" for name, value in _vector_inputs(sub, sub_ctx)
                      if not np.all(np.isfinite(value))]
        where = f"; non-finite input port(s): {', '.join(bad_inputs)}" if bad_inputs else \
            "; all its inputs are finite, so the system's own dynamics made it"
        return (f"non-finite derivative at t = {t:.6g} s in {_path_in(diagram, sub)} "
                f"(derivative entries {_non_finite_entries(xdot)}){where}")
    return None


def _probe_after(diagram, root_context, steps=(1e-12, 1e-10, 1e-8, 1e-6, 1e-4, 1e-3)) -> str | None:
    """Look for a non-finite derivative at ``t`` and just after it, on an Euler-extrapolated state.

    Used after Drake's integrator gave up or the budget ran out: the failing derivative lies in
    the step the integrator could not take, after the last accepted state.
    """
    report = non_finite_derivative_report(diagram, root_context)
    if report is not None:
        return report
    t = root_context.get_time()
    xc = root_context.get_continuous_state_vector().CopyToVector()
    if xc.size == 0:
        return None
    xdot = diagram.EvalTimeDerivatives(root_context).CopyToVector()
    probe = root_context.Clone()
    for h in steps:
        probe.SetTime(t + h)
        probe.SetContinuousState(xc + h * xdot)
        report = non_finite_derivative_report(diagram, probe)
        if report is not None:
            return report
    return None


_STUCK_STEP = 1e-12    # a step shorter than this (relative to max(1, |t|)) makes no progress
_STUCK_STEPS = 100     # that many in a row: probe the derivatives for a NaN/inf


def _state_is_finite(context) -> bool:
    xc = context.get_continuous_state_vector().CopyToVector()
    if not np.all(np.isfinite(xc)):
        return False
    dstate = context.get_discrete_state()
    for g in range(dstate.num_groups()):
        if not np.all(np.isfinite(dstate.get_vector(g).CopyToVector())):
            return False
    return True


def _numeric_values(context) -> list[np.ndarray]:
    """Continuous state, each discrete group and each numeric parameter of ``context``, as copies."""
    values = [context.get_continuous_state_vector().CopyToVector()]
    values += [context.get_discrete_state(g).CopyToVector()
               for g in range(context.num_discrete_state_groups())]
    values += [context.get_numeric_parameter(i).CopyToVector()
               for i in range(context.num_numeric_parameter_groups())]
    return values


def _set_numeric_values(context, values) -> None:
    context.SetContinuousState(values[0])
    ng = context.num_discrete_state_groups()
    for g in range(ng):
        context.SetDiscreteState(g, values[1 + g])
    for i in range(context.num_numeric_parameter_groups()):
        context.get_mutable_numeric_parameter(i).SetFromVector(values[1 + ng + i])


def _differs(a, b) -> np.ndarray:
    """Entries of ``a`` and ``b`` that differ, bit for bit (NaN equal to NaN)."""
    return ~((a == b) | (np.isnan(a) & np.isnan(b)))


def seed_keeping_user_state(diagram, context, seed: int) -> None:
    """Seed every random source of ``diagram`` from ``seed`` without losing state the user set.

    Drake's ``SetRandomContext`` resets *all* state and parameters to their default or
    random values, so a θ = 1.0 set on the simulator's context would
    come back as 0.0.  Here every numeric entry (continuous state, discrete state, numeric
    parameters) that differs from the diagram's default is put back after seeding.

    Raises
    ------
    ValueError
        When an entry the user set is one that seeding draws at random (it differs between
        two seeds): the two wishes conflict.  The message says how to set initial
        conditions after seeding (``set_initial_conditions=``).
    """
    default = diagram.CreateDefaultContext()
    user, base = _numeric_values(context), _numeric_values(default)
    changed = [_differs(u, b) for u, b in zip(user, base)]
    if any(c.any() for c in changed):
        other = default.Clone()
        diagram.SetRandomContext(default, RandomGenerator(int(seed)))
        diagram.SetRandomContext(other, RandomGenerator(int(seed) + 1))
        drawn = [_differs(a, b) for a, b in zip(_numeric_values(default), _numeric_values(other))]
        if any((c & d).any() for c, d in zip(changed, drawn)):
            raise ValueError(
                f"{diagram.get_name() or 'diagram'}: the simulator's context holds state you set "
                f"that seeding (seed {seed}) draws at random; set it after seeding instead: "
                f"run_simulation(..., set_initial_conditions=lambda root_context: ...), which "
                f"runs after the random sources are seeded")
    diagram.SetRandomContext(context, RandomGenerator(int(seed)))
    if any(c.any() for c in changed):
        seeded = _numeric_values(context)
        _set_numeric_values(context, [np.where(c, u, s) for c, u, s in zip(changed, user, seeded)])


def _as_settings(settings, duration, seed, wall_clock_limit):
    """``(SimulatorConfig, duration, seed, wall_clock_limit)`` from either settings type."""
    if isinstance(settings, SimulatorSettings):
        extra = {k: v for k, v in dict(duration=duration, seed=seed,
                                       wall_clock_limit=wall_clock_limit).items() if v is not None}
        if extra:
            raise TypeError(f"run_simulation: {sorted(extra)} are fields of SimulatorSettings; "
                            f"set them there (keywords are for a SimulatorConfig)")
        settings.validate()
        config = SimulatorConfig(integration_scheme=settings.integrator,
                                 max_step_size=settings.max_step, accuracy=settings.accuracy,
                                 use_error_control=not settings.fixed_step,
                                 target_realtime_rate=0.0, publish_every_time_step=False)
        return config, settings.duration, settings.seed, settings.wall_clock_limit
    if isinstance(settings, SimulatorConfig):
        if duration is None:
            raise TypeError("run_simulation: with a SimulatorConfig, pass duration= (s)")
        checked = SimulatorSettings(duration=duration, integrator=settings.integration_scheme,
                                    accuracy=settings.accuracy, max_step=settings.max_step_size,
                                    seed=0 if seed is None else seed,
                                    wall_clock_limit=600.0 if wall_clock_limit is None
                                    else wall_clock_limit).validate()
        return settings, checked.duration, checked.seed, checked.wall_clock_limit
    raise TypeError(f"run_simulation: settings must be a SimulatorSettings or a pydrake "
                    f"SimulatorConfig, got {type(settings).__name__}")


def run_simulation(diagram, settings, *, set_initial_conditions=None,
                   simulator: Simulator | None = None, duration: float | None = None,
                   seed: int | None = None, wall_clock_limit: float | None = None) -> Simulator:
    """Simulate ``diagram`` and return the simulator (its context holds the logs).

    Parameters
    ----------
    diagram : Diagram
    settings : SimulatorSettings or pydrake.systems.analysis.SimulatorConfig
        A ``SimulatorConfig`` is applied as given with ``ApplySimulatorConfig`` (its
        ``accuracy`` is also set on the context, which Drake's error control needs); then
        ``duration`` (s) is required and ``seed`` (default 0) and ``wall_clock_limit``
        (s, default 600) are keywords.
    set_initial_conditions : callable(root_context), optional
        Runs after seeding, before ``Initialize()``.
    simulator : Simulator, optional
        Use this simulator (e.g. to read its context afterwards).  State the user set on its
        context is kept through seeding (:func:`seed_keeping_user_state`).

    Order: seed every random source, *then* call
    ``set_initial_conditions(root_context)``, configure the integrator, set the context's
    accuracy, ``Initialize()``, check every derivative, advance to ``duration``.

    A monitor checks after every step that all continuous and discrete state is finite, that
    steps still advance time (100 steps in a row shorter than 1e-12 s make it probe the
    derivatives) and that the wall-clock budget holds.  Right after ``Initialize()`` every continuous
    subsystem's derivative is checked, so that no NaN/inf reaches Drake's implicit
    integrators (they crash on one at the first step); when Drake's integrator gives up, or the
    budget runs out, the derivatives just after the last accepted step are probed, so a NaN
    derivative is reported as such (docs/decisions/observers.md).

    Raises
    ------
    NonFiniteError
        With the time and the subsystem whose state or derivative became NaN/inf (and the
        non-finite input port).
    TimeoutError
        When the wall-clock budget is exceeded.
    ValueError
        State set on ``simulator``'s context conflicts with seeding (message says what to do).
    TypeError
        ``settings`` of another type, or keywords that belong in ``SimulatorSettings``.
    """
    config, end_time, seed, limit = _as_settings(settings, duration, seed, wall_clock_limit)
    sim = simulator or Simulator(diagram)
    ctx = sim.get_mutable_context()
    name = diagram.get_name() or "diagram"
    if simulator is None:
        diagram.SetRandomContext(ctx, RandomGenerator(int(seed)))
    else:
        seed_keeping_user_state(diagram, ctx, seed)
    if set_initial_conditions is not None:
        set_initial_conditions(ctx)
    ApplySimulatorConfig(config, sim)
    ctx.SetAccuracy(config.accuracy)
    failure: dict = {}
    start = time.perf_counter()
    progress = {"t": -np.inf, "stuck": 0}

    def monitor(context):
        t = context.get_time()
        if t - progress["t"] <= _STUCK_STEP * max(1.0, abs(t)):
            progress["stuck"] += 1      # RK3 on a NaN derivative: steps that do not advance
            if progress["stuck"] >= _STUCK_STEPS:
                progress["stuck"] = 0
                report = _probe_after(diagram, context)
                if report is not None:
                    failure["error"] = NonFiniteError(
                        f"{name}: {report} (the integrator's steps stopped advancing at t = {t:.6g} s)")
                    return EventStatus.Failed(None, str(failure["error"]))
        else:
            progress["t"], progress["stuck"] = t, 0
        if not _state_is_finite(context):
            failure["error"] = NonFiniteError(
                f"{name}: state became non-finite at t = "
                f"{context.get_time():.6g} s in {_first_non_finite_subsystem(diagram, context)}")
            return EventStatus.Failed(None, str(failure["error"]))
        if time.perf_counter() - start > limit:
            failure["error"] = TimeoutError(
                f"{name}: wall-clock budget of {limit:g} s exceeded at "
                f"t = {context.get_time():.6g} s of {end_time:g} s")
            return EventStatus.Failed(None, str(failure["error"]))
        return EventStatus.DidNothing()

    sim.set_monitor(monitor)
    try:
        sim.Initialize()
        report = non_finite_derivative_report(diagram, ctx)
        if report is not None:
            raise NonFiniteError(f"{name}: {report}")
        sim.AdvanceTo(end_time)
    except RuntimeError as e:
        error = failure.get("error")
        if not isinstance(error, NonFiniteError):
            report = _probe_after(diagram, ctx)
            if report is not None:
                raise NonFiniteError(f"{name}: {report} (Drake's integrator stopped at t = "
                                     f"{ctx.get_time():.6g} s: {str(error or e)[:200]})") from e
        if error is not None:
            raise error from e
        raise
    finally:
        sim.clear_monitor()
    return sim


def add_measurement_noise(builder, port, std, sampling_period: float, name: str = "measurement_noise"):
    """Add ``y + diag(std) w`` with ``w ~ N(0, I)`` held for ``sampling_period``; return the noisy port.

    Parameters
    ----------
    builder : DiagramBuilder
    port : OutputPort
        The clean signal, of size n.
    std : array_like, shape (n,) or scalar
        Standard deviation per channel, in the signal's units. All zero: no noise system is
        added and ``port`` is returned.
    sampling_period : float
        Hold period of the noise samples, s (> 0).
    name : str
        Name prefix of the added systems.
    """
    size = port.size()
    std = np.broadcast_to(np.asarray(std, dtype=float), (size,)).copy()
    as_vector(f"{name} std", std, size)
    if np.any(std < 0):
        raise ValueError(f"{name} std must be >= 0, got {std}")
    if not np.any(std):
        return port
    period = as_real(f"{name} sampling_period", sampling_period, low=0.0, low_open=True)
    source = builder.AddNamedSystem(f"{name}_source", RandomSource(
        RandomDistribution.kGaussian, num_outputs=size, sampling_interval_sec=period))
    gain = builder.AddNamedSystem(f"{name}_gain", Gain(k=std))
    adder = builder.AddNamedSystem(f"{name}_adder", Adder(2, size))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(gain.get_output_port(), adder.get_input_port(1))
    return adder.get_output_port()


def add_logger(builder, port, name: str, publish_period: float = 0.0):
    """Log ``port`` (every step when ``publish_period == 0``, else periodically); return the sink."""
    sink = LogVectorOutput(port, builder, publish_period) if publish_period > 0 \
        else LogVectorOutput(port, builder)
    sink.set_name(name)
    return sink


def log_arrays(sink, root_context) -> tuple[np.ndarray, np.ndarray]:
    """``(t, X)`` of a logger: ``t`` shape (N,), ``X`` shape (N, size)."""
    log = sink.FindLog(root_context)
    return log.sample_times().copy(), log.data().T.copy()
