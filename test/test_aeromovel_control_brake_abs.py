"""ABS (aeromovel_twin.control.abs): full brake demand on mu = 0.025 with the discs alone, on the
real plant with the phonic-wheel and encoder models; and the slip loop's logic."""
import math

import pytest

from aeromovel_twin.analysis.brake_stop import simulate_abs_stop
from aeromovel_twin.control.abs import AbsController, AbsParams, TruckAbs, measured_slip
from dataclasses import replace

from aeromovel_twin.model.adhesion import (adhesion_force, eps_gain, falling_adhesion_force,
                                           polach_friction)
from aeromovel_twin.model.params import AeromovelParams, ParameterError
from aeromovel_twin.model.plant import Inputs, compile_constants, rhs
import numpy as np


@pytest.fixture(scope="module")
def stops():
    return {(m, on): simulate_abs_stop(mass_kg=m, abs_on=on) for m in (5620.0, 10922.0)
            for on in (True, False)}


@pytest.mark.parametrize("mass", [5620.0, 10922.0])
def test_abs_keeps_every_truck_rolling_until_walking_speed(stops, mass):
    r = stops[(mass, True)]
    assert r["min_rim_speed_ratio"] > 0.3          # w r / |v| while |v| >= 0.3 m/s: no lock
    assert r["abs_active"].any()


def test_without_abs_full_pressure_locks_the_empty_vehicle(stops):
    assert stops[(5620.0, False)]["min_rim_speed_ratio"] < 0.01


@pytest.mark.parametrize("mass", [5620.0, 10922.0])
def test_abs_stopping_distance_equals_the_locked_wheel_within_half_a_percent(stops, mass):
    """(2) has no falling branch: a sliding wheel already gives mu W, so the ABS cannot beat it on
    distance (issue 7's target "shorter than without ABS" is not reachable on this law); holding the
    slip on the plateau it must not lose more than 0.5 % (measured: 0.01 m empty, 0.5 m loaded, where
    at the end the discs cannot keep the re-synchronised wheel on the plateau)."""
    d_abs = stops[(mass, True)]["stopping_distance_m"]
    d_lock = stops[(mass, False)]["stopping_distance_m"]
    assert abs(d_abs / d_lock - 1.0) <= 0.005


#: Polach's falling friction (model/adhesion.py (P)) with his order of magnitude: A 0.4, B 0.6 s/m
FALLING = dict(falling_friction_ratio=0.4, falling_friction_decay_spm=0.6)


def _falling(p=None):
    p = p or AeromovelParams()
    return replace(p, adhesion=replace(p.adhesion, **FALLING))


@pytest.fixture(scope="module")
def falling_stops():
    return {on: simulate_abs_stop(p=_falling(), mass_kg=5620.0, abs_on=on) for on in (True, False)}


def test_abs_stops_shorter_than_locked_wheels_when_adhesion_falls_with_slip_speed(falling_stops):
    """Issue 7's ABS target on a rail whose adhesion has a peak: a locked wheel slides at the
    vehicle's speed, where (P) has fallen towards A mu0; the ABS holds the slip near the peak.
    Measured: 171.9 m with ABS against 226.1 m locked (empty vehicle, full demand from 12 m/s)."""
    d_abs = falling_stops[True]["stopping_distance_m"]
    d_lock = falling_stops[False]["stopping_distance_m"]
    assert falling_stops[False]["min_rim_speed_ratio"] < 0.01      # without ABS: locked
    assert falling_stops[True]["min_rim_speed_ratio"] > 0.3        # with ABS: rolling
    assert d_abs < 0.85 * d_lock


def test_polach_friction_falls_from_mu0_to_a_mu0_and_one_is_the_papers_law():
    assert polach_friction(0.025, 0.0, 0.4, 0.6) == pytest.approx(0.025, rel=1e-15)
    assert polach_friction(0.025, 1e3, 0.4, 0.6) == pytest.approx(0.4 * 0.025, rel=1e-12)
    assert polach_friction(0.025, 12.0, 0.4, 0.6) == pytest.approx(0.025 * (0.6 * math.exp(-7.2) + 0.4))
    assert polach_friction(0.025, -2.0, 0.4, 0.6) == polach_friction(0.025, 2.0, 0.4, 0.6)
    W, k = 7000.0, 4500.0
    for s, w in ((0.01, 0.1), (0.2, 2.0), (1.0, 12.0)):
        assert falling_adhesion_force(s, w, W, 0.025, k, 1.0, 0.6) == pytest.approx(
            adhesion_force(s, W, 0.025, k), rel=1e-14)
    # at lock from 12 m/s the sliding force is (P)'s fraction of mu0 W
    f = falling_adhesion_force(1.0, 12.0, W, 0.025, k, 0.4, 0.6)
    assert f == pytest.approx(W * polach_friction(0.025, 12.0, 0.4, 0.6), rel=1e-3)


def test_plant_default_adhesion_is_the_papers_and_falling_friction_only_changes_the_wheels():
    p = AeromovelParams()
    x = [300.0, 10.0, 10.0 / p.vehicle.wheel_radius_m * 0.5, 10.0 / p.vehicle.wheel_radius_m,
         104000.0, 101000.0, 101325.0, 103000.0, 100000.0, 102500.0]
    u = Inputs(vp1=0.5, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0, brake_pressure_pa=2e6)
    f0 = rhs(0.0, x, u, compile_constants(p))
    f_b_only = rhs(0.0, x, u, compile_constants(replace(
        p, adhesion=replace(p.adhesion, falling_friction_decay_spm=0.6))))    # A = 1: (2) as printed
    assert list(f_b_only) == list(f0)
    f1 = rhs(0.0, x, u, compile_constants(_falling(p)))
    # truck 1 slides at 5 m/s: less adhesion, so less deceleration of the vehicle, a faster-falling wheel
    assert f1[1] > f0[1] and f1[2] < f0[2]
    assert [f1[i] for i in (0, 4, 5, 6, 7, 8, 9)] == [f0[i] for i in (0, 4, 5, 6, 7, 8, 9)]


def test_adhesion_law_has_no_peak_only_a_plateau():
    p = AeromovelParams()
    W = p.vehicle.mass_kg * 9.81 / 8
    k = eps_gain(p.adhesion.shear_modulus_pa, p.adhesion.half_axis_a_m, p.adhesion.half_axis_b_m,
                 p.adhesion.kalker_c11, W, 0.025)
    f = [adhesion_force(s, W, 0.025, k) for s in (1e-4, 1e-3, 0.002, 0.01, 0.05, 0.3, 1.0)]
    assert all(b >= a for a, b in zip(f, f[1:]))               # monotonic in slip
    assert f[2] > 0.999 * W * 0.025 and f[-1] <= W * 0.025     # the plateau from slip ~0.002


def test_truck_loop_releases_on_slip_and_reapplies():
    p = AbsParams()
    t = TruckAbs(p, 9.4e6)
    assert t.step(0.05, 0.0, 0.0, 5e6, 10.0) == 5e6 and not t.active       # no slip: stands aside
    outs = [t.step(0.05, 0.5, 0.0, 9.4e6, 10.0) for _ in range(10)]        # deep slip: release
    assert outs[-1] < 0.1 * 9.4e6 and t.active
    assert all(b < a for a, b in zip(outs, outs[1:]))
    back = [t.step(0.05, 0.0, 0.0, 9.4e6, 10.0) for _ in range(200)]       # slip gone: reapply
    assert back[-1] == 9.4e6 and not t.active
    assert all(b >= a for a, b in zip(back, back[1:]))


def test_truck_loop_releases_on_rim_deceleration_and_stands_aside_at_walking_speed():
    t = TruckAbs(AbsParams(), 9.4e6)
    assert t.step(0.05, 0.0, 5.0, 9.4e6, 10.0) < 9.4e6                       # wheel falls faster than the car can
    t2 = TruckAbs(AbsParams(), 9.4e6)
    assert t2.step(0.05, 0.9, 9.0, 9.4e6, 0.2) == 9.4e6                       # below min_speed_mps


def test_measured_slip_is_the_creep_of_eq_4():
    assert measured_slip(10.0, 36.0, 0.25, 1.0) == pytest.approx(0.1)
    assert measured_slip(0.5, 0.0, 0.25, 1.0) == pytest.approx(0.5)          # floored denominator
    assert measured_slip(10.0, 44.0, 0.25, 1.0) == pytest.approx(-0.1 / 1.1)


def test_controller_uses_the_lowest_truck_command_and_survives_bad_wheel_data():
    c = AbsController(AbsParams(), 2, 9.4e6, 0.25)
    for _ in range(5):
        out = c.step(0.05, 1.0, 10.0, [40.0, 20.0], 9.4e6)    # truck 2 slips 50 %
    assert out < 9.4e6 and c.trucks[0].ceiling > c.trucks[1].ceiling
    for bad in ([math.nan, 1.0], [1.0], None, [math.inf, math.inf]):
        v = c.step(0.05, 1.0, 10.0, bad, 9.4e6)
        assert math.isfinite(v) and 0.0 <= v <= 9.4e6
    assert math.isfinite(c.step(0.05, -1.0, math.nan, [1.0, 1.0], math.inf) or 0.0)


def _decelerating_wheels(direction, ctrl):
    """Both trucks' wheels decelerating at 4 m/s^2 at the rim (above release_decel_mps2 = 2)
    while the vehicle runs at 10 m/s: the start of a lock. Signed along ``direction``; returns
    the controller's commands per tick."""
    out = []
    for k in range(20):
        u = 10.0 - 4.0 * 0.05 * k                      # rim speed [m/s]
        w = direction * u / ctrl.r
        out.append(ctrl.step(0.05, direction, direction * 10.0, [w, w], 6.0e6))
    return out


def test_rim_deceleration_releases_the_brake_alike_on_both_legs():
    """Mirror symmetry: the same rim deceleration towards Gasometro (speeds negative) releases
    the brake tick for tick as towards Fazenda; the rim deceleration is the change of the wheel
    speed signed along the travel."""
    fwd = _decelerating_wheels(1.0, AbsController())
    back = _decelerating_wheels(-1.0, AbsController())
    assert min(fwd) < 6.0e6                             # released: the case is not vacuous
    assert back == pytest.approx(fwd, rel=1e-12, abs=1e-6)


def test_bad_abs_parameters_are_rejected():
    with pytest.raises(ParameterError) as e:
        AbsParams(target_slip=0.2, release_slip=0.1)
    assert e.value.key == "abs.release_slip"
    with pytest.raises(ParameterError):
        AbsParams(release_time_s=-1.0)


def test_truck_loop_after_a_release_lowers_the_pressure_above_target_slip_and_raises_it_below():
    """The PI on the relative slip error (target - slip) / target: after a release, a slip between
    the target and the release threshold lowers the ceiling, a slip below the target raises it."""
    p = AbsParams()
    tr = TruckAbs(p, 1e7)
    v = 10.0
    target = p.target_slip + p.low_speed_slip_mps / max(v, p.slip_floor_mps, 1e-3)
    release = max(p.release_slip, target + (p.release_slip - p.target_slip))
    tr.step(0.05, 2.0 * release, 0.0, 8e6, v)
    assert tr.released
    i0 = tr.integral
    tr.step(0.05, target + 0.5 * (release - target), 0.0, 8e6, v)
    i1 = tr.integral
    tr.step(0.05, 0.5 * target, 0.0, 8e6, v)
    i2 = tr.integral
    assert i1 < i0 and i2 > i1


def test_controller_stands_aside_for_a_non_finite_speed_estimate():
    """A NaN vehicle speed: no slip can be measured, the loops stand aside (the command is the
    demand) and the next good tick is what a controller that never saw the NaN gives."""
    a, b = AbsController(AbsParams(), 2, 1e7, 0.25), AbsController(AbsParams(), 2, 1e7, 0.25)
    assert a.step(0.05, 1.0, math.nan, [40.0, 40.0], 6e6) == 6e6
    b.step(0.05, 1.0, 0.0, [40.0, 40.0], 6e6)
    assert a.step(0.05, 1.0, 10.0, [20.0, 40.0], 6e6) == b.step(0.05, 1.0, 10.0, [20.0, 40.0], 6e6)
    assert a.slips == b.slips and a.slips[0] > 0.4


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_abs_set_params_reaches_the_controller_and_every_truck():
    from aeromovel_twin.control.abs import AbsController, AbsParams
    ctl = AbsController()
    new = AbsParams(target_slip=0.025)
    ctl.set_params(new)
    assert ctl.p is new and all(t.p is new for t in ctl.trucks)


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


def test_falling_friction_keeps_kalkers_creep_stiffness_and_is_eqs_2_3_at_the_fallen_mu():
    """(3)'s gain G pi a b c11 / (4 W mu) grows as (P) lowers mu: at small creep (2)-(3) is linear,
    F = 4 W mu k_eps slip / pi = G a b c11 slip, independent of W and mu (Kalker's creep stiffness
    is the contact's, not the friction's): the falling law's force at a slip speed of 2 m/s is that;
    at any creep it is (2)-(3) evaluated with eps_gain at the fallen mu."""
    W, mu0, A, B = 7000.0, 0.025, 0.4, 0.6
    G, a, b, c11 = 8.0e10, 4.0e-3, 3.0e-3, 4.2
    k0 = eps_gain(G, a, b, c11, W, mu0)
    w = 2.0
    mu = mu0 * ((1.0 - A) * math.exp(-B * w) + A)                 # (P) by hand
    slip = 1e-9                                                   # eps ~ 2e-5: linear to 1e-9
    f = falling_adhesion_force(slip, w, W, mu0, k0, A, B)
    assert f == pytest.approx(G * a * b * c11 * slip, rel=1e-8)
    for slip in (1e-4, 1e-3, 0.02, 0.3):
        e = eps_gain(G, a, b, c11, W, mu) * slip
        expect = 2.0 * W * mu / math.pi * (math.atan(e) + e / (1.0 + e * e))
        assert falling_adhesion_force(slip, w, W, mu0, k0, A, B) == pytest.approx(expect, rel=1e-12)
