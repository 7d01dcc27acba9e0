"""The exception family of drake_pio.

Every error names the object at fault, what was expected and what came
(docs/decisions/reliability.md).  The classes derive from the built-in exception a caller
would already catch, so ``except ValueError`` keeps working.
"""

import numpy as np


class DimensionError(ValueError):
    """A matrix or vector has the wrong shape, e.g. ``N must have 20 rows (states of A), got (19, 1)``."""


class ObservabilityError(ValueError):
    """The extended pair ``(A_e, C_e)`` is not observable (thesis (2.11)), or ``r > m``."""


class RiccatiError(np.linalg.LinAlgError):
    """A Riccati solution failed its verification (residual, Hurwitz, identity (2.31))."""


class SingularDecouplingError(RuntimeError):
    """The decoupling matrix ``Gamma(x)`` of exact feedback linearization became (near) singular."""


class NonFiniteError(FloatingPointError):
    """A simulated signal (state, derivative, output) became NaN or infinite."""


class DivergenceError(RuntimeError):
    """A simulated state left the bound its loop declares (a diverging closed loop, ended at once)."""


def error_line(error: BaseException) -> str:
    """``Type: message`` on one line (a multi-line message is joined), as the CLI prints it."""
    text = " ".join(str(error).split()) or repr(error)
    if isinstance(error, OSError) and error.filename is not None and str(error.filename) not in text:
        text = f"{text}: {error.filename}"
    return f"{type(error).__name__}: {text}"
