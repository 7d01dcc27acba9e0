"""Scenarios: one YAML file in ``diagrams/`` per closed loop, one registered run function per kind.

A scenario module in this package registers its kind with
:func:`~drake_pio.scenarios.base.register_scenario`; :func:`discover` imports every module
here, so adding a scenario never touches the CLI.
"""

from .base import (ScenarioResult, diagrams_dir, discover, list_scenarios, load_scenario,
                   register_scenario, registered_kinds, run_scenario, save_arrays)
