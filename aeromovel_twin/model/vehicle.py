"""Vehicle longitudinal dynamics, eq. (1), the curve force, eq. (7), and the end buffers (ours).

    (1) m x'' = A_al (p1al - p2al) - (F_seal + B_seal x') - 1/2 c_D A_eq rho (v_air + x')|v_air + x'|
                - F_adh - F_ext - m g sin(phi_z(x))     (+ F_buf, the end buffers)
    (7) F_ext = mu m x'^2 / r_cv(x)   (against the motion: mu m x'|x'| kappa(x), kappa = 1/r_cv)

F_seal is Coulomb: F_seal11 (GF, x' > 0) or F_seal12 (FG, x' < 0), regularised as
F_c * tanh(x'/v_s) (documented velocity band v_s; a net force below F_c creeps at
v = v_s atanh(F/F_c), e.g. 0.55 v_s at half of F_c). The drag keeps the sign of the relative air
speed (the paper writes a square). The sum (1) itself is one line of the plant's assembly
(``plant.model``).
"""
import math

from twin_numerics.jit import jitable

__all__ = ["seal_friction", "drag_force", "curve_force", "buffer_force"]


def seal_friction(v, f_gf, f_fg, b_seal, v_s):
    """F_seal + B_seal v [N] (sign of v)."""
    th = math.tanh(v / v_s)
    return (f_gf if th > 0.0 else f_fg) * th + b_seal * v


seal_friction = jitable(seal_friction)


def drag_force(v, v_air, cd, a_eq, rho):
    """Aerodynamic drag [N]: 1/2 c_D A_eq rho (v_air + v)|v_air + v|."""
    vr = v_air + v
    return 0.5 * cd * a_eq * rho * vr * abs(vr)


drag_force = jitable(drag_force)


def curve_force(v, m, mu, kappa):
    """Eq. (7): curve friction [N], kappa = 1/r_cv [1/m]."""
    return mu * m * (v * abs(v)) * kappa


curve_force = jitable(curve_force)


def buffer_force(x, v, x_end_g, x_end_f, length, k, c_per_m):
    """End buffers (ours) [N]: in the last ``length`` m before a closed pipe end, a spring k [N/m]
    and a damper c_per_m * d [N s/m] for the penetration d; pushes the vehicle back inside."""
    f = 0.0
    d = x - x_end_g
    if d < length:
        f = (length - d) * (k - c_per_m * v)
    d = x_end_f - x
    if d < length:
        f -= (length - d) * (k + c_per_m * v)
    return f


buffer_force = jitable(buffer_force)
