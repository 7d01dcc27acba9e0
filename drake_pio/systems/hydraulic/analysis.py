r"""Why P wins the criterion (3.32) on the cylinder, and why ``Δm`` is harmless: the design math (numpy/scipy).

**The LQ argument.**  With ``u`` the valve opening (Table 4.1's ``x_v,effect / x_v,max``) the
pressure dynamics of (4.1) are fast (``ω_h ≈ 200 rad/s``) against the position loops, so
``ẋ_1 ≈ k_v u`` with ``k_v`` the no-load speed at full opening
(:func:`~drake_pio.systems.hydraulic.model.steady_motion` at ``u = 1``: 0.245 m/s).  For a
step reference the error obeys ``ė = -k_v u``, and the criterion (3.32) weighted into one cost
``J = ∫ e² dt + ρ ∫ u² dt`` is an LQ problem on a scalar integrator.  Its Riccati equation
``1 - k_v² P² / ρ = 0`` gives ``P = √ρ / k_v`` and the optimal law ``u = (k_v P / ρ) e = e / √ρ``:
a P controller (:func:`integrator_lq_gain`).  Sweeping ``K_p = 1/√ρ`` therefore traces the
Pareto front of ``(∫u², ∫e²)``; every other controller, EFL-PIO included, lies on or above it.

**The 1.547 bound.**  An ideal EFL loop (4.7) makes the position error follow
``(s + λ)^n e = 0`` from ``e(0) = Δ`` (``n = 3`` for the cylinder's relative degree).  Its
``∫e²`` and the energy ``∫ẋ_1² = k_v² ∫u²`` it needs are both Lyapunov integrals
(:func:`chain_step_integrals`); the first-order loop with the same ``∫e²`` needs
``∫ẋ² = Δ⁴ / (4 ∫e²)``, so the energy ratio at equal error is

.. math:: R_n = \frac{4\,\int e^2\,\int \dot x^2}{Δ^4}, \qquad R_3 = 4 · \tfrac{33}{16} · \tfrac{3}{16}
          = \tfrac{99}{64} = 1.546875,

independent of ``λ`` (:func:`ideal_chain_energy_ratio`).  The simulated loops, with observer lag
and valve saturation, are above it (1.69 median in case III).

**Δm cancels.**  ``L_f^2 h = A_A (x_3 - x_4/φ) / m(x_1)``, so ``L_f^3 h`` and ``L_g L_f^2 h`` both
carry the factor ``1/m``; their ratio — what the linearizing law (4.2) divides — depends on the
mass only through ``m'(x_1) = ρ_fl (A_A - A_B)`` (the oil in the chambers), a relative effect of at
most 2.3e-6 for ``Δm = 150 kg`` over the working range (:func:`lie_derivatives_with_mass`).  A wrong mass only scales ``v`` by
``m_nom / m_true``: "the mass uncertainty has small influence" (§4.1.5) is structural, not a
robustness property of the observer.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are, solve_continuous_lyapunov

from ..._validation import as_real
from .model import (HydraulicCylinderParameters, bulk_modulus, chamber_volumes, cylinder_vector_fields,
                    moving_mass, steady_motion)

__all__ = ["integrator_lq_gain", "chain_step_integrals", "ideal_chain_energy_ratio",
           "cylinder_velocity_gain", "lie_derivatives_with_mass", "hydraulic_natural_frequency"]


def integrator_lq_gain(weight: float, velocity_gain: float = 1.0) -> float:
    r"""The LQ-optimal gain of ``ė = -k_v u`` for ``J = ∫ e² + ρ ∫ u²``: ``K = 1/√ρ`` (``u = K e``).

    Solved with scipy's CARE (``A = 0``, ``B = -k_v``, ``Q = 1``, ``R = ρ``), so the closed form
    ``1/√ρ`` — independent of ``k_v`` — is checked rather than assumed.

    Parameters
    ----------
    weight : float
        ``ρ > 0`` (s⁻¹·m²·s per s: ``[e²]/[u²]``).
    velocity_gain : float
        ``k_v > 0``, m/s at ``u = 1``.
    """
    rho = as_real("integrator_lq_gain weight", weight, low=0.0, low_open=True)
    kv = as_real("integrator_lq_gain velocity_gain", velocity_gain, low=0.0, low_open=True)
    B = np.array([[-kv]])
    P = solve_continuous_are(np.zeros((1, 1)), B, np.eye(1), np.array([[rho]]))
    K = -(B.T @ P) / rho             # u = -K_lqr e with K_lqr = R^-1 B^T P; u = K e
    return float(K[0, 0])


def chain_step_integrals(order: int = 3, pole: float = 1.0, step: float = 1.0) -> tuple[float, float]:
    r"""``(∫e² dt, ∫ė² dt)`` of ``(s + λ)^n e = 0`` from ``e = Δ``, ``e' = … = e^{(n-1)} = 0``.

    Lyapunov integrals ``x_0ᵀ W x_0`` with ``AᵀW + WA = -cᵀc`` of the companion form; for
    ``n = 3``: ``33/16 · Δ²/λ`` and ``3/16 · Δ² λ``.
    """
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ValueError(f"chain_step_integrals: order must be an integer >= 1, got {order!r}")
    lam = as_real("chain_step_integrals pole", pole, low=0.0, low_open=True)
    d = as_real("chain_step_integrals step", step)
    coeffs = np.poly([-lam] * order)            # s^n + a_{n-1} s^{n-1} + ... + a_0
    A = np.zeros((order, order))
    A[:-1, 1:] = np.eye(order - 1)
    A[-1, :] = -coeffs[:0:-1]
    x0 = np.zeros(order)
    x0[0] = d

    def integral(c):
        W = solve_continuous_lyapunov(A.T, -np.outer(c, c))
        return float(x0 @ W @ x0)

    c_e = np.eye(order)[0]
    return integral(c_e), integral(A[0])        # ė = A[0]·x: x_2 (n > 1) or -λ e (n = 1)


def ideal_chain_energy_ratio(order: int = 3) -> float:
    r"""``R_n = 4 ∫e² ∫ė² / Δ⁴``: the energy of an ideal ``(s+λ)^n`` step response over a first-order
    (P) response of equal ``∫e²``; ``λ``-free, ``R_1 = 1``, ``R_3 = 99/64 = 1.546875``."""
    je, jv = chain_step_integrals(order, 1.0, 1.0)
    return 4.0 * je * jv


def cylinder_velocity_gain(p: HydraulicCylinderParameters | None = None) -> float:
    """``k_v``: the no-load extending speed at full opening ``u = 1`` (m/s), from (4.1)'s steady motion."""
    return steady_motion(1.0, 0.0, p)[0]


def lie_derivatives_with_mass(x, p: HydraulicCylinderParameters | None = None, added_mass: float = 0.0,
                              branch: int = 1) -> tuple[float, float]:
    r"""``(L_f^3 h, L_g L_f^2 h)`` of (4.1)–(4.3) at ``x`` for a cart carrying ``Δm = added_mass``.

    By the chain rule on ``L_f^2 h = F(x)/m(x_1)``, ``F = A_A (x_3 - x_4/φ)``:
    ``L_f^3 h = (∇F·f)/m - F m' x_2 / m²`` and ``L_g L_f^2 h = (∇F·g)/m`` with
    ``∇F = [0, 0, A_A, -A_A/φ]`` and ``m' = ρ_fl (A_A - A_B)``; ``f, g`` from
    :func:`~drake_pio.systems.hydraulic.model.cylinder_vector_fields` (the plant's one
    implementation).  An independent route to the symbolic derivation's ``b`` and ``Γ``.
    """
    p = (p or HydraulicCylinderParameters()).validate()
    x = [float(v) for v in np.asarray(x, dtype=float).ravel()]
    f, g = cylinder_vector_fields(x, p, branch, added_mass=added_mass)
    phi = p.area_ratio
    grad_F = np.array([0.0, 0.0, p.piston_area, -p.piston_area / phi])
    F = p.piston_area * (x[2] - x[3] / phi)
    m = moving_mass(x[0], p, added_mass)
    dm = p.oil_density * (p.piston_area - p.ring_area)
    lf3 = float(grad_F @ np.asarray(f, dtype=float)) / m - F * dm * x[1] / m ** 2
    lglf2 = float(grad_F @ np.asarray(g, dtype=float)) / m
    return lf3, lglf2


def hydraulic_natural_frequency(x1: float, pressures=(None, None), p: HydraulicCylinderParameters | None = None,
                                added_mass: float = 0.0) -> float:
    """``ω_h = A_A sqrt(E_A/(m V_A) + E_B/(m φ² V_B))`` (rad/s) at ``x1`` and the chamber pressures
    (default: the rest pressures after an extension)."""
    p = (p or HydraulicCylinderParameters()).validate()
    pa, pb = pressures
    if pa is None or pb is None:
        _, pa, pb = steady_motion(1e-12, 0.0, p)
    va, vb = chamber_volumes(x1, p)
    m = moving_mass(x1, p, added_mass)
    ea, eb = bulk_modulus(pa, p), bulk_modulus(pb, p)
    return float(np.sqrt(p.piston_area ** 2 * (ea / (m * va) + eb / (m * p.area_ratio ** 2 * vb))))
