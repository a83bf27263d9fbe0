"""Benchmark of the Aeromovel twin: the paper's round trip three ways in one process (not a test).

(a) graph:      the full node graph (plant, sensors, trip sequencer + run summary) on the local
                backend with every topic recorded to a temporary bag: `pneumatic-twins run aeromovel
                --record DIR --json` called in-process;
(b) plain loop: the same model and sequencer without nodes: scipy.integrate.solve_ivp called once
                per controller tick (0.05 s, restarted every tick; BDF by default, the fastest of
                BDF/Radau/LSODA here), sequencer on the true position and speed;
(c) reference:  the command timeline recorded in (a) replayed with solve_ivp(Radau, rtol 1e-9,
                atol = the twin's atol / 1000), compared with the twin's published outputs at every
                tick (position; chamber pressures p1al, p2al; PPU pressures).

Prints the real-time factors, the speedup (a)/(b) and the largest deviations; the last line is one
JSON object: sim_time_s, rtf_graph, rtf_plain_loop, speedup, max_position_error_m,
max_pressure_error_pa (+ details: the same factors by process CPU time, *_cpu, which a shared machine
disturbs less than wall time). Goals (issue 4): rtf_graph >= 200 with recording, speedup >= 5,
deviation <= 5 cm and <= 20 Pa. ``--profile`` prints where the graph run spends its time.

    python benchmarks/aeromovel.py                 # the whole round trip (graph duration_s)
    python benchmarks/aeromovel.py --duration 60 --skip-reference
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import shutil
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import _machine  # noqa: E402  (benchmarks/_machine.py)
from aeromovel_twin.model.params import AeromovelParams  # noqa: E402
from aeromovel_twin.model.plant import STATE_NAMES, Inputs  # noqa: E402
from aeromovel_twin.model.simulator import DEFAULT_ATOL  # noqa: E402

COMMAND_TOPICS = {
    "/aeromovel/valves/vp1/command": "vp1", "/aeromovel/valves/vp2/command": "vp2",
    "/aeromovel/valves/va1/command": "va1", "/aeromovel/valves/va2/command": "va2",
    "/aeromovel/ppu/mode": "ppu_mode", "/aeromovel/blower/speed_command": "blower_speed_radps",
    "/aeromovel/brake/pressure_command": "brake_pressure_pa",
}
#: published topic -> state index, for the comparison with the reference
COMPARED = {
    "/aeromovel/vehicle/position": STATE_NAMES.index("x_m"),
    "/aeromovel/chamber1/pressure": STATE_NAMES.index("p1al_pa"),
    "/aeromovel/chamber2/pressure": STATE_NAMES.index("p2al_pa"),
    "/aeromovel/ppu/outlet_pressure": STATE_NAMES.index("p0_pa"),
    "/aeromovel/ppu/inlet_pressure": STATE_NAMES.index("pm1_pa"),
    "/aeromovel/ppu/distribution_pressure": STATE_NAMES.index("p01_pa"),
}
CHAMBER_TOPICS = ("/aeromovel/chamber1/pressure", "/aeromovel/chamber2/pressure")


def run_graph(duration_s, bag_dir, profile=False, graph="aeromovel"):
    """(a): the CLI's run in-process; returns (summary dict, wall seconds incl. build).

    summary["_cpu_s"]: process CPU time of the whole call (build, run, recorder close)."""
    from twin_runtime import cli

    argv = ["run", graph, "--record", bag_dir, "--json", "--quiet"]
    if duration_s is not None:
        argv += ["--duration", repr(float(duration_s))]
    out = io.StringIO()
    prof = None
    if profile:
        import cProfile
        prof = cProfile.Profile()
    t0 = time.perf_counter()
    c0 = time.process_time()
    with contextlib.redirect_stdout(out):
        if prof:
            prof.enable()
        status = cli.main(argv)
        if prof:
            prof.disable()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    if status not in (0, None):
        raise SystemExit(f"error: pneumatic-twins {' '.join(argv)} exited with {status}")
    summary = json.loads(out.getvalue().strip().splitlines()[-1])
    summary["_cpu_s"] = cpu
    if prof:
        import pstats
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(30)
        print("\n--- profile of the graph run (by own time) ---")
        print("\n".join(s.getvalue().splitlines()[:48]))
    return summary, wall


def run_plain_loop(duration_s, tick_s=0.05, method="BDF", rtol=1e-6):
    """(b): solve_ivp once per tick with the sequencer in the loop; returns (wall s, CPU s, state)."""
    from scipy.integrate import solve_ivp

    from aeromovel_twin.control.trip_sequencer import TripSequencer, TripSequencerParams
    from aeromovel_twin.model.plant import compile_constants, initial_state, input_tuple, rhs

    p = AeromovelParams()
    c = compile_constants(p)
    seq = TripSequencer(TripSequencerParams.for_line(p))
    atol = np.asarray(DEFAULT_ATOL, float)
    x = np.asarray(initial_state(p), float)
    n = int(round(duration_s / tick_s))
    t0 = time.perf_counter()
    c0 = time.process_time()
    for k in range(n):
        t = k * tick_s
        _, cmd = seq.step(t, float(x[0]), float(x[1]))
        U = input_tuple(Inputs(**cmd))
        sol = solve_ivp(lambda tt, y, U=U: rhs(tt, y.tolist(), U, c), (t, t + tick_s), x,
                        method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise SystemExit(f"error: plain loop: solve_ivp({method}) failed at t = {t:.2f} s: "
                             f"{sol.message}")
        x = sol.y[:, -1]
    return time.perf_counter() - t0, time.process_time() - c0, x


def breakdown(duration_s, repeats=2):
    """CPU seconds of: the model loop alone (simulate_trip), the graph without and with recording."""
    from twin_runtime.graph import build_local
    from twin_runtime.msg import type_name
    from twin_runtime.bag.recorder import Recorder

    from aeromovel_twin.analysis.trip import simulate_trip

    def graph(record):
        tmp = tempfile.mkdtemp(prefix="aeromovel_bd_")
        try:
            with open(os.devnull, "w") as null:
                b = build_local("aeromovel", log_stream=null)
                g = b.graph
                rec = None
                if record:
                    rec = Recorder(os.path.join(tmp, "bag"))
                    g.add_listener(rec.write, on_topic=lambda n, c: rec.add_topic(n, type_name(c)))
                c0 = time.process_time()
                g.run(int(round(duration_s * 1e9)))
                if rec is not None:
                    rec.close()
                return time.process_time() - c0
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    rows = []
    for _ in range(repeats):
        c0 = time.process_time()
        simulate_trip(duration_s=duration_s, events=False)
        rows.append((time.process_time() - c0, graph(False), graph(True)))
    best = [min(r[i] for r in rows) for i in range(3)]
    print(f"breakdown (CPU s, best of {repeats}): model loop {best[0]:.3f} (x{duration_s / best[0]:.0f}), "
          f"graph without recording {best[1]:.3f} (x{duration_s / best[1]:.0f}), with recording "
          f"{best[2]:.3f} (x{duration_s / best[2]:.0f}): model {best[0] / best[2]:.0%}, nodes + "
          f"executor {(best[1] - best[0]) / best[2]:.0%}, recording {(best[2] - best[1]) / best[2]:.0%}")
    return {"model_loop_cpu_s": round(best[0], 3), "graph_no_record_cpu_s": round(best[1], 3),
            "graph_record_cpu_s": round(best[2], 3)}


def command_timeline(bag_dir):
    """[(t_s, full commands dict)] from the command topics of a bag (changes applied in order)."""
    from twin_runtime.bag import reader as bag

    u = Inputs()
    current = {k: getattr(u, k) for k in COMMAND_TOPICS.values()}
    timeline = []
    for topic, t_ns, msg in bag.read_messages(bag_dir, topics=list(COMMAND_TOPICS)):
        current[COMMAND_TOPICS[topic]] = msg["data"]
        t = t_ns * 1e-9
        if timeline and abs(timeline[-1][0] - t) < 1e-12:
            timeline[-1] = (t, dict(current))
        elif not timeline or timeline[-1][1] != current:
            timeline.append((t, dict(current)))
    return timeline


def reference_errors(bag_dir, sim_time_s, tick_s=0.05, rtol=1e-9):
    """(c): Radau on the recorded timeline; returns (errors {topic: max abs}, wall s)."""
    from twin_runtime.bag import reader as bag

    from aeromovel_twin.analysis.trip import replay_timeline

    timeline = command_timeline(bag_dir)
    atol = tuple(a * 1e-3 for a in DEFAULT_ATOL)
    t0 = time.perf_counter()
    grid, ref = replay_timeline(AeromovelParams(), timeline, sim_time_s, sample_s=tick_s,
                                method="Radau", rtol=rtol, atol=atol)
    wall = time.perf_counter() - t0
    errors = {}
    for topic, j in COMPARED.items():
        t, v = bag.read_series(bag_dir, topic)
        k = np.rint(t / tick_s).astype(int)
        ok = k < len(grid)
        errors[topic] = float(np.max(np.abs(v[ok] - ref[k[ok], j])))
    return errors, wall, len(timeline)


def machine():
    import scipy
    return _machine.machine(numpy=np.__version__, scipy=scipy.__version__)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter,
                                 epilog="\n\n".join(__doc__.split("\n\n")[1:]))
    ap.add_argument("--duration", type=float, default=None,
                    help="sim time [s] (default: the graph's duration_s, the round trip)")
    ap.add_argument("--graph", default="aeromovel", help="graph name or file of (a) (default aeromovel)")
    ap.add_argument("--plain-method", default="BDF", help="solve_ivp method of the plain loop")
    ap.add_argument("--skip-plain", action="store_true", help="skip (b)")
    ap.add_argument("--skip-reference", action="store_true", help="skip (c)")
    ap.add_argument("--profile", action="store_true", help="cProfile the graph run (slower)")
    ap.add_argument("--breakdown", action="store_true",
                    help="also time (CPU) the model loop alone and the graph without recording")
    ap.add_argument("--keep-bag", metavar="DIR", default=None, help="copy the bag of (a) to DIR")
    args = ap.parse_args(argv)

    tmp = tempfile.mkdtemp(prefix="aeromovel_bench_")
    bag_dir = os.path.join(tmp, "bag")
    try:
        summary, wall_total = run_graph(args.duration, bag_dir, profile=args.profile, graph=args.graph)
        sim_time = float(summary["sim_time_s"])
        wall_run = float(summary["wall_time_s"])
        rtf_graph = sim_time / wall_run
        n_msgs = sum(summary["messages"].values())
        bag_bytes = sum(os.path.getsize(os.path.join(bag_dir, f)) for f in os.listdir(bag_dir))
        cpu_graph = summary["_cpu_s"]
        print(f"(a) graph + recording: {sim_time:.1f} s sim in {wall_run:.3f} s wall "
              f"(build + run + close {wall_total:.3f} s wall, {cpu_graph:.3f} s CPU): "
              f"x{rtf_graph:.1f} real time (x{sim_time / cpu_graph:.1f} by CPU time); "
              f"{n_msgs} messages, bag {bag_bytes / 1e6:.2f} MB")
        legs = summary.get("legs", [])
        for leg in legs:
            print(f"    leg {leg['from']} -> {leg['to']}: depart {leg['departure_s']} s, arrive "
                  f"{leg['arrival_s']} s at {leg['stop_position_m']} m, vmax {leg['max_speed_mps']} m/s")
        result = {"sim_time_s": sim_time, "rtf_graph": round(rtf_graph, 2)}
        cpu = {"rtf_graph_cpu": round(sim_time / cpu_graph, 2)}
        if not args.skip_plain:
            wall_plain, cpu_plain, _ = run_plain_loop(sim_time, method=args.plain_method)
            rtf_plain = sim_time / wall_plain
            print(f"(b) plain loop, solve_ivp({args.plain_method}) per 0.05 s tick: "
                  f"{wall_plain:.3f} s wall, {cpu_plain:.3f} s CPU: x{rtf_plain:.1f} real time "
                  f"(x{sim_time / cpu_plain:.1f} by CPU time)")
            cpu["rtf_plain_loop_cpu"] = round(sim_time / cpu_plain, 2)
            cpu["speedup_cpu"] = round(cpu_plain / cpu_graph, 3)
            result["rtf_plain_loop"] = round(rtf_plain, 2)
            result["speedup"] = round(rtf_graph / rtf_plain, 3)
            print(f"    speedup (a)/(b): {rtf_graph / rtf_plain:.2f} (by CPU time "
                  f"{cpu_plain / cpu_graph:.2f})")
        else:
            result["rtf_plain_loop"] = None
            result["speedup"] = None
        if not args.skip_reference:
            errors, wall_ref, n_cmd = reference_errors(bag_dir, sim_time)
            pos = errors["/aeromovel/vehicle/position"]
            p_ch = max(errors[t] for t in CHAMBER_TOPICS)
            p_all = max(v for t, v in errors.items() if t != "/aeromovel/vehicle/position")
            print(f"(c) reference Radau rtol 1e-9 on the {n_cmd} recorded command changes "
                  f"({wall_ref:.1f} s wall):")
            for t, v in errors.items():
                print(f"    max |twin - reference| {t}: {v:.4g} " + ("m" if "position" in t else "Pa"))
            result["max_position_error_m"] = round(pos, 6)
            result["max_pressure_error_pa"] = round(p_all, 4)
            result["max_chamber_pressure_error_pa"] = round(p_ch, 4)
        else:
            result["max_position_error_m"] = None
            result["max_pressure_error_pa"] = None
        goals = {"rtf_graph >= 200": rtf_graph >= 200}
        if result.get("speedup") is not None:
            goals["speedup >= 5"] = result["speedup"] >= 5
        if result.get("max_position_error_m") is not None:
            goals["position error <= 0.05 m"] = result["max_position_error_m"] <= 0.05
            goals["pressure error <= 20 Pa"] = result["max_pressure_error_pa"] <= 20.0
        print("goals: " + ", ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in goals.items()))
        result.update(cpu)
        if args.breakdown:
            result["breakdown"] = breakdown(sim_time)
        result["messages"] = n_msgs
        result["bag_bytes"] = bag_bytes
        result["machine"] = machine()
        if args.keep_bag:
            shutil.copytree(bag_dir, args.keep_bag)
        print(json.dumps(result))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
