"""The Aeromovel nodes on the local backend: topics and rates, bad commands, integration failure,
parameter errors, the sequencer publishing on change, and `pneumatic-twins run aeromovel --json`."""
import json
import math
import os
from collections import defaultdict

import numpy as np
import pytest

from cli_helpers import run_cli
from twin_runtime.graph import build_local
from twin_runtime.msg import Float64, String
from twin_runtime.params import ParameterError

from aeromovel_twin.model.sensors import SensorParams
from aeromovel_twin.model.state import S
from aeromovel_twin.nodes import plant as plant_node
from aeromovel_twin.nodes import sensors as sensors_node
from aeromovel_twin.nodes import trip_sequencer as seq_node
from aeromovel_twin import topics as T

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GRAPH = os.path.join(ROOT, "config", "aeromovel.graph.yaml")


def _build(sets=(), **kw):
    b = build_local(GRAPH, sets=list(sets), log_stream=open(os.devnull, "w"), **kw)
    times = defaultdict(list)
    values = defaultdict(list)

    def listen(topic, msg, t_ns):
        times[topic].append(t_ns)
        values[topic].append(getattr(msg, "data", None))
    b.graph.add_listener(listen)
    return b, times, values


def test_short_run_publishes_every_topic_at_its_rate():
    b, times, values = _build()
    b.run(5.0)
    tick_ns = 50_000_000
    # the wheel speeds every tick (the ABS loop's signal, issue 7); the status every aux period
    for topics, period_ns in ((list(plant_node.MAIN_TOPICS.values())
                               + ["/clock", plant_node.WHEELS_TOPIC], tick_ns),
                              (list(plant_node.AUX_TOPICS.values()) + [plant_node.STATUS_TOPIC],
                               4 * tick_ns)):
        for topic in topics:
            ts = times[topic]
            assert len(ts) == 5_000_000_000 // period_ns, topic     # 5 s / 0.05 s or / 0.2 s
            assert ts[0] == period_ns and all(b - a == period_ns for a, b in zip(ts, ts[1:])), topic
    sample_ns = int(round(SensorParams().sample_period_s * 1e9))
    for topic in sensors_node.MEASURED_TOPICS.values():
        ts = times[topic]
        assert len(ts) == 5_000_000_000 // sample_ns, topic          # 5 s / sample period
        assert all(b - a == sample_ns for a, b in zip(ts, ts[1:])), topic
    for topic, _ in seq_node.COMMAND_TOPICS.values():
        assert 1 <= len(times[topic]) <= 5 / 0.05, topic             # on change (+ republish)
    assert values[seq_node.PHASE_TOPIC][0] in ("waiting", "gf_pull")
    assert len(values["/aeromovel/wheels/angular_speed"][0]) >= 1
    assert set(values[plant_node.STATUS_TOPIC]) == {"ok"}       # the sequencer feeds the watchdog
    for topic in plant_node.OUTPUT_TOPICS.values():
        assert all(math.isfinite(v) for v in values[topic]), topic
    # the pressures are absolute (near 1 atm) and the vehicle has started to move towards Fazenda
    assert 8e4 < values["/aeromovel/chamber1/pressure"][-1] < 1.2e5
    assert values["/aeromovel/vehicle/position"][-1] >= values["/aeromovel/vehicle/position"][0]
    # the measured position follows the true one within the encoder resolution plus the lag
    x_true = dict(zip(times["/aeromovel/vehicle/position"], values["/aeromovel/vehicle/position"]))
    for t, xm in zip(times["/aeromovel/measured/position"], values["/aeromovel/measured/position"]):
        assert abs(xm - x_true[t]) <= 0.016 + 1e-9


class _Injector:
    """Test-only node: publishes the given commands at given times."""

    def __init__(self, node, script):
        self.pubs = {}
        self.script = sorted(script, key=lambda s: s[0])
        self.node = node
        for _, topic, cls, _ in self.script:
            if topic not in self.pubs:
                self.pubs[topic] = (node.create_publisher(cls, topic, 10), cls)
        self.k = 0
        node.create_timer(0.05, self._tick)
        self.clock = node.get_clock()

    def _tick(self):
        t = self.clock.now().nanoseconds * 1e-9
        while self.k < len(self.script) and self.script[self.k][0] <= t + 1e-9:
            _, topic, cls, value = self.script[self.k]
            self.pubs[topic][0].publish(cls(data=value))
            self.k += 1


def _plant_only(script, command_timeout_s=0.0):
    """The plant and an injector; the watchdog off unless asked (the injector sends once)."""
    from twin_runtime.backends.local import LocalGraph
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    plant = plant_node.AeromovelPlantNode(g.create_node(
        "aeromovel_plant", parameters={"command_timeout_s": command_timeout_s}))
    _Injector(g.create_node("injector"), script)
    seen = defaultdict(list)
    g.add_listener(lambda topic, msg, t: seen[topic].append(getattr(msg, "data", None)))
    return g, plant, seen


def test_bad_commands_are_clamped_or_rejected_with_a_warning_and_the_plant_stays_finite():
    vp1 = "/aeromovel/valves/vp1/command"
    script = [(0.05, vp1, Float64, 1.0), (0.05, "/aeromovel/valves/va1/command", Float64, 1.0),
              (0.05, "/aeromovel/ppu/mode", String, "pull"),
              (0.05, "/aeromovel/blower/speed_command", Float64, 126.0),
              (0.5, vp1, Float64, float("nan")),
              (0.6, "/aeromovel/ppu/mode", String, "sideways"),
              (0.7, "/aeromovel/valves/va1/command", Float64, -5.0),
              (0.8, "/aeromovel/blower/speed_command", Float64, float("inf")),
              (0.9, "/aeromovel/brake/pressure_command", Float64, -1e7)]
    g, plant, seen = _plant_only(script)
    g.run(int(0.65e9))
    assert plant.u.vp1 == 1.0                  # NaN rejected: previous value kept
    assert plant.u.ppu_mode == "pull"          # unknown mode rejected
    g.run(int(2e9))
    assert plant.u.va1 == 0.0                  # -5 clamped to the range 0..1
    assert plant.u.blower_speed_radps == 126.0
    assert plant.u.brake_pressure_pa == 0.0
    warnings = [r for r in g.logs if r[1] == "WARN" and r[2] == "aeromovel_plant"]
    text = "\n".join(r[3] for r in warnings)
    for needle in (vp1, "sideways", "/aeromovel/valves/va1/command", "inf",
                   "/aeromovel/brake/pressure_command"):
        assert needle in text
    assert len(warnings) == 5
    for topic in plant_node.OUTPUT_TOPICS.values():
        n = 40 if topic in plant_node.MAIN_TOPICS.values() else 10
        assert len(seen[topic]) == n and all(math.isfinite(v) for v in seen[topic]), topic


def test_an_integration_failure_is_logged_and_the_last_good_state_held():
    g, plant, seen = _plant_only([(0.05, "/aeromovel/blower/speed_command", Float64, 126.0),
                                  (0.05, "/aeromovel/valves/vp1/command", Float64, 1.0),
                                  (0.05, "/aeromovel/ppu/mode", String, "pull")])
    g.run(int(0.5e9))
    broken = plant.sim
    calls = {"n": 0}

    def failing(t, u):
        calls["n"] += 1
        raise FloatingPointError("overflow in the test")
    broken.advance = failing
    g.run(int(0.55e9))
    errors = [r for r in g.logs if r[1] == "ERROR"]
    assert calls["n"] == 1 and len(errors) == 1 and "holding the last good state" in errors[0][3]
    for topic in plant_node.MAIN_TOPICS.values():
        v = seen[topic]
        assert v[-1] == v[-2] and all(math.isfinite(a) for a in v), topic   # held over the tick
    assert plant.sim is not broken                       # a fresh simulator from the held state
    g.run(int(1.0e9))
    assert len([r for r in g.logs if r[1] == "ERROR"]) == 1
    assert abs(plant.sim.t - 1.0) < 1e-9
    p = seen["/aeromovel/chamber2/pressure"]
    assert p[-1] != p[-2] and all(math.isfinite(a) for a in p)        # and it goes on


def test_sequencer_publishes_commands_only_on_change():
    b, times, values = _build(sets=["aeromovel_trip_sequencer.republish_period_s=0.0"])
    b.run(5.0)
    for key, (topic, _) in seq_node.COMMAND_TOPICS.items():
        v = values[topic]
        assert all(a != c for a, c in zip(v, v[1:])), (topic, v[:5])   # never the same value twice
        if key in ("vp2", "blower_speed_radps"):
            assert len(v) == 1, topic                                   # constant: once at start
    ph = values[seq_node.PHASE_TOPIC]
    assert all(a != c for a, c in zip(ph, ph[1:]))
    # the sequencer is driven by the measured position: nothing before the first sample
    assert min(times[seq_node.PHASE_TOPIC]) >= min(times["/aeromovel/measured/position"])


@pytest.mark.parametrize("setting,key", [
    ("aeromovel_plant.tick_s=-0.05", "tick_s"),
    ("aeromovel_plant.aux_publish_period_s=0.07", "aux_publish_period_s"),
    ("aeromovel_plant.vehicle.mass_kg=-5.0", "vehicle.mass_kg"),
    ("aeromovel_sensors.pulse_resolution_m=0.0", "pulse_resolution_m"),
    ("aeromovel_trip_sequencer.tick_s=0.0", "tick_s"),
])
def test_bad_parameters_stop_the_build_with_node_and_key(setting, key):
    with pytest.raises(ParameterError) as e:
        _build(sets=[setting])
    line = e.value.line()
    assert line.startswith("error: ") and f"key '{key}'" in line and "accepted" in line
    assert setting.split(".")[0] in line


def test_run_aeromovel_json_gives_events_and_legs(tmp_path):
    # the CLI in this process (the README's line runs it as an executable)
    r = run_cli("run", "aeromovel", "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    names = [e["name"] for e in res["events"]]
    for required in ("ramp", "ppu_crossing", "ppu_inversion", "vp1_closed", "stopped"):
        assert required in names, names
    for e in res["events"]:
        assert set(e) == {"name", "t_s", "x_m"}
    assert res["legs"], res
    leg = res["legs"][0]
    assert set(leg) == {"from", "to", "target_m", "departure_s", "arrival_s", "trip_time_s",
                        "stop_position_m", "stop_error_m", "reached", "max_speed_mps",
                        "max_abs_acceleration_mps2", "max_abs_jerk_mps3", "speed_tracking_rms_mps",
                        "speed_tracking_max_mps", "blower_energy_kwh", "abs_active_s",
                        "max_wheel_slip", "buffer_impact_mps"}
    assert leg["from"] == "Gasometro" and leg["to"] == "Fazenda"
    assert leg["max_speed_mps"] > 1.0 and leg["blower_energy_kwh"] > 0.0
    # the events come in the order of the procedure on the way out
    t = {n: min(e["t_s"] for e in res["events"] if e["name"] == n) for n in set(names)}
    assert t["ramp"] < t["ppu_crossing"] < t["vp1_closed"] < t["stopped"]
    assert t["ppu_inversion"] < t["vp1_closed"]
    # the graph's duration_s covers the round trip: two legs, each stopped near its station
    assert [(l["from"], l["to"]) for l in res["legs"]] == [("Gasometro", "Fazenda"),
                                                           ("Fazenda", "Gasometro")]
    assert abs(res["legs"][0]["stop_position_m"] - 655.0) < 5.0
    assert abs(res["legs"][1]["stop_position_m"] - 0.0) < 5.0
    assert res["legs"][1]["arrival_s"] < res["sim_time_s"]


# ------------------------------------------------------------------ one line geometry (the /** section)

def _moved_line_file(tmp_path, ppu_m):
    p = tmp_path / "moved_ppu.yaml"
    p.write_text(f"/**:\n  ros__parameters:\n    line:\n      ppu_m: {ppu_m!r}\n")
    return str(p)


def test_a_moved_ppu_in_a_params_file_moves_it_for_plant_sequencer_and_summary(tmp_path):
    """A user's line file (`/**` line.ppu_m = 400 m instead of 490.75 m): the three agree."""
    ppu = 400.0
    b = build_local(GRAPH, params_files=[_moved_line_file(tmp_path, ppu)],
                    log_stream=open(os.devnull, "w"))
    plant = b.instances["aeromovel_plant"]
    seq = b.instances["aeromovel_trip_sequencer"]
    assert plant.params.line.ppu_m == ppu and seq.sequencer.p.ppu_m == ppu
    assert b.summary.line.ppu_m == ppu
    assert plant.params.line == seq.line == b.summary.line      # every other line key too
    acc = []
    b.graph.add_listener(lambda topic, msg, t_ns: acc.append((t_ns * 1e-9, msg.data)),
                         topics=["/aeromovel/vehicle/acceleration"])
    b.run(45.0)
    ev = {e["name"]: e for e in reversed(b.summary_result()["events"])}   # first of each name
    # the summary sees the crossing at the new PPU (one tick at ~15 m/s is 0.75 m) ...
    assert abs(ev["ppu_crossing"]["x_m"] - ppu) < 2.0
    assert ev["ppu_crossing"]["t_s"] < 46.8 - 5.0                    # well before the default's
    # ... the sequencer inverts inversion_after_ppu_m past it, on the measured position ...
    assert abs(ev["ppu_inversion"]["x_m"] - (ppu + seq.sequencer.p.inversion_after_ppu_m)) < 2.0
    assert [ph for _, ph in seq.sequencer.transitions][:2] == ["gf_pull", "gf_push"]
    # ... and the plant's junction is there: once the vehicle has passed it, the PPU in pull
    # exhausts the chamber behind the vehicle and the deceleration grows at once
    tc = ev["ppu_crossing"]["t_s"]
    a_before = [a for t, a in acc if tc - 1.5 <= t <= tc - 0.5]
    a_after = [a for t, a in acc if tc + 1.5 <= t <= tc + 2.5]
    assert max(a_after) < min(a_before) - 0.3, (a_before, a_after)
    assert ev["ramp"]["t_s"] == pytest.approx(23.6, abs=0.1)          # the rest of the line as before


def test_set_for_every_node_reaches_the_summary_and_a_node_set_only_that_node():
    b = _build(sets=["/**.line.ppu_m=420.0"])[0]
    assert (b.instances["aeromovel_plant"].params.line.ppu_m,
            b.instances["aeromovel_trip_sequencer"].sequencer.p.ppu_m, b.summary.line.ppu_m) \
        == (420.0, 420.0, 420.0)
    # --set NODE.line...: that node only (documented: use a /** section or --set '/**.line...')
    b = _build(sets=["aeromovel_plant.line.ppu_m=420.0"])[0]
    assert b.instances["aeromovel_plant"].params.line.ppu_m == 420.0
    assert b.instances["aeromovel_trip_sequencer"].sequencer.p.ppu_m == 490.75
    assert b.summary.line.ppu_m == 490.75


def test_the_sequencer_has_no_line_positions_of_its_own_and_bad_line_values_are_one_line(tmp_path):
    with pytest.raises(ParameterError) as e:       # the old duplicate key is gone
        _build(sets=["aeromovel_trip_sequencer.ppu_m=400.0"])
    assert "unknown key" in e.value.line() and "did you mean 'line.ppu_m'" in e.value.line()
    p = tmp_path / "bad_line.yaml"
    p.write_text("/**:\n  ros__parameters:\n    line:\n      ppu_m: 700.0\n")
    with pytest.raises(ParameterError) as e:       # outside the stations: the first node says so
        _build(params_files=[str(p)])
    line = e.value.line()
    assert line.startswith(f"error: {p}: node 'aeromovel_plant': key 'line.ppu_m' = 700.0: accepted")
    assert "between the stations" in line and "\n" not in line


def test_ros2_launch_gives_every_node_the_file_and_no_node_rejects_the_shared_line():
    """launch_plan passes config/porto_alegre.yaml to every node; rcl applies its `/**` section
    to each. What spin_node checks then: the node's overrides (attributed to the file) against
    what it declared. Every node gets the line (the sensors for their balise reader's positions)."""
    from twin_runtime.backends import rclpy_backend as rb
    from twin_runtime.graph import load_graph, resolve_executable
    from twin_runtime.launch_support import launch_plan
    from twin_runtime.backends.local import LocalGraph
    from twin_runtime.params import check_unknown_keys

    spec = load_graph(GRAPH)
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    for entry, node in zip(launch_plan(spec), spec.nodes):
        files = [p for p in entry["parameters"] if isinstance(p, str)]
        assert [os.path.basename(f) for f in files] == ["porto_alegre.yaml"], entry["name"]
        argv = ["prog", "--ros-args"] + [a for f in files for a in ("--params-file", f)]
        sources = rb.attribution(argv, entry["name"])
        assert sources["line.ppu_m"][1].wildcard_only
        handle = g.create_node(entry["name"], parameters=sources)
        resolve_executable(node.executable)(handle)
        check_unknown_keys(entry["name"], sources, handle.declared_parameter_names())
        assert handle.has_parameter("line.ppu_m") and handle.has_parameter("line.balise_positions_m")


class _Streamer:
    """Test-only controller: publishes the given commands every tick while t is in [t_on, t_off]
    (or t >= t_back), and True on the re-arm topic at t_rearm."""

    def __init__(self, node, commands, t_off, t_back=None, t_rearm=None):
        self.pubs = {topic: (node.create_publisher(cls, topic, 10), cls, v)
                     for topic, (cls, v) in commands.items()}
        from twin_runtime.msg import Bool
        self.rearm = node.create_publisher(Bool, plant_node.REARM_TOPIC, 10)
        self.Bool = Bool
        self.t_off, self.t_back, self.t_rearm = t_off, t_back, t_rearm
        self.clock = node.get_clock()
        node.create_timer(0.05, self._tick)

    def _tick(self):
        t = self.clock.now().nanoseconds * 1e-9
        if t <= self.t_off + 1e-9 or (self.t_back is not None and t >= self.t_back - 1e-9):
            for pub, cls, v in self.pubs.values():
                pub.publish(cls(data=v))
        if self.t_rearm is not None and abs(t - self.t_rearm) < 1e-9:
            self.rearm.publish(self.Bool(data=True))


def test_watchdog_latches_the_safe_state_and_only_a_rearm_clears_it():
    from twin_runtime.backends.local import LocalGraph
    g = LocalGraph(log_stream=open(os.devnull, "w"))
    plant = plant_node.AeromovelPlantNode(g.create_node("aeromovel_plant"))   # default 0.5 s
    cmds = {"/aeromovel/valves/vp1/command": (Float64, 1.0),
            "/aeromovel/valves/va1/command": (Float64, 1.0),
            "/aeromovel/valves/va2/command": (Float64, 0.0),
            "/aeromovel/ppu/mode": (String, "pull"),
            "/aeromovel/blower/speed_command": (Float64, 126.0),
            "/aeromovel/brake/pressure_command": (Float64, 0.0)}
    _Streamer(g.create_node("controller"), cmds, t_off=8.0, t_back=16.0, t_rearm=17.0)
    status = []
    g.add_listener(lambda topic, msg, t: status.append((t, msg.data)),
                   topics=[plant_node.STATUS_TOPIC])
    g.run(int(8.0e9))
    assert plant.u.vp1 == 1.0 and plant._x[S.V] > 2.0 and plant.safe is None
    assert {s for _, s in status} == {"ok"}
    g.run(int(8.55e9))
    faults = [(t, s) for t, s in status if s != "ok"]
    t_fault = faults[0][0] * 1e-9
    assert faults[0][1] == "fault: command timeout /aeromovel/valves/vp1/command (0.50 s)"
    assert 8.5 < t_fault <= 8.5 + 0.05 + 1e-9                  # within one tick of the timeout
    u = plant.u
    assert (u.vp1, u.va1, u.va2, u.brake_pressure_pa) == (0.0, 0.0, 1.0, 9.4e6)   # moving to +x
    assert (u.ppu_mode, u.blower_speed_radps) == ("pull", 126.0)
    g.run(int(15.0e9))
    assert abs(plant._x[S.V]) < 0.5 and (plant.u.va1, plant.u.va2) == (1.0, 1.0)   # stopped: vented
    g.run(int(16.9e9))                                         # the controller is back at 16 s
    assert plant.u.vp1 == 0.0 and plant.u_cmd.vp1 == 1.0       # ... but does not resume silently
    assert status[-1][1].startswith("fault")
    g.run(int(17.2e9))                                         # re-armed at 17 s
    assert plant.safe is None and plant.u.vp1 == 1.0 and status[-1][1] == "ok"
    logs = [r for r in g.logs if r[2] == "aeromovel_plant"]
    assert len([r for r in logs if r[1] == "ERROR" and "safe state" in r[3]]) == 1   # logged once
    assert len([r for r in logs if r[1] == "WARN" and "ignored" in r[3]]) == 1       # throttled


def test_bad_watchdog_parameters_give_one_line_errors():
    for setting, key in (("aeromovel_plant.command_timeout_s=-0.5", "command_timeout_s"),
                         ("aeromovel_plant.safe_brake_pressure_pa=-1.0", "safe_brake_pressure_pa")):
        with pytest.raises(ParameterError) as e:
            _build(sets=[setting])
        line = e.value.line()
        assert "\n" not in line and key in line and "aeromovel_plant" in line, line


@pytest.mark.parametrize("setting,part", [
    ("aeromovel_plant.actuators.vp_stroke_time_s=0.0", "'actuators.vp_stroke_time_s' = 0.0: accepted > 0.05 s"),
    ("aeromovel_plant.actuators.blower_torque_max_nm=900.0", "largest load torque at omega_max"),
    ("/**.line.seal_friction_factor=[1.0,2.0]", "one factor per knot of seal_positions_m (1)"),
])
def test_implausible_actuator_and_seal_settings_stop_the_graph_with_one_line(setting, part):
    """Refused at start-up, naming the node, the key and the reason (no traceback)."""
    with pytest.raises(ParameterError) as e:
        _build(sets=[setting])
    line = e.value.line()
    assert part in line and "aeromovel_plant" in line and "\n" not in line


def test_the_plant_publishes_its_actuators_and_the_sensors_the_ppu_pressure():
    """The actuators' physical values (positions, blower speed, brake cylinders) on their topics;
    /aeromovel/measured/ppu_pressure from the PPU transmitter (noise and lag about the truth)."""
    b = _build()[0]
    got = {}
    topics = [*T.VALVE_POSITIONS.values(), T.BLOWER_SPEED, T.BRAKE_PRESSURE,
              T.PPU_VALVE_POSITIONS, T.MEASURED_PPU_PRESSURE, T.PPU_DISTRIBUTION]
    b.graph.add_listener(lambda topic, msg, t_ns: got.setdefault(topic, []).append(
        (t_ns * 1e-9, msg.data)), topics=topics)
    b.run(8.0)
    vp1 = dict(got[T.VALVE_POSITIONS["vp1_position"]])
    # Vp1 opens from 0 at t = 0 over its 3 s stroke: half open near 1.5 s, open by 3.5 s
    assert 0.3 < vp1[min(vp1, key=lambda t: abs(t - 1.6))] < 0.7 and vp1[max(vp1)] == 1.0
    assert abs(got[T.BLOWER_SPEED][-1][1] - 126.0) < 0.5
    assert got[T.BRAKE_PRESSURE][-1][1] < 1.0
    assert list(got[T.PPU_VALVE_POSITIONS][-1][1]) == [0.0, 1.0, 1.0, 0.0]   # pull
    true = dict(got[T.PPU_DISTRIBUTION])
    meas = got[T.MEASURED_PPU_PRESSURE]
    assert len(meas) > 150                                   # every 0.05 s sample
    err = [m - true[t] for t, m in meas if t in true and t > 2.0]
    assert 5.0 < np.std(err) < 500.0 and abs(np.mean(err)) < 300.0
