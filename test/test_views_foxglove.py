"""The Foxglove view (issue 24): a Foxglove WebSocket protocol client (test/views_helpers.py, on the
`websockets` library) connects to the server of a live run and of `bag view`, checks that the
advertised channels are the graph's topics with their ROS 2 schemas (ros2msg + cdr) and decodes what
it receives with rosbags' CDR deserializer to the values the twin published (the bag recorded in the
same run, read by rosbags)."""
import os
import subprocess
import sys
import time

import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from twin_runtime.bag.definitions import full_text  # noqa: E402
from twin_runtime.bag.recorder import Recorder  # noqa: E402
from twin_runtime.graph import build_local  # noqa: E402
from twin_runtime.msg import type_name  # noqa: E402
from twin_runtime.views.cli import attach_view  # noqa: E402
from twin_runtime.views.foxglove_bridge import scene_topic  # noqa: E402
from twin_runtime.views.nodes import FoxgloveViewNode  # noqa: E402
from twin_runtime.views.profile import profile_named  # noqa: E402
from twin_runtime.views.scene import opening_color, scene_entities  # noqa: E402
from cli_helpers import run_cli  # noqa: E402
from rosbags_helpers import plain  # noqa: E402
from views_helpers import FoxgloveClient  # noqa: E402

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)


def _bag_messages(path):
    """{(topic, t_ns): (type, cdr bytes)} of a bag, read by rosbags."""
    out = {}
    with rosbags_rosbag2.Reader(path) as reader:
        for c, t, raw in reader.messages():
            out[(c.topic, t)] = (c.msgtype, raw)
    return out


def _live_run(tmp_path, graph, duration_s, rate_factor):
    """Run ``graph`` live (every message, max_rate_hz 0) with a recorder and a connected client."""
    built = build_local(graph, log_level="WARN", log_stream=open(os.devnull, "w"))
    g = built.graph
    rec = Recorder(str(tmp_path / "bag"))
    g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    view = attach_view(built, FoxgloveViewNode, host="127.0.0.1", port=0, name="foxglove_view",
                       max_rate_hz=0)
    client = FoxgloveClient(view.bridge.port)
    topics = {n: type_name(t.msg_type) for n, t in g.topics.items() if t.n_publishers}
    try:
        client.subscribe_all()
        time.sleep(0.5)
        g.run(int(duration_s * 1e9), rate_factor=rate_factor)
        client.wait_quiet()
    finally:
        rec.close()
        client.close()
        view.close()
    return client, topics, str(tmp_path / "bag"), view


@pytest.fixture(scope="module")
def aeromovel_live(tmp_path_factory):
    return _live_run(tmp_path_factory.mktemp("fox"), "aeromovel", 3.0, 4.0)


def test_advertised_channels_are_the_graph_topics_with_their_ros2msg_schemas(aeromovel_live):
    client, topics, _bag, _view = aeromovel_live
    chans = {c["topic"]: c for c in client.channels.values()}
    scene = scene_topic(profile_named("aeromovel"))
    assert set(chans) == set(topics) | {scene}
    for name, tn in topics.items():
        c = chans[name]
        assert c["encoding"] == "cdr" and c["schemaEncoding"] == "ros2msg"
        assert c["schemaName"] == tn
        assert c["schema"] == full_text(tn)
    assert chans[scene]["schemaName"] == "foxglove.SceneUpdate"
    # read-only: no client publish, parameters or services advertised
    assert set(client.server_info["capabilities"]) <= {"time"}


def test_received_messages_decode_with_rosbags_to_what_the_twin_published(aeromovel_live):
    client, topics, bag, _view = aeromovel_live
    recorded = _bag_messages(bag)
    got = [(t, lt, p) for t, lt, p in client.messages if t in topics]
    # every message of the run, none lost at this rate, each at its sim time
    assert len(got) == len(recorded)
    for topic, log_time, payload in got:
        msgtype, raw = recorded[(topic, log_time)]
        theirs = TS.deserialize_cdr(raw, msgtype)
        ours = TS.deserialize_cdr(bytes(payload), msgtype)
        assert plain(ours) == plain(theirs), (topic, log_time)
    positions = [TS.deserialize_cdr(bytes(p), "std_msgs/msg/Float64").data
                 for t, _lt, p in got if t == "/aeromovel/vehicle/position"]
    assert len(positions) > 10 and max(positions) > min(positions)   # the vehicle moves
    # the server's clock follows /clock (the time capability)
    clock_times = sorted(lt for t, lt, _p in got if t == "/clock")
    assert client.times and set(client.times) <= set(clock_times)


def test_scene_updates_are_streamed_with_the_vehicle_at_its_position(aeromovel_live):
    client, _topics, bag, view = aeromovel_live
    scene = scene_topic(profile_named("aeromovel"))
    assert sum(1 for t, _lt, _p in client.messages if t == scene) >= 2
    # the last scene drawn holds the vehicle at the last position sent and the valves' colours
    ents = {e["id"]: e for e in view.bridge.scene()}
    last_x = max(((lt, p) for t, lt, p in client.messages if t == "/aeromovel/vehicle/position"))
    x = TS.deserialize_cdr(bytes(last_x[1]), "std_msgs/msg/Float64").data
    assert ents["vehicle"]["x"] == x
    assert ents["valve_va1"]["x"] == -4.25 and ents["ppu"]["x"] == 490.75
    assert ents["guideway"]["size"][0] == pytest.approx(953.75 + 4.25)


def test_scene_geometry_from_the_line_section_and_valves_coloured_by_opening():
    geo = {"gasometro_m": 0.0, "fazenda_m": 655.0, "pipe_end_gasometro_m": -4.25,
           "pipe_end_fazenda_m": 953.75, "va1_m": -4.25, "va2_m": 835.75, "ppu_m": 490.75}
    ents = {e["id"]: e for e in scene_entities(geo, {"position": 100.0, "vp1": 1.0, "va2": 0.0})}
    assert ents["station_fazenda"]["x"] == 655.0 and ents["valve_va2"]["x"] == 835.75
    assert ents["vehicle"]["x"] == 100.0
    open_, closed = ents["valve_vp1"]["color"], ents["valve_va2"]["color"]
    assert open_[1] > open_[0] and closed[0] > closed[1]          # green open, red closed
    assert ents["valve_vp2"]["color"] == opening_color(None)       # no opening known: grey
    assert "vehicle" not in {e["id"] for e in scene_entities(geo, {})}


def test_bag_view_serves_the_bag_to_a_client(tmp_path):
    bag = tmp_path / "bag"
    # the bag in this process; the server in its own
    assert run_cli("run", "antistall", "--duration", "0.5", "--record", bag, "--quiet").returncode == 0
    proc = subprocess.Popen([sys.executable, "-m", "twin_runtime.cli", "bag", "view", str(bag),
                             "--port", "0", "--rate-factor", "2", "--exit-at-end"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        port = int(line.split("ws://127.0.0.1:")[1].split()[0])
        client = FoxgloveClient(port)
        client.subscribe_all()
        out, err = proc.communicate(timeout=30)
        client.wait_quiet()
        client.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    recorded = _bag_messages(str(bag))
    assert {c["topic"] for c in client.channels.values()} == {t for t, _ in recorded}
    got = {(t, lt): p for t, lt, p in client.messages}
    assert set(got) == set(recorded)
    for key, (msgtype, raw) in recorded.items():
        assert bytes(got[key]) == bytes(raw)


def test_a_second_server_on_a_port_in_use_is_one_line_and_exit_2(tmp_path):
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = s.getsockname()[1]
    try:
        # in this process: test_cli_user_errors holds the executable's rc to main's
        r = run_cli("run", "antistall", "--live", "--port", port, "--duration", "0.1")
    finally:
        s.close()
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "in use" in lines[0] and str(port) in lines[0], r.stderr


def test_host_other_than_loopback_is_one_warning_line(capsys):
    from twin_runtime.views.errors import warn_host
    warn_host("127.0.0.1")
    assert capsys.readouterr().err == ""
    warn_host("0.0.0.0")
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("warning: --host 0.0.0.0")


def test_unpaced_run_streams_each_topic_capped_and_every_message_sent_is_the_twins(tmp_path):
    """--rate-factor 0: the view gets each topic's messages at most 30 times per wall second; what
    it sends is still exactly what the twin published at that sim time."""
    from twin_runtime.views.tap import UNPACED_MAX_RATE_HZ
    built = build_local("aeromovel", log_level="WARN", log_stream=open(os.devnull, "w"))
    g = built.graph
    rec = Recorder(str(tmp_path / "bag"))
    g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    view = attach_view(built, FoxgloveViewNode, host="127.0.0.1", port=0, name="foxglove_view",
                       rate_factor=None)
    client = FoxgloveClient(view.bridge.port)
    try:
        client.subscribe_all()
        time.sleep(0.5)
        w0 = time.perf_counter()
        g.run(int(60e9))
        wall = time.perf_counter() - w0
        view.close()
        client.wait_quiet()
    finally:
        rec.close()
        client.close()
    recorded = _bag_messages(str(tmp_path / "bag"))
    got = [(t, lt, p) for t, lt, p in client.messages if t != "/aeromovel/scene"]
    assert 0 < len(got) < len(recorded) / 10
    per_topic = {}
    for topic, log_time, payload in got:
        msgtype, raw = recorded[(topic, log_time)]
        assert plain(TS.deserialize_cdr(bytes(payload), msgtype)) == \
            plain(TS.deserialize_cdr(raw, msgtype))
        per_topic[topic] = per_topic.get(topic, 0) + 1
    assert max(per_topic.values()) <= 2 + UNPACED_MAX_RATE_HZ * wall
