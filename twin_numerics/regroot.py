"""Regularised signed square root for orifice laws ``m = K * sign(dp) * sqrt(|dp|)``.

``sqrt(|x|)`` has an infinite slope at ``x = 0``, which makes a stiff integrator's Jacobian singular
where a pressure difference changes sign. Modelica.Fluid.Utilities.regRoot removes it with the
rational form ``x / (x^2 + delta^2)^(1/4)``, which is smooth everywhere but differs from the root
for every ``x`` (about 2 % at ``|x| = 10 delta``). The project contract (docs/architecture.md) asks
for the exact root beyond ``delta`` instead, so here the transition is piecewise:

    reg_root(x, delta) = sign(x) * sqrt(|x|)                      for |x| >= delta
                       = sqrt(delta) * f(x / delta)               for |x| <  delta
    f(xi) = (45 xi - 18 xi^3 + 5 xi^5) / 32

``f`` is the unique odd quintic with f(1) = 1, f'(1) = 1/2, f''(1) = -1/4, i.e. the value, slope and
curvature of ``sqrt`` at ``|x| = delta`` (so the blend is C2 there). Its slope
f'(xi) = (45 - 54 xi^2 + 25 xi^4) / 32 has no real zero (discriminant 54^2 - 4*45*25 < 0), so the
function is strictly increasing; the slope at 0 is finite: 45 / (32 sqrt(delta)) ~ 1.41 / sqrt(delta).
Derivation and tests: docs/model-notes.md (numerics), test/test_numerics_regroot.py.

Units: ``x`` in any unit U (normally a pressure difference in Pa), ``delta`` in the same unit U (> 0);
the result is in U^(1/2).
"""
import math

import numpy as np

from twin_numerics.jit import jitable

__all__ = ["reg_root", "reg_root_der", "reg_root_np", "reg_root_der_np"]

_A1 = 45.0 / 32.0
_A3 = -18.0 / 32.0
_A5 = 5.0 / 32.0


def reg_root(x, delta):
    """Regularised sign(x)*sqrt(|x|) (scalar, math module).

    x: argument [U], delta: transition half-width [U] (> 0). Returns [U^(1/2)].
    Exact root for |x| >= delta; C2 odd quintic blend below (module docstring).
    """
    if not (delta > 0.0 and delta < math.inf):
        raise ValueError("reg_root: delta accepted > 0 and finite (same unit as x)")
    if x >= delta:
        return math.sqrt(x)
    if x <= -delta:
        return -math.sqrt(-x)
    if x != x:  # NaN in, NaN would come out: refuse loudly
        raise FloatingPointError("reg_root: x is NaN")
    xi = x / delta
    xi2 = xi * xi
    return math.sqrt(delta) * xi * (_A1 + xi2 * (_A3 + xi2 * _A5))


reg_root = jitable(reg_root)


def reg_root_der(x, delta):
    """d reg_root / dx (scalar) [U^(-1/2)]; finite everywhere, 45/(32 sqrt(delta)) at x = 0."""
    if not (delta > 0.0 and delta < math.inf):
        raise ValueError("reg_root_der: delta accepted > 0 and finite (same unit as x)")
    ax = -x if x < 0.0 else x
    if ax >= delta:
        return 0.5 / math.sqrt(ax)
    if x != x:
        raise FloatingPointError("reg_root_der: x is NaN")
    xi2 = (x / delta) ** 2
    return (_A1 + xi2 * (3.0 * _A3 + xi2 * 5.0 * _A5)) / math.sqrt(delta)


reg_root_der = jitable(reg_root_der)


def reg_root_np(x, delta):
    """Vectorised reg_root: x array-like [U], delta scalar or broadcastable [U] (> 0)."""
    x = np.asarray(x, dtype=float)
    delta = np.asarray(delta, dtype=float)
    if not np.all(delta > 0.0):
        raise ValueError("reg_root_np: delta must be > 0 (same unit as x)")
    ax = np.abs(x)
    inner = ax < delta
    xi = x / delta
    xi2 = xi * xi
    poly = np.sqrt(delta) * xi * (_A1 + xi2 * (_A3 + xi2 * _A5))
    root = np.sign(x) * np.sqrt(ax)
    return np.where(inner, poly, root)


def reg_root_der_np(x, delta):
    """Vectorised reg_root_der [U^(-1/2)]."""
    x = np.asarray(x, dtype=float)
    delta = np.asarray(delta, dtype=float)
    if not np.all(delta > 0.0):
        raise ValueError("reg_root_der_np: delta must be > 0 (same unit as x)")
    ax = np.abs(x)
    inner = ax < delta
    xi2 = (x / delta) ** 2
    poly = (_A1 + xi2 * (3.0 * _A3 + xi2 * 5.0 * _A5)) / np.sqrt(delta)
    with np.errstate(divide="ignore"):
        root = 0.5 / np.sqrt(np.where(inner, delta, ax))
    return np.where(inner, poly, root)
