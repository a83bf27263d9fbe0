"""Parameter descriptors and tunable parameters from the twin_spec metadata, on the local backend
(the same declare_params code builds rcl_interfaces descriptors on rclpy: test_ros2_launch.py
checks them with ``ros2 param describe/set``)."""
from dataclasses import dataclass

import pytest

from twin_runtime.backends.local import LocalGraph, Parameter
from twin_runtime.params import (ParameterError, declare_params, docstring_descriptions,
                                 make_descriptor)
from twin_spec import ParameterError as SpecError, Section, param


@dataclass(frozen=True)
class Gains(Section):
    """Controller gains.

    kp: proportional gain on the speed error [1/s].
    n_steps: number of look-ahead steps, an integer
        between 1 and 10 [-].
    """

    _name = "gains"
    kp: float = param(2.0, 0.0, 100.0, unit="1/s", tunable=True)
    n_steps: int = param(3, 1, 10, lo_open=False, integer=True)
    set_point_mps: float = param(5.0, 0.0, 20.0, lo_open=False, unit="m/s", tunable=True,
                                 description="speed set-point")

    def _check(self):
        if self.kp > 50 and self.n_steps > 5:
            raise SpecError("gains.kp", self.kp, "<= 50 1/s when n_steps > 5")


def _node(overrides=None):
    g = LocalGraph(log_stream=None)
    return g.create_node("ctl", parameters=overrides or {})


def test_docstring_lines_give_one_line_descriptions_with_continuations():
    d = docstring_descriptions(Gains)
    assert d["kp"] == "proportional gain on the speed error [1/s]."
    assert d["n_steps"] == "number of look-ahead steps, an integer between 1 and 10 [-]."


def test_descriptors_from_the_spec_range_unit_read_only():
    node = _node()
    declare_params(node, {"gains": Gains(), "label": "x"})
    kp = node.describe_parameter("gains.kp")
    assert kp.type == "DOUBLE" and kp.read_only is False
    assert kp.description.startswith("proportional gain on the speed error [1/s]")
    assert kp.floating_point_range == [(0.0, 100.0)]
    assert kp.additional_constraints == "accepted > 0 1/s and <= 100 1/s"
    n = node.describe_parameter("gains.n_steps")
    assert n.type == "INTEGER" and n.read_only is True and n.integer_range == [(1, 10)]
    sp = node.describe_parameter("gains.set_point_mps")
    assert sp.description.startswith("speed set-point [m/s]")
    label = node.describe_parameter("label")          # a plain mapping key: read only, no range
    assert label.read_only and not label.floating_point_range and label.type == "STRING"


def test_an_open_lower_bound_becomes_an_integer_range_without_it():
    d = make_descriptor("k", 2, {"lo": 0, "hi": 9, "lo_open": True, "hi_open": True,
                                 "integer": True, "unit": ""})
    assert d.integer_range == [(1, 8)]


def test_read_only_refused_with_rclpys_message():
    node = _node()
    declare_params(node, Gains())
    (res,) = node.set_parameters([Parameter("n_steps", value=4)])
    assert not res.successful
    assert res.reason == "Trying to set a read-only parameter: n_steps."
    assert node.get_parameter("n_steps").value == 3


def test_tunable_set_goes_through_the_spec_and_the_hook():
    node = _node()
    seen = []
    declare_params(node, Gains(), on_change=lambda name, value: seen.append((name, value)))
    (ok,) = node.set_parameters([Parameter("kp", value=4.5)])
    assert ok.successful and seen == [("kp", 4.5)] and node.get_parameter("kp").value == 4.5
    # inside the descriptor's closed range, outside the spec's open bound: the spec refuses it
    (bad,) = node.set_parameters([Parameter("kp", value=0.0)])
    assert not bad.successful
    assert "key 'kp' = 0.0: accepted > 0 1/s and <= 100 1/s" in bad.reason
    assert node.get_parameter("kp").value == 4.5 and len(seen) == 1
    # outside the descriptor's range: rclpy's range message
    (far,) = node.set_parameters([Parameter("kp", value=500.0)])
    assert far.reason == "Parameter kp out of range Min: 0.0, Max: 100.0, value: 500.0"
    # static typing at set time, as rclpy (ros2 param set kp 3 sends an INTEGER)
    (typed,) = node.set_parameters([Parameter("kp", value=3)])
    assert typed.reason == "Wrong parameter type, expected 'Type.DOUBLE' got 'Type.INTEGER'"


def test_a_hook_raising_a_spec_error_refuses_the_set():
    node = _node()

    def hook(name, value):
        raise SpecError("kp", value, "<= 10 1/s while running")
    declare_params(node, Gains(), on_change=hook)
    (res,) = node.set_parameters([Parameter("kp", value=20.0)])
    assert not res.successful and "accepted <= 10 1/s while running" in res.reason
    assert node.get_parameter("kp").value == 2.0


def test_overrides_checked_at_declaration_same_rules_both_backends():
    node = _node({"kp": (3, "ctl.yaml")})          # an int for a float: converted
    assert declare_params(node, Gains())["kp"] == 3.0
    node = _node({"kp": ("big", "ctl.yaml")})
    with pytest.raises(ParameterError) as e:
        declare_params(node, Gains())
    assert e.value.line() == ("error: ctl.yaml: node 'ctl': key 'kp' = 'big': accepted a float, "
                              "got a string")
    node = _node({"n_steps": (0, "ctl.yaml")})
    with pytest.raises(ParameterError) as e:
        declare_params(node, Gains())
    assert e.value.line() == ("error: ctl.yaml: node 'ctl': key 'n_steps' = 0: accepted an integer >= 1 "
                              "and <= 10")


def test_antistall_params_are_spec_fields_with_groups():
    from antistall_twin.model.params import AntistallParams
    node = _node()
    values = declare_params(node, AntistallParams())
    assert values["actuator"]["S_C"] == AntistallParams().S_C
    d = node.describe_parameter("actuator.S_C")
    assert d.read_only and d.description == "actuator piston area (paper: 30-50 cm^2) [m^2]"
    assert d.additional_constraints == "accepted > 0 m^2"
    with pytest.raises(SpecError) as e:
        AntistallParams(mu_d1=1.5)
    assert e.value.key == "drossel1.mu_d1" and e.value.accepted == "> 0 and <= 1"


def test_plants_real_time_factor_is_tunable_and_applied():
    from antistall_twin.nodes.plant import AntistallPlantNode
    g = LocalGraph(log_stream=None)
    plant = AntistallPlantNode(g.create_node("antistall_plant"))
    node = g.nodes["antistall_plant"]
    (res,) = node.set_parameters([Parameter("real_time_factor", value=7.5)])
    assert res.successful and plant.clock.real_time_factor == 7.5
    (ro,) = node.set_parameters([Parameter("tick_s", value=0.02)])
    assert not ro.successful and "read-only" in ro.reason


def test_fields_of_declares_a_dataclass_minus_the_excluded_keys_with_their_ranges():
    from aeromovel_twin.control.trip_sequencer import LINE_KEYS, TripSequencerParams
    from twin_runtime.params import FieldsOf
    node = _node()
    values = declare_params(node, FieldsOf(TripSequencerParams(), exclude=LINE_KEYS))
    assert not set(LINE_KEYS) & set(values)
    assert values["brake_distance_m"] == TripSequencerParams().brake_distance_m
    d = node.describe_parameter("brake_distance_m")
    assert d.floating_point_range == [(0.0, 1000.0)] and d.read_only
    assert "[m]" in d.description


def test_a_unit_the_description_already_gives_is_not_added_again():
    """kp's docstring text ends in its unit ``[1/s].``: the description is that text once, then
    the tunable note; set_point_mps's text has no unit: ``[m/s]`` is added, once."""
    node = _node()
    declare_params(node, Gains())
    assert node.describe_parameter("kp").description == (
        "proportional gain on the speed error [1/s]. (tunable on a running node)")
    assert node.describe_parameter("set_point_mps").description == (
        "speed set-point [m/s] (tunable on a running node)")


@dataclass(frozen=True)
class Window(Section):
    """A tunable integer.

    n: samples in the window [-].
    """

    _name = "window"
    n: int = param(3, 1, 10, lo_open=False, integer=True, tunable=True)


def test_a_tunable_integer_is_set_at_both_ends_of_its_closed_range_and_refused_past_them():
    """integer_range [1, 10] is closed, as rclpy's: 1 and 10 are accepted, 0 and 11 refused with
    rclpy's message."""
    node = _node()
    declare_params(node, Window())
    assert node.describe_parameter("n").integer_range == [(1, 10)]
    for v in (1, 10):
        (res,) = node.set_parameters([Parameter("n", value=v)])
        assert res.successful, res.reason
        assert node.get_parameter("n").value == v
    for v in (0, 11):
        (res,) = node.set_parameters([Parameter("n", value=v)])
        assert res.reason == f"Parameter n out of range. Min: 1, Max: 10, value: {v}"
    assert node.get_parameter("n").value == 10
