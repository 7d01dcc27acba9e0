"""What every scenario shares: simulator settings, seeded noise, logging, and a fault guard.

One place for the integrator choice (``shared/PYDRAKE_NOTES.md`` §5), the seeding rule
(§6: seed first, then set initial conditions) and the finiteness / wall-clock monitor
(``shared/RELIABILITY.md``: a NaN derivative makes RK3 hang, so the monitor stops it).
"""


import time
from dataclasses import dataclass

import numpy as np
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import (ApplySimulatorConfig, GetIntegrationSchemes, Simulator,
                                      SimulatorConfig)
from pydrake.systems.framework import EventStatus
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
        A Drake scheme name (``GetIntegrationSchemes()``). Default ``radau3``: the high-gain
        observers are stiff (poles to ~1e5 at q = 1e30) and one integrator drives the whole
        diagram, so an explicit scheme would take ~40k steps per simulated second.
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
    integrator: str = "radau3"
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


def _first_non_finite_subsystem(diagram, context) -> str:
    """Name the subsystem whose state holds the first non-finite value (only on failure)."""
    for sub in diagram.GetSystems():
        sub_ctx = sub.GetMyContextFromRoot(context)
        xc = sub_ctx.get_continuous_state_vector().CopyToVector()
        if xc.size and not np.all(np.isfinite(xc)):
            return f"{sub.get_name()} (continuous state {np.flatnonzero(~np.isfinite(xc))[:5].tolist()})"
        for g in range(sub_ctx.num_discrete_state_groups()):
            xd = sub_ctx.get_discrete_state(g).CopyToVector()
            if xd.size and not np.all(np.isfinite(xd)):
                return f"{sub.get_name()} (discrete state group {g})"
    return "unknown subsystem"


def _state_is_finite(context) -> bool:
    xc = context.get_continuous_state_vector().CopyToVector()
    if not np.all(np.isfinite(xc)):
        return False
    dstate = context.get_discrete_state()
    for g in range(dstate.num_groups()):
        if not np.all(np.isfinite(dstate.get_vector(g).CopyToVector())):
            return False
    return True


def run_simulation(diagram, settings: SimulatorSettings, *, set_initial_conditions=None,
                   simulator: Simulator | None = None) -> Simulator:
    """Simulate ``diagram`` under ``settings`` and return the simulator (its context holds the logs).

    Order (PYDRAKE_NOTES §6): seed every random source from ``settings.seed``, *then* call
    ``set_initial_conditions(root_context)``, configure the integrator, set the context's
    accuracy, initialise and advance to ``settings.duration``.

    A monitor checks after every step that all continuous and discrete state is finite and
    that the wall-clock budget holds.

    Raises
    ------
    NonFiniteError
        With the time and the subsystem whose state became NaN/inf.
    TimeoutError
        When ``settings.wall_clock_limit`` is exceeded.
    """
    settings.validate()
    sim = simulator or Simulator(diagram)
    ctx = sim.get_mutable_context()
    diagram.SetRandomContext(ctx, RandomGenerator(int(settings.seed)))
    if set_initial_conditions is not None:
        set_initial_conditions(ctx)
    ApplySimulatorConfig(SimulatorConfig(integration_scheme=settings.integrator,
                                         max_step_size=settings.max_step,
                                         accuracy=settings.accuracy,
                                         use_error_control=not settings.fixed_step,
                                         target_realtime_rate=0.0,
                                         publish_every_time_step=False), sim)
    ctx.SetAccuracy(settings.accuracy)
    failure: dict = {}
    start = time.perf_counter()
    limit = settings.wall_clock_limit

    def monitor(context):
        if not _state_is_finite(context):
            failure["error"] = NonFiniteError(
                f"{diagram.get_name() or 'diagram'}: state became non-finite at t = "
                f"{context.get_time():.6g} s in {_first_non_finite_subsystem(diagram, context)}")
            return EventStatus.Failed(None, str(failure["error"]))
        if time.perf_counter() - start > limit:
            failure["error"] = TimeoutError(
                f"{diagram.get_name() or 'diagram'}: wall-clock budget of {limit:g} s exceeded at "
                f"t = {context.get_time():.6g} s of {settings.duration:g} s")
            return EventStatus.Failed(None, str(failure["error"]))
        return EventStatus.DidNothing()

    sim.set_monitor(monitor)
    try:
        sim.Initialize()
        sim.AdvanceTo(settings.duration)
    except RuntimeError as e:
        if "error" in failure:
            raise failure["error"] from e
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
