"""Cascade trajectory-tracking controller of the Aeromovel vehicle (issue 7, item 1).

The approach of Sobczyk et al. (2008) that the paper cites (sec. 2): a nonlinear cascade in which

* the OUTER loop (position/velocity) turns the reference (x_ref, v_ref, a_ref) and the measured
  position and speed into a desired propulsive force, with the known resistances of eq. (1) as a
  feedforward:

      a_cmd = a_ref + k_v (v_ref - v) + k_x (x_ref - x) + k_i * integral(v_ref - v)
      F_des = m a_cmd + F_seal + B_seal v + 1/2 c_D A_eq rho v|v| + m g sin(phi_z(x)) + mu m v^2 / r_cv

  (eq. (1) solved for the pressure force; m is the mass estimate when one is published, else the
  nominal mass), so the desired pressure difference over the pistons is dp_des = F_des / A_al;

* the INNER loop (pressure difference) makes the driving chamber follow it: the measured
  difference dp = d (p1al - p2al) (d = +1 on GF legs, -1 on FG legs) gives a desired rate
  r = dp_des' + k_p (dp_des - dp) of the driving chamber's pressure, and eq. (12) (resp. (14))
  solved for the mass flow gives the flow Vp1 must pass,

      m_des = (V r + k p A |v|) / (R k T)        (+: into the chamber behind the vehicle in push,
                                                     out of the chamber ahead of it in pull)

  and the valve law (19) INVERTED gives the Vp1 aperture,

      u_Vp1 = m_des / (K_qm sqrt(|p_0-1 - p_chamber|))   clipped to [0, 1].

With ``mode = "blower_speed"`` (Boulter, 1999: "control the vehicle trajectory by varying the angular
velocity of the fan") Vp1 stays fully open and the same m_des is produced by the blower speed: the
blower law (18) is inverted for the speed at which the fan passes m_des against the pressure rise it
sees (dp_des plus the drops of Vp1 and of the PPU valves, eq. (19)), in closed form
(``model.blower.blower_speed_for_flow``).

With ``mode = "coordinated"`` (2; Boulter and Sobczyk together, the paper's conclusion: "the combined
control of the angular velocity of the blower and of the opening of the valves") Vp1 runs the
inner loop as in mode 0 and the blower speed is set so that Vp1 does it from a mostly open
position: eq. (18) inverted for the flow the reference needs (now and ``coord_preview_s`` ahead,
the higher) with Vp1 at ``coord_vp1_opening``, plus a slow trim on Vp1's wanted opening; full speed
through the PPU inversion (``coord_inversion_lead_s`` before the junction to
``coord_inversion_trail_s`` after it; ``_coordinated_speed``, docs/control.md "Cascade tracking").

PPU inversion: the pull phase evacuates the chamber AHEAD of the vehicle (the atmospheric valve
behind open); once the vehicle has passed the PPU junction, Vp1 feeds the chamber BEHIND it, so the
sequencer switches to push (``*_push``). The pressure jump there is handled by (a) inverting at the
junction itself (the sequencer's ``inversion_after_ppu_m`` ~ the junction band), (b) keeping the
ahead valve closed while the chamber ahead is still below the atmosphere (its vacuum keeps pulling:
it only opens when the measured pressure ahead reaches ``vent_margin_pa`` below p_atm), (c) the
inner loop's model-based flow, which refills the chamber behind at the PPU's full capacity from the
first tick. Pure: no ROS, no I/O.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import ParameterError, Section, param

from aeromovel_twin.model.blower import blower_speed_for_flow
from aeromovel_twin.model.chambers import head_loss_gain
from aeromovel_twin.control.line_model import LineShape
from aeromovel_twin.control.valve_stroke import ValveStrokeEstimator
from aeromovel_twin.model.params import AeromovelParams

__all__ = ["CascadeParams", "CascadeController", "MODES", "PROPULSION_KEYS"]

MODES = ("vp1", "blower_speed", "coordinated")
#: the command keys this controller produces (keys of model.plant.Inputs)
PROPULSION_KEYS = ("vp1", "va1", "va2", "ppu_mode", "blower_speed_radps", "brake_pressure_pa")


@dataclass(frozen=True)
class CascadeParams(Section):
    """Gains and settings of the cascade (outer position/velocity loop, inner pressure loop)."""

    _name = "cascade"
    mode: int = param(0, 0, 2, lo_open=False, integer=True,
                      description="inner actuator: 0 = Vp1 aperture (Sobczyk), 1 = blower speed (Boulter), 2 = both coordinated (Vp1 fast, the blower speed keeps Vp1 near coord_vp1_opening)")
    k_x_1ps2: float = param(0.1, 0.0, 100.0, lo_open=False, unit="1/s^2", tunable=True,
                            description="outer loop: position error gain [1/s^2]")
    k_v_1ps: float = param(0.6, 0.0, 100.0, lo_open=False, unit="1/s", tunable=True,
                           description="outer loop: speed error gain [1/s]")
    k_i_1ps2: float = param(0.15, 0.0, 100.0, lo_open=False, unit="1/s^2", tunable=True,
                            description="outer loop: integral gain on the speed error [1/s^2]")
    a_cmd_max_mps2: float = param(0.95, 0.0, 10.0, unit="m/s^2", tunable=True,
                                  description="limit of the outer loop's commanded acceleration [m/s^2]")
    j_cmd_max_mps3: float = param(0.8, 0.0, 100.0, lo_open=False, unit="m/s^3", tunable=True,
                                  description="rate limit of the commanded acceleration (comfort; 0 = none) [m/s^3]")
    grade_preview_s: float = param(0.5, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                                   description="the slope feedforward uses the grade at x + v * this [s]")
    k_p_1ps: float = param(4.0, 0.0, 1000.0, lo_open=False, unit="1/s", tunable=True,
                           description="inner loop: pressure-difference error gain [1/s]")
    nominal_mass_kg: float = param(5620.0, 0.0, 1e6, unit="kg", tunable=True,
                                   description="mass used until a mass estimate is taken (the empty vehicle: a heavier one is under-, never over-accelerated) [kg]")
    mass_estimate_after_mps: float = param(2.0, 0.0, 50.0, lo_open=False, unit="m/s", tunable=True,
                                           description="the mass estimate is taken once the vehicle has been faster than this and the estimate has moved from its prior (twice this if it never moves: the estimator off) [m/s]")
    blower_speed_radps: float = param(180.0, 0.0, 1e4, unit="rad/s", tunable=True,
                                      description="blower speed in mode 0 (Vp1 control) [rad/s]")
    vent_margin_pa: float = param(50.0, 0.0, 1e5, lo_open=False, unit="Pa", tunable=True,
                                  description="after the inversion the valve ahead opens when the pressure ahead is within this of p_atm [Pa]")
    hold_pressure_pa: float = param(9.4e6, 0.0, 1e9, lo_open=False, unit="Pa",
                                    description="brake pressure while waiting [Pa]")
    blower_margin_pa: float = param(0.0, 0.0, 1e5, lo_open=False, unit="Pa", tunable=True,
                                    description="mode 0: the blower runs as fast as the flow needs against the pressure rise plus this margin (0 = always at blower_speed_radps) [Pa]")
    vent_deadband_kgps: float = param(0.3, 0.0, 100.0, lo_open=False, unit="kg/s", tunable=True,
                                      description="an atmospheric valve vents only for a wanted outflow beyond this [kg/s]")
    valve_step: float = param(0.02, 0.0, 0.5, lo_open=False, tunable=True,
                              description="valve positioner resolution: smaller changes of an opening are not commanded [-]")
    vp_stroke_time_s: float = param(0.5, 0.0, 30.0, lo_open=False, unit="s", tunable=True,
                                    description="the Vp1 positioner's nominal full-stroke time (the controller's design value, not the plant's): the inner loop acts on the chamber pressure predicted over the time the valve needs to undo its opening (0 = an ideal valve) [s]")
    departure_stroke_margin: float = param(0.1, 0.0, 10.0, lo_open=False, unit="", tunable=True,
                                           description="when Vp1's stroke measured from its position feedback (control.valve_stroke) exceeds vp_stroke_time_s by more than this share, the departure's inner loop predicts dp over the measured stroke from the measured opening (the chamber ahead keeps evacuating while a slow Vp1 closes) [-]")
    departure_speed_mps: float = param(3.0, 0.0, 50.0, lo_open=False, unit="m/s", tunable=True,
                                       description="the departure's rate-aware inversion on Vp1's measured stroke (departure_stroke_margin) applies below this measured speed: the evacuation of the chamber ahead at the start (beyond, through the end of the acceleration, it overshot the speed: |jerk| 1.00 loaded with 3 s valves) [m/s]")
    va_stroke_time_s: float = param(0.0, 0.0, 30.0, lo_open=False, unit="s", tunable=True,
                                    description="the atmospheric valves' nominal full-stroke time (the controller's design value): after the PPU inversion the valve ahead is opened this much before the pressure ahead is predicted to reach p_atm - vent_margin_pa (0 = when it does) [s]")
    valve_lag_s: float = param(0.05, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                               description="the valve positioners' nominal lag below the rate limit [s]")
    coord_vp1_opening: float = param(0.9, 0.2, 1.0, unit="", tunable=True,
                                     description="mode 2: the Vp1 opening the blower speed is set for (the rest is Vp1's authority; 1 = no throttling, no authority up) [-]")
    coord_trim_radps2: float = param(1.0, 0.0, 1e3, lo_open=False, unit="rad/s^2", tunable=True,
                                     description="mode 2: rate of the blower-speed trim per unit of Vp1 opening away from coord_vp1_opening (the model's error: pipe friction, leakage) [rad/s^2]")
    coord_trim_filter_s: float = param(1.0, 0.0, 100.0, lo_open=False, unit="s", tunable=True,
                                       description="mode 2: time constant of the low-pass on the wanted Vp1 opening the trim integrates (0 = none) [s]")
    coord_trim_max_radps: float = param(80.0, 0.0, 1e4, lo_open=False, unit="rad/s", tunable=True,
                                        description="mode 2: limit of the blower-speed trim [rad/s]")
    coord_preview_s: float = param(1.5, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                   description="mode 2: the blower speed is set for the reference this far ahead (the drive's spin-up: anticipation) [s]")
    coord_inversion_lead_s: float = param(2.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                          description="mode 2: the blower runs at full speed from this long (at the reference speed) before the PPU junction: the drive's spin-up for the filling after it (earlier, the full speed only throttles across Vp1: the pull needs the cruise's flow) [s]")
    coord_inversion_trail_s: float = param(2.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                           description="mode 2: the blower runs at full speed until this long (at the reference speed) after the PPU junction: the chamber behind fills against the air cushion ahead [s]")
    coord_min_speed_radps: float = param(40.0, 0.0, 1e4, lo_open=False, unit="rad/s", tunable=True,
                                         description="mode 2: lowest blower speed while propelling [rad/s]")
    approach_preview_s: float = param(0.0, 0.0, 60.0, lo_open=False, unit="s", tunable=True,
                                      description="within this of the station approach (the hand-over to the brake controller, which plans the stop from the measured state) the outer loop's feedback no longer accelerates the vehicle to catch up with the reference: a lag there costs no stop accuracy, a catch-up costs energy and the jerk into the braking (0 = off) [s]")
    slide_slip: float = param(0.1, 0.0, 1.0, lo_open=False, unit="", tunable=True,
                              description="filtered measured wheel slide (v - w r) / max(|v|, |w r|, 1 m/s) along the travel (w r of the slower wheel over slide_speed_window_s) above which the unpowered wheels slide: the commanded acceleration is limited (0 = off) [-]")
    slide_speed_window_s: float = param(0.2, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                                        description="the encoder's speed counting window (the sensors' speed_window_s): the wheels' rim speed is averaged over it before it is compared with the measured speed, the mean over that window (0 = the last sample) [s]")
    slide_min_quanta: float = param(3.0, 0.0, 100.0, lo_open=False, unit="", tunable=True,
                                    description="the slide is evaluated only above this many quanta of the measured speed (res / W, learned as its smallest nonzero reading; one pulse more or less in the window is no slide) [-]")
    slide_filter_s: float = param(0.25, 0.0, 10.0, lo_open=False, unit="s", tunable=True,
                                  description="time constant of the low-pass on the measured slip (the phonic wheels' and the encoder's quantisation: ~0.15 of raw noise below 1 m/s) [s]")
    slide_decrease_mps3: float = param(0.6, 0.0, 100.0, unit="m/s^3", tunable=True,
                                       description="rate at which the acceleration limit falls while the wheels slide [m/s^3]")
    slide_recover_mps3: float = param(0.2, 0.0, 100.0, unit="m/s^3", tunable=True,
                                      description="rate at which it recovers once the slip is below half of slide_slip [m/s^3]")
    slide_accel_min_mps2: float = param(0.1, 0.0, 10.0, lo_open=False, unit="m/s^2", tunable=True,
                                        description="lowest acceleration limit of the slide limiter [m/s^2]")


def _dp_floor(dp):
    return dp if dp > 200.0 else 200.0


class CascadeController:
    """Cascade tracking controller; ``step`` once per tick returns the propulsion commands.

    plant: the AeromovelParams the controller's model knows (the line, the valve gains, the PPU and
    blower data, the seal and drag constants; NOT the mass, which comes from ``nominal_mass_kg`` or
    the estimate).
    """

    def __init__(self, params: CascadeParams | None = None, plant: AeromovelParams | None = None):
        self.p = params if params is not None else CascadeParams()
        self.plant = plant if plant is not None else AeromovelParams()
        if not isinstance(self.p, CascadeParams):
            raise ParameterError("cascade", self.p, "a CascadeParams")
        pl = self.plant
        self.shape = LineShape(pl.line)
        gs = pl.gas
        self.patm = gs.atmospheric_pressure_pa
        self.RT = gs.gas_constant_jpkgk * gs.temperature_k
        self.RkT = self.RT * gs.heat_capacity_ratio
        self.k = gs.heat_capacity_ratio
        vh = pl.vehicle
        # constants of the plant model, evaluated as in the expressions that use them
        self.m_wheels_kg = vh.n_wheels * vh.wheel_inertia_kgm2 / vh.wheel_radius_m ** 2   # n J / r^2 [kg]
        self._k_drag = 0.5 * vh.drag_coefficient * vh.frontal_area_m2 * gs.air_density_kgpm3
        self.head_loss_k = head_loss_gain(pl.chambers.friction_factor, pl.chambers.hydraulic_diameter_m,
                                          gs.gas_constant_jpkgk, gs.temperature_k)   # (11), (13)
        self.mass_kg = self.p.nominal_mass_kg
        #: Vp1's full stroke, from its commands and its positioner's feedback (``set_vp1_position``)
        self.vp1_stroke = ValveStrokeEstimator(self.p.vp_stroke_time_s)
        self._vp1_pos = math.nan
        self._m_est = math.nan
        self._m_prior = math.nan        # the first estimate received: the estimator's prior
        self._est_moved = False         # an estimate other than the prior has arrived
        self._est_ok = False
        self.reset()

    # -- state ------------------------------------------------------------------------------
    def reset(self):
        self._slip = 0.0                # the filtered measured slip [-]
        self._slip_raw = 0.0
        self.sliding = False            # the slide limiter is acting
        self.slide_cap = self.p.a_cmd_max_mps2
        self._a_cmd = None
        self._a_ff = 0.0                # the feedforward acceleration (a_ref within the limits)
        self._int = 0.0
        self._t = None
        self._dp_des_prev = None
        self._dp_prev = None            # (t, measured dp) of the previous tick
        self._ddp = 0.0                 # the filtered rate of the measured dp [Pa/s]
        self._vented = False
        self._pa_prev = None            # (t, measured pressure ahead) while pushing
        self._phase = None
        self._trim = 0.0                # mode 2: the blower-speed trim [rad/s]
        self._vp1_saturated = False     # the inner loop asked Vp1 for more than fully open
        self._ff_prev = None            # mode 2: the time of the last tick
        self._u_f = None                # mode 2: the low-passed wanted Vp1 opening
        self.last = {}

    def set_mass(self, m_kg):
        """Mass estimate [kg]: used once the vehicle has been faster than
        ``mass_estimate_after_mps`` and the estimate has moved from the first one received (the
        estimator's prior: it has then seen the departure's acceleration; with a coarse encoder its
        first update comes later, at a higher speed), or faster than twice that (an estimator that
        never moves: fixed gains); ignored unless finite and within 0.3x..3x the nominal."""
        m = float(m_kg)
        self._m_est = m
        if math.isfinite(m):
            if not math.isfinite(self._m_prior):
                self._m_prior = m
            elif m != self._m_prior:
                self._est_moved = True
        if self._est_ok and math.isfinite(m) and \
                0.3 * self.p.nominal_mass_kg <= m <= 3.0 * self.p.nominal_mass_kg:
            self.mass_kg = m

    def set_vp1_position(self, position):
        """Vp1's measured opening (its positioner's feedback, 0..1; NaN: none) [-]."""
        q = float(position)
        self._vp1_pos = q if math.isfinite(q) else math.nan

    def set_slip(self, slip):
        """The measured wheel slide (v - w r) / max(|v|, |w r|, v_floor) of the slower truck along
        the travel [-] (``TrajectoryController.wheel_slip``; 0 while too slow to tell): filtered over ``slide_filter_s``, above ``slide_slip`` the
        slide limiter lowers the commanded acceleration's limit."""
        s = float(slip)
        self._slip_raw = s if math.isfinite(s) else 0.0

    def _slide_limit(self, dt):
        """The commanded acceleration's limit [m/s^2]: ``a_cmd_max_mps2``, lowered at
        ``slide_decrease_mps3`` from the acceleration commanded when the wheels start sliding
        (the unpowered wheels cannot follow: their adhesion limits their angular acceleration,
        eq. (5)) down to ``slide_accel_min_mps2``, and raised again at ``slide_recover_mps3``
        once the slip is below half of ``slide_slip``."""
        p = self.p
        k = min(dt / p.slide_filter_s, 1.0) if p.slide_filter_s > 0.0 else 1.0
        self._slip += k * (self._slip_raw - self._slip)
        if p.slide_slip > 0.0 and self._slip > p.slide_slip:
            if not self.sliding and self._a_cmd is not None:
                self.slide_cap = min(self.slide_cap, abs(self._a_cmd))
            self.sliding = True
            self.slide_cap = max(self.slide_cap - p.slide_decrease_mps3 * dt, p.slide_accel_min_mps2)
        elif self._slip < 0.5 * p.slide_slip or p.slide_slip <= 0.0:
            self.sliding = False
            self.slide_cap = min(self.slide_cap + p.slide_recover_mps3 * dt, p.a_cmd_max_mps2)
        return min(p.a_cmd_max_mps2, self.slide_cap)

    # -- the loops --------------------------------------------------------------------------
    def desired_force(self, t_s, ref, x, v, approach_ahead=False):
        """Outer loop: desired pressure force along the line (+x) [N] and the commanded accel.
        approach_ahead: the station approach begins within ``approach_preview_s`` (no catch-up:
        the feedback that would accelerate along the travel is dropped and not integrated)."""
        p = self.p
        x_ref, v_ref, a_ref = ref
        dt = 0.0 if self._t is None else max(0.0, t_s - self._t)
        ev = v_ref - v
        a_fb = p.k_v_1ps * ev + p.k_x_1ps2 * (x_ref - x) + p.k_i_1ps2 * self._int
        travel = 1.0 if v_ref >= 0.0 else -1.0
        if approach_ahead and a_fb * travel > 0.0:
            a_fb = 0.0          # the approach is planned from the measured state: no catch-up
        a_cmd = a_ref + a_fb
        lim = self._slide_limit(dt)
        # integrate only while neither the command nor Vp1 is saturated in the error's
        # direction (anti-windup: Vp1 fully open while the blower spins up cannot give more
        # pressure; the error's sign here is that of the travel's speed deficit)
        wants_more = ev * travel > 0.0
        if -lim < a_cmd < lim and not (self._vp1_saturated and wants_more) and not approach_ahead:
            self._int += ev * dt
        a_cmd = min(max(a_cmd, -lim), lim)
        # the deterministic part of a_cmd, whose rate is the inner loop's feedforward: the
        # reference's acceleration, and while the slide limiter holds the cap below
        # a_cmd_max_mps2 that acceleration within the cap and the jerk limit (its ramp, which the
        # chambers would otherwise follow late and then catch up faster than the jerk limit)
        capped = self.slide_cap < p.a_cmd_max_mps2
        a_ff = min(max(a_ref, -lim), lim) if capped else a_ref
        # passenger comfort: the commanded acceleration itself is jerk-limited
        jl = p.j_cmd_max_mps3
        if jl > 0.0 and self._a_cmd is not None and dt > 0.0:
            a_cmd = min(max(a_cmd, self._a_cmd - jl * dt), self._a_cmd + jl * dt)
            if capped:
                a_ff = min(max(a_ff, self._a_ff - jl * dt), self._a_ff + jl * dt)
        self._a_cmd = a_cmd
        self._a_ff = a_ff
        self._t = t_s
        # the slope ahead: the chambers take ~ preview_s to build a pressure change, so the grade
        # feedforward looks that far ahead along the line (the ramp's 4 m transitions pass in
        # 0.33 s at 12 m/s)
        return self.force_for(a_cmd, v_ref, x, v, x + v * p.grade_preview_s), a_cmd

    def force_for(self, a, v_dir, x, v, x_grade):
        """Eq. (1) solved for the pressure force [N] that gives the acceleration a [m/s^2] at the
        position x [m] and speed v [m/s]: m_eff a + the seals (their Coulomb part signed by v_dir)
        + drag + the grade at x_grade + the curve (m: the mass estimate; the wheels' rotational
        inertia rides along, eq. (5) at rolling: n J / r^2)."""
        pl = self.plant
        vh = pl.vehicle
        m = self.mass_kg
        m_eff = m + self.m_wheels_kg
        seal = vh.seal_coulomb_gf_n * math.tanh(v_dir / 0.05) + vh.seal_viscous_nspm * v
        drag = self._k_drag * v * abs(v)
        grav = m * pl.gas.gravity_mps2 * self.shape.sin_phi(x_grade)
        curve = pl.adhesion.friction_coefficient * m * v * abs(v) * self.shape.kappa(x)
        return m_eff * a + seal + drag + grav + curve

    def step(self, t_s, phase, ref, x, v, p1al, p2al, p_dist=None, ref_ahead=None, approach_ahead=False):
        """Commands for one tick.

        phase: the trip phase (``*_pull`` / ``*_push`` / other: hold); ref: (x_ref, v_ref, a_ref)
        [m, m/s, m/s^2]; x, v: measured position [m] and speed [m/s]; p1al, p2al: measured
        piston-face pressures [Pa]; p_dist: measured PPU distribution pressure p_0-1 [Pa] (None:
        the blower's static estimate); ref_ahead: mode 2, the reference ``coord_preview_s``
        ahead (None: ``ref``); approach_ahead: the station approach begins within
        ``approach_preview_s`` (the outer loop does not catch up). Returns a dict with
        PROPULSION_KEYS.
        """
        p, pl = self.p, self.plant
        blower_mode = p.mode == 1
        omega_fixed = min(p.blower_speed_radps, pl.blower.omega_max_radps)
        try:   # one test for all: a sum of finite floats is finite (inf - inf is nan)
            ok = math.isfinite(float(t_s) + float(x) + float(v) + float(p1al) + float(p2al)
                               + float(ref[0]) + float(ref[1]) + float(ref[2]))
        except (TypeError, ValueError, OverflowError):
            ok = False
        if not ok:
            return dict(self.last) if self.last else self._idle(phase, omega_fixed)
        if phase != self._phase:
            if phase in ("gf_pull", "fg_pull") or self._phase not in (
                    "gf_pull", "gf_push", "fg_pull", "fg_push"):
                self._int = 0.0
                self._t = None
                self._a_cmd = None
            if phase in ("gf_pull", "fg_pull"):
                self._trim = 0.0
                self._ff_prev = None
                self._u_f = None
            self._vented = False
            self._pa_prev = None
            self._phase = phase
        if phase not in ("gf_pull", "gf_push", "fg_pull", "fg_push"):
            self._t = None
            self.last = self._idle(phase, omega_fixed)
            return dict(self.last)
        d = 1.0 if phase.startswith("gf") else -1.0
        push = phase.endswith("push")
        if not self._est_ok and abs(v) > p.mass_estimate_after_mps * (1.0 if self._est_moved else 2.0):
            self._est_ok = True
            if math.isfinite(self._m_est):
                self.set_mass(self._m_est)
        F_des, _ = self.desired_force(t_s, ref, x, v, approach_ahead)
        A_al = pl.vehicle.piston_area_m2
        dp_des = d * F_des / A_al                       # desired d * (p1al - p2al) [Pa]
        dp = d * (p1al - p2al)
        # feedforward of the wanted rate: the jerk of the reference's acceleration as the outer
        # loop's limits let it through (smooth: the slide limiter's ramp, the jerk limit), not
        # the derivative of dp_des (that would differentiate the speed sensor's 0.16 m/s
        # quantisation)
        a_ref = self._a_ff
        if self._dp_des_prev is None:
            ddp_ff = 0.0
        else:
            dt = max(1e-3, t_s - self._dp_des_prev[0])
            m_eff = self.mass_kg + self.m_wheels_kg
            ddp_ff = d * m_eff * (a_ref - self._dp_des_prev[1]) / dt / A_al
        self._dp_des_prev = (t_s, a_ref)
        # rate-aware inversion: the valve's opening lasts while it strokes (full stroke in
        # vp_stroke_time_s, lag valve_lag_s): the inner loop acts on dp predicted over the time
        # Vp1 needs to move half of its present opening, h = lag + u_last T / 2
        if self._dp_prev is not None and t_s > self._dp_prev[0]:
            rate_dp = (dp - self._dp_prev[1]) / (t_s - self._dp_prev[0])
            kf = min((t_s - self._dp_prev[0]) / 0.1, 1.0)    # 0.1 s low-pass: the 30 Pa noise
            self._ddp += kf * (rate_dp - self._ddp)
        self._dp_prev = (t_s, dp)
        h = 0.0
        u_cmd = (self.last or {}).get("vp1", 0.0)
        if math.isfinite(self._vp1_pos):        # the set-point the positioner was given: ours
            self.vp1_stroke.set_design(p.vp_stroke_time_s)
            self.vp1_stroke.update(t_s, (u_cmd,), (self._vp1_pos,))
        T_vp = self.vp1_stroke.stroke_s
        if not push and d * float(ref[2]) > 0.0 and abs(v) < p.departure_speed_mps \
                and math.isfinite(self._vp1_pos) \
                and T_vp > p.vp_stroke_time_s * (1.0 + p.departure_stroke_margin) and not blower_mode:
            # the departure (pull, the reference accelerating, slower than departure_speed_mps)
            # on a Vp1 slower than designed: it needs T_vp per full stroke to close from where it
            # is (measured), and meanwhile the chamber ahead keeps evacuating: dp is predicted
            # over that (rate-aware inversion)
            h = p.valve_lag_s + 0.5 * T_vp * self._vp1_pos
        elif p.vp_stroke_time_s > 0.0 and not blower_mode:
            h = p.valve_lag_s + 0.5 * p.vp_stroke_time_s * u_cmd
        dp_pred = dp + h * (self._ddp - ddp_ff)
        r = ddp_ff + p.k_p_1ps * (dp_des - dp_pred)     # wanted d(dp)/dt [Pa/s]
        ln = pl.line
        A = pl.chambers.pipe_area_m2
        lmin = pl.chambers.min_length_m
        L1 = max(x - ln.pipe_end_gasometro_m, lmin)
        L2 = max(ln.pipe_end_fazenda_m - x, lmin)
        behind_is_1 = d > 0.0
        L_b, p_b = (L1, p1al) if behind_is_1 else (L2, p2al)
        L_a, p_a = (L2, p2al) if behind_is_1 else (L1, p1al)
        va_behind, va_ahead = ("va1", "va2") if behind_is_1 else ("va2", "va1")
        s = max(d * v, 0.0)                             # speed along the direction of travel
        cmd = {"vp1": 0.0, "va1": 0.0, "va2": 0.0, "ppu_mode": "push" if push else "pull",
               "blower_speed_radps": omega_fixed, "brake_pressure_pa": 0.0}
        if push:
            # eq. (12)/(14) for the chamber behind (it grows at A s): inflow that gives d p_b/dt = r
            m_des = (A * L_b * r + self.k * p_b * A * s) / self.RkT
            dp_valve = (p_dist if p_dist is not None else p_b + 5000.0) - p_b
            # the valve ahead opens once the pressure ahead reaches p_atm - vent_margin_pa, or
            # earlier by its stroke: when the rate of the pressure ahead (the vehicle compresses
            # the chamber it moves into) brings it there within va_stroke_time_s
            rate_a = 0.0
            if self._pa_prev is not None and t_s > self._pa_prev[0]:
                rate_a = (p_a - self._pa_prev[1]) / (t_s - self._pa_prev[0])
            self._pa_prev = (t_s, p_a)
            if not self._vented and p_a + max(rate_a, 0.0) * p.va_stroke_time_s \
                    >= self.patm - p.vent_margin_pa:
                self._vented = True
            cmd[va_ahead] = 1.0 if self._vented else 0.0
            p_chamber = p_b
            # m_des < 0: the pressure behind must fall faster than the growing volume makes it:
            # vent through the atmospheric valve behind, valve law (19) inverted
            dp_vent = p_b - self.patm
            vent_key = va_behind
        else:
            # pull: outflow from the chamber ahead (it shrinks at A s) that gives d p_a/dt = -r
            m_des = (A * L_a * r + self.k * p_a * A * s) / self.RkT
            dp_valve = p_a - (p_dist if p_dist is not None else p_a - 5000.0)
            cmd[va_behind] = 1.0
            p_chamber = p_a
            # m_des < 0: the vacuum ahead must fall: admit air through the valve ahead
            dp_vent = self.patm - p_a
            vent_key = va_ahead
        if m_des < -p.vent_deadband_kgps and dp_vent > 0.0:
            u = (-m_des - p.vent_deadband_kgps) / (pl.valves.va_k_qm * math.sqrt(_dp_floor(dp_vent)))
            cmd[vent_key] = max(cmd[vent_key], min(u, 1.0))
        if blower_mode:
            cmd["vp1"] = 1.0 if m_des > 0.0 else 0.0
            cmd["blower_speed_radps"] = self._blower_speed(max(m_des, 0.0), dp_des, p_chamber,
                                                           push)
        else:
            # valve law (19) inverted: u = m / (K_qm sqrt(|dp|))
            k_vp = pl.valves.vp_k_qm
            if m_des <= 0.0:
                u = 0.0
            elif dp_valve <= 0.0:
                # no flow the right way through Vp1 yet: in mode 2 right after the PPU inversion
                # (the PPU valves still stroking, the blower turning to push) Vp1 waits at its
                # opening rather than stroking shut and back open; else shut
                u = (self.last or {}).get("vp1", 0.0) if p.mode == 2 and push else 0.0
            else:
                u = m_des / (k_vp * math.sqrt(_dp_floor(dp_valve)))
            cmd["vp1"] = min(max(u, 0.0), 1.0)
            self._vp1_saturated = u > 1.0
            if p.mode == 2:
                cmd["blower_speed_radps"] = self._coordinated_speed(
                    t_s, d, push, ref, ref_ahead if ref_ahead is not None else ref, omega_fixed,
                    u, x, ((L_b, p_b), (L_a, p_a)), dp)
            elif p.blower_margin_pa > 0.0:
                # blower speed scheduled on the demand: as fast as m_des needs against the rise
                # plus a margin (Vp1 keeps the authority), never above blower_speed_radps
                need = self._blower_speed(max(m_des, 0.0) + 2.0, dp_des, p_chamber, push,
                                          extra_pa=p.blower_margin_pa)
                cmd["blower_speed_radps"] = min(omega_fixed, max(need, 0.3 * omega_fixed))
        # valve positioner resolution: an opening moves only by more than ``valve_step`` (or to
        # fully shut/open); fewer input changes, far fewer integration steps of the plant
        q = p.valve_step
        if q > 0.0 and self.last:
            for key in ("vp1", "va1", "va2"):
                old = self.last.get(key)
                new = cmd[key]
                if old is not None and abs(new - old) < q and new not in (0.0, 1.0):
                    cmd[key] = old
            old = self.last.get("blower_speed_radps")
            if old is not None and abs(cmd["blower_speed_radps"] - old) < q * pl.blower.omega_max_radps:
                cmd["blower_speed_radps"] = old
        self.last = cmd
        return dict(cmd)

    def _coordinated_speed(self, t_s, d, push, ref_now, ref_ahead, omega_hi, u_raw, x, chambers, dp):
        """Mode 2 (Boulter and Sobczyk together): the blower speed at which the fan passes the flow
        the reference needs with Vp1 at ``coord_vp1_opening`` (eq. (18) inverted with the drops of
        eq. (19) at that opening), the higher of the speeds for the reference now and
        ``coord_preview_s`` ahead (the drive spins up before a demand: a ramp, the PPU inversion,
        and holds it through it), plus a trim that integrates Vp1's departure from that opening
        (what the design model lacks: the leaks, the pipes' flow), so that Vp1 regulates fast
        around a mostly open position instead of throttling the blower's whole rise.
        u_raw: this tick's Vp1 opening from the inverted valve law before clipping to [0, 1];
        x: the measured position [m]; chambers: ((L_b, p_b), (L_a, p_a)), the lengths [m] and
        measured pressures [Pa] of the chambers behind and ahead of the piston; dp: the measured
        pressure difference over the pistons along the travel [Pa]."""
        p = self.p
        dt = 0.0 if self._ff_prev is None else max(t_s - self._ff_prev, 0.0)
        self._ff_prev = t_s
        ppu = self.plant.line.ppu_m
        if (not push and d * (x - ppu) > -abs(float(ref_now[1])) * p.coord_inversion_lead_s) or \
                (push and d * (x - ppu) < abs(float(ref_now[1])) * p.coord_inversion_trail_s):
            # the PPU inversion, from coord_inversion_lead_s before the junction to
            # coord_inversion_trail_s after it: the blower at full speed (the chamber behind
            # fills against the air cushion ahead, whose valve opens only once its vacuum is
            # gone: the speed dip). The lead is the drive's spin-up for that filling; before it
            # the full speed only throttles across Vp1 (the pull still needs the cruise's flow)
            return omega_hi
        # the rate of the driving chamber's pressure difference over the preview: from the
        # reference's, or from the measured dp where that is further below the previewed one
        # (the departure: the chamber ahead still evacuating); not while the slide limiter acts
        # (it holds the acceleration below the reference's)
        dp_now, dp_ahead = (self._dp_ff(r, d) for r in (ref_now, ref_ahead))
        lag = dp_now if (self.sliding or self.slide_cap < p.a_cmd_max_mps2) else min(dp_now, dp)
        r_ff = max(dp_ahead - lag, 0.0) / max(p.coord_preview_s, 0.5)
        omega = max(self._ff_speed(ref_now, dp_now, r_ff, d, push, x, chambers),
                    self._ff_speed(ref_ahead, dp_ahead, r_ff, d, push, x, chambers))
        target = omega + self._trim
        # the trim integrates Vp1's wanted opening (unclipped: how far beyond fully open the
        # inner loop asks, up to 2; low-passed over coord_trim_filter_s: the inner loop's
        # opening chatters with the 30 Pa pressure noise) away from coord_vp1_opening
        if self._u_f is None:
            self._u_f = p.coord_vp1_opening
        kf = min(dt / p.coord_trim_filter_s, 1.0) if p.coord_trim_filter_s > 0.0 else 1.0
        self._u_f += kf * (min(max(u_raw, 0.0), 2.0) - self._u_f)
        di = p.coord_trim_radps2 * (self._u_f - p.coord_vp1_opening) * dt
        if not ((target >= omega_hi and di > 0.0) or (target <= p.coord_min_speed_radps and di < 0.0)):
            self._trim = min(max(self._trim + di, -p.coord_trim_max_radps), p.coord_trim_max_radps)
        return min(max(omega + self._trim, min(p.coord_min_speed_radps, omega_hi)), omega_hi)

    def _dp_ff(self, ref, d):
        """The pressure difference over the pistons along the travel [Pa] that eq. (1) needs for
        the reference state ``ref`` = (x, v, a) (>= 0: the propulsion does not brake)."""
        xa, va, aa = (float(q) for q in ref[:3])
        return max(d * self.force_for(aa, va, xa, va, xa) / self.plant.vehicle.piston_area_m2, 0.0)

    def _ff_speed(self, ref, dp_ff, r_ff, d, push, x, chambers):
        """Mode 2's feedforward for the reference state ``ref`` = (x, v, a) that needs dp_ff [Pa]
        over the pistons, changing at r_ff [Pa/s]: the blower speed [rad/s] that passes the flow
        it needs with Vp1 at ``coord_vp1_opening``."""
        p, pl = self.p, self.plant
        va = float(ref[1])
        (L_b, p_b), (L_a, p_a) = chambers
        p_vented, L_drive = (p_a, L_b) if push else (p_b, L_a)
        A = pl.chambers.pipe_area_m2
        # the pressure at the PPU junction's port of the driving chamber: the vented chamber's
        # (its pipe's head loss to its atmospheric valve) + dp_ff, and the head loss (11)/(13) of
        # the air moving between the piston and the junction
        loss = self.head_loss_k * abs(x - pl.line.ppu_m) * va * va
        p_ch = (p_vented + dp_ff) * (1.0 + loss) if push else (p_vented - dp_ff) * (1.0 - loss)
        # eq. (12)/(14): the sweep of the driving chamber plus its pressure's rate of change
        m_ff = (A * L_drive * r_ff + self.k * p_ch * A * max(d * va, 0.0)) / self.RkT
        return self._blower_speed(m_ff, dp_ff, p_ch, push, vp_open=p.coord_vp1_opening)

    def _idle(self, phase, omega):
        c = {"vp1": 0.0, "va1": 1.0, "va2": 0.0, "ppu_mode": "pull",
             "blower_speed_radps": omega, "brake_pressure_pa": self.p.hold_pressure_pa}
        if phase and phase.startswith("fg"):
            c.update(va1=0.0, va2=1.0)
        return c

    def _blower_speed(self, m_des, dp_des, p_chamber, push, extra_pa=0.0, vp_open=1.0):
        """Eq. (18) inverted: the blower speed that passes m_des against the rise it sees."""
        pl = self.plant
        bl, va = pl.blower, pl.valves
        # drops of Vp1 (at the opening vp_open) and of two PPU valves at m_des, eq. (19):
        # dp = (m / (K u))^2
        drops = (m_des / (va.vp_k_qm * vp_open)) ** 2 + 2.0 * (m_des / va.ppu_k_qm) ** 2
        rise = max(abs(p_chamber - self.patm), abs(dp_des), 0.0) + drops + extra_pa
        rho = (self.patm + (rise if push else 0.0)) / self.RT
        return blower_speed_for_flow(m_des, rise, rho, bl.mass_flow_max_kgps, bl.pressure_max_pa,
                                     bl.omega_max_radps, bl.reference_density_kgpm3)


class AirBrakeStandIn:
    """Stand-in for the brake controller in the braking phases (until/unless the brake helper's
    ``aeromovel_brake_controller`` runs): the same cascade mirrored onto the air cushion AHEAD of
    the piston. Vp1 closed, the valve behind open (the chamber behind vents); the chamber ahead,
    compressed as the vehicle moves into it, is the brake: the outer loop gives F_des < 0, the
    inner loop the outflow through the atmospheric valve ahead that makes p_ahead - p_behind follow
    -F_des / A_al (eq. (12)/(14) for the shrinking chamber, valve law (19) inverted for Va), and the
    disc brakes add what the air does not give (no ABS: the stand-in stays below the adhesion
    limit). At the end of the profile the brake holds ``hold_pressure_pa``.
    """

    def __init__(self, cascade: CascadeController, hold_pressure_pa=9.4e6, disc_max_pa=4.0e6):
        self.c = cascade
        self.hold = float(hold_pressure_pa)
        self.disc_max = float(disc_max_pa)
        self._int = 0.0

    def step(self, t_s, phase, ref, segment, x, v, p1al, p2al):
        c = self.c
        pl = c.plant
        d = 1.0 if phase.startswith("gf") else -1.0
        stopped = not phase.endswith("braking")
        va_behind, va_ahead = ("va1", "va2") if d > 0 else ("va2", "va1")
        cmd = {"vp1": 0.0, va_behind: 1.0, va_ahead: 1.0, "brake_pressure_pa": self.hold}
        if stopped or (segment >= 3 and abs(v) < 0.3):
            return cmd
        F_des, _ = c.desired_force(t_s, ref, x, v)
        A_al = pl.vehicle.piston_area_m2
        dp_des = d * F_des / A_al            # desired d (p1al - p2al): negative = braking
        dp = d * (p1al - p2al)
        r = c.p.k_p_1ps * (dp_des - dp)      # wanted d(dp)/dt; dp = p_b - p_a with p_b ~ p_atm
        ln = pl.line
        A = pl.chambers.pipe_area_m2
        L_a = max((ln.pipe_end_fazenda_m - x) if d > 0 else (x - ln.pipe_end_gasometro_m),
                  pl.chambers.min_length_m)
        p_a = p2al if d > 0 else p1al
        s = max(d * v, 0.0)
        # d p_a/dt = (p_a k A s - RkT m_out) / V_a = -r  ->  m_out
        m_out = (c.k * p_a * A * s + A * L_a * r) / c.RkT
        if m_out <= 0.0:
            u = 0.0
        elif p_a <= c.patm + 200.0:
            u = 1.0
        else:
            u = m_out / (pl.valves.va_k_qm * math.sqrt(p_a - c.patm))
        cmd[va_ahead] = min(max(u, 0.0), 1.0)
        # discs: the part of the braking force the air cushion does not give
        br = pl.brake
        n = pl.vehicle.n_wheels
        f_per_pa = br.disc_coulomb_coefficient * br.piston_area_m2 * br.calliper_radius_m \
            / pl.vehicle.wheel_radius_m * n
        deficit = -(dp_des - min(dp, 0.0)) * A_al if dp_des < 0.0 else 0.0
        pb = max(0.0, deficit - 0.0) / f_per_pa if dp > dp_des + 300.0 else 0.0
        if segment >= 3 or abs(ref[1]) < 0.05:
            pb = self.hold if abs(v) < 0.3 else max(pb, 0.5 * self.disc_max)
        cmd["brake_pressure_pa"] = min(pb, self.disc_max) if pb < self.hold else self.hold
        return cmd
