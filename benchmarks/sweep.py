"""Benchmark of `pneumatic-twins sweep` (issue 10; not a test).

1. Throughput: N Aeromovel round trips (the graph's 240 s, random vehicle mass uniform on empty
   5 620 .. loaded 10 922 kg, run seeds from --seed, so the sensor noise differs run to run) three
   ways through the same driver (twin_runtime.sweep.driver.run_sweep): the serial engine (a plain
   loop in this process), the local engine (process pool, 2 workers) and the Dask engine
   (LocalCluster, 2 single-threaded worker processes). Ratios = serial wall / engine wall.
   Targets: local >= 1.8, dask >= 1.6. On a shared machine the three are disturbed differently;
   each engine's CPU share (its runs' CPU time / (wall x workers)) and a CPU-normalised ratio are
   printed too, and --order rotates the engines between repeats.
2. Identity: the three results.parquet tables are compared column by column without wall_time_s
   (the only column that may differ); also the CSVs with that column cut.
3. Overhead per run = (engine wall x workers - sum of the runs' own wall times) / runs, in % of the
   mean run: what spawning, shipping and collecting cost (includes the idle tail). Target < 5 %.
4. Memory: a 1 000-run sweep (cheap graph: the anti-stall twin, 0.2 s sim per run, local engine, 2
   workers) in a child process; its RSS is read from /proc/self/status after 10, 100, 500 and 1 000
   runs, plus the peak (VmHWM). Target < 500 MB.

    python benchmarks/sweep.py                      # all (about 15 min on 2 quiet cores)
    python benchmarks/sweep.py --runs 20 --mem-runs 200

The last line is one JSON object with every figure.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from twin_runtime.sweep.driver import run_sweep  # noqa: E402
from twin_runtime.sweep.spec import SweepSpec, parse_vary  # noqa: E402
from twin_runtime.sweep.table import read_table  # noqa: E402


def _aeromovel_spec(runs: int, seed: int) -> SweepSpec:
    return SweepSpec(graph="aeromovel", runs=runs, seed=seed,
                     vary=[parse_vary("aeromovel_plant.vehicle.mass_kg=uniform:5620:10922")])


def _table_wo_wall(out_dir):
    t = read_table(os.path.join(out_dir, "results.parquet"))
    t.pop("wall_time_s")
    t.pop("cpu_time_s")
    return t


def _csv_wo_wall(out_dir):
    with open(os.path.join(out_dir, "results.csv"), encoding="utf-8") as f:
        return [line.rsplit(",", 2)[0] for line in f]


def _one(engine, runs, seed, workers, tmp):
    out = os.path.join(tmp, engine)
    cpu0 = os.times()
    res = run_sweep(_aeromovel_spec(runs, seed), out, engine=engine, workers=workers)
    cpu1 = os.times()
    t = read_table(os.path.join(out, "results.parquet"))
    run_sum = float(sum(t["wall_time_s"]))
    cpu_sum = float(sum(t["cpu_time_s"]))
    n_workers = 1 if engine == "serial" else workers
    overhead = (res["wall_time_s"] * n_workers - run_sum) / runs
    mean_run = run_sum / runs
    fig = {"wall_s": res["wall_time_s"], "failed": res["failed"], "mean_run_s": mean_run,
           "overhead_per_run_s": overhead, "overhead_pct": 100.0 * overhead / mean_run,
           "driver_cpu_s": (cpu1.user - cpu0.user) + (cpu1.system - cpu0.system),
           "mean_run_cpu_s": cpu_sum / runs,
           # the share of its CPUs the engine's runs got (1.0 on an idle machine)
           "cpu_share": cpu_sum / (res["wall_time_s"] * n_workers)}
    print(f"{engine:>6}: {runs} runs in {res['wall_time_s']:.1f} s wall, mean run "
          f"{mean_run:.3f} s ({fig['mean_run_cpu_s']:.3f} CPU s, CPU share "
          f"{fig['cpu_share']:.2f}), overhead {overhead * 1000:.1f} ms/run ({fig['overhead_pct']:.2f} %), "
          f"failed {res['failed']}", flush=True)
    return out, fig


_MEM_CHILD = r"""
import json, os, sys
from twin_runtime.sweep.driver import run_sweep
from twin_runtime.sweep.spec import SweepSpec, parse_vary
def rss():
    out = {}
    with open('/proc/self/status') as f:
        for line in f:
            k, _, v = line.partition(':')
            if k in ('VmRSS', 'VmHWM'):
                out[k] = int(v.split()[0]) / 1024.0
    return out
marks = {}
def progress(done, total, failed):
    if done in (10, 100, 500, total):
        marks[done] = rss()['VmRSS']
n = int(sys.argv[2])
spec = SweepSpec(graph='antistall', runs=n, seed=5, duration_s=0.2,
                 vary=[parse_vary('antistall_plant.actuator.xi=uniform:20000:100000')])
res = run_sweep(spec, sys.argv[1], engine='local', workers=2, progress=progress)
print(json.dumps({'rss_mb_at': marks, 'peak_rss_mb': rss()['VmHWM'], 'wall_s': res['wall_time_s'],
                  'failed': res['failed'], 'runs': res['runs']}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--seed", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--mem-runs", type=int, default=1000)
    ap.add_argument("--skip", nargs="*", default=[], choices=["serial", "local", "dask", "memory"])
    ap.add_argument("--order", nargs=3, default=["serial", "local", "dask"],
                    choices=["serial", "local", "dask"],
                    help="order of the engines (rotate it between runs on a shared machine)")
    a = ap.parse_args(argv)
    result = {"machine": {"nproc": os.cpu_count(), "cpu": platform.processor() or platform.machine(),
                          "python": platform.python_version(),
                          "date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime())},
              "runs": a.runs, "workers": a.workers}
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="sweep-bench-") as tmp:
        outs = {}
        for engine in a.order:
            if engine in a.skip:
                continue
            outs[engine], result[engine] = _one(engine, a.runs, a.seed, a.workers, tmp)
        if "serial" in result:
            for engine in ("local", "dask"):
                if engine in result:
                    result[f"throughput_ratio_{engine}"] = (result["serial"]["wall_s"]
                                                            / result[engine]["wall_s"])
                    # the same ratio with every run at the CPU time it took (what an idle
                    # machine would show if the runs' CPU time does not change): workers x
                    # (serial CPU + overhead per run) / (engine CPU + overhead per run)
                    ser, eng = result["serial"], result[engine]
                    result[f"cpu_normalised_ratio_{engine}"] = (
                        a.workers * (ser["mean_run_cpu_s"] + ser["overhead_per_run_s"])
                        / (eng["mean_run_cpu_s"] + eng["overhead_per_run_s"]))
        if len(outs) > 1:
            names = list(outs)
            ref = _table_wo_wall(outs[names[0]])
            ref_csv = _csv_wo_wall(outs[names[0]])
            result["identical_tables"] = all(_table_wo_wall(outs[n]) == ref for n in names[1:])
            result["identical_csv"] = all(_csv_wo_wall(outs[n]) == ref_csv for n in names[1:])
            result["compared"] = names
        if "memory" not in a.skip:
            out = os.path.join(tmp, "memory")
            p = subprocess.run([sys.executable, "-c", _MEM_CHILD, out, str(a.mem_runs)],
                               capture_output=True, text=True, cwd=ROOT)
            if p.returncode != 0:
                print(p.stderr, file=sys.stderr)
            result["memory"] = json.loads(p.stdout.strip().splitlines()[-1])
            print(f"memory: {a.mem_runs} runs, driver RSS {result['memory']['rss_mb_at']} MB, "
                  f"peak {result['memory']['peak_rss_mb']:.1f} MB", flush=True)
    result["loadavg_before"] = load0
    result["loadavg_after"] = os.getloadavg()
    for k in ("throughput_ratio_local", "throughput_ratio_dask", "cpu_normalised_ratio_local",
              "cpu_normalised_ratio_dask"):
        if k in result:
            print(f"{k}: {result[k]:.3f}")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
