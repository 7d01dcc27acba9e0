r"""Design math of the Advanced PI-Observer (API-Observer) — thesis §2.4, (2.41)–(2.42), Fig. 2.3.

Pure numpy (no pydrake): the cost criteria, the triple of design parameters, the q lattice they
move on, the selection rule and the parameter checks.  The per-sample arithmetic of the discrete
banks is in :mod:`drake_pio.design.advanced_bank`; the Drake systems in
:mod:`drake_pio.systems.advanced_observer` only call these.

Cost (2.41), for one observer of the bank over the last step of length ``h``:

.. math::  J(q) = \mu\,\frac{1}{h}\int_{t-h}^{t} e_y^T e_y\,d\tau + q,\qquad e_y = y - \hat y.

Every criterion is ``J = μ ē + penalty(q)`` with ``ē`` the mean squared output error; each is a
small :class:`Criterion` class in the registry :data:`CRITERIA`, chosen by name
(docs/decisions/advanced-observer.md):

* ``"thesis"`` (:class:`ThesisCriterion`): the literal cost (2.41), ``penalty = q``.
* ``"log"`` (:class:`LogCriterion`, this library's option) replaces the additive ``q`` by a
  penalty on its logarithm,

  .. math::  J_{\log}(q) = \mu\,\frac{1}{h}\int_{t-h}^{t} e_y^T e_y\,d\tau
             + w \log_{10}(q / q_{\min}),

  with ``w`` (``log_weight``) the price of one decade of q in units of the normalised error.
  With ``μ = 1/σ²`` (σ the measurement noise level, or the tolerated error when there is no
  noise) one decade of q is bought when it lowers the mean squared output error by ``w σ²``:
  the comparison is scale-free, whereas the literal ``+ q`` compares a squared output error
  with a number up to 1e30.
* ``"innovation"`` (:class:`InnovationCriterion`, this library's second option, discrete
  realisation only) keeps the log-q penalty but changes what is compared: the members are
  **not** re-seeded; every lattice point runs on as its own discrete PI-Observer
  (:class:`~drake_pio.design.advanced_bank.InnovationBank`) and its error term is the
  exponentially weighted mean of its own one-step output errors (innovations), time constant
  ``h``.
* ``"predicted_mse"`` (:class:`PredictedMSESelection`, this library's third option, discrete
  only) is not of the form ``μ ē + penalty``: every lattice point runs free and the member
  of least predicted mean-square error of ``d̂`` is selected
  (:mod:`drake_pio.design.predicted_mse`, docs/decisions/predicted_mse.md).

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
from functools import cached_property
from fractions import Fraction
from typing import Callable

import numpy as np

from .._validation import as_real, reject_unknown
from .discrete import checked_discrete_design
from .riccati import Q_MAX, Q_MIN


#: A q lattice may hold at most this many points (one verified Riccati solve each).
MAX_LATTICE_POINTS = 400
_MAX_RATIO_INTEGER = 12
_INF = math.inf
_FINE_STEPS = 8


# ---------------------------------------------------------------------------------------------
# The cost criteria
# ---------------------------------------------------------------------------------------------

#: The registry of cost criteria: name -> :class:`Criterion` subclass, in registration order.
CRITERIA: dict[str, type["Criterion"]] = {}


def register_criterion(cls: type["Criterion"]) -> type["Criterion"]:
    """Class decorator: add a :class:`Criterion` subclass to :data:`CRITERIA` under ``cls.name``."""
    if not (isinstance(cls, type) and issubclass(cls, Criterion)) or not cls.name:
        raise TypeError(f"register_criterion expects a named Criterion subclass, got {cls!r}")
    if cls.name in CRITERIA:
        raise ValueError(f"criterion {cls.name!r} is already registered ({CRITERIA[cls.name]})")
    CRITERIA[cls.name] = cls
    return cls


class Criterion:
    r"""A cost of the API-Observer's selection rule: ``J(q) = μ ē + penalty(q)``.

    ``ē`` is the mean squared output error of the member over the step (``(1/h) ∫ e^T e``,
    (2.41)); a subclass defines :meth:`penalty`.  Class attributes:

    * ``name``: the key in :data:`CRITERIA` (``criterion=`` of the observer);
    * ``free_running``: the members are never re-seeded (the bank is
      :class:`~drake_pio.design.advanced_bank.InnovationBank`; else
      :class:`~drake_pio.design.advanced_bank.DiscreteAPIBank`);
    * ``continuous``: available in the continuous realisation;
    * ``uses_mu``: the cost uses ``μ`` (else ``mu`` may be omitted);
    * ``summary``: one line for error messages.

    Parameters
    ----------
    log_weight : float
        ``w``, the price of one decade of q (criteria with a log penalty).
    q_min : float
        Lower bound of q (the zero of the log penalty).
    """

    name: str = ""
    free_running: bool = False
    continuous: bool = True
    #: whether the cost uses ``μ`` (the observers then require it)
    uses_mu: bool = True
    summary: str = ""

    def __init__(self, log_weight: float = 1.0, q_min: float = Q_MIN):
        self.log_weight, self.q_min = float(log_weight), float(q_min)

    def penalty(self, q):
        """The q term of the cost (vectorised over ``q``)."""
        raise NotImplementedError

    def cost(self, mean_square, q, mu):
        """``μ ē + penalty(q)`` (vectorised)."""
        return mu * mean_square + self.penalty(q)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(log_weight={self.log_weight:g}, q_min={self.q_min:g})"


@register_criterion
class ThesisCriterion(Criterion):
    r"""The literal cost (2.41): ``J = μ (1/h) ∫ e^T e dτ + q``."""

    name = "thesis"
    summary = "the literal cost (2.41)"

    def penalty(self, q):
        return q


@register_criterion
class LogCriterion(Criterion):
    r"""This library's option: ``J = μ (1/h) ∫ e^T e dτ + w log10(q / q_min)``, re-seeded members."""

    name = "log"
    summary = "the log-q penalty, re-seeded members"

    def penalty(self, q):
        return self.log_weight * np.log10(q / self.q_min)


@register_criterion
class InnovationCriterion(LogCriterion):
    r"""This library's second option: the log-q penalty on free-running members.

    ``J_i = μ ē_i + w log10(q_i / q_min)`` with ``ē_i(k) = (1 - a) ē_i(k-1) + a e_{y,i}(k)^T
    e_{y,i}(k)``, ``a = T / h``, the exponentially weighted mean of member i's own innovations.
    """

    name = "innovation"
    free_running = True
    continuous = False
    summary = "a free-running bank of every lattice point"


@register_criterion
class PredictedMSESelection(Criterion):
    r"""This library's third option: the predicted mean-square error of ``d̂`` (Fig. 2.2's compromise).

    Every lattice point runs free (never re-seeded); per sample the member with the least
    ``J_j = (s_j σ̂)² + b_j² Â²`` is selected — the noise gain ``s_j``, the tracking loss
    ``b_j`` at the disturbance bandwidth ``ω_p``, the noise level ``σ̂`` and the disturbance
    power ``Â²`` measured online (:mod:`drake_pio.design.predicted_mse`,
    docs/decisions/predicted_mse.md).  No ``μ`` and no q penalty: ``penalty`` is 0.  Both
    realisations: the continuous one is a C++ bank of continuous members with a discrete
    selector (:class:`~drake_pio.systems.advanced_predicted_mse.ContinuousPredictedMSEObserver`;
    its ``s_j`` and ``κ`` assume noise held over the selector's period).
    """

    name = "predicted_mse"
    free_running = True
    continuous = True
    uses_mu = False
    summary = "the predicted mean-square error of d_hat on a free-running bank"

    def penalty(self, q):
        return np.zeros_like(np.asarray(q, dtype=float))

    def cost(self, mean_square, q, mu):
        raise TypeError("criterion 'predicted_mse' has no cost (2.41): its costs are the "
                        "predicted errors of drake_pio.design.predicted_mse.PredictedMSECriterion")


def criterion_of(name, *, log_weight: float = 1.0, q_min: float = Q_MIN) -> Criterion:
    """The :class:`Criterion` registered as ``name``; ``ValueError`` naming the known ones."""
    cls = CRITERIA.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"criterion must be one of {tuple(CRITERIA)}, got {name!r}")
    return cls(log_weight=log_weight, q_min=q_min)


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
        A name in :data:`CRITERIA`: ``"thesis"``, ``"log"``, ``"innovation"`` or
        ``"predicted_mse"``.
    log_weight : float
        ``w`` of the log criteria (ignored by ``"thesis"``).
    max_redos : int or None
        Redos allowed per step: None = until the main one is the smallest (the thesis);
        0 = accept the best of the triple and move one triple step (no redo).
    reseed : str
        Re-seeded criteria (``"thesis"``, ``"log"``): ``"accepted"`` (Fig. 2.3 as written:
        every member from the accepted estimate) or ``"own"`` (after a move down by more
        than one triple step, the bank restarts from the new q's own free-running estimate;
        docs/decisions/advanced-observer.md).
    noise_gains : tuple of float or None
        ``"predicted_mse"``: ``C_h`` of (2.44), one entry per measurement (None: all ones).
    bandwidth : float or None
        ``"predicted_mse"``: ``ω_p``, rad/s.
    noise_member_q, power_member_q : float or None
        ``"predicted_mse"``: q of the noise member (None: the highest of the bank) and of
        the power member.
    noise_window : int
        ``"predicted_mse"``: ``W``, samples of the running median.
    power_time_constant : float or None
        ``"predicted_mse"``: ``τ``, s (None: 5 sampling periods).
    discrete_design : str
        Discrete realisation: the members' design, ``"zoh"`` ((4.10), the thesis) or
        ``"riccati"`` (the discrete Riccati design per lattice point; docs/decisions/observers.md).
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
    reseed: str = "accepted"
    noise_gains: tuple | None = None
    bandwidth: float | None = None
    noise_member_q: float | None = None
    power_member_q: float | None = None
    noise_window: int = 501
    power_time_constant: float | None = None
    discrete_design: str = "zoh"

    @property
    def max_evaluations(self) -> int | None:
        """Budget of :func:`select_design_parameter`: ``max_redos + 1`` (None: unbounded)."""
        return None if self.max_redos is None else self.max_redos + 1

    @property
    def is_discrete(self) -> bool:
        return self.time_period > 0

    @cached_property
    def rule(self) -> Criterion:
        """The :class:`Criterion` instance of ``criterion`` (with ``log_weight``, ``q_min``)."""
        return criterion_of(self.criterion, log_weight=self.log_weight, q_min=self.q_range[0])


def _triple_factors(pre: str, alpha, beta, q_range) -> tuple[float, float, tuple]:
    """Checked ``α ∈ (0, 1)``, ``β > 1`` and ``q_range`` (an ordered pair in ``[1, 1e30]``)."""
    alpha = as_real(pre + "alpha", alpha, low=0.0, high=1.0, low_open=True, high_open=True)
    beta = as_real(pre + "beta", beta, low=1.0, low_open=True)
    if isinstance(q_range, (str, bytes)) or not hasattr(q_range, "__len__") or len(q_range) != 2:
        raise TypeError(f"{pre}q_range must be a pair (q_min, q_max), got {q_range!r}")
    lo = as_real(pre + "q_range[0]", q_range[0], low=Q_MIN, high=Q_MAX)
    hi = as_real(pre + "q_range[1]", q_range[1], low=Q_MIN, high=Q_MAX)
    if lo > hi:
        raise ValueError(f"{pre}q_range must be ordered (q_min <= q_max), got ({lo:g}, {hi:g})")
    return alpha, beta, (lo, hi)


def validate_api_parameters(*, q_initial=1.0, alpha=0.1, beta=10.0, mu, time_period=0.0,
                            adaptation_period=None, q_range=(Q_MIN, Q_MAX), criterion="thesis",
                            log_weight=1.0, max_redos=None, reseed="accepted",
                            noise_gains=None, bandwidth=None, noise_member_q=None,
                            power_member_q=None, noise_window=501, power_time_constant=None,
                            discrete_design="zoh", name="AdvancedPIObserver",
                            **kwargs) -> APIParameters:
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
        continuous realisation, which cannot redo a step), a ``discrete_design`` other than
        ``"zoh"`` / ``"riccati"``, ``"riccati"`` in the continuous realisation (it has no
        discrete design) or with ``criterion="predicted_mse"`` (whose noise gains and tracking
        losses are those of the (4.10) members, docs/decisions/predicted_mse.md).
    """
    reject_unknown(name, kwargs)
    pre = f"{name}: "
    alpha, beta, (lo, hi) = _triple_factors(pre, alpha, beta, q_range)
    mu = as_real(pre + "mu", mu, low=0.0, low_open=True)
    q0 = as_real(pre + "q_initial", q_initial, low=lo, high=hi)
    T = as_real(pre + "time_period", time_period, low=0.0)
    if adaptation_period is None:
        if T == 0.0:
            raise ValueError(pre + "adaptation_period must be given (> 0 s) for the continuous "
                             "realisation (time_period = 0)")
        adaptation_period = T
    h = as_real(pre + "adaptation_period", adaptation_period, low=0.0, low_open=True)
    M = 0
    if T > 0:
        ratio = h / T
        M = int(round(ratio))
        if M < 1 or abs(ratio - M) > 1e-9 * max(1.0, ratio):
            raise ValueError(f"{pre}adaptation_period must be an integer multiple of time_period "
                             f"({T:g} s), got {h:g} s ({ratio:.6g} samples)")
        h = M * T
    cls = type(criterion_of(criterion))
    if not cls.continuous and T == 0.0:
        raise ValueError(f"{pre}criterion {criterion!r} ({cls.summary}) is available in the "
                         f"discrete realisation only: give time_period > 0")
    w = as_real(pre + "log_weight", log_weight, low=0.0, low_open=True)
    if max_redos is not None:
        if isinstance(max_redos, bool) or not isinstance(max_redos, (int, np.integer)) \
                or max_redos < 0:
            raise ValueError(f"{pre}max_redos must be None or an integer >= 0, "
                             f"got {max_redos!r}")
        max_redos = int(max_redos)
        if T == 0.0 and max_redos != 0:
            raise ValueError(f"{pre}max_redos must be None or 0 in the continuous realisation (it "
                             f"cannot redo a step: q moves one triple step per event), got "
                             f"{max_redos}")
    if reseed not in RESEED_MODES:
        raise ValueError(f"{pre}reseed must be one of {RESEED_MODES}, got {reseed!r}")
    if reseed != "accepted" and cls.free_running:
        raise ValueError(f"{pre}reseed={reseed!r} applies to re-seeded criteria only; "
                         f"criterion {criterion!r} never re-seeds its members")
    if reseed != "accepted" and T == 0.0:
        raise ValueError(f"{pre}reseed={reseed!r} is available in the discrete realisation only "
                         f"(the continuous members keep no free-running copies): give "
                         f"time_period > 0")
    pm = _predicted_mse_options(pre, cls, T, q_range=(lo, hi), noise_gains=noise_gains,
                                bandwidth=bandwidth, noise_member_q=noise_member_q,
                                power_member_q=power_member_q, noise_window=noise_window,
                                power_time_constant=power_time_constant)
    design = checked_discrete_design(discrete_design, name)
    if design == "riccati" and T == 0.0:
        raise ValueError(f"{pre}discrete_design='riccati' applies to the discrete realisation "
                         f"only (the continuous members have no discrete design): give "
                         f"time_period > 0 or discrete_design='zoh'")
    if design == "riccati" and cls.name == "predicted_mse":
        raise ValueError(f"{pre}criterion 'predicted_mse' supports discrete_design='zoh' only: "
                         f"its noise gains and tracking losses are designed on the (4.10) "
                         f"members")
    return APIParameters(q_initial=q0, alpha=alpha, beta=beta, mu=mu, q_range=(lo, hi),
                         time_period=T, adaptation_period=h, samples_per_step=M,
                         criterion=criterion, log_weight=w, max_redos=max_redos,
                         reseed=reseed, discrete_design=design, **pm)


#: ``reseed`` modes of the re-seeded criteria (docs/decisions/advanced-observer.md).
RESEED_MODES = ("accepted", "own")


def _predicted_mse_options(pre, cls, T, *, q_range, noise_gains, bandwidth, noise_member_q,
                           power_member_q, noise_window, power_time_constant) -> dict:
    """Checked options of ``criterion="predicted_mse"`` (refused, when given, for the others)."""
    given = {k: v for k, v in dict(noise_gains=noise_gains, bandwidth=bandwidth,
                                     noise_member_q=noise_member_q, power_member_q=power_member_q,
                                     power_time_constant=power_time_constant).items()
             if v is not None}
    if cls.name != "predicted_mse":
        if given or noise_window != 501:
            names = sorted(given) + ([] if noise_window == 501 else ["noise_window"])
            raise ValueError(f"{pre}{', '.join(names)} apply to criterion 'predicted_mse' only, "
                             f"not to {cls.name!r}")
        return {}
    if bandwidth is None or power_member_q is None:
        raise ValueError(f"{pre}criterion 'predicted_mse' needs bandwidth (omega_p, rad/s, > 0) "
                         f"and power_member_q (q of the power member, in q_range); got "
                         f"bandwidth={bandwidth!r}, power_member_q={power_member_q!r}")
    out = dict(bandwidth=as_real(pre + "bandwidth", bandwidth, low=0.0, low_open=True),
               power_member_q=as_real(pre + "power_member_q", power_member_q, low=q_range[0],
                                      high=q_range[1]))
    if noise_member_q is not None:
        out["noise_member_q"] = as_real(pre + "noise_member_q", noise_member_q, low=q_range[0],
                                        high=q_range[1])
    if noise_gains is not None:
        c = np.asarray(noise_gains, dtype=float).reshape(-1) if not isinstance(
            noise_gains, (str, bytes)) else None
        if c is None or c.size == 0 or not np.all(np.isfinite(c)) or not np.any(c != 0):
            raise ValueError(f"{pre}noise_gains (C_h, one entry per measurement) must be finite "
                             f"and not all zero, got {noise_gains!r}")
        out["noise_gains"] = tuple(float(v) for v in c)
    if isinstance(noise_window, bool) or not isinstance(noise_window, (int, np.integer)) \
            or noise_window < 3:
        raise ValueError(f"{pre}noise_window must be an int >= 3 samples, got {noise_window!r}")
    out["noise_window"] = int(noise_window)
    if power_time_constant is not None:
        out["power_time_constant"] = as_real(pre + "power_time_constant", power_time_constant,
                                             low=T)
    return out


# ---------------------------------------------------------------------------------------------
# Cost and triple
# ---------------------------------------------------------------------------------------------

def api_cost(error_integral, h, q, mu, *, criterion="thesis", log_weight=1.0, q_min=Q_MIN):
    r"""The API-Observer cost (2.41), vectorised over observers: ``μ/h ∫ e^T e + penalty(q)``.

    Parameters
    ----------
    error_integral : float or array_like
        ``∫_{t-h}^{t} e_y^T e_y dτ`` of each observer ((unit of y)²·s), ≥ 0.  In discrete time
        the sum ``T Σ e_y(k)^T e_y(k)`` over the step's samples (for ``"innovation"``, ``h``
        times the exponentially weighted mean of ``e^T e``).
    h : float
        Step length (s), > 0.
    q : float or array_like
        Design parameter of each observer, in ``[q_min, 1e30]``.
    mu : float
        Normalisation, > 0.
    criterion : str
        A name in :data:`CRITERIA` (see :class:`ThesisCriterion`, :class:`LogCriterion`,
        :class:`InnovationCriterion`).
    log_weight, q_min : float
        ``w`` (> 0) and the lower bound of q (in ``[1, 1e30]``) of the log criteria.

    Returns
    -------
    ndarray or float

    Raises
    ------
    ValueError
        ``h ≤ 0``, ``μ ≤ 0``, a negative or non-finite error integral, q outside
        ``[q_min, 1e30]``, ``log_weight ≤ 0`` or an unknown criterion.
    TypeError
        A non-number.
    """
    h = as_real("api_cost: h", h, low=0.0, low_open=True)
    mu = as_real("api_cost: mu", mu, low=0.0, low_open=True)
    q_min = as_real("api_cost: q_min", q_min, low=Q_MIN, high=Q_MAX)
    w = as_real("api_cost: log_weight", log_weight, low=0.0, low_open=True)
    rule = criterion_of(criterion, log_weight=w, q_min=q_min)
    E = _real_array("api_cost: error_integral", error_integral, low=0.0)
    q = _real_array("api_cost: q", q, low=q_min, high=Q_MAX)
    J = rule.cost(E / h, q, mu)
    return J if J.ndim else float(J)


def _real_array(name: str, value, *, low: float, high: float = _INF) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{name} must be real numbers, got {type(value).__name__}") from e
    bad = ~((a >= low) & (a <= high) & np.isfinite(a))
    if bad.any():
        raise ValueError(f"{name} must be finite and in [{low:g}, {high:g}], got "
                         f"{float(a.reshape(-1)[bad.reshape(-1)][0])!r}")
    return a


def q_triple(q_m, alpha, beta, q_range=(Q_MIN, Q_MAX)) -> tuple[float, float, float]:
    """The triple ``(α q_m, q_m, β q_m)`` of Fig. 2.3, clamped to ``q_range``.

    Raises
    ------
    ValueError
        ``α ∉ (0, 1)``, ``β ≤ 1``, ``q_range`` not an ordered pair in ``[1, 1e30]``, or ``q_m``
        outside ``q_range`` (in particular ``q_m ≤ 0``).
    """
    alpha, beta, (lo, hi) = _triple_factors("q_triple: ", alpha, beta, q_range)
    q_m = as_real("q_triple: q_m", q_m, low=lo, high=hi)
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
                                time_period=1.0, q_range=q_range, name="q_lattice")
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

def _index(name: str, value, low: int, high) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high:g}], got {value}")
    return int(value)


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

    Raises
    ------
    ValueError
        ``size < 1``, ``index`` outside ``[0, size)``, ``max_evaluations < 1``, or a NaN cost
        (a NaN compares false with everything, so the rule would accept it silently).
    TypeError
        A non-integer ``index`` or ``size``.
    """
    size = _index("select_design_parameter: size", size, 1, _INF)
    index = _index("select_design_parameter: index", index, 0, size - 1)
    budget = size if max_evaluations is None else int(max_evaluations)
    if budget < 1:
        raise ValueError(f"max_evaluations must be >= 1, got {max_evaluations!r}")
    memo: dict[int, float] = {}

    def J(k):
        if k not in memo:
            v = float(cost_of(k))
            if v != v:
                raise ValueError(f"select_design_parameter: the cost of lattice index {k} is NaN")
            memo[k] = v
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


