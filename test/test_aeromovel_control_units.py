"""Pure-logic tests of the trajectory side of issue 7: the jerk-limited profile, the valve law (19)
inverted by the cascade, the closed-loop mode logic (stop requests, fault, re-arm) and the
parameter sections' one-line errors."""
import math

import numpy as np
import pytest

from aeromovel_twin.control.profile import (ACCELERATE, CRUISE, DECELERATE, HOLD, ProfileLimits,
                                            plan_rest_to_rest, plan_stop)
from aeromovel_twin.control.propulsion import CascadeController, CascadeParams
from aeromovel_twin.control.trip_sequencer import ClosedLoopSequencer, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.valves import valve_flow
from twin_spec import ParameterError
from twin_runtime import msg


def _sampled(prof, dt=1e-3, extra=2.0):
    t = np.arange(0.0, prof.duration_s + extra, dt)
    S = np.array([prof.sample(prof.t0_s + ti)[:4] for ti in t])
    return t, S


@pytest.mark.parametrize("x0,xt", [(0.0, 655.0), (655.0, 0.0), (0.0, 12.0), (300.0, 300.4)])
def test_profile_respects_speed_acceleration_and_jerk_limits_and_ends_at_rest_on_target(x0, xt):
    lim = ProfileLimits(d_max_mps2=0.7, jd_max_mps3=0.7)
    prof = plan_rest_to_rest(0.0, x0, xt, lim)
    t, S = _sampled(prof)
    x, v, a = S[:, 0], S[:, 1], S[:, 2]
    j = np.diff(a) / np.diff(t)
    assert np.abs(v).max() <= 12.0 + 1e-9 and np.abs(a).max() <= 1.0 + 1e-9
    assert np.abs(j).max() <= 1.0 + 1e-6
    assert x[-1] == pytest.approx(xt, abs=1e-9) and v[-1] == 0.0 and S[-1, 3] == HOLD
    # continuity of position and speed (the integrator of the pieces): finite differences agree
    assert np.allclose(np.diff(x) / np.diff(t), 0.5 * (v[1:] + v[:-1]), atol=1e-6)
    # monotone motion towards the target; decelerating part within its own limits
    assert np.all(np.sign(xt - x0) * np.diff(x) >= -1e-12)
    dec = S[:, 3] == DECELERATE
    assert np.abs(a[dec]).max() <= 0.7 + 1e-9


def test_long_leg_cruises_at_v_max_and_the_segments_come_in_order():
    prof = plan_rest_to_rest(5.0, 0.0, 655.0)
    t, S = _sampled(prof, dt=0.01)
    segs = [int(s) for k, s in enumerate(S[:, 3]) if k == 0 or S[k - 1, 3] != s]
    assert segs == [ACCELERATE, CRUISE, DECELERATE, HOLD]
    assert np.abs(S[S[:, 3] == CRUISE, 1] - 12.0).max() < 1e-9
    # time-optimal S-curve: 12 s + 1 s to reach 12 m/s each way, cruise for the rest
    d_acc = 12.0 * (12.0 / 1.0 + 1.0 / 1.0) / 2.0
    assert prof.duration_s == pytest.approx(2 * 13.0 + (655.0 - 2 * d_acc) / 12.0, rel=1e-12)


def test_comfort_stop_from_cruise_and_from_a_deceleration():
    for v0, a0 in ((12.0, 0.0), (-8.0, 0.5), (3.0, -0.9), (0.45, -0.9)):
        prof = plan_stop(0.0, 100.0, v0, a0)
        t, S = _sampled(prof, dt=1e-3, extra=0.5)
        assert S[-1, 1] == 0.0 and abs(S[-2, 1]) < 1e-3
        assert np.abs(np.diff(S[:, 2]) / 1e-3).max() <= 1.0 + 1e-6
        assert np.abs(S[:, 2]).max() <= 1.0 + 1e-9
        assert np.all(np.sign(v0) * S[:, 1] >= -1e-9)          # no reversal
        assert prof.target_m == pytest.approx(S[-1, 0])
    # the corner: decelerating so hard that even the jerk limit cannot bring a to 0 before v is 0
    # (v0 < a0^2 / (2 J)): the planner uses the smallest jerk that still ends at rest, a0^2 / (2 v0)
    prof = plan_stop(0.0, 100.0, 0.2, -0.9)
    assert prof.pieces == [(pytest.approx(0.9 / 2.025), pytest.approx(2.025), DECELERATE)]


@pytest.mark.parametrize("v0, a0", [(8.0, -0.5), (3.0, 0.4), (0.45, -0.9), (12.0, 0.0)])
def test_a_comfort_stop_towards_gasometro_is_the_mirror_of_one_towards_fazenda(v0, a0):
    """plan_stop from (-v0, -a0) is the mirror image of the stop from (v0, a0): the initial
    acceleration is taken along the motion on either leg. From cruise (a0 = 0) the stop is the
    symmetric S-curve of duration v0 / A + A / J and distance v0 (v0 / A + A / J) / 2."""
    fwd, back = plan_stop(0.0, 100.0, v0, a0), plan_stop(0.0, 100.0, -v0, -a0)
    assert back.duration_s == pytest.approx(fwd.duration_s, rel=1e-12)
    for t in np.linspace(0.0, fwd.duration_s + 0.5, 101):
        xf, vf, af, sf = fwd.sample(t)
        xb, vb, ab, sb = back.sample(t)
        assert (xb - 100.0, vb, ab, sb) == (pytest.approx(100.0 - xf, abs=1e-9),
                                            pytest.approx(-vf, abs=1e-12),
                                            pytest.approx(-af, abs=1e-12), sf)
    if a0 == 0.0:
        lim = ProfileLimits()
        T = v0 / lim.d_max_mps2 + lim.d_max_mps2 / lim.jd_max_mps3
        assert fwd.duration_s == pytest.approx(T, rel=1e-12)
        assert fwd.end_m == pytest.approx(100.0 + 0.5 * v0 * T, rel=1e-12)


def test_profile_limits_are_checked():
    with pytest.raises(ParameterError) as ei:
        ProfileLimits(v_max_mps=-1.0)
    assert ei.value.key == "profile.v_max_mps" and "m/s" in ei.value.accepted
    with pytest.raises(ParameterError) as ei:
        ProfileLimits(d_max_mps2=1.5)
    assert ei.value.key == "profile.d_max_mps2"


def test_cascade_inverts_the_valve_law():
    """The Vp1 aperture the inner loop commands passes, through eq. (19), exactly the mass flow
    its chamber equation asks for (independent evaluation with model.valves.valve_flow)."""
    pl = AeromovelParams()
    c = CascadeController(CascadeParams(valve_step=0.0, k_x_1ps2=0.0, k_i_1ps2=0.0), pl)
    patm = pl.gas.atmospheric_pressure_pa
    x, v = 520.0, 10.0
    p_b, p_a, p_dist = patm + 1000.0, patm, patm + 15000.0
    cmd = c.step(10.0, "gf_push", (x, 10.5, 0.0), x, v, p_b, p_a, p_dist)
    u = cmd["vp1"]
    assert 0.0 < u < 1.0 and cmd["ppu_mode"] == "push"
    # the flow that eq. (12) needs for d p_b/dt = k_p (dp_des - dp): recompute it here
    F_des, _ = CascadeController(CascadeParams(k_x_1ps2=0.0, k_i_1ps2=0.0), pl).desired_force(
        10.0, (x, 10.5, 0.0), x, v)
    dp_des = F_des / pl.vehicle.piston_area_m2
    r = c.p.k_p_1ps * (dp_des - (p_b - p_a))
    L_b = x - pl.line.pipe_end_gasometro_m
    RkT = pl.gas.gas_constant_jpkgk * pl.gas.temperature_k * pl.gas.heat_capacity_ratio
    m_des = (L_b * r + pl.gas.heat_capacity_ratio * p_b * v) / RkT
    m_valve = valve_flow(pl.valves.vp_k_qm, u, p_dist, p_b, pl.valves.regularisation_pa)
    assert m_valve == pytest.approx(m_des, rel=1e-9)


def test_cascade_never_opens_vp1_against_the_ppu_and_survives_nan():
    c = CascadeController()
    patm = 101325.0
    cmd = c.step(1.0, "gf_push", (600.0, 12.0, 0.0), 600.0, 11.0, patm + 3000.0, patm, patm + 1000.0)
    assert cmd["vp1"] == 0.0                    # p_0-1 below the chamber: the flow would reverse
    cmd2 = c.step(1.05, "gf_push", (600.0, 12.0, 0.0), math.nan, 11.0, patm, patm, patm)
    assert all(math.isfinite(v) for k, v in cmd2.items() if k != "ppu_mode")


def _seq():
    return ClosedLoopSequencer(TripSequencerParams(dwell_s=5.0, stop_hold_s=0.5))


def test_sequencer_phases_follow_the_reference_segment_and_the_ppu():
    s = _seq()
    assert s.step(0.0, 0.0, 0.0, 0)[0] == "gf_pull"
    assert s.step(1.0, 400.0, 12.0, 1)[0] == "gf_pull"
    assert s.step(2.0, 492.5, 12.0, 1)[0] == "gf_push"          # 1.5 m past the PPU junction
    assert s.step(3.0, 560.0, 11.0, 2)[0] == "gf_braking"        # segment 2: the brake takes over
    s.step(4.0, 655.0, 0.0, 3)
    assert s.step(4.6, 655.0, 0.0, 3)[0] == "stopped_fazenda"
    assert s.step(9.7, 655.0, 0.0, 3)[0] == "fg_pull"            # after the dwell


@pytest.mark.parametrize("segment,braking", [(2.0, True), (1.5, True), (2.5, True), (1.49, False),
                                             (2.51, False), (math.nan, False), (math.inf, False),
                                             (None, False), (3.0, False)])
def test_sequencer_brakes_on_a_segment_that_rounds_to_two_and_on_nothing_else(segment, braking):
    s = _seq()
    s.step(0.0, 0.0, 0.0, 0)
    # 75 m before Fazenda at 12 m/s: a braking segment is consistent there (else past the PPU: push)
    assert s.step(1.0, 580.0, 12.0, segment)[0] == ("gf_braking" if braking else "gf_push")


def test_next_station_request_holds_at_the_station_until_cancel():
    s = _seq()
    s.step(0.0, 0.0, 0.0, 0)
    assert s.request("next_station")
    s.step(1.0, 560.0, 11.0, 2)
    s.step(2.0, 655.0, 0.0, 3)
    s.step(2.6, 655.0, 0.0, 3)
    assert s.step(30.0, 655.0, 0.0, 3)[0] == "stopped_fazenda"   # no departure
    s.request("cancel")
    s.step(30.05, 655.0, 0.0, 3)
    assert s.step(30.1, 655.0, 0.0, 3)[0] == "fg_pull"
    assert not s.request("stop") and not s.request("")          # malformed: rejected


def test_fault_gives_safe_stop_and_rearm_only_with_live_controllers_at_rest():
    s = _seq()
    s.step(0.0, 0.0, 0.0, 0)
    s.step(1.0, 300.0, 12.0, 1, 0.0)
    s.fault("fault: command timeout /aeromovel/valves/vp1/command (0.50 s)")
    ph, sp, rearm = s.step(1.05, 300.0, 11.0, 1, 0.0)
    assert ph == "safe_stop" and not rearm
    # at rest, but the controllers are silent: no re-arm
    for k in range(40):
        ph, sp, rearm = s.step(2.0 + 0.05 * k, 320.0, 0.0, 3, math.inf)
        assert ph == "safe_stop" and not rearm
    # a controller that comes back: the sequencer (not the controller) re-arms, once
    outs = [s.step(5.0 + 0.05 * k, 320.0, 0.0, 3, 0.0) for k in range(30)]
    assert sum(r for _, _, r in outs) == 1
    assert outs[-1][0] == "gf_pull" and outs[-1][1][0] == 655.0


def test_sequencer_inverts_the_ppu_the_same_distance_past_the_junction_in_both_directions():
    """PPU inversion (pull -> push) ``inversion_after_ppu_m`` past the junction in the direction of
    travel: +x going to Fazenda, -x coming back."""
    s = _seq()
    ppu, ia = s.p.ppu_m, s.c.inversion_after_ppu_m
    assert ia > 0.0
    assert s.step(0.0, 0.0, 0.0, 0)[0] == "gf_pull"
    assert s.step(1.0, ppu + ia - 0.01, 12.0, 1)[0] == "gf_pull"
    assert s.step(2.0, ppu + ia + 0.01, 12.0, 1)[0] == "gf_push"
    s.step(3.0, 560.0, 11.0, 2)
    s.step(4.0, 655.0, 0.0, 3)
    s.step(4.6, 655.0, 0.0, 3)
    assert s.step(9.7, 655.0, 0.0, 3)[0] == "fg_pull"
    assert s.step(10.0, ppu - ia + 0.01, -12.0, 1)[0] == "fg_pull"
    assert s.step(11.0, ppu - ia - 0.01, -12.0, 1)[0] == "fg_push"


def test_cascade_commanded_acceleration_is_jerk_limited():
    """A step in the reference acceleration reaches the commanded one at j_cmd_max_mps3 at most."""
    c = CascadeController(CascadeParams(k_x_1ps2=0.0, k_i_1ps2=0.0, k_v_1ps=0.0))
    jl = c.p.j_cmd_max_mps3
    _, a0 = c.desired_force(10.0, (300.0, 10.0, 0.0), 300.0, 10.0)
    _, a1 = c.desired_force(10.05, (300.5, 10.0, 0.9), 300.5, 10.0)
    assert a0 == 0.0 and a1 == pytest.approx(jl * 0.05, rel=1e-12)


def test_cascade_keeps_its_outer_loop_state_across_the_ppu_inversion():
    """pull -> push of the same leg is one motion: the integrator and the jerk limiter's last
    acceleration carry over (bumpless); a new leg (a pull) starts them afresh."""
    c = CascadeController(CascadeParams(valve_step=0.0))
    patm = 101325.0
    for k in range(5):          # slower than the reference: the integrator builds up
        c.step(10.0 + 0.05 * k, "gf_pull", (480.0 + k, 12.0, 0.0), 480.0 + k, 11.0, patm, patm - 8000.0)
    integ, a_cmd = c._int, c._a_cmd
    assert integ > 0.0 and a_cmd is not None
    c.step(10.25, "gf_push", (485.0, 12.0, 0.0), 485.0, 11.0, patm + 2000.0, patm - 8000.0, patm + 9000.0)
    assert c._int >= integ and c._a_cmd is not None
    c.step(10.3, "fg_pull", (485.0, -12.0, 0.0), 485.0, -11.0, patm - 8000.0, patm)
    assert c._int <= 0.05 * 1.0 + 1e-12           # restarted: one tick of error at most


def test_cascade_push_opens_the_valve_ahead_once_that_chamber_is_back_at_atmospheric_pressure():
    """Push: the chamber ahead (a vacuum left by the pull) is vented through its atmospheric valve
    as soon as its pressure is within ``vent_margin_pa`` of the atmosphere, and stays vented."""
    c = CascadeController(CascadeParams(valve_step=0.0))
    patm, m = 101325.0, c.p.vent_margin_pa
    x, ref = 500.0, (500.0, 12.0, 0.0)
    assert c.step(10.0, "gf_push", ref, x, 12.0, patm + 2000.0, patm - 3.0 * m, patm + 9000.0)["va2"] == 0.0
    assert c.step(10.05, "gf_push", ref, x, 12.0, patm + 2000.0, patm - 0.5 * m, patm + 9000.0)["va2"] == 1.0
    assert c.step(10.1, "gf_push", ref, x, 12.0, patm + 2000.0, patm - 3.0 * m, patm + 9000.0)["va2"] == 1.0


def test_cascade_admits_air_ahead_through_the_valve_law_inverted_when_the_pull_is_too_strong():
    """Pull with far more pressure difference than the outer loop wants: Vp1 shuts and the valve
    ahead admits, through eq. (19), the inflow the chamber equation asks for less the deadband."""
    pl = AeromovelParams()
    c = CascadeController(CascadeParams(valve_step=0.0, k_x_1ps2=0.0, k_i_1ps2=0.0), pl)
    patm = pl.gas.atmospheric_pressure_pa
    x, v = 600.0, 10.0                   # a short chamber ahead: a part-open valve is enough
    p_b, p_a = patm, patm - 6000.0
    ref = (x, 10.0, 0.0)
    cmd = c.step(10.0, "gf_pull", ref, x, v, p_b, p_a)
    u = cmd["va2"]
    assert cmd["vp1"] == 0.0 and 0.0 < u < 1.0
    F_des, _ = CascadeController(CascadeParams(k_x_1ps2=0.0, k_i_1ps2=0.0), pl).desired_force(10.0, ref, x, v)
    r = c.p.k_p_1ps * (F_des / pl.vehicle.piston_area_m2 - (p_b - p_a))
    L_a = pl.line.pipe_end_fazenda_m - x
    RkT = pl.gas.gas_constant_jpkgk * pl.gas.temperature_k * pl.gas.heat_capacity_ratio
    m_des = (L_a * r + pl.gas.heat_capacity_ratio * p_a * v) * pl.chambers.pipe_area_m2 / RkT
    inflow = valve_flow(pl.valves.va_k_qm, u, patm, p_a, pl.valves.regularisation_pa)
    assert m_des < 0.0
    assert inflow == pytest.approx(-m_des - c.p.vent_deadband_kgps, rel=1e-9)


def test_cascade_blower_margin_schedules_the_blower_speed_between_30_and_100_percent():
    """blower_margin_pa > 0: the blower runs as fast as the demand needs plus the margin (eq. (18)
    inverted), within [0.3, 1] of blower_speed_radps; more demand, faster."""
    c = CascadeController(CascadeParams(valve_step=0.0, blower_margin_pa=2000.0))
    w_fix = min(c.p.blower_speed_radps, c.plant.blower.omega_max_radps)
    patm = 101325.0
    speeds = []
    for k, (x_ref, v_ref) in enumerate(((500.0, 10.2), (500.0, 11.0))):
        c.last = None
        cmd = c.step(10.0 + k, "gf_push", (x_ref, v_ref, 0.0), 500.0, 10.0, patm + 2000.0, patm, patm + 9000.0)
        speeds.append(cmd["blower_speed_radps"])
    assert all(0.3 * w_fix <= w <= w_fix for w in speeds)
    assert speeds[1] >= speeds[0]


def test_cascade_positioner_holds_a_small_move_but_shuts_fully_and_holds_the_blower_within_a_quantum():
    """valve_step: an opening moves only by more than one quantum, except to fully shut; the blower
    command likewise within one quantum of omega_max."""
    c = CascadeController(CascadeParams(valve_step=0.02))
    patm = 101325.0
    c.step(1.0, "gf_push", (600.0, 12.0, 0.0), 600.0, 11.0, patm + 3000.0, patm, patm + 1000.0)
    c.last["vp1"] = 0.01
    w_max = c.plant.blower.omega_max_radps
    c.last["blower_speed_radps"] -= 0.5 * 0.02 * w_max
    held_w = c.last["blower_speed_radps"]
    cmd = c.step(1.05, "gf_push", (600.0, 12.0, 0.0), 600.0, 11.0, patm + 3000.0, patm, patm + 1000.0)
    assert cmd["vp1"] == 0.0                      # p_0-1 below the chamber: shut, not held at 0.01
    assert cmd["blower_speed_radps"] == held_w    # within a quantum: held


@pytest.mark.parametrize("x0,xt", [(0.0, 655.0), (655.0, 0.0), (0.0, 3.0)])
def test_profile_with_a_softer_jerk_limit_keeps_it_and_still_ends_at_rest_on_target(x0, xt):
    """The same profile with j_max 0.5 m/s^3 (not the default 1, where J and 1/J coincide)."""
    lim = ProfileLimits(j_max_mps3=0.5, jd_max_mps3=0.5)
    t, S = _sampled(plan_rest_to_rest(0.0, x0, xt, lim))
    x, v, a = S[:, 0], S[:, 1], S[:, 2]
    assert np.abs(np.diff(a) / np.diff(t)).max() <= 0.5 + 1e-6
    assert x[-1] == pytest.approx(xt, abs=1e-9) and v[-1] == 0.0
    assert np.allclose(np.diff(x) / np.diff(t), 0.5 * (v[1:] + v[:-1]), atol=1e-6)
    assert np.allclose(np.diff(v) / np.diff(t), 0.5 * (a[1:] + a[:-1]), atol=1e-3)


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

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
