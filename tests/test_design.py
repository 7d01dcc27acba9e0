"""The design math against the thesis's identities and its bad inputs."""

import numpy as np
import pytest

import drake_pio as dp
from drake_pio.design.riccati import solve_observer_riccati
from models import integrator_chain, spring_chain_observer

Q_DECADES = [10.0 ** k for k in range(0, 31, 2)]          # q = 1, 1e2, ..., 1e30


@pytest.mark.parametrize("order", [2, 3, 4])
@pytest.mark.parametrize("q", Q_DECADES)
def test_identity_2_31_on_integrator_chains(order, q):
    A, _, C, N = integrator_chain(order)
    g = dp.pi_observer_gain(A, C, N, q)
    assert abs(np.linalg.norm(g.L2) - np.sqrt(q)) / np.sqrt(q) <= 1e-9, "(2.31): ||L2||_F = sqrt(r q)"
    assert g.identity_error <= 1e-9
    assert g.observer_poles.real.max() < 0


@pytest.mark.parametrize("unknown_inputs", [1, 2])
def test_identity_2_31_on_20_state_spring_chain(unknown_inputs):
    A, _, C, N = spring_chain_observer(unknown_inputs)
    assert A.shape == (20, 20), "10 masses: 20 states"
    r = unknown_inputs
    grid = dp.ObserverGainGrid(A, C, N, Q_DECADES)
    for q, g in zip(grid.q_values, grid.gains):
        rel = abs(np.linalg.norm(g.L2) - np.sqrt(r * q)) / np.sqrt(r * q)
        assert rel <= 1e-9, f"q = {q:g}: identity error {rel:.2e}"
        assert g.residual <= 1e-9
        assert np.linalg.eigvals(g.observer_matrix).real.max() < 0 or q > 1e20
    # Independent single solves agree with the grid's continuation.
    g30 = dp.pi_observer_gain(A, C, N, 1e30)
    assert abs(np.linalg.norm(g30.L2) - np.sqrt(r * 1e30)) / np.sqrt(r * 1e30) <= 1e-9


@pytest.mark.parametrize("q", [1e6, 1e12, 1e18, 1e24, 1e30])
def test_double_integrator_closed_form(q):
    # docs/decisions/thesis.md §2: for y'' = d, y measured, L -> [2w, 2w^2, w^3] with w = q^(1/6) as q grows.
    # L2 = w^3 is exact ((2.31)); L1 carries the state weight Q_x = I as a relative
    # correction of order 1/w^2 (measured: 1/(6 w^2) and 1/(12 w^2)).
    A, _, C, N = integrator_chain(2)
    w = q ** (1 / 6)
    L = dp.pi_observer_gain(A, C, N, q).L[:, 0]
    rel = L / [2 * w, 2 * w ** 2, w ** 3] - 1
    assert abs(rel[2]) <= 1e-12
    assert np.all(np.abs(rel[:2]) <= 0.2 / w ** 2), rel


@pytest.mark.parametrize("order", [2, 3, 4])
def test_theorem_1_ii_holds_on_integrator_chains(order):
    A, _, C, N = integrator_chain(order)
    deltas = [dp.pi_observer_gain(A, C, N, q).delta for q in Q_DECADES]
    assert np.all(np.diff(deltas) > 0), "delta = ||L2||/||L1|| increases with q on integrator chains"


def test_theorem_1_ii_counterexample_on_spring_chain():
    # Theorem 1 (ii) is not true in general (docs/decisions/thesis.md §2): on the lightly damped chain delta falls.
    A, _, C, N = spring_chain_observer(1)
    # Measured: delta = 1.9, 19, 165, 378, 210, 30, 10.8 at q = 1, 1e2, ..., 1e12.
    d6 = dp.pi_observer_gain(A, C, N, 1e6).delta
    d12 = dp.pi_observer_gain(A, C, N, 1e12).delta
    assert d12 < d6 / 10, f"delta(1e6) = {d6:.4g}, delta(1e12) = {d12:.4g}"


def test_extended_model_blocks():
    A, B, C, N = integrator_chain(3)
    V = np.array([[-2.0]])
    m = dp.extended_model(A, B, C, N, V)
    assert m.A_e.shape == (4, 4) and (m.n, m.r, m.m, m.p) == (3, 1, 1, 1)
    np.testing.assert_array_equal(m.A_e[:3, 3:], N)
    np.testing.assert_array_equal(m.A_e[3:, 3:], V)
    np.testing.assert_array_equal(m.C_e, np.hstack([C, [[0.0]]]))
    assert not m.has_constant_disturbance_model


def test_convergence_condition_2_13():
    # As printed, (2.13) fails at k = n on the integrator chains of Ch. 3-4, whose
    # PI-Observers converge: it is reported as a diagnostic, never enforced.
    A, _, C, N = integrator_chain(3)
    rep = dp.convergence_condition(A, C, N)
    assert not rep["holds"] and rep["violations"] == [3]
    A2 = np.array([[0.0, 1.0], [0.0, 0.0]])
    rep = dp.convergence_condition(A2, [[0.0, 1.0]], [[0.0], [1.0]])
    assert rep["holds"]          # C A N = [0 1][[0 1],[0 0]][0;1] = 0
    rep = dp.convergence_condition(A2, [[1.0, 0.0]], [[0.0], [1.0]])
    assert not rep["holds"] and rep["violations"] == [2]


def test_discretize_observer_matches_expm_and_is_schur():
    from scipy.linalg import expm
    A, B, C, N = integrator_chain(2)
    g = dp.pi_observer_gain(A, C, N, 1e12)
    T = 1e-3
    model = dp.extended_model(A, B, C, N)
    disc = dp.discretize_observer(model, g.L, T)
    F = g.observer_matrix
    np.testing.assert_allclose(disc.A_d, expm(F * T), atol=1e-12)
    M = np.zeros((5, 5)); M[:3, :3] = F; M[:3, 3:4] = model.B_e; M[:3, 4:] = g.L
    E = expm(M * T)
    np.testing.assert_allclose(disc.L_d, E[:3, 4:], rtol=1e-9, atol=1e-12)
    assert disc.spectral_radius < 1


def test_discrete_riccati_design_option():
    A, B, C, N = integrator_chain(2)
    disc, K = dp.discrete_pi_observer(A, B, C, N, 1e8, 1e-3)
    assert disc.spectral_radius < 1
    assert K.shape == (3, 1)


def test_gain_grid_lookup_and_speed_independent_values():
    A, _, C, N = integrator_chain(4)
    grid = dp.ObserverGainGrid(A, C, N, [1e10, 1.0, 1e20, 1e10])
    np.testing.assert_array_equal(grid.q_values, [1.0, 1e10, 1e20])
    assert grid.gain(3e10).q == 1e10 and grid.gain(1e17).q == 1e20


def test_luenberger_gains():
    A, B, C, _ = integrator_chain(2)
    L = dp.luenberger_gain_place(A, C, [-3.0, -4.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A - L @ C).real), [-4.0, -3.0])
    # Repeated poles with one output (scipy's place_poles refuses them): Ackermann.
    A4, _, C4, _ = integrator_chain(4)
    L4 = dp.luenberger_gain_place(A4, C4, [-50.0] * 4)
    np.testing.assert_allclose(np.poly(A4 - L4 @ C4), np.poly([-50.0] * 4), rtol=1e-9)
    with pytest.raises(ValueError, match="not observable enough"):
        dp.luenberger_gain_place(np.diag([-1.0, -2.0]), [[1.0, 0.0]], [-3.0, -4.0])
    with pytest.raises(ValueError, match="conjugate pairs"):
        dp.luenberger_gain_place(A, C, [-1 + 1j, -2.0])
    # Two outputs: scipy's place_poles, its spectrum verified inside.
    A4b, C4b = np.eye(4, k=1), np.eye(4)[[0, 2]]
    L4b = dp.luenberger_gain_place(A4b, C4b, [-1.0, -2.0, -3.0, -4.0])
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(A4b - L4b @ C4b).real), [-4, -3, -2, -1],
                               rtol=1e-6)
    L2 = dp.luenberger_gain_lqr(A, C)
    assert np.linalg.eigvals(A - L2 @ C).real.max() < 0


# ---------------------------------------------------------------- bad inputs
A2, B2, C2, N2 = integrator_chain(2)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(A=np.eye(3)[:2], C=C2, N=N2), dp.DimensionError, r"A must be square, got \(2, 3\)"),
    (dict(A=A2, C=[[1.0, 0.0, 0.0]], N=N2), dp.DimensionError, r"C must have 2 columns \(states of A\), got \(1, 3\)"),
    (dict(A=A2, C=C2, N=np.zeros((3, 1))), dp.DimensionError, r"N must have 2 rows \(states of A\), got \(3, 1\)"),
    (dict(A=[[0.0, np.nan], [0.0, 0.0]], C=C2, N=N2), ValueError, r"A must be finite; entry \(0, 1\) is nan"),
    (dict(A=A2, C=C2, N=N2, V=[[1.0, 2.0]]), dp.DimensionError, r"V must have 1 columns \(unknown inputs, columns of N\), got \(1, 2\)"),
])
def test_bad_matrices(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        dp.pi_observer_gain(q=10.0, **kwargs)


@pytest.mark.parametrize("q, exc, match", [
    (0.0, ValueError, r"q must be in \[1, 1e\+30\], got 0.0"),
    (-5.0, ValueError, r"q must be in \[1, 1e\+30\]"),
    (1e31, ValueError, r"q must be in \[1, 1e\+30\], got 1e\+31"),
    (float("nan"), ValueError, r"q must be in"),
    (float("inf"), ValueError, r"q must be in"),
    ("1e6", TypeError, r"q must be a real number, got str"),
    (True, TypeError, r"q must be a real number, got bool"),
])
def test_bad_q(q, exc, match):
    with pytest.raises(exc, match=match):
        dp.pi_observer_gain(A2, C2, N2, q)


def test_bad_weights():
    with pytest.raises(ValueError, match="Q_x must be symmetric"):
        dp.pi_observer_gain(A2, C2, N2, 10.0, Q_x=[[1.0, 1.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="Q_x must be positive semidefinite"):
        dp.pi_observer_gain(A2, C2, N2, 10.0, Q_x=[[1.0, 0.0], [0.0, -1.0]])
    with pytest.raises(ValueError, match="R must be positive definite"):
        dp.pi_observer_gain(A2, C2, N2, 10.0, R=[[0.0]])
    with pytest.raises(ValueError, match="R must be finite"):
        dp.pi_observer_gain(A2, C2, N2, 10.0, R=[[np.inf]])
    # Round-off asymmetry is symmetrised silently.
    Qx = np.array([[1.0, 1e-17], [0.0, 1.0]])
    assert dp.pi_observer_gain(A2, C2, N2, 10.0, Q_x=Qx).identity_error <= 1e-9


def test_unobservable_extended_pair_names_the_mode():
    # Measuring the velocity of a double integrator with a force disturbance: position unseen.
    with pytest.raises(dp.ObservabilityError, match=r"mode λ = 0 \(on x1\)"):
        dp.check_pi_observability(A2, [[0.0, 1.0]], N2)
    # A mode at -3 that the output never sees.
    A = np.diag([-1.0, -3.0]); C = [[1.0, 0.0]]; N = [[1.0], [0.0]]
    with pytest.raises(dp.ObservabilityError, match=r"mode λ = -3 \(on x2\)"):
        dp.pi_observer_gain(A, C, N, 10.0)


def test_more_unknown_inputs_than_measurements():
    with pytest.raises(dp.ObservabilityError, match=r"r = 2 unknown inputs and only m = 1"):
        dp.check_pi_observability(A2, C2, np.eye(2))


def test_riccati_error_on_undetectable_pair():
    A = np.diag([1.0, -1.0]); C = np.array([[0.0, 1.0]])
    with pytest.raises(dp.RiccatiError, match="Luenberger observer Riccati"):
        solve_observer_riccati(A, C, np.eye(2), np.eye(1), what="Luenberger observer Riccati equation")


def test_discretize_bad_inputs():
    g = dp.pi_observer_gain(A2, C2, N2, 10.0)
    with pytest.raises(ValueError, match=r"period must be in \(0, inf\], got 0.0"):
        dp.discretize_observer(g.model, g.L, 0.0)
    with pytest.raises(TypeError, match="model must be an ExtendedModel"):
        dp.discretize_observer(A2, g.L, 1e-3)
    with pytest.raises(dp.DimensionError, match=r"L must have 3 rows \(extended states n\+r\)"):
        dp.discretize_observer(g.model, g.L[:2], 1e-3)


def test_unknown_keyword_is_type_error():
    with pytest.raises(TypeError):
        dp.pi_observer_gain(A2, C2, N2, 10.0, Qx=np.eye(2))


@pytest.mark.parametrize("q", [1e8, 1e14, 1e24])
def test_matched_luenberger_rule_reproduces_the_cylinder_chain_and_demo_rules(q):
    """One rule, three shapes: the hydraulic builder's triple real pole, the chain's
    Butterworth poles and the demo's fastest poles (docs/decisions/luenberger-baseline.md)."""
    from drake_pio.builders.hydraulic import chain_observer_design
    from drake_pio.design.placement import (butterworth_poles, characteristic_polynomial, fastest_poles,
                                            luenberger_poles_matching, matched_luenberger_poles)
    A, _, C, N = integrator_chain(3)
    gain = dp.pi_observer_gain(A, C, N, q)
    L_cyl, p_cyl = chain_observer_design("luenberger", q)
    real = matched_luenberger_poles(gain, 3, shape="real")
    np.testing.assert_array_equal(real, p_cyl)
    np.testing.assert_array_equal(dp.chain_observer_gain(real), L_cyl)
    radius = np.prod(np.abs(gain.observer_poles)) ** (1 / 4)
    np.testing.assert_allclose(np.abs(real), radius, rtol=1e-12)
    for r in (2, 4):
        Ar, _, Cr, Nr = integrator_chain(r)
        pr = dp.pi_observer_gain(Ar, Cr, Nr, q).observer_poles
        bw = matched_luenberger_poles(pr, r)             # default shape: the chain's
        np.testing.assert_array_equal(bw, luenberger_poles_matching(r, q))
        np.testing.assert_allclose(bw, butterworth_poles(r, np.prod(np.abs(pr)) ** (1 / (r + 1))),
                                   rtol=1e-12)
    fast = matched_luenberger_poles(gain.observer_poles, 3, shape="fastest")
    np.testing.assert_array_equal(fast, fastest_poles(gain.observer_poles, 3))
    # the pair cut by the third pole is made real, so the polynomial stays real
    assert fast.size == 3 and characteristic_polynomial(fast).size == 4


def test_matched_luenberger_rule_rejects_bad_input():
    from drake_pio.design.placement import matched_luenberger_poles
    p = [-1.0, -2.0, -3.0]
    with pytest.raises(ValueError, match="shape must be one of"):
        matched_luenberger_poles(p, 2, shape="chebyshev")
    with pytest.raises(ValueError, match=r"order must be an integer in \[1, 3\].*got 4"):
        matched_luenberger_poles(p, 4)
    with pytest.raises(ValueError, match="finite and stable"):
        matched_luenberger_poles([-1.0, 2.0, -3.0], 2)


def test_riccati_memo_returns_the_same_verified_gain_and_leaves_inputs_writable():
    from drake_pio.design import riccati
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    C = np.array([[1.0, 0.0]])
    N = np.array([[0.0], [1.0]])
    R = np.array([[2.0]])
    riccati.clear_gain_memo()
    calls = []
    real = riccati._solve_gain_at

    def counted(*args):
        calls.append(args[1])
        return real(*args)

    riccati._solve_gain_at = counted
    try:
        first = riccati.pi_observer_gain(A, C, N, 1e6, R=R)
        n = len(calls)
        again = riccati.pi_observer_gain(A.copy(), C.copy(), N.copy(), 1e6, R=R.copy())
        assert len(calls) == n, "the same problem is not solved twice"
        assert again is first and not again.L.flags.writeable
        other = riccati.pi_observer_gain(A, C, N, 1e6, R=2 * R)
        assert len(calls) > n and not np.allclose(other.L, first.L), "another R is another problem"
        R[0, 0] = 3.0                                       # the caller's array stays writable
        riccati.clear_gain_memo()
        fresh = riccati.pi_observer_gain(A, C, N, 1e6, R=np.array([[2.0]]))
        assert fresh is not first and np.array_equal(fresh.L, first.L)
    finally:
        riccati._solve_gain_at = real
