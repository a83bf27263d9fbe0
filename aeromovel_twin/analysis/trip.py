"""The paper's round trip as a pure-Python closed loop: PlantSimulator + TripSequencer, no nodes.

``simulate_trip(p)`` runs the default scenario (section 4.2) at a controller tick and returns plain
data: arrays of t and of every scalar output, the command timeline (changes only), the phase
timeline and the events (ramp, ppu_crossing, ppu_inversion, vp1_closed, stopped, departure: each
name, t_s, x_m) with the legs, computed with the same detector as the run summary
(``aeromovel_twin.analysis.summary.TripEvents``). ``replay_timeline`` re-integrates a given command
timeline with the ZohStepper or with scipy's solve_ivp (e.g. Radau at rtol 1e-9: the benchmark's
reference solution).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from aeromovel_twin.control.trip_sequencer import LINE_KEYS, TripSequencer, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams, ParameterError
from aeromovel_twin.model.plant import STATE_NAMES, Inputs, compile_constants, input_tuple, rhs
from aeromovel_twin.model.simulator import DEFAULT_ATOL, PlantSimulator

__all__ = ["simulate_trip", "replay_timeline", "trip_events", "SCALAR_OUTPUTS", "TripParams"]


@dataclass(frozen=True, eq=False)
class TripParams(AeromovelParams):
    """AeromovelParams read from a params file with what else the trip needs from it
    (``aeromovel_twin.load_params``): ``trip_sequencer`` (the ``aeromovel_trip_sequencer`` section,
    TripSequencerParams on the file's line) and ``tick_s`` (the sequencer's tick). ``simulate_trip``
    uses both, so the notebook trip is the CLI's trip for the same file. ``ignored``: the keys of
    the file that neither the plant nor the sequencer takes (``section.key``); ``files``.

    It is an AeromovelParams (PlantSimulator, ``.vehicle``...); equal to an AeromovelParams with
    the same model values; ``replace``/``dataclasses.replace`` keep the sequencer part."""

    trip_sequencer: TripSequencerParams | None = None
    tick_s: float | None = None
    ignored: tuple = ()
    files: tuple = ()

    def __eq__(self, other):
        if isinstance(other, TripParams):
            return (self.to_dict(), self.trip_sequencer, self.tick_s) == \
                (other.to_dict(), other.trip_sequencer, other.tick_s)
        if isinstance(other, AeromovelParams):
            return self.to_dict() == other.to_dict()
        return NotImplemented

    __hash__ = None

    def plant(self) -> AeromovelParams:
        """The model parameters alone (a plain AeromovelParams)."""
        return AeromovelParams.from_dict(self.to_dict())

    def replace(self, **dotted) -> "TripParams":
        new = AeromovelParams.replace(self, **dotted)
        return dataclasses.replace(self, **{n: getattr(new, n) for n in new.to_dict()})

SCALAR_OUTPUTS = ("position_m", "speed_mps", "acceleration_mps2", "p1al_pa", "p2al_pa", "p1_pa",
                  "p2_pa", "maintenance_pa", "ppu_outlet_pa", "ppu_inlet_pa", "ppu_distribution_pa",
                  "blower_mass_flow_kgps", "blower_power_w", "brake_pressure_pa", "m_vp1_kgps",
                  "adhesion_force_n")


def trip_events(p: AeromovelParams, t, x, v, power, phases, commands, acceleration=None,
                wheels=None, reference=None):
    """Events and legs with the summary's detector, from arrays t, x, v, power and the timelines
    (optional arrays: acceleration [m/s^2], wheels (n x trucks) [rad/s], reference (n x 5))."""
    from aeromovel_twin.analysis.summary import TOPICS, TripEvents, line_geometry

    ev = TripEvents(line_geometry(p), wheel_radius_m=p.vehicle.wheel_radius_m)
    ci = 0
    pi = 0
    for i in range(len(t)):
        ti = float(t[i])
        while pi < len(phases) and phases[pi][0] <= ti + 1e-12:
            ev.feed(TOPICS["phase"], phases[pi][0], phases[pi][1])
            pi += 1
        while ci < len(commands) and commands[ci][0] <= ti + 1e-12:
            tc, cmd = commands[ci]
            ev.feed(TOPICS["ppu_mode"], tc, cmd["ppu_mode"])
            ev.feed(TOPICS["vp1"], tc, cmd["vp1"])
            ci += 1
        ev.feed(TOPICS["position"], ti, float(x[i]))
        if reference is not None:
            ev.feed(TOPICS["reference"], ti, [float(r) for r in reference[i]])
        ev.feed(TOPICS["speed"], ti, float(v[i]))
        if acceleration is not None:
            ev.feed(TOPICS["acceleration"], ti, float(acceleration[i]))
        if wheels is not None:
            ev.feed(TOPICS["wheels"], ti, [float(w) for w in wheels[i]])
        ev.feed(TOPICS["power"], ti, float(power[i]))
    return ev.result()


def simulate_trip(p: AeromovelParams | None = None, sequencer_params: TripSequencerParams | None = None,
                  tick_s: float | None = None, duration_s: float | None = None, rtol: float = 1e-6,
                  atol=DEFAULT_ATOL, events: bool = True, max_duration_s: float = 600.0,
                  jac_max_age=None) -> dict:
    """Run the trip; returns a dict of plain data.

    Keys: ``t`` (ndarray [s]), ``outputs`` ({name: ndarray} for SCALAR_OUTPUTS plus
    ``wheel_speed_radps`` (n x 2)), ``state`` (n x 10), ``commands`` ([(t_s, dict)] at changes),
    ``phases`` ([(t_s, phase)]), ``events`` and ``legs`` (as in the run summary), ``stats``
    (stepper statistics), ``tick_s``. ``p`` from ``aeromovel_twin.load_params(file)`` (a
    TripParams) brings the file's sequencer section and tick: the CLI's trip for that file; an
    explicit ``sequencer_params`` / ``tick_s`` wins (default tick 0.05 s). The sequencer acts at t = k * tick_s on the true position and
    speed; its commands are held over the next tick (ZOH). Without ``duration_s`` the run ends one
    tick after the sequencer reaches ``done`` (or at ``max_duration_s``).
    """
    p = p if p is not None else AeromovelParams()
    if sequencer_params is None:
        sequencer_params = getattr(p, "trip_sequencer", None)
    if tick_s is None:
        tick_s = getattr(p, "tick_s", None) or 0.05
    sp = sequencer_params if sequencer_params is not None else TripSequencerParams.from_line(p.line)
    for key in LINE_KEYS:   # one line geometry: the sequencer acts on the plant's positions
        if getattr(sp, key) != getattr(p.line, key):
            raise ParameterError(key, getattr(sp, key),
                                 f"line.{key} = {getattr(p.line, key):g} m of the plant "
                                 "(build the sequencer's params with TripSequencerParams.from_line)")
    if not (tick_s > 0.0 and math.isfinite(tick_s)):
        raise ValueError(f"tick_s = {tick_s!r}: accepted > 0 s")
    seq = TripSequencer(sp)
    sim = PlantSimulator(p, rtol=rtol, atol=atol, jac_max_age=jac_max_age)
    n_max = int(round((duration_s if duration_s is not None else max_duration_s) / tick_s))
    ts, states, outs = [], [], {k: [] for k in SCALAR_OUTPUTS}
    wheels = []
    commands, phases = [], []
    last_cmd = None
    last_phase = None
    u = None
    done_at = None
    for k in range(n_max + 1):
        t = k * tick_s
        x = sim.x
        phase, cmd = seq.step(t, x[0], x[1])
        if phase != last_phase:
            phases.append((t, phase))
            last_phase = phase
        if cmd != last_cmd:
            commands.append((t, dict(cmd)))
            last_cmd = cmd
            u = Inputs(**cmd)
        o = sim.outputs(u)
        ts.append(t)
        states.append(x)
        for name in SCALAR_OUTPUTS:
            outs[name].append(o[name])
        wheels.append(o["wheel_speed_radps"])
        if duration_s is None and phase == "done":
            if done_at is None:
                done_at = k
            elif k > done_at:
                break
        if k == n_max:
            break
        sim.advance((k + 1) * tick_s, u)
    res = {
        "t": np.array(ts), "state": np.array(states), "state_names": STATE_NAMES,
        "outputs": {k: np.array(v) for k, v in outs.items()},
        "commands": commands, "phases": phases, "stats": dict(sim.stats), "tick_s": tick_s,
    }
    res["outputs"]["wheel_speed_radps"] = np.array(wheels)
    if events:
        ev = trip_events(p, res["t"], res["outputs"]["position_m"], res["outputs"]["speed_mps"],
                         res["outputs"]["blower_power_w"], phases, commands,
                         acceleration=res["outputs"]["acceleration_mps2"],
                         wheels=res["outputs"]["wheel_speed_radps"])
        res["events"] = ev.get("events", [])
        res["legs"] = ev.get("legs", [])
    return res


def replay_timeline(p: AeromovelParams, commands, t_end_s: float, sample_s: float = 0.05,
                    method: str = "zoh", rtol: float = 1e-6, atol=DEFAULT_ATOL, x0=None):
    """Integrate the plant under a given command timeline [(t_s, commands dict)] to t_end_s.

    method 'zoh': PlantSimulator (the twin's integrator); any other value is passed to
    scipy.integrate.solve_ivp (e.g. 'Radau', 'BDF', 'LSODA'), restarted at each command change, with
    dense output sampled at the grid. Returns (t ndarray [s], states ndarray n x 10).
    """
    from aeromovel_twin.model.plant import initial_state

    grid = np.arange(0.0, t_end_s + 0.5 * sample_s, sample_s)
    cmds = sorted(((float(t), c) for t, c in commands), key=lambda tc: tc[0])
    if not cmds or cmds[0][0] > 0.0:
        cmds.insert(0, (0.0, {}))
    x = list(initial_state(p)) if x0 is None else [float(v) for v in x0]
    seg_u = [input_tuple(Inputs(**c)) for _, c in cmds]
    seg_t = [t for t, _ in cmds] + [math.inf]
    out = np.empty((len(grid), len(x)))
    if method == "zoh":
        sim = PlantSimulator(p, x0=x, rtol=rtol, atol=atol)
        j = 0
        for i, tg in enumerate(grid):
            while seg_t[j + 1] <= tg - 1e-12:  # a change before tg: step to it, then switch
                if seg_t[j + 1] > sim.t:
                    sim.advance(seg_t[j + 1], seg_u[j])
                j += 1
            if tg > sim.t:
                sim.advance(tg, seg_u[j])
            out[i] = sim.x
        return grid, out
    from scipy.integrate import solve_ivp

    c = compile_constants(p)
    at = np.broadcast_to(np.asarray(atol, dtype=float), (len(x),))
    t0 = 0.0
    i = 0
    for j in range(len(cmds)):
        t1 = min(seg_t[j + 1], t_end_s)
        if t1 <= t0:
            continue
        U = seg_u[j]
        sol = solve_ivp(lambda t, y: rhs(t, y.tolist(), U, c), (t0, t1), x, method=method,
                        rtol=rtol, atol=at, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"solve_ivp({method}) failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        while i < len(grid) and grid[i] <= t1 + 1e-12:
            out[i] = sol.sol(grid[i])
            i += 1
        x = sol.y[:, -1].tolist()
        t0 = t1
        if t0 >= t_end_s:
            break
    out[i:] = x
    return grid, out
