"""The message count of the multi-process lockstep (one process per node): what makes a tick's
inputs complete by construction, not by the timing of DDS.

DDS orders the messages of one writer, never those of two: a participant could see the tick
message (the clock source's, or the acknowledgement of the participant before it) before a
message the sender published earlier on another topic, and act on the tick without it. So every
hand-off carries, per topic, how many messages the graph's lockstep nodes have published on it so
far (:class:`Handoff`), and the node that gets it waits until each of its subscriptions has
received that many (:class:`Inbox`) before it acts on the tick.

* :class:`Traffic` (the sending side of one node): counts what the node publishes while it acts
  on a tick; what it publishes between two ticks (a parameter callback, anything before its first
  tick once the lockstep is set up) is held and sent, counted, when its next tick begins, so that
  no message reaches a node before the count that announces it. A hand-off's counts are the
  counts it got plus what the node published on that tick (:meth:`Traffic.end`): they go round
  the chain, clock source, participants in graph order, clock source.
* :class:`Inbox` (the receiving side): the node's subscriptions deliver into it (their
  ``callback``, rclpy's public setter, is replaced by one that keeps the message and its
  ``MessageInfo``); messages are counted from the clock source's start on (their DDS source time
  stamp against the start's wall clock time: what a node published while it was built is not
  counted, and delivered all the same), held until the node acts on a tick, then delivered in
  publish order (source time stamps). A message from a node outside the lockstep (``ros2 topic
  pub``) is delivered like the others; it is counted, so on its topic the count is a lower bound.

``/clock`` is counted like any topic (the recorder records it); the hand-off topics
(``/twin_lockstep/...``) and ``/parameter_events`` are not.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple

__all__ = ["ACK_PREFIX", "TICK_TOPIC", "Handoff", "Traffic", "Inbox", "take_waiting"]

#: participants acknowledge a tick on ACK_PREFIX + node name (std_msgs/String, :class:`Handoff`)
ACK_PREFIX = "/twin_lockstep/"
#: the clock source's tick message (std_msgs/String, :class:`Handoff`): the first participant's
TICK_TOPIC = ACK_PREFIX + "tick"
#: topics never counted nor held
UNCOUNTED = ("/parameter_events", "/rosout")


@dataclass
class Handoff:
    """One hand-off of the chain: the tick ``t_ns`` (0: "ready", before the first tick), the clock
    source's start on the wall clock ``start_ns`` (0: not started) and ``totals``: per topic, the
    messages the lockstep nodes have published on it since the start, up to this hand-off."""

    t_ns: int
    start_ns: int = 0
    totals: Dict[str, int] = field(default_factory=dict)

    def text(self) -> str:
        """``"t_ns start_ns /topic=n /topic=n ..."`` (the std_msgs/String's data: topic names hold
        neither a space nor '=')."""
        return " ".join([str(int(self.t_ns)), str(int(self.start_ns))]
                        + [f"{t}={n}" for t, n in self.totals.items()])

    @classmethod
    def parse(cls, text: str) -> "Handoff":
        parts = text.split(" ")
        totals = {}
        for item in parts[2:]:
            topic, _, n = item.rpartition("=")
            totals[topic] = int(n)
        return cls(int(parts[0]), int(parts[1]), totals)


def _counted(topic: str) -> bool:
    return not topic.startswith(ACK_PREFIX) and topic not in UNCOUNTED


class Traffic:
    """The sending side of one lockstep node: see the module docstring. Built once the node is
    (its publishers exist): wraps each publisher's ``publish``."""

    def __init__(self, node):
        self.in_tick = False
        self.sent: Dict[str, int] = {}
        self.held: List[Tuple[str, Callable, object]] = []
        for pub in node.publishers:
            topic = pub.topic_name
            if _counted(topic):
                pub.publish = self._counting(topic, pub.publish)

    def _counting(self, topic, publish):
        sent, held = self.sent, self.held

        def counted(msg):
            if self.in_tick:
                publish(msg)
                sent[topic] = sent.get(topic, 0) + 1
            else:
                held.append((topic, publish, msg))
        return counted

    def begin(self) -> None:
        """The node acts on a tick: what it held goes out now, counted."""
        self.in_tick = True
        held, self.held[:] = list(self.held), []
        for topic, publish, msg in held:
            publish(msg)
            self.sent[topic] = self.sent.get(topic, 0) + 1

    def end(self, totals: Dict[str, int]) -> Dict[str, int]:
        """The node is done with the tick: the counts to hand on (``totals`` it got plus what it
        published)."""
        self.in_tick = False
        out = dict(totals)
        for topic, n in self.sent.items():
            out[topic] = out.get(topic, 0) + n
        self.sent.clear()
        return out


def take_waiting(sub, arrive: Callable[[object, dict], None]) -> None:
    """``arrive(msg, info)`` for every message waiting in rclpy subscription ``sub``, taken now
    without a wait set (the tick's hot path: rclpy's subscription handle, as its executor takes
    them; an executor pass per message would cost several times the tick). A destroyed
    subscription is skipped."""
    try:
        with sub.handle:
            while True:
                got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    return
                arrive(got[0], got[1])
    except Exception as exc:  # noqa: BLE001 - a destroyed subscription: skip it
        if type(exc).__name__ != "InvalidHandle":
            raise


def _wants_info(callback) -> bool:
    """True if ``callback`` takes (message, MessageInfo), as rclpy decides it."""
    try:
        inspect.signature(callback).bind(object())
        return False
    except TypeError:
        return True


class Inbox:
    """The receiving side of one lockstep node: see the module docstring. Built once the node is
    (its subscriptions exist); ``start_ns``: the clock source's start (None: told later by
    :meth:`set_start`, from the first tick's hand-off); ``on_arrival``: called after each message
    the executor hands in (the clock source re-checks a waiting tick)."""

    def __init__(self, node, start_ns: Optional[int] = None,
                 on_arrival: Optional[Callable[[], None]] = None):
        self.subs = [s for s in node.subscriptions if _counted(s.topic_name)]
        self.topics = [s.topic_name for s in self.subs]
        self._target = []
        for i, s in enumerate(self.subs):
            self._target.append((s.callback, _wants_info(s.callback)))
            s.callback = self._catcher(i)
        self.received = [0] * len(self.subs)     # counted arrivals (and those written off)
        self.waiting: List[tuple] = []             # (source stamp, arrival, sub index, msg, info)
        self._n = 0
        self.start_ns = start_ns
        self.on_arrival = on_arrival
        self._only_key, self._only = None, frozenset()

    def _catcher(self, i):
        def catch(msg, info):
            self._arrive(i, msg, info)
            if self.on_arrival is not None:
                self.on_arrival()
        return catch

    def _arrive(self, i, msg, info) -> None:
        stamp = info["source_timestamp"]
        self.waiting.append((stamp, self._n, i, msg, info))
        self._n += 1
        if self.start_ns is not None and stamp >= self.start_ns:
            self.received[i] += 1

    def set_start(self, start_ns: int) -> None:
        """The clock source's start, once: what is waiting from then on is counted."""
        if self.start_ns is not None or not start_ns:
            return
        self.start_ns = start_ns
        for stamp, _, i, _, _ in self.waiting:
            if stamp >= start_ns:
                self.received[i] += 1

    def take(self) -> None:
        """Every message waiting in the subscriptions, taken now (:func:`take_waiting`)."""
        for i, sub in enumerate(self.subs):
            take_waiting(sub, lambda msg, info, i=i: self._arrive(i, msg, info))

    def missing(self, totals: Dict[str, int]) -> List[Tuple[str, int, int]]:
        """[(topic, received, announced)] of the subscriptions that have fewer messages than the
        hand-off's ``totals`` announce (none: the tick's inputs are complete)."""
        out = []
        for i, topic in enumerate(self.topics):
            want = totals.get(topic)
            if want is not None and self.received[i] < want:
                out.append((topic, self.received[i], want))
        return out

    def give_up(self, totals: Dict[str, int], log, timeout_s: float, when: str) -> None:
        """After ``timeout_s`` of waiting: one error line naming each topic short of ``totals``
        and the count waited for; the missing messages are taken as lost (the next ticks do not
        wait for them again)."""
        missing = self.missing(totals)
        if not missing:
            return
        log.error(f"lockstep: {when}: waited {timeout_s:g} s for "
                  + "; ".join(f"message {want} on {topic} (received {have})"
                              for topic, have, want in missing)
                  + "; going on without")
        for i, topic in enumerate(self.topics):
            self.received[i] = max(self.received[i], totals.get(topic, 0))

    def _indices(self, subs) -> frozenset:
        key = tuple(id(s) for s in subs)
        if key != self._only_key:
            self._only_key = key
            self._only = frozenset(i for i, s in enumerate(self.subs)
                                   if any(s is o for o in subs))
        return self._only

    def deliver(self, only: Optional[List[object]] = None) -> bool:
        """Run the node's callbacks on the waiting messages (of the subscriptions ``only``, None:
        all) in publish order. True if any ran."""
        if only is None:
            batch, self.waiting = self.waiting, []
        else:
            keep = self._indices(only)
            batch = [w for w in self.waiting if w[2] in keep]
            if batch:
                self.waiting = [w for w in self.waiting if w[2] not in keep]
        batch.sort(key=lambda w: (w[0], w[1]))
        for _, _, i, msg, info in batch:
            callback, with_info = self._target[i]
            if with_info:
                callback(msg, info)
            else:
                callback(msg)
        return bool(batch)
