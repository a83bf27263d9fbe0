"""The launch files' arguments checked before any node starts, and what a node's exit means for the
launch (twin_runtime.launch_support.launch_arguments, node_exit_ends_launch); no ROS needed.

A refused argument is one line naming the launch argument, its value and what is accepted; the
record:= refusal carries the reason the recorder itself gives for the same path (the Recorder
class, run on the path, is the independent reference).
"""
import os

import pytest

from twin_runtime.bag.recorder import Recorder
from twin_runtime.clock import ClockParams
from twin_runtime.graph import load_graph
from twin_runtime.launch_support import (ARGUMENTS, NodeExitError, launch_arguments,
                                         node_exit_ends_launch)

SPEC = load_graph("antistall")


def refused(**given):
    """The one-line message of the refusal of ``given``."""
    with pytest.raises(ValueError) as exc:
        launch_arguments(given, SPEC)
    text = str(exc.value)
    assert "\n" not in text
    return text


def test_the_defaults_give_the_graphs_run():
    a = launch_arguments({}, SPEC)
    assert a == {"real_time_factor": 1.0, "lockstep": True, "composed": False, "record": "",
                 "duration": SPEC.duration_s, "node_failure": "end", "without": []}
    assert set(a) == set(ARGUMENTS)


@pytest.mark.parametrize("text", ["-1", "abc", "", "nan", "inf", "1e7"])
def test_real_time_factor_outside_the_clock_sources_range_is_refused(text):
    md = ClockParams.__dataclass_fields__["real_time_factor"].metadata   # the node's own range
    assert (md["lo"], md["lo_open"], md["hi"]) == (0.0, False, 1e6)
    assert refused(real_time_factor=text) == (
        f"launch argument real_time_factor:={text!r}: accepted a number >= 0 and <= 1e+06 "
        "(simulated seconds per wall second; 0 = as fast as possible, lockstep:=true only)")


def test_real_time_factor_0_needs_lockstep_and_the_bounds_are_accepted():
    assert refused(real_time_factor="0.0", lockstep="false") == (
        "launch argument real_time_factor:='0.0' with lockstep:=false: accepted > 0 without "
        "lockstep (0 = as fast as possible needs lockstep:=true)")
    assert launch_arguments({"real_time_factor": "0.0"}, SPEC)["real_time_factor"] == 0.0
    assert launch_arguments({"real_time_factor": "1e6", "lockstep": "false"},
                            SPEC)["real_time_factor"] == 1e6


def test_record_into_a_non_empty_directory_is_refused_with_the_recorders_reason(tmp_path):
    bag = tmp_path / "old"
    bag.mkdir()
    (bag / "notes.txt").write_text("a user's file")
    with pytest.raises(ValueError) as exc:
        Recorder(bag)
    reason = str(exc.value)
    assert refused(record=str(bag)) == (f"launch argument record:={str(bag)!r}: {reason}; "
                                        "accepted a path that does not exist or an empty "
                                        "directory")
    assert (bag / "notes.txt").read_text() == "a user's file"


@pytest.mark.parametrize("make", ["file", "under_a_file"])
def test_record_where_no_bag_directory_can_be_made_is_refused(make, tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    path = f if make == "file" else f / "bag"
    with pytest.raises(ValueError) as exc:
        Recorder(path)
    text = refused(record=str(path))
    assert text.startswith(f"launch argument record:={str(path)!r}: {exc.value};")
    assert not (tmp_path / "f" / "bag").exists()


def test_record_a_new_or_empty_directory_is_accepted_as_an_absolute_path(tmp_path,
                                                                         monkeypatch):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert launch_arguments({"record": str(empty)}, SPEC)["record"] == str(empty)
    monkeypatch.chdir(tmp_path)
    assert launch_arguments({"record": "new/bag"}, SPEC)["record"] == \
        os.path.join(str(tmp_path), "new", "bag")
    assert not (tmp_path / "new").exists()          # nothing made before the recorder starts


@pytest.mark.parametrize("name,text,accepted", [
    ("lockstep", "maybe", "accepted true or false"),
    ("composed", "2", "accepted true or false"),
    ("duration", "-5", "accepted a number of simulated seconds >= 0 (0 = run on)"),
    ("node_failure", "ignore", "accepted end or continue")])
def test_the_other_arguments_are_checked_too(name, text, accepted):
    assert refused(**{name: text}) == f"launch argument {name}:={text!r}: {accepted}"


def test_a_misspelt_argument_is_refused_naming_the_accepted_ones_others_are_left_alone():
    assert refused(real_time_factr="2") == (
        "launch argument real_time_factr:='2': not an argument of these launch files (did you "
        "mean real_time_factor? accepted real_time_factor, lockstep, record, composed, "
        "duration, node_failure, without)")
    assert "did you mean duration?" in refused(durration="5")
    # an including launch file's own arguments reach the context too
    assert launch_arguments({"use_rviz": "true", "robot": "a"}, SPEC)["lockstep"] is True


def test_a_node_exit_ends_the_launch_on_failure_or_at_the_clock_sources_end():
    # while the launch shuts down, any status is the shutdown's (SIGINT, SIGTERM, SIGKILL)
    for rc in (0, 1, -2, -9):
        assert node_exit_ends_launch("recorder", rc, True, False) is False
        assert node_exit_ends_launch("plant", rc, True, True) is False
    assert node_exit_ends_launch("plant", 0, False, True) is True     # the duration reached
    assert node_exit_ends_launch("valve", 0, False, False) is False
    with pytest.raises(NodeExitError) as exc:
        node_exit_ends_launch("recorder", 2, False, False)
    assert str(exc.value) == ("node 'recorder' exited with status 2 while the launch ran; "
                              "ending the launch")
    with pytest.raises(NodeExitError, match=r"node 'plant' exited with status -9 \(killed by "
                                            r"SIGKILL\)"):
        node_exit_ends_launch("plant", -9, False, True)


def test_node_failure_continue_lets_the_others_run_on_but_not_without_the_clock_source():
    assert launch_arguments({"node_failure": "continue"}, SPEC)["node_failure"] == "continue"
    assert node_exit_ends_launch("valve", -9, False, False, "continue") is False
    assert node_exit_ends_launch("plant", 0, False, True, "continue") is True
    with pytest.raises(NodeExitError, match="node 'plant' exited with status 1"):
        node_exit_ends_launch("plant", 1, False, True, "continue")


def test_without_leaves_out_named_nodes_and_refuses_the_clock_source_or_an_unknown_name():
    """``without:=a,b``: those nodes are not started (a controller of one's own takes their
    topics); in lockstep the clock source no longer waits for them, and the others keep their
    order; the plant (clock source) and a name not in the graph are one-line refusals."""
    from twin_runtime.launch_support import launch_plan, without_nodes
    spec = load_graph("aeromovel_closed_loop")
    a = launch_arguments({"without": " aeromovel_trajectory_controller,aeromovel_atp "}, spec)
    assert a["without"] == ["aeromovel_trajectory_controller", "aeromovel_atp"]
    run = without_nodes(spec, a["without"])
    kept = [n for n in spec.node_names if n not in a["without"]]
    plan = launch_plan(run, lockstep=True)
    assert [e["name"] for e in plan] == kept
    peers = {e["name"]: e["parameters"][-1].get("lockstep_peers") for e in plan}
    clock = next(n.name for n in spec.nodes if n.clock_source)
    assert peers[clock].split(",") == [n.name for n in spec.nodes if n.lockstep
                                       and not n.clock_source and n.name in kept]
    with pytest.raises(ValueError) as exc:
        launch_arguments({"without": f"{clock}"}, spec)
    assert "is the clock source" in str(exc.value) and "\n" not in str(exc.value)
    with pytest.raises(ValueError) as exc:
        launch_arguments({"without": "aeromovel_trajectory_controler"}, spec)
    assert str(exc.value).startswith("launch argument without:='aeromovel_trajectory_controler': "
                                     "'aeromovel_trajectory_controler' is not a node of graph")
    assert "aeromovel_trajectory_controller" in str(exc.value)


@pytest.mark.parametrize("text", ["nan", "NaN", "inf", "abc", "-0.5"])
def test_a_duration_that_is_no_finite_number_of_seconds_is_refused(text):
    """duration:=nan (or inf, or text) is no simulated time: refused before any node starts, with
    the same line as a negative one; the boundary 0 (run on) and a finite number are taken."""
    assert refused(duration=text) == (f"launch argument duration:={text!r}: accepted a number "
                                      "of simulated seconds >= 0 (0 = run on)")
    assert launch_arguments({"duration": "0"}, SPEC)["duration"] == 0.0
    assert launch_arguments({"duration": "12.5"}, SPEC)["duration"] == 12.5
