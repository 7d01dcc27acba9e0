r"""Exact running metrics of a simulation as parts of the diagram: ``∫‖M w‖² dt`` and per-step extrema.

The criterion (3.32) ``P_K = [∫_0^T u² dt, ∫_0^T e² dt]`` is an integral of squares.  Computed from
logged samples it carries the quadrature error of the log (a trapezoid over 5 ms samples across
a reference step biased the hydraulic P loop's ``∫e²`` by +1.7 %).  Here it is a continuous state
of the diagram,

.. math:: \dot s = \lVert M w \rVert^2,\qquad s(0) = 0,

integrated by the simulator's own integrator with the plant, so it is as exact as the simulation
and independent of any log period.  ``w`` is the concatenation of one or more output ports and
``M`` an optional matrix (``e = r - x_1`` is ``M = [1, -1, 0, 0, 0]`` on ``w = [r, x]``).

Realisation: a C++ :class:`pydrake.systems.primitives.SymbolicVectorSystem` (state ``s``, input
``w``, dynamics ``Σ_i (M w)_i²``) behind a C++ ``Multiplexer`` — no Python in the derivative
evaluation, scalar-convertible, no direct feedthrough (docs/decisions/hydraulic-loops.md,
"Exact metrics", for the measured cost against a Python ``LeafSystem``).

Extrema (:func:`add_step_extrema`) are taken after *every* integrator step (a C++ per-step
``VectorLogSink``), not from a periodic log: a 5 ms log saw a chamber pressure minimum of
-0.14 MPa where the steps reached -0.23 MPa.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import Variable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, SymbolicVectorSystem

__all__ = ["SquareIntegral", "StepExtrema", "add_square_integral", "add_step_extrema"]


def _as_ports(ports, where: str) -> list:
    ports = list(ports) if isinstance(ports, (list, tuple)) else [ports]
    if not ports:
        raise ValueError(f"{where}: expected at least one output port, got none")
    for p in ports:
        if not hasattr(p, "size") or not hasattr(p, "get_system"):
            raise TypeError(f"{where}: expected Drake OutputPorts, got {type(p).__name__}")
    return ports


@dataclass
class SquareIntegral:
    """The system :func:`add_square_integral` added and how to read it.

    Attributes
    ----------
    system : SymbolicVectorSystem
        Its one continuous state is ``s = ∫ ‖M w‖² dt``; its output port is ``s``.
    matrix : (k, n) ndarray
        ``M``.
    """

    system: object
    matrix: np.ndarray

    @property
    def output_port(self):
        """The output port carrying ``s`` (to log it, e.g. to read ``s`` at a time before the end)."""
        return self.system.get_output_port(0)

    def value(self, root_context) -> float:
        """``s`` now, from the diagram's root context (or the system's own)."""
        ctx = self.system.GetMyContextFromRoot(root_context)
        return float(ctx.get_continuous_state_vector().GetAtIndex(0))


def add_square_integral(builder: DiagramBuilder, ports, name: str, *, matrix=None) -> SquareIntegral:
    r"""Add ``ṡ = ‖M w‖²`` (``s(0) = 0``) on the concatenation ``w`` of ``ports``.

    .. pydrake_system::

        name: <name> (SymbolicVectorSystem)
        input_ports:
        - u0 (w, from the <name>_inputs Multiplexer)
        output_ports:
        - y0 (s)

    Parameters
    ----------
    builder : DiagramBuilder
    ports : OutputPort or list of OutputPort
        The signals ``w`` (concatenated in order).
    name : str
        Name of the integrator system (its multiplexer is ``<name>_inputs``); unique in the builder.
    matrix : (k, n) array_like, optional
        ``M`` (default the identity: ``s = ∫ ‖w‖² dt``).  Units: ``[s] = [M w]² · s``.

    Returns
    -------
    SquareIntegral

    Raises
    ------
    TypeError, ValueError
        Not output ports; ``matrix`` not ``(k, n)`` with ``n`` the total port size, or not finite.
    """
    where = f"add_square_integral({name!r})"
    ports = _as_ports(ports, where)
    sizes = [int(p.size()) for p in ports]
    n = sum(sizes)
    M = np.eye(n) if matrix is None else np.atleast_2d(np.asarray(matrix, dtype=float))
    if M.ndim != 2 or M.shape[1] != n:
        raise ValueError(f"{where}: matrix must have {n} columns (the total size of the ports "
                         f"{sizes}), got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{where}: matrix must be finite, got {M}")
    w = [Variable(f"{name}_w{i}") for i in range(n)]
    s = Variable(f"{name}_s")
    Mw = M @ np.array(w, dtype=object)
    rate = sum(ri * ri for ri in Mw)
    system = builder.AddNamedSystem(name, SymbolicVectorSystem(state=[s], input=w, dynamics=[rate],
                                                               output=[s]))
    if len(ports) == 1:
        builder.Connect(ports[0], system.get_input_port(0))
    else:
        mux = builder.AddNamedSystem(f"{name}_inputs", Multiplexer(sizes))
        for i, p in enumerate(ports):
            builder.Connect(p, mux.get_input_port(i))
        builder.Connect(mux.get_output_port(0), system.get_input_port(0))
    return SquareIntegral(system=system, matrix=M)


@dataclass
class StepExtrema:
    """The per-step sink :func:`add_step_extrema` added and its readings."""

    sink: object

    def samples(self, root_context) -> tuple[np.ndarray, np.ndarray]:
        """``(t, X)``: every step's end (and ``t = 0``), ``X`` shape ``(N, size)``."""
        log = self.sink.FindLog(root_context)
        return log.sample_times().copy(), log.data().T.copy()

    def minimum(self, root_context) -> np.ndarray:
        """Per-channel minimum over every integrator step."""
        return self.samples(root_context)[1].min(axis=0)

    def maximum(self, root_context) -> np.ndarray:
        """Per-channel maximum over every integrator step."""
        return self.samples(root_context)[1].max(axis=0)

    def first_time_below(self, root_context, threshold: float) -> float:
        """The first step end at which any channel is ``< threshold`` (``nan`` if never)."""
        t, X = self.samples(root_context)
        hit = np.flatnonzero(np.any(X < threshold, axis=1))
        return float(t[hit[0]]) if hit.size else float("nan")


def add_step_extrema(builder: DiagramBuilder, port, name: str) -> StepExtrema:
    """Record ``port`` after every integrator step (C++ per-step ``VectorLogSink``) for its extrema.

    Memory grows with the number of steps (8 000 samples of 2 channels for 8 s at 1 ms).
    """
    (port,) = _as_ports(port, f"add_step_extrema({name!r})")
    sink = LogVectorOutput(port, builder)
    sink.set_name(name)
    return StepExtrema(sink=sink)
