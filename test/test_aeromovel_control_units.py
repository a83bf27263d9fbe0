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
