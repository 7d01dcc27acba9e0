"""Small plants shared by the foundation tests (numpy only)."""

import numpy as np


def integrator_chain(order: int):
    """``y^(order) = d``: states [y, y', ...], measured y, unknown input on the last state."""
    A = np.eye(order, k=1)
    C = np.eye(1, order)
    N = np.zeros((order, 1))
    N[-1, 0] = 1.0
    B = N.copy()
    return A, B, C, N


def spring_chain(masses: int = 10, k: float = 1e4, m: float = 0.1, xi: float = 1e-4):
    """A lightly damped chain of masses (n = 2·masses), clamped at one end (PYDRAKE_NOTES §9)."""
    K = np.zeros((masses, masses))
    for i in range(masses):
        K[i, i] = 2 * k if i < masses - 1 else k
        if i:
            K[i, i - 1] = K[i - 1, i] = -k
    Z, I = np.zeros((masses, masses)), np.eye(masses)
    return np.block([[Z, I], [-K / m, -xi * K / m]])


def spring_chain_observer(unknown_inputs: int):
    """The 10-mass chain with one (force on the last mass, y = x1) or two unknown inputs (y = x1, x10)."""
    A = spring_chain()
    n = A.shape[0]
    if unknown_inputs == 1:
        C = np.eye(n)[[0]]
        N = np.eye(n)[:, [19]]
    else:
        C = np.eye(n)[[0, 9]]
        N = np.eye(n)[:, [19, 10]]
    B = np.eye(n)[:, [15]]
    return A, B, C, N
