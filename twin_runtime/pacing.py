"""Is a paced run keeping the requested real-time factor? (one mechanism for both backends)

The clock source under rclpy (twin_runtime.clock: its steady pacing timer, lockstep or not, and
run_composed) and the local backend's paced run (``pneumatic-twins run --rate-factor``) tell a
:class:`PaceMonitor` the sim time each tick reached. Over windows of ``window_s`` wall seconds it
compares the sim time run with what the requested factor asks for; a window that ran slower than
``TOLERANCE`` of it counts the ticks it fell behind and logs one warning, at most once per
``warn_every_s`` (the windows in between are counted in the next line)::

    real_time_factor: running at 0.52x of the requested 2x over the last 5.0 s (96 ticks behind,
    96 in all): this machine cannot keep up; lower real_time_factor (lockstep: 0 runs as fast as
    possible)

A pause (a debugger, a suspended process) is one slow window like any other. Changing the factor
(the tunable parameter) starts a new window.
"""
from __future__ import annotations

import time as _time
from typing import Callable, Optional

__all__ = ["PaceMonitor", "TOLERANCE", "WINDOW_S", "WARN_EVERY_S"]

#: a window that ran at less than this fraction of the requested factor is behind
TOLERANCE = 0.95
#: the measuring window [s of wall time]
WINDOW_S = 5.0
#: the warning is logged at most this often [s of wall time]
WARN_EVERY_S = 30.0
ROS_REMEDY = "lower real_time_factor (lockstep: 0 runs as fast as possible)"
LOCAL_REMEDY = "lower --rate-factor (0 or none: as fast as possible)"


class PaceMonitor:
    """Counts the ticks a paced run falls behind its requested real-time factor and warns.

    ``tick_ns``: the tick [ns]; ``warn(text)``: the logger call (a node logger's ``warning``);
    ``now``: the wall clock [s] (monotonic; a fake one in tests); ``setting``, ``remedy``: the
    setting's name and what to do, in the line. Attributes: ``behind_ticks``
    (in all), ``slow_windows``.
    """

    def __init__(self, tick_ns: int, warn: Callable[[str], None], *,
                 setting: str = "real_time_factor", remedy: str = ROS_REMEDY,
                 window_s: Optional[float] = None, warn_every_s: Optional[float] = None,
                 now: Callable[[], float] = _time.monotonic):
        self.tick_ns = int(tick_ns)
        self.setting, self.remedy = setting, remedy
        self._warn = warn
        self.window_s = float(WINDOW_S if window_s is None else window_s)
        self.warn_every_s = float(WARN_EVERY_S if warn_every_s is None else warn_every_s)
        self._now = now
        self.behind_ticks = 0
        self.slow_windows = 0
        self._wall0: Optional[float] = None
        self._sim0 = 0
        self._rtf = None
        self._warned_at: Optional[float] = None
        self._unsaid = 0            # slow windows since the last line

    def restart(self) -> None:
        """A new window from the next tick (the factor changed, the run was resumed)."""
        self._wall0 = None

    def tick(self, sim_ns: int, rtf: float) -> None:
        """The run reached ``sim_ns`` at the requested factor ``rtf`` (<= 0: not paced)."""
        if rtf is None or rtf <= 0:
            self._wall0 = None
            return
        now = self._now()
        if self._wall0 is None or rtf != self._rtf:
            self._wall0, self._sim0, self._rtf = now, int(sim_ns), rtf
            return
        wall = now - self._wall0
        if wall < self.window_s:
            return
        sim = (int(sim_ns) - self._sim0) * 1e-9
        achieved = sim / wall
        self._wall0, self._sim0 = now, int(sim_ns)
        if achieved >= TOLERANCE * rtf:
            return
        behind = int(round((wall * rtf - sim) * 1e9 / self.tick_ns))
        self.behind_ticks += behind
        self.slow_windows += 1
        self._unsaid += 1
        if self._warned_at is not None and now - self._warned_at < self.warn_every_s:
            return
        more = (f"; {self._unsaid - 1} more slow windows since the last warning"
                if self._unsaid > 1 and self._warned_at is not None else "")
        self._warned_at, self._unsaid = now, 0
        self._warn(f"{self.setting}: running at {achieved:.2g}x of the requested {rtf:g}x over "
                   f"the last {wall:.1f} s ({behind} ticks behind, {self.behind_ticks} in all"
                   f"{more}): this machine cannot keep up; {self.remedy}")
