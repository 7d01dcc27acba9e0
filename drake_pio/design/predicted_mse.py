r"""The predicted-MSE criterion of the Advanced PI-Observer: Fig. 2.2's compromise, measured online.

Pure numpy/scipy (no pydrake).  A bank of free-running discrete PI-Observers (4.10) at
``q_1 < … < q_K`` advances every sample; this module predicts, for each member, the mean
square error of its disturbance estimate ``d̂_j`` and selects the member with the least.
Decisions: ``docs/decisions/predicted_mse.md``.

Derivation
----------
Member ``j`` is the ZOH observer (4.10) ``ẑ_j(k+1) = A_d,j ẑ_j(k) + B_d u(k) + L_d,j y(k)``
of the closed loop ``F_j = A_e − L_j C_e``.  The measurement carries white noise
``v(k) = c h(k)``, ``h ~ N(0, σ²)`` (the thesis's ``C_h h(t)`` of (2.44), ``c = C_h``).  The
estimate is linear in ``(d, v)``, so its error splits into two uncorrelated parts,

.. math::  d̂_j - d = \underbrace{(T_j - 1)\,d}_{\text{tracking}}
           + \underbrace{N_j\,v}_{\text{noise}},
           \qquad \mathrm{E}(d̂_j - d)^2 = b_j^2 A^2 + s_j^2 σ^2 ,

the two sides of the thesis's Fig. 2.2: the noise part grows with q, the tracking part falls.

* **Noise gain** ``s_j``: the stationary standard deviation of ``d̂_j`` per unit ``σ``.  The
  noise response obeys ``ε(k+1) = A_d,j ε(k) + L_d,j c h(k)``, so
  ``s_j² = X_dd`` with the discrete Lyapunov equation
  ``X = A_d,j X A_d,jᵀ + (L_d,j c)(L_d,j c)ᵀ`` (:func:`noise_gain`).
* **Tracking loss** ``b_j``: on the nominal model the error ``ε = z − ẑ`` obeys
  ``ε̇ = F_j ε + e_d ḋ``, so ``1 − T_j(s) = s e_dᵀ (sI − F_j)⁻¹ e_d``; ``b_j = |1 − T_j(iω_p)|``
  at the disturbance's bandwidth ``ω_p`` (about π over the expected pulse length,
  :func:`tracking_loss`).
* **Noise level** ``σ̂`` (online): the innovation ``e(k) = y(k) − C_e ẑ(k)`` of a high-q
  "noise member", projected on ``c`` (``s(k) = cᵀe(k)/cᵀc``) and differenced once, ``Δs``:
  the difference removes the smooth, deterministic part of the innovation that the held-y
  design (4.10) leaves.  Its noise variance is ``κ σ²`` with ``κ`` exact from the same
  Lyapunov solution (:func:`difference_noise_gain`).  ``σ̂² = median(Δs², last W samples)
  / (0.4549 κ)``, 0.4549 being the median of a χ²₁ variable: the median ignores the few
  samples where a contact edge enters the innovation.
* **Disturbance power** ``Â²`` (online): a "power member" of moderate q sees
  ``d̂_ref ≈ T_ref d + N_ref v``; an exponentially weighted mean (time constant τ) of
  ``d̂_ref²`` minus its noise part ``(s_ref σ̂)²``, divided by ``|T_ref(iω_p)|²``, estimates
  ``A²``, the local power of ``d`` (clipped at 0).
* **Selection**: ``J_j(k) = (s_j σ̂)² + b_j² Â²``, ``j(k) = argmin_j J_j``.  The estimate
  output at ``t_{k+1}`` is member ``j(k)``'s ``ẑ_j(k+1)`` — it uses ``y`` up to ``y(k)``,
  the information pattern of a fixed-q PI-Observer.  Until the noise window is full, ``σ̂``
  is unknown and the lowest q is chosen (fail-safe: the quietest member).

**Continuous members** (``members="continuous"`` of :func:`predicted_mse_design`; the
Drake realisation ``ContinuousPredictedMSEObserver``): members (2.9) integrated in continuous
time, noise held over the selector's period ``T`` (Drake's ``RandomSource``), innovations read
at the hold instants.  There the noise path is exactly the ZOH recursion, so ``s_j`` is the
same discrete Lyapunov solution; only ``κ`` changes, because the measurement read at ``t_k``
still holds the noise value that ``ε(k)`` already contains
(:func:`sampled_difference_noise_gain`).  The white-noise approximation (continuous Lyapunov
equation, density ``σ² T``) is :func:`white_noise_gain`.

Without noise ``σ̂ → 0`` and the criterion takes the highest q of the bank (the bank's
``q_max`` then sets the noise-free result); with noise it takes a high q only while
``Â²`` — a disturbance present now — pays for the noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, as_real, as_vector
from ..errors import DimensionError
from .discrete import zoh

__all__ = ["CHI2_1_MEDIAN", "PredictedMSEDesign", "PredictedMSECriterion", "noise_gain",
           "difference_noise_gain", "sampled_difference_noise_gain", "white_noise_gain",
           "tracking_loss", "predicted_mse_design", "replay_bank"]

#: Median of a χ² variable with one degree of freedom (scipy.stats.chi2(1).median()).
CHI2_1_MEDIAN = 0.454936423119572


def _noise_covariance(A_d: np.ndarray, L_d: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``X = A_d X A_dᵀ + (L_d c)(L_d c)ᵀ``: stationary covariance of the noise response per unit σ²."""
    g = (L_d @ c).reshape(-1, 1)
    X = sla.solve_discrete_lyapunov(A_d, g @ g.T)
    return 0.5 * (X + X.T)


def noise_gain(A_d, L_d, noise_gains, disturbance_index: int) -> float:
    r"""``s = √X_dd``: stationary std of ``d̂`` per unit std of the noise ``h`` (white, per sample).

    Parameters
    ----------
    A_d : (n, n) array_like
        Discrete closed loop of the member (4.10), Schur stable.
    L_d : (n, m) array_like
        Its discrete measurement gain.
    noise_gains : (m,) array_like
        ``c = C_h`` of (2.44): how the one noise signal enters the measurements.
    disturbance_index : int
        Row of ``d`` in the extended state (0-based).

    Returns
    -------
    float
    """
    A_d = as_matrix("A_d", A_d)
    n = A_d.shape[0]
    L_d = as_matrix("L_d", L_d, rows=n, rows_meaning="states of A_d")
    c = as_vector("noise_gains", noise_gains, L_d.shape[1], meaning="one C_h entry per measurement")
    X = _noise_covariance(A_d, L_d, c)
    return float(np.sqrt(max(X[disturbance_index, disturbance_index], 0.0)))


def _innovation_noise_terms(A_d, L_d, C_e, noise_gains):
    """The checked terms of the innovation's noise shared by :func:`difference_noise_gain` and
    :func:`sampled_difference_noise_gain`: ``a = wᵀC_e L_d c``, ``g = wᵀC_e(A_d − I)`` and the
    member's noise covariance ``X`` (``w = c / cᵀc``)."""
    A_d = as_matrix("A_d", A_d)
    n = A_d.shape[0]
    L_d = as_matrix("L_d", L_d, rows=n, rows_meaning="states of A_d")
    C_e = as_matrix("C_e", C_e, rows=L_d.shape[1], cols=n, rows_meaning="measurements",
                    cols_meaning="states of A_d")
    c = as_vector("noise_gains", noise_gains, L_d.shape[1], meaning="one C_h entry per measurement")
    w = c / (c @ c)
    X = _noise_covariance(A_d, L_d, c)
    g = w @ C_e @ (A_d - np.eye(n))
    return float(w @ C_e @ L_d @ c), g, X


def difference_noise_gain(A_d, L_d, C_e, noise_gains) -> float:
    r"""``κ = var(Δs)/σ²`` of the differenced, projected innovation of one member.

    With ``e_v(k) = c h(k) − C_e ε(k)`` the innovation's noise part, ``s = wᵀe``
    (``w = c/cᵀc``, so ``wᵀc = 1``) and ``ε(k) − ε(k−1) = (A_d − I) ε(k−1) + L_d c h(k−1)``:

    .. math::  Δs(k) = h(k) − (1 + wᵀC_e L_d c)\,h(k−1) − wᵀC_e(A_d − I)\,ε(k−1),

    three uncorrelated terms, so ``κ = 1 + (1 + wᵀC_e L_d c)² + g X gᵀ`` with
    ``g = wᵀC_e(A_d − I)`` and ``X`` of :func:`noise_gain`.
    """
    a, g, X = _innovation_noise_terms(A_d, L_d, C_e, noise_gains)
    return float(1.0 + (1.0 + a) ** 2 + g @ X @ g)


def sampled_difference_noise_gain(A_d, L_d, C_e, noise_gains) -> float:
    r"""``κ`` of a *continuous* member whose innovation is sampled at the end of each hold.

    The continuous member ``ż = F z + B_e u + L y`` driven by noise held over
    ``[t_{k−1}, t_k)`` (a zero-order-held white sequence ``h``, Drake's ``RandomSource``) is,
    at the hold instants, exactly the ZOH recursion ``ε(k) = A_d ε(k−1) + L_d c η(k)`` with
    ``η(k) = h(k−1)`` the value held over the last interval; a periodic update at ``t_k`` reads
    the measurement still holding ``η(k)``, so the sampled innovation's noise part is
    ``s(k) = η(k) − wᵀC_e ε(k)``: unlike the discrete member (4.10), ``ε(k)`` already
    contains the same noise value.  Substituting ``ε(k)`` and ``ε(k−1)``:

    .. math::  Δs(k) = (1 − a)\,η(k) − (1 + g L_d c)\,η(k−1) − g A_d\,ε(k−2),
               \qquad a = wᵀC_e L_d c,\quad g = wᵀC_e(A_d − I),

    three uncorrelated terms, so ``κ = (1 − a)² + (1 + g L_d c)² + (g A_d) X (g A_d)ᵀ`` with
    ``X`` of :func:`noise_gain`.  Arguments as :func:`difference_noise_gain`.
    """
    a, g, X = _innovation_noise_terms(A_d, L_d, C_e, noise_gains)
    A_d, L_d = np.asarray(A_d, dtype=float), np.asarray(L_d, dtype=float)
    c = np.asarray(noise_gains, dtype=float)
    ga = g @ A_d
    return float((1.0 - a) ** 2 + (1.0 + g @ L_d @ c) ** 2 + ga @ X @ ga)


def white_noise_gain(F, L, noise_gains, disturbance_index: int, noise_period: float) -> float:
    r"""``s ≈ √P_dd``: the white-noise approximation of :func:`noise_gain` for a continuous member.

    A zero-order-held white sequence of std ``σ`` and period ``T_n`` has the spectral density
    ``σ² T_n`` at frequencies well below ``1/T_n``; the continuous member's noise response
    ``ε̇ = F ε + L c v`` then has the stationary covariance of the continuous Lyapunov equation

    .. math::  F P + P F^T + T_n (L c)(L c)^T = 0, \qquad s^2 ≈ P_{dd}

    (per unit ``σ²``).  Valid for ``T_n`` much shorter than the member's time constants; the
    exact value at the hold instants is :func:`noise_gain` of ``zoh(F, L, T_n)``, which the
    criterion uses (a high-q member's poles reach ``1/T_n``, where the two differ).
    """
    F = as_matrix("F", F)
    n = F.shape[0]
    L = as_matrix("L", L, rows=n, rows_meaning="states of F")
    c = as_vector("noise_gains", noise_gains, L.shape[1], meaning="one C_h entry per measurement")
    Tn = as_real("noise_period", noise_period, low=0.0, low_open=True)
    g = (L @ c).reshape(-1, 1)
    P = sla.solve_continuous_lyapunov(F, -Tn * (g @ g.T))
    return float(np.sqrt(max(0.5 * (P + P.T)[disturbance_index, disturbance_index], 0.0)))


def _transfer_at(F: np.ndarray, i: int, omega: float) -> complex:
    """``1 − T(iω) = iω e_iᵀ (iωI − F)⁻¹ e_i``: the d → (d − d̂) transfer at ``ω``."""
    n = F.shape[0]
    e = np.zeros(n)
    e[i] = 1.0
    x = np.linalg.solve(1j * omega * np.eye(n) - F, e)
    return complex(1j * omega * x[i])


def tracking_loss(F, disturbance_index: int, bandwidth: float) -> float:
    r"""``b = |1 − T(iω_p)|`` of the continuous member ``F = A_e − L C_e`` (nominal model).

    Parameters
    ----------
    F : (n, n) array_like
        Continuous closed loop, Hurwitz.
    disturbance_index : int
        Row of ``d`` in the extended state (0-based).
    bandwidth : float
        ``ω_p``, rad/s, > 0.
    """
    F = as_matrix("F", F)
    w = as_real("bandwidth", bandwidth, low=0.0, low_open=True)
    return abs(_transfer_at(F, int(disturbance_index), w))


@dataclass(frozen=True)
class PredictedMSEDesign:
    """Constants of the criterion, computed once from the bank's designs.

    Attributes
    ----------
    q_values : (K,) ndarray
        The members' q, increasing.
    noise_gains : (K,) ndarray
        ``s_j`` (units of d per unit of h).
    tracking_losses : (K,) ndarray
        ``b_j`` (dimensionless).
    noise_member, power_member : int
        Indices of the member whose innovation gives ``σ̂`` and of the one whose ``d̂`` gives ``Â²``.
    difference_gain : float
        ``κ`` of the noise member.
    power_transfer : float
        ``|T_ref(iω_p)|²`` of the power member.
    projection : (m,) ndarray
        ``w = c / cᵀc``: innovations are projected on the noise direction.
    bandwidth : float
        ``ω_p``, rad/s.
    period : float
        Sampling period, s.
    """

    q_values: np.ndarray
    noise_gains: np.ndarray
    tracking_losses: np.ndarray
    noise_member: int
    power_member: int
    difference_gain: float
    power_transfer: float
    projection: np.ndarray
    bandwidth: float
    period: float

    @property
    def size(self) -> int:
        return int(self.q_values.size)


def _member_index(name: str, q_values: np.ndarray, q) -> int:
    q = as_real(name, q, low=0.0, low_open=True)
    k = int(np.argmin(np.abs(np.log10(q_values) - np.log10(q))))
    if abs(np.log10(q_values[k]) - np.log10(q)) > 1e-6:
        raise ValueError(f"predicted_mse_design: {name} = {q:g} is not a member of the bank "
                         f"(q_values {np.array2string(q_values, precision=3)})")
    return k


def predicted_mse_design(q_values, closed_loops, gains, C_e, period, *, disturbance_index: int,
                         noise_gains, bandwidth: float, noise_member_q: float,
                         power_member_q: float, members: str = "discrete") -> PredictedMSEDesign:
    r"""The criterion's constants from the members' designs (see the module docstring).

    Parameters
    ----------
    q_values : (K,) array_like
        The members' q, strictly increasing.
    closed_loops : (K, n, n) array_like
        ``F_j = A_e − L_j C_e`` (continuous, Hurwitz).
    gains : (K, n, m) array_like
        ``L_j``.
    C_e : (m, n) array_like
        Extended output matrix.
    period : float
        Sampling period ``T`` of (4.10), s.
    disturbance_index : int
        Row of ``d`` in the extended state (0-based; one unknown input).
    noise_gains : (m,) array_like
        ``C_h`` of (2.44).
    bandwidth : float
        ``ω_p``, rad/s: the frequency at which the tracking loss is taken (≈ π / pulse length).
    noise_member_q, power_member_q : float
        q of the member that measures the noise (a high q: its innovation is nearly white)
        and of the one that measures the disturbance power (a moderate q: little noise).
    members : {"discrete", "continuous"}
        ``"discrete"``: ZOH members (4.10), sampled every ``period``.  ``"continuous"``:
        continuous members (2.9) whose measurement noise is held over ``period`` (Drake's
        ``RandomSource``) and whose innovation is read at the hold instants; ``s_j`` and
        ``|T_ref|²`` are the same (the hold makes the noise path exactly the ZOH one at those
        instants), ``κ`` is :func:`sampled_difference_noise_gain`.

    Raises
    ------
    ValueError, DimensionError
        Shapes that do not match, q not increasing, a member q not in the bank, a closed loop
        that is not Hurwitz.
    """
    q = as_vector("q_values", q_values)
    if q.size < 2 or np.any(np.diff(q) <= 0) or np.any(q <= 0):
        raise ValueError(f"predicted_mse_design: q_values must be positive and strictly increasing "
                         f"with at least 2 members, got {q.tolist()}")
    F = np.asarray(closed_loops, dtype=float)
    Lg = np.asarray(gains, dtype=float)
    if F.ndim != 3 or F.shape[0] != q.size or F.shape[1] != F.shape[2]:
        raise DimensionError(f"predicted_mse_design: closed_loops must have shape ({q.size}, n, n), "
                             f"got {F.shape}")
    n = F.shape[1]
    if Lg.ndim != 3 or Lg.shape[:2] != (q.size, n):
        raise DimensionError(f"predicted_mse_design: gains must have shape ({q.size}, {n}, m), got {Lg.shape}")
    m = Lg.shape[2]
    C_e = as_matrix("C_e", C_e, rows=m, cols=n, rows_meaning="measurements", cols_meaning="extended states")
    c = as_vector("noise_gains", noise_gains, m, meaning="one C_h entry per measurement")
    T = as_real("period", period, low=0.0, low_open=True)
    w_p = as_real("bandwidth", bandwidth, low=0.0, low_open=True)
    if members not in ("discrete", "continuous"):
        raise ValueError(f"predicted_mse_design: members must be 'discrete' or 'continuous', "
                         f"got {members!r}")
    kappa_of = difference_noise_gain if members == "discrete" else sampled_difference_noise_gain
    i = int(disturbance_index)
    if not 0 <= i < n:
        raise ValueError(f"predicted_mse_design: disturbance_index must be in [0, {n}), got {i}")
    s, b = np.empty(q.size), np.empty(q.size)
    kn = _member_index("noise_member_q", q, noise_member_q)
    kp = _member_index("power_member_q", q, power_member_q)
    kappa, t_ref = np.nan, np.nan
    for k in range(q.size):
        if np.max(np.linalg.eigvals(F[k]).real) >= 0:
            raise ValueError(f"predicted_mse_design: closed loop of member q = {q[k]:g} is not Hurwitz")
        A_d, L_d = zoh(F[k], Lg[k], T)
        s[k] = noise_gain(A_d, L_d, c, i)
        loss = _transfer_at(F[k], i, w_p)
        b[k] = abs(loss)
        if k == kn:
            kappa = kappa_of(A_d, L_d, C_e, c)
        if k == kp:
            t_ref = abs(1.0 - loss) ** 2
    return PredictedMSEDesign(q_values=q, noise_gains=s, tracking_losses=b, noise_member=kn,
                              power_member=kp, difference_gain=kappa, power_transfer=t_ref,
                              projection=c / (c @ c), bandwidth=w_p, period=T)


def _median(x: np.ndarray) -> float:
    """``numpy.median`` of a 1-D finite array, by one partial sort (the same value, less overhead)."""
    h = x.size // 2
    if x.size % 2:
        return float(np.partition(x, h)[h])
    p = np.partition(x, (h - 1, h))
    return float((p[h - 1] + p[h]) / 2)


class PredictedMSECriterion:
    r"""Online part of the criterion: ``σ̂``, ``Â²`` and ``J_j = (s_j σ̂)² + b_j² Â²``.

    Call :meth:`update` once per sample ``k`` with every member's innovation
    ``e_j(k) = y(k) − C_e ẑ_j(k)`` and disturbance estimate; then :meth:`predicted_errors`
    gives ``J`` (units of d²) and :meth:`selected` its argmin (fail-safe: member 0 until
    the noise window is full).

    The online statistics live in one flat float vector (:meth:`initial_state`, ``W + 5``
    entries: the ring buffer of ``Δs²`` (W), the number of finite samples fed, the last
    projected innovation, the EWMA of ``d̂_ref²``, ``σ̂`` and ``Â²``; every entry finite).
    The object keeps its own vector for :meth:`update` / :meth:`predicted_errors` /
    :meth:`selected`; the ``*_of`` methods and :meth:`feed` work on a vector passed in, so
    that the Drake Advanced PI-Observer keeps it in its discrete state
    (docs/decisions/predicted_mse.md).

    Parameters
    ----------
    design : PredictedMSEDesign
    noise_window : int
        ``W``, samples of the running median of ``Δs²`` (e.g. 50 ms of samples).
    power_time_constant : float, optional
        ``τ`` of the exponentially weighted mean of ``d̂_ref²``, s (≥ the sampling period);
        default 5 sampling periods (0.5 ms on the beam, a twelfth of a contact pulse).
    """

    def __init__(self, design: PredictedMSEDesign, *, noise_window: int = 501,
                 power_time_constant: float | None = None):
        if not isinstance(design, PredictedMSEDesign):
            raise TypeError(f"PredictedMSECriterion: design must be a PredictedMSEDesign, "
                            f"got {type(design).__name__}")
        if isinstance(noise_window, bool) or not isinstance(noise_window, (int, np.integer)) \
                or noise_window < 3:
            raise ValueError(f"PredictedMSECriterion: noise_window must be an int >= 3 samples, "
                             f"got {noise_window!r}")
        if power_time_constant is None:
            power_time_constant = 5 * design.period
        tau = as_real("power_time_constant", power_time_constant, low=design.period)
        self.design = design
        self.noise_window = W = int(noise_window)
        self.power_time_constant = tau
        self._a = design.period / tau
        self._s2 = design.noise_gains ** 2
        self._b2 = design.tracking_losses ** 2
        self._sigma_scale = CHI2_1_MEDIAN * design.difference_gain
        self._s_ref2 = float(design.noise_gains[design.power_member]) ** 2
        # indices of the flat state after the ring buffer
        self._seen, self._last, self._mean, self._sig, self._pow = W, W + 1, W + 2, W + 3, W + 4
        self.reset()

    # -- the flat state --------------------------------------------------------------------
    @property
    def state_size(self) -> int:
        """``W + 5``: the length of :meth:`initial_state`."""
        return self.noise_window + 5

    def initial_state(self) -> np.ndarray:
        """The online statistics of a run's start (all zero: nothing seen yet)."""
        return np.zeros(self.state_size)

    def known_of(self, st) -> bool:
        """Whether ``σ̂`` is known (the noise window is full) in the state ``st``."""
        return st[self._seen] > self.noise_window

    def feed(self, st: np.ndarray, projected_innovation: float, power_estimate: float) -> None:
        """Advance the state ``st`` in place by one sample.

        Parameters
        ----------
        st : (W + 5,) ndarray
        projected_innovation : float
            ``s(k) = wᵀ e_noise(k)``: the noise member's innovation projected on ``C_h``.
        power_estimate : float
            ``d̂_ref(k)`` of the power member.
        """
        if not (math.isfinite(projected_innovation) and math.isfinite(power_estimate)):
            return                            # a rejected sample: no evidence
        W, seen = self.noise_window, int(st[self._seen])
        if seen > 0:
            st[(seen - 1) % W] = (projected_innovation - st[self._last]) ** 2
            if seen >= W:
                st[self._sig] = math.sqrt(_median(st[:W]) / self._sigma_scale)
        st[self._seen] = seen + 1
        st[self._last] = projected_innovation
        st[self._mean] += self._a * (power_estimate ** 2 - st[self._mean])
        if seen >= W:
            noise = self._s_ref2 * st[self._sig] ** 2
            st[self._pow] = max(0.0, st[self._mean] - noise) / self.design.power_transfer

    def sigma_of(self, st) -> float:
        """``σ̂`` in the state ``st`` (NaN while the noise window is not full)."""
        return float(st[self._sig]) if self.known_of(st) else math.nan

    def power_of(self, st) -> float:
        """``Â²`` in the state ``st`` (0 while ``σ̂`` is unknown)."""
        return float(st[self._pow])

    def predicted_errors_of(self, st) -> np.ndarray:
        """``J_j = (s_j σ̂)² + b_j² Â²`` for every member (inf while ``σ̂`` is unknown)."""
        if not self.known_of(st):
            return np.full(self.design.size, np.inf)
        return self._s2 * st[self._sig] ** 2 + self._b2 * st[self._pow]

    def selected_of(self, st) -> int:
        """Index of the member with the least predicted error (0, the lowest q, until ``σ̂`` is known)."""
        if not self.known_of(st):
            return 0
        return int(np.argmin(self.predicted_errors_of(st)))

    # -- the object's own state ------------------------------------------------------------
    def reset(self) -> None:
        """Forget every online statistic (start of a run)."""
        self.state = self.initial_state()

    @property
    def sigma(self) -> float:
        """``σ̂`` (NaN while the noise window is not full)."""
        return self.sigma_of(self.state)

    @property
    def power(self) -> float:
        """``Â²``, units of d² (0 while ``σ̂`` is unknown)."""
        return self.power_of(self.state)

    def update(self, innovations, estimates) -> None:
        """Feed sample ``k``.

        Parameters
        ----------
        innovations : (K, m) array_like
            ``y(k) − C_e ẑ_j(k)`` of every member (only the noise member's row is read).
        estimates : (K,) array_like
            ``d̂_j`` of every member (only the power member's entry is read).
        """
        d = self.design
        e = np.asarray(innovations, dtype=float)
        dh = np.asarray(estimates, dtype=float).reshape(-1)
        if e.ndim != 2 or e.shape[0] != d.size or e.shape[1] != d.projection.size:
            raise DimensionError(f"PredictedMSECriterion.update: innovations must have shape "
                                 f"({d.size}, {d.projection.size}), got {e.shape}")
        if dh.size != d.size:
            raise DimensionError(f"PredictedMSECriterion.update: estimates must have {d.size} "
                                 f"entries, got {dh.size}")
        self.feed(self.state, float(d.projection @ e[d.noise_member]), float(dh[d.power_member]))

    def predicted_errors(self) -> np.ndarray:
        """``J_j = (s_j σ̂)² + b_j² Â²`` for every member (inf while ``σ̂`` is unknown)."""
        return self.predicted_errors_of(self.state)

    def selected(self) -> int:
        """Index of the member with the least predicted error (0, the lowest q, until ``σ̂`` is known)."""
        return self.selected_of(self.state)


def replay_bank(A_d, B_d, L_d, C_e, u, y, z0=None):
    r"""Run ``K`` free-running discrete PI-Observers (4.10) over sampled signals.

    ``ẑ_j(k+1) = A_d,j ẑ_j(k) + B_d u(k) + L_d,j y(k)``, all members at once.

    Parameters
    ----------
    A_d : (K, n, n);  B_d : (n, p) or (K, n, p);  L_d : (K, n, m);  C_e : (m, n)
    u : (N, p);  y : (N, m)
        Samples ``u(k), y(k)``, ``k = 0 … N−1``.
    z0 : (n,), optional
        Initial estimate of every member (default 0).

    Returns
    -------
    Z : (N + 1, K, n) ndarray
        ``ẑ_j(k)`` for ``k = 0 … N``.
    E : (N, K, m) ndarray
        Innovations ``y(k) − C_e ẑ_j(k)``.
    """
    A_d = np.asarray(A_d, float)
    K, n, _ = A_d.shape
    L_d = np.asarray(L_d, float)
    B_d = np.broadcast_to(np.asarray(B_d, float), (K, n, np.asarray(B_d).shape[-1]))
    u = np.asarray(u, float).reshape(len(u), -1)
    y = np.asarray(y, float).reshape(len(y), -1)
    if u.shape[0] != y.shape[0]:
        raise DimensionError(f"replay_bank: u and y must have one row per sample, got {u.shape} and {y.shape}")
    N = y.shape[0]
    Z = np.empty((N + 1, K, n))
    Z[0] = 0.0 if z0 is None else np.asarray(z0, float)
    Uy = np.einsum("knp,tp->tkn", B_d, u) + np.einsum("knm,tm->tkn", L_d, y)
    At = np.ascontiguousarray(np.transpose(A_d, (0, 2, 1)))
    for k in range(N):
        Z[k + 1] = np.einsum("kn,knj->kj", Z[k], At) + Uy[k]
    E = y[:, None, :] - np.einsum("mn,tkn->tkm", C_e, Z[:-1])
    return Z, E
