"""The independent overspeed / end-of-line protection (ATP, issue 22 item 5) and the plant's emergency
brake: the braking curve (ATP1) against the stopping distance it promises, the latch and its
standstill-only reset, the normal closed-loop round trip never tripping it (with its margin), a
faulty controller (the brake controller lost on the approach; a target past the buffer) stopped
before the buffer, read back from the bag with rosbags, and the emergency brake holding against
every command while latched."""
import io
import math
from pathlib import Path

import numpy as np
import pytest

from aeromovel_twin import topics as T
from aeromovel_twin.control.atp import ATP, ATPParams, permitted_speed
from aeromovel_twin.model.params import AeromovelParams, LineParams
from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.watchdog import EmergencyBrake

LINE = LineParams()
P = AeromovelParams()
FACE_G = LINE.pipe_end_gasometro_m + P.vehicle.buffer_length_m     # -2.25 m
FACE_F = LINE.pipe_end_fazenda_m - P.vehicle.buffer_length_m       # 951.75 m
EMPTY, LOADED = 5620.0, 11500.0
CONTROLLERS = ("aeromovel_trip_sequencer", "aeromovel_trajectory_controller",
               "aeromovel_brake_controller")
#: the controllers' line says Gasometro is 3 m further: their target lies past the buffer face,
#: and the sequencer's supervision (targets on the line) is bypassed by the wrong line itself
PAST_END = [f"{n}.line.gasometro_m=-3.0" for n in CONTROLLERS]


# --- the curve ---------------------------------------------------------------------------------
@pytest.mark.parametrize("a, t_r", [(1.0, 0.5), (0.3, 0.0), (2.0, 1.5)])
def test_permitted_speed_stops_the_run_on_and_the_braking_within_the_distance(a, t_r):
    for D in (0.01, 0.5, 3.0, 40.0, 700.0):
        v = permitted_speed(D, a, t_r)
        # independent: the positive root of v^2 / (2a) + t_r v - D = 0 (numpy's eigenvalue roots)
        root = max(np.roots([1.0 / (2.0 * a), t_r, -D]).real)
        assert v == pytest.approx(root, rel=1e-9)
        # and the kinematics: run on t_r at v, then brake at a (exact for constant deceleration)
        assert v * t_r + v * v / (2.0 * a) == pytest.approx(D, rel=1e-9)
        if t_r == 0.0:
            assert v == pytest.approx(math.sqrt(2.0 * a * D), rel=1e-12)
    assert permitted_speed(0.0, a, t_r) == 0.0 and permitted_speed(-1.0, a, t_r) == 0.0


def test_curve_ends_at_the_buffer_faces_minus_the_margin():
    atp = ATP(ATPParams(margin_m=0.5), LINE)
    assert (atp.face_g, atp.face_f) == (pytest.approx(FACE_G), pytest.approx(FACE_F))
    assert atp.curve(FACE_G + 0.5, -1)[0] == 0.0 and atp.curve(FACE_F - 0.5, +1)[0] == 0.0
    v, d = atp.curve(100.0, -1)
    assert d == pytest.approx(100.0 - FACE_G)
    assert v == pytest.approx(permitted_speed(d - 0.5, 1.0, 0.5))
    # moving away from a buffer, the one ahead counts
    assert atp.curve(1.0, +1)[1] == pytest.approx(FACE_F - 1.0)


def test_a_violation_latches_the_trip_and_only_a_reset_at_standstill_clears_it():
    atp = ATP(ATPParams(), LINE)
    v_trip = atp.trip_speed(*atp.curve(20.0, -1))
    assert atp.step(20.0, -(v_trip - 0.01)) is None and not atp.tripped      # inside the tolerance
    reason = atp.step(20.0, -(v_trip + 0.01))
    assert reason.startswith("end_of_line:") and "Gasometro" in reason and atp.tripped
    assert atp.step(20.0, -1.0) is None and atp.tripped and atp.fault == reason   # latched, once
    assert atp.status[3] == 1.0
    assert not atp.reset(-0.5) and atp.tripped                                   # not at speed
    assert atp.reset(0.0) and not atp.tripped and atp.fault == ""
    assert atp.step(300.0, 13.6).startswith("overspeed:")                         # the line limit
    assert atp.step(math.nan, 0.0) is None                                        # no reading


@pytest.mark.parametrize("d", [0.55, 0.8, 1.0, 1.5, 2.0, 5.0])
def test_a_trip_at_the_trip_speed_stops_before_the_buffer_face(d):
    """(ATP2): near the buffer the tolerance is capped, so that a vehicle tripping just above the
    trip speed, running on for t_r and braking at a_ebd, stops before the face (its stopping
    distance v t_r + v^2 / 2a, the kinematics of (ATP1) worked out by hand)."""
    p = ATPParams()
    atp = ATP(p, LINE)
    x = FACE_G + d
    v_perm, dist = atp.curve(x, -1)
    v = atp.trip_speed(v_perm, dist)
    assert v <= v_perm + p.speed_tolerance_mps + 1e-12
    assert v * p.reaction_time_s + v * v / (2.0 * p.a_ebd_mps2) <= d + 1e-9
    assert atp.step(x, -0.999 * v) is None and atp.step(x, -1.001 * v) is not None


def test_a_creep_inside_the_margin_trips_and_standstill_there_does_not():
    """The curve permits nothing inside the margin: a creep towards the buffer there trips (a
    slow recovery creep after a reset would otherwise reach the face under the tolerance),
    standing still or moving away does not."""
    p = ATPParams()
    x = FACE_G + 0.4 * p.margin_m
    assert ATP(p, LINE).step(x, 0.0) is None
    assert ATP(p, LINE).step(x, +0.3) is None                    # away from the Gasometro buffer
    reason = ATP(p, LINE).step(x, -0.05)
    assert reason.startswith("end_of_line: moving at 0.05 m/s inside the 0.5 m margin")


def test_plant_emergency_latch_ignores_a_release_and_overrides_the_commands():
    eb = EmergencyBrake(P.brake.max_pressure_pa, 0.01, 0.1)
    u = Inputs(vp1=1.0, va1=1.0, va2=0.5, ppu_mode="push", blower_speed_radps=180.0,
               brake_pressure_pa=0.0)
    assert not eb.demand(False) and not eb.latched
    assert eb.demand(True) and eb.latched and not eb.demand(True)
    assert not eb.demand(False) and eb.latched                 # a release is ignored
    applied = eb.inputs(u, 5.0)
    assert (applied.vp1, applied.vp2, applied.va1, applied.va2) == (0.0, 0.0, 0.0, 0.0)
    assert applied.brake_pressure_pa == P.brake.max_pressure_pa
    assert (applied.ppu_mode, applied.blower_speed_radps) == ("push", 180.0)
    # at the first stop both atmospheric valves open (latched), Vp1 stays closed
    vented = eb.inputs(u, 0.05)
    assert (vented.vp1, vented.va1, vented.va2) == (0.0, 1.0, 1.0) and eb.inputs(u, 1.0) is vented
    assert not eb.reset(0.2) and eb.latched                    # not at speed
    assert eb.reset(0.005) and not eb.latched


# --- the closed loop ------------------------------------------------------------------------------
def _run(sets=(), stop_nodes=(), rogue=False, force_at=None):
    """The closed-loop graph on the local backend; per tick the true plant outputs and the inputs
    the plant applies; the ATP's status and faults. ``rogue``: from the trip on, a node publishes
    a release, full propulsion and no brake every tick; an operator resets the ATP and the plant
    1 s after the trip (at speed) and 20 s after it (at rest). ``force_at`` (x_m, direction): a
    test node demands the emergency brake from where the vehicle passes x_m moving that way."""
    from twin_runtime.graph import build_local
    from twin_runtime.msg import Bool, Float64, String

    b = build_local("aeromovel_closed_loop", sets=list(sets), log_stream=io.StringIO())
    for name, t in stop_nodes:
        b.graph.remove_node_at(name, float(t))
    plant = b.instances["aeromovel_plant"]
    rec = {k: [] for k in ("t", "x", "v", "buffer", "p1", "p2", "brake", "vp1", "u_vp1",
                           "u_va1", "u_va2", "u_brake", "latched")}
    status, faults = [], []
    if rogue:
        op = b.graph.create_node("rogue")
        pubs = {"eb": op.create_publisher(Bool, T.ATP_EMERGENCY_BRAKE, 10),
                "reset": op.create_publisher(Bool, T.ATP_RESET, 10),
                "vp1": op.create_publisher(Float64, T.COMMANDS["vp1"], 10),
                "va1": op.create_publisher(Float64, T.COMMANDS["va1"], 10),
                "brake": op.create_publisher(Float64, T.COMMANDS["brake_pressure_pa"], 10),
                "mode": op.create_publisher(String, T.COMMANDS["ppu_mode"], 10)}
        clk = op.get_clock()
        sent = set()

        def act():
            trips = [t for t, f in faults if f]
            if not trips:
                return
            dt = clk.now().nanoseconds * 1e-9 - trips[0]
            if dt < 15.0:
                pubs["eb"].publish(Bool(data=False))
                pubs["vp1"].publish(Float64(data=1.0))
                pubs["va1"].publish(Float64(data=1.0))
                pubs["brake"].publish(Float64(data=0.0))
                pubs["mode"].publish(String(data="push"))
            for when in (1.0, 20.0):
                if dt >= when and when not in sent:
                    sent.add(when)
                    pubs["reset"].publish(Bool(data=True))
        op.create_timer(0.05, act)

    if force_at is not None:
        fn = b.graph.create_node("force")
        eb = fn.create_publisher(Bool, T.ATP_EMERGENCY_BRAKE, 10)
        forced = []

        def force():
            o = plant._good
            x0, sgn = force_at
            if not forced and o["speed_mps"] * sgn > 1.0 and (o["position_m"] - x0) * sgn >= 0.0:
                forced.append((o["position_m"], o["speed_mps"]))
                faults.append((plant.t_ns * 1e-9, "forced"))
            if forced:
                eb.publish(Bool(data=True))
        fn.create_timer(0.05, force)

    phases, rearms = [], []

    def on(topic, msg, t_ns):
        if topic == T.PHASE:
            if not phases or phases[-1][1] != msg.data:
                phases.append((t_ns * 1e-9, msg.data))
        elif topic == T.PLANT_REARM:
            rearms.append(t_ns * 1e-9)
        elif topic == T.CLOCK:
            o, u = plant._good, plant.u
            for key, val in (("t", t_ns * 1e-9), ("x", o["position_m"]), ("v", o["speed_mps"]),
                             ("buffer", o["buffer_force_n"]), ("p1", o["p1al_pa"]),
                             ("p2", o["p2al_pa"]), ("brake", o["brake_pressure_pa"]),
                             ("vp1", o["vp1_position"]), ("u_vp1", u.vp1), ("u_va1", u.va1),
                             ("u_va2", u.va2), ("u_brake", u.brake_pressure_pa),
                             ("latched", plant.emergency.latched)):
                rec[key].append(val)
        elif topic == T.ATP_STATUS:
            status.append([t_ns * 1e-9, *msg.data])
        else:
            faults.append((t_ns * 1e-9, str(msg.data)))
    b.graph.add_listener(on, topics=[T.CLOCK, T.ATP_STATUS, T.ATP_FAULT, T.PHASE, T.PLANT_REARM])
    b.run(None)
    rec = {k: np.array(v) for k, v in rec.items()}
    rec["phases"], rec["rearms"] = phases, rearms       # (t, phase) on change; re-arm times
    return b.summary_result(), rec, np.array(status), faults


@pytest.fixture(scope="module")
def nominal():
    return {m: _run([f"aeromovel_plant.vehicle.mass_kg={m}",
                     "aeromovel_plant.adhesion.friction_coefficient=0.015"]) for m in (EMPTY, LOADED)}


@pytest.mark.parametrize("mass", (EMPTY, LOADED))
def test_normal_round_trip_never_trips_the_atp_and_stays_below_its_curve(nominal, mass):
    summary, rec, st, faults = nominal[mass]
    assert faults == [(pytest.approx(0.05), "")]                 # "" once: never a fault
    assert not rec["latched"].any() and (st[:, 4] == 0.0).all()
    assert [round(abs(l["stop_error_m"]), 2) <= 0.05 for l in summary["legs"]] == [True, True]
    margin = st[:, 1] - np.abs(st[:, 2])
    i = int(np.argmin(margin))
    print(f"{mass:.0f} kg, mu 0.015: min(v_perm - |v|) = {margin[i]:.3f} m/s at t = {st[i, 0]:.2f} s, "
          f"{st[i, 3]:.2f} m before the buffer, |v| = {abs(st[i, 2]):.2f} m/s")
    assert margin[i] > 0.2            # below the curve itself, not only below curve + tolerance
    # the published curve is (ATP1) at the published distance (the default a, t_r, margin)
    p = ATPParams()
    for row in st[::97]:
        assert row[1] == pytest.approx(permitted_speed(row[3] - p.margin_m, p.a_ebd_mps2,
                                                       p.reaction_time_s), abs=1e-12)


@pytest.mark.parametrize("mass", (EMPTY, LOADED))
def test_brake_controller_lost_on_the_approach_is_stopped_by_the_atp_before_the_buffer(mass):
    """Watchdog off (command_timeout_s 0): the brake controller's loss at 155.7 s (FG cruise,
    150 m from Gasometro) leaves nothing but the ATP between the vehicle and the buffer."""
    _, rec, st, faults = _run([f"aeromovel_plant.vehicle.mass_kg={mass}",
                               "aeromovel_plant.adhesion.friction_coefficient=0.015",
                               "aeromovel_plant.command_timeout_s=0.0"],
                              stop_nodes=[("aeromovel_brake_controller", 155.7)])
    trips = [(t, f) for t, f in faults if f]
    assert len(trips) == 1 and trips[0][1].startswith("end_of_line:") and "Gasometro" in trips[0][1]
    i = int(np.searchsorted(rec["t"], trips[0][0]))
    x_stop = rec["x"][i:].min()
    print(f"{mass:.0f} kg: {trips[0][1]}; lowest x after it {x_stop:.2f} m (buffer face {FACE_G} m); "
          f"chamber pressures {rec['p1'][i:].min():.0f}..{rec['p1'][i:].max():.0f} Pa")
    assert x_stop > FACE_G + 0.5 and np.abs(rec["buffer"]).max() == 0.0
    assert rec["latched"][i + 1:].all()


def test_emergency_brake_holds_against_a_release_and_commands_until_the_reset_at_standstill():
    _, rec, _, faults = _run(PAST_END, rogue=True)
    trips = [t for t, f in faults if f]
    assert trips and (len(trips) == 1 or trips[1] > trips[0] + 20.0)
    t = rec["t"]
    latched = (t > trips[0] + 0.1) & (t < trips[0] + 19.9)
    assert rec["latched"][latched].all()          # neither the release nor the reset at speed
    # both chambers sealed until the first stop (|v| < emergency_vent_speed_mps 0.1), then vented
    k_vent = int(np.argmax(latched & (np.abs(rec["v"]) < 0.1)))
    sealed, vented = latched & (np.arange(t.size) < k_vent), latched & (np.arange(t.size) > k_vent)
    assert sealed.sum() > 10 and (rec["u_vp1"][latched] == 0.0).all()
    assert (rec["u_va1"][sealed] == 0.0).all() and (rec["u_va2"][sealed] == 0.0).all()
    assert (rec["u_va1"][vented] == 1.0).all() and (rec["u_va2"][vented] == 1.0).all()
    assert (rec["u_brake"][latched] == P.brake.max_pressure_pa).all()
    # the actuators follow (no step): Vp1 closed and the brake at its maximum within 2 s
    held = (t > trips[0] + 2.0) & (t < trips[0] + 19.9)
    assert rec["vp1"][held].max() < 1e-3
    assert rec["brake"][held].min() > 0.99 * P.brake.max_pressure_pa
    assert rec["x"][t > trips[0]].min() > FACE_G
    # the reset at rest clears both latches (the controllers then creep on towards their wrong
    # target, and the ATP trips again: once more, from its own reading)
    after = (t > trips[0] + 20.1) & (t < (trips[1] if len(trips) > 1 else math.inf))
    assert after.any() and not rec["latched"][after].any()
    assert [f for tf, f in faults if trips[0] < tf < t[after][-1]][-1] == ""
    # the sequencer holds safe_stop through the latch: a re-arm cannot clear the emergency brake
    # (only the ATP's reset at standstill does), so it re-arms once, after that reset
    during = [ph for tp, ph in rec["phases"] if trips[0] <= tp < trips[0] + 19.9]
    assert "safe_stop" in during and during[during.index("safe_stop"):] == ["safe_stop"], during
    assert [tr for tr in rec["rearms"] if trips[0] < tr < trips[0] + 19.9] == []
    assert len([tr for tr in rec["rearms"] if trips[0] + 20.0 <= tr < t[after][-1]]) == 1


@pytest.mark.parametrize("x0, direction", [(300.0, 1), (10.0, -1)])
def test_emergency_stop_of_the_loaded_vehicle_on_the_least_adhesion_is_inside_the_curve(x0, direction):
    """The guarantee (ATP1) rests on: from any speed, the emergency brake stops the vehicle within
    v t_r + v^2 / (2 a_ebd). Loaded, mu 0.015 (the matrix's worst): at GF cruise and 10 m before
    Gasometro (the ATP itself off: a_ebd at its floor would not trip)."""
    _, rec, _, faults = _run([f"aeromovel_plant.vehicle.mass_kg={LOADED}",
                              "aeromovel_plant.adhesion.friction_coefficient=0.015",
                              "aeromovel_atp.atp.a_ebd_mps2=5.0", "aeromovel_atp.atp.v_max_mps=100.0"],
                             force_at=(x0, direction))
    t_f = [t for t, f in faults if f == "forced"][0]
    i = int(np.searchsorted(rec["t"], t_f))
    x_trip, v_trip = rec["x"][i], rec["v"][i]
    j = i + int(np.argmax(rec["v"][i:] * direction <= 1e-3))       # the first zero of the speed
    dist = abs(rec["x"][j] - x_trip)
    p = ATPParams()
    allowed = abs(v_trip) * p.reaction_time_s + v_trip ** 2 / (2.0 * p.a_ebd_mps2)
    print(f"emergency brake at {x_trip:.2f} m, {v_trip:+.2f} m/s: stopped in {dist:.2f} m "
          f"(ATP1 {allowed:.2f} m, mean {v_trip ** 2 / (2 * dist):.2f} m/s^2)")
    assert rec["latched"][i + 1:j].all() and dist < 0.85 * allowed


def test_target_past_the_buffer_is_stopped_by_the_atp_read_from_the_bag(tmp_path):
    """``pneumatic-twins run aeromovel_closed_loop --record`` with the controllers' line moved:
    the bag (read with rosbags, not the project's reader) has the fault, the demand and the true
    position stopping before the buffer face."""
    from rosbags.highlevel import AnyReader
    from twin_runtime import cli

    bag = tmp_path / "bag"
    args = ["run", "aeromovel_closed_loop", "--quiet", "--record", str(bag)]
    for s in PAST_END:
        args += ["--set", s]
    assert cli.main(args) == 0
    series = {T.ATP_FAULT: [], T.ATP_EMERGENCY_BRAKE: [], T.POSITION: []}
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic in series]
        for c, ts, raw in reader.messages(connections=conns):
            series[c.topic].append((ts * 1e-9, reader.deserialize(raw, c.msgtype).data))
    trips = [(t, f) for t, f in series[T.ATP_FAULT] if f]
    assert len(trips) == 1 and trips[0][1].startswith("end_of_line:")
    t_trip = trips[0][0]
    demand = [(t, d) for t, d in series[T.ATP_EMERGENCY_BRAKE]]
    assert all(d for t, d in demand if t >= t_trip) and not any(d for t, d in demand if t < t_trip)
    x = np.array([x for t, x in series[T.POSITION] if t >= t_trip])
    print(f"{trips[0][1]}; lowest true x after it {x.min():.3f} m (buffer face {FACE_G} m)")
    assert x.min() > FACE_G and abs(x[-1] - x[-20]) < 1e-3        # at rest, short of the buffer
    from aeromovel_twin.analysis.summary import summary_from_bag
    res = summary_from_bag(bag)                  # the run summary names the trip, first
    (ev,) = [e for e in res["events"] if e["name"] == "atp_trip"]
    assert ev["t_s"] == pytest.approx(t_trip, abs=1e-6) and ev["reason"] == trips[0][1]
    assert res["warnings"][0].startswith(f"ATP trip at {t_trip:.2f} s (x = ")
    assert res["warnings"][0].endswith(": " + trips[0][1])
