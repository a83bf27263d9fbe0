"""Bags under a real ROS 2 (Jazzy): rosbag2 reads the project's bags, ``ros2 bag record`` of the
launched graph has the project recorder's topics and types, and recorded commands replayed into a
plant (``ros2 bag play``, and the field_player node under ``ros2 launch``) drive it.

Skipped (one reason line) without rclpy / ros2 / the built package; every process is stopped by
its process group (ros_helpers).
"""
import re

import pytest

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()

from test_ros2_launch import ClockWatcher  # noqa: E402


@pytest.fixture(scope="module")
def aeromovel_bag(tmp_path_factory):
    """pneumatic-twins run aeromovel --duration 30 --record (the local backend's bag)."""
    from twin_runtime.cli import main as cli_main
    bag = tmp_path_factory.mktemp("bags") / "trip30"
    assert cli_main(["run", "aeromovel", "--duration", "30", "--record", str(bag),
                     "--quiet"]) == 0
    return bag


def _ros2_bag_info(bag):
    out = h.ros2("bag", "info", str(bag)).stdout
    topics = {m.group(1): (m.group(2), int(m.group(3))) for m in re.finditer(
        r"Topic: (\S+) \| Type: (\S+) \| Count: (\d+)", out)}
    total = int(re.search(r"Messages:\s+(\d+)", out).group(1))
    return topics, total


def test_ros2_bag_info_reads_the_projects_bag_as_pneumatic_twins_bag_info(aeromovel_bag):
    from twin_runtime.bag.reader import info
    ours = info(aeromovel_bag)
    topics, total = _ros2_bag_info(aeromovel_bag)
    assert total == ours["message_count"]
    assert topics == {t["name"]: (t["type"], t["count"]) for t in ours["topics"]}
    from twin_runtime.graph import load_graph
    from twin_runtime.launch_support import graph_topics
    graph = dict(t.split("=", 1) for t in graph_topics(load_graph("aeromovel")))
    assert {name: typ for name, (typ, _) in topics.items()} == graph   # every topic of the graph


def test_ros2_bag_record_of_the_launched_graph_has_the_recorders_topics(tmp_path):
    """ros2 bag record -a while ros2 launch runs antistall: the graph's topics with the types our
    recorder gives them (graph_topics), plus only ROS's own (/rosout, /parameter_events, rosbag2's
    /events/write_split) and the lockstep acknowledgements."""
    from twin_runtime.graph import load_graph
    from twin_runtime.launch_support import graph_topics
    from twin_runtime.bag.reader import info
    expected = dict(t.split("=", 1) for t in graph_topics(load_graph("antistall")))
    bag = tmp_path / "rosbag"
    watcher = ClockWatcher()
    try:
        with h.running(["ros2", "launch", "pneumatic_twins", "antistall.launch.py",
                        "real_time_factor:=2.0", "duration:=0"], tmp_path / "launch.log"):
            rec = h.start(["ros2", "bag", "record", "-a", "-s", "mcap", "-o", str(bag)],
                          tmp_path / "record.log")
            try:
                assert watcher.spin_until(lambda: watcher.clock_ns > 6_000_000_000, 120)
            finally:
                assert h.stop(rec) is not None
    finally:
        watcher.close()
    got = {t["name"]: t["type"] for t in info(bag)["topics"]}
    for topic, type_name in expected.items():
        assert got.get(topic) == type_name, topic
    extra = set(got) - set(expected)
    assert all(t in ("/rosout", "/parameter_events", "/events/write_split")
               or t.startswith("/twin_lockstep/")
               for t in extra), extra


def _commands():
    from aeromovel_twin import topics as T
    return sorted(T.COMMANDS.values())


COMMANDS = _commands()


def _position_watcher():
    from std_msgs.msg import Float64
    w = ClockWatcher()
    w.watch(Float64, "/aeromovel/vehicle/position")
    return w


def test_ros2_bag_play_of_recorded_commands_drives_the_plant(aeromovel_bag, tmp_path):
    """ros2 run aeromovel_plant alone does not move the vehicle; ros2 bag play of the bag's
    command topics (recorded by pneumatic-twins run) into it makes it depart: > 5 m."""
    from twin_runtime.bag.reader import info
    assert set(COMMANDS) <= {t["name"] for t in info(aeromovel_bag)["topics"]}
    w = _position_watcher()
    pos = w.values.setdefault("/aeromovel/vehicle/position", [])
    try:
        with h.running(["ros2", "run", "pneumatic_twins", "aeromovel_plant"],
                       tmp_path / "plant.log"):
            assert w.spin_until(lambda: w.clock_ns > 2_000_000_000, 60)
            assert abs(pos[-1]) < 0.01                     # no command yet: at rest
            with h.running(["ros2", "bag", "play", str(aeromovel_bag), "--topics", *COMMANDS],
                           tmp_path / "play.log"):
                assert w.spin_until(lambda: pos and pos[-1] > 5.0, 120), \
                    (tmp_path / "play.log").read_text()
    finally:
        w.close()


def test_field_player_node_under_ros2_launch_replays_a_bag_into_the_plant(aeromovel_bag, tmp_path):
    """The replay path under ros2 launch: a launch file with the plant and the field_player node
    (use_sim_time, the plant's /clock) playing the bag's command topics: the vehicle departs (> 5 m)."""
    launch_file = tmp_path / "replay.launch.py"
    launch_file.write_text(f"""
from launch import LaunchDescription
from launch_ros.actions import Node


def generate_launch_description():
    return LaunchDescription([
        Node(package="pneumatic_twins", executable="aeromovel_plant", name="aeromovel_plant",
             parameters=[{{"real_time_factor": 4.0}}], output="screen"),
        Node(package="pneumatic_twins", executable="field_player", name="field_player",
             parameters=[{{"use_sim_time": True, "bag": {str(aeromovel_bag)!r},
                          "topics": {list(COMMANDS)!r}}}], output="screen"),
    ])
""")
    w = _position_watcher()
    pos = w.values.setdefault("/aeromovel/vehicle/position", [])
    try:
        with h.running(["ros2", "launch", str(launch_file)], tmp_path / "launch.log"):
            assert w.spin_until(lambda: pos and pos[-1] > 5.0, 120), \
                (tmp_path / "launch.log").read_text()
    finally:
        w.close()


def test_ros2_bag_info_reads_a_bag_recovered_after_kill_9(tmp_path):
    """A recording cut by a real kill -9 is not readable by ros2 bag info's MCAP plugin; after
    `pneumatic-twins bag recover` it is, with our reader's counts (issue 9 item 3). The bag's
    custom_data (the run's parameters) does not disturb rosbag2's metadata reader."""
    from bag_kill_helpers import killed_recording
    from twin_runtime.bag.reader import info
    from twin_runtime.cli import main as cli_main
    bag = tmp_path / "cut"
    killed_recording(bag)
    before = info(bag)
    assert cli_main(["bag", "recover", str(bag)]) == 0
    topics, total = _ros2_bag_info(bag)
    assert total == before["message_count"]
    assert topics == {t["name"]: (t["type"], t["count"]) for t in before["topics"]}
