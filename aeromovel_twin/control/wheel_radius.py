"""On-line estimate of the wheel radius against the position encoder (issue 22, item 3).

The brake controller's odometry and its ABS turn the phonic wheels' angular speeds into speed
with the wheel radius r; a worn or re-profiled wheel (+-2 %) makes the odometry 2 % wrong, which
at the stop is +-0.15 m. While the wheels roll (no ABS event, measured slip small: the adhesion
keeps their creep ~1e-4) the distance the encoder counts over a stretch of the line is the arc the
wheels turn, so

    r_hat = sum |dx_enc| / sum |w_mean| dt

over every rolling tick faster than ``min_speed_mps`` and with |measured acceleration| below
``max_accel_mps2`` (cruise); the estimate replaces the nominal radius
once ``min_distance_m`` have been counted (the encoder's 3.2 cm quantum is then < 0.1 % of it)
and differs from the nominal radius by more than ``deadband`` (the rolling creep at cruise biases
the ratio by ~0.1 %), clamped to the nominal +- ``max_deviation``. Pure: no ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import Section, param

__all__ = ["WheelRadiusParams", "WheelRadiusEstimator"]


@dataclass(frozen=True)
class WheelRadiusParams(Section):
    """Wheel-radius estimator (``wheel_radius.*`` of the brake controller)."""

    _name = "wheel_radius"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True,
                         description="1 = estimate the wheel radius against the encoder, 0 = use the nominal radius")
    max_accel_mps2: float = param(0.2, 0.0, 10.0, lo_open=False, unit="m/s^2", tunable=True,
                                  description="... and below this |measured acceleration| (at cruise: the unpowered wheels' creep, which their angular acceleration needs, and the tone wheels' lag vanish; at 1 m/s^2 they bias the ratio by ~4 % over the first 50 m) [m/s^2]")
    min_speed_mps: float = param(5.0, 0.0, 50.0, lo_open=False, unit="m/s", tunable=True,
                                 description="the ratio is accumulated only faster than this (the tone wheels' resolution) [m/s]")
    min_distance_m: float = param(100.0, 1.0, 1e5, unit="m", tunable=True,
                                  description="encoder distance after which the estimate is used [m]")
    deadband: float = param(0.005, 0.0, 0.5, lo_open=False, unit="", tunable=True,
                            description="the estimate replaces the nominal radius only when it differs by more than this share (the rolling creep at cruise biases the ratio by ~0.1 %: below that the nominal radius is as good) [-]")
    max_deviation: float = param(0.05, 0.0, 0.5, lo_open=False, unit="", tunable=True,
                                 description="the estimate is clamped to the nominal radius times 1 +- this [-]")


class WheelRadiusEstimator:
    """``update(dt, x_enc, wheel_speeds, rolling, speed, accel)`` once per tick; ``radius_m`` [m]."""

    def __init__(self, params: WheelRadiusParams | None = None, nominal_m: float = 0.25):
        self.p = params if params is not None else WheelRadiusParams()
        self.nominal_m = float(nominal_m)
        self.radius_m = self.nominal_m
        self._x_prev = None
        self._dist = 0.0
        self._angle = 0.0

    def update(self, dt, x_enc_m, wheel_speeds, rolling, speed_mps, accel_mps2=0.0):
        p = self.p
        x = float(x_enc_m)
        x_prev, self._x_prev = self._x_prev, x
        if not p.enabled or x_prev is None or wheel_speeds is None or not rolling \
                or not abs(speed_mps) > p.min_speed_mps or not abs(accel_mps2) < p.max_accel_mps2 \
                or dt <= 0.0:
            return self.radius_m
        w = 0.5 * (abs(wheel_speeds[0]) + abs(wheel_speeds[1]))
        dx = abs(x - x_prev)
        if not (math.isfinite(w) and math.isfinite(dx)):
            return self.radius_m
        self._dist += dx
        self._angle += w * dt
        if self._dist >= p.min_distance_m and self._angle > 0.0:
            r = self._dist / self._angle
            lo, hi = self.nominal_m * (1.0 - p.max_deviation), self.nominal_m * (1.0 + p.max_deviation)
            r = min(max(r, lo), hi)
            self.radius_m = r if abs(r / self.nominal_m - 1.0) > p.deadband else self.nominal_m
        return self.radius_m
