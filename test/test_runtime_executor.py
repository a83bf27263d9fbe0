"""The local backend's discrete-event executor: timer order, tie-break, delivery order, errors."""
import pytest

from twin_runtime.backends.local import CallbackError, LocalGraph
from twin_runtime.msg import Float64, String
from twin_runtime.params import ParameterError


def quiet_graph():
    return LocalGraph(log_stream=None)


def test_timers_fire_in_time_order_with_creation_order_tie_break():
    g = quiet_graph()
    a, b, c = (g.create_node(n) for n in ("a", "b", "c"))
    fired = []
    # created in the order c, a, b; periods 0.3, 0.2, 0.3 s: common multiples tie
    c.create_timer(0.3, lambda: fired.append(("c", g.now_ns)))
    a.create_timer(0.2, lambda: fired.append(("a", g.now_ns)))
    b.create_timer(0.3, lambda: fired.append(("b", g.now_ns)))
    g.run(until_ns=1_200_000_000)
    times = [t for _, t in fired]
    assert times == sorted(times)
    # at 0.6 s and 1.2 s all three are due: creation order c, a, b, every time
    at_06 = [n for n, t in fired if t == 600_000_000]
    at_12 = [n for n, t in fired if t == 1_200_000_000]
    assert at_06 == ["c", "a", "b"] and at_12 == ["c", "a", "b"]
    # first call one period after creation, never at t = 0; 'until' is inclusive
    assert fired[0] == ("a", 200_000_000)
    assert [n for n, _ in fired].count("a") == 6
    assert g.now_ns == 1_200_000_000


def test_timer_periods_are_integer_nanoseconds_like_rclpy():
    g = quiet_graph()
    n = g.create_node("n")
    t = n.create_timer(0.05, lambda: None)
    assert t.timer_period_ns == 50_000_000  # int(float(0.05) * 1e9), as rclpy.node.create_timer
    t2 = n.create_timer(1e-3, lambda: None)
    assert t2.timer_period_ns == 1_000_000
    with pytest.raises(ValueError):
        n.create_timer(0.0, lambda: None)


def test_messages_delivered_in_publish_order_before_next_timer():
    g = quiet_graph()
    talker, relay, listener = (g.create_node(n) for n in ("talker", "relay", "listener"))
    log = []
    p1 = talker.create_publisher(Float64, "/x", 10)
    p2 = relay.create_publisher(Float64, "/y", 10)

    def tick():
        log.append(("tick", g.now_ns))
        for i in range(3):
            p1.publish(Float64(data=float(i)))

    def on_x(msg):
        log.append(("relay x", msg.data))
        p2.publish(Float64(data=msg.data + 10.0))   # republished inside a subscriber

    talker.create_timer(0.1, tick)
    relay.create_subscription(Float64, "/x", on_x, 10)
    listener.create_subscription(Float64, "/x", lambda m: log.append(("listen x", m.data)), 10)
    listener.create_subscription(Float64, "/y", lambda m: log.append(("listen y", m.data)), 10)
    listener.create_timer(0.1, lambda: log.append(("other timer", g.now_ns)))
    g.run(until_ns=100_000_000)
    assert log == [
        ("tick", 100_000_000),
        # each /x message to every subscriber in subscription order, in publish order
        ("relay x", 0.0), ("listen x", 0.0),
        ("relay x", 1.0), ("listen x", 1.0),
        ("relay x", 2.0), ("listen x", 2.0),
        # messages published by subscribers are queued behind, same drain
        ("listen y", 10.0), ("listen y", 11.0), ("listen y", 12.0),
        # only then the next timer (due at the same instant)
        ("other timer", 100_000_000),
    ]


def test_clock_is_sim_time_and_use_sim_time_is_true():
    g = quiet_graph()
    n = g.create_node("n", parameters={"use_sim_time": (False, "x.yaml")})
    seen = []
    n.create_timer(0.25, lambda: seen.append(n.get_clock().now().nanoseconds))
    assert n.get_parameter("use_sim_time").value is True
    g.run(until_ns=10**9)
    assert seen == [250_000_000, 500_000_000, 750_000_000, 1_000_000_000]
    t = n.get_clock().now()
    assert t.seconds_nanoseconds() == (1, 0)
    assert (t.to_msg().sec, t.to_msg().nanosec) == (1, 0)


def test_remaps_and_relative_names():
    g = quiet_graph()
    pub_node = g.create_node("pub", remaps={"out": "/renamed/out"})
    sub_node = g.create_node("sub")
    got = []
    pub = pub_node.create_publisher(Float64, "out", 10)          # relative -> /out -> remapped
    assert pub.topic_name == "/renamed/out"
    priv = sub_node.create_publisher(String, "~/status", 10)
    assert priv.topic_name == "/sub/status"
    sub_node.create_subscription(Float64, "/renamed/out", lambda m: got.append(m.data), 10)
    pub_node.create_timer(0.1, lambda: pub.publish(Float64(data=1.5)))
    g.run(until_ns=200_000_000)
    assert got == [1.5, 1.5]
    assert g.message_counts() == {"/renamed/out": 2, "/sub/status": 0}


def test_messages_published_during_construction_reach_later_subscribers():
    g = quiet_graph()
    early = g.create_node("early")
    pub = early.create_publisher(String, "/hello", 10)
    pub.publish(String(data="first"))
    late = g.create_node("late")
    got = []
    late.create_subscription(String, "/hello", lambda m: got.append(m.data), 10)
    g.run(until_ns=0)
    assert got == ["first"]


def test_listener_sees_every_message_with_sim_time_before_subscribers():
    g = quiet_graph()
    n = g.create_node("n")
    order = []
    pub = n.create_publisher(Float64, "/a", 10)
    n.create_subscription(Float64, "/a", lambda m: order.append(("sub", m.data)), 10)
    topics = []
    g.add_listener(lambda topic, msg, t: order.append(("tap", topic, msg.data, t)),
                   on_topic=lambda name, cls: topics.append((name, cls)))
    later = n.create_publisher(String, "/b", 10)   # topics created after the listener too
    n.create_timer(0.5, lambda: (pub.publish(Float64(data=g.now_ns / 1e9)),
                                 later.publish(String(data="x"))))
    g.run(until_ns=10**9)
    assert topics == [("/a", Float64), ("/b", String)]
    assert order[:3] == [("tap", "/a", 0.5, 500_000_000), ("sub", 0.5),
                         ("tap", "/b", "x", 500_000_000)]
    assert len(order) == 6


def test_exception_in_subscriber_stops_the_run_naming_node_and_topic():
    g = quiet_graph()
    a, b = g.create_node("talker"), g.create_node("broken")
    pub = a.create_publisher(Float64, "/demo/x", 10)
    a.create_timer(0.1, lambda: pub.publish(Float64(data=1.0)))
    calls = []

    def bad(msg):
        calls.append(g.now_ns)
        if len(calls) == 3:
            raise ZeroDivisionError("boom")

    b.create_subscription(Float64, "/demo/x", bad, 10)
    with pytest.raises(CallbackError) as ei:
        g.run(until_ns=10**9)
    e = ei.value
    assert e.node == "broken" and e.topic == "/demo/x"
    assert "'broken'" in str(e) and "/demo/x" in str(e) and "ZeroDivisionError: boom" in str(e)
    assert isinstance(e.__cause__, ZeroDivisionError)
    assert g.now_ns == 300_000_000      # stopped at the failing event, nothing after


def test_exception_in_timer_names_node():
    g = quiet_graph()
    n = g.create_node("ticker")
    n.create_timer(0.2, lambda: 1 / 0)
    with pytest.raises(CallbackError) as ei:
        g.run(until_ns=10**9)
    assert ei.value.node == "ticker" and ei.value.topic is None
    assert "timer callback" in str(ei.value)


def test_publish_type_is_checked_and_an_endpoint_of_another_type_is_a_warning_not_a_match():
    """A publisher checks what it is given; an endpoint of another type on an existing topic is
    not matched with the topic's endpoints (as ROS 2): a warning naming both types, its messages
    reach only endpoints of its own type, the listeners never see them, and the run goes on."""
    g = quiet_graph()
    n = g.create_node("n")
    pub = n.create_publisher(Float64, "/v", 10)
    with pytest.raises(TypeError):
        pub.publish(String(data="not a float"))
    got, got_str, heard = [], [], []
    n.create_subscription(Float64, "/v", lambda m: got.append(m.data), 10)
    g.add_listener(lambda topic, msg, t: heard.append(msg.data))
    m = g.create_node("m")
    m.create_subscription(String, "/v", lambda msg: got_str.append(msg.data), 10)
    wrong = m.create_publisher(String, "/v", 10)
    warns = [r for r in g.logs if r[1] == "WARN" and r[2] == "m"]
    assert len(warns) == 2 and "/v" in warns[0][3] and "std_msgs/msg/Float64" in warns[0][3] \
        and "std_msgs/msg/String" in warns[0][3]
    pub.publish(Float64(data=1.5))
    wrong.publish(String(data="stop"))
    g.run(until_ns=0)
    assert got == [1.5] and got_str == ["stop"] and heard == [1.5]
    assert g.topics["/v"].msg_type is Float64 and g.message_counts() == {"/v": 1}


def test_timer_cancel_and_reset():
    g = quiet_graph()
    n = g.create_node("n")
    ticks = []
    t = n.create_timer(0.1, lambda: ticks.append(g.now_ns))

    def control():
        if g.now_ns == 250_000_000:
            t.cancel()
        if g.now_ns == 550_000_000:
            t.reset()

    n.create_timer(0.05, lambda: None)
    n.create_timer(0.05, control)
    g.run(until_ns=800_000_000)
    assert ticks == [100_000_000, 200_000_000, 650_000_000, 750_000_000]


def test_parameters_declare_override_and_types():
    g = quiet_graph()
    n = g.create_node("n", parameters={"a": (2, "f.yaml"), "b.c": ("x", "f.yaml"),
                                       "lst": ([1, 2.5], "f.yaml")})
    assert n.declare_parameter("a", 1.0).value == 2.0          # int accepted where float
    assert isinstance(n.get_parameter("a").value, float)
    assert n.declare_parameter("lst", [0.0]).value == [1.0, 2.5]
    with pytest.raises(ParameterError) as ei:
        n.declare_parameter("b.c", 3.0)
    line = ei.value.line()
    assert line == "error: f.yaml: node 'n': key 'b.c' = 'x': accepted a float, got a string"
    with pytest.raises(ParameterError):
        n.declare_parameter("a", 1.0)                           # declared twice
    with pytest.raises(ParameterError):
        n.get_parameter("never")


def test_stop_request_stops_at_current_event():
    g = quiet_graph()
    n = g.create_node("n")
    seen = []

    def tick():
        seen.append(g.now_ns)
        if len(seen) == 4:
            g.request_stop()

    n.create_timer(0.1, tick)
    g.run(until_ns=10**10)
    assert seen == [100_000_000, 200_000_000, 300_000_000, 400_000_000]
    assert g.stopped_early and g.now_ns == 400_000_000


def test_paced_run_gives_the_same_events():
    """rate_factor only adds waiting: the event sequence is unchanged (no timing asserted)."""
    def run(rate):
        g = quiet_graph()
        n = g.create_node("n")
        seen = []
        n.create_timer(0.01, lambda: seen.append(g.now_ns))
        g.run(until_ns=50_000_000, rate_factor=rate)
        return seen
    assert run(None) == run(1e6)
    with pytest.raises(ValueError):
        run(0.0)


def test_logger_levels_once_and_throttle_in_sim_time():
    g = quiet_graph()
    n = g.create_node("n")
    log = n.get_logger()

    def tick():
        log.warning("always")
        log.info("first only", once=True)
        log.error("every 0.3 s", throttle_duration_sec=0.3)

    n.create_timer(0.1, tick)
    g.run(until_ns=10**9)
    msgs = [(r.level, r.message, r.t_ns) for r in g.logs]
    assert sum(1 for m in msgs if m[1] == "always") == 10
    assert [m for m in msgs if m[1] == "first only"] == [("INFO", "first only", 100_000_000)]
    assert [m[2] for m in msgs if m[1] == "every 0.3 s"] == [100_000_000, 400_000_000,
                                                            700_000_000, 1_000_000_000]


def test_the_rclpy_idioms_a_users_own_node_may_use_work_on_the_local_backend():
    """A controller written for rclpy (docs/control.md, "Your own controller") declares its
    parameters in one call and counts the publishers of a command topic (two owners fight): the
    local node answers as rclpy's does."""
    from twin_runtime.backends.local import Parameter
    g = LocalGraph(log_stream=None)
    node = g.create_node("mine", parameters={"gains.kp": 0.3})
    kp, ki = node.declare_parameters("gains", [("kp", 0.1), ("ki", 0.05)])
    assert (kp.value, ki.value) == (0.3, 0.05)               # the override wins, as in rclpy
    assert [p.value for p in node.get_parameters(["gains.kp", "gains.ki"])] == [0.3, 0.05]
    assert {k: p.value for k, p in node.get_parameters_by_prefix("gains").items()} == \
        {"kp": 0.3, "ki": 0.05}
    assert node.get_parameter_or("gains.kd", Parameter("gains.kd", value=0.0)).value == 0.0
    other = g.create_node("shipped")
    for n in (node, other):
        n.create_publisher(Float64, "/aeromovel/valves/vp1/command", 10)
    other.create_subscription(Float64, "/x", lambda m: None, 10)
    assert node.count_publishers("/aeromovel/valves/vp1/command") == 2
    assert node.count_subscribers("/x") == 1 and node.count_publishers("/nobody") == 0
    assert ("/aeromovel/valves/vp1/command", ["std_msgs/msg/Float64"]) in \
        node.get_topic_names_and_types()
