"""Helpers for plants that must run on every Drake scalar type (float, AutoDiffXd, Expression).

docs/decisions/pydrake.md §2: never write a Python ``if`` on a value that may be symbolic; piecewise
laws (contacts, valve branches, dead zones) go through :func:`ite`.
"""

from pydrake.symbolic import Formula, if_then_else


def ite(condition, then_value, else_value):
    """``if_then_else`` for every scalar type: symbolic for a ``Formula``, a plain branch otherwise."""
    if isinstance(condition, Formula):
        return if_then_else(condition, then_value, else_value)
    return then_value if condition else else_value
