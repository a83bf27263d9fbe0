"""On-line estimate of the ambient pressure from the chamber transmitters (issue 22, item 3).

The controllers' pneumatic model (the valve law (19), the chamber equations (12)/(14), the vent
decisions) is written around the ambient pressure p_atm. A fixed 101 325 Pa is wrong by the
weather (+-3 kPa) and by the altitude. A chamber whose atmospheric valve is open and through
which no air flows is AT the ambient pressure: with the vehicle at rest and the valve commanded
fully open for ``settle_s`` (its stroke and the chamber's emptying), the transmitter reads p_atm
plus its noise. The estimate is the low-pass (time constant ``filter_s``) of those readings. At
start-up, before any such rest, the first tick at rest with the two chambers within
``startup_band_pa`` of each other (a line at rest and equalised: nothing is stored in it) gives the
first estimate, so the first departure already has it. Between rests the estimate is held. Readings outside
``[lo_pa, hi_pa]`` (a sensor fault) are not used. Pure: no ROS.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import Section, param, require_order

__all__ = ["AmbientParams", "AmbientEstimator"]


@dataclass(frozen=True)
class AmbientParams(Section):
    """Ambient-pressure estimator (``ambient.*`` of both controller nodes)."""

    _name = "ambient"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True,
                         description="1 = estimate the ambient pressure while vented at rest, 0 = use the nominal p_atm")
    settle_s: float = param(2.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                            description="a chamber counts as vented this long after its atmospheric valve was commanded fully open at rest (the valve's stroke and the chamber's emptying) [s]")
    filter_s: float = param(1.0, 0.0, 600.0, lo_open=False, unit="s", tunable=True,
                            description="time constant of the estimate's low-pass (the transmitters' noise) [s]")
    rest_speed_mps: float = param(0.05, 0.0, 5.0, unit="m/s", tunable=True,
                                  description="|measured speed| below which the vehicle is at rest [m/s]")
    startup_band_pa: float = param(300.0, 0.0, 1e4, lo_open=False, unit="Pa", tunable=True,
                                   description="at start-up, chambers at rest within this of each other read the ambient (0 = wait for a vented rest) [Pa]")
    lo_pa: float = param(7.0e4, 1.0e4, 1.2e5, unit="Pa",
                         description="readings below this are a fault, not the ambient (7e4 Pa: 3 000 m altitude) [Pa]")
    hi_pa: float = param(1.1e5, 1.0e4, 2.0e5, unit="Pa",
                         description="readings above this are a fault, not the ambient [Pa]")

    def _check(self):
        require_order("ambient.hi_pa", self.hi_pa, ">", "ambient.lo_pa", self.lo_pa, "Pa")


class AmbientEstimator:
    """``update(t_s, vented, speed_mps, pressures)`` once per tick; ``p_atm`` the estimate [Pa].

    vented: per chamber, whether its atmospheric valve is commanded fully open (the caller knows
    its phase's commands); pressures: the measured chamber pressures [Pa] in the same order."""

    def __init__(self, params: AmbientParams | None = None, nominal_pa: float = 101325.0):
        self.p = params if params is not None else AmbientParams()
        self.nominal_pa = float(nominal_pa)
        self.p_atm = self.nominal_pa
        self.estimated = False          # a reading has been taken
        self._since = None              # per chamber: time since which it has been vented at rest
        self._t = None

    def update(self, t_s, vented, speed_mps, pressures):
        p = self.p
        t = float(t_s)
        dt = 0.0 if self._t is None else max(0.0, t - self._t)
        self._t = t
        if not p.enabled:
            return self.p_atm
        n = len(vented)
        if self._since is None or len(self._since) != n:
            self._since = [None] * n
        at_rest = math.isfinite(speed_mps) and abs(speed_mps) < p.rest_speed_mps
        if not at_rest:                 # moving: no chamber is vented at rest, nothing to read
            self._since = [None] * n
            return self.p_atm
        good = []
        for i in range(n):
            if not (vented[i] and at_rest):
                self._since[i] = None
                continue
            if self._since[i] is None:
                self._since[i] = t
            pi = float(pressures[i])
            if not (math.isfinite(pi) and p.lo_pa <= pi <= p.hi_pa):
                continue
            if t - self._since[i] >= p.settle_s:
                good.append(pi)
        if not good and not self.estimated and at_rest and n == 2 and p.startup_band_pa > 0.0:
            p1, p2 = float(pressures[0]), float(pressures[1])
            if all(math.isfinite(q) and p.lo_pa <= q <= p.hi_pa for q in (p1, p2)) \
                    and abs(p1 - p2) <= p.startup_band_pa:
                good = [p1, p2]
        if good:
            mean = sum(good) / len(good)
            if not self.estimated:
                self.p_atm = mean
                self.estimated = True
            else:
                k = min(dt / p.filter_s, 1.0) if p.filter_s > 0.0 else 1.0
                self.p_atm += k * (mean - self.p_atm)
        return self.p_atm
