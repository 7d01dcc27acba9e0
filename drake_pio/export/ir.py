r"""The one intermediate description both back ends generate from (docs/decisions/export.md).

A :class:`Program` is a discrete observer's update written once: its constant tables
(the matrices of (4.10) or of the discrete Riccati design, the API-Observer's gain lattice),
its state variables with their initial values, and its step — a short list of statements
in a tiny imperative language (assignment, counted ``for``, ``if``, ``while``) over scalars
and arrays of at most two dimensions.  :mod:`drake_pio.export.c` renders it as C99 and
:mod:`drake_pio.export.structured_text` as IEC 61131-3 Structured Text; neither back end
knows any observer, so the two cannot drift apart.

Indices are 0-based in both back ends (Structured Text arrays are declared ``[0..n-1]``).
Arrays of size 0 (no known input, ``p = 0``) are not declared at all; a program must not
read them (the builders drop the loops over them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("real", "int", "bool")
ROLES = ("const", "state", "local", "input")


# --------------------------------------------------------------------------- expressions
@dataclass(frozen=True)
class Num:
    """A literal of kind ``"real"``, ``"int"`` or ``"bool"``."""

    value: float | int | bool
    kind: str = "real"


@dataclass(frozen=True)
class Ref:
    """A variable, or one element of an array variable (``index`` of 1 or 2 expressions)."""

    name: str
    index: tuple = ()

    def __getitem__(self, idx):
        idx = idx if isinstance(idx, tuple) else (idx,)
        return Ref(self.name, tuple(_expr(i) for i in idx))


@dataclass(frozen=True)
class Bin:
    """``a op b``; ``op`` in ``+ - * / < <= > >= == != and or``."""

    op: str
    a: object
    b: object


@dataclass(frozen=True)
class Not:
    a: object


@dataclass(frozen=True)
class IsFinite:
    """True when the real ``a`` is neither NaN nor infinite."""

    a: object


@dataclass(frozen=True)
class Call:
    """``fn(a)`` of a real: ``"sqrt"`` (the IEEE 754 square root) or ``"pow2"`` (``a ** 2`` as
    Python and numpy compute it on scalars: libm's ``pow(a, 2)``, which is not always the
    rounded ``a * a``; docs/decisions/export.md)."""

    fn: str
    a: object


FUNCTIONS = ("sqrt", "pow2")


def call(fn: str, a) -> Call:
    if fn not in FUNCTIONS:
        raise ValueError(f"IR function must be one of {FUNCTIONS}, got {fn!r}")
    return Call(fn, _expr(a))


BIN_OPS = ("+", "-", "*", "/", "<", "<=", ">", ">=", "==", "!=", "and", "or")


def _expr(x):
    if isinstance(x, (Num, Ref, Bin, Not, IsFinite, Call)):
        return x
    if isinstance(x, bool):
        return Num(x, "bool")
    if isinstance(x, (int, np.integer)):
        return Num(int(x), "int")
    if isinstance(x, (float, np.floating)):
        return Num(float(x), "real")
    raise TypeError(f"not an IR expression: {x!r}")


def add(a, b):
    return Bin("+", _expr(a), _expr(b))


def sub(a, b):
    return Bin("-", _expr(a), _expr(b))


def mul(a, b):
    return Bin("*", _expr(a), _expr(b))


def div(a, b):
    return Bin("/", _expr(a), _expr(b))


def cmp(op, a, b):
    return Bin(op, _expr(a), _expr(b))


def both(a, b):
    return Bin("and", _expr(a), _expr(b))


def either(a, b):
    return Bin("or", _expr(a), _expr(b))


# --------------------------------------------------------------------------- statements
@dataclass(frozen=True)
class Assign:
    target: Ref
    value: object


@dataclass(frozen=True)
class For:
    """``for var in 0 .. stop-1`` (``stop`` an int > 0 or an int expression ≥ 1)."""

    var: str
    stop: object
    body: tuple


@dataclass(frozen=True)
class If:
    cond: object
    then: tuple
    orelse: tuple = ()


@dataclass(frozen=True)
class While:
    cond: object
    body: tuple


def let(target: Ref, value) -> Assign:
    return Assign(target, _expr(value))


def loop(var: str, stop, *body) -> tuple:
    """A counted loop; no statement at all when ``stop`` is the int 0."""
    if isinstance(stop, (int, np.integer)) and int(stop) == 0:
        return ()
    return (For(var, _expr(stop), _flat(body)),)


def when(cond, then, orelse=()) -> If:
    return If(_expr(cond), _flat(then), _flat(orelse))


def repeat_while(cond, *body) -> While:
    return While(_expr(cond), _flat(body))


def _flat(stmts) -> tuple:
    out = []
    for s in stmts:
        if isinstance(s, (tuple, list)):
            out.extend(_flat(s))
        else:
            out.append(s)
    return tuple(out)


# --------------------------------------------------------------------------- variables, program
@dataclass(frozen=True)
class Variable:
    """A constant table, a state variable, a local or an input; ``shape`` () for a scalar."""

    name: str
    kind: str
    shape: tuple
    role: str
    value: np.ndarray | None = None          # constants: the table; states: the initial value
    doc: str = ""

    @property
    def size(self) -> int:
        return int(np.prod(self.shape)) if self.shape else 1


@dataclass(frozen=True)
class Program:
    """A discrete observer's update as constant tables + state + step statements.

    Attributes
    ----------
    title : str
        One line naming the observer and its design (put in the generated headers).
    description : tuple of str
        Lines documenting semantics (policy, what the estimate equals), copied into both
        outputs as comments.
    n, r, nu, ny : int
        States, unknown inputs, known inputs, measurements; ``nz = n + r``.
    variables : tuple of Variable
        Inputs ``u`` (absent when ``nu = 0``) and ``y``, constants, states, locals.
    body : tuple
        The step: statements executed once per sample with ``u(k), y(k)``.
    estimate : str
        The state array (``nz`` reals) holding ``[x_hat; d_hat]`` after the step.
    design_parameter : expression
        The current ``q`` (a constant, or a lattice table indexed by a state).
    outputs : tuple of (name, expression, doc)
        Further scalar outputs after the step (the virtual sensor's ``position``): C
        ``double <prefix>_<name>(const <prefix>_state *s)``, a Structured Text ``VAR_OUTPUT``.
    """

    title: str
    description: tuple
    n: int
    r: int
    nu: int
    ny: int
    variables: tuple
    body: tuple
    estimate: str
    design_parameter: object
    outputs: tuple = ()

    @property
    def nz(self) -> int:
        return self.n + self.r

    def of_role(self, role: str) -> list:
        """The variables of ``role`` that are not empty; constants and locals only when the
        program reads or writes them (a builder may declare more, and C rejects an unused
        ``static const`` under ``-Werror``)."""
        used = self.used_names() if role in ("const", "local") else None
        return [v for v in self.variables if v.role == role and v.size > 0
                and (used is None or v.name in used)]

    def used_names(self) -> set:
        """Names of the variables the step, the design parameter or an output refers to."""
        extra = [self.design_parameter, *(v for _, v, _ in self.outputs)]
        return {e.name for e in self.expressions(extra) if isinstance(e, Ref)}

    def variable(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(name)

    def constants(self) -> dict:
        """Name → table of every constant (what both back ends must carry)."""
        return {v.name: np.asarray(v.value) for v in self.of_role("const")}

    def expressions(self, extra=()):
        """Every expression of the step (and of ``extra``) with its sub-expressions, depth first."""
        def sub(e):
            yield e
            if isinstance(e, Bin):
                yield from sub(e.a)
                yield from sub(e.b)
            elif isinstance(e, (Not, IsFinite, Call)):
                yield from sub(e.a)
            elif isinstance(e, Ref):
                for i in e.index:
                    yield from sub(i)

        def walk(stmts):
            for s in stmts:
                if isinstance(s, Assign):
                    yield from sub(s.target)
                    yield from sub(s.value)
                elif isinstance(s, For):
                    yield from sub(s.stop)
                    yield from walk(s.body)
                elif isinstance(s, If):
                    yield from sub(s.cond)
                    yield from walk(s.then)
                    yield from walk(s.orelse)
                elif isinstance(s, While):
                    yield from sub(s.cond)
                    yield from walk(s.body)
        yield from walk(self.body)
        for e in extra:
            yield from sub(e)

    def uses(self, fn: str) -> bool:
        """Whether the step calls the IR function ``fn``."""
        return any(isinstance(e, Call) and e.fn == fn for e in self.expressions())

    def locals(self) -> list:
        """The locals the step uses."""
        return self.of_role("local")

    def loop_variables(self) -> list:
        names: list = []

        def visit(stmts):
            for s in stmts:
                if isinstance(s, For):
                    if s.var not in names:
                        names.append(s.var)
                    visit(s.body)
                elif isinstance(s, If):
                    visit(s.then)
                    visit(s.orelse)
                elif isinstance(s, While):
                    visit(s.body)
        visit(self.body)
        return names


def real_literal(value: float, digits: int) -> str:
    """A real literal both C and Structured Text accept: mantissa with a point, then exponent."""
    v = float(value)
    if not np.isfinite(v):
        raise ValueError(f"cannot export the non-finite constant {v!r}")
    return f"{v:.{digits - 1}e}".replace("e", "E")
