r"""C++ realisations of the cylinder (4.1), its valve and the linearizing feedback (4.2)–(4.3).

The Python systems of :mod:`.plant` and :mod:`.feedback` cost a Python call (and its port
evaluations) per derivative evaluation; a fixed-step RK3 loop of 8 s at 1 ms (Table 4.2) makes
24 000 of them per system.  Here the same equations run as Drake's C++
:class:`~pydrake.systems.primitives.SymbolicVectorSystem`: the expressions are *taken from* the
Python systems (their ``Expression`` instantiation, or the feedback's symbolic Lie derivatives),
so each equation stays written once (docs/decisions/hydraulic-speed.md).

* :class:`HydraulicCylinderNative` — the plant, same ports, state scaling and
  :meth:`~HydraulicCylinderNative.set_initial_state` as :class:`~.plant.HydraulicCylinder_`;
* ``_native_static_map`` — a stateless one-input, one-output system (the
  :class:`~.plant.ProportionalValve_` and :class:`~.plant.ValveInverse_`) as a
  ``SymbolicVectorSystem``;
* ``_native_linearizing_feedback`` — the law of
  :class:`~.feedback.HydraulicLinearizingFeedback` as a diagram of Drake systems.

What the C++ realisations do not do: the Python systems' own ``NonFiniteError`` checks (a
non-finite value reaches the state, where :func:`~drake_pio.simulation.run_simulation`'s
per-step check names the subsystem) and the feedback's ``SingularDecouplingError`` (``L_g L_f^2 h``
is positive on the clipped box the law evaluates it on; docs/decisions/hydraulic-speed.md).
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, Variable, MakeVectorContinuousVariable
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer, Saturation, SymbolicVectorSystem

import pydrake.math as dm

from ..conventions import system_ports
from ..naming import apply_name, system_label
from ..scalar import ite
from ..native import _static_svs, _symbolic_values
from .feedback import PRESSURE_MARGIN, cylinder_feedback_linearizations
from .model import (NUM_STATES, _STATE_SCALE, EndStopParameters, HydraulicCylinderParameters,
                    validate_cylinder_state)
from .plant import HydraulicCylinder

__all__ = ["HydraulicCylinderNative"]


def _native_static_map(system, name: str | None = None):
    """A stateless system of one vector input and one vector output as a C++ ``SymbolicVectorSystem``.

    ``system`` must convert to ``Expression`` (:class:`~.plant.ProportionalValve_`,
    :class:`~.plant.ValveInverse_`); its output is evaluated once on symbolic inputs and the
    result is the new system's law, so the two compute the same map.

    A bare ``SymbolicVectorSystem`` (ports ``u0`` / ``y0``), not
    :func:`~drake_pio.systems.native.native_system`'s ``Diagram`` with the source's port names:
    both give bit-identical loops, but with the two valve maps wrapped a Table 4.2 loop ran about
    8 % slower (EFL-Lue at λ = 2: 1.17–1.21 s against 1.08–1.09 s).
    """
    if system.num_input_ports() != 1 or system.num_output_ports() != 1 or \
            system.CreateDefaultContext().num_total_states() != 0:
        raise ValueError(f"_native_static_map: {system_label(system)} must be stateless with one input "
                         f"and one output port")
    n = system.get_input_port(0).size()
    sym, ctx, (u,) = _symbolic_values(system, [n])
    out = sym.get_output_port(0).Eval(ctx)
    native = _static_svs(u, out)
    native.set_name(name or system.get_name())
    return native


@system_ports(
    inputs=("valve_opening", "external_force"),
    outputs=("state", "measured_output", "valve_flows", "disturbance_force"),
    optional={"external_force": "built without external_force_input=True"},
    aliases=("measured_output",),
)
class HydraulicCylinderNative(Diagram):
    r"""The cylinder (4.1) of :class:`~.plant.HydraulicCylinder_` evaluated in C++.

    .. pydrake_system:: @system_ports

    Same constructor, ports, units, state scaling (pressures in MPa,
    :data:`~.model.PRESSURE_STATE_SCALE`) and :meth:`set_initial_state` / :meth:`get_state` as
    :class:`~.plant.HydraulicCylinder_`, whose ``Expression`` instantiation supplies the
    equations: a ``SymbolicVectorSystem`` integrates ``x' = f + g u + [0, f_d/m, 0, 0]`` and
    outputs ``state``, ``measured_output`` and ``disturbance_force`` (functions of the state
    only); a second one gives ``valve_flows`` (direct feedthrough of ``u``).  About 3× cheaper
    per derivative evaluation than the Python plant (docs/decisions/hydraulic-speed.md).
    It does not raise ``NonFiniteError`` itself: a non-finite input or derivative reaches the
    state, which :func:`~drake_pio.simulation.run_simulation` checks after every step.

    Scalar types: float and ``Expression``.  ``ToAutoDiffXd()`` raises ``RuntimeError``: Drake's
    ``SymbolicVectorSystem`` takes AutoDiffXd derivatives from symbolic Jacobians, and those of the
    end stops, ``max(p, 0)`` and the valve branches are NaN on their switching surfaces (the
    default state ``x = 0`` is on three of them), where the Python plant's AutoDiffXd instance
    takes one side; linearize with :class:`~.plant.HydraulicCylinder_`.

    Parameters
    ----------
    parameters, friction, passive_cylinder, end_stops, added_mass, external_force_input
        As :class:`~.plant.HydraulicCylinder_`.
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).

    Raises
    ------
    ValueError
        As :class:`~.plant.HydraulicCylinder_` (parameters; :meth:`set_initial_state`).
    """

    #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
    scalar_types = ("float", "Expression")

    def __init__(self, parameters=None, friction=None, passive_cylinder=None,
                 end_stops=EndStopParameters(), added_mass=0.0, external_force_input=False, *,
                 name=None):
        """Constructor of HydraulicCylinderNative; its parameters are listed in
        help(HydraulicCylinderNative)."""
        super().__init__()
        self._model = HydraulicCylinder(parameters, friction, passive_cylinder, end_stops, added_mass,
                                        external_force_input)
        self._external = bool(external_force_input)
        sizes = [1, 1] if self._external else [1]
        sym, ctx, inputs = _symbolic_values(self._model, sizes)
        z = MakeVectorContinuousVariable(NUM_STATES, "z")
        ctx.SetContinuousState([Expression(zi) for zi in z])
        zdot = sym.EvalTimeDerivatives(ctx).CopyToVector()
        outputs = [sym.GetOutputPort(n).Eval(ctx) for n in ("state", "measured_output", "disturbance_force")]
        u_vars = [v for vs in inputs for v in vs]
        b = DiagramBuilder()
        core = b.AddNamedSystem("dynamics", SymbolicVectorSystem(
            state=z, input=u_vars, dynamics=list(zdot), output=[e for o in outputs for e in o]))
        self._core = core
        split = b.AddNamedSystem("split", Demultiplexer([o.size for o in outputs]))
        b.Connect(core.get_output_port(0), split.get_input_port(0))
        # valve_flows: stateless, in the SI state and u
        x = MakeVectorContinuousVariable(NUM_STATES, "x")
        flows = sym.GetOutputPort("valve_flows").Eval(ctx)
        back = {zi: Expression(xi) / s for zi, xi, s in zip(z, x, _STATE_SCALE)}
        flow_sys = b.AddNamedSystem("flows", _static_svs(list(x) + inputs[0],
                                                          [e.Substitute(back) for e in flows]))
        flow_in = b.AddNamedSystem("flow_inputs", Multiplexer([NUM_STATES, 1]))
        b.Connect(flow_in.get_output_port(0), flow_sys.get_input_port(0))
        b.Connect(split.get_output_port(0), flow_in.get_input_port(0))
        if self._external:
            mux = b.AddNamedSystem("inputs", Multiplexer([1, 1]))
            b.Connect(mux.get_output_port(0), core.get_input_port(0))
            b.ExportInput(mux.get_input_port(0), "valve_opening")
            b.ExportInput(mux.get_input_port(1), "external_force")
            b.ConnectInput("valve_opening", flow_in.get_input_port(1))
        else:
            b.ExportInput(core.get_input_port(0), "valve_opening")
            b.ConnectInput("valve_opening", flow_in.get_input_port(1))
        b.ExportOutput(split.get_output_port(0), "state")
        b.ExportOutput(split.get_output_port(1), "measured_output")
        b.ExportOutput(flow_sys.get_output_port(0), "valve_flows")
        b.ExportOutput(split.get_output_port(2), "disturbance_force")
        b.BuildInto(self)
        apply_name(self, name, "HydraulicCylinderNative")

    def ToAutoDiffXd(self):
        """Refused (see the class docstring): raises ``RuntimeError``."""
        raise RuntimeError(f"{system_label(self)}: HydraulicCylinderNative does not support scalar conversion "
                           f"to AutoDiffXd (the symbolic Jacobians of its switching laws are NaN on their "
                           f"switching surfaces); use HydraulicCylinder, the Python plant, for AutoDiffXd")

    # the Python plant's read-only views -----------------------------------------------------
    @property
    def parameters(self) -> HydraulicCylinderParameters:
        return self._model.parameters

    @property
    def friction(self):
        return self._model.friction

    @property
    def passive_cylinder(self):
        return self._model.passive_cylinder

    @property
    def end_stops(self):
        return self._model.end_stops

    @property
    def added_mass(self) -> float:
        return self._model.added_mass

    def get_external_force_input_port(self):
        """The ``external_force`` input (N, added to ``f_d``); only with ``external_force_input=True``."""
        if not self._external:
            raise ValueError(f"{self.get_name()}: built without external_force_input=True, so it has "
                             f"no external_force port")
        return self.GetInputPort("external_force")

    def set_initial_state(self, context, x0):
        """Set ``x(0)`` (SI units) in the root context after checking it (:func:`validate_cylinder_state`)."""
        x0 = validate_cylinder_state(x0, self.parameters, f"{system_label(self)} initial state")
        self._core.GetMyMutableContextFromRoot(context).SetContinuousState(x0 / _STATE_SCALE)

    def get_state(self, context) -> np.ndarray:
        """The state in SI units ``[m, m/s, Pa, Pa]`` from the root context."""
        return self._core.GetMyContextFromRoot(context).get_continuous_state_vector().CopyToVector() \
            * _STATE_SCALE


def _native_linearizing_feedback(parameters: HydraulicCylinderParameters | None = None, efl_branches=None,
                                *, name: str = "linearizing_feedback"):
    r"""The law of :class:`~.feedback.HydraulicLinearizingFeedback` as Drake C++ systems.

    ``plant_state`` ``x̂`` passes a ``Saturation`` to ``[0, H] × R × [p_t + δ, p_0 - δ]²``
    (``δ`` = :data:`~.feedback.PRESSURE_MARGIN` of ``p_0 - p_t``); a ``SymbolicVectorSystem``
    gives ``L_f^3 h`` and both branches' ``L_g L_f^2 h`` there (the symbolic Lie derivatives of
    :func:`~.feedback.cylinder_feedback_linearizations`, the same expressions the Python system
    compiles); a second one the branch and the valve's saturation,

    .. math:: w = v - L_f^3 h,\quad u = \mathrm{sat}_{[-1,1]}\big(w / L_g L_f^2 h_{\mathrm{sgn}\,w}\big),
              \quad v_{applied} = L_f^3 h + L_g L_f^2 h_{\mathrm{sgn}\,w}\,u .

    Returns a Diagram with inputs ``plant_state`` (4), ``linearized_input`` (1) and outputs
    ``control``, ``applied_linearized_input`` (1 each), as the Python system.  It does not refuse
    a singular decoupling: on the clipped box every factor of ``L_g L_f^2 h`` (4.3) is positive
    (docs/decisions/hydraulic-speed.md); non-finite inputs propagate as NaN.
    """
    p = (parameters or HydraulicCylinderParameters()).validate()
    branches = efl_branches if efl_branches is not None else cylinder_feedback_linearizations(p)
    if len(branches) != 2 or any(b.relative_degrees != (3,) for b in branches):
        raise ValueError(f"{name}: efl_branches must be the two relative-degree-3 linearizations "
                         f"of cylinder_feedback_linearizations(), got {branches!r}")
    x = MakeVectorContinuousVariable(NUM_STATES, "xc")
    exprs = []
    for k, br in enumerate(branches):
        rename = {xi: Expression(yi) for xi, yi in zip(br.x, x)}
        if k == 0:
            exprs.append(br.drift_terms[0].Substitute(rename))
        exprs.append(br.decoupling_matrix[0, 0].Substitute(rename))
    margin = PRESSURE_MARGIN * (p.supply_pressure - p.tank_pressure)
    lo, hi = p.tank_pressure + margin, p.supply_pressure - margin
    b = DiagramBuilder()
    clip = b.AddNamedSystem("clip_state", Saturation([0.0, -np.inf, lo, lo], [p.stroke, np.inf, hi, hi]))
    lie = b.AddNamedSystem("lie_derivatives", _static_svs(x, exprs))
    b.Connect(clip.get_output_port(), lie.get_input_port(0))
    lf3, g_pos, g_neg, v = (Variable(s) for s in ("lf3", "gamma_pos", "gamma_neg", "v"))
    w = Expression(v) - lf3
    gamma = ite(w >= 0.0, Expression(g_pos), Expression(g_neg))
    u = dm.min(dm.max(w / gamma, -1.0), 1.0)
    law = b.AddNamedSystem("law", _static_svs([lf3, g_pos, g_neg, v], [u, lf3 + gamma * u]))
    mux = b.AddNamedSystem("law_inputs", Multiplexer([3, 1]))
    b.Connect(lie.get_output_port(0), mux.get_input_port(0))
    b.Connect(mux.get_output_port(0), law.get_input_port(0))
    split = b.AddNamedSystem("split", Demultiplexer([1, 1]))
    b.Connect(law.get_output_port(0), split.get_input_port(0))
    b.ExportInput(clip.get_input_port(), "plant_state")
    b.ExportInput(mux.get_input_port(1), "linearized_input")
    b.ExportOutput(split.get_output_port(0), "control")
    b.ExportOutput(split.get_output_port(1), "applied_linearized_input")
    diagram = b.Build()
    diagram.set_name(name)
    return diagram
