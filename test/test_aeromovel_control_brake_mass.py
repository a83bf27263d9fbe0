"""The RLS mass estimate (aeromovel_twin.control.mass_estimator): convergence on an exact regression,
forgetting, excitation gating, disabled mode, robustness."""
import math

import numpy as np
import pytest

from aeromovel_twin.control.mass_estimator import MassEstimator, MassEstimatorParams, NominalVehicle
from aeromovel_twin.model.params import ParameterError


def _drive(est, mass, a_of_t, T=40.0, dt=0.05, x0=600.0, v0=5.0, pbr=0.0, noise=0.0, seed=0):
    """Feed the estimator with exact forces for a vehicle of ``mass`` following a(t) on flat track."""
    veh = est.veh
    rng = np.random.default_rng(seed)
    x, v = x0, v0
    lag = int(round(est.p.acceleration_lag_s / dt))
    hist = []
    for k in range(int(T / dt)):
        a = a_of_t(k * dt)
        w = v / veh.wheel_radius_m
        f_brake = veh.disc_force_per_pa(abs(w)) * pbr
        f_visc = veh.n_wheels * veh.wheel_viscous_nmspr * w / veh.wheel_radius_m
        F_p = (mass + veh.wheel_mass_kg) * a + veh.resistance_n(v) + f_brake + f_visc
        dp = F_p / veh.piston_area_m2
        hist.append(a)
        a_meas = hist[-1 - lag] if len(hist) > lag else 0.0      # the sensor's lag
        est.update(dt, x, v, a_meas + noise * rng.standard_normal(), 101325.0 + dp, 101325.0, pbr)
        v += a * dt
        x += v * dt
    return est.mass_kg


@pytest.mark.parametrize("mass", [5620.0, 10922.0])
def test_converges_to_the_true_mass_on_exact_forces(mass):
    """Exact forces delayed by the acceleration sensor's lag (acceleration_lag_s, 4 ticks): the
    windowed regression y = m phi holds exactly, so the estimate is the mass up to the prior's
    decayed weight and round-off (measured 1e-10). A delay one tick off biases it by ~0.1 %."""
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=8000.0))
    m = _drive(est, mass, lambda t: 0.5 + 0.3 * math.sin(0.5 * t))
    assert m == pytest.approx(mass, rel=1e-7)


def test_with_brake_force_from_the_command_and_noisy_acceleration():
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=10922.0))
    m = _drive(est, 5620.0, lambda t: -0.6, v0=14.0, T=20.0, pbr=3e6, noise=0.1)
    assert m == pytest.approx(5620.0, rel=0.03)


def test_forgetting_tracks_a_load_change():
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=10922.0, forgetting=0.99))
    _drive(est, 10922.0, lambda t: 0.6, T=20.0)
    assert est.mass_kg == pytest.approx(10922.0, rel=0.01)
    _drive(est, 7000.0, lambda t: 0.6, T=20.0)
    assert est.mass_kg == pytest.approx(7000.0, rel=0.02)


def test_no_update_without_excitation_and_disabled_holds_the_prior():
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=9000.0))
    _drive(est, 5620.0, lambda t: 0.0, T=20.0)             # cruise: phi = 0
    assert est.mass_kg == 9000.0 and est.updates == 0
    off = MassEstimator(MassEstimatorParams(enabled=0, initial_mass_kg=10922.0))
    _drive(off, 5620.0, lambda t: 0.6, T=20.0)
    assert off.mass_kg == 10922.0


def test_malformed_inputs_skip_the_update():
    est = MassEstimator()
    for bad in (math.nan, math.inf, None, "x"):
        assert est.update(0.05, 600.0, 10.0, bad, 101325.0, 101325.0, 0.0) == 10922.0
        assert est.update(0.05, bad, 10.0, 0.5, 101325.0, 101325.0, 0.0) == 10922.0


def test_wheel_mass_is_the_rotational_inertia_at_the_rail():
    veh = NominalVehicle.from_plant()
    assert veh.wheel_mass_kg == pytest.approx(8 * 10.4 / 0.25 ** 2)


def test_bad_estimator_parameters_are_rejected():
    with pytest.raises(ParameterError) as e:
        MassEstimatorParams(forgetting=1.5)
    assert e.value.key == "mass_estimator.forgetting"
    with pytest.raises(ParameterError) as e:
        MassEstimatorParams(mass_min_kg=9000.0, mass_max_kg=8000.0)
    assert e.value.key == "mass_estimator.mass_max_kg"


def test_estimate_is_available_soon_after_departure():
    """The trajectory controller scales its force with the estimate: from rest at 0.8 m/s^2 the first
    update comes once a quarter of the window (0.5 s) is past 0.1 m/s, and lands within 3 %."""
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=10922.0))
    _drive(est, 5620.0, lambda t: 0.8, T=1.5, v0=0.0)
    assert est.updates > 0 and est.mass_kg == pytest.approx(5620.0, rel=0.03)


def test_window_running_sums_equal_the_window_sums_through_gaps_and_evictions():
    """The estimator keeps its window's sums as it goes (one add and one subtract a sample); they
    must equal a plain sum of the window at every sample, through evictions, a malformed sample
    (the window restarts) and a stop (below min_speed_mps), to rounding."""
    est = MassEstimator(MassEstimatorParams(initial_mass_kg=10922.0))
    rng = np.random.default_rng(7)
    n = 24 + 3 * est._phi.maxlen
    for k in range(n):
        v = 0.0 if 20 <= k < 24 else 6.0 + rng.standard_normal()
        a = 0.4 * rng.standard_normal() if k != 10 else math.nan
        est.update(0.05, 600.0 + k * 0.3, v, a, 101325.0 + 3000.0 * rng.random(), 101325.0, 0.0)
        if est._phi:
            assert est._sum_phi == pytest.approx(sum(est._phi), rel=1e-12, abs=1e-12)
            assert est._sum_y == pytest.approx(sum(est._y), rel=1e-12, abs=1e-9)
        else:
            assert est._sum_phi == 0.0 and est._sum_y == 0.0
    assert len(est._phi) == est._phi.maxlen          # the window was full (evictions tested)
