"""The linearizing feedback (3.3) as a Drake system, evaluated from compiled expressions."""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from .._validation import as_real, as_vector, reject_unknown
from ..efl.derivation import FeedbackLinearization
from ..errors import DivergenceError, NonFiniteError, SingularDecouplingError

__all__ = ["ExactLinearizingFeedback", "StateBoundMonitor"]

#: A Γ(x) whose σ_min/σ_max falls below this is treated as singular whatever its scale.
RCOND_TOLERANCE = 1e-12


class ExactLinearizingFeedback(LeafSystem):
    r"""Exact linearizing feedback (3.3): ``u = Γ^-1(x) (-[L_f^{r_i} h_i(x)] + v)``.

    ``x`` is the plant state (in EFL-PIO/-Lue: its estimate), ``v`` the new input of the
    linearized system (3.2) ``y_i^(r_i) = v_i + d~_i``.  ``Γ`` and the drift come from a
    :class:`~drake_pio.efl.derivation.FeedbackLinearization`, compiled once into Python
    functions (``evaluation="compiled"``, the default) or evaluated per call with
    ``Expression.Evaluate`` (``evaluation="symbolic"``, the slow reference kept for the
    bench).

    .. pydrake_system::

        name: ExactLinearizingFeedback
        input_ports:
        - plant_state
        - linearized_input
        output_ports:
        - control

    The output has direct feedthrough from both inputs (feed it from an observer, whose
    estimate has none, to avoid an algebraic loop).

    Parameters
    ----------
    efl : FeedbackLinearization
        The derivation (``n`` states, ``m`` channels).
    singular_tolerance : float, optional
        Absolute bound on ``σ_min(Γ(x))`` below which the control is refused.  Default:
        ``1e-6 σ_min(Γ(nominal_state))``.  Independently, ``σ_min/σ_max < 1e-12`` is refused.
    nominal_state : (n,) array, optional
        Where the default tolerance is taken (default: zeros).
    evaluation : {"compiled", "symbolic"}
    name : str

    Raises
    ------
    SingularDecouplingError
        At construction, when the default tolerance cannot be formed (Γ singular at the
        nominal state); during a run, when ``Γ(x)`` is near-singular — the message gives
        ``t``, ``x`` and ``σ_min``.  Never a NaN or a huge control.
    NonFiniteError
        Non-finite ``x``, ``v``, ``Γ``, drift or ``u`` during a run (system name, t, x).
    """

    def __init__(self, efl: FeedbackLinearization, *, singular_tolerance: float | None = None,
                 nominal_state=None, evaluation: str = "compiled",
                 name: str = "exact_linearizing_feedback", **kwargs):
        super().__init__()
        reject_unknown("ExactLinearizingFeedback", kwargs)
        if not isinstance(efl, FeedbackLinearization):
            raise TypeError("efl must be a drake_pio.efl.FeedbackLinearization, got "
                            f"{type(efl).__name__}")
        if evaluation not in ("compiled", "symbolic"):
            raise ValueError(f"evaluation must be 'compiled' or 'symbolic', got {evaluation!r}")
        self.efl = efl
        self.n, self.m = efl.num_states, efl.num_channels
        self.evaluation = evaluation
        if evaluation == "compiled":
            self._eval = efl.compile().decoupling_and_drift
        else:
            self._eval = efl.evaluate
        x0 = np.zeros(self.n) if nominal_state is None else \
            as_vector("nominal_state", nominal_state, self.n, meaning="states of the model")
        if singular_tolerance is None:
            G0, _ = self._eval(x0)
            s0 = self._sigma_min(G0)
            if not np.isfinite(s0) or s0 <= 0.0:
                raise SingularDecouplingError(
                    f"{name}: Γ(x) is singular at the nominal state x = {x0.tolist()} "
                    f"(σ_min = {s0:.3g}); pass singular_tolerance or another nominal_state")
            singular_tolerance = 1e-6 * s0
        self.singular_tolerance = as_real("singular_tolerance", singular_tolerance, low=0.0,
                                          low_open=True)
        self.set_name(name)
        self._x_port = self.DeclareVectorInputPort("plant_state", self.n)
        self._v_port = self.DeclareVectorInputPort("linearized_input", self.m)
        self._u_port = self.DeclareVectorOutputPort("control", BasicVector(self.m), self._calc)

    def get_plant_state_input_port(self):
        """Input ``plant_state`` (n): the state (estimate) the law is evaluated at."""
        return self._x_port

    def get_linearized_input_input_port(self):
        """Input ``linearized_input`` (m): ``v`` of (3.2)."""
        return self._v_port

    def get_control_output_port(self):
        """Output ``control`` (m): ``u`` of (3.3)."""
        return self._u_port

    def _sigma_min(self, G):
        if self.m == 1:
            return abs(float(G[0, 0]))
        if self.m == 2:
            # Closed form, stable near singularity: σ_max² = (s + sqrt(s² - 4 det²)) / 2 with
            # s = ||Γ||_F², and σ_min = |det| / σ_max (an SVD per call cost ~40 % of a
            # derivative evaluation of the spring-chain loop).
            (a, b), (c, d) = G
            det = abs(a * d - b * c)
            fro2 = a * a + b * b + c * c + d * d
            smax = math.sqrt(0.5 * (fro2 + math.sqrt(max(fro2 * fro2 - 4.0 * det * det, 0.0))))
            smin = det / smax if smax > 0 else 0.0
            return float(smin) if smax > 0 and smin / smax >= RCOND_TOLERANCE else 0.0
        s = np.linalg.svd(G, compute_uv=False)
        return float(s[-1]) if s[0] > 0 and s[-1] / s[0] >= RCOND_TOLERANCE else 0.0

    def control_at(self, x, v, t: float = float("nan")) -> np.ndarray:
        """``u`` of (3.3) at numeric ``x``, ``v`` with every check (the output's formula)."""
        x = np.asarray(x, dtype=float)
        v = np.asarray(v, dtype=float)
        G, b = self._eval(x)
        if self.m == 1:
            g = G[0, 0]
            smin = abs(g)
        else:
            smin = self._sigma_min(G) if np.all(np.isfinite(G)) else float("nan")
        if smin < self.singular_tolerance:
            raise SingularDecouplingError(
                f"{self.get_name()}: decoupling matrix Γ(x) near-singular at t = {t:.6g}, "
                f"x = {x.tolist()}: σ_min = {smin:.3g} < tolerance {self.singular_tolerance:.3g}")
        u = (v - b) / g if self.m == 1 else np.linalg.solve(G, v - b)
        # One cheap test on the hot path (NaN/inf propagate through the sum); diagnose after.
        if not math.isfinite(float(x.sum() + v.sum() + G.sum() + b.sum() + u.sum())):
            self._raise_non_finite(x, v, G, b, t)
        return u

    def _raise_non_finite(self, x, v, G, b, t):
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
            raise NonFiniteError(f"{self.get_name()}: non-finite input at t = {t}: "
                                 f"x = {x.tolist()}, v = {v.tolist()}")
        if not (np.all(np.isfinite(G)) and np.all(np.isfinite(b))):
            raise NonFiniteError(f"{self.get_name()}: Γ(x) or L_f^r h(x) non-finite at t = {t}, "
                                 f"x = {x.tolist()}")
        raise NonFiniteError(f"{self.get_name()}: non-finite control at t = {t}, "
                             f"x = {x.tolist()}")

    def _calc(self, context, output):
        u = self.control_at(self._x_port.Eval(context), self._v_port.Eval(context),
                            context.get_time())
        output.SetFromVector(u)


class StateBoundMonitor(LeafSystem):
    r"""End a simulation at once when a signal leaves ``|w_i| <= bound`` (a diverging loop).

    A per-step publish event checks the input after every integrator step and raises
    :class:`~drake_pio.errors.DivergenceError` naming the time, the channel, its value and the
    bound.  Without it a diverging EFL loop under an implicit integrator crawls in ever
    smaller steps until the wall-clock budget ends it as a ``TimeoutError``
    (docs/decisions/arm-loop.md, "State bound").

    .. pydrake_system::

        name: StateBoundMonitor
        input_ports:
        - monitored_signal

    Parameters
    ----------
    size : int
        Length of ``w``.
    bound : float
        ``> 0``, in the units of ``w``.
    labels : list of str, optional
        Channel names for the message (default ``w[0]``, ...).
    name : str
    """

    def __init__(self, size: int, bound: float, *, labels=None, name: str = "state_bound"):
        super().__init__()
        if not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"StateBoundMonitor: size must be a positive int, got {size!r}")
        self.bound = as_real("StateBoundMonitor.bound", bound, low=0.0, low_open=True)
        self.labels = list(labels) if labels is not None else [f"w[{i}]" for i in range(size)]
        if len(self.labels) != size:
            raise ValueError(f"StateBoundMonitor: {size} labels expected, got {len(self.labels)}")
        self.set_name(name)
        self._w = self.DeclareVectorInputPort("monitored_signal", int(size))
        self.DeclarePerStepPublishEvent(self._check)

    def _check(self, context):
        w = np.asarray(self._w.Eval(context), dtype=float)
        bad = np.flatnonzero(~(np.abs(w) <= self.bound))
        if bad.size:
            i = int(bad[0])
            raise DivergenceError(
                f"{self.get_name()}: diverged at t = {context.get_time():.6g} s: "
                f"|{self.labels[i]}| = {abs(w[i]):.6g} exceeds the bound {self.bound:g}")
        return EventStatus.Succeeded()
