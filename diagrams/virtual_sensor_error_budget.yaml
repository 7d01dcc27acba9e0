# The virtual sensor of §4.2 (Figs. 4.7-4.10) with a valve model that differs from the valve:
# the sensor's flows scaled by ±2 %, ±5 % and by +5 % extending / -5 % retracting against the plant's.
# The thesis's sensor uses fitted lookup tables (Figs. 4.5-4.6); virtual_sensor.yaml uses the plant's own law.
kind: virtual_sensor_error_budget
description: "Virtual sensor error budget: sensor valve model ±2 %, ±5 %, by direction"
flow_scales: [[1.0, 1.0], [1.02, 1.02], [0.98, 0.98], [1.05, 1.05], [0.95, 0.95], [1.05, 0.95]]
