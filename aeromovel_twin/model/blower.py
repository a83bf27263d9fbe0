"""Centrifugal blower, eq. (18), generalised with the fan laws.

Paper (18), with s = w / w_max and psi = (p_d - p_atm) rho_blow / (p_man,max rho_d) / s^2:

    m = (rho_d / rho_blow) m_max s (0.2523 + sqrt(0.5618 - 0.5556 psi))

Fan laws (Henn): flow ~ w, pressure ~ w^2 (built into psi), power ~ w^3. We use the pressure rise
across the blower, p_0 - p_-1 (outlet minus inlet), for (p_d - p_atm): the two are the same in push
mode (inlet at atmosphere) and the former is what the fan sees in pull mode.

The fitted curve ends at psi = 0.5618/0.5556 = 1.011 with a vertical tangent. Beyond psi_k = 0.95 we
continue it C1 with  s*phi = s (phi_k + c sqrt(psi_k)) - c sqrt(dpn),  dpn = s^2 psi,  c chosen to
match the slope at psi_k: the extension reaches zero flow at psi = 1.26 (shut-off), gives reverse
flow beyond, and tends to a pure resistance law m ~ -sqrt(dp) when the fan stops (w -> 0), with no
1/w singularity. Roots are regularised with reg_root.
Shaft power (our assumption, the paper gives none): P = max(dp, 0) * max(m, 0) / rho_d / eta.
"""
import math

from twin_numerics.jit import jitable
from twin_numerics.regroot import reg_root

__all__ = ["blower_flow", "blower_speed_for_flow", "blower_power", "PSI_K", "C_EXT", "PHI_K",
           "PSI_SHUTOFF"]

_A0, _A, _B = 0.2523, 0.5618, 0.5556
PSI_K = 0.95
_SQ = math.sqrt(_A - _B * PSI_K)
PHI_K = _A0 + _SQ
_DPHI_K = -_B / (2.0 * _SQ)
C_EXT = -2.0 * _DPHI_K * math.sqrt(PSI_K)
_LIN = PHI_K + C_EXT * math.sqrt(PSI_K)
PSI_SHUTOFF = (_LIN / C_EXT) ** 2
_DELTA = 1e-8   # reg_root band on the normalised pressure [-]


def blower_flow(dp, rho_d, omega, m_max, p_max, omega_max, rho_blow):
    """Eq. (18) (+ extension): blower mass flow [kg/s] inlet -> outlet.

    dp: pressure rise p_outlet - p_inlet [Pa]; rho_d: outlet density [kg/m^3]; omega [rad/s];
    m_max [kg/s], p_max = p_man,max [Pa], omega_max [rad/s] at rho_blow [kg/m^3].
    """
    s = omega / omega_max
    if s < 0.0:
        s = 0.0
    dpn = dp * rho_blow / (p_max * rho_d)
    if dpn <= PSI_K * s * s:
        phi_s = _A0 * s + reg_root(_A * s * s - _B * dpn, _DELTA)
    else:
        phi_s = _LIN * s - C_EXT * reg_root(dpn, _DELTA)
    return rho_d / rho_blow * m_max * phi_s


blower_flow = jitable(blower_flow)


def blower_speed_for_flow(m, dp, rho_d, m_max, p_max, omega_max, rho_blow):
    """Eq. (18) (+ extension) inverted: the speed omega [rad/s] in [0, omega_max] at which the blower
    passes m [kg/s] against the rise dp >= 0 [Pa] (arguments as ``blower_flow``); omega_max when
    even full speed passes less, 0 when the stopped fan already passes m or more.

    With q = s phi (the normalised flow, s = omega / omega_max) and dpn the normalised rise:
    on the extension (psi >= psi_k, i.e. s <= s_k = sqrt(dpn / psi_k)) q = LIN s - c root(dpn) is
    linear in s; on the fitted curve, (q - 0.2523 s)^2 = 0.5618 s^2 - 0.5556 dpn is a quadratic
    in s whose root with q >= 0.2523 s is taken. Both are exact (the regularised root of the
    extension does not depend on s; the curve's lies in its exact part for s > 1e-3)."""
    dpn = max(dp, 0.0) * rho_blow / (p_max * rho_d)
    q = m * rho_blow / (rho_d * m_max)
    s_k = math.sqrt(dpn / PSI_K)
    if q <= s_k * PHI_K:                          # the extension beyond psi_k
        s = (q + C_EXT * reg_root(dpn, _DELTA)) / _LIN
    else:                                         # eq. (18): a s^2 - 2 A0 q s + q^2 + B dpn = 0
        a = _A0 * _A0 - _A                        # < 0
        s = (_A0 * q - math.sqrt(_A0 * _A0 * q * q - a * (q * q + _B * dpn))) / a
    return min(max(s, 0.0), 1.0) * omega_max


def blower_power(dp, m, rho_d, efficiency):
    """Shaft power [W]: hydraulic power dp * Q (Q = m / rho_d) over the efficiency; 0 if negative."""
    if dp <= 0.0 or m <= 0.0:
        return 0.0
    return dp * m / (rho_d * efficiency)


blower_power = jitable(blower_power)
