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
* :func:`document_template_constructor` — a ``@TemplateSystem.define`` class gets its
  ``__init__`` from pydrake (``(*args, **kwargs)``, no text); this puts the ``_construct``
  signature and a one-line pointer to the class docstring on it, so ``help()`` shows both.
"""

from __future__ import annotations

import contextlib
import inspect
import sys

__all__ = ["ALL_SCALAR_TYPES", "FLOAT_ONLY", "SYSTEM_FACTORIES", "declared_scalar_types",
           "document_template_constructor"]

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


def _module_of_frame(frame=2):
    """``inspect.getmodule`` of the frame ``frame`` levels up: what pydrake's
    ``_get_module_from_stack`` returns, without ``inspect.stack()``."""
    return inspect.getmodule(sys._getframe(frame))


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
