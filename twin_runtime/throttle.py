"""Throttled node warnings with counts, the rclpy way (one mechanism for every node, both backends).

    self._warn = WarningThrottle(node, period_s=5.0)
    self._warn.warning(topic, f"{topic}: {v:g} outside [0, 1]; clamped to 1")   # key, text

rclpy's ``logger.warning(text, throttle_duration_sec=D)`` logs a call site at most once per D seconds
(of the node's clock) and drops the rest silently; :class:`WarningThrottle` keeps that rule per
*key* (a topic, a kind of problem), on the node's clock (sim time on both backends; a clock source,
whose own clock under rclpy is the system's, gives its sim time as ``now_ns``), and counts what it
suppressed:

* the first occurrence of a key is logged at once;
* repeats within ``period_s`` (5 s) of the last logged line are not logged, only counted; a repeat
  of the very same text waits ``same_period_s`` (60 s) instead: a command that stays wrong is said
  once a minute, a problem that changes (another value) once per ``period_s``;
* the next line logged for the key ends with ``(N more like this in the last T s)``;
* :meth:`flush` (called by the runtime at the end of a run, :func:`flush_all`) logs
  ``<key>: N more like this (the last at t = X s)`` for every key with suppressed repeats.

So a command that is out of range on every tick of a 240-tick run gives a handful of lines (one per
``period_s``), not 240, and nothing is lost: the counts add up to the occurrences.
``twin_runtime.field.replay`` reads these lines back into its ``warnings`` report
(:func:`parse_count`). The logger calls go through ``node.get_logger()`` (rclpy's RcutilsLogger or
the local backend's LocalLogger, which accepts rclpy's ``throttle_duration_sec=`` / ``once=`` too).
"""
from __future__ import annotations

import re
from typing import Dict, Optional, Tuple

__all__ = ["WarningThrottle", "flush_all", "parse_count", "DEFAULT_PERIOD_S"]

DEFAULT_PERIOD_S = 5.0
DEFAULT_SAME_PERIOD_S = 60.0
_S_TO_NS = 1_000_000_000
_ATTR = "_twin_warning_throttles"
_SUFFIX = re.compile(r" \((\d+) more like this in the last [^)]*\)$")
_FINAL = re.compile(r"^(?P<key>.*): (?P<n>\d+) more like this \(the last at t = [^)]*\)$")


class WarningThrottle:
    """Per-key throttled warnings with suppressed counts (see the module docstring).

    ``node``: the node handle (rclpy Node or LocalNode); ``period_s``, ``same_period_s`` [s] of the
    node's clock (a changed text, the same text again); ``now_ns``: the time [ns] to use instead
    of the node's clock (a plant's sim time: under rclpy the clock source's node clock is the
    system's, a wall time since 1970 in its counts' "the last at t = ...").
    """

    def __init__(self, node, period_s: float = DEFAULT_PERIOD_S,
                 same_period_s: float = DEFAULT_SAME_PERIOD_S, now_ns=None):
        if not (period_s >= 0.0 and same_period_s >= period_s):
            raise ValueError(f"period_s = {period_s!r}, same_period_s = {same_period_s!r}: "
                             "accepted 0 <= period_s <= same_period_s [s]")
        self.same_period_ns = int(round(same_period_s * _S_TO_NS))
        self._log = node.get_logger()
        if now_ns is None:
            clock = node.get_clock()
            now_ns = lambda: clock.now().nanoseconds          # noqa: E731
        self._now_ns = now_ns
        self.period_ns = int(round(period_s * _S_TO_NS))
        #: key -> [t of the last logged line (ns), suppressed since, t of the last suppressed (ns),
        #:         the text last logged, its level]
        self._state: Dict[str, list] = {}
        self.total: Dict[str, int] = {}
        try:                         # so that the runtime can flush the counts at the end
            lst = getattr(node, _ATTR, None)
            if lst is None:
                lst = []
                setattr(node, _ATTR, lst)
            lst.append(self)
        except AttributeError:       # a node class with __slots__: no final flush, counts kept
            pass

    def _emit(self, level: str, text: str) -> None:
        getattr(self._log, level)(text)

    def log(self, level: str, key: str, text: str) -> bool:
        """Log ``text`` at ``level`` ('warning', 'error', 'info') unless ``key`` was logged less
        than ``period_s`` ago (then count it). Returns True when a line was written."""
        now = self._now_ns()
        self.total[key] = self.total.get(key, 0) + 1
        st = self._state.get(key)
        if st is not None and now - st[0] < (self.same_period_ns if text == st[3]
                                             else self.period_ns):
            st[1] += 1
            st[2] = now
            return False
        line = text
        if st is not None and st[1]:
            line = f"{text} ({st[1]} more like this in the last {(now - st[0]) / _S_TO_NS:g} s)"
        self._state[key] = [now, 0, now, text, level]
        text = line
        self._emit(level, text)
        return True

    def warning(self, key: str, text: str) -> bool:
        return self.log("warning", key, text)

    def error(self, key: str, text: str) -> bool:
        return self.log("error", key, text)

    def pending(self) -> Dict[str, int]:
        """{key: repeats suppressed since its last logged line} (non-zero only)."""
        return {k: st[1] for k, st in self._state.items() if st[1]}

    def flush(self) -> None:
        """Log ``<key>: N more like this (the last at t = X s)`` for each key with suppressed
        repeats, and reset those counts (idempotent)."""
        for key, st in self._state.items():
            if st[1]:
                self._emit(st[4], f"{key}: {st[1]} more like this (the last at t = "
                                      f"{st[2] / _S_TO_NS:.3f} s)")
                st[1] = 0


def flush_all(nodes) -> None:
    """:meth:`WarningThrottle.flush` of every throttle created on these node handles (an iterable
    of nodes, or a {name: node} dict): the end of a run."""
    if isinstance(nodes, dict):
        nodes = nodes.values()
    for n in nodes:
        for th in getattr(n, _ATTR, None) or ():
            th.flush()


def parse_count(message: str) -> Tuple[str, int, Optional[str]]:
    """A logged line -> ``(base text, occurrences it stands for, final-line key or None)``.

    ``"x (4 more like this in the last 5 s)"`` -> ``("x", 5, None)``; a :meth:`flush` line
    ``"k: 3 more like this (the last at t = 9.000 s)"`` -> ``("", 3, "k")``; any other line counts 1.
    """
    m = _FINAL.match(message)
    if m:
        return "", int(m.group("n")), m.group("key")
    m = _SUFFIX.search(message)
    if m:
        return message[:m.start()], int(m.group(1)) + 1, None
    return message, 1, None
