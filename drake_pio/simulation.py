"""What every scenario shares: simulator settings, seeded noise, logging, and a fault guard.

One place for the integrator choice (Drake's ``SimulatorConfig``,
docs/decisions/scenario-files.md), the seeding rule (seed first, then set initial
conditions; state set on a given simulator's context is kept) and the finiteness checks:
the per-step monitor, the derivative check after ``Initialize()`` and the probe after an
integrator failure (docs/decisions/observers.md).
"""


import contextlib
import contextvars
import copyreg
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import (ApplySimulatorConfig, GetIntegrationSchemes, Simulator,
                                      SimulatorConfig)
from pydrake.systems.framework import Diagram, EventStatus, PortDataType
from pydrake.systems.primitives import Adder, Gain, LogVectorOutput, Multiplexer, RandomSource

from ._validation import all_finite, as_real, as_seed, as_vector
from .errors import NonFiniteError


def default_simulator_config() -> SimulatorConfig:
    """Drake's ``SimulatorConfig`` with the library's defaults: error-controlled
    ``runge_kutta3`` at accuracy 1e-6 and steps of at most 1 ms.

    ``runge_kutta3`` is also Drake's default scheme: measured faster than ``radau3`` on the stiff
    beam loop and on the pendulum at q = 1e12 and 1e20, and it does not stall at the thesis's
    highest q = 1e30, where ``radau3``'s step collapses (docs/decisions/observers.md).  The
    accuracy and step are tighter than Drake's (1e-4, 0.1 s) because the observers' poles reach
    thousands of rad/s.  Scenario files name their scheme explicitly
    (docs/decisions/scenario-files.md).
    """
    return SimulatorConfig(integration_scheme="runge_kutta3", max_step_size=1e-3, accuracy=1e-6,
                           use_error_control=True, target_realtime_rate=0.0,
                           publish_every_time_step=False)


def simulator_config_fields(config: SimulatorConfig) -> dict:
    """The fields of a ``SimulatorConfig`` as a plain dict (its YAML form)."""
    return {f.name: getattr(config, f.name) for f in SimulatorConfig.__fields__}


def _simulator_config_from_fields(fields: dict) -> SimulatorConfig:
    return SimulatorConfig(**fields)


# pydrake's SimulatorConfig does not pickle; scenario configs cross process pools (sweeps,
# families of runs), so it is pickled field by field (docs/decisions/scenario-files.md).
copyreg.pickle(SimulatorConfig,
               lambda config: (_simulator_config_from_fields, (simulator_config_fields(config),)))


@dataclass(eq=False)
class SimulatorSettings:
    """Simulator settings of a scenario (the ``simulator:`` block of every scenario file).

    Drake's own ``SimulatorConfig`` (applied with ``ApplySimulatorConfig``) under ``config``,
    and beside it what a run needs that Drake's struct does not hold
    (docs/decisions/scenario-files.md)::

        simulator:
          duration: 2.0
          seed: 0
          wall_clock_limit: 600.0
          config: {integration_scheme: radau3, accuracy: 1.0e-3, max_step_size: 1.0e-3,
                   use_error_control: true}

    Attributes
    ----------
    duration : float
        Simulated time, s, from ``config.start_time``.
    seed : int
        Seed of every random source in the diagram.
    wall_clock_limit : float
        Wall-clock budget, s; exceeded -> ``TimeoutError``.
    config : pydrake.systems.analysis.SimulatorConfig
        Drake's integrator settings with Drake's field names: ``integration_scheme``
        (``GetIntegrationSchemes()``), ``max_step_size`` (s; the step itself when
        ``use_error_control`` is false), ``accuracy`` (also set on the context, as Drake's
        error control needs), ``use_error_control``, ``start_time`` (s),
        ``target_realtime_rate`` and ``publish_every_time_step``.  Fields a file leaves out
        keep :func:`default_simulator_config`'s values.
    """

    duration: float = 1.0
    seed: int = 0
    wall_clock_limit: float = 600.0
    config: SimulatorConfig = field(default_factory=default_simulator_config)

    __hash__ = None   # mutable, compared by value (as a dataclass with eq=True would be)

    def __eq__(self, other):
        """Equal fields, the ``SimulatorConfig`` compared field by field (pydrake's has no ``==``)."""
        if not isinstance(other, SimulatorSettings):
            return NotImplemented
        return ((self.duration, self.seed, self.wall_clock_limit,
                 simulator_config_fields(self.config))
                == (other.duration, other.seed, other.wall_clock_limit,
                    simulator_config_fields(other.config)))

    def validate(self) -> "SimulatorSettings":
        as_real("simulator.duration", self.duration, low=0.0, low_open=True)
        as_real("simulator.wall_clock_limit", self.wall_clock_limit, low=0.0, low_open=True)
        as_seed("simulator.seed", self.seed)
        if not isinstance(self.config, SimulatorConfig):
            raise TypeError(f"simulator.config must be a pydrake SimulatorConfig, got "
                            f"{type(self.config).__name__}")
        c = self.config
        as_real("simulator.config.accuracy", c.accuracy, low=0.0, low_open=True)
        as_real("simulator.config.max_step_size", c.max_step_size, low=0.0, low_open=True)
        as_real("simulator.config.start_time", c.start_time)
        as_real("simulator.config.target_realtime_rate", c.target_realtime_rate, low=0.0)
        schemes = GetIntegrationSchemes()
        if c.integration_scheme not in schemes:
            raise ValueError(f"simulator.config.integration_scheme must be one of "
                             f"{sorted(schemes)}, got {c.integration_scheme!r}")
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
        if xc.size and not all_finite(xc):
            return f"{_path_in(diagram, sub)} (continuous state {_non_finite_entries(xc)})"
        for g in range(sub_ctx.num_discrete_state_groups()):
            xd = sub_ctx.get_discrete_state(g).CopyToVector()
            if xd.size and not all_finite(xd):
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
        if all_finite(xdot):
            continue
        bad_inputs = [f"{name} = {value.tolist()}" for name, value in _vector_inputs(sub, sub_ctx)
                      if not all_finite(value)]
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


def _finite_state_check(diagram, root_context):
    """A function of no arguments: True while every continuous and discrete state entry of
    ``root_context`` is finite — the monitor's check at each step.

    It reads numpy views of the leaf contexts' state vectors, taken once, so a step costs one
    concatenation and one test instead of a copy per group through pybind: 5–7 µs against
    15 µs per step on the closed loops of ``drake-pio bench`` (docs/decisions/reproduce-speed.md).
    A leaf whose continuous state is not a ``BasicVector`` (no view to take) makes it copy the
    whole state at each step instead.  The test is :func:`~drake_pio._validation.all_finite`
    (a Python sum for a small state).
    """
    views = []
    for _, sub_ctx in _leaf_systems(diagram, root_context):
        if sub_ctx.num_continuous_states():
            xc = sub_ctx.get_continuous_state_vector()
            if not hasattr(xc, "get_value"):
                return lambda: _state_is_finite(root_context)
            views.append(xc.get_value())
        views += [sub_ctx.get_discrete_state(g).get_value()
                  for g in range(sub_ctx.num_discrete_state_groups())]
    views = [v for v in views if v.size]
    if not views:
        return lambda: True
    concatenate = np.concatenate
    return lambda: all_finite(concatenate(views))


def _state_is_finite(context) -> bool:
    """Every continuous and discrete state entry of ``context`` finite, from copies of the state
    (the fallback of :func:`_finite_state_check`)."""
    dstate = context.get_discrete_state()
    return all_finite(np.concatenate([context.get_continuous_state_vector().CopyToVector()]
                                     + [dstate.value(g) for g in range(dstate.num_groups())]))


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


def _as_settings(settings, duration, seed, wall_clock_limit) -> SimulatorSettings:
    """A validated :class:`SimulatorSettings` from either settings type."""
    if isinstance(settings, SimulatorSettings):
        extra = {k: v for k, v in dict(duration=duration, seed=seed,
                                       wall_clock_limit=wall_clock_limit).items() if v is not None}
        if extra:
            raise TypeError(f"run_simulation: {sorted(extra)} are fields of SimulatorSettings; "
                            f"set them there (keywords are for a SimulatorConfig)")
        return settings.validate()
    if isinstance(settings, SimulatorConfig):
        if duration is None:
            raise TypeError("run_simulation: with a SimulatorConfig, pass duration= (s)")
        return SimulatorSettings(duration=duration, seed=0 if seed is None else seed,
                                 wall_clock_limit=600.0 if wall_clock_limit is None
                                 else wall_clock_limit, config=settings).validate()
    raise TypeError(f"run_simulation: settings must be a SimulatorSettings or a pydrake "
                    f"SimulatorConfig, got {type(settings).__name__}")


_PROGRESS: contextvars.ContextVar = contextvars.ContextVar("drake_pio_simulation_progress",
                                                          default=None)
_PROGRESS_PERIOD = 0.25   # s of wall time between two progress reports of one run


@contextlib.contextmanager
def simulation_progress(report):
    """Within the ``with`` block, every :func:`run_simulation` reports its progress.

    ``report(name, t, t_end)`` is called with the diagram's name and the simulated time (s)
    after ``Initialize()``, at most every 0.25 s of wall time from the per-step monitor, and
    once at the end.  ``drake-pio run`` shows it as a progress bar.  Runs in other processes
    (a scenario's family of runs on a process pool) do not report.
    """
    token = _PROGRESS.set(report)
    try:
        yield
    finally:
        _PROGRESS.reset(token)


def simulation_progress_active() -> bool:
    """True inside a :func:`simulation_progress` block."""
    return _PROGRESS.get() is not None


def run_simulation(diagram, settings, *, set_initial_conditions=None,
                   simulator: Simulator | None = None, duration: float | None = None,
                   seed: int | None = None, wall_clock_limit: float | None = None) -> Simulator:
    """Simulate ``diagram`` and return the simulator (its context holds the logs).

    Parameters
    ----------
    diagram : Diagram
    settings : SimulatorSettings or pydrake.systems.analysis.SimulatorConfig
        The ``SimulatorConfig`` (``settings.config``, or ``settings`` itself) is applied as
        given with ``ApplySimulatorConfig`` (its ``accuracy`` is also set on the context,
        which Drake's error control needs); the run goes from ``config.start_time`` for
        ``duration`` s.  With a bare ``SimulatorConfig``, ``duration`` (s) is required and
        ``seed`` (default 0) and ``wall_clock_limit`` (s, default 600) are keywords.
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
    derivative is reported as such (docs/decisions/observers.md).  Inside a
    :func:`simulation_progress` block the monitor also reports the simulated time.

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
    checked = _as_settings(settings, duration, seed, wall_clock_limit)
    config, seed, limit = checked.config, checked.seed, checked.wall_clock_limit
    end_time = config.start_time + checked.duration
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
    last_t, stuck = -np.inf, 0           # the last time that advanced, and the steps since
    on_progress = _PROGRESS.get()
    reported = start                     # wall time of the last progress report
    did_nothing = EventStatus.DidNothing()     # one instance (the Simulator copies the status)

    state_is_finite = _finite_state_check(diagram, ctx)

    def monitor(context):
        nonlocal last_t, stuck, reported
        t = context.get_time()
        if t - last_t <= _STUCK_STEP * max(1.0, abs(t)):
            stuck += 1                  # RK3 on a NaN derivative: steps that do not advance
            if stuck >= _STUCK_STEPS:
                stuck = 0
                bad = _probe_after(diagram, context)
                if bad is not None:
                    failure["error"] = NonFiniteError(
                        f"{name}: {bad} (the integrator's steps stopped advancing at t = {t:.6g} s)")
                    return EventStatus.Failed(None, str(failure["error"]))
        else:
            last_t, stuck = t, 0
        if not state_is_finite():
            failure["error"] = NonFiniteError(
                f"{name}: state became non-finite at t = "
                f"{context.get_time():.6g} s in {_first_non_finite_subsystem(diagram, context)}")
            return EventStatus.Failed(None, str(failure["error"]))
        now = time.perf_counter()
        if on_progress is not None and now - reported > _PROGRESS_PERIOD:
            reported = now
            on_progress(name, t, end_time)
        if now - start > limit:
            failure["error"] = TimeoutError(
                f"{name}: wall-clock budget of {limit:g} s exceeded at "
                f"t = {context.get_time():.6g} s of {end_time:g} s")
            return EventStatus.Failed(None, str(failure["error"]))
        return did_nothing

    sim.set_monitor(monitor)
    try:
        sim.Initialize()
        bad = non_finite_derivative_report(diagram, ctx)
        if bad is not None:
            raise NonFiniteError(f"{name}: {bad}")
        if on_progress is not None:
            on_progress(name, ctx.get_time(), end_time)
        sim.AdvanceTo(end_time)
        if on_progress is not None:
            on_progress(name, ctx.get_time(), end_time)
    except RuntimeError as e:
        error = failure.get("error")
        if not isinstance(error, NonFiniteError):
            bad = _probe_after(diagram, ctx)
            if bad is not None:
                raise NonFiniteError(f"{name}: {bad} (Drake's integrator stopped at t = "
                                     f"{ctx.get_time():.6g} s: {str(error or e)[:200]})") from e
        if error is not None:
            raise error from e
        raise
    finally:
        sim.clear_monitor()
    return sim


def add_gaussian_noise(builder, std, sampling_period: float, name: str = "noise"):
    """Add ``diag(std) w`` with ``w ~ N(0, I)`` held for ``sampling_period``; return its port.

    A Drake ``RandomSource`` (seeded by the Simulator's generator, as every random system is)
    and a ``Gain``.

    Parameters
    ----------
    builder : DiagramBuilder
    std : array_like, shape (n,)
        Standard deviation per channel (> 0 somewhere, none < 0).
    sampling_period : float
        Hold period of the noise samples, s (> 0).
    name : str
        Name prefix of the added systems (``<name>_source``, ``<name>_gain``).
    """
    std = np.asarray(std, dtype=float).reshape(-1).copy()
    as_vector(f"{name} std", std, std.size)
    if np.any(std < 0) or not np.any(std):
        raise ValueError(f"{name} std must be >= 0 with one entry > 0, got {std}")
    period = as_real(f"{name} sampling_period", sampling_period, low=0.0, low_open=True)
    source = builder.AddNamedSystem(f"{name}_source", RandomSource(
        RandomDistribution.kGaussian, num_outputs=std.size, sampling_interval_sec=period))
    gain = builder.AddNamedSystem(f"{name}_gain", Gain(k=std))
    builder.Connect(source.get_output_port(0), gain.get_input_port())
    return gain.get_output_port()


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
        Name prefix of the added systems (:func:`add_gaussian_noise`'s and ``<name>_adder``).
    """
    size = port.size()
    std = np.broadcast_to(np.asarray(std, dtype=float), (size,)).copy()
    as_vector(f"{name} std", std, size)
    if np.any(std < 0):
        raise ValueError(f"{name} std must be >= 0, got {std}")
    if not np.any(std):
        return port
    noise = add_gaussian_noise(builder, std, sampling_period, name)
    adder = builder.AddNamedSystem(f"{name}_adder", Adder(2, size))
    builder.Connect(port, adder.get_input_port(0))
    builder.Connect(noise, adder.get_input_port(1))
    return adder.get_output_port()


def add_logger(builder, port, name: str, publish_period: float = 0.0):
    """Log ``port`` (every step when ``publish_period == 0``, else periodically); return the sink."""
    sink = LogVectorOutput(port, builder, publish_period) if publish_period > 0 \
        else LogVectorOutput(port, builder)
    sink.set_name(name)
    return sink


class SignalLog(NamedTuple):
    """One signal's samples out of a :class:`SharedLogger`, read as Drake's ``VectorLog`` is."""

    times: np.ndarray
    values: np.ndarray

    def sample_times(self) -> np.ndarray:
        """The sample times, shape ``(N,)``."""
        return self.times

    def data(self) -> np.ndarray:
        """The samples, shape ``(size, N)`` (one column per sample, as ``VectorLog.data()``)."""
        return self.values

    def num_samples(self) -> int:
        """``N``."""
        return int(self.times.size)


class LoggedSignal:
    """One port logged by a :class:`SharedLogger`: ``FindLog(root_context)`` returns its
    :class:`SignalLog`, so :func:`log_arrays` and code written for a ``VectorLogSink`` read it
    unchanged."""

    def __init__(self, logger: "SharedLogger", rows: slice, name: str):
        self._logger, self._rows, self.name = logger, rows, name

    def FindLog(self, root_context) -> SignalLog:  # noqa: N802 - Drake's name, for duck typing
        """This signal's rows of the shared sink's log in ``root_context``."""
        log = self._logger.sink.FindLog(root_context)
        return SignalLog(log.sample_times(), log.data()[self._rows])


class SharedLogger:
    """Many ports logged at one period by one Drake ``VectorLogSink``, through one ``Multiplexer``.

    Drake's Simulator collects the periodic events of every system at every step, so each
    ``VectorLogSink`` costs per integrator step, whether or not it logs then: 20 sinks more
    on the beam scenario of Figs. 2.13–2.15 cost 0.74 s per simulated second
    (docs/decisions/benchmarks.md).  One sink for every port costs one.  The samples, their
    times and the order of evaluation are those of one sink per port.

    Usage: ``log = SharedLogger(builder, period)``; ``signal = log.add(port, "name")`` for each
    port; ``log.finish()`` once, before ``builder.Build()``; then ``log_arrays(signal, context)``.

    Parameters
    ----------
    builder : DiagramBuilder
    publish_period : float
        s, ≥ 0; 0 logs after every step (as :func:`add_logger`).
    name : str
        The sink's name (the multiplexer is ``"<name>_signals"``).
    """

    def __init__(self, builder, publish_period: float, name: str = "log"):
        self._builder = builder
        self._period = as_real(f"SharedLogger {name!r}: publish_period", publish_period,
                               low=0.0)
        self._name = name
        self._ports: list = []
        self._size = 0
        self._sink = None

    def add(self, port, name: str) -> LoggedSignal:
        """Log ``port`` (a vector output port of a system in the builder) as ``name``."""
        if self._sink is not None:
            raise RuntimeError(f"SharedLogger {self._name!r}: add({name!r}) after finish(); "
                               f"add every port first")
        size = port.size()
        rows = slice(self._size, self._size + size)
        self._ports.append(port)
        self._size += size
        return LoggedSignal(self, rows, name)

    def finish(self):
        """Add the multiplexer and the sink, connect every port; return the sink."""
        if self._sink is not None:
            raise RuntimeError(f"SharedLogger {self._name!r}: finish() called twice")
        if not self._ports:
            raise RuntimeError(f"SharedLogger {self._name!r}: finish() with no port added")
        mux = self._builder.AddNamedSystem(f"{self._name}_signals",
                                           Multiplexer([p.size() for p in self._ports]))
        for i, port in enumerate(self._ports):
            self._builder.Connect(port, mux.get_input_port(i))
        self._sink = add_logger(self._builder, mux.get_output_port(0), self._name, self._period)
        return self._sink

    @property
    def sink(self):
        """The ``VectorLogSink`` (after :meth:`finish`)."""
        if self._sink is None:
            raise RuntimeError(f"SharedLogger {self._name!r}: read before finish(); call "
                               f"finish() before builder.Build()")
        return self._sink


def log_arrays(sink, root_context) -> tuple[np.ndarray, np.ndarray]:
    """``(t, X)`` of a logger (a ``VectorLogSink`` or a :class:`LoggedSignal`): ``t`` shape
    (N,), ``X`` shape (N, size)."""
    log = sink.FindLog(root_context)
    return log.sample_times().copy(), log.data().T.copy()
