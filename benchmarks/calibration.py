"""Issue 9's calibration targets on generated field data, measured (not a test: ~1 min).

    python benchmarks/calibration.py [--workers N] [--seed S] [--keep DIR]

Generates the round trip with the hidden parameters mass +15 %, piston leakage area x2, propulsion
valve coefficient -10 %, sensor noise on, the logger's clock 3.7 s early (the data of
``examples/run.csv`` for seed 3), calibrates the three parameters from the nominal set
(``pneumatic-twins calibrate``'s code, 2 worker processes by default) and prints each target:

* each estimate's relative error (target: 2 %, leakage 10 %) and whether its 95 % interval holds
  the truth;
* the offset's error (target 0.05 s);
* the position RMS error after calibration against the sensor-noise level pulse/sqrt(12);
* the wall time of the calibration (target < 60 s on the 2-core machine), runs, CPU.

The last line is one JSON object with every figure, the machine and the date.
"""
import argparse
import datetime
import json
import math
import os
import sys
import tempfile
import time

from _machine import machine  # benchmarks/_machine.py
from aeromovel_twin.analysis import calibration, compare, fieldgen

TRUTH = dict(fieldgen.EXAMPLE_HIDDEN)
TOL = {"aeromovel_plant.vehicle.mass_kg": 0.02, "aeromovel_plant.leakage.piston_leak_area_m2": 0.10,
       "aeromovel_plant.valves.vp_k_qm": 0.02}
OFFSET_S = 3.7


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--keep", metavar="DIR", help="write into DIR (default: a temporary directory)")
    a = ap.parse_args()
    mach = machine()
    d = a.keep or tempfile.mkdtemp(prefix="calibration_bench_")
    csv = os.path.join(d, "run.csv")
    t0 = time.perf_counter()
    fieldgen.generate(csv, sets=[f"{k}={v!r}" for k, v in TRUTH.items()], seed=a.seed,
                      clock_offset_s=OFFSET_S)
    t_gen = time.perf_counter() - t0
    bag = os.path.join(d, "field_bag")
    compare.import_csv(csv, bag)
    rep = calibration.calibrate(bag, os.path.join(d, "cal"), list(TRUTH), workers=a.workers,
                                plots=True, progress=sys.stderr if sys.stderr.isatty() else None)
    out = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": mach, "workers": a.workers, "seed": a.seed, "generate_s": round(t_gen, 2),
           "estimates": {}, "ok": True}
    for k, true in TRUTH.items():
        e = rep["estimates"][k]
        rel = e["value"] / true - 1.0
        inside = e["ci95"][0] <= true <= e["ci95"][1]
        ok = abs(rel) < TOL[k]
        out["ok"] &= ok
        out["estimates"][k] = {"true": true, "initial": e["initial"], "value": e["value"],
                               "rel_error": rel, "ci95": e["ci95"], "truth_in_ci95": inside,
                               "target": TOL[k], "met": ok}
        print(f"{k}: {e['initial']:.6g} -> {e['value']:.6g} (true {true:.6g}): error "
              f"{rel * 100:+.4f} % (target {TOL[k] * 100:g} %) {'MET' if ok else 'NOT MET'}; "
              f"95 % CI [{e['ci95'][0]:.6g}, {e['ci95'][1]:.6g}] "
              f"{'holds' if inside else 'misses'} the truth")
    off_err = rep["offset_s"] - OFFSET_S
    out["offset"] = {"true_s": OFFSET_S, "estimate_s": rep["offset_s"], "error_s": off_err,
                     "method": rep["alignment"]["method"], "quality": rep["alignment"]["quality"],
                     "met": abs(off_err) < 0.05}
    out["ok"] &= out["offset"]["met"]
    print(f"offset: {rep['offset_s']:.6g} s (true {OFFSET_S} s, error {off_err:+.3g} s, target "
          f"0.05 s, {rep['alignment']['method']}) {'MET' if abs(off_err) < 0.05 else 'NOT MET'}")
    sig = rep["signals"]
    level_x = 0.032 / math.sqrt(12.0)
    out["rms_after"] = {n: {"before": sig[n]["before"]["rms"], "after": sig[n]["after"]["rms"],
                            "sigma": sig[n].get("sigma")} for n in sig}
    x_ok = sig["x"]["after"]["rms"] <= 1.1 * level_x
    out["position_rms_met"] = x_ok
    out["ok"] &= x_ok
    print(f"position RMS error (twin true vs field): {sig['x']['before']['rms']:.4g} m before, "
          f"{sig['x']['after']['rms']:.4g} m after; sensor-noise level pulse/sqrt(12) = "
          f"{level_x:.4g} m {'MET' if x_ok else 'NOT MET'}")
    for n in ("p1al", "p2al"):
        print(f"{n} RMS error: {sig[n]['before']['rms']:.4g} Pa before, "
              f"{sig[n]['after']['rms']:.4g} Pa after (noise {sig[n]['sigma']:g} Pa)")
    wall_ok = rep["wall_time_s"] < 60.0
    out.update({"wall_time_s": rep["wall_time_s"], "runs": rep["runs"],
                "iterations": rep["iterations"], "cpu_time_s_in_runs": rep["cpu_time_s"],
                "cost_before": rep["cost_before"], "cost_after": rep["cost_after"],
                "s2": rep["s2"], "correlation": rep["correlation"], "wall_met": wall_ok,
                "load_average_1min_after": os.getloadavg()[0]})
    out["ok"] &= wall_ok
    print(f"calibration wall time: {rep['wall_time_s']:.1f} s for {rep['runs']} runs "
          f"({rep['iterations']} iterations, {rep['cpu_time_s']:.1f} s CPU in the runs, "
          f"{a.workers} workers; target < 60 s) {'MET' if wall_ok else 'NOT MET'}")
    print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
