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


class _FakeClock:
    """time.perf_counter / time.sleep of a clock that moves only when slept on."""

    def __init__(self):
        self.now = 100.0

    def perf_counter(self):
        return self.now

    def sleep(self, d):
        self.now += d


@pytest.mark.parametrize("rate", [4.0, 0.5])
def test_a_bag_plays_at_rate_factor_simulated_seconds_per_wall_second(monkeypatch, rate):
    """views.bag_source.play: the message at sim time t goes out (t - t_first) / rate wall
    seconds after the first (rate 4: four times faster than recorded), in the bag's order."""
    from twin_runtime.views import bag_source
    recs = [("/a" if k % 2 else "/b", 5_000_000_000 + k * 500_000_000, None, b"%d" % k)
            for k in range(5)]                           # 0 to 2 s of sim time
    monkeypatch.setattr(bag_source, "_iter_raw", lambda bag: iter(recs))
    clock = _FakeClock()
    monkeypatch.setattr(bag_source, "time", clock)
    got = []
    assert bag_source.play("bag", lambda topic, t, data: got.append((clock.now, topic, t, data)),
                           rate) == 5
    assert [g[1:] for g in got] == [(r[0], r[1], r[3]) for r in recs]
    assert [g[0] - 100.0 for g in got] == pytest.approx([0.5 * k / rate for k in range(5)],
                                                        abs=1e-9)
