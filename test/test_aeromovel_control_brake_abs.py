"""ABS (aeromovel_twin.control.abs): full brake demand on mu = 0.025 with the discs alone, on the
real plant with the phonic-wheel and encoder models; and the slip loop's logic."""
import math

import pytest

from aeromovel_twin.analysis.brake_stop import simulate_abs_stop
from aeromovel_twin.control.abs import AbsController, AbsParams, TruckAbs, measured_slip
from aeromovel_twin.model.adhesion import adhesion_force, eps_gain
from aeromovel_twin.model.params import AeromovelParams, ParameterError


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


def test_bad_abs_parameters_are_rejected():
    with pytest.raises(ParameterError) as e:
        AbsParams(target_slip=0.2, release_slip=0.1)
    assert e.value.key == "abs.release_slip"
    with pytest.raises(ParameterError):
        AbsParams(release_time_s=-1.0)
