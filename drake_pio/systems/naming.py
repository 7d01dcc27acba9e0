"""System names the way Drake gives them: a name the user passes is kept, none means unique.

Drake's own systems start with an empty name; ``DiagramBuilder.AddSystem`` then names each
one after its type and memory address (``System::GetMemoryObjectName()``, e.g.
``drake_pio.systems.observers.PIObserver@000055a5a682ecc0``), so any number of unnamed
systems of one class coexist in a builder.  A fixed default name (``name="pi_observer"``)
defeats that: the second instance makes ``Build()`` fail Drake's unique-name check, which
pydrake 1.51.1 reports as a ``SystemExit`` from a ``DRAKE_DEMAND``.  Record:
docs/decisions/observers.md.

Use in a system's constructor::

    label = apply_name(self, name, "PIObserver")   # label: for error messages only
"""

from __future__ import annotations


def apply_name(system, name: str | None, kind: str) -> str:
    """Set ``name`` on ``system`` when one is given and return a label for error messages.

    Parameters
    ----------
    system : pydrake System
        The system being constructed.
    name : str or None
        The user's name, kept as given; ``None`` leaves the name empty so that
        ``DiagramBuilder.AddSystem`` assigns Drake's unique default.
    kind : str
        The class name, used as the label while the system has no name.

    Raises
    ------
    TypeError
        ``name`` is neither a str nor None.
    ValueError
        ``name`` is the empty string (Drake would replace it silently).
    """
    if name is None:
        return kind
    if not isinstance(name, str):
        raise TypeError(f"{kind}: name must be a str or None, got {type(name).__name__} {name!r}")
    if not name:
        raise ValueError(f"{kind}: name must be non-empty (pass None for Drake's unique default)")
    system.set_name(name)
    return name


def system_label(system) -> str:
    """``system``'s name, or its class name while it has none (for error messages; a
    template instantiation such as ``SpringChain_[float]`` is labelled ``SpringChain``)."""
    return system.get_name() or type(system).__name__.split("_𝓣")[0]
