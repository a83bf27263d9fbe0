"""The closed loop under a real ROS 2 (Jazzy), as a user tunes and breaks it: ``ros2 param set``
of a tunable controller gain changes the next commands; the brake controller's process killed mid-trip
gives the plant's watchdog safe stop and the fault on the status topic (the fault path of the
local backend's test_aeromovel_watchdog_stop, here across processes). The closed loop's stops
against the local backend's: test_ros2_launch.

Skipped (one reason line) without rclpy / ros2 / the built package; every process is stopped by
its process group (ros_helpers).
"""
import os
import re
import signal

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

from test_ros2_launch import ClockWatcher  # noqa: E402

BLOWER = "/aeromovel/blower/speed_command"
STATUS = "/aeromovel/plant/status"
SPEED = "/aeromovel/vehicle/speed"
POSITION = "/aeromovel/vehicle/position"


class Stamped(ClockWatcher):
    """ClockWatcher whose watched topics keep (sim time of the last /clock, value)."""

    def watch(self, msg_type, topic):
        def cb(msg, topic=topic):
            self.values.setdefault(topic, []).append((self.clock_ns * 1e-9, msg.data))
        self.node.create_subscription(msg_type, topic, cb, 100)


TICK_S = 0.05


def _local_with_brake_controller_removed(t_remove_s, until_s):
    """The closed loop on the local backend, the brake controller removed at ``t_remove_s``:
    the first fault (t_s, text) on the status topic and the position at ``until_s``."""
    from twin_runtime.graph import build_local, load_graph
    b = build_local(load_graph("aeromovel_closed_loop"), log_stream=open(os.devnull, "w"))
    b.graph.remove_node_at("aeromovel_brake_controller", t_remove_s)
    out = {"fault": None, "x_end": None}

    def on(topic, msg, t_ns):
        if topic == STATUS and msg.data != "ok" and out["fault"] is None:
            out["fault"] = (t_ns * 1e-9, msg.data)
        elif topic == POSITION:
            out["x_end"] = msg.data
    b.graph.add_listener(on, topics=[STATUS, POSITION])
    b.run(until_s)
    return out


def _launch(tmp_path, rtf):
    """node_failure:=continue: a node killed (fault injection) does not end the launch."""
    return h.running(["ros2", "launch", "pneumatic_twins", "aeromovel_closed_loop.launch.py",
                      f"real_time_factor:={rtf}", "duration:=0", "node_failure:=continue"],
                     tmp_path / "launch.log")


def test_ros2_param_set_of_a_cascade_gain_changes_the_next_commands(tmp_path):
    """The coordinated mode (cascade mode 2, aeromovel_closed_loop.yaml) sets the blower speed
    for the reference, no lower than cascade.coord_min_speed_radps (40 rad/s): on the first leg's
    cruise it commands 100-160 rad/s. ``ros2 param set /aeromovel_trajectory_controller
    cascade.coord_min_speed_radps 160.0`` there, mid-leg: within a second of sim time of the set
    the blower command is >= 160 rad/s, and stays for the next 10 s (the idle phases command
    blower_speed_radps, 180; a local run with the same floor from the start never commands less
    than 160)."""
    from std_msgs.msg import Float64
    w = Stamped()
    w.watch(Float64, BLOWER)
    vals = w.values.setdefault(BLOWER, [])
    floor = 160.0
    try:
        with _launch(tmp_path, 4.0):
            assert w.spin_until(lambda: w.clock_ns > 15_000_000_000 and vals and vals[-1][1] < floor,
                                300), (tmp_path / "launch.log").read_text()[-3000:]
            t_before = w.clock_ns * 1e-9
            ok = h.ros2("param", "set", "--no-daemon", "/aeromovel_trajectory_controller",
                        "cascade.coord_min_speed_radps", f"{floor}")
            assert "Set parameter successful" in ok.stdout
            # a profile limit is tunable too, from the next leg: its descriptor says so
            desc = h.ros2("param", "describe", "--no-daemon", "/aeromovel_trajectory_controller",
                          "profile.v_max_mps").stdout
            assert "a change applies from the next leg planned" in desc
            w.spin_until(lambda: False, 0.2)
            t_after = w.clock_ns * 1e-9
            assert w.spin_until(lambda: w.clock_ns * 1e-9 > t_after + 11.0, 120)
    finally:
        w.close()
    below = [t for t, v in vals if v < floor]
    assert below and below[0] < t_before                            # it was below before the set
    t_first = next(t for t, v in vals if t >= t_before and v >= floor)
    assert t_first <= t_after + 1.0, (t_before, t_first, t_after)
    # from a second after the set on (the watcher spinning again: while ``ros2 param`` ran, its
    # queued messages were taken after a newer /clock, so their stamps are late)
    late = [(t, v) for t, v in vals if t_after + 1.0 < t <= t_after + 10.0]
    assert late and all(v >= floor for t, v in late), [(t, v) for t, v in late if v < floor][:5]


def test_killing_the_brake_controller_mid_trip_gives_the_safe_stop_and_the_fault(tmp_path):
    """SIGKILL to the brake controller's process at t >= 30 s (the first leg at speed): the
    lockstep goes on without it once DDS notices it gone; its commands (brake pressure, the
    atmospheric valves) stop, so the plant's command watchdog latches the safe state, publishes
    ``fault: command timeout <one of them>`` on the status topic, and the vehicle stops between
    the stations."""
    from std_msgs.msg import Float64, String
    from aeromovel_twin.model.params import LineParams
    w = Stamped()
    for t, typ in ((STATUS, String), (SPEED, Float64), (POSITION, Float64)):
        w.watch(typ, t)
    status = w.values.setdefault(STATUS, [])
    speed = w.values.setdefault(SPEED, [])
    try:
        with _launch(tmp_path, 4.0):
            assert w.spin_until(lambda: w.clock_ns >= 30_000_000_000, 300), \
                (tmp_path / "launch.log").read_text()[-3000:]
            log = (tmp_path / "launch.log").read_text()
            pid = int(re.search(r"\[aeromovel_brake_controller-\d+\]: process started with "
                                r"pid \[(\d+)\]", log).group(1))
            t_kill = w.clock_ns * 1e-9
            v_kill = speed[-1][1]
            os.kill(pid, signal.SIGKILL)
            faults = lambda: [(t, s) for t, s in status if s != "ok"]    # noqa: E731
            assert w.spin_until(lambda: faults(), 300), \
                (tmp_path / "launch.log").read_text()[-3000:]
            t_fault, text = faults()[0]
            assert w.spin_until(lambda: abs(speed[-1][1]) < 1e-3
                                and w.clock_ns * 1e-9 > t_fault + 5.0, 300)
            assert w.spin_until(lambda: w.clock_ns >= 100_000_000_000, 600)
    finally:
        w.close()
    log = (tmp_path / "launch.log").read_text()
    assert v_kill > 5.0                                      # killed at speed
    from twin_runtime.graph import build_local, load_graph
    built = build_local(load_graph("aeromovel_closed_loop"), with_summary=False)
    its_commands = {p.topic_name for p in
                    built.graph.nodes["aeromovel_brake_controller"]._publishers}
    m = re.match(r"fault: command timeout (\S+) \(", text)
    assert m and m.group(1) in its_commands, (text, its_commands)   # one of its commands
    assert "participant 'aeromovel_brake_controller' has left the graph" in log
    x_end = next(x for t, x in reversed(w.values[POSITION]) if t <= 100.0 - TICK_S + 1e-9)
    line = LineParams()
    assert line.gasometro_m < x_end < line.fazenda_m
    # against the local backend with the brake controller removed at the same time: its
    # commands were still fresh (the trajectory controller drives the valves while pulling), the
    # fault comes when the braking needs them; same fault, same tick (the watcher stamps a
    # message with the last /clock it has seen: the tick's or the one before), same stop
    ref = _local_with_brake_controller_removed(t_kill, 100.0)
    assert text == ref["fault"][1]
    assert abs(t_fault - ref["fault"][0]) <= TICK_S + 1e-6, (t_fault, ref["fault"])
    assert abs(x_end - ref["x_end"]) <= 0.01, (x_end, ref["x_end"])
