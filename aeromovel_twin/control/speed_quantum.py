"""The measured speed's quantum, learned from the readings (pure logic, no ROS).

The encoder's speed is a pulse count over its window W times the pitch res, divided by W
(``model/sensors.py``): every reading is a whole number of quanta q = res / W (0.16 m/s with the
paper's 3.2 cm pulses and W = 0.2 s, 0.5 m/s with a 0.1 m pitch). The smallest nonzero reading is
q itself (one pulse in the window, first seen at each departure), so the controllers learn the
resolution of the sensor they are given without being told it. Comparisons of the measured speed
with a finer signal (the phonic wheels' rim speed) must allow a quantum or so of difference: one
pulse more or less in the window is no slide. A speed signal without a quantum (a continuous
reading) gives a q of the order of its smallest value: the allowance vanishes.
"""
from __future__ import annotations

import math

__all__ = ["SpeedQuantum"]


class SpeedQuantum:
    """``update(v)`` with each measured speed [m/s] returns q [m/s], the smallest nonzero |v| seen
    (0 until the first nonzero reading)."""

    def __init__(self):
        self.q = 0.0

    def update(self, v_mps: float) -> float:
        av = abs(float(v_mps))
        if av > 1e-9 and math.isfinite(av) and (self.q == 0.0 or av < self.q):
            self.q = av
        return self.q
