"""field_player: replay topics of a rosbag2 bag at their recorded sim times (generic node).

Used by ``twin_runtime.field.replay`` to stand in for a twin's command source (the Aeromovel trip
sequencer) with the commands of a field run, but any Float64 / String topic of any bag can be played.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from twin_spec import Section, param

from ..msg import Float64, String
from ..node import run_node
from ..params import ParameterError, declare_params

__all__ = ["BagPlayerNode", "main", "load_schedule", "PLAYABLE_TYPES"]

PLAYABLE_TYPES = {"std_msgs/msg/Float64": Float64, "std_msgs/msg/String": String}
S_TO_NS = 1_000_000_000


@dataclass(frozen=True)
class PlayerParams(Section):
    """The player's numeric parameter."""

    start_s: float = param(0.0, 0.0, lo_open=False, unit="s",
                           description="the recorded time played at sim time 0 [s]")


def _strip(topic: str, prefix: str) -> str:
    prefix = prefix.rstrip("/")
    if not prefix:
        return topic
    if topic.startswith(prefix + "/"):
        return topic[len(prefix):]
    raise ParameterError("strip_prefix", prefix,
                         f"a prefix of every played topic ('{topic}' does not start with "
                         f"'{prefix}/')")


def load_schedule(bag: str, topics, strip_prefix: str = "", start_s: float = 0.0):
    """The messages to play: ``(schedule, out_topics)``.

    ``schedule``: list of ``(t_ns, out_topic, message)`` in recorded order, ``t_ns`` = recorded time
    minus ``start_s`` (messages recorded before ``start_s`` are dropped); ``out_topics``:
    {out topic: message class}. ``topics`` empty: every Float64/String topic of the bag under
    ``strip_prefix``. Raises ParameterError (key bag / topics / strip_prefix) for a
    missing bag, a topic not in it or of a type that cannot be played.
    """
    from ..bag import reader as _bag
    if not bag or not os.path.exists(bag):
        raise ParameterError("bag", bag, "the path of a rosbag2 directory or .mcap file "
                             "(not found)")
    try:
        meta = _bag.info(bag)
    except (ValueError, OSError) as exc:
        raise ParameterError("bag", bag, f"a readable rosbag2 bag ({str(exc).splitlines()[0]})"
                             ) from None
    types = {t["name"]: t["type"] for t in meta["topics"]}
    wanted = [t for t in topics if t]
    if not wanted:
        pre = strip_prefix.rstrip("/")
        wanted = [t for t in types if types[t] in PLAYABLE_TYPES
                  and (not pre or t.startswith(pre + "/"))]
        if not wanted:
            raise ParameterError(
                "strip_prefix", strip_prefix, f"a prefix of the bag's Float64/String topics (no "
                f"topic of '{bag}' starts with '{pre}/'; topics given: none)")
    out_topics = {}
    rename = {}
    for t in wanted:
        if t not in types:
            raise ParameterError("topics", list(topics), f"topics of the bag '{bag}' "
                                 f"('{t}' is not in it; it has {', '.join(sorted(types))})")
        cls = PLAYABLE_TYPES.get(types[t])
        if cls is None:
            raise ParameterError("topics", list(topics), "Float64 or String topics "
                                 f"('{t}' is {types[t]})")
        rename[t] = _strip(t, strip_prefix)
        out_topics[rename[t]] = cls
    start_ns = int(round(start_s * S_TO_NS))
    schedule = []
    if rename:
        for topic, t_ns, msg in _bag.read_messages(bag, topics=list(rename)):
            if t_ns < start_ns:
                continue
            out = rename[topic]
            cls = out_topics[out]
            data = msg["data"] if isinstance(msg, dict) else msg.data
            schedule.append((t_ns - start_ns, out,
                             cls(data=str(data)) if cls is String else cls(data=float(data))))
    schedule.sort(key=lambda e: e[0])          # stable: recorded order at equal times
    return schedule, out_topics


class BagPlayerNode:
    """Bag player: publishes the listed topics of a rosbag2 bag at their recorded sim times, prefix stripped.

    Parameters: ``bag`` (path of the rosbag2 directory or .mcap), ``topics`` (source topics to play;
    empty: every Float64/String topic under ``strip_prefix``), ``strip_prefix`` (removed from each
    played topic's name: ``/field/aeromovel/valves/vp1/command`` -> ``/aeromovel/valves/vp1/command``
    with ``/field``), ``start_s`` [s] (the recorded time played at sim time 0; earlier messages are
    dropped). A message recorded at t is published at sim time t - start_s, on a one-shot timer set
    to the next message's time (messages at the same time go out together, in recorded order);
    messages at sim time <= 0 are published while the node is built (the local backend delivers them
    when the run starts). Deterministic: no wall clock, no randomness. Float64 and String topics.
    """

    def __init__(self, node):
        self.node = node
        v = declare_params(node, [{"bag": "", "topics": [""], "strip_prefix": ""}, PlayerParams()])
        bag, topics, prefix, start = v["bag"], v["topics"], v["strip_prefix"], v["start_s"]
        self.schedule, out_topics = load_schedule(str(bag), list(topics or []), str(prefix),
                                                  float(start))
        self._pubs = {t: node.create_publisher(cls, t, 10) for t, cls in out_topics.items()}
        self._clock = node.get_clock()
        self._i = 0
        self._timer = None
        self.published = 0
        self._publish_due(0)
        self._arm()

    @property
    def done(self) -> bool:
        return self._i >= len(self.schedule)

    def _publish_due(self, now_ns: int) -> None:
        sched = self.schedule
        i = self._i
        while i < len(sched) and sched[i][0] <= now_ns:
            _, topic, msg = sched[i]
            self._pubs[topic].publish(msg)
            i += 1
        self.published += i - self._i
        self._i = i

    def _arm(self) -> None:
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        if self.done:
            return
        now = self._clock.now().nanoseconds
        delay = max(self.schedule[self._i][0] - now, 1)
        self._timer = self.node.create_timer(delay / S_TO_NS, self._on_timer)

    def _on_timer(self) -> None:
        self._publish_due(self._clock.now().nanoseconds)
        self._arm()


def main(args=None):
    run_node(BagPlayerNode, "field_player", args)
