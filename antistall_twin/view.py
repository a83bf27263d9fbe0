"""What the views show of the anti-stall twin (twin_runtime.views): the topics behind each element of
the synoptic page (distributor, sylphons, actuator, valve) and the plot groups of the Foxglove and
PlotJuggler layouts (the actuator and valve signals of paper 000).

Registered in the entry point group ``pneumatic_twins.views`` (setup.py).
"""
from .nodes import topics as T

PROFILE = {
    "twin": "antistall",
    "prefix": "/antistall/",
    "params_node": None,
    "params_prefix": None,
    "params_keys": (),
    "roles": {
        "p2": T.P2_TOTAL,                       # Pa, compressor delivery p2*
        "ph": T.AMBIENT_PRESSURE,               # Pa, p_H
        "pc": T.COMMAND_PRESSURE,               # Pa, distributor command pressure p_C
        "pa": T.CHAMBER_A_PRESSURE,             # Pa, sylphon chamber A
        "pb": T.CHAMBER_B_PRESSURE,             # Pa, sylphon chamber B
        "flap": T.FLAP_POSITION,                # m, x
        "rod": T.ROD_POSITION,                  # m, y
        "rod_speed": T.ROD_SPEED,               # m/s
        "opening": T.VALVE_OPENING,             # 0..1
        "bleed": T.BLEED_MASS_FLOW,             # kg/s
        "stall_margin": T.STALL_MARGIN,         # -
    },
    "types": {},
    "charts": [
        ["Pressures", [["p2", "p2*", 1e-5, "bar"], ["pc", "p_C", 1e-5, "bar"]]],
        ["Rod position", [["rod", "y", 1e3, "mm"]]],
        ["Bleed flow", [["bleed", "bleed", 1.0, "kg/s"]]],
    ],
    "plots": [
        ["actuator", [
            ["compressor p2* and command pressure p_C [Pa]", [T.P2_TOTAL, T.COMMAND_PRESSURE]],
            ["sylphon chambers p_A, p_B [Pa]", [T.CHAMBER_A_PRESSURE, T.CHAMBER_B_PRESSURE]],
            ["flap x and rod y [m]", [T.FLAP_POSITION, T.ROD_POSITION]],
        ]],
        ["valve", [
            ["valve opening [-]", [T.VALVE_OPENING]],
            ["bleed mass flow [kg/s]", [T.BLEED_MASS_FLOW]],
            ["stall margin and its gain [-]", [T.STALL_MARGIN, T.STALL_MARGIN_GAIN]],
        ]],
    ],
    "scene": False,
}
