r"""A second test plant for the Advanced PI-Observer: two masses, force bursts between quiet stretches.

Not from the thesis: a plant whose unknown input has the beam's character (short, strong events
between long stretches with ``d = 0``, §2.5.1) but none of its peculiarities (contact law, FEM
stiffness, held-y ripple of the 17 Hz carrier), so that a criterion tuned on the beam is tested
on something else.  Decisions: ``docs/decisions/predicted_mse.md``.

Two masses on springs, ``wall —k1— m1 —k2— m2``, dampers ``c1, c2`` in parallel; a known force
``u`` (N) on ``m1``, the unknown force ``d`` (N) on ``m2``; displacements in mm:

.. math::  \dot x = A x + B u + N d,\quad x = [x_1, x_2, \dot x_1, \dot x_2]\ \text{(mm, mm/s)},
           \quad y = x_2 .

``B = 1000/m_1 e_3`` and ``N = 1000/m_2 e_4`` (N → mm/s²): the observer estimates ``d`` in N.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from .._validation import as_real, as_vector
from .conventions import FLOAT_ONLY, system_ports
from .naming import apply_name

__all__ = ["TwoMassParameters", "TwoMassModel", "two_mass_model", "half_sine_bursts", "HalfSineBursts"]

#: mm per m: the plant is written in mm, forces in N, masses in kg.
MM_PER_M = 1000.0


@dataclass
class TwoMassParameters:
    """Masses (kg), springs (N/m), dampers (N s/m) of the two-mass plant."""

    m1: float = 1.0
    m2: float = 1.0
    k1: float = 1.0e4
    k2: float = 1.0e4
    c1: float = 2.0
    c2: float = 2.0

    def validate(self) -> "TwoMassParameters":
        for name in ("m1", "m2", "k1", "k2"):
            as_real(f"TwoMassParameters.{name}", getattr(self, name), low=0.0, low_open=True)
        for name in ("c1", "c2"):
            as_real(f"TwoMassParameters.{name}", getattr(self, name), low=0.0)
        return self


@dataclass(frozen=True)
class TwoMassModel:
    """``A, B, C, N`` of the two-mass plant (mm, mm/s; u and d in N; y = x2 in mm)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    N: np.ndarray
    natural_frequencies: np.ndarray     # rad/s


def two_mass_model(p: TwoMassParameters | None = None) -> TwoMassModel:
    """The matrices of the module docstring."""
    p = (p or TwoMassParameters()).validate()
    K = np.array([[p.k1 + p.k2, -p.k2], [-p.k2, p.k2]])
    D = np.array([[p.c1 + p.c2, -p.c2], [-p.c2, p.c2]])
    Minv = np.diag([1.0 / p.m1, 1.0 / p.m2])
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ K, -Minv @ D]])
    B = np.array([[0.0], [0.0], [MM_PER_M / p.m1], [0.0]])
    N = np.array([[0.0], [0.0], [0.0], [MM_PER_M / p.m2]])
    C = np.array([[0.0, 1.0, 0.0, 0.0]])
    w = np.sort(np.sqrt(np.linalg.eigvals(Minv @ K).real))
    return TwoMassModel(A=A, B=B, C=C, N=N, natural_frequencies=w)


def half_sine_bursts(t, starts, durations, amplitudes):
    r"""``d(t) = a_i sin(π (t − t_i)/τ_i)`` on ``[t_i, t_i + τ_i]``, 0 elsewhere (N)."""
    t = np.asarray(t, dtype=float)
    d = np.zeros_like(t)
    for t0, tau, a in zip(starts, durations, amplitudes):
        on = (t >= t0) & (t <= t0 + tau)
        d[on] = a * np.sin(np.pi * (t[on] - t0) / tau)
    return d


@system_ports(outputs=("burst_force",))
class HalfSineBursts(LeafSystem):
    """A source of half-sine bursts (:func:`half_sine_bursts`), no state, no input.

    .. pydrake_system:: @system_ports

    Float only (:attr:`scalar_types`): the burst windows are chosen by comparing the time with
    their bounds in numpy; ``ToAutoDiffXd()`` raises ``RuntimeError``
    (docs/decisions/drake-conventions.md).

    Parameters
    ----------
    starts, durations, amplitudes : sequence of float
        Burst start times (s, increasing, not overlapping), lengths (s, > 0), peaks (N).
    name : str, optional
        System name; None (default) leaves Drake's unique default
        (:func:`~drake_pio.systems.naming.apply_name`).
    """

    #: Float only (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, starts, durations, amplitudes, *, name=None):
        """Constructor of HalfSineBursts; its parameters are listed in help(HalfSineBursts)
        (the class docstring)."""
        super().__init__()
        label = apply_name(self, name, "HalfSineBursts")
        s = as_vector(f"{label} starts", starts)
        tau = as_vector(f"{label} durations", durations, s.size, meaning="one per burst")
        a = as_vector(f"{label} amplitudes", amplitudes, s.size, meaning="one per burst")
        if np.any(tau <= 0):
            raise ValueError(f"{label}: durations must be > 0 s, got {tau.tolist()}")
        if s.size > 1 and np.any(s[1:] < s[:-1] + tau[:-1]):
            raise ValueError(f"{label}: bursts must be in order and not overlap, got starts "
                             f"{s.tolist()} with durations {tau.tolist()}")
        self.starts, self.durations, self.amplitudes = s, tau, a
        self._port = self.DeclareVectorOutputPort("burst_force", BasicVector(1), self._calc)

    def _calc(self, context, output):
        output.SetAtIndex(0, float(half_sine_bursts([context.get_time()], self.starts,
                                                    self.durations, self.amplitudes)[0]))

