"""The measurement model (aeromovel_twin.model.sensors): encoder quantisation, forward differences,
membrane sensor noise and lag, parameter validation."""
import math

import numpy as np
import pytest

from aeromovel_twin.model.sensors import AeromovelSensors, SensorParams, measure_arrays
from aeromovel_twin.model.params import ParameterError

RES = 0.032


def _trip(T_end=40.0, dt=0.05):
    """A smooth speed profile 0 -> ~9 m/s -> 0 and its exact integral."""
    t = np.arange(0.0, T_end + 1e-9, dt)
    v = 9.0 * np.sin(np.pi * t / T_end) ** 2
    x = 12.0 + 9.0 * (t / 2 - T_end / (4 * np.pi) * np.sin(2 * np.pi * t / T_end))
    return t, x, v


def test_position_is_quantised_in_pulses_and_within_half_a_pulse():
    t, x, _ = _trip()
    m = measure_arrays(t, x, np.full_like(t, 1e5), np.full_like(t, 1e5), SensorParams(pressure_noise_std_pa=0.0))
    steps = (m["position_m"] - x[0]) / RES
    assert np.allclose(steps, np.round(steps), atol=1e-9)           # whole pulses only
    x_true = np.interp(m["t_s"], t, x)
    assert np.max(np.abs(m["position_m"] - x_true)) <= RES / 2 + 1e-12
    assert np.max(np.abs(m["position_m"] - x_true)) > RES / 4        # ... and it is really quantised


def test_speed_counts_pulses_over_the_window_and_acceleration_is_the_forward_difference():
    T = 0.2
    t, x, v = _trip()
    p = SensorParams(sample_period_s=T, pressure_noise_std_pa=0.0)
    m = measure_arrays(t, x, np.full_like(t, 1e5), np.full_like(t, 1e5), p)
    vm, am = m["speed_mps"], m["acceleration_mps2"]
    q = vm * T / RES
    assert np.allclose(q, np.round(q), atol=1e-9)                     # speed quantum = 3.2 cm / T
    # mean speed over each window agrees with the true displacement within one pulse per window
    x_true = np.interp(m["t_s"], t, x)
    v_window = np.diff(x_true) / T
    assert np.max(np.abs(vm[1:] - v_window)) <= RES / T + 1e-9
    # it follows the true speed (a lag of T/2) to within a pulse per window
    v_mid = np.interp(m["t_s"][1:] - T / 2, t, v)
    assert np.max(np.abs(vm[1:] - v_mid)) < RES / T + 0.02
    # forward difference a_{k-1} = (v_k - v_{k-1}) / T, published at sample k
    assert np.allclose(am[2:], np.diff(vm[1:]) / T, atol=1e-12)
    assert am[0] == 0.0 and am[1] == 0.0


def test_vehicle_at_rest_gives_zero_speed_despite_jitter():
    s = AeromovelSensors(SensorParams(pressure_noise_std_pa=0.0))
    for k in range(50):
        s.observe_position(0.05 * k, 37.0 + (1e-9 if k % 2 else -1e-9))
        if k % 4 == 0:
            m = s.sample(0.05 * k)
            assert m.speed_mps == 0.0 and m.acceleration_mps2 == 0.0 and m.position_m == pytest.approx(37.0, abs=1e-6)


def test_direction_is_signed_like_a_quadrature_encoder():
    t = np.arange(0, 10, 0.05)
    x = 100.0 - 3.0 * t
    m = measure_arrays(t, x, t * 0 + 1e5, t * 0 + 1e5, SensorParams(pressure_noise_std_pa=0.0))
    v = m["speed_mps"][4:]                         # once the first 0.2 s window is complete
    assert np.all(v < 0)
    assert abs(np.mean(v) + 3.0) < RES / 0.2


def test_speed_window_longer_than_the_sample_period():
    T, W = 0.05, 0.2
    t, x, v = _trip(dt=0.01)
    p = SensorParams(sample_period_s=T, speed_window_s=W, pressure_noise_std_pa=0.0)
    m = measure_arrays(t, x, np.full_like(t, 1e5), np.full_like(t, 1e5), p)
    n = np.round((m["position_m"] - x[0]) / RES).astype(int)      # the encoder count at each sample
    assert np.allclose(m["position_m"], x[0] + n * RES)
    k = 4                                                            # W / T
    vm, am = m["speed_mps"], m["acceleration_mps2"]
    assert np.allclose(vm[k:], (n[k:] - n[:-k]) * RES / W, atol=1e-12)   # pulses over the window
    assert np.all(vm[:k] == 0.0)
    assert np.allclose(am[2 * k:], (vm[2 * k:] - vm[k:-k]) / W, atol=1e-12)   # a_{j-m} at sample j
    assert np.all(am[:2 * k] == 0.0)
    # the speed is the window mean: it follows v(t - W/2) within one pulse per window
    v_mid = np.interp(m["t_s"][k:] - W / 2, t, v)
    assert np.max(np.abs(vm[k:] - v_mid)) < RES / W + 0.02
    # the position is sampled every T without lag: within half a pulse of the truth
    assert np.max(np.abs(m["position_m"] - np.interp(m["t_s"], t, x))) <= RES / 2 + 1e-12


def test_pressure_noise_statistics_and_determinism():
    sd = 40.0
    p = SensorParams(pressure_noise_std_pa=sd, seed=7)
    n = 4000
    t = np.arange(n) * 0.2
    m = measure_arrays(t, t * 0, np.full(n, 103000.0), np.full(n, 99000.0), p)
    for key, true in (("p1al_pa", 103000.0), ("p2al_pa", 99000.0)):
        e = m[key] - true
        assert abs(np.mean(e)) < 4 * sd / math.sqrt(n)               # unbiased
        assert abs(np.std(e) / sd - 1.0) < 0.05                       # the stated standard deviation
        assert abs(np.mean(np.abs(e) < sd) - 0.6827) < 0.03           # Gaussian: 68 % within 1 sigma
    assert abs(np.corrcoef(m["p1al_pa"], m["p2al_pa"])[0, 1]) < 0.06  # channels independent
    again = measure_arrays(t, t * 0, np.full(n, 103000.0), np.full(n, 99000.0), p)
    assert np.array_equal(again["p1al_pa"], m["p1al_pa"])             # same seed, same run
    other = measure_arrays(t, t * 0, np.full(n, 103000.0), np.full(n, 99000.0),
                           SensorParams(pressure_noise_std_pa=sd, seed=8))
    assert not np.array_equal(other["p1al_pa"], m["p1al_pa"])


def test_first_order_lag_matches_the_exponential_step_response():
    tau = 0.5
    s = AeromovelSensors(SensorParams(pressure_noise_std_pa=0.0, pressure_lag_s=tau))
    s.observe_pressures(0.0, 100000.0, None)      # channels arrive separately, as in the node
    s.observe_pressures(0.0, None, 100000.0)
    dt = 0.05
    for k in range(1, 41):                       # steps of +2 kPa / -1 kPa at t = 0+, every 50 ms
        s.observe_pressures(k * dt, 102000.0, None)
        s.observe_pressures(k * dt, None, 99000.0)
        if k % 10 == 0:
            m = s.sample(k * dt)
            g = 1 - math.exp(-k * dt / tau)
            assert m.p1al_pa == pytest.approx(100000.0 + 2000.0 * g, abs=1e-6)
            assert m.p2al_pa == pytest.approx(100000.0 - 1000.0 * g, abs=1e-6)


def test_ppu_pressure_transmitter_lag_noise_and_its_own_stream():
    """The PPU distribution pressure channel: its own lag (exponential step response) and noise
    (stated sigma, unbiased), drawn from its own generator: the chamber channels read the same
    numbers with or without it."""
    tau, sd = 0.05, 30.0
    s = AeromovelSensors(SensorParams(ppu_pressure_noise_std_pa=0.0, ppu_pressure_lag_s=tau))
    s.observe_pressures(0.0, ppu_pa=100000.0)
    assert math.isnan(AeromovelSensors().sample(0.0).ppu_pa)          # nothing before the first
    for k in range(1, 11):                       # a +5 kPa step at t = 0+, observed every 10 ms
        s.observe_pressures(k * 0.01, ppu_pa=105000.0)
    g = 1.0 - math.exp(-0.1 / tau)
    assert s.sample(0.1).ppu_pa == pytest.approx(100000.0 + 5000.0 * g, abs=1e-6)
    p = SensorParams(seed=3, ppu_pressure_noise_std_pa=sd, ppu_pressure_lag_s=0.0)
    with_ppu, without = AeromovelSensors(p), AeromovelSensors(p)
    e, e1, e1_ref = [], [], []
    for k in range(3000):
        with_ppu.observe_pressures(k * 0.05, 101000.0, 99000.0, 110000.0)
        without.observe_pressures(k * 0.05, 101000.0, 99000.0)
        m, m0 = with_ppu.sample(k * 0.05), without.sample(k * 0.05)
        e.append(m.ppu_pa - 110000.0)
        e1.append(m.p1al_pa)
        e1_ref.append(m0.p1al_pa)
    assert e1 == e1_ref
    assert abs(np.std(e) / sd - 1.0) < 0.06 and abs(np.mean(e)) < 4 * sd / math.sqrt(3000)
    assert abs(np.corrcoef(e, np.array(e1) - 101000.0)[0, 1]) < 0.06


def test_no_lag_and_no_noise_is_the_true_pressure():
    s = AeromovelSensors(SensorParams(pressure_noise_std_pa=0.0))
    s.observe_pressures(1.0, 101000.0, 98000.0)
    m = s.sample(1.0)
    assert (m.p1al_pa, m.p2al_pa) == (101000.0, 98000.0)


def test_non_finite_inputs_are_ignored():
    s = AeromovelSensors(SensorParams(pressure_noise_std_pa=0.0))
    s.observe_position(0.0, 5.0)
    s.observe_pressures(0.0, 101000.0, 101000.0)
    s.sample(0.0)
    s.observe_position(0.2, math.nan)
    s.observe_pressures(0.2, math.inf, math.nan)
    m = s.sample(0.2)
    assert all(math.isfinite(v) for v in (m.position_m, m.speed_mps, m.acceleration_mps2, m.p1al_pa, m.p2al_pa))


@pytest.mark.parametrize("key,value,accepted", [
    ("sample_period_s", 0.0, "> 0 s"),
    ("speed_window_s", 0.07, "whole multiple of sample_period_s"),
    ("speed_window_s", 0.025, "whole multiple of sample_period_s"),
    ("sample_period_s", math.nan, "> 0 s"),
    ("pulse_resolution_m", -0.032, "> 0 m"),
    ("pressure_noise_std_pa", -1.0, ">= 0 Pa"),
    ("pressure_lag_s", -0.1, ">= 0 s"),
    ("seed", -3, "integer >= 0"),
    ("seed", 1.5, "integer >= 0"),
])
def test_bad_parameters_are_rejected_with_key_and_range(key, value, accepted):
    with pytest.raises(ParameterError) as e:
        SensorParams.from_dict({key: value})
    assert e.value.key == key and accepted in e.value.accepted


def test_unknown_key_is_rejected():
    with pytest.raises(ParameterError) as e:
        SensorParams.from_dict({"pulse_resolution": 0.032})
    assert e.value.key == "pulse_resolution"


def test_shipped_yaml_section_matches_the_defaults():
    import os
    import yaml

    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config",
                        "porto_alegre.yaml")
    with open(path) as f:
        section = yaml.safe_load(f)["aeromovel_sensors"]["ros__parameters"]
    assert SensorParams.from_dict(section) == SensorParams()
    assert set(section) == set(SensorParams().to_dict())
    for key, value in section.items():     # floats written as floats (rclpy's parameter types)
        assert type(value) is type(getattr(SensorParams(), key)), key


# ---------------------------------------------------------------- phonic-wheel speed sensor
from aeromovel_twin.model.sensors import PhonicWheelSensor, WheelSensorParams   # noqa: E402


def _wheel_run(w_of_t, T=5.0, dt=0.05, **kw):
    s = PhonicWheelSensor(WheelSensorParams(**kw))
    out = []
    for k in range(int(round(T / dt)) + 1):
        t = k * dt
        w = w_of_t(t)
        s.observe(t, [w, 0.5 * w])
        out.append((t, w, s.sample(t)))
    return out


def test_phonic_wheel_reads_a_constant_speed_to_its_timing_resolution():
    for w in (48.0, 10.0, 2.0):
        out = _wheel_run(lambda t: w, edge_jitter_std_s=0.0)
        for t, _, (m1, m2) in out[20:]:
            assert m1 == pytest.approx(w, rel=1e-3) and m2 == pytest.approx(0.5 * w, rel=1e-3)


def test_phonic_wheel_jitter_is_the_stated_resolution_and_seeded():
    w = 48.0
    a = [m[0] for _, _, m in _wheel_run(lambda t: w, edge_jitter_std_s=1e-5, seed=3)[20:]]
    b = [m[0] for _, _, m in _wheel_run(lambda t: w, edge_jitter_std_s=1e-5, seed=3)[20:]]
    assert a == b
    err = np.array(a) - w
    span = 0.05                                   # edges over one sample period
    expected = w * math.sqrt(2) * 1e-5 / span     # two jittered end stamps
    assert 0.3 * expected < np.std(err) < 3 * expected
    assert abs(np.mean(err)) < 3 * expected


def test_phonic_wheel_mean_speed_over_the_period_under_deceleration():
    out = _wheel_run(lambda t: 48.0 - 4.0 * t, edge_jitter_std_s=0.0)
    for t, w, (m1, _) in out[20:]:
        assert m1 == pytest.approx(48.0 - 4.0 * (t - 0.025), abs=0.05)   # mean over the last tick


def test_phonic_wheel_locked_reads_zero_after_the_timeout_and_slow_speeds_are_bounded():
    out = _wheel_run(lambda t: 5.0 if t < 1.0 else 0.0, T=3.0, edge_jitter_std_s=0.0)
    after = [m[0] for t, _, m in out if t >= 1.0 + 0.5 + 0.05]
    assert after and all(v == 0.0 for v in after)
    decay = [m[0] for t, _, m in out if 1.05 <= t < 1.5]
    assert all(b <= a + 1e-12 for a, b in zip(decay, decay[1:]))       # bounded by pitch / age
    slow = _wheel_run(lambda t: 0.3, T=4.0, edge_jitter_std_s=0.0)      # < 1 edge per tick
    assert slow[-1][2][0] == pytest.approx(0.3, rel=0.05)


def test_phonic_wheel_is_signed_and_ignores_bad_input():
    out = _wheel_run(lambda t: -20.0, edge_jitter_std_s=0.0)
    assert out[-1][2][0] == pytest.approx(-20.0, rel=1e-3)
    s = PhonicWheelSensor()
    s.observe(0.0, [10.0, 10.0])
    s.observe(0.05, [math.nan, math.inf])
    s.observe(0.1, "garbage")
    s.observe(0.1, [1.0])
    assert all(math.isfinite(v) for v in s.sample(0.1))


def test_phonic_wheel_bad_parameters():
    with pytest.raises(ParameterError) as e:
        WheelSensorParams(teeth=0)
    assert e.value.key == "wheel_sensor.teeth"
    with pytest.raises(ParameterError):
        WheelSensorParams(edge_jitter_std_s=-1.0)


# ---------------------------------------------------------------- sensor offsets, encoder scale and phase
from aeromovel_twin.model.sensors import mean_reading, phase_error_covariance   # noqa: E402


def test_pressure_offsets_shift_the_mean_by_exactly_the_offset_and_leave_the_noise():
    t = np.arange(0.0, 20.0, 0.05)
    p_true = 1.1e5 + 2e3 * np.sin(t)
    base = dict(pressure_noise_std_pa=30.0, seed=4)
    m0 = measure_arrays(t, 0.0 * t, p_true, p_true + 10.0, SensorParams(**base))
    m1 = measure_arrays(t, 0.0 * t, p_true, p_true + 10.0,
                        SensorParams(p1al_offset_pa=1234.5, p2al_offset_pa=-700.0, **base))
    # the same noise stream: the difference is the offset to rounding (1e5 Pa, ulp ~1.5e-11)
    assert np.allclose(m1["p1al_pa"] - m0["p1al_pa"], 1234.5, rtol=0, atol=1e-9)
    assert np.allclose(m1["p2al_pa"] - m0["p2al_pa"], -700.0, rtol=0, atol=1e-9)
    s = AeromovelSensors(SensorParams(ppu_offset_pa=500.0, ppu_pressure_noise_std_pa=0.0,
                                      ppu_pressure_lag_s=0.0))
    s.observe_position(0.0, 0.0)
    s.observe_pressures(0.0, None, None, 1.2e5)
    assert s.sample(0.0).ppu_pa == 1.2e5 + 500.0


@pytest.mark.parametrize("scale", [0.98, 1.0, 1.02, 1.5])
def test_encoder_scale_makes_the_measured_travel_s_times_the_true_one_within_a_pulse(scale):
    t, x, _ = _trip()
    m = measure_arrays(t, x, np.full_like(t, 1e5), np.full_like(t, 1e5),
                       SensorParams(pressure_noise_std_pa=0.0, encoder_scale=scale))
    travel_true = np.interp(m["t_s"], t, x) - x[0]
    travel = m["position_m"] - x[0]
    assert np.max(np.abs(travel - scale * travel_true)) <= RES / 2 + 1e-12   # phase 0.5: rounding
    # the speed is scaled alike: pulses over the window (one pulse per window of error)
    W = 0.2
    v_mean = (np.interp(m["t_s"], t, x) - np.interp(m["t_s"] - W, t, x)) / W
    k = m["t_s"] >= W
    assert np.max(np.abs(m["speed_mps"][k] - scale * v_mean[k])) <= RES / W + 1e-9
    # mean_reading is the unrounded chain: within half a pulse of the reading
    p = SensorParams(encoder_scale=scale)
    assert np.max(np.abs(mean_reading("x", np.interp(m["t_s"], t, x), x[0],
                                      lambda k: getattr(p, k)) - m["position_m"])) <= RES / 2 + 1e-12


def test_the_mean_reading_holds_the_phase_shift_of_the_rounding_once_moving():
    """With phase phi the count floor(u + phi) is u + (phi - 1/2) on average over a pulse of
    travel, and exactly 0 at the start: mean_reading's shift, ramped in over the first pulse."""
    t, x, _ = _trip()
    for phi in (0.1, 0.5, 0.85):
        p = SensorParams(pressure_noise_std_pa=0.0, encoder_phase=phi)
        m = measure_arrays(t, x, np.full_like(t, 1e5), np.full_like(t, 1e5), p)
        xt = np.interp(m["t_s"], t, x)
        mean = mean_reading("x", xt, x[0], lambda k: getattr(p, k))
        moving = np.abs(xt - x[0]) > RES
        err = m["position_m"] - mean
        assert np.max(np.abs(err[moving])) <= RES / 2 + 1e-9          # centred: half a pulse
        assert np.max(np.abs(err)) <= RES                            # (the ramp: one)
        assert abs(np.mean(err[moving])) < 0.05 * RES                # mean 0 (not phi - 1/2)
        assert mean[0] == x[0]


def test_encoder_phase_is_the_grid_offset_and_random_phases_are_uniform_and_seeded():
    # a fixed phase phi: the first pulse after (1 - phi) pulses of travel
    for phi in (0.0, 0.25, 0.9):
        s = AeromovelSensors(SensorParams(encoder_phase=phi), x0_m=0.0)
        s.observe_position(0.0, (1.0 - phi) * RES * (1 - 1e-9))
        assert s.sample(0.0).position_m == 0.0
        s.observe_position(0.0, (1.0 - phi) * RES * (1 + 1e-9))
        assert s.sample(0.05).position_m == pytest.approx(RES)
    phases = [AeromovelSensors(SensorParams(encoder_random_phase=1, seed=k)).phase
              for k in range(2000)]
    assert phases == [AeromovelSensors(SensorParams(encoder_random_phase=1, seed=k)).phase
                      for k in range(2000)]                      # seeded
    from scipy.stats import kstest
    assert all(0.0 <= p < 1.0 for p in phases)
    assert kstest(phases, "uniform").pvalue > 1e-3               # U[0, 1): fails 1 in 1000
    # the pressure noise does not depend on the phase switch (its own stream)
    a = AeromovelSensors(SensorParams(seed=3))
    b = AeromovelSensors(SensorParams(seed=3, encoder_random_phase=1))
    for s in (a, b):
        s.observe_position(0.0, 0.0)
        s.observe_pressures(0.0, 1e5, 1e5)
    assert a.sample(0.0).p1al_pa == b.sample(0.0).p1al_pa


def test_random_phase_makes_the_rounding_error_unbiased_with_variance_f_times_1_minus_f():
    """Theory (module docstring): at a displacement of u pulses with fractional part f the error
    over phases is -f (w.p. 1 - f) or 1 - f (w.p. f): mean 0, variance f (1 - f); with the fixed
    half-pulse phase it is the deterministic round(u) - u."""
    n = 4000
    u = np.array([3.1, 7.5, 12.8])
    err = np.empty((n, u.size))
    for k in range(n):
        s = AeromovelSensors(SensorParams(encoder_random_phase=1, seed=k), x0_m=0.0)
        for j, uj in enumerate(u):
            s.observe_position(0.0, uj * RES)
            err[k, j] = s.sample(0.0).position_m / RES - uj
    f = u % 1.0
    var = f * (1 - f)
    # mean 0 within 4 standard errors; variance within 4 standard errors of a two-point law
    assert np.all(np.abs(err.mean(axis=0)) < 4 * np.sqrt(var / n))
    m4 = f * (1 - f) * ((1 - f) ** 3 + f ** 3)               # E[e^4] of the two-point law
    assert np.all(np.abs((err ** 2).mean(axis=0) - var)
                  <= 4 * np.sqrt((m4 - var ** 2) / n) + 1e-9)      # E[e^2] about the known mean 0
    # the joint law: the covariance of phase_error_covariance
    C = np.cov(err.T)
    assert np.allclose(C, phase_error_covariance(u), atol=4 * 0.25 / np.sqrt(n))
    # the fixed half-pulse phase: one deterministic error per displacement
    s = AeromovelSensors(SensorParams(), x0_m=0.0)
    s.observe_position(0.0, u[0] * RES)
    assert s.sample(0.0).position_m / RES - u[0] == pytest.approx(np.round(u[0]) - u[0])


@pytest.mark.parametrize("key,value,accepted", [
    ("p1al_offset_pa", 2e5, "<= 100000 Pa"),
    ("ppu_offset_pa", math.nan, "Pa"),
    ("encoder_scale", 0.0, "> 0.5"),
    ("encoder_scale", 3.0, "<= 2"),
    ("encoder_phase", 1.0, "< 1"),
    ("encoder_random_phase", 2, "<= 1"),
])
def test_bad_offset_scale_and_phase_values_are_rejected_with_key_and_range(key, value, accepted):
    with pytest.raises(ParameterError) as e:
        SensorParams.from_dict({key: value})
    assert e.value.key == key and accepted in e.value.accepted, e.value.accepted


def test_the_sensors_node_applies_the_offsets_and_the_scale_to_what_it_publishes():
    from twin_runtime.field.generate import collect_run
    from aeromovel_twin import topics as T
    topics = [T.MEASURED_P1AL, T.MEASURED_P2AL, T.MEASURED_POSITION]
    _b, base = collect_run("aeromovel", topics, duration_s=20.0)
    _b, off = collect_run("aeromovel", topics, duration_s=20.0,
                          sets=["aeromovel_sensors.p1al_offset_pa=750.0",
                                "aeromovel_sensors.encoder_scale=1.02"])
    d1 = np.asarray(off[T.MEASURED_P1AL][1]) - np.asarray(base[T.MEASURED_P1AL][1])
    assert np.allclose(d1, 750.0, rtol=0, atol=1e-9)             # the same noise, shifted
    assert np.array_equal(off[T.MEASURED_P2AL][1], base[T.MEASURED_P2AL][1])
    x0, x1 = (np.asarray(s[T.MEASURED_POSITION][1]) for s in (base, off))
    travel0, travel1 = x0 - x0[0], x1 - x1[0]
    assert travel0[-1] > 10.0                                     # it moved
    assert np.max(np.abs(travel1 - 1.02 * travel0)) <= 1.02 * RES + 1e-9   # two roundings


def test_a_bad_sensor_offset_or_scale_on_the_command_line_is_one_line_exit_2(capsys):
    """The CLI in this process (test_cli_user_errors holds the executables to the same rc)."""
    from twin_runtime.cli import main
    for kv, text in (("aeromovel_sensors.encoder_scale=3.0", "encoder_scale"),
                     ("aeromovel_sensors.p2al_offset_pa=2e6", "p2al_offset_pa")):
        rc = main(["run", "aeromovel", "--duration", "1", "--set", kv])
        err = capsys.readouterr().err
        assert rc == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and text in lines[0], err


def test_the_random_encoder_phase_is_the_first_uniform_of_the_stream_seeded_seed_2():
    """The random phase is the first uniform draw of its own generator, seeded (seed, 2) (module
    docstring): not the chamber noise's stream (seed), whose draws it would otherwise share, nor
    the PPU's (seed, 1): a run's phase is reproducible from its seed alone."""
    for k in (0, 1, 7, 123, 2**31 - 1):
        phase = AeromovelSensors(SensorParams(encoder_random_phase=1, seed=k)).phase
        assert phase == np.random.default_rng([k, 2]).random()
        assert phase not in (np.random.default_rng(k).random(), np.random.default_rng([k, 1]).random())


def test_a_sampler_that_misses_samples_reads_the_speed_over_the_real_span():
    """A late sim-time timer (ROS without lockstep) skips sample periods: the window of
    window_samples samples then spans more time. The speed is the pulses over that real span,
    within a pulse of the true displacement over it (it read 2-3x the speed: the pulses of 2-3
    windows over one window's time); the acceleration is the difference over its span too, so a
    constant speed reads no more than the quantum's. At the regular period the figures are those
    of the window itself (the tests above)."""
    T, v_true = 0.05, 8.0
    p = SensorParams(sample_period_s=T, speed_window_s=0.2, pressure_noise_std_pa=0.0)
    s = AeromovelSensors(p, x0_m=0.0)
    rng = np.random.default_rng(7)
    k, got = 0, []
    while k < 600:
        s.observe_position(0.0, v_true * k * T)
        m = s.sample(k * T)
        got.append((k * T, m.speed_mps, m.acceleration_mps2))
        k += int(rng.integers(1, 4))                  # 1-3 periods: up to two samples missed
    spans = []
    for i in range(8, len(got)):
        t, v, a = got[i]
        t0 = got[i - p.window_samples][0]
        spans.append(t - t0)
        assert abs(v - v_true) <= RES / (t - t0) + 1e-9, (t, v)
        assert abs(a) <= 2 * RES / p.speed_window_s ** 2 + 1e-9     # two pulses' quantum, spans >= W
    assert max(spans) > 2 * p.speed_window_s          # samples really were missed
