"""Re-run the Aeromovel calibration grids of docs/model-notes.md (Aeromovel) (section 7) and time the trip.

    python benchmarks/aeromovel_calibrate.py [--quick]

Prints one line per grid point and, as the last line, one JSON object with the default trip's events
(paper vs twin), the wall time, steps and rhs calls per tick and us per rhs call. Not a test (it takes
a minute or two).
"""
import argparse
import json
import time

from aeromovel_twin.analysis.trip import simulate_trip
from aeromovel_twin.control.trip_sequencer import TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, compile_constants, initial_state, input_tuple, rhs

PAPER = {"ramp": 23.0, "ppu_crossing": [47.0, 167.0], "ppu_inversion": 50.0}


def _events(r):
    ev = {}
    for e in r["events"]:
        ev.setdefault(e["name"], []).append((e["t_s"], e["x_m"]))
    return ev


def run(pk=None, sk=None):
    p = AeromovelParams().replace(**(pk or {}))
    sp = TripSequencerParams.for_line(p, **(sk or {}))
    return simulate_trip(p, sp)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the grids, time the default trip only")
    a = ap.parse_args()
    if not a.quick:
        for mm in (22.0, 26.0, 30.0):
            for pm in (24000.0, 30000.0, 36000.0):
                r = run({"blower.mass_flow_max_kgps": mm, "blower.pressure_max_pa": pm}, {"round_trip": 0})
                ev = _events(r)
                print(f"blower m_max={mm:g} kg/s p_max={pm:g} Pa: crossing {ev.get('ppu_crossing')}, "
                      f"max speed {r['legs'][0]['max_speed_mps']:.2f} m/s")
        # issue 7: after the head-loss fix (L = junction/valve-piston distance), m_max sets both
        # stops with the sequencer's values unchanged (docs/model-notes.md Aeromovel §7)
        for mm in (29.0, 29.3, 29.5, 30.0):
            r = run({"blower.mass_flow_max_kgps": mm})
            ev = _events(r)
            print(f"blower m_max={mm:g} kg/s: crossings {ev.get('ppu_crossing')}, stops "
                  f"{ev.get('stopped')}")
        for bd in (0.0, 2.5, 4.0):
            ev = _events(run(None, {"brake_delay_s": bd, "round_trip": 0}))
            print(f"brake delay {bd:g} s: GF stop {ev.get('stopped')}")
        for d in (120.0, 125.0, 130.0):
            ev = _events(run(None, {"brake_distance_fg_m": d}))
            print(f"FG Vp1 closing {d:g} m: stops {ev.get('stopped')}")
    p = AeromovelParams()
    t0 = time.perf_counter()
    r = simulate_trip(p)
    wall = time.perf_counter() - t0
    c = compile_constants(p)
    x = initial_state(p, 300.0)
    U = input_tuple(Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0))
    n = 20000
    t1 = time.perf_counter()
    for _ in range(n):
        rhs(0.0, x, U, c)
    us = (time.perf_counter() - t1) / n * 1e6
    ticks = len(r["t"]) - 1
    st = r["stats"]
    print(json.dumps({"paper": PAPER, "events": r["events"], "legs": r["legs"],
                      "sim_time_s": float(r["t"][-1]), "wall_time_s": round(wall, 3),
                      "real_time_factor": round(float(r["t"][-1]) / wall, 1),
                      "steps_per_tick": round(st["steps"] / ticks, 3),
                      "rhs_calls_per_tick": round(st["rhs_calls"] / ticks, 3),
                      "jacobians": st["jac_evals"], "us_per_rhs": round(us, 2)}))


if __name__ == "__main__":
    main()
