"""Linearised model (15)-(28) around a steady state, analytic coefficients, and a numeric Jacobian.

The coefficients (28) are derived again from (1)-(5) (the printed ones are garbled in places, see
docs/model-notes.md (anti-stall)); with R(dp) = reg_root(dp, delta_p) and R' its derivative:

    k_1p2 = k_1C = mu_d1 (pi d1^2/4) sqrt(2/rho) R'(p2*_0 - p_C0)          (15)
    k_2C  = k_2B = mu_7 b7 (u_s - u_0) sqrt(2/rho) R'(p_C0 - p_B0)          (16)
    k_2u         = mu_7 b7 sqrt(2/rho) R(p_C0 - p_B0)                       (16), u excluded later
    k_3C  = k_3B = mu_3 pi d3 (x_s - x_0) sqrt(2/rho) R'(p_C0 - p_B0)       (17)
    k_3x         = mu_3 pi d3 sqrt(2/rho) R(p_C0 - p_B0)      (= -dQ3/dx)   (17)
    k_4C  = k_4A = mu_d6 (pi d6^2/4) sqrt(2/rho) R'(p_C0 - p_A0)            (18), R'(0) at the dead end
    k_5B  = k_5H = mu_d8 (pi d8^2/4) sqrt(2/rho) R'(p_B0 - p_H0)            (19)

(R'(dp) = 1/(2 sqrt(dp)) beyond delta_p, which gives the printed forms.) Chamber capacities at the
steady state C_i = V_i(x0, y0) / (kappa p_i0) = beta_i V_i. With dx = (S_B dp_B - S_A dp_A +
(S_A - S_B) dp_H)/k_s (23), the linear equations (22), (24), (25), (27) are

    C_C dp_C'  = k_1p2 dp2 - k_CA dp_C + k_AB dp_B + k_4A dp_A + k_3x dx - S_C dv          (24)
    -S_A dx' + C_A dp_A' = k_4C dp_C - k_4A dp_A                                           (25)
     S_B dx' + C_B dp_B' = k_BC dp_C - k_B dp_B - k_3x dx + k_5H dp_H                      (22)
    m1 dv' = S_C (dp_C - dp_H) - k_el dy - xi dv,  dy' = dv                                (27)

with k_CA = k_1C + k_2C + k_3C + k_4C, k_AB = k_BC = k_2B + k_3B, k_B = k_2B + k_3B + k_5B (34).
"""
from dataclasses import dataclass
import math

import numpy as np

from twin_numerics.regroot import reg_root, reg_root_der

from .nonlinear import rhs, outputs, capacities, flap_position
from .steady import steady_state

__all__ = ["coefficients", "LinearModel", "linearize", "numeric_jacobian", "state_matrices"]


def coefficients(p, ss):
    """Analytic coefficients (28) at steady state ``ss`` (units m^3/(s Pa), k_3x in m^2/s)."""
    pC, pA, pB, y0, _ = ss.x0
    p2, pH = ss.u0
    c = math.sqrt(2.0 / p.rho)
    dl = p.delta_p
    xf = flap_position(pA, pB, pH, p)
    gap = max(p.x_s - xf, 0.0)
    A1 = math.pi * p.d1 ** 2 / 4.0
    A6 = math.pi * p.d6 ** 2 / 4.0
    A8 = math.pi * p.d8 ** 2 / 4.0
    k = {}
    k["k_1p2"] = k["k_1C"] = p.mu_d1 * A1 * c * reg_root_der(p2 - pC, dl)
    k["k_2C"] = k["k_2B"] = p.mu_7 * p.b7 * p.s7 * c * reg_root_der(pC - pB, dl)
    k["k_2u"] = p.mu_7 * p.b7 * c * reg_root(pC - pB, dl)
    k["k_3C"] = k["k_3B"] = p.mu_3 * math.pi * p.d3 * gap * c * reg_root_der(pC - pB, dl)
    # gap closed: Q3 no longer depends on x (one-sided derivative of max(x_s - x, 0))
    k["k_3x"] = p.mu_3 * math.pi * p.d3 * c * reg_root(pC - pB, dl) if p.x_s - xf > 0.0 else 0.0
    k["k_4C"] = k["k_4A"] = p.mu_d6 * A6 * c * reg_root_der(pC - pA, dl)
    k["k_5B"] = k["k_5H"] = p.mu_d8 * A8 * c * reg_root_der(pB - pH, dl)
    # sums of (34)
    k["k_AB"] = k["k_BC"] = k["k_2B"] + k["k_3B"]
    k["k_CA"] = k["k_1C"] + k["k_2C"] + k["k_3C"] + k["k_4C"]
    k["k_B"] = k["k_5B"] + k["k_2B"] + k["k_3B"]
    (C_C, C_A, C_B), (V_C, V_A, V_B) = capacities(ss.x0, ss.u0, p)
    k.update(C_C=C_C, C_A=C_A, C_B=C_B, V_C=V_C, V_A=V_A, V_B=V_B, x0=xf, gap0=gap)
    return k


def state_matrices(p, ss, k=None):
    """A (5x5), B (5x2), C (5x5), D (5x2) of the linearised model at ``ss`` from the analytic k's.

    States (dp_C, dp_A, dp_B, dy, dv); inputs (dp2*, dp_H); outputs (dp_C, dp_A, dp_B, dx, dy).
    """
    if k is None:
        k = coefficients(p, ss)
    sa, sb, ks = p.S_A, p.S_B, p.k_s
    # dx = X @ [dp_C, dp_A, dp_B, dy, dv] + Xu @ [dp2, dp_H]      (23)
    X = np.array([0.0, -sa / ks, sb / ks, 0.0, 0.0])
    Xu = np.array([0.0, (sa - sb) / ks])
    # flow residuals F (right-hand sides) as rows over states / inputs
    FC = np.array([-k["k_CA"], k["k_4A"], k["k_AB"], 0.0, -p.S_C]) + k["k_3x"] * X
    FCu = np.array([k["k_1p2"], 0.0]) + k["k_3x"] * Xu
    FA = np.array([k["k_4C"], -k["k_4A"], 0.0, 0.0, 0.0])
    FAu = np.zeros(2)
    FB = np.array([k["k_BC"], 0.0, -k["k_B"], 0.0, 0.0]) - k["k_3x"] * X
    FBu = np.array([0.0, k["k_5H"]]) - k["k_3x"] * Xu
    # capacity matrix for (dp_A', dp_B'): rows A, B of (25), (22) with dx' = X dp' (p_H const in
    # the derivative: a p_H rate would enter as a feed-through of dp_H', not representable in B)
    M = np.array([[k["C_A"] + sa * sa / ks, -sa * sb / ks],
                  [-sa * sb / ks, k["C_B"] + sb * sb / ks]])
    Minv = np.linalg.inv(M)
    A = np.zeros((5, 5))
    B = np.zeros((5, 2))
    A[0] = FC / k["C_C"]
    B[0] = FCu / k["C_C"]
    AB = Minv @ np.vstack([FA, FB])
    BB = Minv @ np.vstack([FAu, FBu])
    A[1], A[2] = AB
    B[1], B[2] = BB
    A[3, 4] = 1.0
    A[4] = np.array([p.S_C, 0.0, 0.0, -p.k_el, -p.xi]) / p.m1
    B[4] = np.array([0.0, -p.S_C]) / p.m1
    C = np.zeros((5, 5))
    D = np.zeros((5, 2))
    C[0, 0] = C[1, 1] = C[2, 2] = 1.0
    C[3] = X
    D[3] = Xu
    C[4, 3] = 1.0
    return A, B, C, D


@dataclass(frozen=True)
class LinearModel:
    """Linearised model: state-space (A, B, C, D), steady state ``ss`` and coefficients ``k``."""
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    ss: object
    k: dict


def linearize(p, p2=None, pH=None, ss=None):
    """Analytic linearisation (15)-(28) at the steady state for p2*, p_H (or a given ``ss``)."""
    if ss is None:
        ss = steady_state(p, p2, pH)
    k = coefficients(p, ss)
    A, B, C, D = state_matrices(p, ss, k)
    return LinearModel(A=A, B=B, C=C, D=D, ss=ss, k=k)


def numeric_jacobian(p, ss, rel=1e-6):
    """Central-difference Jacobians (df/dx, df/du, dh/dx, dh/du) of rhs/outputs at ``ss``."""
    x0 = np.array(ss.x0, float)
    u0 = np.array(ss.u0, float)
    scale_x = np.array([max(abs(x0[0]), 1.0), max(abs(x0[1]), 1.0), max(abs(x0[2]), 1.0),
                        p.y_max, p.y_max])
    n = 5

    def diff(fun, z0, scale):
        cols = []
        for j in range(len(z0)):
            h = rel * scale[j]
            zp = z0.copy()
            zm = z0.copy()
            zp[j] += h
            zm[j] -= h
            cols.append((np.asarray(fun(zp)) - np.asarray(fun(zm))) / (2 * h))
        return np.array(cols).T

    Ax = diff(lambda z: rhs(0.0, z, u0, p), x0, scale_x)
    Bu = diff(lambda w: rhs(0.0, x0, w, p), u0, np.abs(u0))
    Cx = diff(lambda z: outputs(z, u0, p), x0, scale_x)
    Du = diff(lambda w: outputs(x0, w, p), u0, np.abs(u0))
    assert Ax.shape == (n, n)
    return Ax, Bu, Cx, Du
