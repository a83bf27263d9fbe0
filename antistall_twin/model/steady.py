"""Steady state of the non-linear model (1)-(13) for given inputs p2*, p_H.

At rest dp/dt = 0, v = 0: chamber A is a dead end, so Q4 = 0 and p_A = p_C (4), (11); the two
remaining balances are (10) Q1 = Q2 + Q3 and (8) Q2 + Q3 = Q5, solved for (p_C, p_B) with
scipy.optimize.root; x from (9), y from (13) (with the end stops if the force is outside the stroke).
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import root

from .nonlinear import flows, rhs, flap_position

__all__ = ["SteadyState", "SteadyStateError", "steady_state", "rod_position_static"]


class SteadyStateError(RuntimeError):
    """No physically valid steady state (solver failed or p_H < p_B < p_C < p2* violated)."""


@dataclass(frozen=True)
class SteadyState:
    """Operating point: state x0 (p_C, p_A, p_B, y, v), input u0 (p2*, p_H), flap x_f [m],
    flows Q (Q1..Q5) [m^3/s] and the relative residual of the full rhs."""
    x0: tuple
    u0: tuple
    xf: float
    Q: tuple
    residual: float

    @property
    def p_C(self):
        return self.x0[0]

    @property
    def p_A(self):
        return self.x0[1]

    @property
    def p_B(self):
        return self.x0[2]

    @property
    def y(self):
        return self.x0[3]


def rod_position_static(F, p):
    """Static rod position [m] for the net pneumatic force F = S_C (p_C - p_H) - F0 [N] (13)."""
    y = F / p.k_el
    if y < 0.0:
        return F / (p.k_el + p.k_stop)
    if y > p.y_max:
        return (F + p.k_stop * p.y_max) / (p.k_el + p.k_stop)
    return y


def steady_state(p, p2=None, pH=None, *, guess=None, tol=1e-12):
    """Solve the steady state for p2* [Pa abs] and p_H [Pa abs] (defaults p.p2_0, p.pH_0).

    Returns a SteadyState; raises SteadyStateError when no valid one is found.
    """
    p2 = float(p.p2_0 if p2 is None else p2)
    pH = float(p.pH_0 if pH is None else pH)
    if not p2 > pH:
        raise SteadyStateError(f"steady state needs p2* > p_H (got {p2:g} <= {pH:g} Pa)")
    span = p2 - pH
    Qref = None

    def resid(z):
        pC = pH + span * z[0]
        pB = pH + span * z[1]
        x = (pC, pC, pB, 0.0, 0.0)
        (Q1, Q2, Q3, Q4, Q5), _ = flows(x, (p2, pH), p)
        return [(Q1 - Q2 - Q3) / Qref, (Q2 + Q3 - Q5) / Qref]

    # flow scale: drossel 1 with the full span across it
    (Qref, *_), _ = flows((pH, pH, pH, 0, 0), (p2, pH), p)
    guesses = [guess] if guess is not None else []
    guesses += [(0.6, 0.3), (0.8, 0.5), (0.4, 0.15), (0.9, 0.8), (0.3, 0.05), (0.95, 0.3)]
    best = None
    for g in guesses:
        sol = root(resid, np.asarray(g, float), method="hybr", tol=tol)
        if sol.success and 0.0 < sol.x[1] < sol.x[0] < 1.0:
            best = sol.x
            break
    if best is None:
        raise SteadyStateError(f"no steady state with p_H < p_B < p_C < p2* for p2* = {p2:g} Pa, "
                               f"p_H = {pH:g} Pa")
    pC = pH + span * best[0]
    pB = pH + span * best[1]
    xf = flap_position(pC, pB, pH, p)
    y = rod_position_static(p.S_C * (pC - pH) - p.F0, p)
    x0 = (pC, pC, pB, y, 0.0)
    Q, _ = flows(x0, (p2, pH), p)
    d = rhs(0.0, x0, (p2, pH), p)
    # relative residual: pressure rates against span/1 s scaled by capacity, force balance vs S_C span
    res = max(abs(d[0]), abs(d[1]), abs(d[2])) / span + abs(d[4]) * p.m1 / (p.S_C * span)
    return SteadyState(x0=x0, u0=(p2, pH), xf=xf, Q=tuple(Q), residual=float(res))
