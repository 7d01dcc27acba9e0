"""What the two back ends share: rendering the :mod:`~drake_pio.export.ir` statements as text.

A back end is a subclass of :class:`Emitter` that fills in its syntax — the statement
templates, the operator spellings and a few hooks for literals and names — so the walk over
the program exists once (docs/decisions/export.md).
"""

from __future__ import annotations

from .ir import Assign, Bin, Call, For, If, IsFinite, Not, Num, Ref, While, real_literal


class Emitter:
    """Expressions and statements of a :class:`~drake_pio.export.ir.Program` as source lines.

    Subclasses set the class attributes (``str.format`` templates) and may override the
    hooks :meth:`real`, :meth:`boolean`, :meth:`name`, :meth:`index`, :meth:`finite` and
    :meth:`loop_head`, and the call templates :attr:`functions`.
    """

    #: real literal digits (17 reproduce a double, 9 a float)
    digits = 17
    #: IR operator -> the language's spelling (absent: the same)
    ops: dict = {}
    assign = "{target} = {value};"
    negation = "(!{a})"
    if_head, else_line, if_end = "if ({cond}) {{", "}} else {{", "}}"
    while_head, while_end = "while ({cond}) {{", "}}"
    for_end = "}}"

    # ----------------------------------------------------------------- hooks
    def real(self, value) -> str:
        return real_literal(value, self.digits)

    def boolean(self, value) -> str:
        return str(int(bool(value)))

    def name(self, n: str) -> str:
        return n

    def index(self, items: list) -> str:
        return "".join(f"[{i}]" for i in items)

    def finite(self, a: str) -> str:
        raise NotImplementedError

    def loop_head(self, var: str, stop) -> str:
        raise NotImplementedError

    #: IR function -> ``str.format`` template of its call
    functions: dict = {}

    # ----------------------------------------------------------------- the walk
    def expr(self, e) -> str:
        if isinstance(e, Num):
            if e.kind == "real":
                return self.real(e.value)
            if e.kind == "bool":
                return self.boolean(e.value)
            return str(int(e.value))
        if isinstance(e, Ref):
            return self.name(e.name) + (self.index([self.expr(i) for i in e.index]) if e.index else "")
        if isinstance(e, Bin):
            return f"({self.expr(e.a)} {self.ops.get(e.op, e.op)} {self.expr(e.b)})"
        if isinstance(e, Not):
            return self.negation.format(a=self.expr(e.a))
        if isinstance(e, IsFinite):
            return self.finite(self.expr(e.a))
        if isinstance(e, Call):
            return self.functions[e.fn].format(a=self.expr(e.a))
        raise TypeError(f"not an IR expression: {e!r}")

    def stmts(self, body, indent: int) -> list:
        pad, out = "    " * indent, []
        for s in body:
            if isinstance(s, Assign):
                out.append(pad + self.assign.format(target=self.expr(s.target), value=self.expr(s.value)))
            elif isinstance(s, For):
                out.append(pad + self.loop_head(s.var, s.stop))
                out += self.stmts(s.body, indent + 1)
                out.append(pad + self.for_end.format())
            elif isinstance(s, If):
                out.append(pad + self.if_head.format(cond=self.expr(s.cond)))
                out += self.stmts(s.then, indent + 1)
                if s.orelse:
                    out.append(pad + self.else_line.format())
                    out += self.stmts(s.orelse, indent + 1)
                out.append(pad + self.if_end.format())
            elif isinstance(s, While):
                out.append(pad + self.while_head.format(cond=self.expr(s.cond)))
                out += self.stmts(s.body, indent + 1)
                out.append(pad + self.while_end.format())
            else:
                raise TypeError(f"not an IR statement: {s!r}")
        return out
