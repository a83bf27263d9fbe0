"""Power propulsion unit (PPU): three control volumes and four directional valves, eqs. (15)-(17).

    (15) dp_0/dt   = R k T / V_0   (m_blower - m_3 - m_4)
    (16) dp_-1/dt  = R k T / V_-1  (m_1 + m_2 - m_blower)
    (17) dp_0-1/dt = R k T / V_0-1 (m_4 - m_2 - m_Vp1)

Valves (fig. 5, read from the signs of (15)-(17)): 1: atmosphere -> inlet, 2: distribution ->
inlet, 3: outlet -> atmosphere, 4: outlet -> distribution. Push: 1 and 4 open, 2 and 3 closed
(atmosphere -> blower -> Vp1 -> pipe); pull: 2 and 3 open (pipe -> Vp1 -> blower -> atmosphere);
off: all four closed. push_pull needs two PPUs: the Porto Alegre line has one, so the plant rejects
it (sanitize_inputs keeps the previous mode with a warning). (15)-(17) are one line each in the
plant's assembly (``plant.model``).
"""

__all__ = ["MODES", "ppu_valve_openings"]

MODES = ("push", "pull", "push_pull", "off")

_OPENINGS = {
    "push": (1.0, 0.0, 0.0, 1.0),
    "pull": (0.0, 1.0, 1.0, 0.0),
    "off": (0.0, 0.0, 0.0, 0.0),
}


def ppu_valve_openings(mode):
    """Openings (u1, u2, u3, u4) of the four directional valves for a PPU mode."""
    return _OPENINGS[mode]
