r"""Discrete-time PI-Observers — thesis §2.4.4 and (4.10); docs/decisions/export.md.

Two designs, exact for different things:

``"zoh"`` — (4.10), :func:`discretize_observer`.  The continuous closed-loop observer
``z' = (A_e - L C_e) z + [B_e, L] [u; y]`` discretised with a zero-order hold of period ``T``:

.. math::  z(k+1) = A_d z(k) + B_d u(k) + L_d y(k),\qquad
           \begin{bmatrix}A_d & [B_d\ L_d]\\ 0 & I\end{bmatrix} =
           \exp\!\left(\begin{bmatrix}A_e - L C_e & [B_e\ L]\\ 0 & 0\end{bmatrix} T\right).

It is exact only when ``u`` **and** ``y`` are constant over each sample.  ``u`` is (it is held
by the controller) but the measured ``y`` is not, and the observer's fast modes react within
the sample to the held value: the error grows with ``ρ T``, ``ρ`` the fastest pole of
``A_e - L C_e`` that the correction moved (:func:`zoh_sampling_index`).  On a
mass on a spring with a constant load at 1 ms the ``d̂`` error grows as ``√q`` (a factor 100
per factor 1e4 in q; tests/test_discrete_accuracy.py prints the table).
Since ``A_e - L C_e`` is Hurwitz, ``|eig(A_d)| < 1`` for every gain and period; at high q
``A_d ≈ 0`` (a near-deadbeat observer, as (4.10) shows).

``"riccati"`` — :func:`discrete_pi_observer`.  The predictor designed on the exact ZOH of the
extended *plant* (held ``u``, sampled ``y``): exact for a plant whose input is held and whose
unknown input is constant over the sample, whatever the sampled ``y`` does in between.  Its
weights are the sampled ones of (2.22), so its poles are the continuous PI-Observer's at the
same q as ``T → 0`` (docs/decisions/observers.md §7).  A gain lattice (the Advanced
PI-Observer's bank) is designed by :func:`lattice_discrete_designs`.

Diagnostic: :attr:`DiscreteObserver.zoh_sampling_index` ``= ρ T`` of a (4.10) design;
above :data:`ZOH_SAMPLING_INDEX_LIMIT` a discrete ``PIObserver`` built on it warns with
:class:`ZOHAccuracyWarning`.
"""

from __future__ import annotations

from dataclasses import dataclass

import warnings

import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, as_real
from ..errors import RiccatiError
from .extended import ExtendedModel, check_pi_observability, extended_model
from .riccati import (Q_MIN, _checked_q, _checked_weights, _continuation_path, _extended_weight,
                      _scaling_from)


#: ``ρ T`` above which the (4.10) design is reported as inaccurate (docs/decisions/export.md):
#: on the mass on a spring at 1 ms the constant-load error of d̂ is 0.083 % of d at ρT = 0.0215
#: (q = 1e8) and 8.3 % at ρT = 0.1 (q = 1e12), growing as (ρT)³ on that plant; 0.05 marks
#: about 1 % there.
ZOH_SAMPLING_INDEX_LIMIT = 0.05


class ZOHAccuracyWarning(UserWarning):
    """A discrete observer uses the (4.10) ZOH design with ``ρ T`` above
    :data:`ZOH_SAMPLING_INDEX_LIMIT`: its fastest mode reacts within a sample to the held
    measurement, so its estimate departs from the continuous observer's.  Use
    ``discrete_design="riccati"`` (:func:`discrete_pi_observer`), a lower q, or a shorter
    period.  Silence it with ``warnings.simplefilter("ignore", ZOHAccuracyWarning)``.
    """


@dataclass(frozen=True)
class DiscreteObserver:
    """``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)``, ``y_hat(k) = C_e z(k)``; period ``T`` (s).

    Attributes
    ----------
    method : str
        ``"zoh"`` ((4.10), :func:`discretize_observer`), ``"riccati"``
        (:func:`discrete_pi_observer`) or ``"given"`` (built by hand).
    zoh_sampling_index : float or None
        ``ρ T`` of the continuous design a ``"zoh"`` design discretised, ``ρ`` the fastest
        observer pole moved by the correction (:func:`zoh_sampling_index`; dimensionless,
        radians of that mode per sample); None for the other designs.
    """

    A_d: np.ndarray
    B_d: np.ndarray
    L_d: np.ndarray
    C_e: np.ndarray
    period: float
    method: str = "given"
    zoh_sampling_index: float | None = None

    @property
    def zoh_accurate(self) -> bool:
        """False for a ``"zoh"`` design with ``ρ T >`` :data:`ZOH_SAMPLING_INDEX_LIMIT`."""
        return self.zoh_sampling_index is None or self.zoh_sampling_index <= ZOH_SAMPLING_INDEX_LIMIT

    @property
    def spectral_radius(self) -> float:
        return float(np.abs(np.linalg.eigvals(self.A_d)).max())


def zoh(F: np.ndarray, G: np.ndarray, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation of ``x' = F x + G w`` (exact for ``w`` constant over ``period``): ``(F_d, G_d)``."""
    nx, nw = F.shape[0], G.shape[1]
    M = np.zeros((nx + nw, nx + nw))
    M[:nx, :nx] = F
    M[:nx, nx:] = G
    E = sla.expm(M * period)
    return E[:nx, :nx], E[:nx, nx:]


def _checked_period(period) -> float:
    return as_real("period", period, low=0.0, low_open=True)


#: A pole of ``A_e - L C_e`` counts as moved by the correction when its distance to the
#: nearest pole of ``A_e`` exceeds this fraction of its magnitude.
MOVED_POLE_TOLERANCE = 1e-2


def zoh_sampling_index(A_e: np.ndarray, F: np.ndarray, period: float) -> float:
    """``ρ T``: the fastest pole of ``F = A_e - L C_e`` moved by the correction, times ``T``.

    Both discrete designs contain the exact ZOH of the plant's own modes; only the dynamics
    that the correction ``L (y - C_e z)`` adds react within a sample to the held ``y``.  So
    ``ρ`` is the largest ``|λ|`` among the poles of ``F`` farther than
    :data:`MOVED_POLE_TOLERANCE` ``|λ|`` from every pole of ``A_e`` (0 when none moved):
    a stiff, uncorrected plant mode — the 2e5 rad/s mode of the FEM beam — does not count
    (docs/decisions/export.md).
    """
    open_loop = np.linalg.eigvals(A_e)
    poles = np.linalg.eigvals(F)
    dist = np.abs(poles[:, None] - open_loop[None, :]).min(axis=1)
    moved = dist > MOVED_POLE_TOLERANCE * np.abs(poles)
    return float(np.abs(poles[moved]).max() * period) if moved.any() else 0.0


def warn_if_zoh_inaccurate(disc: DiscreteObserver, name: str, *, stacklevel: int = 3) -> None:
    """Warn with :class:`ZOHAccuracyWarning` when ``disc`` is an inaccurate (4.10) design."""
    if not disc.zoh_accurate:
        warnings.warn(f"{name}: the ZOH design (4.10) has rho*T = {disc.zoh_sampling_index:.3g} "
                      f"> {ZOH_SAMPLING_INDEX_LIMIT:g} (rho = fastest observer pole moved by L: "
                      f"{disc.zoh_sampling_index / disc.period:.4g} 1/s, T = {disc.period:g} s): it "
                      f"holds y over the sample and its estimate departs from the continuous "
                      f"observer's; use discrete_design='riccati', a lower q or a shorter period",
                      ZOHAccuracyWarning, stacklevel=stacklevel)


def discretize_observer(model: ExtendedModel, L, period) -> DiscreteObserver:
    """ZOH discretisation (4.10) of the continuous PI-Observer, exact for held ``u`` and ``y``.

    Exact when ``u`` and ``y`` are constant over each sample; for a sampled ``y`` that varies
    within the sample the error grows with ``ρ T`` (module docstring), reported as
    :attr:`DiscreteObserver.zoh_sampling_index`.

    Parameters
    ----------
    model : ExtendedModel
        From :func:`~drake_pio.extended_model`.
    L : array_like, shape (n+r, m)
        Continuous observer gain (e.g. ``pi_observer_gain(...).L``).
    period : float
        Sampling period ``T_dis`` in seconds, > 0.

    Returns
    -------
    DiscreteObserver
    """
    if not isinstance(model, ExtendedModel):
        raise TypeError(f"model must be an ExtendedModel (from extended_model), got {type(model).__name__}")
    T = _checked_period(period)
    L = as_matrix("L", L, rows=model.A_e.shape[0], cols=model.m,
                  rows_meaning="extended states n+r", cols_meaning="measurements m")
    F = model.A_e - L @ model.C_e
    Fd, Gd = zoh(F, np.hstack([model.B_e, L]), T)
    p = model.B_e.shape[1]
    return DiscreteObserver(A_d=Fd, B_d=Gd[:, :p], L_d=Gd[:, p:], C_e=model.C_e, period=T,
                            method="zoh", zoh_sampling_index=zoh_sampling_index(model.A_e, F, T))


def discrete_pi_observer(A, B, C, N, q, period, V=None, Q_x=None, R=None) -> tuple[DiscreteObserver, np.ndarray]:
    r"""Discrete PI-Observer designed from the discrete Riccati equation (an option to (4.10)).

    The extended model is discretised with a ZOH, ``Φ = e^{A_e T}``, ``Γ = ∫ e^{A_e τ} dτ B_e``,
    and the predictor gain solves

    .. math::  P = Φ P Φ^T + Q_d - Φ P C_e^T (C_e P C_e^T + R_d)^{-1} C_e P Φ^T,\quad
               K = Φ P C_e^T (C_e P C_e^T + R_d)^{-1},

    giving ``z(k+1) = (Φ - K C_e) z(k) + Γ u(k) + K y(k)``: exact for the sampled plant with
    held ``u`` and ``d`` constant over the sample (no assumption on ``y`` between samples).

    Weights: the sampled counterparts of the continuous weights of (2.22),
    ``Q_d = T diag(Q_x, q I_r)`` and ``R_d = R / T`` (the white noises of the continuous design
    integrated, and the measurement averaged, over one sample), so that one q means one
    observer: the poles ``ln(λ)/T`` of the design approach those of the continuous
    PI-Observer (2.21) at the same q as ``T → 0`` (mass on a spring at q = 1e8, 1e12, T = 1 ms:
    equal to 1e-8 relative).  With ``Q_d = diag(Q_x, q I)``, ``R_d = R`` instead, the design at
    q is the continuous one at about ``q / T²`` (1e6 q at 1 ms: poles at 100 and 962 rad/s
    instead of 21.5 at q = 1e8; docs/decisions/observers.md).  Solved on a diagonally scaled
    problem with a continuation in q, and verified (residual, Schur stability).

    Returns
    -------
    (DiscreteObserver, K)
    """
    disc = discrete_pi_observer_grid(A, B, C, N, [q], period, V=V, Q_x=Q_x, R=R)[0]
    return disc, disc.L_d


def discrete_pi_observer_grid(A, B, C, N, q_values, period, V=None, Q_x=None,
                              R=None) -> list[DiscreteObserver]:
    """:func:`discrete_pi_observer` at every q of ``q_values`` — a gain lattice's riccati design.

    The weights are :func:`discrete_pi_observer`'s sampled ``Q_d = T diag(Q_x, q I)``,
    ``R_d = R / T``.  One verified discrete Riccati solve per q: the values are solved in increasing order, each
    continued from the previous solution (the scaling and continuation of
    :class:`~drake_pio.design.ObserverGainGrid`), so a 31-point lattice 1 … 1e30 costs 31
    solves plus the continuation steps between points more than a factor 100 apart.

    Parameters
    ----------
    A, B, C, N, V, Q_x, R
        As :func:`discrete_pi_observer`.
    q_values : array_like
        Design parameters in ``[1, 1e30]``, strictly increasing.
    period : float
        Sampling period ``T`` (s), > 0.

    Returns
    -------
    list of DiscreteObserver
        One per q, ``method="riccati"``, in the order of ``q_values``.

    Raises
    ------
    ValueError
        A q outside ``[1, 1e30]``, q not increasing, a period ≤ 0.
    ObservabilityError, RiccatiError
        The extended pair not observable (2.11), a solve that fails its verification.
    """
    qs = [_checked_q(q) for q in np.atleast_1d(np.asarray(q_values, dtype=float))]
    if not qs or any(b <= a for a, b in zip(qs, qs[1:])):
        raise ValueError(f"discrete_pi_observer_grid: q_values must be strictly increasing and "
                         f"not empty, got {list(qs)}")
    T = _checked_period(period)
    model = check_pi_observability(A, C, N, V)
    B_e = extended_model(A, B, C, N, V).B_e
    Phi, Gam = zoh(model.A_e, B_e, T)
    Ce = model.C_e
    Qx, Rm = _checked_weights(model, Q_x, R)
    Qx_d, R_d = T * Qx, Rm / T                 # the sampled weights (docstring)
    P, start, out = None, None, []
    for q in qs:
        path = [p for p in _continuation_path(q, start=Q_MIN if start is None else start,
                                              factor=_DISCRETE_CONTINUATION_FACTOR)
                if start is None or p > start]
        for qk in path:
            P, K = _discrete_riccati_at(Phi, Ce, _extended_weight(Qx_d, T * qk, model.r), R_d,
                                        P, qk)
        start = q
        out.append(DiscreteObserver(A_d=Phi - K @ Ce, B_d=Gam, L_d=K, C_e=Ce, period=T,
                                    method="riccati"))
    return out


#: q step of the discrete design's continuation: a decade.  On the beam at T = 1e-4 s the
#: continuous design's factor 100 failed at q = 1e24, a decade reaches 1e25
#: (docs/decisions/observers.md §7).
_DISCRETE_CONTINUATION_FACTOR = 10.0


def _discrete_riccati_at(Phi, Ce, Q, Rm, P_prev, q):
    """``(P, K)`` of the discrete PI-Observer Riccati equation at one q, solved on the problem
    scaled by ``P_prev``'s diagonal and verified (relative residual ≤ 1e-8, ``ρ(Φ - K C_e) < 1``)."""
    s = _scaling_from(P_prev, Phi.shape[0])
    Phs = Phi * (1.0 / s)[:, None] * s[None, :]
    Cs = Ce * s[None, :]
    Qs = Q / np.outer(s, s)
    try:
        Ps = sla.solve_discrete_are(Phs.T, Cs.T, Qs, Rm)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise RiccatiError(f"discrete PI-Observer Riccati equation at q = {q:g}: {e}") from e
    Ps = 0.5 * (Ps + Ps.T)
    S_inn = Cs @ Ps @ Cs.T + Rm
    Ks = Phs @ Ps @ Cs.T @ np.linalg.inv(S_inn)
    res = Phs @ Ps @ Phs.T + Qs - Ks @ S_inn @ Ks.T - Ps
    rel = np.linalg.norm(res) / max(np.linalg.norm(Ps) + np.linalg.norm(Qs), 1e-300)
    rho = np.abs(np.linalg.eigvals(Phs - Ks @ Cs)).max()
    if not rel <= 1e-8 or not rho < 1:
        raise RiccatiError(f"discrete PI-Observer Riccati equation at q = {q:g}: relative "
                           f"residual {rel:.3g}, spectral radius {rho:.6g}")
    return Ps * np.outer(s, s), Ks * s[:, None]


#: The discrete designs by name (``discrete_design=`` of the discrete observers).
DISCRETE_DESIGNS = ("zoh", "riccati")


def checked_discrete_design(design, name: str) -> str:
    """``design`` if it is one of :data:`DISCRETE_DESIGNS`, else a ``ValueError`` naming ``name``."""
    if not isinstance(design, str) or design not in DISCRETE_DESIGNS:
        raise ValueError(f"{name}: discrete_design must be one of {DISCRETE_DESIGNS}, got {design!r}")
    return design


def lattice_discrete_designs(model: ExtendedModel, gains, q_values, period, design: str = "zoh", *,
                             Q_x=None, R=None) -> list[DiscreteObserver]:
    """The discrete observer of every point of a gain lattice (the Advanced PI-Observer's bank).

    Parameters
    ----------
    model : ExtendedModel
        The plant's extended model (2.5)–(2.8).
    gains : sequence of (n+r, m) arrays
        The continuous gains ``L(q_j)`` of the lattice (``ObserverGainGrid.gains[j].L``).
    q_values : array_like
        The lattice's q, increasing, one per gain.
    period : float
        ``T`` (s), > 0.
    design : {"zoh", "riccati"}
        ``"zoh"``: (4.10) of each ``L(q_j)`` (:func:`discretize_observer`), exact for ``u``
        and ``y`` held over the sample; ``"riccati"``: :func:`discrete_pi_observer_grid` at
        the same q and weights, exact for a held ``u`` and ``d`` constant over the sample.
    Q_x, R : array_like, optional
        The weights of (2.22) the gains were designed with (used by ``"riccati"``).
    """
    design = checked_discrete_design(design, "lattice_discrete_designs")
    qv = np.asarray(q_values, dtype=float).reshape(-1)
    if len(gains) != qv.size:
        raise ValueError(f"lattice_discrete_designs: {len(gains)} gains for {qv.size} q values")
    if design == "zoh":
        return [discretize_observer(model, L, period) for L in gains]
    return discrete_pi_observer_grid(model.A, model.B, model.C, model.N, qv, period, V=model.V,
                                     Q_x=Q_x, R=R)


def warn_if_lattice_zoh_inaccurate(designs, q_values, name: str, *, stacklevel: int = 3) -> None:
    """One :class:`ZOHAccuracyWarning` for a lattice of (4.10) designs with ``ρ T`` above
    :data:`ZOH_SAMPLING_INDEX_LIMIT` at some points, naming how many, from which q, and the
    worst q with its ``ρ T``; nothing when every point is accurate (or not a ``"zoh"`` design)."""
    qv = np.asarray(q_values, dtype=float).reshape(-1)
    bad = [j for j, d in enumerate(designs) if not d.zoh_accurate]
    if not bad:
        return
    worst = max(bad, key=lambda j: designs[j].zoh_sampling_index)
    warnings.warn(f"{name}: the ZOH design (4.10) has rho*T > {ZOH_SAMPLING_INDEX_LIMIT:g} at "
                  f"{len(bad)} of {len(designs)} lattice points (the lowest at q = {qv[bad[0]]:g}); worst "
                  f"rho*T = {designs[worst].zoh_sampling_index:.3g} at q = {qv[worst]:g} "
                  f"(T = {designs[worst].period:g} s): those members hold y over the sample and "
                  f"depart from the continuous observers; use discrete_design='riccati', a "
                  f"narrower q_range or a shorter period", ZOHAccuracyWarning,
                  stacklevel=stacklevel)
