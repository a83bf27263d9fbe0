"""Supervision of the closed loop as a people mover needs it (issue 22, item 5): the mode logic
(control.trip_sequencer.ClosedLoopSequencer), the trajectory controller's set-point and re-plan
rules (control.trajectory), the nodes' handling of bad messages, on the pure classes and on the
closed-loop graph (local backend, deterministic)."""
import io

import numpy as np
import pytest

from twin_runtime.graph import build_local
from twin_runtime.msg import Float64, Float64MultiArray, String

from aeromovel_twin import topics as T
from aeromovel_twin.analysis.closed_loop import run_graph
from aeromovel_twin.control.profile import ProfileLimits
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.control.trip_sequencer import (ClosedLoopParams, ClosedLoopSequencer, TripSequencerParams,
                                                   stop_verdict)
from aeromovel_twin.model.params import AeromovelParams, LineParams

LINE = LineParams()
DT = 0.05


class _Drive:
    """Steps a ClosedLoopSequencer on a scripted vehicle state, one 0.05 s tick at a time."""

    def __init__(self, **closed):
        self.seq = ClosedLoopSequencer(TripSequencerParams.from_line(LINE, dwell_s=10.0),
                                       ClosedLoopParams(**closed))
        self.t = 0.0
        self.out = None

    def tick(self, x, v, segment=1.0, ref_target=None, n=1):
        for _ in range(n):
            kw = {} if ref_target is None else {"ref_target_m": ref_target}
            self.out = self.seq.step(self.t, x, v, segment, 0.0, **kw)
            self.t += DT
        return self.out[0]

    def to_braking(self):
        """Depart, pass the PPU, reach the station approach: the phase is gf_braking."""
        assert self.tick(0.0, 0.0) == "gf_pull"
        assert self.tick(LINE.ppu_m + 5.0, 12.0) == "gf_push"
        assert self.tick(600.0, 10.0, segment=2.0) == "gf_braking"

    def rest(self, x, seconds=2.0):
        return self.tick(x, 0.0, segment=3.0, n=int(round(seconds / DT)))


# -- stop requests latch in every phase --------------------------------------------------------

def test_an_immediate_request_during_braking_keeps_the_vehicle_at_the_station_until_cancel():
    d = _Drive()
    d.to_braking()
    assert d.seq.request("immediate")
    assert d.rest(LINE.fazenda_m) == "stopped_fazenda"
    assert d.rest(LINE.fazenda_m, 30.0) == "stopped_fazenda"        # dwell is 10 s: no departure
    assert d.out[1][1] == 1.0                                         # stop_now held
    d.seq.request("cancel")
    assert d.tick(LINE.fazenda_m, 0.0, segment=3.0) == "fg_pull"


def test_an_immediate_request_during_the_dwell_blocks_the_departure_until_cancel():
    d = _Drive()
    d.to_braking()
    assert d.rest(LINE.fazenda_m) == "stopped_fazenda"
    d.seq.request("immediate")
    assert d.rest(LINE.fazenda_m, 30.0) == "stopped_fazenda"
    d.seq.request("cancel")
    assert d.tick(LINE.fazenda_m, 0.0, segment=3.0) == "fg_pull"


def test_an_immediate_request_before_the_start_blocks_the_start():
    d = _Drive()
    d.seq.request("immediate")
    assert d.tick(0.0, 0.0, segment=3.0, n=20) == "waiting"
    d.seq.request("cancel")
    assert d.tick(0.0, 0.0, segment=3.0) == "gf_pull"


# -- arrival only inside the window, else missed_stop with a fault and a recovery creep ---------

def test_a_stop_far_from_the_station_is_a_missed_stop_with_a_fault_not_an_arrival():
    d = _Drive()
    d.to_braking()
    assert d.rest(353.0) == "missed_stop"
    assert "missed_stop" in d.seq.fault_text and "302.00 m short of Fazenda" in d.seq.fault_text


@pytest.mark.parametrize("stop_x,phase", [(LINE.fazenda_m + 0.4, "fg_pull"),
                                          (LINE.fazenda_m - 0.4, "gf_push")])
def test_a_missed_stop_creeps_to_the_station_at_the_creep_speed(stop_x, phase):
    d = _Drive(missed_stop_wait_s=2.0, creep_speed_mps=0.3)
    d.to_braking()
    assert d.rest(stop_x, 1.5) == "missed_stop"
    past = stop_x > LINE.fazenda_m
    assert f"0.40 m {'past' if past else 'short of'} Fazenda" in d.seq.fault_text
    assert d.rest(stop_x, 2.0) == phase                               # the creep, towards the station
    target, stop_now, v_lim = d.out[1]
    assert target == LINE.fazenda_m and stop_now == 0.0 and v_lim == 0.3
    # the creep's approach, then at rest inside the window: the arrival
    assert d.tick(LINE.fazenda_m + (0.1 if past else -0.1), 0.2 * (-1 if past else 1), segment=2.0) \
        == ("fg_braking" if past else "gf_braking")
    assert d.rest(LINE.fazenda_m + 0.05) == "stopped_fazenda"
    assert d.out[1][2] == 0.0                                         # no creep limit any more


def test_stop_verdict_reads_along_the_direction_of_travel():
    """Towards Gasometro (-x) a stop below the station is past it, one above it short of it:
    the verdict is the error signed along the travel, on either leg."""
    g, f = LINE.gasometro_m, LINE.fazenda_m
    assert stop_verdict(g - 0.4, g, -1.0, "Gasometro") == "0.40 m past Gasometro"
    assert stop_verdict(g + 3.0, g, -1.0, "Gasometro") == "3.00 m short of Gasometro"
    assert stop_verdict(f + 0.4, f, 1.0, "Fazenda") == "0.40 m past Fazenda"
    assert stop_verdict(f - 3.0, f, 1.0, "Fazenda") == "3.00 m short of Fazenda"


def test_a_missed_stop_creeps_at_most_max_creeps_times():
    """Every creep ends outside the window again: after max_creeps (2) creeps the vehicle stays
    in missed_stop (the fault stands) instead of creeping a third time."""
    d = _Drive(missed_stop_wait_s=1.0, max_creeps=2)
    d.to_braking()
    x = LINE.fazenda_m + 0.8
    assert d.rest(x, 1.5) == "missed_stop"
    for k in range(2):
        assert d.rest(x, 1.0) == "fg_pull", k                      # creep k + 1, back towards it
        x -= 0.1
        assert d.tick(x, -0.2, segment=2.0) == "fg_braking"
        assert d.rest(x, 1.5) == "missed_stop"
    assert d.rest(x, 10.0) == "missed_stop"
    assert "missed_stop" in d.seq.fault_text


def test_exhausted_recovery_creeps_are_said_in_the_fault_and_a_cancel_allows_as_many_again():
    """After the last creep ends outside the window too, the fault says the vehicle stays (not
    silence, as when the creeps ran out unnoticed); a cancel request clears that part and the
    creeps start again."""
    d = _Drive(missed_stop_wait_s=1.0, max_creeps=1)
    d.to_braking()
    x = LINE.fazenda_m - 0.71
    assert d.rest(x, 1.5) == "missed_stop"
    assert d.seq.creeps_left == 1 and "exhausted" not in d.seq.fault_text
    assert d.rest(x, 1.0) == "gf_push"                                  # the one creep
    assert d.tick(x, 0.0, segment=2.0) == "gf_braking"
    assert d.rest(x, 1.5) == "missed_stop"
    assert d.seq.creeps_left == 0
    assert d.seq.fault_text == ("missed_stop: stopped 0.71 m short of Fazenda at 654.29 m (arrival "
                                "window +-0.3 m); recovery creeps exhausted (1 of max_creeps 1): "
                                "the vehicle stays here until a cancel request")
    assert d.rest(x, 10.0) == "missed_stop"
    d.seq.request("cancel")
    assert d.seq.creeps_left == 1 and "exhausted" not in d.seq.fault_text
    assert d.tick(x, 0.0, segment=3.0) == "gf_push"


def test_a_creeps_reference_waits_for_a_vehicle_that_has_not_moved_yet():
    """A 0.71 m creep at 0.3 m/s (the set-point's speed limit): while the vehicle stands (a Vp1
    of 5 s stroke still opening) the reference does not enter its approach (segment 2), which
    would hand the vehicle to the brakes 0.71 m short, as it did; with the vehicle 0.1 m
    (CREEP_APPROACH_LAG_M) from the approach's start it goes on into it. The same short leg
    without a speed limit is a leg like any other: its reference is not held."""
    x0, target = LINE.fazenda_m - 0.71, LINE.fazenda_m
    at_rest = {"position_m": x0, "speed_mps": 0.0, "p1al_pa": 0.0, "p2al_pa": 0.0}

    def segments(tc, limit, n, meas=at_rest):
        out = []
        for _ in range(n):
            out.append(tc.update(tc_t[0], "gf_push", (target, 0.0, limit), meas)[0][4])
            tc_t[0] += DT
        return out
    tc_t = [0.0]
    tc = TrajectoryController(ProfileLimits())
    assert max(segments(tc, 0.3, 200)) < 2.0                            # 10 s at rest
    x_approach = tc.profile.sample(tc.profile.segment_start_s(2))[0]
    assert x0 < x_approach < target
    assert max(segments(tc, 0.3, 20, dict(at_rest, position_m=x_approach - 0.15,
                                          speed_mps=0.16))) < 2.0
    assert 2.0 in segments(tc, 0.3, 20, dict(at_rest, position_m=x_approach - 0.05,
                                             speed_mps=0.16))
    tc_t = [0.0]
    assert max(segments(TrajectoryController(ProfileLimits()), 0.0, 200)) >= 2.0


def test_the_ppu_inverts_past_the_junction_by_the_same_distance_on_both_legs():
    """closed_loop.inversion_after_ppu_m (1.5 m) past the PPU junction in the direction of
    travel: towards Gasometro that is below ppu_m, not above."""
    d = _Drive()
    ppu, after = LINE.ppu_m, d.seq.c.inversion_after_ppu_m
    assert d.tick(0.0, 0.0) == "gf_pull"
    assert d.tick(ppu + after - 0.1, 12.0) == "gf_pull"
    assert d.tick(ppu + after + 0.1, 12.0) == "gf_push"
    assert d.tick(600.0, 10.0, segment=2.0) == "gf_braking"
    assert d.rest(LINE.fazenda_m) == "stopped_fazenda"
    assert d.rest(LINE.fazenda_m, 10.0) == "fg_pull"
    assert d.tick(ppu + 0.5 * after, -12.0) == "fg_pull"
    assert d.tick(ppu - after + 0.1, -12.0) == "fg_pull"
    assert d.tick(ppu - after - 0.1, -12.0) == "fg_push"


def test_a_resume_past_the_station_moves_back_towards_it():
    """An immediate stop during the creep back from an overshoot, then cancel: the resume moves
    towards the station (fg), not on in the leg's direction."""
    d = _Drive(missed_stop_wait_s=1.0)
    d.to_braking()
    assert d.rest(LINE.fazenda_m + 0.8, 1.5) == "missed_stop"
    assert d.rest(LINE.fazenda_m + 0.8, 1.0) == "fg_pull"
    d.seq.request("immediate")
    assert d.tick(LINE.fazenda_m + 0.6, -0.2, segment=2.0) == "fg_braking"
    assert d.rest(LINE.fazenda_m + 0.5) == "stopped_line"
    d.seq.request("cancel")
    assert d.tick(LINE.fazenda_m + 0.5, 0.0, segment=3.0) == "fg_pull"


def test_a_stop_inside_the_window_is_an_arrival():
    d = _Drive()
    d.to_braking()
    assert d.rest(LINE.fazenda_m + 0.29) == "stopped_fazenda" and d.seq.fault_text == ""


# -- a reference inconsistent with the phase is rejected ---------------------------------------

def test_a_braking_segment_far_from_the_target_is_rejected():
    d = _Drive()
    d.tick(0.0, 0.0)
    assert d.tick(LINE.ppu_m - 130.0, 12.0, segment=2.0) == "gf_pull"   # 362 m at 12 m/s
    assert d.seq.rejected and "segment 2" in d.seq.rejected
    assert d.tick(LINE.ppu_m + 5.0, 12.0) == "gf_push"
    assert d.tick(580.0, 12.0, segment=2.0, ref_target=300.0) == "gf_push"   # another target
    assert d.tick(580.0, 12.0, segment=2.0) == "gf_braking"               # 75 m at 12 m/s: fine


# -- set-points: on the line and consistent, re-plans from the measured state -------------------

def _cruise(ctl, target=LINE.fazenda_m, until_x=300.0):
    """Tick the controller on a vehicle that follows its reference exactly, until x >= until_x."""
    t, x, v = 0.0, 0.0, 0.0
    ref = None
    while x < until_x:
        ref, _ = ctl.update(t, "gf_push" if x > LINE.ppu_m else "gf_pull", (target, 0.0),
                            {"position_m": x, "speed_mps": v, "p1al_pa": 1.2e5, "p2al_pa": 1.0e5})
        x, v = ref[0], ref[1]
        t += DT
    return t, x, v


def test_a_re_plan_during_cruise_starts_from_the_measured_speed():
    ctl = TrajectoryController(ProfileLimits(), None, AeromovelParams())
    t, x, v = _cruise(ctl)
    assert v == pytest.approx(12.0, abs=1e-6)
    ref, _ = ctl.update(t, "gf_pull", (600.0, 0.0),
                        {"position_m": x, "speed_mps": v, "p1al_pa": 1.2e5, "p2al_pa": 1.0e5})
    assert ref[1] == pytest.approx(v, abs=0.1) and ref[0] == pytest.approx(x, abs=0.7)
    assert ref[3] == 600.0


@pytest.mark.parametrize("setpoint,why", [((LINE.fazenda_m + 20.0, 0.0), "outside the line"),
                                          ((LINE.gasometro_m - 5.0, 0.0), "outside the line"),
                                          ((400.0, 0.5), "stop_now")])
def test_a_set_point_off_the_line_or_not_0_1_is_rejected(setpoint, why):
    from aeromovel_twin.control.trajectory import setpoint_problem
    problem = setpoint_problem(setpoint, LINE)
    assert problem is not None and why in problem
    assert setpoint_problem((LINE.fazenda_m, 1.0), LINE) is None
    assert setpoint_problem((LINE.fazenda_m, 0.0, 0.3), LINE) is None


# -- on the graph -------------------------------------------------------------------------------

def _graph_with(publish, duration_s, sets=()):
    """The closed-loop graph with an operator node whose timer calls ``publish(t_s, pub)``."""
    b = build_local("aeromovel_closed_loop", sets=list(sets), log_stream=io.StringIO())
    op = b.graph.create_node("operator")
    clock = op.get_clock()
    pubs = {}

    def pub(cls, topic, data):
        if (cls, topic) not in pubs:
            pubs[(cls, topic)] = op.create_publisher(cls, topic, 10)
        pubs[(cls, topic)].publish(cls(data=data))
    op.create_timer(DT, lambda: publish(clock.now().nanoseconds * 1e-9, pub))
    phases = []
    b.graph.add_listener(lambda topic, msg, t: phases.append((t * 1e-9, msg.data))
                         if not phases or phases[-1][1] != msg.data else None, topics=[T.PHASE])
    b.faults = []
    b.graph.add_listener(lambda topic, msg, t: b.faults.append((t * 1e-9, msg.data))
                         if not b.faults or b.faults[-1][1] != msg.data else None, topics=[T.TRIP_FAULT])
    b.run(duration_s)
    return b, phases


def test_a_set_point_with_stop_now_one_half_does_not_stop_the_vehicle_between_stations():
    def publish(t, pub):
        if abs(t - 30.0) < 1e-6:
            pub(Float64MultiArray, T.TRIP_SETPOINT, [LINE.fazenda_m, 0.5])
    b, phases = _graph_with(publish, 90.0)
    x = b.instances["aeromovel_plant"]._good["position_m"]
    assert abs(x - LINE.fazenda_m) <= 0.30 and phases[-1][1] == "stopped_fazenda"
    warns = [r for r in b.graph.logs if r[1] == "WARN" and T.TRIP_SETPOINT in r[3]]
    assert warns and "stop_now" in warns[0][3]


def test_a_target_past_the_pipe_end_is_rejected_on_the_graph():
    def publish(t, pub):
        if abs(t - 20.0) < 1e-6:
            pub(Float64MultiArray, T.TRIP_SETPOINT, [LINE.pipe_end_fazenda_m + 10.0, 0.0])
    b, phases = _graph_with(publish, 90.0)
    assert abs(b.instances["aeromovel_plant"]._good["position_m"] - LINE.fazenda_m) <= 0.30
    warns = [r for r in b.graph.logs if r[1] == "WARN" and T.TRIP_SETPOINT in r[3]]
    assert warns and "outside the line" in warns[0][3]


def test_a_single_reference_with_segment_2_does_not_latch_braking_at_362_m():
    sent = []

    def publish(t, pub):
        x = b_ref[0].instances["aeromovel_plant"]._good["position_m"] if b_ref else 0.0
        if not sent and x >= 362.0:
            sent.append(t)
            pub(Float64MultiArray, T.TRAJECTORY_REFERENCE, [x, 12.0, 0.0, LINE.fazenda_m, 2.0])
    b_ref = []
    b = build_local("aeromovel_closed_loop", log_stream=io.StringIO())
    b_ref.append(b)
    op = b.graph.create_node("operator")
    clock = op.get_clock()
    pub_ = op.create_publisher(Float64MultiArray, T.TRAJECTORY_REFERENCE, 10)
    op.create_timer(DT, lambda: publish(clock.now().nanoseconds * 1e-9,
                                        lambda cls, topic, data: pub_.publish(cls(data=data))))
    b.run(90.0)
    assert sent
    assert abs(b.instances["aeromovel_plant"]._good["position_m"] - LINE.fazenda_m) <= 0.30
    warns = [r for r in b.graph.logs if r[1] == "WARN" and r[2] == "aeromovel_trip_sequencer"]
    assert warns and "segment 2" in warns[0][3]


def test_a_stop_request_of_the_wrong_message_type_is_a_warning_not_an_abort():
    def publish(t, pub):
        if abs(t - 10.0) < 1e-6:
            pub(Float64, T.STOP_REQUEST, 1.0)
    b, phases = _graph_with(publish, 90.0)
    assert phases[-1][1] == "stopped_fazenda"
    warns = [r for r in b.graph.logs if r[1] == "WARN" and T.STOP_REQUEST in r[3]]
    assert warns and "std_msgs/msg/String" in warns[0][3]


#: a missed stop: the ambient 3 kPa below the controllers' fixed model (the estimates off)
MISSED_STOP_SETS = ["aeromovel_plant.vehicle.mass_kg=5620.0",
                    "aeromovel_plant.gas.atmospheric_pressure_pa=98325.0",
                    "aeromovel_trajectory_controller.ambient.enabled=0",
                    "aeromovel_brake_controller.ambient.enabled=0"]


def test_a_missed_stop_on_the_graph_is_a_fault_then_a_creep_into_the_window():
    """The empty vehicle with the ambient 3 kPa below the controllers' model (their ambient
    estimates off: control.ambient, which otherwise takes it at the start) overruns Fazenda:
    the sequencer declares missed_stop, publishes the fault, creeps back and arrives inside
    +-0.30 m."""
    summary, rec = run_graph(sets=MISSED_STOP_SETS, duration_s=220.0)
    phases = [p for k, p in enumerate(rec["phase"]) if k == 0 or rec["phase"][k - 1] != p]
    assert phases[:7] == ["", "gf_pull", "gf_push", "gf_braking", "missed_stop", "fg_pull",
                          "fg_braking"] and phases[7] == "stopped_fazenda"
    i = rec["phase"].index("stopped_fazenda")
    assert abs(rec["x"][i] - LINE.fazenda_m) <= 0.30 and abs(rec["v"][i]) < 0.05
    assert any("missed_stop" in r[3] for r in rec["logs"] if r[1] == "WARN")
    # one leg to Fazenda in the summary, ending inside the window (the creep is part of it)
    legs = [l for l in summary["legs"] if l["to"] == "Fazenda"]
    assert len(legs) == 1 and abs(legs[0]["stop_error_m"]) <= 0.30


def test_the_missed_stop_fault_is_published_and_cleared_at_the_arrival():
    b, phases = _graph_with(lambda t, pub: None, 220.0, sets=MISSED_STOP_SETS)
    texts = [text for _, text in b.faults]
    assert texts[0] == "" and texts[1].startswith("missed_stop: stopped ") \
        and "past Fazenda" in texts[1] and texts[2:] == [""]
    t_fault, t_clear = b.faults[1][0], b.faults[2][0]
    assert [p for t, p in phases if t_fault - 1e-9 <= t <= t_clear + 1e-9][0] == "missed_stop"
    assert [p for t, p in phases if t >= t_clear - 1e-9][0] == "stopped_fazenda"


def test_resuming_after_a_line_stop_onto_a_short_leg_arrives_inside_the_window():
    summary, rec = run_graph(requests=[(51.0, "immediate"), (64.0, "cancel")], duration_s=110.0)
    stops = summary["legs"]
    assert 30.0 < LINE.fazenda_m - stops[0]["stop_position_m"] < 60.0     # a short leg is left
    i = rec["phase"].index("stopped_fazenda")
    assert abs(rec["x"][i] - LINE.fazenda_m) <= 0.30


def _true_slip(rec):
    """Per tick, the largest slip (4) of the trucks from the TRUE speeds (floor 0.3 m/s)."""
    r = AeromovelParams().vehicle.wheel_radius_m
    v = rec["v"][:, None]
    u = rec["w"] * r
    return (np.abs(v - u) / np.maximum(np.maximum(np.abs(v), np.abs(u)), 0.3)).max(axis=1)


def test_wheel_slide_at_departure_is_detected_and_limited():
    """The empty vehicle on mu 0.015: the unpowered wheels cannot follow 1 m/s^2 (their adhesion
    caps their angular acceleration): without the limiter (slide_slip 0, the previous behaviour)
    the slip grows to 0.38; with it the trajectory controller sees the measured slip, warns, and
    lowers the commanded acceleration: the slip peaks at ~0.2 at departure and is held near the
    threshold (0.1 filtered) for the rest of the acceleration; the stop is still on target."""
    base = ["aeromovel_plant.vehicle.mass_kg=5620.0", "aeromovel_plant.adhesion.friction_coefficient=0.015"]
    off, rec_off = run_graph(sets=base + ["aeromovel_trajectory_controller.cascade.slide_slip=0.0"],
                             duration_s=80.0)
    assert _true_slip(rec_off).max() > 0.3
    summary, rec = run_graph(sets=base, duration_s=80.0)
    slip = _true_slip(rec)
    assert slip.max() <= 0.25 and slip[rec["t"] >= 5.0].max() <= 0.15
    warns = [r for r in rec["logs"] if r[1] == "WARN" and "wheel slide" in r[3]]
    assert warns and warns[0][0] * 1e-9 < 5.0
    leg = summary["legs"][0]
    assert abs(leg["stop_error_m"]) <= 0.05 and leg["max_abs_jerk_mps3"] <= 1.0


def test_no_wheel_slide_is_reported_on_the_nominal_trip(closed_loop_runs):
    summary, rec = closed_loop_runs[10922.0]          # run_graph(): the shipped mass, 10922 kg
    assert not [r for r in rec["logs"] if "wheel slide" in r[3]]
    assert _true_slip(rec).max() < 0.01


def test_a_braking_segment_far_from_the_target_is_rejected_on_the_return_leg_too():
    """The mirror of the outbound case: on the fg leg the distance left to Gasometro is counted
    along the travel (-x). A segment 2 375 m before the station at 12 m/s is rejected (a stop at
    0.5 m/s^2 needs 12^2 / (2 0.5) + 5 = 149 m); one 80 m before it is accepted."""
    d = _Drive()
    d.to_braking()
    assert d.rest(LINE.fazenda_m) == "stopped_fazenda"
    assert d.tick(LINE.fazenda_m, 0.0, segment=3.0, n=int(round(10.0 / DT)) + 1) == "fg_pull"
    assert d.tick(LINE.ppu_m - 5.0, -12.0) == "fg_push"
    assert d.tick(LINE.gasometro_m + 375.0, -12.0, segment=2.0) == "fg_push"
    assert d.seq.rejected and "375.0 m left" in d.seq.rejected and "149.0 m" in d.seq.rejected
    assert d.tick(LINE.gasometro_m + 80.0, -12.0, segment=2.0) == "fg_braking"


def _sequencer_node_rearms(brake_alive_until_s, run_s=4.0):
    """The closed-loop sequencer node alone on a local graph, the vehicle at rest at 200 m, a plant
    fault reported for the first 0.3 s; the trajectory reference fresh every tick, the brake
    controller's mass estimate until ``brake_alive_until_s``. The times [s] of its re-arms."""
    from array import array

    from twin_runtime.backends.local import LocalGraph
    from aeromovel_twin.nodes.trip_sequencer import TripSequencerNode

    g = LocalGraph(log_stream=io.StringIO())
    TripSequencerNode(g.create_node("aeromovel_trip_sequencer", parameters={"mode": "closed_loop"}))
    drv = g.create_node("driver")
    pubs = {k: drv.create_publisher(cls, topic, 10) for k, cls, topic in (
        ("x", Float64, T.MEASURED_POSITION), ("v", Float64, T.MEASURED_SPEED),
        ("ref", Float64MultiArray, T.TRAJECTORY_REFERENCE), ("m", Float64, T.MASS_ESTIMATE),
        ("status", String, T.PLANT_STATUS))}

    def tick():
        t = drv.get_clock().now().nanoseconds * 1e-9
        pubs["x"].publish(Float64(data=200.0))
        pubs["v"].publish(Float64(data=0.0))
        pubs["ref"].publish(Float64MultiArray(data=array("d", [200.0, 0.0, 0.0, LINE.fazenda_m, 1.0])))
        if t <= brake_alive_until_s:
            pubs["m"].publish(Float64(data=11500.0))
        pubs["status"].publish(String(data="fault: test" if t < 0.3 else "ok"))
    drv.create_timer(DT, tick)
    rearms = []
    g.add_listener(lambda topic, msg, t_ns: rearms.append(t_ns * 1e-9)
                   if topic == T.PLANT_REARM and msg.data else None)
    g.run(int(run_s * 1e9))
    return rearms


def test_the_sequencer_node_re_arms_only_while_both_controllers_are_alive():
    """A re-arm needs both controllers' last messages younger than closed_loop.alive_timeout_s
    (0.5 s): with both alive it comes once, stop_hold_s and rearm_after_s (1 s each, counted
    together) after the safe stop, which the fault's first message (0.05 s) starts within two
    ticks; with the brake controller silent since 0.5 s none comes, however fresh the trajectory
    reference."""
    both = _sequencer_node_rearms(brake_alive_until_s=10.0)
    assert len(both) == 1 and 1.0 + DT < both[0] <= 1.0 + 4 * DT
    assert _sequencer_node_rearms(brake_alive_until_s=0.5) == []
