"""The quantum of a quantised measurement, learned from its readings (pure logic, no ROS).

The encoder (``model/sensors.py``) counts pulses of pitch res; its speed is the count over its
window W times res / W, a whole number of quanta q = res / W (0.16 m/s with the paper's 3.2 cm
pulses and W = 0.2 s, 0.5 m/s with a 0.1 m pitch). The smallest nonzero speed reading is q itself
(one pulse in the window, first seen at each departure), so the controllers learn the resolution
of the sensor they are given without being told it. Comparisons of the measured speed with a finer
signal (the phonic wheels' rim speed) must allow for it: one pulse more or less in the window is
no slide (``control/trajectory.py``, the slide limiter; ``control/brake.py``, the rolling check of
the mass and wheel-radius estimates). A reading without a quantum (a continuous signal) gives a
quantum of the order of its smallest value: the allowance vanishes.
"""
from __future__ import annotations

import math

__all__ = ["Quantum"]


class Quantum:
    """``update(value)`` with each reading (a speed [m/s]) returns q, the smallest nonzero |value|
    seen (0 until the first nonzero one)."""

    def __init__(self):
        self.q = 0.0

    def update(self, value: float) -> float:
        av = abs(float(value))
        if av > 1e-9 and math.isfinite(av) and (self.q == 0.0 or av < self.q):
            self.q = av
        return self.q
