"""Actuator dynamics: valve positioners, the blower's drive, the brake cylinders (not in the paper).

The paper's plant applies every command at once; the real line does not: a 1 m^2 butterfly valve
takes seconds to stroke, a large fan seconds to spin up. Here a controller's command is a set-point
and the physical value is a state of the plant (DESIGN.md). Every switch of a real positioner or
drive (rate limit, deadband, end stop, torque limit) is regularised with a documented transition
width, so that the right-hand side stays smooth for the Rosenbrock-W stepper (a hard ``if`` would
make the Jacobian wrong across it and the error control would chop the step there).

Smooth pieces (w: transition width, in the unit of the argument), exact outside their bands:

    (A1) ramp_w(z) = max(z, 0) for |z| >= w/2; w (t^3 - t^4/2), t = z/w + 1/2, between
         (C2: its slope is the smoothstep 3t^2 - 2t^3; off by at most w/32 at z = 0)
    (A2) dead_w(e; b) = ramp_w(e - b) - ramp_w(-e - b)     deadband of half-width b: exactly 0
         for |e| <= b - w/2 (a valve inside it stands still), e - b sign(e) beyond b + w/2
    (A3) sat_w(x; L) = x - ramp_w(x - L) + ramp_w(-x - L)   saturation at +-L
    (A4) clip01_w(z) = ramp_w(z) - ramp_w(z - 1)            the end stops of a valve

**Positioned valve** (Vp1, Vp2, Va1, Va2 and the PPU's four flow-directional valves), travel z:

    (A5) z* = (1 + 4 b) u_sp - 2 b            the set-point, stretched past both ends (tight
                                               shut-off / full open: positioners drive the valve
                                               onto its end stop for a set-point at an end: a
                                               closed valve rests at z <= -b + w/2, exactly shut)
    (A6) dz/dt = r tanh(dead_w(z* - z; b) / (r tau)),   r = 1 / T_stroke
    (A7) u = clip01_w(z)                      the opening the valve law (19) sees

Below the rate limit (A6) is a first-order lag of time constant tau; far from the set-point the
valve moves at the rate r (a full stroke in T_stroke); inside the deadband it stops. Beyond the
deadband's edge band (|z* - z| >= b + w/2) (A6) has the exact solution
sinh(y(t)) = sinh(y0) e^(-t/tau), y = (z* - b - z) / (r tau): what
``test_aeromovel_model_actuators.py`` holds the plant's valves to.

**Blower drive** (a VFD with speed control, ramp-function generator and stall prevention), rotor
speed omega of impeller + motor (inertia J):

    (A8)  J domega/dt = T_m - T_load
    (A9)  T_load = P_shaft omega / (omega^2 + omega_0^2),  P_shaft = (p_0 - p_-1) m_blower / (rho_d eta)
          the blower's shaft power of (18) over its speed (omega_0 = 1 rad/s regularises 1/omega at
          rest; the sign follows the power: a fan driven backwards by the line's pressure turns it)
    (A10) a_d = alpha tanh((omega_sp - omega) / (alpha tau_w)),  alpha = omega_max / T_ramp
    (A11) T_m = sat_wT(J a_d + T_load; T_lim),  T_lim = T_max - ramp_wT(T_max - P_max / |omega|_0)
          the torque the drive asks for (the ramp's acceleration plus the load it measures), held
          inside the torque limit and the motor's power limit P_max / omega (T_lim a smooth
          min(T_max, P_max / |omega|); w_T = 1 % of T_max; both exact beyond w_T / 2).

While neither limit acts the blower follows the ramp exactly (the drive feeds the load torque
forward: no droop); at the torque limit it accelerates at (T_max - T_load) / J, at the power limit
J omega domega/dt = P_max - P_shaft.

**Brake cylinders** (one hydraulic unit for all callipers), pressure p_br:

    (A12) dp_br/dt = R tanh((p_sp - p_br) / (R tau_br)),  R = p_max / T_rise

a lag tau_br below the rate limit R. p_br >= 0 stays so (p_sp >= 0).

Defaults and their sources: docs/model-notes.md (Aeromovel §13); parameters:
``params.ActuatorParams`` (``actuators.*``).
"""
from __future__ import annotations

import functools
import math

from twin_numerics.jit import jitable

from twin_spec import ParameterError

__all__ = ["ramp", "dead_zone", "smooth_sat", "clip01", "valve_target", "valve_rate",
           "valve_rest_travel", "drive_torque", "load_torque", "brake_rate", "check_drive",
           "spinup_time", "OMEGA_0", "TORQUE_TRANSITION", "SPINUP_LIMIT_S"]

#: rad/s: regularisation of 1/omega in (A9)
OMEGA_0 = 1.0
#: transition width of the drive's torque and power limits (A11), a fraction of T_max [-]
TORQUE_TRANSITION = 0.01
#: s: the longest spin-up from rest to omega_max (ramp, torque and power limits against the blower's
#: largest load) accepted at start-up: one leg of the paper's trip (~75 s) and its dwell (78 s)
SPINUP_LIMIT_S = 150.0


def ramp(z, w):
    """(A1) max(z, 0) [unit of z] with a C2 transition of width w (w > 0) centred on 0."""
    if z >= 0.5 * w:
        return z
    if z <= -0.5 * w:
        return 0.0
    t = z / w + 0.5
    return w * t * t * t * (1.0 - 0.5 * t)


ramp = jitable(ramp)


def dead_zone(e, b, w):
    """(A2) the smooth deadband of half-width b: 0 for |e| <= b - w/2, e - b sign(e) beyond
    b + w/2; odd."""
    return ramp(e - b, w) - ramp(-e - b, w)


dead_zone = jitable(dead_zone)


def smooth_sat(x, lim, w):
    """(A3) x held inside [-lim, lim], edges smoothed over w."""
    return x - ramp(x - lim, w) + ramp(-x - lim, w)


smooth_sat = jitable(smooth_sat)


def clip01(z, w):
    """(A4) z held inside [0, 1] (a valve's end stops), edges smoothed over w."""
    return ramp(z, w) - ramp(z - 1.0, w)


clip01 = jitable(clip01)


def valve_target(u_sp, b):
    """(A5) the positioner's travel target for a set-point u_sp [0..1] with deadband b."""
    return (1.0 + 4.0 * b) * u_sp - 2.0 * b


valve_target = jitable(valve_target)


def valve_rest_travel(u, b):
    """The travel of a valve at rest at its set-point u (the initial state): the target (A5)
    itself, -2b closed, 1 + 2b open (exactly shut / open)."""
    return valve_target(u, b)


def valve_rate(z, u_sp, rate, tau, b, w):
    """(A6) dz/dt [1/s] of a positioned valve at travel z, set-point u_sp; rate = 1 / stroke time
    [1/s], tau the lag [s], b the deadband, w its transition width [-]."""
    e = dead_zone(valve_target(u_sp, b) - z, b, w)
    return rate * math.tanh(e / (rate * tau))


valve_rate = jitable(valve_rate)


def load_torque(p_shaft, omega):
    """(A9) the blower's load torque [N m] from its shaft power p_shaft [W] at speed omega."""
    return p_shaft * omega / (omega * omega + OMEGA_0 * OMEGA_0)


load_torque = jitable(load_torque)


def drive_torque(omega, omega_sp, t_load, J, alpha, tau, t_max, p_max):
    """(A10)-(A11) the motor torque [N m] of the blower's drive at speed omega [rad/s], set-point
    omega_sp, load t_load [N m]; J [kg m^2], alpha the ramp [rad/s^2], tau the speed loop [s],
    t_max [N m], p_max [W]."""
    a_d = alpha * math.tanh((omega_sp - omega) / (alpha * tau))
    w_t = TORQUE_TRANSITION * t_max
    t_lim = t_max - ramp(t_max - p_max / math.sqrt(omega * omega + OMEGA_0 * OMEGA_0), w_t)
    return smooth_sat(J * a_d + t_load, t_lim, w_t)


drive_torque = jitable(drive_torque)


def brake_rate(p, p_sp, rate, tau):
    """(A12) dp_br/dt [Pa/s] of the brake cylinders at p [Pa], set-point p_sp; rate [Pa/s], tau [s]."""
    return rate * math.tanh((p_sp - p) / (rate * tau))


brake_rate = jitable(brake_rate)


def _largest_load_power(bl, gs, omega):
    """The blower's (params ``bl``) largest shaft power over its curve (18) at speed omega, at
    atmospheric density (gas ``gs``) [W]: the worst load the drive can meet at that speed
    (fan laws: ~omega^3)."""
    from .blower import PSI_SHUTOFF, blower_flow, blower_power
    rho = gs.atmospheric_pressure_pa / (gs.gas_constant_jpkgk * gs.temperature_k)
    s = omega / bl.omega_max_radps
    best = 0.0
    for i in range(1, 200):
        dp = PSI_SHUTOFF * bl.pressure_max_pa * s * s * rho / bl.reference_density_kgpm3 * i / 200.0
        m = blower_flow(dp, rho, omega, bl.mass_flow_max_kgps, bl.pressure_max_pa, bl.omega_max_radps,
                        bl.reference_density_kgpm3)
        best = max(best, blower_power(dp, m, rho, bl.efficiency))
    return best


def spinup_time(p, omega_target=None, dt=0.01):
    """Time [s] for the drive to bring the blower from rest to 99 % of omega_target (default
    blower.omega_max_radps) against the blower's largest load (``_largest_load_power``, scaled
    with the fan laws), by (A8)-(A11) integrated with explicit Euler at dt; inf if it cannot."""
    return _spinup_time(p.actuators, p.blower, p.gas, omega_target, dt)


@functools.lru_cache(maxsize=64)
def _spinup_time(a, bl, gs, omega_target, dt):
    target = bl.omega_max_radps if omega_target is None else float(omega_target)
    p_top = _largest_load_power(bl, gs, bl.omega_max_radps)
    alpha = bl.omega_max_radps / a.blower_ramp_s
    w, t = 0.0, 0.0
    while w < 0.99 * target:
        t_load = load_torque(p_top * (w / bl.omega_max_radps) ** 3, w)
        t_m = drive_torque(w, target, t_load, a.blower_inertia_kgm2, alpha, a.blower_speed_lag_s,
                           a.blower_torque_max_nm, a.blower_power_max_w)
        dw = (t_m - t_load) / a.blower_inertia_kgm2
        if dw <= 1e-9 or t > 10.0 * SPINUP_LIMIT_S:
            return math.inf
        w += dt * dw
        t += dt
    return t


def check_drive(p):
    """Refuse a blower drive that cannot bring the blower from rest to omega_max within
    ``SPINUP_LIMIT_S`` against the blower's largest load (a ramp too slow, a torque or power
    limit too low): ParameterError naming the key and the reason."""
    a, bl = p.actuators, p.blower
    t = spinup_time(p)
    if t <= SPINUP_LIMIT_S:
        return
    alpha = bl.omega_max_radps / a.blower_ramp_s
    t_top = _largest_load_power(bl, p.gas, bl.omega_max_radps) / bl.omega_max_radps
    if a.blower_power_max_w < t_top * bl.omega_max_radps:
        key, value = "actuators.blower_power_max_w", a.blower_power_max_w
        why = (f">= {t_top * bl.omega_max_radps:.4g} W, the blower's largest shaft power at "
               f"omega_max (the drive could not hold omega_max)")
    elif a.blower_torque_max_nm < t_top:
        key, value = "actuators.blower_torque_max_nm", a.blower_torque_max_nm
        why = f">= {t_top:.4g} N m, the blower's largest load torque at omega_max"
    elif a.blower_torque_max_nm < a.blower_inertia_kgm2 * alpha:
        key, value = "actuators.blower_torque_max_nm", a.blower_torque_max_nm
        why = (f"enough to reach omega_max within {SPINUP_LIMIT_S:g} s (spin-up {t:.4g} s; "
               f"the ramp needs J alpha = {a.blower_inertia_kgm2 * alpha:.4g} N m)")
    else:
        key, value = "actuators.blower_ramp_s", a.blower_ramp_s
        why = (f"a ramp that reaches omega_max = {bl.omega_max_radps:g} rad/s within "
               f"{SPINUP_LIMIT_S:g} s (spin-up {t:.4g} s against the blower's load)")
    raise ParameterError(key, value, why)
