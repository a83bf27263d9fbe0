"""The plant's state vector: ONE table (``STATE``) gives the order, names, units, integrator
tolerances and initial values; ``S`` (an IntEnum), ``STATE_NAMES``, ``DEFAULT_ATOL``,
``initial_state`` and ``plant.model`` (which reads ``x[S.X]`` ... through the ``iX`` ... ints)
are all derived from it. Adding a state is one row here plus its equation in ``plant.model``.
"""
from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from .params import AeromovelParams, ParameterError

__all__ = ["StateVar", "STATE", "S", "STATE_NAMES", "DEFAULT_ATOL", "ACTUATOR_STATES",
           "DERIVATIVE_READS", "JAC_SPARSITY", "initial_state"]


class StateVar(NamedTuple):
    """One state: enum ``key``, published ``name`` (with its unit), ``atol`` for the integrator
    (in the state's unit), ``start``: 'x0' (the start position), 'zero', 'p_atm', 'valve<i>'
    (the travel of a valve at rest at ``actuators.initial_openings[i]``) or 'blower'
    (``actuators.initial_blower_speed_radps``); ``doc``."""

    key: str
    name: str
    atol: float
    start: str
    doc: str


#: the state, in order (SI units)
STATE = (
    StateVar("X", "x_m", 1e-4, "x0", "vehicle position on the line, from Gasometro towards Fazenda [m]"),
    # 1e-6 m/s: below the 1e-4 m/s stiction band of the seals (docs/model-notes.md Aeromovel §9)
    StateVar("V", "v_mps", 1e-6, "zero", "vehicle speed dx/dt [m/s]"),
    StateVar("W1", "w_truck1_radps", 1e-4, "zero", "wheel angular speed, truck 1 (4 wheels lumped) [rad/s]"),
    StateVar("W2", "w_truck2_radps", 1e-4, "zero", "wheel angular speed, truck 2 [rad/s]"),
    StateVar("P1AL", "p1al_pa", 1.0, "p_atm", "pressure on the piston, chamber 1 (Gasometro side) [Pa]"),
    StateVar("P2AL", "p2al_pa", 1.0, "p_atm", "pressure on the piston, chamber 2 (Fazenda side) [Pa]"),
    StateVar("PMT", "p_maint_pa", 1.0, "p_atm", "pressure in the maintenance branch V_odesv [Pa]"),
    StateVar("P0", "p0_pa", 1.0, "p_atm", "PPU blower outlet p_0 [Pa]"),
    StateVar("PM1", "pm1_pa", 1.0, "p_atm", "PPU blower inlet p_-1 [Pa]"),
    StateVar("P01", "p01_pa", 1.0, "p_atm", "PPU distribution volume p_0-1 (valves 2, 4, Vp1) [Pa]"),
    # actuators (model/actuators.py): valve travels (A5)-(A7), 1e-5 of the stroke; the opening is
    # clip01(travel), so a closed valve rests at -deadband, an open one at 1 + deadband
    StateVar("ZVP1", "vp1_travel", 1e-5, "valve0", "Vp1 positioner travel (A6) [-]"),
    StateVar("ZVP2", "vp2_travel", 1e-5, "valve1", "Vp2 positioner travel [-]"),
    StateVar("ZVA1", "va1_travel", 1e-5, "valve2", "Va1 positioner travel [-]"),
    StateVar("ZVA2", "va2_travel", 1e-5, "valve3", "Va2 positioner travel [-]"),
    StateVar("ZU1", "ppu_v1_travel", 1e-5, "valve4", "PPU directional valve 1 travel [-]"),
    StateVar("ZU2", "ppu_v2_travel", 1e-5, "valve5", "PPU directional valve 2 travel [-]"),
    StateVar("ZU3", "ppu_v3_travel", 1e-5, "valve6", "PPU directional valve 3 travel [-]"),
    StateVar("ZU4", "ppu_v4_travel", 1e-5, "valve7", "PPU directional valve 4 travel [-]"),
    StateVar("WBL", "w_blower_radps", 1e-4, "blower", "blower rotor speed (A8) [rad/s]"),
    StateVar("PBR", "p_brake_pa", 1.0, "zero", "brake cylinder pressure (A12) [Pa]"),
)

#: the states each derivative reads in ``plant.model`` (by key): its Jacobian's sparsity, which
#: lets the stepper's difference Jacobian perturb 20 columns in 10 rhs calls. A dependence
#: missing here gives an approximate Jacobian (test_aeromovel_model_state holds it against
#: differences at random states)
DERIVATIVE_READS = {
    "X": "V",                                                      # dx/dt = v
    "V": "X V W1 W2 P1AL P2AL",                    # (1): seals, buffers, line; adhesion; piston
    "W1": "V W1 PBR",                                              # (5): creep (4), brake (6)
    "W2": "V W2 PBR",
    "P1AL": "X V P1AL P2AL PMT P01 ZVP1 ZVA1",     # (12): V1, (11), Vp1, Va1, leaks, V_odesv
    "P2AL": "X V P1AL P2AL PMT P01 ZVP1 ZVA2",     # (14)
    "PMT": "X P1AL P2AL PMT",                                      # V_odesv's junction
    "P0": "P0 PM1 P01 ZU3 ZU4 WBL",                                # (15): blower (18), V3, V4
    "PM1": "P0 PM1 P01 ZU1 ZU2 WBL",                               # (16): blower, V1, V2
    "P01": "X V P1AL P2AL P0 PM1 P01 ZVP1 ZU2 ZU4",                # (17): V2, V4, Vp1
    "ZVP1": "ZVP1", "ZVP2": "ZVP2", "ZVA1": "ZVA1", "ZVA2": "ZVA2",  # (A6) each positioner
    "ZU1": "ZU1", "ZU2": "ZU2", "ZU3": "ZU3", "ZU4": "ZU4",
    "WBL": "P0 PM1 WBL",                                           # (A8)-(A11): load (A9)
    "PBR": "PBR",                                                  # (A12)
}

#: state index by key: S.X == 0, S.V == 1, ...
S = IntEnum("S", [(s.key, i) for i, s in enumerate(STATE)])
S.__doc__ = "Index of each state in the state vector (order of ``STATE``)."
STATE_NAMES = tuple(s.name for s in STATE)
#: JAC_SPARSITY[i][j]: d x_i/dt may depend on x_j (DERIVATIVE_READS, state order)
JAC_SPARSITY = tuple(tuple(t.key in DERIVATIVE_READS[s.key].split() for t in STATE) for s in STATE)
#: per-state absolute tolerance of PlantSimulator, in the order of STATE_NAMES
DEFAULT_ATOL = tuple(s.atol for s in STATE)
#: the actuators' states (model/actuators.py): at rest when ``actuators.enabled`` is 0
ACTUATOR_STATES = tuple(int(S[k]) for k in ("ZVP1", "ZVP2", "ZVA1", "ZVA2", "ZU1", "ZU2", "ZU3",
                                            "ZU4", "WBL", "PBR"))


def initial_state(p: AeromovelParams, x0_m=None):
    """Vehicle at rest at x0_m (default Gasometro), wheels still, every volume at p_atm, the brake
    released, the valves at rest at ``actuators.initial_openings`` and the blower at
    ``actuators.initial_blower_speed_radps`` (the paper's test start)."""
    pa = p.gas.atmospheric_pressure_pa
    x0 = p.line.gasometro_m if x0_m is None else float(x0_m)
    if not (p.line.pipe_end_gasometro_m < x0 < p.line.pipe_end_fazenda_m) or not math.isfinite(x0):
        raise ParameterError("x0_m", x0_m, f"inside the pipe ({p.line.pipe_end_gasometro_m:g} m, "
                                           f"{p.line.pipe_end_fazenda_m:g} m)")
    from .actuators import valve_rest_travel
    a = p.actuators
    start = {"x0": x0, "zero": 0.0, "p_atm": pa, "blower": a.initial_blower_speed_radps}
    for i, u in enumerate(a.initial_openings):
        start[f"valve{i}"] = valve_rest_travel(u, a.valve_deadband)
    return [start[s.start] for s in STATE]
