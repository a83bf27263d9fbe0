"""The propulsion's wheel-slide detector against the encoder's quantisation (issue 22, items 3 and
5: the robustness matrix's 0.1 m encoder): a departure at 0.9 m/s^2 read by an independent model of
the pulse-count encoder (``model/sensors.py``: n = round(x / res), v_k = (n_k - n_{k-m}) res / W)
and of the phonic wheels (the rim speed's mean over each tick), fed to the trajectory controller's
slip measurement and the cascade's slide limiter; and the cascade's use of the mass estimate."""
import math

import pytest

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


def test_the_slower_trucks_slide_reads_the_same_on_the_return_leg():
    """Mirror symmetry: the departure towards Gasometro (speeds and wheel speeds negative) with
    truck 2's rim at 0.7 of truck 1's reads, tick by tick, the slip of the same departure towards
    Fazenda: the slower truck is the one of smaller |w| on either leg (slip 1 - 0.7 once the
    encoder's speed is past the gate)."""
    fwd, back = TrajectoryController(), TrajectoryController()
    slips = []
    for t, v, ws, _ in _departure(0.032, A):
        ws2 = [ws[0], 0.7 * ws[1]]
        a = fwd.wheel_slip(t, 1.0, v, ws2)
        b = back.wheel_slip(t, -1.0, -v, [-w for w in ws2])
        assert b == pytest.approx(a, abs=1e-12)
        slips.append(a)
    assert slips[-1] == pytest.approx(0.3, abs=0.02)


def test_speed_quantum_is_the_smallest_nonzero_reading():
    q = Quantum()
    assert q.update(0.0) == 0.0
    for v in (0.5, 1.0, 1.5, -0.5, 2.0, float("nan")):
        q.update(v)
    assert q.q == 0.5


def test_speed_quantum_is_learned_from_the_return_legs_negative_readings():
    """A run that starts on the return leg (or a controller restarted there) reads only negative
    speeds: the quantum is their smallest magnitude, 0.16 m/s for the 3.2 cm encoder."""
    q = Quantum()
    for v in (-0.48, -0.16, -0.32, -1.6):
        q.update(v)
    assert q.q == pytest.approx(0.032 / W, rel=1e-12)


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


def _cruise_measurements(res_m, r_true_m=0.25, t_end=40.0):
    """BrakeMeasurements of a cruise at 11.7 m/s +- 0.2 (|a| <= 0.1 m/s^2) read by the encoder
    model (position n res, speed over W, acceleration over W: quantum res / W^2) and the phonic
    wheels of a wheel of radius r_true_m rolling without slip."""
    from aeromovel_twin.control.brake import BrakeMeasurements
    m = int(round(W / T))
    n, v_hist = [], []
    out = []
    for k in range(1, int(round(t_end / T)) + 1):
        t = k * T
        x = 11.7 * t - 0.4 * math.cos(0.5 * t) + 0.4
        n.append(math.floor(x / res_m + 0.5))
        v = (n[-1] - n[-1 - m]) * res_m / W if len(n) > m else 11.7
        v_hist.append(v)
        a = (v_hist[-1] - v_hist[-1 - m]) / W if len(v_hist) > m else 0.0
        u = 11.7 + 0.2 * math.sin(0.5 * (t - 0.5 * T))     # the rim speed's mean over the tick
        out.append(BrakeMeasurements(t_s=t, phase="gf_push", position_m=n[-1] * res_m, speed_mps=v,
                                     acceleration_mps2=a, p1al_pa=106000.0, p2al_pa=101325.0,
                                     wheel_speeds_radps=[u / r_true_m, u / r_true_m]))
    return out


@pytest.mark.parametrize("res_m", [0.032, 0.1])
def test_wheel_radius_estimate_at_cruise_is_not_biased_by_the_encoders_quantum(res_m):
    """The brake controller's wheel radius against the encoder (control/wheel_radius.py), the
    true radius the nominal 0.25 m: the estimate stays within its 0.5 % deadband (the nominal
    radius). With the 0.1 m encoder the cruise check on the measured acceleration (quantum
    2.5 m/s^2: only its zero readings passed) and a rolling check tighter than the speed quantum
    selected the ticks by their own pulse count: here r_hat -0.7 % (in the loaded closed loop
    +0.8 %, and the stop +0.075 m)."""
    from aeromovel_twin.control.brake import StationStopController
    c = StationStopController()
    for meas in _cruise_measurements(res_m):
        c.step(T, meas)
    assert c.radius._dist / c.radius._angle == pytest.approx(0.25, rel=1e-3)
    assert c.radius.radius_m == 0.25
    assert c.radius._dist > 400.0        # every tick of the 468 m cruise counted (the sums telescope)
