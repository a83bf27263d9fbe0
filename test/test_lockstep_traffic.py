"""The multi-process lockstep's message count (twin_runtime.lockstep_traffic) without ROS: the
hand-off text, what a node's publishers count and hold, what its inbox counts, holds and delivers.
The same under a real ROS 2 with late deliveries: test_ros2_lockstep.py."""
from types import SimpleNamespace as NS

from twin_runtime.lockstep_traffic import ACK_PREFIX, Handoff, Inbox, Traffic


def test_handoff_text_round_trip():
    h = Handoff(150_000_000, 1_700_000_000_123_456_789,
                {"/aeromovel/vehicle/position": 3, "/clock": 3, "/a/b_c": 0})
    back = Handoff.parse(h.text())
    assert back == h
    assert Handoff.parse(Handoff(0).text()) == Handoff(0, 0, {})


class FakePub:
    def __init__(self, topic):
        self.topic_name = topic
        self.wire = []
        self.publish = self.wire.append


def test_traffic_counts_in_a_tick_and_holds_what_is_published_between_ticks():
    x, ack, events = FakePub("/x"), FakePub(ACK_PREFIX + "n"), FakePub("/parameter_events")
    t = Traffic(NS(publishers=[x, ack, events]))
    x.publish("early")                   # between ticks: held, not on the wire yet
    events.publish("e")
    ack.publish("a")
    assert x.wire == [] and events.wire == ["e"] and ack.wire == ["a"]
    t.begin()                            # the node acts on a tick: the held one goes out
    assert x.wire == ["early"]
    x.publish("k")
    assert x.wire == ["early", "k"]
    # the counts handed on: those received plus this node's, hand-off topics not counted
    assert t.end({"/x": 5, "/y": 2}) == {"/x": 7, "/y": 2}
    x.publish("late")
    assert t.end({"/x": 7}) == {"/x": 7} and x.wire == ["early", "k"]


class FakeSub:
    """An rclpy subscription as the inbox sees it: topic_name, a settable callback."""

    def __init__(self, topic, callback):
        self.topic_name = topic
        self.callback = callback


def test_inbox_counts_from_the_start_holds_and_delivers_in_publish_order():
    seen = []
    xs = FakeSub("/x", lambda m: seen.append(("x", m)))
    ys = FakeSub("/y", lambda m, info: seen.append(("y", m, info["source_timestamp"])))
    acks = FakeSub(ACK_PREFIX + "p", lambda m: seen.append(("ack", m)))
    box = Inbox(NS(subscriptions=[xs, ys, acks]))
    assert acks.callback is not box.subs[0].callback and len(box.subs) == 2
    # what the executor hands in: held; before the clock source's start it is not counted
    xs.callback("x0", {"source_timestamp": 90})
    ys.callback("y1", {"source_timestamp": 120})
    assert seen == []
    box.set_start(100)
    assert box.missing({"/x": 1, "/y": 1}) == [("/x", 0, 1)]
    xs.callback("x1", {"source_timestamp": 110})      # arrives last, was published first
    assert box.missing({"/x": 1, "/y": 1}) == []
    assert box.missing({"/x": 2}) == [("/x", 1, 2)]
    assert box.deliver()
    assert seen == [("x", "x0"), ("x", "x1"), ("y", "y1", 120)]
    assert not box.deliver()
    # a timeout: one line names the topic and the count, the missing one is taken as lost (the
    # next tick does not wait for it again)
    lines = []
    box.give_up({"/x": 2, "/y": 1}, NS(error=lines.append), 5.0, "tick t = 0.100 s")
    assert lines == ["lockstep: tick t = 0.100 s: waited 5 s for message 2 on /x (received 1); "
                     "going on without"]
    assert box.missing({"/x": 2, "/y": 1}) == []


def test_inbox_delivers_the_late_subscriptions_apart():
    seen = []
    a = FakeSub("/a", lambda m: seen.append(m))
    b = FakeSub("/b", lambda m: seen.append(m))
    box = Inbox(NS(subscriptions=[a, b]), start_ns=0)
    b.callback("b1", {"source_timestamp": 1})
    a.callback("a2", {"source_timestamp": 2})
    box.deliver([a])
    assert seen == ["a2"]
    box.deliver()
    assert seen == ["a2", "b1"]
