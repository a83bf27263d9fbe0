"""A lower bound of the Aeromovel's blower shaft energy per round trip on a planned profile.

``energy_floor(mass, v_max)`` integrates, along the profile the trajectory controller plans
(``control.profile.plan_rest_to_rest``), the least the blower has to do: the pressure eq. (1)
needs over the pistons plus the pipes' head losses (11)/(13), at the driving chamber's sweep, its
filling ((12)/(14)) and the pistons' leak, through Vp1 and the PPU valves fully open (19), at the
blower's efficiency; nothing while decelerating. docs/control.md ("Energy") uses it to show what
the 1.9 kWh target of issue 22 asks of the line. Plain data, no plotting.
"""
from __future__ import annotations

import math

from aeromovel_twin.control.profile import DECELERATE, ProfileLimits, plan_rest_to_rest
from aeromovel_twin.control.propulsion import CascadeController
from aeromovel_twin.model.params import AeromovelParams

__all__ = ["energy_floor"]


def energy_floor(mass=11500.0, v_max=12.0, dt=0.01):
    """A lower bound of the blower shaft energy of a round trip [kWh], with its parts, on the
    profile the trajectory controller plans (``plan_rest_to_rest``, the graph's limits and
    ``v_max``): no throttling (Vp1 and the PPU valves fully open), no leak but the pistons' (the
    plant's orifice area, incompressible), the blower at its efficiency everywhere, no propulsion
    while decelerating (the kinetic energy is not recovered: the brake dissipates it). Per tick
    the pressure the blower has to make at the PPU junction is what eq. (1) needs over the pistons
    (``CascadeController.force_for``, the design model's resistances and grade) plus the head
    losses (11)/(13) of the air moving in the driving chamber (piston -> junction) and in the
    vented one (its atmospheric valve -> piston); the mass flow is the driving chamber's sweep,
    the flow that changes its pressure (eqs. (12)/(14)) and the leak; the drops of Vp1 and two
    PPU valves fully open (19) at the sweep and the leak come on top. Returns {"kwh", "parts_kwh": {...}, "legs_s"}."""
    pl = AeromovelParams()
    ln, gs, vh, va = pl.line, pl.gas, pl.vehicle, pl.valves
    c = CascadeController(plant=pl)
    c.mass_kg = float(mass)
    m_eff = c.mass_kg + c.m_wheels_kg
    patm, RT, k = gs.atmospheric_pressure_pa, gs.gas_constant_jpkgk * gs.temperature_k, gs.heat_capacity_ratio
    rho = patm / RT
    eta = pl.blower.efficiency
    A, A_al = pl.chambers.pipe_area_m2, vh.piston_area_m2
    leak_a = pl.leakage.discharge_coefficient * pl.leakage.piston_leak_area_m2
    lim = ProfileLimits(v_max_mps=v_max, a_max_mps2=1.0, j_max_mps3=1.0, d_max_mps2=0.7, jd_max_mps3=0.7)
    parts = dict.fromkeys(("kinetic", "seals_drag_grade_curve", "pipe_head_losses", "valves_open",
                           "chamber_filling", "leakage"), 0.0)
    legs = []
    for x0, x1 in ((ln.gasometro_m, ln.fazenda_m), (ln.fazenda_m, ln.gasometro_m)):
        prof = plan_rest_to_rest(0.0, x0, x1, lim)
        legs.append(round(prof.duration_s, 2))
        d = 1.0 if x1 > x0 else -1.0
        va_ahead = ln.va2_m if d > 0 else ln.va1_m
        va_behind = ln.va1_m if d > 0 else ln.va2_m
        dp_prev = None
        for i in range(int(prof.duration_s / dt) + 1):
            x, v, a, seg = prof.sample(i * dt)
            s_ = d * v
            push = d * (x - ln.ppu_m) > 0.0
            f_kin = m_eff * a * d
            f_res = d * c.force_for(a, v, x, v, x) - f_kin
            dp = (f_kin + f_res) / A_al
            hl = c.head_loss_k * v * v * patm
            dp_pipe = hl * (abs(x - ln.ppu_m) + abs((va_ahead if push else va_behind) - x))
            port = dp + dp_pipe
            L_drive = abs(x - (ln.pipe_end_gasometro_m if d > 0 else ln.pipe_end_fazenda_m)) if push else \
                abs((ln.pipe_end_fazenda_m if d > 0 else ln.pipe_end_gasometro_m) - x)
            fill = 0.0 if dp_prev is None else max(port - dp_prev, 0.0) / dt * A * L_drive / (RT * k)
            dp_prev = port
            if seg == DECELERATE or port <= 0.0:
                continue
            leak = leak_a * math.sqrt(2.0 * rho * max(dp, 0.0))
            sweep = rho * A * s_
            # the valves' drops at the sweep and the leak only: the filling's flow would add
            # drops that grow with its rate (a lower bound leaves them out)
            m = sweep + leak
            drops = (m / va.vp_k_qm) ** 2 + 2.0 * (m / va.ppu_k_qm) ** 2
            w = dt / (rho * eta * 3.6e6)
            parts["kinetic"] += max(f_kin, 0.0) / A_al * sweep * w
            parts["seals_drag_grade_curve"] += (dp - max(f_kin, 0.0) / A_al) * sweep * w
            parts["pipe_head_losses"] += dp_pipe * sweep * w
            parts["valves_open"] += drops * m * w
            parts["chamber_filling"] += port * fill * w
            parts["leakage"] += port * leak * w
    return {"mass_kg": mass, "v_max_mps": v_max, "kwh": round(sum(parts.values()), 3),
            "parts_kwh": {k_: round(v_, 3) for k_, v_ in parts.items()}, "legs_s": legs}
