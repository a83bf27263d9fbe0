"""Station-to-station motion profile limited in speed, acceleration and jerk (issue 7, item 1).

A profile is a chain of constant-jerk pieces starting from a state (x0, v0, a0); inside a piece of
jerk j the motion is the exact cubic

    a(t) = a_i + j t,  v(t) = v_i + a_i t + j t^2 / 2,  x(t) = x_i + v_i t + a_i t^2 / 2 + j t^3 / 6,

so x, v and a are continuous and |jerk| <= j_max everywhere. Each piece carries a segment label
(the contract's ``segment`` of ``/aeromovel/trajectory/reference``): 0 accelerate, 1 cruise,
2 decelerate (to the target, ending at v = 0 on target_m; with ``coast_m`` > 0 it begins with a
coast at the cruise speed over the last coast_m of the cruise: the hand-over to the brake
controller, which coasts until its braking curve is met), 3 hold (at rest on target_m, after the
profile's end).

``plan_rest_to_rest(x0, target, limits)``: the time-optimal symmetric S-curve (jerk-limited
trapezoid) between two rest states: jerk +J, constant +A, jerk -J (accelerate), cruise at the peak
speed, jerk -J, constant -A, jerk +J (decelerate). The peak speed is v_max when the distance allows
(2 d_acc(v_max) <= D, with d_acc(v) = v T_acc(v) / 2 the distance of a symmetric speed change); else
the largest v with d_acc(v) + d_dec(v) = D (bisection: both increase with v). The approach to
the station (segment 2) may have its own, gentler limits d_max/jd_max: it is flown by the brake
controller with the air cushion and the discs.

``plan_from_state(x0, v0, target, limits)``: the same from a moving state (a re-plan while the
vehicle moves: a new target): a speed change from v0 to the peak speed (up within a_max/j_max, or
down to v_max), the cruise, the deceleration to rest on the target; the peak speed is v_max when
the distance allows, else the largest with d_change(v0 -> vp) + d_dec(vp) = D; if even a
deceleration at once overshoots, the shortest stop (``plan_stop``).

``plan_stop(x0, v0, a0, limits)``: the shortest comfortable stop from a moving state (a re-plan on
an ``immediate`` stop request): jerk -J to -A_p, constant -A_p, jerk +J to a = 0 exactly at v = 0.

Signed along the line: a target below x0 gives a mirrored profile (negative speeds, FG legs).
Pure: no ROS, no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import ParameterError, Section, param, require_order

__all__ = ["ProfileLimits", "Profile", "plan_rest_to_rest", "plan_from_state", "plan_stop", "plan_approach",
           "coast_time_s", "ACCELERATE", "CRUISE", "DECELERATE", "HOLD"]

ACCELERATE, CRUISE, DECELERATE, HOLD = 0, 1, 2, 3


@dataclass(frozen=True)
class ProfileLimits(Section):
    """Passenger-comfort limits of the motion profile (issue 7 defaults)."""

    _name = "profile"
    v_max_mps: float = param(12.0, 0.0, 30.0, unit="m/s", tunable=True,
                             description="cruise speed limit [m/s]; a change applies from the next leg "
                                         "planned (the running leg keeps its profile)")
    a_max_mps2: float = param(1.0, 0.0, 5.0, unit="m/s^2", tunable=True,
                              description="acceleration limit |a| [m/s^2]; a change applies from the "
                                          "next leg planned")
    j_max_mps3: float = param(1.0, 0.0, 20.0, unit="m/s^3", tunable=True,
                              description="jerk limit |da/dt| [m/s^3]; a change applies from the next "
                                          "leg planned")
    d_max_mps2: float = param(1.0, 0.0, 5.0, unit="m/s^2", tunable=True,
                              description="deceleration limit of the station approach (segment 2) [m/s^2], <= a_max_mps2; a change applies from the next leg planned")
    jd_max_mps3: float = param(1.0, 0.0, 20.0, unit="m/s^3", tunable=True,
                               description="jerk limit of the station approach (segment 2) [m/s^3], <= j_max_mps3; a change applies from the next leg planned")
    approach_from_state: int = param(0, 0, 1, lo_open=False, integer=True, tunable=True,
                                     description="1: at the hand-over to the brake controller (the braking phase) the approach is re-planned from the MEASURED state, coasting while the stop at d_max_mps2 needs less than the distance left (``plan_approach``: the stop the brake controller's brake_control.plan_from_entry flies) [-]")
    coast_trip_time_s: float = param(0.0, 0.0, 1000.0, lo_open=False, unit="s", tunable=True,
                                     description="coast where the leg's time allows: during the cruise the approach (segment 2: the hand-over to the brake controller, propulsion off) begins as soon as the leg's time from its departure (the first measured motion), with a coast from the measured state on the design model's running resistances to the braking curve at d_max_mps2 and the stop, is predicted within this (``coast_time_s``; 0 = off; shorter than the leg planned without a coast: a warning, no coast) [s]")
    coast_m: float = param(0.0, 0.0, 1000.0, lo_open=False, unit="m", tunable=True,
                           description="the last this much of the cruise is a coast, labelled segment 2 (the station approach: the sequencer hands over to the brake controller there, which coasts, propulsion off, until its braking curve from the measured state is met); the reference holds the cruise speed through it (0 = no coast; a change applies from the next leg planned) [m]")

    def _check(self):
        require_order("profile.d_max_mps2", self.d_max_mps2, "<=", "profile.a_max_mps2",
                      self.a_max_mps2, "m/s^2")
        require_order("profile.jd_max_mps3", self.jd_max_mps3, "<=", "profile.j_max_mps3",
                      self.j_max_mps3, "m/s^3")


def _t_change(dv, A, J):
    """(t_jerk, t_const) of a symmetric rest-acceleration speed change of size dv >= 0."""
    if dv <= 0.0:
        return 0.0, 0.0
    if dv >= A * A / J:
        return A / J, dv / A - A / J
    return math.sqrt(dv / J), 0.0


def _d_change(dv, A, J):
    tj, ta = _t_change(dv, A, J)
    return 0.5 * dv * (2.0 * tj + ta)


class Profile:
    """Constant-jerk pieces from (x0, v0, a0) at t0; ``sample(t)`` -> (x, v, a, segment)."""

    def __init__(self, t0_s, x0_m, v0_mps, a0_mps2, pieces, target_m):
        self.t0_s = float(t0_s)
        self.target_m = float(target_m)
        self.pieces = [(float(d), float(j), int(s)) for d, j, s in pieces if d > 0.0]
        # the state at the start of each piece
        self._starts = []
        t, x, v, a = 0.0, float(x0_m), float(v0_mps), float(a0_mps2)
        for d, j, s in self.pieces:
            self._starts.append((t, x, v, a))
            x, v, a = self._advance(x, v, a, j, d)
            t += d
        self.duration_s = t
        # end exactly at rest on the target (removes the rounding of the closed forms)
        self.end_m = x

    @staticmethod
    def _advance(x, v, a, j, d):
        return (x + v * d + 0.5 * a * d * d + j * d ** 3 / 6.0, v + a * d + 0.5 * j * d * d,
                a + j * d)

    def sample(self, t_s):
        """(x_ref [m], v_ref [m/s], a_ref [m/s^2], segment) at time t_s [s]."""
        tau = float(t_s) - self.t0_s
        if not self.pieces or tau >= self.duration_s:
            return self.end_m, 0.0, 0.0, HOLD
        if tau <= 0.0:
            tau = 0.0
        # pieces are few (<= 7): a linear scan
        k = 0
        while k + 1 < len(self._starts) and self._starts[k + 1][0] <= tau:
            k += 1
        ts, x, v, a = self._starts[k]
        d, j, seg = self.pieces[k]
        x, v, a = self._advance(x, v, a, j, tau - ts)
        return x, v, a, seg

    def segment_start_s(self, segment):
        """Time [s] at which the first piece of ``segment`` starts (None if absent)."""
        for (ts, *_), (_, _, s) in zip(self._starts, self.pieces):
            if s == segment:
                return self.t0_s + ts
        return None


def _check_limits(lim):
    if not isinstance(lim, ProfileLimits):
        raise ParameterError("profile", lim, "a ProfileLimits")
    return lim.v_max_mps, lim.a_max_mps2, lim.j_max_mps3


def _decel_limits(lim):
    return lim.d_max_mps2, lim.jd_max_mps3


def _top_speed(dist, D, lo, hi):
    """The largest speed in [lo, hi] whose profile distance ``dist(v)`` fits in D (bisection, 100
    halvings: to the last bit of hi), for dist increasing in v and dist(lo) <= D."""
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if dist(mid) <= D:
            lo = mid
        else:
            hi = mid
    return lo


def _coast(cruise_s, vp, lim):
    """(cruise, coast) durations [s]: the last ``coast_m`` of the cruise at vp [m/s] (at most all
    of it) is the coast."""
    cruise_s = max(cruise_s, 0.0)
    if lim.coast_m <= 0.0 or vp <= 0.0:
        return cruise_s, 0.0
    coast = min(lim.coast_m / vp, cruise_s)
    return cruise_s - coast, coast


def plan_rest_to_rest(t0_s, x0_m, target_m, limits: ProfileLimits | None = None) -> Profile:
    """Time-optimal jerk-limited rest-to-rest profile from x0_m to target_m starting at t0_s
    (accelerating within a_max/j_max, decelerating within d_max/jd_max)."""
    lim = limits if limits is not None else ProfileLimits()
    V, A, J = _check_limits(lim)
    Ad, Jd = _decel_limits(lim)
    for k, val in (("x0_m", x0_m), ("target_m", target_m), ("t0_s", t0_s)):
        if not math.isfinite(float(val)):
            raise ParameterError(k, val, "a finite number")
    D = abs(float(target_m) - float(x0_m))
    sgn = 1.0 if target_m >= x0_m else -1.0
    if D <= 1e-9:
        return Profile(t0_s, target_m, 0.0, 0.0, [], target_m)
    def dist(v):
        return _d_change(v, A, J) + _d_change(v, Ad, Jd)

    vp = V if dist(V) <= D else _top_speed(dist, D, 0.0, V)
    tj, ta = _t_change(vp, A, J)
    tjd, tad = _t_change(vp, Ad, Jd)
    cruise = (D - dist(vp)) / vp if vp > 0.0 else 0.0
    cruise, coast = _coast(cruise, vp, lim)
    s = sgn * J
    sd = sgn * Jd
    pieces = [(tj, s, ACCELERATE), (ta, 0.0, ACCELERATE), (tj, -s, ACCELERATE),
              (cruise, 0.0, CRUISE), (coast, 0.0, DECELERATE),
              (tjd, -sd, DECELERATE), (tad, 0.0, DECELERATE), (tjd, sd, DECELERATE)]
    return Profile(t0_s, x0_m, 0.0, 0.0, pieces, target_m)


def plan_from_state(t0_s, x0_m, v0_mps, target_m, limits: ProfileLimits | None = None) -> Profile:
    """Jerk-limited profile from (x0_m, v0_mps) at acceleration 0 to rest on target_m, starting at
    t0_s: ``plan_rest_to_rest`` when v0 is 0; a speed along the line away from the target is taken
    as 0 (the vehicle is at rest within the measurement). The speed change at the start is an
    ACCELERATE piece (up) or a CRUISE piece (down to v_max); the stop is DECELERATE."""
    lim = limits if limits is not None else ProfileLimits()
    V, A, J = _check_limits(lim)
    Ad, Jd = _decel_limits(lim)
    for k, val in (("x0_m", x0_m), ("v0_mps", v0_mps), ("target_m", target_m), ("t0_s", t0_s)):
        if not math.isfinite(float(val)):
            raise ParameterError(k, val, "a finite number")
    sgn = 1.0 if target_m >= x0_m else -1.0
    u0 = max(sgn * float(v0_mps), 0.0)          # speed towards the target
    if u0 <= 0.0:
        return plan_rest_to_rest(t0_s, x0_m, target_m, lim)
    D = abs(float(target_m) - float(x0_m))

    def change(u):
        """(duration [s], distance [m]) of the speed change u0 -> u (a symmetric S-curve: its mean
        speed is the mean of the two)."""
        up = u >= u0
        tj, ta = _t_change(abs(u - u0), A if up else Ad, J if up else Jd)
        T = 2.0 * tj + ta
        return T, 0.5 * (u0 + u) * T

    def dist(u):
        return change(u)[1] + _d_change(u, Ad, Jd)

    if _d_change(u0, Ad, Jd) > D and u0 <= V:     # cannot stop on the target any more
        prof = plan_stop(t0_s, x0_m, sgn * u0, 0.0, lim)
        return prof
    vp = V if (dist(V) <= D or u0 > V) else _top_speed(dist, D, u0, V)
    if vp < u0 and dist(vp) > D:                 # slowing to v_max already overshoots
        return plan_stop(t0_s, x0_m, sgn * u0, 0.0, lim)
    up = vp >= u0
    tj, ta = _t_change(abs(vp - u0), A if up else Ad, J if up else Jd)
    seg0 = ACCELERATE if up else CRUISE
    s0 = sgn * (J if up else -Jd)
    tjd, tad = _t_change(vp, Ad, Jd)
    cruise = (D - dist(vp)) / vp if vp > 0.0 else 0.0
    cruise, coast = _coast(cruise, vp, lim)
    sd = sgn * Jd
    pieces = [(tj, s0, seg0), (ta, 0.0, seg0), (tj, -s0, seg0), (cruise, 0.0, CRUISE),
              (coast, 0.0, DECELERATE),
              (tjd, -sd, DECELERATE), (tad, 0.0, DECELERATE), (tjd, sd, DECELERATE)]
    return Profile(t0_s, x0_m, sgn * u0, 0.0, pieces, target_m)


def plan_stop(t0_s, x0_m, v0_mps, a0_mps2=0.0, limits: ProfileLimits | None = None) -> Profile:
    """Shortest jerk- and acceleration-limited stop from (x0, v0, a0); ends at rest at its
    ``target_m`` (= ``end_m``). a0 is clipped to the limits. All pieces are DECELERATE (within
    d_max/jd_max)."""
    lim = limits if limits is not None else ProfileLimits()
    _check_limits(lim)
    A, J = _decel_limits(lim)
    for k, val in (("x0_m", x0_m), ("v0_mps", v0_mps), ("a0_mps2", a0_mps2), ("t0_s", t0_s)):
        if not math.isfinite(float(val)):
            raise ParameterError(k, val, "a finite number")
    sgn = 1.0 if v0_mps >= 0.0 else -1.0
    v0 = abs(float(v0_mps))
    a0 = max(-A, min(A, sgn * float(a0_mps2)))   # along the motion
    if v0 <= 1e-9 and abs(a0) <= 1e-9:
        return Profile(t0_s, x0_m, 0.0, 0.0, [], x0_m)
    pieces = []
    # if already decelerating harder than needed to stop with the final jerk-up, ease off first
    # (speed left after a ramp from a0 < 0 to 0 at jerk J: v0 - a0^2 / (2J))
    if a0 < 0.0 and v0 <= a0 * a0 / (2.0 * J):
        # a plain jerk-up from a0 overshoots (stops before a = 0): the jerk needed is a0^2/(2 v0)
        jj = a0 * a0 / (2.0 * v0) if v0 > 0.0 else J
        pieces.append((-a0 / jj, sgn * jj, DECELERATE))
    else:
        # peak deceleration: a0^2 - 2 ap^2 = -2 J v0 when the constant part is empty
        ap = math.sqrt(max((a0 * a0 + 2.0 * J * v0) / 2.0, 0.0))
        t2 = 0.0
        if ap > A:
            ap = A
            t2 = (v0 + (a0 * a0 - 2.0 * A * A) / (2.0 * J)) / A
        if ap < -a0:   # (cannot happen after the branch above; guard)
            ap = -a0
        pieces += [((a0 + ap) / J, -sgn * J, DECELERATE), (max(t2, 0.0), 0.0, DECELERATE),
                   (ap / J, sgn * J, DECELERATE)]
    prof = Profile(t0_s, x0_m, sgn * v0, sgn * a0, pieces, 0.0)
    prof.target_m = prof.end_m
    return prof


def coast_time_s(x0_m, v0_mps, target_m, resistance_decel, limits: ProfileLimits, dt_s=0.25):
    """The time [s] from the state (x0, v0) to rest on target_m when the vehicle coasts (no
    propulsion, no brake) until the approach's stop at d_max / jd_max (``control.brake.
    stop_distance``) needs the distance left, then stops at d_max: the coast integrated in steps
    of dt_s (semi-implicit Euler) with the deceleration along the travel
    ``resistance_decel(x, u)`` [m/s^2] at the position x [m] and the speed u >= 0 along it (the
    running resistances and the grade over the effective mass), the stop in closed form
    (d/j + u/d, the jerk ramps and the hold of ``stop_plan``). inf if the coast stalls first."""
    from aeromovel_twin.control.brake import stop_distance

    Ad, Jd = _decel_limits(limits)
    sgn = 1.0 if target_m >= x0_m else -1.0
    x, u = float(x0_m), max(sgn * float(v0_mps), 0.0)
    t = 0.0
    while True:
        if u <= 0.05:
            return math.inf
        if abs(target_m - x) <= stop_distance(u, Ad, Jd):
            break
        u = max(u - resistance_decel(x, u) * dt_s, 0.0)
        x += sgn * u * dt_s
        t += dt_s
    a = min(Ad, math.sqrt(u * Jd))
    return t + a / Jd + u / a


def plan_approach(t0_s, x0_m, v0_mps, target_m, limits: ProfileLimits | None = None) -> Profile:
    """The station approach from the measured state (x0, v0) to rest on target_m (all pieces
    DECELERATE): ``control.brake.stop_plan`` along the travel with the approach's limits (d_max,
    jd_max; up to a_max where d_max stops past the target), coasting at v0 first while the stop
    at d_max needs less than the distance left: the plan the brake controller flies with
    ``plan_from_entry`` (re-planned every tick while it coasts)."""
    from aeromovel_twin.control.brake import stop_plan

    lim = limits if limits is not None else ProfileLimits()
    _check_limits(lim)
    Ad, Jd = _decel_limits(lim)
    sgn = 1.0 if target_m >= x0_m else -1.0
    u0 = max(sgn * float(v0_mps), 0.0)
    D = abs(float(target_m) - float(x0_m))
    if u0 <= 0.0 or Jd <= 0.0:
        return Profile(t0_s, target_m, 0.0, 0.0, [], target_m)
    u0, a, t1, t2, coast = stop_plan(u0, D, Ad, Jd, lim.a_max_mps2, Ad)
    j = sgn * Jd
    pieces = [(coast, 0.0, DECELERATE), (t1, -j, DECELERATE), (t2, 0.0, DECELERATE),
              (t1, j, DECELERATE)]
    return Profile(t0_s, x0_m, sgn * u0, 0.0, pieces, target_m)
