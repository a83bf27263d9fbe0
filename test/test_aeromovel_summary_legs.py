"""The run summary's per-leg fields of issue 7 item 5 (both graphs): stop error and verdict with a
warning line, comfort figures filtered over 0.5 s, speed tracking, wheel slip, ABS time."""

import re

import numpy as np
import pytest

from aeromovel_twin.analysis.summary import TOPICS, TripEvents, line_geometry
from aeromovel_twin.analysis.trip import simulate_trip
from aeromovel_twin.model.params import AeromovelParams

GEO = line_geometry()
DT = 0.05


def _leg(stop_x, a_of_t=None, v_ref_offset=None, wheel_ratio=None, abs_window=None,
         abs_changes=()):
    """A synthetic GF leg: accelerate, cruise, decelerate to rest at stop_x (true signals)."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    T_end = 60.0
    x0 = 0.0
    n = int(T_end / DT)
    # speed: smooth bump 0 -> vmax -> 0 whose integral is stop_x
    t = np.arange(n + 1) * DT
    shape = np.sin(np.pi * t / T_end) ** 2
    vmax = stop_x / (T_end / 2)
    v = vmax * shape
    x = x0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    a = np.gradient(v, DT) if a_of_t is None else a_of_t(t)
    for i in range(n + 1):
        ti = float(t[i])
        det.feed(TOPICS["position"], ti, float(x[i]))
        if v_ref_offset is not None:
            det.feed(TOPICS["reference"], ti, [float(x[i]), float(v[i] + v_ref_offset), 0.0, 655.0, 1.0])
        det.feed(TOPICS["speed"], ti, float(v[i]))
        det.feed(TOPICS["acceleration"], ti, float(a[i]))
        if wheel_ratio is not None:
            det.feed(TOPICS["wheels"], ti, [float(v[i] * wheel_ratio / 0.25)] * 2)
        if abs_window is not None:
            det.feed(TOPICS["abs"], ti, abs_window[0] <= ti < abs_window[1])
        for tc, on in abs_changes:                 # a flag published only when it changes
            if abs(ti - tc) < 0.5 * DT:
                det.feed(TOPICS["abs"], ti, on)
        det.feed(TOPICS["power"], ti, 1000.0)
    for k in range(1, 40):   # at rest after the stop
        ti = T_end + k * DT
        det.feed(TOPICS["position"], ti, float(x[-1]))
        det.feed(TOPICS["speed"], ti, 0.0)
    return det.result()


def test_a_leg_that_stops_short_is_not_reported_as_reached():
    res = _leg(627.0)
    leg = res["legs"][0]
    assert leg["to"] == "Fazenda" and leg["target_m"] == 655.0
    assert leg["stop_error_m"] == pytest.approx(leg["stop_position_m"] - 655.0)
    assert leg["stop_error_m"] == pytest.approx(-28.0, abs=0.05) and leg["reached"] is False
    (w,) = res["warnings"]
    assert "short of Fazenda" in w and "target 655.00 m" in w and "reached 627.0" in w


def test_a_leg_within_two_metres_is_reached_without_warning():
    res = _leg(654.0)
    leg = res["legs"][0]
    assert leg["reached"] is True and "warnings" not in res
    assert leg["trip_time_s"] == pytest.approx(leg["arrival_s"] - leg["departure_s"])


def test_comfort_figures_are_the_half_second_moving_mean_and_its_slope():
    # a = 1.5 m/s^2 for one tick only (a spike): the 0.5 s mean sees 1.5 * DT / 0.5 = 0.15 m/s^2
    # and the jerk of that mean is 0.15 / DT... the spike enters and leaves the window
    def spike(t):
        a = np.zeros_like(t)
        a[int(round(20.0 / DT))] = 1.5
        return a
    leg = _leg(654.0, a_of_t=spike)["legs"][0]
    assert leg["max_abs_acceleration_mps2"] == pytest.approx(1.5 * DT / 0.5, rel=1e-6)
    assert leg["max_abs_jerk_mps3"] == pytest.approx(1.5 / 0.5, rel=1e-6)
    # a linear ramp of slope 0.4 m/s^3: the filtered jerk is the slope itself
    leg = _leg(654.0, a_of_t=lambda t: 0.4 * np.clip(t - 5.0, 0.0, 2.0))["legs"][0]
    assert leg["max_abs_jerk_mps3"] == pytest.approx(0.4, rel=1e-6)
    assert leg["max_abs_acceleration_mps2"] == pytest.approx(0.8, rel=1e-6)


def test_speed_tracking_slip_and_abs_time():
    leg = _leg(654.0, v_ref_offset=0.1, wheel_ratio=0.9, abs_window=(40.0, 42.5))["legs"][0]
    assert leg["speed_tracking_rms_mps"] == pytest.approx(0.1, rel=1e-6)
    assert leg["speed_tracking_max_mps"] == pytest.approx(0.1, rel=1e-6)
    assert leg["max_wheel_slip"] == pytest.approx(0.1, rel=1e-6)      # eq. (4): (v - 0.9 v) / v
    assert leg["abs_active_s"] == pytest.approx(2.5, abs=DT + 1e-9)
    # no reference: no tracking figures (the open-loop graph)
    leg = _leg(654.0)["legs"][0]
    assert leg["speed_tracking_rms_mps"] is None and leg["speed_tracking_max_mps"] is None


def test_abs_time_holds_each_sample_until_the_next_one():
    """The ABS flag published only on a change (True at 40 s, False at 42.5 s, True at 50 s,
    False at 50.75 s): each sample holds until the next, so the leg's ABS time is 2.5 + 0.75 s."""
    leg = _leg(654.0, abs_changes=((10.0, False), (40.0, True), (42.5, False), (50.0, True),
                                   (50.75, False)))["legs"][0]
    assert leg["abs_active_s"] == pytest.approx(3.25, abs=1e-6)


def test_open_loop_empty_vehicle_is_reported_short_of_fazenda():
    """Issue 7: the paper's brake ramp, calibrated for the loaded vehicle, stops the empty one well
    short of Fazenda; the summary says so instead of "to Fazenda" as reached."""
    p = AeromovelParams().replace(vehicle__mass_kg=5620.0)
    from aeromovel_twin.control.trip_sequencer import TripSequencerParams
    trip = simulate_trip(p, TripSequencerParams.from_line(p.line, round_trip=0), max_duration_s=120.0)
    gf = trip["legs"][0]
    assert gf["to"] == "Fazenda" and gf["reached"] is False
    assert gf["stop_error_m"] < -2.0
    print(f"open loop, 5620 kg: stop {gf['stop_position_m']} m, error {gf['stop_error_m']} m")


def _feed_motion(det, t0, x0, v_of_t, T, phase_at=()):
    """Feed position and speed from t0 for T seconds with speed v_of_t(tau) (Euler), and the phase
    messages ``phase_at`` [(tau, phase)]; returns (t, x) at the end."""
    phases = sorted(phase_at)
    t, x = t0, x0
    for k in range(int(round(T / DT)) + 1):
        tau = k * DT
        while phases and phases[0][0] <= tau + 1e-9:
            det.feed(TOPICS["phase"], t0 + tau, phases.pop(0)[1])
        v = float(v_of_t(tau))
        det.feed(TOPICS["position"], t0 + tau, x)
        det.feed(TOPICS["speed"], t0 + tau, v)
        x += v * DT
        t = t0 + tau
    return t, x


def _bump(dist, T):
    """A speed bump over T seconds covering ``dist`` (signed)."""
    return lambda tau: (2.0 * dist / T) * np.sin(np.pi * min(tau, T) / T) ** 2


def test_a_creep_after_a_missed_stop_is_part_of_the_leg_not_a_new_one():
    """The sequencer's missed stop: the vehicle stops 1.5 m past Fazenda, creeps back at up to
    0.5 m/s (faster than the summary's 'moving' speed), stops 0.05 m past it: one leg, ending at
    the declared arrival, with the final position."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    t, x = _feed_motion(det, 0.0, 0.0, _bump(656.5, 60.0), 62.0,
                        [(0.0, "gf_pull"), (40.0, "gf_braking"), (61.5, "missed_stop")])
    t, x = _feed_motion(det, t + DT, x, _bump(-1.45, 5.8), 8.0,
                        [(0.0, "fg_pull"), (3.0, "fg_braking"), (7.5, "stopped_fazenda")])
    res = det.result()
    (leg,) = res["legs"]
    assert leg["from"] == "Gasometro" and leg["to"] == "Fazenda"
    assert leg["stop_position_m"] == pytest.approx(655.05, abs=0.01)
    assert leg["arrival_s"] == pytest.approx(62.05 + 5.8, abs=0.4)       # the creep's end
    assert "warnings" not in res


def test_a_creep_slower_than_moving_speed_ends_the_leg_at_its_own_stop():
    """A missed stop 0.25 m past Fazenda, then a creep back at up to 0.083 m/s (slower than the
    summary's 'moving' 0.2 m/s: no second 'stopped' event): the arrival is the tick at which the
    creep's speed falls below V_STOP_MPS, not the first stop 6 s before."""
    from aeromovel_twin.analysis.summary import V_STOP_MPS
    det = TripEvents(GEO, wheel_radius_m=0.25)
    t, x = _feed_motion(det, 0.0, 0.0, _bump(655.25, 60.0), 62.0,
                        [(0.0, "gf_pull"), (40.0, "gf_braking"), (61.5, "missed_stop")])
    t0, creep = t + DT, _bump(-0.25, 6.0)
    _feed_motion(det, t0, x, creep, 8.0,
                 [(0.0, "fg_pull"), (3.0, "fg_braking"), (7.5, "stopped_fazenda")])
    speeds = [abs(float(creep(k * DT))) for k in range(int(round(8.0 / DT)) + 1)]
    k_end = max(k for k in range(1, len(speeds))
                if speeds[k] < V_STOP_MPS <= speeds[k - 1])
    (leg,) = det.result()["legs"]
    assert leg["arrival_s"] == pytest.approx(t0 + k_end * DT, abs=1e-6)
    assert leg["stop_position_m"] == pytest.approx(655.0, abs=0.01)


def test_a_wobble_at_a_declared_stop_is_not_a_leg():
    """After the declared arrival (and in done) a settle of the vehicle faster than the summary's
    'moving' speed opens no leg (it used to read "Gasometro -> Fazenda stopped 621.34 m short")."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    t, x = _feed_motion(det, 0.0, 0.0, _bump(655.0, 60.0), 62.0,
                        [(0.0, "gf_pull"), (40.0, "gf_braking"), (61.5, "stopped_fazenda")])
    _feed_motion(det, t + DT, x, lambda tau: 0.3 * np.sin(np.pi * tau / 1.0) if tau < 2.0 else 0.0,
                 3.0, [(0.0, "done")])
    res = det.result()
    assert len(res["legs"]) == 1 and "warnings" not in res


def test_an_overshoot_is_reported_past_the_station_and_a_line_departure_from_the_line():
    """A resume from a stop on the line near Fazenda that overshoots by 5 m reads "line ->
    Fazenda stopped 5.00 m past Fazenda", not "Fazenda -> Fazenda"; a stop before it reads
    "short of"."""
    for stop_x, word in ((660.0, "past"), (648.0, "short of")):
        det = TripEvents(GEO, wheel_radius_m=0.25)
        _feed_motion(det, 0.0, 604.0, _bump(stop_x - 604.0, 20.0), 22.0,
                     [(0.0, "gf_pull"), (10.0, "gf_braking"), (21.5, "stopped_fazenda")])
        res = det.result()
        (leg,) = res["legs"]
        assert leg["from"] == "line" and leg["to"] == "Fazenda"
        (w,) = res["warnings"]
        assert f"line -> Fazenda stopped {abs(stop_x - 655.0):.2f} m {word} Fazenda" in w


def test_a_legs_energy_holds_the_last_power_sample_up_to_its_arrival():
    """The blower power published once a second (a value held between messages, as OnChange's
    keepalive does): the leg's energy is P times the time from the first power sample to the
    arrival (trapezoid between samples, then the last sample held to the arrival, not to the next
    sample), and the run's energy is that plus the time after the arrival up to the last sample."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    P = 20000.0
    t = x = 0.0
    bump = _bump(656.5, 60.0)
    for k in range(int(round(70.0 / DT)) + 1):
        t = k * DT
        if k % 20 == 0:
            det.feed(TOPICS["power"], t, P)
        v = float(bump(t)) if t <= 60.0 else 0.0
        det.feed(TOPICS["position"], t, x)
        det.feed(TOPICS["speed"], t, v)
        x += v * DT
    res = det.result()
    (leg,) = res["legs"]
    t_arr = leg["arrival_s"]
    assert 55.0 < t_arr < 60.0 and abs(t_arr - round(t_arr)) > 0.1       # between two samples
    assert leg["blower_energy_kwh"] == pytest.approx(P * t_arr / 3.6e6, abs=2e-6)
    assert res["blower_energy_kwh"] == pytest.approx(P * 70.0 / 3.6e6, abs=2e-6)


@pytest.mark.parametrize("phases", [True, False], ids=["sequencer", "no_phases"])
def test_the_way_back_after_an_overrun_of_fazenda_goes_to_gasometro(phases):
    """Leg 1 overruns Fazenda by 11.26 m; leg 2 goes back, past Fazenda (which lies ahead of it)
    to 8.07 m short of Gasometro: "Fazenda -> Gasometro stopped 8.07 m short of Gasometro" (it
    read "Fazenda -> Fazenda stopped 646.93 m past Fazenda"), with the sequencer's phases and
    without them (a replay of field commands: "line -> Fazenda" before)."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    g, f = GEO["stations"]["Gasometro"], GEO["stations"]["Fazenda"]
    over, short = 11.26, 8.07
    t, x = _feed_motion(det, 0.0, g, _bump(f + over - g, 60.0), 62.0,
                        [(0.0, "gf_pull"), (40.0, "gf_braking"), (61.5, "stopped_fazenda")]
                        if phases else [])
    _feed_motion(det, t + 5.0, x, _bump(g + short - x, 60.0), 62.0,
                 [(0.0, "fg_pull"), (40.0, "fg_braking"), (61.5, "stopped_gasometro")]
                 if phases else [])
    res = det.result()
    first, back = res["legs"]
    assert (first["from"], first["to"]) == ("Gasometro", "Fazenda")
    assert first["stop_error_m"] == pytest.approx(over, abs=0.02)
    assert (back["from"], back["to"]) == ("Fazenda", "Gasometro")
    assert back["target_m"] == g and back["stop_error_m"] == pytest.approx(short, abs=0.02)
    assert f"leg 2 Fazenda -> Gasometro stopped {short:.2f} m short of Gasometro" in res["warnings"][1]
    assert f"leg 1 Gasometro -> Fazenda stopped {over:.2f} m past Fazenda" in res["warnings"][0]


def test_a_buffer_impact_is_an_event_a_legs_speed_and_a_warning():
    """The way back overruns Gasometro into its buffer at 3.4 m/s (the speed at the buffer face,
    pipe end + buffers' length): one ``buffer_impact`` event at the face, the leg's
    ``buffer_impact_mps`` that speed, and a warning naming the leg, the buffer and the speed; the
    leg out, which stops at Fazenda, has 0 and no warning."""
    from aeromovel_twin.model.params import LineParams, VehicleParams
    line = LineParams()
    face = line.pipe_end_gasometro_m + VehicleParams().buffer_length_m
    assert GEO["buffer_faces_m"]["Gasometro"] == face
    det = TripEvents(GEO, wheel_radius_m=0.25)
    g, f = GEO["stations"]["Gasometro"], GEO["stations"]["Fazenda"]
    t, x = _feed_motion(det, 0.0, g, _bump(f - g, 60.0), 62.0,
                        [(0.0, "gf_pull"), (40.0, "gf_braking"), (61.5, "stopped_fazenda")])
    v_hit = -3.4
    t, x = _feed_motion(det, t + 5.0, x, lambda tau: v_hit, (face - 0.01 - x) / v_hit,
                        [(0.0, "fg_pull")])
    # the last sample before the face, then the first inside it (the summary reads the speed
    # of the sample before the entry: the true speed at the face in this constant-speed run)
    det.feed(TOPICS["position"], t + DT, face - 0.3)
    det.feed(TOPICS["speed"], t + DT, 0.0)
    res = det.result()
    (ev,) = [e for e in res["events"] if e["name"] == "buffer_impact"]
    assert ev["x_m"] == pytest.approx(face - 0.3) and ev["t_s"] == pytest.approx(t + DT)
    out, back = res["legs"]
    assert out["buffer_impact_mps"] == 0.0 and back["buffer_impact_mps"] == pytest.approx(3.4)
    (w,) = [w for w in res["warnings"] if "buffer" in w]
    assert w == f"leg 2 Fazenda -> Gasometro hit the Gasometro buffer at 3.40 m/s (x = {face - 0.3:.2f} m)"


def test_a_run_that_ends_in_a_leg_without_a_declared_arrival_says_where_the_vehicle_is():
    """The sequencer dies mid-leg (no ``stopped_*`` phase follows): the vehicle comes to rest
    26.48 m short of Fazenda and the run ends; the leg has no arrival and one warning says so,
    with the position and the distance to the target along the travel."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    g, f = GEO["stations"]["Gasometro"], GEO["stations"]["Fazenda"]
    stop = f - 26.48
    _feed_motion(det, 0.0, g, _bump(stop - g, 60.0), 65.0, [(0.0, "gf_pull")])
    res = det.result()
    (leg,) = res["legs"]
    assert leg["arrival_s"] is None and leg["stop_position_m"] is None
    (w,) = res["warnings"]
    assert w == (f"leg 1 Gasometro -> Fazenda has no declared arrival: at the run's end the "
                 f"vehicle is at {stop:.2f} m (at rest), 26.48 m short of Fazenda")


@pytest.mark.parametrize("ratio, warned", [(0.85, False), (0.75, True), (0.0, True)])
def test_wheels_that_slide_past_a_fifth_of_the_speed_are_a_warning(ratio, warned):
    """Wheels turning at 0.85 / 0.75 / 0 of the rolling speed: slip 0.15 (no warning), 0.25 (the
    wheels slid) and 1 (locked), from (v - w r) / max(|v|, |w r|); the stop itself is reached."""
    res = _leg(654.0, wheel_ratio=ratio)
    (leg,) = res["legs"]
    assert leg["reached"] is True
    assert leg["max_wheel_slip"] == pytest.approx(1.0 - ratio, abs=1e-4)
    slid = [w for w in res.get("warnings", []) if "slid" in w]
    assert slid == ([f"leg 1 Gasometro -> Fazenda: the wheels slid (max slip {1.0 - ratio:.2f}"
                     f"{': locked' if ratio == 0.0 else ''})"] if warned else [])


def test_wheels_turning_faster_than_the_vehicle_slip_by_the_difference_over_the_rim_speed():
    """A wheel spinning at 1.1 x the rolling speed: slip |v - w r| / max(|v|, |w r|) = 0.1 / 1.1
    (the larger speed in the denominator: a slip stays within 0 .. 1 either way), no warning."""
    res = _leg(654.0, wheel_ratio=1.1)
    (leg,) = res["legs"]
    assert leg["max_wheel_slip"] == pytest.approx(0.1 / 1.1, abs=5e-5 + 1e-12)  # to 4 decimals
    assert not [w for w in res.get("warnings", []) if "slid" in w]


def test_the_same_fault_text_again_after_a_clear_is_a_new_fault():
    """An ATP fault, its clear ("") and the very same text again: two trips, each an event and a
    warning line (the clear is remembered as the topic's last text too)."""
    from aeromovel_twin import topics as T
    det = TripEvents(GEO)
    text = "overspeed: |v| = 13.6 m/s"
    for t, topic, value in [(1.0, T.POSITION, 10.0), (2.0, T.ATP_FAULT, text),
                            (3.0, T.ATP_FAULT, text), (4.0, T.ATP_FAULT, ""),
                            (4.5, T.POSITION, 30.0), (5.0, T.ATP_FAULT, text),
                            (6.0, T.ATP_FAULT, text)]:
        det.feed(topic, t, value)
    res = det.result()
    got = [(e["name"], e["t_s"], e["x_m"]) for e in res["events"] if "reason" in e]
    assert got == [("atp_trip", 2.0, 10.0), ("atp_trip", 5.0, 30.0)]
    assert res["warnings"] == [f"ATP trip at 2.00 s (x = 10.00 m): {text}",
                               f"ATP trip at 5.00 s (x = 30.00 m): {text}"]


def test_atp_sequencer_and_plant_faults_are_events_with_their_reason_and_warnings_first():
    """A new fault text on the ATP's, the sequencer's or the plant's topic is an event at that
    time and place with the text as ``reason``, and a warning line ahead of the legs' (a fault
    explains what follows); "" / "ok" are no fault, the same text repeated is one fault, a fault
    again after a clear is a new one, and the plant's status during the ATP's emergency brake is
    that trip, not a second event."""
    from aeromovel_twin import topics as T
    det = TripEvents(GEO)
    stream = [(1.0, T.POSITION, 10.0), (1.0, T.ATP_FAULT, ""), (1.0, T.PLANT_STATUS, "ok"),
              (2.0, T.POSITION, 20.0), (2.0, T.ATP_FAULT, "overspeed: |v| = 13.6 m/s"),
              (2.0, T.PLANT_STATUS, T.EMERGENCY_BRAKE_STATUS),
              (3.0, T.ATP_FAULT, "overspeed: |v| = 13.6 m/s"), (4.0, T.ATP_FAULT, ""),
              (4.5, T.POSITION, 30.0), (5.0, T.ATP_FAULT, "overspeed: |v| = 13.7 m/s"),
              (6.0, T.PLANT_STATUS, "ok"), (7.0, T.POSITION, 41.5),
              (7.0, T.PLANT_STATUS, "fault: command timeout /aeromovel/valves/vp1/command (0.50 s)"),
              (8.0, T.TRIP_FAULT, ""), (9.0, T.TRIP_FAULT, "missed_stop: 3.10 m short of Fazenda")]
    for t, topic, value in stream:
        det.feed(topic, t, value)
    res = det.result()
    got = [(e["name"], e["t_s"], e["x_m"], e["reason"]) for e in res["events"] if "reason" in e]
    assert got == [("atp_trip", 2.0, 20.0, "overspeed: |v| = 13.6 m/s"),
                   ("atp_trip", 5.0, 30.0, "overspeed: |v| = 13.7 m/s"),
                   ("plant_fault", 7.0, 41.5,
                    "fault: command timeout /aeromovel/valves/vp1/command (0.50 s)"),
                   ("trip_fault", 9.0, 41.5, "missed_stop: 3.10 m short of Fazenda")]
    assert res["warnings"] == [
        "ATP trip at 2.00 s (x = 20.00 m): overspeed: |v| = 13.6 m/s",
        "ATP trip at 5.00 s (x = 30.00 m): overspeed: |v| = 13.7 m/s",
        "plant fault at 7.00 s (x = 41.50 m): command timeout /aeromovel/valves/vp1/command (0.50 s)",
        "trip sequencer fault at 9.00 s (x = 41.50 m): missed_stop: 3.10 m short of Fazenda"]


def test_a_leg_running_away_past_its_departure_station_goes_to_the_line_not_back_to_it():
    """Without a sequencer (two controllers fighting): the vehicle overruns Fazenda by 25 m,
    stops, then moves on away from every station and the run ends 42.5 m past Fazenda still
    moving. The second leg departs from Fazenda towards ``line`` (no station ahead), and its
    warning says "42.50 m past Fazenda" (it read "Fazenda -> Fazenda ... 42.50 m short of
    Fazenda"); a creep of 1.5 m onto a station just ahead still goes to that station."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    g, f = GEO["stations"]["Gasometro"], GEO["stations"]["Fazenda"]
    t, x = _feed_motion(det, 0.0, g, _bump(f + 25.0 - g, 70.0), 80.0)
    _feed_motion(det, t + DT, x, lambda tau: 0.5 * min(tau / 5.0, 1.0), 37.5)   # 17.5 m more
    res = det.result()
    assert [(leg["from"], leg["to"]) for leg in res["legs"]] == [("Gasometro", "Fazenda"),
                                                                 ("Fazenda", "line")]
    assert res["legs"][1]["target_m"] is None
    m = re.fullmatch(r"leg 2 Fazenda -> line has no declared arrival: at the run's end the vehicle "
                     r"is at ([0-9.]+) m \(at 0.50 m/s\), moving away from every station, "
                     r"([0-9.]+) m past Fazenda", res["warnings"][-1])
    assert m, res["warnings"]
    assert float(m[1]) == pytest.approx(f + 25.0 + 17.5, abs=0.1)
    assert float(m[2]) == pytest.approx(float(m[1]) - f, abs=0.006)
    det = TripEvents(GEO, wheel_radius_m=0.25)
    _feed_motion(det, 0.0, f - 1.5, _bump(1.5, 10.0), 12.0)
    (leg,) = det.result()["legs"]
    assert leg["to"] == "Fazenda" and leg["stop_error_m"] == pytest.approx(0.0, abs=0.05)


def test_a_legs_target_is_the_station_nearest_the_references_target_not_the_departure_guess():
    """A leg that leaves Gasometro towards +x (the departure's guess: Fazenda, the next station
    ahead) while the trajectory reference's target is 0 m (the controller turns the vehicle
    back): the vehicle stops 200 m out, comes back and stops at Gasometro: the leg is
    "Gasometro -> Gasometro", target 0 m, reached (the reference decides, not the guess)."""
    det = TripEvents(GEO, wheel_radius_m=0.25)
    g = GEO["stations"]["Gasometro"]
    x, t = g, 0.0
    det.feed(TOPICS["phase"], 0.0, "gf_pull")
    for dist, T in ((200.0, 40.0), (-199.5, 40.0)):
        bump = _bump(dist, T)
        for k in range(int(round((T + 2.0) / DT)) + 1):
            v = float(bump(k * DT)) if k * DT <= T else 0.0
            det.feed(TOPICS["position"], t, x)
            det.feed(TOPICS["reference"], t, [x, v, 0.0, g, 1.0])
            det.feed(TOPICS["speed"], t, v)
            x += v * DT
            t += DT
    det.feed(TOPICS["phase"], t, "stopped_gasometro")
    res = det.result()
    (leg,) = res["legs"]
    assert (leg["from"], leg["to"]) == ("Gasometro", "Gasometro")
    assert leg["target_m"] == g
    assert leg["stop_error_m"] == pytest.approx(x - g, abs=1e-3) and leg["reached"] is True
    assert "warnings" not in res
