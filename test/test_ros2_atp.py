"""The emergency brake under a real ROS 2 (Jazzy), across processes: the closed loop launched with
its ATP node; an outside node demands the emergency brake at speed (True on
/aeromovel/atp/emergency_brake), then streams a release (False) and an operator's reset at speed;
the plant latches, the vehicle stops (and, vented at the first stop, settles) with the brake at its
maximum, the ATP's own
demand (False every sample: it saw no violation) releases nothing, and only the reset at standstill
clears the latch. The ATP's own trips and its curve: test_aeromovel_atp.py (local backend).

Skipped (one reason line) without rclpy / ros2 / the built package; every process is stopped by
its process group (ros_helpers).
"""

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

from test_ros2_closed_loop import Stamped  # noqa: E402

EB = "/aeromovel/atp/emergency_brake"
RESET = "/aeromovel/atp/reset"
ATP_FAULT = "/aeromovel/atp/fault"
STATUS = "/aeromovel/plant/status"
SPEED = "/aeromovel/vehicle/speed"
BRAKE = "/aeromovel/brake/pressure"
LATCHED = "fault: emergency brake (ATP)"


def test_emergency_brake_latches_across_processes_and_clears_only_at_standstill(tmp_path):
    from std_msgs.msg import Bool, Float64, String
    w = Stamped()
    for topic, typ in ((STATUS, String), (SPEED, Float64), (BRAKE, Float64), (ATP_FAULT, String)):
        w.watch(typ, topic)
    eb = w.node.create_publisher(Bool, EB, 10)
    reset = w.node.create_publisher(Bool, RESET, 10)
    status, speed, brake = (w.values.setdefault(k, []) for k in (STATUS, SPEED, BRAKE))
    now = lambda: w.clock_ns * 1e-9        # noqa: E731
    try:
        with h.running(["ros2", "launch", "pneumatic_twins", "aeromovel_closed_loop.launch.py",
                        "real_time_factor:=4.0", "duration:=0"], tmp_path / "launch.log"):
            assert w.spin_until(lambda: now() >= 30.0, 300), \
                (tmp_path / "launch.log").read_text()[-3000:]
            v_trip = speed[-1][1]
            eb.publish(Bool(data=True))
            assert w.spin_until(lambda: status and status[-1][1] == LATCHED, 60)
            t_latch = now()
            # a release and a reset at speed: both ignored
            t0 = now()
            while now() < t0 + 2.0:
                eb.publish(Bool(data=False))
                reset.publish(Bool(data=True))
                w.spin_until(lambda: False, 0.05)
            v_after_release = abs(speed[-1][1])
            assert w.spin_until(lambda: speed[-1][1] <= 0.01, 120)      # the first stop
            t_stop = now()
            # vented at the first stop, the chambers' spring settles (a few metres back)
            assert w.spin_until(lambda: now() > t_stop + 20.0, 120)
            held = [abs(v) for t, v in speed if t > t_stop + 17.0]
            p_held = [p for t, p in brake if t > t_stop + 17.0]
            assert w.spin_until(lambda: status[-1][1] == LATCHED, 5)     # still latched
            reset.publish(Bool(data=True))                               # at rest: accepted
            assert w.spin_until(lambda: status[-1][1] != LATCHED, 60)
    finally:
        w.close()
    assert v_trip > 5.0 and v_after_release > 0.5             # tripped at speed, released at speed
    assert t_stop - t_latch < 20.0
    assert max(held) < 0.01 and min(p_held) > 0.99 * 9.4e6
    assert all(text == "" for t, text in w.values.get(ATP_FAULT, []))   # the ATP saw no violation
