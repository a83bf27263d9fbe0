"""The controllers' drift estimates (issue 22, item 3): the ambient pressure (control.ambient)
and the wheel radius (control.wheel_radius) on synthetic signals with known answers, and on the
closed-loop graph a sample of the robustness matrix (benchmarks/aeromovel_control.py --matrix-only
prints all of it): the stop error within 5 cm with the plant off-nominal and the controllers
unchanged."""
import math

import pytest

from aeromovel_twin.analysis.closed_loop import run_graph
from aeromovel_twin.control.ambient import AmbientEstimator, AmbientParams
from aeromovel_twin.control.wheel_radius import WheelRadiusEstimator, WheelRadiusParams
from twin_spec import ParameterError

DT = 0.0625      # [s] exact in binary: the settling time is a whole number of ticks


def test_ambient_taken_at_start_up_from_equalised_chambers_at_rest():
    est = AmbientEstimator(AmbientParams(), 101325.0)
    est.update(0.0, (False, False), 0.0, (98330.0, 98320.0))
    assert est.p_atm == pytest.approx(98325.0, abs=1e-9) and est.estimated
    # unequal chambers (a line holding a pressure) are not the ambient
    est2 = AmbientEstimator(AmbientParams(), 101325.0)
    est2.update(0.0, (False, False), 0.0, (98325.0, 95000.0))
    assert est2.p_atm == 101325.0 and not est2.estimated


def test_ambient_follows_a_vented_chamber_after_the_settling_time_as_a_first_order_filter():
    p = AmbientParams(settle_s=2.0, filter_s=1.0)
    est = AmbientEstimator(p, 101325.0)
    est.update(0.0, (False, False), 0.0, (101325.0, 101325.0))     # start-up: 101 325 Pa
    t, reading = 0.0, 104325.0
    # moving: held whatever the chambers read
    for _ in range(100):
        t += DT
        est.update(t, (True, True), 3.0, (reading, reading))
    assert est.p_atm == 101325.0
    # at rest and vented: nothing during the settling time, then the discrete low-pass
    # p_k = p_{k-1} + (dt / tau) (reading - p_{k-1}), an exact geometric approach
    n_settle = int(round(p.settle_s / DT))
    for _ in range(n_settle):
        t += DT
        est.update(t, (True, False), 0.0, (reading, 90000.0))
    assert est.p_atm == 101325.0
    n = 40
    for _ in range(n + 1):
        t += DT
        est.update(t, (True, False), 0.0, (reading, 90000.0))
    expect = reading - (reading - 101325.0) * (1.0 - DT / p.filter_s) ** (n + 1)
    assert est.p_atm == pytest.approx(expect, rel=1e-12)
    # a reading outside the plausible range is a fault, not the ambient
    before = est.p_atm
    for _ in range(200):
        t += DT
        est.update(t, (True, True), 0.0, (50000.0, 50000.0))
    assert est.p_atm == before


def test_ambient_settling_time_counts_from_the_start_of_each_vented_rest():
    """A vented rest shorter than settle_s, a move, a new vented rest: the chamber is read only
    settle_s after the NEW rest began (the first reading, without a start-up estimate, is the
    reading itself); before, the transmitter may still see the vacuum of the leg."""
    p = AmbientParams(settle_s=2.0, filter_s=1.0, startup_band_pa=0.0)
    est = AmbientEstimator(p, 101325.0)
    t, reading = 0.0, 99325.0
    for _ in range(int(round(1.5 / DT))):                 # 1.5 s vented at rest: too short
        est.update(t, (True, True), 0.0, (reading, reading))
        t += DT
    for _ in range(int(round(3.0 / DT))):                 # 3 s moving
        est.update(t, (True, True), 4.0, (reading, reading))
        t += DT
    t_rest = t
    while t - t_rest < p.settle_s:                        # the new rest: nothing before settle_s
        est.update(t, (True, True), 0.0, (reading - 5000.0, reading - 5000.0))
        assert not est.estimated and est.p_atm == 101325.0, t - t_rest
        t += DT
    est.update(t, (True, True), 0.0, (reading, reading))
    assert est.estimated and est.p_atm == reading


def test_ambient_params_refuse_an_empty_plausible_range():
    with pytest.raises(ParameterError):
        AmbientParams(lo_pa=1.1e5, hi_pa=1.0e5)


def _cruise(est, r_true, v=12.0, a=0.0, dist=200.0, q=0.032):
    """Feed the estimator a run at speed v [m/s]: the encoder quantised at q [m], the phonic
    wheels w = v / r_true (rolling); returns the estimate."""
    x = 0.0
    t = 0.0
    while x < dist:
        x += v * DT
        t += DT
        est.update(DT, math.floor(x / q) * q, (v / r_true, v / r_true), True, v, a)
    return est.radius_m


def test_wheel_radius_from_encoder_and_phonic_wheels_at_cruise():
    # 2 % small: the ratio of the encoder's count to the wheels' angle, within the quantum over
    # the distance counted (0.032 m / 200 m = 0.016 %)
    r = _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), 0.245)
    assert abs(r / 0.245 - 1.0) < 2e-4
    # within the deadband (0.2 % off): the nominal radius is kept
    assert _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), 0.2505) == 0.25
    # while accelerating, or below 100 m counted, nothing is taken
    assert _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), 0.245, a=0.8) == 0.25
    assert _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), 0.245, dist=60.0) == 0.25
    # clamped to the nominal +- max_deviation
    assert _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), 0.20) == pytest.approx(0.25 * 0.95)


@pytest.mark.parametrize("r_true, r_expect", [(0.20, 0.25 * 0.95), (0.30, 0.25 * 1.05),
                                              (0.26, 0.26)])
def test_wheel_radius_estimate_is_clamped_on_both_sides_of_the_nominal(r_true, r_expect):
    """A ratio beyond nominal x (1 -+ max_deviation) (a slipping encoder wheel, a sensor fault)
    gives the clamp, on either side; inside it the ratio itself (within the encoder's quantum
    over 200 m)."""
    r = _cruise(WheelRadiusEstimator(WheelRadiusParams(), 0.25), r_true)
    assert r == pytest.approx(r_expect, rel=2e-4)


SAMPLE = [
    ("ambient -3 kPa, empty", ["aeromovel_plant.vehicle.mass_kg=5620.0",
                               "aeromovel_plant.gas.atmospheric_pressure_pa=98325.0"]),
    ("wheel radius -2 %, loaded", ["aeromovel_plant.vehicle.mass_kg=11500.0",
                                   "aeromovel_plant.vehicle.wheel_radius_m=0.245"]),
    ("piston leakage x3, loaded (the drained cushion ahead at Gasometro)",
     ["aeromovel_plant.vehicle.mass_kg=11500.0", "aeromovel_plant.leakage.piston_leak_area_m2=0.015"]),
    ("valves 2 s, loaded (the air brake's preview on the measured stroke)",
     ["aeromovel_plant.vehicle.mass_kg=11500.0", "aeromovel_plant.actuators.vp_stroke_time_s=2.0",
      "aeromovel_plant.actuators.va_stroke_time_s=2.0",
      "aeromovel_plant.actuators.ppu_stroke_time_s=2.0"]),
    ("encoder 0.1 m, loaded (no arrival when its speed quantum read as wheel slide)",
     ["aeromovel_plant.vehicle.mass_kg=11500.0", "aeromovel_sensors.pulse_resolution_m=0.1"]),
    ("valves 3 s, empty (the departure's inversion on Vp1's measured stroke)",
     ["aeromovel_plant.vehicle.mass_kg=5620.0", "aeromovel_plant.actuators.vp_stroke_time_s=3.0",
      "aeromovel_plant.actuators.va_stroke_time_s=3.0",
      "aeromovel_plant.actuators.ppu_stroke_time_s=3.0"]),
    ("seal table, empty", ["aeromovel_plant.vehicle.mass_kg=5620.0",
                           "aeromovel_plant.line.seal_positions_m=[0.0, 200.0, 450.0, 655.0]",
                           "aeromovel_plant.line.seal_friction_factor=[1.0, 1.4, 0.8, 1.2]",
                           "aeromovel_plant.line.seal_leak_factor=[1.0, 3.0, 1.5, 2.0]"]),
]
SAMPLE_SLOW = [
    ("ambient +3 kPa, loaded", ["aeromovel_plant.vehicle.mass_kg=11500.0",
                                "aeromovel_plant.gas.atmospheric_pressure_pa=104325.0"]),
    ("wheel radius +2 %, empty", ["aeromovel_plant.vehicle.mass_kg=5620.0",
                                  "aeromovel_plant.vehicle.wheel_radius_m=0.255"]),
    ("blower drive ramp 45 s, loaded", ["aeromovel_plant.vehicle.mass_kg=11500.0",
                                        "aeromovel_plant.actuators.blower_ramp_s=45.0"]),
]


def _holds(sets):
    summary, _ = run_graph(sets=sets)
    legs = summary["legs"]
    assert [l["to"] for l in legs] == ["Fazenda", "Gasometro"]
    for leg in legs:
        assert abs(leg["stop_error_m"]) <= 0.05, leg
        assert leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0, leg


@pytest.mark.parametrize("label,sets", SAMPLE, ids=[c[0] for c in SAMPLE])
def test_stop_within_5_cm_on_a_sample_of_the_robustness_matrix(label, sets):
    _holds(sets)


@pytest.mark.slow
@pytest.mark.parametrize("label,sets", SAMPLE_SLOW, ids=[c[0] for c in SAMPLE_SLOW])
def test_stop_within_5_cm_on_more_of_the_robustness_matrix(label, sets):
    _holds(sets)


def test_without_the_estimates_the_same_drifts_miss_the_stop():
    """The estimates are what holds the stop: with them off, wheel radius -2 % misses by > 5 cm."""
    summary, _ = run_graph(sets=["aeromovel_plant.vehicle.mass_kg=5620.0",
                                 "aeromovel_plant.vehicle.wheel_radius_m=0.245",
                                 "aeromovel_brake_controller.wheel_radius.enabled=0"])
    assert max(abs(l["stop_error_m"]) for l in summary["legs"]) > 0.05


def test_ambient_start_up_reading_is_taken_once_then_held_until_a_vented_rest():
    """The start-up shortcut (chambers at rest within startup_band_pa of each other) gives the
    FIRST estimate only: later rests with equal but unvented chambers (a line equalised at some
    other pressure, e.g. through its leaks) leave the estimate as it is; only a vented rest moves it."""
    p = AmbientParams(settle_s=2.0, filter_s=1.0)
    est = AmbientEstimator(p, 101325.0)
    est.update(0.0, (False, False), 0.0, (100000.0, 100000.0))
    assert est.estimated and est.p_atm == 100000.0
    t = 0.0
    for _ in range(40):                 # the same rest goes on, the chambers drift (still in band)
        t += DT
        est.update(t, (False, False), 0.0, (100200.0, 100100.0))
    assert est.p_atm == 100000.0
    for _ in range(40):                 # a leg
        t += DT
        est.update(t, (False, False), 4.0, (95000.0, 105000.0))
    for _ in range(100):                # the next rest, equalised at 101 000 Pa, no valve open
        t += DT
        est.update(t, (False, False), 0.0, (101000.0, 101100.0))
    assert est.p_atm == 100000.0
