"""drake_pio — the Proportional-Integral-Observer technique (Liu) as Drake systems.

Layers, each importing only those below it:
``design`` (numpy/scipy) → ``systems`` (Drake LeafSystems) → ``builders`` (diagrams)
→ ``scenarios`` / ``cli`` / ``sweep``.
"""

from .design import *  # noqa: F401,F403

from .errors import (DimensionError, NonFiniteError, ObservabilityError, RiccatiError,
                     SingularDecouplingError)

__version__ = "0.1.0"
