"""Anti-lock braking: one slip loop per truck on the MEASURED wheel and vehicle speeds.

Slip of truck i, as the creep (4) of the paper, from measurements only:

    lambda_i = (v_hat - w_i r) / max(|v_hat|, |w_i r|, v_floor)

with v_hat the measured (pulse-count) vehicle speed advanced by half its counting window times the
measured acceleration (the count is the mean speed over the window, it lags by W/2), and w_i the
phonic-wheel speed. Signs follow the direction of travel (lambda > 0 when braking).

The adhesion law (2)-(3) of the paper, F = 2 W mu / pi (atan eps + eps / (1 + eps^2)) with
eps = k_eps lambda, rises monotonically to its asymptote W mu: with Kalker's c11 = 4.853 and the
Porto Alegre contact, k_eps ~ 4.5e3, so 99.9 % of the largest force is reached at lambda ~ 0.002
and anything above is on the flat top; the "peak" of (2)-(4) is this plateau. A wheel beyond it
gains no force but its brake torque is no longer balanced: it decelerates towards lock
(lambda -> 1). The loop keeps lambda at ``target_slip`` (on the plateau, above the measurement noise:
0.16 m/s speed quantum / 12 m/s = 0.013) and releases before lock:

* release: lambda > ``release_slip`` or the wheel decelerates faster than ``release_decel_mps2``
  at the rim (the vehicle cannot: mu g + the air brake stay below it) -> the truck's pressure
  ceiling drops by the factor exp(-dt / release_time_s);
* after a release the ceiling follows an integral law on the slip error,
  d p_max / dt = ``gain_pa_per_s`` * (lambda* - lambda) / lambda*, clamped to [0, p_brake,max]
  and never more than ``reapply_margin_pa`` above the demand (anti-windup: it cannot store
  pressure while the demand is below it); the event ends when the ceiling is back above the
  demand, and without an event the ceiling stands aside (the demand passes unchanged).

The truck's command is min(demand, ceiling); ``active`` when the ceiling limits the demand. The
plant has one brake pressure input for all callipers (model/plant.py ``Inputs``), so the brake
controller applies the lowest of the trucks' commands (the truck that slips most governs).
Below ``min_speed_mps`` the loops stand aside (the stop is held by the brakes at rest).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import Section, param, require_order

__all__ = ["AbsParams", "TruckAbs", "AbsController", "measured_slip"]


@dataclass(frozen=True)
class AbsParams(Section):
    """ABS slip loops (one per truck)."""

    _name = "abs"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True, description="1 = ABS on, 0 = off")
    target_slip: float = param(0.05, 0.0, 0.5, unit="", tunable=True,
                               description="slip set-point on the adhesion plateau [-]")
    release_slip: float = param(0.15, 0.0, 1.0, unit="", tunable=True,
                                description="slip above which the truck releases [-]")
    low_speed_slip_mps: float = param(0.15, 0.0, 5.0, lo_open=False, unit="m/s", tunable=True,
                                      description="slack added as speed/|v|: the set-point grows at low speed [m/s]")
    release_decel_mps2: float = param(2.0, 0.0, 50.0, unit="m/s^2", tunable=True,
                                      description="rim deceleration that releases the truck [m/s^2]")
    release_time_s: float = param(0.15, 0.0, 10.0, unit="s", tunable=True,
                                  description="time constant of the pressure release [s]")
    gain_pa_per_s: float = param(4e6, 0.0, 1e9, lo_open=False, unit="Pa/s", tunable=True,
                                 description="integral gain on the relative slip error [Pa/s]")
    proportional_pa: float = param(1e6, 0.0, 1e8, lo_open=False, unit="Pa", tunable=True,
                                   description="proportional gain on the relative slip error [Pa]")
    reapply_margin_pa: float = param(5e5, 0.0, 1e8, lo_open=False, unit="Pa",
                                     description="the ceiling may exceed the demand by this [Pa]")
    slip_floor_mps: float = param(1.0, 0.0, 10.0, unit="m/s",
                                  description="floor of the slip denominator, as v_reg of (4) [m/s]")
    min_speed_mps: float = param(0.3, 0.0, 10.0, lo_open=False, unit="m/s",
                                 description="below this measured speed the loops stand aside [m/s]")

    def _check(self):
        require_order("abs.release_slip", self.release_slip, ">", "abs.target_slip",
                      self.target_slip)


def measured_slip(v_mps: float, w_radps: float, r_m: float, floor_mps: float) -> float:
    """Creep (4) from measured speeds, positive when the wheel turns slower than it rolls [-]."""
    wr = w_radps * r_m
    den = max(abs(v_mps), abs(wr), floor_mps)
    return (v_mps - wr) / den


class TruckAbs:
    """One truck's slip loop: ``step(dt, slip, rim_accel_mps2, demand_pa)`` -> pressure [Pa]."""

    def __init__(self, params: AbsParams, p_max_pa: float):
        self.p = params
        self.p_max = float(p_max_pa)
        self.ceiling = self.p_max
        self.active = False
        self.released = False
        self.integral = self.p_max
        self.slip = 0.0

    def reset(self):
        self.ceiling = self.p_max
        self.active = False
        self.released = False

    def step(self, dt: float, slip: float, rim_decel_mps2: float, demand_pa: float, speed_mps: float) -> float:
        p = self.p
        demand = min(max(float(demand_pa), 0.0), self.p_max)
        if not (math.isfinite(slip) and math.isfinite(rim_decel_mps2)):
            slip, rim_decel_mps2 = self.slip, 0.0          # keep the last slip, no decel evidence
        self.slip = slip
        if not p.enabled or abs(speed_mps) < p.min_speed_mps:
            self.ceiling = min(self.p_max, demand + p.reapply_margin_pa)
            self.active = self.released = False
            return demand
        target = p.target_slip + p.low_speed_slip_mps / max(abs(speed_mps), p.slip_floor_mps, 1e-3)
        release = max(p.release_slip, target + (p.release_slip - p.target_slip))
        if slip > release or rim_decel_mps2 > p.release_decel_mps2:
            if not self.released:          # release from the pressure actually applied
                self.ceiling = min(self.ceiling, demand)
            self.released = True
            self.ceiling *= math.exp(-dt / p.release_time_s) if p.release_time_s > 0.0 else 0.0
            self.integral = self.ceiling
        elif self.released:                # PI on the relative slip error (the wheel integrates torque)
            e = (target - slip) / max(target, 1e-3)
            self.integral = min(max(self.integral + dt * p.gain_pa_per_s * e, 0.0), self.p_max)
            self.ceiling = self.integral + p.proportional_pa * e
        else:                              # no slip event: the ceiling stands aside
            self.ceiling = demand + p.reapply_margin_pa
            self.integral = min(self.ceiling, self.p_max)
        self.ceiling = min(max(self.ceiling, 0.0), self.p_max, demand + p.reapply_margin_pa)
        if self.released and self.ceiling >= demand + p.reapply_margin_pa - 1.0:
            self.released = False          # reapplied up to the demand: the event is over
        out = min(demand, self.ceiling)
        self.active = self.released and out < demand - 1.0
        return out


class AbsController:
    """The trucks' loops; ``step`` -> (pressure command [Pa], per-truck slips, active flag)."""

    def __init__(self, params: AbsParams | None = None, n_trucks: int = 2, p_max_pa: float = 9.4e6,
                 wheel_radius_m: float = 0.25):
        self.p = params if params is not None else AbsParams()
        self.r = float(wheel_radius_m)
        self.trucks = [TruckAbs(self.p, p_max_pa) for _ in range(n_trucks)]
        self._w_prev = None
        self.slips = [0.0] * n_trucks
        self.active = False

    def set_params(self, params: AbsParams) -> None:
        self.p = params
        for t in self.trucks:
            t.p = params

    def reset(self):
        for t in self.trucks:
            t.reset()
        self._w_prev = None
        self.active = False

    def step(self, dt: float, direction: float, v_hat_mps: float, wheel_speeds_radps, demand_pa: float):
        """direction: +1 / -1 along the line; v_hat_mps: measured vehicle speed (line sign);
        wheel_speeds_radps: measured, one per truck (line sign)."""
        s = 1.0 if direction >= 0.0 else -1.0
        ws = list(wheel_speeds_radps) if wheel_speeds_radps is not None else []
        if len(ws) != len(self.trucks) or not all(isinstance(w, (int, float)) and math.isfinite(w) for w in ws):
            ws = None
        u = s * v_hat_mps if math.isfinite(v_hat_mps) else 0.0
        cmds = []
        for i, tr in enumerate(self.trucks):
            if ws is None:        # no wheel speeds: no evidence, the ceiling stays where it is
                slip, decel = tr.slip, 0.0
            else:
                wi = s * ws[i]
                slip = measured_slip(u, wi, self.r, self.p.slip_floor_mps)
                decel = 0.0
                if self._w_prev is not None and dt > 0.0:
                    decel = -(wi - s * self._w_prev[i]) * self.r / dt
            cmds.append(tr.step(dt, slip, decel, demand_pa, u))
            self.slips[i] = tr.slip
        self._w_prev = ws if ws is not None else self._w_prev
        self.active = any(t.active for t in self.trucks)
        out = min(cmds) if cmds else demand_pa
        return out if math.isfinite(out) else 0.0
