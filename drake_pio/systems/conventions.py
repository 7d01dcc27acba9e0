"""What every public drake_pio system declares so that it drops into a diagram as Drake's do.

Record: docs/decisions/drake-conventions.md.

* ``scalar_types`` — a class attribute (or, when it depends on the constructor's arguments,
  an instance property) listing the Drake scalar types the system exists on and converts
  between: :data:`ALL_SCALAR_TYPES` for the templated plants, :data:`FLOAT_ONLY` for the
  Python systems whose math is numeric only.  A float-only system has no scalar converter,
  so ``ToAutoDiffXd()`` / ``ToSymbolic()`` raise a ``RuntimeError`` naming the system
  ("does not support scalar conversion"), never an abort.
* :data:`SYSTEM_FACTORIES` — the public functions that return a new system (Drake's habit:
  ``SteadyStateKalmanFilter(...)`` returns a system).  Classes are found by walking the
  package; factories are not types, so they are listed here.
* :func:`system_ports` — one declaration of a system's ports (names in order, the optional
  ones marked): it writes the ``.. pydrake_system::`` block into the class docstring and adds
  Drake's accessors ``get_<port>_input_port()`` / ``get_<port>_output_port()`` the class does
  not write itself.  A port an instance lacks raises ``RuntimeError`` naming the system, the
  port and why it is absent.
* :func:`document_template_constructor` — a ``@TemplateSystem.define`` class gets its
  ``__init__`` from pydrake (``(*args, **kwargs)``, no text); this puts the ``_construct``
  signature and a one-line pointer to the class docstring on it, so ``help()`` shows both.
"""

from __future__ import annotations

import contextlib
import inspect
import sys

__all__ = ["ALL_SCALAR_TYPES", "FLOAT_ONLY", "OBSERVER_INPUTS", "OBSERVER_OUTPUTS", "PORTS_MARKER",
           "SYSTEM_FACTORIES", "observer_ports",
           "declared_scalar_types", "define_template_system", "document_template_constructor",
           "system_ports"]

#: Every scalar type pydrake supports: float, AutoDiffXd, Expression.
ALL_SCALAR_TYPES = ("float", "AutoDiffXd", "Expression")
#: No scalar conversion (numeric-only math, or a Python core).
FLOAT_ONLY = ("float",)

#: Public factories that return a system: dotted path ``module:function``.
SYSTEM_FACTORIES = (
    "drake_pio.systems.observers:make_pi_observer_from_q",
)


def declared_scalar_types(system) -> tuple[str, ...]:
    """The ``scalar_types`` a system declares.

    Raises
    ------
    TypeError
        The system's class declares none (every public drake_pio system must).
    """
    declared = getattr(system, "scalar_types", None)
    if declared is None:
        raise TypeError(f"{type(system).__name__} declares no scalar_types "
                        f"(expected a tuple drawn from {ALL_SCALAR_TYPES})")
    return tuple(declared)


def document_template_constructor(template) -> None:
    """Give each instantiation of a ``TemplateSystem`` a documented ``__init__``.

    The signature is ``_construct``'s without ``self`` and ``converter``; the text points at
    the class docstring (equation, port block, parameters).
    """
    for param in template.param_list:
        with _template_scope_without_stack():
            cls = template[param]
        sig = inspect.signature(cls._construct)
        params = [p for name, p in sig.parameters.items() if name not in ("self", "converter")]
        init = cls.__init__
        init.__signature__ = sig.replace(parameters=[sig.parameters["self"], *params])
        public = template.name.rstrip("_")
        init.__doc__ = (f"Constructor of {public}; its parameters are listed in help({public}) "
                        "(the class docstring).")


#: The line of a class docstring that :func:`system_ports` replaces by the port block.
PORTS_MARKER = ".. pydrake_system:: @system_ports"


def _port_block(name: str, inputs, outputs, optional, indent: str) -> str:
    lines = [".. pydrake_system::", "", f"    name: {name}"]
    for title, ports in (("input_ports", inputs), ("output_ports", outputs)):
        if ports:
            lines.append(f"    {title}:")
            lines += [f"    - {p}" + (" (optional)" if p in optional else "") for p in ports]
    return "\n".join(indent + line if line and k else line for k, line in enumerate(lines))


def _accessor(port: str, kind: str, reason: str | None):
    has = "HasInputPort" if kind == "input" else "HasOutputPort"
    get = "GetInputPort" if kind == "input" else "GetOutputPort"

    def accessor(self):
        if reason is not None and not getattr(self, has)(port):
            from .naming import system_label
            raise RuntimeError(f"{system_label(self)}: no {port} {kind} port ({reason})")
        return getattr(self, get)(port)

    accessor.__name__ = f"get_{port}_{kind}_port"
    accessor._generated = True
    accessor.__doc__ = (f"The ``{port}`` {kind} port"
                        + (f"; ``RuntimeError`` when absent ({reason})." if reason else "."))
    return accessor


def system_ports(*, inputs=(), outputs=(), optional=None, name=None, aliases=()):
    """Class decorator: declare a system's ports once, for its docstring and its accessors.

    Parameters
    ----------
    inputs, outputs : sequence of str
        Port names in declaration order.
    optional : dict of str to str, optional
        Ports an instance may lack, each with the reason shown when it does (e.g.
        ``{"observed_system_input": "B has no columns"}``).  They are marked ``(optional)`` in
        the block, and their accessors raise ``RuntimeError`` with the reason.
    name : str, optional
        The block's ``name:`` (default the class name; ``Impl`` of a ``TemplateSystem`` should
        give the public name).
    aliases : sequence of str, optional
        Output ports that also get the short accessor ``get_<port>_port()`` (kept from this
        library's first releases, e.g. ``get_measured_output_port``).

    The class docstring must hold the line :data:`PORTS_MARKER`; it becomes the
    ``.. pydrake_system::`` block.  Accessors the class (or a base) defines itself are kept.
    """
    optional = dict(optional or {})
    unknown = (set(optional) | set(aliases)) - set(inputs) - set(outputs)
    if unknown:
        raise ValueError(f"system_ports: optional ports {sorted(unknown)} are not declared")

    def decorate(cls):
        doc = cls.__doc__ or ""
        at = doc.find(PORTS_MARKER)
        if at < 0:
            raise ValueError(f"{cls.__name__}: the docstring has no {PORTS_MARKER!r} line")
        indent = doc[doc.rfind("\n", 0, at) + 1:at]
        cls.__doc__ = doc.replace(PORTS_MARKER, _port_block(name or cls.__name__, inputs, outputs,
                                                            optional, indent), 1)
        for kind, ports in (("input", inputs), ("output", outputs)):
            for port in ports:
                method = f"get_{port}_{kind}_port"
                existing = getattr(cls, method, None)
                if existing is None or getattr(existing, "_generated", False):
                    setattr(cls, method, _accessor(port, kind, optional.get(port)))
        for port in aliases:
            method = f"get_{port}_port"
            if method not in cls.__dict__:
                alias = _accessor(port, "output", optional.get(port))
                alias.__name__ = method
                setattr(cls, method, alias)
        cls.declared_ports = {"input": tuple(inputs), "output": tuple(outputs)}
        return cls

    return decorate


#: Drake's ``LuenbergerObserver`` input names, used by every observer here.
OBSERVER_INPUTS = ("observed_system_input", "observed_system_output")
_NO_KNOWN_INPUT = {"observed_system_input": "the plant has no known input: B has no columns"}
_NO_GUARD = {"measurement_valid": "measurement_policy='trust' declares none"}
#: The observers' outputs and optional ports, by family.
OBSERVER_OUTPUTS = {
    "luenberger": (("estimated_state", "estimated_output", "measurement_valid"),
                   {**_NO_KNOWN_INPUT, **_NO_GUARD}),
    "pi": (("estimated_state", "estimated_disturbance", "estimated_output", "measurement_valid"),
           {**_NO_KNOWN_INPUT, **_NO_GUARD}),
    "advanced": (("estimated_state", "estimated_disturbance", "estimated_output",
                  "design_parameter", "costs", "rejected_measurements"), dict(_NO_KNOWN_INPUT)),
}


def observer_ports(family: str, *, name: str | None = None):
    """:func:`system_ports` of an observer ``family`` of :data:`OBSERVER_OUTPUTS`
    (``"luenberger"``, ``"pi"`` or ``"advanced"``)."""
    outputs, optional = OBSERVER_OUTPUTS[family]
    return system_ports(inputs=OBSERVER_INPUTS, outputs=outputs, optional=optional, name=name)


def _module_of_frame(frame=2):
    """The module of the frame ``frame`` levels up: what pydrake's ``_get_module_from_stack``
    returns, without ``inspect.stack()``; looked up by the frame's ``__name__`` (``inspect.getmodule``
    by file name scans ``sys.modules`` when its cache misses)."""
    f = sys._getframe(frame)
    return sys.modules.get(f.f_globals.get("__name__")) or inspect.getmodule(f)


def define_template_system(name: str):
    """``@TemplateSystem.define(name)`` with the calling module as the template's scope.

    Given no ``scope``, pydrake's ``define`` finds that module with ``inspect.stack()``:
    about 0.1 s of CPU per template at import, profiled in ``drake-pio run``
    (docs/decisions/benchmarks.md).  The caller's frame names the same module at no cost.
    """
    from pydrake.systems.scalar_conversion import TemplateSystem
    return TemplateSystem.define(name, scope=_module_of_frame())


@contextlib.contextmanager
def _template_scope_without_stack():
    """Instantiate a ``TemplateSystem`` with pydrake's scope look-up done by frame.

    pydrake names the scope of each template and of each instantiation's ``ToScalarType``
    methods with ``inspect.getmodule(inspect.stack()[2][0])``; ``inspect.stack()`` reads the
    source context of every frame of the (deep, importing) stack, and for each importlib
    frame scans ``sys.modules``.  The package's templates made 80 such calls at import,
    measured at 2-3 s of CPU of ``drake-pio run`` (docs/decisions/benchmarks.md).  The same
    module is found from the frame itself; pydrake's function is restored on exit.
    """
    from pydrake.common import cpp_template
    from pydrake.systems import scalar_conversion
    modules = [m for m in (cpp_template, scalar_conversion) if hasattr(m, "_get_module_from_stack")]
    saved = [m._get_module_from_stack for m in modules]
    for m in modules:
        m._get_module_from_stack = _module_of_frame
    try:
        yield
    finally:
        for m, f in zip(modules, saved):
            m._get_module_from_stack = f


def own_context(system, context, *, mutable: bool = False):
    """``system``'s own context, given it or the root context of a diagram that holds it.

    The library's methods that read or write one system's state (``set_initial_estimate``,
    ``get_estimate``, the counters) accept either, as Drake's ``GetMyContextFromRoot`` users
    expect.  ``mutable`` asks for ``GetMyMutableContextFromRoot``.

    Raises
    ------
    ValueError
        ``context`` is neither ``system``'s context nor a root context of a diagram holding it.
    """
    try:
        system.ValidateContext(context)
        return context
    except (RuntimeError, ValueError, TypeError):
        pass
    try:
        return (system.GetMyMutableContextFromRoot(context) if mutable
                else system.GetMyContextFromRoot(context))
    except (RuntimeError, ValueError, TypeError) as e:
        from .naming import system_label
        raise ValueError(f"{system_label(system)}: context must be this system's context or the "
                         f"root context of a diagram that contains it ({e})") from e
