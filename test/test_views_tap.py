"""The views' subscriptions (twin_runtime.views.tap): every message with its sim time when the cap
is off (paced runs), at most the cap per topic per wall second when on (runs as fast as possible),
and a bad ``topics`` item refused in one line."""
import time

import pytest

from twin_runtime.backends.local import LocalGraph
from twin_runtime.msg import Float64
from twin_runtime.views.tap import TopicTap, parse_topics_param


def _graph(period_s=0.001):
    g = LocalGraph(log_stream=None)
    talker = g.create_node("talker")
    pub = talker.create_publisher(Float64, "/t/value", 10)
    node = talker

    def tick():
        pub.publish(Float64(data=node.get_clock().now().nanoseconds / 1e9))
    talker.create_timer(period_s, tick)
    return g


def test_without_cap_every_message_reaches_the_sink_with_its_sim_time():
    g = _graph()
    got = []
    TopicTap(g.create_node("view"), [("/t/value", "std_msgs/msg/Float64")],
             lambda topic, t_ns, msg: got.append((topic, t_ns, msg.data)), max_rate_hz=0)
    g.run(int(2e9))
    assert len(got) == 2000 == g.message_counts()["/t/value"]
    assert all(t_ns / 1e9 == data for _topic, t_ns, data in got)


def test_with_cap_a_topic_passes_at_most_the_cap_per_wall_second():
    g = _graph()
    got = []
    tap = TopicTap(g.create_node("view"), [("/t/value", "std_msgs/msg/Float64")],
                   lambda topic, t_ns, msg: got.append((t_ns, msg.data)), max_rate_hz=20.0)
    w0 = time.perf_counter()
    g.run(int(60e9), rate_factor=600.0)          # 60 000 messages in ~0.1 s of wall time
    wall = time.perf_counter() - w0
    tap.close()
    n = g.message_counts()["/t/value"]
    assert n == 60000
    # the first message, then one per gate opening: 20 per wall second
    assert 1 <= len(got) <= 1 + 20.0 * wall + 1
    assert all(t_ns / 1e9 == data for t_ns, data in got)     # passed ones keep their time
    assert [t for t, _ in got] == sorted(t for t, _ in got)


@pytest.mark.parametrize("item", ["/a", "a=std_msgs/msg/Float64", "/a=Float64"])
def test_a_bad_topics_item_is_refused_naming_it(item):
    with pytest.raises(ValueError, match="accepted 'name=pkg/msg/Type'"):
        parse_topics_param([item])
