"""The trajectory controller's pure logic: the leg's motion profile plus the cascade tracking law.

``TrajectoryController.update(t_s, phase, setpoint, meas)`` is called once per tick with the
phase and the set-point (target_m, stop_now) the closed-loop sequencer hands out and the MEASURED
signals; it returns (reference, commands):

* reference = [x_ref_m, v_ref_mps, a_ref_mps2, target_m, segment] (the contract's
  ``/aeromovel/trajectory/reference``): the profile (``control.profile``) planned from the
  MEASURED position and speed to the target when a propelling phase starts (departure, resume
  after a stop, a re-arm, a recovery creep) or the target changes (``plan_from_state``), with the
  set-point's speed limit when it gives one (the creep); re-planned as a comfort stop from the
  measured position and speed when stop_now rises (``immediate`` stop request, ``plan_stop``);
  segment 3 (hold) at the target when no leg is in progress;
* commands: the keys this controller owns in that phase (contract): in waiting and the propelling
  phases vp1, va1, va2, ppu_mode, blower_speed_radps, brake_pressure_pa (from the cascade,
  ``control.propulsion.CascadeController``); in the braking/stopped/done phases only ppu_mode and
  blower_speed_radps (the brake controller owns the rest); in safe_stop nothing (the plant holds
  its safe state).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

from aeromovel_twin.control.abs import measured_slip
from aeromovel_twin.control.ambient import AmbientEstimator, AmbientParams
from aeromovel_twin.control.brake import HOLD_PHASES
from aeromovel_twin.control.quantum import Quantum
from aeromovel_twin.control.profile import (CRUISE, DECELERATE, HOLD, ProfileLimits, coast_time_s, plan_approach,
                                            plan_from_state, plan_stop)
from aeromovel_twin.control.propulsion import CascadeController, CascadeParams
from aeromovel_twin.control.trip_sequencer import BRAKE_PHASES, PROPEL_PHASES

__all__ = ["TrajectoryController", "OWNED_ALWAYS", "OWNED_PROPELLING", "setpoint_problem"]

#: below this measured speed the wheel slip is not evaluated (the phonic wheels' resolution) [m/s]
SLIP_MIN_SPEED_MPS = 0.3
OWNED_PROPELLING = ("vp1", "va1", "va2", "ppu_mode", "blower_speed_radps", "brake_pressure_pa")
OWNED_ALWAYS = ("ppu_mode", "blower_speed_radps")


def setpoint_problem(setpoint, line):
    """None when ``setpoint`` = (target_m, stop_now[, speed_limit_mps]) is one the sequencer can
    send on ``line`` (a ``LineParams``): finite, the target a position between the stations
    (the line in service), stop_now 0 or 1, the speed limit >= 0 (0: the profile's own); else
    what is wrong with it (one line)."""
    try:
        vals = [float(q) for q in setpoint]
    except (TypeError, ValueError):
        return f"{setpoint!r}: accepted [target_m, stop_now 0|1, speed_limit_mps >= 0 (optional)]"
    if len(vals) not in (2, 3) or not all(math.isfinite(q) for q in vals):
        return f"{list(vals)!r}: accepted [target_m, stop_now 0|1, speed_limit_mps >= 0 (optional)], finite"
    lo, hi = sorted((line.gasometro_m, line.fazenda_m))
    if not lo <= vals[0] <= hi:
        return f"target {vals[0]:g} m outside the line (accepted {lo:g} .. {hi:g} m, the stations)"
    if vals[1] not in (0.0, 1.0):
        return f"stop_now {vals[1]:g}: accepted 0 or 1"
    if len(vals) == 3 and vals[2] < 0.0:
        return f"speed limit {vals[2]:g} m/s: accepted >= 0 (0 = the profile's own)"
    return None


#: a recovery creep's reference enters its approach only with the vehicle this close to the
#: approach's start [m] (``TrajectoryController._advance_clock``)
CREEP_APPROACH_LAG_M = 0.1


class TrajectoryController:
    """Profile + cascade. limits: ProfileLimits; cascade: CascadeParams; plant: AeromovelParams
    (what the controller's model knows of the line and the pneumatics)."""

    def __init__(self, limits: ProfileLimits | None = None, cascade: CascadeParams | None = None,
                 plant=None, governor_m=(0.5, 1.5), ambient: AmbientParams | None = None):
        self.limits = limits if limits is not None else ProfileLimits()
        self.governor_m = (float(governor_m[0]), float(governor_m[1]))
        self._tau = 0.0
        self._t_prev = None
        self._dir = 1.0
        self._xr = 0.0
        self.cascade = CascadeController(cascade, plant)
        # the ambient pressure, estimated while vented at rest (control.ambient)
        self.ambient = AmbientEstimator(ambient, self.cascade.patm)
        self._r_wheel = self.cascade.plant.vehicle.wheel_radius_m
        self.profile = None
        self._goal = None               # the target the profile was planned for
        self._speed_limited = False     # the leg was planned with the set-point's speed limit
        self._phase = None
        self._stop_now = False
        self._last_ppu = "pull"
        self._last_blower = None
        self._leg_t0 = None             # the leg's departure: its first measured motion [s]
        self._coast_next_s = -math.inf  # the next evaluation of the coast point [s]
        #: the planned time [s] of the last leg planned when ``profile.coast_trip_time_s`` is
        #: shorter than it (the leg cannot coast: the node warns once per leg), else None
        self.coast_target_short_s = None
        self.legs_planned = 0           # legs planned so far (``_plan``)
        #: the last tick's: the station approach begins within ``cascade.approach_preview_s`` (the
        #: cascade's outer loop does not catch up)
        self.approach_ahead = False
        self.speed_quantum = Quantum()     # the measured speed's quantum (res / W)
        self._rim = deque()            # (t, rim speed of the slower wheel) over the speed window

    def set_mass(self, m_kg):
        self.cascade.set_mass(m_kg)

    def _plan(self, x, v, target, speed_limit):
        """The leg from the measured state (x [m], v [m/s]) to target [m], within the profile
        limits and speed_limit [m/s] (0: none)."""
        lim = self.limits
        if speed_limit > 0.0 and speed_limit < lim.v_max_mps:
            lim = replace(lim, v_max_mps=speed_limit)
        self.profile = plan_from_state(0.0, x, v, target, lim)
        self.legs_planned += 1
        ct = self.limits.coast_trip_time_s
        self.coast_target_short_s = self.profile.duration_s if 0.0 < ct < self.profile.duration_s \
            else None
        self._goal = target
        self._tau = 0.0
        self._dir = 1.0 if target >= x else -1.0
        self._xr = x

    def wheel_slip(self, t, direction, v, wheel_speeds):
        """The measured slide of the slowest truck's wheels [-], signed along the direction of
        travel (+1 / -1): (v - u) / max(|v|, |u|, 1 m/s) with u the rim speed w r of the slower
        wheel averaged over the last ``cascade.slide_speed_window_s`` (the encoder's counting
        window: the measured speed v is the mean over that window, so the two are compared over
        the same interval and the window's lag, W/2 times the acceleration, drops out). > 0: the
        unpowered wheels turn slower than the vehicle moves (a slide at departure); the encoder's
        quantum res / W is zero-mean in it (the counts telescope), so the cascade's low-pass
        averages it out instead of rectifying it. 0 without wheel speeds, and below
        ``SLIP_MIN_SPEED_MPS`` or ``cascade.slide_min_quanta`` speed quanta: the quantum (res / W,
        0.16 m/s with the 3.2 cm encoder, 0.5 m/s with a 0.1 m one) is learned by
        ``control.quantum.Quantum``, and below a few quanta one pulse more or less
        in the window reads as a slide of 0.3-1."""
        q = self.speed_quantum.update(v)
        hist = self._rim
        if wheel_speeds is None:
            hist.clear()
            return 0.0
        s = 1.0 if direction >= 0.0 else -1.0
        hist.append((t, min(s * w for w in wheel_speeds) * self._r_wheel))
        w_s = self.cascade.p.slide_speed_window_s
        while len(hist) > 1 and hist[0][0] <= t - w_s + 1e-6:
            hist.popleft()
        if abs(v) < max(SLIP_MIN_SPEED_MPS, self.cascade.p.slide_min_quanta * q):
            return 0.0
        u = sum(q for _, q in hist) / len(hist)
        return measured_slip(s * v, u / self._r_wheel, self._r_wheel, 1.0)

    def _advance_clock(self, t, x):
        """Profile time: advances with t, slowed while the vehicle lags the reference by more
        than governor_m[0] and frozen at governor_m[0] + governor_m[1] (a reference governor: the
        pneumatic chambers need seconds to build the pressure, so a reference that ran away at
        departure would make the position loop overshoot). On a speed-limited leg (the recovery
        creep, often shorter than the 2 m the governor allows) the reference does not enter its
        approach (segment 2: the hand-over to the brake controller) before the vehicle is within
        CREEP_APPROACH_LAG_M of the approach's start: a slow Vp1 (5 s stroke, after the PPU's own
        inversion) may take seconds to move it at all, and a hand-over at rest short of the
        station stops it there."""
        dt = 0.0 if self._t_prev is None else max(0.0, t - self._t_prev)
        self._t_prev = t
        if self.profile is None:
            return
        lag = self._dir * (self._xr - x)        # the reference of the previous tick
        e0, e1 = self.governor_m
        rate = 1.0 if lag <= e0 else max(0.0, 1.0 - (lag - e0) / e1)
        self._tau += rate * dt
        t_approach = self.profile.segment_start_s(DECELERATE) if self._speed_limited else None
        if t_approach is not None and self._tau >= t_approach \
                and self._dir * (self.profile.sample(t_approach)[0] - x) > CREEP_APPROACH_LAG_M:
            self._tau = t_approach - 1e-6

    def _coast_point(self, t, x, v):
        """During the cruise of a leg (``profile.coast_trip_time_s`` > 0, no speed limit): True
        once the leg's time from its departure (its first measured motion) plus a coast from the
        measured state (x [m], v [m/s]) to the braking curve and the stop is within
        ``coast_trip_time_s`` (``profile.coast_time_s`` on the cascade's design model: eq. (1)'s
        resistances and grade at the mass estimate and the vented pipes' head losses, over the
        effective mass); evaluated every 0.5 s."""
        lim = self.limits
        if lim.coast_trip_time_s <= 0.0 or self.profile is None or self._leg_t0 is None \
                or self._speed_limited or t < self._coast_next_s \
                or self.profile.sample(self._tau)[3] != CRUISE:
            return False
        self._coast_next_s = t + 0.5
        c = self.cascade
        pl = c.plant
        m_eff = c.mass_kg + c.m_wheels_kg
        sgn = 1.0 if self._goal >= x else -1.0
        # both chambers vented while coasting: the air the pistons sweep flows through the pipe
        # between them and their atmospheric valves, the head losses (11)/(13) over the whole
        # length between Va1 and Va2 (behind: below p_atm, ahead: above) hold the pistons back
        k_pipe = pl.vehicle.piston_area_m2 * c.patm * c.head_loss_k * abs(pl.line.va2_m - pl.line.va1_m)

        def decel(xq, u):       # eq. (1) at a = 0 and the pipes: along the travel, over m_eff
            return (sgn * c.force_for(0.0, sgn * u, xq, sgn * u, xq) + k_pipe * u * u) / m_eff

        return t - self._leg_t0 + coast_time_s(x, v, self._goal, decel, lim) <= lim.coast_trip_time_s

    def _coasting(self):
        """The approach plan is still in its coast (its first piece, of zero jerk)."""
        pr = self.profile
        return bool(pr.pieces) and pr.pieces[0][1] == 0.0 and self._tau < pr.pieces[0][0]

    def update(self, t_s, phase, setpoint, meas):
        """setpoint: (target_m, stop_now[, speed_limit_mps]) (``setpoint_problem`` is None for
        it); meas: dict with position_m, speed_mps, p1al_pa, p2al_pa and optionally
        ppu_distribution_pa, wheel_speeds_radps (the measured wheel speeds per truck, for the
        cascade's slide limiter) and vp1_position (Vp1's position feedback, for its stroke). Returns (reference list of 5 floats, commands dict)."""
        t = float(t_s)
        target, stop_now = float(setpoint[0]), bool(setpoint[1])
        speed_limit = float(setpoint[2]) if len(setpoint) > 2 else 0.0
        x = float(meas["position_m"])
        v = float(meas["speed_mps"])
        entering = phase != self._phase
        if phase in PROPEL_PHASES:
            replan = (entering and self._phase not in PROPEL_PHASES) or self.profile is None \
                or abs(self._goal - target) > 1e-6 and not self._stop_now
            if replan and not stop_now:
                self._plan(x, v, target, speed_limit)
                self._leg_t0 = None
                self._speed_limited = 0.0 < speed_limit < self.limits.v_max_mps
            if stop_now and not self._stop_now and self.profile is not None:
                # the comfort stop from the measured state (the reference's acceleration: the
                # measured one is not a controller input)
                ar = self.profile.sample(self._tau)[2]
                self.profile = plan_stop(0.0, x, v, ar, self.limits)
                self._goal = self.profile.target_m
                self._tau = 0.0
                self._dir = 1.0 if v >= 0.0 else -1.0
                self._xr = x
        if phase in PROPEL_PHASES and self._leg_t0 is None and v != 0.0:
            self._leg_t0 = t            # the leg's departure: its first measured motion
        if phase in PROPEL_PHASES and not stop_now and self._coast_point(t, x, v):
            # the leg's time allows a coast from here: the approach from the measured state, its
            # coast first (segment 2: the sequencer hands over to the brake controller)
            self.profile = plan_approach(0.0, x, v, self._goal, self.limits)
            self._tau = 0.0
            self._xr = x
        if phase in BRAKE_PHASES and self.limits.approach_from_state and self.profile is not None \
                and not stop_now and (entering or self._coasting()):
            # the hand-over: the approach from the measured state, re-planned while it coasts
            self.profile = plan_approach(0.0, x, v, self._goal, self.limits)
            self._tau = 0.0
            self._xr = x
        self._stop_now = stop_now
        self._phase = phase
        self._advance_clock(t, x)
        if self.profile is not None:
            xr, vr, ar, seg = self.profile.sample(self._tau)
            self._xr = xr
            tgt = self.profile.target_m
        else:
            xr, vr, ar, seg, tgt = x, 0.0, 0.0, HOLD, target
        ref = [xr, vr, ar, tgt, float(seg)]
        # vented: in the hold phases the brake controller holds both atmospheric valves open; in
        # waiting this controller's own idle commands of the last tick
        if phase in HOLD_PHASES:
            vented = (True, True)
        elif phase == "waiting":
            last = self.cascade.last or self.cascade._idle(phase, 0.0)
            vented = (last.get("va1") == 1.0, last.get("va2") == 1.0)
        else:
            vented = (False, False)
        self.cascade.patm = self.ambient.update(t, vented, v, (meas["p1al_pa"], meas["p2al_pa"]))
        direction = 1.0 if phase.startswith("gf") else -1.0 if phase.startswith("fg") else \
            (1.0 if v >= 0.0 else -1.0)
        self.cascade.set_slip(self.wheel_slip(t, direction, v, meas.get("wheel_speeds_radps")))
        self.cascade.set_vp1_position(meas.get("vp1_position", math.nan))
        ahead = None
        if self.profile is not None and self.cascade.p.mode == 2:
            ahead = self.profile.sample(self._tau + self.cascade.p.coord_preview_s)[:3]
        T_h = self.cascade.p.approach_preview_s
        self.approach_ahead = approach_ahead = T_h > 0.0 and self.profile is not None \
            and seg == CRUISE and self.profile.sample(self._tau + T_h)[3] == DECELERATE
        cmd = self.cascade.step(t, phase, (xr, vr, ar), x, v, meas["p1al_pa"], meas["p2al_pa"],
                                meas.get("ppu_distribution_pa"), ahead, approach_ahead)
        if phase in PROPEL_PHASES:
            self._last_ppu = cmd["ppu_mode"]
            self._last_blower = cmd["blower_speed_radps"]
            return ref, {k: cmd[k] for k in OWNED_PROPELLING}
        if phase == "waiting":
            return ref, {k: cmd[k] for k in OWNED_PROPELLING}
        if phase == "safe_stop":
            return ref, {}
        # braking / stopped / done: the PPU as it was at the end of the propulsion (push); the
        # brake controller owns the valves and the brake. The blower: while braking at the speed
        # of the propulsion's end (spinning it up there would push through Vp1 while it closes),
        # at rest back at the departure speed (the dwell is its spin-up: anticipation of the
        # next departure)
        if self.cascade.p.mode == 1:
            omega = cmd["blower_speed_radps"]
        elif phase in BRAKE_PHASES and self._last_blower is not None:
            omega = self._last_blower
        else:
            omega = self.cascade.p.blower_speed_radps
        return ref, {"ppu_mode": self._last_ppu, "blower_speed_radps": omega}
