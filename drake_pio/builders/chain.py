r"""The MIMO mass-spring chain's EFL-PIO / EFL-Lue closed loop (thesis §3.4.2) as one Drake diagram.

The plant is :class:`~drake_pio.systems.spring_chain.SpringChain` (3.22); the controller is the
generic EFL builder :func:`~drake_pio.builders.efl.add_efl_controller` on the automatic
derivation of the nominal chain, with

* observer 1 (3.27) on ``y1 = x1`` (relative degree 2) and observer 2 (3.28) on ``y2 = x3``
  (relative degree 4), PI-Observers (EFL-PIO) or Luenberger observers (EFL-Lue);
* observer 3 (3.29) on the measured ``x2`` with the known input ``v3`` (the nominal
  acceleration of mass 2) for the velocity ``x2'`` that (3.26) needs, of the same kind;
* the state feedback (3.30)–(3.31): poles ``-10, -10`` and ``(s + 50)^4``, the same ``K`` for
  both controllers, references ``x1 = 0.25 m``, ``x3 = 0.3 m`` (steps at ``t = 0``);
* the linearizing law (3.3) evaluated at ``x̂ = [x1, x2, x3, ŷ1', x̂2', ŷ2']``.

The Luenberger gains, which the thesis does not give, are the observers matched to the
PI-Observer of the same channel and ``q``
(:func:`~drake_pio.design.placement.matched_luenberger_poles`, ``luenberger_shape``, default
``"butterworth"``: Butterworth poles of order ``r`` at the geometric-mean radius of the
PI-Observer's ``r + 1`` poles; docs/decisions/luenberger-baseline.md).  The choice of ``q``
and the measured results are in :mod:`drake_pio.scenarios.spring_chain`.

::

    reference ──► efl_pio / efl_lue (observers 1, 2, (3.12), (3.3)) ──► u ──► SpringChain
                        ▲                ▲                                      │ y = [x1, x2, x3]
                        │    SpringChainEstimateMaps ◄── observer 3 (3.29) ◄────┘
                        └────────────────────────────────────────────────────── y1, y2
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import MatrixGain
from pydrake.systems.analysis import SimulatorConfig

from .._validation import as_real, as_vector
from ..design import pi_observer_gain
from ..design.placement import (LUENBERGER_SHAPES, chain_observer_gain, integrator_chain,
                                matched_luenberger_poles)
from ..efl import exact_feedback_linearization
from ..simulation import SharedLogger, SimulatorSettings
from ..systems.native import maybe_native
from ..systems.observers import LuenbergerObserver, PIObserver
from ..systems.spring_chain import (SpringChain, SpringChainDisturbances, SpringChainEstimateMaps,
                                    SpringChainParameters, spring_chain_symbolic)
from .base import BuiltDiagram
from .efl import add_chain_reference, add_efl_controller
from .metrics import add_square_integral

__all__ = ["CASES", "CONTROLLERS", "ChainLoopConfig", "DEFAULT_Q", "DEFAULT_STEP", "THESIS_POLES",
           "check_explicit_step", "default_simulator", "make_chain_diagram",
           "scaled_controller_poles"]

CONTROLLERS = ("pio", "luenberger")
CASES = ("nominal", "disturbed")
THESIS_POLES = ([-10.0, -10.0], [-50.0] * 4)
"""Controller poles of (3.30) and (3.31): ``(s + 10)^2`` and ``(s + 50)^4``."""
DEFAULT_Q = (1e14, 1e24, 1e14)
DEFAULT_STEP = 2e-3
"""Fixed step of the explicit RK3 integration, s (and the logging period)."""
_RK3_STABLE = 1.5
"""Largest ``h·ρ`` (step × observer spectral radius) accepted for explicit fixed-step schemes
(RK3's real stability limit is 2.51; its region is smaller off the axis)."""


def scaled_controller_poles(pole_scale: float):
    """(3.30)–(3.31)'s poles times ``pole_scale`` (the family of gains of ``P_K``)."""
    s = as_real("pole_scale", pole_scale, low=0.0, low_open=True)
    return [[p * s for p in THESIS_POLES[0]], [p * s for p in THESIS_POLES[1]]]


def _ragged(per_channel) -> np.ndarray:
    """Per-channel pole lists of different lengths as a 1-D object array (numpy 2 refuses
    ``np.ndim`` of a ragged list, which the builder calls)."""
    out = np.empty(len(per_channel), dtype=object)
    for i, p in enumerate(per_channel):
        out[i] = list(p)
    return out


def default_simulator(duration: float = 10.0, step: float = DEFAULT_STEP) -> SimulatorSettings:
    """Fixed-step RK3 at ``step`` (default 2 ms) over ``duration`` s.

    ``P_K`` (3.32) is integrated as states of the diagram (``parts["integrals"]`` of
    :func:`make_chain_diagram`), so what the step changes is the integration error alone,
    not a quadrature of the log (which was 20 % high at pole scale 2).  The step's effect on
    these exact integrals is measured in docs/decisions/chapter3.md ("Exact P_K"): 0.23 %
    between 2 ms and 0.5 ms at pole scale 2.  Error-controlled RK3 takes ~1e-4 s steps here
    (20× slower), radau3 with its finite-difference Jacobians of the Python systems ~300 s
    for 10 s.
    """
    return SimulatorSettings(duration=as_real("duration", duration, low=0.0, low_open=True),
                             wall_clock_limit=600.0, config=SimulatorConfig(
                                 integration_scheme="runge_kutta3", accuracy=1e-3,
                                 max_step_size=as_real("step", step, low=0.0, low_open=True),
                                 use_error_control=False))


def check_explicit_step(settings: SimulatorSettings, observer_q) -> None:
    """Refuse an explicit fixed step that the fastest observer would make unstable.

    Raises ``ValueError`` when ``max_step_size · ρ > 1.5`` (``ρ``: the largest observer pole
    magnitude, ``q^(1/6)`` for the 2-chains, ``q^(1/10)`` for the 4-chain), naming the fix.
    """
    config = settings.config
    if config.use_error_control or config.integration_scheme not in (
            "runge_kutta2", "runge_kutta3", "runge_kutta5", "explicit_euler", "semi_explicit_euler",
            "bogacki_shampine3"):
        return
    qs = as_vector("observer_q", observer_q, 3)
    rho = max(qs[0] ** (1 / 6), qs[1] ** (1 / 10), qs[2] ** (1 / 6))
    if config.max_step_size * rho > _RK3_STABLE:
        raise ValueError(
            f"simulator: fixed step {config.max_step_size:g} s with {config.integration_scheme} is unstable "
            f"for observers of spectral radius {rho:.4g} rad/s (q = {list(qs)}): need step <= "
            f"{_RK3_STABLE / rho:.3g} s, or an implicit / error-controlled integrator")


@dataclass
class ChainLoopConfig:
    """The chain's closed loop of §3.4.2 under one controller (units: m, N, s).

    Attributes
    ----------
    kind : "chain_efl".
    description : one line for ``drake-pio list``.
    controller : "pio" (EFL-PIO) or "luenberger" (EFL-Lue).
    observer_q : ``q`` of observers (3.27), (3.28), (3.29); for EFL-Lue they set the speed of
        the matched Luenberger observers.
    luenberger_shape : the ``shape`` of
        :func:`~drake_pio.design.placement.matched_luenberger_poles` for EFL-Lue
        ("butterworth", the default; "real"; "fastest").
    luenberger_poles : ``[w_a, w_b, w_c]`` (rad/s): EFL-Lue with repeated real poles instead,
        ``(s + w_a)^2``, ``(s + w_b)^4``, ``(s + w_c)^2`` for observers (3.27), (3.28),
        (3.29); ``[]`` (default) for the matched rule of ``luenberger_shape``.  The thesis
        gives no Luenberger gains, and EFL-Lue's remaining error depends on them
        (docs/decisions/chapter3.md).
    references : ``[x1_ref, x3_ref]`` (m), thesis 0.25 and 0.3, steps at ``t = 0``.
    parameters : the chain's parameters (§3.4.2), plant and nominal model.
    disturbances : the truth disturbances of the disturbed case (§3.4.2).
    log_period : s.
    simulator : integrator settings and duration (an explicit fixed step is checked against
        the observers' speed, :func:`check_explicit_step`).
    """

    kind: str = "chain_efl"
    description: str = ""
    controller: str = "pio"
    observer_q: list[float] = field(default_factory=lambda: list(DEFAULT_Q))
    luenberger_shape: str = "butterworth"
    luenberger_poles: list[float] = field(default_factory=list)
    references: list[float] = field(default_factory=lambda: [0.25, 0.3])
    parameters: SpringChainParameters = field(default_factory=SpringChainParameters)
    disturbances: SpringChainDisturbances = field(default_factory=SpringChainDisturbances)
    log_period: float = DEFAULT_STEP
    simulator: SimulatorSettings = field(default_factory=default_simulator)

    def validate(self):
        name = type(self).__name__
        if self.controller not in CONTROLLERS:
            raise ValueError(f"{name}.controller must be one of {CONTROLLERS}, got "
                             f"{self.controller!r}")
        if self.luenberger_shape not in LUENBERGER_SHAPES:
            raise ValueError(f"{name}.luenberger_shape must be one of {LUENBERGER_SHAPES}, got "
                             f"{self.luenberger_shape!r}")
        if self.luenberger_poles:
            ws = as_vector(f"{name}.luenberger_poles", self.luenberger_poles, 3,
                           meaning="w_a, w_b, w_c of (s + w)^r for observers (3.27)-(3.29)")
            for i, w in enumerate(ws):
                as_real(f"{name}.luenberger_poles[{i}]", float(w), low=0.0, low_open=True)
        qs = as_vector(f"{name}.observer_q", self.observer_q, 3,
                       meaning="one q per observer (3.27), (3.28), (3.29)")
        for i, q in enumerate(qs):
            as_real(f"{name}.observer_q[{i}]", float(q), low=1.0, high=1e30)
        as_vector(f"{name}.references", self.references, 2, meaning="x1_ref, x3_ref")
        check_explicit_step(self.simulator, self.observer_q)
        as_real(f"{name}.log_period", self.log_period, low=0.0, low_open=True)
        self.parameters.validate()
        self.disturbances.validate()
        self.simulator.validate()
        return self


def _matched_poles(config: ChainLoopConfig, r: int, q: float, channel: int) -> np.ndarray:
    """The EFL-Lue poles of an ``r``-chain: ``(s + w)^r`` from ``config.luenberger_poles``, or
    matched to its PI-Observer at ``q``."""
    if config.luenberger_poles:
        return np.full(r, -float(config.luenberger_poles[channel]))
    A, _, C, N = integrator_chain(r)
    return matched_luenberger_poles(pi_observer_gain(A, C, N, q), r, shape=config.luenberger_shape)


def make_chain_diagram(config: ChainLoopConfig, *, disturbed: bool = True,
                       pole_scale: float = 1.0, native: bool = True) -> BuiltDiagram:
    """Build the chain's closed loop.

    Parameters
    ----------
    config : ChainLoopConfig
    disturbed : bool
        Apply ``config.disturbances`` to the plant (False: none).
    pole_scale : float
        Factor on the controller poles (3.30)–(3.31) (the family of gains of ``P_K`` (3.32)).
    native : bool
        True (default): the plant, the estimate maps and the linearizing feedback as their C++
        realisations (:func:`~drake_pio.systems.native.native_system`; same equations and
        ports, about 3× less CPU per run, without the Python systems' ``NonFiniteError`` and
        ``SingularDecouplingError`` checks — ``run_simulation`` checks the state after every
        step; docs/decisions/native-loops.md).  False: the Python systems.

    Returns
    -------
    BuiltDiagram
        ``loggers``: ``"x"`` (plant state), ``"u"``, ``"v"`` (3.12), ``"xi_hat"`` (chain
        estimates), ``"x_hat"`` (the state estimate of (3.3)), ``"ref"``, ``"d"`` (the
        disturbances), for EFL-PIO also ``"eta_hat"`` (observers 1–2) and ``"eta3_hat"``
        (observer 3).  ``parts``: ``"plant"``, ``"controller"``
        (:class:`~drake_pio.builders.efl.EflController`), ``"third_observer"``,
        ``"estimate_maps"``, ``"integrals"`` (``"int_u2"``: ``∫uᵀu dt``, ``"int_e2"``:
        ``∫eᵀe dt`` with ``e = [x1, x3] - ref`` — the two entries of ``P_K`` (3.32) as
        :class:`~drake_pio.builders.metrics.SquareIntegral` states of the diagram).

    Raises
    ------
    ValueError
        A bad config (:meth:`ChainLoopConfig.validate`) or ``pole_scale``.
    """
    config.validate()
    controller = config.controller
    qs = [float(q) for q in config.observer_q]
    params = config.parameters
    dist = config.disturbances if disturbed else SpringChainDisturbances.none()
    name = "efl_pio" if controller == "pio" else "efl_lue"

    b = DiagramBuilder()
    plant = b.AddSystem(maybe_native(SpringChain(parameters=params, disturbances=dist,
                                                 name="spring_chain"), native))
    efl = exact_feedback_linearization(*spring_chain_symbolic(params))
    r = efl.relative_degrees
    ref = add_chain_reference(b, r, config.references, 0.0, name="reference")
    maps = b.AddSystem(maybe_native(SpringChainEstimateMaps(params, name=f"{name}_estimate_maps"),
                                    native))
    b.Connect(plant.get_measured_output_port(), maps.get_measured_output_input_port())

    # Observer 3 (3.29): x2 measured, known input v3, unknown input η3 = d2/m.
    A, B, C, N = integrator_chain(2)
    if controller == "pio":
        third = b.AddSystem(PIObserver(A, B, C, N, pi_observer_gain(A, C, N, qs[2]).L,
                                       name=f"{name}_observer_2"))
    else:
        third = b.AddSystem(LuenbergerObserver(
            A, B, C, chain_observer_gain(_matched_poles(config, 2, qs[2], 2)),
            name=f"{name}_observer_2"))
    b.Connect(maps.get_third_observer_input_output_port(),
              third.get_observed_system_input_input_port())
    pick_x2 = b.AddNamedSystem(f"{name}_pick_x2", MatrixGain(np.array([[0.0, 1.0, 0.0]])))
    b.Connect(plant.get_measured_output_port(), pick_x2.get_input_port())
    b.Connect(pick_x2.get_output_port(), third.get_observed_system_output_input_port())

    def state_estimate(builder, *, chain_estimate, disturbance_estimate, measured_output,
                       linearized_input):
        builder.Connect(chain_estimate, maps.get_chain_estimate_input_port())
        builder.Connect(third.get_estimated_state_output_port(),
                        maps.get_second_mass_estimate_input_port())
        return maps.get_state_estimate_output_port()

    kw = dict(observer_q=qs[:2]) if controller == "pio" else \
        dict(observer_poles=_ragged([_matched_poles(config, r[0], qs[0], 0),
                                     _matched_poles(config, r[1], qs[1], 1)]))
    ctrl = add_efl_controller(b, efl, measured_output=plant.get_controlled_output_port(),
                              reference=ref, controller_poles=_ragged(scaled_controller_poles(pole_scale)),
                              observer=controller, state_estimate=state_estimate, name=name,
                              native=native, **kw)
    b.Connect(ctrl.control, plant.get_control_input_port())
    b.Connect(ctrl.control, maps.get_control_input_port())

    # P_K (3.32) as diagram states: exact to the integration, independent of the log period.
    pick_e = np.zeros((2, 12))
    pick_e[0, 0], pick_e[0, 6], pick_e[1, 2], pick_e[1, 8] = 1.0, -1.0, 1.0, -1.0
    # errstate: numpy's object-dtype matmul inside add_square_integral (symbolic M w) reports
    # a floating-point flag left set by earlier compiled code; nothing is computed in floats.
    with np.errstate(invalid="ignore"):
        integrals = {"int_e2": add_square_integral(b, [plant.get_state_output_port(), ref], "int_e2",
                                                   matrix=pick_e),
                     "int_u2": add_square_integral(b, ctrl.control, "int_u2")}
    log = SharedLogger(b, config.log_period)
    logs = {"x": log.add(plant.get_state_output_port(), "state"),
            "u": log.add(ctrl.control, "control"),
            "v": log.add(ctrl.linearized_input, "linearized_input"),
            "xi_hat": log.add(ctrl.chain_estimate, "chain_estimate"),
            "x_hat": log.add(ctrl.state_estimate, "state_estimate"),
            "ref": log.add(ref, "reference"),
            "d": log.add(plant.get_disturbance_output_port(), "disturbance")}
    if controller == "pio":
        logs["eta_hat"] = log.add(ctrl.disturbance_estimate, "eta_hat")
        logs["eta3_hat"] = log.add(third.get_estimated_disturbance_output_port(), "eta3_hat")
    log.finish()
    diagram = b.Build()
    diagram.set_name(f"chain_{name}_{'disturbed' if disturbed else 'nominal'}")
    return BuiltDiagram(diagram=diagram, config=config, loggers=logs,
                        parts={"plant": plant, "controller": ctrl, "third_observer": third,
                               "estimate_maps": maps, "integrals": integrals})
