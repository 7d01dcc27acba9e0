"""EFL-PIO and EFL-Lue controllers as Drake diagrams (thesis §3.2, (3.3), (3.10)–(3.12)).

Generic over channels: :func:`add_efl_controller` adds, for a
:class:`~drake_pio.efl.FeedbackLinearization` with relative degrees ``r_1 … r_m``,

* one observer per channel on the integrator chain (3.10) with the measured ``y_i`` — a
  PI-Observer (3.11) with the unknown input on the last state of the chain (EFL-PIO), or a
  Luenberger observer (EFL-Lue);
* the state feedback with disturbance rejection (3.12)
  ``v_i = -K^i (x̂^i - x_ref^i) - d̂_i`` (``d̂ = 0`` for EFL-Lue), ``K^i`` by pole placement,
  the same ``K`` for both controllers;
* the linearizing feedback (3.3) :class:`~drake_pio.systems.efl_feedback.ExactLinearizingFeedback`
  evaluated at a plant-state estimate ``x̂``.

``x̂`` is what the thesis's §3.3.2 discusses ("availability of all the states"): when the
coordinates (3.5) are a linear invertible map of ``x`` (``n = Σ r_i``, e.g. the pendulum),
the builder inverts it; otherwise the caller passes ``state_estimate``, a function that adds
the reconstruction (measured positions, chain estimates, extra observers as (3.29)) and
returns the port of ``x̂``.

:func:`add_arm_efl_controller` is the input-state-output variant of §3.4.1 for the
flexible-joint arm (disturbance on ``z2``, measurements ``z1, z3``, the input ``ṽ``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from pydrake.symbolic import Jacobian
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, MatrixGain, Multiplexer

from ..signals import add_piecewise_constant
from .._validation import as_vector, reject_unknown
from ..design import luenberger_gain_place, pi_observer_gain
from ..efl.derivation import (FeedbackLinearization, chain_feedback_gain, chain_observer_gain,
                              integrator_chain)
from ..errors import DimensionError, NonFiniteError
from ..systems.efl_feedback import ExactLinearizingFeedback

__all__ = ["EflController", "add_efl_controller", "add_chain_reference",
           "ArmEflController", "ArmCoordinateMaps", "add_arm_efl_controller",
           "arm_observer_model"]

OBSERVER_KINDS = ("pio", "luenberger")


def _observers():
    # Imported lazily: the lead's observers module is the one implementation of (2.9).
    from ..systems import observers
    return observers


@dataclass
class EflController:
    """The parts :func:`add_efl_controller` added (ports are the diagram's wiring points).

    Attributes
    ----------
    control : OutputPort (m) — ``u`` of (3.3); connect it to the plant.
    linearized_input : OutputPort (m) — ``v`` of (3.12).
    chain_estimate : OutputPort (Σ r_i) — ``x̂^1; …; x̂^m`` stacked.
    disturbance_estimate : OutputPort (m) or None — ``d̂`` (None for EFL-Lue).
    state_estimate : OutputPort (n) — ``x̂`` fed to the linearizing feedback.
    feedback : ExactLinearizingFeedback
    observers : list of the per-channel observer systems
    state_feedback_gains : list of (1, r_i) arrays ``K^i``
    observer_gains : list of the per-channel gains ``L_i`` ((r_i+1, 1) or (r_i, 1))
    """

    control: object
    linearized_input: object
    chain_estimate: object
    disturbance_estimate: object
    state_estimate: object
    feedback: ExactLinearizingFeedback
    observers: list
    state_feedback_gains: list
    observer_gains: list
    observer_kind: str = "pio"


def _per_channel(name, value, m):
    if value is None:
        return [None] * m
    if np.isscalar(value) or (isinstance(value, np.ndarray) and value.ndim == 0):
        return [value] * m   # one value for every channel (ragged per-channel lists stay lists)
    vals = list(value)
    if len(vals) != m:
        raise DimensionError(f"{name} must give one entry per channel (m = {m}), got {len(vals)}")
    return vals


def _linear_state_map(efl: FeedbackLinearization):
    """``x = M ξ`` when ξ(x) (3.5) is linear and invertible, else None."""
    if efl.total_relative_degree != efl.num_states:
        return None
    Jx = Jacobian(efl.coordinates, efl.x)
    try:
        J = np.array([[float(e.Evaluate()) for e in row] for row in Jx])
    except RuntimeError:
        return None                     # depends on x: nonlinear coordinates
    if np.linalg.matrix_rank(J) < efl.num_states:
        return None
    return np.linalg.inv(J)


def add_efl_controller(builder: DiagramBuilder, efl: FeedbackLinearization, *,
                       measured_output, reference, controller_poles, observer: str = "pio",
                       observer_q=None, observer_poles=None,
                       state_estimate: Callable | None = None,
                       feedback_options: dict | None = None, name: str = "efl_pio",
                       **kwargs) -> EflController:
    """Add an EFL-PIO (``observer="pio"``) or EFL-Lue (``"luenberger"``) controller.

    Parameters
    ----------
    builder : DiagramBuilder
    efl : FeedbackLinearization
        The nominal derivation (``m`` channels, relative degrees ``r_i``).
    measured_output : OutputPort (m)
        The measured controlled outputs ``y_i = h_i(x)`` (possibly noisy).
    reference : OutputPort (Σ r_i)
        ``x_ref^1; …; x_ref^m`` (``[y_ref_i, ẏ_ref_i, …]`` per channel; see
        :func:`add_chain_reference`).
    controller_poles : sequence (per channel) of sequences of r_i poles
        Closed-loop poles of ``A_i - B_i K^i`` (1/s), e.g. ``[[-10, -10], [-50] * 4]``.
    observer : {"pio", "luenberger"}
    observer_q : float or per-channel sequence
        PI-Observer design weight ``q`` of (2.21) (``Q = diag(I, q)``, ``R = 1``).  Required
        for ``"pio"`` unless ``observer_poles`` is given.
    observer_poles : per-channel sequence of pole lists, optional
        Pole placement instead of Riccati: ``r_i + 1`` poles (PIO) or ``r_i`` (Luenberger).
        Required for ``"luenberger"``.
    state_estimate : callable, optional
        ``state_estimate(builder, chain_estimate=…, disturbance_estimate=…,
        measured_output=…, linearized_input=…) -> OutputPort (n)``; required when the
        coordinates (3.5) are not a linear invertible map of ``x``.
    feedback_options : dict, optional
        Keyword arguments of :class:`ExactLinearizingFeedback` (e.g. ``singular_tolerance``).
    name : str
        Prefix of every added system's name.

    Returns
    -------
    EflController

    Raises
    ------
    ValueError, DimensionError, TypeError
        Bad kinds, sizes, poles, missing ``state_estimate``, unknown keywords.
    """
    reject_unknown("add_efl_controller", kwargs)
    if observer not in OBSERVER_KINDS:
        raise ValueError(f"observer must be one of {OBSERVER_KINDS}, got {observer!r}")
    if not isinstance(efl, FeedbackLinearization):
        raise TypeError(f"efl must be a FeedbackLinearization, got {type(efl).__name__}")
    m, r = efl.num_channels, list(efl.relative_degrees)
    if measured_output.size() != m:
        raise DimensionError(f"measured_output must have m = {m} entries, got "
                             f"{measured_output.size()}")
    if reference.size() != sum(r):
        raise DimensionError(f"reference must have Σ r_i = {sum(r)} entries (relative degrees "
                             f"{r}), got {reference.size()}")
    poles = _per_channel("controller_poles", controller_poles, m)
    K = []
    for i, p in enumerate(poles):
        if p is None or len(np.atleast_1d(p)) != r[i]:
            raise DimensionError(f"controller_poles[{i}] must hold r_{i} = {r[i]} poles, got {p!r}")
        K.append(chain_feedback_gain(p))
    qs = _per_channel("observer_q", observer_q, m)
    ops = _per_channel("observer_poles", observer_poles, m) if observer_poles is not None \
        else [None] * m
    if observer == "luenberger" and any(p is None for p in ops):
        raise ValueError("observer='luenberger' needs observer_poles (r_i poles per channel)")
    if observer == "pio" and any(q is None and p is None for q, p in zip(qs, ops)):
        raise ValueError("observer='pio' needs observer_q or observer_poles for every channel")

    obs_mod = _observers()
    y_split = builder.AddNamedSystem(f"{name}_split_y", Demultiplexer(m, 1))
    builder.Connect(measured_output, y_split.get_input_port(0))
    v_split = builder.AddNamedSystem(f"{name}_split_v", Demultiplexer(m, 1))
    chain_mux = builder.AddNamedSystem(f"{name}_chain_estimate", Multiplexer(r))
    d_mux = builder.AddNamedSystem(f"{name}_disturbance_estimate", Multiplexer([1] * m)) \
        if observer == "pio" else None
    observers, gains = [], []
    for i in range(m):
        A, B, C, N = integrator_chain(r[i])
        if observer == "pio":
            if ops[i] is not None:
                if len(np.atleast_1d(ops[i])) != r[i] + 1:
                    raise DimensionError(f"observer_poles[{i}] must hold r_{i} + 1 = {r[i] + 1} "
                                         f"poles (PI-Observer), got {ops[i]!r}")
                L = chain_observer_gain(ops[i])   # the extended chain is an (r_i+1)-chain
            else:
                L = pi_observer_gain(A, C, N, qs[i]).L
            obs = builder.AddSystem(obs_mod.PIObserver(A, B, C, N, L, name=f"{name}_observer_{i}"))
            builder.Connect(obs.GetOutputPort("estimated_disturbance"), d_mux.get_input_port(i))
        else:
            if len(np.atleast_1d(ops[i])) != r[i]:
                raise DimensionError(f"observer_poles[{i}] must hold r_{i} = {r[i]} poles "
                                     f"(Luenberger), got {ops[i]!r}")
            L = chain_observer_gain(ops[i])
            obs = builder.AddSystem(obs_mod.LuenbergerObserver(A, B, C, L,
                                                               name=f"{name}_observer_{i}"))
        builder.Connect(v_split.get_output_port(i), obs.GetInputPort("observed_system_input"))
        builder.Connect(y_split.get_output_port(i), obs.GetInputPort("observed_system_output"))
        builder.Connect(obs.GetOutputPort("estimated_state"), chain_mux.get_input_port(i))
        observers.append(obs)
        gains.append(L)

    # (3.12): v = -K (x̂ - x_ref) - d̂, K block-diagonal.
    nr = sum(r)
    Kb = np.zeros((m, nr))
    off = 0
    for i in range(m):
        Kb[i, off:off + r[i]] = K[i]
        off += r[i]
    sizes = [nr, nr] + ([m] if observer == "pio" else [])
    v_in = builder.AddNamedSystem(f"{name}_feedback_inputs", Multiplexer(sizes))
    blocks = [-Kb, Kb] + ([-np.eye(m)] if observer == "pio" else [])
    v_gain = builder.AddNamedSystem(f"{name}_state_feedback", MatrixGain(np.hstack(blocks)))
    builder.Connect(chain_mux.get_output_port(0), v_in.get_input_port(0))
    builder.Connect(reference, v_in.get_input_port(1))
    if observer == "pio":
        builder.Connect(d_mux.get_output_port(0), v_in.get_input_port(2))
    builder.Connect(v_in.get_output_port(0), v_gain.get_input_port())
    v_port = v_gain.get_output_port()
    builder.Connect(v_port, v_split.get_input_port(0))
    d_port = d_mux.get_output_port(0) if d_mux is not None else None

    if state_estimate is None:
        M = _linear_state_map(efl)
        if M is None:
            raise ValueError(
                "the coordinates (3.5) are not a linear invertible map of x "
                f"(n = {efl.num_states}, Σ r_i = {nr}); pass state_estimate=callable that "
                "adds the reconstruction of x̂ and returns its port")
        rec = builder.AddNamedSystem(f"{name}_state_reconstruction", MatrixGain(M))
        builder.Connect(chain_mux.get_output_port(0), rec.get_input_port())
        x_port = rec.get_output_port()
    else:
        x_port = state_estimate(builder, chain_estimate=chain_mux.get_output_port(0),
                                disturbance_estimate=d_port, measured_output=measured_output,
                                linearized_input=v_port)
        if x_port.size() != efl.num_states:
            raise DimensionError(f"state_estimate must return a port of n = {efl.num_states} "
                                 f"entries, got {x_port.size()}")
    fb = builder.AddSystem(ExactLinearizingFeedback(efl, name=f"{name}_linearizing_feedback",
                                                    **(feedback_options or {})))
    builder.Connect(x_port, fb.get_plant_state_input_port())
    builder.Connect(v_port, fb.get_linearized_input_input_port())
    return EflController(control=fb.get_control_output_port(), linearized_input=v_port,
                         chain_estimate=chain_mux.get_output_port(0),
                         disturbance_estimate=d_port, state_estimate=x_port, feedback=fb,
                         observers=observers, state_feedback_gains=K, observer_gains=gains,
                         observer_kind=observer)


def add_chain_reference(builder: DiagramBuilder, relative_degrees: Sequence[int],
                        step_values, step_times=0.0, *, initial_values=None,
                        name: str = "reference"):
    """Step references for the chains: ``x_ref^i = [y_ref_i(t), 0, …, 0]`` (r_i entries).

    ``y_ref_i`` jumps from ``initial_values[i]`` (default 0) to ``step_values[i]`` at
    ``step_times[i]`` (s).  Returns the OutputPort (Σ r_i).
    """
    r = [int(k) for k in relative_degrees]
    m = len(r)
    vals = as_vector("step_values", step_values, m, meaning="one per channel")
    times = as_vector("step_times", np.broadcast_to(np.asarray(step_times, float), (m,)), m)
    init = np.zeros(m) if initial_values is None else as_vector("initial_values",
                                                                initial_values, m)
    breaks = sorted(set([0.0] + [max(float(t), 0.0) for t in times]))
    if breaks[-1] == 0.0:
        breaks.append(1.0)
    samples = []
    for tb in breaks:
        col = []
        for i in range(m):
            yi = vals[i] if tb >= times[i] else init[i]
            col += [yi] + [0.0] * (r[i] - 1)
        samples.append(col)
    return add_piecewise_constant(builder, breaks, np.array(samples).T, name)


# --- the flexible-joint arm (§3.4.1): input-state-output linearization ----------------------

def arm_observer_model(params, *, design: str = "thesis"):
    """The observer model of the arm in ``z`` coordinates: ``(A, b, C, N, N_design)``.

    ``A`` the 4-chain, ``b = e_4``, ``C`` picks ``z1`` and ``z3`` (SPEC erratum: not ``z2``),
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

    * thesis design, Riccati ``q``: stable for ``q <= 1e8`` but with a lightly damped joint
      mode (``Re = -0.92 … -0.05`` at 243–278 rad/s), unstable from ``q = 1e9``
      (``Re = +0.11 … +4.5`` up to 1e12); at ``q = 1e10`` the disturbed arm's joint
      oscillation grows to ``|d| ≈ 1.9e3`` by 15 s.
    * loop design, 5 placed poles at ``-w``: stable for every ``w >= 300`` tried; with the
      0.75 I error the dominant pair tends to the roots of
      ``s^4 + K4 s^3 + 4/3 (K3 s^2 + K2 s + K1)`` (-4.6 ± 2.5j) as ``w`` grows
      (-0.32 at w = 300, -2.39 at 1000, -5.0 at 3000); unstable at w = 100.
      (The Riccati gain on this column leaves two poles at -0.98 ± 0.68j for every q: the
      unit weights are badly scaled for ``c_0 ≈ 5.6e4``; use pole placement.)
    """
    from ..systems.flexible_joint_arm import disturbance_gain
    if design not in ("thesis", "loop"):
        raise ValueError(f"observer_design must be 'thesis' or 'loop', got {design!r}")
    A, b, _, _ = integrator_chain(4)
    C = np.zeros((2, 4)); C[0, 0] = 1.0; C[1, 2] = 1.0
    N = np.zeros((4, 1)); N[1, 0] = 1.0
    N_design = N.copy()
    if design == "loop":
        N_design[3, 0] = -disturbance_gain(params, 0.0)
    return A, b, C, N, N_design


class ArmCoordinateMaps(LeafSystem):
    """The nonlinear maps around the arm's observer (§3.4.1), one system.

    .. pydrake_system::

        name: ArmCoordinateMaps
        input_ports:
        - measured_angles
        - estimated_z
        - estimated_disturbance
        - shifted_input
        output_ports:
        - measured_z
        - state_estimate
        - linearized_input

    * ``measured_z = [z1, z3](x1, x3)`` — ``z1 = x1``, ``z3 = -MgL/I sin x1 - k/I (x1 - x3)``;
    * ``state_estimate = x̂ = T^-1(ẑ)``;
    * ``linearized_input = v = ṽ + c(x̂1) d̂`` (inverse of ``ṽ = v - c(x) d``, (3.21)),
      so ``u = (I J/k)[ṽ - a(x̂) + c(x̂1) d̂]`` once (3.3) is applied to ``v``.
    All with the nominal parameters.
    """

    def __init__(self, params, name: str = "arm_coordinate_maps"):
        super().__init__()
        from ..systems import flexible_joint_arm as fja
        self._fja, self.params = fja, params
        self.set_name(name)
        self._y = self.DeclareVectorInputPort("measured_angles", 2)
        self._z = self.DeclareVectorInputPort("estimated_z", 4)
        self._d = self.DeclareVectorInputPort("estimated_disturbance", 1)
        self._vt = self.DeclareVectorInputPort("shifted_input", 1)
        self.DeclareVectorOutputPort("measured_z", 2, self._calc_zm,
                                     prerequisites_of_calc={self._y.ticket()})
        self.DeclareVectorOutputPort("state_estimate", 4, self._calc_x,
                                     prerequisites_of_calc={self._z.ticket()})
        self.DeclareVectorOutputPort("linearized_input", 1, self._calc_v,
                                     prerequisites_of_calc={self._z.ticket(), self._d.ticket(),
                                                            self._vt.ticket()})

    def _check(self, context, what, val):
        if not np.all(np.isfinite(val)):
            raise NonFiniteError(f"{self.get_name()}: non-finite {what} at t = "
                                 f"{context.get_time()}: {np.asarray(val).tolist()}")
        return val

    def _calc_zm(self, context, output):
        x1, x3 = self._y.Eval(context)
        z = self._fja.thesis_transformation(self.params, [x1, 0.0, x3, 0.0])
        output.SetFromVector(self._check(context, "measured z", np.array([z[0], z[2]])))

    def _calc_x(self, context, output):
        output.SetFromVector(self._check(context, "state estimate",
                                         self._fja.inverse_transformation(self.params,
                                                                          self._z.Eval(context))))

    def _calc_v(self, context, output):
        z1 = self._z.Eval(context)[0]
        v = self._vt.Eval(context)[0] + self._fja.disturbance_gain(self.params, z1) * \
            self._d.Eval(context)[0]
        output.SetFromVector(self._check(context, "linearized input", np.array([v])))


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
                           **kwargs) -> ArmEflController:
    """EFL-PIO / EFL-Lue of the flexible-joint arm (§3.4.1, SPEC §3 with its errata).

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
    disturbance_rejection : bool — include ``-K_3 d̂`` and ``c(x̂) d̂`` (True).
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
    obs_mod = _observers()
    maps = builder.AddSystem(ArmCoordinateMaps(params, name=f"{name}_coordinate_maps"))
    builder.Connect(measured_angles, maps.GetInputPort("measured_angles"))
    if observer == "pio":
        if observer_poles is not None:
            from ..design import extended_model
            mod = extended_model(A, b, C, N_design)
            L = luenberger_gain_place(mod.A_e, mod.C_e, observer_poles)
        elif observer_q is not None:
            L = pi_observer_gain(A, C, N_design, observer_q).L
        else:
            raise ValueError("observer='pio' needs observer_q or observer_poles")
        obs = builder.AddSystem(obs_mod.PIObserver(A, b, C, N, L, name=f"{name}_observer"))
        d_port = obs.GetOutputPort("estimated_disturbance")
    else:
        if observer_poles is None:
            raise ValueError("observer='luenberger' needs observer_poles (4 poles)")
        L = luenberger_gain_place(A, C, observer_poles)
        obs = builder.AddSystem(obs_mod.LuenbergerObserver(A, b, C, L, name=f"{name}_observer"))
        d_port = builder.AddNamedSystem(f"{name}_no_disturbance_estimate",
                                        ConstantVectorSource(np.zeros(1))).get_output_port(0)
    if not disturbance_rejection:
        d_used = builder.AddNamedSystem(f"{name}_disturbance_rejection_off",
                                        ConstantVectorSource(np.zeros(1))).get_output_port(0)
    else:
        d_used = d_port
    builder.Connect(maps.GetOutputPort("measured_z"), obs.GetInputPort("observed_system_output"))
    z_port = obs.GetOutputPort("estimated_state")
    # ṽ = -K (ẑ - z_ref) - K_3 d̂
    mux = builder.AddNamedSystem(f"{name}_feedback_inputs", Multiplexer([4, 4, 1]))
    gain = builder.AddNamedSystem(f"{name}_state_feedback",
                                  MatrixGain(np.hstack([-K, K, -K[:, 2:3]])))
    builder.Connect(z_port, mux.get_input_port(0))
    builder.Connect(reference, mux.get_input_port(1))
    builder.Connect(d_used, mux.get_input_port(2))
    builder.Connect(mux.get_output_port(0), gain.get_input_port())
    vt_port = gain.get_output_port()
    builder.Connect(z_port, maps.GetInputPort("estimated_z"))
    builder.Connect(d_used, maps.GetInputPort("estimated_disturbance"))
    builder.Connect(vt_port, maps.GetInputPort("shifted_input"))
    v_port = maps.GetOutputPort("linearized_input")
    builder.Connect(vt_port, obs.GetInputPort("observed_system_input"))
    fb = builder.AddSystem(ExactLinearizingFeedback(efl, name=f"{name}_linearizing_feedback"))
    builder.Connect(maps.GetOutputPort("state_estimate"), fb.get_plant_state_input_port())
    builder.Connect(v_port, fb.get_linearized_input_input_port())
    return ArmEflController(control=fb.get_control_output_port(), shifted_input=vt_port,
                            linearized_input=v_port, estimated_z=z_port,
                            disturbance_estimate=d_port,
                            state_estimate=maps.GetOutputPort("state_estimate"), observer=obs,
                            maps=maps, feedback=fb, K=K, L=L)
