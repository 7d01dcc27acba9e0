r"""The flexible-joint arm's EFL-PIO / EFL-Lue closed loop (thesis §3.4.1) as one Drake diagram.

Input-state-output linearization of ``y = x1`` (relative degree 4, (3.19)–(3.21)): the observer
runs on the linear model in ``z = T(x)`` coordinates (:func:`arm_observer_model`) with the
disturbance on ``z2``, the measured ``z1, z3`` computed from the measured angles ``x1, x3`` and
the known input ``ṽ``; :class:`~drake_pio.systems.flexible_joint_arm.ArmCoordinateMaps` holds
the nonlinear maps around it, :func:`add_arm_efl_controller` the controller, and
:func:`make_arm_diagram` the loop with the plant (truth of §3.4.1 in the ``"disturbed"`` case:
``I_real = 0.75 I`` and ``M_ex = 3 N·mm`` from ``t = 3 s``).

::

    reference ──► arm_efl (observer on (3.21), ṽ = -K(ẑ - z_ref) - K_3 d̂, v = ṽ + c(x̂) d̂, (3.3)) ──► u
                     ▲                                                                            │
                     └──────────── measured [x1, x3] ◄── FlexibleJointArm ◄── external torque ◄───┘
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, Multiplexer, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial
from pydrake.systems.analysis import SimulatorConfig

from .._validation import as_real, reject_unknown
from ..design import extended_model, luenberger_gain_place, pi_observer_gain
from ..design.placement import chain_feedback_gain, integrator_chain
from ..efl import exact_feedback_linearization
from ..efl.derivation import FeedbackLinearization
from ..errors import DimensionError
from ..simulation import SharedLogger, SimulatorSettings
from ..systems.efl_feedback import ExactLinearizingFeedback, StateBoundMonitor
from ..systems.flexible_joint_arm import (ArmCoordinateMaps, FlexibleJointArm,
                                          FlexibleJointArmParameters, arm_symbolic,
                                          disturbance_gain)
from ..systems.native import maybe_native
from ..systems.observers import LuenbergerObserver, PIObserver
from .base import BuiltDiagram
from .efl import OBSERVER_KINDS, add_chain_reference
from .metrics import add_square_integral

__all__ = ["ArmEflController", "ArmLoopConfig", "CASES", "add_arm_efl_controller",
           "arm_observer_model", "make_arm_diagram", "set_loop_state"]

CASES = ("nominal", "disturbed")


@dataclass
class ArmLoopConfig:
    """The arm's closed loop of §3.4.1 under one controller (units: rad, s, N·m).

    Attributes
    ----------
    kind : "arm_efl".
    description : one line for ``drake-pio list``.
    controller : "pio" (EFL-PIO) or "luenberger" (EFL-Lue).
    observer_design : "thesis" (PIO gain designed on (3.21) with ``N = e_2``) or "loop"
        (gain designed for the error dynamics' real column ``e_2 - c_0 e_4``; see
        :func:`arm_observer_model`).  Ignored for "luenberger".
    controller_poles : 4 poles of ``A - b K`` (1/s), the same for both controllers.
    observer_q : PI-Observer weight ``q`` of (2.21); 0 means: place ``observer_poles``.
    observer_poles : 5 (PIO) or 4 (Luenberger) observer poles (1/s).
    disturbance_rejection : keep the ``-K_3 d̂`` term of ``ṽ`` (True).  False removes only it:
        ``c(x̂) d̂`` (the inverse of ``ṽ = v - c(x) d``, (3.21)) stays, so the estimate still
        cancels the disturbance's entry through ``z4`` and the loop rests with the steady
        offset ``z3* = -d`` that ``K_3 d̂`` removes (docs/decisions/arm-loop.md).
    angle_bound : bound on the link and rotor angles ``|x1|, |x3|`` (rad; default 3, three
        times the unit step, below half a turn); a run that leaves it ends at once with
        :class:`~drake_pio.errors.DivergenceError` (0: no bound; docs/decisions/arm-loop.md).
    reference_step, reference_step_time : the unit step of the link angle (rad, s).
    inertia_factor : ``I_real / I`` in the disturbed case (0.75).
    external_torque, external_torque_time : ``M_ex`` (N·m; 3 N·mm = 3e-3) and its onset (s).
    log_period : s.
    simulator : integrator settings and duration.
    """

    kind: str = "arm_efl"
    description: str = ""
    controller: str = "pio"
    observer_design: str = "loop"
    controller_poles: list[float] = field(default_factory=lambda: [-10.0, -10.0, -10.0, -10.0])
    observer_q: float = 0.0
    observer_poles: list[float] = field(default_factory=lambda: [-3000.0, -3030.0, -3060.0,
                                                                 -3090.0, -3120.0])
    disturbance_rejection: bool = True
    reference_step: float = 1.0
    reference_step_time: float = 0.5
    inertia_factor: float = 0.75
    external_torque: float = 3e-3
    external_torque_time: float = 3.0
    log_period: float = 0.005
    angle_bound: float = 3.0
    simulator: SimulatorSettings = field(default_factory=lambda: SimulatorSettings(
        duration=6.0, wall_clock_limit=300.0,
        config=SimulatorConfig(integration_scheme="radau3", accuracy=1e-4, max_step_size=1e-2)))

    def validate(self):
        name = type(self).__name__
        if self.controller not in ("pio", "luenberger"):
            raise ValueError(f"{name}.controller must be 'pio' or 'luenberger', got "
                             f"{self.controller!r}")
        if self.observer_design not in ("thesis", "loop"):
            raise ValueError(f"{name}.observer_design must be 'thesis' or 'loop', got "
                             f"{self.observer_design!r}")
        as_real(f"{name}.observer_q", self.observer_q, low=0.0, high=1e30)
        as_real(f"{name}.inertia_factor", self.inertia_factor, low=0.0, low_open=True)
        as_real(f"{name}.log_period", self.log_period, low=0.0, low_open=True)
        as_real(f"{name}.angle_bound", self.angle_bound, low=0.0)
        self.simulator.validate()
        return self

    @property
    def label(self) -> str:
        if self.controller == "luenberger":
            return "EFL-Lue"
        return f"EFL-PIO ({self.observer_design} design)"


def arm_observer_model(params, *, design: str = "thesis"):
    """The observer model of the arm in ``z`` coordinates: ``(A, b, C, N, N_design)``.

    ``A`` the 4-chain, ``b = e_4``, ``C`` picks ``z1`` and ``z3`` (erratum of the print: not ``z2``, docs/decisions/arm-loop.md),
    ``N = e_2`` (3.21): the observer always runs ``ẑ' = A ẑ + b ṽ + N d̂ + L1 (y - C ẑ)``,
    ``d̂' = L2 (y - C ẑ)`` with the known input ``ṽ``.  ``N_design`` is the column the gain
    ``L`` is designed for:

    * ``design="thesis"`` — ``N_design = e_2``, the thesis's design on (3.21).
    * ``design="loop"`` — the column the estimation error really enters with.  The loop
      applies ``v = ṽ + c(x̂) d̂`` while the plant has ``z4' = v - c(x) d``
      (``c(x) = MgL/I cos x1 + k/I``), so with ``e_d = d - d̂`` the error dynamics are
      ``e_z' = A e_z + (e_2 - c e_4) e_d - L1 C e_z``: ``N_design = e_2 - c_0 e_4`` with
      ``c_0 = c(0) = MgL/I + k/I`` (``k/I`` dominates: ``c`` varies by 1 % over all ``x1``).
      Designed there, ``A_e(N_design) - L C_e`` is the true error dynamics (up to that 1 %).

    Measured (Jacobian of the whole loop at the origin, controller poles ``(s+10)^4``; the
    scenarios ``diagrams/arm_efl_pio*.yaml``):

    * thesis design, Riccati ``q`` — three regimes (the q map of ``diagrams/arm_q_map.yaml``,
      largest real part at the origin / at the rest point under ``0.75 I`` and ``M_ex``):
      ``10 <= q <= 1e8`` stable but slow (``q = 1``: ``+0.83`` at the origin), with a lightly damped joint mode (``Re = -0.92 … -0.05``
      at 243–278 rad/s); ``1e9 <= q <= 1e14`` unstable (``+0.14`` at 1e9, ``+4.5`` at 1e12;
      at 1e14 only under the torque, ``+1.7``); ``1e15 <= q <= 1e26`` stable and accurate
      again (``-9.98 / -4.36`` at 1e16, steady error ``~1e-12`` rad at 10 s): a fast enough
      PI-Observer tolerates the column mismatch.  Above 1e26 the finite-difference Jacobian
      (``‖J‖ ~ √q``) no longer resolves the spectrum; the map's runs decide there
      (docs/decisions/chapter3.md).
    * loop design, 5 placed poles at ``-w``: stable for every ``w >= 300`` tried; with the
      0.75 I error the dominant pair tends to the roots of
      ``s^4 + K4 s^3 + 4/3 (K3 s^2 + K2 s + K1)`` (-4.6 ± 2.5j) as ``w`` grows
      (-0.32 at w = 300, -2.39 at 1000, -5.0 at 3000); unstable at w = 100.
      (The Riccati gain on this column leaves two poles at -0.98 ± 0.68j for 1e6 … 1e18 —
      the unit weights are badly scaled for ``c_0 ≈ 5.6e4``; use pole placement — is
      unstable for q <= 1e3 (``+0.20`` at ``q = 1``) and for 1e19 … 1e23 under the torque,
      and has no verified Riccati solution from 1e24; the q map.)
    """
    if design not in ("thesis", "loop"):
        raise ValueError(f"observer_design must be 'thesis' or 'loop', got {design!r}")
    A, b, _, _ = integrator_chain(4)
    C = np.zeros((2, 4)); C[0, 0] = 1.0; C[1, 2] = 1.0
    N = np.zeros((4, 1)); N[1, 0] = 1.0
    N_design = N.copy()
    if design == "loop":
        N_design[3, 0] = -disturbance_gain(params, 0.0)
    return A, b, C, N, N_design


@dataclass
class ArmEflController:
    """Parts of :func:`add_arm_efl_controller`: ports ``control`` (u), ``shifted_input`` (ṽ),
    ``linearized_input`` (v), ``estimated_z`` (4), ``disturbance_estimate`` (1, zero for
    EFL-Lue), ``state_estimate`` (x̂), the systems and the gains."""

    control: object
    shifted_input: object
    linearized_input: object
    estimated_z: object
    disturbance_estimate: object
    state_estimate: object
    observer: object
    maps: ArmCoordinateMaps
    feedback: ExactLinearizingFeedback
    K: np.ndarray
    L: np.ndarray


def add_arm_efl_controller(builder: DiagramBuilder, efl: FeedbackLinearization, params, *,
                           measured_angles, reference, controller_poles, observer: str = "pio",
                           observer_q=None, observer_poles=None, observer_design: str = "thesis",
                           disturbance_rejection: bool = True, name: str = "arm_efl",
                           native: bool = False, **kwargs) -> ArmEflController:
    """EFL-PIO / EFL-Lue of the flexible-joint arm (§3.4.1, with the errata of docs/decisions/arm-loop.md).

    Observer on (3.21) (:func:`arm_observer_model`) fed with ``[z1, z3]`` computed from the
    measured ``x1, x3``; control ``ṽ = -K (ẑ - z_ref) - K_3 d̂`` (the ``K_3 d̂`` term rejects
    a constant ``d``: under it the linear model rests at ``z* = [r, 0, -d, 0]``); then
    ``v = ṽ + c(x̂1) d̂`` and (3.3) at ``x̂ = T^-1 ẑ``.  EFL-Lue: a Luenberger observer on
    ``z' = A z + b ṽ``, ``d̂ = 0``, the same ``K``.

    Parameters
    ----------
    efl : FeedbackLinearization of the nominal arm (``h = x1``).
    params : FlexibleJointArmParameters (nominal).
    measured_angles : OutputPort (2) — measured ``[x1, x3]``.
    reference : OutputPort (4) — ``z_ref = [r, 0, 0, 0]`` (:func:`add_chain_reference`).
    controller_poles : 4 poles of ``A - b K``.
    observer : "pio" | "luenberger".
    observer_q : float — PI-Observer weight q (Riccati (2.21)); or ``observer_poles`` (5 for
        the PIO, 4 for Luenberger; pole placement).
    observer_design : "thesis" | "loop" — the column the gain is designed for, see
        :func:`arm_observer_model` ("loop" is this library's design, "thesis" the thesis's).
    disturbance_rejection : bool — include ``-K_3 d̂`` in ``ṽ`` (True).  False removes only
        that term; ``v = ṽ + c(x̂) d̂`` is kept (docs/decisions/arm-loop.md).
    native : bool — the coordinate maps and the linearizing feedback as their C++ realisations
        (:func:`~drake_pio.systems.native.native_system`, without the Python systems'
        ``NonFiniteError`` / ``SingularDecouplingError`` checks; docs/decisions/native-loops.md).
        Default False, the Python systems.
    """
    reject_unknown("add_arm_efl_controller", kwargs)
    if observer not in OBSERVER_KINDS:
        raise ValueError(f"observer must be one of {OBSERVER_KINDS}, got {observer!r}")
    if efl.relative_degrees != (4,):
        raise ValueError(f"the arm's derivation must have relative degree (4,), got "
                         f"{efl.relative_degrees}")
    if measured_angles.size() != 2 or reference.size() != 4:
        raise DimensionError(f"measured_angles must have 2 entries and reference 4, got "
                             f"{measured_angles.size()} and {reference.size()}")
    K = chain_feedback_gain(controller_poles)
    if K.shape != (1, 4):
        raise DimensionError(f"controller_poles must hold 4 poles, got {controller_poles!r}")
    A, b, C, N, N_design = arm_observer_model(params, design=observer_design)
    maps = builder.AddSystem(maybe_native(ArmCoordinateMaps(params, name=f"{name}_coordinate_maps"),
                                          native))
    builder.Connect(measured_angles, maps.get_measured_angles_input_port())
    if observer == "pio":
        if observer_poles is not None:
            mod = extended_model(A, b, C, N_design)
            L = luenberger_gain_place(mod.A_e, mod.C_e, observer_poles)
        elif observer_q is not None:
            L = pi_observer_gain(A, C, N_design, observer_q).L
        else:
            raise ValueError("observer='pio' needs observer_q or observer_poles")
        obs = builder.AddSystem(PIObserver(A, b, C, N, L, name=f"{name}_observer"))
        d_port = obs.get_estimated_disturbance_output_port()
    else:
        if observer_poles is None:
            raise ValueError("observer='luenberger' needs observer_poles (4 poles)")
        L = luenberger_gain_place(A, C, observer_poles)
        obs = builder.AddSystem(LuenbergerObserver(A, b, C, L, name=f"{name}_observer"))
        d_port = builder.AddNamedSystem(f"{name}_no_disturbance_estimate",
                                        ConstantVectorSource(np.zeros(1))).get_output_port(0)
    # The K_3 d̂ column of ṽ sees d_rejected; c(x̂) d̂ in v always sees d̂.
    if not disturbance_rejection:
        d_rejected = builder.AddNamedSystem(f"{name}_disturbance_rejection_off",
                                            ConstantVectorSource(np.zeros(1))).get_output_port(0)
    else:
        d_rejected = d_port
    builder.Connect(maps.get_measured_z_output_port(), obs.get_observed_system_output_input_port())
    z_port = obs.get_estimated_state_output_port()
    # ṽ = -K (ẑ - z_ref) - K_3 d̂
    mux = builder.AddNamedSystem(f"{name}_feedback_inputs", Multiplexer([4, 4, 1]))
    gain = builder.AddNamedSystem(f"{name}_state_feedback",
                                  MatrixGain(np.hstack([-K, K, -K[:, 2:3]])))
    builder.Connect(z_port, mux.get_input_port(0))
    builder.Connect(reference, mux.get_input_port(1))
    builder.Connect(d_rejected, mux.get_input_port(2))
    builder.Connect(mux.get_output_port(0), gain.get_input_port())
    vt_port = gain.get_output_port()
    builder.Connect(z_port, maps.get_estimated_z_input_port())
    builder.Connect(d_port, maps.get_estimated_disturbance_input_port())
    builder.Connect(vt_port, maps.get_shifted_input_input_port())
    v_port = maps.get_linearized_input_output_port()
    builder.Connect(vt_port, obs.get_observed_system_input_input_port())
    fb = builder.AddSystem(maybe_native(ExactLinearizingFeedback(efl, name=f"{name}_linearizing_feedback"),
                                        native))
    builder.Connect(maps.get_state_estimate_output_port(), fb.get_plant_state_input_port())
    builder.Connect(v_port, fb.get_linearized_input_input_port())
    return ArmEflController(control=fb.get_control_output_port(), shifted_input=vt_port,
                            linearized_input=v_port, estimated_z=z_port,
                            disturbance_estimate=d_port,
                            state_estimate=maps.get_state_estimate_output_port(), observer=obs,
                            maps=maps, feedback=fb, K=K, L=L)


def make_arm_diagram(config: ArmLoopConfig, case: str = "disturbed", *,
                     metrics: bool = True, native: bool = True) -> BuiltDiagram:
    """Build the arm's closed loop for one case.

    Parameters
    ----------
    config : ArmLoopConfig
    case : {"nominal", "disturbed"}
        ``"nominal"``: plant = model, no torque; ``"disturbed"``: ``I_real = inertia_factor · I``
        and ``M_ex = external_torque`` from ``external_torque_time``.
    metrics : bool
        Add the two integral states of ``parts["integrals"]`` (False: the loop's states only,
        e.g. for its Jacobian).
    native : bool
        True (default): the plant, the coordinate maps and the linearizing feedback as their
        C++ realisations (:func:`~drake_pio.systems.native.native_system`; same equations and
        ports, without the Python systems' ``NonFiniteError`` / ``SingularDecouplingError``
        checks — ``run_simulation`` checks the state after every step, the
        ``StateBoundMonitor`` stays; the maps and the feedback add one constant state each per
        output port; docs/decisions/native-loops.md).  False: the Python systems.

    Returns
    -------
    BuiltDiagram
        ``loggers``: ``"x"`` (plant state), ``"u"``, ``"d_hat"``, ``"z_hat"``, ``"ref"``,
        ``"m_ex"`` (the torque); ``parts``: ``"plant"``, ``"controller"``
        (:class:`ArmEflController`), ``"truth"`` (the plant's
        :class:`~drake_pio.systems.flexible_joint_arm.FlexibleJointArmParameters`),
        ``"integrals"`` (``"int_e2"``: ``∫(x1 - r)² dt``, ``"int_u2"``: ``∫u² dt``, as
        :class:`~drake_pio.builders.metrics.SquareIntegral` states).  With
        ``config.angle_bound > 0`` a :class:`~drake_pio.systems.efl_feedback.StateBoundMonitor`
        on the measured angles ends a diverging run.

    Raises
    ------
    ValueError
        A bad config or ``case``.
    """
    config.validate()
    if case not in CASES:
        raise ValueError(f"make_arm_diagram: case must be one of {CASES}, got {case!r}")
    nominal = FlexibleJointArmParameters()
    disturbed = case == "disturbed"
    truth = nominal.with_link_inertia_factor(config.inertia_factor) if disturbed else nominal
    m_ex = config.external_torque if disturbed else 0.0
    b = DiagramBuilder()
    plant = b.AddSystem(maybe_native(FlexibleJointArm(truth, name="flexible_joint_arm"), native))
    t_on = max(float(config.external_torque_time), 0.0)
    knots = [0.0, t_on, t_on + 1.0] if t_on > 0 else [0.0, 1.0]
    vals = [[0.0, m_ex, m_ex]] if t_on > 0 else [[m_ex, m_ex]]
    torque = b.AddNamedSystem("external_torque", TrajectorySource(
        PiecewisePolynomial.ZeroOrderHold(knots, np.array(vals)), 0, True))
    b.Connect(torque.get_output_port(0), plant.get_external_torque_input_port())
    efl = exact_feedback_linearization(*arm_symbolic(nominal))
    ref = add_chain_reference(b, efl.relative_degrees, [config.reference_step],
                              config.reference_step_time, name="reference")
    poles = list(config.observer_poles) if config.observer_q == 0.0 else None
    ctrl = add_arm_efl_controller(
        b, efl, nominal, measured_angles=plant.get_measured_output_port(), reference=ref,
        controller_poles=list(config.controller_poles), observer=config.controller,
        observer_q=config.observer_q if config.observer_q > 0 else None, observer_poles=poles,
        observer_design=config.observer_design,
        disturbance_rejection=config.disturbance_rejection,
        name="efl_pio" if config.controller == "pio" else "efl_lue", native=native)
    b.Connect(ctrl.control, plant.get_control_input_port())
    # ∫e², ∫u² as diagram states (exact to the integrator's accuracy, independent of the log).
    # errstate: numpy's object-dtype matmul inside add_square_integral (symbolic M w) reports
    # a floating-point flag left set by earlier compiled code; nothing is computed in floats.
    with np.errstate(invalid="ignore"):
        integrals = {} if not metrics else {
            "int_e2": add_square_integral(b, [plant.get_state_output_port(), ref], "int_e2",
                                          matrix=[[1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0]]),
            "int_u2": add_square_integral(b, ctrl.control, "int_u2")}
    if config.angle_bound > 0:
        monitor = b.AddSystem(StateBoundMonitor(2, config.angle_bound, labels=["x1", "x3"],
                                                name="arm_angle_bound"))
        b.Connect(plant.get_measured_output_port(), monitor.get_input_port(0))
    log = SharedLogger(b, config.log_period)
    logs = {"x": log.add(plant.get_state_output_port(), "state"),
            "u": log.add(ctrl.control, "control"),
            "d_hat": log.add(ctrl.disturbance_estimate, "d_hat"),
            "z_hat": log.add(ctrl.estimated_z, "z_hat"),
            "ref": log.add(ref, "reference"),
            "m_ex": log.add(torque.get_output_port(0), "torque")}
    log.finish()
    diagram = b.Build()
    diagram.set_name(f"arm_{config.controller}_{case}")
    return BuiltDiagram(diagram=diagram, config=config, loggers=logs,
                        parts={"plant": plant, "controller": ctrl, "truth": truth,
                               "integrals": integrals})


def set_loop_state(built: BuiltDiagram, root_context, x_plant, z_observer) -> None:
    """Set the plant state and the observer's estimate in a root context of the loop
    (``built`` from :func:`make_arm_diagram`)."""
    plant = built.parts["plant"]
    plant.GetMyMutableContextFromRoot(root_context).SetContinuousState(x_plant)
    built.parts["controller"].observer.set_initial_estimate(
        root_context, np.asarray(z_observer, dtype=float))
