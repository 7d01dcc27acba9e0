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

The input-state-output variant of §3.4.1 for the flexible-joint arm (disturbance on ``z2``,
measurements ``z1, z3``, the input ``ṽ``) is :func:`drake_pio.builders.arm.add_arm_efl_controller`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
from pydrake.symbolic import Jacobian
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, MatrixGain, Multiplexer

from ..signals import add_piecewise_constant
from .._validation import as_vector, reject_unknown
from ..design import pi_observer_gain
from ..design.placement import chain_feedback_gain, chain_observer_gain, integrator_chain
from ..efl.derivation import FeedbackLinearization
from ..errors import DimensionError
from ..systems.efl_feedback import ExactLinearizingFeedback
from ..systems.native import maybe_native
from ..systems.observers import LuenbergerObserver, PIObserver

__all__ = ["EflController", "OBSERVER_KINDS", "add_efl_controller", "add_chain_reference"]

OBSERVER_KINDS = ("pio", "luenberger")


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
                       native: bool = False, **kwargs) -> EflController:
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
    native : bool
        Add the linearizing feedback as its C++ realisation
        (:func:`~drake_pio.systems.native.native_system`: same law and ports, without the Python
        system's ``SingularDecouplingError`` / ``NonFiniteError`` checks;
        docs/decisions/native-loops.md).  Default False, the Python system.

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
            obs = builder.AddSystem(PIObserver(A, B, C, N, L, name=f"{name}_observer_{i}"))
            builder.Connect(obs.get_estimated_disturbance_output_port(), d_mux.get_input_port(i))
        else:
            if len(np.atleast_1d(ops[i])) != r[i]:
                raise DimensionError(f"observer_poles[{i}] must hold r_{i} = {r[i]} poles "
                                     f"(Luenberger), got {ops[i]!r}")
            L = chain_observer_gain(ops[i])
            obs = builder.AddSystem(LuenbergerObserver(A, B, C, L,
                                                               name=f"{name}_observer_{i}"))
        builder.Connect(v_split.get_output_port(i), obs.get_observed_system_input_input_port())
        builder.Connect(y_split.get_output_port(i), obs.get_observed_system_output_input_port())
        builder.Connect(obs.get_estimated_state_output_port(), chain_mux.get_input_port(i))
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
    fb = builder.AddSystem(maybe_native(ExactLinearizingFeedback(
        efl, name=f"{name}_linearizing_feedback", **(feedback_options or {})), native))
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
