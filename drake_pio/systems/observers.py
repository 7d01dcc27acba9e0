r"""PI-Observers and Luenberger observers as Drake systems — thesis (2.9)–(2.10), §2.4.4, (4.10).

Continuous PI-Observer (2.9)–(2.10), with ``z = [x_hat; d_hat]``:

.. math::  \dot z = A_e z + B_e u + L (y - C_e z),\qquad \hat y = C_e z .

Discrete PI-Observer (``time_period = T > 0``): ``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)``,
by default the zero-order hold of the closed-loop observer (4.10) — exact for ``u`` and ``y``
held over the sample (see :func:`drake_pio.design.discretize_observer`) — or the discrete
Riccati design (``discrete_design="riccati"``).

Implementation
--------------
Each observer is a small :class:`~pydrake.systems.framework.Diagram` (a Python subclass
built with ``BuildInto``) whose core is Drake's C++ ``LinearSystem`` — the measured choice:
a lean Python ``LeafSystem`` costs ~3.3 µs of event machinery per discrete sample and
~7 µs per derivative evaluation (``drake-pio bench`` prints both), several times the
numpy arithmetic itself, while the C++ core stays within the targets.  The Python
``LeafSystem`` realisation remains available as ``implementation="python"`` with the same
ports and the same policy, and is the reference the tests compare the core with.

Non-finite measurements and inputs
----------------------------------
A NaN sample would poison a linear observer forever, a NaN derivative makes Drake's
error-controlled integrators hang, and one at the first step crashes its implicit ones.
``measurement_policy``:

``"hold"`` (default)
    A non-finite channel of ``y`` is replaced by the observer's own output ``ŷ`` for that
    channel, so its correction ``L(y - ŷ)`` is skipped and the observer holds its model
    prediction (exactly, in continuous time; for the discrete observer the replaced sample
    equals ``ŷ(k)``).  Finite channels still correct.  The output port
    ``measurement_valid`` (1.0 / 0.0 per channel) shows which samples were used; log it to
    count rejections.  A non-finite known input ``u`` cannot be held (the model needs it):
    it raises :class:`~drake_pio.errors.NonFiniteError` naming the guard, the port and
    ``t``, at the derivative evaluation or sample where it arrives.  The check is a small
    Python system with :class:`MeasurementGuard`'s rule on the core's stacked input
    ``[u; y]`` (one port evaluation and one finiteness test for both), evaluated where Drake
    evaluates the core's input (every derivative evaluation; once per sample in discrete
    time); its AutoDiffXd and
    Expression copies pass ``y`` through, so ``Linearize``, ``ToAutoDiffXd()`` and
    ``ToSymbolic()`` see the linear law.  No C++ primitive of pydrake 1.51.1 realises it:
    ``Saturation`` propagates NaN, and a stateless ``SymbolicVectorSystem`` (which can test
    ``abs(y) < inf``) aborts in ``DoCalcTimeDerivatives`` inside any diagram with continuous
    state.  Measured cost and the choice: docs/decisions/observers.md; its cost per call and the
    floor of any Python guard: docs/decisions/benchmarks.md.
``"trust"``
    No guard: the caller guarantees finite ``y`` and ``u``.  The C++ speed floor.
    :func:`~drake_pio.simulation.run_simulation` still turns a non-finite value into a
    ``NonFiniteError`` (derivative check after ``Initialize()``, state monitor); a user's own
    ``Simulator`` with an implicit integrator gets Drake's behaviour.
"""

from __future__ import annotations

from math import isfinite as _isfinite

import numpy as np
from pydrake.systems.framework import BasicVector, Diagram, DiagramBuilder, LeafSystem, LeafSystem_
from pydrake.systems.primitives import Demultiplexer, LinearSystem, Multiplexer

from .._validation import as_matrix, as_real, as_vector, reject_unknown
from ..design.discrete import (DiscreteObserver, discrete_pi_observer, discretize_observer,
                               warn_if_zoh_inaccurate)
from ..design.extended import ExtendedModel, extended_model
from ..design.riccati import pi_observer_gain
from ..errors import NonFiniteError
from .conventions import (ALL_SCALAR_TYPES, FLOAT_ONLY, define_template_system,
                          document_template_constructor, observer_ports)
from .naming import apply_name, system_label

MEASUREMENT_POLICIES = ("hold", "trust")
IMPLEMENTATIONS = ("drake", "python")


# The hold rule of measurement_policy="hold", in one place for both guards.  Measured per call
# (docs/decisions/benchmarks.md): a sum of the list is a finiteness test (NaN and inf propagate
# through it) at a fraction of np.isfinite(...).all(); a sum that overflows falls to the
# per-channel test.  It is _validation.all_finite's test written out: calling all_finite here
# cost the guard 0.3 µs per call (6.6 -> 6.9 µs), and the guard runs at every derivative
# evaluation.
def _check_known_input(system, context, u) -> None:
    """Raise :class:`~drake_pio.errors.NonFiniteError` for a non-finite known input ``u``."""
    if not _isfinite(sum(u.tolist())) and not np.isfinite(u).all():
        raise NonFiniteError(
            f"{system.GetSystemPathname()}: known input is not finite at t = "
            f"{context.get_time():.6g} s (port known_input, fed by the observer's "
            f"observed_system_input): u = {u.tolist()}")


def _held(y, yhat_port, context):
    """``y`` with each non-finite channel replaced by the estimate ``ŷ`` (read only then)."""
    if _isfinite(sum(y.tolist())):
        return y
    ok = np.isfinite(y)
    return y if ok.all() else np.where(ok, y, yhat_port.Eval(context))


def _valid(y, ones):
    """1.0 for each finite channel of ``y``, else 0.0."""
    return ones if _isfinite(sum(y.tolist())) else np.isfinite(y).astype(float)


@define_template_system("MeasurementGuard_")
def MeasurementGuard_(T):
    """Scalar-type template of :class:`MeasurementGuard` (float, AutoDiffXd, Expression)."""

    class Impl(LeafSystem_[T]):
        r"""Replace non-finite measurement channels by the observer's own output estimate.

        .. math::  y_g[i] = y[i]\ \text{if finite},\ \hat y[i]\ \text{otherwise};\qquad
                   \text{valid}[i] = 1\ \text{or}\ 0.

        A non-finite known input ``u`` (port ``known_input``) raises
        :class:`~drake_pio.errors.NonFiniteError` naming this system, the port and ``t``:
        the observer's model needs ``u``, so there is nothing to hold it with.

        Only the float instantiation checks; the AutoDiffXd and Expression ones (made by
        ``ToAutoDiffXd()``, ``ToSymbolic()``, ``Linearize``) pass ``y`` through and report
        every channel valid, so that scalar conversion sees the observer's linear law
        (docs/decisions/observers.md).

        .. pydrake_system::

            name: MeasurementGuard
            input_ports:
            - measurement
            - estimated_output
            - known_input (optional)
            output_ports:
            - guarded_measurement
            - measurement_valid

        ``known_input`` exists when ``input_size > 0``; unconnected, it is not checked.

        Parameters
        ----------
        size : int
            Number of measurement channels ``m``.
        input_size : int
            Number of known inputs ``p`` to check (0: no ``known_input`` port).
        name : str, optional
            System name; none gives Drake's unique default.
        """

        #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, size, input_size=0, name=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._size, self._input_size = int(size), int(input_size)
            self._y = self.DeclareVectorInputPort("measurement", self._size)
            self._yhat = self.DeclareVectorInputPort("estimated_output", self._size)
            self._u = (self.DeclareVectorInputPort("known_input", self._input_size)
                       if self._input_size else None)
            if T is float:
                # The output reads only the inputs (t only names the fault): narrowing its
                # prerequisites from "all sources" spares Drake's cache invalidations.
                reads = {self._y.ticket(), self._yhat.ticket()} | (
                    {self._u.ticket()} if self._u is not None else set())
                self._ones = np.ones(self._size)
                self.DeclareVectorOutputPort("guarded_measurement", self._size, self._calc_guarded,
                                             prerequisites_of_calc=reads)
                self.DeclareVectorOutputPort("measurement_valid", self._size, self._calc_valid,
                                             prerequisites_of_calc={self._y.ticket()})
            else:
                self.DeclareVectorOutputPort("guarded_measurement", self._size, self._pass_through,
                                             prerequisites_of_calc={self._y.ticket()})
                self.DeclareVectorOutputPort("measurement_valid", self._size, self._all_valid,
                                             prerequisites_of_calc={self.nothing_ticket()})
            apply_name(self, name, "MeasurementGuard")

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._size, other._input_size, converter=converter)

        def _calc_guarded(self, context, output):
            # ``known_input`` is evaluated first and HasValue asked only when that fails, so
            # an unconnected port is skipped and any other failure still propagates.
            if self._u is not None:
                try:
                    u = self._u.Eval(context)
                except Exception:
                    if self._u.HasValue(context):
                        raise
                else:
                    _check_known_input(self, context, u)
            output.SetFromVector(_held(self._y.Eval(context), self._yhat, context))

        def _calc_valid(self, context, output):
            output.SetFromVector(_valid(self._y.Eval(context), self._ones))

        def _pass_through(self, context, output):
            output.SetFromVector(self._y.Eval(context))

        def _all_valid(self, context, output):
            output.SetFromVector(np.ones(self._size))

        def get_measurement_input_port(self):
            return self._y

        def get_estimated_output_input_port(self):
            return self._yhat

        def get_known_input_input_port(self):
            if self._u is None:
                raise RuntimeError(f"{system_label(self)}: input_size is 0, so there is no "
                                   f"known_input port")
            return self._u

        def get_guarded_measurement_output_port(self):
            return self.GetOutputPort("guarded_measurement")

        def get_measurement_valid_output_port(self):
            return self.GetOutputPort("measurement_valid")

    return Impl


document_template_constructor(MeasurementGuard_)
MeasurementGuard = MeasurementGuard_[None]


@define_template_system("_CoreInputGuard_")
def _CoreInputGuard_(T):
    """The guard of a linear observer's core: :class:`MeasurementGuard`'s rule on the stacked
    input ``w = [u; y]`` the core reads, so that one port evaluation and one finiteness test
    serve both (measured: docs/decisions/observers.md §6).  Ports ``input`` (``p + m``),
    ``estimated_output`` (``m``) → ``guarded_input`` (``p + m``), ``measurement_valid``
    (``m``).  Float checks; AutoDiffXd and Expression pass ``w`` through (docs/decisions/observers.md)."""

    class Impl(LeafSystem_[T]):
        scalar_types = ALL_SCALAR_TYPES

        def _construct(self, size, input_size, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._size, self._input_size = int(size), int(input_size)
            p, n = self._input_size, self._input_size + self._size
            self._w = self.DeclareVectorInputPort("input", n)
            self._yhat = self.DeclareVectorInputPort("estimated_output", self._size)
            if T is float:
                self._ones = np.ones(self._size)
                self.DeclareVectorOutputPort("guarded_input", n, self._calc_guarded,
                                             prerequisites_of_calc={self._w.ticket(),
                                                                    self._yhat.ticket()})
                self.DeclareVectorOutputPort(
                    "measurement_valid", self._size,
                    lambda c, o: o.SetFromVector(_valid(self._w.Eval(c)[p:], self._ones)),
                    prerequisites_of_calc={self._w.ticket()})
            else:
                self.DeclareVectorOutputPort(
                    "guarded_input", n, lambda c, o: o.SetFromVector(self._w.Eval(c)),
                    prerequisites_of_calc={self._w.ticket()})
                self.DeclareVectorOutputPort(
                    "measurement_valid", self._size,
                    lambda c, o: o.SetFromVector(np.ones(self._size)),
                    prerequisites_of_calc={self.nothing_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._size, other._input_size, converter=converter)

        def _calc_guarded(self, context, output):
            w = self._w.Eval(context)
            if _isfinite(sum(w.tolist())):          # the common case: one test for u and y
                output.SetFromVector(w)
                return
            p = self._input_size
            _check_known_input(self, context, w[:p])
            output.SetFromVector(np.concatenate((w[:p], _held(w[p:], self._yhat, context))))

    return Impl


class _PythonObserverCore(LeafSystem):
    """The Python ``LeafSystem`` realisation of ``z' = F z + G w`` or ``z+ = F z + G w``; ``w = [u; y]``.

    Output ``[z; C_e z]`` depends on state only.  Used for ``implementation="python"``.
    """

    def __init__(self, F, G, C_out, time_period, z0):
        super().__init__()
        self._F, self._G, self._C_out = F, G, C_out
        nz, nw = G.shape
        self._w = self.DeclareVectorInputPort("u0", nw)
        if time_period > 0:
            self._state = self.DeclareDiscreteState(BasicVector(z0))
            self.DeclarePeriodicDiscreteUpdateEvent(time_period, 0.0, self._update)
            ticket = self.xd_ticket()
            self._read = lambda ctx: ctx.get_discrete_state(self._state).get_value()
        else:
            self.DeclareContinuousState(BasicVector(z0))
            ticket = self.xc_ticket()
            self._read = lambda ctx: ctx.get_continuous_state_vector().get_value()
        self.DeclareVectorOutputPort("y0", C_out.shape[0], self._output,
                                     prerequisites_of_calc={ticket})

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            self._F @ self._read(context) + self._G @ self._w.Eval(context))

    def _output(self, context, output):
        output.SetFromVector(self._C_out @ self._read(context))


class _PythonContinuousObserverCore(_PythonObserverCore):
    """The continuous realisation: only it overrides ``DoCalcTimeDerivatives``, which Drake
    calls on every derivative evaluation of the diagram even for a discrete system."""

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(
            self._F @ self._read(context) + self._G @ self._w.Eval(context))


class _LinearObserverDiagram(Diagram):
    """Shared wiring of every linear observer here: ``[u; y] → core → [z; ŷ] → split``."""

    def _build(self, *, F, G, C_e, n, r, p, time_period, measurement_policy, implementation,
               initial_estimate, name):
        """Wire the observer; ``name`` is the label of error messages (the system's name is set
        by :func:`~drake_pio.systems.naming.apply_name` in the constructor)."""
        if measurement_policy not in MEASUREMENT_POLICIES:
            raise ValueError(f"{name}: measurement_policy must be one of {MEASUREMENT_POLICIES}, "
                             f"got {measurement_policy!r}")
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"{name}: implementation must be one of {IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        #: The C++ core converts (the guard passes y through for AutoDiffXd/Expression); the
        #: Python core is float only (docs/decisions/drake-conventions.md).
        self.scalar_types = ALL_SCALAR_TYPES if implementation == "drake" else FLOAT_ONLY
        nz, m = n + r, C_e.shape[0]
        z0 = np.zeros(nz) if initial_estimate is None else as_vector(
            f"{name} initial_estimate", initial_estimate, nz, meaning="[x_hat0; d_hat0]")
        C_out = np.vstack([np.eye(nz), C_e])
        self._n, self._r, self._m, self._p = n, r, m, p
        self._policy = measurement_policy
        self._time_period = float(time_period)
        b = DiagramBuilder()
        if implementation == "drake":
            core = LinearSystem(A=F, B=G, C=C_out, D=np.zeros((nz + m, p + m)),
                                time_period=time_period)
            core.configure_default_state(z0)
        else:
            core_type = _PythonObserverCore if time_period > 0 else _PythonContinuousObserverCore
            core = core_type(F, G, C_out, time_period, z0)
        core = b.AddNamedSystem("observer_core", core)
        self._core = core
        split = b.AddNamedSystem("split", Demultiplexer([n] + ([r] if r else []) + [m]))
        b.Connect(core.get_output_port(0), split.get_input_port(0))
        if p:
            mux = b.AddNamedSystem("stack_u_y", Multiplexer([p, m]))
            if measurement_policy != "hold":
                b.Connect(mux.get_output_port(0), core.get_input_port(0))
            b.ExportInput(mux.get_input_port(0), "observed_system_input")
            y_sink = mux.get_input_port(1)
        else:
            y_sink = core.get_input_port(0)
        yhat_port = split.get_output_port(2 if r else 1)
        if measurement_policy == "hold" and p:
            # one guard on the core's stacked input [u; y] (docs/decisions/observers.md §6)
            guard = b.AddNamedSystem("measurement_guard", _CoreInputGuard_[float](m, p))
            b.Connect(mux.get_output_port(0), guard.GetInputPort("input"))
            b.Connect(yhat_port, guard.GetInputPort("estimated_output"))
            b.Connect(guard.GetOutputPort("guarded_input"), core.get_input_port(0))
            b.ExportInput(y_sink, "observed_system_output")
        elif measurement_policy == "hold":
            guard = b.AddNamedSystem("measurement_guard", MeasurementGuard(m, p))
            b.Connect(guard.get_guarded_measurement_output_port(), y_sink)
            b.Connect(yhat_port, guard.get_estimated_output_input_port())
            b.ExportInput(guard.get_measurement_input_port(), "observed_system_output")
        else:
            b.ExportInput(y_sink, "observed_system_output")
        b.ExportOutput(split.get_output_port(0), "estimated_state")
        if r:
            b.ExportOutput(split.get_output_port(1), "estimated_disturbance")
        b.ExportOutput(yhat_port, "estimated_output")
        if measurement_policy == "hold":
            b.ExportOutput(guard.GetOutputPort("measurement_valid"), "measurement_valid")
        b.BuildInto(self)

    @property
    def time_period(self) -> float:
        return self._time_period

    def set_initial_estimate(self, root_context, z0) -> None:
        """Set the estimate ``z0`` (``[x_hat0; d_hat0]`` for a PI-Observer) in ``root_context``.

        Call after ``SetRandomContext`` (which resets all state); to make ``z0`` the
        default that survives such resets, pass ``initial_estimate`` to the constructor.
        """
        z0 = as_vector(f"{system_label(self)} initial estimate", z0, self._n + self._r,
                       meaning="[x_hat0; d_hat0]")
        ctx = self._core.GetMyMutableContextFromRoot(root_context)
        if self._time_period > 0:
            ctx.SetDiscreteState(0, z0)
        else:
            ctx.SetContinuousState(z0)

    def get_estimate(self, root_context) -> np.ndarray:
        """The current estimate ``z`` read from ``root_context``."""
        ctx = self._core.GetMyContextFromRoot(root_context)
        if self._time_period > 0:
            return ctx.get_discrete_state(0).CopyToVector()
        return ctx.get_continuous_state_vector().CopyToVector()


def _check_period(name, time_period) -> float:
    return as_real(f"{name} time_period", time_period, low=0.0)


def _checked_discrete_design(disc, model: ExtendedModel, period: float, name: str) -> DiscreteObserver:
    if not isinstance(disc, DiscreteObserver):
        raise TypeError(f"{name}: discrete_design must be a DiscreteObserver, got {type(disc).__name__}")
    if period <= 0 or abs(disc.period - period) > 1e-12 * period:
        raise ValueError(f"{name}: discrete_design has period {disc.period:g} s but time_period is "
                         f"{period:g} s")
    nz = model.n + model.r
    as_matrix("discrete_design.A_d", disc.A_d, rows=nz, cols=nz)
    as_matrix("discrete_design.B_d", disc.B_d, rows=nz, cols=model.p)
    as_matrix("discrete_design.L_d", disc.L_d, rows=nz, cols=model.m)
    return disc


@observer_ports("pi")
class PIObserver(_LinearObserverDiagram):
    r"""Proportional-Integral-Observer (2.9)–(2.10), continuous or discrete (4.10).

    .. math::  \dot z = A_e z + B_e u + L (y - C_e z),\quad z = [\hat x; \hat d],\quad
               \hat y = C_e z

    With ``time_period = T > 0``: ``z(k+1) = A_d z(k) + B_d u(k) + L_d y(k)`` from the
    ``discrete_design`` (below).

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists when ``B`` has columns; ``measurement_valid`` with
    ``measurement_policy="hold"``.  Both inputs must be connected.  No output has direct
    feedthrough except ``measurement_valid``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Plant state matrix.
    B : array_like, shape (n, p)
        Known-input matrix (``p`` may be 0).
    C : array_like, shape (m, n)
        Measurement matrix.
    N : array_like, shape (n, r)
        Unknown-input matrix.
    L : array_like, shape (n+r, m)
        Observer gain, e.g. ``pi_observer_gain(A, C, N, q).L``.
    V : array_like, shape (r, r), optional
        Disturbance model (2.5); default 0.
    time_period : float
        0 for continuous time, else the sampling period in s.
    initial_estimate : array_like, shape (n+r,), optional
        Default estimate ``[x_hat0; d_hat0]``; zero when omitted.
    measurement_policy : {"hold", "trust"}
        What to do with non-finite measurement samples (module docstring).
    implementation : {"drake", "python"}
        C++ ``LinearSystem`` core (default) or the Python ``LeafSystem`` realisation.
    discrete_design : {"zoh", "riccati"} or DiscreteObserver
        With ``time_period > 0`` (docs/decisions/export.md):
        ``"zoh"`` (default; None means the same) — (4.10), the ZOH of the closed loop with
        ``L``, exact when ``u`` and ``y`` are constant over the sample; warns with
        :class:`~drake_pio.design.discrete.ZOHAccuracyWarning` when ``ρ T`` exceeds
        :data:`~drake_pio.design.discrete.ZOH_SAMPLING_INDEX_LIMIT`.
        ``"riccati"`` — :func:`~drake_pio.design.discrete_pi_observer` at ``q`` on the ZOH
        of the extended plant, exact for a held ``u`` and a ``d`` constant over the sample
        (``L`` is then kept only as :attr:`L`).
        A :class:`~drake_pio.design.DiscreteObserver` — these matrices; its period must
        equal ``time_period``.
    q : float, optional
        The design parameter for ``discrete_design="riccati"`` (required there), with the
        default weights ``Q_x``, ``R`` (:func:`make_pi_observer_from_q` passes its own).
    name : str, optional
        System name (shown in Graphviz); none gives Drake's unique default, as for Drake's
        own systems (docs/decisions/observers.md).

    Raises
    ------
    DimensionError, ValueError, TypeError
        Wrong shapes, non-finite entries, a negative period, an unknown option.
    """

    def __init__(self, A, B, C, N, L, V=None, time_period=0.0, *, initial_estimate=None,
                 measurement_policy="hold", implementation="drake", discrete_design="zoh",
                 q=None, name=None, **kwargs):
        super().__init__()
        reject_unknown("PIObserver", kwargs)
        name = apply_name(self, name, "PIObserver")
        T = _check_period(name, time_period)
        model = extended_model(A, B, C, N, V)
        nz = model.n + model.r
        L = as_matrix("L", L, rows=nz, cols=model.m, rows_meaning="extended states n+r",
                      cols_meaning="measurements m")
        self._model, self._L = model, L
        self._discrete = None
        if isinstance(discrete_design, str) and discrete_design == "riccati" and T > 0:
            if q is None:
                raise ValueError(f"{name}: discrete_design='riccati' needs the design parameter q")
            self._discrete = discrete_pi_observer(A, B, C, N, q, T, V=V)[0]
        elif isinstance(discrete_design, str) and discrete_design in ("zoh", "riccati") \
                or discrete_design is None:
            if T > 0:
                self._discrete = discretize_observer(model, L, T)
                warn_if_zoh_inaccurate(self._discrete, name)
        else:
            if isinstance(discrete_design, str):
                raise ValueError(f"{name}: discrete_design must be 'zoh', 'riccati' or a "
                                 f"DiscreteObserver, got {discrete_design!r}")
            self._discrete = _checked_discrete_design(discrete_design, model, T, name)
        if T > 0:
            F, G = self._discrete.A_d, np.hstack([self._discrete.B_d, self._discrete.L_d])
        else:
            F, G = model.A_e - L @ model.C_e, np.hstack([model.B_e, L])
        self._build(F=F, G=G, C_e=model.C_e, n=model.n, r=model.r, p=model.p, time_period=T,
                    measurement_policy=measurement_policy, implementation=implementation,
                    initial_estimate=initial_estimate, name=name)

    @property
    def model(self) -> ExtendedModel:
        return self._model

    @property
    def L(self) -> np.ndarray:
        """The continuous observer gain (read-only copy)."""
        return self._L.copy()

    @property
    def discrete(self) -> DiscreteObserver | None:
        """The ZOH matrices when discrete, else None."""
        return self._discrete


@observer_ports("luenberger")
class LuenbergerObserver(_LinearObserverDiagram):
    r"""Luenberger state observer, the "Lue" baseline of Chapter 3: ``x̂' = A x̂ + B u + L (y - C x̂)``.

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists when ``B`` has columns; ``measurement_valid`` with
    ``measurement_policy="hold"``.  Both inputs must be connected.  No output has direct
    feedthrough except ``measurement_valid``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        Plant state matrix.
    B : array_like, shape (n, p), or None
        Known-input matrix (``p`` may be 0).
    C : array_like, shape (m, n)
        Measurement matrix.
    L : array_like, shape (n, m)
        Observer gain, from :func:`~drake_pio.design.luenberger_gain_place` or
        ``luenberger_gain_lqr``.
    time_period : float
        0 for continuous time, else the sampling period in s (exact ZOH of ``A - L C``).
    initial_estimate : array_like, shape (n,), optional
        Default estimate; zero when omitted.
    measurement_policy : {"hold", "trust"}
        Non-finite ``y`` and ``u`` (module docstring).
    implementation : {"drake", "python"}
        C++ ``LinearSystem`` core (default) or the Python ``LeafSystem`` realisation.
    name : str, optional
        System name; none gives Drake's unique default.
    """

    def __init__(self, A, B, C, L, time_period=0.0, *, initial_estimate=None,
                 measurement_policy="hold", implementation="drake", name=None,
                 **kwargs):
        super().__init__()
        reject_unknown("LuenbergerObserver", kwargs)
        name = apply_name(self, name, "LuenbergerObserver")
        T = _check_period(name, time_period)
        A = as_matrix("A", A)
        n = A.shape[0]
        B = np.zeros((n, 0)) if B is None else as_matrix("B", B, rows=n, rows_meaning="states of A")
        C = as_matrix("C", C, cols=n, cols_meaning="states of A")
        L = as_matrix("L", L, rows=n, cols=C.shape[0], rows_meaning="states of A",
                      cols_meaning="measurements, rows of C")
        self._L = L
        F, G = A - L @ C, np.hstack([B, L])
        if T > 0:
            from ..design.discrete import zoh
            F, G = zoh(F, G, T)
        self._build(F=F, G=G, C_e=C, n=n, r=0, p=B.shape[1], time_period=T,
                    measurement_policy=measurement_policy, implementation=implementation,
                    initial_estimate=initial_estimate, name=name)

    @property
    def L(self) -> np.ndarray:
        return self._L.copy()


PIObserver.__init__.__doc__ = PIObserver.__doc__
LuenbergerObserver.__init__.__doc__ = LuenbergerObserver.__doc__


def make_pi_observer_from_q(A, B, C, N, q, time_period=0.0, *, V=None, Q_x=None, R=None,
                            **observer_kwargs) -> PIObserver:
    """A :class:`PIObserver` with the verified Riccati gain at ``q`` (2.21)–(2.24).

    The gain is kept as ``observer.gain`` (a :class:`~drake_pio.design.PIObserverGain`).
    """
    gain = pi_observer_gain(A, C, N, q, V=V, Q_x=Q_x, R=R)
    if observer_kwargs.get("discrete_design") == "riccati" and _check_period("make_pi_observer_from_q",
                                                                            time_period) > 0:
        observer_kwargs["discrete_design"] = discrete_pi_observer(A, B, C, N, q, time_period,
                                                                  V=V, Q_x=Q_x, R=R)[0]
    obs = PIObserver(A, B, C, N, gain.L, V=V, time_period=time_period, **observer_kwargs)
    obs.gain = gain
    return obs
