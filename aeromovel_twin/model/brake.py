"""Disc brake, eq. (6), and the wheel dynamics, eq. (5) with the signs from physics.

    (6) Gamma_br = (mu_discE + mu_discV |w|) A_br p_br r_br      (magnitude, per wheel)
    (5) J w' = -Gamma_br sgn(w) - c_wh w + Gamma_wh + F_adh r   (signs corrected, see the notes)

The Coulomb sgn(w) is regularised as tanh(w / w_s): a locked wheel creeps at |w| ~ w_s atanh(.)
instead of chattering; w_s is ``brake.stiction_speed_radps``.
"""
import math

from twin_numerics.jit import jitable

__all__ = ["brake_torque", "wheel_accel"]


def brake_torque(w, p_br, mu_e, mu_v, area_radius, w_s):
    """Eq. (6) with the regularised sign: signed torque opposing w [N m] (positive for w > 0);
    area_radius = A_br r_br [m^3], p_br [Pa], w, w_s [rad/s]."""
    if p_br <= 0.0:
        return 0.0
    return (mu_e + mu_v * abs(w)) * (area_radius * p_br) * math.tanh(w / w_s)


brake_torque = jitable(brake_torque)


def wheel_accel(w, gamma_br_signed, c_wh, gamma_wh, f_adh, r, J):
    """Eq. (5): dw/dt [rad/s^2] of one wheel."""
    return (-gamma_br_signed - c_wh * w + gamma_wh + f_adh * r) / J


wheel_accel = jitable(wheel_accel)
