"""The Porto Alegre test line as data (section 4.1): slope phi_z(x), curvature 1/r_cv(x), junctions.

Positions come from ``LineParams`` (x from Gasometro towards Fazenda). The ramp and the curve are
smooth trapezoids in x: the slope (curvature) rises with a smoothstep over ``transition_m``, stays
at its value, and falls back, so phi_z and r_cv are C1 functions of x: sin(phi_z(x)) =
``slope_sin_max * smooth_box(x, ramp_start, ramp_end, transition)``, 1/r_cv(x) likewise. The ramp's
sign follows the heights: Gasometro 6.5 m and the main line 5.5 m above the soil, so the line
descends from Gasometro (phi_z < 0 for increasing x). A pipe junction (the PPU's Vp1, the
maintenance branch) passes from one chamber to the other over ``junction_band_m`` as the pistons
cross it (``junction_share``; docs/model-notes.md Aeromovel §6).
"""
import math

from twin_numerics.jit import jitable

__all__ = ["smooth_box", "junction_share", "slope_sin_max", "curvature_max"]


def smooth_box(x, x0, x1, tr):
    """0 outside [x0, x1], 1 inside [x0 + tr, x1 - tr], smoothstep ramps between (C1) [-]."""
    if x <= x0 or x >= x1:
        return 0.0
    if x < x0 + tr:
        s = (x - x0) / tr
        return s * s * (3.0 - 2.0 * s)
    if x > x1 - tr:
        s = (x1 - x) / tr
        return s * s * (3.0 - 2.0 * s)
    return 1.0


smooth_box = jitable(smooth_box)


def junction_share(dx, band):
    """Share [0..1] of a junction at dx = x_vehicle - x_junction that belongs to chamber 1 (the
    Gasometro side): 0 ahead of the vehicle, 1 behind it, a smoothstep over ``band`` [m]."""
    s = dx / band + 0.5
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


junction_share = jitable(junction_share)


def slope_sin_max(line):
    """sin(phi_z) on the ramp [-], signed by the heights (negative: descends towards +x)."""
    dz = line.main_line_height_m - line.gasometro_height_m
    sgn = 0.0 if dz == 0 else math.copysign(1.0, dz)
    return sgn * math.sin(math.radians(line.ramp_slope_deg))


def curvature_max(line):
    """1 / r_cv on the curve [1/m]."""
    return 1.0 / line.curve_radius_m
