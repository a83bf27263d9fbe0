"""Online vehicle-mass estimate by recursive least squares with forgetting (Sarmanho et al., paper sec. 2).

The vehicle equation (1) of the paper, with (7) and the wheel equation (5) of a rolling wheel set,
is linear in the unknown mass m:

    m * phi = y
    phi = a + g sin(phi_z(x)) + mu v |v| kappa(x)                     [m/s^2]
    y   = A_al (p1al - p2al) - F_seal(v) - F_drag(v)
          - n (J a / r^2 + c_wh w / r) - n Gamma_br(p_br, w) / r      [N]

where a is the MEASURED acceleration (sensor: forward difference of the pulse-count speed), p1al,
p2al the MEASURED piston-face pressures (propulsive force), Gamma_br the disc-brake torque of (6)
from the brake pressure COMMAND and the nominal brake constants, w the measured wheel speed (or v/r),
and the line's slope and curvature from its known geometry at the MEASURED position. The wheels' own
inertia n J / r^2 (1 331 kg with the Porto Alegre data) is known and kept out of m.

The measured acceleration is quantised (0.8 m/s^2 with the paper's 3.2 cm encoder and a 0.2 s
window) and lags the truth by the speed window: both sides of the regression are averaged over
``window_s`` (the sum of forward differences telescopes, so the average is exact up to two
quanta over the window) and y is delayed by ``acceleration_lag_s``. The noise left in the averaged
regressor biases least squares towards zero (errors in variables: m_hat/m ~ 1 - var(noise)/var(phi)):
-1.8 % with a 1 s window, -0.2 % with the default 2 s (measured on the trip, 5 620-10 922 kg).
Scalar RLS with forgetting factor lambda per sample:

    K = P phi / (lambda + phi P phi);  m += K (y - m phi);  P = (P - K phi P) / lambda

updated only with excitation (|phi| >= ``min_excitation_mps2``, |v| >= ``min_speed_mps``) and when the
wheels roll (the caller says so: no ABS action, so the brake force is what (6) gives), so P does not
wind up at cruise; the estimate is clamped to [mass_min_kg, mass_max_kg]. ``enabled = 0`` holds
``initial_mass_kg`` (the "fixed gains" comparison of Sarmanho et al.).
"""
from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass

from twin_spec import ParameterError, Section, param, require_order

from aeromovel_twin.control.line_model import LineShape
from aeromovel_twin.model.params import AeromovelParams, LineParams

__all__ = ["MassEstimatorParams", "NominalVehicle", "MassEstimator"]


@dataclass(frozen=True)
class MassEstimatorParams(Section):
    """Recursive least squares on the vehicle mass (units in the names)."""

    _name = "mass_estimator"
    enabled: int = param(1, 0, 1, lo_open=False, integer=True,
                         description="1 = estimate the mass online, 0 = hold initial_mass_kg")
    initial_mass_kg: float = param(10922.0, 100.0, 1e6, unit="kg", tunable=True,
                                   description="prior of the estimate (and the fixed mass when disabled) [kg]")
    initial_std_kg: float = param(3000.0, 0.0, 1e6, unit="kg",
                                  description="standard deviation of the prior [kg] (P0 = its square)")
    forgetting: float = param(0.998, 0.9, 1.0, unit="", tunable=True,
                              description="RLS forgetting factor per sample (memory T / (1 - lambda))")
    window_s: float = param(2.0, 0.0, 10.0, lo_open=False, unit="s",
                            description="averaging window of both sides of the regression [s]")
    acceleration_lag_s: float = param(0.2, 0.0, 5.0, lo_open=False, unit="s",
                                      description="lag of the measured acceleration behind the forces [s]")
    min_excitation_mps2: float = param(0.15, 0.0, 10.0, lo_open=False, unit="m/s^2", tunable=True,
                                       description="update only when |phi| is at least this [m/s^2]")
    min_speed_mps: float = param(0.1, 0.0, 50.0, lo_open=False, unit="m/s",
                                 description="update only above this measured speed [m/s]")
    mass_min_kg: float = param(3000.0, 0.0, 1e6, unit="kg", description="lower clamp of the estimate [kg]")
    mass_max_kg: float = param(20000.0, 0.0, 1e6, unit="kg", description="upper clamp of the estimate [kg]")

    def _check(self):
        require_order("mass_estimator.mass_max_kg", self.mass_max_kg, ">",
                      "mass_estimator.mass_min_kg", self.mass_min_kg, "kg")
        if not self.mass_min_kg <= self.initial_mass_kg <= self.mass_max_kg:
            raise ParameterError("mass_estimator.initial_mass_kg", self.initial_mass_kg,
                                 f"within [{self.mass_min_kg:g}, {self.mass_max_kg:g}] kg")


@dataclass(frozen=True)
class NominalVehicle:
    """The vehicle data the controller assumes (design values, not the plant's state): the
    Porto Alegre constants of AeromovelParams, without the mass."""

    piston_area_m2: float
    wheel_radius_m: float
    wheel_inertia_kgm2: float
    wheel_viscous_nmspr: float
    n_wheels: int
    seal_coulomb_gf_n: float
    seal_coulomb_fg_n: float
    seal_viscous_nspm: float
    drag_coefficient: float
    frontal_area_m2: float
    air_density_kgpm3: float
    friction_coefficient: float
    disc_coulomb_coefficient: float
    disc_viscous_coefficient_spr: float
    brake_piston_area_m2: float
    calliper_radius_m: float
    max_brake_pressure_pa: float
    pipe_area_m2: float
    atmospheric_pressure_pa: float
    gas_rt: float
    heat_capacity_ratio: float
    gravity_mps2: float
    va_k_qm: float

    @classmethod
    def from_plant(cls, p: AeromovelParams | None = None) -> "NominalVehicle":
        p = p if p is not None else AeromovelParams()
        v, b, g = p.vehicle, p.brake, p.gas
        return cls(v.piston_area_m2, v.wheel_radius_m, v.wheel_inertia_kgm2, v.wheel_viscous_nmspr,
                   v.n_wheels, v.seal_coulomb_gf_n, v.seal_coulomb_fg_n, v.seal_viscous_nspm,
                   v.drag_coefficient, v.frontal_area_m2, g.air_density_kgpm3,
                   p.adhesion.friction_coefficient, b.disc_coulomb_coefficient,
                   b.disc_viscous_coefficient_spr, b.piston_area_m2, b.calliper_radius_m,
                   b.max_pressure_pa, p.chambers.pipe_area_m2, g.atmospheric_pressure_pa,
                   g.gas_constant_jpkgk * g.temperature_k, g.heat_capacity_ratio, g.gravity_mps2,
                   p.valves.va_k_qm)

    @property
    def wheel_mass_kg(self) -> float:
        """n J / r^2: the wheels' rotational inertia seen at the rail [kg]."""
        return self.n_wheels * self.wheel_inertia_kgm2 / self.wheel_radius_m ** 2

    @functools.cached_property
    def drag_factor_kgpm(self) -> float:
        """1/2 c_D A rho: the drag force is this times v |v| [kg/m]."""
        return 0.5 * self.drag_coefficient * self.frontal_area_m2 * self.air_density_kgpm3

    def resistance_n(self, v: float) -> float:
        """Seal (7) and aerodynamic drag forces in the line coordinate, signed like v [N]."""
        return seal_and_drag_n(v, self.seal_coulomb_gf_n, self.seal_coulomb_fg_n, self.seal_viscous_nspm,
                               self.drag_factor_kgpm)

    def disc_force_per_pa(self, w_abs: float) -> float:
        """Rail force of all disc brakes per Pa of brake pressure, eq. (6) / r_wh, rolling [N/Pa]."""
        return disc_rail_force_per_pa(w_abs, self.n_wheels, self.disc_coulomb_coefficient,
                                      self.disc_viscous_coefficient_spr, self.brake_piston_area_m2,
                                      self.calliper_radius_m, self.wheel_radius_m)


def seal_and_drag_n(v, seal_gf_n, seal_fg_n, seal_viscous_nspm, drag_factor_kgpm):
    """Seal (7) (Coulomb by direction of travel, smoothed over 0.01 m/s, plus viscous) and
    aerodynamic drag, signed like v [m/s] [N]."""
    th = math.tanh(v / 0.01)
    seal = (seal_gf_n if v > 0.0 else seal_fg_n) * th + seal_viscous_nspm * v
    drag = drag_factor_kgpm * v * abs(v)
    return seal + drag


def disc_rail_force_per_pa(w_abs, n_wheels, coulomb, viscous_spr, piston_area_m2, calliper_radius_m,
                      wheel_radius_m):
    """Rail force of all disc brakes per Pa of brake pressure at wheel speed w_abs [rad/s], eq. (6)
    / r_wh, rolling [N/Pa]."""
    return (n_wheels * (coulomb + viscous_spr * w_abs) * piston_area_m2 * calliper_radius_m
            / wheel_radius_m)


class MassEstimator:
    """``update(dt, ...)`` once per tick; ``mass_kg`` is the current estimate [kg]."""

    def __init__(self, params: MassEstimatorParams | None = None, vehicle: NominalVehicle | None = None,
                 line: LineParams | None = None, tick_s: float = 0.05):
        self.p = params if params is not None else MassEstimatorParams()
        self.veh = vehicle if vehicle is not None else NominalVehicle.from_plant()
        self.shape = LineShape(line if line is not None else LineParams())
        self.tick_s = float(tick_s)
        self.mass_kg = self.p.initial_mass_kg
        self.P = self.p.initial_std_kg ** 2
        self.updates = 0
        nw = max(1, int(round(self.p.window_s / self.tick_s)))
        nl = int(round(self.p.acceleration_lag_s / self.tick_s))
        self._phi = deque(maxlen=nw)
        self._y = deque(maxlen=nw)
        self._yraw = deque(maxlen=nl + 1)
        self._sum_phi = 0.0             # running sums of the window (re-summed every window)
        self._sum_y = 0.0
        self._since_sum = 0
        self._run = 0                   # consecutive valid samples
        self._lag_n = nl
        self._wheel_mass_kg = self.veh.wheel_mass_kg

    def _clear_window(self) -> None:
        self._phi.clear()
        self._y.clear()
        self._sum_phi = self._sum_y = 0.0
        self._since_sum = 0

    def _push(self, phi: float, y: float) -> None:
        """Append to the window, keeping its sums (re-summed once a window: no drift)."""
        win_phi, win_y = self._phi, self._y
        if len(win_phi) == win_phi.maxlen:
            self._sum_phi -= win_phi[0]
            self._sum_y -= win_y[0]
        win_phi.append(phi)
        win_y.append(y)
        self._since_sum += 1
        if self._since_sum >= win_phi.maxlen:
            self._sum_phi, self._sum_y, self._since_sum = sum(win_phi), sum(win_y), 0
        else:
            self._sum_phi += phi
            self._sum_y += y

    def set_params(self, params: MassEstimatorParams) -> None:
        """New tunable values (forgetting, excitation, prior) on a running estimator."""
        self.p = params
        if not params.enabled:
            self.mass_kg = params.initial_mass_kg

    def update(self, dt: float, position_m: float, speed_mps: float, acceleration_mps2: float,
               p1al_pa: float, p2al_pa: float, brake_pressure_pa: float, wheel_speed_radps=None,
               wheels_rolling: bool = True) -> float:
        """One sample; returns the estimate [kg]. Non-finite inputs skip the update."""
        isf = math.isfinite
        try:
            finite = (isf(position_m) and isf(speed_mps) and isf(acceleration_mps2)
                      and isf(p1al_pa) and isf(p2al_pa) and isf(brake_pressure_pa))
        except TypeError:
            finite = False
        if not finite:
            self._run = 0
            self._clear_window()        # a gap: the window starts again
            return self.mass_kg
        veh = self.veh
        x, v, a = float(position_m), float(speed_mps), float(acceleration_mps2)
        ok = bool(wheels_rolling) and abs(v) >= self.p.min_speed_mps
        if not ok:                      # the window restarts after an invalid sample
            # (the forces of this sample are never used: the window takes samples again after
            # lag + 1 valid ones, and the lag line then holds only theirs)
            self._run = 0
            self._clear_window()
            return self.mass_kg
        r = veh.wheel_radius_m
        w = v / r
        if wheel_speed_radps is not None:
            ws = [float(q) for q in wheel_speed_radps if isinstance(q, (int, float)) and isf(q)]
            if ws:
                w = sum(ws) / len(ws)
        g = veh.gravity_mps2
        kap = self.shape.kappa(x)
        phi = a + g * self.shape.sin_phi(x) + veh.friction_coefficient * v * abs(v) * kap   # (1), (7)
        # forces now (they are delayed by the acceleration's lag below)
        pbr = max(0.0, float(brake_pressure_pa))
        f_brake = veh.disc_force_per_pa(abs(w)) * pbr * math.tanh(w / 0.05)                   # (6) / r
        f_wheel_visc = veh.n_wheels * veh.wheel_viscous_nmspr * w / r
        y_forces = (veh.piston_area_m2 * (float(p1al_pa) - float(p2al_pa)) - veh.resistance_n(v)
                    - f_brake - f_wheel_visc)
        self._yraw.append(y_forces)
        y = self._yraw[0] - self._wheel_mass_kg * a        # forces at the time the acceleration refers to
        self._run += 1
        if self._run > self._lag_n:     # the delayed forces are valid too
            self._push(phi, y)
        if not self.p.enabled:
            self.mass_kg = self.p.initial_mass_kg
            return self.mass_kg
        # the window may still be filling (departure): a quarter of it is enough to start, all of
        # its samples (and the forces' lag before them) must be valid
        if len(self._phi) < max(1, self._phi.maxlen // 4):
            return self.mass_kg
        phi_m = self._sum_phi / len(self._phi)
        y_m = self._sum_y / len(self._y)
        if abs(phi_m) < self.p.min_excitation_mps2:
            return self.mass_kg
        lam = self.p.forgetting
        P = self.P
        K = P * phi_m / (lam + phi_m * P * phi_m)
        m = self.mass_kg + K * (y_m - self.mass_kg * phi_m)
        P = (P - K * phi_m * P) / lam
        if math.isfinite(m) and math.isfinite(P) and P > 0.0:
            self.mass_kg = min(max(m, self.p.mass_min_kg), self.p.mass_max_kg)
            self.P = min(P, self.p.initial_std_kg ** 2 + 1.0)
            self.updates += 1
        return self.mass_kg
