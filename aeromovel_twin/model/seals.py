"""Seals along the line (paper, section 6: "diverse levels of leakages and of resistive forces on
different parts of the trajectory"; not in its model, which has one seal everywhere).

``line.seal_positions_m`` x_i, ``line.seal_friction_factor`` f_i and ``line.seal_leak_factor`` l_i
(params.LineParams) are a table of n knots; between knots both factors are linear in x, beyond the
first and the last constant:

    (S1) f(x) = f_i + (f_(i+1) - f_i) (x - x_i) / (x_(i+1) - x_i)      (l(x) likewise)
    (S2) F_seal(x, x') = f(x) (F_seal1 tanh(x'/v_s) + B_seal x')        the seal friction of (1)
    (S3) A_leak(x) = l(x) A_leak                                       the piston leak (section 3.4)
    (S4) esp_seal L -> esp_seal Int_chamber l(s) ds                    the slot leak of a chamber

at the vehicle's position x (the piston seals and the slot's blades around the vehicle's struts
move with it; the slot's closed blades line each chamber, hence the integral (S4), exact for the
piecewise-linear l: ``leak_integral``). The factors are C0 in x (kinks at the knots): the vehicle
crosses a knot in one or two of the stepper's steps, whose error control takes the kink like any
other change of the force's slope (test_aeromovel_model_seals.py holds the step count). A table of
one knot is flat: f = f_0, l = l_0 everywhere (the default, f_0 = l_0 = 1: the paper's plant, to
the last bit: ``plant.model`` multiplies by 1.0).
"""
from __future__ import annotations

from twin_numerics.jit import jitable

from .params import SEAL_TABLE_MAX

__all__ = ["seal_factor", "leak_integral", "table_arrays", "SEAL_TABLE_MAX"]


def seal_factor(x, n, xs, fs):
    """(S1) the factor at x [m] of the table xs[:n] [m], fs[:n] [-] (linear, constant outside)."""
    if n == 1 or x <= xs[0]:
        return fs[0]
    if x >= xs[n - 1]:
        return fs[n - 1]
    i = 0
    while x > xs[i + 1]:
        i += 1
    s = (x - xs[i]) / (xs[i + 1] - xs[i])
    return fs[i] + (fs[i + 1] - fs[i]) * s


seal_factor = jitable(seal_factor)


def leak_integral(x, n, xs, ls, cum):
    """Int_{xs[0]}^{x} l(s) ds [m] (negative for x < xs[0]); cum[i] = the integral to xs[i]
    (``table_arrays``)."""
    if n == 1 or x <= xs[0]:
        return ls[0] * (x - xs[0])
    if x >= xs[n - 1]:
        return cum[n - 1] + ls[n - 1] * (x - xs[n - 1])
    i = 0
    while x > xs[i + 1]:
        i += 1
    d = x - xs[i]
    slope = (ls[i + 1] - ls[i]) / (xs[i + 1] - xs[i])
    return cum[i] + d * (ls[i] + 0.5 * slope * d)


leak_integral = jitable(leak_integral)


def table_arrays(line):
    """(n, xs, fs, ls, cum) of ``line``'s seal table as tuples of SEAL_TABLE_MAX floats (padded
    with the last knot), the form the compiled plant holds; cum as in ``leak_integral``."""
    xs, fs, ls = (list(map(float, v)) for v in (line.seal_positions_m, line.seal_friction_factor,
                                                line.seal_leak_factor))
    n = len(xs)
    cum = [0.0]
    for i in range(1, n):
        cum.append(cum[-1] + 0.5 * (ls[i - 1] + ls[i]) * (xs[i] - xs[i - 1]))
    pad = SEAL_TABLE_MAX - n
    return (n, tuple(xs + [xs[-1]] * pad), tuple(fs + [fs[-1]] * pad), tuple(ls + [ls[-1]] * pad),
            tuple(cum + [cum[-1]] * pad))
