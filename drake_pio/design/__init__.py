"""Design math (numpy/scipy only, no pydrake): extended model, checks, Riccati gains, pole
placement and the matched Luenberger rule, discretisation, the API-Observer's selection rule,
the criterion P_K (3.32)."""

from .advanced import (CRITERIA, APIParameters, Criterion, QLattice, Selection, api_cost,
                       q_lattice, q_triple, register_criterion, select_design_parameter,
                       validate_api_parameters)
from .advanced_bank import DiscreteAPIBank, InnovationBank
from .criterion import CriterionPoint, performance_criterion
from .discrete import DiscreteObserver, discrete_pi_observer, discretize_observer, zoh
from .extended import ExtendedModel, check_pi_observability, convergence_condition, extended_model
from .placement import (LUENBERGER_SHAPES, butterworth_poles, chain_feedback_gain,
                        chain_observer_gain, characteristic_polynomial, fastest_poles,
                        integrator_chain, luenberger_gain_place, luenberger_poles_matching,
                        matched_luenberger_poles)
from .riccati import (Q_MAX, Q_MIN, ObserverGainGrid, PIObserverGain, luenberger_gain_lqr,
                      pi_observer_gain, solve_observer_riccati)
