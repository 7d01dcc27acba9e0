"""Your own plant: Drake's AcrobotPlant with an unknown constant 0.2 N·m elbow torque, θ1 and θ2 measured.

Compares, on one loop, the nonlinear PI-Observer built from the plant itself
(``drake_pio.pi_observer_from_system``), the PI-Observer (2.9)-(2.10) on the plant's
linearisation, and Drake's ``SteadyStateKalmanFilter(system, context, W, V)`` on the extended
diagram built by hand; prints the errors after the transient.

    PYTHONPATH=. python examples/own_plant_acrobot.py [--q 1e8] [--out out/own_plant]
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from _own_plant import main  # noqa: E402

if __name__ == "__main__":
    main("acrobot", __doc__.splitlines()[0])
