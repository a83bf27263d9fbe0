"""Removing a node at a given sim time on the local backend (LocalGraph.remove_node_at and
`pneumatic-twins run --stop-node NAME@T_S`)."""
import json
import os
from pathlib import Path

import pytest

from cli_helpers import run_cli
from twin_runtime.backends.local import LocalGraph
from twin_runtime.msg import Float64
from twin_runtime.params import ParameterError

HERE = Path(__file__).resolve().parent
DEMO = HERE / "data" / "demo.graph.yaml"


class _Ticker:
    def __init__(self, node, topic_out, topic_in=None):
        self.fired = []
        self.got = []
        self.clock = node.get_clock()
        self.pub = node.create_publisher(Float64, topic_out, 10)
        if topic_in:
            node.create_subscription(Float64, topic_in, lambda m: self.got.append(m.data), 10)
        node.create_timer(0.1, self._tick)

    def _tick(self):
        t = self.clock.now().nanoseconds
        self.fired.append(t)
        self.pub.publish(Float64(data=t * 1e-9))


def test_a_removed_node_fires_no_timer_receives_nothing_and_publishes_nothing_from_then_on():
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    a = _Ticker(g.create_node("a"), "/a", topic_in="/b")
    b = _Ticker(g.create_node("b"), "/b", topic_in="/a")
    seen = []
    g.add_listener(lambda topic, msg, t: seen.append((topic, t)))
    g.remove_node_at("a", 0.5)
    g.run(int(1.0e9))
    assert a.fired == [k * 100_000_000 for k in range(1, 5)]         # 0.1 .. 0.4 s, not at 0.5 s
    assert max(t for topic, t in seen if topic == "/a") == 400_000_000
    assert len(b.fired) == 10 and b.got == pytest.approx([0.1, 0.2, 0.3, 0.4])  # b goes on
    assert max(a.got) == pytest.approx(0.4)                            # a hears b no more
    assert g.removed_nodes == {"a": 500_000_000}
    assert g.topics["/a"].n_subscribers == 1 and g.topics["/b"].n_subscribers == 0


def test_remove_node_at_rejects_an_unknown_node_or_a_bad_time():
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    _Ticker(g.create_node("a"), "/a")
    with pytest.raises(ParameterError) as e:
        g.remove_node_at("nobody", 1.0)
    assert "nobody" in e.value.line() and "a" in e.value.line()
    for bad in (-1.0, float("nan"), "soon"):
        with pytest.raises(ParameterError):
            g.remove_node_at("a", bad)


def test_cli_stop_node_removes_it_and_reports_when():
    proc = run_cli("run", DEMO, "--json", "--stop-node", "demo_source@0.5")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["removed_nodes"] == {"demo_source": 0.5}
    assert s["messages"]["/demo/value"] == 49          # 10 ms ticks up to 0.49 s (100 without)


@pytest.mark.parametrize("arg,needle", [("nobody@0.5", "no node named 'nobody'"),
                                        ("demo_source@-1", "accepted a finite number >= 0"),
                                        ("demo_source@soon", "time 'soon'"),
                                        ("demo_source", "accepted NAME@T_S")])
def test_cli_stop_node_bad_name_or_time_is_one_line_exit_2(arg, needle):
    proc = run_cli("run", DEMO, "--stop-node", arg)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and needle in lines[0], proc.stderr


def test_cli_help_names_stop_node():
    proc = run_cli("run", "--help")
    assert proc.returncode == 0 and "--stop-node NAME@T_S" in proc.stdout


def test_cli_stop_node_after_the_runs_end_is_said_in_one_warning():
    """``--stop-node NAME@T`` with T after the run's end (the demo runs 1 s) removes nothing and
    says so; T at the end itself is a removal at the last tick, without a warning."""
    proc = run_cli("run", DEMO, "--json", "--stop-node", "demo_source@500")
    assert proc.returncode == 0, proc.stderr
    (w,) = [ln for ln in proc.stderr.splitlines() if "--stop-node" in ln]
    assert w == ("warning: --stop-node demo_source@500: 500 s is after the run's end (1 s): "
                 "demo_source is not removed")
    assert json.loads(proc.stdout.strip().splitlines()[-1])["messages"]["/demo/value"] == 100
    proc = run_cli("run", DEMO, "--json", "--stop-node", "demo_source@1")
    assert proc.returncode == 0 and "--stop-node" not in proc.stderr


def test_cli_stop_node_at_zero_removes_the_node_before_its_first_tick():
    """``NAME@0`` is a time >= 0 as the accepted range says: the node is removed at the start,
    before its first 10 ms tick (none of its messages; 49 at @0.5 above), not refused."""
    proc = run_cli("run", DEMO, "--json", "--stop-node", "demo_source@0")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["removed_nodes"] == {"demo_source": 0.0}
    assert s["messages"]["/demo/value"] == 0
