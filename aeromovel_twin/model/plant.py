"""The assembled Aeromovel plant: eqs. (1)-(7) and (10)-(22) of the paper on the Porto Alegre line.

State: ``state.STATE`` (the one table of order, names, units, tolerances and initial values;
``S`` indexes it: x_m, v_mps, w_truck1_radps, w_truck2_radps, p1al_pa, p2al_pa, p_maint_pa, p0_pa,
pm1_pa, p01_pa, then the actuators: the travels of Vp1, Vp2, Va1, Va2 and the PPU's four
directional valves, the blower's speed and the brake cylinders' pressure, actuators.py).

Chamber 1 is the Gasometro side of the vehicle in both directions; the PPU junction (Vp1) and the
maintenance branch belong to the chamber on their side of the vehicle, passing from one to the other
over ``line.junction_band_m`` as the pistons cross them (this replaces the paper's direction-wise dead
volumes; docs/model-notes.md, Aeromovel §6).

Inputs (``Inputs``): set-points (DESIGN.md: a command is a set-point, never the physical value):
vp1, vp2, va1, va2 openings 0..1; ppu_mode (the set-points 0/1 of the PPU's four directional
valves); blower_speed_radps; brake_pressure_pa (same pressure on all callipers). With
``actuators.enabled`` 1 (both graphs' params) the valve positioners, the blower's drive and the
brake cylinders (actuators.py, (A5)-(A12)) stand between them and the physical values; with 0
(the dataclass default: the paper's plant) the plant applies them as the paper does. vp2 has no effect on the Porto Alegre line (one PPU, one
power valve Vp1). The seal friction and the leak areas follow the seal table along the line
(seals.py, (S1)-(S4); flat by default).

Assembly: the model (``model``) calls one module per subsystem (vehicle, adhesion, brake,
chambers, valves, ppu, blower, leakage, line, seals, actuators), each function with its equation number; editing a
subsystem function changes the plant (the one-line balances (1), (12), (14)-(17) are written there).
Speed: ``model`` and the subsystem functions are compiled with numba (``twin_numerics.jit``; the
same source runs as Python without it); the parameters are compiled once into a ``CompiledPlant``
(``compile_constants``: the ``PlantConstants`` NamedTuple, every constant named once, and the same
values as the numpy record the model reads by name) and the inputs into a tuple (``input_tuple``).
``rhs`` accepts the dataclasses too (compiling them on the fly, slower: no cache). The state order
is ``state.STATE``'s; the equations read and write x by ``state.S``. PlantSimulator integrates
``model`` with the one compiled loop of ``twin_numerics.stepper``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twin_numerics.jit import ENABLED as jit_enabled
from twin_numerics.jit import jit

from .actuators import brake_rate, clip01, drive_torque, load_torque, valve_rate
from .adhesion import adhesion_force, creep, eps_gain, falling_adhesion_force
from .blower import blower_flow, blower_power
from .brake import brake_torque, wheel_accel
from .chambers import entrance_pressure, head_loss_gain
from .leakage import orifice_constants, orifice_flow
from .line import curvature_max, junction_share, slope_sin_max, smooth_box
from .params import SEAL_TABLE_MAX, AeromovelParams
from .ppu import MODES, ppu_valve_openings
from .seals import leak_integral, seal_factor, table_arrays
from .state import STATE_NAMES, S, initial_state
from .valves import shared_valve_flow, valve_flow
from .vehicle import buffer_force, curve_force, drag_force, seal_friction

__all__ = ["STATE_NAMES", "S", "Inputs", "sanitize_inputs", "initial_state", "rhs", "outputs",
           "rhs_and_outputs", "PlantConstants", "CompiledPlant",
           "compile_constants", "input_tuple", "flows", "OUTPUT_NAMES"]


@dataclass(frozen=True)
class Inputs:
    """Plant inputs: set-points, held constant over a controller tick.

    vp1, vp2, va1, va2: valve opening set-points [0..1]; ppu_mode: 'push' | 'pull' | 'push_pull' |
    'off'; blower_speed_radps: blower speed set-point [rad/s]; brake_pressure_pa: brake pressure
    set-point [Pa]. (With ``actuators.enabled`` 0: the physical values themselves.)
    """

    vp1: float = 0.0
    vp2: float = 0.0
    va1: float = 0.0
    va2: float = 0.0
    ppu_mode: str = "off"
    blower_speed_radps: float = 0.0
    brake_pressure_pa: float = 0.0


_FIELDS = ("vp1", "vp2", "va1", "va2", "blower_speed_radps", "brake_pressure_pa")


def sanitize_inputs(inputs, p: AeromovelParams, previous: Inputs | None = None):
    """Clamp out-of-range inputs, reject non-finite ones and unknown modes (keep ``previous``).

    ``inputs`` may be an Inputs or a dict with its keys (missing keys keep ``previous``).
    Returns (Inputs, list of one-line warning strings).
    """
    prev = previous if previous is not None else Inputs()
    if isinstance(inputs, Inputs):
        d = {f: getattr(inputs, f) for f in _FIELDS + ("ppu_mode",)}
    else:
        d = dict(inputs)
    warnings = []
    out = {}
    limits = {"vp1": (0.0, 1.0, ""), "vp2": (0.0, 1.0, ""), "va1": (0.0, 1.0, ""),
              "va2": (0.0, 1.0, ""),
              "blower_speed_radps": (0.0, p.blower.omega_max_radps, " rad/s"),
              "brake_pressure_pa": (0.0, p.brake.max_pressure_pa, " Pa")}
    for k, v in d.items():
        if k == "ppu_mode":
            continue
        if k not in limits:
            warnings.append(f"unknown input '{k}' ignored")
    for k, (lo, hi, unit) in limits.items():
        v = d.get(k, getattr(prev, k))
        try:
            fv = float(v)
        except (TypeError, ValueError):
            warnings.append(f"input {k} = {v!r} is not a number: kept {getattr(prev, k)!r}")
            out[k] = getattr(prev, k)
            continue
        if not math.isfinite(fv):
            warnings.append(f"input {k} = {fv!r} is not finite: kept {getattr(prev, k)!r}")
            out[k] = getattr(prev, k)
            continue
        if fv < lo or fv > hi:
            c = min(max(fv, lo), hi)
            warnings.append(f"input {k} = {fv:g} out of range [{lo:g}, {hi:g}]{unit}: clamped to {c:g}")
            fv = c
        out[k] = fv
    mode = d.get("ppu_mode", prev.ppu_mode)
    if mode not in MODES:
        warnings.append(f"input ppu_mode = {mode!r} unknown (accepted {', '.join(MODES)}): "
                        f"kept {prev.ppu_mode!r}")
        mode = prev.ppu_mode
    elif mode == "push_pull":
        warnings.append("input ppu_mode = 'push_pull' needs two PPUs; the Porto Alegre line has one: "
                        f"kept {prev.ppu_mode!r}")
        mode = prev.ppu_mode
    out["ppu_mode"] = mode
    return Inputs(**out), warnings


def input_tuple(u: Inputs):
    """The flat input tuple rhs uses: (vp1, vp2, va1, va2, u1, u2, u3, u4, omega, p_br)."""
    mode = u.ppu_mode if u.ppu_mode in ("push", "pull", "off") else "off"
    u1, u2, u3, u4 = ppu_valve_openings(mode)
    return (float(u.vp1), float(u.vp2), float(u.va1), float(u.va2), u1, u2, u3, u4,
            float(u.blower_speed_radps), float(u.brake_pressure_pa))


class PlantConstants(NamedTuple):
    """Every constant the plant's equations use, named once (SI units; built by
    ``compile_constants`` from the parameters by keyword, read by name in ``model``). Adding
    a constant: a field here, its value in ``compile_constants``, its use in ``model``."""

    # vehicle (1), (7), end buffers
    A: float            # pipe cross-section [m^2]
    A_al: float         # piston area [m^2]
    A_eq: float         # frontal area for the drag [m^2]
    m: float            # vehicle mass [kg]
    c_drag: float       # drag coefficient [-]
    v_air: float        # wind speed along -x [m/s]
    rho_air: float      # outside air density [kg/m^3]
    f_seal_gf: float    # seal Coulomb friction, x' > 0 [N]
    f_seal_fg: float    # seal Coulomb friction, x' < 0 [N]
    b_seal: float       # seal viscous friction [N s/m]
    v_stiction: float   # band of the regularised Coulomb sign [m/s]
    buf_len: float      # end buffer length [m]
    buf_k: float        # end buffer stiffness [N/m]
    buf_c: float        # end buffer damping per metre of penetration [N s/m^2]
    # wheels (2)-(5)
    r_w: float          # wheel radius [m]
    J_w: float          # wheel inertia [kg m^2]
    c_wh: float         # wheel viscous friction [N m s/rad]
    n_half: int         # wheels per truck [-]
    W: float            # load per wheel [N]
    mu: float           # wheel-rail friction coefficient [-]
    k_eps: float        # creep gain of (3) [-]
    v_reg: float        # floor of the creep denominator [m/s]
    fric_A: float       # Polach's falling friction (P): A [-] (1 = the paper's constant mu)
    fric_B: float       # Polach's falling friction (P): B [s/m]
    # brake (6)
    br_mu_e: float      # disc Coulomb coefficient [-]
    br_mu_v: float      # disc viscous coefficient [s/rad]
    br_Ar: float        # A_br r_br [m^3]
    w_stiction: float   # band of the regularised sgn(w) [rad/s]
    # chambers (10)-(14) and gas
    hl_k: float         # f / (2 D R T) of (11), (13) [s^2/m^3]
    L_min: float        # floor of a chamber length [m]
    RT: float           # R T [J/kg]
    RkT: float          # R k T [J/kg]
    k: float            # heat capacity ratio [-]
    p_atm: float        # atmospheric pressure [Pa]
    g: float            # gravity [m/s^2]
    # line
    x_end_g: float      # closed pipe end, Gasometro side [m]
    x_end_f: float      # closed pipe end, Fazenda side [m]
    x_ppu: float        # PPU junction (Vp1) [m]
    x_mt: float         # maintenance junction [m]
    band: float         # junction band [m]
    V_mt: float         # maintenance volume [m^3]
    x_va1: float        # atmospheric valve Va1 [m]
    x_va2: float        # atmospheric valve Va2 [m]
    ramp0: float        # ramp start [m]
    ramp1: float        # ramp end [m]
    tr: float           # transition length of ramp and curve [m]
    sin_max: float      # sin(phi_z) on the ramp [-]
    curve0: float       # curve start [m]
    curve1: float       # curve end [m]
    kappa_max: float    # 1 / r_cv on the curve [1/m]
    # PPU (15)-(17)
    V0: float           # blower outlet volume [m^3]
    Vm1: float          # blower inlet volume [m^3]
    V01: float          # distribution volume [m^3]
    # blower (18)
    m_max: float        # free delivery at w_max [kg/s]
    p_max: float        # largest pressure rise at w_max [Pa]
    w_max: float        # blower speed of the curve [rad/s]
    rho_blow: float     # reference density [kg/m^3]
    eta: float          # efficiency [-]
    # valves (19)
    k_vp: float         # Vp1 full-open gain [kg/(s Pa^0.5)]
    k_va: float         # Va1, Va2 [kg/(s Pa^0.5)]
    k_ppu: float        # PPU directional valves [kg/(s Pa^0.5)]
    k_j: float          # open junctions [kg/(s Pa^0.5)]
    dlt: float          # reg_root band [Pa]
    # leakages (3.4)
    a_leak: float       # Cd A_leak between the chambers [m^2]
    gap: float          # Cd esp_seal, per metre of chamber [m]
    c_sub: float        # orifice constants (leakage.orifice_constants)
    c_ch: float
    r_crit: float
    inv_k: float
    dlt_lk: float       # band of the orifice root [-]
    # seals along the line (seals.py (S1)-(S4)): n knots, positions, factors, leak integral
    seal_n: float       # number of knots [-] (a whole number)
    seal_x: tuple       # knot positions [m] (SEAL_TABLE_MAX, padded)
    seal_f: tuple       # friction factors [-]
    seal_l: tuple       # leak-area factors [-]
    seal_c: tuple       # integral of the leak factor from seal_x[0] to each knot [m]
    # actuators (actuators.py (A5)-(A12))
    act_on: float       # 1: actuator states; 0: set-points applied as the physical values
    r_vp: float         # Vp1, Vp2 rate limit = 1 / stroke time [1/s]
    r_va: float         # Va1, Va2 [1/s]
    r_ppu: float        # PPU directional valves [1/s]
    tau_v: float        # positioner lag [s]
    db_v: float         # positioner deadband [-]
    w_v: float          # its transition width and that of the end stops [-]
    J_bl: float         # blower rotor inertia [kg m^2]
    alpha_bl: float     # drive ramp [rad/s^2]
    tau_bl: float       # drive speed loop [s]
    T_bl: float         # drive torque limit [N m]
    P_bl: float         # motor power limit [W]
    r_br: float         # brake pressure rate limit [Pa/s]
    tau_br: float       # brake cylinder lag [s]


#: PlantConstants as a numpy record (float64; n_half and seal_n are whole numbers; the seal table's
#: fields are arrays of SEAL_TABLE_MAX)
_ARRAY_FIELDS = ("seal_x", "seal_f", "seal_l", "seal_c")
CONSTANTS_DTYPE = np.dtype([(name, np.float64, (SEAL_TABLE_MAX,)) if name in _ARRAY_FIELDS
                            else (name, np.float64) for name in PlantConstants._fields])


def compile_constants(p: AeromovelParams) -> "CompiledPlant":
    """The compiled plant for rhs/outputs: the PlantConstants of ``p`` (units as in the
    dataclasses) and the model bound to them. Compile once and pass the result to rhs/outputs in a
    loop (PlantSimulator does); there is no cache."""
    v, ad, br, ch, pu, bl, va, lk, ln, gs, ac = (p.vehicle, p.adhesion, p.brake, p.chambers, p.ppu,
                                                 p.blower, p.valves, p.leakage, p.line, p.gas,
                                                 p.actuators)
    seal_n, seal_x, seal_f, seal_l, seal_c = table_arrays(ln)
    R, k, T = gs.gas_constant_jpkgk, gs.heat_capacity_ratio, gs.temperature_k
    g = gs.gravity_mps2
    W = v.mass_kg * g / v.n_wheels                       # load per wheel as a force [N] (2), (3)
    mu = ad.friction_coefficient
    c_sub, c_ch, r_crit, inv_k = orifice_constants(R, k, T)
    return CompiledPlant(PlantConstants(
        A=ch.pipe_area_m2, A_al=v.piston_area_m2, A_eq=v.frontal_area_m2, m=v.mass_kg,
        c_drag=v.drag_coefficient, v_air=v.wind_speed_mps, rho_air=gs.air_density_kgpm3,
        f_seal_gf=v.seal_coulomb_gf_n, f_seal_fg=v.seal_coulomb_fg_n, b_seal=v.seal_viscous_nspm,
        v_stiction=v.stiction_speed_mps,
        buf_len=v.buffer_length_m, buf_k=v.buffer_stiffness_npm,
        buf_c=v.buffer_damping_nspm / v.buffer_length_m,
        r_w=v.wheel_radius_m, J_w=v.wheel_inertia_kgm2, c_wh=v.wheel_viscous_nmspr,
        n_half=v.n_wheels // 2, W=W, mu=mu,
        k_eps=eps_gain(ad.shear_modulus_pa, ad.half_axis_a_m, ad.half_axis_b_m, ad.kalker_c11, W, mu),
        v_reg=ad.slip_speed_reg_mps,
        fric_A=ad.falling_friction_ratio, fric_B=ad.falling_friction_decay_spm,
        br_mu_e=br.disc_coulomb_coefficient, br_mu_v=br.disc_viscous_coefficient_spr,
        br_Ar=br.piston_area_m2 * br.calliper_radius_m, w_stiction=br.stiction_speed_radps,
        hl_k=head_loss_gain(ch.friction_factor, ch.hydraulic_diameter_m, R, T),
        L_min=ch.min_length_m, RT=R * T, RkT=R * k * T, k=k,
        p_atm=gs.atmospheric_pressure_pa, g=g,
        x_end_g=ln.pipe_end_gasometro_m, x_end_f=ln.pipe_end_fazenda_m, x_ppu=ln.ppu_m,
        x_mt=ln.maintenance_m, band=ln.junction_band_m, V_mt=ln.maintenance_volume_m3,
        x_va1=ln.va1_m, x_va2=ln.va2_m,
        ramp0=ln.ramp_start_m, ramp1=ln.ramp_end_m, tr=ln.transition_m, sin_max=slope_sin_max(ln),
        curve0=ln.curve_start_m, curve1=ln.curve_end_m, kappa_max=curvature_max(ln),
        V0=pu.outlet_volume_m3, Vm1=pu.inlet_volume_m3, V01=pu.distribution_volume_m3,
        m_max=bl.mass_flow_max_kgps, p_max=bl.pressure_max_pa, w_max=bl.omega_max_radps,
        rho_blow=bl.reference_density_kgpm3, eta=bl.efficiency,
        k_vp=va.vp_k_qm, k_va=va.va_k_qm, k_ppu=va.ppu_k_qm, k_j=va.junction_k_qm,
        dlt=va.regularisation_pa,
        a_leak=lk.discharge_coefficient * lk.piston_leak_area_m2,
        gap=lk.discharge_coefficient * lk.seal_gap_m,
        c_sub=c_sub, c_ch=c_ch, r_crit=r_crit, inv_k=inv_k, dlt_lk=lk.regularisation,
        seal_n=float(seal_n), seal_x=seal_x, seal_f=seal_f, seal_l=seal_l, seal_c=seal_c,
        act_on=float(ac.enabled), r_vp=1.0 / ac.vp_stroke_time_s, r_va=1.0 / ac.va_stroke_time_s,
        r_ppu=1.0 / ac.ppu_stroke_time_s, tau_v=ac.valve_lag_s, db_v=ac.valve_deadband,
        w_v=ac.valve_transition, J_bl=ac.blower_inertia_kgm2,
        alpha_bl=bl.omega_max_radps / ac.blower_ramp_s, tau_bl=ac.blower_speed_lag_s,
        T_bl=ac.blower_torque_max_nm, P_bl=ac.blower_power_max_w,
        r_br=br.max_pressure_pa / ac.brake_rise_time_s, tau_br=ac.brake_lag_s,
    ))


class CompiledPlant:
    """The compiled plant: ``constants`` (PlantConstants, also readable as attributes: ``c.m``) and
    ``core(x, U, detail)``, the model at those constants (``model``). What ``compile_constants``
    returns and rhs/outputs take in a loop; equal when the constants are."""

    __slots__ = ("constants", "record")

    def __init__(self, constants: PlantConstants):
        self.constants = constants
        #: what ``model`` reads as C[0]: with numba the same constants as a one-element numpy
        #: record array (numba takes an array ~20x faster than a 70-field tuple), as Python the
        #: NamedTuple itself
        self.record = (np.array([tuple(tuple(map(float, v)) if isinstance(v, tuple) else float(v)
                                       for v in constants)], dtype=CONSTANTS_DTYPE)
                       if jit_enabled else (constants,))

    def __getattr__(self, name):
        return getattr(self.constants, name)

    def __eq__(self, other):
        return isinstance(other, CompiledPlant) and other.constants == self.constants

    __hash__ = None

    def __repr__(self):
        return f"CompiledPlant({self.constants!r})"

    def core(self, x, U, detail):
        """dx/dt (list, state order) and, if ``detail``, the outputs dict; x in state order
        (sequence of floats), U the input tuple."""
        if not detail:
            return derivative(_as_state(x), _as_input(U), self.record).tolist()
        d, o = model(_as_state(x), _as_input(U), self.record)
        return d.tolist(), outputs_dict(o)


def _as_state(x):
    return np.asarray(x, dtype=np.float64)


def _as_input(U):
    return tuple([float(v) for v in U])


# state indices (state.S), constants of the compiled model
iX, iV, iW1, iW2, iP1AL, iP2AL, iPMT, iP0, iPM1, iP01 = (
    int(S.X), int(S.V), int(S.W1), int(S.W2), int(S.P1AL), int(S.P2AL), int(S.PMT),
    int(S.P0), int(S.PM1), int(S.P01))
iZVP1, iZVP2, iZVA1, iZVA2, iZU1, iZU2, iZU3, iZU4, iWBL, iPBR = (
    int(S.ZVP1), int(S.ZVP2), int(S.ZVA1), int(S.ZVA2), int(S.ZU1), int(S.ZU2), int(S.ZU3),
    int(S.ZU4), int(S.WBL), int(S.PBR))
N_STATE = len(S)

#: the entries of the model's outputs tuple, in order: (key, count); count 2 is a per-truck list
_OUT_LAYOUT = (
    ("position_m", 1), ("speed_mps", 1), ("acceleration_mps2", 1),
    ("p1al_pa", 1), ("p2al_pa", 1), ("p1_pa", 1), ("p2_pa", 1), ("p_va1_pa", 1), ("p_va2_pa", 1),
    ("maintenance_pa", 1),
    ("ppu_outlet_pa", 1), ("ppu_inlet_pa", 1), ("ppu_distribution_pa", 1),
    ("blower_mass_flow_kgps", 1), ("blower_power_w", 1),
    ("wheel_speed_radps", 2), ("slip", 2), ("brake_pressure_pa", 1),
    ("chamber1_volume_m3", 1), ("chamber2_volume_m3", 1),
    ("m_vp1_kgps", 1), ("m_vp1_ch1_kgps", 1), ("m_vp1_ch2_kgps", 1),
    ("m_va1_kgps", 1), ("m_va2_kgps", 1),
    ("m_v1_kgps", 1), ("m_v2_kgps", 1), ("m_v3_kgps", 1), ("m_v4_kgps", 1),
    ("m_leak12_kgps", 1), ("m_atm1_kgps", 1), ("m_atm2_kgps", 1),
    ("m_maint_ch1_kgps", 1), ("m_maint_ch2_kgps", 1),
    ("m1_kgps", 1), ("m2_kgps", 1),
    ("pressure_force_n", 1), ("seal_force_n", 1), ("drag_force_n", 1),
    ("adhesion_force_n", 1), ("curve_force_n", 1), ("buffer_force_n", 1),
    ("gravity_force_n", 1), ("brake_torque_nm", 2),
    ("sin_slope", 1), ("curvature_1pm", 1),
    # actuators (actuators.py): the physical values (= the set-points with actuators.enabled 0)
    ("vp1_position", 1), ("vp2_position", 1), ("va1_position", 1), ("va2_position", 1),
    ("ppu_v1_position", 1), ("ppu_v2_position", 1), ("ppu_v3_position", 1), ("ppu_v4_position", 1),
    ("blower_speed_radps", 1), ("blower_motor_torque_nm", 1), ("blower_load_torque_nm", 1),
    ("blower_drive_power_w", 1),
    # the seal table at the vehicle (seals.py)
    ("seal_friction_factor", 1), ("seal_leak_factor", 1),
)


_N_OUT = sum(n for _, n in _OUT_LAYOUT)
# per entry of the tuple: its key (each key of a per-truck pair twice), and where the pairs start
_TUPLE_KEYS = tuple(key for key, n in _OUT_LAYOUT for _ in range(n))
_PAIRS = tuple((key, sum(m for _, m in _OUT_LAYOUT[:i])) for i, (key, n) in enumerate(_OUT_LAYOUT)
               if n == 2)
#: each output's place in the model's outputs tuple (a per-truck pair: its first value's)
OUTPUT_INDEX = {key: sum(m for _, m in _OUT_LAYOUT[:i]) for i, (key, n) in enumerate(_OUT_LAYOUT)}


def outputs_dict(o):
    """The outputs dict of the model's outputs tuple (``_OUT_LAYOUT``)."""
    if len(o) != _N_OUT:
        raise AssertionError(f"plant.model returned {len(o)} outputs: _OUT_LAYOUT has {_N_OUT}")
    out = dict(zip(_TUPLE_KEYS, o))      # a pair's key gets its second value here ...
    for key, i in _PAIRS:
        out[key] = [o[i], o[i + 1]]      # ... and both here
    return out


def model(x, U, C):
    """The plant's equations: (dx/dt as a float64 array in state order, the outputs tuple in the
    order of ``_OUT_LAYOUT``) at state x (float64 array, ``state.STATE`` order), input tuple U
    (``input_tuple``: 10 floats, set-points) and the constants C (``CompiledPlant.record``: fields of
    ``PlantConstants``). One module per subsystem, equations by number; compiled with numba
    (twin_numerics.jit) where it is there."""
    c = C[0]
    falling = c.fric_A < 1.0 and c.fric_B > 0.0    # (P) on; otherwise (2) exactly as printed
    seal_n = int(c.seal_n)
    act_on = c.act_on > 0.5

    xp = x[iX]
    v = x[iV]
    w1 = x[iW1]
    w2 = x[iW2]
    p1al = x[iP1AL]
    p2al = x[iP2AL]
    pmt = x[iPMT]
    p0 = x[iP0]
    pin = x[iPM1]
    pdist = x[iP01]
    vp1_sp, vp2_sp, va1_sp, va2_sp, u1_sp, u2_sp, u3_sp, u4_sp, omega_sp, pbr_sp = U
    # --- actuators (actuators.py): the physical openings (A7), blower speed, brake pressure
    if act_on:
        vp1 = clip01(x[iZVP1], c.w_v)
        vp2 = clip01(x[iZVP2], c.w_v)
        va1 = clip01(x[iZVA1], c.w_v)
        va2 = clip01(x[iZVA2], c.w_v)
        u1 = clip01(x[iZU1], c.w_v)
        u2 = clip01(x[iZU2], c.w_v)
        u3 = clip01(x[iZU3], c.w_v)
        u4 = clip01(x[iZU4], c.w_v)
        omega = x[iWBL]
        pbr = x[iPBR]
    else:       # the paper: each set-point is the physical value
        vp1, vp2, va1, va2, u1, u2, u3, u4, omega, pbr = U
    # --- seals at the vehicle (seals.py (S1)): friction and leak-area factors
    f_seal = seal_factor(xp, seal_n, c.seal_x, c.seal_f)
    f_leak = seal_factor(xp, seal_n, c.seal_x, c.seal_l)

    # --- chambers: lengths (floored, V > 0), end buffers (vehicle.py), (11), (13) entrance
    F_buf = buffer_force(xp, v, c.x_end_g, c.x_end_f, c.buf_len, c.buf_k, c.buf_c)
    L1 = xp - c.x_end_g
    if L1 < c.L_min:
        L1 = c.L_min
    L2 = c.x_end_f - xp
    if L2 < c.L_min:
        L2 = c.L_min
    V1 = c.A * L1
    V2 = c.A * L2
    vv = v * abs(v)
    # (11), (13) over the length of moving air between a port and the piston
    # (docs/model-notes.md, Aeromovel §2): the PPU junction's distance to the piston on its own
    # side (0 on the other side: there the point of the chamber closest to the PPU is the
    # piston face), and each atmospheric valve's distance to the piston (Va1 chamber 1, Va2 2).
    d_ppu = xp - c.x_ppu
    if d_ppu > 0.0:
        p1 = entrance_pressure(p1al, d_ppu, vv, c.hl_k)    # (11) junction behind, chamber 1
        p2 = p2al
    else:
        p1 = p1al
        p2 = entrance_pressure(p2al, d_ppu, vv, c.hl_k)    # (13) junction ahead (d_ppu <= 0)
    d_va = xp - c.x_va1
    pa1 = entrance_pressure(p1al, d_va, vv, c.hl_k) if d_va > 0.0 else p1al   # (11) at Va1
    d_va = xp - c.x_va2
    pa2 = entrance_pressure(p2al, d_va, vv, c.hl_k) if d_va < 0.0 else p2al   # (13) at Va2

    # --- valves (19): Vp1 into whichever chamber holds the PPU junction (shared over the
    # band, line.junction_share), Va1 (chamber 1), Va2 (chamber 2)
    s_ppu = junction_share(d_ppu, c.band)
    m_vp1_1 = shared_valve_flow(c.k_vp, vp1, s_ppu, pdist, p1, c.dlt)
    m_vp1_2 = shared_valve_flow(c.k_vp, vp1, 1.0 - s_ppu, pdist, p2, c.dlt)
    m_va1 = valve_flow(c.k_va, va1, pa1, c.p_atm, c.dlt)
    m_va2 = valve_flow(c.k_va, va2, pa2, c.p_atm, c.dlt)

    # --- PPU directional valves (19) and blower (18)
    m_v1 = valve_flow(c.k_ppu, u1, c.p_atm, pin, c.dlt)
    m_v2 = valve_flow(c.k_ppu, u2, pdist, pin, c.dlt)
    m_v3 = valve_flow(c.k_ppu, u3, p0, c.p_atm, c.dlt)
    m_v4 = valve_flow(c.k_ppu, u4, p0, pdist, c.dlt)
    rho_d = (p0 if p0 > 1.0 else 1.0) / c.RT
    m_bl = blower_flow(p0 - pin, rho_d, omega, c.m_max, c.p_max, c.w_max, c.rho_blow)

    # --- leakages (section 3.4)
    # (S3) the piston leak at the vehicle; (S4) each chamber's slot leak over its length
    m_12 = orifice_flow(c.a_leak * f_leak, p1al, p2al, c.c_sub, c.c_ch, c.r_crit, c.inv_k, c.dlt_lk)
    if seal_n == 1:
        Ls1 = f_leak * L1
        Ls2 = f_leak * L2
    else:
        I_x = leak_integral(xp, seal_n, c.seal_x, c.seal_l, c.seal_c)
        Ls1 = I_x - leak_integral(c.x_end_g, seal_n, c.seal_x, c.seal_l, c.seal_c)
        Ls2 = leak_integral(c.x_end_f, seal_n, c.seal_x, c.seal_l, c.seal_c) - I_x
    m_atm1 = orifice_flow(c.gap * Ls1, p1al, c.p_atm, c.c_sub, c.c_ch, c.r_crit, c.inv_k, c.dlt_lk)
    m_atm2 = orifice_flow(c.gap * Ls2, p2al, c.p_atm, c.c_sub, c.c_ch, c.r_crit, c.inv_k, c.dlt_lk)

    # --- maintenance branch V_odesv (section 4.3), attached to the chamber on its side
    s_mt = junction_share(xp - c.x_mt, c.band)
    m_b1 = valve_flow(c.k_j, s_mt, pmt, p1al, c.dlt)     # the junction as a valve opened by s_mt
    m_b2 = valve_flow(c.k_j, 1.0 - s_mt, pmt, p2al, c.dlt)

    # --- (21), (22) net chamber flows; (12), (14) chamber pressures (chambers.py)
    m1 = m_vp1_1 - m_va1 - m_12 - m_atm1 + m_b1
    m2 = m_vp1_2 - m_va2 + m_12 - m_atm2 + m_b2
    dp1 = (-p1al * c.k * c.A * v + c.RkT * m1) / V1            # (12)
    dp2 = (p2al * c.k * c.A * v + c.RkT * m2) / V2             # (14)
    dpmt = -c.RkT * (m_b1 + m_b2) / c.V_mt                   # V_odesv, a fixed volume as (15)
    # (15)-(17) PPU volumes (ppu.py)
    dp0 = c.RkT * (m_bl - m_v3 - m_v4) / c.V0
    dpin = c.RkT * (m_v1 + m_v2 - m_bl) / c.Vm1
    dpdist = c.RkT * (m_v4 - m_v2 - m_vp1_1 - m_vp1_2) / c.V01

    # --- wheels: (4) creep, (2)-(3) adhesion, (6) brake torque, (5) wheel dynamics
    slip1 = creep(v, w1, c.r_w, c.v_reg)
    slip2 = creep(v, w2, c.r_w, c.v_reg)
    if falling:     # Polach's falling friction (P), adhesion.py; not in the paper, off by default
        F1 = falling_adhesion_force(slip1, v - w1 * c.r_w, c.W, c.mu, c.k_eps, c.fric_A, c.fric_B)
        F2 = falling_adhesion_force(slip2, v - w2 * c.r_w, c.W, c.mu, c.k_eps, c.fric_A, c.fric_B)
    else:
        F1 = adhesion_force(slip1, c.W, c.mu, c.k_eps)
        F2 = adhesion_force(slip2, c.W, c.mu, c.k_eps)
    G1 = brake_torque(w1, pbr, c.br_mu_e, c.br_mu_v, c.br_Ar, c.w_stiction)
    G2 = brake_torque(w2, pbr, c.br_mu_e, c.br_mu_v, c.br_Ar, c.w_stiction)
    dw1 = wheel_accel(w1, G1, c.c_wh, 0.0, F1, c.r_w, c.J_w)
    dw2 = wheel_accel(w2, G2, c.c_wh, 0.0, F2, c.r_w, c.J_w)
    F_adh = c.n_half * (F1 + F2)

    # --- vehicle (1) with (7) (vehicle.py); the line's slope and curvature (line.py)
    F_seal = f_seal * seal_friction(v, c.f_seal_gf, c.f_seal_fg, c.b_seal, c.v_stiction)   # (S2)
    F_drag = drag_force(v, c.v_air, c.c_drag, c.A_eq, c.rho_air)
    kap = c.kappa_max * smooth_box(xp, c.curve0, c.curve1, c.tr) if c.curve0 < xp < c.curve1 else 0.0
    F_ext = curve_force(v, c.m, c.mu, kap)
    sphi = c.sin_max * smooth_box(xp, c.ramp0, c.ramp1, c.tr) if c.ramp0 < xp < c.ramp1 else 0.0
    F_p = c.A_al * (p1al - p2al)
    acc = (F_p - F_seal - F_drag - F_adh - F_ext + F_buf) / c.m - c.g * sphi     # (1)

    d = np.empty(N_STATE)
    d[iX] = v
    d[iV] = acc
    d[iW1] = dw1
    d[iW2] = dw2
    d[iP1AL] = dp1
    d[iP2AL] = dp2
    d[iPMT] = dpmt
    d[iP0] = dp0
    d[iPM1] = dpin
    d[iP01] = dpdist
    # --- actuators: (A6) the valves, (A8)-(A11) the blower's drive, (A12) the brake cylinders
    p_shaft = (p0 - pin) * m_bl / (rho_d * c.eta)              # (A9), signed
    T_load = load_torque(p_shaft, omega)
    if act_on:
        d[iZVP1] = valve_rate(x[iZVP1], vp1_sp, c.r_vp, c.tau_v, c.db_v, c.w_v)
        d[iZVP2] = valve_rate(x[iZVP2], vp2_sp, c.r_vp, c.tau_v, c.db_v, c.w_v)
        d[iZVA1] = valve_rate(x[iZVA1], va1_sp, c.r_va, c.tau_v, c.db_v, c.w_v)
        d[iZVA2] = valve_rate(x[iZVA2], va2_sp, c.r_va, c.tau_v, c.db_v, c.w_v)
        d[iZU1] = valve_rate(x[iZU1], u1_sp, c.r_ppu, c.tau_v, c.db_v, c.w_v)
        d[iZU2] = valve_rate(x[iZU2], u2_sp, c.r_ppu, c.tau_v, c.db_v, c.w_v)
        d[iZU3] = valve_rate(x[iZU3], u3_sp, c.r_ppu, c.tau_v, c.db_v, c.w_v)
        d[iZU4] = valve_rate(x[iZU4], u4_sp, c.r_ppu, c.tau_v, c.db_v, c.w_v)
        T_m = drive_torque(omega, omega_sp, T_load, c.J_bl, c.alpha_bl, c.tau_bl, c.T_bl, c.P_bl)
        d[iWBL] = (T_m - T_load) / c.J_bl                       # (A8)
        d[iPBR] = brake_rate(pbr, pbr_sp, c.r_br, c.tau_br)   # (A12)
    else:
        T_m = T_load
        for i in range(iZVP1, N_STATE):
            d[i] = 0.0
    # the outputs, in the order of _OUT_LAYOUT (SI units; flows [kg/s] with the signs of
    # (15)-(17), (21)-(22); forces [N])
    return d, (xp, v, acc, p1al, p2al, p1, p2, pa1, pa2, pmt, p0, pin, pdist,
               m_bl, blower_power(p0 - pin, m_bl, rho_d, c.eta),
               w1, w2, slip1, slip2, pbr, V1, V2,
               m_vp1_1 + m_vp1_2, m_vp1_1, m_vp1_2, m_va1, m_va2,
               m_v1, m_v2, m_v3, m_v4, m_12, m_atm1, m_atm2, m_b1, m_b2, m1, m2,
               F_p, F_seal, F_drag, F_adh, F_ext, F_buf, c.m * c.g * sphi, G1, G2, sphi, kap,
               vp1, vp2, va1, va2, u1, u2, u3, u4, omega, T_m, T_load, T_m * omega,
               f_seal, f_leak)


model = jit(model)


def derivative(x, U, C):
    """dx/dt of ``model`` alone (its outputs are not boxed for Python: ~1 us a call from Python)."""
    return model(x, U, C)[0]


derivative = jit(derivative)


def _c_u(u, p):
    c = p if type(p) is CompiledPlant else compile_constants(p)
    U = u if type(u) is tuple else input_tuple(u)
    return c, U


def rhs(t, x, u, p):
    """dx/dt [state units/s] (list of floats). u: Inputs or input_tuple; p: AeromovelParams or
    compile_constants(p)."""
    c, U = _c_u(u, p)
    return c.core(x, U, False)


def outputs(x, u, p) -> dict:
    """Named outputs (SI units: m, m/s, m/s^2, Pa, kg/s, W, rad/s, N) at state x with input u."""
    c, U = _c_u(u, p)
    return c.core(x, U, True)[1]


def rhs_and_outputs(x, u, p):
    """(dx/dt as in ``rhs``, the ``outputs`` dict) from one evaluation of the model at x, u.
    x: sequence of floats (STATE_NAMES order)."""
    c, U = _c_u(u, p)
    return c.core(x, U, True)


def flows(x, u, p) -> dict:
    """Alias of outputs (the flow entries ``m_*_kgps`` are part of it)."""
    return outputs(x, u, p)


#: the keys of ``outputs()``, in order
OUTPUT_NAMES = tuple(key for key, _ in _OUT_LAYOUT)
