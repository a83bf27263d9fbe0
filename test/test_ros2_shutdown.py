"""Stopping a launched graph under a real ROS 2 (Jazzy) as a user does: Ctrl-C in a terminal (SIGINT
to the whole process group: every node gets it twice, from the terminal and from ``ros2 launch``),
SIGINT to the launch's PID only, SIGTERM to it; and the end of the graph's duration. Every node
exits 0 without a traceback, and the recorder's bag is complete: ``rosbags`` (an independent
reader) opens it and holds every tick up to the stop.

Skipped (one reason line) without rclpy / ros2 / the built package; every process is stopped by
its process group (ros_helpers).
"""
import os
import re
import signal
import subprocess

import pytest

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

from test_ros2_launch import ClockWatcher, antistall_launch_past_2_s  # noqa: E402

TICK_NS = 50_000_000            # the Aeromovel plant's tick_s (porto_alegre.yaml)
NODES = ("aeromovel_plant", "aeromovel_sensors", "aeromovel_trip_sequencer", "recorder")


def _rosbags_ticks(bag, topic):
    """Sim times [ns] of ``topic`` in the bag, read with rosbags (its MCAP reader needs the
    footer and the summary)."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        times = [t for _, t, _ in reader.messages(connections=conns)]
        total = sum(1 for _ in reader.messages())
        return times, total, reader.message_count


def _check_clean_exit(log):
    assert "Traceback" not in log, log[-4000:]
    assert "KeyboardInterrupt" not in log and "RCLError" not in log, log[-4000:]
    for name in NODES:
        assert re.search(rf"\[{name}-\d+\]: process has finished cleanly", log), (name,
                                                                                  log[-4000:])
    assert "process has died" not in log, log[-4000:]


def _check_bag_to(bag, t_seen_ns):
    """The bag is readable and has every tick of the plant's position from the first to the
    last written, which is at least the tick before the /clock seen when the signal went."""
    times, total, count = _rosbags_ticks(bag, "/aeromovel/vehicle/position")
    assert total == count               # the summary agrees with the messages
    assert times, "no position message"
    ticks = [t // TICK_NS for t in times]
    assert ticks == list(range(ticks[0], ticks[0] + len(ticks))), "a tick is missing"
    assert times[-1] >= t_seen_ns - TICK_NS, (times[-1], t_seen_ns)
    from twin_runtime.bag.reader import info
    meta = info(bag)
    assert meta["message_count"] == total
    out = h.ros2("bag", "info", str(bag)).stdout          # rosbag2's MCAP plugin reads it too
    assert int(re.search(r"Messages:\s+(\d+)", out).group(1)) == total


def _launch_mid_trip(bag, log_path, stop):
    """ros2 launch aeromovel.launch.py real_time_factor:=0.0 record:=BAG duration:=0 until
    t >= 10 s of the trip, then ``stop(proc)``; returns (launch exit status, /clock seen then)."""
    watcher = ClockWatcher()
    try:
        proc = h.start(["ros2", "launch", "pneumatic_twins", "aeromovel.launch.py",
                        "real_time_factor:=0.0", f"record:={bag}", "duration:=0"], log_path)
        try:
            assert watcher.spin_until(lambda: watcher.clock_ns >= 10_000_000_000, 300), \
                log_path.read_text()[-3000:]
            t_seen = watcher.clock_ns
            stop(proc)
            try:
                rc = proc.wait(180)     # the nodes' shutdown and the bag's close, on a busy machine
            except subprocess.TimeoutExpired:
                raise AssertionError("the launch did not end within 180 s of the signal:\n"
                                     + log_path.read_text()[-4000:]) from None
        finally:
            h.stop(proc, 5.0)
    finally:
        watcher.close()
    return rc, t_seen


@pytest.mark.parametrize("how", ["sigint_to_the_group", "sigint_to_the_launch"])
def test_stopped_mid_trip_every_node_exits_0_and_the_bag_is_complete(how, tmp_path):
    """Stopped at t >= 10 s of the trip by Ctrl-C (SIGINT to the process group: each node gets
    it twice) or by SIGINT to the launch's PID: every node exits 0 without a traceback, the
    launch exits 0, and rosbags reads every tick up to the stop."""
    bag = tmp_path / "bag"
    log_path = tmp_path / "launch.log"
    if how == "sigint_to_the_group":
        rc, t_seen = _launch_mid_trip(bag, log_path, lambda p: os.killpg(p.pid, signal.SIGINT))
    else:
        rc, t_seen = _launch_mid_trip(bag, log_path, lambda p: p.send_signal(signal.SIGINT))
    log = log_path.read_text()
    _check_clean_exit(log)
    assert rc == 0, log[-3000:]
    _check_bag_to(bag, t_seen)


def _prctl(option, value):
    import ctypes
    return ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)


def test_sigterm_to_the_launch_every_node_exits_0_and_the_bag_is_complete(tmp_path):
    """SIGTERM to the launch's PID: ros2 launch itself exits at once without stopping its nodes
    (upstream: "using SIGTERM can result in orphaned processes"); our nodes get SIGTERM when it
    ends (PR_SET_PDEATHSIG) and end cleanly. This test process is made their child subreaper to
    read each node's own exit status: 0 for every node, and rosbags reads every tick."""
    bag = tmp_path / "bag"
    log_path = tmp_path / "launch.log"
    assert _prctl(36, 1) == 0                       # PR_SET_CHILD_SUBREAPER
    try:
        rc, t_seen = _launch_mid_trip(bag, log_path, lambda p: p.send_signal(signal.SIGTERM))
        log = log_path.read_text()
        pids = {name: int(pid) for name, pid in re.findall(
            r"\[INFO\] \[(\w+)-\d+\]: process started with pid \[(\d+)\]", log)}
        assert set(pids) == set(NODES), log[-3000:]
        status = {}
        for name, pid in pids.items():
            try:
                _, st = os.waitpid(pid, 0)      # an orphan of the launch: our child now
                status[name] = os.waitstatus_to_exitcode(st)
            except ChildProcessError:
                status[name] = "not our child"
    finally:
        _prctl(36, 0)
    assert rc == -signal.SIGTERM                    # ros2 launch's own answer to SIGTERM
    assert status == {name: 0 for name in NODES}, (status, log[-3000:])
    assert "Traceback" not in log
    _check_bag_to(bag, t_seen)


def test_the_graphs_duration_ends_the_launch_and_the_recorder_closes_its_bag(tmp_path):
    """ros2 launch aeromovel.launch.py duration:=12 record:=BAG, left alone: the launch ends by
    itself (every node exits 0) and the bag holds every tick up to 12 s, read with rosbags."""
    bag = tmp_path / "bag"
    log_path = tmp_path / "launch.log"
    proc = h.start(["ros2", "launch", "pneumatic_twins", "aeromovel.launch.py",
                    "real_time_factor:=0.0", f"record:={bag}", "duration:=12"], log_path)
    try:
        rc = proc.wait(300)
    except subprocess.TimeoutExpired:
        rc = None
    finally:
        h.stop(proc, 5.0)
    log = log_path.read_text()
    assert rc == 0, log[-3000:]
    _check_clean_exit(log)
    assert "graph duration 12 s reached after 240 ticks" in log
    times, _, _ = _rosbags_ticks(bag, "/aeromovel/vehicle/position")
    assert times[-1] == 12 * 1_000_000_000
    _check_bag_to(bag, 12 * 1_000_000_000)
    assert "lockstep: 3 participants ready after" in log     # at once: no input waited for


def test_sigkill_of_the_recorder_node_loses_at_most_the_open_chunk(tmp_path):
    """kill -9 of the recorder node at t >= 10 s (the launch ends with it, or with the Ctrl-C a
    second later): every complete 64 KiB chunk is in the file (the recorder writes each one when
    it is complete, the writer of pneumatic-twins run --record); ``pneumatic-twins bag recover``
    ends it, and rosbags reads the local backend's messages of the same trip (every topic's
    messages at the same times), up to at most one chunk (~1500 messages) before what the
    recorder had when it was killed."""
    from twin_runtime.bag.recorder import CHUNK_SIZE
    from twin_runtime.bag.recover import recover
    from twin_runtime.cli import main as cli_main
    bag = tmp_path / "bag"
    log_path = tmp_path / "launch.log"

    def kill_recorder_then_ctrl_c(proc):
        text = log_path.read_text()
        pid = int(re.search(r"\[recorder-\d+\]: process started with pid \[(\d+)\]",
                            text).group(1))
        os.kill(pid, signal.SIGKILL)
        import time
        time.sleep(1.0)
        try:        # the recorder's death ends the launch by itself: it may have ended already
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            pass

    _, t_seen = _launch_mid_trip(bag, log_path, kill_recorder_then_ctrl_c)
    recover(bag)
    local = tmp_path / "local"
    assert cli_main(["run", "aeromovel", "--duration", "20", "--record", str(local),
                     "--quiet"]) == 0
    from pathlib import Path
    from rosbags.highlevel import AnyReader

    def rows(path):         # which message is where (the values are test_ros2_launch's business)
        with AnyReader([Path(path)]) as r:
            return [(c.topic, t) for c, t, _ in r.messages()]
    ros, ref = rows(bag), rows(local)
    had = sum(1 for _, t in ref if t <= t_seen - TICK_NS)      # the recorder had at least these
    # the same messages, tick by tick (within a tick rosbags orders by topic, not by publish
    # order); the last tick in the file may be cut by the chunk boundary
    last = ros[-1][1]
    assert sorted(r for r in ros if r[1] < last) == sorted(r for r in ref if r[1] < last)
    assert {r for r in ros if r[1] == last} <= {r for r in ref if r[1] == last}
    size_per_msg = 40                                           # a Float64 record: 31 + 8 bytes
    assert len(ros) >= had - CHUNK_SIZE // size_per_msg - 1, (len(ros), had)


def test_after_a_kill_9_of_the_recorder_every_other_node_ends_within_the_sigint_grace(tmp_path):
    """ros2 launch antistall.launch.py record:=BAG real_time_factor:=2.0 duration:=0 and, once
    /clock has passed 2 s, kill -9 of the recorder: the launch ends by itself (the recorder's
    status named) and SIGINTs the others; each of them finishes cleanly, none needs launch's
    SIGTERM escalation ("failed to terminate '5' seconds after receiving 'SIGINT'"). Before the
    fix each reliable publisher to the dead reader waited Cyclone DDS's 1 s writer linger in
    destroy_node, one after the other (launch_support.WRITER_LINGER_S: with CYCLONEDDS_URI set to
    a 1 s linger, the user's configuration winning, this test fails)."""
    with antistall_launch_past_2_s(tmp_path) as (proc, log_path, _t_seen, pid_of):
        os.kill(pid_of("recorder"), signal.SIGKILL)
        rc = proc.wait(120)
    log = log_path.read_text()
    assert rc == 1, log[-3000:]
    assert "node 'recorder' exited with status -9 (killed by SIGKILL)" in log, log[-3000:]
    assert "failed to terminate" not in log and "escalating" not in log, log[-3000:]
    for name in ("antistall_plant", "antistall_compressor", "antistall_valve"):
        assert re.search(rf"\[{name}-\d+\]: process has finished cleanly", log), (name,
                                                                                  log[-3000:])
    assert "Traceback" not in log, log[-3000:]
