"""The brake controller's tick compiled: ``StationStopController.step`` as one numba call.

``control.brake.StationStopController`` (with ``control.abs`` and ``control.mass_estimator``) is the
controller as it reads: the station stop, the ABS per truck, the recursive least-squares mass
estimate (the equations and their sources are in those modules' docstrings). Run as Python it costs
~15 µs a tick, most of the brake node's time and the largest part of the controllers' share of
the graph's run time (docs/performance.md). This module is the SAME tick with the controller's
state in one float64 array, so that numba compiles it (``twin_numerics.jit``): the same operations
in the same order, held to the Python controller tick for tick by
test/test_aeromovel_control_brake_kernel.py. The node uses it when numba is on
(``CompiledStationStop``), the Python controller otherwise; everything else (the analysis helper
``analysis.brake_stop``, the unit tests of the loops) uses the Python classes.

Arrays (the layouts are the integer constants below, defined once):

* ``meas`` (``M_*``): what the node has received (the tick writes its time and the reference's
  age): time [s], the measured position [m], speed
  [m/s], acceleration [m/s^2], piston-face pressures p1al, p2al [Pa], the two wheel speeds [rad/s]
  (``M_HAS_WS`` 1 when valid), the reference [x_ref m, v_ref m/s, a_ref m/s^2, target m, segment]
  (``M_HAS_REF`` 1 when one has arrived) and its age [s], the commanded brake pressure [Pa] and
  Vp1 opening [-]. NaN = not received yet (as the Python's defaults).
* ``par`` (``P_*``): the sections ``brake_control``, ``abs``, ``mass_estimator``, the nominal vehicle
  and the line, packed by ``pack_params`` (derived constants computed there by the Python
  expressions the Python controller uses, so they are the same bits).
* ``st`` (``S_*``): the controller's state; NaN stands for the Python's None. The estimator's
  windows are ring buffers at the end (``S_BUF``): phi and y (``window_s`` / tick long), then the
  raw forces (``acceleration_lag_s`` / tick + 1).
* ``out`` (``O_*``): vp1, va1, va2, brake_pressure_pa, owned, mass_estimate_kg, abs_active, the two
  slips, air_dp_demand_pa, force_demand_n and the diagnostics; left as it was when the
  measurement is unusable (the Python returns its last commands).

Phase codes (``PHASE_*``): the Python compares the phase with the braking phases, the hold phases
and the previous tick's phase only, so five codes carry all it reads.
"""
from __future__ import annotations

import math

import numpy as np

from aeromovel_twin.control.abs import measured_slip
from aeromovel_twin.control.mass_estimator import disc_rail_force_per_pa, seal_and_drag_n
from aeromovel_twin.model.line import smooth_box
from twin_numerics.jit import ENABLED, entry_point, jit, jitable, materialize, say_compiling

__all__ = ["CompiledStationStop", "phase_code", "pack_params", "brake_tick", "commands_row", "OUT_KEYS",
           "stop_distance", "stop_plan", "stop_at", "atmospheric_valve_opening"]

# ---- phases
PHASE_GF_BRAKING, PHASE_FG_BRAKING, PHASE_SAFE_STOP, PHASE_HOLD, PHASE_OTHER = 0, 1, 2, 3, 4
_PHASES = {"gf_braking": PHASE_GF_BRAKING, "fg_braking": PHASE_FG_BRAKING, "safe_stop": PHASE_SAFE_STOP,
           "stopped_fazenda": PHASE_HOLD, "stopped_gasometro": PHASE_HOLD, "stopped_line": PHASE_HOLD,
           "done": PHASE_HOLD}


def phase_code(phase: str) -> int:
    """The kernel's code of a trip phase (control.brake BRAKING_PHASES / HOLD_PHASES / other)."""
    return _PHASES.get(phase, PHASE_OTHER)


# ---- measurements
(M_T, M_X, M_V, M_A, M_P1, M_P2, M_HAS_WS, M_W0, M_W1, M_HAS_REF, M_REF, _R1, _R2, M_REF_TARGET,
 _R4, M_REF_AGE, M_BRAKE_CMD, M_VP1_CMD, M_N) = range(19)

# ---- parameters
(P_KX, P_KV, P_KI, P_INT_LIM, P_AIR_TAU, P_MAX_DP, P_DISC_CAP, P_DISC_SHARE, P_HOLD, P_STOP_V,
 P_BLEND, P_DECEL, P_JERK, P_DECEL_MAX, P_COMFORT, P_JERK_LIM, P_VP1_RATE, P_END_TAU, P_END_V,
 P_OBS_V, P_PREVIEW, P_REF_TIMEOUT,
 # abs
 P_ABS_ON, P_TARGET_SLIP, P_RELEASE_SLIP, P_LOW_SPEED_SLIP, P_RELEASE_DECEL, P_RELEASE_TIME,
 P_ABS_GAIN, P_ABS_PROP, P_REAPPLY, P_SLIP_FLOOR, P_ABS_MIN_V,
 # mass estimator
 P_EST_ON, P_M0, P_P0, P_P_CAP, P_FORGET, P_NW, P_NL, P_MIN_EXC, P_EST_MIN_V, P_M_MIN, P_M_MAX,
 P_TICK,
 # nominal vehicle
 P_A_AL, P_R_WH, P_WHEEL_MASS, P_N_WHEELS, P_WHEEL_VISC, P_SEAL_GF, P_SEAL_FG, P_SEAL_VISC, P_K_DRAG,
 P_MU, P_DISC_C, P_DISC_V, P_BR_AREA, P_CALLIPER, P_P_BR_MAX, P_PIPE_AREA, P_PATM, P_RT, P_KAPPA,
 P_G, P_VA_K,
 # line
 P_END_G, P_END_F, P_MAINT, P_MAINT_V, P_FAZENDA, P_GASOMETRO, P_SIN_MAX, P_RAMP0, P_RAMP1,
 P_KAPPA_MAX, P_CURVE0, P_CURVE1, P_TRANSITION,
 # the exponent of Python's ``t ** 3`` (libm's pow) as a run-time value: numba makes a literal
 # ``** 3`` two multiplications, which differ from pow in the last bit for ~1 value in 4
 P_THREE, P_N) = range(81)

# ---- state
(S_ACTIVE, S_DIR, S_TARGET, S_U0, S_SJ, S_SA, S_ST1, S_ST2, S_CRUISE, S_T_ENTRY, S_X0, S_INT,
 S_X_EST, S_HELD, S_VP1, S_A_REF_PREV, S_U_HAT, S_F_DISC, S_B, S_DP, S_PHASE,
 # abs: per truck ceiling, released, integral, slip, active (x2), previous wheel speeds, flag
 S_CEIL0, S_REL0, S_INT0, S_SLIP0, S_ACT0, S_CEIL1, S_REL1, S_INT1, S_SLIP1, S_ACT1,
 S_WPREV_OK, S_WPREV0, S_WPREV1, S_ABS_ACTIVE,
 # estimator
 S_MASS, S_P, S_UPDATES, S_RUN, S_SUM_PHI, S_SUM_Y, S_SINCE, S_WIN_HEAD, S_WIN_N, S_RAW_HEAD,
 S_RAW_N, S_BUF) = range(47)
_TRUCK = S_CEIL1 - S_CEIL0      # the second truck's entries follow the first's

# ---- outputs
OUT_KEYS = ("vp1", "va1", "va2", "brake_pressure_pa", "owned", "mass_estimate_kg", "abs_active",
            "slip_0", "slip_1", "air_dp_demand_pa", "force_demand_n", "x_ref_m", "v_ref_mps",
            "a_ref_mps2", "x_est_m", "v_est_mps", "integral_mps2", "air_force_n")
(O_VP1, O_VA1, O_VA2, O_BRAKE, O_OWNED, O_MASS, O_ABS, O_SLIP0, O_SLIP1, O_DP, O_FORCE, O_XREF,
 O_VREF, O_AREF, O_XEST, O_VEST, O_INT, O_AIR, O_N) = range(19)


# --------------------------------------------------------------------------- helpers
def _fin(v, default):
    """control.brake._finite for a float."""
    return v if math.isfinite(v) else default


def _resistance(par, v):
    """NominalVehicle.resistance_n: seal (7) + drag, signed like v [N]."""
    return seal_and_drag_n(v, par[P_SEAL_GF], par[P_SEAL_FG], par[P_SEAL_VISC], par[P_K_DRAG])


def _disc_per_pa(par, w_abs):
    """NominalVehicle.disc_force_per_pa: eq. (6) / r_wh for all wheels [N/Pa]."""
    return disc_rail_force_per_pa(w_abs, par[P_N_WHEELS], par[P_DISC_C], par[P_DISC_V], par[P_BR_AREA],
                                  par[P_CALLIPER], par[P_R_WH])


def _sin_phi(par, x):
    return par[P_SIN_MAX] * smooth_box(x, par[P_RAMP0], par[P_RAMP1], par[P_TRANSITION])


def _kappa(par, x):
    return par[P_KAPPA_MAX] * smooth_box(x, par[P_CURVE0], par[P_CURVE1], par[P_TRANSITION])


def stop_distance(u0, a, j, three):
    """Distance of the jerk-limited stop from u0 [m/s] with deceleration a [m/s^2] and jerk j
    [m/s^3] [m] (control.brake.StopReference.stopping_distance; ``three`` = 3, the cubes' exponent)."""
    a = min(a, math.sqrt(u0 * j))
    t1 = a / j
    t2 = max((u0 - a * a / j) / a, 0.0)
    s1 = u0 * t1 - j * t1 ** three / 6.0
    u1 = u0 - a * t1 / 2.0
    s2 = u1 * t2 - a * t2 * t2 / 2.0
    u2 = u1 - a * t2
    s3 = u2 * t1 - a * t1 * t1 / 2.0 + j * t1 ** three / 6.0
    return s1 + s2 + s3


def stop_plan(u0, D, decel, jerk, decel_max, decel_min, three):
    """The stand-in stop reference from speed u0 [m/s] to rest after D [m] (control.brake.StopReference):
    (u0, a, t1, t2, cruise): the deceleration [m/s^2] in [decel_min, decel_max] that ends at D, the
    jerk ramps' and the hold's durations [s] and the coasting time before them [s]."""
    u0 = max(u0, 0.0)
    j = jerk
    D = max(D, 0.0)
    a = decel
    if u0 <= 0.0:
        return u0, a, 0.0, 0.0, 0.0
    cruise = 0.0
    a_lo = min(decel_min, a)
    if stop_distance(u0, a_lo, j, three) <= D:      # far: coast first, then brake
        a = a_lo
        cruise = (D - stop_distance(u0, a, j, three)) / u0
    else:       # the deceleration in [a_lo, a_max] that ends at the target (a brake cannot propel)
        lo, hi = a_lo, max(a, decel_max)
        if stop_distance(u0, hi, j, three) >= D:
            a = hi
        else:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if stop_distance(u0, mid, j, three) > D:
                    lo = mid
                else:
                    hi = mid
            a = 0.5 * (lo + hi)
    a = min(a, math.sqrt(u0 * j))     # triangular profile if u0 is small
    return u0, a, a / j, max((u0 - a * a / j) / a, 0.0), cruise


def stop_at(u0, a, j, t1, t2, cruise, tau, three):
    """(distance [m], speed [m/s], deceleration [m/s^2]) along the travel at time tau [s] of the
    stop planned by ``stop_plan`` (control.brake.StopReference.at)."""
    if u0 <= 0.0:
        return 0.0, 0.0, 0.0
    t = max(tau, 0.0)
    if t <= cruise:
        return u0 * t, u0, 0.0
    s = u0 * cruise
    t -= cruise
    if t <= t1:
        return s + u0 * t - j * t ** three / 6.0, u0 - j * t * t / 2.0, j * t
    s += u0 * t1 - j * t1 ** three / 6.0
    u1 = u0 - a * t1 / 2.0
    t -= t1
    if t <= t2:
        return s + u1 * t - a * t * t / 2.0, u1 - a * t, a
    s += u1 * t2 - a * t2 * t2 / 2.0
    u2 = u1 - a * t2
    t -= t2
    if t <= t1:
        return (s + u2 * t - a * t * t / 2.0 + j * t ** three / 6.0,
                max(u2 - a * t + j * t * t / 2.0, 0.0), a - j * t)
    s += u2 * t1 - a * t1 * t1 / 2.0 + j * t1 ** three / 6.0
    return s, 0.0, 0.0


def _standin_plan(st, u0, D, decel, jerk, decel_max, decel_min, three):
    """StopReference.__init__ into the state."""
    st[S_U0], st[S_SA], st[S_ST1], st[S_ST2], st[S_CRUISE] = stop_plan(u0, D, decel, jerk, decel_max,
                                                                        decel_min, three)
    st[S_SJ] = jerk


def _standin_at(st, tau, three):
    """StopReference.at(tau) of the stand-in in the state."""
    return stop_at(st[S_U0], st[S_SA], st[S_SJ], st[S_ST1], st[S_ST2], st[S_CRUISE], tau, three)


def atmospheric_valve_opening(m_in_kgps, dp_in_pa, k_qm):
    """Valve law (19) inverted: the opening [0..1] of an atmospheric valve of gain k_qm that passes
    the inflow m_in [kg/s] (< 0: outflow) under dp_in = p_atm - p [Pa] (|dp| floored at 300 Pa)."""
    root = math.copysign(math.sqrt(max(abs(dp_in_pa), 300.0)), dp_in_pa if dp_in_pa != 0.0 else 1.0)
    u = m_in_kgps / (k_qm * root)
    if not math.isfinite(u):
        return 1.0
    return min(max(u, 0.0), 1.0)


def _valve(par, m_in, dp_in):
    """StationStopController._valve."""
    return atmospheric_valve_opening(m_in, dp_in, par[P_VA_K])


def _abs_reset(st, p_max):
    """AbsController.reset (TruckAbs.reset per truck)."""
    for i in range(2):
        k = i * _TRUCK
        st[S_CEIL0 + k] = p_max
        st[S_ACT0 + k] = 0.0
        st[S_REL0 + k] = 0.0
    st[S_WPREV_OK] = 0.0
    st[S_ABS_ACTIVE] = 0.0


def _truck_step(st, k, par, dt, slip, rim_decel, demand_pa, speed):
    """TruckAbs.step of the truck whose entries start at S_CEIL0 + k -> pressure [Pa]."""
    p_max = par[P_P_BR_MAX]
    demand = min(max(demand_pa, 0.0), p_max)
    if not (math.isfinite(slip) and math.isfinite(rim_decel)):
        slip, rim_decel = st[S_SLIP0 + k], 0.0
    st[S_SLIP0 + k] = slip
    margin = par[P_REAPPLY]
    if par[P_ABS_ON] == 0.0 or abs(speed) < par[P_ABS_MIN_V]:
        st[S_CEIL0 + k] = min(p_max, demand + margin)
        st[S_ACT0 + k] = 0.0
        st[S_REL0 + k] = 0.0
        return demand
    target = par[P_TARGET_SLIP] + par[P_LOW_SPEED_SLIP] / max(abs(speed), par[P_SLIP_FLOOR], 1e-3)
    release = max(par[P_RELEASE_SLIP], target + (par[P_RELEASE_SLIP] - par[P_TARGET_SLIP]))
    released = st[S_REL0 + k] != 0.0
    ceiling = st[S_CEIL0 + k]
    if slip > release or rim_decel > par[P_RELEASE_DECEL]:
        if not released:
            ceiling = min(ceiling, demand)
        released = True
        ceiling *= math.exp(-dt / par[P_RELEASE_TIME]) if par[P_RELEASE_TIME] > 0.0 else 0.0
        st[S_INT0 + k] = ceiling
    elif released:
        e = (target - slip) / max(target, 1e-3)
        st[S_INT0 + k] = min(max(st[S_INT0 + k] + dt * par[P_ABS_GAIN] * e, 0.0), p_max)
        ceiling = st[S_INT0 + k] + par[P_ABS_PROP] * e
    else:
        ceiling = demand + margin
        st[S_INT0 + k] = min(ceiling, p_max)
    ceiling = min(max(ceiling, 0.0), p_max, demand + margin)
    if released and ceiling >= demand + margin - 1.0:
        released = False
    st[S_CEIL0 + k] = ceiling
    st[S_REL0 + k] = 1.0 if released else 0.0
    out = min(demand, ceiling)
    st[S_ACT0 + k] = 1.0 if (released and out < demand - 1.0) else 0.0
    return out


def _abs_step(st, par, dt, direction, v_hat, has_ws, w0, w1, demand_pa):
    """AbsController.step -> the lowest of the trucks' pressures [Pa]."""
    s = 1.0 if direction >= 0.0 else -1.0
    ok = has_ws and math.isfinite(w0) and math.isfinite(w1)
    u = s * v_hat if math.isfinite(v_hat) else 0.0
    r = par[P_R_WH]
    out = math.inf
    for i in range(2):
        k = i * _TRUCK
        if not ok:
            slip, decel = st[S_SLIP0 + k], 0.0
        else:
            wi = s * (w0 if i == 0 else w1)
            slip = measured_slip(u, wi, r, par[P_SLIP_FLOOR])             # creep (4)
            decel = 0.0
            if st[S_WPREV_OK] != 0.0 and dt > 0.0:
                decel = -(wi - s * st[S_WPREV0 + i]) * r / dt
        c = _truck_step(st, k, par, dt, slip, decel, demand_pa, u)
        if c < out:
            out = c
    if ok:
        st[S_WPREV_OK] = 1.0
        st[S_WPREV0] = w0
        st[S_WPREV1] = w1
    st[S_ABS_ACTIVE] = 1.0 if (st[S_ACT0] != 0.0 or st[S_ACT1] != 0.0) else 0.0
    return out if math.isfinite(out) else 0.0


def _clear_window(st):
    st[S_SUM_PHI] = 0.0
    st[S_SUM_Y] = 0.0
    st[S_SINCE] = 0.0
    st[S_WIN_N] = 0.0


def _estimate(st, par, dt, x, v, a, p1, p2, pbr_cmd, has_ws, w0, w1, rolling):
    """MassEstimator.update: RLS on (1), (5)-(7); returns the estimate [kg]."""
    nw = int(par[P_NW])
    nl = int(par[P_NL])
    if not (math.isfinite(x) and math.isfinite(v) and math.isfinite(a) and math.isfinite(p1)
            and math.isfinite(p2) and math.isfinite(pbr_cmd)):
        st[S_RUN] = 0.0
        _clear_window(st)
        return st[S_MASS]
    r = par[P_R_WH]
    w = v / r
    if has_ws:
        w = (w0 + w1) / 2.0
    kap = _kappa(par, x)
    phi = a + par[P_G] * _sin_phi(par, x) + par[P_MU] * v * abs(v) * kap           # (1), (7)
    pbr = max(0.0, pbr_cmd)
    f_brake = _disc_per_pa(par, abs(w)) * pbr * math.tanh(w / 0.05)                   # (6) / r
    f_wheel_visc = par[P_N_WHEELS] * par[P_WHEEL_VISC] * w / r
    y_forces = par[P_A_AL] * (p1 - p2) - _resistance(par, v) - f_brake - f_wheel_visc
    # the raw forces' ring (acceleration_lag_s / tick + 1 long): y uses the oldest
    raw = S_BUF + 2 * nw
    cap = nl + 1
    head = int(st[S_RAW_HEAD])
    n = int(st[S_RAW_N])
    if n < cap:
        st[raw + (head + n) % cap] = y_forces
        n += 1
        st[S_RAW_N] = n
    else:
        st[raw + head] = y_forces
        head = (head + 1) % cap
        st[S_RAW_HEAD] = head
    y = st[raw + head] - par[P_WHEEL_MASS] * a
    ok = rolling and abs(v) >= par[P_EST_MIN_V]
    st[S_RUN] = st[S_RUN] + 1.0 if ok else 0.0
    if not ok:
        _clear_window(st)
        return st[S_MASS]
    if st[S_RUN] > nl:
        # MassEstimator._push: the window keeps its sums, re-summed once a window
        whead = int(st[S_WIN_HEAD])
        wn = int(st[S_WIN_N])
        if wn == nw:
            st[S_SUM_PHI] -= st[S_BUF + whead]
            st[S_SUM_Y] -= st[S_BUF + nw + whead]
            st[S_BUF + whead] = phi
            st[S_BUF + nw + whead] = y
            whead = (whead + 1) % nw
            st[S_WIN_HEAD] = whead
        else:
            if wn == 0:
                whead = 0
                st[S_WIN_HEAD] = 0.0
            st[S_BUF + (whead + wn) % nw] = phi
            st[S_BUF + nw + (whead + wn) % nw] = y
            wn += 1
            st[S_WIN_N] = wn
        st[S_SINCE] += 1.0
        if st[S_SINCE] >= nw:
            sp = 0.0
            sy = 0.0
            for i in range(wn):
                sp += st[S_BUF + (whead + i) % nw]
                sy += st[S_BUF + nw + (whead + i) % nw]
            st[S_SUM_PHI] = sp
            st[S_SUM_Y] = sy
            st[S_SINCE] = 0.0
        else:
            st[S_SUM_PHI] += phi
            st[S_SUM_Y] += y
    if par[P_EST_ON] == 0.0:
        st[S_MASS] = par[P_M0]
        return st[S_MASS]
    wn = int(st[S_WIN_N])
    if wn < max(1, nw // 4):
        return st[S_MASS]
    phi_m = st[S_SUM_PHI] / wn
    y_m = st[S_SUM_Y] / wn
    if abs(phi_m) < par[P_MIN_EXC]:
        return st[S_MASS]
    lam = par[P_FORGET]
    P = st[S_P]
    mass = st[S_MASS]
    K = P * phi_m / (lam + phi_m * P * phi_m)
    m = mass + K * (y_m - mass * phi_m)
    P = (P - K * phi_m * P) / lam
    if math.isfinite(m) and math.isfinite(P) and P > 0.0:
        st[S_MASS] = min(max(m, par[P_M_MIN]), par[P_M_MAX])
        st[S_P] = min(P, par[P_P_CAP])
        st[S_UPDATES] += 1.0
    return st[S_MASS]


def _reset(st, par):
    """StationStopController.reset."""
    st[S_ACTIVE] = 0.0
    st[S_DIR] = 1.0
    st[S_TARGET] = math.nan
    st[S_U0] = 0.0                  # no stand-in
    st[S_T_ENTRY] = 0.0
    st[S_X0] = 0.0
    st[S_INT] = 0.0
    st[S_X_EST] = math.nan
    st[S_HELD] = 0.0
    st[S_VP1] = 0.0
    st[S_A_REF_PREV] = math.nan
    st[S_U_HAT] = math.nan
    st[S_F_DISC] = 0.0
    _abs_reset(st, par[P_P_BR_MAX])


def _enter(st, par, meas, ph, x, v):
    """StationStopController._enter: a new stop from the current state."""
    _reset(st, par)
    st[S_ACTIVE] = 1.0
    have_ref = meas[M_HAS_REF] != 0.0 and meas[M_REF_AGE] <= par[P_REF_TIMEOUT]
    if have_ref and math.isfinite(meas[M_REF_TARGET]):
        target = meas[M_REF_TARGET]
    elif ph == PHASE_GF_BRAKING:
        target = par[P_FAZENDA]
    elif ph == PHASE_FG_BRAKING:
        target = par[P_GASOMETRO]
    else:
        target = math.nan
    if ph == PHASE_GF_BRAKING:
        s = 1.0
    elif ph == PHASE_FG_BRAKING:
        s = -1.0
    elif math.isfinite(target) and target != x:
        s = 1.0 if target > x else -1.0
    else:
        s = 1.0 if v >= 0.0 else -1.0
    st[S_DIR] = s
    u0 = max(s * v, 0.0)
    if not math.isfinite(target):
        target = x + s * stop_distance(max(u0, 1e-3), par[P_DECEL], par[P_JERK], par[P_THREE])
    st[S_TARGET] = target
    _standin_plan(st, u0, s * (target - x), par[P_DECEL], par[P_JERK], par[P_DECEL_MAX], 0.15,
                  par[P_THREE])
    st[S_T_ENTRY] = meas[M_T]
    st[S_X0] = x
    st[S_X_EST] = x
    st[S_VP1] = min(max(_fin(meas[M_VP1_CMD], 0.0), 0.0), 1.0)
    st[S_A_REF_PREV] = math.nan
    st[S_U_HAT] = math.nan
    st[S_F_DISC] = 0.0
    st[S_B] = math.nan
    st[S_DP] = math.nan


def _reference(st, par, meas, dt):
    """StationStopController._reference -> (x_ref, v_ref, a_ref, a_ref preview_s ahead)."""
    if meas[M_HAS_REF] != 0.0 and meas[M_REF_AGE] <= par[P_REF_TIMEOUT]:
        r0, r1, r2 = meas[M_REF], meas[M_REF + 1], meas[M_REF + 2]
        if math.isfinite(r0) and math.isfinite(r1) and math.isfinite(r2):
            prev = st[S_A_REF_PREV] if not math.isnan(st[S_A_REF_PREV]) else r2
            st[S_A_REF_PREV] = r2
            jerk = (r2 - prev) / dt if dt > 0.0 else 0.0
            ahead = r2 + par[P_PREVIEW] * jerk
            if r1 == 0.0:
                ahead = 0.0
            return r0, r1, r2, ahead
    s = st[S_DIR]
    tau = meas[M_T] - st[S_T_ENTRY]
    dist, u, d = _standin_at(st, tau, par[P_THREE])
    d_ahead = _standin_at(st, tau + par[P_PREVIEW], par[P_THREE])[2]
    return st[S_X0] + s * dist, s * u, -s * d, -s * d_ahead


def _brake(st, par, meas, out, dt, x_m, v_m, p1, p2, has_ws, w0, w1, m_hat):
    """StationStopController._brake: the stop's commands into ``out``."""
    s = st[S_DIR]
    r = par[P_R_WH]
    patm = par[P_PATM]
    A_al = par[P_A_AL]
    released = st[S_REL0] != 0.0 or st[S_REL1] != 0.0
    v_meas = 0.5 * (w0 + w1) * r if (has_ws and not released) else v_m
    u_meas = s * v_meas
    if math.isnan(st[S_U_HAT]):
        st[S_U_HAT] = u_meas
    else:
        u_hat = st[S_U_HAT]
        m_eff0 = m_hat + par[P_WHEEL_MASS]
        if s > 0:
            p_front0, p_rear0 = p2, p1
        else:
            p_front0, p_rear0 = p1, p2
        f_brk = A_al * (p_front0 - p_rear0) + st[S_F_DISC] + s * _resistance(par, s * max(u_hat, 0.0))
        d_pred = f_brk / m_eff0
        u_hat = max(u_hat - d_pred * dt, 0.0) if u_hat > 0.0 else u_hat
        obs = par[P_OBS_V]
        gain = min(max(abs(u_meas) / obs, 0.05), 1.0) if obs > 0 else 1.0
        u_hat += gain * (u_meas - 0.5 * d_pred * dt - u_hat)
        st[S_U_HAT] = u_hat
    v = s * st[S_U_HAT]
    if not math.isfinite(st[S_X_EST]) or meas[M_T] <= st[S_T_ENTRY]:
        st[S_X_EST] = x_m
    else:
        x_pred = st[S_X_EST] + v * dt
        st[S_X_EST] = x_pred + min(par[P_BLEND] * dt, 1.0) * (x_m - x_pred)
    x = st[S_X_EST]
    u = s * v
    x_ref, v_ref, a_ref, a_ahead = _reference(st, par, meas, dt)
    e_x = s * (x_ref - x)
    e_v = s * v_ref - u
    d_ref = -s * a_ref
    d_pid = d_ref - par[P_KX] * e_x - par[P_KV] * e_v - st[S_INT]
    d = min(d_pid, par[P_COMFORT])
    if par[P_END_TAU] > 0.0 and u < par[P_END_V]:
        d = min(d, max(u, 0.0) / par[P_END_TAU])
    clamped = d < d_pid
    m_eff = m_hat + par[P_WHEEL_MASS]
    f_res = s * _resistance(par, v)
    f_grav = m_hat * par[P_G] * s * _sin_phi(par, x)
    f_curve = m_hat * par[P_MU] * v * v * _kappa(par, x)
    B_raw = m_eff * d - f_res - f_grav - f_curve
    w_abs = abs(0.5 * (w0 + w1)) if has_ws else abs(v) / r
    k_disc = _disc_per_pa(par, w_abs)
    f_disc_max = min(par[P_DISC_CAP] * par[P_MU] * m_hat * par[P_G], k_disc * par[P_P_BR_MAX])
    if s > 0:
        p_front, p_rear = p2, p1
    else:
        p_front, p_rear = p1, p2
    f_air = A_al * (p_front - p_rear)
    step_n = par[P_JERK_LIM] * m_eff * dt if par[P_JERK_LIM] > 0.0 else math.inf
    if math.isnan(st[S_B]):
        st[S_B] = f_air
        st[S_DP] = f_air / A_al
    B = min(max(B_raw, st[S_B] - step_n), st[S_B] + step_n)
    limited_hi, limited_lo = B < B_raw, B > B_raw
    st[S_B] = B
    stop_v = par[P_STOP_V]
    at_end = abs(v_ref) < stop_v or e_x <= 0.0
    stopped = (abs(v) < stop_v and at_end) or (u < -stop_v and at_end)
    held = stopped or st[S_HELD] != 0.0
    if held:
        st[S_HELD] = 1.0
        va_f = va_r = 1.0
        dp_star = 0.0
        pbr = par[P_HOLD]
        B = 0.0
    else:
        B_air = B + m_eff * s * (a_ref - a_ahead)
        dp_goal = min(max((B_air - par[P_DISC_SHARE] * f_disc_max) / A_al, 0.0), par[P_MAX_DP])
        step_pa = step_n / A_al
        dp_star = min(max(dp_goal, st[S_DP] - step_pa), st[S_DP] + step_pa)
        st[S_DP] = dp_star
        f_disc = min(max(B - f_air, 0.0), f_disc_max)
        pbr = f_disc / k_disc if k_disc > 0.0 else 0.0
        sat_hi = B > f_air + f_disc_max + 1.0 or limited_hi or clamped
        sat_lo = (B < 0.0 and f_disc <= 0.0) or limited_lo
        di = par[P_KI] * e_x * dt
        if not ((sat_hi and di < 0.0) or (sat_lo and di > 0.0)):
            st[S_INT] = min(max(st[S_INT] + di, -par[P_INT_LIM]), par[P_INT_LIM])
        # the chamber volumes (StationStopController._volumes)
        A = par[P_PIPE_AREA]
        V1 = A * max(x - par[P_END_G], 1.0)
        V2 = A * max(par[P_END_F] - x, 1.0)
        if x > par[P_MAINT]:
            V1 += par[P_MAINT_V]
        else:
            V2 += par[P_MAINT_V]
        if s > 0:
            V_f, V_r = V2, V1
        else:
            V_f, V_r = V1, V2
        tau = par[P_AIR_TAU]
        RkT = par[P_RT] * par[P_KAPPA]
        kA = par[P_KAPPA] * A
        ua = max(u, 0.0)
        pr_star = patm - dp_star
        pf_star = max(patm, p_rear + dp_star)
        m_in_r = (V_r * (pr_star - p_rear) / tau + p_rear * kA * ua) / RkT      # (12)/(14) inverted
        m_in_f = (V_f * (pf_star - p_front) / tau - p_front * kA * ua) / RkT
        va_r = _valve(par, m_in_r, patm - p_rear)                                  # (19) inverted
        va_f = _valve(par, m_in_f, patm - p_front)
    p_cmd = pbr if held else _abs_step(st, par, dt, s, v_m, has_ws, w0, w1, pbr)
    p_cmd = min(max(p_cmd, 0.0), par[P_P_BR_MAX]) if math.isfinite(p_cmd) else 0.0
    st[S_F_DISC] = 0.0 if held else min(p_cmd * k_disc, par[P_MU] * m_hat * par[P_G])
    if s > 0:
        va1, va2 = va_r, va_f
    else:
        va1, va2 = va_f, va_r
    rate = par[P_VP1_RATE]
    st[S_VP1] = max(0.0, st[S_VP1] - rate * dt) if rate > 0.0 else 0.0
    out[O_VP1] = st[S_VP1]
    out[O_VA1] = va1
    out[O_VA2] = va2
    out[O_BRAKE] = p_cmd
    out[O_OWNED] = 1.0
    out[O_ABS] = 1.0 if (st[S_ABS_ACTIVE] != 0.0 and not held) else 0.0
    out[O_SLIP0] = st[S_SLIP0]
    out[O_SLIP1] = st[S_SLIP1]
    out[O_DP] = dp_star
    out[O_FORCE] = B
    out[O_XREF] = x_ref
    out[O_VREF] = v_ref
    out[O_AREF] = a_ref
    out[O_XEST] = x
    out[O_VEST] = v
    out[O_INT] = st[S_INT]
    out[O_AIR] = f_air


def _idle_out(out, owned, pbr):
    """The commands of a hold (owned) or any other phase (not owned): BrakeCommands' defaults."""
    out[O_VP1] = 0.0
    out[O_VA1] = 1.0
    out[O_VA2] = 1.0
    out[O_BRAKE] = pbr
    out[O_OWNED] = owned
    out[O_ABS] = 0.0
    out[O_SLIP0] = 0.0
    out[O_SLIP1] = 0.0
    out[O_DP] = 0.0
    out[O_FORCE] = 0.0
    for i in range(O_XREF, O_N):
        out[i] = math.nan


for _f in (_fin, _resistance, _disc_per_pa, _sin_phi, _kappa, stop_distance, stop_plan, stop_at,
           atmospheric_valve_opening,
           _standin_plan, _standin_at, _valve, _abs_reset, _truck_step, _abs_step, _clear_window, _estimate,
           _reset, _enter, _reference, _brake, _idle_out):
    globals()[_f.__name__] = jitable(_f)
del _f


def brake_tick(dt, ph, t_s, ref_age_s, meas, par, st, out):
    """StationStopController.step: one tick of dt [s] in phase code ``ph`` at t_s [s], the
    reference ref_age_s [s] old; writes ``out``. Returns False (``out`` untouched: the last
    commands) when position or speed is unusable."""
    meas[M_T] = t_s
    meas[M_REF_AGE] = ref_age_s
    dt = _fin(dt, 0.0)
    if dt <= 0.0:
        dt = par[P_TICK]
    x_m = meas[M_X]
    v_m = meas[M_V]
    if not (math.isfinite(x_m) and math.isfinite(v_m)):
        return False
    a_m = _fin(meas[M_A], 0.0)
    patm = par[P_PATM]
    p1 = _fin(meas[M_P1], patm)
    p2 = _fin(meas[M_P2], patm)
    w0, w1 = meas[M_W0], meas[M_W1]
    has_ws = meas[M_HAS_WS] != 0.0 and math.isfinite(w0) and math.isfinite(w1)
    # the mass estimate runs the whole trip
    if st[S_ABS_ACTIVE] != 0.0:
        rolling = False
    elif not has_ws:
        rolling = True
    else:
        tol = max(0.05 * abs(v_m), 0.3)
        r = par[P_R_WH]
        rolling = abs(v_m - w0 * r) <= tol and abs(v_m - w1 * r) <= tol
    m_hat = _estimate(st, par, dt, x_m, v_m, a_m, p1, p2, _fin(meas[M_BRAKE_CMD], 0.0), has_ws, w0, w1,
                      rolling)
    if ph <= PHASE_SAFE_STOP:
        if st[S_ACTIVE] == 0.0 or ph != st[S_PHASE]:
            _enter(st, par, meas, ph, x_m, v_m)
        _brake(st, par, meas, out, dt, x_m, v_m, p1, p2, has_ws, w0, w1, m_hat)
    elif ph == PHASE_HOLD:
        st[S_ACTIVE] = 0.0
        _idle_out(out, 1.0, par[P_HOLD])
    else:
        st[S_ACTIVE] = 0.0
        _idle_out(out, 0.0, 0.0)
    st[S_PHASE] = ph
    out[O_MASS] = m_hat
    return True


brake_tick = jit(brake_tick)


# --------------------------------------------------------------------------- Python side
def pack_params(params, abs_params, estimator_params, vehicle, line, tick_s, shape) -> np.ndarray:
    """The ``par`` vector of the sections (control.brake, control.abs, control.mass_estimator), a
    NominalVehicle, a LineParams and its LineShape; derived constants by the Python's expressions."""
    p, a, e, veh, ln = params, abs_params, estimator_params, vehicle, line
    par = np.full(P_N, math.nan)
    for i, v in ((P_KX, p.kx_1ps2), (P_KV, p.kv_1ps), (P_KI, p.ki_1ps3), (P_INT_LIM, p.integral_limit_mps2),
                 (P_AIR_TAU, p.air_time_constant_s), (P_MAX_DP, p.max_pressure_difference_pa),
                 (P_DISC_CAP, p.disc_capacity_fraction), (P_DISC_SHARE, p.disc_share),
                 (P_HOLD, p.hold_pressure_pa), (P_STOP_V, p.stop_speed_mps), (P_BLEND, p.position_blend_1ps),
                 (P_DECEL, p.decel_mps2), (P_JERK, p.jerk_mps3), (P_DECEL_MAX, p.decel_max_mps2),
                 (P_COMFORT, p.comfort_decel_mps2), (P_JERK_LIM, p.jerk_limit_mps3),
                 (P_VP1_RATE, p.vp1_close_rate_1ps), (P_END_TAU, p.end_time_constant_s),
                 (P_END_V, p.end_speed_mps), (P_OBS_V, p.observer_speed_mps), (P_PREVIEW, p.preview_s),
                 (P_REF_TIMEOUT, p.reference_timeout_s),
                 (P_ABS_ON, a.enabled), (P_TARGET_SLIP, a.target_slip), (P_RELEASE_SLIP, a.release_slip),
                 (P_LOW_SPEED_SLIP, a.low_speed_slip_mps), (P_RELEASE_DECEL, a.release_decel_mps2),
                 (P_RELEASE_TIME, a.release_time_s), (P_ABS_GAIN, a.gain_pa_per_s),
                 (P_ABS_PROP, a.proportional_pa), (P_REAPPLY, a.reapply_margin_pa),
                 (P_SLIP_FLOOR, a.slip_floor_mps), (P_ABS_MIN_V, a.min_speed_mps),
                 (P_EST_ON, e.enabled), (P_M0, e.initial_mass_kg), (P_P0, e.initial_std_kg ** 2),
                 (P_P_CAP, e.initial_std_kg ** 2 + 1.0), (P_FORGET, e.forgetting),
                 (P_NW, max(1, int(round(e.window_s / tick_s)))),
                 (P_NL, int(round(e.acceleration_lag_s / tick_s))), (P_MIN_EXC, e.min_excitation_mps2),
                 (P_EST_MIN_V, e.min_speed_mps), (P_M_MIN, e.mass_min_kg), (P_M_MAX, e.mass_max_kg),
                 (P_TICK, tick_s),
                 (P_A_AL, veh.piston_area_m2), (P_R_WH, veh.wheel_radius_m), (P_WHEEL_MASS, veh.wheel_mass_kg),
                 (P_N_WHEELS, veh.n_wheels), (P_WHEEL_VISC, veh.wheel_viscous_nmspr),
                 (P_SEAL_GF, veh.seal_coulomb_gf_n), (P_SEAL_FG, veh.seal_coulomb_fg_n),
                 (P_SEAL_VISC, veh.seal_viscous_nspm),
                 (P_K_DRAG, veh.drag_factor_kgpm),
                 (P_MU, veh.friction_coefficient), (P_DISC_C, veh.disc_coulomb_coefficient),
                 (P_DISC_V, veh.disc_viscous_coefficient_spr), (P_BR_AREA, veh.brake_piston_area_m2),
                 (P_CALLIPER, veh.calliper_radius_m), (P_P_BR_MAX, veh.max_brake_pressure_pa),
                 (P_PIPE_AREA, veh.pipe_area_m2), (P_PATM, veh.atmospheric_pressure_pa), (P_RT, veh.gas_rt),
                 (P_KAPPA, veh.heat_capacity_ratio), (P_G, veh.gravity_mps2), (P_VA_K, veh.va_k_qm),
                 (P_END_G, ln.pipe_end_gasometro_m), (P_END_F, ln.pipe_end_fazenda_m),
                 (P_MAINT, ln.maintenance_m), (P_MAINT_V, ln.maintenance_volume_m3), (P_FAZENDA, ln.fazenda_m),
                 (P_GASOMETRO, ln.gasometro_m), (P_SIN_MAX, shape.sin_max), (P_RAMP0, ln.ramp_start_m),
                 (P_RAMP1, ln.ramp_end_m), (P_KAPPA_MAX, shape.kappa_max), (P_CURVE0, ln.curve_start_m),
                 (P_CURVE1, ln.curve_end_m), (P_TRANSITION, ln.transition_m), (P_THREE, 3.0)):
        par[i] = float(v)
    assert not np.isnan(par).any(), "pack_params: an entry of the layout is not filled"
    return par


def commands_row(cmd) -> list:
    """A control.brake.BrakeCommands as the compiled tick's output list (OUT_KEYS)."""
    d = cmd.diagnostics
    return [float(cmd.vp1), float(cmd.va1), float(cmd.va2), float(cmd.brake_pressure_pa),
            1.0 if cmd.owned else 0.0, float(cmd.mass_estimate_kg), 1.0 if cmd.abs_active else 0.0,
            float(cmd.slips[0]), float(cmd.slips[1]), float(cmd.air_dp_demand_pa),
            float(cmd.force_demand_n)] + [float(d.get(k, math.nan)) for k in OUT_KEYS[O_XREF:]]


class CompiledStationStop:
    """``StationStopController`` as the compiled tick: the same constructor arguments,
    ``set_params``, ``mass_kg``; ``tick(dt, phase_code)`` on its own ``meas`` array (the node fills it)
    returns ``out`` as a list (``OUT_KEYS``); ``step(dt, BrakeMeasurements)`` -> the same list."""

    def __init__(self, params=None, abs_params=None, estimator_params=None, vehicle=None, line=None,
                 tick_s: float = 0.05):
        from aeromovel_twin.control.abs import AbsParams
        from aeromovel_twin.control.brake import BrakeControlParams
        from aeromovel_twin.control.line_model import LineShape
        from aeromovel_twin.control.mass_estimator import MassEstimatorParams, NominalVehicle
        from aeromovel_twin.model.params import LineParams
        # the defaults of StationStopController
        params = params if params is not None else BrakeControlParams()
        abs_params = abs_params if abs_params is not None else AbsParams()
        estimator_params = estimator_params if estimator_params is not None else MassEstimatorParams()
        vehicle = vehicle if vehicle is not None else NominalVehicle.from_plant()
        line = line if line is not None else LineParams()
        self._args = [params, abs_params, estimator_params]
        self._fixed = (vehicle, line, float(tick_s), LineShape(line))
        self.par = pack_params(*self._args, *self._fixed)
        nw, nl = int(self.par[P_NW]), int(self.par[P_NL])
        self.st = np.zeros(S_BUF + 2 * nw + nl + 1)
        self.st[S_PHASE] = -1.0                       # no phase yet (the Python's None)
        self.st[S_MASS] = estimator_params.initial_mass_kg
        self.st[S_P] = self.par[P_P0]
        for i in range(2):                            # TruckAbs.__init__
            k = i * _TRUCK
            self.st[S_CEIL0 + k] = self.st[S_INT0 + k] = self.par[P_P_BR_MAX]
        _reset(self.st, self.par)
        self.meas = np.full(M_N, math.nan)
        self.meas[M_HAS_WS] = self.meas[M_HAS_REF] = 0.0
        self.meas[M_BRAKE_CMD] = self.meas[M_VP1_CMD] = 0.0
        self.meas[M_REF_AGE] = 0.0
        self.out = np.zeros(O_N)
        _idle_out(self.out, 0.0, 0.0)                 # BrakeCommands() until the first tick
        self.out[O_MASS] = math.nan
        tick = materialize(brake_tick)                # the dispatcher (no forwarding per call)
        if ENABLED:
            say_compiling(brake_tick, "the brake controller", "3-5 s")
        # compiled (or loaded from numba's cache) now, not in the first tick, on scratch copies;
        # then called without the type dispatch (the types of ``tick``'s call)
        self._tick = entry_point(tick, float(self.par[P_TICK]), PHASE_GF_BRAKING, 0.0, 0.0,
                                 self.meas.copy(), self.par.copy(), self.st.copy(), self.out.copy())

    @property
    def mass_kg(self) -> float:
        return float(self.st[S_MASS])

    @property
    def p(self):
        """The BrakeControlParams in use (as StationStopController.p)."""
        return self._args[0]

    def set_params(self, params=None, abs_params=None, estimator_params=None) -> None:
        """New sections on a running controller (StationStopController.set_params)."""
        for i, new in enumerate((params, abs_params, estimator_params)):
            if new is not None:
                self._args[i] = new
        fixed = self.par[[P_NW, P_NL]]                # the windows keep their length (deques)
        self.par[:] = pack_params(*self._args, *self._fixed)
        self.par[[P_NW, P_NL]] = fixed
        if estimator_params is not None and not estimator_params.enabled:
            self.st[S_MASS] = estimator_params.initial_mass_kg

    def tick(self, dt: float, phase: int, t_s: float, ref_age_s: float) -> list:
        """One tick at t_s [s] on ``self.meas`` in phase code ``phase``, the reference ref_age_s [s]
        old -> the outputs (OUT_KEYS)."""
        self._tick(dt, phase, t_s, ref_age_s, self.meas, self.par, self.st, self.out)
        return self.out.tolist()

    def measurements(self, phase: str = "waiting"):
        """``meas`` as a control.brake.BrakeMeasurements (what the Python controller would read)."""
        from aeromovel_twin.control.brake import BrakeMeasurements
        q = self.meas.tolist()
        return BrakeMeasurements(
            t_s=q[M_T], phase=phase, position_m=q[M_X], speed_mps=q[M_V], acceleration_mps2=q[M_A],
            p1al_pa=q[M_P1], p2al_pa=q[M_P2],
            wheel_speeds_radps=[q[M_W0], q[M_W1]] if q[M_HAS_WS] else None,
            reference=q[M_REF:M_REF + 5] if q[M_HAS_REF] else None, reference_age_s=q[M_REF_AGE],
            brake_command_pa=q[M_BRAKE_CMD], vp1_command=q[M_VP1_CMD])

    def step(self, dt: float, m) -> list:
        """One tick on a control.brake.BrakeMeasurements (the Python controller's input)."""
        q = self.meas
        q[M_X], q[M_V], q[M_A] = m.position_m, m.speed_mps, m.acceleration_mps2
        q[M_P1], q[M_P2] = m.p1al_pa, m.p2al_pa
        ws = m.wheel_speeds_radps
        q[M_HAS_WS] = 0.0 if ws is None or len(ws) != 2 else 1.0
        if ws is not None and len(ws) == 2:
            q[M_W0], q[M_W1] = ws
        ref = m.reference
        q[M_HAS_REF] = 0.0 if ref is None else 1.0
        if ref is not None:
            q[M_REF:M_REF + 5] = list(ref)[:5]
        q[M_BRAKE_CMD], q[M_VP1_CMD] = m.brake_command_pa, m.vp1_command
        return self.tick(dt, phase_code(m.phase), m.t_s, m.reference_age_s)
