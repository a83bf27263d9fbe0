"""The assembled Aeromovel plant: eqs. (1)-(7) and (10)-(22) of the paper on the Porto Alegre line.

State (``STATE_NAMES``, SI units):

    0 x_m           vehicle position on the line, from Gasometro towards Fazenda [m]
    1 v_mps         vehicle speed dx/dt [m/s]
    2 w_truck1_radps  wheel angular speed, truck 1 (4 wheels lumped) [rad/s]
    3 w_truck2_radps  wheel angular speed, truck 2 [rad/s]
    4 p1al_pa       pressure on the piston, chamber 1 (Gasometro side) [Pa]
    5 p2al_pa       pressure on the piston, chamber 2 (Fazenda side) [Pa]
    6 p_maint_pa    pressure in the maintenance branch V_odesv [Pa]
    7 p0_pa         PPU blower outlet p_0 [Pa]
    8 pm1_pa        PPU blower inlet p_-1 [Pa]
    9 p01_pa        PPU distribution volume p_0-1 (valves 2, 4, Vp1) [Pa]

Chamber 1 is the Gasometro side of the vehicle in both directions; the PPU junction (Vp1) and the
maintenance branch belong to the chamber on their side of the vehicle, passing from one to the other
over ``line.junction_band_m`` as the pistons cross them (this replaces the paper's direction-wise dead
volumes; docs/model-notes.md, Aeromovel §6).

Inputs (``Inputs``): vp1, vp2, va1, va2 openings 0..1; ppu_mode; blower_speed_radps;
brake_pressure_pa (same pressure on all callipers). vp2 has no effect on the Porto Alegre line
(one PPU, one power valve Vp1).

Speed: ``rhs`` is pure Python floats and the math module; the parameters are compiled once into a
flat tuple (``compile_constants``) and the inputs into a tuple (``input_tuple``); ``rhs`` accepts the
dataclasses too (compiling them on the fly, slower).
"""
from __future__ import annotations

import math
from dataclasses import dataclass


from twin_numerics.regroot import reg_root

from .adhesion import adhesion_force, creep, eps_gain
from .brake import wheel_accel
from .blower import blower_flow, blower_power
from .leakage import orifice_constants, orifice_flow
from .line import LineShape, smooth_box
from .params import AeromovelParams
from .ppu import MODES, ppu_valve_openings
from .valves import valve_flow

__all__ = ["STATE_NAMES", "Inputs", "sanitize_inputs", "initial_state", "rhs", "outputs",
           "rhs_and_outputs",
           "compile_constants", "input_tuple", "flows", "OUTPUT_NAMES"]

STATE_NAMES = ("x_m", "v_mps", "w_truck1_radps", "w_truck2_radps", "p1al_pa", "p2al_pa",
               "p_maint_pa", "p0_pa", "pm1_pa", "p01_pa")


@dataclass(frozen=True)
class Inputs:
    """Plant inputs (held constant over a controller tick).

    vp1, vp2, va1, va2: valve openings [0..1]; ppu_mode: 'push' | 'pull' | 'push_pull' | 'off';
    blower_speed_radps: blower angular speed [rad/s]; brake_pressure_pa: hydraulic brake pressure [Pa].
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


_CACHE: dict = {}


def compile_constants(p: AeromovelParams):
    """The flat tuple of constants for rhs (units as in the dataclasses)."""
    key = id(p)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is p:
        return hit[1]
    v, ad, br, ch, pu, bl, va, lk, ln, gs = (p.vehicle, p.adhesion, p.brake, p.chambers, p.ppu,
                                             p.blower, p.valves, p.leakage, p.line, p.gas)
    R, k, T = gs.gas_constant_jpkgk, gs.heat_capacity_ratio, gs.temperature_k
    g = gs.gravity_mps2
    W = v.mass_kg * g / v.n_wheels                       # load per wheel as a force [N] (2), (3)
    mu = ad.friction_coefficient
    k_eps = eps_gain(ad.shear_modulus_pa, ad.half_axis_a_m, ad.half_axis_b_m, ad.kalker_c11, W, mu)
    shape = LineShape(ln)
    c_sub, c_ch, r_crit, inv_k = orifice_constants(R, k, T)
    c = (
        ch.pipe_area_m2, v.piston_area_m2, v.frontal_area_m2, v.mass_kg, v.drag_coefficient,
        v.wind_speed_mps, gs.air_density_kgpm3, v.seal_coulomb_gf_n, v.seal_coulomb_fg_n,
        v.seal_viscous_nspm, v.stiction_speed_mps,
        v.buffer_length_m, v.buffer_stiffness_npm, v.buffer_damping_nspm / v.buffer_length_m,
        v.wheel_radius_m, v.wheel_inertia_kgm2, v.wheel_viscous_nmspr, v.n_wheels // 2, W, mu, k_eps,
        ad.slip_speed_reg_mps,
        br.disc_coulomb_coefficient, br.disc_viscous_coefficient_spr,
        br.piston_area_m2 * br.calliper_radius_m, br.stiction_speed_radps,
        ch.friction_factor / (2.0 * ch.hydraulic_diameter_m * R * T), ch.min_length_m,
        R * T, R * k * T, k, gs.atmospheric_pressure_pa, g,
        ln.pipe_end_gasometro_m, ln.pipe_end_fazenda_m, ln.ppu_m, ln.maintenance_m,
        ln.junction_band_m, ln.maintenance_volume_m3,
        pu.outlet_volume_m3, pu.inlet_volume_m3, pu.distribution_volume_m3,
        bl.mass_flow_max_kgps, bl.pressure_max_pa, bl.omega_max_radps, bl.reference_density_kgpm3,
        bl.efficiency,
        va.vp_k_qm, va.va_k_qm, va.ppu_k_qm, va.junction_k_qm, va.regularisation_pa,
        lk.discharge_coefficient * lk.piston_leak_area_m2, lk.discharge_coefficient * lk.seal_gap_m,
        c_sub, c_ch, r_crit, inv_k, lk.regularisation,
        ln.ramp_start_m, ln.ramp_end_m, ln.transition_m, shape.sin_max,
        ln.curve_start_m, ln.curve_end_m, shape.kappa_max,
        ln.va1_m, ln.va2_m,
    )
    _CACHE.clear()
    _CACHE[key] = (p, c)
    return c


def _weight(dx, band):
    """Share of a junction at distance dx = x_vehicle - x_junction belonging to chamber 1 [0..1]."""
    s = dx / band + 0.5
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


def _core(x, U, c, detail):
    (A, A_al, A_eq, m, cdrag, v_air, rho_air, f_gf, f_fg, b_seal, v_s,
     b_len, b_k, b_c,
     r_w, J_w, c_wh, n_half, W, mu, k_eps, v_reg,
     br_mue, br_muv, br_Ar, w_s,
     hl_k, Lmin, RT, RkT, k, patm, g,
     xeG, xeF, x_ppu, x_mt, band, V_mt,
     V0, Vm1, V01,
     m_max, p_max, w_max, rho_blow, eta,
     k_vp, k_va, k_ppu, k_j, dlt,
     a_leak, gap, c_sub, c_ch, r_crit, inv_k, dlt_lk,
     r0, r1, tr, sin_max, cv0, cv1, kappa_max,
     x_va1, x_va2) = c
    xp, v, w1, w2, p1al, p2al, pmt, p0, pin, pdist = x
    vp1, vp2, va1, va2, u1, u2, u3, u4, omega, pbr = U

    # --- chambers: geometry, (11), (13) entrance pressures
    L1 = xp - xeG
    F_buf = 0.0
    if L1 < b_len:      # end buffer at the Gasometro pipe end (ours)
        F_buf = (b_len - L1) * (b_k - b_c * v)
    if xeF - xp < b_len:
        F_buf -= (b_len - (xeF - xp)) * (b_k + b_c * v)
    if L1 < Lmin:
        L1 = Lmin
    L2 = xeF - xp
    if L2 < Lmin:
        L2 = Lmin
    V1 = A * L1
    V2 = A * L2
    vv = v * abs(v)
    # (11), (13) over the length of moving air between a port and the piston (docs/model-notes.md,
    # Aeromovel §2): the PPU junction's distance to the piston on its own side (0 on the other side:
    # there the point of the chamber closest to the PPU is the piston face), and each atmospheric
    # valve's distance to the piston for Va1 (chamber 1) and Va2 (chamber 2).
    d_ppu = xp - x_ppu
    if d_ppu > 0.0:
        p1 = p1al * (1.0 + hl_k * d_ppu * vv)    # (11) junction behind the piston, chamber 1
        p2 = p2al
    else:
        p1 = p1al
        p2 = p2al * (1.0 + hl_k * d_ppu * vv)    # (13) junction ahead, chamber 2 (d_ppu <= 0)
    d_va = xp - x_va1
    pa1 = p1al * (1.0 + hl_k * d_va * vv) if d_va > 0.0 else p1al      # (11) at Va1
    d_va = xp - x_va2
    pa2 = p2al * (1.0 + hl_k * d_va * vv) if d_va < 0.0 else p2al      # (13) at Va2

    # --- valves (19): Vp1 into whichever chamber holds the PPU junction, Va1 (ch. 1), Va2 (ch. 2).
    s_ppu = _weight(xp - x_ppu, band)
    if vp1 > 0.0:
        if s_ppu > 0.0:
            d = pdist - p1
            m_vp1_1 = k_vp * vp1 * s_ppu * reg_root(d, dlt)
        else:
            m_vp1_1 = 0.0
        if s_ppu < 1.0:
            d = pdist - p2
            m_vp1_2 = k_vp * vp1 * (1.0 - s_ppu) * reg_root(d, dlt)
        else:
            m_vp1_2 = 0.0
    else:
        m_vp1_1 = m_vp1_2 = 0.0
    m_va1 = valve_flow(k_va, va1, pa1, patm, dlt)
    m_va2 = valve_flow(k_va, va2, pa2, patm, dlt)

    # --- PPU directional valves (19) and blower (18)
    m_v1 = valve_flow(k_ppu, u1, patm, pin, dlt)
    m_v2 = valve_flow(k_ppu, u2, pdist, pin, dlt)
    m_v3 = valve_flow(k_ppu, u3, p0, patm, dlt)
    m_v4 = valve_flow(k_ppu, u4, p0, pdist, dlt)
    rho_d = (p0 if p0 > 1.0 else 1.0) / RT
    m_bl = blower_flow(p0 - pin, rho_d, omega, m_max, p_max, w_max, rho_blow)

    # --- leakages (section 3.4)
    m_12 = orifice_flow(a_leak, p1al, p2al, c_sub, c_ch, r_crit, inv_k, dlt_lk)
    m_atm1 = orifice_flow(gap * L1, p1al, patm, c_sub, c_ch, r_crit, inv_k, dlt_lk)
    m_atm2 = orifice_flow(gap * L2, p2al, patm, c_sub, c_ch, r_crit, inv_k, dlt_lk)

    # --- maintenance branch V_odesv (section 4.3), attached to the chamber on its side
    s_mt = _weight(xp - x_mt, band)
    m_b1 = valve_flow(k_j, s_mt, pmt, p1al, dlt)     # the junction as a valve opened by s_mt
    if s_mt < 1.0:
        d = pmt - p2al
        m_b2 = k_j * (1.0 - s_mt) * reg_root(d, dlt)
    else:
        m_b2 = 0.0

    # --- (21), (22) net chamber flows; (12), (14) chamber pressures
    m1 = m_vp1_1 - m_va1 - m_12 - m_atm1 + m_b1
    m2 = m_vp1_2 - m_va2 + m_12 - m_atm2 + m_b2
    dp1 = (-p1al * k * A * v + RkT * m1) / V1
    dp2 = (p2al * k * A * v + RkT * m2) / V2
    dpmt = -RkT * (m_b1 + m_b2) / V_mt
    # (15)-(17) PPU volumes
    dp0 = RkT * (m_bl - m_v3 - m_v4) / V0
    dpin = RkT * (m_v1 + m_v2 - m_bl) / Vm1
    dpdist = RkT * (m_v4 - m_v2 - m_vp1_1 - m_vp1_2) / V01

    # --- wheels: (4) creep, (2)-(3) adhesion, (6) brake torque, (5) wheel dynamics (signs corrected)
    slip1 = creep(v, w1, r_w, v_reg)
    slip2 = creep(v, w2, r_w, v_reg)
    F1 = adhesion_force(slip1, W, mu, k_eps)
    F2 = adhesion_force(slip2, W, mu, k_eps)
    if pbr > 0.0:
        gb = br_Ar * pbr                                 # A_br r_br p_br of (6)
        G1 = (br_mue + br_muv * abs(w1)) * gb * math.tanh(w1 / w_s)
        G2 = (br_mue + br_muv * abs(w2)) * gb * math.tanh(w2 / w_s)
    else:
        G1 = G2 = 0.0
    dw1 = wheel_accel(w1, G1, c_wh, 0.0, F1, r_w, J_w)
    dw2 = wheel_accel(w2, G2, c_wh, 0.0, F2, r_w, J_w)
    F_adh = n_half * (F1 + F2)

    # --- vehicle (1) with (7)
    th = math.tanh(v / v_s)
    F_seal = (f_gf if th > 0.0 else f_fg) * th + b_seal * v
    vr = v_air + v
    F_drag = 0.5 * cdrag * A_eq * rho_air * vr * abs(vr)
    kap = kappa_max * smooth_box(xp, cv0, cv1, tr) if cv0 < xp < cv1 else 0.0
    F_ext = mu * m * vv * kap
    sphi = sin_max * smooth_box(xp, r0, r1, tr) if r0 < xp < r1 else 0.0
    F_p = A_al * (p1al - p2al)
    acc = (F_p - F_seal - F_drag - F_adh - F_ext + F_buf) / m - g * sphi

    d = [v, acc, dw1, dw2, dp1, dp2, dpmt, dp0, dpin, dpdist]
    if not detail:
        return d
    return d, {
        "position_m": xp, "speed_mps": v, "acceleration_mps2": acc,
        "p1al_pa": p1al, "p2al_pa": p2al, "p1_pa": p1, "p2_pa": p2,
        "p_va1_pa": pa1, "p_va2_pa": pa2,
        "maintenance_pa": pmt,
        "ppu_outlet_pa": p0, "ppu_inlet_pa": pin, "ppu_distribution_pa": pdist,
        "blower_mass_flow_kgps": m_bl,
        "blower_power_w": blower_power(p0 - pin, m_bl, rho_d, eta),
        "wheel_speed_radps": [w1, w2],
        "slip": [slip1, slip2],
        "brake_pressure_pa": pbr,
        "chamber1_volume_m3": V1, "chamber2_volume_m3": V2,
        # flows [kg/s], signs as in (15)-(17), (21)-(22)
        "m_vp1_kgps": m_vp1_1 + m_vp1_2, "m_vp1_ch1_kgps": m_vp1_1, "m_vp1_ch2_kgps": m_vp1_2,
        "m_va1_kgps": m_va1, "m_va2_kgps": m_va2,
        "m_v1_kgps": m_v1, "m_v2_kgps": m_v2, "m_v3_kgps": m_v3, "m_v4_kgps": m_v4,
        "m_leak12_kgps": m_12, "m_atm1_kgps": m_atm1, "m_atm2_kgps": m_atm2,
        "m_maint_ch1_kgps": m_b1, "m_maint_ch2_kgps": m_b2,
        "m1_kgps": m1, "m2_kgps": m2,
        # forces [N]
        "pressure_force_n": F_p, "seal_force_n": F_seal, "drag_force_n": F_drag,
        "adhesion_force_n": F_adh, "curve_force_n": F_ext, "buffer_force_n": F_buf,
        "gravity_force_n": m * g * sphi, "brake_torque_nm": [G1, G2],
        "sin_slope": sphi, "curvature_1pm": kap,
    }


def _c_u(u, p):
    c = p if type(p) is tuple else compile_constants(p)
    U = u if type(u) is tuple else input_tuple(u)
    return c, U


def rhs(t, x, u, p):
    """dx/dt [state units/s] (list of floats). u: Inputs or input_tuple; p: AeromovelParams or
    compile_constants(p)."""
    c = p if type(p) is tuple else compile_constants(p)
    U = u if type(u) is tuple else input_tuple(u)
    return _core(x, U, c, False)


def outputs(x, u, p) -> dict:
    """Named outputs (SI units: m, m/s, m/s^2, Pa, kg/s, W, rad/s, N) at state x with input u."""
    c, U = _c_u(u, p)
    return _core([float(v) for v in x], U, c, True)[1]


def rhs_and_outputs(x, u, p):
    """(dx/dt as in ``rhs``, the ``outputs`` dict) from one evaluation of the model at x, u.
    x: list of floats (STATE_NAMES order)."""
    c, U = _c_u(u, p)
    return _core(x, U, c, True)


def flows(x, u, p) -> dict:
    """Alias of outputs (the flow entries ``m_*_kgps`` are part of it)."""
    return outputs(x, u, p)


def initial_state(p: AeromovelParams, x0_m=None):
    """Vehicle at rest at x0_m (default Gasometro), wheels still, every volume at p_atm."""
    pa = p.gas.atmospheric_pressure_pa
    x0 = p.line.gasometro_m if x0_m is None else float(x0_m)
    if not (p.line.pipe_end_gasometro_m < x0 < p.line.pipe_end_fazenda_m) or not math.isfinite(x0):
        from .params import ParameterError
        raise ParameterError("x0_m", x0_m, f"inside the pipe ({p.line.pipe_end_gasometro_m:g} m, "
                                           f"{p.line.pipe_end_fazenda_m:g} m)")
    return [x0, 0.0, 0.0, 0.0, pa, pa, pa, pa, pa, pa]


def _output_names():
    p = AeromovelParams()
    names = tuple(_core(initial_state(p), input_tuple(Inputs()), compile_constants(p), True)[1])
    _CACHE.clear()
    return names


#: the keys of ``outputs()`` (computed once at import)
OUTPUT_NAMES = _output_names()
