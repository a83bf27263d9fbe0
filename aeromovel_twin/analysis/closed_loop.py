"""The closed-loop round trip as a pure-Python loop (no nodes): PlantSimulator + the sensors model +
ClosedLoopSequencer + TrajectoryController + a brake law, one tick at a time, exactly the data flow
of config/aeromovel_closed_loop.graph.yaml (the controllers act on MEASURED signals; commands are
held over the next tick). Used to tune and to test the controllers quickly; the graph
(``pneumatic-twins run aeromovel_closed_loop``) is the reference run.

``simulate_closed_loop(p, brake=None, ...)`` returns plain data: ``t``, ``outputs`` (true plant
signals), ``reference`` (n x 5), ``phases``, ``commands`` (at changes), ``legs`` (the run
summary's detector).
"""
from __future__ import annotations

import numpy as np

from aeromovel_twin.control.profile import ProfileLimits
from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.control.trip_sequencer import ClosedLoopParams, ClosedLoopSequencer, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.sensors import AeromovelSensors, SensorParams
from aeromovel_twin.model.simulator import PlantSimulator

__all__ = ["simulate_closed_loop"]

_OUT = ("position_m", "speed_mps", "acceleration_mps2", "p1al_pa", "p2al_pa", "ppu_distribution_pa",
        "blower_power_w", "brake_pressure_pa", "buffer_force_n", "wheel_speed_radps")


def simulate_closed_loop(p: AeromovelParams | None = None, seq_params: TripSequencerParams | None = None,
                         closed: ClosedLoopParams | None = None, limits: ProfileLimits | None = None,
                         cascade: CascadeParams | None = None, sensors: SensorParams | None = None,
                         brake_factory=None, tick_s=0.05, max_duration_s=400.0, requests=(),
                         controller_plant=None):
    """requests: [(t_s, 'next_station'|'immediate'|'cancel')]. brake_factory(traj) -> an object with
    ``step(t, phase, ref, segment, x, v, p1al, p2al) -> commands`` (default: AirBrakeStandIn).
    controller_plant: the AeromovelParams the controllers' model knows (default: p with the
    nominal mass; the mass is never read from it)."""
    p = p if p is not None else AeromovelParams()
    sp = seq_params if seq_params is not None else TripSequencerParams.from_line(p.line, dwell_s=10.0)
    seq = ClosedLoopSequencer(sp, closed)
    traj = TrajectoryController(limits, cascade, controller_plant if controller_plant is not None else p)
    brake = brake_factory(traj) if brake_factory is not None else AirBrakeStandIn(traj.cascade)
    sens = AeromovelSensors(sensors, x0_m=p.line.gasometro_m)
    sim = PlantSimulator(p)
    u = Inputs()
    cmd = {}
    req = sorted(requests)
    ts, outs, refs, phases, commands = [], {k: [] for k in _OUT}, [], [], []
    seg = 3.0
    n = int(round(max_duration_s / tick_s))
    done_k = None
    o = sim.outputs(u)
    for k in range(n + 1):
        t = k * tick_s
        while req and req[0][0] <= t + 1e-12:
            seq.request(req.pop(0)[1])
        sens.observe_position(t, o["position_m"])
        sens.observe_pressures(t, o["p1al_pa"], o["p2al_pa"])
        m = sens.sample(t)
        meas = {"position_m": m.position_m, "speed_mps": m.speed_mps, "p1al_pa": m.p1al_pa,
                "p2al_pa": m.p2al_pa, "ppu_distribution_pa": o["ppu_distribution_pa"]}
        phase, setpoint, _ = seq.step(t, m.position_m, m.speed_mps, seg, 0.0)
        if not phases or phases[-1][1] != phase:
            phases.append((t, phase))
        ref, c = traj.update(t, phase, setpoint, meas)
        seg = ref[4]
        new = dict(cmd)
        new.update(c)
        if phase not in ("waiting", "gf_pull", "gf_push", "fg_pull", "fg_push", "safe_stop"):
            new.update(brake.step(t, phase, ref[:3], ref[4], m.position_m, m.speed_mps,
                                  m.p1al_pa, m.p2al_pa))
        if new != cmd:
            commands.append((t, dict(new)))
            cmd = new
            u = Inputs(vp1=cmd.get("vp1", 0.0), va1=cmd.get("va1", 0.0), va2=cmd.get("va2", 0.0),
                       ppu_mode=cmd.get("ppu_mode", "off"),
                       blower_speed_radps=cmd.get("blower_speed_radps", 0.0),
                       brake_pressure_pa=cmd.get("brake_pressure_pa", 0.0))
        o = sim.outputs(u)
        ts.append(t)
        for key in _OUT:
            outs[key].append(o[key])
        refs.append(ref)
        if phase == "done":
            if done_k is None:
                done_k = k
            elif k > done_k:
                break
        sim.advance((k + 1) * tick_s, u)
        o = sim.outputs(u)
    res = {"t": np.array(ts), "outputs": {k: np.array(v) for k, v in outs.items()},
           "reference": np.array(refs), "phases": phases, "commands": commands}
    from aeromovel_twin.analysis.trip import trip_events
    ev = trip_events(p, res["t"], res["outputs"]["position_m"], res["outputs"]["speed_mps"],
                     res["outputs"]["blower_power_w"], phases, commands,
                     acceleration=res["outputs"]["acceleration_mps2"],
                     wheels=res["outputs"]["wheel_speed_radps"], reference=res["reference"])
    res["events"], res["legs"] = ev["events"], ev["legs"]
    return res
