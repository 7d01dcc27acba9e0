r"""Per-sample arithmetic of the discrete Advanced PI-Observer, in numpy — thesis §2.4, (4.10).

Two banks, chosen by the criterion (:func:`make_bank`, docs/decisions/advanced-observer.md):

* :class:`DiscreteAPIBank` — the thesis's rule (``criterion="thesis"`` or ``"log"``): a triple
  of re-seeded members; a step of ``M`` samples is redone from its starting estimate for every
  newly needed q.
* :class:`InnovationBank` — this library's ``criterion="innovation"``: every lattice point
  runs on as its own discrete PI-Observer (never re-seeded), and the rule compares the
  exponentially weighted means of their own innovations.

Each lattice point ``k`` has the ZOH observer (4.10)
``z(j+1) = A_d,k z(j) + B_d u(j) + L_d,k y(j)``; the stacked step matrix
``G_k = [[A_d,k, B_d, L_d,k]; C_e [A_d,k, B_d, L_d,k]]`` also yields the predicted output.
A bank works in place on one flat state vector (the Drake system's discrete state), whose
slices are named by the bank's ``layout`` (a frozen ``NamedTuple``).  Every entry stays
finite, so Drake's finiteness monitor applies to it.

A non-finite measurement sample is rejected in both banks: its correction is skipped (the
member is advanced with the open-loop ZOH ``z(j+1) = Φ z(j) + Γ u(j)``), it adds nothing to
the costs, and it is counted.

Counters kept in the state (the same meaning in the continuous realisation):
``switches`` — adaptations at which the accepted ``q_m`` differs from the previous one;
``redos`` — triples evaluated beyond the first, summed over the steps (0 in the continuous
realisation, which cannot redo a step).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .advanced import APIParameters, QLattice, select_design_parameter
from .discrete import DiscreteObserver, zoh
from .extended import ExtendedModel

_INF = math.inf


class BankLayout(NamedTuple):
    """Slices of the flat state of a :class:`DiscreteAPIBank`, in this order.

    ``z_start`` (n_z: the step's starting estimate), ``u_buf`` (M p) and ``y_buf`` (M m: the
    step's inputs), ``bank`` (3 n_z: members l, m, r), ``yhat`` (3 m: their predicted
    outputs), ``sq`` (3: Σ e^T e in the step), ``j`` (samples into the step), ``valid``
    (finite cost samples in the step), ``k`` (main lattice index), ``costs`` (3: J of the
    last adaptation), ``rejected`` (non-finite y samples), ``redos``, ``switches`` (see the
    module), ``v_buf`` (M: 1 when the buffered y was finite), ``members`` (K n_z) and
    ``predictions`` (K m): every lattice point's own free-running estimate and predicted
    output, kept only for ``reseed="own"`` (empty otherwise); ``size`` the total.
    ``z_start, u_buf, y_buf`` are adjacent (for M = 1 the operand ``[z; u; y]`` of one
    matmul), and so are ``bank, yhat`` (its result).
    """

    z_start: slice
    u_buf: slice
    y_buf: slice
    bank: slice
    yhat: slice
    sq: slice
    j: slice
    valid: slice
    k: slice
    costs: slice
    rejected: slice
    redos: slice
    switches: slice
    v_buf: slice
    members: slice
    predictions: slice
    size: int


class InnovationLayout(NamedTuple):
    """Slices of the flat state of an :class:`InnovationBank`, in this order.

    ``bank`` (3 n_z) and ``yhat`` (3 m): copies of the current triple (the outputs),
    ``j`` (1 once a sample was processed), ``k``, ``costs``, ``rejected``, ``redos``,
    ``switches`` as in :class:`BankLayout`; ``members`` (K n_z: every lattice point's
    estimate), ``predictions`` (K m: their predicted outputs), ``innovation_means`` (K: the
    exponentially weighted means ``ē_i``); ``size`` the total.
    """

    bank: slice
    yhat: slice
    j: slice
    k: slice
    costs: slice
    rejected: slice
    redos: slice
    switches: slice
    members: slice
    predictions: slice
    innovation_means: slice
    size: int


class PredictedMSELayout(NamedTuple):
    """Slices of the flat state of a :class:`PredictedMSEBank`, in this order.

    ``bank``, ``yhat``, ``j``, ``k``, ``rejected``, ``redos`` (always 0), ``switches``,
    ``members``, ``predictions`` as in :class:`InnovationLayout`; ``costs`` (K: the predicted
    errors ``J_j`` of every member, 0 until ``σ̂`` is known), ``criterion`` (``W + 5``: the
    online statistics of :class:`~drake_pio.design.predicted_mse.PredictedMSECriterion`);
    ``size`` the total.
    """

    bank: slice
    yhat: slice
    j: slice
    k: slice
    costs: slice
    rejected: slice
    redos: slice
    switches: slice
    members: slice
    predictions: slice
    criterion: slice
    size: int


def consecutive_layout(layout: type, sizes: dict[str, int]):
    """``layout`` (a NamedTuple of slices and ``size``) with consecutive slices of ``sizes``."""
    out, i = {}, 0
    for name in layout._fields[:-1]:
        out[name] = slice(i, i + sizes[name])
        i += sizes[name]
    return layout(**out, size=i)


def _rows_of(triple: tuple) -> "slice | np.ndarray":
    """The rows of a triple ``(k_l, k, k_r)`` of the members' array: a slice when they are
    evenly spaced (a view, no copy), else the index array (a clamped triple repeats a row)."""
    kl, k, kr = triple
    if k - kl == kr - k > 0:
        return slice(kl, kr + 1, k - kl)
    return np.array(triple)


class _Bank:
    """What both banks share: the step matrices per lattice point, the penalties, the state."""

    def __init__(self, model: ExtendedModel, observers: list[DiscreteObserver], lattice: QLattice,
                 params: APIParameters):
        if len(observers) != len(lattice):
            raise ValueError(f"{type(self).__name__}: one observer per lattice point expected "
                             f"({len(lattice)}), got {len(observers)}")
        self.model, self.lattice, self.params = model, lattice, params
        nz, p, m = model.A_e.shape[0], model.p, model.m
        self.nz, self.p, self.m, self.M = nz, p, m, params.samples_per_step
        K = nz + p + m
        self.G = np.empty((len(lattice), nz + m, K))
        for k, obs in enumerate(observers):
            top = np.hstack([obs.A_d, obs.B_d, obs.L_d])
            self.G[k, :nz] = top
            self.G[k, nz:] = model.C_e @ top
        Phi, Gam = zoh(model.A_e, model.B_e, params.time_period)
        top = np.hstack([Phi, Gam, np.zeros((nz, m))])
        self.G_open = np.vstack([top, model.C_e @ top])
        self.rule = params.rule
        #: ``penalty(q_k)`` of every lattice point (the cost of a member with zero error).
        self.penalties = np.asarray(self.rule.penalty(lattice.values), dtype=float)
        self.layout = self._layout()

    @property
    def size(self) -> int:
        return self.layout.size

    def costs(self, s: np.ndarray) -> np.ndarray:
        """The ``costs`` output of the state ``s``: ``(J_l, J_m, J_r)`` of the last adaptation."""
        return s[self.layout.costs]

    @property
    def main_estimate(self) -> slice:
        """Slice of the main member's estimate ``z_m = [x_hat; d_hat]``."""
        b = self.layout.bank.start + self.nz
        return slice(b, b + self.nz)

    @property
    def main_output(self) -> slice:
        """Slice of the main member's predicted output ``C_e z_m``."""
        b = self.layout.yhat.start + self.m
        return slice(b, b + self.m)

    def initial_state(self, z0=None) -> np.ndarray:
        """State with every member at ``z0`` (default 0), the main index at ``q_initial``."""
        s, L = np.zeros(self.size), self.layout
        z0 = np.zeros(self.nz) if z0 is None else np.asarray(z0, dtype=float)
        self.seed(s, z0)
        self._initial_selection(s)
        return s

    def _initial_selection(self, s: np.ndarray) -> None:
        """Main index at ``q_initial``; costs the q terms of its triple."""
        k = self.lattice.initial_index
        s[self.layout.k] = k
        s[self.layout.costs] = self.penalties[list(self.lattice.triple_of(k))]

    def _free_matrices(self):
        """``(G_z, G_uy)``: every lattice point's step split into its ``z`` and ``[u; y]`` columns."""
        if not hasattr(self, "_Gz"):
            nz, K = self.nz, len(self.lattice)
            self._Gz = np.ascontiguousarray(self.G[:, :, :nz])
            self._Guy = np.ascontiguousarray(self.G[:, :, nz:]).reshape(
                K * (nz + self.m), self.p + self.m)
        return self._Gz, self._Guy

    def _free_advance(self):
        """The advance of every lattice point's member ``Z`` (K, n_z) and its prediction ``Yh``
        (K, m) in place by one sample (4.10), as a closure ``advance(Z, Yh, u, y, ok)`` over
        the step matrices: one batched matmul; open loop when ``y`` was rejected (``ok``
        false)."""
        Gz, Guy = self._free_matrices()
        K, nz, m = len(self.lattice), self.nz, self.m
        open_loop, matmul, concatenate = self._open_loop, np.matmul, np.concatenate

        def advance(Z, Yh, u, y, ok):
            if ok:
                out = matmul(Gz, Z[:, :, None])[:, :, 0]
                out += (Guy @ concatenate((u, y))).reshape(K, nz + m)
            else:
                out = open_loop(Z, u)
            Z[:] = out[:, :nz]
            Yh[:] = out[:, nz:]

        return advance

    def _open_loop(self, Z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Rows ``[z(j+1); C_e z(j+1)]`` of the open-loop ZOH prediction of every row of ``Z``."""
        nz, p = self.nz, self.p
        w = np.zeros((Z.shape[0], nz + p + self.m))
        w[:, :nz] = Z
        w[:, nz:nz + p] = u
        return w @ self.G_open.T


class DiscreteAPIBank(_Bank):
    r"""The thesis's rule (§2.4.2, Fig. 2.3) on a triple of re-seeded discrete members.

    A step of the selection rule is ``M`` samples: it starts from the accepted estimate
    ``z(s)``, and its cost sums ``e_y(j)^T e_y(j)`` over the samples ``s+1 … s+M`` (those that
    depend on q); a redo re-runs the ``M`` buffered samples from ``z(s)`` for every new lattice
    point.  The three members of a triple advance with one matmul.  A step whose samples were
    all rejected does not adapt.

    ``M = 1`` with finite samples (the common case) takes a fast path with the same
    arithmetic: one matmul ``G2_k [z_start; u; y]`` per sample and the three costs in Python
    floats (measured 8.6× faster than the general path; docs/decisions/advanced-observer.md).
    The state slices are :attr:`layout` (:class:`BankLayout`).
    """

    def __init__(self, model, observers, lattice, params):
        self._own = params.reseed == "own"
        super().__init__(model, observers, lattice, params)
        if self.rule.free_running:
            raise ValueError(f"DiscreteAPIBank: criterion {params.criterion!r} runs free "
                             f"members; use InnovationBank (make_bank chooses)")
        nz, m, K = self.nz, self.m, self.G.shape[2]
        self._triples: dict[tuple, np.ndarray] = {}
        # M = 1: per lattice point the flat step matrix whose rows are
        # [z_l; z_m; z_r; yhat_l; yhat_m; yhat_r], and the penalties of its triple.
        self._tri = [lattice.triple_of(k) for k in range(len(lattice))]
        self._G2 = [np.ascontiguousarray(np.vstack([self.G[list(t), :nz].reshape(3 * nz, K),
                                                    self.G[list(t), nz:].reshape(3 * m, K)]))
                    for t in self._tri]
        self._pen3 = [tuple(float(v) for v in self.penalties[list(t)]) for t in self._tri]
        p = params
        self._c1 = p.mu * p.time_period / p.adaptation_period      # μ T / h
        step = self._fast_step() if self.M == 1 else self._step
        self.step = self._with_own_members(step) if self._own else step

    def initial_state(self, z0=None) -> np.ndarray:
        """As :meth:`_Bank.initial_state`; with ``reseed="own"`` every lattice point's own member at ``z0`` too."""
        s = super().initial_state(z0)
        if self._own:
            z = s[self.layout.z_start]
            s[self.layout.members].reshape(-1, self.nz)[:] = z
            s[self.layout.predictions].reshape(-1, self.m)[:] = self.model.C_e @ z
        return s

    def _with_own_members(self, step):
        """``reseed="own"``: the rule's step, then every lattice point's own member advances."""
        L, nz, m, K = self.layout, self.nz, self.m, len(self.lattice)
        advance = self._free_advance()

        def own_step(s, u, y):
            step(s, u, y)
            advance(s[L.members].reshape(K, nz), s[L.predictions].reshape(K, m), u, y,
                    math.isfinite(y.sum()))

        return own_step

    def _accepted(self, s: np.ndarray, k_old: int, k_new: int, z: np.ndarray) -> np.ndarray:
        """The estimate the bank restarts from after a step that moved ``q_m`` from ``k_old`` to ``k_new``.

        ``reseed="accepted"`` (Fig. 2.3 as written): ``z``, the accepted member's.  ``"own"``:
        after a move down by more than one triple step, the new lattice point's own
        free-running estimate — a low-q member that inherits the estimate of a high-q phase
        keeps it almost for ever (its ``d̂`` pole is slow), whereas its own estimate is the
        fixed-q observer's at that q (docs/decisions/advanced-observer.md).
        """
        if self._own and k_new < self._tri[k_old][0]:
            return s[self.layout.members][k_new * self.nz:(k_new + 1) * self.nz].copy()
        return z

    def _layout(self) -> BankLayout:
        nz, p, m, M = self.nz, self.p, self.m, self.M
        return consecutive_layout(BankLayout, dict(
            z_start=nz, u_buf=M * p, y_buf=M * m, bank=3 * nz, yhat=3 * m, sq=3, j=1, valid=1,
            k=1, costs=3, rejected=1, redos=1, switches=1, v_buf=M,
            members=len(self.lattice) * nz if self._own else 0,
            predictions=len(self.lattice) * m if self._own else 0))

    def seed(self, s: np.ndarray, z: np.ndarray) -> None:
        """Re-seed the bank of ``s`` from ``z``: every member, the predicted outputs, the sums."""
        L = self.layout
        s[L.z_start] = z
        s[L.bank].reshape(3, self.nz)[:] = z
        s[L.yhat].reshape(3, self.m)[:] = self.model.C_e @ z
        s[L.sq] = 0.0
        s[L.j] = 0.0
        s[L.valid] = 0.0

    def stacked(self, tri: tuple) -> np.ndarray:
        """Cached ``(3, n_z+m, n_z+p+m)`` step matrices of a triple."""
        G = self._triples.get(tri)
        if G is None:
            G = self._triples[tri] = np.ascontiguousarray(self.G[list(tri)])
        return G

    def step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Process the sample ``(u(k), y(k))`` in place: close the step if due, then advance.

        ``u`` must be finite (the caller checks); ``y`` may hold non-finite entries.  (For
        ``M = 1`` the instance binds the fast path over this general one.)
        """
        self._step(s, u, y)

    # -- M = 1 fast path ---------------------------------------------------------------------
    def _fast_step(self):
        """The ``M = 1`` step as a closure over the state indices (no attribute look-ups)."""
        L, nz, m = self.layout, self.nz, self.m
        jx, vx, kx = L.j.start, L.v_buf.start, L.k.start
        zs0, zs1, yb0, yb1 = L.z_start.start, L.z_start.stop, L.y_buf.start, L.y_buf.stop
        b0, yh0, yh1 = L.bank.start, L.yhat.start, L.yhat.stop
        main0, main1 = b0 + nz, b0 + 2 * nz
        c0, c01, c02 = range(L.costs.start, L.costs.stop)      # the three costs (J_l, J_m, J_r)
        G2, pen3, c1, general, redo = self._G2, self._pen3, self._c1, self._step, self._redo1
        dot, isfinite = np.dot, math.isfinite
        rm = range(m)

        def step(s, u, y):
            if s[jx] > 0.0:
                if s[vx] == 0.0:             # the step's advance had no measurement
                    return general(s, u, y)
                k = int(s[kx])
                yh = s[yh0:yh1].tolist()
                yl = y.tolist()
                sq = [0.0, 0.0, 0.0]
                for i in range(3):
                    acc = 0.0
                    for r in rm:
                        e = yh[i * m + r] - yl[r]
                        acc += e * e
                    sq[i] = acc
                pl, pm, pr = pen3[k]
                jl, jm, jr = c1 * sq[0] + pl, c1 * sq[1] + pm, c1 * sq[2] + pr
                # A non-finite y makes every cost NaN or inf (the predictions are finite):
                # this comparison is the finiteness test of the sample, at no extra cost.
                if not jm < _INF:
                    return general(s, u, y)
                if jm <= jl and jm <= jr:
                    s[zs0:zs1] = s[main0:main1]
                    # three scalar writes: 0.18 µs against 0.36 µs for s[costs] = (jl, jm, jr)
                    s[c0] = jl
                    s[c01] = jm
                    s[c02] = jr
                else:
                    k = redo(s, k, y, sq)
            else:
                if not isfinite(sum(y.tolist())):    # NaN and inf propagate through a sum
                    return general(s, u, y)
                k = int(s[kx])
            s[zs1:yb0] = u
            s[yb0:yb1] = y
            dot(G2[k], s[zs0:yb1], out=s[b0:yh1])
            s[vx] = 1.0
            s[jx] = 1.0

        return step

    def _redo1(self, s, k, y, sq) -> int:
        """``M = 1`` redo: one matmul ``G_k [z_start; u; y]`` per newly needed lattice point."""
        nz, L = self.nz, self.layout
        b0 = L.bank.start
        tri = self._tri[k]
        w = s[L.z_start.start:L.y_buf.stop]          # the step's start and its inputs
        finals = {tri[j]: s[b0 + j * nz:b0 + (j + 1) * nz] for j in (0, 2, 1)}
        known = {tri[j]: float(sq[j]) for j in (0, 2, 1)}
        G, c1, pen = self.G, self._c1, self.penalties

        def cost_of(kk):
            if kk not in known:
                r = G[kk] @ w
                e = y - r[nz:]
                known[kk], finals[kk] = float(e @ e), r[:nz]
            return c1 * known[kk] + pen[kk]

        sel = select_design_parameter(k, cost_of, self.lattice.triple_of, len(self.lattice),
                                      max_evaluations=self.params.max_evaluations)
        s[L.z_start] = self._accepted(s, k, sel.index, finals[sel.index]) if self._own \
            else finals[sel.index]
        s[L.costs] = sel.costs
        s[L.redos] += sel.evaluations - 1
        if sel.index != k:
            s[L.switches] += 1.0
        s[L.k] = sel.index
        return sel.index

    # -- general path ------------------------------------------------------------------------
    def _step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        L, nz, m, p = self.layout, self.nz, self.m, self.p
        ok = bool(np.isfinite(y).all())
        if not ok:
            s[L.rejected] += 1.0
        j = int(s[L.j][0])
        if j > 0:
            if ok:
                e = y - s[L.yhat].reshape(3, m)
                s[L.sq] += np.einsum("ij,ij->i", e, e)
                s[L.valid] += 1.0
            if j == self.M:
                self._close_step(s, y, ok)
                j = 0
        # advance every member by one sample with (u, y)
        s[L.u_buf][j * p:(j + 1) * p] = u
        s[L.y_buf][j * m:(j + 1) * m] = y if ok else 0.0
        s[L.v_buf][j] = 1.0 if ok else 0.0
        bank = s[L.bank].reshape(3, nz)
        if ok:
            G = self.stacked(self.lattice.triple_of(int(s[L.k][0])))
            w = np.empty((3, nz + p + m))
            w[:, :nz] = bank
            w[:, nz:nz + p] = u
            w[:, nz + p:] = y
            out = np.matmul(G, w[:, :, None])[:, :, 0]
        else:
            out = self._open_loop(bank, u)
        bank[:] = out[:, :nz]
        s[L.yhat].reshape(3, m)[:] = out[:, nz:]
        s[L.j] = j + 1

    def _run_member(self, s: np.ndarray, k: int, y_end: np.ndarray, ok_end: bool):
        """Re-run the buffered step from ``z_start`` for lattice point ``k``: (Σ e^T e, z_end)."""
        L, nz, p, m, M = self.layout, self.nz, self.p, self.m, self.M
        G = self.G[k]
        z = s[L.z_start].copy()
        ub, yb, vb = s[L.u_buf], s[L.y_buf], s[L.v_buf]
        sq = 0.0
        w = np.empty(nz + p + m)
        for j in range(M):
            w[:nz] = z
            w[nz:nz + p] = ub[j * p:(j + 1) * p]
            if vb[j]:
                w[nz + p:] = yb[j * m:(j + 1) * m]
                out = G @ w
            else:
                w[nz + p:] = 0.0
                out = self.G_open @ w
            z = out[:nz]
            # the cost sample after this advance is y(s + j + 1)
            if j + 1 < M:
                if vb[j + 1]:
                    e = yb[(j + 1) * m:(j + 2) * m] - out[nz:]
                    sq += float(e @ e)
            elif ok_end:
                e = y_end - out[nz:]
                sq += float(e @ e)
        return sq, z

    def _close_step(self, s: np.ndarray, y_end: np.ndarray, ok_end: bool) -> None:
        L, nz = self.layout, self.nz
        k = int(s[L.k][0])
        tri = self.lattice.triple_of(k)
        bank = s[L.bank].reshape(3, nz)
        if s[L.valid][0] == 0 or not s[L.v_buf].any():
            # no finite cost sample, or no corrected advance (the members then ran the same
            # open-loop prediction): no evidence about q, no adaptation
            self.seed(s, bank[1].copy())
            return
        sq = s[L.sq]
        # at a bound two members share an index (and a gain): the main's values win
        finals = {tri[i]: bank[i].copy() for i in (0, 2, 1)}
        known = {tri[i]: float(sq[i]) for i in (0, 2, 1)}
        T, h, mu, rule = (self.params.time_period, self.params.adaptation_period,
                          self.params.mu, self.rule)
        q = self.lattice.values

        def cost_of(kk):
            if kk not in known:
                known[kk], finals[kk] = self._run_member(s, kk, y_end, ok_end)
            return rule.cost(T * known[kk] / h, q[kk], mu)

        sel = select_design_parameter(k, cost_of, self.lattice.triple_of, len(self.lattice),
                                      max_evaluations=self.params.max_evaluations)
        s[L.redos] += sel.evaluations - 1
        if sel.index != k:
            s[L.switches] += 1.0
        s[L.k] = sel.index
        s[L.costs] = sel.costs
        self.seed(s, self._accepted(s, k, sel.index, finals[sel.index]))


class InnovationBank(_Bank):
    r"""``criterion="innovation"``: every lattice point a free-running discrete PI-Observer.

    .. math::  \bar e_i(k) = (1 - a)\,\bar e_i(k-1) + a\, e_{y,i}(k)^T e_{y,i}(k),\quad a = T/h,
               \qquad J_i = \mu\,\bar e_i + w\log_{10}(q_i/q_{\min}).

    The selection rule is the thesis's, applied to these costs at every sample: from q_m, move
    to the best of the triple until the main one is the smallest; "redoing the step" with a
    new q_m is exact and free, because the member at that q has already run the step (on its
    own history rather than from the accepted estimate).  Why not re-seeded members: with
    re-seeding, the members are compared over one step from the same start, and a high-q
    member always fits the output best within the step (it is the closest to deadbeat)
    whatever its disturbance estimate; over steps of a few samples the redo scheme then
    switches chaotically between the ends of the range (measured by
    ``examples/criterion_study.py``).  All members advance with one batched matmul.  The
    state slices are :attr:`layout` (:class:`InnovationLayout`).
    """

    def __init__(self, model, observers, lattice, params):
        super().__init__(model, observers, lattice, params)
        if not self.rule.free_running:
            raise ValueError(f"InnovationBank: criterion {params.criterion!r} re-seeds its "
                             f"members; use DiscreteAPIBank (make_bank chooses)")
        if params.criterion == "predicted_mse":
            raise ValueError("InnovationBank: criterion 'predicted_mse' selects by predicted "
                             "error; use PredictedMSEBank (make_bank chooses)")
        nz, p, m, K = self.nz, self.p, self.m, len(lattice)
        self._ewma = params.time_period / params.adaptation_period
        self._ewma_ones = np.full(m, self._ewma)
        self.step = self._step_function()

    def _layout(self) -> InnovationLayout:
        nz, m, K = self.nz, self.m, len(self.lattice)
        return consecutive_layout(InnovationLayout, dict(
            bank=3 * nz, yhat=3 * m, j=1, k=1, costs=3, rejected=1, redos=1, switches=1,
            members=K * nz, predictions=K * m, innovation_means=K))

    def seed(self, s: np.ndarray, z: np.ndarray) -> None:
        """Every member (of the triple and of the lattice) at ``z``, the means at 0."""
        L = self.layout
        y = self.model.C_e @ z
        s[L.bank].reshape(3, self.nz)[:] = z
        s[L.yhat].reshape(3, self.m)[:] = y
        s[L.members].reshape(-1, self.nz)[:] = z
        s[L.predictions].reshape(-1, self.m)[:] = y
        s[L.innovation_means] = 0.0
        s[L.j] = 0.0

    def step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Process the sample ``(u(k), y(k))`` in place (``u`` finite; ``y`` may not be).

        (The instance binds :meth:`_step_function`'s closure over this method.)
        """
        self._step_function()(s, u, y)

    def _step_function(self):
        """The step as a closure over the state's indices and the step matrices: the
        arithmetic of the class's equations, one batched matmul for the members, and the
        triple's costs and rows read without fancy indexing (docs/decisions/benchmarks.md)."""
        L, nz, m, K = self.layout, self.nz, self.m, len(self.lattice)
        mem0, mem1 = L.members.start, L.members.stop
        pr0, pr1 = L.predictions.start, L.predictions.stop
        ew0, ew1 = L.innovation_means.start, L.innovation_means.stop
        kx, jx, rx, rdx, swx = L.k.start, L.j.start, L.rejected.start, L.redos.start, \
            L.switches.start
        c0, c1, c2 = range(L.costs.start, L.costs.stop)
        b0, b1, yh0, yh1 = L.bank.start, L.bank.stop, L.yhat.start, L.yhat.stop
        triples = [self.lattice.triple_of(k) for k in range(K)]
        rows = [_rows_of(t) for t in triples]
        keep, ones_a, mu, pen = 1.0 - self._ewma, self._ewma_ones, self.params.mu, self.penalties
        advance, isfinite = self._free_advance(), math.isfinite
        triple_of, max_evaluations = self.lattice.triple_of, self.params.max_evaluations

        def step(s, u, y):
            Z = s[mem0:mem1].reshape(K, nz)
            Yh = s[pr0:pr1].reshape(K, m)
            k = int(s[kx])
            ok = isfinite(sum(y.tolist()))          # NaN and inf propagate through a sum
            if not ok:
                s[rx] += 1.0
            elif s[jx] > 0.0:
                e = Yh - y
                ew = s[ew0:ew1]
                ew *= keep
                ew += (e * e) @ ones_a
                J = (mu * ew + pen).tolist()
                tl, _, tr = triples[k]
                if not (J[k] <= J[tl] and J[k] <= J[tr]):
                    sel = select_design_parameter(k, J.__getitem__, triple_of, K,
                                                  max_evaluations=max_evaluations)
                    s[rdx] += sel.evaluations - 1
                    if sel.index != k:
                        s[swx] += 1.0
                    k = sel.index
                    s[kx] = k
                    tl, _, tr = triples[k]
                s[c0] = J[tl]
                s[c1] = J[k]
                s[c2] = J[tr]
            advance(Z, Yh, u, y, ok)
            r = rows[k]
            s[b0:b1] = Z[r].reshape(-1)
            s[yh0:yh1] = Yh[r].reshape(-1)
            s[jx] = 1.0

        return step


class PredictedMSEBank(_Bank):
    r"""``criterion="predicted_mse"``: every lattice point free-running, the member of least predicted error selected.

    Per sample ``k`` (docs/decisions/predicted_mse.md): the innovations
    ``e_j = y(k) − C_e ẑ_j(k)`` and estimates ``d̂_j(k)`` feed the criterion
    (:meth:`~drake_pio.design.predicted_mse.PredictedMSECriterion.feed`: the noise member's
    projected innovation and the power member's ``d̂``); the member ``j(k)`` of least
    ``J_j = (s_j σ̂)² + b_j² Â²`` (the lowest q until the noise window is full) is selected;
    then every member advances with one batched matmul (4.10) and the outputs are member
    ``j(k)``'s ``ẑ_j(k+1)``.  The criterion's online statistics are the state slice
    ``criterion``, so a copy of the state reproduces a run.  The state slices are
    :attr:`layout` (:class:`PredictedMSELayout`).

    Parameters
    ----------
    model, observers, lattice, params
        As the other banks (``params.criterion == "predicted_mse"``).
    gains : sequence of (n_z, m) arrays
        The continuous gains ``L_j`` of the lattice points (for ``F_j = A_e − L_j C_e``).
    """

    def __init__(self, model, observers, lattice, params, gains):
        from .predicted_mse import PredictedMSECriterion, predicted_mse_design
        if params.criterion != "predicted_mse":
            raise ValueError(f"PredictedMSEBank: criterion must be 'predicted_mse', got "
                             f"{params.criterion!r} (make_bank chooses the bank)")
        q = lattice.values
        Lc = np.asarray(gains, dtype=float)
        c = np.ones(model.m) if params.noise_gains is None else np.asarray(params.noise_gains)
        if c.size != model.m:
            raise ValueError(f"PredictedMSEBank: noise_gains (C_h) must have one entry per "
                             f"measurement ({model.m}), got {c.size}")
        design = predicted_mse_design(
            q, np.array([model.A_e - L @ model.C_e for L in Lc]), Lc, model.C_e,
            params.time_period, disturbance_index=model.n, noise_gains=c,
            bandwidth=params.bandwidth,
            noise_member_q=q[-1] if params.noise_member_q is None else params.noise_member_q,
            power_member_q=params.power_member_q)
        self.criterion = PredictedMSECriterion(design, noise_window=params.noise_window,
                                               power_time_constant=params.power_time_constant)
        super().__init__(model, observers, lattice, params)
        self.step = self._step_function()

    def _layout(self) -> PredictedMSELayout:
        nz, m, K = self.nz, self.m, len(self.lattice)
        return consecutive_layout(PredictedMSELayout, dict(
            bank=3 * nz, yhat=3 * m, j=1, k=1, costs=K, rejected=1, redos=1, switches=1,
            members=K * nz, predictions=K * m, criterion=self.criterion.state_size))

    def seed(self, s: np.ndarray, z: np.ndarray) -> None:
        """Every member at ``z``, the criterion's statistics at their start."""
        L = self.layout
        y = self.model.C_e @ z
        s[L.bank].reshape(3, self.nz)[:] = z
        s[L.yhat].reshape(3, self.m)[:] = y
        s[L.members].reshape(-1, self.nz)[:] = z
        s[L.predictions].reshape(-1, self.m)[:] = y
        s[L.criterion] = self.criterion.initial_state()
        s[L.costs] = 0.0

    def _initial_selection(self, s: np.ndarray) -> None:
        """Selected at the start: the lowest q (the fail-safe until ``σ̂`` is known)."""
        s[self.layout.k] = 0.0
        s[self.layout.costs] = 0.0

    def costs(self, s: np.ndarray) -> np.ndarray:
        """The ``costs`` output: ``J_j`` of every member, inf while ``σ̂`` is unknown."""
        if not self.criterion.known_of(s[self.layout.criterion]):
            return np.full(len(self.lattice), np.inf)
        return s[self.layout.costs]

    def step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Process the sample ``(u(k), y(k))`` in place (``u`` finite; ``y`` may not be).

        (The instance binds :meth:`_step_function`'s closure over this method.)
        """
        self._step_function()(s, u, y)

    def _step_function(self):
        """The step as a closure over the state's indices (as :class:`InnovationBank`'s)."""
        L, nz, m, K = self.layout, self.nz, self.m, len(self.lattice)
        crit = self.criterion
        d = crit.design
        mem0, mem1 = L.members.start, L.members.stop
        pr0, pr1 = L.predictions.start, L.predictions.stop
        st0, st1 = L.criterion.start, L.criterion.stop
        co0, co1 = L.costs.start, L.costs.stop
        kx, jx, rx, swx = L.k.start, L.j.start, L.rejected.start, L.switches.start
        b0, b1, yh0, yh1 = L.bank.start, L.bank.stop, L.yhat.start, L.yhat.stop
        rows = [_rows_of(self.lattice.triple_of(k)) for k in range(K)]
        feed, known_of, predicted_errors_of = crit.feed, crit.known_of, crit.predicted_errors_of
        projection, noise_member, power_row = d.projection, d.noise_member, d.power_member
        dx = self.model.n
        advance, isfinite = self._free_advance(), math.isfinite

        def step(s, u, y):
            Z = s[mem0:mem1].reshape(K, nz)
            Yh = s[pr0:pr1].reshape(K, m)
            ok = isfinite(sum(y.tolist()))          # NaN and inf propagate through a sum
            if ok:
                st = s[st0:st1]
                feed(st, float(projection @ (y - Yh[noise_member])), float(Z[power_row, dx]))
                if known_of(st):
                    J = predicted_errors_of(st)
                    s[co0:co1] = J
                    j = int(J.argmin())
                    if j != int(s[kx]):
                        s[swx] += 1.0
                        s[kx] = j
            else:
                s[rx] += 1.0
            advance(Z, Yh, u, y, ok)
            r = rows[int(s[kx])]
            s[b0:b1] = Z[r].reshape(-1)
            s[yh0:yh1] = Yh[r].reshape(-1)
            s[jx] = 1.0

        return step


def make_bank(model: ExtendedModel, observers: list[DiscreteObserver], lattice: QLattice,
              params: APIParameters, gains=None) -> _Bank:
    """The bank of ``params.criterion``: :class:`PredictedMSEBank` for ``"predicted_mse"``
    (it needs the continuous ``gains`` ``L_j`` of the lattice points), :class:`InnovationBank`
    for another free-running criterion (``Criterion.free_running``), else :class:`DiscreteAPIBank`."""
    if params.criterion == "predicted_mse":
        if gains is None:
            raise ValueError("make_bank: criterion 'predicted_mse' needs the continuous gains "
                             "L_j of the lattice points (gains=...)")
        return PredictedMSEBank(model, observers, lattice, params, gains)
    cls = InnovationBank if params.rule.free_running else DiscreteAPIBank
    return cls(model, observers, lattice, params)
