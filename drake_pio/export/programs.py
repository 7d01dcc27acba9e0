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
from .ir import (IsFinite, Not, Program, Ref, Variable, _flat, add, both, cmp, div, either, let,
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


def advanced_observer_program(observer) -> Program:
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
    z0 = default_estimate(observer)
    k0 = lattice.initial_index
    tri0 = lattice.triple_of(k0)
    R = Ref
    i, t, jj, tm = R("i"), R("t"), R("jj"), R("tm")
    variables = [
        _var("u", "real", (p,), "input"), _var("y", "real", (m,), "input"),
        _var("G", "real", G.shape, "const", G, "rows k*(NZ+NY) ...: [A_d,k B_d,k L_d,k; C_e(...)] "
             "of lattice point k (4.10)"),
        _var("G_open", "real", G_open.shape, "const", G_open, "open-loop ZOH [Phi Gamma 0; C_e(...)] "
             "for a rejected sample"),
        _var("C_e", "real", model.C_e.shape, "const", model.C_e, "C_e: y_hat = C_e z"),
        _var("q_values", "real", (K,), "const", qv, "the q lattice q_initial rho^k"),
        _var("mu", "real", (), "const", params.mu, "mu of (2.41)"),
        _var("T_s", "real", (), "const", params.time_period, "sampling period T (s)"),
        _var("h_step", "real", (), "const", params.adaptation_period, "step h = M T (s)"),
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
        _var("costs", "real", (3,), "state", qv[list(tri0)], "(J_l, J_m, J_r) of the last step"),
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
        """dst = (max(c - a, 0), c, min(c + b, K - 1)) — QLattice.triple_of."""
        return [when(cmp(">", sub(center, a), 0), [let(dst[0], sub(center, a))], [let(dst[0], 0)]),
                let(dst[1], center),
                when(cmp("<", add(center, b), K - 1), [let(dst[2], add(center, b))],
                     [let(dst[2], K - 1)])]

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

    def cost(sq_expr, q_expr):
        return add(div(mul(R("mu"), mul(R("T_s"), sq_expr)), R("h_step")), q_expr)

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
        let(kc, s_km), let(evals, 0), let(done, 0),
        repeat_while(cmp("==", done, 0),
                     triple(tri, kc),
                     loop("t", 3, let(kk, tri[t]),
                          when(cmp("==", mset[kk], 0), [run_member(kk), let(msq[kk], srun),
                                                        let(mset[kk], 1)]),
                          let(cst[t], cost(msq[kk], R("q_values")[kk]))),
                     let(evals, add(evals, 1)),
                     # best = first argmin; the main one wins ties
                     let(best, 0),
                     when(cmp("<", cst[1], cst[best]), [let(best, 1)]),
                     when(cmp("<", cst[2], cst[best]), [let(best, 2)]),
                     when(cmp("<=", cst[1], cst[best]), [let(best, 1)]),
                     when(either(cmp("==", best, 1), cmp("==", tri[best], kc)),
                          [let(sel, kc), let(done, 1)],
                          [when(cmp(">=", evals, budget), [let(sel, tri[best]), let(done, 1)],
                                [let(kc, tri[best])])])),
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
        title=f"discrete Advanced PI-Observer '{name}' (Fig. 2.3, criterion (2.41)), "
              f"T = {params.time_period:g} s, M = {M}, {K} lattice points",
        description=("cost J = mu (T sum e_y^T e_y)/h + q over the M samples after the step's "
                     "start; redo loop of Fig. 2.3 (at most %d triple evaluations per step)" % budget,
                     "a sample with a non-finite y is rejected: open-loop ZOH advance, no cost, "
                     "counted in 'rejected'",
                     "after step(u(k), y(k)) the estimate is the main member's: the Drake "
                     "system's estimated_state / estimated_disturbance after its update at t_k"),
        n=n, r=r, nu=p, ny=m, variables=tuple(variables), body=_flat(body), estimate="zhat",
        design_parameter=R("q_values")[R("km")])


def default_estimate(observer) -> np.ndarray:
    """``[x_hat; d_hat]`` of a default context, read from the public output ports."""
    ctx = observer.CreateDefaultContext()
    return np.concatenate([observer.get_estimated_state_output_port().Eval(ctx),
                           observer.get_estimated_disturbance_output_port().Eval(ctx)])
