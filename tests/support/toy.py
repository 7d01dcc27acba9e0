"""A toy Drake closed loop for demonstrating and testing sweeps.

:func:`toy_closed_loop` is a real, seeded Drake simulation built inside the worker (a Python
LeafSystem plant, Drake primitives for the controller and the noise), used by the tests, the
demo (``examples/sweep_demo.py``) and the speed-up measurement. Jobs that fail on purpose
are in ``faults`` beside it. Importing this module registers the scenario kind
``sweep_toy`` (the same loop with a figure and a claim), which the sweep and reproduce tests
use; no file in ``diagrams/`` uses it.

Test support, not part of the shipped package (docs/decisions/reliability.md): the tests'
``conftest.py`` puts this folder on ``sys.path`` and ``PYTHONPATH`` (so that spawned pool
workers and dask workers import it too) and imports this module, which registers the kind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_pio.errors import NonFiniteError
from drake_pio.scenarios.base import ScenarioResult, register_scenario, save_arrays
from drake_pio.simulation import SimulatorSettings

__all__ = ["ToyLoopConfig", "run_toy_scenario", "toy_claims", "toy_closed_loop"]


def _make_plant(mass, stiffness, damping, disturbance, disturbance_time):
    from pydrake.systems.framework import BasicVector, LeafSystem

    class MassSpringDamperWithCost(LeafSystem):
        """``m x'' = -k x - c x' + u + d(t)``, plus the integrals of u² and (x - r)².

        States ``[x, x', ∫u², ∫e²]``; ``d(t) = disturbance`` for ``t >= disturbance_time``
        (N); reference ``r = 1`` m.
        """

        def __init__(self):
            super().__init__()
            self.set_name("mass_spring_damper")
            self.u_port = self.DeclareVectorInputPort("control", 1)
            self.DeclareContinuousState(BasicVector(np.zeros(4)))
            self.DeclareVectorOutputPort("state", 2, self._state,
                                         prerequisites_of_calc={self.xc_ticket()})

        def _state(self, context, output):
            output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[:2])

        def DoCalcTimeDerivatives(self, context, derivatives):
            x, v, _, _ = context.get_continuous_state_vector().CopyToVector()
            u = self.u_port.Eval(context)[0]
            d = disturbance if context.get_time() >= disturbance_time else 0.0
            xdot = np.array([v, (-stiffness * x - damping * v + u + d) / mass, u * u, (x - 1.0) ** 2])
            if not np.all(np.isfinite(xdot)):
                raise NonFiniteError(f"{self.get_name()}: non-finite derivative at t = "
                                     f"{context.get_time():.6g} s, x = [{x}, {v}], u = {u}")
            derivatives.get_mutable_vector().SetFromVector(xdot)

    return MassSpringDamperWithCost()


def _simulate_toy(pole, disturbance, noise_std, settings, *, log=False):
    """Build the toy loop inside this process and simulate it; ``(final state, steps, log)``."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, ConstantVectorSource, MatrixGain

    from drake_pio.simulation import add_logger, add_measurement_noise, log_arrays, run_simulation

    m, k, c = 1.0, 4.0, 0.4
    K = np.array([[m * pole ** 2 - k, 2.0 * m * pole - c]])   # (s + pole)^2
    feedforward = k * 1.0 + K[0, 0] * 1.0                     # holds x = 1 with u = k

    builder = DiagramBuilder()
    plant = builder.AddSystem(_make_plant(m, k, c, float(disturbance), 1.0))
    measured = add_measurement_noise(builder, plant.get_output_port(0), [noise_std, noise_std],
                                     1e-3, name="state_noise")
    feedback = builder.AddNamedSystem("state_feedback", MatrixGain(-K))
    reference = builder.AddNamedSystem("feedforward", ConstantVectorSource([feedforward]))
    adder = builder.AddNamedSystem("control_sum", Adder(2, 1))
    builder.Connect(measured, feedback.get_input_port())
    builder.Connect(feedback.get_output_port(), adder.get_input_port(0))
    builder.Connect(reference.get_output_port(), adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), plant.u_port)
    logger = add_logger(builder, plant.get_output_port(0), "state_log", 0.01) if log else None
    diagram = builder.Build()
    diagram.set_name("toy_closed_loop")
    sim = run_simulation(diagram, settings)
    x = plant.GetMyContextFromRoot(sim.get_context()).get_continuous_state_vector().CopyToVector()
    logs = log_arrays(logger, sim.get_context()) if log else None
    return x, int(sim.get_integrator().get_num_steps_taken()), logs


def toy_closed_loop(pole: float = 2.0, disturbance: float = 0.0, noise_std: float = 1e-3,
                    duration: float = 5.0, seed: int = 0, integrator: str = "runge_kutta3",
                    max_step: float = 1e-3) -> dict:
    """A state-feedback loop on a mass-spring-damper; the criterion ``P_K = [∫u², ∫e²]`` (3.32)-style.

    ``u = -K (x_meas - [1, 0]) + k x_ref`` with ``K`` placing a double pole at ``-pole`` (1/s)
    for ``m = 1 kg, k = 4 N/m, c = 0.4 N s/m``, the state measured with Gaussian noise of
    ``noise_std`` (m, m/s) held for 1 ms and seeded from ``seed``; a step force of
    ``disturbance`` N from t = 1 s. Returns ``{"int_u2", "int_e2", "final_error", "steps"}``.
    """
    from pydrake.systems.analysis import SimulatorConfig

    from drake_pio.simulation import SimulatorSettings

    settings = SimulatorSettings(duration=float(duration), seed=int(seed), config=SimulatorConfig(
        integration_scheme=integrator, accuracy=1e-6, max_step_size=float(max_step)))
    x, steps, _ = _simulate_toy(pole, disturbance, noise_std, settings)
    return {"int_u2": float(x[2]), "int_e2": float(x[3]), "final_error": float(x[0] - 1.0),
            "steps": steps}


# ---- the toy as a registered scenario (kind "sweep_toy") ---------------------------------

@dataclass
class ToyLoopConfig:
    """The toy loop as a scenario (for sweep/reproduce tests and demos; not a thesis figure).

    Attributes
    ----------
    kind : str
        ``"sweep_toy"``.
    pole : float
        Double closed-loop pole at ``-pole``, 1/s.
    disturbance : float
        Step force from t = 1 s, N.
    noise_std : float
        Measurement noise of position (m) and velocity (m/s).
    simulator : SimulatorSettings
    """

    kind: str = "sweep_toy"
    pole: float = 2.0
    disturbance: float = 0.0
    noise_std: float = 1e-3
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(duration=4.0))


def toy_claims(result) -> list[dict]:
    """The toy's one "claim": a step disturbance leaves a steady offset under pure state feedback."""
    row = result.metrics[0]
    offset = abs(row["final_error"])
    expected = abs(row["disturbance"]) / (4.0 + row["k1"])
    return [{"claim": "P-type state feedback leaves a steady offset d / (k + k1) under a step force",
             "measured": f"|e(T)| = {offset:.4g} m, d / (k + k1) = {expected:.4g} m",
             "verdict": "reproduced" if abs(offset - expected) <= 0.05 * max(expected, 1e-3)
             else "not reproduced",
             "figure": "toy_response"}]


@register_scenario("sweep_toy", ToyLoopConfig, claims=toy_claims)
def run_toy_scenario(config: ToyLoopConfig, out_dir: Path) -> ScenarioResult:
    """Toy closed loop (mass-spring-damper under state feedback) for sweep and reproduce demos."""
    from drake_pio.plotting import new_figure, save_figure

    x, steps, (t, X) = _simulate_toy(config.pole, config.disturbance, config.noise_std,
                                     config.simulator, log=True)
    k1 = config.pole ** 2 - 4.0
    fig, axes = new_figure(1, 1)
    axes[0, 0].plot(t, X[:, 0], label="position x")
    axes[0, 0].axhline(1.0, color="k", lw=0.8, ls="--", label="reference")
    axes[0, 0].set_xlabel("t [s]")
    axes[0, 0].set_ylabel("x [m]")
    axes[0, 0].legend()
    figure = save_figure(fig, out_dir, "toy_response")
    data = save_arrays(out_dir, "toy_response", t=t, x=X, units={"t": "s", "x": ["m", "m/s"]})
    row = {"case": f"pole={config.pole:g}, d={config.disturbance:g}", "pole": config.pole,
           "disturbance": config.disturbance, "k1": k1, "int_u2": float(x[2]),
           "int_e2": float(x[3]), "final_error": float(x[0] - 1.0), "steps": steps}
    return ScenarioResult(name="sweep_toy", metrics=[row], figures=[figure], data=data)


# ---- a toy with a family of runs (kind "sweep_toy_family"), for reproduce's family points ----

@dataclass
class ToyFamilyConfig:
    """The toy loop over a family of poles: ``toy_closed_loop(pole)`` for each of ``poles``."""

    kind: str = "sweep_toy_family"
    poles: list[float] = field(default_factory=lambda: [2.0, 3.0])
    duration: float = 0.5


def toy_families(config: ToyFamilyConfig) -> list:
    return [(toy_closed_loop, [{"pole": float(p), "duration": float(config.duration)} for p in config.poles])]


@register_scenario("sweep_toy_family", ToyFamilyConfig, families=toy_families)
def run_toy_family(config: ToyFamilyConfig, out_dir: Path) -> ScenarioResult:
    """Toy loop over a family of poles through ``run_family`` (reproduce's family points)."""
    from drake_pio.scenarios.base import run_family

    (job, cases), = toy_families(config)
    rows = run_family(job, cases, workers=1)
    return ScenarioResult(name="sweep_toy_family",
                          metrics=[{"pole": c["pole"], **r} for c, r in zip(cases, rows)])
