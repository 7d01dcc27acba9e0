r"""Design math of the Advanced PI-Observer (API-Observer) — thesis §2.4, (2.41)–(2.42), Fig. 2.3.

Pure numpy (no pydrake): the cost, the triple of design parameters, the q lattice they move
on, the selection rule, the parameter checks, and the per-sample arithmetic of the discrete
bank.  The Drake systems in :mod:`drake_pio.systems.api_observer` only call these.

Cost (2.41), for one observer of the bank over the last step of length ``h``:

.. math::  J(q) = \mu\,\frac{1}{h}\int_{t-h}^{t} e_y^T e_y\,d\tau + q,\qquad e_y = y - \hat y.

``criterion="thesis"`` is this literal cost.  ``criterion="log"`` (this library's option,
SPEC §2) replaces the additive ``q`` by a penalty on its logarithm,

.. math::  J_{\log}(q) = \mu\,\frac{1}{h}\int_{t-h}^{t} e_y^T e_y\,d\tau
           + w \log_{10}(q / q_{\min}),

with ``w`` (``log_weight``) the price of one decade of q in units of the normalised error.
With ``μ = 1/σ²`` (σ the measurement noise level, or the tolerated error when there is no
noise) one decade of q is bought when it lowers the mean squared output error by ``w σ²``:
the comparison is scale-free, whereas the literal ``+ q`` compares a squared output error
with a number up to 1e30.

``criterion="innovation"`` (the second option, discrete realisation only) keeps the log-q
cost but changes what is compared: the members are **not** re-seeded after each step.  Every
lattice point runs on as its own discrete PI-Observer (a bank of ``len(lattice)`` observers
advanced by one batched matmul), and its error term is the exponentially weighted mean of its
own one-step output errors (innovations) with time constant ``h``,

.. math::  \bar e_i(k) = (1 - a)\,\bar e_i(k-1) + a\, e_{y,i}(k)^T e_{y,i}(k),\quad a = T/h,
           \qquad J_i = \mu\,\bar e_i + w\log_{10}(q_i/q_{\min}).

The selection rule is the thesis's, applied to these costs: from q_m, move to the best of the
triple until the main one is the smallest; "redoing the step" with a new q_m is exact and
free, because the member at that q has already run the step (on its own history rather than
from the accepted estimate).  Why: with re-seeding, the members are compared over one step
from the same start, and a high-q member always fits the output best within the step (it is
the closest to deadbeat) whatever its disturbance estimate; over steps of a few samples the
redo scheme then switches chaotically between the ends of the range, and a triple of
free-running members seeded from each other inherits their histories and cannot show a
difference either (both measured in :func:`drake_pio.bench_api.criterion_comparison`).

The triple (Fig. 2.3): ``q_l = α q_m``, ``q_m``, ``q_r = β q_m`` with ``0 < α < 1 < β``,
clamped to ``q_range``.

The q lattice (the grid of cached gains).  Every q the triple can reach lies on the
geometric lattice anchored at ``q_initial``,

.. math::  q_k = q_\text{initial}\,\rho^{k},\qquad \alpha = \rho^{-a},\ \beta = \rho^{b},

where ``a, b ≥ 1`` are the smallest integers with ``ln(1/α) / ln β = a / b`` (found exactly
when α and β are commensurate, e.g. ``α = 1/β`` gives ``a = b = 1``).  The lattice holds the
points inside ``q_range``; clamping the triple to ``q_range`` means clamping the lattice
index, so a bound of ``q_range`` that is not a lattice point is replaced by the last lattice
point inside it (``q_range = (1, 1e30)`` with ``q_initial`` a power of ten and ``β = 10``
gives exactly 1 … 1e30, 31 points).  When α and β are not commensurate (no ``a, b ≤ 12``
match to 1e-9), ``ρ = min(1/α, β)^(1/8)`` and α, β are snapped to the nearest powers of ρ;
:attr:`QLattice.alpha` and :attr:`QLattice.beta` give the values actually used.

The selection rule (§2.4.2): evaluate the step for the triple; if ``J_m`` is the smallest,
accept; otherwise set ``q_m = argmin J``, rebuild the triple around it and redo the step from
the same starting estimate, until the main one is the smallest or the next move would leave
``q_range`` (:func:`select_design_parameter`).  All members of every redo start from the same
estimate and see the same inputs, so ``J`` is a fixed function of q during one search and each
move lowers it strictly: the search ends after at most ``len(lattice)`` evaluations and never
cycles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable

import numpy as np

from .._validation import as_real, reject_unknown
from .discrete import DiscreteObserver, zoh
from .extended import ExtendedModel
from .riccati import Q_MAX, Q_MIN

CRITERIA = ("thesis", "log", "innovation")
"""The cost criteria: the literal (2.41), and this library's log-q penalty (with re-seeded
or with free-running members)."""

#: A q lattice may hold at most this many points (one verified Riccati solve each).
MAX_LATTICE_POINTS = 400
_MAX_RATIO_INTEGER = 12
_INF = math.inf
_FINE_STEPS = 8


# ---------------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class APIParameters:
    """Checked parameters of an API-Observer (see :func:`validate_api_parameters`).

    Attributes
    ----------
    q_initial : float
        Initial design parameter of the main observer, in ``q_range``.
    alpha, beta : float
        Triple factors, ``0 < α < 1 < β`` (as given; the lattice may snap them).
    mu : float
        Normalisation of the output error in (2.41), > 0, in 1/(unit of y)².
    q_range : (float, float)
        Bounds of q, ``1 ≤ q_min ≤ q_max ≤ 1e30``.
    time_period : float
        0 for the continuous realisation, else the sampling period ``T_dis`` (s).
    adaptation_period : float
        The step ``h`` (s) over which the costs are compared.  Discrete: an integer multiple
        ``M`` of ``time_period``.
    samples_per_step : int
        ``M`` (discrete); 0 for the continuous realisation.
    criterion : str
        ``"thesis"`` or ``"log"``.
    log_weight : float
        ``w`` of the log criterion (ignored by ``"thesis"``).
    max_redos : int or None
        Redos allowed per step: None = until the main one is the smallest (the thesis);
        0 = accept the best of the triple and move one triple step (no redo).
    """

    q_initial: float
    alpha: float
    beta: float
    mu: float
    q_range: tuple
    time_period: float
    adaptation_period: float
    samples_per_step: int
    criterion: str
    log_weight: float
    max_redos: int | None = None

    @property
    def max_evaluations(self) -> int | None:
        """Budget of :func:`select_design_parameter`: ``max_redos + 1`` (None: unbounded)."""
        return None if self.max_redos is None else self.max_redos + 1

    @property
    def is_discrete(self) -> bool:
        return self.time_period > 0


def validate_api_parameters(*, q_initial=1.0, alpha=0.1, beta=10.0, mu, time_period=0.0,
                            adaptation_period=None, q_range=(Q_MIN, Q_MAX), criterion="thesis",
                            log_weight=1.0, max_redos=None, **kwargs) -> APIParameters:
    """Check every API-Observer parameter before any work; raise naming the parameter and its range.

    Raises
    ------
    TypeError
        A non-number, an unknown keyword, or ``q_range`` not a pair.
    ValueError
        ``α ∉ (0, 1)``, ``β ≤ 1``, ``μ ≤ 0``, ``q_range`` outside ``[1, 1e30]`` or not ordered,
        ``q_initial`` outside ``q_range``, a period ≤ 0 (``time_period < 0``), an adaptation
        period that is not a multiple of the sampling period, an unknown criterion, or
        ``log_weight ≤ 0``, ``max_redos`` not None or a non-negative integer (or not 0 in the
        continuous realisation, which cannot redo a step).
    """
    reject_unknown("AdvancedPIObserver", kwargs)
    alpha = as_real("alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True)
    beta = as_real("beta", beta, low=1.0, low_open=True)
    mu = as_real("mu", mu, low=0.0, low_open=True)
    if isinstance(q_range, (str, bytes)) or not hasattr(q_range, "__len__") or len(q_range) != 2:
        raise TypeError(f"q_range must be a pair (q_min, q_max), got {q_range!r}")
    lo = as_real("q_range[0]", q_range[0], low=Q_MIN, high=Q_MAX)
    hi = as_real("q_range[1]", q_range[1], low=Q_MIN, high=Q_MAX)
    if lo > hi:
        raise ValueError(f"q_range must be ordered (q_min <= q_max), got ({lo:g}, {hi:g})")
    q0 = as_real("q_initial", q_initial, low=lo, high=hi)
    T = as_real("time_period", time_period, low=0.0)
    if adaptation_period is None:
        if T == 0.0:
            raise ValueError("adaptation_period must be given (> 0 s) for the continuous "
                             "realisation (time_period = 0)")
        adaptation_period = T
    h = as_real("adaptation_period", adaptation_period, low=0.0, low_open=True)
    M = 0
    if T > 0:
        ratio = h / T
        M = int(round(ratio))
        if M < 1 or abs(ratio - M) > 1e-9 * max(1.0, ratio):
            raise ValueError(f"adaptation_period must be an integer multiple of time_period "
                             f"({T:g} s), got {h:g} s ({ratio:.6g} samples)")
        h = M * T
    if not isinstance(criterion, str) or criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    if criterion == "innovation" and T == 0.0:
        raise ValueError("criterion 'innovation' (a free-running bank of every lattice point) is "
                         "available in the discrete realisation only: give time_period > 0")
    w = as_real("log_weight", log_weight, low=0.0, low_open=True)
    if max_redos is not None:
        if isinstance(max_redos, bool) or not isinstance(max_redos, (int, np.integer)) \
                or max_redos < 0:
            raise ValueError(f"max_redos must be None or an integer >= 0, got {max_redos!r}")
        max_redos = int(max_redos)
        if T == 0.0 and max_redos != 0:
            raise ValueError(f"max_redos must be None or 0 in the continuous realisation (it "
                             f"cannot redo a step: q moves one triple step per event), got "
                             f"{max_redos}")
    return APIParameters(q_initial=q0, alpha=alpha, beta=beta, mu=mu, q_range=(lo, hi),
                         time_period=T, adaptation_period=h, samples_per_step=M,
                         criterion=criterion, log_weight=w, max_redos=max_redos)


# ---------------------------------------------------------------------------------------------
# Cost and triple
# ---------------------------------------------------------------------------------------------

def api_cost(error_integral, h, q, mu, *, criterion="thesis", log_weight=1.0, q_min=Q_MIN):
    r"""The API-Observer cost (2.41), vectorised over observers.

    Parameters
    ----------
    error_integral : float or array_like
        ``∫_{t-h}^{t} e_y^T e_y dτ`` of each observer ((unit of y)²·s).  In discrete time the
        sum ``T Σ e_y(k)^T e_y(k)`` over the step's samples.
    h : float
        Step length (s), > 0.
    q : float or array_like
        Design parameter of each observer.
    mu : float
        Normalisation, > 0.
    criterion : {"thesis", "log", "innovation"}
        ``"thesis"``: ``μ/h ∫ e^T e + q``; ``"log"`` and ``"innovation"``:
        ``μ/h ∫ e^T e + w log10(q/q_min)`` (for ``"innovation"`` the caller passes ``h`` times
        the exponentially weighted mean of ``e^T e``).
    log_weight, q_min : float
        ``w`` and the lower bound of q of the log criterion.

    Returns
    -------
    ndarray or float
    """
    E = np.asarray(error_integral, dtype=float)
    q = np.asarray(q, dtype=float)
    if criterion == "thesis":
        J = mu * E / h + q
    elif criterion in ("log", "innovation"):
        J = mu * E / h + log_weight * np.log10(q / q_min)
    else:
        raise ValueError(f"criterion must be one of {CRITERIA}, got {criterion!r}")
    return J if J.ndim else float(J)


def q_triple(q_m, alpha, beta, q_range=(Q_MIN, Q_MAX)) -> tuple[float, float, float]:
    """The triple ``(α q_m, q_m, β q_m)`` of Fig. 2.3, clamped to ``q_range``."""
    lo, hi = q_range
    return (min(max(alpha * q_m, lo), hi), q_m, min(max(beta * q_m, lo), hi))


# ---------------------------------------------------------------------------------------------
# The lattice of reachable q
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class QLattice:
    """The q values the triple can reach: ``q_k = q_initial ρ^k`` inside ``q_range``.

    Attributes
    ----------
    values : ndarray
        Increasing lattice points (the grid of cached gains).
    ratio : float
        ``ρ``.
    steps_down, steps_up : int
        ``a`` and ``b``: ``q_l`` is ``a`` lattice steps below ``q_m``, ``q_r`` is ``b`` above.
    initial_index : int
        Index of ``q_initial``.
    exact : bool
        True when α and β are exactly powers of ρ (no snapping).
    """

    values: np.ndarray
    ratio: float
    steps_down: int
    steps_up: int
    initial_index: int
    exact: bool

    def __len__(self) -> int:
        return int(self.values.size)

    @property
    def alpha(self) -> float:
        """The α actually used, ``ρ^-a``."""
        return float(self.ratio ** -self.steps_down)

    @property
    def beta(self) -> float:
        """The β actually used, ``ρ^b``."""
        return float(self.ratio ** self.steps_up)

    def triple_of(self, k: int) -> tuple[int, int, int]:
        """Lattice indices ``(k_l, k_m, k_r)`` of the triple around ``k``, clamped to the lattice."""
        return (max(k - self.steps_down, 0), k, min(k + self.steps_up, self.values.size - 1))

    def snap(self, q: float) -> int:
        """Index of the lattice point nearest to ``q`` (log scale)."""
        return int(np.argmin(np.abs(np.log(self.values) - math.log(q))))


def _commensurate(alpha: float, beta: float):
    x = math.log(1.0 / alpha) / math.log(beta)
    f = Fraction(x).limit_denominator(_MAX_RATIO_INTEGER)
    if f.numerator >= 1 and f.numerator <= _MAX_RATIO_INTEGER and abs(float(f) - x) <= 1e-9 * x:
        return f.numerator, f.denominator
    return None


def q_lattice(q_initial, alpha, beta, q_range=(Q_MIN, Q_MAX), *,
              max_points: int = MAX_LATTICE_POINTS) -> QLattice:
    """Build the lattice of every q the clamped triple can reach from ``q_initial``.

    Raises
    ------
    ValueError
        Bad α, β, q_range or q_initial (see :func:`validate_api_parameters`), or a lattice of
        more than ``max_points`` points (α, β too close to 1 for the range).
    """
    p = validate_api_parameters(q_initial=q_initial, alpha=alpha, beta=beta, mu=1.0,
                                time_period=1.0, q_range=q_range)
    lo, hi = p.q_range
    ab = _commensurate(p.alpha, p.beta)
    if ab is not None:
        a, b = ab
        rho = p.beta ** (1.0 / b) if b > 1 else p.beta
        exact = True
    else:
        rho = min(1.0 / p.alpha, p.beta) ** (1.0 / _FINE_STEPS)
        a = max(1, int(round(math.log(1.0 / p.alpha) / math.log(rho))))
        b = max(1, int(round(math.log(p.beta) / math.log(rho))))
        exact = False
    lr, q0 = math.log(rho), p.q_initial
    tol = 1e-9
    k_min = math.ceil(math.log(lo / q0) / lr - tol)
    k_max = math.floor(math.log(hi / q0) / lr + tol)
    count = k_max - k_min + 1
    if count > max_points:
        raise ValueError(f"the q lattice for alpha = {p.alpha:g}, beta = {p.beta:g} over q_range "
                         f"({lo:g}, {hi:g}) has {count} points, more than {max_points}: widen "
                         f"alpha/beta or narrow q_range")
    ks = np.arange(k_min, k_max + 1)
    values = q0 * rho ** ks.astype(float)
    values[ks == 0] = q0
    # Round-off at the bounds: a point within tol of a bound is the bound.
    values[np.isclose(values, lo, rtol=1e-9, atol=0)] = lo
    values[np.isclose(values, hi, rtol=1e-9, atol=0)] = hi
    values = np.clip(values, lo, hi)
    return QLattice(values=values, ratio=float(rho), steps_down=int(a), steps_up=int(b),
                    initial_index=int(-k_min), exact=exact)


# ---------------------------------------------------------------------------------------------
# The selection rule
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Selection:
    """Result of one search of the selection rule.

    Attributes
    ----------
    index : int
        Accepted main index ``k_m``.
    triple : (int, int, int)
        The triple around it.
    costs : ndarray, shape (3,)
        ``(J_l, J_m, J_r)`` of that triple.
    evaluations : int
        Number of triples evaluated (1 = accepted at once; each further one is a redo).
    converged : bool
        True when the main one is the smallest (or the next move would leave the lattice);
        False when the evaluation budget ran out first.
    at_bound : bool
        The accepted index is the first or the last lattice point.
    """

    index: int
    triple: tuple
    costs: np.ndarray
    evaluations: int
    converged: bool
    at_bound: bool


def select_design_parameter(index: int, cost_of: Callable[[int], float],
                            triple_of: Callable[[int], tuple], size: int, *,
                            max_evaluations: int | None = None) -> Selection:
    """The API-Observer's selection rule (§2.4.2, Fig. 2.3), independent of how a step is run.

    Parameters
    ----------
    index : int
        Current main index ``k_m``.
    cost_of : callable ``k -> J``
        Cost of the observer with lattice index ``k`` over the step, run from the step's
        starting estimate.  Called at most once per index (memoised here).
    triple_of : callable ``k -> (k_l, k, k_r)``
        The clamped triple (e.g. :meth:`QLattice.triple_of`).
    size : int
        Number of lattice points (the bound of the search).
    max_evaluations : int, optional
        Budget of triple evaluations; default ``size`` (the search always ends before).
        ``1`` gives "one move per step" (the continuous realisation).

    Returns
    -------
    Selection
        Ties are resolved in favour of the main observer, then of the lower q.
    """
    budget = size if max_evaluations is None else int(max_evaluations)
    if budget < 1:
        raise ValueError(f"max_evaluations must be >= 1, got {max_evaluations!r}")
    memo: dict[int, float] = {}

    def J(k):
        if k not in memo:
            memo[k] = float(cost_of(k))
        return memo[k]

    k = int(index)
    evaluations = 0
    while True:
        tri = triple_of(k)
        costs = np.array([J(tri[0]), J(tri[1]), J(tri[2])])
        evaluations += 1
        best = int(np.argmin(costs))
        if costs[1] <= costs[best]:
            best = 1
        k_next = tri[best]
        if best == 1 or k_next == k:
            return Selection(k, tri, costs, evaluations, True, k in (0, size - 1))
        if evaluations >= budget:
            return Selection(k_next, triple_of(k_next), costs, evaluations, False,
                             k_next in (0, size - 1))
        k = k_next


# ---------------------------------------------------------------------------------------------
# The discrete bank: one sample of the API-Observer, in numpy
# ---------------------------------------------------------------------------------------------

class DiscreteAPIBank:
    r"""Per-sample arithmetic of the discrete API-Observer on one flat state vector.

    Each lattice point ``k`` has the ZOH observer (4.10)
    ``z(j+1) = A_d,k z(j) + B_d u(j) + L_d,k y(j)``; the stacked step matrix
    ``G_k = [[A_d,k, B_d, L_d,k]; C_e [A_d,k, B_d, L_d,k]]`` also yields the predicted output.
    The three members of a triple are advanced with one batched matmul over a cached
    ``(3, n_z + m, n_z + p + m)`` array.  A step of the selection rule is ``M`` samples: it
    starts from the accepted estimate ``z(s)``, and its cost sums ``e_y(j)^T e_y(j)`` over
    the samples ``s+1 … s+M`` (those that depend on q); a redo re-runs the ``M`` buffered
    samples from ``z(s)`` for every new lattice point.

    A non-finite measurement sample is rejected: its correction is skipped (the member is
    advanced with the open-loop ZOH ``z(j+1) = Φ z(j) + Γ u(j)``), it adds nothing to the
    costs, and it is counted.  A step whose samples were all rejected does not adapt.

    The flat state (all finite, so Drake's finiteness monitor applies to it) is documented by
    :meth:`layout`.
    """

    def __init__(self, model: ExtendedModel, observers: list[DiscreteObserver], lattice: QLattice,
                 params: APIParameters):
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
        self._triples: dict[int, tuple] = {}
        kw = dict(criterion=params.criterion, log_weight=params.log_weight, q_min=params.q_range[0])
        T, h, mu = params.time_period, params.adaptation_period, params.mu
        q = lattice.values
        self._cost = lambda sq, k: api_cost(T * sq, h, q[k], mu, **kw)
        self._sl = L = self.layout()
        # M = 1 fast path: per lattice point its triple, the penalty terms of the triple,
        # and the flat step matrix whose rows are [z_l; z_m; z_r; yhat_l; yhat_m; yhat_r].
        self._c1 = mu * T / h
        self._c1_ones = np.full(m, self._c1)
        pen = np.atleast_1d(api_cost(np.zeros(q.size), h, q, mu, **kw))
        self._tri = [lattice.triple_of(k) for k in range(len(lattice))]
        self._pen = [pen[list(t)] for t in self._tri]
        self._G2 = [np.vstack([self.G[list(t), :nz].reshape(3 * nz, K),
                               self.G[list(t), nz:].reshape(3 * m, K)]) for t in self._tri]
        self._ix_j, self._ix_v, self._ix_k = L["j"].start, L["v_buf"].start, L["k"].start
        self._ix_zs0, self._ix_zs1 = L["z_start"].start, L["z_start"].stop
        self._ix_yb0, self._ix_yb1 = L["y_buf"].start, L["y_buf"].stop
        self._ix_b0, self._ix_main = L["bank"].start, L["bank"].start + nz
        self._ix_yh0, self._ix_yh1 = L["yhat"].start, L["yhat"].stop
        self._ix_c0, self._ix_sq, self._ix_valid = L["costs"].start, L["sq"].start, L["valid"].start
        self._innovation = params.criterion == "innovation"
        self._dispatch = (self._step_innovation if self._innovation else
                          self._step1 if self.M == 1 else self._step)
        self._ewma = T / h
        self._ewma_ones = np.full(m, self._ewma)
        self._pen_all = pen
        self._tri_idx = [np.array(t) for t in self._tri]
        if self._innovation:
            self._ix_all = (L["bank_all"].start, L["ew_all"].stop)
            self._Gz = np.ascontiguousarray(self.G[:, :, :nz])
            self._Guy = np.ascontiguousarray(self.G[:, :, nz:]).reshape(len(lattice) * (nz + m),
                                                                       p + m)

    # -- layout ------------------------------------------------------------------------------
    def layout(self) -> dict[str, slice]:
        """Slices of the flat state: ``z_start`` (n_z), ``u_buf`` (M p), ``y_buf`` (M m),
        ``bank`` (3 n_z: l, m, r), ``yhat`` (3 m), ``sq`` (3: Σ e^T e in the step), ``j``
        (samples into the step), ``valid`` (finite samples in the step), ``k`` (main index),
        ``costs`` (3), ``rejected`` (count of non-finite y samples), ``redos`` (count of
        redone steps), ``v_buf`` (M: 1 when the buffered y was finite)."""
        nz, p, m, M = self.nz, self.p, self.m, self.M
        # z_start, u_buf, y_buf adjacent: for M = 1 they are the operand [z; u; y] of one
        # matmul, and bank, yhat adjacent are its result (no copies per sample).
        sizes = [("z_start", nz), ("u_buf", M * p), ("y_buf", M * m), ("bank", 3 * nz),
                 ("yhat", 3 * m), ("sq", 3), ("j", 1), ("valid", 1), ("k", 1), ("costs", 3),
                 ("rejected", 1), ("redos", 1), ("v_buf", M)]
        if self.params.criterion == "innovation":
            K = len(self.lattice)
            sizes += [("bank_all", K * nz), ("yhat_all", K * m), ("ew_all", K)]
        out, i = {}, 0
        for name, s in sizes:
            out[name] = slice(i, i + s)
            i += s
        out["size"] = i
        return out

    @property
    def size(self) -> int:
        return self._sl["size"]

    def initial_state(self, z0=None) -> np.ndarray:
        """State with every member at ``z0`` (default 0), the main index at ``q_initial``."""
        s, L = np.zeros(self.size), self._sl
        z0 = np.zeros(self.nz) if z0 is None else np.asarray(z0, dtype=float)
        self.seed(s, z0)
        k = self.lattice.initial_index
        s[L["k"]] = k
        tri = self.lattice.triple_of(k)
        s[L["costs"]] = [self._cost(0.0, kk) for kk in tri]
        return s

    def seed(self, s: np.ndarray, z: np.ndarray) -> None:
        """Re-seed the bank of ``s`` from ``z``: every member, the predicted outputs, the sums."""
        L, nz = self._sl, self.nz
        s[L["z_start"]] = z
        bank = s[L["bank"]].reshape(3, nz)
        bank[:] = z
        s[L["yhat"]].reshape(3, self.m)[:] = self.model.C_e @ z
        s[L["sq"]] = 0.0
        s[L["j"]] = 0.0
        s[L["valid"]] = 0.0
        if "bank_all" in L:
            s[L["bank_all"]].reshape(-1, nz)[:] = z
            s[L["yhat_all"]].reshape(-1, self.m)[:] = self.model.C_e @ z
            s[L["ew_all"]] = 0.0

    def stacked(self, tri: tuple) -> np.ndarray:
        """Cached ``(3, n_z+m, n_z+p+m)`` step matrices of a triple."""
        G = self._triples.get(tri)
        if G is None:
            G = np.ascontiguousarray(self.G[list(tri)])
            self._triples[tri] = G
        return G

    # -- one sample --------------------------------------------------------------------------
    def step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """Process the sample ``(u(k), y(k))`` in place: close the step if due, then advance.

        ``u`` must be finite (the caller checks); ``y`` may hold non-finite entries.
        """
        self._dispatch(s, u, y)

    def _step_innovation(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """``criterion="innovation"``: every lattice point free-running, EWMA of innovations."""
        nz, m, p, K = self.nz, self.m, self.p, len(self.lattice)
        a0, a1 = self._ix_all
        Z = s[a0:a0 + K * nz].reshape(K, nz)
        Yh = s[a0 + K * nz:a1 - K].reshape(K, m)
        ew = s[a1 - K:a1]
        k = int(s[self._ix_k])
        ok = math.isfinite(y.sum())
        if not ok:
            s[self._sl["rejected"].start] += 1.0
        elif s[self._ix_j] > 0.0:
            e = Yh - y
            ew *= (1.0 - self._ewma)
            ew += (e * e) @ self._ewma_ones
            J = self.params.mu * ew + self._pen_all
            Jt = J[self._tri_idx[k]]
            if not (Jt[1] <= Jt[0] and Jt[1] <= Jt[2]):
                sel = select_design_parameter(k, J.__getitem__, self.lattice.triple_of, K,
                                              max_evaluations=self.params.max_evaluations)
                s[self._sl["redos"].start] += sel.evaluations - 1
                k = sel.index
                s[self._ix_k] = k
                Jt = J[self._tri_idx[k]]
            s[self._ix_c0:self._ix_c0 + 3] = Jt
        if ok:
            out = np.matmul(self._Gz, Z[:, :, None])[:, :, 0]
            out += (self._Guy @ np.concatenate((u, y))).reshape(K, nz + m)
        else:
            w = np.empty((K, nz + p + m))
            w[:, :nz] = Z
            w[:, nz:nz + p] = u
            w[:, nz + p:] = 0.0
            out = w @ self.G_open.T
        Z[:] = out[:, :nz]
        Yh[:] = out[:, nz:]
        t = self._tri_idx[k]
        s[self._ix_b0:self._ix_b0 + 3 * nz] = Z[t].reshape(-1)
        s[self._ix_yh0:self._ix_yh1] = Yh[t].reshape(-1)
        s[self._ix_zs0:self._ix_zs1] = Z[k]
        s[self._ix_j] = 1.0

    def _step1(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        """``M = 1``, finite samples: the same arithmetic as :meth:`_step`, without copies."""
        jx, vx = self._ix_j, self._ix_v
        if s[jx] > 0.0:
            if s[vx] == 0.0:                 # the step's advance had no measurement
                return self._step(s, u, y)
            kx = self._ix_k
            k = int(s[kx])
            zs0, zs1, nz = self._ix_zs0, self._ix_zs1, self.nz
            e = s[self._ix_yh0:self._ix_yh1].reshape(3, self.m) - y
            J = (e * e) @ self._c1_ones + self._pen[k]      # μ T/h e^T e + penalty
            # A non-finite y makes every cost NaN or inf (the predictions are finite): this
            # comparison is the finiteness test of the sample, at no extra cost.
            if not J[1] < _INF:
                return self._step(s, u, y)
            b = J.argmin()
            if J[1] <= J[b]:
                s[zs0:zs1] = s[self._ix_main:self._ix_main + nz]
                s[self._ix_c0:self._ix_c0 + 3] = J
            else:
                k = self._redo1(s, k, y, (J - self._pen[k]) / self._c1)
        else:
            if not math.isfinite(y.sum()):   # NaN and inf propagate through a sum
                return self._step(s, u, y)
            kx = self._ix_k
            k = int(s[kx])
            zs0, zs1, nz = self._ix_zs0, self._ix_zs1, self.nz
        s[zs1:self._ix_yb0] = u
        s[self._ix_yb0:self._ix_yb1] = y
        s[self._ix_b0:self._ix_yh1] = self._G2[k] @ s[zs0:self._ix_yb1]
        s[vx] = 1.0                          # (already 1 on the started path; cheap)
        s[jx] = 1.0

    def _redo1(self, s, k, y, sq) -> int:
        """``M = 1`` redo: one matmul ``G_k [z_start; u; y]`` per newly needed lattice point."""
        nz, b0 = self.nz, self._ix_b0
        tri = self._tri[k]
        w = s[self._ix_zs0:self._ix_yb1]            # the step's start and its inputs
        finals = {tri[j]: s[b0 + j * nz:b0 + (j + 1) * nz] for j in (0, 2, 1)}
        known = {tri[j]: float(sq[j]) for j in (0, 2, 1)}
        G, c1, pen = self.G, self._c1, self._pen

        def cost_of(kk):
            if kk not in known:
                r = G[kk] @ w
                e = y - r[nz:]
                known[kk], finals[kk] = float(e @ e), r[:nz]
            return c1 * known[kk] + pen[kk][1]

        sel = select_design_parameter(k, cost_of, self.lattice.triple_of, len(self.lattice),
                                      max_evaluations=self.params.max_evaluations)
        s[self._ix_zs0:self._ix_zs1] = finals[sel.index]
        s[self._ix_c0:self._ix_c0 + 3] = sel.costs
        s[self._sl["redos"].start] += sel.evaluations - 1
        s[self._ix_k] = sel.index
        return sel.index

    def _step(self, s: np.ndarray, u: np.ndarray, y: np.ndarray) -> None:
        L, nz, m = self._sl, self.nz, self.m
        ok = bool(np.isfinite(y).all())
        if not ok:
            s[L["rejected"]] += 1.0
        j = int(s[L["j"]][0])
        if j > 0:
            if ok:
                e = y - s[L["yhat"]].reshape(3, m)
                s[L["sq"]] += np.einsum("ij,ij->i", e, e)
                s[L["valid"]] += 1.0
            if j == self.M:
                self._close_step(s, y, ok)
                j = 0
        # advance every member by one sample with (u, y)
        p = self.p
        s[L["u_buf"]][j * p:(j + 1) * p] = u
        if ok:
            s[L["y_buf"]][j * m:(j + 1) * m] = y
            s[L["v_buf"]][j] = 1.0
        else:
            s[L["y_buf"]][j * m:(j + 1) * m] = 0.0
            s[L["v_buf"]][j] = 0.0
        bank = s[L["bank"]].reshape(3, nz)
        k = int(s[L["k"]][0])
        if ok:
            G = self.stacked(self.lattice.triple_of(k))
            w = np.empty((3, nz + p + m))
            w[:, :nz] = bank
            w[:, nz:nz + p] = u
            w[:, nz + p:] = y
            out = np.matmul(G, w[:, :, None])[:, :, 0]
        else:
            w = np.empty((3, nz + p + m))
            w[:, :nz] = bank
            w[:, nz:nz + p] = u
            w[:, nz + p:] = 0.0
            out = w @ self.G_open.T
        bank[:] = out[:, :nz]
        s[L["yhat"]].reshape(3, m)[:] = out[:, nz:]
        s[L["j"]] = j + 1

    def _run_member(self, s: np.ndarray, k: int, y_end: np.ndarray, ok_end: bool):
        """Re-run the buffered step from ``z_start`` for lattice point ``k``: (Σ e^T e, z_end)."""
        L, nz, p, m, M = self._sl, self.nz, self.p, self.m, self.M
        G = self.G[k]
        z = s[L["z_start"]].copy()
        ub, yb, vb = s[L["u_buf"]], s[L["y_buf"]], s[L["v_buf"]]
        sq = 0.0
        w = np.empty(nz + p + m)
        for j in range(M):
            w[:nz] = z
            w[nz:nz + p] = ub[j * p:(j + 1) * p]
            yj = yb[j * m:(j + 1) * m]
            if vb[j]:
                w[nz + p:] = yj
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
        L, nz = self._sl, self.nz
        k = int(s[L["k"]][0])
        tri = self.lattice.triple_of(k)
        bank = s[L["bank"]].reshape(3, nz)
        if s[L["valid"]][0] == 0 or not s[L["v_buf"]].any():
            # no finite cost sample, or no corrected advance (the members then ran the same
            # open-loop prediction): no evidence about q, no adaptation
            self.seed(s, bank[1].copy())
            return
        sq = s[L["sq"]]
        # at a bound two members share an index (and a gain): the main's values win
        finals = {tri[i]: bank[i].copy() for i in (0, 2, 1)}
        known = {tri[i]: float(sq[i]) for i in (0, 2, 1)}

        def cost_of(kk):
            if kk not in known:
                known[kk], finals[kk] = self._run_member(s, kk, y_end, ok_end)
            return self._cost(known[kk], kk)

        sel = select_design_parameter(k, cost_of, self.lattice.triple_of, len(self.lattice),
                                      max_evaluations=self.params.max_evaluations)
        if sel.evaluations > 1:
            s[L["redos"]] += sel.evaluations - 1
        s[L["k"]] = sel.index
        s[L["costs"]] = sel.costs
        self.seed(s, finals[sel.index])
