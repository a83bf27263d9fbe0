"""Closed-loop station stop: air brake + disc brakes, PID on distance-to-go and speed, gain scheduling
on an online mass estimate, ABS per truck (paper sec. 2: Freitag & Detoni; Sarmanho et al.).

What brakes this vehicle (docs/control.md, "Brake control"): with mu = 0.025 the disc brakes can
give at most mu g = 0.245 m/s^2 (the adhesion (2)-(4) saturates at mu W per wheel), so the stop is an
**air brake** on the piston, F_air = A_al (p_front - p_rear) against the travel, with Vp1 CLOSED
(the PPU, in push during braking, could only pressurise the chamber behind = propel) and the two
atmospheric valves modulated:

* the chamber BEHIND the piston, sealed, expands as the vehicle moves on (eqs. (12)/(14): dp/dt =
  -p k A |v| / V): a vacuum. Opening its valve Va lets air in and lowers it (less braking);
* the chamber AHEAD, sealed, is compressed: an air cushion. Opening its valve vents it.

The inner loop inverts these chamber equations and the valve law (19) for the opening that makes
each chamber pressure follow its target with a first-order time constant ``air_time_constant_s``:
the rear chamber gets the whole pressure difference demanded (p_r* = p_atm - dp*), the front one
what the rear has not reached yet (p_f* = max(p_atm, p_r + dp*)). The disc brakes, fast and exactly
known through (6), close the force gap between the demand and the MEASURED air force at every tick,
within ``disc_capacity_fraction`` of the adhesion limit mu m g of the estimated mass, behind the ABS.

Outer loop, along the direction of travel s (+1 GF, -1 FG), on the reference (x_ref, v_ref, a_ref):

    d*  = -s a_ref - kx e_x - kv e_v - ki int(e_x),  e_x = s (x_ref - x), e_v = s v_ref - s v
    B*  = (m_hat + n J / r^2) d* - F_seal(v) - F_drag(v) - m_hat g s sin(phi_z) - m_hat mu v^2 kappa

(gains in acceleration units: the force gains scale with the mass estimate m_hat, the gain
scheduling of Sarmanho et al.; with the estimator off m_hat is the loaded mass). Anti-windup: the
integrator stops when the actuators saturate in the direction it would push (conditional
integration) and is clamped to +-``integral_limit_mps2``. x and v are the measured position and the
wheel-speed odometry (phonic wheels, rolling) blended with the 3.2 cm encoder (complementary filter);
with the ABS active the encoder speed alone.

The stand-in reference (``StopReference``, until the trajectory helper's profile publishes
/aeromovel/trajectory/reference) is a jerk-limited deceleration from the entry state to the
target: d ramps at ``jerk_mps3`` to ``decel_mps2``, holds, ramps back to 0 as v reaches 0 at target.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

from twin_spec import Section, param, require_order

from aeromovel_twin.control.line_model import LineShape
from aeromovel_twin.model.params import LeakageParams, LineParams

from .abs import AbsController, AbsParams
from .ambient import AmbientEstimator, AmbientParams
from .leakage import PistonLeakEstimator
from .valve_stroke import ValveStrokeEstimator
from .wheel_radius import WheelRadiusEstimator, WheelRadiusParams
from .quantum import Quantum
from .mass_estimator import MassEstimator, MassEstimatorParams, NominalVehicle

__all__ = ["BrakeControlParams", "StopReference", "BrakeMeasurements", "BrakeCommands",
           "BrakeControl", "StationStopController", "BRAKING_PHASES", "HOLD_PHASES",
           "stop_distance", "stop_plan", "stop_at", "atmospheric_valve_opening"]

BRAKING_PHASES = ("gf_braking", "fg_braking", "safe_stop")
HOLD_PHASES = ("stopped_fazenda", "stopped_gasometro", "stopped_line", "missed_stop", "done")


def stop_distance(u0, a, j):
    """Distance of the jerk-limited stop from u0 [m/s] with deceleration a [m/s^2] and jerk j
    [m/s^3] [m]: the jerk ramp down to a, the hold at a, the ramp back to 0."""
    a = min(a, math.sqrt(u0 * j))
    t1 = a / j
    t2 = max((u0 - a * a / j) / a, 0.0)
    s1 = u0 * t1 - j * t1 ** 3 / 6.0
    u1 = u0 - a * t1 / 2.0
    s2 = u1 * t2 - a * t2 * t2 / 2.0
    u2 = u1 - a * t2
    s3 = u2 * t1 - a * t1 * t1 / 2.0 + j * t1 ** 3 / 6.0
    return s1 + s2 + s3


def stop_plan(u0, D, decel, jerk, decel_max, decel_min):
    """The stop from speed u0 [m/s] to rest after D [m]: (u0, a, t1, t2, cruise): the deceleration
    [m/s^2] in [decel_min, decel_max] that ends at D, the jerk ramps' and the hold's durations [s]
    and the coasting time before them [s]."""
    u0 = max(u0, 0.0)
    j = jerk
    D = max(D, 0.0)
    a = decel
    if u0 <= 0.0:
        return u0, a, 0.0, 0.0, 0.0
    cruise = 0.0
    a_lo = min(decel_min, a)
    if stop_distance(u0, a_lo, j) <= D:      # far: coast first, then brake
        a = a_lo
        cruise = (D - stop_distance(u0, a, j)) / u0
    else:       # the deceleration in [a_lo, a_max] that ends at the target (a brake cannot propel)
        lo, hi = a_lo, max(a, decel_max)
        if stop_distance(u0, hi, j) >= D:
            a = hi
        else:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if stop_distance(u0, mid, j) > D:
                    lo = mid
                else:
                    hi = mid
            a = 0.5 * (lo + hi)
    a = min(a, math.sqrt(u0 * j))     # triangular profile if u0 is small
    return u0, a, a / j, max((u0 - a * a / j) / a, 0.0), cruise


def stop_at(u0, a, j, t1, t2, cruise, tau):
    """(distance [m], speed [m/s], deceleration [m/s^2]) along the travel at time tau [s] of the
    stop planned by ``stop_plan``."""
    if u0 <= 0.0:
        return 0.0, 0.0, 0.0
    t = max(tau, 0.0)
    if t <= cruise:
        return u0 * t, u0, 0.0
    s = u0 * cruise
    t -= cruise
    if t <= t1:
        return s + u0 * t - j * t ** 3 / 6.0, u0 - j * t * t / 2.0, j * t
    s += u0 * t1 - j * t1 ** 3 / 6.0
    u1 = u0 - a * t1 / 2.0
    t -= t1
    if t <= t2:
        return s + u1 * t - a * t * t / 2.0, u1 - a * t, a
    s += u1 * t2 - a * t2 * t2 / 2.0
    u2 = u1 - a * t2
    t -= t2
    if t <= t1:
        return (s + u2 * t - a * t * t / 2.0 + j * t ** 3 / 6.0,
                max(u2 - a * t + j * t * t / 2.0, 0.0), a - j * t)
    s += u2 * t1 - a * t1 * t1 / 2.0 + j * t1 ** 3 / 6.0
    return s, 0.0, 0.0


def atmospheric_valve_opening(m_in_kgps, dp_in_pa, k_qm):
    """Valve law (19) inverted: the opening [0..1] of an atmospheric valve of gain k_qm that passes
    the inflow m_in [kg/s] (< 0: outflow) under dp_in = p_atm - p [Pa] (|dp| floored at 300 Pa)."""
    root = math.copysign(math.sqrt(max(abs(dp_in_pa), 300.0)), dp_in_pa if dp_in_pa != 0.0 else 1.0)
    u = m_in_kgps / (k_qm * root)
    if not math.isfinite(u):
        return 1.0
    return min(max(u, 0.0), 1.0)


@dataclass(frozen=True)
class BrakeControlParams(Section):
    """Station-stop controller (gains tunable on a running node)."""

    _name = "brake_control"
    kx_1ps2: float = param(0.8, 0.0, 100.0, lo_open=False, unit="1/s^2", tunable=True,
                           description="position-error gain (deceleration per m) [1/s^2]")
    kv_1ps: float = param(1.8, 0.0, 100.0, lo_open=False, unit="1/s", tunable=True,
                          description="speed-error gain (deceleration per m/s) [1/s]")
    ki_1ps3: float = param(0.2, 0.0, 100.0, lo_open=False, unit="1/s^3", tunable=True,
                           description="integral gain on the position error [1/s^3]")
    integral_limit_mps2: float = param(0.3, 0.0, 10.0, lo_open=False, unit="m/s^2", tunable=True,
                                       description="clamp of the integral term [m/s^2]")
    air_time_constant_s: float = param(0.2, 0.0, 10.0, unit="s", tunable=True,
                                       description="chamber-pressure time constant of the inner loop [s]")
    max_pressure_difference_pa: float = param(3.0e4, 0.0, 1e5, unit="Pa", tunable=True,
                                              description="largest air-brake pressure difference demanded [Pa]")
    disc_capacity_fraction: float = param(0.8, 0.0, 1.0, unit="", tunable=True,
                                          description="disc force limit as a share of mu m_hat g [-]")
    disc_share: float = param(0.5, 0.0, 1.0, lo_open=False, unit="", tunable=True,
                              description="share of the disc limit left to the discs; the air brake takes the rest [-]")
    hold_pressure_pa: float = param(9.4e6, 0.0, 1e9, lo_open=False, unit="Pa", tunable=True,
                                    description="brake pressure once stopped [Pa]")
    stop_speed_mps: float = param(0.02, 0.0, 5.0, unit="m/s", tunable=True,
                                  description="|v| below which the stop is held [m/s]")
    position_blend_1ps: float = param(1.0, 0.0, 100.0, lo_open=False, unit="1/s", tunable=True,
                                      description="encoder correction rate of the odometry position [1/s]")
    position_bias_1ps2: float = param(0.25, 0.0, 100.0, lo_open=False, unit="1/s^2", tunable=True,
                                      description="integral gain of the encoder correction: the odometry's speed bias (braking creep) is estimated (position_blend_1ps^2 / 4: critically damped; 0 = off) [1/s^2]")
    decel_mps2: float = param(0.7, 0.0, 5.0, unit="m/s^2", tunable=True,
                              description="stand-in reference: deceleration [m/s^2]")
    jerk_mps3: float = param(0.6, 0.0, 50.0, unit="m/s^3", tunable=True,
                             description="stand-in reference: jerk [m/s^3]")
    decel_max_mps2: float = param(1.0, 0.0, 5.0, unit="m/s^2", tunable=True,
                                  description="stand-in reference: largest deceleration when the target is close [m/s^2]")
    comfort_decel_mps2: float = param(0.95, 0.0, 10.0, unit="m/s^2", tunable=True,
                                      description="largest deceleration the PID may demand [m/s^2]")
    jerk_limit_mps3: float = param(0.8, 0.0, 100.0, unit="m/s^3", tunable=True,
                                   description="rate limit of the braking-force demand and of the air-brake target, per m_hat [m/s^3]")
    vp1_close_rate_1ps: float = param(1.0, 0.0, 1000.0, unit="1/s", tunable=True,
                                      description="rate at which Vp1 closes at the braking entry [1/s]")
    end_time_constant_s: float = param(0.3, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                                       description="below end_speed_mps the deceleration is at most v / this (0 = off) [s]")
    end_speed_mps: float = param(0.5, 0.0, 10.0, lo_open=False, unit="m/s", tunable=True,
                                 description="speed below which the end fade applies [m/s]")
    observer_speed_mps: float = param(3.0, 0.0, 50.0, lo_open=False, unit="m/s", tunable=True,
                                      description="speed above which the wheel-speed reading is trusted fully (0 = always) [m/s]")
    va_stroke_time_s: float = param(1.0, 0.05, 30.0, unit="s", tunable=True,
                                    description="the atmospheric valves' full-stroke time the controller assumes until it has measured one from their positioners' feedback (control.valve_stroke), and the stroke preview_s is designed for [s]")
    preview_per_stroke: float = param(0.25, 0.0, 10.0, lo_open=False, unit="s/s", tunable=True,
                                      description="the air brake's preview grows by this per second of the measured valve stroke beyond va_stroke_time_s, at preview_mass_ref_kg (0 = preview_s fixed) [s/s]")
    preview_mass_ref_kg: float = param(5620.0, 0.0, 1e6, lo_open=False, unit="kg", tunable=True,
                                       description="the mass preview_per_stroke is designed for: the extension scales with sqrt(mass estimate / this) (the deeper vacuum behind a heavier vehicle needs a wider opening, reached later; 0 = no scaling) [kg]")
    preview_s: float = param(0.35, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                             description="the air brake follows the reference deceleration this far ahead [s]")
    reference_timeout_s: float = param(0.5, 0.0, 100.0, unit="s",
                                       description="an external reference older than this is replaced by the stand-in [s]")
    leak_filter_s: float = param(0.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                 description="the pistons' leak estimated from the sealed chamber behind while braking (control.leakage) and its outflow from the chamber ahead added to its inverted chamber equation; time constant of the estimate's low-pass (0 = off: no leak term) [s]")
    leak_settle_s: float = param(1.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                 description="the chamber behind counts as sealed this long after its atmospheric valve and Vp1 were commanded shut (their stroke) [s]")
    leak_factor_max: float = param(10.0, 1.0, 1000.0, unit="", tunable=True,
                                   description="largest estimated pistons' leak over the design model's [-]")
    front_vacuum_band_pa: float = param(500.0, 0.0, 1e5, lo_open=False, unit="Pa", tunable=True,
                                        description="while the braking demand exceeds what the air and the discs give, the valve ahead opens at least (p_atm - p_front) / this (fully at this deficit below ambient): a chamber ahead below ambient pulls the vehicle on (the pistons' leak drains the small cushion near a pipe end into the vacuum behind), and air let in there only brakes (0 = off) [Pa]")
    plan_from_entry: int = param(0, 0, 1, lo_open=False, integer=True, tunable=True,
                                 description="1: the stop is planned from the MEASURED position and speed at the braking entry to the leg's target (the stand-in reference, StopReference), not flown on the trajectory's reference (a vehicle that enters the braking off that reference does not chase it) [-]")

    def _check(self):
        require_order("brake_control.decel_max_mps2", self.decel_max_mps2, ">=",
                      "brake_control.decel_mps2", self.decel_mps2, "m/s^2")


class StopReference:
    """Jerk-limited stop from speed u0 > 0 to rest after distance D (along the travel).

    Decel ramps with jerk j to a, holds, ramps down to 0 as the speed reaches 0; a is the
    deceleration in [decel_min, decel_max] that ends exactly at D (the brake cannot propel, so
    there is no cruise unless even decel_min stops short: then it coasts first at u0).
    ``at(tau)`` -> (s, u, d): distance, speed and deceleration along the travel at time tau.
    """

    def __init__(self, u0: float, distance_m: float, decel: float = 0.7, jerk: float = 0.7,
                 decel_max: float = 1.0, decel_min: float = 0.15):
        self.j = float(jerk)
        self.u0, self.a, self.t1, self.t2, self.cruise_s = stop_plan(
            float(u0), float(distance_m), float(decel), self.j, float(decel_max), float(decel_min))
        self.total = self.cruise_s + 2.0 * self.t1 + self.t2 if self.u0 > 0.0 else 0.0

    @staticmethod
    def stopping_distance(u0: float, a: float, j: float) -> float:
        """Distance of the jerk-limited stop from u0 with decel a and jerk j [m]."""
        return stop_distance(u0, a, j)

    def at(self, tau: float):
        return stop_at(self.u0, self.a, self.j, self.t1, self.t2, self.cruise_s, float(tau))


@dataclass
class BrakeMeasurements:
    """What the brake controller may read (measured signals, the reference, the phase, commands).

    reference: (x_ref_m, v_ref_mps, a_ref_mps2, target_m, segment) of /aeromovel/trajectory/reference
    (line signs) or None; reference_age_s: its age [s]; brake_command_pa: the brake pressure
    commanded on the topic (whoever commands it), for the mass estimate; va_commands /
    va_positions: Va1's and Va2's commanded openings (whoever commands them) and their
    positioners' position feedback [0..1], for the stroke estimate (``control.valve_stroke``).
    """

    t_s: float = 0.0
    phase: str = "waiting"
    position_m: float = math.nan
    speed_mps: float = math.nan
    acceleration_mps2: float = math.nan
    p1al_pa: float = math.nan
    p2al_pa: float = math.nan
    wheel_speeds_radps: Sequence[float] | None = None
    reference: Sequence[float] | None = None
    reference_age_s: float = 0.0
    brake_command_pa: float = 0.0
    vp1_command: float = 0.0
    va_commands: Sequence[float] | None = None
    va_positions: Sequence[float] | None = None


@dataclass(slots=True)
class BrakeCommands:
    """Commands (keys of plant.Inputs) and what the controller reports.

    owned: the controller commands vp1/va1/va2/brake_pressure_pa in this phase (publish them);
    mass_estimate_kg; abs_active; slips (per truck, measured)."""

    vp1: float = 0.0
    va1: float = 1.0
    va2: float = 1.0
    brake_pressure_pa: float = 0.0
    owned: bool = False
    mass_estimate_kg: float = math.nan
    abs_active: bool = False
    slips: tuple = (0.0, 0.0)

    def as_inputs(self) -> dict:
        """The plant-input keys this controller commands."""
        return {"vp1": self.vp1, "va1": self.va1, "va2": self.va2,
                "brake_pressure_pa": self.brake_pressure_pa}


class BrakeControl(Protocol):
    """A brake controller: ``step(dt, measurements) -> commands`` once per tick."""

    def reset(self) -> None:
        """Forget the current stop (the next braking phase starts a new one)."""

    def step(self, dt: float, m: BrakeMeasurements) -> BrakeCommands:
        """Commands for this tick [SI units]."""


def _finite(v, default=0.0):
    if type(v) is float:                   # the usual case: no conversion
        return v if v - v == 0.0 else default
    try:
        f = float(v)
    except (TypeError, ValueError):
        return default
    return f if math.isfinite(f) else default


class StationStopController:
    """The brake controller: station stop (PID + air/disc allocation), mass estimate, ABS."""

    def __init__(self, params: BrakeControlParams | None = None, abs_params: AbsParams | None = None,
                 estimator_params: MassEstimatorParams | None = None,
                 vehicle: NominalVehicle | None = None, line: LineParams | None = None,
                 tick_s: float = 0.05, ambient: AmbientParams | None = None,
                 wheel_radius: WheelRadiusParams | None = None):
        self.p = params if params is not None else BrakeControlParams()
        self.veh = vehicle if vehicle is not None else NominalVehicle.from_plant()
        self.line = line if line is not None else LineParams()
        self.shape = LineShape(self.line)
        self.estimator = MassEstimator(estimator_params, self.veh, self.line, tick_s)
        self.abs = AbsController(abs_params, 2, self.veh.max_brake_pressure_pa, self.veh.wheel_radius_m)
        # the ambient pressure, estimated while vented at rest (control.ambient)
        self.ambient = AmbientEstimator(ambient, self.veh.atmospheric_pressure_pa)
        # the wheel radius, estimated against the encoder while rolling (control.wheel_radius)
        self.speed_quantum = Quantum()     # the measured speed's quantum (res / W)
        self._ws_prev = None               # the last tick's wheel speeds [rad/s]
        self.radius = WheelRadiusEstimator(wheel_radius, self.veh.wheel_radius_m)
        # the atmospheric valves' stroke, from their positioners' feedback (control.valve_stroke)
        self.stroke = ValveStrokeEstimator(self.p.va_stroke_time_s)
        self._phase = None
        self._last = BrakeCommands()
        self.reset()

    # -- tuning -----------------------------------------------------------------------------
    def set_params(self, params: BrakeControlParams | None = None, abs_params: AbsParams | None = None,
                   estimator_params: MassEstimatorParams | None = None) -> None:
        if params is not None:
            self.p = params
            self.stroke.set_design(params.va_stroke_time_s)
        if abs_params is not None:
            self.abs.set_params(abs_params)
        if estimator_params is not None:
            self.estimator.set_params(estimator_params)

    def reset(self) -> None:
        self.active = False
        self.direction = 1.0
        self.target_m = math.nan
        self.standin = None
        self._t_entry = 0.0
        self._x0 = 0.0
        self.integral = 0.0
        self.x_est = math.nan
        self._v_bias = 0.0            # the odometry's speed bias seen by the encoder [m/s]
        self.held = False
        self.vp1 = 0.0
        self._a_ref_prev = None
        self._u_hat = None
        self._f_disc_last = 0.0
        self.abs.reset()
        self.leak = PistonLeakEstimator(LeakageParams(), self.veh.gas_rt, self.veh.heat_capacity_ratio,
                                        self.p.leak_filter_s, self.p.leak_settle_s, self.p.leak_factor_max)

    @property
    def mass_kg(self) -> float:
        return self.estimator.mass_kg

    # -- helpers ----------------------------------------------------------------------------
    def _volumes(self, x):
        """Chamber volumes behind / ahead of the piston [m^3] (chamber 1 = Gasometro side)."""
        ln, A = self.line, self.veh.pipe_area_m2
        v1 = A * max(x - ln.pipe_end_gasometro_m, 1.0)
        v2 = A * max(ln.pipe_end_fazenda_m - x, 1.0)
        if x > ln.maintenance_m:
            v1 += ln.maintenance_volume_m3
        else:
            v2 += ln.maintenance_volume_m3
        return v1, v2

    def _enter(self, m: BrakeMeasurements, x, v):
        self.reset()
        self.active = True
        ph = m.phase
        ref = m.reference if (m.reference is not None and m.reference_age_s <= self.p.reference_timeout_s) else None
        if ref is not None and len(ref) >= 4 and math.isfinite(_finite(ref[3], math.nan)):
            self.target_m = float(ref[3])
        elif ph == "gf_braking":
            self.target_m = self.line.fazenda_m
        elif ph == "fg_braking":
            self.target_m = self.line.gasometro_m
        else:                        # safe_stop without a reference: stop where the stand-in can
            self.target_m = math.nan
        if ph == "gf_braking":
            self.direction = 1.0
        elif ph == "fg_braking":
            self.direction = -1.0
        elif math.isfinite(self.target_m) and self.target_m != x:
            self.direction = 1.0 if self.target_m > x else -1.0
        else:
            self.direction = 1.0 if v >= 0.0 else -1.0
        s = self.direction
        u0 = max(s * v, 0.0)
        p = self.p
        if not math.isfinite(self.target_m):
            dist = StopReference.stopping_distance(max(u0, 1e-3), p.decel_mps2, p.jerk_mps3)
            self.target_m = x + s * dist
        self.standin = self._stop_plan(u0, s * (self.target_m - x))
        self._t_entry = m.t_s
        self._x0 = x
        self.x_est = x
        self.vp1 = min(max(_finite(m.vp1_command, 0.0), 0.0), 1.0)
        self._B = None            # rate-limited braking force [N] and air target [Pa]: set from the
        self._dp = None           # measured air force at the first braking tick

    def _stop_plan(self, u0, dist):
        """The stand-in stop from u0 [m/s] over dist [m]: with ``plan_from_entry`` a coast first
        (propulsion off, at u0) where the stop at decel_mps2 needs less than dist, else the
        deceleration in [0.15, decel_max_mps2] that ends at dist."""
        p = self.p
        lo = p.decel_mps2 if p.plan_from_entry else 0.15
        return StopReference(u0, dist, p.decel_mps2, p.jerk_mps3, p.decel_max_mps2, lo)

    def preview_s(self) -> float:
        """The air brake's preview [s]: ``preview_s`` at the design stroke, longer by
        ``preview_per_stroke`` per second of the measured stroke beyond it (the vacuum behind is
        vented through Va in its stroke time: it has to start earlier for the air force to be gone
        at the stop), shorter for faster valves, >= 0. The extension is scaled by
        sqrt(m_hat / ``preview_mass_ref_kg``): the vacuum behind grows with the braking force, so
        with the mass, and the opening that vents it in time with its square root (valve law
        (19)), which a rate-limited valve reaches that much later."""
        p = self.p
        k = math.sqrt(max(self.estimator.mass_kg, 0.0) / p.preview_mass_ref_kg) \
            if p.preview_mass_ref_kg > 0.0 else 1.0
        return max(p.preview_s + p.preview_per_stroke * k
                   * (self.stroke.stroke_s - p.va_stroke_time_s), 0.0)

    def _reference(self, m: BrakeMeasurements, dt: float, x=None, u=None):
        """(x_ref, v_ref, a_ref, a_ref at preview_s ahead) in line signs. x, u: the position [m]
        and the speed along the travel [m/s] the loop uses: with ``plan_from_entry``, while the
        stop plan still coasts it is re-planned from them every tick (the vehicle slows by its
        running resistance: the braking begins where its curve from the MEASURED state meets
        the station)."""
        ref = m.reference
        if ref is not None and m.reference_age_s <= self.p.reference_timeout_s and len(ref) >= 3 \
                and not self.p.plan_from_entry:
            r = [_finite(q, math.nan) for q in ref[:3]]
            if all(math.isfinite(q) for q in r):
                prev = self._a_ref_prev if self._a_ref_prev is not None else r[2]
                self._a_ref_prev = r[2]
                jerk = (r[2] - prev) / dt if dt > 0.0 else 0.0
                ahead = r[2] + self.preview_s() * jerk
                if r[1] == 0.0 or (r[2] != 0.0 and ahead * r[2] < 0.0):
                    ahead = 0.0 if r[1] == 0.0 else ahead
                # the end of a jerk-limited stop, seen preview_s ahead: the deceleration d has to
                # be back to 0 when the speed u is, so it is at most sqrt(2 j u) (j: jerk_mps3);
                # the reference's own ramp down shows only once it has begun, too late for an
                # air brake whose valves take their stroke time to vent
                s = self.direction
                u_r, d_r = s * r[1], -s * r[2]
                if d_r > 0.0 and u_r > 0.0 and self.p.jerk_mps3 > 0.0:
                    u_ahead = max(u_r - d_r * self.preview_s(), 0.0)
                    d_end = math.sqrt(2.0 * self.p.jerk_mps3 * u_ahead)
                    if d_end < -s * ahead:
                        ahead = -s * d_end
                return r[0], r[1], r[2], ahead
        s = self.direction
        tau = m.t_s - self._t_entry
        if self.p.plan_from_entry and x is not None and tau < self.standin.cruise_s \
                and math.isfinite(self.target_m):
            self.standin = self._stop_plan(max(u, 0.0), max(s * (self.target_m - x), 0.0))
            self._t_entry, self._x0, tau = m.t_s, x, 0.0
        dist, u, d = self.standin.at(tau)
        d_ahead = self.standin.at(tau + self.preview_s())[2]
        return self._x0 + s * dist, s * u, -s * d, -s * d_ahead

    # -- the tick ---------------------------------------------------------------------------
    def step(self, dt: float, m: BrakeMeasurements) -> BrakeCommands:
        p = self.p
        dt = _finite(dt, 0.0)
        if dt <= 0.0:
            dt = self.estimator.tick_s
        x_m = _finite(m.position_m, math.nan)
        v_m = _finite(m.speed_mps, math.nan)
        if not math.isfinite(x_m) or not math.isfinite(v_m):
            # no usable measurement: keep the last commands (never NaN)
            return self._last
        a_m = _finite(m.acceleration_mps2, 0.0)
        self.speed_quantum.update(v_m)
        p_amb = self.ambient.p_atm
        p1 = _finite(m.p1al_pa, p_amb)
        p2 = _finite(m.p2al_pa, p_amb)
        # vented: in the hold phases this controller holds both atmospheric valves open; in
        # waiting the trajectory controller holds Va1 open (its idle commands)
        held_open = m.phase in HOLD_PHASES
        self.stroke.update(m.t_s, m.va_commands, m.va_positions)
        self.ambient.update(m.t_s, (held_open or m.phase == "waiting", held_open), v_m, (p1, p2))
        ws = None
        if m.wheel_speeds_radps is not None:
            try:
                ws = list(map(float, m.wheel_speeds_radps))
            except (TypeError, ValueError):
                ws = None
            if ws is not None and (len(ws) != 2 or not (math.isfinite(ws[0]) and math.isfinite(ws[1]))):
                ws = None
        # ---- the mass estimate runs the whole trip
        a_rim = a_m
        if self.abs.active:
            rolling = False
        elif ws is None:
            rolling = True
        else:
            # one quantum of the measured speed more or less is no slide (a coarse encoder: with a
            # tolerance below it the check fails at every other sample, and the samples left are
            # those whose speed happens to read close to the wheels': a biased selection)
            tol = max(0.05 * abs(v_m), 0.3, 1.5 * self.speed_quantum.q)
            r = self.radius.radius_m
            rolling = abs(v_m - ws[0] * r) <= tol and abs(v_m - ws[1] * r) <= tol
            if self._ws_prev is not None:
                # the rim's acceleration: the wheel-radius estimate's cruise check, free of the
                # encoder's acceleration quantum (res / W^2, 2.5 m/s^2 with 0.1 m pulses), whose
                # zero readings select the ticks by their own pulse count
                a_rim = 0.5 * (ws[0] + ws[1] - self._ws_prev[0] - self._ws_prev[1]) * r / dt
        self._ws_prev = ws
        r_hat = self.radius.update(dt, x_m, ws, rolling and not self.abs.active, v_m, a_rim)
        self.abs.r = r_hat
        self.estimator.update(dt, x_m, v_m, a_m, p1, p2, _finite(m.brake_command_pa, 0.0), ws,
                              wheels_rolling=rolling)
        m_hat = self.estimator.mass_kg
        ph = m.phase
        if ph in BRAKING_PHASES:
            if not self.active or ph != self._phase:
                self._enter(m, x_m, v_m)
            cmd = self._brake(dt, m, x_m, v_m, a_m, p1, p2, ws, m_hat)
        elif ph in HOLD_PHASES:
            self.active = False
            cmd = BrakeCommands(vp1=0.0, va1=1.0, va2=1.0, brake_pressure_pa=p.hold_pressure_pa, owned=True)
        else:
            self.active = False
            cmd = BrakeCommands(owned=False, brake_pressure_pa=0.0)
        self._phase = ph
        cmd.mass_estimate_kg = m_hat
        self._last = cmd
        return cmd

    def _brake(self, dt, m, x_m, v_m, a_m, p1, p2, ws, m_hat) -> BrakeCommands:
        p, veh = self.p, self.veh
        s = self.direction
        r = self.radius.radius_m
        patm = self.ambient.p_atm
        # ---- speed and position: wheel odometry while the wheels roll, blended with the encoder
        # (the discs stay below the adhesion limit, so without an ABS event the wheels roll with a
        # creep of ~1e-4: their rim speed is the vehicle speed, without the encoder's lag and quantum)
        released = any(getattr(t, "released", False) for t in self.abs.trucks)
        v_meas = 0.5 * (ws[0] + ws[1]) * r if (ws is not None and not released) else v_m
        # below ~1 m/s the tone wheel shows an edge only every few ticks and its reading lags (up to
        # 1.5 tooth periods): an observer predicts the speed from the forces (the measured air force,
        # the disc force of (6) commanded last tick, seal + drag) and trusts the reading with a gain
        # growing with the speed (1 above ``observer_speed_mps``)
        u_meas = s * v_meas
        if self._u_hat is None:
            self._u_hat = u_meas
        else:
            m_eff0 = m_hat + veh.wheel_mass_kg
            p_front0, p_rear0 = (p2, p1) if s > 0 else (p1, p2)
            f_brk = (veh.piston_area_m2 * (p_front0 - p_rear0) + self._f_disc_last
                     + s * veh.resistance_n(s * max(self._u_hat, 0.0)))
            d_pred = f_brk / m_eff0
            self._u_hat = max(self._u_hat - d_pred * dt, 0.0) if self._u_hat > 0.0 else self._u_hat
            gain = min(max(abs(u_meas) / p.observer_speed_mps, 0.05), 1.0) if p.observer_speed_mps > 0 else 1.0
            # the reading is the mean over the last tick: it lags by dt / 2
            self._u_hat += gain * (u_meas - 0.5 * d_pred * dt - self._u_hat)
        v = s * self._u_hat
        if not math.isfinite(self.x_est) or m.t_s <= self._t_entry:
            self.x_est = x_m                        # entry tick: the reference starts here
        else:
            # odometry, corrected by the speed bias the encoder shows (the wheels' braking creep:
            # a few % near the adhesion limit on a low mu, where the blend alone would leave the
            # estimate creep * v / position_blend_1ps behind: 0.15 m on mu 0.015)
            x_pred = self.x_est + (v + self._v_bias) * dt
            e = x_m - x_pred
            self.x_est = x_pred + min(p.position_blend_1ps * dt, 1.0) * e   # encoder
            self._v_bias += p.position_bias_1ps2 * e * dt
        x = self.x_est
        u = s * v                                   # speed along the travel
        # ---- reference and the PID on distance-to-go / speed (gains scheduled on m_hat)
        x_ref, v_ref, a_ref, a_ahead = self._reference(m, dt, x, u)
        e_x = s * (x_ref - x)
        e_v = s * v_ref - u
        d_ref = -s * a_ref
        d_pid = d_ref - p.kx_1ps2 * e_x - p.kv_1ps * e_v - self.integral
        d = min(d_pid, p.comfort_decel_mps2)       # passenger comfort: never more than this
        if p.end_time_constant_s > 0.0 and u < p.end_speed_mps:
            # last centimetres: the deceleration fades with the speed (d <= u / tau_end), so that it
            # is ~0 when the vehicle comes to rest (no step in a at the stop: jerk)
            d = min(d, max(u, 0.0) / p.end_time_constant_s)
        clamped = d < d_pid
        m_eff = m_hat + veh.wheel_mass_kg
        f_res = s * veh.resistance_n(v)             # seal + drag against the travel [N]
        f_grav = m_hat * veh.gravity_mps2 * s * self.shape.sin_phi(x)
        f_curve = m_hat * veh.friction_coefficient * v * v * self.shape.kappa(x)
        B_raw = m_eff * d - f_res - f_grav - f_curve    # braking force demanded against the travel [N]
        # ---- allocation: air brake (slow, strong) + discs (fast, <= adhesion)
        w_abs = abs(0.5 * (ws[0] + ws[1])) if ws is not None else abs(v) / r
        k_disc = veh.disc_force_per_pa(w_abs)
        f_disc_max = min(p.disc_capacity_fraction * veh.friction_coefficient * m_hat * veh.gravity_mps2,
                         k_disc * veh.max_brake_pressure_pa)
        p_front, p_rear = (p2, p1) if s > 0 else (p1, p2)
        f_air = veh.piston_area_m2 * (p_front - p_rear)
        # jerk limit: the demand moves at most jerk_limit * m_eff per second, from the force that
        # acts at the entry (e.g. the propulsion still in the chamber behind)
        step_n = p.jerk_limit_mps3 * m_eff * dt if p.jerk_limit_mps3 > 0.0 else math.inf
        if self._B is None:
            self._B = f_air
            self._dp = f_air / veh.piston_area_m2
        B = min(max(B_raw, self._B - step_n), self._B + step_n)
        limited_hi, limited_lo = B < B_raw, B > B_raw
        self._B = B
        # stopped at the end of the reference (or past it), or pulled backwards by the air cushion:
        # the discs hold; the air brake is vented (both valves open)
        at_end = abs(v_ref) < p.stop_speed_mps or e_x <= 0.0
        stopped = (abs(v) < p.stop_speed_mps and at_end) or (u < -p.stop_speed_mps and at_end)
        if stopped or self.held:
            self.held = True
            va_f = va_r = 1.0
            pbr = p.hold_pressure_pa
        else:
            # the air brake is slow (chamber time constants): it follows the demand of preview_s
            # ahead, so that its force has gone when the reference's deceleration ends at the stop
            B_air = B + m_eff * s * (a_ref - a_ahead)
            dp_goal = min(max((B_air - p.disc_share * f_disc_max) / veh.piston_area_m2, 0.0),
                          p.max_pressure_difference_pa)
            step_pa = step_n / veh.piston_area_m2
            dp_star = min(max(dp_goal, self._dp - step_pa), self._dp + step_pa)
            self._dp = dp_star
            f_disc = min(max(B - f_air, 0.0), f_disc_max)
            pbr = f_disc / k_disc if k_disc > 0.0 else 0.0
            # anti-windup: integrate only when the demand is not saturated in that direction
            sat_hi = B > f_air + f_disc_max + 1.0 or limited_hi or clamped
            sat_lo = (B < 0.0 and f_disc <= 0.0) or limited_lo
            di = p.ki_1ps3 * e_x * dt
            if not ((sat_hi and di < 0.0) or (sat_lo and di > 0.0)):
                self.integral = min(max(self.integral + di, -p.integral_limit_mps2), p.integral_limit_mps2)
            # ---- inner loop: chamber pressures through the inverted chamber + valve laws
            V1, V2 = self._volumes(x)
            V_f, V_r = (V2, V1) if s > 0 else (V1, V2)
            tau = p.air_time_constant_s
            RkT = veh.gas_rt * veh.heat_capacity_ratio
            kA = veh.heat_capacity_ratio * veh.pipe_area_m2
            ua = max(u, 0.0)
            pr_star = patm - dp_star                # < 0: the rear keeps (part of) its push pressure
            pf_star = max(patm, p_rear + dp_star)
            m_in_r = (V_r * (pr_star - p_rear) / tau + p_rear * kA * ua) / RkT      # (12)/(14) inverted
            m_in_f = (V_f * (pf_star - p_front) / tau - p_front * kA * ua) / RkT
            if p.leak_filter_s > 0.0:
                # the leaks (control.leakage): estimated on the sealed chamber behind, made up for
                # in the chamber ahead (its valve admits what the pistons' leak takes out)
                last = self._last
                va_r_last = last.va1 if s > 0 else last.va2
                L_r, L_f = V_r / veh.pipe_area_m2, V_f / veh.pipe_area_m2
                self.leak.update(m.t_s, p_rear, p_front, V_r, veh.pipe_area_m2 * ua, L_r,
                                 last.owned and self.vp1 <= 0.0 and va_r_last <= 0.0, patm)
                m_in_f += self.leak.front_outflow_kgps(p_front, p_rear, L_f, patm)
            va_r = self._valve(m_in_r, patm - p_rear)                                  # (19) inverted
            va_f = self._valve(m_in_f, patm - p_front)
            if p.front_vacuum_band_pa > 0.0 and p_front < patm and B > f_air + f_disc_max:
                # more braking demanded than the air and the discs give, with the chamber ahead
                # below ambient: a leak the inverted equation does not model drains it (the small
                # cushion near a pipe end into the vacuum behind); air let in there only brakes
                va_f = max(va_f, min((patm - p_front) / p.front_vacuum_band_pa, 1.0))
        # ---- ABS per truck on the measured slip (encoder speed vs phonic wheels)
        p_cmd = pbr if self.held else self.abs.step(dt, s, v_m, ws, pbr)
        p_cmd = min(max(p_cmd, 0.0), veh.max_brake_pressure_pa) if math.isfinite(p_cmd) else 0.0
        self._f_disc_last = 0.0 if self.held else min(p_cmd * k_disc, veh.friction_coefficient * m_hat
                                                      * veh.gravity_mps2)
        va1, va2 = (va_r, va_f) if s > 0 else (va_f, va_r)
        self.vp1 = max(0.0, self.vp1 - p.vp1_close_rate_1ps * dt) if p.vp1_close_rate_1ps > 0.0 else 0.0
        return BrakeCommands(
            vp1=self.vp1, va1=va1, va2=va2, brake_pressure_pa=p_cmd, owned=True,
            abs_active=self.abs.active and not self.held, slips=tuple(self.abs.slips))

    def _valve(self, m_in_kgps, dp_in_pa):
        """Opening of an atmospheric valve for an inflow m_in (< 0: outflow) under p_atm - p [0..1]."""
        return atmospheric_valve_opening(m_in_kgps, dp_in_pa, self.veh.va_k_qm)
