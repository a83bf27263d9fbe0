"""The atmospheric valves' full-stroke time, estimated on line from their positioners' feedback.

A positioner drives its valve towards the set-point at its rate limit, 1 / T_stroke of the full
stroke per second, while the set-point is far (the plant's (A5)-(A6): r tanh(e / (r tau)), within
1.3 % of r once |e| >= 5 r tau); close to it, slower. So the fastest motion seen while the command
is more than ``gap`` away from the position is the rate limit: T_stroke = 1 / (that speed). The
estimate starts at the design value and is refined by every large move (the departures, the PPU
inversion and the braking open and close Va1 and Va2 fully, well before the first stop).

Used by the brake controller (``control.brake``): its air brake anticipates the end of the stop by
a preview that grows with the stroke (the vacuum behind has to be vented before the vehicle is at
rest, through a valve that takes its stroke to open).
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

__all__ = ["ValveStrokeEstimator"]

STROKE_MIN_S = 0.05
STROKE_MAX_S = 30.0


class ValveStrokeEstimator:
    """Full-stroke time [s] of a set of valves (one estimate for all: same actuators).

    ``update(t_s, commands, positions)`` each tick with the commanded openings (the set-points the
    positioners were given, 0..1) and the positions fed back (0..1), one per valve; non-finite or
    missing values are skipped. The feedback may come slower than the ticks (the plant publishes
    it every 0.2 s): a speed is taken between two successive changes of a valve's position, while
    its set-point stayed more than ``gap`` away (the positioner at its rate limit). ``stroke_s``
    is the estimate (``design_s`` until a large move)."""

    def __init__(self, design_s: float, gap: float = 0.25, min_move: float = 0.02,
                 max_interval_s: float = 0.5):
        self.design_s = float(design_s)
        self.gap = float(gap)
        self.min_move = float(min_move)
        self.max_interval_s = float(max_interval_s)
        self.stroke_s = self.design_s
        self.measured = False
        # valve index -> [t_s, position, command, steady]: at its last change of position, and
        # whether the command stayed the same since
        self._last: dict = {}

    def set_design(self, design_s: float) -> None:
        """A new design value (live tuning): the estimate too while none is measured."""
        self.design_s = float(design_s)
        if not self.measured:
            self.stroke_s = self.design_s

    def update(self, t_s: float, commands: Optional[Sequence[float]],
               positions: Optional[Sequence[float]]) -> float:
        if commands is None or positions is None:
            return self.stroke_s
        t = float(t_s)
        if not math.isfinite(t):
            return self.stroke_s
        for i, (c, q) in enumerate(zip(commands, positions)):
            c, q = float(c), float(q)
            if not (math.isfinite(c) and math.isfinite(q)):
                continue
            last = self._last.get(i)
            if last is None:
                self._last[i] = [t, q, c, True]
                continue
            t0, q0, c0, steady = last
            if q == q0:                               # no new feedback (or at rest)
                if c != c0:
                    last[2], last[3] = c, False       # a new set-point within the interval
                continue
            self._last[i] = [t, q, c, True]
            dt, move = t - t0, abs(q - q0)
            # one interval of feedback, the set-point the same all along and far from the start
            # and from the end, on the same side: the positioner at its rate limit
            if steady and c == c0 and 0.0 < dt <= self.max_interval_s and move >= self.min_move \
                    and abs(c0 - q0) > self.gap and abs(c0 - q) > 0.5 * self.gap \
                    and (c0 - q) * (c0 - q0) > 0.0:
                t_obs = min(max(dt / move, STROKE_MIN_S), STROKE_MAX_S)
                if not self.measured or t_obs < self.stroke_s:
                    self.stroke_s = t_obs
                    self.measured = True
        return self.stroke_s
