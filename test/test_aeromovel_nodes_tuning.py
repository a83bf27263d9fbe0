"""Live tuning of the closed-loop controller nodes: a tunable gain set on a running node takes effect
(the controller uses the new value), a read-only or out-of-range one is refused and changes nothing
(declare_params' on-set hook, the same on the rclpy backend)."""
import os

from twin_runtime.backends.local import LocalGraph, Parameter

from aeromovel_twin.nodes import trajectory_controller as tn


def _node():
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    node = g.create_node("aeromovel_trajectory_controller")
    return node, tn.TrajectoryControllerNode(node)


def test_tunable_cascade_gain_set_on_the_running_node_reaches_the_controller():
    node, traj = _node()
    ok = node.set_parameters([Parameter("cascade.k_v_1ps", value=0.9)])[0]
    assert ok.successful
    assert traj.ctl.cascade.p.k_v_1ps == 0.9
    assert node.get_parameter("cascade.k_v_1ps").value == 0.9


def test_out_of_range_gain_is_refused_and_the_controller_keeps_its_value():
    node, traj = _node()
    before = traj.ctl.cascade.p.k_v_1ps
    bad = node.set_parameters([Parameter("cascade.k_v_1ps", value=-1.0)])[0]
    assert not bad.successful
    assert traj.ctl.cascade.p.k_v_1ps == before


def test_read_only_parameter_is_refused_on_the_running_node():
    node, traj = _node()
    ro = node.set_parameters([Parameter("tick_s", value=0.1)])[0]
    assert not ro.successful
    assert node.get_parameter("tick_s").value == 0.05
