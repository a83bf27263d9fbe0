"""The views' input: subscriptions of a node handle to a graph's topics, with a wall-clock rate cap.

``TopicTap(node, topics, sink, max_rate_hz)`` subscribes ``node`` (a LocalNode or an rclpy Node: the
handle methods of docs/architecture.md only) to every ``(topic, type_name)`` and calls
``sink(topic, t_ns, msg)`` with the node clock's time (sim time) for each message, except that on
each topic a message is dropped when it comes less than ``1 / max_rate_hz`` wall seconds after the
last one passed. Paced at real time every topic of the twins (5 to 100 Hz) passes whole under the
default 200 Hz; unpaced (``--rate-factor 0``, several hundred times real time) a viewer gets each
topic's latest value at 200 Hz wall, which is more than a screen draws, and the runtime pays one
clock read per message for the dropped ones (benchmarks/views.py; docs/views.md). A bag recorded in
the same run has every message.
"""
from __future__ import annotations

import time
from typing import Callable, Iterable, Tuple

from ..msg import class_for

__all__ = ["TopicTap", "DEFAULT_MAX_RATE_HZ", "parse_topics_param"]

DEFAULT_MAX_RATE_HZ = 200.0


def parse_topics_param(items) -> list:
    """``["name=pkg/msg/Type", ...]`` (a node's ``topics`` parameter) -> [(name, type)]; ValueError
    naming the bad item."""
    out = []
    for item in items or ():
        if not item:
            continue
        name, sep, type_ = str(item).partition("=")
        if not sep or not name.startswith("/") or type_.count("/") != 2:
            raise ValueError(f"topics item {item!r}: accepted 'name=pkg/msg/Type' "
                             "(/aeromovel/vehicle/position=std_msgs/msg/Float64)")
        out.append((name, type_))
    return out


class TopicTap:
    """Subscribe ``node`` to ``topics`` [(name, type_name)]; ``sink(topic, t_ns, msg)`` per message
    passed (at most ``max_rate_hz`` per topic per wall second; 0 or None = every message)."""

    def __init__(self, node, topics: Iterable[Tuple[str, str]], sink: Callable,
                 max_rate_hz: float = DEFAULT_MAX_RATE_HZ, qos_depth: int = 10):
        self.node = node
        self.topics = list(topics)
        self.passed = 0
        min_dt = 1.0 / max_rate_hz if max_rate_hz else 0.0
        clock = node.get_clock()
        for name, type_name in self.topics:
            node.create_subscription(class_for(type_name), name,
                                     self._callback(name, sink, clock, min_dt), qos_depth)

    def _callback(self, topic, sink, clock, min_dt):
        nxt = [0.0]
        now = clock.now
        tap = self

        def cb(msg, _wall=time.perf_counter, _nxt=nxt):
            w = _wall()
            if w < _nxt[0]:
                return
            _nxt[0] = w + min_dt
            tap.passed += 1
            sink(topic, now().nanoseconds, msg)
        return cb
