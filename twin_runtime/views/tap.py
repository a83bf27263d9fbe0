"""The views' input: subscriptions of a node handle to a graph's topics, with a wall-clock rate cap.

``TopicTap(node, topics, sink, max_rate_hz)`` subscribes ``node`` (a LocalNode or an rclpy Node: the
handle methods of docs/architecture.md only) to every ``(topic, type_name)`` and calls
``sink(topic, t_ns, msg)`` with the node clock's time (sim time) for each message passed.

``max_rate_hz`` 0 (or None) passes every message: what the views use for a paced run (``--live``,
``view GRAPH`` at a rate factor), where a viewer can take what the twin publishes. A cap > 0 is for
a run as fast as possible (``--rate-factor 0``, several hundred times real time), where no viewer can:
each topic then passes at most one message per ``1 / max_rate_hz`` wall seconds (the first that
comes after a gate opens; the others are dropped). The gates are flags that one ticker thread opens
every ``1 / max_rate_hz`` s, so a dropped message costs the runtime one Python call and a flag test
and nothing else (benchmarks/views.py; docs/views.md). A bag recorded in the same run has every
message.
"""
from __future__ import annotations

import threading
from typing import Callable, Iterable, Tuple

from ..msg import class_for

__all__ = ["TopicTap", "UNPACED_MAX_RATE_HZ", "parse_topics_param"]

#: the cap of an unpaced run: messages per topic per wall second (a screen draws 60 frames/s)
UNPACED_MAX_RATE_HZ = 30.0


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
    passed (every one, or at most ``max_rate_hz`` per topic per wall second); with a cap the
    gates' ticker also calls ``on_tick()`` each time it opens them (the Foxglove bridge sends its
    queue then: one thread for both); ``close()`` stops the ticker."""

    def __init__(self, node, topics: Iterable[Tuple[str, str]], sink: Callable,
                 max_rate_hz: float = 0.0, qos_depth: int = 10, on_tick: Callable = None):
        self.node = node
        self.topics = list(topics)
        self.max_rate_hz = float(max_rate_hz or 0.0)
        self._gates = []
        self._stop = threading.Event()
        self._on_tick = on_tick
        clock = node.get_clock()
        for name, type_name in self.topics:
            node.create_subscription(class_for(type_name), name,
                                     self._callback(name, sink, clock), qos_depth)
        self._ticker = None
        if self.max_rate_hz > 0 and self._gates:
            self._ticker = threading.Thread(target=self._tick, name="view-tap-gates", daemon=True)
            self._ticker.start()

    def _callback(self, topic, sink, clock):
        now = clock.now
        if self.max_rate_hz <= 0:
            def every(msg):
                sink(topic, now().nanoseconds, msg)
            return every
        gate = [True]
        self._gates.append(gate)

        def gated(msg, _gate=gate):
            if _gate[0]:
                _gate[0] = False
                sink(topic, now().nanoseconds, msg)
        return gated

    def _tick(self):
        period = 1.0 / self.max_rate_hz
        gates = self._gates
        on_tick = self._on_tick
        while not self._stop.wait(period):
            for g in gates:
                g[0] = True
            if on_tick is not None:
                on_tick()

    def close(self) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join(1.0)
