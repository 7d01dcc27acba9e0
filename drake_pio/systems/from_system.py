r"""PI-Observers that run a Drake System's own nonlinear dynamics — thesis (2.9)–(2.10), (2.21)–(2.24).

For a plant ``ẋ = f(x, u, d)``, ``y = C h(x, u)`` given as any Drake ``System`` (a C++ plant, a
``SymbolicVectorSystem``, a ``MultibodyPlant``, a diagram) the *extended model* of (2.5) is
built from a clone of the system itself:

.. math::  \begin{bmatrix}\dot x\\ \dot d\end{bmatrix} =
           \begin{bmatrix} f(x, u, d) \\ V d \end{bmatrix},\qquad y = C\,h(x, u),

and the PI-Observer runs it with the output injection of (2.9):

.. math::  \dot z = \begin{bmatrix} f(\hat x, u, \hat d) \\ V \hat d \end{bmatrix}
                    + L\,(y - C\,h(\hat x, u)),\qquad z = [\hat x;\ \hat d],

with ``L`` from :func:`~drake_pio.design.pi_observer_gain` on the linearisation
``(A_e, C_e)`` of the extended model at the given context — the steady-state Kalman gain of
that linearisation with ``W = diag(Q_x, q I)``, ``V = R``.  Where the linear PI-Observer's
``d̂`` absorbs the linearisation error (a lumped uncertainty), this one estimates the unknown
input itself.  With ``time_period = T > 0`` the extended model is integrated over each period
(Drake's ``DiscreteTimeApproximation``, input held) and corrected with the predictor gain of
the discrete Riccati design :func:`~drake_pio.design.discrete_pi_observer`:
``z[k+1] = Φ_T(z[k], u[k]) + K (y[k] − ŷ[k])``.

Where the unknown input enters is chosen by port: *matched* (default, ``d`` adds to the known
input, so ``N`` is the input matrix and ``d`` has the input's units) or any other vector input
port of the plant (``disturbance_port``; e.g. a ``MultibodyPlant``'s
``applied_generalized_force``, ``d`` in N or N·m per generalized coordinate).

Implementation — measured and chosen in ``docs/decisions/own_plant.md``: the core is Drake's
C++ ``LuenbergerObserver`` on the extended diagram (``implementation="drake"``, default); a
Python ``LeafSystem`` that evaluates the same extended diagram through its context
(``implementation="python"``) has the same ports and numbers and is the reference of the tests.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.estimators import LuenbergerObserver as _DrakeLuenbergerObserver
from pydrake.systems.framework import (Diagram, DiagramBuilder, InputPortIndex,
                                       LeafSystem, OutputPortIndex, PortDataType)
from pydrake.systems.primitives import (Adder, AffineSystem, ConstantVectorSource, Demultiplexer,
                                        FirstOrderTaylorApproximation, LinearSystem, MatrixGain)
from pydrake.symbolic import Expression

from .._validation import as_matrix, as_real, as_vector, reject_unknown
from ..design.discrete import discrete_pi_observer
from ..design.extended import ExtendedModel, extended_model
from ..design.riccati import PIObserverGain, pi_observer_gain
from .conventions import observer_ports, own_context
from .naming import apply_name, system_label
from .observers import MEASUREMENT_POLICIES, MeasurementGuard

IMPLEMENTATIONS = ("drake", "python")

#: Drake 1.51.1's ``LuenbergerObserver`` on a *discrete* observed system segfaults as soon as it
#: sits in a diagram with continuous state (its ``DoCalcTimeDerivatives`` runs on the discrete
#: model; reproduced with a discrete ``LinearSystem``), so discrete observers use the Python core
#: (docs/decisions/own_plant.md).
_DISCRETE_IMPLEMENTATION = "python"


def _port(system, which, kind: str, *, default_only: bool):
    """The vector ``kind`` ("input"/"output") port of ``system`` named or indexed by ``which``;
    ``which=None`` means the only vector port of that kind (``default_only``)."""
    count = system.num_input_ports() if kind == "input" else system.num_output_ports()
    get = system.get_input_port if kind == "input" else system.get_output_port
    ports = [get(i) for i in range(count)]
    names = [p.get_name() for p in ports]
    if which is None:
        vector = [p for p in ports if p.get_data_type() == PortDataType.kVectorValued]
        if not default_only:
            return None
        if len(vector) != 1:
            raise ValueError(
                f"{system.get_name()!r} has {len(vector)} vector {kind} ports "
                f"({[p.get_name() for p in vector]}); name the {kind}_port to use")
        return vector[0]
    if isinstance(which, str):
        if which not in names:
            raise ValueError(f"{system.get_name()!r} has no {kind} port {which!r}; its {kind} "
                             f"ports are {names}")
        port = ports[names.index(which)]
    elif isinstance(which, (int, np.integer, InputPortIndex, OutputPortIndex)) \
            and not isinstance(which, bool):
        if not 0 <= int(which) < count:
            raise ValueError(f"{kind} port index of {system.get_name()!r} must be in "
                             f"[0, {count}), got {int(which)}")
        port = ports[int(which)]
    else:
        raise TypeError(f"{kind}_port must be a port name (str) or index (int), "
                        f"got {type(which).__name__} {which!r}")
    if port.get_data_type() != PortDataType.kVectorValued:
        raise ValueError(f"{kind} port {port.get_name()!r} of {system.get_name()!r} is abstract; "
                         f"a vector port is needed")
    return port


def _convertible_scalar_types(system) -> tuple[str, ...]:
    """The scalar types ``system`` converts to, read from its ``SystemScalarConverter`` (a
    diagram keeps only the conversions every subsystem supports)."""
    converter = system.get_system_scalar_converter()
    return ("float",) + tuple(label for label, T in (("AutoDiffXd", AutoDiffXd),
                                                     ("Expression", Expression))
                              if converter.IsConvertible[T, float]())


class ExtendedPlant:
    """The extended model ``[ẋ; ḋ] = [f(x, u, d); V d]``, ``y = C h(x, u)`` as a Drake diagram.

    Built from a clone of the plant (so the user's plant stays in the user's diagram), with
    one input ``u`` (when the plant has a known input), one output ``y``, state ``[x; d]``,
    and every other vector input of the plant held at its value in the given context (zero
    when it has none).  Used by :class:`NonlinearPIObserver` and by the benchmarks.

    Attributes
    ----------
    diagram : Diagram
    context : Context
        The diagram's context at the operating point (plant state, parameters and inputs from
        the given context, ``d = 0``).
    n, r, m, p : int
        Plant states, unknown inputs, measurements, known inputs.
    u0 : ndarray
        The known input at the operating point.
    """

    def __init__(self, system, context, *, input_port=None, disturbance_port=None,
                 output_port=None, C=None, V=None):
        ctx = own_context(system, context)
        if ctx.num_discrete_state_groups() or ctx.num_abstract_states():
            raise ValueError(f"{system.get_name()!r} must have only continuous state, got "
                             f"{ctx.num_discrete_state_groups()} discrete group(s) and "
                             f"{ctx.num_abstract_states()} abstract state(s)")
        n = ctx.num_continuous_states()
        if n == 0:
            raise ValueError(f"{system.get_name()!r} has no continuous state: nothing to observe")
        u_port = _port(system, input_port, "input", default_only=disturbance_port is None)
        if disturbance_port is None and u_port is None:
            raise ValueError(f"{system.get_name()!r}: a matched unknown input needs a known "
                             f"input port")
        d_port = None if disturbance_port is None else _port(system, disturbance_port, "input",
                                                              default_only=False)
        if d_port is not None and u_port is not None and d_port.get_index() == u_port.get_index():
            raise ValueError(f"disturbance_port and input_port are the same port "
                             f"{d_port.get_name()!r}; leave disturbance_port=None for a matched "
                             f"unknown input")
        y_port = _port(system, output_port, "output", default_only=True)
        p = 0 if u_port is None else u_port.size()
        r = (d_port if d_port is not None else u_port).size()
        Vm = np.zeros((r, r)) if V is None else as_matrix(
            "V", V, rows=r, cols=r, rows_meaning="unknown inputs", cols_meaning="unknown inputs")
        try:
            plant = system.Clone()
        except (RuntimeError, TypeError) as e:
            raise TypeError(f"{system.get_name()!r} cannot be cloned (a Python LeafSystem must be "
                            f"a @TemplateSystem to be cloned and linearised): {e}") from e
        b = DiagramBuilder()
        plant = b.AddNamedSystem("plant_model", plant)
        dist = b.AddNamedSystem("disturbance_model", LinearSystem(
            A=Vm, B=np.zeros((r, 0)), C=np.eye(r), D=np.zeros((r, 0))))
        if d_port is None:
            add = b.AddNamedSystem("add_unknown_input", Adder(2, p))
            b.Connect(add.get_output_port(0), plant.get_input_port(u_port.get_index()))
            b.Connect(dist.get_output_port(0), add.get_input_port(1))
            b.ExportInput(add.get_input_port(0), "u")
        else:
            b.Connect(dist.get_output_port(0), plant.get_input_port(d_port.get_index()))
            if u_port is not None:
                b.ExportInput(plant.get_input_port(u_port.get_index()), "u")
        used = {int(port.get_index()) for port in (u_port, d_port) if port is not None}
        for k in range(system.num_input_ports()):
            port = system.get_input_port(k)
            if k in used or port.get_data_type() != PortDataType.kVectorValued:
                continue
            value = port.Eval(ctx) if port.HasValue(ctx) else np.zeros(port.size())
            src = b.AddNamedSystem(f"hold_{port.get_name()}", ConstantVectorSource(value))
            b.Connect(src.get_output_port(0), plant.get_input_port(k))
        out = plant.get_output_port(y_port.get_index())
        if C is not None:
            Cm = as_matrix("C", C, cols=y_port.size(),
                           cols_meaning=f"entries of output port {y_port.get_name()!r}")
            sel = b.AddNamedSystem("select_measurement", MatrixGain(Cm))
            b.Connect(out, sel.get_input_port(0))
            out = sel.get_output_port(0)
        b.ExportOutput(out, "y")
        self.diagram = b.Build()
        self.diagram.set_name(f"extended_{system.get_name()}")
        self.context = self.diagram.CreateDefaultContext()
        self.context.SetTime(ctx.get_time())
        sub = plant.GetMyMutableContextFromRoot(self.context)
        sub.SetContinuousState(ctx.get_continuous_state_vector().CopyToVector())
        sub.get_mutable_parameters().SetFrom(ctx.get_parameters())
        self.u0 = np.zeros(p) if u_port is None or not u_port.HasValue(ctx) else \
            np.asarray(u_port.Eval(ctx), dtype=float).copy()
        if p:
            self.diagram.get_input_port(0).FixValue(self.context, self.u0)
        self.n, self.r, self.p = n, r, p
        self.m = self.diagram.get_output_port(0).size()
        self.V = Vm
        self.plant_name = system.get_name()
        self.ports = {"input": None if u_port is None else u_port.get_name(),
                      "disturbance": None if d_port is None else d_port.get_name(),
                      "output": y_port.get_name()}

    def linearization(self) -> ExtendedModel:
        """``(A_e, B_e, C_e)`` of the extended model at the operating point (a first-order
        Taylor expansion: the point need not be an equilibrium) as an :class:`ExtendedModel`."""
        kw = {"output_port_index": self.diagram.get_output_port(0).get_index()}
        if self.p:
            kw["input_port_index"] = self.diagram.get_input_port(0).get_index()
        try:
            lin = FirstOrderTaylorApproximation(self.diagram, self.context, **kw)
        except RuntimeError as e:
            raise TypeError(f"{self.plant_name!r} cannot be linearised (it must support "
                            f"AutoDiffXd): {e}") from e
        n = self.n
        A_e = lin.A()
        B = lin.B()[:n] if self.p else np.zeros((n, 0))
        return extended_model(A_e[:n, :n], B, lin.C()[:, :n], A_e[:n, n:], A_e[n:, n:])


    def affine_output(self):
        """``(C_e, y_0)`` when the model's output is ``y = C_e z + y_0`` with no feedthrough
        (checked at the operating point and at three random states to 1e-12 relative), else
        None: the observer then computes ``ŷ`` with a C++ ``AffineSystem`` instead of
        evaluating the model (a Python system in a diagram costs a few µs per derivative
        even when it is not evaluated)."""
        if self.p and self.diagram.HasDirectFeedthrough(0, 0):
            return None
        ctx = self.context.Clone()
        port = self.diagram.get_output_port(0)
        z0 = ctx.get_continuous_state_vector().CopyToVector()
        y0 = np.asarray(port.Eval(ctx), dtype=float).copy()
        C_e = self.linearization().C_e
        offset = y0 - C_e @ z0
        rng = np.random.default_rng(0)
        for _ in range(3):
            z = z0 + rng.normal(size=z0.size)
            ctx.SetContinuousState(z)
            y = np.asarray(port.Eval(ctx), dtype=float)
            want = C_e @ z + offset
            if not np.allclose(y, want, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(want).max())):
                return None
        return C_e, offset


class _PythonModelObserver(LeafSystem):
    """``z' = F(z, u) + L (y - G(z, u))`` (or ``z+ = …`` every ``time_period``) with ``F, G``
    evaluated on an observed system through its own context — the Python realisation of
    Drake's ``LuenbergerObserver`` with the same port order (y first, u second)."""

    def __init__(self, observed, observed_context, L, time_period):
        super().__init__()
        self._sys, self._ctx, self._L = observed, observed_context, L
        nz, m = L.shape
        self._has_u = observed.num_input_ports() > 0
        self._y = self.DeclareVectorInputPort("observed_system_output", m)
        if self._has_u:
            self._u = self.DeclareVectorInputPort("observed_system_input",
                                                  observed.get_input_port(0).size())
        if time_period > 0:
            self._xd = self.DeclareDiscreteState(nz)
            self.DeclarePeriodicDiscreteUpdateEvent(time_period, 0.0, self._update)
            self._read = lambda c: c.get_discrete_state(self._xd).get_value()
            ticket = self.xd_ticket()
        else:
            self.DeclareContinuousState(nz)
            self._read = lambda c: c.get_continuous_state_vector().get_value()
            ticket = self.xc_ticket()
        self._discrete = time_period > 0
        self.DeclareVectorOutputPort("estimated_state", nz,
                                     lambda c, o: o.SetFromVector(self._read(c)),
                                     prerequisites_of_calc={ticket})

    def _model(self, context):
        if self._has_u:
            self._sys.get_input_port(0).FixValue(self._ctx, self._u.Eval(context))
        z = self._read(context)
        if self._discrete:
            self._ctx.SetDiscreteState(z)
            nxt = self._sys.EvalUniquePeriodicDiscreteUpdate(self._ctx).value()
        else:
            self._ctx.SetContinuousState(z)
            nxt = self._sys.EvalTimeDerivatives(self._ctx).CopyToVector()
        yhat = self._sys.get_output_port(0).Eval(self._ctx)
        return nxt + self._L @ (self._y.Eval(context) - yhat)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(self._xd).SetFromVector(self._model(context))


class _PythonContinuousModelObserver(_PythonModelObserver):
    """The continuous realisation: only it overrides ``DoCalcTimeDerivatives``, which Drake
    calls on every derivative evaluation of a diagram even for a discrete system."""

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector(self._model(context))


class _ModelOutput(LeafSystem):
    """``ŷ = C h(x̂, u)``: the observed model's output at the estimate (evaluated on demand)."""

    def __init__(self, observed, observed_context, nz: int, p: int):
        super().__init__()
        self._sys, self._ctx = observed, observed_context
        self._discrete = observed_context.num_discrete_state_groups() > 0
        self._z = self.DeclareVectorInputPort("estimated_state", nz)
        # u is an input only when the model's output depends on it (Drake's own answer), so
        # the estimates keep no direct feedthrough for plants that have none.
        self._u = self.DeclareVectorInputPort("observed_system_input", p) \
            if p and observed.HasDirectFeedthrough(0, 0) else None
        self.DeclareVectorOutputPort("estimated_output", observed.get_output_port(0).size(),
                                     self._calc)

    def _calc(self, context, output):
        if self._u is not None:
            self._sys.get_input_port(0).FixValue(self._ctx, self._u.Eval(context))
        z = self._z.Eval(context)
        if self._discrete:
            self._ctx.SetDiscreteState(z)
        else:
            self._ctx.SetContinuousState(z)
        output.SetFromVector(self._sys.get_output_port(0).Eval(self._ctx))


@observer_ports("pi")
class NonlinearPIObserver(Diagram):
    r"""PI-Observer running a Drake System's nonlinear model (2.9)–(2.10), continuous or discrete.

    .. math::  \dot z = \begin{bmatrix} f(\hat x, u, \hat d) \\ V \hat d \end{bmatrix}
               + L (y - C h(\hat x, u)),\qquad z = [\hat x; \hat d]

    (module docstring; discrete: ``z[k+1] = Φ_T(z[k], u[k]) + K (y[k] − ŷ[k])``).  Build it
    with :func:`pi_observer_from_system`.

    .. pydrake_system:: @system_ports

    ``observed_system_input`` exists when the plant has a known input; ``measurement_valid``
    with ``measurement_policy="hold"``.  ``estimated_state`` and ``estimated_disturbance`` have
    no direct feedthrough; ``estimated_output`` has none unless the plant's own output depends
    directly on its input (then ``ŷ = C h(x̂, u)`` reads ``u``).  The default initial estimate
    is zero (Drake's ``LuenbergerObserver``); set another with :meth:`set_initial_estimate`.

    Scalar types (:attr:`scalar_types`, per instance): the C++ core with an affine output model
    converts to what the extended model converts to — AutoDiffXd and Expression for a plant that
    supports them; the Python core (discrete time, ``implementation="python"``) and the Python
    output model of a non-affine ``h`` are float only, and ``ToAutoDiffXd()`` then raises
    ``RuntimeError`` (docs/decisions/drake-conventions.md).

    Parameters
    ----------
    extended : ExtendedPlant
        The extended model ``[f(x, u, d); V d]``, ``y = C h(x, u)`` built from the plant.
    L : array_like, shape (n+r, m)
        The observer gain: continuous ``L`` (2.21)–(2.24), or the discrete predictor gain ``K``
        of :func:`~drake_pio.design.discrete_pi_observer` when ``time_period > 0``.
    time_period : float
        0 (continuous) or the sampling period in s.
    gain : PIObserverGain, optional
        The continuous Riccati design ``L`` came from (kept for :attr:`gain`).
    model : ExtendedModel, optional
        The linearisation ``L`` was designed on; default ``extended.linearization()``.
    measurement_policy : {"hold", "trust"}
        Non-finite measurement samples, as :class:`~drake_pio.systems.observers.PIObserver`.
    implementation : {None, "drake", "python"}
        Drake's C++ ``LuenbergerObserver`` core (None's choice in continuous time) or the
        Python model copy (None's choice in discrete time; docs/decisions/own_plant.md).
    name : str, optional
        System name; None (default) leaves Drake's unique default, so any number of unnamed
        observers go into one builder (:func:`~drake_pio.systems.naming.apply_name`).
    """

    def __init__(self, extended: ExtendedPlant, L, time_period: float, *, gain=None,
                 model=None, measurement_policy="hold", implementation=None, name=None):
        """Constructor of NonlinearPIObserver; its parameters are listed in
        help(NonlinearPIObserver) (the class docstring)."""
        super().__init__()
        name = apply_name(self, name, "NonlinearPIObserver")
        if measurement_policy not in MEASUREMENT_POLICIES:
            raise ValueError(f"{name}: measurement_policy must be one of {MEASUREMENT_POLICIES}, "
                             f"got {measurement_policy!r}")
        if implementation is None:
            implementation = _DISCRETE_IMPLEMENTATION if time_period > 0 else "drake"
        if implementation not in IMPLEMENTATIONS:
            raise ValueError(f"{name}: implementation must be one of {IMPLEMENTATIONS}, "
                             f"got {implementation!r}")
        if implementation == "drake" and time_period > 0:
            raise ValueError(f"{name}: implementation='drake' is continuous only (Drake 1.51.1's "
                             f"LuenbergerObserver on a discrete model crashes in a diagram with "
                             f"continuous state); use implementation='python' or None")
        self._implementation = implementation
        n, r, m, p = extended.n, extended.r, extended.m, extended.p
        self._extended, self._gain, self._time_period = extended, gain, float(time_period)
        self._linear = extended.linearization() if model is None else model
        self._L = as_matrix("L", L, rows=n + r, cols=m, rows_meaning="extended states n+r",
                            cols_meaning="measurements m")
        self._n, self._r, self._m, self._p = n, r, m, p
        if time_period > 0:
            observed = DiscreteTimeApproximation(extended.diagram, time_period)
            observed_context = observed.CreateDefaultContext()
            if p:
                observed.get_input_port(0).FixValue(observed_context, extended.u0)
        else:
            observed, observed_context = extended.diagram, extended.diagram.CreateDefaultContext()
            observed_context.SetTimeStateAndParametersFrom(extended.context)
            if p:
                observed.get_input_port(0).FixValue(observed_context, extended.u0)
        # Drake's LuenbergerObserver keeps references only: hold the model and its contexts.
        self._observed, self._observed_context = observed, observed_context
        self._output_context = observed_context.Clone()
        b = DiagramBuilder()
        if implementation == "drake":
            core = _DrakeLuenbergerObserver(observed, observed_context, self._L)
        else:
            core_type = _PythonModelObserver if time_period > 0 else _PythonContinuousModelObserver
            core = core_type(observed, observed_context, self._L, time_period)
        core = b.AddNamedSystem("observer_core", core)
        self._core = core
        split = b.AddNamedSystem("split", Demultiplexer([n, r]))
        b.Connect(core.get_output_port(0), split.get_input_port(0))
        affine = extended.affine_output()
        if affine is not None:
            C_e, y0 = affine
            yhat = b.AddNamedSystem("output_model", AffineSystem(
                A=np.zeros((0, 0)), B=np.zeros((0, n + r)), f0=np.zeros(0), C=np.zeros((m, 0)),
                D=C_e, y0=y0))
        else:
            yhat = b.AddNamedSystem("output_model", _ModelOutput(
                observed, self._output_context, n + r, p))
        b.Connect(core.get_output_port(0), yhat.get_input_port(0))
        if p:
            # one exported input feeds both the model and the output model
            b.ExportInput(core.get_input_port(1), "observed_system_input")
            if yhat.num_input_ports() > 1:
                b.ConnectToSame(core.get_input_port(1), yhat.get_input_port(1))
        if measurement_policy == "hold":
            guard = b.AddNamedSystem("measurement_guard", MeasurementGuard(m))
            b.Connect(guard.get_output_port(0), core.get_input_port(0))
            b.Connect(yhat.get_output_port(0), guard.get_input_port(1))
            b.ExportInput(guard.get_input_port(0), "observed_system_output")
        else:
            b.ExportInput(core.get_input_port(0), "observed_system_output")
        b.ExportOutput(split.get_output_port(0), "estimated_state")
        b.ExportOutput(split.get_output_port(1), "estimated_disturbance")
        b.ExportOutput(yhat.get_output_port(0), "estimated_output")
        if measurement_policy == "hold":
            b.ExportOutput(guard.get_output_port(1), "measurement_valid")
        b.BuildInto(self)
        self.scalar_types = _convertible_scalar_types(self)

    @property
    def L(self) -> np.ndarray:
        """The observer gain (continuous ``L``, or the discrete predictor gain ``K``); a copy."""
        return self._L.copy()

    @property
    def gain(self) -> PIObserverGain | None:
        """The continuous Riccati design (2.21)–(2.24) at the operating point."""
        return self._gain

    @property
    def model(self) -> ExtendedModel:
        """The linearised extended model ``(A_e, B_e, C_e)`` the gain was designed on."""
        return self._linear

    @property
    def extended_plant(self) -> ExtendedPlant:
        return self._extended

    @property
    def time_period(self) -> float:
        return self._time_period

    @property
    def implementation(self) -> str:
        return self._implementation

    def set_initial_estimate(self, root_context, z0) -> None:
        """Set the estimate ``z0 = [x̂0; d̂0]`` in ``root_context``."""
        z0 = as_vector(f"{system_label(self)} initial estimate", z0, self._n + self._r,
                       meaning="[x_hat0; d_hat0]")
        ctx = self._core.GetMyMutableContextFromRoot(root_context)
        if self._time_period > 0:
            ctx.SetDiscreteState(z0)
        else:
            ctx.SetContinuousState(z0)

    def get_estimate(self, root_context) -> np.ndarray:
        """The current estimate ``z`` read from ``root_context``."""
        ctx = self._core.GetMyContextFromRoot(root_context)
        if self._time_period > 0:
            return ctx.get_discrete_state(0).CopyToVector()
        return ctx.get_continuous_state_vector().CopyToVector()


def pi_observer_from_system(system, context, *, q, input_port=None, disturbance_port=None,
                            output_port=None, C=None, V=None, Q_x=None, R=None,
                            time_period=0.0, name=None, measurement_policy="hold",
                            implementation=None, **kwargs) -> NonlinearPIObserver:
    r"""A PI-Observer (2.9)–(2.10) that runs ``system``'s own nonlinear dynamics.

    ``ż = [f(x̂, u, d̂); V d̂] + L (y − ŷ)`` with ``L = pi_observer_gain(A, C, N, q, V, Q_x, R).L``
    (2.21)–(2.24) on the linearisation of the extended model at ``context`` — Drake's
    ``LuenbergerObserver(system, context, L)`` with the unknown input as extra state.

    Parameters
    ----------
    system : pydrake System
        The plant (it is cloned; it must support AutoDiffXd for the linearisation).  Only
        continuous state.
    context : Context
        The plant's context (or a root context of a diagram holding it): the operating point
        for the design (state, parameters, the known input's value if fixed, and the values of
        the other vector inputs, which the model holds constant).
    q : float
        Design parameter in ``[1, 1e30]`` (2.22).
    input_port : str or int, optional
        The known input ``u``; default the only vector input port (none when
        ``disturbance_port`` is given and the plant has no other input).
    disturbance_port : str or int, optional
        The input port the unknown input enters; default None: matched, ``d`` adds to ``u``.
    output_port : str or int, optional
        The port measured; default the only vector output port.
    C : array_like, shape (m, size of output_port), optional
        ``y = C · output``; default all of it.
    V : array_like, shape (r, r), optional
        Disturbance model ``ḋ = V d`` (2.5); default 0.
    Q_x, R : array_like, optional
        Weights of (2.22); default identities.
    time_period : float
        0 (continuous) or the sampling period in s (discrete-Riccati predictor gain).  There
        is no ``discrete_design`` option: the discrete observer integrates the nonlinear
        extended model over each period (``DiscreteTimeApproximation``, input held) and
        corrects it with the predictor gain ``K`` of
        :func:`~drake_pio.design.discrete_pi_observer` on the linearisation — the
        ``"riccati"`` design of :class:`~drake_pio.systems.observers.PIObserver`.  The ZOH
        design (4.10) discretises a *linear* closed loop ``A_e − L C_e`` and has no
        counterpart for a nonlinear model (docs/decisions/observers.md).
    name : str, optional
        System name; None (default) leaves Drake's unique default (``Class@address`` once added
        to a builder).
    measurement_policy : {"hold", "trust"}
        Non-finite measurement samples, as :class:`~drake_pio.systems.observers.PIObserver`.
    implementation : {None, "drake", "python"}
        Drake's C++ ``LuenbergerObserver`` core (None's choice in continuous time) or the
        Python model copy (None's choice in discrete time; docs/decisions/own_plant.md).

    Returns
    -------
    NonlinearPIObserver

    Raises
    ------
    ValueError, TypeError
        A port that does not exist or is abstract, ambiguous defaults, a plant that cannot be
        cloned or linearised, discrete state, bad shapes or options.
    ObservabilityError, RiccatiError
        From the design (2.11), (2.21).

    Examples
    --------
    >>> from pydrake.examples import PendulumPlant
    >>> plant = PendulumPlant()
    >>> obs = pi_observer_from_system(plant, plant.CreateDefaultContext(), q=1e8,
    ...                               C=[[1.0, 0.0]])
    >>> obs.get_estimated_disturbance_output_port().size()
    1
    """
    reject_unknown("pi_observer_from_system", kwargs)
    T = as_real("time_period", time_period, low=0.0)
    extended = ExtendedPlant(system, context, input_port=input_port,
                             disturbance_port=disturbance_port, output_port=output_port, C=C, V=V)
    lin = extended.linearization()
    gain = pi_observer_gain(lin.A, lin.C, lin.N, q, V=lin.V, Q_x=Q_x, R=R)
    if T > 0:
        _, L = discrete_pi_observer(lin.A, lin.B, lin.C, lin.N, q, T, V=lin.V, Q_x=Q_x, R=R)
    else:
        L = gain.L
    return NonlinearPIObserver(extended, L, T, gain=gain, model=lin,
                               measurement_policy=measurement_policy,
                               implementation=implementation, name=name)
