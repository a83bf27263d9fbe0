"""Parameters of the Aeromovel plant (Porto Alegre test line), one frozen dataclass per subsystem.

Defaults are the Porto Alegre set: the paper's nomenclature with its unit slips corrected, plus the
values the paper does not give, chosen and calibrated as docs/model-notes.md (Aeromovel) explains.
Every field name carries its SI unit (``_m``, ``_kg``, ``_pa`` ...) or the docstring says it is
dimensionless. ``config/porto_alegre.yaml`` holds the same values (test_aeromovel_model_params.py
checks that they agree).

Validation: building a dataclass with a bad value raises :class:`ParameterError` (a ``ValueError``) with
``key`` (dotted, e.g. ``vehicle.mass_kg``), ``value`` and ``accepted`` (human text with unit), which the
runtime turns into its one-line error. Unknown keys in ``from_dict`` raise it too.

The line coordinate ``x`` is measured from the Gasometro station towards Fazenda (m); chamber 1 is
always the Gasometro side of the vehicle, chamber 2 the Fazenda side (docs/model-notes.md (Aeromovel),
"Geometry").
"""
from __future__ import annotations

from dataclasses import dataclass, field

from twin_spec import ParameterError, Section as _Section, param as _p  # noqa: F401 (re-exported)
from twin_spec import require_order

__all__ = [
    "ParameterError", "AeromovelParams", "VehicleParams", "AdhesionParams", "BrakeParams",
    "ChamberParams", "PpuParams", "BlowerParams", "ValveParams", "LeakageParams", "LineParams",
    "GasParams", "ActuatorParams", "SUBSYSTEMS", "SEAL_TABLE_MAX", "N_VALVES",
]

#: largest number of knots of ``line.seal_*`` (the compiled plant holds the table in fixed arrays)
SEAL_TABLE_MAX = 16
#: positioned valves of the plant, in the order of ``actuators.initial_openings``: Vp1, Vp2, Va1,
#: Va2 and the PPU's four directional valves 1-4
N_VALVES = 8


@dataclass(frozen=True)
class VehicleParams(_Section):
    """Vehicle and wheel-set data, eqs. (1), (5), (7).

    mass_kg: m_vehic, vehicle mass, loaded (paper: 10 922 kg, printed "10.922 kg") [kg].
    piston_area_m2: A_al, piston area [m^2] (0.98).
    frontal_area_m2: A_eq, transversal section for the drag [m^2] (0.98).
    drag_coefficient: c_D [-] (0.2, printed "1/5 Ns^2").
    wind_speed_mps: v_air, air speed relative to the ground along -x (positive opposes motion
        towards Fazenda) [m/s] (0).
    seal_coulomb_gf_n: F_seal11, seal dry friction, GF travel (dx/dt > 0) [N] (476).
    seal_coulomb_fg_n: F_seal12, seal dry friction, FG travel (dx/dt < 0) [N] (not in the paper).
    seal_viscous_nspm: B_seal, seal Newton friction [N s/m] (10).
    stiction_speed_mps: velocity band of the regularised Coulomb friction tanh(v / v_s) [m/s].
    wheel_radius_m: r_wh = r_wl [m] (0.25).
    wheel_inertia_kgm2: J_wh per wheel [kg m^2] (10.4, printed kg/m^2).
    wheel_viscous_nmspr: c_wh per wheel [N m s/rad] (0.005).
    n_wheels: number of wheels [-] (8, two trucks of four).
    buffer_length_m, buffer_stiffness_npm, buffer_damping_nspm: end buffers at the closed pipe ends
        (ours, not in the paper): a spring k * d plus a damper c * v * d / length for the
        penetration d into the last buffer_length_m of the pipe, so the vehicle cannot leave it.
    """

    _name = "vehicle"
    mass_kg: float = _p(10922.0, 0.0, unit="kg", typical=(2000.0, 30000.0))
    piston_area_m2: float = _p(0.98, 0.0, unit="m^2")
    frontal_area_m2: float = _p(0.98, 0.0, lo_open=False, unit="m^2")
    drag_coefficient: float = _p(0.2, 0.0, lo_open=False, hi=5.0)
    wind_speed_mps: float = _p(0.0, -50.0, 50.0, lo_open=False, unit="m/s")
    seal_coulomb_gf_n: float = _p(476.0, 0.0, lo_open=False, unit="N")
    seal_coulomb_fg_n: float = _p(476.0, 0.0, lo_open=False, unit="N")
    seal_viscous_nspm: float = _p(10.0, 0.0, lo_open=False, unit="N s/m")
    stiction_speed_mps: float = _p(1e-4, 0.0, 0.1, unit="m/s")
    wheel_radius_m: float = _p(0.25, 0.0, unit="m", typical=(0.1, 1.0))
    wheel_inertia_kgm2: float = _p(10.4, 0.0, unit="kg m^2")
    wheel_viscous_nmspr: float = _p(0.005, 0.0, lo_open=False, unit="N m s/rad")
    n_wheels: int = _p(8, 2, 64, lo_open=False, integer=True, unit="wheels (even)")
    buffer_length_m: float = _p(2.0, 0.0, 50.0, unit="m")
    buffer_stiffness_npm: float = _p(2e5, 0.0, 1e9, lo_open=False, unit="N/m")
    buffer_damping_nspm: float = _p(1e5, 0.0, 1e9, lo_open=False, unit="N s/m")

    def _check(self):
        if self.n_wheels % 2:
            raise ParameterError("vehicle.n_wheels", self.n_wheels, "an even integer >= 2 (two trucks)")


@dataclass(frozen=True)
class AdhesionParams(_Section):
    """Wheel-rail contact, eqs. (2)-(4) (Polach / Kalker).

    friction_coefficient: mu, wheel-rail friction coefficient [-] (0.025); also used in (7).
    shear_modulus_pa: G [Pa] (8.27e10, printed "N").
    half_axis_a_m, half_axis_b_m: a, b, half axes of the contact ellipse [m] (0.0028, 0.0017).
    kalker_c11: c11 [-]: Kalker's linear-theory coefficient; the paper prints 4853, read as 4.853
        (thousands-separator slip: Kalker's c11 is of order 3..6), see the model notes.
    slip_speed_reg_mps: floor of the creep denominator max(|v|, |w r|) in (4) near standstill [m/s].
    falling_friction_ratio: A of Polach's falling friction mu(w) = mu0 ((1 - A) e^(-B w) + A) [-]
        (model/adhesion.py (P)); 1 = the paper's law (constant mu, the default).
    falling_friction_decay_spm: B of the same [s/m] (with A < 1; Polach fits A ~ 0.4, B ~ 0.2-0.6 s/m).
    """

    _name = "adhesion"
    friction_coefficient: float = _p(0.025, 0.0, 2.0)
    shear_modulus_pa: float = _p(8.27e10, 0.0, unit="Pa")
    half_axis_a_m: float = _p(0.0028, 0.0, 0.1, unit="m")
    half_axis_b_m: float = _p(0.0017, 0.0, 0.1, unit="m")
    kalker_c11: float = _p(4.853, 0.0, 1e5)
    slip_speed_reg_mps: float = _p(1.0, 0.0, 10.0, unit="m/s")
    falling_friction_ratio: float = _p(1.0, 0.0, 1.0, hi_open=False)
    falling_friction_decay_spm: float = _p(0.0, 0.0, 100.0, lo_open=False, unit="s/m")


@dataclass(frozen=True)
class BrakeParams(_Section):
    """Disc brakes, eq. (6), one calliper per wheel.

    disc_coulomb_coefficient: mu_discE [-] (0.4).
    disc_viscous_coefficient_spr: mu_discV [s/rad] (0.003).
    piston_area_m2: A_br [m^2] (0.0002).
    calliper_radius_m: r_br [m] (0.115).
    max_pressure_pa: p_brake, the largest hydraulic pressure [Pa] (9.4e6); commands are clamped to it.
    stiction_speed_radps: band of the regularised sgn(w) of the brake torque [rad/s].
    """

    _name = "brake"
    disc_coulomb_coefficient: float = _p(0.4, 0.0, 2.0, lo_open=False)
    disc_viscous_coefficient_spr: float = _p(0.003, 0.0, 1.0, lo_open=False, unit="s/rad")
    piston_area_m2: float = _p(0.0002, 0.0, unit="m^2")
    calliper_radius_m: float = _p(0.115, 0.0, unit="m")
    max_pressure_pa: float = _p(9.4e6, 0.0, 1e9, unit="Pa", typical=(1.0e6, 2.0e7))
    stiction_speed_radps: float = _p(0.002, 0.0, 10.0, unit="rad/s")


@dataclass(frozen=True)
class ChamberParams(_Section):
    """Pipe chambers, eqs. (10)-(14).

    pipe_area_m2: A, pipe cross-section [m^2] (1.0).
    friction_factor: f, Darcy friction factor [-] (0.015).
    hydraulic_diameter_m: D, equivalent diameter of the 1 m^2 pipe [m] (1.13 = sqrt(4 A / pi); ours).
    min_length_m: floor of a chamber's length in the volume formula, keeps V > 0 [m].
    """

    _name = "chambers"
    pipe_area_m2: float = _p(1.0, 0.0, unit="m^2")
    friction_factor: float = _p(0.015, 0.0, 1.0, lo_open=False)
    hydraulic_diameter_m: float = _p(1.13, 0.0, unit="m")
    min_length_m: float = _p(1.0, 0.0, unit="m")


@dataclass(frozen=True)
class PpuParams(_Section):
    """Power propulsion unit control volumes, eqs. (15)-(17) (not in the paper: ours, see notes).

    outlet_volume_m3: V_0, blower outlet (between blower and valves 3, 4) [m^3].
    inlet_volume_m3: V_-1, blower inlet (between valves 1, 2 and blower) [m^3].
    distribution_volume_m3: V_0-1, between valves 2, 4 and Vp1 [m^3].
    """

    _name = "ppu"
    outlet_volume_m3: float = _p(4.0, 0.0, unit="m^3")
    inlet_volume_m3: float = _p(4.0, 0.0, unit="m^3")
    distribution_volume_m3: float = _p(8.0, 0.0, unit="m^3")


@dataclass(frozen=True)
class BlowerParams(_Section):
    """Centrifugal blower, eq. (18) with the fan laws (m_max, p_man,max, w_max are not in the paper).

    mass_flow_max_kgps: m_max, free-delivery mass flow at w_max and the reference density [kg/s].
    pressure_max_pa: p_man,max, largest pressure rise at w_max [Pa].
    omega_max_radps: w_max [rad/s] (a 4-pole motor at 60 Hz, 1780 rpm).
    reference_density_kgpm3: rho_blow, density of the catalogue curve [kg/m^3] (1.2).
    efficiency: eta, shaft power = dp * Q / eta (fan laws: P ~ w^3) [-].
    """

    _name = "blower"
    mass_flow_max_kgps: float = _p(29.3, 0.0, unit="kg/s")
    pressure_max_pa: float = _p(24000.0, 0.0, unit="Pa", typical=(2.0e3, 2.0e5))
    omega_max_radps: float = _p(186.4, 0.0, unit="rad/s", typical=(30.0, 600.0))
    reference_density_kgpm3: float = _p(1.2, 0.0, unit="kg/m^3")
    efficiency: float = _p(0.75, 0.0, 1.0)


@dataclass(frozen=True)
class ValveParams(_Section):
    """Butterfly valves, eq. (19): m = K_qm * u * regroot(dp), u the opening fraction 0..1.

    K_qm here is the full-open gain Cd * A_v * sqrt(2 rho) of a valve (the paper's 0.026 kg/(s Pa^0.5)
    per "m^2" is not physically consistent, see the notes).
    vp_k_qm: Vp1 (and Vp2) [kg/(s Pa^0.5)].
    va_k_qm: atmospheric valves Va1, Va2 [kg/(s Pa^0.5)].
    ppu_k_qm: the four PPU directional valves [kg/(s Pa^0.5)].
    junction_k_qm: open pipe junctions (maintenance branch) [kg/(s Pa^0.5)].
    regularisation_pa: delta of reg_root, the pressure band with a finite slope [Pa].
    """

    _name = "valves"
    vp_k_qm: float = _p(0.93, 0.0, 10.0, unit="kg/(s Pa^0.5)")
    va_k_qm: float = _p(0.93, 0.0, 10.0, unit="kg/(s Pa^0.5)")
    ppu_k_qm: float = _p(0.93, 0.0, 10.0, unit="kg/(s Pa^0.5)")
    junction_k_qm: float = _p(0.93, 0.0, 10.0, unit="kg/(s Pa^0.5)")
    regularisation_pa: float = _p(10.0, 0.0, 1e4, unit="Pa")


@dataclass(frozen=True)
class LeakageParams(_Section):
    """Leakages, section 3.4 (compressible orifice flow, choked or subsonic).

    piston_leak_area_m2: A_leak, between chambers past the pistons [m^2] (0.005, printed "m").
    seal_gap_m: esp_seal, width of the seal slot gap [m] (3e-5, printed "3.10^-5").
    discharge_coefficient: Cd of both leak paths [-] (ours).
    regularisation: band of 1 - (p_d/p_u)^((k-1)/k) below which the root is regularised [-].
    """

    _name = "leakage"
    piston_leak_area_m2: float = _p(0.005, 0.0, 1.0, lo_open=False, unit="m^2")
    seal_gap_m: float = _p(3e-5, 0.0, 0.01, lo_open=False, unit="m")
    discharge_coefficient: float = _p(0.6, 0.0, 1.0)
    regularisation: float = _p(1e-5, 0.0, 0.1)


@dataclass(frozen=True)
class LineParams(_Section):
    """Porto Alegre test line geometry (section 4.1), positions on x from Gasometro [m].

    gasometro_m, fazenda_m: stations (655 m apart).
    pipe_end_gasometro_m, pipe_end_fazenda_m: closed ends of the pipe (958 m of pipe in all).
    va1_m, va2_m: atmospheric valves (Va1 at the Gasometro end; PPU-Va1 495 m, PPU-Va2 345 m).
    ppu_m: junction of the PPU's Vp1 with the pipe.
    junction_band_m: length over which a junction passes from one chamber to the other as the
        vehicle's pistons cross it (smooth transfer) [m].
    maintenance_m: junction of the maintenance branch (near Gasometro); maintenance_volume_m3:
        V_odesv [m^3] (88).
    ramp_start_m, ramp_end_m: the 3 deg ramp between Gasometro and the main line.
    ramp_slope_deg: its inclination [deg]; the sign of the slope follows the heights.
    gasometro_height_m, main_line_height_m: heights above soil (6.5 m, 5.5 m).
    curve_start_m, curve_end_m, curve_radius_m: the curved portion (r_cv = 156 m).
    transition_m: length of the smooth transitions of slope and curvature [m].
    seal_positions_m, seal_friction_factor, seal_leak_factor: the seals along the line (paper,
        section 6: "diverse levels of leakages and of resistive forces on different parts of the
        trajectory"; model/seals.py): at the vehicle's position x the seal friction (F_seal,
        B_seal of (1)) is multiplied by the friction factor and the piston leak area A_leak by the
        leak factor, and the slot leak of each chamber (esp_seal per metre) by the leak factor
        integrated over the chamber; both factors are linear in x between the knots (positions
        strictly increasing, up to 16 knots) and constant beyond the first and the last. Default: one
        knot at 0 m with both factors 1 (flat: the paper's seals).
    balise_positions_m: the balises (transponders) on the track at known positions, strictly
        increasing, inside the pipe, up to 16 (empty: none); read by the sensors' balise reader
        (model/sensors.py ``BaliseReader``), they fix the controllers' position
        (control/position_fix.py). Default: two on each station approach, 150 m and 30 m before the
        station (30, 150, 505, 625 m): 150 m is beyond the service braking distance from the
        cruise (12 m/s at 0.7 m/s^2 with the jerk limits: ~115 m), so the offset and the encoder's
        scale (over the 120 m between the two of an approach, then the 355 m between the
        approaches) are in before the stop is planned; the one 30 m out (~6.5 m/s, ~5 s before
        the stop) catches what is left (docs/control.md, "Position fix").
    """

    _name = "line"
    gasometro_m: float = _p(0.0, None, unit="m")
    fazenda_m: float = _p(655.0, None, unit="m")
    pipe_end_gasometro_m: float = _p(-4.25, None, unit="m")
    pipe_end_fazenda_m: float = _p(953.75, None, unit="m")
    va1_m: float = _p(-4.25, None, unit="m")
    va2_m: float = _p(835.75, None, unit="m")
    ppu_m: float = _p(490.75, None, unit="m")
    junction_band_m: float = _p(2.0, 0.0, 100.0, unit="m")
    maintenance_m: float = _p(30.0, None, unit="m")
    maintenance_volume_m3: float = _p(88.0, 0.0, unit="m^3")
    ramp_start_m: float = _p(140.0, None, unit="m")
    ramp_end_m: float = _p(163.0, None, unit="m")
    ramp_slope_deg: float = _p(3.0, 0.0, 20.0, lo_open=False, unit="deg")
    gasometro_height_m: float = _p(6.5, None, unit="m")
    main_line_height_m: float = _p(5.5, None, unit="m")
    curve_start_m: float = _p(250.0, None, unit="m")
    curve_end_m: float = _p(400.0, None, unit="m")
    curve_radius_m: float = _p(156.0, 0.0, unit="m")
    transition_m: float = _p(4.0, 0.0, 100.0, unit="m")
    seal_positions_m: tuple = _p((0.0,), None, unit="m", array=True)
    seal_friction_factor: tuple = _p((1.0,), 0.0, lo_open=False, array=True)
    seal_leak_factor: tuple = _p((1.0,), 0.0, lo_open=False, array=True)
    balise_positions_m: tuple = _p((30.0, 150.0, 505.0, 625.0), None, unit="m", array=True)

    def _check(self):
        def need(cond, key, accepted):
            if not cond:
                raise ParameterError(f"line.{key}", getattr(self, key), accepted)
        n = len(self.seal_positions_m)
        need(n <= SEAL_TABLE_MAX, "seal_positions_m", f"at most {SEAL_TABLE_MAX} knots")
        need(all(b > a for a, b in zip(self.seal_positions_m, self.seal_positions_m[1:])),
             "seal_positions_m", "strictly increasing positions (m)")
        need(len(self.seal_friction_factor) == n, "seal_friction_factor",
             f"one factor per knot of seal_positions_m ({n})")
        need(len(self.seal_leak_factor) == n, "seal_leak_factor",
             f"one factor per knot of seal_positions_m ({n})")
        for key in ("seal_friction_factor", "seal_leak_factor"):
            need(all(0.0 <= f <= 100.0 for f in getattr(self, key)), key, "factors >= 0 and <= 100")
        nb = len(self.balise_positions_m)
        need(nb <= SEAL_TABLE_MAX, "balise_positions_m", f"at most {SEAL_TABLE_MAX} balises")
        need(all(b > a for a, b in zip(self.balise_positions_m, self.balise_positions_m[1:])),
             "balise_positions_m", "strictly increasing positions (m)")
        need(all(self.pipe_end_gasometro_m < b < self.pipe_end_fazenda_m
                 for b in self.balise_positions_m), "balise_positions_m", "inside the pipe (m)")
        need(self.pipe_end_gasometro_m < self.gasometro_m, "pipe_end_gasometro_m",
             f"< gasometro_m = {self.gasometro_m:g} m")
        need(self.fazenda_m > self.gasometro_m, "fazenda_m", f"> gasometro_m = {self.gasometro_m:g} m")
        need(self.pipe_end_fazenda_m > self.fazenda_m, "pipe_end_fazenda_m",
             f"> fazenda_m = {self.fazenda_m:g} m")
        need(self.gasometro_m < self.ppu_m < self.fazenda_m, "ppu_m",
             f"between the stations ({self.gasometro_m:g} m, {self.fazenda_m:g} m)")
        need(self.pipe_end_gasometro_m <= self.va1_m < self.gasometro_m, "va1_m",
             ">= pipe_end_gasometro_m and < gasometro_m (m)")
        need(self.fazenda_m < self.va2_m <= self.pipe_end_fazenda_m, "va2_m",
             "> fazenda_m and <= pipe_end_fazenda_m (m)")
        need(self.pipe_end_gasometro_m < self.maintenance_m < self.pipe_end_fazenda_m, "maintenance_m",
             "inside the pipe (m)")
        need(self.ramp_end_m - self.ramp_start_m > 2.0 * self.transition_m, "ramp_end_m",
             "> ramp_start_m + 2 transition_m (m)")
        need(self.curve_end_m - self.curve_start_m > 2.0 * self.transition_m, "curve_end_m",
             "> curve_start_m + 2 transition_m (m)")


@dataclass(frozen=True)
class GasParams(_Section):
    """Air and environment.

    gas_constant_jpkgk: R [J/(kg K)] (286.9); heat_capacity_ratio: k [-] (1.4);
    temperature_k: T [K] (293.2); atmospheric_pressure_pa: p_atm [Pa] (101325);
    air_density_kgpm3: rho for the external drag [kg/m^3] (1.2); gravity_mps2: g [m/s^2].
    """

    _name = "gas"
    gas_constant_jpkgk: float = _p(286.9, 0.0, unit="J/(kg K)")
    heat_capacity_ratio: float = _p(1.4, 1.0, 2.0)
    temperature_k: float = _p(293.2, 0.0, unit="K")
    atmospheric_pressure_pa: float = _p(101325.0, 0.0, unit="Pa", typical=(5.0e4, 1.1e5))
    air_density_kgpm3: float = _p(1.2, 0.0, unit="kg/m^3")
    gravity_mps2: float = _p(9.81, 0.0, lo_open=False, unit="m/s^2")


@dataclass(frozen=True)
class ActuatorParams(_Section):
    """Actuator dynamics (model/actuators.py; not in the paper: its plant applies every command at
    once). The plant's valve, blower and brake inputs are set-points; these are the positioners,
    the blower's drive and the brake cylinders between the set-point and the physical value.
    Defaults and their sources: docs/model-notes.md (Aeromovel §13).

    enabled: 1 = the actuators below; 0 = the paper's ideal actuators (each set-point applied as the
        physical value; the actuator states then stay at their initial values) [-]. The default
        here is 0, so that ``AeromovelParams()`` is the paper's plant; both graphs' params
        (config/porto_alegre.yaml, read by the closed loop too) set 1.
    vp_stroke_time_s: full-stroke time 0 -> 1 of Vp1, Vp2 at the positioner's rate limit [s].
    va_stroke_time_s: the same for the atmospheric valves Va1, Va2 [s].
    ppu_stroke_time_s: the same for the PPU's four flow-directional valves [s].
    valve_lag_s: first-order time constant of positioner + actuator below the rate limit [s].
    valve_deadband: half-width of the positioner's deadband, a fraction of the stroke [-]; set-points
        within twice of an end drive the valve onto its end stop (tight shut-off / full open).
    valve_transition: width of the smooth deadband edges and end stops, a fraction of the stroke [-].
    blower_inertia_kgm2: J, impeller + coupling + motor rotor [kg m^2].
    blower_ramp_s: the drive's acceleration ramp, 0 -> omega_max (blower.omega_max_radps) [s].
    blower_speed_lag_s: time constant of the drive's speed loop below the ramp [s].
    blower_torque_max_nm: the drive's torque (current) limit [N m].
    blower_power_max_w: the motor's power limit (rated shaft power) [W].
    brake_rise_time_s: time of the brake cylinders' pressure rate limit from 0 to
        brake.max_pressure_pa [s].
    brake_lag_s: first-order time constant of the brake cylinders below the rate limit [s].
    initial_openings: valve positions at t = 0, in the order Vp1, Vp2, Va1, Va2, PPU valves 1-4 [-]
        (default: the paper's test start, Va1 open and the PPU in pull: valves 2 and 3 open).
    initial_blower_speed_radps: blower speed at t = 0 [rad/s] (the paper: "each test starts with the
        PPU fan already operating at a constant velocity of 126 rad/s").
    """

    _name = "actuators"
    enabled: int = _p(0, 0, 1, lo_open=False, integer=True)
    vp_stroke_time_s: float = _p(3.0, 0.05, 120.0, unit="s")
    va_stroke_time_s: float = _p(3.0, 0.05, 120.0, unit="s")
    ppu_stroke_time_s: float = _p(3.0, 0.05, 120.0, unit="s")
    valve_lag_s: float = _p(0.2, 0.01, 10.0, unit="s")
    valve_deadband: float = _p(0.005, 0.0, 0.05, unit="")
    valve_transition: float = _p(0.001, 0.0, 0.01, unit="")
    blower_inertia_kgm2: float = _p(500.0, 0.0, 1e5, unit="kg m^2")
    blower_ramp_s: float = _p(40.0, 0.1, 150.0, unit="s")
    blower_speed_lag_s: float = _p(0.5, 0.01, 10.0, unit="s")
    blower_torque_max_nm: float = _p(3200.0, 0.0, 1e6, unit="N m")
    blower_power_max_w: float = _p(4.0e5, 0.0, 1e8, unit="W")
    brake_rise_time_s: float = _p(0.6, 0.01, 30.0, unit="s")
    brake_lag_s: float = _p(0.1, 0.005, 10.0, unit="s")
    initial_openings: tuple = _p((0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0), None, array=True)
    initial_blower_speed_radps: float = _p(126.0, 0.0, 1e4, lo_open=False, unit="rad/s")

    def _check(self):
        if len(self.initial_openings) != N_VALVES or not all(0.0 <= u <= 1.0 for u in self.initial_openings):
            raise ParameterError("actuators.initial_openings", list(self.initial_openings),
                                 f"{N_VALVES} openings 0..1 (Vp1, Vp2, Va1, Va2, PPU valves 1-4)")
        if self.valve_deadband > 0.0:
            require_order("actuators.valve_transition", self.valve_transition, "<",
                          "actuators.valve_deadband", self.valve_deadband,
                          why=" (a deadband narrower than its edges is no deadband)")


SUBSYSTEMS = {
    "vehicle": VehicleParams, "adhesion": AdhesionParams, "brake": BrakeParams,
    "chambers": ChamberParams, "ppu": PpuParams, "blower": BlowerParams, "valves": ValveParams,
    "leakage": LeakageParams, "line": LineParams, "gas": GasParams, "actuators": ActuatorParams,
}


@dataclass(frozen=True)
class AeromovelParams:
    """All plant parameters (defaults: Porto Alegre). ``from_dict(nested)`` / ``to_dict()``."""

    vehicle: VehicleParams = field(default_factory=VehicleParams)
    adhesion: AdhesionParams = field(default_factory=AdhesionParams)
    brake: BrakeParams = field(default_factory=BrakeParams)
    chambers: ChamberParams = field(default_factory=ChamberParams)
    ppu: PpuParams = field(default_factory=PpuParams)
    blower: BlowerParams = field(default_factory=BlowerParams)
    valves: ValveParams = field(default_factory=ValveParams)
    leakage: LeakageParams = field(default_factory=LeakageParams)
    line: LineParams = field(default_factory=LineParams)
    gas: GasParams = field(default_factory=GasParams)
    actuators: ActuatorParams = field(default_factory=ActuatorParams)

    def __post_init__(self):
        for name, cls in SUBSYSTEMS.items():
            if not isinstance(getattr(self, name), cls):
                raise ParameterError(name, getattr(self, name), f"a {cls.__name__}")
        a = self.actuators
        if a.initial_blower_speed_radps > self.blower.omega_max_radps:
            raise ParameterError("actuators.initial_blower_speed_radps", a.initial_blower_speed_radps,
                                 f"<= blower.omega_max_radps = {self.blower.omega_max_radps:g} rad/s")
        if a.enabled:
            from .actuators import check_drive    # the drive against the blower (actuators.py)
            check_drive(self)

    @classmethod
    def from_dict(cls, d=None) -> "AeromovelParams":
        """Nested dict {subsystem: {field: value}} (missing keys keep defaults; unknown keys raise).

        Dotted flat keys (``{"vehicle.mass_kg": 5620.0}``) are accepted too.
        """
        nested = {}
        for k, v in dict(d or {}).items():
            if isinstance(k, str) and "." in k:
                sect, _, sub = k.partition(".")
                nested.setdefault(sect, {})[sub] = v
            else:
                if isinstance(v, dict):
                    nested.setdefault(k, {}).update(v)
                else:
                    nested[k] = v
        kw = {}
        for k, v in nested.items():
            if k not in SUBSYSTEMS:
                raise ParameterError(k, v, "a known section: " + ", ".join(SUBSYSTEMS))
            if not isinstance(v, dict):
                raise ParameterError(k, v, f"a mapping of the '{k}' parameters")
            kw[k] = SUBSYSTEMS[k].from_dict(v)
        return cls(**kw)

    def to_dict(self) -> dict:
        return {name: getattr(self, name).to_dict() for name in SUBSYSTEMS}

    def replace(self, **dotted) -> "AeromovelParams":
        """A copy with some values changed, by dotted or double-underscore name:
        ``p.replace(**{"vehicle.mass_kg": 5620.0})`` or ``p.replace(vehicle__mass_kg=5620.0)``."""
        d = self.to_dict()
        for k, v in dotted.items():
            sect, _, sub = k.replace("__", ".").partition(".")
            if sect not in d or sub not in d[sect]:
                raise ParameterError(k.replace("__", "."), v, "a known parameter")
            d[sect][sub] = v
        return AeromovelParams.from_dict(d)
