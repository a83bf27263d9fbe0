"""Tests written for the survivors of the sampled mutation run (benchmarks/mutation.py, docs/testing.md):
each asserts a behaviour no test held, named for what it proves. Mutants found equivalent are listed
in docs/testing.md with the reason instead."""
import math

import numpy as np
import pytest

from twin_runtime import msg
from twin_runtime.bag import reader as bag
from twin_runtime.bag.recorder import Recorder


# --- twin_runtime core ---------------------------------------------------------------------------

def test_known_graphs_are_the_shipped_graph_files_sorted():
    from twin_runtime.graph import known_graphs
    names = known_graphs()
    assert names == sorted(names)
    assert {"aeromovel", "aeromovel_closed_loop", "antistall"} <= set(names)


def test_read_series_of_an_empty_bag_names_no_topic(tmp_path):
    rec = Recorder(tmp_path / "empty")
    rec.close()
    with pytest.raises(bag.BagError, match=r"no messages on topic '/x'.*; topics: none$"):
        bag.read_series(tmp_path / "empty", "/x")


def _bag(path, n=50):
    rec = Recorder(path, chunk_size=512)
    rec.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(n):
        rec.write("/x", msg.Float64(data=float(i)), i * 1_000_000)
    rec.close()
    return path


def test_format_info_notes_an_interrupted_recording_only(tmp_path):
    p = _bag(tmp_path / "b")
    complete = bag.format_info(bag.info(p))
    assert "recording interrupted" not in complete
    (mcap,) = list(p.glob("*.mcap"))
    raw = mcap.read_bytes()
    mcap.write_bytes(raw[: len(raw) // 2])          # cut short: no summary, no footer
    (p / "metadata.yaml").unlink()
    inf = bag.info(p)
    assert inf["complete"] is False
    text = bag.format_info(inf)
    assert "recording interrupted" in text and "last complete chunk" in text


# --- aeromovel model / control / analysis --------------------------------------------------------

def test_params_replace_of_an_unknown_key_names_key_value_and_accepted():
    from aeromovel_twin.model.params import AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams().replace(**{"vehicle.no_such_key": 5.0})
    assert (e.value.key, e.value.value, e.value.accepted) == ("vehicle.no_such_key", 5.0,
                                                             "a known parameter")


def test_abs_set_params_reaches_the_controller_and_every_truck():
    from aeromovel_twin.control.abs import AbsController, AbsParams
    ctl = AbsController()
    new = AbsParams(target_slip=0.025)
    ctl.set_params(new)
    assert ctl.p is new and all(t.p is new for t in ctl.trucks)


def test_blower_speed_inverts_eq_18_also_below_one_rad_per_s():
    """The bisection spans 0 .. omega_max: a small flow needs a speed well below 1 rad/s."""
    from aeromovel_twin.control.propulsion import CascadeController
    from aeromovel_twin.model.blower import blower_flow
    c = CascadeController()
    bl = c.plant.blower
    for m_des in (0.05, 1.0, 10.0):
        w = c._blower_speed(m_des, 0.0, c.patm, True)
        va = c.plant.valves
        rise = (m_des / va.vp_k_qm) ** 2 + 2.0 * (m_des / va.ppu_k_qm) ** 2
        rho = (c.patm + rise) / c.RT
        m = blower_flow(rise, rho, w, bl.mass_flow_max_kgps, bl.pressure_max_pa, bl.omega_max_radps,
                        bl.reference_density_kgpm3)
        assert m == pytest.approx(m_des, rel=1e-6)
    assert c._blower_speed(0.05, 0.0, c.patm, True) < 1.0


def test_replay_timeline_holds_the_defaults_before_the_first_command():
    from aeromovel_twin.analysis.trip import replay_timeline
    from aeromovel_twin.model.params import AeromovelParams
    p = AeromovelParams()
    cmds = [(1.0, {"vp1": 1.0, "ppu_mode": "pull", "blower_speed_radps": 126.0})]
    t, x = replay_timeline(p, cmds, 3.0)
    t0, x0 = replay_timeline(p, [(0.0, {})] + cmds, 3.0)
    assert t[0] == 0.0 and np.array_equal(t, t0) and np.array_equal(x, x0)
    i1 = int(round(1.0 / 0.05))
    assert np.all(x[: i1 + 1, 4:10] == p.gas.atmospheric_pressure_pa)   # nothing before t = 1 s
    assert x[-1, 9] != p.gas.atmospheric_pressure_pa                   # the PPU works after


def test_abs_stop_record_is_sampled_every_tick_and_consistent():
    from aeromovel_twin.analysis.brake_stop import simulate_abs_stop
    r = simulate_abs_stop(noise=False)
    t, x, v = r["t"], r["x"], r["v"]
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.05)
    assert len(t) == len(x) == len(v) == len(r["w"]) == len(r["pbr"])
    x_int = x[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    assert np.abs(x_int - x).max() < 0.05
    assert r["stopping_distance_m"] == pytest.approx(x[-1] - x[0], abs=0.05)
    assert r["stop_time_s"] <= t[-1] + 1e-9


@pytest.fixture(scope="module")
def closed_loop():
    from aeromovel_twin.analysis.closed_loop import simulate_closed_loop
    return simulate_closed_loop()


def test_pure_closed_loop_round_trip_is_a_consistent_record(closed_loop):
    """simulate_closed_loop (no test ran it): the tick grid, the kinematics of its true outputs, the
    closed-loop phases in order to ``done``, a reference row per tick and two legs there and back."""
    from aeromovel_twin.control.trip_sequencer import CLOSED_LOOP_PHASES
    r = closed_loop
    t, o = r["t"], r["outputs"]
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.05)
    x, v = o["position_m"], o["speed_mps"]
    x_int = x[0] + np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
    assert np.abs(x_int - x).max() < 0.05
    assert r["reference"].shape == (len(t), 5)
    seen = [ph for _, ph in r["phases"]]
    assert seen == [ph for ph in CLOSED_LOOP_PHASES if ph in seen] and seen[-1] == "done"
    legs = r["legs"]
    assert [(leg["from"], leg["to"]) for leg in legs] == [("Gasometro", "Fazenda"), ("Fazenda", "Gasometro")]
    assert x.max() > 500.0 and abs(v).max() > 8.0
    # the air brake stand-in brakes with the discs too, below walking speed near the station
    assert o["brake_pressure_pa"].max() > 0.0


# --- anti-stall ----------------------------------------------------------------------------------

def test_nonlinear_step_default_time_grid_is_the_linear_models_horizon():
    from antistall_twin.analysis.quality import horizon, nonlinear_step
    from antistall_twin.model import AntistallParams, linearize
    p = AntistallParams()
    T, y = nonlinear_step(p, n=200)
    T_ref = np.linspace(0.0, horizon(np.linalg.eigvals(linearize(p).A)), 200)
    assert np.array_equal(T, T_ref)
    T2, y2 = nonlinear_step(p, T=T_ref)
    assert np.array_equal(y, y2) and y[0] == 0.0 and np.all(np.isfinite(y))


def test_cascade_outer_loop_pushes_towards_the_reference_position():
    """a_fb = k_v (v_ref - v) + k_x (x_ref - x) + k_i int: a vehicle behind its reference (x < x_ref)
    at the reference speed gets a larger forward force than one on it; ahead, a smaller one; the
    difference is m_eff k_x dx (before saturation)."""
    from aeromovel_twin.control.propulsion import CascadeController
    forces = {}
    for dx in (-0.5, 0.0, 0.5):
        c = CascadeController()
        out = c.desired_force(0.0, (100.0, 5.0, 0.0), 100.0 + dx, 5.0)
        forces[dx] = out[0] if isinstance(out, tuple) else out
    assert forces[-0.5] > forces[0.0] > forces[0.5]
    c = CascadeController()
    assert c.p.k_x_1ps2 > 0.0


@pytest.mark.parametrize("key", ["x0_m", "target_m", "t0_s"])
def test_rest_to_rest_plan_rejects_a_non_finite_argument_by_its_name(key):
    from aeromovel_twin.control.profile import plan_rest_to_rest
    from aeromovel_twin.model.params import ParameterError
    args = {"t0_s": 0.0, "x0_m": 0.0, "target_m": 655.0, key: math.nan}
    with pytest.raises(ParameterError) as e:
        plan_rest_to_rest(**args)
    assert e.value.key == key and e.value.accepted == "a finite number"


def test_sanitize_inputs_keeps_the_previous_value_of_a_non_number_and_a_non_finite_input():
    from aeromovel_twin.model.params import AeromovelParams
    from aeromovel_twin.model.plant import Inputs, sanitize_inputs
    prev = Inputs(vp1=0.4, blower_speed_radps=100.0)
    u, w = sanitize_inputs({"vp1": "open", "blower_speed_radps": math.inf}, AeromovelParams(), prev)
    assert u.vp1 == 0.4 and u.blower_speed_radps == 100.0
    assert any("vp1 = 'open' is not a number: kept 0.4" in s for s in w)
    assert any("blower_speed_radps = inf is not finite: kept 100.0" in s for s in w)


def test_from_dict_unknown_section_lists_the_known_ones():
    from aeromovel_twin.model.params import SUBSYSTEMS, AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams.from_dict({"no_such_section": {"a": 1.0}})
    assert e.value.accepted == "a known section: " + ", ".join(SUBSYSTEMS)


def test_wrong_argument_types_name_the_argument():
    from aeromovel_twin.control.profile import plan_rest_to_rest
    from aeromovel_twin.control.trip_sequencer import TripSequencerParams
    from aeromovel_twin.model.params import ParameterError
    with pytest.raises(ParameterError) as e:
        plan_rest_to_rest(0.0, 0.0, 10.0, limits="fast")
    assert (e.value.key, e.value.value, e.value.accepted) == ("profile", "fast", "a ProfileLimits")
    with pytest.raises(ParameterError) as e:
        TripSequencerParams.from_line({"ppu_m": 490.75})
    assert e.value.key == "line" and e.value.accepted == "a LineParams"
    # the pure-Python class (under a sourced ROS 2, msg.MultiArrayLayout is rosidl's own class,
    # which checks its fields in its own way)
    pure_layout = {c.__name__: c for c in msg.PURE_MESSAGE_TYPES}["MultiArrayLayout"]
    with pytest.raises(TypeError, match=r"MultiArrayLayout\.data_offset must be a uint32 int, not int \(-1\)"):
        pure_layout(data_offset=-1)



def test_antistall_text_report_step_table_has_its_columns_and_the_fig5_figures():
    """The text report (`antistall analyze` without --json) is read by people: its step table
    names each column with its unit, and the printed-sign rows show fig. 5's targets."""
    from antistall_twin.analysis.report import analyze, format_text
    from antistall_twin.model import AntistallParams
    text = format_text(analyze(AntistallParams(), nonlinear=False))
    lines = text.splitlines()
    (i,) = [k for k, ln in enumerate(lines) if ln.strip().startswith("xi [N s/m]")]
    assert lines[i].split() == ["xi", "[N", "s/m]", "model", "overshoot", "%", "rise", "s",
                                "settle", "s", "aperiodic"]
    rows = {tuple(ln.split()[:-4]): ln.split()[-4:] for ln in lines[i + 1:i + 7]}
    assert rows[("2.632e+04", "H_p", "printed", "sign")][0] == "10.00"     # overshoot %
    assert rows[("2.632e+04", "H_p", "printed", "sign")][2] == "1.200"     # 2 % settling [s]
    assert rows[("9.823e+04", "H_p", "printed", "sign")][2:] == ["2.501", "True"]


def test_odd_wheel_count_error_carries_the_value():
    from aeromovel_twin.model.params import AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams().replace(**{"vehicle.n_wheels": 7})
    assert (e.value.key, e.value.value) == ("vehicle.n_wheels", 7)
    assert "even integer" in e.value.accepted


def test_air_brake_stand_in_holds_the_brake_below_walking_speed_at_the_end_of_the_profile():
    """AirBrakeStandIn: the reference at rest (|v_ref| < 0.05 m/s) and the vehicle below 0.3 m/s:
    the discs hold ``hold_pressure_pa``; rolling faster, at least half the disc maximum."""
    from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeController
    b = AirBrakeStandIn(CascadeController())
    pa = 101325.0
    slow = b.step(10.0, "gf_braking", (655.0, 0.0, 0.0), 2.0, 654.9, 0.1, pa, pa)
    assert slow["brake_pressure_pa"] == b.hold and slow["vp1"] == 0.0
    b = AirBrakeStandIn(CascadeController())
    fast = b.step(10.0, "gf_braking", (655.0, 0.0, 0.0), 2.0, 650.0, 2.0, pa, pa)
    assert fast["brake_pressure_pa"] >= 0.5 * b.disc_max


def test_pure_closed_loop_uses_the_sensor_parameters_it_is_given():
    """simulate_closed_loop(sensors=...) reaches the encoder the controllers read: a ten times
    coarser encoder changes the run, the default parameters passed explicitly do not."""
    from aeromovel_twin.analysis.closed_loop import simulate_closed_loop
    from aeromovel_twin.model.sensors import SensorParams
    base = simulate_closed_loop(max_duration_s=20.0)
    same = simulate_closed_loop(max_duration_s=20.0, sensors=SensorParams())
    coarse = simulate_closed_loop(max_duration_s=20.0, sensors=SensorParams(
        pulse_resolution_m=10.0 * SensorParams().pulse_resolution_m))
    x0, x1, x2 = (r["outputs"]["position_m"] for r in (base, same, coarse))
    assert np.array_equal(x0, x1)
    assert np.abs(x2 - x0).max() > 1e-3


@pytest.mark.parametrize("phase, x, v", [("gf_braking", 600.0, 8.0), ("fg_braking", 60.0, -8.0)])
def test_air_brake_stand_in_vents_the_cushion_ahead_at_the_rate_its_pressure_law_asks(phase, x, v):
    """The stand-in's inner loop inverts (12)/(14) for the chamber AHEAD of the piston: with its Va
    opening, the valve law (19) and that chamber's volume as the PLANT computes it (either
    direction), the pressure ahead changes at -k_p (dp_des - dp)."""
    from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeController
    from aeromovel_twin.model.params import AeromovelParams
    from aeromovel_twin.model.plant import Inputs, outputs
    from aeromovel_twin.model.state import initial_state, S
    p = AeromovelParams()
    pa = p.gas.atmospheric_pressure_pa
    p_ahead = pa + 6000.0                      # a cushion the inner loop vents part-open
    p1, p2 = (pa, p_ahead) if v > 0 else (p_ahead, pa)
    ref = (x, v, -0.7 if v > 0 else 0.7)
    cmd = AirBrakeStandIn(CascadeController()).step(10.0, phase, ref, 2.0, x, v, p1, p2)
    c = CascadeController()                      # the same fresh outer loop, for F_des
    F_des, _ = c.desired_force(10.0, ref, x, v)
    d = 1.0 if v > 0 else -1.0
    dp_des = d * F_des / p.vehicle.piston_area_m2
    r = c.p.k_p_1ps * (dp_des - d * (p1 - p2))
    u = cmd["va2" if v > 0 else "va1"]
    assert 0.0 < u < 1.0
    m_out = p.valves.va_k_qm * u * math.sqrt(p_ahead - pa)
    xs = initial_state(p)
    xs[S.X] = x
    o = outputs(xs, Inputs(), p)
    V = o["chamber2_volume_m3" if v > 0 else "chamber1_volume_m3"]
    A = p.chambers.pipe_area_m2
    R, k, T = p.gas.gas_constant_jpkgk, p.gas.heat_capacity_ratio, p.gas.temperature_k
    dpa_dt = (p_ahead * k * A * abs(v) - R * k * T * m_out) / V
    assert dpa_dt == pytest.approx(-r, rel=1e-9)


def test_ppu_dip_window_ends_before_the_planned_deceleration():
    """ppu_inversion_dips: the window after a PPU crossing ends where the reference leaves the
    cruise segment; the first sample of the deceleration (slower by a dt) is not a dip."""
    from aeromovel_twin.analysis.closed_loop import ppu_inversion_dips
    t = np.arange(10) * 0.05
    x = 489.0 + 12.0 * t                        # crosses 490 m between samples 1 and 2
    v = np.array([12.0] * 6 + [11.0, 10.0, 9.0, 8.0])
    seg = np.array([1.0] * 6 + [2.0] * 4)       # deceleration (segment 2) from sample 6
    ref = np.zeros((10, 5))
    ref[:, 4] = seg
    dips = ppu_inversion_dips({"t": t, "x": x, "v": v, "ref": ref}, 490.0)
    assert len(dips) == 1 and dips[0]["t_s"] == t[2] and dips[0]["dip_mps"] == 0.0
    v[4] = 11.5                                 # a real dip inside the cruise
    assert ppu_inversion_dips({"t": t, "x": x, "v": v, "ref": ref}, 490.0)[0]["dip_mps"] == 0.5


def test_a_message_at_time_zero_is_recorded_and_read_back_with_its_type(tmp_path):
    """A run starts at t = 0 ns: the recorder takes it (0..2**64-1), and the CDR decoder gives the
    message's own types back (a Bool is a bool, not 0/1)."""
    from twin_runtime.bag.cdr import deserialize, serialize
    rec = Recorder(tmp_path / "b")
    rec.add_topic("/flag", "std_msgs/msg/Bool")
    rec.write("/flag", msg.Bool(data=True), np.int64(0))          # numpy times are accepted too
    rec.write_serialized("/flag", serialize("std_msgs/msg/Bool", msg.Bool(data=False)), 50_000_000)
    rec.close()
    t, v = bag.read_series(tmp_path / "b", "/flag")
    assert list(t) == [0.0, 0.05] and [bool(x) for x in v] == [True, False]
    d = deserialize("std_msgs/msg/Bool", serialize("std_msgs/msg/Bool", msg.Bool(data=True)))
    assert d == {"data": True} and type(d["data"]) is bool


def test_header_frame_id_type_error_names_the_field_and_the_value():
    # the pure-Python class (under a sourced ROS 2, msg.Header is rosidl's own)
    pure_header = {c.__name__: c for c in msg.PURE_MESSAGE_TYPES}["Header"]
    with pytest.raises(TypeError, match=r"Header\.frame_id must be str, not int \(5\)"):
        pure_header(frame_id=5)


def test_format_info_lists_every_file_of_a_split_bag():
    """A bag split into several files (rosbag2 --max-bag-size): each file on its own line, as
    ``ros2 bag info`` prints them."""
    inf = {"duration_ns": 2_000_000_000, "start_ns": 0, "end_ns": 2_000_000_000, "message_count": 3,
           "files": ["b_0.mcap", "b_1.mcap", "b_2.mcap"], "topics": []}
    lines = bag.format_info(inf).splitlines()
    i = lines.index("Files:             b_0.mcap")
    assert lines[i + 1:i + 3] == [" " * 19 + "b_1.mcap", " " * 19 + "b_2.mcap"]


def test_an_unchunked_mcap_of_another_writer_is_read_record_by_record(tmp_path):
    """MCAPs written without chunks (mcap Writer(use_chunking=False), as other tools may) hold
    their Message records at the top level: the reader's record scan gives every one."""
    from mcap.writer import Writer
    from twin_runtime.bag.cdr import serialize
    from twin_runtime.bag.definitions import full_text
    path = tmp_path / "u.mcap"
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", full_text("std_msgs/msg/Float64").encode())
        cid = w.register_channel("/x", "cdr", sid)
        for k in range(3):
            w.add_message(cid, log_time=k * 10**8, publish_time=k * 10**8, sequence=k + 1,
                          data=serialize("std_msgs/msg/Float64", msg.Float64(data=float(k))))
        w.finish()
    t, v = bag.read_series(path, "/x")
    assert list(t) == [0.0, 0.1, 0.2] and list(v) == [0.0, 1.0, 2.0]


def test_lockstep_configuration_is_read_from_the_nodes_parameter_overrides():
    """rclpy keeps a node's launch parameters in ``_parameter_overrides`` (name -> Parameter):
    lockstep_config_of reads role, peers, timeouts from there, and is off without them."""
    from types import SimpleNamespace as NS
    from twin_runtime.clock import lockstep_config_of
    ov = {"lockstep_role": NS(value="clock"), "lockstep_peers": NS(value="a,b,,c"),
          "lockstep_timeout_s": NS(value=2.5)}
    cfg = lockstep_config_of(NS(_parameter_overrides=ov))
    assert (cfg.role, cfg.peers, cfg.timeout_s, cfg.start_timeout_s) == ("clock", ["a", "b", "c"], 2.5, 5.0)
    ov.update({"lockstep_optional": NS(value="/x,/y"), "duration_s": NS(value=12.0),
               "lockstep_composed": NS(value=True), "lockstep_start_timeout_s": NS(value=3.0)})
    cfg = lockstep_config_of(NS(_parameter_overrides=ov))
    assert (cfg.optional, cfg.duration_s, cfg.composed, cfg.start_timeout_s) == \
        (["/x", "/y"], 12.0, True, 3.0)
    assert lockstep_config_of(NS(_parameter_overrides={"lockstep_peers": NS(value=["x"])})).peers == ["x"]
    off = lockstep_config_of(object())
    assert off.role == "" and not off.peers and not off.enabled
