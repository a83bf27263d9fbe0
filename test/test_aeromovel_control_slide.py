"""The propulsion's wheel-slide detector against the encoder's quantisation (issue 22, items 3 and
5: the robustness matrix's 0.1 m encoder): a departure at 0.9 m/s^2 read by an independent model of
the pulse-count encoder (``model/sensors.py``: n = round(x / res), v_k = (n_k - n_{k-m}) res / W)
and of the phonic wheels (the rim speed's mean over each tick), fed to the trajectory controller's
slip measurement and the cascade's slide limiter; and the cascade's use of the mass estimate."""
import math

import pytest

from aeromovel_twin.analysis.closed_loop import run_graph
from aeromovel_twin.control.propulsion import CascadeController
from aeromovel_twin.control.quantum import Quantum
from aeromovel_twin.control.trajectory import TrajectoryController

T = 0.05          # the sensors' sample period and the controller's tick [s]
W = 0.2           # the encoder's speed window [s]
A = 0.9           # the departure's acceleration [m/s^2]
R = 0.25          # the nominal wheel radius [m]


def _departure(res_m, rim_accel_mps2, t_end=14.0):
    """Per tick (t, measured speed, phonic-wheel speeds) of a vehicle at A from rest whose wheels'
    rim accelerates at rim_accel_mps2 (= A: rolling; less: sliding), and the true slip."""
    m = int(round(W / T))
    counts = []
    out = []
    for k in range(1, int(round(t_end / T)) + 1):
        t = k * T
        counts.append(math.floor(0.5 * A * t * t / res_m + 0.5))
        v_meas = (counts[-1] - counts[-1 - m]) * res_m / W if len(counts) > m else 0.0
        rim = rim_accel_mps2 * (t - 0.5 * T)            # the mean over the last tick
        out.append((t, v_meas, [rim / R, rim / R], 1.0 - rim_accel_mps2 / A))
    return out


def _run(samples):
    """Feed the samples through TrajectoryController.wheel_slip and the cascade's slide limiter;
    returns the ticks at which the limiter acts."""
    tc = TrajectoryController()
    cas = tc.cascade
    acting = []
    for t, v, ws, _ in samples:
        cas.set_slip(tc.wheel_slip(t, 1.0, v, ws))
        cas._slide_limit(T)
        if cas.sliding:
            acting.append(t)
    return acting, tc


@pytest.mark.parametrize("res_m", [0.032, 0.1])
def test_rolling_wheels_read_by_a_coarse_encoder_are_no_slide(res_m):
    """Wheels rolling with the vehicle (no slip at all): the encoder's lag (W/2 times the
    acceleration) and its quantum res / W (0.5 m/s at 0.1 m: a raw slip of ~0.25 at 2 m/s) must
    not read as a slide. The rectified, unaligned slip of before held the 0.1 m encoder's loaded
    departure at the limiter's 0.1 m/s^2 floor (no arrival in 200 s)."""
    acting, tc = _run(_departure(res_m, A))
    assert acting == []
    assert tc.speed_quantum.q == pytest.approx(res_m / W)


@pytest.mark.parametrize("res_m", [0.032, 0.1])
def test_sliding_wheels_are_detected_within_a_second_of_passing_three_speed_quanta(res_m):
    """The empty vehicle on mu 0.015: the unpowered wheels' rim accelerates at only ~0.62 m/s^2
    (their adhesion, eq. (5)) while the vehicle does 0.9: the true slip 1 - 0.62 / 0.9 = 0.31 is
    there from the start, but the slide is only measurable above a few speed quanta; it is seen
    within 1 s of the speed at which 3 quanta are passed (0.48 / 1.5 m/s)."""
    samples = _departure(res_m, 0.62)
    acting, _ = _run(samples)
    assert acting
    v_gate = 3.0 * res_m / W
    assert acting[0] <= v_gate / A + 1.0


def test_speed_quantum_is_the_smallest_nonzero_reading():
    q = Quantum()
    assert q.update(0.0) == 0.0
    for v in (0.5, 1.0, 1.5, -0.5, 2.0, float("nan")):
        q.update(v)
    assert q.q == 0.5


def test_cascade_waits_for_the_mass_estimate_to_leave_its_prior():
    """The estimator publishes its prior (10 922 kg) from the start; with the 0.1 m encoder its
    first update comes after 2 m/s. The cascade takes an estimate past mass_estimate_after_mps only
    once it has moved from that prior (else the empty vehicle is pushed as a loaded one: |a| 1.18),
    and a value that never moves (the estimator off) past twice that speed."""
    ref = (0.0, 3.0, 0.5)
    c = CascadeController()
    c.set_mass(10922.0)
    c.step(0.0, "gf_pull", ref, 0.0, 2.5, 101325.0, 101325.0)
    assert c.mass_kg == c.p.nominal_mass_kg
    c.set_mass(6100.0)
    c.step(0.05, "gf_pull", ref, 0.0, 2.5, 101325.0, 101325.0)
    assert c.mass_kg == 6100.0
    fixed = CascadeController()
    fixed.set_mass(10922.0)
    fixed.step(0.0, "gf_pull", ref, 0.0, 2.5, 101325.0, 101325.0)
    assert fixed.mass_kg == fixed.p.nominal_mass_kg
    fixed.step(0.05, "gf_pull", ref, 0.0, 4.5, 101325.0, 101325.0)
    assert fixed.mass_kg == 10922.0


@pytest.mark.slow
def test_loaded_vehicle_with_the_0_1_m_encoder_arrives_at_both_stations():
    """The matrix row "encoder 0.1 m", loaded: before, no arrival within 200 s (the speed quantum
    read as a slide). Now both stations, comfort held; the stop is within 0.08 m (the 0.05 m target
    is not met: the encoder's +-0.05 m position quantum at the stop, docs/control.md)."""
    summary, _ = run_graph(sets=["aeromovel_plant.vehicle.mass_kg=11500.0",
                                 "aeromovel_sensors.pulse_resolution_m=0.1"])
    legs = summary["legs"]
    assert [leg["to"] for leg in legs] == ["Fazenda", "Gasometro"]
    for leg in legs:
        assert abs(leg["stop_error_m"]) <= 0.08, leg
        assert leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0, leg
