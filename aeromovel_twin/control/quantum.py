"""The quantum of a quantised measurement, learned from the readings (pure logic, no ROS).

The encoder (``model/sensors.py``) counts pulses of pitch res: its position is a whole number of
pulses (x_0 + n res), and its speed is the count over its window W times res / W, a whole number of
quanta q = res / W (0.16 m/s with the paper's 3.2 cm pulses and W = 0.2 s, 0.5 m/s with a 0.1 m
pitch). The smallest nonzero speed reading is q itself (one pulse in the window, first seen at each
departure), and the smallest nonzero change of the position between two readings is res (one
pulse); so the controllers learn the resolution of the sensor they are given without being told
it. Comparisons of these readings with a finer signal (the phonic wheels' rim speed, the wheel
odometry) must allow for it: one pulse more or less is no slide, and a position inside the pulse
the encoder shows is no error. A reading without a quantum (a continuous signal) gives a quantum
of the order of its smallest step: the allowance vanishes.
"""
from __future__ import annotations

import math

__all__ = ["Quantum"]


class Quantum:
    """``update(value)`` with each reading (a speed [m/s]) or change of a reading (a position's
    step [m]) returns q, the smallest nonzero |value| seen (0 until the first nonzero one)."""

    def __init__(self):
        self.q = 0.0

    def update(self, value: float) -> float:
        av = abs(float(value))
        if av > 1e-9 and math.isfinite(av) and (self.q == 0.0 or av < self.q):
            self.q = av
        return self.q
