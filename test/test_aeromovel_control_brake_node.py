"""The aeromovel_brake_controller node on the local backend with the real plant and sensors nodes:
ownership by phase, commands on change and refreshed, the mass estimate, malformed messages, parameters."""
import math
import os
from collections import defaultdict

import pytest

from twin_runtime.backends.local import LocalGraph, Parameter
from twin_runtime.msg import Float64MultiArray, String
from twin_runtime.params import ParameterError as RuntimeParameterError

from aeromovel_twin import topics as T
from aeromovel_twin.model.params import ParameterError
from aeromovel_twin.nodes import brake_controller as bn
from aeromovel_twin.nodes import plant as plant_node
from aeromovel_twin.nodes import sensors as sensors_node


class _Script:
    """Publishes (t_s, topic, cls, data) items at their times (ticks of 0.05 s)."""

    def __init__(self, node, script):
        self.script = sorted(script, key=lambda s: s[0])
        self.k = 0
        self.clock = node.get_clock()
        self.pubs = {topic: node.create_publisher(cls, topic, 10) for _, topic, cls, _ in script}
        node.create_timer(0.05, self._tick)

    def _tick(self):
        t = self.clock.now().nanoseconds * 1e-9
        while self.k < len(self.script) and self.script[self.k][0] <= t + 1e-9:
            _, topic, cls, value = self.script[self.k]
            self.pubs[topic].publish(cls(data=value))
            self.k += 1


def _graph(script, parameters=None):
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    plant_node.AeromovelPlantNode(g.create_node("aeromovel_plant"))
    sensors_node.AeromovelSensorsNode(g.create_node("aeromovel_sensors"))
    brake = bn.BrakeControllerNode(g.create_node("aeromovel_brake_controller", parameters=parameters))
    _Script(g.create_node("script"), script)
    seen = defaultdict(list)
    g.add_listener(lambda topic, msg, t: seen[topic].append((t * 1e-9, getattr(msg, "data", None))))
    return g, brake, seen


@pytest.mark.parametrize("period_s", [0.25, 0.0])
def test_commands_only_while_owning_on_change_and_refreshed_and_finite(period_s):
    """While it owns them, each command is sent on change and again within republish_period_s
    (the plant's watchdog and late joiners); 0 = every tick."""
    ref_good = [0.0, 0.0, 0.0, 655.0, 3.0]
    script = [(0.05, T.PHASE, String, "gf_pull"), (1.0, T.PHASE, String, "gf_braking"),
              (1.5, T.TRAJECTORY_REFERENCE, Float64MultiArray, [math.nan, 0.0, 0.0, 655.0, 2.0]),
              (1.55, T.TRAJECTORY_REFERENCE, Float64MultiArray, [1.0, 2.0]),
              (1.6, T.TRAJECTORY_REFERENCE, Float64MultiArray, ref_good),
              (2.5, T.PHASE, String, "stopped_fazenda")]
    g, brake, seen = _graph(script, {"republish_period_s": period_s})
    g.run(int(3.0e9))
    vp1 = seen[T.COMMANDS["vp1"]]
    times = [t for t, _ in vp1]
    assert times and 1.0 <= min(times) <= 1.05 + 1e-9   # from the braking entry, not before
    n_owned = round((3.0 - 1.05) / 0.05) + 1
    for key in bn.OWNED_COMMANDS:
        vals = seen[T.COMMANDS[key]]
        assert all(math.isfinite(v) for _, v in vals)
        ts = [t for t, _ in vals]
        if period_s == 0.0:
            assert abs(len(vals) - n_owned) <= 1, key   # every tick while owning
        else:
            assert len(vals) < n_owned, key              # not every tick: at rest nothing changes
            assert max(b - a for a, b in zip(ts, ts[1:])) <= period_s + 0.05 + 1e-9, key
            assert ts[-1] >= 3.0 - period_s - 0.05 - 1e-9, key
        # what was sent, held until the next message, is what the controller commanded each tick
    assert seen[T.COMMANDS["brake_pressure_pa"]][-1][1] == 9.4e6      # held at the station
    mass = seen[T.MASS_ESTIMATE]
    assert mass and all(v == 10922.0 for _, v in mass)                # at rest: no excitation
    mts = [t for t, _ in mass]
    assert max(b - a for a, b in zip(mts, mts[1:])) <= period_s + 0.05 + 1e-9   # the heartbeat
    wheels = seen[sensors_node.MEASURED_WHEEL_SPEEDS]
    assert wheels and all(len(w) == 2 for _, w in wheels)
    assert len(seen[T.ABS_ACTIVE]) == len(mass)
    warns = [r for r in g.logs if r[1] == "WARN" and r[2] == "aeromovel_brake_controller"]
    assert len(warns) == 1 and T.TRAJECTORY_REFERENCE in warns[0][3]            # throttled: one line
    assert brake.measurements().reference == ref_good


def test_gains_are_tunable_on_the_running_node_and_structure_is_not():
    g, brake, _ = _graph([])
    node = g.nodes["aeromovel_brake_controller"]
    ok = node.set_parameters([Parameter("brake_control.kx_1ps2", value=0.5)])[0]
    assert ok.successful and brake.ctrl.p.kx_1ps2 == 0.5
    bad = node.set_parameters([Parameter("brake_control.kx_1ps2", value=-2.0)])[0]
    assert not bad.successful and brake.ctrl.p.kx_1ps2 == 0.5
    ro = node.set_parameters([Parameter("mass_estimator.window_s", value=2.0)])[0]
    assert not ro.successful


@pytest.mark.parametrize("key,value", [("brake_control.kv_1ps", -1.0), ("abs.target_slip", 0.9),
                                       ("mass_estimator.forgetting", 2.0), ("tick_s", 0.0)])
def test_bad_start_up_parameter_names_key_and_range(key, value):
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    # declare_params checks the spec (the runtime's one-line error, file and node named); a
    # cross-field check of the model raises twin_spec's ParameterError
    with pytest.raises((ParameterError, RuntimeParameterError)) as e:
        bn.BrakeControllerNode(g.create_node("aeromovel_brake_controller", parameters={key: value}))
    assert getattr(e.value, "key", None) == key


@pytest.mark.parametrize("topic,bad", [
    (T.TRAJECTORY_REFERENCE, [1.0, 2.0, 3.0, 655.0, math.inf]),
    (T.TRAJECTORY_REFERENCE, [0.0, 0.0, 0.0, 655.0, 4.0]),        # segment 0..3 (int(4.0) = 4)
    (T.TRAJECTORY_REFERENCE, [0.0, 0.0, 0.0, 655.0, -1.0]),
    (T.TRAJECTORY_REFERENCE, [0.0, 0.0, 0.0, 655.0, 2.0, 0.0]),   # six values
    (T.TRAJECTORY_REFERENCE, []),
    (T.MEASURED_WHEEL_SPEEDS, [1.0]),
    (T.MEASURED_WHEEL_SPEEDS, [math.nan, 1.0]),
    (T.MEASURED_WHEEL_SPEEDS, [1.0, -math.inf]),
    (T.MEASURED_WHEEL_SPEEDS, [1.0, 2.0, 3.0]),
])
def test_a_malformed_reference_or_wheel_speed_message_is_ignored_with_one_warning(topic, bad):
    """The last good value stays (the plant's sensors keep publishing the wheel speeds: only the
    reference is checked against the good one), a warning names the topic, and nothing is NaN."""
    good = [1.0, 2.0, 0.5, 655.0, 3.9]       # int(3.9) = 3: accepted
    script = [(0.05, T.TRAJECTORY_REFERENCE, Float64MultiArray, good), (0.1, topic, Float64MultiArray, bad)]
    g, brake, seen = _graph(script)
    g.run(int(0.1e9))
    warns = [r for r in g.logs if r[1] == "WARN" and r[2] == "aeromovel_brake_controller"]
    assert len(warns) == 1 and topic in warns[0][3] and "ignored" in warns[0][3]
    m = brake.measurements()
    assert m.reference == good
    assert m.wheel_speeds_radps is not None and all(math.isfinite(w) for w in m.wheel_speeds_radps)


def test_a_live_set_refused_by_a_cross_field_check_names_the_key_being_set_and_the_bound():
    """brake_control.decel_mps2 set to 1.5 on the running node, above decel_max_mps2 = 1.0: the
    model's cross-field check (BrakeControlParams._check) refuses it; the one line names the key
    being set with its value and the other key's value as the bound (not the key the user did
    not touch); the controller keeps its deceleration."""
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    node = g.create_node("aeromovel_brake_controller")
    brake = bn.BrakeControllerNode(node)
    r = node.set_parameters([Parameter("brake_control.decel_mps2", value=1.5)])[0]
    assert not r.successful
    assert r.reason == ("(set on the running node): node 'aeromovel_brake_controller': key "
                        "'brake_control.decel_mps2' = 1.5: accepted <= "
                        "brake_control.decel_max_mps2 = 1 m/s^2")
    assert node.get_parameter("brake_control.decel_mps2").value == 0.7
    assert brake.ctrl.p.decel_mps2 == 0.7
