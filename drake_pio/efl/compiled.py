"""Compile pydrake.symbolic Expressions once into plain Python functions (fast evaluation).

:func:`compile_expressions` walks each expression tree with ``Expression.get_kind()`` and
``Expression.Unapply()``, emits straight-line Python source with common subexpressions
shared (one temporary per distinct subtree) and ``math`` functions on floats, and ``exec``s it
once.  The result is evaluated per control step at a few µs, against about 7 µs per entry
for ``Expression.Evaluate`` (measured by ``drake-pio bench``, ``drake_pio/bench/efl.py``).

Supported: constants, variables, ``+ * / pow``, ``abs exp sqrt log sin cos tan asin acos
atan atan2 sinh cosh tanh min max ceil floor`` and ``if_then_else`` with relational / and /
or / not formulas.  Anything else raises ``NotImplementedError`` at compile time (never a
silent wrong value).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from pydrake.symbolic import Expression, ExpressionKind, Formula, FormulaKind, Variable

from .._validation import as_vector

__all__ = ["compile_expressions", "CompiledFeedbackLinearization"]

_UNARY = {
    ExpressionKind.Abs: "abs", ExpressionKind.Exp: "_m.exp", ExpressionKind.Sqrt: "_m.sqrt",
    ExpressionKind.Log: "_m.log", ExpressionKind.Sin: "_m.sin", ExpressionKind.Cos: "_m.cos",
    ExpressionKind.Tan: "_m.tan", ExpressionKind.Asin: "_m.asin", ExpressionKind.Acos: "_m.acos",
    ExpressionKind.Atan: "_m.atan", ExpressionKind.Sinh: "_m.sinh",
    ExpressionKind.Cosh: "_m.cosh", ExpressionKind.Tanh: "_m.tanh",
    ExpressionKind.Ceil: "_m.ceil", ExpressionKind.Floor: "_m.floor",
}
_BINARY_FN = {ExpressionKind.Atan2: "_m.atan2", ExpressionKind.Min: "min",
              ExpressionKind.Max: "max"}
_REL = {FormulaKind.Eq: "==", FormulaKind.Neq: "!=", FormulaKind.Gt: ">",
        FormulaKind.Geq: ">=", FormulaKind.Lt: "<", FormulaKind.Leq: "<="}


class _Emitter:
    def __init__(self, var_names: dict):
        self.var_names = var_names            # Variable id -> argument name
        self.lines: list[str] = []
        self.memo: dict[tuple, str] = {}      # (to_string(), variable ids) -> temporary name

    def _tmp(self, code: str, key: tuple | None) -> str:
        name = f"t{len(self.lines)}"
        self.lines.append(f"    {name} = {code}")
        if key is not None:
            self.memo[key] = name
        return name

    #: Longest operator chain on one generated line: an expanded polynomial can have thousands
    #: of terms, and a line that long overflows the parser's recursion limit.
    CHAIN = 64

    def _chained(self, operands: list, op: str, empty: str) -> str:
        """``op``-joined operands, in partial results of at most :attr:`CHAIN` operands."""
        if not operands:
            return empty
        while len(operands) > self.CHAIN:
            operands = [self._tmp(op.join(operands[i:i + self.CHAIN]), None)
                        for i in range(0, len(operands), self.CHAIN)]
        return op.join(operands)

    def expr(self, e: Expression) -> str:
        kind = e.get_kind()
        if kind == ExpressionKind.Constant:
            return repr(float(e.Evaluate()))
        if kind == ExpressionKind.NaN:
            raise NotImplementedError("cannot compile an expression containing NaN")
        _, args = e.Unapply()
        if kind == ExpressionKind.Var:
            v = args[0]
            try:
                return self.var_names[v.get_id()]
            except KeyError:
                raise ValueError(f"expression depends on the unbound variable {v}") from None
        # Keyed by the printed subtree and the identities of its variables; the variables of
        # ``compile_expressions`` have unique names by then (it renames repeats), so two
        # Variables that share a name never share a temporary.
        key = (e.to_string(), tuple(sorted(v.get_id() for v in e.GetVariables())))
        if key in self.memo:
            return self.memo[key]
        if kind == ExpressionKind.Add:
            terms = [repr(float(args[0]))] if float(args[0]) != 0.0 else []
            terms += [self.expr(a) for a in args[1:]]
            code = self._chained(terms, " + ", "0.0")
        elif kind == ExpressionKind.Mul:
            factors = [repr(float(args[0]))] if float(args[0]) != 1.0 else []
            factors += [self.expr(a) for a in args[1:]]
            code = self._chained(factors, " * ", "1.0")
        elif kind == ExpressionKind.Div:
            code = f"{self.expr(args[0])} / {self.expr(args[1])}"
        elif kind == ExpressionKind.Pow:
            base, expo = args
            if expo.get_kind() == ExpressionKind.Constant and float(expo.Evaluate()) == 2.0:
                b = self.expr(base)
                code = f"{b} * {b}"
            else:
                code = f"{self.expr(base)} ** {self.expr(expo)}"
        elif kind in _UNARY:
            code = f"{_UNARY[kind]}({self.expr(args[0])})"
        elif kind in _BINARY_FN:
            code = f"{_BINARY_FN[kind]}({self.expr(args[0])}, {self.expr(args[1])})"
        elif kind == ExpressionKind.IfThenElse:
            cond, a, b = args
            code = f"({self.expr(a)} if {self.formula(cond)} else {self.expr(b)})"
        else:
            raise NotImplementedError(f"cannot compile expression kind {kind}: {e}")
        return self._tmp(code, key)

    def formula(self, fm: Formula) -> str:
        kind = fm.get_kind()
        if kind == FormulaKind.True_:
            return "True"
        if kind == FormulaKind.False_:
            return "False"
        _, args = fm.Unapply()
        if kind in _REL:
            return f"({self.expr(args[0])} {_REL[kind]} {self.expr(args[1])})"
        if kind == FormulaKind.And:
            return "(" + " and ".join(self.formula(a) for a in args) + ")"
        if kind == FormulaKind.Or:
            return "(" + " or ".join(self.formula(a) for a in args) + ")"
        if kind == FormulaKind.Not:
            return f"(not {self.formula(args[0])})"
        raise NotImplementedError(f"cannot compile formula kind {kind}: {fm}")


def compile_expressions(expressions: Sequence[Expression], variables: Sequence[Variable]):
    """Compile ``expressions`` into ``fn(values) -> ndarray`` (one float per expression).

    Parameters
    ----------
    expressions : sequence of ``Expression`` (or numbers).
    variables : sequence of ``Variable``; ``values`` is read in this order.

    Returns
    -------
    callable
        ``fn(values)`` with ``values`` a sequence of floats of ``len(variables)``; it returns a
        1-D float array.  ``fn.source`` holds the generated Python source.

    Raises
    ------
    NotImplementedError
        An expression kind the generator does not handle.
    ValueError
        An expression depends on a variable not in ``variables``.
    """
    variables = list(variables)
    expressions = [e if isinstance(e, Expression) else Expression(float(e)) for e in expressions]
    if len({v.get_name() for v in variables}) != len(variables):
        # Repeated names (``[Variable("x") for _ in range(n)]``): rename by position, so a
        # printed subtree identifies its variables.
        fresh = [Variable(f"_compiled_arg{k}") for k in range(len(variables))]
        rename = {v: Expression(w) for v, w in zip(variables, fresh)}
        expressions = [e.Substitute(rename) for e in expressions]
        variables = fresh
    names = {v.get_id(): f"a{k}" for k, v in enumerate(variables)}
    em = _Emitter(names)
    outs = [em.expr(e) for e in expressions]
    unpack = (", ".join(names.values()) + ("," if len(names) == 1 else "")) if names else "_"
    body = ["def _compiled(values):", f"    {unpack} = values"] if names else \
        ["def _compiled(values):"]
    body += em.lines
    body.append(f"    return _np.array([{', '.join(outs)}], dtype=float)")
    source = "\n".join(body)
    namespace = {"_m": math, "_np": np}
    exec(compile(source, "<drake_pio.efl.compiled>", "exec"), namespace)
    fn = namespace["_compiled"]
    fn.source = source
    return fn


class CompiledFeedbackLinearization:
    """Fast numeric evaluation of a :class:`~drake_pio.efl.derivation.FeedbackLinearization`.

    Built once by ``FeedbackLinearization.compile()``.  All methods take a numeric state
    ``x`` of ``n`` floats.

    Methods
    -------
    decoupling_and_drift(x) -> (Γ(x) (m, m), b(x) (m,))   — (3.4) and ``[L_f^{r_i} h_i]``
    control(x, v) -> u = Γ^-1(x) (-b(x) + v)             — (3.3), no singularity check
    coordinates(x) -> ξ(x) (Σ r_i,)                       — (3.5)
    last_coordinate_gradient(x) -> (m, n)                 — ∇ L_f^{r_i-1} h_i, so that
        ``y_i^(r_i) = ∇L_f^{r_i-1} h_i(x) · ẋ`` along any (true) trajectory.
    """

    def __init__(self, efl):
        from pydrake.symbolic import Jacobian
        self.efl = efl
        self.n, self.m = efl.num_states, efl.num_channels
        gd = list(efl.decoupling_matrix.reshape(-1)) + list(efl.drift_terms)
        self._gd = compile_expressions(gd, efl.x)
        self._xi = compile_expressions(list(efl.coordinates), efl.x)
        grads = getattr(efl, "last_coordinate_gradients", ())
        if not grads:   # a FeedbackLinearization built by hand, without the derivation's gradients
            last = np.array([Ls[-2] for Ls in efl.lie_derivatives], dtype=object)
            grads = Jacobian(last, efl.x)
        self._grad = compile_expressions(list(np.asarray(grads, dtype=object).reshape(-1)), efl.x)

    def _x(self, x):
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.n:
            as_vector("x", x, self.n, meaning="states of the model")
        return x

    def decoupling_and_drift(self, x):
        """``(Γ(x), b(x))`` as float arrays of shapes (m, m) and (m,)."""
        out = self._gd(self._x(x))
        mm = self.m * self.m
        return out[:mm].reshape(self.m, self.m), out[mm:]

    def control(self, x, v):
        """The law (3.3) ``u = Γ^-1(x) (-b(x) + v)`` (no singularity check; the feedback
        system :class:`~drake_pio.systems.efl_feedback.ExactLinearizingFeedback` checks)."""
        G, b = self.decoupling_and_drift(x)
        return np.linalg.solve(G, np.asarray(v, dtype=float).reshape(-1) - b)

    def coordinates(self, x):
        """The external coordinates ξ(x) (3.5), stacked channel by channel."""
        return self._xi(self._x(x))

    def last_coordinate_gradient(self, x):
        """``∇ L_f^{r_i-1} h_i(x)`` stacked as an (m, n) array."""
        return self._grad(self._x(x)).reshape(self.m, self.n)
