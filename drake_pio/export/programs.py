r"""Step programs of the exported observers, written once in the :mod:`~drake_pio.export.ir`.

* :func:`pi_observer_program` — the discrete PI-Observer, ``z(k+1) = A_d z(k) + B_d u(k) +
  L_d y_g(k)`` with the matrices of its discrete design ((4.10) or the discrete Riccati
  design) and ``y_g`` the measurement after the observer's ``measurement_policy``.
* :func:`advanced_observer_program` — the discrete Advanced PI-Observer with the thesis
  criterion (2.41): the gain lattice as constant tables, the selection rule of Fig. 2.3 with
  its redo loop, exactly the arithmetic of the library's discrete bank.

Both read the Drake systems only through their public attributes.
"""

from __future__ import annotations

import numpy as np

from ..design.discrete import DiscreteObserver, zoh
from .ir import (IsFinite, Not, Program, Ref, Variable, _flat, add, both, call, cmp, div, either, let,
                 loop, mul, repeat_while, sub, when)

POLICIES = ("hold", "trust")


def _var(name, kind, shape, role, value=None, doc=""):
    return Variable(name, kind, tuple(int(s) for s in shape), role,
                    None if value is None else np.asarray(value, dtype=float), doc)


def _matvec_acc(acc, M, x, i, cols, j):
    """``acc += M[i, :] x`` as a loop over ``j`` (nothing when ``cols = 0``)."""
    return loop(j, cols, let(acc, add(acc, mul(M[i, Ref(j)], x[Ref(j)]))))


# --------------------------------------------------------------------------- PI-Observer
def pi_observer_program(disc: DiscreteObserver, n: int, r: int, *, initial_estimate=None,
                        measurement_policy: str = "hold", design_parameter: float = 0.0,
                        title: str = "discrete PI-Observer") -> Program:
    r"""The discrete PI-Observer's step as a :class:`~drake_pio.export.ir.Program`.

    .. math::  \hat y(k) = C_e z(k),\quad
               y_g[i] = y[i]\ \text{if finite, else}\ \hat y[i]\ (\texttt{"hold"});\quad
               y_g = y\ (\texttt{"trust"}),\qquad
               z(k+1) = A_d z(k) + B_d u(k) + L_d y_g(k).
    """
    if measurement_policy not in POLICIES:
        raise ValueError(f"measurement_policy must be one of {POLICIES}, got {measurement_policy!r}")
    nz, nu, ny = n + r, disc.B_d.shape[1], disc.L_d.shape[1]
    z0 = np.zeros(nz) if initial_estimate is None else np.asarray(initial_estimate, dtype=float)
    z, zn, u, y, yg, acc = (Ref(s) for s in ("z", "zn", "u", "y", "yg", "acc"))
    A, B, L, C = Ref("A_d"), Ref("B_d"), Ref("L_d"), Ref("C_e")
    variables = [_var("u", "real", (nu,), "input"), _var("y", "real", (ny,), "input"),
                 _var("A_d", "real", disc.A_d.shape, "const", disc.A_d, "A_d: z(k+1) = A_d z(k) + ..."),
                 _var("B_d", "real", disc.B_d.shape, "const", disc.B_d, "B_d: ... + B_d u(k) + ..."),
                 _var("L_d", "real", disc.L_d.shape, "const", disc.L_d, "L_d: ... + L_d y(k)"),
                 _var("q_design", "real", (), "const", design_parameter, "design parameter q"),
                 _var("z", "real", (nz,), "state", z0, "estimate [x_hat; d_hat]"),
                 _var("zn", "real", (nz,), "local"), _var("acc", "real", (), "local")]
    body = []
    if measurement_policy == "hold":
        variables += [_var("C_e", "real", disc.C_e.shape, "const", disc.C_e, "C_e: y_hat = C_e z"),
                      _var("yg", "real", (ny,), "local")]
        body += loop("i", ny,
                     let(acc, 0.0), _matvec_acc(acc, C, z, Ref("i"), nz, "j"),
                     when(IsFinite(y[Ref("i")]), [let(yg[Ref("i")], y[Ref("i")])],
                          [let(yg[Ref("i")], acc)]))
        meas = yg
    else:
        meas = y
    i = Ref("i")
    body += loop("i", nz,
                 let(acc, 0.0), _matvec_acc(acc, A, z, i, nz, "j"), _matvec_acc(acc, B, u, i, nu, "j"),
                 _matvec_acc(acc, L, meas, i, ny, "j"), let(zn[i], acc))
    body += loop("i", nz, let(z[i], zn[i]))
    policy_doc = ("measurement_policy 'hold': a non-finite y[i] is replaced by y_hat[i] = (C_e z)[i], "
                  "so its correction is skipped" if measurement_policy == "hold" else
                  "measurement_policy 'trust': y is used as given (a non-finite y poisons the "
                  "estimate, as in the Drake system)")
    return Program(title=title,
                   description=("step: z(k+1) = A_d z(k) + B_d u(k) + L_d y_g(k).", policy_doc,
                                "after step(u(k), y(k)) the estimate is z(k+1): the Drake "
                                "system's discrete state after its update at t_k (what "
                                "estimated_state / estimated_disturbance show on (t_k, t_k+1])."),
                   n=n, r=r, nu=nu, ny=ny, variables=tuple(variables), body=tuple(body),
                   estimate="z", design_parameter=Ref("q_design"))


# --------------------------------------------------------------------------- Advanced PI-Observer
_PENALTY_DOC = {"thesis": "q (2.41)", "log": "w log10(q / q_min)", "innovation": "w log10(q / q_min)"}

def _bank_tables(observer):
    """The discrete bank's step matrices, built as :class:`~drake_pio.design.advanced_bank.DiscreteAPIBank`
    builds them, from its ``lattice_designs`` ((4.10) or the discrete Riccati design, its
    ``discrete_design``): per lattice point ``G_k = [[A_d,k, B_d,k, L_d,k]; C_e [A_d,k, B_d,k, L_d,k]]``
    and the open-loop ``G_open`` (ZOH of the extended model, no correction)."""
    model, params = observer.model, observer.parameters
    T = params.time_period
    nz, p, m = model.A_e.shape[0], model.p, model.m
    tables = []
    for obs in observer.lattice_designs:
        top = np.hstack([obs.A_d, obs.B_d, obs.L_d])
        tables.append(np.vstack([top, model.C_e @ top]))
    Phi, Gam = zoh(model.A_e, model.B_e, T)
    top = np.hstack([Phi, Gam, np.zeros((nz, m))])
    return np.vstack(tables), np.vstack([top, model.C_e @ top])


def _bank_io(p, m, G, G_open) -> list:
    """The inputs ``u``, ``y`` and the step tables of every bank program (:func:`_bank_tables`)."""
    return [_var("u", "real", (p,), "input"), _var("y", "real", (m,), "input"),
            _var("G", "real", G.shape, "const", G, "rows k*(NZ+NY) ...: [A_d,k B_d,k L_d,k; "
                 "C_e(...)] of lattice point k (4.10)"),
            _var("G_open", "real", G_open.shape, "const", G_open, "open-loop ZOH [Phi Gamma 0; "
                 "C_e(...)] for a rejected sample")]


def _triple(dst, center, a, b, K):
    """``dst = (max(c - a, 0), c, min(c + b, K - 1))`` — :meth:`~drake_pio.design.advanced.QLattice.triple_of`."""
    return [when(cmp(">", sub(center, a), 0), [let(dst[0], sub(center, a))], [let(dst[0], 0)]),
            let(dst[1], center),
            when(cmp("<", add(center, b), K - 1), [let(dst[2], add(center, b))],
                 [let(dst[2], K - 1)])]


def _selection(start, costs_of_triple, a, b, K, budget, evals, sel):
    """The selection rule of Fig. 2.3 (:func:`~drake_pio.design.advanced.select_design_parameter`)
    from the lattice index ``start``: ``costs_of_triple`` gives the statements that fill
    ``cst[0..2]`` for the triple in ``tri``; ends with the accepted index in ``sel`` and the
    number of evaluated triples in ``evals`` (``cst`` holds the last evaluated triple's costs)."""
    tri, cst, kc, best, done = Ref("tri"), Ref("cst"), Ref("kc"), Ref("best"), Ref("done")
    return [
        let(kc, start), let(evals, 0), let(done, 0),
        repeat_while(cmp("==", done, 0),
                     _triple(tri, kc, a, b, K), costs_of_triple,
                     let(evals, add(evals, 1)),
                     # best = first argmin; the main one wins ties
                     let(best, 0),
                     when(cmp("<", cst[1], cst[best]), [let(best, 1)]),
                     when(cmp("<", cst[2], cst[best]), [let(best, 2)]),
                     when(cmp("<=", cst[1], cst[best]), [let(best, 1)]),
                     when(either(cmp("==", best, 1), cmp("==", tri[best], kc)),
                          [let(sel, kc), let(done, 1)],
                          [when(cmp(">=", evals, budget), [let(sel, tri[best]), let(done, 1)],
                                [let(kc, tri[best])])]))]


def _check_exportable_bank(observer):
    """The options the exported programs implement (else ``ValueError`` naming them)."""
    params = observer.parameters
    if params.criterion not in ("thesis", "log", "innovation", "predicted_mse"):
        raise ValueError(f"{observer.get_name()}: export supports the criteria 'thesis', 'log', "
                         f"'innovation' and 'predicted_mse', got {params.criterion!r}")
    if getattr(params, "reseed", "accepted") != "accepted":
        raise ValueError(f"{observer.get_name()}: export supports reseed='accepted' (Fig. 2.3 as "
                         f"written), got reseed={params.reseed!r}")


def advanced_observer_program(observer) -> Program:
    """The discrete Advanced PI-Observer's program for its criterion (see the builders below)."""
    _check_exportable_bank(observer)
    criterion = observer.parameters.criterion
    if criterion in ("thesis", "log"):
        return reseeded_observer_program(observer)
    return free_running_observer_program(observer)


def reseeded_observer_program(observer) -> Program:
    r"""The discrete Advanced PI-Observer (Fig. 2.3, cost (2.41)) as a Program.

    The same arithmetic as :class:`~drake_pio.design.advanced_bank.DiscreteAPIBank` with
    ``criterion="thesis"``: the triple around ``k_m`` is advanced sample by sample with the
    lattice's matrices (the open-loop ZOH for a rejected sample); after ``M`` samples
    the costs ``J = μ (T Σ e_y^T e_y)/h + q`` select the next ``k_m`` with the redo loop of
    Fig. 2.3 — each newly needed lattice point re-runs the ``M`` buffered samples from the
    step's starting estimate — and the bank is re-seeded from the accepted estimate.
    """
    model, params, lattice = observer.model, observer.parameters, observer.lattice
    name = observer.get_name()
    n, r, p, m = model.n, model.r, model.p, model.m
    nz, M, K = n + r, params.samples_per_step, len(lattice)
    W = nz + p + m
    G, G_open = _bank_tables(observer)
    qv = lattice.values
    a, b = lattice.steps_down, lattice.steps_up
    budget = K if params.max_evaluations is None else int(params.max_evaluations)
    penalties = np.asarray(params.rule.penalty(qv), dtype=float)
    z0 = default_estimate(observer)
    k0 = lattice.initial_index
    tri0 = lattice.triple_of(k0)
    R = Ref
    i, t, jj, tm = R("i"), R("t"), R("jj"), R("tm")
    variables = [
        *_bank_io(p, m, G, G_open),
        _var("C_e", "real", model.C_e.shape, "const", model.C_e, "C_e: y_hat = C_e z"),
        _var("q_values", "real", (K,), "const", qv, "the q lattice q_initial rho^k"),
        _var("penalty", "real", (K,), "const", penalties,
             "the q term of the cost per lattice point: " + _PENALTY_DOC[params.criterion]),
        *([_var("c1", "real", (), "const", params.mu * params.time_period / params.adaptation_period,
                "mu T / h of (2.41)")] if M == 1 else
          [_var("mu", "real", (), "const", params.mu, "mu of (2.41)"),
           _var("T_s", "real", (), "const", params.time_period, "sampling period T (s)"),
           _var("h_step", "real", (), "const", params.adaptation_period, "step h = M T (s)")]),
        # state
        _var("z_start", "real", (nz,), "state", z0, "the step's starting estimate"),
        _var("u_buf", "real", (M, p), "state", np.zeros((M, p)), "the step's u samples"),
        _var("y_buf", "real", (M, m), "state", np.zeros((M, m)), "the step's y samples"),
        _var("v_buf", "int", (M,), "state", np.zeros(M), "1 when the buffered y was finite"),
        _var("bank", "real", (3, nz), "state", np.tile(z0, (3, 1)), "members l, m, r"),
        _var("yhat", "real", (3, m), "state", np.tile(model.C_e @ z0, (3, 1)), "their predicted y"),
        _var("sq", "real", (3,), "state", np.zeros(3), "sum of e_y^T e_y in the step"),
        _var("j", "int", (), "state", 0, "samples into the step"),
        _var("valid", "int", (), "state", 0, "finite cost samples in the step"),
        _var("km", "int", (), "state", k0, "lattice index of q_m"),
        _var("costs", "real", (3,), "state", penalties[list(tri0)], "(J_l, J_m, J_r) of the last step"),
        _var("rejected", "int", (), "state", 0, "non-finite y samples"),
        _var("redos", "int", (), "state", 0, "redone steps"),
        _var("zhat", "real", (nz,), "state", z0, "estimate [x_hat; d_hat] (the main member)"),
        # locals
        _var("ok", "int", (), "local"), _var("acc", "real", (), "local"),
        _var("ee", "real", (), "local"), _var("w", "real", (W,), "local"),
        _var("zr", "real", (nz,), "local"), _var("srun", "real", (), "local"),
        _var("msq", "real", (K,), "local"), _var("mset", "int", (K,), "local"),
        _var("tri", "int", (3,), "local"), _var("cst", "real", (3,), "local"),
        _var("kc", "int", (), "local"), _var("kk", "int", (), "local"),
        _var("best", "int", (), "local"), _var("evals", "int", (), "local"),
        _var("done", "int", (), "local"), _var("sel", "int", (), "local"),
        _var("nb", "real", (3, nz + m), "local"),
        _var("zf", "real", (nz,), "local"), _var("found", "int", (), "local"),
    ]
    ok, acc, ee, w, zr, srun = R("ok"), R("acc"), R("ee"), R("w"), R("zr"), R("srun")
    msq, mset, tri, cst = R("msq"), R("mset"), R("tri"), R("cst")
    kc, kk, best, evals, done, sel = R("kc"), R("kk"), R("best"), R("evals"), R("done"), R("sel")
    nb, zf, found = R("nb"), R("zf"), R("found")
    s_j, s_valid, s_km = R("j"), R("valid"), R("km")
    Gr, Go = R("G"), R("G_open")

    def triple(dst, center):
        return _triple(dst, center, a, b, K)

    def apply(rowbase, use_open, dst_row, dst):
        """dst[dst_row, 0..nz+m-1] = (G_open or G[rowbase + ...]) @ w."""
        body = []
        if use_open:
            body = loop("i", nz + m, let(acc, 0.0),
                        loop("jj", W, let(acc, add(acc, mul(Go[i, jj], w[jj])))),
                        let(dst[dst_row, i], acc))
        else:
            body = loop("i", nz + m, let(acc, 0.0),
                        loop("jj", W, let(acc, add(acc, mul(Gr[add(rowbase, i), jj], w[jj])))),
                        let(dst[dst_row, i], acc))
        return body

    def fill_w(z_src_row, u_src, y_src, y_valid):
        """w = [z; u; y (or 0)]."""
        return [loop("i", nz, let(w[i], z_src_row(i))),
                loop("i", p, let(w[add(nz, i)], u_src(i))),
                when(y_valid, [loop("i", m, let(w[add(nz + p, i)], y_src(i)))],
                     [loop("i", m, let(w[add(nz + p, i)], 0.0))])]

    def run_member(k_expr):
        """DiscreteAPIBank._run_member: re-run the buffered step from z_start -> (srun, zr)."""
        base = mul(k_expr, nz + m)
        return [loop("i", nz, let(zr[i], R("z_start")[i])), let(srun, 0.0),
                loop("tm", M,
                     fill_w(lambda ii: zr[ii], lambda ii: R("u_buf")[tm, ii],
                            lambda ii: R("y_buf")[tm, ii], cmp("!=", R("v_buf")[tm], 0)),
                     when(cmp("!=", R("v_buf")[tm], 0), [apply(base, False, 0, nb)],
                          [apply(None, True, 0, nb)]),
                     loop("i", nz, let(zr[i], nb[0, i])),
                     next_cost_sample(tm))]

    def add_error(y_of):
        """srun += |y - y_hat|^2 of the member just advanced (nb[0])."""
        return [let(ee, 0.0),
                loop("i", m, let(acc, sub(y_of(i), nb[0, add(nz, i)])), let(ee, add(ee, mul(acc, acc)))),
                let(srun, add(srun, ee))]

    def next_cost_sample(tm):
        """The cost sample after advance tm is y(s + tm + 1): buffered, or the current y."""
        end = when(cmp("!=", ok, 0), add_error(lambda ii: R("y")[ii]))
        if M == 1:
            return [end]
        inner = when(cmp("!=", R("v_buf")[add(tm, 1)], 0),
                     add_error(lambda ii: R("y_buf")[add(tm, 1), ii]))
        return [when(cmp("<", add(tm, 1), M), [inner], [end])]

    def cost(sq_expr, pen_expr):
        """``rule.cost(T Σ/h, q, μ) = μ ((T Σ)/h) + penalty``; with ``M = 1`` the bank's fast
        path ``c1 Σ + penalty``, ``c1 = (μ T)/h`` (the same association as the bank)."""
        if M == 1:
            return add(mul(R("c1"), sq_expr), pen_expr)
        return add(mul(R("mu"), div(mul(R("T_s"), sq_expr), R("h_step"))), pen_expr)

    def seed(z_row):
        return [loop("i", nz, let(R("z_start")[i], z_row(i))),
                loop("t", 3, loop("i", nz, let(R("bank")[t, i], z_row(i)))),
                loop("i", m, let(acc, 0.0),
                     loop("jj", nz, let(acc, add(acc, mul(R("C_e")[i, jj], z_row(jj))))),
                     loop("t", 3, let(R("yhat")[t, i], acc))),
                loop("t", 3, let(R("sq")[t], 0.0)), let(s_j, 0), let(s_valid, 0)]

    # the selection rule (select_design_parameter) on the memoised costs
    bank = R("bank")
    search = [
        loop("t", K, let(mset[t], 0)),
        triple(tri, s_km),
        # at a bound two members share an index: the main's values win (order l, r, m)
        [[let(msq[tri[tt]], R("sq")[tt]), let(mset[tri[tt]], 1)] for tt in (0, 2, 1)],
        _selection(s_km, loop("t", 3, let(kk, tri[t]),
                              when(cmp("==", mset[kk], 0), [run_member(kk), let(msq[kk], srun),
                                                            let(mset[kk], 1)]),
                              let(cst[t], cost(msq[kk], R("penalty")[kk]))),
                   a, b, K, budget, evals, sel),
        let(R("redos"), add(R("redos"), sub(evals, 1))),
        loop("t", 3, let(R("costs")[t], cst[t])),
        # the accepted estimate: a member of the step's triple (main, then r, then l), else a re-run
        triple(tri, s_km), let(found, 0),
        [when(both(cmp("==", found, 0), cmp("==", tri[tt], sel)),
              [loop("i", nz, let(zf[i], bank[tt, i])), let(found, 1)]) for tt in (1, 2, 0)],
        when(cmp("==", found, 0), [run_member(sel), loop("i", nz, let(zf[i], zr[i]))]),
        let(s_km, sel),
        seed(lambda ii: zf[ii]),
    ]
    any_valid = [let(found, 0), loop("t", M, when(cmp("!=", R("v_buf")[t], 0), [let(found, 1)]))]
    close = [any_valid,
             when(either(cmp("==", s_valid, 0), cmp("==", found, 0)),
                  [loop("i", nz, let(zf[i], bank[1, i])), seed(lambda ii: zf[ii])],
                  search)]
    body = [
        let(ok, 1), loop("i", m, when(Not(IsFinite(R("y")[i])), [let(ok, 0)])),
        when(cmp("==", ok, 0), [let(R("rejected"), add(R("rejected"), 1))]),
        when(cmp(">", s_j, 0), [
            when(cmp("!=", ok, 0), [
                loop("t", 3, let(ee, 0.0),
                     loop("i", m, let(acc, sub(R("y")[i], R("yhat")[t, i])), let(ee, add(ee, mul(acc, acc)))),
                     let(R("sq")[t], add(R("sq")[t], ee))),
                let(s_valid, add(s_valid, 1))]),
            when(cmp("==", s_j, M), close)]),
        # buffer the sample and advance the triple around k_m by one sample
        loop("i", p, let(R("u_buf")[s_j, i], R("u")[i])),
        when(cmp("!=", ok, 0), [loop("i", m, let(R("y_buf")[s_j, i], R("y")[i])), let(R("v_buf")[s_j], 1)],
             [loop("i", m, let(R("y_buf")[s_j, i], 0.0)), let(R("v_buf")[s_j], 0)]),
        triple(tri, s_km),
        loop("t", 3,
             fill_w(lambda ii: bank[t, ii], lambda ii: R("u")[ii], lambda ii: R("y")[ii],
                    cmp("!=", ok, 0)),
             when(cmp("!=", ok, 0), [apply(mul(tri[t], nz + m), False, t, nb)],
                  [apply(None, True, t, nb)])),
        loop("t", 3, loop("i", nz, let(bank[t, i], nb[t, i])),
             loop("i", m, let(R("yhat")[t, i], nb[t, add(nz, i)]))),
        let(s_j, add(s_j, 1)),
        loop("i", nz, let(R("zhat")[i], bank[1, i])),
    ]
    return Program(
        title=f"discrete Advanced PI-Observer '{name}' (Fig. 2.3, criterion '{params.criterion}'), "
              f"T = {params.time_period:g} s, M = {M}, {K} lattice points",
        description=(f"cost J = mu (T sum e_y^T e_y)/h + {_PENALTY_DOC[params.criterion]} over the M "
                     "samples after the step's "
                     "start; redo loop of Fig. 2.3 (at most %d triple evaluations per step)" % budget,
                     "a sample with a non-finite y is rejected: open-loop ZOH advance, no cost, "
                     "counted in 'rejected'",
                     "after step(u(k), y(k)) the estimate is the main member's: the Drake "
                     "system's estimated_state / estimated_disturbance after its update at t_k"),
        n=n, r=r, nu=p, ny=m, variables=tuple(variables), body=_flat(body), estimate="zhat",
        design_parameter=R("q_values")[R("km")])


#: Largest running-median window the exported predicted-MSE criterion accepts (samples): the
#: sorted copy of the window is a fixed array of this bound at most (no dynamic memory).
MAX_NOISE_WINDOW = 4096


def free_running_observer_program(observer) -> Program:
    r"""The discrete Advanced PI-Observer on a free-running bank: ``criterion="innovation"`` or
    ``"predicted_mse"`` (the arithmetic of
    :class:`~drake_pio.design.advanced_bank.InnovationBank` /
    :class:`~drake_pio.design.advanced_bank.PredictedMSEBank`).

    Every lattice point ``k`` runs as its own (4.10) observer, ``[z_k; ŷ_k](j+1) =
    G_k [z_k; u; y]`` (the open-loop ZOH for a rejected sample), never re-seeded.  Per sample,
    before the advance:

    * ``"innovation"``: ``ē_k = (1 - a) ē_k + Σ_r a (ŷ_k - y)_r²``, ``a = T/h``; ``J_k = μ ē_k +
      w log10(q_k/q_min)``; the selection rule of Fig. 2.3 on ``J`` when the main one is not
      the least of its triple;
    * ``"predicted_mse"``: the online statistics of
      :class:`~drake_pio.design.predicted_mse.PredictedMSECriterion` (the running median of
      ``Δs²`` over ``W`` samples as a sorted copy of the window, updated by one replace per
      sample), ``J_k = s_k² σ̂² + b_k² Â²``, the first argmin once ``σ̂`` is known (member 0
      until then).

    The estimate is the selected member's after the advance.
    """
    model, params, lattice = observer.model, observer.parameters, observer.lattice
    name, criterion = observer.get_name(), params.criterion
    n, r, p, m = model.n, model.r, model.p, model.m
    nz, K = n + r, len(lattice)
    W = nz + p + m
    G, G_open = _bank_tables(observer)
    qv = lattice.values
    a_dn, b_up = lattice.steps_down, lattice.steps_up
    budget = K if params.max_evaluations is None else int(params.max_evaluations)
    z0 = default_estimate(observer)
    R = Ref
    i, jj, kk = R("i"), R("jj"), R("kk")
    Z, Yh, out, y, u = R("Z"), R("Yh"), R("out"), R("y"), R("u")
    ok, acc, t1, km = R("ok"), R("acc"), R("t1"), R("km")
    variables = [
        *_bank_io(p, m, G, G_open),
        _var("q_values", "real", (K,), "const", qv, "the q lattice q_initial rho^k"),
        _var("Z", "real", (K, nz), "state", np.tile(z0, (K, 1)), "every lattice point's estimate"),
        _var("Yh", "real", (K, m), "state", np.tile(model.C_e @ z0, (K, 1)), "their predicted y"),
        _var("started", "int", (), "state", 0, "1 once a sample was processed"),
        _var("km", "int", (), "state", 0 if criterion == "predicted_mse" else lattice.initial_index,
             "lattice index of the selected member"),
        _var("rejected", "int", (), "state", 0, "non-finite y samples"),
        _var("zhat", "real", (nz,), "state", z0, "estimate [x_hat; d_hat] (the selected member)"),
        _var("out", "real", (K, nz + m), "local"), _var("ok", "int", (), "local"),
        _var("acc", "real", (), "local"), _var("t1", "real", (), "local"),
        _var("e", "real", (), "local"),
    ]
    body = [let(ok, 1), loop("i", m, when(Not(IsFinite(y[i])), [let(ok, 0)])),
            when(cmp("==", ok, 0), [let(R("rejected"), add(R("rejected"), 1))])]
    if criterion == "innovation":
        select, extra_vars, doc = _innovation_rule(observer, K, m, a_dn, b_up, budget)
    else:
        select, extra_vars, doc = _predicted_mse_rule(observer, K, n, m)
    variables += extra_vars
    body += select
    # advance every member (4.10): out = G_z z + G_uy [u; y], or the open loop
    row = lambda ii: add(mul(kk, nz + m), ii)     # noqa: E731
    body += [
        loop("kk", K, loop("i", nz + m,
             when(cmp("!=", ok, 0), [
                 let(acc, 0.0), loop("jj", nz, let(acc, add(acc, mul(R("G")[row(i), jj], Z[kk, jj])))),
                 let(t1, 0.0), loop("jj", p, let(t1, add(t1, mul(R("G")[row(i), add(nz, jj)], u[jj])))),
                 loop("jj", m, let(t1, add(t1, mul(R("G")[row(i), add(nz + p, jj)], y[jj])))),
                 let(out[kk, i], add(acc, t1))],
                 [let(acc, 0.0), loop("jj", nz, let(acc, add(acc, mul(R("G_open")[i, jj], Z[kk, jj])))),
                  loop("jj", p, let(acc, add(acc, mul(R("G_open")[i, add(nz, jj)], u[jj])))),
                  let(out[kk, i], acc)]))),
        loop("kk", K, loop("i", nz, let(Z[kk, i], out[kk, i])),
             loop("i", m, let(Yh[kk, i], out[kk, add(nz, i)]))),
        let(R("started"), 1),
        loop("i", nz, let(R("zhat")[i], Z[km, i])),
    ]
    return Program(
        title=f"discrete Advanced PI-Observer '{name}' (criterion '{criterion}', free-running "
              f"bank), T = {params.time_period:g} s, {K} lattice points",
        description=(doc, "a sample with a non-finite y is rejected: open-loop ZOH advance of every "
                          "member, no cost, counted in 'rejected'",
                     "after step(u(k), y(k)) the estimate is the selected member's: the Drake "
                     "system's estimated_state / estimated_disturbance after its update at t_k"),
        n=n, r=r, nu=p, ny=m, variables=tuple(variables), body=_flat(body), estimate="zhat",
        design_parameter=R("q_values")[km])


def _innovation_rule(observer, K, m, a_dn, b_up, budget):
    """InnovationBank.step before the advance: the means, the costs, the selection rule."""
    params, bank = observer.parameters, observer.bank
    a = params.time_period / params.adaptation_period
    R = Ref
    i, t, kk, km, y, Yh = R("i"), R("t"), R("kk"), R("km"), R("y"), R("Yh")
    ew, J, tri, cst, acc, e = R("ew"), R("J"), R("tri"), R("cst"), R("acc"), R("e")
    evals, sel = R("evals"), R("sel")
    variables = [
        _var("penalty", "real", (K,), "const", bank.penalties, "w log10(q / q_min) per lattice point"),
        _var("mu", "real", (), "const", params.mu, "mu of the cost"),
        _var("a_ew", "real", (), "const", a, "a = T / h of the innovations' mean"),
        _var("b_ew", "real", (), "const", 1.0 - a, "1 - a"),
        _var("ew", "real", (K,), "state", np.zeros(K), "the means of the squared innovations"),
        _var("costs", "real", (3,), "state", bank.penalties[list(observer.lattice.triple_of(
            observer.lattice.initial_index))], "(J_l, J_m, J_r) of the main triple"),
        _var("redos", "int", (), "state", 0, "triples evaluated beyond the first"),
        _var("J", "real", (K,), "local"), _var("tri", "int", (3,), "local"),
        _var("cst", "real", (3,), "local"), _var("kc", "int", (), "local"),
        _var("best", "int", (), "local"), _var("evals", "int", (), "local"),
        _var("done", "int", (), "local"), _var("sel", "int", (), "local"),
    ]
    look = loop("t", 3, let(cst[t], J[tri[t]]))
    body = [when(both(cmp("!=", R("ok"), 0), cmp("!=", R("started"), 0)), [
        loop("kk", K, let(acc, 0.0),
             loop("i", m, let(e, sub(Yh[kk, i], y[i])), let(acc, add(acc, mul(mul(e, e), R("a_ew"))))),
             let(ew[kk], add(mul(ew[kk], R("b_ew")), acc)),
             let(J[kk], add(mul(R("mu"), ew[kk]), R("penalty")[kk]))),
        _triple(tri, km, a_dn, b_up, K),
        when(Not(both(cmp("<=", J[tri[1]], J[tri[0]]), cmp("<=", J[tri[1]], J[tri[2]]))), [
            _selection(km, look, a_dn, b_up, K, budget, evals, sel),
            let(R("redos"), add(R("redos"), sub(evals, 1))), let(km, sel),
            _triple(tri, km, a_dn, b_up, K)]),
        loop("t", 3, let(R("costs")[t], J[tri[t]]))])]
    doc = ("criterion 'innovation': e_k = (1 - a) e_k + a |y_hat_k - y|^2, J_k = mu e_k + "
           "w log10(q_k / q_min), the selection rule of Fig. 2.3 on J")
    return body, variables, doc


def _predicted_mse_rule(observer, K, n, m):
    """PredictedMSEBank.step before the advance: PredictedMSECriterion.feed and the argmin."""
    crit = observer.bank.criterion
    d = crit.design
    Wn = int(crit.noise_window)
    if Wn > MAX_NOISE_WINDOW:
        raise ValueError(f"{observer.get_name()}: export supports a noise_window of at most "
                         f"{MAX_NOISE_WINDOW} samples (a fixed buffer), got {Wn}")
    from ..design.predicted_mse import CHI2_1_MEDIAN
    s2 = d.noise_gains ** 2
    b2 = d.tracking_losses ** 2
    R = Ref
    i, kk, km, y, Yh, Z = R("i"), R("kk"), R("km"), R("y"), R("Yh"), R("Z")
    ring, srt, seen, pos = R("ring"), R("srt"), R("seen"), R("ring_pos")
    last, mean, sig, pw = R("last"), R("mean"), R("sigma"), R("power")
    sp, dref, v, old, ps, go = R("sp"), R("dref"), R("v"), R("old"), R("ps"), R("go")
    costs, best, acc = R("costs"), R("best"), R("acc")
    h = Wn // 2
    variables = [
        _var("proj", "real", (m,), "const", d.projection, "w = C_h / C_h^T C_h"),
        _var("s2", "real", (K,), "const", s2, "s_j^2: noise gains squared"),
        _var("b2", "real", (K,), "const", b2, "b_j^2: tracking losses squared"),
        _var("a_pw", "real", (), "const", d.period / crit.power_time_constant, "a = T / tau"),
        _var("sigma_scale", "real", (), "const", CHI2_1_MEDIAN * d.difference_gain,
             "0.4549 kappa (median of chi2_1 times the difference gain)"),
        _var("s_ref2", "real", (), "const", float(d.noise_gains[d.power_member]) ** 2,
             "s_ref^2 of the power member"),
        _var("power_transfer", "real", (), "const", d.power_transfer, "|T_ref(i w_p)|^2"),
        _var("ring", "real", (Wn,), "state", np.zeros(Wn), "the last W squared differences (ring)"),
        _var("srt", "real", (Wn,), "state", np.zeros(Wn), "the same values, sorted"),
        _var("seen", "int", (), "state", 0, "finite samples fed, saturated at W + 1"),
        _var("ring_pos", "int", (), "state", 0, "(seen - 1) mod W: the ring slot written next"),
        _var("last", "real", (), "state", 0.0, "the last projected innovation"),
        _var("mean", "real", (), "state", 0.0, "EWMA of d_ref^2"),
        _var("sigma", "real", (), "state", 0.0, "sigma_hat"),
        _var("power", "real", (), "state", 0.0, "A_hat^2"),
        _var("costs", "real", (K,), "state", np.zeros(K), "J_j, 0 until sigma_hat is known"),
        _var("sp", "real", (), "local"), _var("dref", "real", (), "local"),
        _var("v", "real", (), "local"), _var("old", "real", (), "local"),
        _var("ps", "int", (), "local"), _var("go", "int", (), "local"),
        _var("best", "int", (), "local"),
    ]
    median = (srt[h] if Wn % 2 else div(add(srt[h - 1], srt[h]), 2.0))
    # replace `old` by `v` in the sorted copy: find old, then slide v to its place
    replace = [
        let(ps, 0), repeat_while(cmp("!=", srt[ps], old), let(ps, add(ps, 1))),
        let(go, 1),
        when(cmp(">", v, old),
             [repeat_while(cmp("!=", go, 0),
                           when(cmp("<", add(ps, 1), Wn),
                                [when(cmp("<", srt[add(ps, 1)], v),
                                      [let(srt[ps], srt[add(ps, 1)]), let(ps, add(ps, 1))],
                                      [let(go, 0)])], [let(go, 0)]))],
             [repeat_while(cmp("!=", go, 0),
                           when(cmp(">", ps, 0),
                                [when(cmp(">", srt[sub(ps, 1)], v),
                                      [let(srt[ps], srt[sub(ps, 1)]), let(ps, sub(ps, 1))],
                                      [let(go, 0)])], [let(go, 0)]))]),
        let(srt[ps], v)]
    nm, pm = int(d.noise_member), int(d.power_member)
    feed = [
        let(sp, 0.0), loop("i", m, let(sp, add(sp, mul(R("proj")[i], sub(y[i], Yh[nm, i]))))),
        let(dref, Z[pm, n]),
        when(both(IsFinite(sp), IsFinite(dref)), [
            when(cmp(">", seen, 0), [
                let(v, call("pow2", sub(sp, last))), let(old, ring[pos]), let(ring[pos], v),
                replace,
                let(pos, add(pos, 1)), when(cmp("==", pos, Wn), [let(pos, 0)]),
                when(cmp(">=", seen, Wn), [let(sig, call("sqrt", div(median, R("sigma_scale"))))])]),
            let(last, sp),
            let(mean, add(mean, mul(R("a_pw"), sub(call("pow2", dref), mean)))),
            when(cmp(">=", seen, Wn), [
                let(acc, sub(mean, mul(R("s_ref2"), call("pow2", sig)))),
                when(cmp(">", acc, 0.0), [let(pw, div(acc, R("power_transfer")))],
                     [let(pw, div(0.0, R("power_transfer")))])]),
            when(cmp("<=", seen, Wn), [let(seen, add(seen, 1))]),
            when(cmp(">", seen, Wn), [
                loop("kk", K, let(costs[kk], add(mul(R("s2")[kk], call("pow2", sig)),
                                                  mul(R("b2")[kk], pw)))),
                let(best, 0),
                loop("kk", K, when(cmp("<", costs[kk], costs[best]), [let(best, kk)])),
                let(km, best)])])]
    body = [when(cmp("!=", R("ok"), 0), feed)]
    doc = (f"criterion 'predicted_mse': sigma_hat^2 = median(ds^2, last {Wn} samples) / (0.4549 "
           "kappa), A_hat^2 from the EWMA of d_ref^2, J_j = s_j^2 sigma_hat^2 + b_j^2 A_hat^2, "
           "the first argmin once sigma_hat is known (member 0 until then)")
    return body, variables, doc


def default_estimate(observer) -> np.ndarray:
    """``[x_hat; d_hat]`` of a default context, read from the public output ports."""
    ctx = observer.CreateDefaultContext()
    return np.concatenate([observer.get_estimated_state_output_port().Eval(ctx),
                           observer.get_estimated_disturbance_output_port().Eval(ctx)])


# --------------------------------------------------------------------------- virtual sensor
def virtual_sensor_program(sensor) -> Program:
    r"""The virtual position sensor of §4.2 (observer (4.10) on (4.8)–(4.9), reset rules of §4.2.2).

    The arithmetic of :meth:`~drake_pio.systems.hydraulic.VirtualPositionSensor.step`, with
    ``u = [Q_A, Q_B, u_v]`` (the flows into the chambers, m³/s, and the valve command, whose
    sign the rules read) and ``y = [p_A, p_B]`` (Pa):

    .. math::  z^+ = A_d z + B_d Q + L_d\,(c\,p/k) \text{ (finite sample)},\quad
               z^+ = \Phi z + \Gamma Q \text{ (rejected pressures)},\quad z^+ = z \text{ (non-finite } Q, u_v),

    then rule 2 on ``(z_0(k), u_v)``, ``z_0(k+1) = z_0(k) + T z^+_1``, rule 1 on ``p`` (after
    ``persistence_samples`` samples in a row), the optional clamp, rule 3 on
    ``(z_0(k+1), p)``.  Each matrix-vector product is summed on its own and the three added
    in the order of the Python step, so that the rules' comparisons see the same numbers.
    The estimate is ``[v̂ (m/s), p̂_A (Pa), p̂_B (Pa), f̂_d (N)]`` (the ``estimated_state`` and
    ``estimated_disturbance`` ports); the virtual position is the further output
    ``position`` (the ``estimated_position`` port), ``rejected_samples`` the counter.
    """
    obs, rules = sensor.observer, sensor.rules
    d = obs.discrete
    Phi, Gam = (np.asarray(m, dtype=float) for m in obs.prediction)
    par = obs.parameters
    k_unit, c_gain, T = float(par.pressure_unit), float(par.sensor_gain), float(sensor.period)
    nz, nq, ny = d.A_d.shape[0], d.B_d.shape[1], d.L_d.shape[1]
    if (nz, nq, ny) != (4, 2, 2):
        raise ValueError(f"{sensor.get_name()}: the virtual sensor's observer must have 4 states, "
                         f"2 flows and 2 pressures, got {nz}, {nq}, {ny}")
    ctx = sensor.CreateDefaultContext()
    pos0 = float(sensor.get_estimated_position_output_port().Eval(ctx)[0])
    z0 = sensor.observer_state(ctx)
    high = rules.high_pressure_fraction * rules.supply_pressure
    low = rules.low_pressure_factor * rules.tank_pressure
    R = Ref
    z, zn, u, y, ym = R("z"), R("zn"), R("u"), R("y"), R("ym")
    pos, posn, acc, t1, t2 = R("pos"), R("posn"), R("acc"), R("t1"), R("t2")
    p_ok, qu_ok, flags, streak = R("p_ok"), R("qu_ok"), R("flags"), R("streak")
    far_n, near_n, i = R("far_n"), R("near_n"), R("i")
    variables = [
        _var("u", "real", (nq + 1,), "input"), _var("y", "real", (ny,), "input"),
        _var("A_d", "real", d.A_d.shape, "const", d.A_d, "A_d of (4.10) (observer units: m/s, bar, N)"),
        _var("B_d", "real", d.B_d.shape, "const", d.B_d, "B_d of (4.10): flows Q (m^3/s)"),
        _var("L_d", "real", d.L_d.shape, "const", d.L_d, "L_d of (4.10): pressures (bar)"),
        _var("Phi", "real", Phi.shape, "const", Phi, "Phi: ZOH of the extended model (rejected pressures)"),
        _var("Gam", "real", Gam.shape, "const", Gam, "Gamma: ZOH input matrix of the flows"),
        _var("c_coef", "real", (), "const", c_gain, "c_coef of (4.8)"),
        _var("k_b2p", "real", (), "const", k_unit, "k_b2p of (4.9), Pa/bar"),
        _var("T_s", "real", (), "const", T, "sampling period T (s)"),
        _var("q_design", "real", (), "const", float(obs.design.q), "design parameter q"),
        _var("p_high", "real", (), "const", high, "rules 1, 3: 0.7 p_0 (Pa)"),
        _var("p_low", "real", (), "const", low, "rule 1: 1.5 p_T (Pa)"),
        _var("x_far", "real", (), "const", rules.far_position, "rule 1: far attachment point (m)"),
        _var("x_near", "real", (), "const", rules.near_position, "rule 1: near attachment point (m)"),
        _var("n_persist", "real", (), "const", float(rules.persistence_samples),
             "rule 1: samples in a row (1: the printed rule)"),
        _var("v_far", "real", (), "const", rules.velocity_far_threshold, "rule 2: far threshold (m)"),
        _var("v_near", "real", (), "const", rules.velocity_near_threshold, "rule 2: near threshold (m)"),
        _var("f_reset", "real", (), "const", rules.force_value, "rule 3: force value (N)"),
        _var("f_far", "real", (), "const", rules.force_far_threshold, "rule 3: far threshold (m)"),
        _var("f_near", "real", (), "const", rules.force_near_threshold, "rule 3: near threshold (m)"),
        _var("pos", "real", (), "state", pos0, "virtual position z_0 (m)"),
        _var("z", "real", (nz,), "state", z0, "observer state [v (m/s), p_A (bar), p_B (bar), f (N)]"),
        _var("flags", "real", (3,), "state", np.zeros(3), "rules fired at the last sample"),
        _var("rejected", "real", (), "state", 0.0, "rejected samples"),
        _var("streak", "real", (2,), "state", np.zeros(2), "samples in a row of rule 1 far / near"),
        _var("est", "real", (nz,), "state",
             np.array([z0[0], z0[1] * k_unit, z0[2] * k_unit, z0[3]]),
             "estimate [v (m/s), p_A (Pa), p_B (Pa), f (N)]"),
        _var("zn", "real", (nz,), "local"), _var("ym", "real", (ny,), "local"),
        _var("acc", "real", (), "local"), _var("t1", "real", (), "local"), _var("t2", "real", (), "local"),
        _var("posn", "real", (), "local"), _var("far_n", "real", (), "local"),
        _var("near_n", "real", (), "local"), _var("p_ok", "int", (), "local"),
        _var("qu_ok", "int", (), "local"),
    ]

    def matvec(M, x, cols, dst):
        return [let(dst, 0.0), _matvec_acc(dst, R(M), x, i, cols, "j")]

    Q = u                       # u[0], u[1]: the flows; u[2]: the command
    cmd = u[nq]

    def all_finite(flag, x, count):
        return [let(flag, 1), loop("i", count, when(Not(IsFinite(x[i])), [let(flag, 0)]))]

    on = rules.enabled
    body = [
        all_finite(p_ok, y, ny), all_finite(qu_ok, u, nq + 1),
        when(both(cmp("!=", p_ok, 0), cmp("!=", qu_ok, 0)), [
            loop("i", ny, let(ym[i], div(mul(R("c_coef"), y[i]), R("k_b2p")))),
            loop("i", nz, matvec("A_d", z, nz, acc), matvec("B_d", Q, nq, t1),
                 matvec("L_d", ym, ny, t2), let(zn[i], add(add(acc, t1), t2)))],
             [when(cmp("!=", qu_ok, 0),
                   [loop("i", nz, matvec("Phi", z, nz, acc), matvec("Gam", Q, nq, t1),
                         let(zn[i], add(acc, t1)))],
                   [loop("i", nz, let(zn[i], z[i]))])]),
        loop("t", 3, let(flags[R("t")], 0.0)),
    ]
    if on:       # rule 2 on the previous position and the command
        body.append(when(both(cmp("!=", qu_ok, 0),
                              either(both(cmp(">=", pos, R("v_far")), cmp(">=", cmd, 0.0)),
                                     both(cmp("<=", pos, R("v_near")), cmp("<=", cmd, 0.0)))),
                         [let(zn[0], 0.0), let(flags[1], 1.0)]))
    body += [let(posn, add(pos, mul(R("T_s"), zn[0]))), let(far_n, 0.0), let(near_n, 0.0)]
    if on:       # rule 1 on the pressures (the far condition is tested first)
        far_c = both(cmp(">=", y[0], R("p_high")), cmp("<=", y[1], R("p_low")))
        near_c = both(cmp(">=", y[1], R("p_high")), cmp("<=", y[0], R("p_low")))
        body.append(when(cmp("!=", p_ok, 0), [
            when(far_c, [let(far_n, add(streak[0], 1.0))],
                 [when(near_c, [let(near_n, add(streak[1], 1.0))])]),
            when(cmp(">=", far_n, R("n_persist")), [let(posn, R("x_far")), let(flags[0], 1.0)]),
            when(cmp(">=", near_n, R("n_persist")), [let(posn, R("x_near")), let(flags[0], 1.0)])]))
    if rules.clamp_position:
        body += [when(cmp("<", posn, R("x_near")), [let(posn, R("x_near"))]),
                 when(cmp(">", posn, R("x_far")), [let(posn, R("x_far"))])]
    if on:       # rule 3 on the new position and (finite) pressures
        body.append(when(either(either(cmp(">=", posn, R("f_far")), cmp("<=", posn, R("f_near"))),
                                both(cmp("!=", p_ok, 0), either(cmp(">=", y[0], R("p_high")),
                                                                cmp(">=", y[1], R("p_high"))))),
                         [let(zn[3], R("f_reset")), let(flags[2], 1.0)]))
    body += [
        when(either(cmp("==", p_ok, 0), cmp("==", qu_ok, 0)),
             [let(R("rejected"), add(R("rejected"), 1.0))]),
        let(streak[0], far_n), let(streak[1], near_n), let(pos, posn),
        loop("i", nz, let(z[i], zn[i])),
        let(R("est")[0], z[0]), let(R("est")[1], mul(z[1], R("k_b2p"))),
        let(R("est")[2], mul(z[2], R("k_b2p"))), let(R("est")[3], z[3]),
    ]
    name = sensor.get_name()
    return Program(
        title=f"virtual position sensor '{name}' (thesis 4.2: PI-Observer (4.10) on (4.8), "
              f"reset rules of 4.2.2), T = {T:g} s",
        description=("inputs: u = [Q_A, Q_B (m^3/s, into the chambers), u_v (valve command)], "
                     "y = [p_A, p_B] (Pa)",
                     "a sample with a non-finite pressure is rejected (prediction Phi z + Gamma Q, "
                     "no pressure rule); with non-finite flows or command the estimate is held",
                     "after step(u(k), y(k)) the estimate [v (m/s), p_A (Pa), p_B (Pa), f (N)] is "
                     "the Drake system's estimated_state / estimated_disturbance after its update at "
                     "t_k, position its estimated_position"),
        n=3, r=1, nu=nq + 1, ny=ny, variables=tuple(variables), body=_flat(body), estimate="est",
        design_parameter=R("q_design"),
        outputs=(("position", pos, "virtual position z_0 (m): the estimated_position port"),
                 ("rejected_samples", R("rejected"), "samples rejected so far")))
