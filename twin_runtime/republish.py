"""Publish on change, and everything again every period: what a controller node sends its plant.

    self._out = OnChange(period_s=0.2)
    ...
    def _tick(self):
        self._out.begin(now_ns)                       # once per tick
        if self._out.changed("vp1", vp1):             # a new value, or this tick refreshes all
            self._vp1_pub.publish(Float64(data=vp1))

A plant holds its last command (zero-order hold), so a command repeated every tick carries no
information; but a command watchdog (``aeromovel_twin.model.watchdog``: a topic silent for
``command_timeout_s``, 0.5 s by default, is a lost controller) needs each topic refreshed well within
its timeout, and so does a late joiner (a recorder, ``ros2 topic echo``). ``OnChange`` sends a value
when it differs from the last one sent under its key, and every key again on the first tick at
least ``period_s`` after the last full refresh. ``period_s`` = 0: every key every tick.
"""
from __future__ import annotations

__all__ = ["OnChange"]

_NONE = object()


class OnChange:
    """Per-key change detection with a periodic full refresh (keys: any hashable; values compared
    with ``!=``, so a NaN is always new). ``period_s`` [s] >= 0 (0: every key every tick)."""

    __slots__ = ("period_ns", "everything", "_last", "_t_all_ns")

    def __init__(self, period_s: float):
        period_s = float(period_s)
        if not period_s >= 0.0:
            raise ValueError(f"OnChange: period_s = {period_s!r}: accepted >= 0 s")
        self.period_ns = int(round(period_s * 1e9))
        self.everything = True
        self._last = {}
        self._t_all_ns = None

    def begin(self, now_ns: int) -> bool:
        """Start a tick at ``now_ns`` [ns]; True when this tick refreshes every key."""
        t = self._t_all_ns
        self.everything = (self.period_ns == 0 or t is None or now_ns - t >= self.period_ns
                           or now_ns < t)       # the clock went back (a new run): refresh
        if self.everything:
            self._t_all_ns = now_ns
        return self.everything

    def changed(self, key, value) -> bool:
        """True when ``value`` is to be sent under ``key`` this tick (and it is remembered as sent)."""
        if self.everything or self._last.get(key, _NONE) != value:
            self._last[key] = value
            return True
        return False

    def forget(self) -> None:
        """Send every key at the next ``changed`` (e.g. after the node stopped publishing)."""
        self._last.clear()
