"""Air leakages, section 3.4: compressible orifice flow (Fox & McDonald), choked or subsonic.

For an orifice of effective area A (Cd included) between p_u >= p_d, with r = p_d/p_u:

    subsonic (r > r*):  m = A p_u sqrt(2k/((k-1) R T)) r^(1/k) sqrt(1 - r^((k-1)/k))
    choked   (r <= r*): m = A p_u sqrt(k/(R T)) (2/(k+1))^((k+1)/(2(k-1))),  r* = (2/(k+1))^(k/(k-1))

(the two agree at r*). sqrt(1 - r^((k-1)/k)) has an infinite slope at r = 1 (dp = 0): it is replaced
by reg_root(., delta) (exact beyond delta). Leak paths (the paper's areas): between the chambers
through A_leak; from chamber 1 and 2 to the atmosphere through esp_seal * (length of the chamber).
"""
import math

from twin_numerics.jit import jitable
from twin_numerics.regroot import reg_root

__all__ = ["orifice_constants", "orifice_flow"]


def orifice_constants(R, k, T):
    """(c_sub, c_choked, r_crit, 1/k) for orifice_flow at gas constant R, ratio k, temperature T."""
    c_sub = math.sqrt(2.0 * k / ((k - 1.0) * R * T))
    c_ch = math.sqrt(k / (R * T)) * (2.0 / (k + 1.0)) ** ((k + 1.0) / (2.0 * (k - 1.0)))
    r_crit = (2.0 / (k + 1.0)) ** (k / (k - 1.0))
    return c_sub, c_ch, r_crit, 1.0 / k


def orifice_flow(area, pa, pb, c_sub, c_ch, r_crit, inv_k, delta):
    """Mass flow from side a to side b [kg/s] through effective area [m^2]; pa, pb [Pa] (> 0)."""
    if area <= 0.0:
        return 0.0
    if pa >= pb:
        pu, pd, sgn = pa, pb, 1.0
    else:
        pu, pd, sgn = pb, pa, -1.0
    if pu <= 0.0:
        return 0.0
    r = pd / pu
    if r <= r_crit:
        return sgn * area * pu * c_ch
    r1k = r ** inv_k
    return sgn * area * pu * c_sub * r1k * reg_root(1.0 - r / r1k, delta)


orifice_flow = jitable(orifice_flow)
