"""Design math (numpy/scipy only, no pydrake): extended model, checks, Riccati gains, discretisation."""

from .discrete import DiscreteObserver, discrete_pi_observer, discretize_observer, zoh
from .extended import ExtendedModel, check_pi_observability, convergence_condition, extended_model
from .riccati import (Q_MAX, Q_MIN, ObserverGainGrid, PIObserverGain, luenberger_gain_lqr,
                      luenberger_gain_place, pi_observer_gain, solve_observer_riccati)
