"""The linearizing feedback (3.3) as a Drake system, evaluated from compiled expressions.

Scalar conversion (docs/decisions/drake-conventions.md): for ``m <= 2`` channels the law has a
symbolic form (:meth:`FeedbackLinearization.control_law`), so the system converts to
AutoDiffXd (value from the float law with all its checks, derivative from the law's Jacobian)
and to Expression (the law with the inputs substituted).  For ``m > 2`` it is float only.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.symbolic import Expression, Jacobian, MakeVectorContinuousVariable
from pydrake.systems.framework import (BasicVector, BasicVector_, EventStatus, LeafSystem,
                                       LeafSystem_)
from pydrake.systems.framework import SystemScalarConverter

from .._validation import all_finite, as_real, as_vector, reject_unknown
from ..efl.derivation import FeedbackLinearization
from ..errors import DivergenceError, NonFiniteError, SingularDecouplingError
from .conventions import ALL_SCALAR_TYPES, FLOAT_ONLY, system_ports
from .naming import apply_name, system_label

__all__ = ["ExactLinearizingFeedback", "StateBoundMonitor"]

#: A Γ(x) whose σ_min/σ_max falls below this is treated as singular whatever its scale.
RCOND_TOLERANCE = 1e-12


class _FeedbackPorts:
    """The port accessors of (3.3), shared by the float system and its conversions."""

    def get_plant_state_input_port(self):
        """Input ``plant_state`` (n): the state (estimate) the law is evaluated at."""
        return self._x_port

    def get_linearized_input_input_port(self):
        """Input ``linearized_input`` (m): ``v`` of (3.2)."""
        return self._v_port

    def get_control_output_port(self):
        """Output ``control`` (m): ``u`` of (3.3)."""
        return self._u_port


@system_ports(inputs=("plant_state", "linearized_input"), outputs=("control",))
class ExactLinearizingFeedback(_FeedbackPorts, LeafSystem):
    r"""Exact linearizing feedback (3.3): ``u = Γ^-1(x) (-[L_f^{r_i} h_i(x)] + v)``.

    ``x`` is the plant state (in EFL-PIO/-Lue: its estimate), ``v`` the new input of the
    linearized system (3.2) ``y_i^(r_i) = v_i + d~_i``.  ``Γ`` and the drift come from a
    :class:`~drake_pio.efl.derivation.FeedbackLinearization`, compiled once into Python
    functions (``evaluation="compiled"``, the default) or evaluated per call with
    ``Expression.Evaluate`` (``evaluation="symbolic"``, the slow reference kept for the
    bench).

    .. pydrake_system:: @system_ports

    The output has direct feedthrough from both inputs (feed it from an observer, whose
    estimate has none, to avoid an algebraic loop).  Scalar types: float, AutoDiffXd and
    Expression for ``m <= 2`` (the symbolic ``Γ^-1`` of
    :meth:`~drake_pio.efl.derivation.FeedbackLinearization.control_law`), float only for
    ``m > 2`` (``ToAutoDiffXd()`` then raises ``RuntimeError``); see :attr:`scalar_types`.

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
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).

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
                 nominal_state=None, evaluation: str = "compiled", name: str | None = None,
                 **kwargs):
        """Constructor of ExactLinearizingFeedback; its parameters are listed in
        help(ExactLinearizingFeedback)."""
        reject_unknown("ExactLinearizingFeedback", kwargs)
        if not isinstance(efl, FeedbackLinearization):
            raise TypeError("efl must be a drake_pio.efl.FeedbackLinearization, got "
                            f"{type(efl).__name__}")
        symbolic = efl.num_channels <= 2
        super().__init__(_scalar_converter() if symbolic else SystemScalarConverter())
        self.scalar_types = ALL_SCALAR_TYPES if symbolic else FLOAT_ONLY
        name = apply_name(self, name, "ExactLinearizingFeedback")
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
        self._x_port = self.DeclareVectorInputPort("plant_state", self.n)
        self._v_port = self.DeclareVectorInputPort("linearized_input", self.m)
        self._u_port = self.DeclareVectorOutputPort("control", BasicVector(self.m), self._calc)

    def ToAutoDiffXd(self):
        """This law on AutoDiffXd (``m <= 2``; ``RuntimeError`` otherwise)."""
        return self._to_scalar(AutoDiffXd)

    def ToSymbolic(self):
        """This law on Expression (``m <= 2``; ``RuntimeError`` otherwise)."""
        return self._to_scalar(Expression)

    def _to_scalar(self, T):
        # pydrake's own ToAutoDiffXd would wrap the Python result in a shim diagram whose
        # ports are renamed; build the converted system directly, as TemplateSystem does.
        if T.__name__ not in self.scalar_types:
            raise RuntimeError(f"System {system_label(self)} of type ExactLinearizingFeedback does "
                               f"not support scalar conversion to type {T.__name__}: m = {self.m} "
                               "channels > 2 have no symbolic Γ^-1 (3.3)")
        result = _converted_feedback(T)(self)
        result.set_name(self.get_name())
        result._HandlePostConstructionScalarConversion[float](self)
        return result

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
            smin = self._sigma_min(G) if all_finite(G) else float("nan")
        if smin < self.singular_tolerance:
            raise SingularDecouplingError(
                f"{system_label(self)}: decoupling matrix Γ(x) near-singular at t = {t:.6g}, "
                f"x = {x.tolist()}: σ_min = {smin:.3g} < tolerance {self.singular_tolerance:.3g}")
        u = (v - b) / g if self.m == 1 else np.linalg.solve(G, v - b)
        # One cheap test on the hot path (NaN/inf propagate through the sum); diagnose after.
        if not math.isfinite(float(x.sum() + v.sum() + G.sum() + b.sum() + u.sum())):
            self._raise_non_finite(x, v, G, b, t)
        return u

    def _raise_non_finite(self, x, v, G, b, t):
        if not (all_finite(x) and all_finite(v)):
            raise NonFiniteError(f"{system_label(self)}: non-finite input at t = {t}: "
                                 f"x = {x.tolist()}, v = {v.tolist()}")
        if not (all_finite(G) and all_finite(b)):
            raise NonFiniteError(f"{system_label(self)}: Γ(x) or L_f^r h(x) non-finite at t = {t}, "
                                 f"x = {x.tolist()}")
        raise NonFiniteError(f"{system_label(self)}: non-finite control at t = {t}, "
                             f"x = {x.tolist()}")

    def _calc(self, context, output):
        u = self.control_at(self._x_port.Eval(context), self._v_port.Eval(context),
                            context.get_time())
        output.SetFromVector(u)


@functools.lru_cache(maxsize=None)
def _converted_feedback(T):
    """The law (3.3) on scalar ``T`` (AutoDiffXd or Expression), made from a float instance."""

    class ConvertedLinearizingFeedback(_FeedbackPorts, LeafSystem_[T]):
        scalar_types = ALL_SCALAR_TYPES

        def __init__(self, source: ExactLinearizingFeedback):
            LeafSystem_[T].__init__(self)
            self._source = source
            n, m = source.n, source.m
            self.efl, self.n, self.m = source.efl, n, m
            v = MakeVectorContinuousVariable(m, "v")
            self._law = source.efl.control_law(v)
            self._vars = np.concatenate([source.efl.x, v])
            if T == AutoDiffXd:
                self._jacobian = Jacobian(self._law, self._vars)
            self._x_port = self.DeclareVectorInputPort("plant_state", n)
            self._v_port = self.DeclareVectorInputPort("linearized_input", m)
            self._u_port = self.DeclareVectorOutputPort("control", BasicVector_[T](m), self._calc)

        def _calc(self, context, output):
            inputs = np.concatenate([self._x_port.Eval(context), self._v_port.Eval(context)])
            if T == Expression:
                env = dict(zip(self._vars, inputs))
                output.SetFromVector(np.array([e.Substitute(env) for e in self._law]))
                return
            values = np.array([a.value() for a in inputs])
            u = self._source.control_at(values[:self.n], values[self.n:], context.get_time())
            env = dict(zip(self._vars, values))
            J = np.array([[e.Evaluate(env) for e in row] for row in self._jacobian])
            derivs = [a.derivatives() for a in inputs]
            k = max(d.size for d in derivs)
            D = np.array([d if d.size else np.zeros(k) for d in derivs]).reshape(len(derivs), k)
            du = J @ D
            output.SetFromVector(np.array([AutoDiffXd(u[i], du[i]) for i in range(self.m)]))

    return ConvertedLinearizingFeedback


def _scalar_converter() -> SystemScalarConverter:
    """Conversions float -> AutoDiffXd and float -> Expression of the law (3.3)."""
    converter = SystemScalarConverter()
    for T in (AutoDiffXd, Expression):
        cls = _converted_feedback(T)

        def make(source, cls=cls):
            result = cls(source)
            result.set_name(source.get_name())
            return result
        converter._AddConstructor[T, float](make)
    return converter


@system_ports(inputs=("monitored_signal",))
class StateBoundMonitor(LeafSystem):
    r"""End a simulation at once when a signal leaves ``|w_i| <= bound`` (a diverging loop).

    A per-step publish event checks the input after every integrator step and raises
    :class:`~drake_pio.errors.DivergenceError` naming the time, the channel, its value and the
    bound.  Without it a diverging EFL loop under an implicit integrator crawls in ever
    smaller steps until the wall-clock budget ends it as a ``TimeoutError``
    (docs/decisions/arm-loop.md, "State bound").

    .. pydrake_system:: @system_ports

    Parameters
    ----------
    size : int
        Length of ``w``.
    bound : float
        ``> 0``, in the units of ``w``.
    labels : list of str, optional
        Channel names for the message (default ``w[0]``, ...).
    name : str, optional
        System name; ``None`` (default) leaves Drake's unique default
        (docs/decisions/drake-conventions.md).
    """

    #: Float only: the check compares values (docs/decisions/drake-conventions.md).
    scalar_types = FLOAT_ONLY

    def __init__(self, size: int, bound: float, *, labels=None, name: str | None = None):
        super().__init__()
        if not isinstance(size, (int, np.integer)) or size < 1:
            raise ValueError(f"StateBoundMonitor: size must be a positive int, got {size!r}")
        self.bound = as_real("StateBoundMonitor.bound", bound, low=0.0, low_open=True)
        self.labels = list(labels) if labels is not None else [f"w[{i}]" for i in range(size)]
        if len(self.labels) != size:
            raise ValueError(f"StateBoundMonitor: {size} labels expected, got {len(self.labels)}")
        apply_name(self, name, "StateBoundMonitor")
        self._w = self.DeclareVectorInputPort("monitored_signal", int(size))
        self.DeclarePerStepPublishEvent(self._check)

    def _check(self, context):
        w = np.asarray(self._w.Eval(context), dtype=float)
        bad = np.flatnonzero(~(np.abs(w) <= self.bound))
        if bad.size:
            i = int(bad[0])
            raise DivergenceError(
                f"{system_label(self)}: diverged at t = {context.get_time():.6g} s: "
                f"|{self.labels[i]}| = {abs(w[i]):.6g} exceeds the bound {self.bound:g}")
        return EventStatus.Succeeded()
