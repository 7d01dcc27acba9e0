r"""The elastic-beam observer comparison of thesis §2.5 as one Drake diagram.

::

    excitation b(t) ──► ElasticBeam (real ξ, contact (2.46)) ──► y = [x3, x7] ──► + C_h h(t) ──► y_m
        │                      │ state, contact_disturbance d                           │
        └──────────────────────┴─────────────────────────────► PI-Observers (q = 1e10, 1e14, 1e16)
                                                               API-Observer(s)            ◄──┘

Every observer gets the known input ``b(t)`` and the noisy measurement ``y_m`` and is
designed on the *nominal* model (the observer's ξ; the plant's is ``plant_xi_factor`` times
it: case (b) of §2.5.1 uses 1.1).  The observers use the unit convention of docs/decisions/thesis.md §5
``N = 1000 e_19`` (``d`` in m/s²), see :mod:`drake_pio.systems.beam`.

Measurement noise (2.44) is the thesis's ``C_h h(t)``: **one** white noise signal ``h``
(Gaussian, std ``noise_std`` mm, held for ``noise_period``) entering both channels through
``C_h = [0.3, 1]^T``, so the channels' noises are fully correlated, as (2.44) writes it.
It is made with the library's seeded noise helper on a zero signal (one place for seeding).

Choices (measured; the numbers are in the scenario module's docstring and the report):

* **Integrators.** The beam itself is stiff (stiffness-proportional damping over-damps the
  high FEM modes: eigenvalues to -2e5 1/s) and the high-q observers add poles to ~1e4.
  One integrator drives the whole diagram, so it must be implicit and L-stable: ``radau3``.
  Fixed-q observers only, noise-free: error-controlled radau3 at accuracy 1e-3 gives the same
  estimates as 1e-4 (4 digits) at a third of the cost; implicit Euler and radau1 at the same
  settings change the plant's trajectory (their numerical damping lowers the contact RMS by
  ~20 %); explicit RK3 needs ~9e4 steps per second (stability).  With noise, the noise jumps
  every ``noise_period`` make error control take ~1e5 steps per second; with a continuous
  API-Observer, its switches (every adaptation period, 1e-4 s) made error-controlled radau3
  stall (killed after 7 min for 1 s).  Fixed-step radau3 at 1e-4 s gives the same metrics as error
  control (5 digits on the q = 1e16 observer, 3 digits with noise), so the continuous scenarios
  run radau3 fixed at 1e-4 s; the discrete ones keep error control (the plant is then the
  only continuous part).
* **Sampling period of the discrete observers: 1e-4 s.** A contact pulse lasts 5.6–7.1 ms
  (measured, 1 s at the default excitation) and the fastest disturbance pole (q = 1e16) is
  about -2.6e3 1/s; at 1e-4 s there are 56–71 samples per pulse and a hold delay of 50 µs.  The ZOH design (4.10) assumes ``u`` and
  ``y`` constant over a sample, and the high-gain members amplify that mismatch: noise-free,
  the q = 1e16 discrete observer's ``d̂`` RMS outside contact is 4–5 m/s² at 1e-4 s and 15 at
  2e-4 s (continuous: 0.2), against contact peaks of 85 m/s².  The noise is sampled at the same period.
* **Discrete designs.** ``discrete_designs`` lists the designs every discrete observer is built
  with: ``["zoh"]`` (default, (4.10) as in the thesis), ``["riccati"]`` (the discrete Riccati
  design, exact for a held ``u`` and ``d`` constant over the sample) or both, side by side,
  each label then suffixed ``[zoh]`` / ``[riccati]`` (``diagrams/beam_*_discrete_designs.yaml``;
  numbers in docs/decisions/observers.md).  On this beam at ``T = 1e-4`` s the discrete Riccati
  equation is solved and verified up to q = 1e25 only (at 1e26 scipy's ordered Schur form fails
  in double precision), so a riccati API-Observer needs ``q_max`` ≤ 1e25.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.analysis import SimulatorConfig

from .._validation import as_real, as_vector
from ..design.discrete import DISCRETE_DESIGNS
from ..design.riccati import Q_MAX, Q_MIN
from ..signals import add_sine, add_sum
from ..simulation import (SharedLogger, SimulatorSettings, add_gaussian_noise,
                          add_measurement_noise)
from ..systems.beam import (BeamParameters, ContactParameters, ElasticBeam, ElasticBeamNative,
                            beam_model)
from ..systems.observers import make_pi_observer_from_q

__all__ = ["ApiObserverSettings", "BeamComparisonConfig", "BeamComparison",
           "add_compared_observers", "design_label", "make_beam_comparison_diagram",
           "observer_models", "q_label"]


@dataclass
class ApiObserverSettings:
    """One API-Observer of the comparison (:class:`~drake_pio.systems.advanced_observer.AdvancedPIObserver`).

    Discrete output convention: after the update at ``t_k`` the estimate outputs hold the main
    member's prediction ``ẑ_m(k+1)``, stepped from the accepted estimate with the q chosen at
    ``t_k`` — a sample before ``y(k+1)`` could validate that choice.  This is the information
    pattern of the fixed-q PI-Observers it is compared with (their estimate at ``t_{k+1}`` uses
    ``y`` up to ``y(k)``).

    Re-seeding hazard: a member of very low q that inherits an estimate keeps it almost for
    ever (its ``d̂`` pole is slow).  On the simulated test rig the ``log`` variant over
    ``[1, 1e30]`` swings up to q = 1e27 and drops to q = 1; its ``d̂`` then stays frozen at
    −30 m/s² from 0.635 s to the end of the run.  Bound ``q_min`` (as the ``1e8-1e12``
    variants do) or set ``reseed: own`` (restart from the new q's own free-running estimate
    after a drop of more than one triple step) when the estimate must recover.

    Attributes
    ----------
    label : str
        Row label in the metrics table.
    q_initial : float
        Initial q_m.
    alpha, beta : float
        Triple factors (Fig. 2.3).
    mu : float
        Normalisation of the cost (2.41), 1/mm² (y in mm).
    adaptation_period : float
        s; 0 means "the observers' sampling period" (discrete) or ``noise_period`` (continuous).
    q_min, q_max : float
        ``q_range``.
    criterion : str
        ``"thesis"`` (literal (2.41)), ``"log"`` (log-q penalty), ``"innovation"`` (log-q
        penalty on free-running members' innovations, discrete only) or
        ``"predicted_mse"`` (predicted mean-square error of ``d̂``, both realisations); see
        :mod:`drake_pio.design.advanced`.
    log_weight : float
        ``w`` of the log / innovation criterion.
    max_redos : int
        Redos per step; -1: until the main member is the smallest (the thesis), 0: at most one
        triple step per step.
    implementation : str
        Continuous ``"thesis"`` / ``"log"`` observers: ``"drake"`` (default, the Diagram of
        Drake primitives) or ``"python"`` (the LeafSystem, which skips a non-finite ``y``);
        :func:`~drake_pio.systems.advanced_observer.AdvancedPIObserver`,
        docs/decisions/advanced-observer.md.
    reseed : str
        ``"thesis"`` / ``"log"``: ``"accepted"`` (Fig. 2.3 as written) or ``"own"`` (after a
        move down by more than one triple step, restart from the new q's own free-running
        estimate; docs/decisions/advanced-observer.md).
    noise_gains : list of float
        ``"predicted_mse"``: ``C_h`` of (2.44) (empty: all ones).
    bandwidth : float
        ``"predicted_mse"``: ``ω_p``, rad/s.
    noise_member_q, power_member_q : float
        ``"predicted_mse"``: q of the noise member (0: the bank's highest) and of the power member.
    noise_window : int
        ``"predicted_mse"``: ``W``, samples.
    power_time_constant : float
        ``"predicted_mse"``: ``τ``, s (0: 5 sampling periods).
        Settings of both plants: docs/decisions/predicted_mse.md.
    """

    label: str = "API"
    q_initial: float = 1e10
    alpha: float = 0.1
    beta: float = 10.0
    mu: float = 1e6
    adaptation_period: float = 0.0
    q_min: float = 1.0
    q_max: float = 1e30
    criterion: str = "thesis"
    log_weight: float = 1.0
    max_redos: int = -1
    reseed: str = "accepted"
    implementation: str = "drake"
    noise_gains: list[float] = field(default_factory=list)
    bandwidth: float = 0.0
    noise_member_q: float = 0.0
    power_member_q: float = 0.0
    noise_window: int = 501
    power_time_constant: float = 0.0

    def observer_options(self) -> dict:
        """The keywords of :func:`~drake_pio.systems.advanced_observer.AdvancedPIObserver`
        specific to the criterion (the predicted-MSE parameters, the re-seeding mode)."""
        if self.criterion != "predicted_mse":
            return {"reseed": self.reseed}
        return dict(noise_gains=list(self.noise_gains) or None,
                    bandwidth=self.bandwidth or None,
                    noise_member_q=self.noise_member_q or None,
                    power_member_q=self.power_member_q or None,
                    noise_window=int(self.noise_window),
                    power_time_constant=self.power_time_constant or None)


@dataclass
class BeamComparisonConfig:
    """The beam with its tip contact, PI-Observers at fixed q and API-Observers side by side (§2.5).

    Units: mm, s, N (plant); observers' ``d`` in m/s².
    """

    kind: str = "beam_comparison"
    description: str = ""
    beam: BeamParameters = field(default_factory=BeamParameters)
    contact: ContactParameters = field(default_factory=ContactParameters)
    plant_xi_factor: float = 1.0          # real ξ / observer's ξ (case (b): 1.1)
    outputs: list[int] = field(default_factory=lambda: [3, 7])   # 1-based measured states
    excitation: str = "tip_force"         # "tip_force" (N) or "disturbance_channel" (B = N, m/s²)
    excitation_amplitude: float = 0.1     # N (tip force) or m/s²
    excitation_frequency: float = 0.0     # Hz; 0: the beam's first natural frequency
    noise_std: float = 0.0                # mm, std of h(t) in (2.44); 0: no noise
    noise_gains: list[float] = field(default_factory=lambda: [0.3, 1.0])   # C_h
    noise_period: float = 1e-4            # s, hold of the noise samples
    noise_correlated: bool = True         # True: one h(t) through C_h (2.44); False: independent
                                          #   channel noises of std noise_std * C_h
    q_values: list[float] = field(default_factory=lambda: [1e10, 1e14, 1e16])
    time_period: float = 0.0              # s; 0: continuous observers, > 0: discrete (4.10)
    discrete_designs: list[str] = field(default_factory=lambda: ["zoh"])  # "zoh" (4.10) and/or
                                          #   "riccati": every discrete observer once per design
    api: list[ApiObserverSettings] = field(default_factory=list)
    log_period: float = 2e-4              # s
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(
        duration=2.0,
        config=SimulatorConfig(integration_scheme="radau3", accuracy=1e-3, max_step_size=1e-3)))

    def validate(self) -> "BeamComparisonConfig":
        as_real("plant_xi_factor", self.plant_xi_factor, low=0.0)
        as_real("excitation_amplitude", self.excitation_amplitude)
        as_real("excitation_frequency", self.excitation_frequency, low=0.0)
        as_real("noise_std", self.noise_std, low=0.0)
        as_real("noise_period", self.noise_period, low=0.0, low_open=True)
        as_real("time_period", self.time_period, low=0.0)
        as_real("log_period", self.log_period, low=0.0, low_open=True)
        designs = list(self.discrete_designs)
        if not designs or len(set(designs)) != len(designs) or \
                any(d not in DISCRETE_DESIGNS for d in designs):
            raise ValueError(f"BeamComparisonConfig: discrete_designs must list distinct entries "
                             f"of {DISCRETE_DESIGNS}, got {self.discrete_designs!r}")
        if self.time_period == 0 and designs != ["zoh"]:
            raise ValueError(f"BeamComparisonConfig: discrete_designs {designs} apply to discrete "
                             f"observers only (time_period > 0), got time_period = 0")
        as_vector("noise_gains", self.noise_gains, len(self.outputs),
                  meaning="one C_h entry per measurement")
        for i, q in enumerate(self.q_values):
            as_real(f"q_values[{i}]", q, low=Q_MIN, high=Q_MAX)
        if not self.q_values and not self.api:
            raise ValueError("BeamComparisonConfig: no observers (q_values and api are both empty)")
        labels = [a.label for a in self.api]
        if len(set(labels)) != len(labels):
            raise ValueError(f"BeamComparisonConfig: API-Observer labels must be distinct, got {labels}")
        self.beam.validate()
        self.contact.validate()
        self.simulator.validate()
        return self


@dataclass
class BeamComparison:
    """What :func:`make_beam_comparison_diagram` built.

    Attributes
    ----------
    diagram : Diagram
    config : BeamComparisonConfig
    plant_model, observer_model : BeamModel
        The plant's (real ξ) and the observers' (nominal ξ) matrices.
    loggers : dict
        ``"state"``, ``"contact"`` (true d, m/s²), ``"measurement"`` (noisy y), and per observer
        label ``"<label>/state"``, ``"<label>/disturbance"``; API-Observers also
        ``"<label>/q"``, and ``"<label>/costs"`` when built with ``log_costs=True``.
    observers : dict
        label → system; ``observer_labels`` keeps their order.
    excitation_frequency : float
        Hz, as used.
    """

    diagram: object
    config: BeamComparisonConfig
    plant_model: object
    observer_model: object
    loggers: dict
    observers: dict
    observer_labels: list
    excitation_frequency: float


def observer_models(config: BeamComparisonConfig):
    """``(plant_model, observer_model)``: the real-ξ plant and the nominal model the observers use."""
    from dataclasses import replace
    nominal = beam_model(config.beam, outputs=tuple(config.outputs), excitation=config.excitation)
    real = beam_model(replace(config.beam, damping_xi=config.beam.damping_xi * config.plant_xi_factor),
                      outputs=tuple(config.outputs), excitation=config.excitation)
    return real, nominal


def q_label(q: float) -> str:
    """The row label of the fixed-q PI-Observer at ``q``: ``"PIO q=1e14"``."""
    e = np.log10(q)
    return f"PIO q=1e{int(round(e))}" if abs(e - round(e)) < 1e-9 else f"PIO q={q:.3g}"


def make_beam_comparison_diagram(config: BeamComparisonConfig, *, native: bool = True,
                                 log_costs: bool = False) -> BeamComparison:
    """Wire the plant, noise, fixed-q PI-Observers and API-Observers of §2.5 into a Diagram.

    ``native`` (default): the plant is :class:`~drake_pio.systems.beam.ElasticBeamNative`, the
    beam in Drake's C++ systems; ``False``: the Python :class:`~drake_pio.systems.beam.ElasticBeam`
    (the same equations; docs/decisions/reproduce-speed.md).  ``log_costs``: also log every
    API-Observer's ``costs`` port (no scenario reads it; off by default, as each logged port of
    a Python system is a Python call per log sample: docs/decisions/benchmarks.md).

    Raises
    ------
    ValueError, TypeError
        Bad configuration (before anything is built).
    """
    if not isinstance(config, BeamComparisonConfig):
        raise TypeError(f"make_beam_comparison_diagram: config must be a BeamComparisonConfig, "
                        f"got {type(config).__name__}")
    c = config.validate()
    real, nominal = observer_models(c)
    T = float(c.time_period)
    b = DiagramBuilder()
    f_exc = c.excitation_frequency or float(nominal.natural_frequencies[0] / (2 * np.pi))
    u = add_sine(b, c.excitation_amplitude, f_exc, name="excitation_b")
    plant = b.AddSystem((ElasticBeamNative if native else ElasticBeam)(real, c.contact, name="beam"))
    b.Connect(u, plant.get_excitation_input_port())

    y = plant.get_measured_output_port()
    if c.noise_std > 0 and not c.noise_correlated:
        y = add_measurement_noise(b, y, c.noise_std * np.asarray(c.noise_gains, float),
                                  c.noise_period, name="noise_h")
    elif c.noise_std > 0:
        h = add_gaussian_noise(b, [c.noise_std], c.noise_period, name="noise_h")
        Ch = b.AddNamedSystem("noise_C_h", MatrixGain(np.asarray(c.noise_gains, float)[:, None]))
        b.Connect(h, Ch.get_input_port())
        y = add_sum(b, [y, Ch.get_output_port()], "noisy_measurement")

    log = SharedLogger(b, c.log_period)
    loggers = {"state": log.add(plant.get_state_output_port(), "state"),
               "contact": log.add(plant.get_contact_disturbance_output_port(), "contact"),
               "measurement": log.add(y, "measurement")}
    A, B, C, N = nominal.A, nominal.B, nominal.C, nominal.N
    observers, labels = add_compared_observers(
        b, (A, B, C, N), u, y, c.q_values, c.api, time_period=T,
        adaptation_period=T if T > 0 else c.noise_period, loggers=loggers, log=log,
        discrete_designs=tuple(c.discrete_designs), log_costs=log_costs)
    log.finish()
    diagram = b.Build()
    diagram.set_name("beam_observer_comparison")
    return BeamComparison(diagram=diagram, config=c, plant_model=real, observer_model=nominal,
                          loggers=loggers, observers=observers, observer_labels=labels,
                          excitation_frequency=f_exc)


def design_label(label: str, design: str, designs) -> str:
    """``label`` suffixed with ``[design]`` when more than one discrete design is compared."""
    return label if len(designs) < 2 else f"{label} [{design}]"


def add_compared_observers(builder, model, u, y, q_values, api, *, time_period: float,
                           adaptation_period: float, loggers: dict, log: SharedLogger,
                           discrete_designs=("zoh",), log_costs: bool = False):
    """Add fixed-q PI-Observers and API-Observers fed by ``u`` and ``y``, with their loggers.

    Shared by the beam comparison and the second test plant (:mod:`drake_pio.builders.two_mass`).

    Parameters
    ----------
    builder : DiagramBuilder
    model : (A, B, C, N)
        The observers' design model.
    u, y : OutputPort
        Known input and (noisy) measurement.
    q_values : list of float
        Fixed-q PI-Observers (2.21)–(2.24), labelled ``"PIO q=…"``.
    api : list of ApiObserverSettings
    time_period : float
        0: continuous observers; > 0: discrete (4.10).
    adaptation_period : float
        s, used when an API entry's ``adaptation_period`` is 0.
    loggers : dict
        Filled with ``"<label>/state"``, ``"<label>/disturbance"`` and, for API-Observers,
        ``"<label>/q"`` (and ``"<label>/costs"`` with ``log_costs``): each a
        :class:`~drake_pio.simulation.LoggedSignal` of ``log``.
    log : SharedLogger
        The one sink of the diagram's periodic logs (the caller calls ``log.finish()``).
    discrete_designs : sequence of {"zoh", "riccati"}
        Discrete observers: every one is built once per design (``discrete_design`` of
        :class:`~drake_pio.systems.observers.PIObserver` and of the API-Observer), labels
        suffixed by :func:`design_label` when there are several.
    log_costs : bool
        Also log the API-Observers' ``costs`` ports (default off: read by no scenario).

    Returns
    -------
    (observers, labels) : (dict, list)
    """
    b, T = builder, float(time_period)
    A, B, C, N = model
    observers, labels = {}, []
    designs = tuple(discrete_designs) if T > 0 else ("zoh",)
    for design in designs:
        for q in q_values:
            label = design_label(q_label(float(q)), design, designs)
            if label in observers:
                raise ValueError(f"q value {q:g} is listed twice in q_values")
            # measurement_policy "trust": the plant checks its own derivatives and the noise is finite.
            obs = b.AddSystem(make_pi_observer_from_q(
                A, B, C, N, float(q), time_period=T, measurement_policy="trust",
                discrete_design=design,
                name=label.replace(" ", "_").replace("=", "").replace("[", "").replace("]", "")))
            observers[label] = obs
            labels.append(label)
    from ..systems.advanced_observer import AdvancedPIObserver
    for design in designs:
        for s in api:
            label = design_label(s.label, design, designs)
            extra = {} if T == 0 else {"discrete_design": design}
            obs = b.AddSystem(AdvancedPIObserver(
                A, B, C, N, q_initial=s.q_initial, alpha=s.alpha, beta=s.beta, mu=s.mu,
                time_period=T, adaptation_period=s.adaptation_period or adaptation_period,
                q_range=(s.q_min, s.q_max), criterion=s.criterion, log_weight=s.log_weight,
                max_redos=None if s.max_redos == -1 else s.max_redos,
                name=label.replace(" ", "_").replace("[", "").replace("]", ""),
                implementation=s.implementation, **extra, **s.observer_options()))
            observers[label] = obs
            labels.append(label)
            loggers[f"{label}/q"] = log.add(obs.get_design_parameter_output_port(),
                                            f"{label}/q")
            if log_costs:
                loggers[f"{label}/costs"] = log.add(obs.get_costs_output_port(),
                                                    f"{label}/costs")
    for label in labels:
        obs = observers[label]
        b.Connect(u, obs.get_observed_system_input_input_port())
        b.Connect(y, obs.get_observed_system_output_input_port())
        loggers[f"{label}/state"] = log.add(obs.get_estimated_state_output_port(),
                                            f"{label}/state")
        loggers[f"{label}/disturbance"] = log.add(obs.get_estimated_disturbance_output_port(),
                                                  f"{label}/disturbance")
    return observers, labels
