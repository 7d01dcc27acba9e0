r"""A Python system that converts to ``Expression``, evaluated once symbolically and run in C++.

A Python ``LeafSystem`` costs a Python call (and its port evaluations) per derivative
evaluation.  When the system supports ``ToSymbolic()``, its time derivatives and outputs can be
evaluated *once* on symbolic time, state and inputs; the resulting expressions are the laws of
Drake's C++ :class:`~pydrake.systems.primitives.SymbolicVectorSystem`, so each equation stays
written once, in the Python system (docs/decisions/native-loops.md,
docs/decisions/hydraulic-speed.md).

* :func:`native_system` — any such system with vector ports (continuous state whose outputs
  read the state and time only, or stateless) as a :class:`NativeSystem` diagram with the same
  port names, sizes and order;
* ``_symbolic_values``, ``_static_svs`` — the two steps it is made of, also used by the
  hydraulic realisations (:mod:`drake_pio.systems.hydraulic.native`).

What the C++ realisation does not do: the Python system's own checks (``NonFiniteError``,
``SingularDecouplingError``); a non-finite value propagates to the state, which
:func:`~drake_pio.simulation.run_simulation` checks after every step.  Every input port must be
connected (an unconnected input of a Python system may read as zero; here evaluating it raises).
"""

from __future__ import annotations

import functools

import numpy as np

from pydrake.symbolic import Expression, MakeVectorContinuousVariable, Variable
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType
from pydrake.systems.primitives import Demultiplexer, Multiplexer, SymbolicVectorSystem

from .naming import system_label

__all__ = ["NativeSystem", "maybe_native", "native_system"]


def _symbolic_values(system, input_sizes):
    """Fix every input of ``system.ToSymbolic()`` to fresh variables and return
    ``(symbolic system, its context, input variables per port)``."""
    sym = system.ToSymbolic()
    ctx = sym.CreateDefaultContext()
    inputs = []
    for i, n in enumerate(input_sizes):
        v = MakeVectorContinuousVariable(n, f"in{i}_")
        sym.get_input_port(i).FixValue(ctx, [Expression(vi) for vi in v])
        inputs.append(list(v))
    return sym, ctx, inputs


def _static_svs(inputs, outputs, time: Variable | None = None) -> SymbolicVectorSystem:
    """A ``SymbolicVectorSystem`` for the static map ``outputs(time, inputs)``, with one constant state.

    Drake's ``Diagram`` asks every subsystem for its time derivatives, and a stateless
    ``SymbolicVectorSystem`` aborts there (``DRAKE_DEMAND(dynamics_.size() > 0)`` in its
    ``DoCalcTimeDerivatives``, Drake 1.51), so the map carries a state ``c`` with ``c' = 0`` that
    its output does not read (docs/decisions/hydraulic-speed.md).
    """
    c = Variable("constant")
    return SymbolicVectorSystem(time=time, state=[c], input=list(inputs), dynamics=[Expression(0.0)],
                                output=list(outputs))


def _variables(exprs) -> set:
    """The ids of the variables in ``exprs`` (``Variable`` itself does not hash by identity)."""
    return {v.get_id() for e in exprs for v in e.GetVariables()}


class NativeSystem(Diagram):
    """The C++ realisation of a Python system made by :func:`native_system`.

    Same input and output port names, sizes and order as :attr:`source`; its port accessors
    (``get_<port>_input_port()`` …) and public data attributes (e.g. ``parameters``) are the
    source's.  A system with continuous state holds it in one ``SymbolicVectorSystem``
    (:attr:`core`), so ``GetMyMutableContextFromRoot(root).SetContinuousState(x)`` sets it as on
    the Python system; a stateless one adds one constant state per output port (``_static_svs``).

    :func:`native_system` returns an instance of a subclass per source class, whose help is
    the source's (its port block and parameters).

    .. pydrake_system::

        name: NativeSystem
        input_ports:
        - (the source's input ports)
        output_ports:
        - (the source's output ports)

    Scalar types: float, AutoDiffXd and Expression (Drake's ``Diagram`` conversion of its
    ``SymbolicVectorSystem`` parts; AutoDiffXd derivatives come from symbolic Jacobians).

    Parameters
    ----------
    source : System
        The Python system (see :func:`native_system`).
    name : str, optional
        Default: ``source``'s name.
    """

    #: Scalar types this system converts to and from (docs/decisions/drake-conventions.md).
    scalar_types = ("float", "AutoDiffXd", "Expression")

    def __init__(self, source, *, name=None):
        """Constructor of NativeSystem; see :func:`native_system`."""
        super().__init__()
        self.__dict__["_source"] = source
        label = system_label(source)
        ports = [source.get_input_port(i) for i in range(source.num_input_ports())] + \
            [source.get_output_port(i) for i in range(source.num_output_ports())]
        if any(p.get_data_type() != PortDataType.kVectorValued for p in ports):
            raise ValueError(f"native_system: {label} has an abstract-valued port; only vector ports "
                             f"can be realised as SymbolicVectorSystem")
        probe = source.CreateDefaultContext()
        if probe.num_discrete_state_groups() or probe.num_abstract_states():
            raise ValueError(f"native_system: {label} has discrete or abstract state; only continuous "
                             f"state can be realised as SymbolicVectorSystem")
        sizes = [source.get_input_port(i).size() for i in range(source.num_input_ports())]
        sym, ctx, inputs = _symbolic_values(source, sizes)
        t = Variable("t")
        ctx.SetTime(Expression(t))
        n = ctx.num_continuous_states()
        x = MakeVectorContinuousVariable(n, "x") if n else []
        if n:
            ctx.SetContinuousState([Expression(xi) for xi in x])
        # errstate: numpy's object-dtype ufuncs (np.sin of an Expression) report a floating-point
        # flag left set by earlier compiled code; nothing is computed in floats here.
        with np.errstate(invalid="ignore"):
            outputs = [list(sym.get_output_port(k).Eval(ctx)) for k in range(source.num_output_ports())]
            xdot = list(sym.EvalTimeDerivatives(ctx).CopyToVector()) if n else []
        in_sets = [{vi.get_id() for vi in v} for v in inputs]
        uses = [[i for i, s in enumerate(in_sets) if _variables(o) & s] for o in outputs]

        b = DiagramBuilder()
        destinations = [[] for _ in inputs]   # input ports each source input feeds

        def feed(system, ports):
            """Connect the source inputs ``ports`` (concatenated) to ``system``'s input 0."""
            if len(ports) == 1:
                destinations[ports[0]].append(system.get_input_port(0))
            elif ports:
                mux = b.AddNamedSystem(f"{system.get_name()}_inputs",
                                       Multiplexer([sizes[i] for i in ports]))
                b.Connect(mux.get_output_port(0), system.get_input_port(0))
                for j, i in enumerate(ports):
                    destinations[i].append(mux.get_input_port(j))

        exported = [None] * len(outputs)
        self.__dict__["core"] = None
        if n:
            if any(uses):
                fed = [source.get_output_port(k).get_name() for k, u in enumerate(uses) if u]
                raise ValueError(f"native_system: {label} has continuous state and outputs {fed} with "
                                 f"direct feedthrough; only state- and time-dependent outputs are "
                                 f"supported on a system with state")
            dyn_ports = [i for i, s in enumerate(in_sets) if _variables(xdot) & s]
            core = b.AddNamedSystem("dynamics", SymbolicVectorSystem(
                time=t, state=x, input=[v for i in dyn_ports for v in inputs[i]], dynamics=xdot,
                output=[e for o in outputs for e in o]))
            self.__dict__["core"] = core
            feed(core, dyn_ports)
            if len(outputs) == 1:
                exported[0] = core.get_output_port(0)
            elif outputs:
                split = b.AddNamedSystem("split", Demultiplexer([len(o) for o in outputs]))
                b.Connect(core.get_output_port(0), split.get_input_port(0))
                exported = [split.get_output_port(k) for k in range(len(outputs))]
        else:
            for k, (o, used) in enumerate(zip(outputs, uses)):
                svs = b.AddNamedSystem(source.get_output_port(k).get_name(), _static_svs(
                    [v for i in used for v in inputs[i]], o, t if t.get_id() in _variables(o) else None))
                feed(svs, used)
                exported[k] = svs.get_output_port(0)
        for i, dest in enumerate(destinations):
            port_name = source.get_input_port(i).get_name()
            if not dest:
                raise ValueError(f"native_system: {label}'s input {port_name!r} is read by no derivative "
                                 f"or output; it cannot be exported")
            b.ExportInput(dest[0], port_name)
            for d in dest[1:]:
                b.ConnectInput(port_name, d)
        for k, port in enumerate(exported):
            b.ExportOutput(port, source.get_output_port(k).get_name())
        b.BuildInto(self)
        self.set_name(name or source.get_name())

    @property
    def source(self):
        """The Python system this realises (its parameters, its Python checks)."""
        return self.__dict__["_source"]

    def __getattr__(self, attr):
        source = self.__dict__.get("_source")
        if source is None or attr.startswith("_"):
            raise AttributeError(attr)
        if attr.startswith("get_") and attr.endswith("_port") and callable(getattr(source, attr, None)):
            # get_<p>_input_port, get_<p>_output_port and the alias get_<p>_port, by port name
            stem = attr[len("get_"):-len("_port")]
            for suffix, has, get in (("_input", self.HasInputPort, self.GetInputPort),
                                     ("_output", self.HasOutputPort, self.GetOutputPort), ("", None, None)):
                if suffix and stem.endswith(suffix) and has(stem[:-len(suffix)]):
                    return functools.partial(get, stem[:-len(suffix)])
            if self.HasOutputPort(stem):
                return functools.partial(self.GetOutputPort, stem)
        value = getattr(source, attr)
        if callable(value):
            raise AttributeError(f"{type(self).__name__} of {system_label(source)} has no method {attr!r} "
                                 f"(the Python system's methods act on its own context)")
        return value


def native_system(system, *, name: str | None = None) -> NativeSystem:
    """``system`` (a Python system that converts to ``Expression``) realised in Drake C++.

    Its ``ToSymbolic()`` instance is evaluated once at symbolic time ``t``, state ``x`` and
    inputs; the derivatives and outputs become ``SymbolicVectorSystem`` laws
    (docs/decisions/native-loops.md).  Port names, sizes and order are kept.

    Parameters
    ----------
    system : System
        Vector ports only; continuous state (outputs of state and time only) or none.
    name : str, optional
        Default: ``system``'s name.

    Raises
    ------
    ValueError
        Abstract ports, discrete state, outputs with feedthrough on a system with state, or an
        input read by nothing.
    RuntimeError
        ``system`` does not convert to ``Expression`` (Drake's message).
    """
    return _native_class(type(system))(system, name=name)


@functools.lru_cache(maxsize=None)
def _native_class(source_class) -> type:
    """The :class:`NativeSystem` subclass of ``source_class``, documented with its help."""
    label = source_class.__name__.split("_")[0] if "𝓣" in source_class.__name__ else source_class.__name__
    doc = (f"The C++ realisation of :class:`{label}` (:func:`native_system`, "
           f"docs/decisions/native-loops.md); ports, parameters and help as the Python system's:\n\n"
           + (source_class.__doc__ or ""))
    return type(f"{label}Native", (NativeSystem,), {"__doc__": doc, "__module__": __name__})


def maybe_native(system, native: bool):
    """:func:`native_system` of ``system`` when ``native``, else ``system`` itself (the builders'
    ``native`` keyword, docs/decisions/native-loops.md)."""
    return native_system(system) if native else system
