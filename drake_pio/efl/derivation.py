"""Exact feedback linearization derived automatically with ``pydrake.symbolic``, (3.2)–(3.7).

For the input-affine class (3.1) ``x' = f(x) + g(x) u + E d``, ``y = h(x)``, ``l = m``, the
derivation computes, channel by channel,

* the Lie derivatives ``L_f^k h_i`` (footnote 6: ``L_f^0 h = h``, ``L_f^k h = ∇(L_f^{k-1} h) f``),
* the relative degree ``r_i``: the smallest ``r`` with ``L_g L_f^{r-1} h_i`` not identically zero,
* the decoupling matrix ``Γ(x)`` (3.4), row ``i`` = ``L_g L_f^{r_i-1} h_i``,
* the drift ``b(x) = [L_f^{r_i} h_i]`` and the linearizing law (3.3) ``u = Γ^-1 (-b + v)``,
* the external coordinates (3.5) ``ξ^i = [h_i, L_f h_i, …, L_f^{r_i-1} h_i]`` and the
  dimension ``n - Σ r_i`` of the internal dynamics (3.7).

"Identically zero" is decided in two steps.  **Structurally**: an expression counts as zero
when ``Expand()`` reduces it to the constant 0 once quotients with a zero numerator are
dropped (Drake differentiates a rational expression by a variable it does not contain into
``0 / pow(den, 2)``, which ``Expand()`` keeps).  **Numerically**, for ``L_g L_f^k h``: a
structurally non-zero value counts as zero when, at every sampled state where it is finite,
``|L_g φ| <= 1e-12 ‖∇φ‖ ‖g‖`` (Cauchy–Schwarz bound of the sum it is) — this catches
round-off coefficients such as ``(0.1 + 0.2 - 0.3)·x`` and identities such as
``sin² + cos² - 1``.  Whether ``Γ`` is singular is decided by evaluating it at sampled states
(SISO and MIMO alike).  The states are sampled from the model's domain: the user's
``sample_states``, else normal draws at scales 1, 10, …, 1e8 of which those where the model
is finite are kept (``log(x0 - 10)`` is then sampled on ``x0 > 10``); see
docs/decisions/own_plant.md §6.

The numpy-only design math of the per-channel observers and state feedback,
:func:`~drake_pio.design.placement.integrator_chain` (3.10) and
:func:`~drake_pio.design.placement.chain_feedback_gain` (3.12), lives in
:mod:`drake_pio.design.placement`; it is re-exported here for existing importers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import (Expression, ExpressionKind, Jacobian, MakeVectorContinuousVariable,
                              Variable, Variables)

from .._validation import as_vector, reject_unknown
from ..errors import DimensionError, SingularDecouplingError
# Re-exported from their home, design/placement.py, for existing importers.
from ..design.placement import chain_feedback_gain, chain_observer_gain, integrator_chain  # noqa: F401

__all__ = ["RelativeDegreeError", "FeedbackLinearization", "exact_feedback_linearization",
           "exact_feedback_linearization_from_system", "symbolic_dynamics"]


class RelativeDegreeError(ValueError):
    """An output has no (well-defined) relative degree: ``L_g L_f^k h_i ≡ 0`` for all ``k < n``."""


def _as_expression(e) -> Expression:
    if isinstance(e, Expression):
        return e
    if isinstance(e, Variable):
        return Expression(e)
    return Expression(float(e))


def _expression_vector(name: str, value, size: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise DimensionError(f"{name} must be a 1-D array of Expressions, got shape {arr.shape}")
    if size is not None and arr.size != size:
        raise DimensionError(f"{name} must have {size} entries, got {arr.size}")
    try:
        return np.array([_as_expression(e) for e in arr], dtype=object)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must hold pydrake.symbolic Expressions or numbers") from exc


def _without_zero_quotients(e: Expression) -> Expression:
    """``e`` rebuilt with every quotient whose numerator expands to 0 replaced by 0 (Drake's
    own operators then fold the zeros away: ``0 · a = 0``, ``a + 0 = a``)."""
    kind = e.get_kind()
    if kind in (ExpressionKind.Constant, ExpressionKind.Var, ExpressionKind.NaN):
        return e
    fn, args = e.Unapply()
    if kind == ExpressionKind.Div:
        num = _without_zero_quotients(args[0])
        if _expands_to_zero(num):
            return Expression(0.0)
        return fn(num, _without_zero_quotients(args[1]))
    if kind == ExpressionKind.IfThenElse:
        cond, a, b = args
        return fn(cond, _without_zero_quotients(a), _without_zero_quotients(b))
    return fn(*[_without_zero_quotients(a) if isinstance(a, Expression) else a for a in args])


def _expands_to_zero(e: Expression) -> bool:
    try:
        e = e.Expand()
    except RuntimeError:
        pass
    return bool(e.EqualTo(Expression(0.0)))


def is_structurally_zero(e: Expression) -> bool:
    """True when ``e`` expands to the constant 0, quotients with a zero numerator dropped (a
    structural test, see the module docstring).

    Drake cannot ``Expand()`` an expression holding ``if_then_else`` (piecewise plant laws such
    as the valve's signed orifice root); such an expression is compared unexpanded, so it
    counts as zero only when it is structurally the constant 0.
    """
    if _expands_to_zero(e):
        return True
    if e.is_polynomial():
        return False
    return _expands_to_zero(_without_zero_quotients(e))


def _is_constant_zero(e: Expression) -> bool:
    return e.get_kind() == ExpressionKind.Constant and float(e.Evaluate()) == 0.0


def _expanded(e: Expression) -> Expression:
    """``e.Expand()`` when Drake can expand it (not through ``if_then_else``), else ``e``."""
    try:
        return e.Expand()
    except RuntimeError:
        return e


def _directional(grad: np.ndarray, field: np.ndarray, field_zero: np.ndarray) -> Expression:
    """``∇φ · F`` (footnote 6: ``L_F φ = ∇φ · F``), expanded once.

    ``field_zero[k]`` is F_k's structural zero test, taken once per model; a gradient entry is
    skipped when it is the constant 0 (``Jacobian`` returns that for an absent variable).
    Cancelling terms are left to the one ``Expand`` of the sum, so no entry is expanded twice
    (the derivation's cost on polynomial models was in repeated ``Expand`` calls).
    """
    out = Expression(0.0)
    for gk, fk, zero in zip(grad, field, field_zero):
        if not zero and not _is_constant_zero(gk):
            out = out + gk * fk
    return _expanded(out)


def _lie_derivative(phi: Expression, vector_field: np.ndarray, x: np.ndarray) -> Expression:
    """``L_F φ = ∇φ · F`` (footnote 6)."""
    grad = Jacobian(np.array([phi]), x)[0]
    return _directional(grad, vector_field, [is_structurally_zero(fk) for fk in vector_field])


class _DomainSamples:
    """States sampled from the model's domain, with a numeric evaluator (module docstring).

    ``sample_states`` given: those.  Otherwise ``count`` normal draws at each of the scales
    1, 10, …, 1e8, in that order; :meth:`values` skips states where an expression is not
    finite, so a model defined on ``x0 > 10`` (or on pressures of 5e5–8e6 Pa, the cylinder of
    §4.1) is judged where it is defined.
    """

    SCALES = tuple(10.0 ** k for k in range(9))

    def __init__(self, x: np.ndarray, count: int, seed: int, sample_states=None):
        n = len(x)
        if sample_states is not None:
            S = np.asarray(sample_states, dtype=float)
            if S.ndim != 2 or S.shape[1] != n or S.shape[0] == 0:
                raise DimensionError(f"sample_states must be a (k, n) = (k, {n}) array of "
                                     f"states, k >= 1, got shape {S.shape}")
            if not np.all(np.isfinite(S)):
                raise ValueError("sample_states must be finite")
            self.states = S
            self.scales = np.ones(S.shape[0])
        else:
            rng = np.random.default_rng(seed)
            count = max(int(count), 1)
            self.states = np.vstack([scale * rng.normal(size=(count, n)) for scale in self.SCALES])
            self.scales = np.repeat(self.SCALES, count)
        self.x = list(x)

    def values(self, expressions, max_scale: float = np.inf) -> np.ndarray:
        """``(k, len(expressions))`` values at the samples drawn at scales up to ``max_scale``
        (all given ``sample_states``); rows with a non-finite entry or an evaluation error are
        dropped."""
        # Expression.Evaluate (C++) rather than compiling: each expression is evaluated at a
        # few dozen states only, where compiling a large Lie derivative costs more.
        expressions = list(expressions)
        rows = []
        for xv in self.states[self.scales <= max_scale]:
            env = {xi: float(val) for xi, val in zip(self.x, xv)}
            try:
                v = np.array([e.Evaluate(env) for e in expressions], dtype=float)
            except (RuntimeError, ValueError):   # NaN, log or sqrt outside the domain
                continue
            if np.all(np.isfinite(v)):
                rows.append(v)
        return np.array(rows).reshape(len(rows), len(expressions))


def _numerically_zero(value: Expression, grad: np.ndarray, field: np.ndarray,
                      samples: _DomainSamples) -> bool:
    """``value = ∇φ · F`` counts as zero when ``|value| <= 1e-12 ‖∇φ‖ ‖F‖`` at every sampled
    state where all three are finite (and there is at least one such state).

    States of unit scale (draws at scales up to 100) are used when the model is finite at
    any of them: a round-off coefficient such as ``5.6e-17 · x2`` is below the bound there
    but not at ``x2 ~ 1e8``.
    """
    V = samples.values([value, *grad, *field], max_scale=100.0)
    if V.shape[0] == 0:
        V = samples.values([value, *grad, *field])
    if V.shape[0] == 0:
        return False
    n = len(grad)
    bound = np.linalg.norm(V[:, 1:1 + n], axis=1) * np.linalg.norm(V[:, 1 + n:], axis=1)
    return bool(np.all(np.abs(V[:, 0]) <= 1e-12 * bound))


@dataclass(frozen=True)
class FeedbackLinearization:
    """The result of :func:`exact_feedback_linearization` (thesis (3.2)–(3.7)).

    Attributes
    ----------
    f, g, h, x : the model (n Expressions; n x m Expressions; m Expressions; n Variables).
    relative_degrees : tuple of int, ``r_i`` per output.
    lie_derivatives : tuple (per output ``i``) of tuples ``(L_f^0 h_i, …, L_f^{r_i} h_i)``
        (``r_i + 1`` Expressions each).
    decoupling_matrix : (m, m) object array of Expressions, ``Γ(x)`` (3.4).
    drift_terms : (m,) object array, ``[L_f^{r_i} h_i]`` (the first term of (3.3)).
    internal_dimension : int, ``n - Σ r_i`` (dimension of the internal dynamics (3.7)).
    last_coordinate_gradients : tuple (per output) of n Expressions, ``∇ L_f^{r_i-1} h_i`` —
        the gradient the derivation took for ``Γ`` and the drift, kept so that
        :meth:`compile` does not differentiate it again.
    """

    f: np.ndarray
    g: np.ndarray
    h: np.ndarray
    x: np.ndarray
    relative_degrees: tuple
    lie_derivatives: tuple
    decoupling_matrix: np.ndarray
    drift_terms: np.ndarray
    internal_dimension: int
    last_coordinate_gradients: tuple = field(default=(), repr=False, compare=False)
    _compiled: list = field(default_factory=list, repr=False, compare=False)

    @property
    def num_states(self) -> int:
        """``n``."""
        return len(self.x)

    @property
    def num_channels(self) -> int:
        """``m`` (inputs = outputs)."""
        return len(self.h)

    @property
    def total_relative_degree(self) -> int:
        """``r = Σ r_i``."""
        return int(sum(self.relative_degrees))

    @property
    def coordinates(self) -> np.ndarray:
        """The external coordinates (3.5), stacked channel by channel: ``Σ r_i`` Expressions
        ``[h_1, L_f h_1, …, L_f^{r_1-1} h_1, h_2, …]``."""
        return np.array([L for Ls in self.lie_derivatives for L in Ls[:-1]], dtype=object)

    def control_law(self, v=None) -> np.ndarray:
        """The linearizing law (3.3) ``u = Γ^-1(x) (-[L_f^{r_i} h_i] + v)`` as Expressions.

        ``v`` defaults to new continuous Variables ``v(0) … v(m-1)``.  ``Γ^-1`` is written out
        symbolically for ``m ≤ 2`` (scalar, or the 2 x 2 adjugate over the determinant);
        for ``m > 2`` use :meth:`compile` and evaluate numerically.
        """
        m = self.num_channels
        v = MakeVectorContinuousVariable(m, "v") if v is None else v
        v = _expression_vector("v", v, m)
        rhs = [vi - bi for vi, bi in zip(v, self.drift_terms)]
        G = self.decoupling_matrix
        if m == 1:
            return np.array([rhs[0] / G[0, 0]], dtype=object)
        if m == 2:
            det = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
            return np.array([(G[1, 1] * rhs[0] - G[0, 1] * rhs[1]) / det,
                             (-G[1, 0] * rhs[0] + G[0, 0] * rhs[1]) / det], dtype=object)
        raise NotImplementedError(
            f"symbolic Γ^-1 is only written out for m <= 2 channels, got m = {m}; "
            "use FeedbackLinearization.compile() to evaluate (3.3) numerically")

    def compile(self):
        """Compile ``Γ(x)``, the drift, the coordinates (3.5) and the gradient of the last
        coordinate of each chain into fast Python callables, once (cached).

        Returns
        -------
        drake_pio.efl.compiled.CompiledFeedbackLinearization
        """
        if not self._compiled:
            from .compiled import CompiledFeedbackLinearization
            self._compiled.append(CompiledFeedbackLinearization(self))
        return self._compiled[0]

    def evaluate(self, x_value) -> tuple[np.ndarray, np.ndarray]:
        """``(Γ(x), b(x))`` at a numeric state with ``Expression.Evaluate`` (the slow reference
        path; :meth:`compile` gives the fast one)."""
        xv = as_vector("x", x_value, self.num_states, meaning="states of the model")
        env = {xi: float(val) for xi, val in zip(self.x, xv)}
        m = self.num_channels
        G = np.array([[self.decoupling_matrix[i, j].Evaluate(env) for j in range(m)]
                      for i in range(m)])
        b = np.array([e.Evaluate(env) for e in self.drift_terms])
        return G, b


def exact_feedback_linearization(f, g, h, x, *, singular_check_points: int = 8, seed: int = 0,
                                 sample_states=None, **kwargs) -> FeedbackLinearization:
    """Derive the exact input-output linearization of ``x' = f(x) + g(x) u``, ``y = h(x)``.

    Thesis (3.2)–(3.7) (the unknown input ``E d`` of (3.1) is not part of the nominal
    derivation).

    Parameters
    ----------
    f : sequence of n ``pydrake.symbolic.Expression``
        Drift vector field.
    g : (n, m) array of Expressions (or numbers); an (n,) array is read as m = 1.
        Input vector fields ``g_1 … g_m`` (columns).
    h : sequence of m Expressions
        Outputs to be controlled (``l = m``: as many outputs as inputs).
    x : sequence of n ``pydrake.symbolic.Variable``
        The state variables ``f``, ``g``, ``h`` are written in.
    singular_check_points : int
        Number of random states drawn at each scale (1, 10, …, 1e8) at which ``L_g L_f^k h`` is
        tested numerically for zero and ``Γ`` for singularity (module docstring).
    seed : int
        Seed of those random states.
    sample_states : (k, n) array_like, optional
        States of the model's domain to test at instead of the random draws.

    Returns
    -------
    FeedbackLinearization

    Raises
    ------
    DimensionError
        Inconsistent sizes (``f`` vs ``x``, rows of ``g``, ``len(h) != m``).
    TypeError
        Entries that are not Expressions/numbers, ``x`` entries that are not Variables,
        unknown keyword arguments.
    RelativeDegreeError
        (a ``ValueError``) an output ``h_i`` with ``L_g L_f^k h_i ≡ 0`` for every
        ``k = 0 … n-1``: the input never reaches it.
    SingularDecouplingError
        ``Γ(x)`` is singular at every sampled state (structurally singular),
        or the total relative degree exceeds ``n``.
    """
    reject_unknown("exact_feedback_linearization", kwargs)
    xs = np.asarray(x, dtype=object).reshape(-1)
    if not all(isinstance(xi, Variable) for xi in xs):
        raise TypeError("x must be a sequence of pydrake.symbolic.Variable "
                        "(e.g. MakeVectorContinuousVariable(n, 'x'))")
    n = xs.size
    fs = _expression_vector("f", f, n)
    G = np.asarray(g, dtype=object)
    if G.ndim == 1:
        G = G.reshape(-1, 1)
    if G.ndim != 2 or G.shape[0] != n:
        raise DimensionError(f"g must be an (n, m) = ({n}, m) array (n = states of x), "
                             f"got shape {G.shape}")
    m = G.shape[1]
    G = np.array([[_as_expression(G[i, j]) for j in range(m)] for i in range(n)], dtype=object)
    hs = _expression_vector("h", h)
    if hs.size != m:
        raise DimensionError(f"h must have m = {m} entries (one output per input, l = m), "
                             f"got {hs.size}")
    model_vars = Variables(xs)
    for name, arr in (("f", fs), ("g", G.reshape(-1)), ("h", hs)):
        for k, e in enumerate(arr):
            extra = [str(v) for v in e.GetVariables() if not model_vars.include(v)]
            if extra:
                raise ValueError(f"{name}[{k}] depends on variables not in x: {', '.join(extra)}")

    samples = _DomainSamples(xs, singular_check_points, seed, sample_states)
    f_zero = [is_structurally_zero(e) for e in fs]
    G_zero = [[is_structurally_zero(e) for e in G[:, j]] for j in range(m)]
    degrees, lie, gamma_rows, last_grads = [], [], [], []
    for i, hi in enumerate(hs):
        chain = [hi]
        for k in range(n):
            # one gradient of L_f^k h_i serves both L_g L_f^k h_i and L_f^(k+1) h_i
            grad = Jacobian(np.array([chain[-1]]), xs)[0]
            lg = [_directional(grad, G[:, j], G_zero[j]) for j in range(m)]
            for j, e in enumerate(lg):
                if not is_structurally_zero(e) and _numerically_zero(e, grad, G[:, j], samples):
                    lg[j] = Expression(0.0)
            chain.append(_directional(grad, fs, f_zero))
            if any(not is_structurally_zero(e) for e in lg):
                degrees.append(k + 1)
                gamma_rows.append(lg)
                last_grads.append(tuple(grad))
                break
        else:
            raise RelativeDegreeError(
                f"output h[{i}] = {hi} has no relative degree: L_g L_f^k h[{i}] is identically "
                f"zero for every k = 0..{n - 1} (n = {n}); the input does not reach this output")
        lie.append(tuple(chain[: degrees[-1] + 1]))
    Gamma = np.array(gamma_rows, dtype=object)
    drift = np.array([Ls[-1] for Ls in lie], dtype=object)
    r_total = int(sum(degrees))
    if r_total > n:
        raise SingularDecouplingError(
            f"total relative degree {r_total} (r = {degrees}) exceeds n = {n}: the outputs' "
            "chains are not independent, so Γ(x) cannot be invertible on an open set")
    result = FeedbackLinearization(f=fs, g=G, h=hs, x=xs, relative_degrees=tuple(degrees),
                                   lie_derivatives=tuple(lie), decoupling_matrix=Gamma,
                                   drift_terms=drift, internal_dimension=n - r_total,
                                   last_coordinate_gradients=tuple(last_grads))
    _check_structural_rank(result, samples)
    return result


def _check_structural_rank(efl: FeedbackLinearization, samples: _DomainSamples) -> None:
    """Raise unless ``σ_min/σ_max(Γ) > 1e-10`` at one sampled state where Γ is finite."""
    m = efl.num_channels
    values = samples.values(efl.decoupling_matrix.reshape(-1))
    if values.shape[0] == 0:
        raise SingularDecouplingError(
            f"the decoupling matrix Γ(x) (3.4) is not finite at any of the "
            f"{samples.states.shape[0]} sampled states, so its regularity cannot be checked; "
            f"pass sample_states from the model's domain")
    best = 0.0
    for row in values:
        s = np.linalg.svd(row.reshape(m, m), compute_uv=False)
        ratio = s[-1] / s[0] if s[0] > 0 else 0.0
        best = max(best, ratio)
        if ratio > 1e-10:
            return
    raise SingularDecouplingError(
        f"the decoupling matrix Γ(x) (3.4) is structurally singular: σ_min/σ_max <= 1e-10 at "
        f"all {values.shape[0]} sampled states where it is finite (of "
        f"{samples.states.shape[0]}; best {best:.3g}); relative degrees "
        f"{list(efl.relative_degrees)}, rows L_g L_f^(r_i-1) h_i = "
        f"{[[str(e) for e in row] for row in efl.decoupling_matrix]}")


def _input_port_index(system, input_port) -> int:
    """The index of a vector input port of ``system`` given by index or name."""
    names = [system.get_input_port(k).get_name() for k in range(system.num_input_ports())]
    if isinstance(input_port, str):
        if input_port not in names:
            raise ValueError(f"system {system.get_name()!r} has no input port {input_port!r}; "
                             f"its input ports are {names}")
        k = names.index(input_port)
    elif isinstance(input_port, (int, np.integer)) and not isinstance(input_port, bool) \
            or type(input_port).__name__ == "InputPortIndex":
        k = int(input_port)
        if not 0 <= k < len(names):
            raise ValueError(f"input_port must be in [0, {len(names)}) for system "
                             f"{system.get_name()!r}, got {k}")
    else:
        raise TypeError(f"input_port must be a port index (int) or name (str), got "
                        f"{type(input_port).__name__} {input_port!r}")
    from pydrake.systems.framework import PortDataType
    if system.get_input_port(k).get_data_type() != PortDataType.kVectorValued:
        raise ValueError(f"input port {names[k]!r} of {system.get_name()!r} is abstract; the "
                         f"control input must be a vector port")
    return k


def _check_input_affine(name, port_name, xdot, f, g, xs, us, seed) -> None:
    """Raise unless ``ẋ(x, u) = f(x) + g(x) u`` — structurally (``∂g/∂u ≡ 0``) or, for rational
    models whose zero Drake does not reduce, at sampled ``(x, u)`` to 1e-9 relative."""
    if all(is_structurally_zero(e) for e in Jacobian(g.reshape(-1), us).reshape(-1)):
        return
    n, m = len(xs), len(us)
    samples = _DomainSamples(np.concatenate([xs, us]), 8, seed)
    V = samples.values([*xdot, *f, *g.reshape(-1)])
    if V.shape[0] == 0:
        raise ValueError(f"system {name!r}: its dynamics are not finite at any sampled state, "
                         f"so input-affinity in port {port_name!r} cannot be checked")
    for row, xu in zip(V, samples.states):
        u = xu[n:]
        xd, fv, gv = row[:n], row[n:2 * n], row[2 * n:].reshape(n, m)
        scale = np.abs(xd) + np.abs(fv) + np.abs(gv) @ np.abs(u)
        if np.any(np.abs(xd - fv - gv @ u) > 1e-9 * np.maximum(scale, 1e-300)):
            raise ValueError(f"system {name!r} is not input-affine in port {port_name!r}: "
                             f"ẋ(x, u) differs from f(x) + g(x) u at a sampled state")


def _multibody_dynamics(plant, input_port, x):
    r"""``f, g`` of a continuous ``MultibodyPlant`` from its manipulator terms, symbolically:

    .. math::  \dot q = N(q) v,\quad M(q)\,\dot v = τ_g(q) - C(q, v) v + B u

    (``CalcMassMatrix``, ``CalcBiasTerm``, ``CalcGravityGeneralizedForces``,
    ``MakeActuationMatrix`` on ``MultibodyPlant_[Expression]``; ``M^{-1}`` written out).  The
    result is checked against the plant's own time derivatives at sampled states, so terms
    these do not cover (joint damping, force elements, contact) are refused, not dropped.
    """
    name = plant.get_name()
    if plant.time_step() != 0:
        raise ValueError(f"MultibodyPlant {name!r} is discrete (time_step = "
                         f"{plant.time_step():g} s); feedback linearization needs a continuous "
                         f"plant, MultibodyPlant(0.0)")
    k = _input_port_index(plant, input_port)
    if k != int(plant.get_actuation_input_port().get_index()):
        raise ValueError(f"for a MultibodyPlant only the 'actuation' input port is supported as "
                         f"the control input, got {plant.get_input_port(k).get_name()!r}")
    import pydrake.math as drake_math
    ps = plant.ToSymbolic()
    ctx = ps.CreateDefaultContext()
    nq, nv = ps.num_positions(), ps.num_velocities()
    n = nq + nv
    xs = MakeVectorContinuousVariable(n, "x") if x is None else np.asarray(x, dtype=object)
    if len(xs) != n:
        raise DimensionError(f"x must have {n} Variables (positions and velocities of "
                             f"{name!r}), got {len(xs)}")
    q = np.array([Expression(v) for v in xs[:nq]], dtype=object)
    v = np.array([Expression(w) for w in xs[nq:]], dtype=object)
    ps.SetPositions(ctx, q)
    ps.SetVelocities(ctx, v)
    M = ps.CalcMassMatrix(ctx)
    Minv = drake_math.inv(M)
    rhs = np.array([a - b for a, b in zip(ps.CalcGravityGeneralizedForces(ctx),
                                          ps.CalcBiasTerm(ctx))], dtype=object)
    B = ps.MakeActuationMatrix()
    qdot = ps.MapVelocityToQDot(ctx, v)
    B = np.asarray(B, dtype=object).reshape(nv, -1)

    def times(A, X):   # Expression matrix product, term by term (numpy's object matmul warns)
        return np.array([[sum((A[i, k] * X[k, j] for k in range(A.shape[1])), Expression(0.0))
                          for j in range(X.shape[1])] for i in range(A.shape[0])], dtype=object)

    f = np.concatenate([np.asarray(qdot, dtype=object), times(Minv, rhs.reshape(-1, 1))[:, 0]])
    g = np.vstack([np.full((nq, B.shape[1]), Expression(0.0), dtype=object), times(Minv, B)])
    # the plant's own derivatives at sampled states (float), with a random actuation
    fctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(3):
        xv, u = rng.normal(size=n), rng.normal(size=B.shape[1])
        fctx.SetContinuousState(xv)
        plant.get_actuation_input_port().FixValue(fctx, u)
        want = plant.EvalTimeDerivatives(fctx).CopyToVector()
        env = {xi: float(val) for xi, val in zip(xs, xv)}
        got = np.array([e.Evaluate(env) for e in f]) + \
            np.array([[e.Evaluate(env) for e in row] for row in g]) @ u
        if not np.allclose(got, want, rtol=1e-9, atol=1e-9 * max(1.0, np.abs(want).max())):
            raise ValueError(
                f"MultibodyPlant {name!r} has dynamics beyond M(q) v' = τ_g - C v + B u "
                f"(joint damping, force elements or contact are not supported by the "
                f"feedback-linearization path): they differ by "
                f"{np.abs(got - want).max():.3g} at a sampled state")
    return f, g, xs


def symbolic_dynamics(system, *, input_port=0, x=None):
    """Extract ``f(x)``, ``g(x)`` of an input-affine Drake system by symbolic scalar conversion.

    Recipe of docs/decisions/pydrake.md §2: ``system.ToSymbolic()``, the continuous state set to symbolic
    variables, the chosen input port fixed to symbolic ``u``, every other vector input port
    fixed to zero (abstract ports are left alone); ``g = ∂ẋ/∂u`` with zero quotients
    dropped, ``f = ẋ|_{u=0}``; affinity in ``u`` is checked structurally or, for rational
    models (``AcrobotPlant``'s ``M^{-1}``), at sampled states.  A ``MultibodyPlant`` takes its
    own path (:func:`_multibody_dynamics`, its manipulator terms).

    Parameters
    ----------
    system : a Drake ``System`` supporting conversion to ``Expression`` (C++ systems such as
        ``pydrake.examples.PendulumPlant``, ``@TemplateSystem`` Python systems, diagrams of
        them, a continuous ``MultibodyPlant``).
    input_port : int or str, the control input port (index or name).
    x : optional n Variables to use (default ``x(0) … x(n-1)``).

    Returns
    -------
    (f, g, x) : (n,) Expressions, (n, m) Expressions, (n,) Variables.

    Raises
    ------
    TypeError
        The system does not support symbolic scalar conversion; a bad ``input_port`` type.
    ValueError
        The system has discrete state or no continuous state, is not affine in ``u``, needs
        an abstract input (e.g. geometry) to evaluate, or — a ``MultibodyPlant`` — has terms
        beyond its manipulator equation or a control port other than ``actuation``.
    """
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import PortDataType
    if isinstance(system, MultibodyPlant):
        return _multibody_dynamics(system, input_port, x)
    try:
        ss = system.ToSymbolic()
    except RuntimeError as exc:
        raise TypeError(f"system {system.get_name()!r} does not support symbolic scalar "
                        f"conversion (make it a @TemplateSystem): {exc}") from exc
    ctx = ss.CreateDefaultContext()
    n = ctx.num_continuous_states()
    if n == 0 or ctx.num_discrete_state_groups() > 0:
        raise ValueError(f"system {system.get_name()!r} must have only continuous state for "
                         f"feedback linearization; it has {n} continuous states and "
                         f"{ctx.num_discrete_state_groups()} discrete state groups")
    input_port = _input_port_index(ss, input_port)
    xs = MakeVectorContinuousVariable(n, "x") if x is None else np.asarray(x, dtype=object)
    if len(xs) != n:
        raise DimensionError(f"x must have {n} Variables (continuous states of "
                             f"{system.get_name()!r}), got {len(xs)}")
    port = ss.get_input_port(input_port)
    m = port.size()
    us = MakeVectorContinuousVariable(m, "u")
    ctx.SetContinuousState([Expression(v) for v in xs])
    abstract = []
    for k in range(ss.num_input_ports()):
        p = ss.get_input_port(k)
        if k == input_port:
            p.FixValue(ctx, [Expression(v) for v in us])
        elif p.get_data_type() != PortDataType.kVectorValued:
            abstract.append(p.get_name())
        elif not p.HasValue(ctx):
            p.FixValue(ctx, [Expression(0.0)] * p.size())
    try:
        xdot = ss.EvalTimeDerivatives(ctx).CopyToVector()
    except RuntimeError as exc:
        raise ValueError(f"system {system.get_name()!r}: its symbolic time derivatives cannot be "
                         f"evaluated (abstract input ports left unset: {abstract or 'none'}): "
                         f"{exc}") from exc
    g = np.array([[_without_zero_quotients(e) for e in row] for row in Jacobian(xdot, us)],
                 dtype=object)
    zero = {uj: Expression(0.0) for uj in us}
    f = np.array([e.Substitute(zero) for e in xdot], dtype=object)
    _check_input_affine(system.get_name(), port.get_name(), xdot, f, g, xs, us, seed=0)
    return f, g, xs


def exact_feedback_linearization_from_system(system, output, *, input_port=0,
                                             **kwargs) -> FeedbackLinearization:
    """:func:`exact_feedback_linearization` of any Drake system with symbolic scalar conversion.

    Parameters
    ----------
    system : Drake ``System`` (see :func:`symbolic_dynamics`).
    output : sequence of int, or callable
        Either indices of the continuous state that are the controlled outputs
        (``h = [x[i] for i in output]``), or a function ``output(x) -> m Expressions``.
    input_port : int or str, the control input port (other vector inputs are fixed at zero).
    **kwargs : passed on to :func:`exact_feedback_linearization`.

    Examples
    --------
    >>> from pydrake.examples import PendulumPlant
    >>> efl = exact_feedback_linearization_from_system(PendulumPlant(), [0])
    >>> efl.relative_degrees   # L_g L_f h = 1/(m l^2)
    (2,)
    """
    f, g, xs = symbolic_dynamics(system, input_port=input_port)
    if callable(output):
        h = output(xs)
    else:
        idx = [int(i) for i in np.asarray(output).reshape(-1)]
        bad = [i for i in idx if not 0 <= i < len(xs)]
        if bad:
            raise ValueError(f"output indices must be in [0, {len(xs)}) (continuous states of "
                             f"{system.get_name()!r}), got {bad}")
        h = [Expression(xs[i]) for i in idx]
    return exact_feedback_linearization(f, g, h, xs, **kwargs)
