r"""The linearizing feedback of the hydraulic cylinder (4.2)–(4.3), with its two flow branches and the
valve's saturation (thesis §4.1.3).

:func:`cylinder_feedback_linearizations` derives both branches with the library's
:func:`~drake_pio.efl.exact_feedback_linearization` from the symbolic model
(:func:`~drake_pio.systems.hydraulic.model.hydraulic_symbolic`);
:class:`HydraulicLinearizingFeedback` evaluates them in a diagram.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
from pydrake.systems.framework import LeafSystem_

from ..._validation import as_real
from ...errors import NonFiniteError, SingularDecouplingError
from ..conventions import FLOAT_ONLY, system_ports
from ..naming import apply_name, system_label
from .model import NUM_STATES, HydraulicCylinderParameters, hydraulic_symbolic, rest_state

def cylinder_feedback_linearizations(p: HydraulicCylinderParameters | None = None):
    """The exact feedback linearization (3.2)–(3.5) of both flow branches, from B1's framework.

    Returns ``(efl_pos, efl_neg)`` (:class:`~drake_pio.efl.FeedbackLinearization` of
    :func:`hydraulic_symbolic` with ``branch = +1 / -1``); relative degree 3, one internal state
    (the zero dynamics (4.4) in ``ξ = x3 - x4/φ``).  Derived once per parameter set and shared
    (the derivation takes ~0.1 s, a sweep builds a loop per gain; docs/decisions/hydraulic-speed.md).
    """
    p = (p or HydraulicCylinderParameters()).validate()
    return _derived_linearizations(dataclasses.astuple(p))


@functools.lru_cache(maxsize=16)
def _derived_linearizations(fields: tuple):
    from ...efl import exact_feedback_linearization
    p = HydraulicCylinderParameters(*fields)
    return tuple(exact_feedback_linearization(*hydraulic_symbolic(p, branch)) for branch in (1, -1))


PRESSURE_MARGIN = 0.01
"""Fraction of ``p_0 - p_t`` kept from both ends when the feedback clips measured pressures."""

@system_ports(
    inputs=("plant_state", "linearized_input"),
    outputs=("control", "applied_linearized_input"),
)
class HydraulicLinearizingFeedback(LeafSystem_[float]):
    r"""The cylinder's linearizing feedback (4.2)–(4.3) with the valve's branch and saturation.

    ``y''' = L_f^3 h(x) + L_g L_f^2 h(x) u``; ``g`` depends on ``sgn u`` (the flows of (4.1)), but
    ``L_g L_f^2 h > 0`` on both branches and ``L_f^3 h`` is common, so with
    ``w = v - L_f^3 h(x̂)`` the branch is ``sgn w`` and

    .. math:: u = \mathrm{sat}_{[-1, 1]}\big(w / L_g L_f^2 h_{\mathrm{sgn}\,w}(x̂)\big),\qquad
              v_{applied} = L_f^3 h(x̂) + L_g L_f^2 h(x̂)\,u .

    ``v_applied`` equals ``v`` unless the valve saturates; feeding it (not ``v``) to the chain
    observer keeps the observer's model of the input true, so a saturation is not read as a
    disturbance (no windup of ``d̂``).  The pressures of ``x̂`` are clipped into ``[p_t, p_0]``,
    where the branch-free derivation (:func:`hydraulic_symbolic`, principal root) holds — noisy
    measurements may leave it — less a margin of :data:`PRESSURE_MARGIN` of ``p_0 - p_t`` on each
    side, so both valve edges keep some flow and ``L_g L_f^2 h`` stays positive (at ``p_A = p_t``
    and ``p_B = p_0`` the retracting branch has no flow at all).  Evaluation: B1's compiled expressions (~8 µs per branch).

    .. pydrake_system:: @system_ports

    Both outputs have direct feedthrough from both inputs.  Float only: the law runs on
    compiled float expressions with a branch on ``sgn w`` and a memo of the last state, so it
    has no scalar converter (``ToAutoDiffXd()`` raises ``RuntimeError``); linearize the plant
    with its symbolic model (:func:`hydraulic_symbolic`) instead.

    Parameters
    ----------
    parameters : HydraulicCylinderParameters
        The nominal model (the controller's).
    efl_branches : (FeedbackLinearization, FeedbackLinearization), optional
        From :func:`cylinder_feedback_linearizations` (derived when omitted).
    singular_tolerance : float, optional
        ``L_g L_f^2 h`` below this refuses the control (default ``1e-6`` of its value at rest
        at mid-stroke).
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).

    Raises
    ------
    SingularDecouplingError
        ``L_g L_f^2 h(x̂) <= singular_tolerance`` during a run (t, x̂ and the value).
    NonFiniteError
        Non-finite ``x̂``, ``v`` or results (system name, t, x̂).
    """

    #: Scalar types this system supports (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, parameters: HydraulicCylinderParameters | None = None, efl_branches=None, *,
                 singular_tolerance: float | None = None, name: str | None = None):
        """Constructor of HydraulicLinearizingFeedback; its parameters are listed in
        help(HydraulicLinearizingFeedback)."""
        super().__init__()
        name = apply_name(self, name, "HydraulicLinearizingFeedback")
        self._p = (parameters or HydraulicCylinderParameters()).validate()
        branches = efl_branches if efl_branches is not None else cylinder_feedback_linearizations(self._p)
        if len(branches) != 2 or any(b.relative_degrees != (3,) for b in branches):
            raise ValueError(f"{name}: efl_branches must be the two relative-degree-3 linearizations "
                             f"of cylinder_feedback_linearizations(), got {branches!r}")
        self._compiled = [b.compile() for b in branches]
        x_mid = rest_state(0.5 * self._p.stroke, 0.0, self._p)
        gamma_mid = float(self._compiled[0].decoupling_and_drift(x_mid)[0][0, 0])
        if singular_tolerance is None:
            singular_tolerance = 1e-6 * gamma_mid
        self._tol = as_real(f"{name} singular_tolerance", singular_tolerance, low=0.0, low_open=True)
        margin = PRESSURE_MARGIN * (self._p.supply_pressure - self._p.tank_pressure)
        self._p_lo, self._p_hi = self._p.tank_pressure + margin, self._p.supply_pressure - margin
        self._memo_key, self._memo = None, None
        self._x = self.DeclareVectorInputPort("plant_state", NUM_STATES)
        self._v = self.DeclareVectorInputPort("linearized_input", 1)
        self._u = self.DeclareVectorOutputPort("control", 1, self._calc_u)
        self._va = self.DeclareVectorOutputPort("applied_linearized_input", 1, self._calc_va)

    def control_at(self, x, v, t: float = float("nan")):
        """``(u, v_applied, L_f^3 h, L_g L_f^2 h)`` at a state estimate ``x`` and new input ``v``."""
        x = [float(xi) for xi in np.asarray(x, dtype=float).reshape(-1)]
        v = float(np.asarray(v, dtype=float).reshape(-1)[0])
        key = (*x, v)
        if key == self._memo_key:          # both outputs of one evaluation ask for the same numbers
            return self._memo
        if not (all(map(math.isfinite, x)) and math.isfinite(v)):
            raise NonFiniteError(f"{system_label(self)}: non-finite input at t = {t:.6g} s: x̂ = {x}, v = {v}")
        lo, hi = self._p_lo, self._p_hi
        xc = np.array([min(max(x[0], 0.0), self._p.stroke), x[1],
                       min(max(x[2], lo), hi), min(max(x[3], lo), hi)])
        gamma_pos, drift = self._compiled[0].decoupling_and_drift(xc)
        lf3 = float(drift[0])
        w = v - lf3
        gamma = float(gamma_pos[0, 0]) if w >= 0 else float(self._compiled[1].decoupling_and_drift(xc)[0][0, 0])
        if not (math.isfinite(gamma) and math.isfinite(lf3)):
            raise NonFiniteError(f"{system_label(self)}: non-finite L_f^3 h = {lf3} or L_g L_f^2 h = "
                                 f"{gamma} at t = {t:.6g} s, x̂ = {x}")
        if gamma <= self._tol:
            raise SingularDecouplingError(
                f"{system_label(self)}: L_g L_f^2 h(x̂) = {gamma:.3g} <= {self._tol:.3g} (singular decoupling) "
                f"at t = {t:.6g} s, x̂ = {x}: the valve cannot move the piston from there")
        u = min(max(w / gamma, -1.0), 1.0)
        self._memo_key, self._memo = key, (u, lf3 + gamma * u, lf3, gamma)
        return self._memo

    def _calc_u(self, context, output):
        u, *_ = self.control_at(self._x.Eval(context), self._v.Eval(context), context.get_time())
        output.SetFromVector([u])

    def _calc_va(self, context, output):
        _, va, _, _ = self.control_at(self._x.Eval(context), self._v.Eval(context), context.get_time())
        output.SetFromVector([va])
