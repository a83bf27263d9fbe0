"""The multi-process lockstep under a real ROS 2 (Jazzy) when DDS delivers late: messages that
reach a node after the hand-off of their tick (sent later, by another writer) are still those of
their tick, at the clock source and at the participants (twin_runtime.lockstep_traffic).

Skipped (one reason line) without rclpy / ros2 / the built package; every process is stopped by
its process group (ros_helpers).
"""
import os
from pathlib import Path

import pytest

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

TICK_S = 0.05
DURATION_S = 2.0
DELAY_S = 0.03


def _race_launch(tmp_path, bag):
    """A launch file: the RaceClock (clock source), the RaceEcho (participant) and the recorder
    (the last participant), one process each, in lockstep as fast as possible, ending at
    DURATION_S; both nodes' outputs reach DDS DELAY_S after they publish."""
    import yaml
    from twin_runtime.launch_support import composed_graph_launch_text
    common = {"tick_s": TICK_S, "delay_s": DELAY_S, "duration_s": DURATION_S}
    nodes = [
        ("race_clock", "ros_helpers:RaceClock",
         dict(common, use_sim_time=False, real_time_factor=0.0, lockstep_role="clock",
              lockstep_peers="race_echo,recorder")),
        ("race_echo", "ros_helpers:RaceEcho",
         dict(common, use_sim_time=True, lockstep_role="participant", lockstep_peers="")),
        ("recorder", "recorder",
         {"use_sim_time": True, "bag": str(bag), "duration_s": DURATION_S,
          "lockstep_role": "participant", "lockstep_peers": "race_echo",
          "topics": [f"{h.RACE_X}=std_msgs/msg/Float64", f"{h.RACE_Y}=std_msgs/msg/Float64",
                     f"{h.RACE_SEEN}=std_msgs/msg/Float64", "/clock=rosgraph_msgs/msg/Clock"]}),
    ]
    procs = []
    for name, exe, params in nodes:
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump({name: {"ros__parameters": params}}))
        procs.append((["--nodes", f"{name}={exe}"], [str(path)]))
    launch = tmp_path / "race.launch.py"
    launch.write_text(composed_graph_launch_text(procs, 0))
    return launch


def _per_tick(bag):
    """{topic: {tick k: [values]}} of the bag read with rosbags (k = stamp / tick)."""
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(bag)]) as reader:
        for c, t, raw in reader.messages():
            msg = reader.deserialize(raw, c.msgtype)
            value = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) * 1e-9 \
                if c.topic == "/clock" else msg.data
            out.setdefault(c.topic, {}).setdefault(round(t * 1e-9 / TICK_S), []).append(value)
    return out


def test_lockstep_acts_on_each_ticks_own_inputs_when_dds_delivers_them_after_the_tick(tmp_path):
    """Every output of the clock source and of the participant reaches DDS 30 ms after it is
    published, so it arrives after the hand-off its node sends next (the tick message, the
    acknowledgement: another writer, at once). The participant still answers tick k with the
    clock source's x = k, the clock source's step k+1 still sees that answer, and the recorder
    still stamps each message with its tick: in the bag (rosbags) at tick k, x = k, y = k,
    seen_y = k - 1 and /clock = k tick_s, one of each, for every tick; no input given up on, and
    the participant's log says that every tick's input came after its hand-off. (With the hand-off
    taken as the sign that the tick's outputs have arrived, y and seen_y lag by a tick or more
    and the recorder stamps x late.)"""
    bag = tmp_path / "race"
    launch = _race_launch(tmp_path, bag)
    proc = h.start(["ros2", "launch", str(launch)], tmp_path / "launch.log",
                   extra_env={"PYTHONPATH": os.pathsep.join(
                       [str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")])})
    try:
        rc = proc.wait(300)
    finally:
        h.stop(proc, 5.0)
    log = (tmp_path / "launch.log").read_text()
    assert rc == 0, log[-3000:]
    assert "going on without" not in log, log[-3000:]        # no input given up on
    n = round(DURATION_S / TICK_S)
    # the race was there: every tick, the participant's input came after the hand-off
    assert f"[race_echo]: lockstep: {n} of {n} ticks waited for inputs" in log, log[-3000:]
    got = _per_tick(bag)
    ticks = range(1, n + 1)
    assert sorted(got[h.RACE_X]) == list(ticks), sorted(got[h.RACE_X])
    for k in ticks:
        assert got[h.RACE_X][k] == [float(k)], (k, got[h.RACE_X][k])
        assert got[h.RACE_Y][k] == [float(k)], (k, got[h.RACE_Y][k])
        assert got[h.RACE_SEEN][k] == [float(k - 1)], (k, got[h.RACE_SEEN][k])
        assert got["/clock"][k] == [pytest.approx(k * TICK_S, abs=1e-9)], (k, got["/clock"][k])
