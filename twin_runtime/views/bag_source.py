"""A recorded bag as a view's data source: its messages' CDR bytes in log-time order, paced.

``play(bag, publish, rate_factor, should_stop)`` calls ``publish(topic, t_ns, cdr_bytes)`` for every
message of the bag (twin_runtime.bag.reader; cut bags read up to their last complete chunk) at
``rate_factor`` simulated seconds per wall second (None: as fast as possible), and returns the number
of messages sent; ``should_stop()`` is checked between messages.
"""
from __future__ import annotations

import time
from typing import Callable, List, Optional, Tuple

from ..bag.reader import _iter_raw, info

__all__ = ["play", "topics_of"]


def topics_of(bag) -> List[Tuple[str, str]]:
    """[(topic, type_name)] of a bag, as its metadata (or MCAP summary) lists them."""
    return [(t["name"], t["type"]) for t in info(bag)["topics"]]


def play(bag, publish: Callable[[str, int, bytes], None], rate_factor: Optional[float] = 1.0,
         should_stop: Callable[[], bool] = lambda: False) -> int:
    n = 0
    wall0 = sim0 = None
    for topic, t_ns, _schema, data in _iter_raw(bag):
        if should_stop():
            break
        if rate_factor:
            if wall0 is None:
                wall0, sim0 = time.perf_counter(), t_ns
            target = wall0 + (t_ns - sim0) / (rate_factor * 1e9)
            while not should_stop():
                delay = target - time.perf_counter()
                if delay <= 0:
                    break
                time.sleep(min(delay, 0.05))
        publish(topic, t_ns, bytes(data))
        n += 1
    return n
