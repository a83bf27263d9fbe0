"""Wheel-rail adhesion, eqs. (2)-(4) (Hertz contact, Polach's method, Kalker's c11).

    (2) F_adh = 2 W mu / pi * (atan(eps) + eps / (1 + eps^2))
    (3) eps   = G pi a b c11 / (4 W mu) * Slip
    (4) Slip  = (v - w r) / max(|v|, |w r|)

W is a force (the load per wheel times g, N). The denominator of (4) is floored at ``v_reg`` so
that Slip stays finite at standstill (below v_reg the law becomes a stiff linear creep damper).
F_adh > 0 when the wheel turns slower than it rolls (braking): it acts against the vehicle in (1)
and drives the wheel in (5).

(2) rises monotonically to its asymptote W mu: a plateau, no peak (docs/model-notes.md). Polach's
extension of the same method (Polach 2005, "Creep forces in simulations of traction vehicles running
on adhesion limit", Wear 258) lets the friction coefficient fall with the slip velocity w = |v - w r|:

    (P) mu(w) = mu0 ((1 - A) exp(-B w) + A)

used in both (2) and (3). The paper does not use it: A = 1 (the default) is the paper's law exactly
(``falling_adhesion_force`` is then not called). It is there to study what an ABS gains on a rail
whose adhesion has a peak (issue 7).
"""
import math

from twin_numerics.jit import jitable

__all__ = ["creep", "adhesion_force", "eps_gain", "polach_friction", "falling_adhesion_force"]


def eps_gain(G, a, b, c11, W, mu):
    """The factor of Slip in (3) [-]: G pi a b c11 / (4 W mu); G [Pa], a, b [m], W [N]."""
    return G * math.pi * a * b * c11 / (4.0 * W * mu)


def creep(v, w, r, v_reg):
    """Eq. (4): longitudinal creep [-]; v [m/s], w [rad/s], r [m], v_reg [m/s]."""
    wr = w * r
    den = abs(v)
    if abs(wr) > den:
        den = abs(wr)
    if den < v_reg:
        den = v_reg
    return (v - wr) / den


creep = jitable(creep)


def adhesion_force(slip, W, mu, k_eps):
    """Eqs. (2)-(3): tangential force on one wheel [N] for creep ``slip``, load W [N], gain k_eps."""
    eps = k_eps * slip
    return 2.0 * W * mu / math.pi * (math.atan(eps) + eps / (1.0 + eps * eps))


adhesion_force = jitable(adhesion_force)


def polach_friction(mu0, slip_speed_mps, A, B):
    """(P): friction coefficient at the slip velocity w = |v - w r| [m/s]: mu0 ((1 - A) e^(-B w) + A);
    A [-] the ratio mu(inf)/mu0, B [s/m] the decay."""
    return mu0 * ((1.0 - A) * math.exp(-B * abs(slip_speed_mps)) + A)


polach_friction = jitable(polach_friction)


def falling_adhesion_force(slip, slip_speed_mps, W, mu0, k_eps0, A, B):
    """(2)-(3) with (P): mu = polach_friction(mu0, w, A, B) in (2), and in (3) (eps grows as mu falls:
    k_eps = k_eps0 mu0 / mu, k_eps0 the gain (3) at mu0) [N]."""
    mu = polach_friction(mu0, slip_speed_mps, A, B)
    return adhesion_force(slip, W, mu, k_eps0 * mu0 / mu)


falling_adhesion_force = jitable(falling_adhesion_force)
