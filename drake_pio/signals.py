"""Known signals every scenario needs: piecewise-constant references and loads, sines, sums.

One helper for all plants (STYLE.md: no copy-paste of reference signals).
"""

from __future__ import annotations

import numpy as np
from pydrake.trajectories import PiecewisePolynomial
from pydrake.systems.primitives import Adder, ConstantVectorSource, Sine, TrajectorySource

from ._validation import as_vector


def add_piecewise_constant(builder, times, values, name: str):
    """A source holding ``values[k]`` (a vector or scalar) from ``times[k]`` on; returns its output port.

    Before ``times[0]`` the first value holds.  ``times`` must increase.
    """
    t = as_vector(f"{name} times", times)
    V = np.atleast_2d(np.asarray(values, dtype=float))
    if V.shape[0] == t.size and V.shape[1] != t.size:
        V = V.T
    if V.shape[1] != t.size:
        raise ValueError(f"{name}: values must have one column per time ({t.size}), got {V.shape}")
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError(f"{name}: times must increase strictly, got {t}")
    if t.size == 1:
        return builder.AddNamedSystem(name, ConstantVectorSource(V[:, 0])).get_output_port()
    # Hold the last value forever: append a far-away breakpoint.
    tt = np.append(t, t[-1] + 1e9)
    VV = np.hstack([V, V[:, -1:]])
    src = builder.AddNamedSystem(name, TrajectorySource(PiecewisePolynomial.ZeroOrderHold(tt, VV)))
    return src.get_output_port()


def add_sine(builder, amplitude, frequency_hz, phase=0.0, name: str = "sine", size: int = 1):
    """``amplitude · sin(2π f t + phase)`` per channel; returns its value output port."""
    amp = np.broadcast_to(np.asarray(amplitude, dtype=float), (size,)).copy()
    freq = 2 * np.pi * np.broadcast_to(np.asarray(frequency_hz, dtype=float), (size,)).copy()
    ph = np.broadcast_to(np.asarray(phase, dtype=float), (size,)).copy()
    return builder.AddNamedSystem(name, Sine(amp, freq, ph)).get_output_port(0)


def add_sum(builder, ports, name: str):
    """The sum of output ports of equal size; returns the summed port."""
    ports = list(ports)
    if len(ports) == 1:
        return ports[0]
    adder = builder.AddNamedSystem(name, Adder(len(ports), ports[0].size()))
    for i, p in enumerate(ports):
        builder.Connect(p, adder.get_input_port(i))
    return adder.get_output_port()
