"""Linear reference plants used by tests, benchmarks and examples (numpy only).

One place for the 20-state spring chain on which docs/decisions/pydrake.md §1 measured the high-q
Riccati failure of plain solvers, so every benchmark and test means the same plant.
"""

import numpy as np


def linear_spring_chain(masses: int = 10, stiffness: float = 1e4, mass: float = 0.1,
                        damping_ratio: float = 1e-3, *, known_input_masses=(0,),
                        unknown_input_masses=(-1,), measured_masses=(0,)):
    r"""A chain of equal point masses fixed at one end, with stiffness-proportional damping.

    .. math::  M \ddot q + \xi K \dot q + K q = F,\qquad x = [q; \dot q]\ (2·masses states)

    Parameters
    ----------
    masses : int
        Number of masses (n = 2·masses states: positions, then velocities).
    stiffness : float
        Spring constant between neighbours, N/m.
    mass : float
        Each mass, kg.
    damping_ratio : float
        ``ξ`` in ``D = ξ K``, s.
    known_input_masses, unknown_input_masses : sequence of int
        Masses (0-based; negative counts from the free end) driven by the known forces
        ``u`` (N) and by the unknown forces ``d`` (N).
    measured_masses : sequence of int
        Masses whose positions are measured (m).

    Returns
    -------
    A, B, C, N : ndarray
    """
    n = int(masses)
    if n < 1:
        raise ValueError(f"masses must be >= 1, got {masses!r}")
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] = 2 * stiffness if i < n - 1 else stiffness
        if i:
            K[i, i - 1] = K[i - 1, i] = -stiffness
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-K / mass, -damping_ratio * K / mass]])
    velocity_rows = np.eye(2 * n)[:, n:] / mass

    def columns(which):
        return velocity_rows[:, [i % n for i in which]]

    C = np.eye(2 * n)[[i % n for i in measured_masses]]
    return A, columns(known_input_masses), C, columns(unknown_input_masses)
