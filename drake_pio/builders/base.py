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
    loggers : dict[str, LoggedSignal]
        The loop's logged signals by name (e.g. ``"state"``, ``"control"``), each a
        :class:`~drake_pio.simulation.LoggedSignal` of the loop's one
        :class:`~drake_pio.simulation.SharedLogger`; read with
        :func:`~drake_pio.simulation.log_arrays`.
    parts : dict[str, System]
        The loop's subsystems that callers need by role (e.g. ``"plant"``, ``"controller"``,
        ``"observer"``).
    """

    diagram: object
    config: object
    loggers: dict = field(default_factory=dict)
    parts: dict = field(default_factory=dict)
