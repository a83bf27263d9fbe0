"""BagPlayerNode on the local backend: every listed topic's messages at their recorded sim times,
renamed by the stripped prefix, in recorded order; start_s; determinism; one-line parameter errors."""
import os

import pytest

from twin_runtime.graph import GraphSpec, NodeSpec, build_local
from twin_runtime.backends.local import LocalGraph
from twin_runtime.msg import Float64, String
from twin_runtime.params import ParameterError
from twin_runtime.field.player import BagPlayerNode
from twin_runtime.bag.recorder import Recorder

MS = 1_000_000
#: (topic, t_ns, value): irregular times, two messages at the same instant, a message at t = 0
RECORDED = [
    ("/field/a/cmd", 0, 0.5),
    ("/field/a/cmd", 13 * MS, 1.0),
    ("/field/b/mode", 250 * MS, "push"),
    ("/field/a/cmd", 500 * MS, 0.25),
    ("/field/b/mode", 500 * MS, "pull"),
    ("/field/a/cmd", 1250 * MS + 7, -2.0),
    ("/field/other", 600 * MS, 9.0),
]


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("player") / "field")
    with Recorder(path) as rec:
        rec.add_topic("/field/a/cmd", "std_msgs/msg/Float64")
        rec.add_topic("/field/b/mode", "std_msgs/msg/String")
        rec.add_topic("/field/other", "std_msgs/msg/Float64")
        for topic, t, v in sorted(RECORDED, key=lambda r: r[1]):
            rec.write(topic, String(data=v) if isinstance(v, str) else Float64(data=v), t)
    return path


def _play(bag, until_s=2.0, **params):
    g = LocalGraph(log_stream=None)
    handle = g.create_node("field_player", parameters={"bag": bag, "strip_prefix": "/field",
                                                       **params})
    BagPlayerNode(handle)
    got = []
    g.add_listener(lambda topic, msg, t_ns: got.append((topic, t_ns, msg.data)))
    g.run(int(until_s * 1e9))
    return got


def test_publishes_each_message_at_its_recorded_time_renamed(bag):
    got = _play(bag, topics=["/field/a/cmd", "/field/b/mode"])
    expected = [(t[len("/field"):], ts, v) for t, ts, v in RECORDED if t != "/field/other"]
    assert got == expected                      # times exact to the ns, order as recorded


def test_start_s_shifts_and_drops_earlier_messages(bag):
    got = _play(bag, topics=["/field/a/cmd"], start_s=0.25)
    assert got == [("/a/cmd", 250 * MS, 0.25), ("/a/cmd", 1000 * MS + 7, -2.0)]


def test_empty_topic_list_plays_everything_under_the_prefix_and_is_deterministic(bag):
    a = _play(bag)
    assert {t for t, _, _ in a} == {"/a/cmd", "/b/mode", "/other"}
    assert len(a) == len(RECORDED)
    assert a == _play(bag)


def test_player_drives_a_subscriber_in_a_graph_built_from_module_class(bag, tmp_path):
    """A graph file's node with executable 'module:Class' (what replay builds): the player's
    commands reach another node's subscription at the recorded times."""
    here = os.path.dirname(os.path.abspath(__file__))
    spec = GraphSpec(name="playdemo", path=os.path.join(here, "data", "demo.graph.yaml"),
                     nodes=[NodeSpec("field_player", "twin_runtime.field.player:BagPlayerNode")])
    built = build_local(spec, sets=[f"field_player.bag={bag}", "field_player.strip_prefix=/field",
                                    "field_player.topics=[/field/b/mode]"], log_stream=None)
    seen = []
    built.graph.create_node("listener").create_subscription(
        String, "/b/mode", lambda m: seen.append((built.graph.now_ns, m.data)), 10)
    built.run(1.0)
    assert seen == [(250 * MS, "push"), (500 * MS, "pull")]


@pytest.mark.parametrize("sets, words", [
    (["field_player.bag=/nonexistent/bag"], ["key 'bag'", "not found"]),
    (["field_player.topics=[/field/nope]"], ["key 'topics'", "'/field/nope' is not in it"]),
    (["field_player.strip_prefix=/elsewhere"], ["key 'strip_prefix'", "starts with '/elsewhere/'"]),
    (["field_player.strip_prefix=/elsewhere", "field_player.topics=[/field/a/cmd]"],
     ["key 'strip_prefix'", "does not start with '/elsewhere/'"]),
    (["field_player.start_s=-1.0"], ["key 'start_s'", ">= 0 s"]),
])
def test_bad_parameters_are_one_line_errors(bag, sets, words):
    spec = GraphSpec(name="playdemo", path="playdemo.graph.yaml",
                     nodes=[NodeSpec("field_player", "twin_runtime.field.player:BagPlayerNode")])
    base = [f"field_player.bag={bag}", "field_player.strip_prefix=/field"]
    with pytest.raises(ParameterError) as e:
        build_local(spec, sets=base + sets, log_stream=None)
    line = e.value.line()
    assert "node 'field_player'" in line and "\n" not in line
    for w in words:
        assert w in line, (w, line)


def test_a_strip_prefix_given_with_its_trailing_slash_strips_the_same(bag):
    assert _play(bag, strip_prefix="/field/") == _play(bag)
    assert _play(bag, strip_prefix="/field/", topics=["/field/a/cmd"]) == _play(bag, topics=["/field/a/cmd"])
