"""Exact feedback linearization (thesis Chapter 3, (3.2)–(3.7)) derived with pydrake.symbolic.

* :func:`exact_feedback_linearization` — relative degrees, Lie derivatives, ``Γ(x)``, drift,
  internal dimension, the law (3.3), from symbolic ``f, g, h``.
* :func:`exact_feedback_linearization_from_system` — the same from any Drake system with
  symbolic scalar conversion.
* :meth:`FeedbackLinearization.compile` — fast numeric evaluation (``compiled.py``).
* :func:`integrator_chain`, :func:`chain_feedback_gain`, :func:`chain_observer_gain` — design
  math of (3.10), (3.12), re-exported from :mod:`drake_pio.design.placement`.
"""

from .compiled import CompiledFeedbackLinearization, compile_expressions
from ..design.placement import chain_feedback_gain, chain_observer_gain, integrator_chain
from .derivation import (FeedbackLinearization, RelativeDegreeError,
                         exact_feedback_linearization, exact_feedback_linearization_from_system,
                         is_structurally_zero, symbolic_dynamics)

__all__ = ["CompiledFeedbackLinearization", "compile_expressions", "FeedbackLinearization",
           "RelativeDegreeError", "chain_feedback_gain", "chain_observer_gain", "exact_feedback_linearization",
           "exact_feedback_linearization_from_system", "integrator_chain",
           "is_structurally_zero", "symbolic_dynamics"]
