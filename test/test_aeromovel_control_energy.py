"""Pure-logic tests of the energy side of issue 22: the coordinated mode's blower speed (cascade
mode 2, eq. (18) inverted for the reference's flow with Vp1 at its set opening), the coast in the
profile, the station approach re-planned from the measured state, and the energy floor."""
import io
import math
import os
from dataclasses import replace

import numpy as np
import pytest
import yaml

from aeromovel_twin.analysis.energy_floor import energy_floor
from aeromovel_twin.control.brake import stop_distance
from aeromovel_twin.control.profile import (CRUISE, DECELERATE, ProfileLimits, coast_time_s, plan_approach,
                                            plan_rest_to_rest)
from aeromovel_twin.control.propulsion import CascadeController, CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.model.blower import blower_flow
from aeromovel_twin.model.chambers import head_loss_gain
from aeromovel_twin.model.params import AeromovelParams
from twin_runtime.graph import build_local

PL = AeromovelParams()
PATM = PL.gas.atmospheric_pressure_pa
RT = PL.gas.gas_constant_jpkgk * PL.gas.temperature_k
#: the head-loss gain f / (2 D R T) of eqs. (11), (13) [s^2/m^3], from the plant's parameters
HL = head_loss_gain(PL.chambers.friction_factor, PL.chambers.hydraulic_diameter_m,
                    PL.gas.gas_constant_jpkgk, PL.gas.temperature_k)
#: the wheels' rotational inertia riding along, n J / r^2 (eq. (5) at rolling) [kg]
M_WHEELS_KG = PL.vehicle.n_wheels * PL.vehicle.wheel_inertia_kgm2 / PL.vehicle.wheel_radius_m ** 2
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _mode2(**kw):
    return CascadeController(CascadeParams(mode=2, valve_step=0.0, **kw), PL)


def test_coordinated_blower_speed_passes_the_cruise_flow_with_vp1_at_its_set_opening():
    """At cruise (push, past the inversion window) the blower speed is the one at which eq. (18)
    passes the driving chamber's sweep (eq. (12)) against the rise the reference needs: eq. (1)'s
    pressure over the pistons on the vented chamber's measured pressure, the head loss (11) to the
    junction and the drops (19) of Vp1 at coord_vp1_opening and two PPU valves. Recomputed here
    with the plant's own blower_flow."""
    c = _mode2()
    x, v = 620.0, 12.0
    p_a, p_b = PATM + 300.0, PATM + 1200.0
    ref = (x, v, 0.0)
    cmd = c.step(20.0, "gf_push", ref, x, v, p_b, p_a, PATM + 4000.0, ref)
    w = cmd["blower_speed_radps"]
    dp_ff = c.force_for(0.0, v, x, v, x) / PL.vehicle.piston_area_m2
    p_ch = (p_a + dp_ff) * (1.0 + HL * (x - PL.line.ppu_m) * v * v)
    m = PL.gas.heat_capacity_ratio * p_ch * PL.chambers.pipe_area_m2 * v / (RT * PL.gas.heat_capacity_ratio)
    u = c.p.coord_vp1_opening
    rise = max(p_ch - PATM, dp_ff) + (m / (PL.valves.vp_k_qm * u)) ** 2 + 2.0 * (m / PL.valves.ppu_k_qm) ** 2
    bl = PL.blower
    assert 40.0 < w < 150.0                                   # far below the fixed 180 rad/s
    assert blower_flow(rise, (PATM + rise) / RT, w, bl.mass_flow_max_kgps, bl.pressure_max_pa,
                       bl.omega_max_radps, bl.reference_density_kgpm3) == pytest.approx(m, rel=1e-6)


def test_coordinated_blower_spins_up_for_a_demand_in_the_preview_and_for_the_ppu_inversion():
    """The speed is the higher of the speeds for the reference now and coord_preview_s ahead (an
    acceleration ahead spins the blower up before it), and the full speed from
    coord_inversion_lead_s (2 s at the reference speed) before the PPU junction to
    coord_inversion_trail_s (2 s) after it: pulling at 12 m/s 1.8 s before the junction it is
    full, 2.2 s before it the cruise's (the earlier 3 s window threw that away across Vp1);
    pushing, full 1.8 s after it and the cruise's 2.2 s after it."""
    patm = PATM
    ppu = PL.line.ppu_m
    cases = {"cruise": ("gf_pull", 300.0, (318.0, 12.0, 0.0)),
             "accel ahead": ("gf_pull", 300.0, (318.0, 12.0, 0.15)),
             "1.8 s before the junction": ("gf_pull", ppu - 12.0 * 1.8, (ppu - 3.6 + 18.0, 12.0, 0.0)),
             "2.2 s before the junction": ("gf_pull", ppu - 12.0 * 2.2, (ppu - 12.0 * 0.7, 12.0, 0.0)),
             "1.8 s after the junction": ("gf_push", ppu + 12.0 * 1.8, (ppu + 12.0 * 3.3, 12.0, 0.0)),
             "2.2 s after the junction": ("gf_push", ppu + 12.0 * 2.2, (ppu + 12.0 * 3.7, 12.0, 0.0))}
    speeds = {}
    for label, (phase, x, ahead) in cases.items():
        c = _mode2()
        if phase == "gf_pull":
            p_b, p_a, p_dist = patm - 300.0, patm - 1500.0, patm - 3000.0
        else:
            p_b, p_a, p_dist = patm + 1200.0, patm + 300.0, patm + 3000.0
        cmd = c.step(20.0, phase, (x, 12.0, 0.0), x, 12.0, p_b, p_a, p_dist, ahead)
        speeds[label] = cmd["blower_speed_radps"]
    w_hi = min(CascadeParams().blower_speed_radps, PL.blower.omega_max_radps)
    assert speeds["cruise"] < speeds["accel ahead"] < w_hi
    assert speeds["1.8 s before the junction"] == w_hi == speeds["1.8 s after the junction"]
    assert speeds["2.2 s before the junction"] < w_hi - 30.0
    assert speeds["2.2 s after the junction"] < w_hi - 30.0


def test_coordinated_trim_raises_the_blower_while_vp1_is_asked_beyond_fully_open():
    """Vp1 asked for more than fully open (the chamber far below its target) for 5 s: the trim
    integrates the low-passed wanted opening's excess over coord_vp1_opening and the speed rises."""
    c = _mode2(coord_trim_radps2=5.0)
    x, v = 300.0, 12.0
    ws = []
    for k in range(101):
        t = 20.0 + 0.05 * k
        cmd = c.step(t, "gf_pull", (x, v, 0.0), x, v, PATM - 300.0, PATM - 400.0, PATM - 600.0, (x, v, 0.0))
        ws.append(cmd["blower_speed_radps"])
    assert c._trim > 0.0 and ws[-1] > ws[0] + 5.0


def test_no_catch_up_before_the_approach_only_holds_back_the_feedback_that_accelerates():
    """approach_ahead (the station approach within cascade.approach_preview_s): a vehicle 1 m and
    0.5 m/s behind its cruise reference gets a_cmd = a_ref (0: the approach is planned from the
    measured state, the lag costs no stop accuracy), and without it the outer loop's k_v ev + k_x
    ex; a vehicle ahead of the reference is still held back (a_cmd < 0) either way. FG too (the
    feedback along the travel)."""
    for d in (1.0, -1.0):
        for ahead, ev, ex in ((True, 0.5, 1.0), (False, 0.5, 1.0), (True, -0.5, -1.0)):
            c = _mode2(j_cmd_max_mps3=0.0)
            ref = (d * 400.0, d * 12.0, 0.0)
            _, a_cmd = c.desired_force(20.0, ref, d * (400.0 - ex), d * (12.0 - ev), approach_ahead=ahead)
            want = 0.0 if ahead and ev > 0.0 else d * (c.p.k_v_1ps * ev + c.p.k_x_1ps2 * ex)
            assert a_cmd == pytest.approx(want, abs=1e-12)


def test_profile_coast_is_the_last_of_the_cruise_labelled_as_the_approach():
    """coast_m: the approach (segment 2) begins coast_m / v_max earlier, at the cruise speed, and
    the profile still ends at rest on the target at the same time."""
    lim0 = ProfileLimits(v_max_mps=12.0, d_max_mps2=0.7, jd_max_mps3=0.7)
    lim = ProfileLimits(v_max_mps=12.0, d_max_mps2=0.7, jd_max_mps3=0.7, coast_m=120.0)
    p0, p1 = plan_rest_to_rest(0.0, 0.0, 655.0, lim0), plan_rest_to_rest(0.0, 0.0, 655.0, lim)
    assert p1.segment_start_s(DECELERATE) == pytest.approx(p0.segment_start_s(DECELERATE) - 10.0, abs=1e-9)
    assert p1.duration_s == pytest.approx(p0.duration_s, abs=1e-9)
    x, v, a, seg = p1.sample(p1.segment_start_s(DECELERATE) + 5.0)
    assert seg == DECELERATE and v == pytest.approx(12.0) and a == 0.0
    assert p1.sample(p1.segment_start_s(CRUISE) + 1.0)[3] == CRUISE
    assert p1.end_m == pytest.approx(655.0, abs=1e-6)


@pytest.mark.parametrize("dt_s", [0.25, 0.01])
def test_coast_time_is_the_analytic_coast_at_constant_deceleration_and_the_stop(dt_s):
    """profile.coast_time_s with a constant resistance deceleration c: the coast from u0 until the
    stop at d_max / jd_max needs the distance left, u = u0 - c t, s = u0 t - c t^2 / 2 (solved
    here by bisection), then the jerk-limited stop's a/j + u/a: within one integration step dt_s
    (the coast ends at the first step past the braking curve)."""
    lim = ProfileLimits(v_max_mps=12.0, d_max_mps2=0.7, jd_max_mps3=0.7)
    c, u0, D = 0.08, 12.0, 400.0
    lo, hi = 0.0, u0 / c
    for _ in range(100):
        t = 0.5 * (lo + hi)
        s_, u = u0 * t - 0.5 * c * t * t, u0 - c * t
        lo, hi = (t, hi) if D - s_ > stop_distance(u, 0.7, 0.7) else (lo, t)
    u = u0 - c * lo
    exact = lo + 0.7 / 0.7 + u / 0.7
    got = coast_time_s(100.0, u0, 100.0 + D, lambda x, u: c, lim, dt_s=dt_s)
    assert got == pytest.approx(exact, abs=dt_s)
    # mirrored (an FG leg: negative speed towards a lower target), and a coast that stalls
    assert coast_time_s(500.0, -u0, 500.0 - D, lambda x, u: c, lim, dt_s=dt_s) == pytest.approx(got, abs=1e-9)
    assert coast_time_s(0.0, 3.0, 2000.0, lambda x, u: 0.5, lim) == math.inf


@pytest.mark.parametrize("D", [250.0, 100.0, 90.0])
def test_approach_from_the_measured_state_coasts_when_far_and_ends_at_rest_on_target(D):
    """plan_approach from 12 m/s: with more room than the stop at d_max needs it coasts first for
    (D - stop distance) / u0 at u0; with less it brakes at once, harder than d_max (up to a_max);
    it ends at rest on the target, every piece DECELERATE."""
    lim = ProfileLimits(v_max_mps=12.0, d_max_mps2=0.7, jd_max_mps3=0.7)
    prof = plan_approach(0.0, 100.0, 12.0, 100.0 + D, lim)
    s_stop = stop_distance(12.0, 0.7, 0.7)
    coast = prof.pieces[0][0] if prof.pieces[0][1] == 0.0 else 0.0
    if D > s_stop:
        assert coast == pytest.approx((D - s_stop) / 12.0, rel=1e-9)
    else:
        assert coast == 0.0
        assert max(abs(prof.sample(t)[2]) for t in (0.5 * k for k in range(40))) > 0.7
    assert all(seg == DECELERATE for _, _, seg in prof.pieces)
    assert prof.end_m == pytest.approx(100.0 + D, abs=1e-6)
    assert prof.sample(prof.duration_s - 1e-9)[1] == pytest.approx(0.0, abs=1e-6)


def test_energy_floor_kinetic_part_is_the_kinetic_energy_over_the_blower_efficiency():
    """The floor's kinetic part is, per leg, m_eff v_max^2 / 2 (the sweep through the pipe area A
    for a piston of A_al: times A / A_al) over the blower's efficiency: analytic; the floor grows
    with v_max and the closed loop's default (2.78 kWh measured) is above it."""
    m = 11500.0
    fl = energy_floor(m, 12.0)
    vh = PL.vehicle
    m_eff = m + M_WHEELS_KG
    kin = 2.0 * m_eff * 12.0 ** 2 / 2.0 * PL.chambers.pipe_area_m2 / vh.piston_area_m2 / PL.blower.efficiency
    assert fl["parts_kwh"]["kinetic"] == pytest.approx(kin / 3.6e6, rel=5e-3)
    assert energy_floor(m, 11.0)["kwh"] < fl["kwh"] < energy_floor(m, 13.0)["kwh"]
    assert all(p > 0.0 for p in fl["parts_kwh"].values()) and math.isclose(
        fl["kwh"], sum(fl["parts_kwh"].values()), abs_tol=0.005)


def test_piston_leak_estimator_recovers_a_tripled_leak_from_the_sealed_chamber_behind():
    """A chamber behind the piston, sealed, expanding at A u, fed by a pistons' leak 3x the design
    model's and the nominal slot leak (model.leakage.orifice_flow, eq. (12) integrated here with a
    1 ms Euler step, sampled every 0.05 s with 30 Pa of noise) for 20 s: control.leakage's factor
    -> 3 within 10 % (the noise differentiated over the 4 s low-pass)."""
    from aeromovel_twin.control.leakage import PistonLeakEstimator
    from aeromovel_twin.model.leakage import orifice_constants, orifice_flow

    lk = PL.leakage
    RT_, k = RT, PL.gas.heat_capacity_ratio
    est = PistonLeakEstimator(lk, RT_, k, filter_s=4.0, settle_s=0.5, factor_max=10.0)
    cons = orifice_constants(RT_, k, 1.0)
    a_p = 3.0 * lk.discharge_coefficient * lk.piston_leak_area_m2
    gap = lk.discharge_coefficient * lk.seal_gap_m
    A, u, p_front = PL.chambers.pipe_area_m2, 4.0, PATM + 300.0
    L, p = 300.0, PATM - 7000.0
    rng = np.random.default_rng(0)
    h = 1e-3
    for n in range(int(20.0 / h)):
        t = n * h
        if n % 50 == 0:
            est.update(t, p + rng.normal(0.0, 30.0), p_front, A * L, A * u, L, True, PATM)
        m = (orifice_flow(a_p, p_front, p, *cons, lk.regularisation)
             + orifice_flow(gap * L, PATM, p, *cons, lk.regularisation))
        p += h * (-p * k * A * u + RT_ * k * m) / (A * L)            # (12), the chamber growing
        L += h * u
    assert est.factor == pytest.approx(3.0, rel=0.1)      # the 30 Pa noise differentiated, over 4 s
    out = est.front_outflow_kgps(p_front, p, 5.0, PATM)
    assert out == pytest.approx(orifice_flow(a_p, p_front, p, *cons, lk.regularisation)
                                + orifice_flow(gap * 5.0, p_front, PATM, *cons, lk.regularisation), rel=0.05)


@pytest.mark.parametrize("coast_trip_time_s, short", [(50.0, True), (0.0, False), (90.0, False)])
def test_a_trip_time_target_shorter_than_the_planned_leg_is_flagged_with_the_legs_time(coast_trip_time_s, short):
    """profile.coast_trip_time_s below the time of the leg the profile plans without a coast (from
    rest at Gasometro to Fazenda: plan_rest_to_rest's duration) can never be met, so the leg does
    not coast: the controller flags it with that planned time; 0 (off) and a reachable target do
    not."""
    lim = ProfileLimits(coast_trip_time_s=coast_trip_time_s)
    ctl = TrajectoryController(lim, CascadeParams(), PL)
    meas = {"position_m": 0.0, "speed_mps": 0.0, "p1al_pa": PATM, "p2al_pa": PATM}
    ctl.update(0.05, "gf_pull", (PL.line.fazenda_m, 0.0), meas)
    want = plan_rest_to_rest(0.0, 0.0, PL.line.fazenda_m, ProfileLimits()).duration_s
    if short:
        assert ctl.coast_target_short_s == pytest.approx(want, rel=1e-9) and want > 60.0
    else:
        assert ctl.coast_target_short_s is None


def test_the_trajectory_node_warns_once_per_leg_that_a_trip_time_target_is_too_short():
    """On the graph, a coast_trip_time_s of 50 s (the leg needs ~69 s) is one warning line per
    leg naming the key, the value and the planned leg's time (the graph's profile limits), at the
    leg's start: one in the first second, the second once the return leg is planned (after the
    dwell at Fazenda, ~104 s), none in between."""
    cfg = yaml.safe_load(open(os.path.join(REPO, "config", "aeromovel_closed_loop.yaml")))
    limits = ProfileLimits.from_dict(cfg["aeromovel_trajectory_controller"]["ros__parameters"]["profile"])
    log = io.StringIO()
    b = build_local("aeromovel_closed_loop", log_stream=log,
                    sets=["aeromovel_trajectory_controller.profile.coast_trip_time_s=50"])
    def warns():
        return [r[3] for r in b.graph.logs if r[1] == "WARN" and "coast_trip_time_s" in r[3]]
    b.run(1.0)
    want = plan_rest_to_rest(0.0, 0.0, PL.line.fazenda_m, limits).duration_s
    assert len(warns()) == 1 and "= 50 s" in warns()[0] and f"({want:.1f} s" in warns()[0]
    b.run(100.0)
    assert len(warns()) == 1                    # the first leg, its dwell: nothing more
    b.run(110.0)
    back = plan_rest_to_rest(0.0, PL.line.fazenda_m, PL.line.gasometro_m, limits).duration_s
    assert len(warns()) == 2 and f"({back:.1f} s" in warns()[1]


def test_the_ppu_inversion_window_of_the_return_leg_is_the_mirror_of_the_outbound_legs():
    """Mode 2's full blower speed from coord_inversion_lead_s (2 s at the reference's speed)
    before the PPU junction to coord_inversion_trail_s (2 s) after it, in time along the travel:
    on the return leg (FG: x decreasing, v < 0) pulling 1.8 s before the junction (x = ppu + 21.6
    m) and pushing 1.8 s after it (ppu - 21.6 m) it is full, 2.2 s before and after the cruise's,
    as on the outbound leg (the window is |v| times the lead, whatever the sign of v)."""
    patm, ppu = PATM, PL.line.ppu_m
    w_hi = min(CascadeParams().blower_speed_radps, PL.blower.omega_max_radps)
    for d in (1.0, -1.0):
        leg = "gf" if d > 0 else "fg"
        for end, s_time, full in (("pull", -1.8, True), ("pull", -2.2, False),
                                  ("push", 1.8, True), ("push", 2.2, False)):
            c = _mode2()
            x = ppu + d * 12.0 * s_time
            if end == "pull":
                p_b, p_a, p_dist = patm - 300.0, patm - 1500.0, patm - 3000.0
            else:
                p_b, p_a, p_dist = patm + 1200.0, patm + 300.0, patm + 3000.0
            p1, p2 = (p_b, p_a) if d > 0 else (p_a, p_b)      # chamber 1 is behind on GF
            ref = (x, d * 12.0, 0.0)
            ahead = (x + d * 12.0 * 1.5, d * 12.0, 0.0)
            w = c.step(20.0, f"{leg}_{end}", ref, x, d * 12.0, p1, p2, p_dist, ahead)["blower_speed_radps"]
            if full:
                assert w == w_hi, (leg, end, s_time)
            else:
                assert w < w_hi - 30.0, (leg, end, s_time)


def test_coordinated_blower_speed_pulling_passes_the_sweep_below_the_vented_chamber_and_the_head_loss():
    """Pulling at cruise (before the inversion window): the junction's port is at the vented
    chamber's pressure minus eq. (1)'s pressure over the pistons, lowered by the head loss (11)
    of the air moving from the piston to the junction ((p_b - dp) (1 - k_hl |x - x_ppu| v^2));
    the fan at atmospheric density passes the chamber ahead's sweep p_ch A v / (R T) against that
    suction plus the drops (19) of Vp1 at coord_vp1_opening and two PPU valves: eq. (18) with
    the plant's own blower_flow, on both legs."""
    patm, ppu = PATM, PL.line.ppu_m
    bl = PL.blower
    for d in (1.0, -1.0):
        c = _mode2()
        x, v = ppu - d * 150.0, d * 12.0
        p_b, p_a = patm - 300.0, patm - 1500.0       # measured dp 1200 Pa: above the cruise's
        p1, p2 = (p_b, p_a) if d > 0 else (p_a, p_b)
        ref = (x, v, 0.0)
        w = c.step(20.0, ("gf" if d > 0 else "fg") + "_pull", ref, x, v, p1, p2, patm - 3000.0,
                   ref)["blower_speed_radps"]
        dp_ff = d * c.force_for(0.0, v, x, v, x) / PL.vehicle.piston_area_m2
        p_ch = (p_b - dp_ff) * (1.0 - HL * 150.0 * v * v)
        m = p_ch * PL.chambers.pipe_area_m2 * 12.0 / RT
        u = c.p.coord_vp1_opening
        rise = max(patm - p_ch, dp_ff) + (m / (PL.valves.vp_k_qm * u)) ** 2 + 2.0 * (m / PL.valves.ppu_k_qm) ** 2
        assert 40.0 < w < 150.0
        assert blower_flow(rise, patm / RT, w, bl.mass_flow_max_kgps, bl.pressure_max_pa,
                           bl.omega_max_radps, bl.reference_density_kgpm3) == pytest.approx(m, rel=1e-6)


def _follow_the_reference(tc, t_end_s, target_m=655.0, dt_s=0.05):
    """A GF leg of ``tc`` (TrajectoryController) with a vehicle that is exactly where its
    reference was one tick before (no lag: the governor runs at rate 1): rows of (t, x, v, ref,
    approach_ahead) per tick."""
    x = v = 0.0
    rows = []
    for k in range(int(round(t_end_s / dt_s))):
        t = 10.0 + k * dt_s
        phase = "gf_pull" if x < PL.line.ppu_m else "gf_push"
        meas = {"position_m": x, "speed_mps": v, "p1al_pa": PATM, "p2al_pa": PATM}
        ref, _ = tc.update(t, phase, (target_m, False), meas)
        rows.append((t, x, v, ref, tc.approach_ahead))
        x, v = ref[0], ref[1]
    return rows


def test_the_outer_loop_stops_catching_up_approach_preview_s_before_the_planned_approach():
    """approach_ahead turns on at the first tick whose profile time is within
    cascade.approach_preview_s (2.5 s) of the plan's DECELERATE segment (the profile's own start
    time of it, from the leg's first tick at rate 1), to one tick; not coord_preview_s (1.5 s)."""
    tc = TrajectoryController(cascade=CascadeParams(approach_preview_s=2.5), plant=PL)
    rows = _follow_the_reference(tc, 70.0)
    t0 = rows[0][0]
    s_dec = tc.profile.segment_start_s(DECELERATE)       # the plan from rest: t0_s = 0
    first = next(t for t, _x, _v, _ref, ahead in rows if ahead)
    assert s_dec - 2.5 <= first - t0 < s_dec - 2.5 + 0.05 + 1e-9
    assert not any(ahead for t, *_r, ahead in rows if t - t0 >= s_dec)   # off in the approach


def test_the_coast_point_fits_the_legs_time_with_a_coast_against_the_vented_pipes_head_losses():
    """profile.coast_trip_time_s 71 s: the trajectory controller re-plans the approach (a coast
    first) at the first of its 0.5 s evaluations where the time since the leg's first motion plus
    a coast from the state (control.profile.coast_time_s) fits in 71 s; the coast's deceleration
    here: eq. (1) at a = 0 (the cascade's force_for: seals, drag, grade, curve) plus the head loss
    (11)/(13) of the air the pistons sweep through both vented pipes, A_al p_atm k_hl (x_Va2 -
    x_Va1) u^2, over m_eff. The evaluation before it does not fit."""
    lim = replace(ProfileLimits(), coast_trip_time_s=71.0)
    tc = TrajectoryController(lim, CascadeParams(), PL)
    rows = _follow_the_reference(tc, 60.0)
    c = tc.cascade
    m_eff = c.mass_kg + M_WHEELS_KG
    k_pipe = PL.vehicle.piston_area_m2 * PATM * HL * (PL.line.va2_m - PL.line.va1_m)

    def decel(xq, u):
        return (c.force_for(0.0, u, xq, u, xq) + k_pipe * u * u) / m_eff

    t_leg0 = next(t for t, _x, v, _ref, _a in rows if v != 0.0)
    k = next(i for i, r in enumerate(rows) if r[3][4] == DECELERATE)   # the coast re-planned
    t, x, v = rows[k][:3]
    assert t - t_leg0 + coast_time_s(x, v, 655.0, decel, lim) <= 71.0
    tp, xp, vp = next(r[:3] for r in rows if abs(r[0] - (t - 0.5)) < 1e-6)
    assert tp - t_leg0 + coast_time_s(xp, vp, 655.0, decel, lim) > 71.0


def test_energy_floor_valve_and_filling_parts_are_eqs_19_and_12_integrated_along_the_profile():
    """The floor's open-valve part is the drops (19) of Vp1 and of two PPU valves, (m / K_vp)^2 +
    2 (m / K_ppu)^2, at the mass flow m = the sweep rho A |v| plus the pistons' leak C_d A_leak
    sqrt(2 rho dp), times m / rho; its chamber-filling part is the driving chamber's adiabatic
    filling (12)/(14), port pressure times A L_drive / (k R T) d(port)/dt while the port pressure
    rises; both over the propelling part of each leg at the blower's efficiency. Integrated here
    again on a 5x finer time grid (trapezoid): within 0.5 % and 2 % (the floor's 0.01 s
    rectangles, and for the filling its rate as a difference over one 0.01 s step; the report's
    rounding to 1 Wh)."""
    pl, c = PL, CascadeController(plant=PL)
    c.mass_kg = 11500.0
    ln, gs, va = pl.line, pl.gas, pl.valves
    rho = PATM / RT
    A, A_al = pl.chambers.pipe_area_m2, pl.vehicle.piston_area_m2
    leak_a = pl.leakage.discharge_coefficient * pl.leakage.piston_leak_area_m2
    lim = ProfileLimits(v_max_mps=12.0, a_max_mps2=1.0, j_max_mps3=1.0, d_max_mps2=0.7, jd_max_mps3=0.7)
    valves = filling = 0.0
    dt = 0.002
    for x0, x1 in ((ln.gasometro_m, ln.fazenda_m), (ln.fazenda_m, ln.gasometro_m)):
        prof = plan_rest_to_rest(0.0, x0, x1, lim)
        d = 1.0 if x1 > x0 else -1.0
        ts = np.arange(0.0, prof.duration_s, dt)
        P, F = [], []
        port_prev = None
        for t in ts:
            x, v, a, seg = prof.sample(t)
            push = d * (x - ln.ppu_m) > 0.0
            dp = d * c.force_for(a, v, x, v, x) / A_al
            va_end = (ln.va2_m if d > 0 else ln.va1_m) if push else (ln.va1_m if d > 0 else ln.va2_m)
            port = dp + HL * v * v * PATM * (abs(x - ln.ppu_m) + abs(va_end - x))
            end_behind = ln.pipe_end_gasometro_m if d > 0 else ln.pipe_end_fazenda_m
            end_ahead = ln.pipe_end_fazenda_m if d > 0 else ln.pipe_end_gasometro_m
            L = abs(x - end_behind) if push else abs(end_ahead - x)
            rate = 0.0 if port_prev is None else max(port - port_prev, 0.0) / dt
            port_prev = port
            on = seg != DECELERATE and port > 0.0
            m = rho * A * abs(v) + leak_a * math.sqrt(2.0 * rho * max(dp, 0.0))
            P.append(on * ((m / va.vp_k_qm) ** 2 + 2.0 * (m / va.ppu_k_qm) ** 2) * m / rho)
            F.append(on * port * rate * A * L / (RT * gs.heat_capacity_ratio) / rho)
        valves += dt * (sum(P) - 0.5 * (P[0] + P[-1]))          # trapezoid
        filling += dt * (sum(F) - 0.5 * (F[0] + F[-1]))
    eta = pl.blower.efficiency
    fl = energy_floor(11500.0, 12.0)["parts_kwh"]
    assert fl["valves_open"] == pytest.approx(valves / eta / 3.6e6, rel=0.005)
    assert fl["chamber_filling"] == pytest.approx(filling / eta / 3.6e6, rel=0.02)
