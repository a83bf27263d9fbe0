"""The controllers' position fix at the balises (issue 22, item 3): pure logic, no ROS.

The encoder counts pulses on a wheel and converts them with the nominal pitch, so its position
drifts with the wheel's real radius (a worn wheel 2 % smaller reads 2 % long: 13 m over the 655 m
leg). A balise (transponder) at a known position b_i on the track (``line.balise_positions_m``)
tells the vehicle where it is when it passes: the reader (``model.sensors.BaliseReader``) sends the
telegram (i, b_i, e_i) with the encoder position e_i at the passage. From then on the position the
controllers use is

    x = b_i + (x_enc - e_i) / s                                                          (F1)

with s the encoder's distance scale (measured / true distance), estimated from the last two fixes
at different balises j, i at least ``min_baseline_m`` apart:

    s = (e_i - e_j) / (b_i - b_j)                                                        (F2)

(1 until two fixes; clamped to 1 +- ``max_scale_error``; used once it differs from 1 by more than
``scale_deadband``), and the speed the controllers use is v_enc / s, the derivative of (F1).
Before the first fix x = x_enc. A fix is applied (the reference (b_i, e_i)
of (F1) taken) only when it moves the position by more than ``deadband_m`` or changes the scale:
the encoder's own 3.2 cm pulses and the reader's jitter make a smaller correction noise (the fix
is no finer than the encoder that carries it), so a line without drift keeps the encoder's
position to the last digit. A telegram that would move the position by more than
``max_correction_m`` (a misread or a balise not where the line says) is refused with the reason,
and a malformed one too.

How it combines with the wheel-radius estimator (``control/wheel_radius.py``): that one measures
the wheels' radius against the encoder, so it corrects the wheel odometry to the encoder's scale;
an encoder on a wheel shares that wheel's radius error, which only a fix on the track reveals.
(F2) is that scale; the brake controller's odometry, blended with the fixed position, follows it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import Section, param

__all__ = ["PositionFixParams", "PositionFix"]


@dataclass(frozen=True)
class PositionFixParams(Section):
    """The position fix (``position_fix.*`` of the controllers and the trip sequencer)."""

    _name = "position_fix"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True,
                         description="1 = correct the measured position at each balise telegram "
                                     "(/aeromovel/measured/balise), 0 = the encoder alone")
    max_correction_m: float = param(30.0, 0.0, 1000.0, unit="m",
                                    description="a telegram that moves the position by more than "
                                                "this is refused (a misread balise) [m]")
    min_baseline_m: float = param(100.0, 1.0, 1e5, unit="m",
                                  description="the encoder's scale (F2) from two fixes at least "
                                              "this far apart [m]")
    deadband_m: float = param(0.05, 0.0, 10.0, lo_open=False, unit="m",
                              description="a fix moving the position by less than this is not "
                                          "applied (the encoder's pulse 3.2 cm and the reader's "
                                          "jitter: noise, not drift) [m]")
    scale_deadband: float = param(0.002, 0.0, 0.5, lo_open=False, unit="",
                                  description="the scale (F2) is used once it differs from 1 by "
                                              "more than this (two fixes 595 m apart resolve "
                                              "~1e-4) [-]")
    max_scale_error: float = param(0.1, 0.0, 0.5, lo_open=False, unit="",
                                   description="the scale (F2) is clamped to 1 +- this [-]")


class PositionFix:
    """``telegram(data)`` on each balise message (returns None, or the reason it was refused);
    ``position(x_enc)`` the fixed position (F1) [m], ``speed(v_enc)`` [m/s]; ``scale`` (F2),
    ``fixes`` (count)."""

    def __init__(self, params: PositionFixParams | None = None, balises=()):
        self.p = params if params is not None else PositionFixParams()
        self.balises = tuple(float(b) for b in balises)
        self.scale = 1.0
        self.fixes = 0               # fixes applied
        self._ref = None             # (b_i, e_i) of (F1)
        self._last = None            # (b_j, e_j) of the last passage, for (F2)

    def position(self, x_enc: float) -> float:
        if self._ref is None:
            return x_enc
        b, e = self._ref
        return b + (x_enc - e) / self.scale                                  # (F1)

    def speed(self, v_enc: float) -> float:
        """The encoder's speed on the fixed scale, the time derivative of (F1) [m/s]."""
        return v_enc / self.scale

    def telegram(self, data):
        if not self.p.enabled:
            return None
        try:
            i, b, e = (float(v) for v in data)
        except (TypeError, ValueError):
            return f"telegram {data!r}: expected [index, position_m, encoder_position_m]"
        if not (math.isfinite(b) and math.isfinite(e) and i.is_integer()
                and 0 <= i < len(self.balises) and abs(self.balises[int(i)] - b) < 1e-6):
            return (f"telegram {list(data)!r}: not a balise of the line "
                    f"(line.balise_positions_m {list(self.balises)})")
        x_now = self.position(e)
        if abs(b - x_now) > self.p.max_correction_m:
            return (f"balise {int(i)} at {b:g} m read at {x_now:.2f} m: a correction of "
                    f"{b - x_now:+.2f} m > max_correction_m {self.p.max_correction_m:g} m: refused")
        scale = self.scale
        if self._last is not None and abs(b - self._last[0]) >= self.p.min_baseline_m:
            s = (e - self._last[1]) / (b - self._last[0])                    # (F2)
            lim = self.p.max_scale_error
            s = min(max(s, 1.0 - lim), 1.0 + lim)
            if abs(s - 1.0) > self.p.scale_deadband:
                scale = s
        self._last = (b, e)
        if abs(b - x_now) > self.p.deadband_m or scale != self.scale:
            self.scale = scale
            self._ref = (b, e)
            self.fixes += 1
        return None
