"""The closed-loop station stop (aeromovel_twin.control.brake) on the real plant model with the
sensor models and their noise: stop error, comfort, mass scheduling, the stand-in reference, and
malformed measurements."""
import math

import numpy as np
import pytest

from aeromovel_twin.analysis.brake_stop import brake_figures, comfort, leg_metrics, simulate_brake_trip
from aeromovel_twin.control.brake import (BrakeControlParams, BrakeMeasurements, StationStopController,
                                          StopReference)
from aeromovel_twin.model.params import ParameterError


@pytest.fixture(scope="module")
def trips():
    """Round trips (GF then FG) with the estimator on, noise on, default gains: one per mass."""
    return {m: simulate_brake_trip(mass_kg=m) for m in (5620.0, 8000.0, 10922.0)}


@pytest.mark.parametrize("mass", [5620.0, 8000.0, 10922.0])
def test_stop_error_within_5_cm_at_both_stations_for_any_load_without_retuning(trips, mass):
    legs = trips[mass]["legs"]
    assert [round(L["station_m"]) for L in legs] == [655, 0]
    for L in legs:
        assert abs(L["entry_speed_mps"]) > 10.0          # a realistic braking entry (~12 m/s)
        assert abs(L["stop_error_m"]) <= 0.05, L
    assert np.max(np.abs(trips[mass]["buffer"])) == 0.0   # never near the pipe ends


@pytest.mark.parametrize("mass", [5620.0, 8000.0, 10922.0])
def test_comfort_limits_hold_on_the_true_acceleration_filtered_over_half_a_second(trips, mass):
    for L in trips[mass]["legs"]:
        assert L["max_abs_acceleration_mps2"] <= 1.0, L
        assert L["max_abs_jerk_mps3"] <= 1.0, L
        assert L["max_abs_acceleration_mps2"] >= 0.6     # it really brakes (the reference's 0.7)


@pytest.mark.parametrize("mass", [5620.0, 10922.0])
def test_mass_estimate_before_braking_is_within_1_percent(trips, mass):
    for L in trips[mass]["legs"]:
        assert abs(L["mass_estimate_kg"] / mass - 1.0) < 0.01, L


def test_fixed_gains_for_the_loaded_vehicle_miss_the_target_with_the_empty_one(trips):
    """Estimator off (m_hat = 10 922 kg, Sarmanho et al.'s comparison): the empty vehicle gets twice
    the force per unit error and per m/s^2 of reference: it overshoots the stop target and the comfort
    limit, while the scheduled controller holds both (same gains, same noise)."""
    fixed = brake_figures(masses=(), fixed_masses=(5620.0,), abs_masses=())["fixed_gains"][5620.0]
    adaptive = trips[5620.0]
    assert [L["mass_estimate_kg"] for L in fixed] == [10922.0, 10922.0]
    err_fixed = max(abs(L["stop_error_m"]) for L in fixed)
    err_adapt = max(abs(L["stop_error_m"]) for L in adaptive["legs"])
    assert err_fixed > 0.05 and err_fixed > 3.0 * err_adapt
    j_fixed = max(L["max_abs_jerk_mps3"] for L in fixed)
    j_adapt = max(L["max_abs_jerk_mps3"] for L in adaptive["legs"])
    assert j_fixed > 1.0 and j_fixed > 1.2 * j_adapt     # comfort lost without the estimate


def test_stand_in_reference_stops_at_the_target_within_its_limits():
    for u0, D in ((12.0, 110.0), (12.0, 150.0), (9.0, 110.0), (12.0, 80.0)):
        ref = StopReference(u0, D, decel=0.7, jerk=0.7, decel_max=1.0)
        t = np.arange(0.0, ref.total + 1.0, 0.001)
        s, u, d = np.array([ref.at(x) for x in t]).T
        assert s[-1] == pytest.approx(D if D >= StopReference.stopping_distance(u0, 1.0, 0.7) else
                                      StopReference.stopping_distance(u0, 1.0, 0.7), abs=1e-6)
        assert u[-1] == 0.0 and u[0] == pytest.approx(u0)
        # the state is consistent: s' = u, u' = -d (numerical derivatives)
        assert np.max(np.abs(np.gradient(s, t) - u)) < 1e-2
        assert np.max(np.abs(np.gradient(u, t)[1:-1] + d[1:-1])) < 1e-2
        assert np.max(d) <= 1.0 + 1e-12 and np.min(d) >= 0.0
        assert np.max(np.abs(np.diff(d) / 0.001)) <= 0.7 + 1e-6       # jerk-limited


def test_comfort_filter_of_a_known_signal():
    t = np.arange(0, 10, 0.05)
    a = 0.5 * np.sin(t)                                  # jerk 0.5 cos t
    amax, jmax = comfort(t, a, 0.5)
    assert amax == pytest.approx(0.5, rel=0.02) and jmax == pytest.approx(0.5, rel=0.02)


def _meas(**kw):
    base = dict(t_s=1.0, phase="gf_braking", position_m=560.0, speed_mps=12.0, acceleration_mps2=0.0,
                p1al_pa=101325.0, p2al_pa=101325.0, wheel_speeds_radps=[48.0, 48.0])
    base.update(kw)
    return BrakeMeasurements(**base)


@pytest.mark.parametrize("bad", [
    dict(position_m=math.nan), dict(speed_mps=math.inf), dict(acceleration_mps2=math.nan),
    dict(p1al_pa=math.nan, p2al_pa=-math.inf), dict(wheel_speeds_radps=[math.nan, 1.0]),
    dict(wheel_speeds_radps=[1.0]), dict(wheel_speeds_radps="xx"), dict(reference=[math.nan] * 5),
    dict(reference=[1.0, 2.0]), dict(brake_command_pa=math.nan), dict(vp1_command=math.inf),
])
def test_malformed_measurements_never_give_nan_commands(bad):
    c = StationStopController()
    for k in range(40):
        cmd = c.step(0.05, _meas(t_s=1.0 + 0.05 * k, position_m=560.0 + 0.6 * k, **bad) if "position_m" not in bad
                     else _meas(t_s=1.0 + 0.05 * k, **bad))
        for v in cmd.as_inputs().values():
            assert math.isfinite(v)
        assert 0.0 <= cmd.vp1 <= 1.0 and 0.0 <= cmd.va1 <= 1.0 and 0.0 <= cmd.va2 <= 1.0
        assert 0.0 <= cmd.brake_pressure_pa <= 9.4e6
    assert c.step(math.nan, _meas()).brake_pressure_pa >= 0.0


def test_ownership_follows_the_phase():
    c = StationStopController()
    assert not c.step(0.05, _meas(phase="gf_push")).owned
    cmd = c.step(0.05, _meas(phase="gf_braking"))
    assert cmd.owned and cmd.vp1 == 0.0
    held = c.step(0.05, _meas(phase="stopped_fazenda", speed_mps=0.0))
    assert held.owned and held.brake_pressure_pa == 9.4e6 and held.va1 == held.va2 == 1.0


def test_bad_gains_are_rejected_with_key_and_range():
    with pytest.raises(ParameterError) as e:
        BrakeControlParams(kx_1ps2=-1.0)
    assert e.value.key == "brake_control.kx_1ps2" and "1/s^2" in e.value.accepted
    with pytest.raises(ParameterError) as e:
        BrakeControlParams(decel_mps2=0.9, decel_max_mps2=0.8)
    assert e.value.key == "brake_control.decel_max_mps2"


def test_leg_metrics_of_a_known_record():
    """leg_metrics on a hand-made record: the stop is the last sample of the phase that follows the
    braking phase, the rim-speed ratio is w r / |v| (its minimum while |v| >= 0.3 m/s), times and
    the ABS time come from the samples."""
    phases = ["gf_propulsion"] * 2 + ["gf_braking"] * 5 + ["stopped_fazenda"] * 3 + ["fg_propulsion"] * 2
    n = len(phases)
    x = np.arange(n, dtype=float) * 10.0 + 1.0            # every sample its own position
    v = np.array([12.0, 12.0, 10.0, 8.0, 4.0, 2.0, 0.2, 0.0, 0.0, 0.0, -1.0, -2.0])
    r = 0.25
    w = np.column_stack([v / r, v / r])
    w[4, 1] = 0.5 * 4.0 / r                                 # truck 2 at half the rim speed once
    res = {"t": np.arange(n) * 0.05, "x": x, "a": np.zeros(n), "v": v, "w": w, "phase": phases,
           "wheel_radius_m": r, "tick_s": 0.05, "abs_active": np.array([0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0, 0]),
           "mass_estimate_kg": np.full(n, 7000.0)}
    L = leg_metrics(res, "gf_braking", 95.0)
    assert L["stop_position_m"] == x[9] and L["stop_error_m"] == x[9] - 95.0   # end of the stop phase
    assert L["entry_x_m"] == x[2] and L["entry_speed_mps"] == 10.0
    assert L["braking_time_s"] == pytest.approx(4 * 0.05)
    assert L["abs_active_s"] == pytest.approx(2 * 0.05)
    assert L["min_rim_speed_ratio"] == pytest.approx(0.5)
    assert L["mass_estimate_kg"] == 7000.0
    assert leg_metrics(res, "fg_braking", 0.0) is None


def test_comfort_of_three_samples():
    """The shortest record comfort() evaluates: a filter of one sample gives |a| and its slope."""
    assert comfort([0.0, 0.05, 0.1], [0.0, 0.1, 0.2], filter_s=0.05) == pytest.approx((0.2, 2.0))
    assert comfort([0.0, 0.05], [0.0, 0.1]) == (0.0, 0.0)


def test_braking_stops_at_the_reference_target_when_it_is_not_the_station():
    """A fresh trajectory reference names the stop target (an immediate stop on the line plans one
    short of the station): the brake controller takes it; without a reference, the station."""
    patm = 101325.0

    def enter(reference):
        c = StationStopController()
        c.step(0.05, BrakeMeasurements(10.0, "gf_braking", 540.0, 12.0, 0.0, patm, patm, [48.0, 48.0],
                                       reference, 0.0, 0.0, 0.0))
        return c.target_m
    assert enter((540.0, 12.0, -0.5, 600.0, 2.0)) == 600.0
    assert enter(None) == pytest.approx(655.0, abs=1.0)


def test_station_stop_controller_feeds_the_measured_wheel_speeds_to_its_abs():
    """The braking tick hands the phonic-wheel speeds to the ABS: the commanded slips are the
    measured creep (4) of each truck, not zeros."""
    from aeromovel_twin.control.abs import measured_slip
    patm = 101325.0
    c = StationStopController()
    r = c.veh.wheel_radius_m
    ws = [0.5 * 10.0 / r, 0.8 * 10.0 / r]
    for k in range(3):
        cmd = c.step(0.05, BrakeMeasurements(10.0 + 0.05 * k, "gf_braking", 560.0 + 0.5 * k, 10.0, -0.7,
                                             patm, patm + 2000.0, ws, None, 0.0, 0.0, 0.0))
    floor = c.abs.p.slip_floor_mps
    assert cmd.slips == pytest.approx((measured_slip(10.0, ws[0], r, floor),
                                       measured_slip(10.0, ws[1], r, floor)), rel=0.05)


@pytest.mark.parametrize("u0", [0.2, 0.4])
def test_stand_in_reference_from_a_walking_speed_is_triangular_and_stops_where_it_says(u0):
    """Below u0 = a^2 / j the deceleration peaks at sqrt(u0 j) (no constant part): the profile is
    consistent (s' = u, u' = -d), jerk-limited, and stops at stopping_distance()."""
    ref = StopReference(u0, 0.0, decel=0.7, jerk=0.7, decel_max=1.0)
    t = np.arange(0.0, ref.total + 1.0, 1e-3)
    s, u, d = np.array([ref.at(x) for x in t]).T
    assert s[-1] == pytest.approx(StopReference.stopping_distance(u0, 0.7, 0.7), abs=1e-6)
    assert u[-1] == 0.0 and np.max(d) == pytest.approx(math.sqrt(u0 * 0.7), rel=1e-3)
    assert np.max(np.abs(np.gradient(s, t) - u)) < 1e-3
    assert np.max(np.abs(np.gradient(u, t)[1:-1] + d[1:-1])) < 1e-2
    assert np.max(np.abs(np.diff(d) / 1e-3)) <= 0.7 + 1e-6


def _front_valve_after(band_pa, x0_m, u0_mps, deficit_pa, ticks=12):
    """FG braking towards Gasometro (x = 0) from x0 at u0 [m/s] with both chambers held at
    ``deficit_pa`` below ambient (no air force): the valve ahead's (Va1's) last opening."""
    patm = 101325.0
    c = StationStopController(BrakeControlParams(front_vacuum_band_pa=band_pa))
    r = c.veh.wheel_radius_m
    cmd = None
    for k in range(ticks):
        x = x0_m - u0_mps * 0.05 * k
        cmd = c.step(0.05, BrakeMeasurements(10.0 + 0.05 * k, "fg_braking", x, -u0_mps, 0.0,
                                             patm - deficit_pa, patm - deficit_pa,
                                             [-u0_mps / r, -u0_mps / r], None, 0.0, 0.0, 0.0))
    return cmd.va1, c


def test_front_valve_lets_air_into_a_drained_cushion_only_when_the_brakes_are_short():
    """A chamber ahead below ambient pulls the vehicle on. While the demand exceeds what the air
    and the discs give (here 2 m left at 3 m/s: 2.25 m/s^2 needed, the discs give ~0.2), the valve
    ahead opens by at least deficit / front_vacuum_band_pa (1 kPa / 500 Pa: fully); with the
    guard off, the inverted chamber equation alone keeps it nearly shut (it expects the vehicle
    to compress the cushion). With the distance to spare (300 m), the guard does not act."""
    short_on, c = _front_valve_after(500.0, 2.0, 3.0, 1000.0)
    short_off, _ = _front_valve_after(0.0, 2.0, 3.0, 1000.0)
    assert c.direction < 0
    assert short_on == 1.0 and short_off < 0.5
    spare_on, _ = _front_valve_after(500.0, 300.0, 3.0, 1000.0)
    spare_off, _ = _front_valve_after(0.0, 300.0, 3.0, 1000.0)
    assert spare_on == spare_off
    # half the band's deficit: at least half open
    half_on, _ = _front_valve_after(500.0, 2.0, 3.0, 250.0)
    assert half_on >= 0.5
