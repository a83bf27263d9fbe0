"""The two closed-form stability conditions of the simplified model (paper sec. 4), derived again.

Characteristic polynomial of (40) times k_CA (dimensional form, G = k_CA (1 - K_D)):

    a2 = C_C xi / k_el,   a1 = G xi / k_el + C_C + sigma S_C^2 / k_el,   a0 = G

(43)->(44): a0 > 0  <=>  1 - K_D > 0. Derived: G = k_1C + k_5B r with
    r = dp_B/dp_C (quasi-static) = (k_BC + k_3x S_A/k_s) / (k_B + k_3x S_B/k_s) > 0,
so the condition always holds, and d6 cancels (chamber A is a dead end: Q4 = 0 quasi-statically).
The printed (44)-(45) "d6^2 > a d8^2 + b" cannot follow from (1)-(13); K_D as printed (42) is also
evaluated (``K_D_printed``) for comparison.
(46)->(47): a1 > 0 with a0 > 0  <=>  xi > xi_min = -(sigma S_C^2 + k_el C_C) / G   (C_C = beta V_C)
    sigma = -1 ("paper"): xi_min = (S_C^2 - k_el beta V_C0) / (k_CA (1 - K_D))  = printed (47)
    sigma = +1 ("derived"): xi_min < 0, i.e. always satisfied.
"""
from antistall_twin.model.linear import linearize
from antistall_twin.model.simplified import nondimensional, sign_of, simplified

__all__ = ["conditions", "characteristic_dimensional"]


def characteristic_dimensional(p, lm, convention="derived", xi=None):
    """[a2, a1, a0] of the simplified characteristic polynomial times k_CA (units: see module)."""
    sigma = sign_of(convention)
    xi = p.xi if xi is None else float(xi)
    k = lm.k
    g = simplified(nondimensional(p, lm))
    G = k["k_CA"] * (1.0 - g["K_D"])
    C_C = k["C_C"]
    return [C_C * xi / p.k_el, G * xi / p.k_el + C_C + sigma * p.S_C ** 2 / p.k_el, G], G, g


def conditions(p, xi=None, convention="derived", lm=None):
    """Both conditions with both sides: dict with 'condition_44' and 'condition_47'."""
    if lm is None:
        lm = linearize(p)
    xi = p.xi if xi is None else float(xi)
    sigma = sign_of(convention)
    (a2, a1, a0), G, g = characteristic_dimensional(p, lm, convention, xi)
    k = lm.k
    r = ((k["k_BC"] + k["k_3x"] * p.S_A / p.k_s) / (k["k_B"] + k["k_3x"] * p.S_B / p.k_s))
    c1 = {
        "equation": "(43)-(44): 1 - K_D > 0",
        "lhs": 1.0 - g["K_D"], "rhs": 0.0, "holds": bool(1.0 - g["K_D"] > 0.0),
        "K_D": g["K_D"],
        "G_m3_per_s_Pa": G,
        "G_from_flows_m3_per_s_Pa": k["k_1C"] + k["k_5B"] * r,
        "lhs_printed_42": 1.0 - g["K_D_printed"],
        "holds_printed_42": bool(1.0 - g["K_D_printed"] > 0.0),
    }
    if G > 0:
        xi_min = -(sigma * p.S_C ** 2 + p.k_el * k["C_C"]) / G
    else:
        xi_min = float("nan")
    c2 = {
        "equation": "(46)-(47): xi > (sigma S_C^2 ... ) / (k_CA (1 - K_D))",
        "lhs": xi, "rhs": xi_min, "holds": bool(G > 0 and xi > xi_min),
        "s_coefficient": a1 / k["k_CA"], "convention": convention,
    }
    return {"condition_44": c1, "condition_47": c2}
