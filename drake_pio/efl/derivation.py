"""Exact feedback linearization derived automatically with ``pydrake.symbolic``, (3.2)–(3.7).

For the input-affine class (3.1) ``x' = f(x) + g(x) u + E d``, ``y = h(x)``, ``l = m``, the
derivation computes, channel by channel,

* the Lie derivatives ``L_f^k h_i`` (footnote 6: ``L_f^0 h = h``, ``L_f^k h = ∇(L_f^{k-1} h) f``),
* the relative degree ``r_i``: the smallest ``r`` with ``L_g L_f^{r-1} h_i`` not identically zero,
* the decoupling matrix ``Γ(x)`` (3.4), row ``i`` = ``L_g L_f^{r_i-1} h_i``,
* the drift ``b(x) = [L_f^{r_i} h_i]`` and the linearizing law (3.3) ``u = Γ^-1 (-b + v)``,
* the external coordinates (3.5) ``ξ^i = [h_i, L_f h_i, …, L_f^{r_i-1} h_i]`` and the
  dimension ``n - Σ r_i`` of the internal dynamics (3.7).

"Identically zero" is decided **structurally**: an expression counts as zero when
``Expand()`` reduces it to the constant 0 (identities such as ``sin² + cos² - 1`` are not
recognised; write such models in a simplified form).  Whether ``Γ`` is structurally singular
(``m > 1``) is decided by evaluating it at random states (``Γ`` singular at every one of them).

The numpy-only design math of the per-channel observers and state feedback,
:func:`~drake_pio.design.placement.integrator_chain` (3.10) and
:func:`~drake_pio.design.placement.chain_feedback_gain` (3.12), lives in
:mod:`drake_pio.design.placement`; it is re-exported here for existing importers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import (Expression, Jacobian, MakeVectorContinuousVariable, Variable,
                              Variables)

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


def is_structurally_zero(e: Expression) -> bool:
    """True when ``e`` expands to the constant 0 (a structural test, see the module docstring).

    Drake cannot ``Expand()`` an expression holding ``if_then_else`` (piecewise plant laws such
    as the valve's signed orifice root); such an expression is compared unexpanded, so it
    counts as zero only when it is structurally the constant 0.
    """
    try:
        e = e.Expand()
    except RuntimeError:
        pass
    return bool(e.EqualTo(Expression(0.0)))


def _lie_derivative(phi: Expression, vector_field: np.ndarray, x: np.ndarray) -> Expression:
    """``L_F φ = ∇φ · F`` (footnote 6)."""
    grad = Jacobian(np.array([phi]), x)[0]
    out = Expression(0.0)
    for gk, fk in zip(grad, vector_field):
        if not is_structurally_zero(gk) and not is_structurally_zero(fk):
            out = out + gk * fk
    return out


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


def _random_states(n: int, count: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(count, n))


def exact_feedback_linearization(f, g, h, x, *, singular_check_points: int = 8, seed: int = 0,
                                 **kwargs) -> FeedbackLinearization:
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
        Number of random states (standard normal) at which ``Γ`` is evaluated to decide
        structural singularity (only when ``m > 1``).
    seed : int
        Seed of those random states.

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
        ``m > 1`` and ``Γ(x)`` is singular at every sampled state (structurally singular),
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

    degrees, lie, gamma_rows = [], [], []
    for i, hi in enumerate(hs):
        chain = [hi]
        for k in range(n):
            grad = Jacobian(np.array([chain[-1]]), xs)[0]
            lg = []
            for j in range(m):
                acc = Expression(0.0)
                for gk, Gk in zip(grad, G[:, j]):
                    if not is_structurally_zero(gk) and not is_structurally_zero(Gk):
                        acc = acc + gk * Gk
                lg.append(acc)
            if any(not is_structurally_zero(e) for e in lg):
                degrees.append(k + 1)
                gamma_rows.append(lg)
                chain.append(_lie_derivative(chain[-1], fs, xs))
                break
            chain.append(_lie_derivative(chain[-1], fs, xs))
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
                                   drift_terms=drift, internal_dimension=n - r_total)
    if m > 1:
        _check_structural_rank(result, singular_check_points, seed)
    return result


def _check_structural_rank(efl: FeedbackLinearization, points: int, seed: int) -> None:
    best = (0.0, None, None)
    for xv in _random_states(efl.num_states, max(int(points), 1), seed):
        try:
            Gv, _ = efl.evaluate(xv)
        except (RuntimeError, ValueError):
            continue
        if not np.all(np.isfinite(Gv)):
            continue
        s = np.linalg.svd(Gv, compute_uv=False)
        ratio = s[-1] / s[0] if s[0] > 0 else 0.0
        if ratio > best[0]:
            best = (ratio, xv, s)
        if ratio > 1e-10:
            return
    raise SingularDecouplingError(
        f"the decoupling matrix Γ(x) (3.4) is structurally singular: σ_min/σ_max <= 1e-10 at "
        f"all {points} random states (best {best[0]:.3g}); relative degrees "
        f"{list(efl.relative_degrees)}, rows L_g L_f^(r_i-1) h_i = "
        f"{[[str(e) for e in row] for row in efl.decoupling_matrix]}")


def symbolic_dynamics(system, *, input_port: int = 0, x=None):
    """Extract ``f(x)``, ``g(x)`` of an input-affine Drake system by symbolic scalar conversion.

    Recipe of PYDRAKE_NOTES §3: ``system.ToSymbolic()``, the continuous state set to symbolic
    variables, the chosen input port fixed to symbolic ``u``, every other vector input port
    fixed to zero; ``g = ∂ẋ/∂u``, ``f = ẋ|_{u=0}``.

    Parameters
    ----------
    system : a Drake ``System`` supporting conversion to ``Expression`` (C++ systems such as
        ``pydrake.examples.PendulumPlant``, ``@TemplateSystem`` Python systems, diagrams of them).
    input_port : int, index of the control input port.
    x : optional n Variables to use (default ``x(0) … x(n-1)``).

    Returns
    -------
    (f, g, x) : (n,) Expressions, (n, m) Expressions, (n,) Variables.

    Raises
    ------
    TypeError
        The system does not support symbolic scalar conversion.
    ValueError
        The system has discrete state or no continuous state, or is not affine in ``u``.
    """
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
    if not 0 <= input_port < ss.num_input_ports():
        raise ValueError(f"input_port must be in [0, {ss.num_input_ports()}) for system "
                         f"{system.get_name()!r}, got {input_port}")
    xs = MakeVectorContinuousVariable(n, "x") if x is None else np.asarray(x, dtype=object)
    if len(xs) != n:
        raise DimensionError(f"x must have {n} Variables (continuous states of "
                             f"{system.get_name()!r}), got {len(xs)}")
    port = ss.get_input_port(input_port)
    m = port.size()
    us = MakeVectorContinuousVariable(m, "u")
    ctx.SetContinuousState([Expression(v) for v in xs])
    for k in range(ss.num_input_ports()):
        p = ss.get_input_port(k)
        if k == input_port:
            p.FixValue(ctx, [Expression(v) for v in us])
        elif not p.HasValue(ctx):
            p.FixValue(ctx, [Expression(0.0)] * p.size())
    xdot = ss.EvalTimeDerivatives(ctx).CopyToVector()
    g = Jacobian(xdot, us)
    if any(not is_structurally_zero(e) for e in Jacobian(g.reshape(-1), us).reshape(-1)):
        raise ValueError(f"system {system.get_name()!r} is not input-affine in port "
                         f"{port.get_name()!r}: ∂ẋ/∂u depends on u")
    zero = {uj: Expression(0.0) for uj in us}
    f = np.array([e.Substitute(zero) for e in xdot], dtype=object)
    return f, g, xs


def exact_feedback_linearization_from_system(system, output, *, input_port: int = 0,
                                             **kwargs) -> FeedbackLinearization:
    """:func:`exact_feedback_linearization` of any Drake system with symbolic scalar conversion.

    Parameters
    ----------
    system : Drake ``System`` (see :func:`symbolic_dynamics`).
    output : sequence of int, or callable
        Either indices of the continuous state that are the controlled outputs
        (``h = [x[i] for i in output]``), or a function ``output(x) -> m Expressions``.
    input_port : int, index of the control input port (other inputs are fixed at zero).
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
