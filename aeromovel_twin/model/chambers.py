"""Pipe chambers: pressure dynamics with the moving vehicle, eqs. (10)-(14).

Chamber 1 is the Gasometro side of the vehicle, chamber 2 the Fazenda side, in both directions of
travel: V1 = A (x - x_end,G) = V_o1 + A x, V2 = A (x_end,F - x) = V_o2 + A (L - x).

    (12) dp1al/dt = -p1al k A x' / V1 + R k T m1 / V1
    (14) dp2al/dt = +p2al k A x' / V2 + R k T m2 / V2
    (11) p1 = p1al + f L x'|x'| p1al / (2 D R T)      (entrance pressure, head loss)
    (13) p2 = p2al - f L x'|x'| p2al / (2 D R T)

L is the length of moving air between the port (the PPU junction, an atmospheric valve) and the
piston, not the chamber length (issue 7; docs/model-notes.md Aeromovel §2). (10)'s heat term is
dropped as the paper does (adiabatic chambers). x'|x'| replaces x'^2 so that the head loss always
follows the air's direction (it moves with the vehicle). (12), (14) are one line each in the
plant's assembly (``plant.model``), with the chamber lengths floored at
``chambers.min_length_m``.
"""

from twin_numerics.jit import jitable

__all__ = ["entrance_pressure", "head_loss_gain"]


def head_loss_gain(f, D, R, T):
    """The factor f / (2 D R T) of (11), (13) [s^2/m^3]: friction factor f, diameter D [m]."""
    return f / (2.0 * D * R * T)


def entrance_pressure(p_al, signed_length, vv, gain):
    """Eqs. (11)/(13): pressure [Pa] at a port ``signed_length`` [m] from the piston: + for a port
    behind the piston in x (chamber 1, (11)), - for a port ahead (chamber 2, (13)); vv = x'|x'|
    [m^2/s^2]; gain = head_loss_gain(...)."""
    return p_al * (1.0 + gain * signed_length * vv)


entrance_pressure = jitable(entrance_pressure)
