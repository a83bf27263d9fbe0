"""Issue 7 targets on the CLOSED-LOOP graph (config/aeromovel_closed_loop.graph.yaml), run on the
local backend (deterministic: each scenario runs once, module-scoped): stop error <= 0.05 m at both
stations with sensor noise on for the empty, an intermediate and the loaded vehicle without
retuning; the PPU-inversion speed dip <= 0.5 m/s; the comfort limits (|a| <= 1 m/s^2,
|jerk| <= 1 m/s^3 of the TRUE acceleration filtered over 0.5 s); the summary's leg fields; the
watchdog with a controller removed mid-trip; stop requests. benchmarks/aeromovel_control.py prints
the same figures (docs/control.md)."""
import numpy as np
import pytest

from aeromovel_twin.analysis.closed_loop import ppu_inversion_dips, run_graph
from aeromovel_twin.model.params import LineParams

LINE = LineParams()
TICK_S = 0.05
MASSES = (5620.0, 8271.0, 10922.0)


@pytest.fixture(scope="module")
def runs(closed_loop_runs):
    """{mass: run_graph(sets=[mass])}: the session's ``closed_loop_runs``."""
    assert set(MASSES) <= set(closed_loop_runs)
    return closed_loop_runs


def comfort(rec, i0, i1, window_s=0.5):
    """(max |a_f|, max |j_f|) of the true acceleration over [i0, i1]: trailing 0.5 s mean and its
    slope (computed here independently of the summary)."""
    n = int(round(window_s / TICK_S))
    a = rec["a"]
    af = np.array([a[max(0, k - n + 1):k + 1].mean() for k in range(len(a))])
    j = np.diff(af) / TICK_S
    return np.abs(af[i0:i1 + 1]).max(), np.abs(j[i0 + n:i1]).max()


@pytest.mark.parametrize("mass", MASSES)
def test_stop_error_within_5_cm_at_both_stations_without_retuning(runs, mass):
    summary, rec = runs[mass]
    legs = summary["legs"]
    assert [(l["from"], l["to"]) for l in legs] == [("Gasometro", "Fazenda"), ("Fazenda", "Gasometro")]
    for leg in legs:
        print(f"{mass:.0f} kg -> {leg['to']}: stop error {leg['stop_error_m']:+.4f} m")
        assert abs(leg["stop_error_m"]) <= 0.05 and leg["reached"] is True
    assert "warnings" not in summary
    # at rest afterwards, and never on a buffer
    assert np.abs(rec["buffer"]).max() == 0.0


@pytest.mark.parametrize("mass", MASSES)
def test_comfort_limits_on_the_true_acceleration(runs, mass):
    summary, rec = runs[mass]
    t = rec["t"]
    for leg in summary["legs"]:
        i0 = int(np.searchsorted(t, leg["departure_s"]))
        i1 = int(np.searchsorted(t, leg["arrival_s"]))
        a_max, j_max = comfort(rec, i0, i1)
        print(f"{mass:.0f} kg -> {leg['to']}: |a| {a_max:.3f} m/s^2, |jerk| {j_max:.3f} m/s^3")
        assert a_max <= 1.0 and j_max <= 1.0
        assert leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0
        assert leg["max_abs_acceleration_mps2"] == pytest.approx(a_max, abs=0.02)


@pytest.mark.parametrize("mass", MASSES)
def test_ppu_inversion_speed_dip_below_half_a_metre_per_second(runs, mass):
    _, rec = runs[mass]
    dips = ppu_inversion_dips(rec, LINE.ppu_m)
    assert len(dips) == 2                                   # once each way, at cruise
    for d in dips:
        print(f"{mass:.0f} kg: PPU crossing at {d['t_s']:.2f} s, {d['speed_mps']:.2f} m/s, dip {d['dip_mps']:.3f} m/s")
        assert d["speed_mps"] > 11.0 and d["dip_mps"] <= 0.5


def test_summary_leg_fields_of_the_closed_loop(runs):
    summary, _ = runs[10922.0]
    keys = {"from", "to", "target_m", "departure_s", "arrival_s", "trip_time_s", "stop_position_m",
            "stop_error_m", "reached", "max_speed_mps", "max_abs_acceleration_mps2",
            "max_abs_jerk_mps3", "speed_tracking_rms_mps", "speed_tracking_max_mps",
            "blower_energy_kwh", "abs_active_s", "max_wheel_slip", "buffer_impact_mps"}
    for leg, target in zip(summary["legs"], (LINE.fazenda_m, LINE.gasometro_m)):
        assert set(leg) == keys
        assert leg["target_m"] == target
        assert leg["stop_error_m"] == pytest.approx(leg["stop_position_m"] - target, abs=1e-4)
        assert 0.0 < leg["speed_tracking_rms_mps"] < 0.5 and leg["speed_tracking_max_mps"] < 1.5
        assert leg["max_speed_mps"] < 12.5 + 0.5            # v_max 12.5 m/s, tracked
        assert 60.0 < leg["trip_time_s"] < 80.0 and leg["blower_energy_kwh"] > 0.0
        assert leg["abs_active_s"] == 0.0 and leg["max_wheel_slip"] < 0.05   # no wheel slides
    # the round trip's energy: both legs and the little after the last arrival (Vp1 closed)
    legs_kwh = sum(leg["blower_energy_kwh"] for leg in summary["legs"])
    assert legs_kwh - 1e-5 <= summary["blower_energy_kwh"] <= legs_kwh + 0.05


def test_trajectory_controller_removed_mid_trip_gives_a_safe_stop():
    t_rm = 40.0                                              # cruising at 12 m/s
    summary, rec = run_graph(stop_nodes=[("aeromovel_trajectory_controller", t_rm)], duration_s=80.0)
    (t_ok, ok), (t_fault, text) = rec["status"][:2]
    assert ok == "ok" and text.startswith("fault: command timeout /aeromovel/")
    assert t_rm < t_fault <= t_rm + 0.5 + TICK_S + 1e-9
    v_rm = rec["v"][int(np.searchsorted(rec["t"], t_rm))]
    assert v_rm > 11.0
    assert np.abs(rec["buffer"]).max() == 0.0
    assert LINE.pipe_end_gasometro_m < rec["x"].min() and rec["x"].max() < LINE.pipe_end_fazenda_m
    assert abs(rec["v"][-1]) < 1e-3 and rec["phase"][-1] == "safe_stop"   # no silent resume


def test_stop_requests_immediate_then_cancel_and_a_malformed_one():
    summary, rec = run_graph(requests=[(30.0, "immediate"), (31.0, "halt!"), (45.0, "cancel")],
                             duration_s=110.0)
    phases = [p for k, p in enumerate(rec["phase"]) if k == 0 or rec["phase"][k - 1] != p]
    assert phases[:6] == ["", "gf_pull", "gf_braking", "stopped_line", "gf_pull", "gf_push"]
    first, resumed = summary["legs"][:2]
    # the comfort stop from cruise, where the re-planned profile ended (no station)
    assert 250.0 < first["stop_position_m"] < 450.0
    assert abs(first["stop_position_m"] - first["target_m"]) <= 0.05
    assert first["max_abs_acceleration_mps2"] <= 1.0 and first["max_abs_jerk_mps3"] <= 1.0
    assert resumed["to"] == "Fazenda" and abs(resumed["stop_error_m"]) <= 0.05
    warns = [r for r in rec["logs"] if r[1] == "WARN" and "stop_request" in r[3]]
    assert len(warns) == 1 and "'halt!' rejected" in warns[0][3]


def test_blower_speed_mode_meets_the_same_targets():
    """cascade.mode = 1 (Boulter): Vp1 fully open, the blower speed from eq. (18) inverted, at
    v_max 11.5 m/s (|jerk| <= 0.98; at 12 the FG leg's is 0.995, at the limit; at the graph's 12.5
    1.15: the blower alone, a slow actuator, cannot hold the comfort limit at the higher speeds)."""
    summary, rec = run_graph(sets=["aeromovel_trajectory_controller.cascade.mode=1",
                                   "aeromovel_trajectory_controller.profile.v_max_mps=11.5"])
    for leg in summary["legs"]:
        print(f"blower mode -> {leg['to']}: stop error {leg['stop_error_m']:+.4f} m, "
              f"|a| {leg['max_abs_acceleration_mps2']}, |jerk| {leg['max_abs_jerk_mps3']}")
        assert abs(leg["stop_error_m"]) <= 0.05
        assert leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0
    assert max(d["dip_mps"] for d in ppu_inversion_dips(rec, LINE.ppu_m)) <= 0.5


def test_commands_on_change_give_the_same_trip_as_commands_every_tick(runs):
    """The plant holds its last command, so the controllers' publishing on change (with the 0.25 s
    refresh) feeds it the very inputs of publishing every tick: the same trajectory, bit for bit."""
    every = {f"{n}.republish_period_s=0.0" for n in ("aeromovel_trajectory_controller",
                                                       "aeromovel_brake_controller")}
    summary, rec = run_graph(sets=[f"aeromovel_plant.vehicle.mass_kg={MASSES[-1]}", *sorted(every)])
    summary0, rec0 = runs[MASSES[-1]]
    assert np.array_equal(rec["x"], rec0["x"]) and np.array_equal(rec["v"], rec0["v"])
    assert [leg["stop_position_m"] for leg in summary["legs"]] == \
        [leg["stop_position_m"] for leg in summary0["legs"]]
    assert np.array_equal(rec["brake"], rec0["brake"])


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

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
