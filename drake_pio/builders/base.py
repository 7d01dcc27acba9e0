"""What every closed-loop builder returns.

Each loop of the thesis is wired by one verb, ``make_<loop>_diagram(config)``, beside its config
dataclass in ``drake_pio.builders.<loop>``. The verb returns a :class:`BuiltDiagram` (or a
subclass that adds loop-specific fields), so scenarios, sweeps and tests read every loop alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class BuiltDiagram:
    """A built closed loop.

    Attributes
    ----------
    diagram : pydrake.systems.framework.Diagram
        The built diagram.
    config : object
        The config dataclass it was built from.
    loggers : dict[str, VectorLogSink]
        The loop's signal loggers by name (e.g. ``"state"``, ``"control"``).
    parts : dict[str, System]
        The loop's subsystems that callers need by role (e.g. ``"plant"``, ``"controller"``,
        ``"observer"``).
    """

    diagram: object
    config: object
    loggers: dict = field(default_factory=dict)
    parts: dict = field(default_factory=dict)
