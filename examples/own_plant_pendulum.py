"""Your own plant: a 1 rad pendulum swing with an unknown constant 0.3 N·m torque (Drake's PendulumPlant).

Compares, on one loop, the nonlinear PI-Observer built from the plant itself
(``drake_pio.pi_observer_from_system``), the PI-Observer (2.9)-(2.10) on the plant's
linearisation, and Drake's ``SteadyStateKalmanFilter(system, context, W, V)`` on the extended
diagram built by hand; prints the errors after the transient.

    PYTHONPATH=. python examples/own_plant_pendulum.py [--q 1e8] [--out out/own_plant]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _own_plant import main  # noqa: E402

if __name__ == "__main__":
    main("pendulum", __doc__.splitlines()[0])
