"""Non-dimensional model (29)-(34), simplified model (35)-(39), transfer functions (40)-(42).

Derived again from the linear equations of antistall_twin.model.linear (the printed (29), (40)-(42)
are garbled; docs/model-notes.md (anti-stall) lists each difference). Non-dimensional deviations
X_bar = dX / X_0 (14); u (adjusting bolt) is excluded as in the paper.

(29) K_p2 p2 + K_B pB + K_A pA + K_xC x - tau_yC s y = (tau_CA s + 1) pC
(30) K_CB pC + K_H pH - K_xB x - tau_xB s x = (tau_B s + 1) pB        (tau_xB = K_xB tau_x)
(31) K_AC pC + tau_xA s x = (tau_A s + 1) pA
(32) x = K_Bx pB - K_Ax pA + K_Hx pH
(33) (T_y^2 s^2 + T_xi s + 1) y = K_yC pC - K_yH pH                   (gauge pressure in (13))

Simplified (35)-(39): tau_A = tau_B = tau_xA = tau_xB = T_y = 0. Eliminating pA, pB, x:

    x  = X_C pC + X_H pH,   X_C = (K_Bx K_CB - K_Ax K_AC)/N,  X_H = (K_Bx K_H + K_Hx)/N,
    N  = 1 + K_Bx K_xB
    K_D  = K_B (K_CB - K_xB X_C) + K_A K_AC + K_xC X_C                       (42, derived)
    K_DH = K_B (K_H - K_xB X_H) + K_xC X_H
    den(s) = tau_CA T_xi s^2 + [(1 - K_D) T_xi + tau_CA + sigma K_yC tau_yC] s + (1 - K_D)
    H_p(s) = K_yC K_p2 / den(s)                                              (40)
    H_H(s) = [K_yC K_DH - K_yH (1 - K_D) - K_yH tau_CA s] / den(s)           (41, derived)

sigma = +1 is what (24) gives (the piston's displaced volume S_C dy/dt is a load on chamber C);
the printed (40), (46), (47) use sigma = -1 ("convention='paper'"). Only sigma = -1 lets the
second-order H_p be periodic: with sigma = +1 the damping ratio is >= 1 for every positive
parameter set (AM-GM on the s coefficient), test_antistall_simplified.py::test_derived_never_periodic.
"""
import math

import numpy as np

from .linear import linearize

__all__ = ["nondimensional", "simplified", "transfer_functions", "CONVENTIONS",
           "NondimError", "denominator", "second_order_metrics", "sign_of"]

CONVENTIONS = ("derived", "paper")


class NondimError(ValueError):
    """The operating point cannot be made non-dimensional (x_0 or y_0 is zero)."""


def nondimensional(p, lm=None, p2=None, pH=None):
    """Coefficients of (29)-(34) at the steady state (a dict of floats, times in s).

    ``lm`` is a LinearModel (antistall_twin.model.linear.linearize); built if None.
    """
    if lm is None:
        lm = linearize(p, p2, pH)
    k = lm.k
    pC0, pA0, pB0, y0, _ = lm.ss.x0
    p20, pH0 = lm.ss.u0
    x0 = k["x0"]
    if abs(x0) < 1e-12 or abs(y0) < 1e-12:
        raise NondimError(f"operating point has x_0 = {x0:.3g} m, y_0 = {y0:.3g} m: the "
                          "non-dimensional model (14) needs both non-zero")
    kCA, kB = k["k_CA"], k["k_B"]
    n = {}
    n["K_p2"] = k["k_1p2"] * p20 / (kCA * pC0)
    n["K_B"] = k["k_AB"] * pB0 / (kCA * pC0)
    n["K_A"] = k["k_4A"] * pA0 / (kCA * pC0)
    n["K_xC"] = k["k_3x"] * x0 / (kCA * pC0)
    n["tau_CA"] = k["C_C"] / kCA
    n["tau_yC"] = p.S_C * y0 / (kCA * pC0)
    n["K_CB"] = k["k_BC"] * pC0 / (kB * pB0)
    n["K_H"] = k["k_5H"] * pH0 / (kB * pB0)
    n["K_xB"] = k["k_3x"] * x0 / (kB * pB0)
    n["tau_B"] = k["C_B"] / kB
    n["tau_x"] = p.S_B / k["k_3x"] if k["k_3x"] > 0 else math.inf    # printed tau_x = S_B / k_3x
    n["tau_xB"] = p.S_B * x0 / (kB * pB0)                             # = K_xB tau_x
    n["K_AC"] = k["k_4C"] * pC0 / (k["k_4A"] * pA0)
    n["tau_A"] = k["C_A"] / k["k_4A"]
    n["tau_xA"] = p.S_A * x0 / (k["k_4A"] * pA0)
    n["K_Bx"] = p.S_B * pB0 / (p.k_s * x0)
    n["K_Ax"] = p.S_A * pA0 / (p.k_s * x0)
    n["K_Hx"] = (p.S_A - p.S_B) * pH0 / (p.k_s * x0)
    n["T_y2"] = p.m1 / p.k_el
    n["T_xi"] = p.xi / p.k_el
    n["K_yC"] = p.S_C * pC0 / (p.k_el * y0)
    n["K_yH"] = p.S_C * pH0 / (p.k_el * y0)
    return n


def simplified(n):
    """Gains of the simplified model (35)-(39) from the coefficients ``n`` of (34)."""
    N = 1.0 + n["K_Bx"] * n["K_xB"]
    X_C = (n["K_Bx"] * n["K_CB"] - n["K_Ax"] * n["K_AC"]) / N
    X_H = (n["K_Bx"] * n["K_H"] + n["K_Hx"]) / N
    K_D = n["K_B"] * (n["K_CB"] - n["K_xB"] * X_C) + n["K_A"] * n["K_AC"] + n["K_xC"] * X_C
    K_DH = n["K_B"] * (n["K_H"] - n["K_xB"] * X_H) + n["K_xC"] * X_H
    # printed (42), evaluated literally (with K_xA read as K_Ax) for comparison only
    K_D_printed = (n["K_B"] * n["K_CB"] + n["K_A"] * n["K_AC"]
                   - (n["K_CB"] - n["K_Ax"] * (n["K_B"] * n["K_xB"] - n["K_xC"])) / (1 + n["K_xB"]))
    return {"N": N, "X_C": X_C, "X_H": X_H, "K_D": K_D, "K_DH": K_DH, "K_D_printed": K_D_printed}


def sign_of(convention) -> float:
    """sigma of a sign convention of CONVENTIONS: +1 ``derived``, -1 ``paper`` (the printed sign);
    ValueError for any other."""
    if convention not in CONVENTIONS:
        raise ValueError(f"convention = {convention!r}: accepted one of {CONVENTIONS}")
    return 1.0 if convention == "derived" else -1.0


def denominator(n, g, convention="derived", T_xi=None):
    """Characteristic polynomial [a2, a1, a0] of (40)/(41) (highest power first)."""
    sigma = sign_of(convention)
    T = n["T_xi"] if T_xi is None else T_xi
    c0 = 1.0 - g["K_D"]
    return [n["tau_CA"] * T, c0 * T + n["tau_CA"] + sigma * n["K_yC"] * n["tau_yC"], c0]


def transfer_functions(p, convention="derived", xi=None, lm=None):
    """H_p (40), H_H (41) as python-control TransferFunctions plus K_D (42) and coefficients.

    Returns a dict: H_p, H_H (control.TransferFunction), num_p, num_H, den (lists, highest power
    first), K_D, nondim (dict of (34)), simplified (dict), convention.
    ``xi`` [N s/m] overrides p.xi (the paper's friction cases).
    """
    import control
    if xi is not None:
        p = p.replace(xi=float(xi))
    if lm is None:
        lm = linearize(p)
    n = nondimensional(p, lm)
    g = simplified(n)
    den = denominator(n, g, convention)
    num_p = [n["K_yC"] * n["K_p2"]]
    c0 = 1.0 - g["K_D"]
    num_H = [-n["K_yH"] * n["tau_CA"], n["K_yC"] * g["K_DH"] - n["K_yH"] * c0]
    return {"H_p": control.tf(num_p, den), "H_H": control.tf(num_H, den), "num_p": num_p,
            "num_H": num_H, "den": den, "K_D": g["K_D"], "nondim": n, "simplified": g,
            "convention": convention, "linear_model": lm}


def second_order_metrics(den):
    """Poles, damping ratio and natural frequency [rad/s] of a2 s^2 + a1 s + a0."""
    a2, a1, a0 = den
    poles = np.roots(den)
    if a2 > 0 and a0 > 0:
        wn = math.sqrt(a0 / a2)
        zeta = a1 / (2.0 * math.sqrt(a0 * a2))
    else:
        wn = float("nan")
        zeta = float("nan")
    return poles, zeta, wn
