"""Former home of the API-Observer's design math: an alias kept for one release.

The code is now :mod:`drake_pio.design.advanced` (parameters, criteria, cost, triple, lattice,
selection rule) and :mod:`drake_pio.design.advanced_bank` (the discrete banks);
docs/decisions/advanced-observer.md.
"""

import warnings

from .advanced import (CRITERIA, APIParameters, QLattice, Selection, api_cost,  # noqa: F401
                       q_lattice, q_triple, select_design_parameter, validate_api_parameters)
from .advanced_bank import DiscreteAPIBank, InnovationBank  # noqa: F401

warnings.warn("drake_pio.design.api is renamed drake_pio.design.advanced (and .advanced_bank); "
              "the alias will be removed in the next release", DeprecationWarning, stacklevel=2)
