"""What the views show of the Aeromovel twin (twin_runtime.views): the topics behind each element of
the synoptic page, the plot groups of the Foxglove and PlotJuggler layouts (figs. 9-11 of paper 001,
section 5, and the commands), and the line geometry the synoptic and the 3D scene draw to scale.

Registered in the entry point group ``pneumatic_twins.views`` (setup.py); the views import it through
that group, never directly (twin_runtime sits below the twins).
"""
from . import topics as T

#: the line.* parameters the views draw (aeromovel_twin.model.params LineParams; the graph's /**
#: section of porto_alegre.yaml gives them to every node)
LINE_KEYS = ("gasometro_m", "fazenda_m", "pipe_end_gasometro_m", "pipe_end_fazenda_m", "va1_m",
             "va2_m", "ppu_m")

PROFILE = {
    "twin": "aeromovel",
    "prefix": "/aeromovel/",
    # the node whose resolved parameters hold line.* (in a bag's custom_data, in a built graph)
    "params_node": "aeromovel_plant",
    "params_prefix": "line",
    "params_keys": LINE_KEYS,
    # synoptic element -> topic (std_msgs/Float64 unless the page says otherwise)
    "roles": {
        "position": T.POSITION,                 # m, the vehicle marker
        "speed": T.SPEED,                       # m/s
        "p1": T.P1AL,                           # Pa, chamber 1 (piston face)
        "p2": T.P2AL,                           # Pa, chamber 2
        "ppu_outlet": T.PPU_OUTLET,             # Pa
        "ppu_inlet": T.PPU_INLET,               # Pa
        "blower_speed": T.COMMANDS["blower_speed_radps"],   # rad/s (set-point)
        "blower_power": T.BLOWER_POWER,         # W
        "brake_pressure": T.BRAKE_PRESSURE,     # Pa
        "vp1": T.COMMANDS["vp1"],               # opening 0..1 (command)
        "vp2": T.COMMANDS["vp2"],
        "va1": T.COMMANDS["va1"],
        "va2": T.COMMANDS["va2"],
        "ppu_mode": T.COMMANDS["ppu_mode"],     # String
        "phase": T.PHASE,                       # String
        "status": T.PLANT_STATUS,               # String: ok | fault: ...
    },
    # roles whose topic is not std_msgs/msg/Float64
    "types": {"ppu_mode": "std_msgs/msg/String", "phase": "std_msgs/msg/String",
              "status": "std_msgs/msg/String"},
    # strip charts of the synoptic (last 60 s): title -> [(role, label, scale, unit)]
    "charts": [
        ["Speed", [["speed", "v", 1.0, "m/s"]]],
        ["Chamber pressures", [["p1", "p1al", 1e-3, "kPa"], ["p2", "p2al", 1e-3, "kPa"]]],
        ["Blower", [["blower_speed", "speed", 1.0, "rad/s"], ["blower_power", "power", 1e-3, "kW"]]],
    ],
    # the tabs of plots of the Foxglove and PlotJuggler layouts: [tab, [[title, topics]]] (each
    # topic a Float64: its .data)
    "plots": [
        ["figs. 9-11", [
            ["fig. 9a: chamber 1 pressure p1al [Pa]", [T.P1AL, T.MEASURED_P1AL]],
            ["fig. 9b: chamber 2 pressure p2al [Pa]", [T.P2AL, T.MEASURED_P2AL]],
            ["fig. 10a: acceleration [m/s^2]", [T.ACCELERATION, T.MEASURED_ACCELERATION]],
            ["fig. 10b: speed [m/s]", [T.SPEED, T.MEASURED_SPEED]],
            ["fig. 11: position [m]", [T.POSITION, T.MEASURED_POSITION]],
        ]],
        ["commands", [
            ["valve openings [-]", [T.COMMANDS[k] for k in ("vp1", "vp2", "va1", "va2")]],
            ["blower speed set-point [rad/s]", [T.COMMANDS["blower_speed_radps"]]],
            ["blower shaft power [W]", [T.BLOWER_POWER]],
            ["brake pressure, command and applied [Pa]",
             [T.COMMANDS["brake_pressure_pa"], T.BRAKE_PRESSURE]],
        ]],
    ],
    "scene": True,      # the 3D scene of the line (twin_runtime.views.scene)
}
