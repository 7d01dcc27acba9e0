"""Former home of the API-Observer system: an alias kept for one release.

The code is now :mod:`drake_pio.systems.advanced_observer`; docs/decisions/advanced-observer.md.
"""

import warnings

from .advanced_observer import (AdvancedPIObserver, AdvancedPIObserverBase,  # noqa: F401
                                ContinuousAdvancedPIObserver, DiscreteAdvancedPIObserver)

warnings.warn("drake_pio.systems.api_observer is renamed drake_pio.systems.advanced_observer; "
              "the alias will be removed in the next release", DeprecationWarning, stacklevel=2)
