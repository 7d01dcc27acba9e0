r"""The continuous Advanced PI-Observer (thesis §2.4, Fig. 2.3) in Drake C++ primitives.

:class:`ContinuousAdvancedPIObserverNative` is the ``implementation="drake"`` realisation (of
:func:`~drake_pio.systems.advanced_observer.AdvancedPIObserver` for ``time_period = 0``; the
default is the Python one, which skips a non-finite ``y``) of
:class:`~drake_pio.systems.advanced_observer.ContinuousAdvancedPIObserver`:
same parameters, ports, accessors and rule, but a Drake ``Diagram`` whose derivative path calls
no Python (docs/decisions/advanced-observer.md, "The continuous realisation in Drake primitives").

A Python system cannot write the state of a C++ one, so the members are never re-seeded in
their integrator.  Each member ``i ∈ {l, m, r}`` is integrated as ``ζ_i`` and read through an
offset ``c_i`` held, piecewise constant, in the discrete state of a small Python rule system:

.. math::

    z_i = ζ_i - c_i,\qquad
    \dot ζ_i = A_e z_i + B_e u + L_{k_i} e_i \quad (2.9),\qquad
    e_i = y - C_e z_i,\qquad \dot I_i = e_i^T e_i - r_i,

and at each adaptation event ``t_k = k h`` the rule reads ``ζ(t_k)`` and ``I(t_k)``, takes the
step's cost integrals ``S_i = I_i(t_k) - I_i(t_{k-1}) + r_i h``, moves ``q_m``
(:func:`~drake_pio.systems.advanced_observer.adaptation_move`, the Python realisation's
rule), and sets ``c_i = ζ_i(t_k) - z_acc`` (every member restarts from the accepted estimate)
and ``r_i = I_i(t_k) / h``.  The drain ``r`` takes ``I`` back by ``I(t_k)`` over the next step,
so ``I`` stays of the size of one step's integral and the difference keeps its digits (a
never-drained ``I`` grows with the run and the difference loses ``log10(I / S)`` of them).
Subsystems (C++ unless stated):

* ``members`` — ``Integrator`` of ``[ζ; I]`` (zero initial value; the offsets carry the
  initial estimate).  Drake's ``LinearSystem`` is not used: it draws random numbers in
  ``SetRandomContext`` and would shift the seeds of the diagram's noise sources.
* ``estimates`` — ``Adder``: ``[z; I] = [ζ; I] - [c; 0]``.
* ``flow_inputs``, ``linear_terms``, ``drift_errors`` — ``Multiplexer`` of ``[z; I; u; y]``,
  ``SparseMatrixGain`` to ``[A_e z_i + B_e u; e; vec(blkdiag(e_i^T))]``, ``Demultiplexer``.
* ``corrections`` — ``LinearTransformDensity`` (``w_out = A w_in + b``, ``A`` an input): the
  product ``blkdiag(L_{k_l}, L_{k_m}, L_{k_r}) e`` plus the drift, i.e. ``ζ'``; ``A`` is held
  by the rule.
* ``squared_errors`` — ``LinearTransformDensity``: ``blkdiag(e_i^T) e - r``, i.e. ``I'``.
* ``rates`` — ``Multiplexer`` of ``[ζ'; I']`` into ``members``.
* ``estimated_state``, ``estimated_disturbance``, ``estimated_output`` — ``MatrixGain`` of the
  main member ``z_m`` (and ``C_e z_m``).
* ``held_inputs`` — ``Demultiplexer`` of the rule's held group (:class:`HeldLayout`:
  ``[-c; 0]``, ``-r``, the triple's gains) into the three systems above.
* ``rule`` (Python) — runs at the events only.  Its outputs are its discrete-state groups
  (Drake's ``DeclareStateOutputPort``, a C++ copy): no Python call when the diagram
  evaluates them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (Adder, Demultiplexer, Integrator,
                                        LinearTransformDensity, MatrixGain, Multiplexer,
                                        SparseMatrixGain)
from scipy.sparse import csc_matrix

from .._validation import all_finite, as_vector
from ..design.advanced_bank import consecutive_layout
from ..design.riccati import Q_MAX, Q_MIN
from .advanced_observer import AdvancedDesignAccessors, adaptation_move, advanced_design
from .conventions import FLOAT_ONLY, observer_ports, own_context
from .naming import apply_name, system_label

__all__ = ["ContinuousAdvancedPIObserverNative", "RuleLayout"]


class RuleLayout(NamedTuple):
    """Slices of the rule's first discrete-state group: ``k`` (main lattice index),
    ``switches``, ``integrals`` (``I(t_k)`` of the last event); ``size``."""

    k: slice
    switches: slice
    integrals: slice
    size: int


class HeldLayout(NamedTuple):
    """Slices of the rule's group of held inputs: ``negative_offsets`` (``[-c; 0]``,
    ``3 n_z + 3``), ``negative_drains`` (``-r``, 3), ``gains`` (``blkdiag(L_{k_i})``
    flattened column-major, ``9 n_z m``); ``size``."""

    negative_offsets: slice
    negative_drains: slice
    gains: slice
    size: int


class _AdaptationRule(LeafSystem):
    """The Python part of :class:`ContinuousAdvancedPIObserverNative`: one move of the rule per
    event (period ``h``, first at ``t = h``).

    Five discrete-state groups, each output by Drake's ``DeclareStateOutputPort`` (a C++ copy,
    no Python call when the diagram evaluates them): ``rule`` (:class:`RuleLayout`), ``held``
    (:class:`HeldLayout`: what the C++ part reads), ``design_parameter`` (``q_m``), ``costs``
    (``J_l, J_m, J_r``), ``rejected_measurements``.
    """

    GROUPS = ("rule", "held", "design_parameter", "costs", "rejected_measurements")

    def __init__(self, design, initial_costs):
        super().__init__()
        self.set_name("rule")
        params, model, lattice = design.params, design.model, design.lattice
        self._params, self._lattice = params, lattice
        self._h = params.adaptation_period
        nz, m = model.n + model.r, model.m
        self._nz = nz
        self.layout = consecutive_layout(RuleLayout, dict(k=1, switches=1, integrals=3))
        self.held_layout = consecutive_layout(HeldLayout, dict(
            negative_offsets=3 * nz + 3, negative_drains=3, gains=9 * nz * m))
        self._initial_costs = np.asarray(initial_costs, float)
        self._gains = [_block_gains(design.grid.gains, lattice.triple_of(k))
                       for k in range(len(lattice))]
        self._members_port = self.DeclareVectorInputPort("members", 3 * nz + 3)
        self._y_port = self.DeclareVectorInputPort("observed_system_output", m)
        self._groups = {}
        for name, value in zip(self.GROUPS, self.initial_state(design.z0)):
            self._groups[name] = g = self.DeclareDiscreteState(BasicVector(value))
            self.DeclareStateOutputPort(name, g)
        # Offset 0 and a no-op at t <= 0, as ContinuousAdvancedPIObserver (the events fall on
        # exactly the instants k h of other period-h events).
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=params.adaptation_period,
                                                offset_sec=0.0, update=self._adapt)

    def group(self, name: str) -> int:
        """Index of the discrete-state group ``name`` (one of :attr:`GROUPS`)."""
        return int(self._groups[name])

    def initial_state(self, z0) -> list:
        """The groups' values at a run's start (``ζ = 0``, ``I = 0``): ``k`` the initial index,
        counters and drains 0, offsets ``c_i = -z0``, the initial triple's gains and q terms."""
        L, H = self.layout, self.held_layout
        rule, held = np.zeros(L.size), np.zeros(H.size)
        k = self._lattice.initial_index
        rule[L.k] = k
        held[H.negative_offsets][:3 * self._nz] = np.tile(z0, 3)
        held[H.gains] = self._gains[k]
        return [rule, held, np.array([self._lattice.values[k]]), self._initial_costs.copy(),
                np.zeros(1)]

    def _adapt(self, context, discrete_state):
        if context.get_time() <= 0.0:
            return                 # no step has run yet
        nz, L, H = self._nz, self.layout, self.held_layout
        g = self._groups
        s = discrete_state.get_mutable_value(int(g["rule"]))
        held = discrete_state.get_mutable_value(int(g["held"]))
        x = self._members_port.Eval(context)
        zeta, integrals = x[:3 * nz], x[3 * nz:]
        neg_c = held[H.negative_offsets][:3 * nz]
        z = zeta + neg_c
        k = int(s[L.k.start])
        y = self._y_port.Eval(context)
        if not all_finite(y):
            # no evidence about q: count, keep q_m, re-seed from the main member
            discrete_state.get_mutable_value(int(g["rejected_measurements"]))[0] += 1.0
            member = 1
        else:
            # the step's integrals: I(t_k) = I(t_{k-1}) + ∫ e^T e dτ - r h
            step = integrals - s[L.integrals] - held[H.negative_drains] * self._h
            k_new, costs, member = adaptation_move(self._lattice, self._params, k, step)
            if k_new != k:
                s[L.switches] += 1.0
                s[L.k] = k_new
                held[H.gains] = self._gains[k_new]
                discrete_state.get_mutable_value(int(g["design_parameter"]))[0] = \
                    self._lattice.values[k_new]
            discrete_state.get_mutable_value(int(g["costs"]))[:] = costs
        # c_i = ζ_i - z_acc: every member restarts from the accepted estimate
        neg_c[:] = (z[member * nz:(member + 1) * nz] - zeta.reshape(3, nz)).reshape(-1)
        s[L.integrals] = integrals
        held[H.negative_drains] = integrals / (-self._h)   # I falls by I(t_k) over the step


@observer_ports("advanced")
class ContinuousAdvancedPIObserverNative(AdvancedDesignAccessors, Diagram):
    r"""The continuous Advanced PI-Observer (thesis §2.4, Fig. 2.3) as a Diagram of Drake C++
    primitives: no Python call per derivative evaluation.

    The members ``i ∈ {l, m, r}`` of the triple around ``q_m``

    .. math::  \dot z_i = A_e z_i + B_e u + L(q_i)\,(y - C_e z_i)\quad (2.9),\qquad
               \dot I_i = e_{y,i}^T e_{y,i},\quad e_{y,i} = y - C_e z_i,

    and, every ``h`` (first at ``t = h``), one move of the rule on the costs (2.41) of the step
    and the re-seeding of all three members from the accepted estimate — the arithmetic and
    the outputs of :class:`~drake_pio.systems.advanced_observer.ContinuousAdvancedPIObserver`
    (its docstring states the rule).  Realisation (module docstring): the members integrate
    ``ζ_i`` in a Drake ``Integrator`` and are read as ``z_i = ζ_i - c_i``, the offsets ``c_i``
    held in the discrete state of a Python rule system that runs at the events only; the
    gains of the current triple and the squared errors are products in Drake's
    ``LinearTransformDensity``.  Same q sequence and switch count as the Python realisation,
    estimates equal to round-off (the numbers on the noisy beam and the double integrator:
    docs/decisions/advanced-observer.md).

    **Non-finite measurements** are not held: a NaN or infinite ``y`` or ``u`` propagates to
    the members' state within the step, and :func:`~drake_pio.simulation.run_simulation`'s
    monitor raises :class:`~drake_pio.errors.NonFiniteError` naming the subsystem (the
    behaviour of ``measurement_policy="trust"`` of
    :class:`~drake_pio.systems.observers.PIObserver`).  Use ``implementation="python"`` of
    :func:`~drake_pio.systems.advanced_observer.AdvancedPIObserver` for a measurement with
    dropouts: it skips the correction and counts the events in ``rejected_measurements``
    (here it counts events at which ``y`` was non-finite, which a run does not survive).

    :meth:`redo_count` is 0 (a continuous step is not redone).  Float only:
    ``ToAutoDiffXd()`` / ``ToSymbolic()`` raise ``RuntimeError`` (the rule is a Python system
    without scalar conversion; the switching is an argmin).

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists only when ``B`` has columns.

    Parameters
    ----------
    A, B, C, N, q_initial, alpha, beta, mu, adaptation_period, q_range, criterion, log_weight, V, Q_x, R, max_redos, reseed, initial_estimate, name
        As :class:`~drake_pio.systems.advanced_observer.ContinuousAdvancedPIObserver`
        (``criterion`` ``"thesis"`` or ``"log"``; ``max_redos`` None or 0; ``reseed``
        ``"accepted"``).

    Raises
    ------
    TypeError, ValueError, DimensionError, ObservabilityError, RiccatiError
        As :class:`~drake_pio.systems.advanced_observer.ContinuousAdvancedPIObserver`.
    """

    scalar_types = FLOAT_ONLY

    def __init__(self, A, B, C, N, *, q_initial=1.0, alpha=0.1, beta=10.0, mu=None,
                 adaptation_period=None, q_range=(Q_MIN, Q_MAX), criterion="thesis",
                 log_weight=1.0, V=None, Q_x=None, R=None, max_redos=None,
                 initial_estimate=None, name=None, **kwargs):
        kind = type(self).__name__
        if "time_period" in kwargs:
            raise TypeError(f"{kind} takes no time_period (it is 0); use "
                            f"AdvancedPIObserver(time_period=T) for the discrete realisation")
        if criterion == "predicted_mse":
            raise ValueError(f"{kind}: criterion 'predicted_mse' is realised by "
                             f"ContinuousPredictedMSEObserver (AdvancedPIObserver(time_period=0) "
                             f"returns it)")
        super().__init__()
        label = apply_name(self, name, kind)
        design = advanced_design(label, A, B, C, N, q_initial=q_initial, alpha=alpha, beta=beta,
                                 mu=mu, time_period=0.0, adaptation_period=adaptation_period,
                                 q_range=q_range, criterion=criterion, log_weight=log_weight,
                                 V=V, Q_x=Q_x, R=R, max_redos=max_redos,
                                 initial_estimate=initial_estimate, kind=kind, **kwargs)
        self._params, self._model, self._lattice, self._grid = design[:4]
        self._z0 = design.z0
        model, lattice = design.model, design.lattice
        n, r, m, p = model.n, model.r, model.m, model.p
        nz = self._nz = n + r
        b = DiagramBuilder()
        # [ζ; I]: the members and the cost integrals, never reset (zero initial value)
        members = b.AddNamedSystem("members", Integrator(3 * nz + 3))
        estimates = b.AddNamedSystem("estimates", Adder(2, 3 * nz + 3))   # [z; I] = [ζ; I] - [c; 0]
        b.Connect(members.get_output_port(), estimates.get_input_port(0))
        inputs = b.AddNamedSystem("flow_inputs", Multiplexer(
            [3 * nz + 3, p, m] if p else [3 * nz + 3, m]))
        b.Connect(estimates.get_output_port(), inputs.get_input_port(0))
        linear = b.AddNamedSystem("linear_terms", SparseMatrixGain(
            csc_matrix(_linear_terms(model))))
        b.Connect(inputs.get_output_port(), linear.get_input_port())
        split = b.AddNamedSystem("drift_errors", Demultiplexer([3 * nz, 3 * m, 9 * m]))
        b.Connect(linear.get_output_port(), split.get_input_port())
        # ζ' = (A_e z + B_e u) + blkdiag(L_{k_i}) e, the gains an input held by the rule
        flow = b.AddNamedSystem("corrections", LinearTransformDensity(
            RandomDistribution.kGaussian, 3 * m, 3 * nz))
        b.Connect(split.get_output_port(1), flow.get_input_port_w_in())
        b.Connect(split.get_output_port(0), flow.get_input_port_b())
        # I' = blkdiag(e_i^T) e - r
        squares = b.AddNamedSystem("squared_errors", LinearTransformDensity(
            RandomDistribution.kGaussian, 3 * m, 3))
        b.Connect(split.get_output_port(1), squares.get_input_port_w_in())
        b.Connect(split.get_output_port(2), squares.get_input_port_A())
        rates = b.AddNamedSystem("rates", Multiplexer([3 * nz, 3]))
        b.Connect(flow.get_output_port_w_out(), rates.get_input_port(0))
        b.Connect(squares.get_output_port_w_out(), rates.get_input_port(1))
        b.Connect(rates.get_output_port(), members.get_input_port())
        tri = lattice.triple_of(lattice.initial_index)
        rule = b.AddSystem(_AdaptationRule(
            design, design.params.rule.penalty(lattice.values[list(tri)])))
        H = rule.held_layout
        held = b.AddNamedSystem("held_inputs", Demultiplexer(
            [H.negative_offsets.stop, H.negative_drains.stop - H.negative_drains.start,
             H.size - H.gains.start]))
        b.Connect(rule.GetOutputPort("held"), held.get_input_port())
        b.Connect(held.get_output_port(0), estimates.get_input_port(1))
        b.Connect(held.get_output_port(1), squares.get_input_port_b())
        b.Connect(held.get_output_port(2), flow.get_input_port_A())
        b.Connect(members.get_output_port(), rule.GetInputPort("members"))
        if p:
            b.ExportInput(inputs.get_input_port(1), "observed_system_input")
        b.ExportInput(inputs.get_input_port(2 if p else 1), "observed_system_output")
        b.ConnectInput("observed_system_output", rule.GetInputPort("observed_system_output"))
        # the main member's estimate: x̂, d̂ and ŷ = C_e ẑ_m from z (C++ gains, no feedthrough)
        main = np.zeros((nz, 3 * nz + 3))
        main[:, nz:2 * nz] = np.eye(nz)
        for port, rows in (("estimated_state", main[:n]), ("estimated_disturbance", main[n:]),
                           ("estimated_output", model.C_e @ main)):
            g = b.AddNamedSystem(port, MatrixGain(rows))
            b.Connect(estimates.get_output_port(), g.get_input_port())
            b.ExportOutput(g.get_output_port(), port)
        for port in ("design_parameter", "costs", "rejected_measurements"):
            b.ExportOutput(rule.GetOutputPort(port), port)
        b.BuildInto(self)
        self._members, self._rule = members, rule

    # ------------------------------------------------------------------ read-only accessors
    @property
    def rule(self) -> LeafSystem:
        """The Python rule system (its ``layout`` names the slices of its discrete state)."""
        return self._rule

    @property
    def members(self) -> Integrator:
        """The C++ ``Integrator`` of ``ζ = [ζ_l; ζ_m; ζ_r]`` (members ``z_i = ζ_i - c_i``)."""
        return self._members

    # ------------------------------------------------------------------ state
    def set_initial_estimate(self, context, z0) -> None:
        """Set every member to ``z0 = [x_hat0; d_hat0]``, ``q_m`` to ``q_initial``, counters to
        0 (``context``: this system's or the root context; only this observer's state is
        written)."""
        z0 = as_vector(f"{system_label(self)}: z0", z0, self._nz,
                       meaning=f"n + r = {self._model.n} + {self._model.r}")
        ctx = own_context(self, context, mutable=True)
        self.GetMutableSubsystemContext(self._members, ctx).SetContinuousState(
            np.zeros(3 * self._nz + 3))
        rc = self.GetMutableSubsystemContext(self._rule, ctx)
        for group, value in enumerate(self._rule.initial_state(z0)):
            rc.SetDiscreteState(group, value)

    def _rule_state(self, context) -> np.ndarray:
        ctx = own_context(self, context)
        return self.GetSubsystemContext(self._rule, ctx).get_discrete_state(
            self._rule.group("rule")).get_value()

    def switch_count(self, context) -> int:
        """Adaptations so far at which the accepted ``q_m`` differed from the previous one
        (``context``: this system's or the root context)."""
        return int(self._rule_state(context)[self._rule.layout.switches.start])

    def redo_count(self, context) -> int:
        """Always 0 (a continuous step is not redone)."""
        own_context(self, context)
        return 0


def _linear_terms(model) -> np.ndarray:
    """The linear map ``[z; I; u; y] -> [A_e z_i + B_e u; e; vec(blkdiag(e_i^T))]``.

    ``e = [e_l; e_m; e_r]``, ``e_i = y - C_e z_i``; the last block is the 3 × 3m matrix
    ``blkdiag(e_l^T, e_m^T, e_r^T)`` flattened column-major (the ``A`` input of Drake's
    ``LinearTransformDensity``), so that its product with ``e`` is ``(e_i^T e_i)_i``.
    """
    nz, m, p = model.n + model.r, model.m, model.p
    cols = 3 * nz + 3 + p + m
    y = slice(3 * nz + 3 + p, cols)
    drift = np.zeros((3 * nz, cols))
    err = np.zeros((3 * m, cols))
    for i in range(3):
        rows, erows = slice(i * nz, (i + 1) * nz), slice(i * m, (i + 1) * m)
        drift[rows, rows] = model.A_e
        drift[rows, 3 * nz + 3:3 * nz + 3 + p] = model.B_e
        err[erows, rows] = -model.C_e
        err[erows, y] = np.eye(m)
    flat = np.zeros((9 * m, 3 * m))
    for i in range(3):
        for j in range(m):
            flat[(i * m + j) * 3 + i, i * m + j] = 1.0
    return np.vstack([drift, err, flat @ err])


def _block_gains(gains, triple) -> np.ndarray:
    """``blkdiag(L_{k_l}, L_{k_m}, L_{k_r})`` of ``triple``, flattened column-major."""
    nz, m = gains[0].L.shape
    G = np.zeros((3 * nz, 3 * m))
    for i, kk in enumerate(triple):
        G[i * nz:(i + 1) * nz, i * m:(i + 1) * m] = gains[kk].L
    return G.flatten(order="F")
