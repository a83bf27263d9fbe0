"""The calibration targets of issues 9 and 25 on generated field data, measured (not a test: heavy).

    python benchmarks/calibration.py [--family N] [--coverage M] [--workers N] [--seed S]
                                     [--coverage-signals NAME ...] [--coverage-duration S]
                                     [--only family|coverage|roundtrip] [--out FILE] [--keep DIR]

Three parts (each prints one line per run and a summary; the last stdout line is one JSON object
with every figure, the machine and the date; ``--out FILE`` writes it too):

* ``roundtrip`` (issue 9, and issue 25's third case): the round trip with mass +8 %, piston
  leakage x1.5, the logger's clock 3 s early, noise on; mass, leakage area and the propulsion
  valve coefficient fitted from the defaults with the multi-start (``pneumatic-twins
  calibrate``'s code, 2 workers). Target: < 90 s wall on the 2-core machine, every estimate in
  its tolerance, ``fit_ok``.
* ``family`` (issue 25): N (>= 30) seeded generated round trips, each with its own hidden values
  (mass x U(0.8, 1.2), leakage area x logU(0.5, 3), valve coefficient x U(0.85, 1.15), GF seal
  friction x U(0.7, 1.3), the logger 0-10 s early) on 2-4 of those keys (mass always; the others
  at the defaults), and in about half of the runs each the sensors' zero offsets (p1al, p2al,
  each U(0, 2 kPa)) and the encoder scale (1 + U(-2 %, 2 %)); the drawn keys fitted from the
  defaults (the undrawn ones are at their defaults in the data too). Every run's encoder starts
  at a random phase. A run *recovers* the truth when mass is within 2 %, the plant's other keys
  within 10 %, an offset within 20 Pa (the estimate's sd is ~2 Pa, the noise 30 Pa) and the scale
  within 0.001 (a tenth of the drawn spread); a *silent wrong answer* is a run that does not and
  says ``fit_ok: true``. Targets: no silent wrong answer, >= 90 % recovered.
* ``coverage`` (issue 25): one truth (mass +10 %, leakage x2), M (>= 50) seeds, mass and leakage
  fitted from the defaults (a local fit, no design: the intervals are measured, not the search):
  the fraction of runs whose 95 % interval holds the truth, per parameter. Target 90-99 %.
  Fitted on ``--coverage-signals`` (default ``x p1al p2al``): each seed draws the pressure noise
  and the encoder's phase (the generator's random phase), so the seeds sample both errors; with
  ``x`` the phase ``aeromovel_sensors.encoder_phase`` is fitted too, as a nuisance (its truth
  differs per seed; its coverage is not a target). ``--coverage-duration S``: the first S s of
  the trip (a quarter of the cost with 60 s).
"""
import argparse
import datetime
import json
import math
import os
import sys
import tempfile
import time

import numpy as np

from _machine import machine  # benchmarks/_machine.py
from aeromovel_twin.analysis import calibration, compare, fieldgen

MASS = "aeromovel_plant.vehicle.mass_kg"
LEAK = "aeromovel_plant.leakage.piston_leak_area_m2"
KQM = "aeromovel_plant.valves.vp_k_qm"
SEAL = "aeromovel_plant.vehicle.seal_coulomb_gf_n"
OFF1 = "aeromovel_sensors.p1al_offset_pa"
OFF2 = "aeromovel_sensors.p2al_offset_pa"
SCALE = "aeromovel_sensors.encoder_scale"
PHASE = "aeromovel_sensors.encoder_phase"
NOMINAL = {MASS: 10922.0, LEAK: 0.005, KQM: 0.93, SEAL: 476.0, OFF1: 0.0, OFF2: 0.0, SCALE: 1.0}
#: relative tolerances of the plant's keys
TOL = {MASS: 0.02, LEAK: 0.10, KQM: 0.10, SEAL: 0.10}
#: absolute tolerances of the sensors' keys [Pa, -]
ABS_TOL = {OFF1: 20.0, OFF2: 20.0, SCALE: 0.001, PHASE: 0.1}


def _fit(d, name, truth, fit_keys, seed, offset, workers, duration_s=None, **kw):
    """Generate one field run with ``truth`` hidden (``duration_s``: the first seconds of the
    round trip, default all of it), import it, fit ``fit_keys``: a result row."""
    csv = os.path.join(d, f"{name}.csv")
    gen = fieldgen.generate(csv, sets=[f"{k}={v!r}" for k, v in truth.items()], seed=seed,
                            clock_offset_s=offset, duration_s=duration_s)
    bag = os.path.join(d, f"{name}_bag")
    compare.import_csv(csv, bag)
    t0, c0 = time.perf_counter(), time.process_time()
    rep = calibration.calibrate(bag, os.path.join(d, f"{name}_cal"), list(fit_keys),
                                workers=workers, plots=False, **kw)
    wall = time.perf_counter() - t0
    row = {"name": name, "seed": seed, "offset_s": offset, "fit": list(fit_keys),
           "fit_ok": rep["fit_ok"], "warning": rep["warning"], "converged": rep["converged"],
           "nfev": rep["nfev"], "runs": rep["runs"], "wall_s": wall,
           "cpu_s_parent": time.process_time() - c0, "cpu_s_runs": rep["cpu_time_s"],
           "s2": rep["s2"], "offset_error_s": rep["offset_s"] - offset, "estimates": {}}
    ok = True
    for k in fit_keys:
        e = rep["estimates"][k]
        true = gen["encoder_phase"] if k == PHASE else truth.get(k, NOMINAL[k])
        rel = e["value"] / true - 1.0 if true else float("nan")
        inside = e["ci95"] is not None and e["ci95"][0] <= true <= e["ci95"][1]
        ok &= (abs(e["value"] - true) <= ABS_TOL[k]) if k in ABS_TOL else abs(rel) <= TOL[k]
        row["estimates"][k] = {"true": true, "value": e["value"], "rel_error": rel,
                               "abs_error": e["value"] - true,
                               "ci95": e["ci95"], "covers": inside, "std": e["std"]}
    row["recovered"] = bool(ok)
    row["silent_wrong"] = (not ok) and rep["fit_ok"]
    row["rms_x_m"] = rep["signals"]["x"]["after"]["rms"]
    return row


def _line(row):
    errs = ", ".join(f"{k.rsplit('.', 1)[-1]} "
                     + (f"{v['abs_error']:+.4g}" if k in ABS_TOL else
                        f"{v['rel_error'] * 100:+.3f} %")
                     + ("" if v["covers"] else " (CI misses)") for k, v in row["estimates"].items())
    return (f"{row['name']}: {errs}; fit_ok {row['fit_ok']}, recovered {row['recovered']}, "
            f"{row['runs']} runs, {row['wall_s']:.1f} s" + (f"; {row['warning']}"
                                                             if row["warning"] else ""))


def family(d, n, seed, workers):
    rows = []
    for i in range(n):
        rng = np.random.default_rng([seed, i, 25])
        others = [LEAK, KQM, SEAL]
        k = int(rng.integers(1, 4))                 # 1-3 of the others: 2-4 keys in all
        keys = [MASS] + [others[j] for j in sorted(rng.choice(3, size=k, replace=False))]
        factors = {MASS: rng.uniform(0.8, 1.2), LEAK: math.exp(rng.uniform(math.log(0.5),
                                                                            math.log(3.0))),
                   KQM: rng.uniform(0.85, 1.15), SEAL: rng.uniform(0.7, 1.3)}
        truth = {key: NOMINAL[key] * factors[key] for key in keys}
        offset = round(float(rng.uniform(0.0, 10.0)), 1)
        # the sensors (their own draws after the plant's: the plant's truths as before)
        if rng.random() < 0.5:
            truth[OFF1], truth[OFF2] = (float(v) for v in rng.uniform(0.0, 2000.0, 2))
            keys += [OFF1, OFF2]
        if rng.random() < 0.5:
            truth[SCALE] = 1.0 + float(rng.uniform(-0.02, 0.02))
            keys.append(SCALE)
        row = _fit(d, f"family{i:02d}", truth, keys, seed=100 + i, offset=offset,
                   workers=workers)
        rows.append(row)
        print(_line(row), flush=True)
    rec = sum(r["recovered"] for r in rows)
    silent = sum(r["silent_wrong"] for r in rows)
    flagged = sum(not r["fit_ok"] for r in rows)
    summary = {"runs": n, "recovered": rec, "recovered_fraction": rec / n,
               "silent_wrong": silent, "flagged": flagged,
               "flagged_but_recovered": sum((not r["fit_ok"]) and r["recovered"] for r in rows),
               "wall_s_median": float(np.median([r["wall_s"] for r in rows])),
               "met": silent == 0 and rec / n >= 0.9}
    print(f"family: {rec}/{n} recovered ({100 * rec / n:.0f} %, target >= 90 %), {silent} silent "
          f"wrong answers (target 0), {flagged} flagged fit_ok false; "
          f"{'MET' if summary['met'] else 'NOT MET'}", flush=True)
    return {"summary": summary, "rows": rows}


def coverage(d, n, seed, workers, signals, duration_s=None):
    truth = {MASS: 1.10 * NOMINAL[MASS], LEAK: 2.0 * NOMINAL[LEAK]}
    rows = []
    # with the encoder in the fit, its grid's phase is a nuisance parameter (each seed draws one;
    # its mean shift of the position is fitted, the rest is the intervals' known covariance)
    keys = [MASS, LEAK] + ([PHASE] if "x" in signals else [])
    kw = {"bounds": [f"{PHASE}=0.0:0.999"]} if "x" in signals else {}
    for i in range(n):
        row = _fit(d, f"cov{i:02d}", truth, keys, seed=1000 + seed + i, offset=2.0,
                   workers=workers, starts=0, polish=1, fit_signals=list(signals),
                   duration_s=duration_s, **kw)
        rows.append(row)
        print(_line(row), flush=True)
    out = {}
    for k in truth:              # the phase is a nuisance: its truth differs per seed
        cov = sum(r["estimates"][k]["covers"] for r in rows) / n
        z = [(r["estimates"][k]["value"] - truth[k]) / r["estimates"][k]["std"] for r in rows
             if r["estimates"][k]["std"]]
        out[k] = {"coverage": cov, "met": 0.90 <= cov <= 0.99,
                  "z_std": float(np.std(z)) if z else None,
                  "rel_error_std": float(np.std([r["estimates"][k]["rel_error"] for r in rows])),
                  "rel_halfwidth_median": float(np.median(
                      [1.96 * r["estimates"][k]["std"] / truth[k] for r in rows
                       if r["estimates"][k]["std"]]))}
        print(f"coverage {k}: {100 * cov:.0f} % of {n} (target 90-99 %), std of (estimate - "
              f"truth) / std {out[k]['z_std']:.2f} (1 = honest) "
              f"{'MET' if out[k]['met'] else 'NOT MET'}", flush=True)
    return {"summary": out, "rows": rows, "signals": list(signals), "duration_s": duration_s}


def roundtrip(d, workers):
    truth = {MASS: 1.08 * NOMINAL[MASS], LEAK: 1.5 * NOMINAL[LEAK]}
    row = _fit(d, "roundtrip", truth, [MASS, LEAK, KQM], seed=3, offset=3.0, workers=workers)
    row["wall_met"] = row["wall_s"] < 90.0
    print(_line(row) + f"; wall target < 90 s {'MET' if row['wall_met'] else 'NOT MET'}",
          flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=25)
    ap.add_argument("--family", type=int, default=30, metavar="N")
    ap.add_argument("--coverage", type=int, default=50, metavar="M")
    ap.add_argument("--coverage-signals", nargs="+", default=["x", "p1al", "p2al"],
                    metavar="NAME")
    ap.add_argument("--coverage-duration", type=float, default=None, metavar="S",
                    help="coverage runs: the first S s of the round trip (default: all of it)")
    ap.add_argument("--only", choices=("family", "coverage", "roundtrip"), action="append")
    ap.add_argument("--out", metavar="FILE", help="also write the JSON result to FILE")
    ap.add_argument("--keep", metavar="DIR", help="write into DIR (default: a temporary directory)")
    a = ap.parse_args()
    parts = a.only or ["roundtrip", "family", "coverage"]
    mach = machine()
    d = a.keep or tempfile.mkdtemp(prefix="calibration_bench_")
    os.makedirs(d, exist_ok=True)
    out = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "machine": mach, "workers": a.workers, "seed": a.seed}
    t0 = time.perf_counter()
    if "roundtrip" in parts:
        out["roundtrip"] = roundtrip(d, a.workers)
    if "family" in parts:
        out["family"] = family(d, a.family, a.seed, a.workers)
    if "coverage" in parts:
        out["coverage"] = coverage(d, a.coverage, a.seed, a.workers, a.coverage_signals,
                                   a.coverage_duration)
    out["total_wall_s"] = time.perf_counter() - t0
    out["load_average_1min_after"] = os.getloadavg()[0]
    text = json.dumps(out, default=str)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    sys.exit(main())
