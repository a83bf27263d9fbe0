"""Actuators (model/actuators.py): each law against its analytic response, in the plant and alone;
bad settings refused with the one-line error.

The valve (A6) and brake (A12) laws are y' = -tanh(y) / tau in y = (target - state) / (r tau)
outside the deadband: sinh(y(t)) = sinh(y0) e^(-t/tau) exactly. The drive (A8)-(A11) follows
its ramp exactly (load fed forward) while no limit acts, accelerates at T_max / J at the torque
limit and at P_max / (J omega) at the power limit. Tolerances: the smooth edges (A1) are e^-(d/w)
exact beyond w/2 from an edge (the checks keep > 10 w away), so what is left is
the stepper's error (rtol 1e-6, atol 1e-5 of the stroke, 1e-4 rad/s, 1 Pa) and the sampling.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aeromovel_twin.model.actuators import (SPINUP_LIMIT_S, drive_torque, spinup_time,
                                            valve_rest_travel, valve_target)
from aeromovel_twin.model.params import AeromovelParams, ParameterError
from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.simulator import PlantSimulator
from aeromovel_twin.model.state import S, initial_state

ON = {"actuators.enabled": 1}


def _params(**kw):
    return AeromovelParams().replace(**{**ON, **kw})


def _run(p, u, t_end, dt=0.01, x0=None):
    """Integrate the plant with u held; the state every dt."""
    sim = PlantSimulator(p, x0=x0)
    ts = np.arange(0.0, t_end + 1e-12, dt)
    xs = [sim.x]
    for t in ts[1:]:
        xs.append(sim.advance(t, u))
    return ts, np.array(xs)


def _sinh_law(t, y0, tau):
    """y(t) of y' = -tanh(y) / tau (y0 > 0)."""
    return np.arcsinh(math.sinh(y0) * np.exp(-t / tau))


def test_valve_stroke_follows_the_rate_limited_lag_exactly():
    """Vp1 from closed to open at the positioner's rate limit: its travel follows the sinh law of
    (A6) and the full-stroke time is T (1 + 2 b) + tau (ln(sinh y1) ... ), within the solver's
    error; the opening (A7) reaches 0.99 at the law's time."""
    T, tau, b = 3.0, 0.2, 0.005
    p = _params(**{"actuators.vp_stroke_time_s": T, "actuators.valve_lag_s": tau})
    u = Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    ts, xs = _run(p, u, 4.0)
    z = xs[:, S.ZVP1]
    r = 1.0 / T
    target = valve_target(1.0, b) - b                  # where the deadband's edge lies
    y = (target - z) / (r * tau)
    y0 = (target - valve_rest_travel(0.0, b)) / (r * tau)
    exact = _sinh_law(ts, y0, tau)
    far = y > 10 * 0.001 / (r * tau)                   # > 10 transition widths from the edge
    assert far.sum() > 300
    assert np.max(np.abs(y[far] - exact[far]) * r * tau) < 1e-4     # travel error [-]
    # the opening reaches 0.99 where the law says (z = 0.99): t = tau ln(sinh y0 / sinh y1)
    y1 = (target - 0.99) / (r * tau)
    t99 = tau * math.log(math.sinh(y0) / math.sinh(y1))
    sim = PlantSimulator(p)
    from aeromovel_twin.model.plant import outputs
    op = [outputs(x, u, p)["vp1_position"] for x in xs]
    t_cross = np.interp(0.99, op, ts)
    assert t_cross == pytest.approx(t99, abs=0.01)
    assert T < t99 < T * 1.1                           # the stroke time, not the lag, rules
    # and Vp1 is the only valve that moved: the others rest at their initial openings
    for key in ("ZVA1", "ZVA2", "ZU2", "ZU3"):
        assert np.ptp(xs[:, S[key]]) < 1e-6
    del sim


def test_small_valve_step_is_a_first_order_lag_and_the_deadband_holds():
    """A 3 % step of Va2 (below the rate limit's knee) settles as the lag tau (the sinh law, ~
    exponential), stopping at the deadband's edge; a step inside the deadband does not move it."""
    tau, b = 0.2, 0.005
    p = _params(**{"actuators.initial_openings": [0.0, 0.0, 1.0, 0.5, 0.0, 1.0, 1.0, 0.0]})
    x0 = initial_state(p)
    assert x0[S.ZVA2] == pytest.approx(0.5)
    u = Inputs(va1=1.0, va2=0.53, ppu_mode="pull", blower_speed_radps=126.0)
    ts, xs = _run(p, u, 1.5, x0=x0)
    z = xs[:, S.ZVA2]
    r = 1.0 / p.actuators.va_stroke_time_s
    target = valve_target(0.53, b) - b
    y = (target - z) / (r * tau)
    exact = _sinh_law(ts, (target - 0.5) / (r * tau), tau)
    far = y > 10 * 0.001 / (r * tau)
    assert np.max(np.abs(y[far] - exact[far]) * r * tau) < 1e-4
    # nearly exponential: after one tau the remaining error is ~ e^-1 of the first
    i = np.searchsorted(ts, tau)
    assert (target - z[i]) / (target - 0.5) == pytest.approx(math.exp(-1.0), rel=0.08)
    assert z[-1] == pytest.approx(target, abs=2e-3)                # rests at the deadband's edge
    u2 = Inputs(va1=1.0, va2=0.5 + 0.5 * b, ppu_mode="pull", blower_speed_radps=126.0)
    ts, xs = _run(p, u2, 2.0, dt=0.1, x0=x0)
    assert np.ptp(xs[:, S.ZVA2]) < 1e-4                            # inside the deadband: still


def test_brake_cylinder_rate_limit_and_lag():
    """The brake from 0 to the full 9.4 MPa: dp/dt = R tanh(...) (A12), the sinh law with
    R = p_max / T_rise; 99 % after ~T_rise + tau ln(...)."""
    T_rise, tau = 0.6, 0.1
    p = _params()
    pmax = p.brake.max_pressure_pa
    u = Inputs(va1=1.0, va2=1.0, ppu_mode="pull", blower_speed_radps=126.0, brake_pressure_pa=pmax)
    ts, xs = _run(p, u, 1.5, dt=0.005)
    pb = xs[:, S.PBR]
    R = pmax / T_rise
    y = (pmax - pb) / (R * tau)
    exact = _sinh_law(ts, pmax / (R * tau), tau)
    assert np.max(np.abs(y - exact) * R * tau) < 2e3          # Pa (1e-6 rtol of 9.4 MPa: ~10 Pa)
    t99 = tau * math.log(math.sinh(pmax / (R * tau)) / math.sinh(0.01 * pmax / (R * tau)))
    assert np.interp(0.99 * pmax, pb, ts) == pytest.approx(t99, abs=0.006)
    assert T_rise < t99 < T_rise + 3 * tau
    assert pb.min() >= -1.0


def test_blower_follows_its_ramp_while_no_limit_acts():
    """In the plant, 100 -> 140 rad/s with a slow ramp: the drive feeds the load torque forward, so
    the rotor follows the ramp's sinh law whatever the blower's load (A10)."""
    p = _params(**{"actuators.blower_ramp_s": 80.0, "actuators.initial_blower_speed_radps": 100.0})
    u = Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=140.0)
    ts, xs = _run(p, u, 20.0, dt=0.05)
    w = xs[:, S.WBL]
    alpha = p.blower.omega_max_radps / 80.0
    tau = p.actuators.blower_speed_lag_s
    exact = 140.0 - alpha * tau * _sinh_law(ts, 40.0 / (alpha * tau), tau)
    assert np.max(np.abs(w - exact)) < 2e-3                 # rad/s
    from aeromovel_twin.model.plant import outputs
    o = outputs(xs[len(ts) // 2], u, p)
    assert 0.0 < o["blower_motor_torque_nm"] < p.actuators.blower_torque_max_nm * 0.9   # no limit
    assert o["blower_load_torque_nm"] > 100.0                                          # loaded


def _spin(p, t_load, t_end):
    """The drive alone, (A8) with a given load torque function, from rest, very tightly."""
    a, bl = p.actuators, p.blower
    alpha = bl.omega_max_radps / a.blower_ramp_s

    def f(t, y):
        tl = t_load(y[0])
        return [(drive_torque(y[0], bl.omega_max_radps, tl, a.blower_inertia_kgm2, alpha,
                              a.blower_speed_lag_s, a.blower_torque_max_nm,
                              a.blower_power_max_w) - tl) / a.blower_inertia_kgm2]
    return solve_ivp(f, (0.0, t_end), [0.0], rtol=1e-10, atol=1e-10, dense_output=True,
                     method="LSODA").sol


def test_spin_up_at_the_torque_limit_and_at_the_power_limit():
    """A ramp faster than the torque allows: J w' = T_max (w < P_max / T_max, the torque limit),
    then J w w' = P_max (the power limit): t(100 rad/s) = J 100 / T_max and
    t(150 -> 180) = J (180^2 - 150^2) / (2 P_max), exact to the limits' smooth corner (1 % of
    T_max wide, exact beyond half of it: > 10 widths away at these speeds)."""
    p = _params(**{"actuators.blower_ramp_s": 0.2})
    a = p.actuators
    J, Tm, Pm = a.blower_inertia_kgm2, a.blower_torque_max_nm, a.blower_power_max_w
    sol = _spin(p, lambda w: 0.0, 150.0)
    ts = np.linspace(0.0, 150.0, 150001)
    w = sol(ts)[0]
    assert np.interp(100.0, w, ts) == pytest.approx(J * 100.0 / Tm, rel=1e-5)
    t150, t180 = np.interp([150.0, 180.0], w, ts)
    assert t180 - t150 == pytest.approx(J * (180.0 ** 2 - 150.0 ** 2) / (2.0 * Pm), rel=1e-4)
    # a quadratic fan load k w^2 at the torque limit: w = sqrt(T/k) tanh(t sqrt(T k) / J)
    k = 0.05
    sol = _spin(p.replace(**{"actuators.blower_power_max_w": 1e8}), lambda w: k * w * w, 40.0)
    tt = np.linspace(1.0, 40.0, 40)
    exact = math.sqrt(Tm / k) * np.tanh(tt * math.sqrt(Tm * k) / J)
    keep = exact < 0.95 * p.blower.omega_max_radps     # below the set-point's approach
    assert np.max(np.abs(sol(tt)[0][keep] - exact[keep])) < 2e-3 * math.sqrt(Tm / k)


def test_default_drive_spins_the_blower_up_in_a_realistic_time():
    """The defaults (500 kg m^2, 40 s ramp, 3.2 kN m, 400 kW) against the blower's largest load:
    the paper's 126 rad/s in ~27 s (the ramp: 126 / (186.4 / 40) s plus the lag), full speed in
    about a minute (the motor's power limit near the top)."""
    p = _params()
    t126 = spinup_time(p, 126.0)
    assert 0.99 * 126.0 / (186.4 / 40.0) < t126 < 126.0 / (186.4 / 40.0) + 2.0
    assert 40.0 < spinup_time(p) < SPINUP_LIMIT_S


@pytest.mark.parametrize("key,value,part", [
    ("actuators.vp_stroke_time_s", 0.0, "> 0.05 s"),
    ("actuators.va_stroke_time_s", -1.0, "> 0.05 s"),
    ("actuators.ppu_stroke_time_s", float("nan"), "> 0.05 s"),
    ("actuators.brake_rise_time_s", 0.0, "> 0.01 s"),
    ("actuators.blower_ramp_s", 0.0, "> 0.1 s"),
    ("actuators.enabled", 2, "<= 1"),
    ("actuators.initial_openings", [1.0, 0.0], "8 openings"),
    ("actuators.initial_blower_speed_radps", 300.0, "omega_max_radps"),
    # the drive cannot bring the blower to omega_max: each limit named with the reason
    ("actuators.blower_power_max_w", 2e5, "largest shaft power at omega_max"),
    ("actuators.blower_torque_max_nm", 900.0, "largest load torque"),
    ("actuators.blower_inertia_kgm2", 20000.0, "reach omega_max within"),
])
def test_implausible_actuator_settings_are_refused_with_the_reason(key, value, part):
    with pytest.raises(ParameterError) as ei:
        _params(**{key: value})
    key_got = ei.value.key
    if key == "actuators.blower_inertia_kgm2":           # the torque that cannot follow the ramp
        assert key_got == "actuators.blower_torque_max_nm"
    else:
        assert key_got == key
    assert part in ei.value.accepted and "\n" not in str(ei.value)


def test_a_slow_ramp_is_refused_naming_the_ramp():
    with pytest.raises(ParameterError) as ei:
        _params(**{"actuators.blower_ramp_s": 150.0, "actuators.blower_speed_lag_s": 10.0})
    assert ei.value.key == "actuators.blower_ramp_s" and "within 150 s" in ei.value.accepted


def test_the_ideal_plant_applies_the_set_points():
    """actuators.enabled 0 (the dataclass default: the paper's plant): the outputs' physical values
    are the set-points and the actuator states do not move."""
    p = AeromovelParams()
    assert p.actuators.enabled == 0
    u = Inputs(vp1=0.7, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0, brake_pressure_pa=1e6)
    ts, xs = _run(p, u, 0.5, dt=0.1)
    from aeromovel_twin.model.plant import outputs
    o = outputs(xs[-1], u, p)
    assert (o["vp1_position"], o["va1_position"], o["blower_speed_radps"], o["brake_pressure_pa"],
            o["ppu_v2_position"], o["ppu_v1_position"]) == (0.7, 1.0, 126.0, 1e6, 1.0, 0.0)
    assert np.all(xs[:, S.ZVP1:] == xs[0, S.ZVP1:])
