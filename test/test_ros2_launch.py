"""End to end under a real ROS 2 (Jazzy): every launch file of launch/, the single nodes with
``ros2 run``, checked with the real ``ros2`` CLI and an rclpy subscriber; the lockstep trip against
the local backend's.

Skipped (one reason line) when rclpy, the ros2 command or the built package is missing: run it in
a sourced workspace (README, "In a ROS 2 Jazzy workspace"; .ci/run's Jazzy stage does).
"""
import os
import re
import signal
import time
from contextlib import contextmanager

import pytest

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

def graph_of(launch_file):
    from twin_runtime.graph import load_graph
    return load_graph(launch_file.replace(".launch.py", ""))


def wait_for(pred, timeout_s, what):
    """Poll ``pred()`` (a ros2 CLI query) until true; no timing is asserted, only the outcome."""
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = pred()
        if last:
            return last
        time.sleep(0.3)
    raise AssertionError(f"{what}: not seen within {timeout_s} s")


class ClockWatcher:
    """An rclpy node of the test process: /clock (clock QoS) and any Float64/String topic."""

    def __init__(self):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("test_watcher", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clock_ns = -1
        self.first_wall = None
        self.values = {}
        from rosgraph_msgs.msg import Clock
        from twin_runtime.clock import clock_qos
        self.node.create_subscription(Clock, "/clock", self._on_clock, clock_qos())

    def _on_clock(self, msg):
        if self.first_wall is None:
            self.first_wall = time.monotonic()
        self.clock_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

    def watch(self, msg_type, topic):
        def cb(msg, topic=topic):
            self.values.setdefault(topic, []).append(msg.data)
        self.node.create_subscription(msg_type, topic, cb, 100)

    def spin_until(self, pred, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.1)
            if pred():
                return True
        return False

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


@pytest.mark.parametrize("launch_file", h.launch_files())
def test_launch_file_topics_nodes_and_parameters_via_ros2_cli(launch_file, tmp_path):
    """ros2 launch <file>: every node is listed, every topic the graph publishes is there with its
    type, /clock is echoed and has a rate; the clock source's parameters have descriptors
    (description with the unit, range, read-only), a read-only one is refused by
    ``ros2 param set``, the tunable real_time_factor is accepted and reads back."""
    from twin_runtime.launch_support import graph_topics
    spec = graph_of(launch_file)
    clock_node = "/" + next(n.name for n in spec.nodes if n.clock_source)
    expected = dict(t.split("=", 1) for t in graph_topics(spec))
    # duration:=0: runs on while the CLI looks at it (antistall's graph lasts 10 s)
    with h.running(["ros2", "launch", "pneumatic_twins", launch_file, "duration:=0"],
                   tmp_path / "launch.log"):
        wanted = {"/" + n.name for n in spec.nodes}
        nodes = wait_for(lambda: wanted <= set(h.ros2("node", "list", "--no-daemon",
                                                      check=False).stdout.split()) or None,
                         60, f"nodes {sorted(wanted)}")
        assert nodes
        listed = wait_for(lambda: (lambda out: out if set(expected) <= set(out) else None)(
            dict(re.findall(r"^(\S+) \[(\S+)\]$", h.ros2("topic", "list", "-t", "--no-daemon")
                            .stdout, re.M))), 60, "every topic of the graph")
        for topic, type_name in expected.items():
            assert listed[topic] == type_name, topic
        echo = h.ros2("topic", "echo", "--once", "--no-daemon", "/clock", timeout=60)
        assert re.search(r"clock:\s+sec: \d+\s+nanosec: \d+", echo.stdout)
        hz = h.start(["ros2", "topic", "hz", "/clock", "--window", "20"], tmp_path / "hz.log")
        try:
            wait_for(lambda: "average rate" in (tmp_path / "hz.log").read_text(), 60,
                     "ros2 topic hz /clock")
        finally:
            h.stop(hz, 5.0)
        rate = float(re.search(r"average rate: ([0-9.]+)", (tmp_path / "hz.log").read_text())
                     .group(1))
        assert rate > 0
        names = h.ros2("param", "list", "--no-daemon", clock_node).stdout.split()
        assert "tick_s" in names and "real_time_factor" in names
        desc = h.ros2("param", "describe", "--no-daemon", clock_node, "tick_s").stdout
        assert "Type: double" in desc
        assert "[s]" in desc and "Read only: true" in desc
        assert "Additional constraints: accepted >= 0.0001 s and <= 1 s" in desc
        assert re.search(r"Min value: 0\.0001\s+Max value: 1\.0", desc), desc
        refused = h.ros2("param", "set", "--no-daemon", clock_node, "tick_s", "0.02",
                         check=False)
        assert "read-only" in (refused.stdout + refused.stderr)
        ok = h.ros2("param", "set", "--no-daemon", clock_node, "real_time_factor", "2.0")
        assert "Set parameter successful" in ok.stdout
        got = h.ros2("param", "get", "--no-daemon", clock_node, "real_time_factor").stdout
        assert "Double value is: 2.0" in got
        bad = h.ros2("param", "set", "--no-daemon", clock_node, "real_time_factor", "-1.0",
                     check=False)
        assert "Setting parameter failed: Parameter real_time_factor out of range" in bad.stderr


def test_tunable_parameter_takes_effect_on_the_running_node(tmp_path):
    """ros2 param set /antistall_compressor p_H 90000.0: the next ambient pressure published is
    90000 Pa (the on-set callback validated it and handed it to the node); out of range refused
    with the spec's text."""
    watcher = ClockWatcher()
    from std_msgs.msg import Float64
    watcher.watch(Float64, "/antistall/ambient/pressure")
    try:
        with h.running(["ros2", "launch", "pneumatic_twins", "antistall.launch.py",
                        "duration:=0"],
                       tmp_path / "launch.log"):
            vals = watcher.values
            assert watcher.spin_until(lambda: vals.get("/antistall/ambient/pressure"), 60)
            assert vals["/antistall/ambient/pressure"][-1] == 101325.0
            ok = h.ros2("param", "set", "--no-daemon", "/antistall_compressor", "p_H", "90000.0")
            assert "Set parameter successful" in ok.stdout
            assert watcher.spin_until(
                lambda: vals["/antistall/ambient/pressure"][-1] == 90000.0, 60)
            bad = h.ros2("param", "set", "--no-daemon", "/antistall_compressor", "p_H", "0.0",
                         check=False)
            # the descriptor's range is [0, inf]: 0 passes it, the spec's open bound refuses it
            assert "Setting parameter failed" in bad.stderr
            assert "key 'p_H' = 0.0: accepted > 0 Pa abs" in bad.stderr
    finally:
        watcher.close()


@pytest.mark.parametrize("executable", ["antistall_plant", "aeromovel_plant"])
def test_ros2_run_single_plant_publishes_clock(executable, tmp_path):
    """ros2 run pneumatic_twins <plant>: the node is listed, /clock is echoed (rclpy
    subscriber with the clock QoS too); the process group is stopped at the end."""
    watcher = ClockWatcher()
    try:
        with h.running(["ros2", "run", "pneumatic_twins", executable], tmp_path / "run.log"):
            assert watcher.spin_until(lambda: watcher.clock_ns > 0, 60), \
                (tmp_path / "run.log").read_text()
            assert "/" + executable in h.ros2("node", "list", "--no-daemon").stdout.split()
            echo = h.ros2("topic", "echo", "--once", "--no-daemon", "/clock", timeout=60)
            assert "nanosec:" in echo.stdout
    finally:
        watcher.close()


def test_ros2_run_bad_parameter_one_line_exit_2(tmp_path):
    """A bad -p value on ros2 run: the one-line error naming node, key, value, accepted range."""
    proc = h.start(["ros2", "run", "pneumatic_twins", "antistall_plant", "--ros-args", "-p",
                    "actuator.S_C:=-1.0"], tmp_path / "run.log")
    try:
        rc = proc.wait(60)
    finally:
        h.stop(proc, 2.0)
    text = (tmp_path / "run.log").read_text()
    assert rc == 2
    assert ("error: --ros-args -p: node 'antistall_plant': key 'actuator.S_C' = -1.0: "
            "accepted > 0 m^2") in text
    assert "Traceback" not in text


POSITION = "/aeromovel/vehicle/position"
PHASE = "/aeromovel/trip/phase"
TICK_S = 0.05                      # the Aeromovel plant's tick_s (porto_alegre.yaml)


def rosbags_phases_and_stops(bag):
    """From a bag read with rosbags (an independent reader): the phase changes [(t_s, phase)] and
    the vehicle position at each change to a ``stopped_*`` phase {phase: x_m} (the last
    position at or before the change)."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    changes, stops = [], {}
    x = None
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in (POSITION, PHASE)]
        # positions first within a time stamp: the plant's outputs come before the sequencer's
        rows = sorted(((t, c.topic != POSITION, c, raw) for c, t, raw in
                       reader.messages(connections=conns)), key=lambda r: (r[0], r[1]))
        for t, _, c, raw in rows:
            data = reader.deserialize(raw, c.msgtype).data
            if c.topic == POSITION:
                x = data
            elif not changes or changes[-1][1] != data:
                changes.append((t * 1e-9, data))
                if data.startswith("stopped_"):
                    stops[data] = x
    return changes, stops


_LOCAL = {}


def local_bag(graph, tmp_path_factory):
    """pneumatic-twins run GRAPH --record (the local backend's bag), once per graph."""
    if graph not in _LOCAL:
        from twin_runtime.cli import main as cli_main
        bag = tmp_path_factory.mktemp("local") / graph
        assert cli_main(["run", graph, "--record", str(bag), "--quiet"]) == 0
        _LOCAL[graph] = bag
    return _LOCAL[graph]


@pytest.mark.parametrize("graph,rtf,composed", [
    ("aeromovel", "0.0", "false"), ("aeromovel", "100.0", "false"),
    ("aeromovel_closed_loop", "0.0", "false"), ("aeromovel_closed_loop", "100.0", "false"),
    ("aeromovel", "0.0", "true"), ("aeromovel_closed_loop", "0.0", "true"),
    ("aeromovel_closed_loop", "100.0", "true")])
def test_lockstep_trip_under_ros2_launch_matches_the_local_backend_in_the_bags(
        graph, rtf, composed, tmp_path, tmp_path_factory):
    """ros2 launch GRAPH.launch.py real_time_factor:=RTF composed:=C record:=BAG (lockstep on
    by default), left to end at the graph's duration; the bag and the local backend's bag of the
    same graph (pneumatic-twins run --record), both read with rosbags: the same phases, each
    change within one tick (0.05 s), the same stops (position at each stopped_* change) within
    0.01 m, the same message count; no lockstep timeout. Prints the real-time factor reached."""
    local = local_bag(graph, tmp_path_factory)
    ros_bag = tmp_path / "ros"
    log_path = tmp_path / "launch.log"
    t0 = time.monotonic()
    proc = h.start(["ros2", "launch", "pneumatic_twins", f"{graph}.launch.py",
                    f"real_time_factor:={rtf}", f"composed:={composed}", f"record:={ros_bag}"],
                   log_path)
    try:
        rc = proc.wait(1200)
    finally:
        h.stop(proc, 5.0)
    wall = time.monotonic() - t0
    log = log_path.read_text()
    assert rc == 0, log[-3000:]
    duration = graph_of(f"{graph}.launch.py").duration_s
    print(f"\n{graph} lockstep real_time_factor:={rtf} composed:={composed} with the recorder: "
          f"{duration:g} s of "
          f"trip in {wall:.1f} s wall, launch included (x{duration / wall:.1f})")
    assert "no acknowledgement" not in log          # no lockstep timeout
    (lc, ls), (rc_, rs) = rosbags_phases_and_stops(local), rosbags_phases_and_stops(ros_bag)
    assert [p for _, p in rc_] == [p for _, p in lc]
    dt = max(abs(a - b) for (a, _), (b, _) in zip(lc, rc_))
    print(f"phase changes |dt| max {dt:.3g} s; stops local {ls}, ros {rs}")
    assert dt <= TICK_S + 1e-9
    assert set(rs) == set(ls) == {"stopped_fazenda", "stopped_gasometro"}
    for k in ls:
        assert abs(rs[k] - ls[k]) <= 0.01, (k, rs[k], ls[k])
    from twin_runtime.bag.reader import info
    assert info(ros_bag)["message_count"] == info(local)["message_count"]
    # the recorder node stores the run's resolved parameters and graph too (issue 9 item 3)
    from twin_runtime.bag import runinfo
    ros_params, ros_graph = runinfo.bag_params(ros_bag)
    local_params, _ = runinfo.bag_params(local)
    assert ros_graph == graph and ros_params == local_params


def test_composed_antistall_writes_the_local_backends_bag_after_t0(tmp_path, tmp_path_factory):
    """ros2 launch antistall.launch.py composed:=true real_time_factor:=0.0 record:=BAG: the
    compressor is listed before the clock source (its programme acts first in a tick, as its
    timer fires first on the local backend), and the bag read with rosbags holds the local
    backend's messages for every t > 0, decoded, in the same order per topic. (At t = 0 the local
    backend also delivers what a node publishes while it is built; the recorder node, built
    last, is not subscribed yet.)"""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    local = local_bag("antistall", tmp_path_factory)
    ros_bag = tmp_path / "ros"
    proc = h.start(["ros2", "launch", "pneumatic_twins", "antistall.launch.py",
                    "real_time_factor:=0.0", "composed:=true", f"record:={ros_bag}"],
                   tmp_path / "launch.log")
    try:
        rc = proc.wait(600)
    finally:
        h.stop(proc, 5.0)
    assert rc == 0, (tmp_path / "launch.log").read_text()[-3000:]

    def per_topic(path):
        out = {}
        with AnyReader([Path(path)]) as r:
            for c, t, raw in r.messages():
                if t > 0:
                    out.setdefault(c.topic, []).append((t, repr(r.deserialize(raw, c.msgtype))))
        return out
    ros, ref = per_topic(ros_bag), per_topic(local)
    assert set(ros) == set(ref)
    for topic in ref:
        assert ros[topic] == ref[topic], topic


ANTISTALL_TICK_NS = 10_000_000          # the anti-stall plant's tick_s (antistall.yaml)


@pytest.mark.parametrize("arguments,line", [
    (["record:={full}"], "launch argument record:='{full}': bag directory '{full}' already "
                         "exists and is not empty; choose a new path or remove it first; "
                         "accepted a path that does not exist or an empty directory"),
    (["real_time_factor:=-1"], "launch argument real_time_factor:='-1': accepted a number >= 0 "
                               "and <= 1e+06"),
    (["real_time_factor:=0.0", "lockstep:=false"],
     "launch argument real_time_factor:='0.0' with lockstep:=false: accepted > 0 without "
     "lockstep")], ids=["record_into_a_non_empty_dir", "negative_rtf", "rtf_0_without_lockstep"])
def test_a_bad_launch_argument_is_refused_before_any_node_starts(arguments, line, tmp_path):
    """ros2 launch antistall.launch.py with a bad argument: exits 1 (launch's status for an error
    it caught) at once, with one line naming the argument, its value and what is accepted; no
    node process was started; the non-empty directory is left as it was."""
    full = tmp_path / "old_bag"
    full.mkdir()
    (full / "notes.txt").write_text("a user's file")
    log_path = tmp_path / "launch.log"
    proc = h.start(["ros2", "launch", "pneumatic_twins", "antistall.launch.py",
                    *[a.format(full=full) for a in arguments]], log_path)
    try:
        rc = proc.wait(60)
    finally:
        h.stop(proc, 2.0)
    log = log_path.read_text()
    assert rc == 1, log
    errors = [r for r in log.splitlines() if "ERROR" in r or "FATAL" in r]
    assert len(errors) == 1, log
    assert errors[0].startswith("[ERROR] [launch]: Caught exception in launch (see debug for "
                                "traceback): " + line.format(full=full)), log
    assert "process started" not in log and "Traceback" not in log, log
    assert sorted(p.name for p in full.iterdir()) == ["notes.txt"]


@contextmanager
def antistall_launch_past_2_s(tmp_path):
    """``ros2 launch antistall.launch.py record:=TMP/bag duration:=0 real_time_factor:=2.0``
    (lockstep, runs on), yielded once /clock has passed 2 s as ``(proc, log_path, t_seen_ns,
    pid_of)``: ``t_seen_ns`` the /clock seen then, ``pid_of(node)`` the pid launch printed for
    that node; the launch is stopped (SIGINT to its group, 5 s) on the way out."""
    log_path = tmp_path / "launch.log"
    watcher = ClockWatcher()
    try:
        proc = h.start(["ros2", "launch", "pneumatic_twins", "antistall.launch.py",
                        f"record:={tmp_path / 'bag'}", "duration:=0", "real_time_factor:=2.0"],
                       log_path)
        try:
            assert watcher.spin_until(lambda: watcher.clock_ns >= 2_000_000_000, 120), \
                log_path.read_text()[-3000:]

            def pid_of(node):
                return int(re.search(rf"\[{node}-\d+\]: process started with pid \[(\d+)\]",
                                     log_path.read_text()).group(1))
            yield proc, log_path, watcher.clock_ns, pid_of
        finally:
            h.stop(proc, 5.0)
    finally:
        watcher.close()


def test_a_node_killed_mid_run_ends_the_launch_and_the_bag_is_complete(tmp_path):
    """ros2 launch antistall.launch.py record:=BAG duration:=0 (runs on, lockstep) and, once
    /clock has passed 2 s, kill -9 of the valve node: the launch ends by itself with one line
    naming the node and its status, exits 1; every other node finished cleanly, the recorder
    closed its bag; rosbags reads it: the summary's count is the messages', the plant's /clock-
    output (the rod position) has every tick from its first up to at least the tick before the /clock seen
    at the kill."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    bag = tmp_path / "bag"
    with antistall_launch_past_2_s(tmp_path) as (proc, log_path, t_seen, pid_of):
        os.kill(pid_of("antistall_valve"), signal.SIGKILL)
        rc = proc.wait(120)
    log = log_path.read_text()
    assert rc == 1, log[-3000:]
    assert ("Caught exception in launch (see debug for traceback): node 'antistall_valve' "
            "exited with status -9 (killed by SIGKILL) while the launch ran; ending the launch"
            in log), log[-3000:]
    for name in ("antistall_plant", "antistall_compressor", "recorder"):
        assert re.search(rf"\[{name}-\d+\]: process has finished cleanly", log), (name, log)
    assert "[recorder]: bag closed:" in log and "Traceback" not in log, log[-3000:]
    with AnyReader([Path(bag)]) as reader:
        total = sum(1 for _ in reader.messages())
        assert total == reader.message_count
        conns = [c for c in reader.connections if c.topic == "/antistall/actuator/rod_position"]
        times = [t for _, t, _ in reader.messages(connections=conns)]
    ticks = [t // ANTISTALL_TICK_NS for t in times]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), "a tick is missing"
    assert times[-1] >= t_seen - ANTISTALL_TICK_NS, (times[-1], t_seen)


def test_lockstep_start_gives_up_when_a_participant_leaves_before_it_is_ready(tmp_path):
    """ros2 run antistall_plant as a lockstep clock source waiting for participant 'ghost'; a
    node named ghost (an rclpy node of this test, which never gets ready) joins, sees the plant
    and leaves: the plant ends by itself with one error line naming the participant and what it
    waited for, exit status 1, without a tick (well before the 60 s give-up)."""
    import rclpy
    plant_log = tmp_path / "plant.log"
    plant = h.start(["ros2", "run", "pneumatic_twins", "antistall_plant", "--ros-args",
                     "-p", "lockstep_role:=clock", "-p", "lockstep_peers:=ghost"], plant_log)
    try:
        wait_for(lambda: "lockstep: waiting" in plant_log.read_text(), 60, "the plant's wait")
        context = rclpy.Context()
        rclpy.init(context=context)
        ghost = rclpy.create_node("ghost", context=context)
        try:
            wait_for(lambda: "antistall_plant" in ghost.get_node_names(), 30, "discovery")
            time.sleep(1.0)                     # the plant's graph has the ghost too
        finally:
            ghost.destroy_node()
            rclpy.shutdown(context=context)
        t_left = time.monotonic()
        rc = plant.wait(60)
        waited = time.monotonic() - t_left
    finally:
        h.stop(plant, 5.0)
    log = plant_log.read_text()
    assert rc == 1, log
    assert waited < 30, (waited, log)           # not the 60 s give-up
    errors = [r for r in log.splitlines() if "[ERROR]" in r]
    assert len(errors) == 1, log
    assert re.search(r"lockstep: participant 'ghost' left the graph before it was ready "
                     r"\(waited [0-9.]+ s for its ready message on /twin_lockstep/ghost\); "
                     r"ending without a tick", errors[0]), log
    assert "Traceback" not in log


def test_a_participant_that_ends_mid_run_is_named_by_the_clock_source_with_the_sim_time(tmp_path):
    """ros2 launch antistall.launch.py record:=BAG duration:=0 (lockstep) and, once /clock has
    passed 2 s, a clean SIGINT to the valve node alone: the run goes on without it, and the plant
    (the clock source), not only the recorder, logs one warning naming the node and the sim time
    it left at (at or after the /clock seen at the signal); a Ctrl-C then ends the launch."""
    with antistall_launch_past_2_s(tmp_path) as (proc, log_path, t_seen, pid_of):
        os.kill(pid_of("antistall_valve"), signal.SIGINT)
        wait_for(lambda: "[antistall_plant]: lockstep: participant 'antistall_valve' has left"
                 in log_path.read_text(), 60, "the plant's warning")
        os.kill(proc.pid, signal.SIGINT)
        proc.wait(60)
    log = log_path.read_text()
    plant = [r for r in log.splitlines() if "[antistall_plant]" in r and "has left" in r]
    assert len(plant) == 1, log[-3000:]
    m = re.search(r"\[WARN\] .*lockstep: participant 'antistall_valve' has left the graph at "
                  r"t = ([0-9.]+) s \(tick \d+\); the run goes on without it", plant[0])
    assert m, plant[0]
    assert float(m.group(1)) >= t_seen * 1e-9 - 0.01, (m.group(1), t_seen)
    assert "Traceback" not in log
