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

import math

import numpy as np

from aeromovel_twin.control.profile import ProfileLimits
from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.control.trip_sequencer import ClosedLoopParams, ClosedLoopSequencer, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.sensors import AeromovelSensors, SensorParams
from aeromovel_twin.model.simulator import PlantSimulator

__all__ = ["simulate_closed_loop", "STANDIN_ARRIVAL_WINDOW_M"]

#: the sequencer's arrival window with the air-brake stand-in (it stops ~60 m off the stations) [m]
STANDIN_ARRIVAL_WINDOW_M = 100.0

_OUT = ("position_m", "speed_mps", "acceleration_mps2", "p1al_pa", "p2al_pa", "ppu_distribution_pa",
        "blower_power_w", "brake_pressure_pa", "buffer_force_n", "wheel_speed_radps")


def simulate_closed_loop(p: AeromovelParams | None = None, seq_params: TripSequencerParams | None = None,
                         closed: ClosedLoopParams | None = None, limits: ProfileLimits | None = None,
                         cascade: CascadeParams | None = None, sensors: SensorParams | None = None,
                         brake_factory=None, tick_s=0.05, max_duration_s=400.0, requests=(),
                         controller_plant=None):
    """requests: [(t_s, 'next_station'|'immediate'|'cancel')]. brake_factory(traj) -> an object with
    ``step(t, phase, ref, segment, x, v, p1al, p2al) -> commands`` (default: the trajectory side's
    ``AirBrakeStandIn``: not a station stop, it ends ~60 m off the stations (measured 2026-12-16:
    at 715 m and 59.5 m); this loop is for tuning the propulsion, the station-stop figures come
    from the graph with the brake controller, ``run_graph``; with it and no ``closed`` the
    sequencer's arrival window is ``STANDIN_ARRIVAL_WINDOW_M``).
    controller_plant: the AeromovelParams the controllers' model knows (default: p with the
    nominal mass; the mass is never read from it)."""
    p = p if p is not None else AeromovelParams()
    sp = seq_params if seq_params is not None else TripSequencerParams.from_line(p.line, dwell_s=10.0)
    if closed is None and brake_factory is None:
        # the stand-in is no station stop: its stops (~60 m off) count as arrivals
        closed = ClosedLoopParams(arrival_window_m=STANDIN_ARRIVAL_WINDOW_M)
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


# ---------------------------------------------------------------------------------------------
# The closed-loop GRAPH on the local backend, with the true plant signals of every tick

def run_graph(graph="aeromovel_closed_loop", sets=(), stop_nodes=(), duration_s=None, log_stream=None,
              requests=()):
    """Run a graph in-process (local backend, deterministic) and collect per tick the TRUE plant
    outputs (position, speed, acceleration, buffer force, wheel speeds), the phase, the last
    trajectory reference and the plant status changes. ``sets``: ``--set`` strings;
    ``stop_nodes``: [(node, t_s)] removed at t_s; ``requests``: [(t_s, text)] published on the
    stop-request topic by an operator node. Returns (summary dict, recording dict of arrays)."""
    import io

    from twin_runtime.graph import build_local

    from aeromovel_twin import topics as T

    b = build_local(graph, sets=list(sets), log_stream=log_stream if log_stream is not None else io.StringIO())
    for name, t in stop_nodes:
        b.graph.remove_node_at(name, float(t))
    plant = b.instances["aeromovel_plant"]
    if requests:
        from twin_runtime.msg import String
        op = b.graph.create_node("operator")
        pub = op.create_publisher(String, T.STOP_REQUEST, 10)
        pending = sorted((float(t), str(text)) for t, text in requests)
        clk = op.get_clock()

        def send():
            now = clk.now().nanoseconds * 1e-9
            while pending and pending[0][0] <= now + 1e-9:
                pub.publish(String(data=pending.pop(0)[1]))
        op.create_timer(0.05, send)
    rec = {"t": [], "x": [], "v": [], "a": [], "buffer": [], "w": [], "phase": [], "ref": [],
           "brake": []}
    state = {"phase": "", "ref": [math.nan] * 5}
    faults = []

    def on(topic, msg, t_ns):
        if topic == T.CLOCK:
            o = plant._good
            rec["t"].append(t_ns * 1e-9)
            rec["x"].append(o["position_m"])
            rec["v"].append(o["speed_mps"])
            rec["a"].append(o["acceleration_mps2"])
            rec["buffer"].append(o["buffer_force_n"])
            rec["w"].append(list(o["wheel_speed_radps"]))
            rec["brake"].append(o["brake_pressure_pa"])
            rec["phase"].append(state["phase"])
            rec["ref"].append(list(state["ref"]))
        elif topic == T.PHASE:
            state["phase"] = str(msg.data)
        elif topic == T.TRAJECTORY_REFERENCE:
            state["ref"] = list(msg.data)
        elif topic == T.PLANT_STATUS:
            if not faults or faults[-1][1] != msg.data:
                faults.append((t_ns * 1e-9, str(msg.data)))

    b.graph.add_listener(on, topics=[T.CLOCK, T.PHASE, T.TRAJECTORY_REFERENCE, T.PLANT_STATUS])
    b.run(duration_s)
    summary = b.summary_result()
    out = {k: np.array(v) if k != "phase" else v for k, v in rec.items()}
    out["status"] = faults
    out["logs"] = list(b.graph.logs)
    return summary, out


def ppu_inversion_dips(rec, ppu_m, window_s=10.0):
    """Per PPU crossing: |v| at the crossing minus the lowest |v| in the window_s after it [m/s]
    (the speed dip of the inversion; 0 if the speed does not fall). With a trajectory reference the
    window ends where the reference leaves the cruise (segment 1): the planned deceleration to the
    station is not a dip."""
    t, x, v = rec["t"], rec["x"], rec["v"]
    seg = rec["ref"][:, 4] if len(rec.get("ref", [])) else None
    dips = []
    for i in range(1, len(t)):
        if (x[i - 1] - ppu_m) * (x[i] - ppu_m) < 0.0:
            m = (t >= t[i]) & (t <= t[i] + window_s)
            if seg is not None and np.isfinite(seg[i]):
                j = i
                while j < len(t) and seg[j] == seg[i]:
                    j += 1
                m &= t < t[min(j, len(t) - 1)]
            dips.append({"t_s": float(t[i]), "speed_mps": float(abs(v[i])),
                         "dip_mps": float(max(0.0, abs(v[i]) - np.min(np.abs(v[m]))))})
    return dips
