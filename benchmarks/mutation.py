"""Mutation testing of pneumatic_twins with mutmut 3 (issue 11; run on demand, not in CI: it is slow).

    python benchmarks/mutation.py [MODULE ...] [--sample N] [--seed S] [--full] [--fresh]
                                  [--report-only] [--recheck TEST ...] [--docs docs/testing.md]

The mutated modules are configured in setup.cfg ([mutmut] only_mutate): aeromovel_twin/model,
control, analysis (not the plots), antistall_twin/model and analysis (not the plots), twin_numerics
and the runtime core (twin_runtime/params.py, graph.py, msg.py, clock.py, bag/cdr.py,
bag/recorder.py, bag/reader.py). mutmut copies the packages to mutants/, collects once which tests
reach each function (its "stats" run, the whole suite) and runs for each mutant only those tests
(pytest -x), so a mutant costs the covering tests, not the suite.

MODULE: dotted module names or prefixes (``twin_numerics``, ``aeromovel_twin.model.blower``) to
restrict the run; default all. ``--recheck auto`` (or test files) runs a run's survivors again
against whole test files (RECHECK_TESTS), because mutmut credits a module-scoped fixture's work to
the first test that used it only. ``--full`` runs every mutant of the selection (the whole population:
~20 000 mutants, days on this machine); otherwise a seeded sample of ``--sample`` mutants per
package (uniform within the package, ``--seed``), the statistical answer to the score with its
binomial 95 % interval (Wilson). ``--report-only`` reads the results mutmut stored and writes the
report without running. ``--fresh`` deletes mutants/ first (needed after the tests changed: the
stats run then maps the new tests).

It runs mutmut under ``nice -n 10`` with ONE worker by default (the machine's cores are shared;
``--jobs N`` for N, e.g. on a machine of your own). It prints the
table and writes it to docs/testing.md between the markers ``<!-- mutation:begin -->`` and
``<!-- mutation:end -->``, with the date, the machine, the sample and the survivors (each with the
mutated line; ``python -m mutmut show NAME`` prints the whole diff).

Score = (killed + timeout) / (killed + timeout + survived + no tests): a mutant no test reaches is
counted as a survivor (a module no test imports is exactly the gap issue 11 names).
"""
import argparse
import datetime
import glob
import json
import math
import os
import platform
import random
import re
import shutil
import subprocess
import sys
from collections import Counter, defaultdict

from _machine import cpu_model  # benchmarks/_machine.py

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the mutants run as Python: numba would compile mutmut's trampolines (twin_numerics/jit.py); the
# compiled plant is the same source, held to the Python stepper by test_aeromovel_model_integrator
os.environ["NUMBA_DISABLE_JIT"] = "1"
MUTANTS = os.path.join(ROOT, "mutants")
BEGIN, END = "<!-- mutation:begin -->", "<!-- mutation:end -->"

#: report packages: name -> module prefixes (the issue's "packages")
PACKAGES = {
    "aeromovel_twin.model": ("aeromovel_twin.model",),
    "aeromovel_twin.control": ("aeromovel_twin.control",),
    "aeromovel_twin.analysis": ("aeromovel_twin.analysis",),
    "antistall_twin (model, analysis)": ("antistall_twin.model", "antistall_twin.analysis"),
    "twin_numerics": ("twin_numerics",),
    "twin_runtime core": ("twin_runtime",),
}

#: --recheck's default tests per module prefix (longest match): mutmut maps a test to a function
#: only when the test itself calls it, so a module-scoped fixture (one simulation shared by many
#: tests, e.g. test_outputs_independent.py) is credited to its first test alone and a mutant
#: "survives" tests that would kill it; --recheck runs these files whole against each survivor.
RECHECK_TESTS = {
    "aeromovel_twin.model": ["test_aeromovel_model_*.py", "test_outputs_independent.py",
                             "test_properties_model.py", "test_aeromovel_watchdog_stop.py",
                             "test_aeromovel_nodes_sensors.py"],
    "aeromovel_twin.control": ["test_aeromovel_control_*.py", "test_aeromovel_closed_loop_inputs.py",
                               "test_aeromovel_closed_loop.py"],
    "aeromovel_twin.analysis": ["test_aeromovel_summary_legs.py", "test_aeromovel_trip_timeline.py",
                                "test_aeromovel_nodes_summary.py", "test_outputs_independent.py",
                                "test_replay_aeromovel.py", "test_aeromovel_closed_loop.py"],
    "antistall_twin": ["test_antistall_*.py", "test_outputs_independent.py",
                       "test_properties_model.py"],
    "twin_numerics": ["test_numerics_*.py", "test_properties_model.py"],
    "twin_runtime.bag": ["test_recorder_*.py", "test_properties_io.py"],
    "twin_runtime": ["test_runtime_*.py", "test_properties_io.py", "test_aeromovel_nodes_graph.py"],
}


def recheck_tests(module):
    best = max((p for p in RECHECK_TESTS if module == p or module.startswith(p + ".")),
               key=len, default=None)
    files = []
    for pattern in RECHECK_TESTS.get(best, []):
        files += sorted(os.path.relpath(f, ROOT) for f in glob.glob(os.path.join(ROOT, "test", pattern)))
    # not the ROS 2 tests (skipped here anyway), not the dependency scan (it would read mutants/)
    return [f for f in dict.fromkeys(files)
            if "ros2" not in f and "rclpy" not in f and "runtime_package" not in f]


#: mutants judged equivalent (the code means the same) or out of this tool's reach, with the reason:
#: the report lists them and gives the score without them too; --recheck skips them
EQUIVALENT = {
    "aeromovel_twin.model.blower.x_blower_power__mutmut_2":
        "dp <= 0 -> dp < 0: at dp = 0 both return 0.0",
    "aeromovel_twin.model.sensors.x_measure_arrays__mutmut_17":
        "dtype float -> None: every value goes through float() in observe_pressures",
    "aeromovel_twin.model.watchdog.x\u01c1SafeState\u01c1inputs__mutmut_9":
        "a private cache key, written and read through the same variable",
    "aeromovel_twin.control.brake.x\u01c1StopReference\u01c1__init____mutmut_2":
        "a default no caller uses (brake.py passes p.jerk_mps3)",
    "aeromovel_twin.analysis.summary.x\u01c1TripEvents\u01c1_speed__mutmut_201":
        "/ 3.6e6 -> / 3600001: 2.8e-7 relative, below the 1e-6 kWh rounding for legs < 1.8 kWh",
    "twin_runtime.clock.x\u01c1ClockSource\u01c1_lockstep_poll__mutmut_19":
        "ROS 2 lockstep only: tested by test_ros2_launch.py under Jazzy, not by this tool",
    # sample 2 (seed 12, 2026-12-16)
    "aeromovel_twin.analysis.brake_stop.x_simulate_abs_stop__mutmut_151":
        "|v| < 1e-3 -> <= 1e-3: differs only if a tick's speed is exactly 1e-3 m/s",
    "aeromovel_twin.analysis.brake_stop.x_simulate_brake_trip__mutmut_142":
        "observe_position(None, x): the encoder's observe_position does not read its time (a count of x)",
    "aeromovel_twin.control.brake.x\u01c1StopReference\u01c1at__mutmut_75":
        "t <= t1 -> t < t1 at the profile's end: both branches give (s, 0, 0) there to 1e-14",
    "aeromovel_twin.control.profile.x_plan_rest_to_rest__mutmut_79":
        "bisection dist(mid) <= D -> < D: differs only when dist(mid) == D exactly",
    "aeromovel_twin.control.trip_sequencer.x\u01c1ClosedLoopSequencer\u01c1request__mutmut_18":
        "stop_now = False -> None on cancel: only ever read as a truth value",
    "aeromovel_twin.control.trip_sequencer.x\u01c1OpenLoopBrake\u01c1brake_pressure__mutmut_10":
        "dt >= ramp_s -> dt > ramp_s: at dt == ramp_s the ramp gives level * 1 too",
    "aeromovel_twin.control.propulsion.x\u01c1CascadeController\u01c1step__mutmut_292":
        "blower mode m_des > 0 -> >= 0: differs only when the demanded flow is exactly 0.0",
    "aeromovel_twin.control.abs.x\u01c1AbsController\u01c1step__mutmut_23":
        "a NaN speed kept (or True): the truck loops take their no-event path, the same command "
        "(the demand) and state as standing aside (test_controller_stands_aside_for_a_non_finite_speed_estimate)",
    "aeromovel_twin.model.sensors.x_measure_arrays__mutmut_75":
        "k T < t[i+1] - eps -> <=: differs only when a sample instant is exactly eps before the next time",
}


# mutmut 3's exit codes (mutmut/stats.py) -> our four kinds
_STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests",
           36: "timeout", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
           34: "skipped", 37: "killed", None: "not checked"}


def module_of(key: str) -> str:
    """``aeromovel_twin.model.blower.x_blower_power__mutmut_3`` -> ``aeromovel_twin.model.blower``."""
    parts = key.split(".")
    for i, part in enumerate(parts):
        if part.startswith("x_") or part.startswith("x\u01c1"):
            return ".".join(parts[:i])
    return ".".join(parts[:-1])


def package_of(module: str):
    for name, prefixes in PACKAGES.items():
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return name
    return None


def load_results() -> dict:
    """{mutant name: exit code or None} from mutants/**/*.meta."""
    out = {}
    for path in glob.glob(os.path.join(MUTANTS, "**", "*.meta"), recursive=True):
        with open(path, encoding="utf-8") as f:
            out.update(json.load(f).get("exit_code_by_key", {}))
    return out


JOBS = 1      # --jobs: mutmut's --max-children


def mutmut(args, check=False):
    cmd = ["nice", "-n", "10", sys.executable, "-m", "mutmut", "run", "--max-children", str(JOBS)] + args
    print("+", " ".join(cmd[:9]) + (f" ... ({len(args)} names)" if len(args) > 3 else " " + " ".join(args)),
          flush=True)
    r = subprocess.run(cmd, cwd=ROOT)
    if check and r.returncode != 0:
        sys.exit(f"mutmut exited with {r.returncode}")
    return r.returncode


def prepare():
    """Generate the mutants and collect the stats (which tests reach which function) once."""
    if load_results():
        return
    # a name that matches nothing: mutmut generates, runs the stats, then stops at its filter
    mutmut(["__generate_only__"])
    if not load_results():
        sys.exit("mutmut generated no mutants (see its output above)")


def wilson(k: int, n: int, z: float = 1.96):
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def select(names, modules):
    if not modules:
        return [n for n in names if package_of(module_of(n))]
    return [n for n in names if any(module_of(n) == m or module_of(n).startswith(m + ".")
                                    or n.startswith(m) for m in modules)]


def sample(names, per_package: int, seed: int):
    by_pkg = defaultdict(list)
    for n in sorted(names):
        by_pkg[package_of(module_of(n))].append(n)
    rng = random.Random(seed)
    picked = {}
    for pkg in sorted(by_pkg):
        pool = by_pkg[pkg]
        picked[pkg] = sorted(rng.sample(pool, min(per_package, len(pool))))
    return picked


def mutated_line(name: str) -> str:
    """The first added line of ``mutmut show NAME`` (the mutated code), stripped."""
    try:
        r = subprocess.run([sys.executable, "-m", "mutmut", "show", name], cwd=ROOT,
                           capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        return "?"
    for ln in r.stdout.splitlines():
        if ln.startswith("+") and not ln.startswith("+++"):
            return ln[1:].strip()
    return "?"


def report(selected: dict, populations: dict, results: dict, *, seed, full, modules) -> str:
    rows, mod_rows, survivors = [], [], []
    for pkg in PACKAGES:
        names = selected.get(pkg, [])
        if not names:
            continue
        st = Counter(_STATUS.get(results.get(n), "suspicious") for n in names)
        det = st["killed"] + st["timeout"]
        n = det + st["survived"] + st["no tests"]
        eq = sum(1 for nm in names if nm in EQUIVALENT
                 and _STATUS.get(results.get(nm)) in ("survived", "no tests"))
        lo, hi = wilson(det, n)
        rows.append((pkg, populations.get(pkg, 0), len(names), st, det, n, lo, hi, eq))
        by_mod = defaultdict(list)
        for nm in names:
            by_mod[module_of(nm)].append(nm)
        for mod in sorted(by_mod):
            sm = Counter(_STATUS.get(results.get(x), "suspicious") for x in by_mod[mod])
            mod_rows.append((mod, len(by_mod[mod]), sm))
        survivors += [nm for nm in names if _STATUS.get(results.get(nm)) in ("survived", "no tests")]
    now = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip() or "?"
    cpu = cpu_model()
    ver = subprocess.run([sys.executable, "-m", "mutmut", "--version"], cwd=ROOT,
                         capture_output=True, text=True).stdout.strip().split()
    ver = f"mutmut {ver[-1]}" if ver else "mutmut"
    out = [BEGIN, "",
           f"Measured {now} at commit {commit} on {platform.node()} ({cpu}, {os.cpu_count()} cores "
           f"shared with other jobs), Python {platform.python_version()}, {ver}; "
           f"{'one worker' if JOBS == 1 else f'{JOBS} workers'} under "
           f"`nice -n 10`.",
           "", ("Population: every mutant of the selection." if full else
                f"Seeded sample (seed {seed}): up to {max(r[2] for r in rows) if rows else 0} mutants "
                f"per package, uniform within the package; the interval is the binomial 95 % "
                f"(Wilson) interval of the score."),
           f"Command: `python benchmarks/mutation.py{' ' + ' '.join(modules) if modules else ''}"
           f"{' --full' if full else f' --sample {rows[0][2] if rows else 0} --seed {seed}'}`.", "",
           "| package | mutants (population) | sampled | not run | killed | timeout | survived | no tests | score | 95 % interval | of them equivalent | score without the equivalent | 95 % interval |",
           "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: | --- |"]
    for pkg, pop, nrun, st, det, n, lo, hi, eq in rows:
        score = f"{det}/{n} = {100.0 * det / n:.0f} %" if n else "-"
        ci = f"{100 * lo:.0f}-{100 * hi:.0f} %" if n else "-"
        ne = n - eq
        lo2, hi2 = wilson(det, ne)
        score2 = f"{det}/{ne} = {100.0 * det / ne:.0f} %" if ne else "-"
        ci2 = f"{100 * lo2:.0f}-{100 * hi2:.0f} %" if ne else "-"
        out.append(f"| {pkg} | {pop} | {nrun} | {st['not checked']} | {st['killed']} | {st['timeout']} "
                   f"| {st['survived']} | {st['no tests']} | {score} | {ci} | {eq} | {score2} | {ci2} |")
    out += ["", "Per module (sampled mutants):", "",
            "| module | sampled | not run | killed | timeout | survived | no tests |",
            "| --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for mod, nrun, sm in mod_rows:
        out.append(f"| {mod} | {nrun} | {sm['not checked']} | {sm['killed']} | {sm['timeout']} "
                   f"| {sm['survived']} | {sm['no tests']} |")
    out += ["", f"Survivors ({len(survivors)}; `python -m mutmut show NAME` for the diff):", ""]
    for nm in survivors:
        line = mutated_line(nm).replace("|", "\\|")
        why = f" -- equivalent: {EQUIVALENT[nm]}" if nm in EQUIVALENT else ""
        out.append(f"- `{nm}` ({_STATUS.get(results.get(nm))}): `{line}`{why}")
    out += ["", END]
    return "\n".join(out)


DESELECT = []   # --deselect: pytest ids left out of --recheck (e.g. a test of a signature the mutants predate)


def recheck(names, tests):
    """Run ``tests`` (pytest ids or files, from test/ copied anew into mutants/test/) against each
    mutant in ``names``, the way mutmut does (MUTANT_UNDER_TEST, in mutants/), and store a kill (a failing
    test, or a collection error: the mutant breaks the import) as mutmut's exit code 1 in its .meta file: survivors of an earlier run re-judged by tests written
    since, without rerunning mutmut's stats. Returns {name: pytest exit code}."""
    src, dst = os.path.join(ROOT, "test"), os.path.join(MUTANTS, "test")
    shutil.copytree(src, dst, dirs_exist_ok=True, ignore=shutil.ignore_patterns("__pycache__"))
    out = {}
    clean = {}
    for name in names:
        env = dict(os.environ, MUTANT_UNDER_TEST=name)
        files = tests if tests != ["auto"] else recheck_tests(module_of(name))
        key = tuple(files)
        if key not in clean:          # the files must pass without a mutant, or a kill means nothing
            r0 = subprocess.run(["nice", "-n", "10", sys.executable, "-m", "pytest", "-q",
                                 "-p", "no:cacheprovider", *files, *_deselect()], cwd=MUTANTS,
                                env=dict(os.environ, MUTANT_UNDER_TEST=""), capture_output=True,
                                text=True)
            clean[key] = r0.returncode
            print(f"  clean run of {len(files)} files: pytest exit {r0.returncode}", flush=True)
        if clean[key] != 0:
            print(f"  {name}: skipped (its test files fail without a mutant)")
            continue
        r = subprocess.run(["nice", "-n", "10", sys.executable, "-m", "pytest", "-x", "-q",
                            "-p", "no:cacheprovider", "-p", "no:randomly", *files, *_deselect()],
                           cwd=MUTANTS,
                           env=env, capture_output=True, text=True)
        out[name] = r.returncode
        print(f"  {name}: pytest exit {r.returncode} ({'killed' if r.returncode in (1, 2) else 'not killed'})",
              flush=True)
        if r.returncode in (1, 2):     # a test failed, or the mutant breaks the import (collection)
            _store(name, 1)
    return out


def _deselect():
    return [f"--deselect={t}" for t in DESELECT]


def _store(name, code):
    for path in glob.glob(os.path.join(MUTANTS, "**", "*.meta"), recursive=True):
        with open(path, encoding="utf-8") as f:
            meta = json.load(f)
        if name in meta.get("exit_code_by_key", {}):
            meta["exit_code_by_key"][name] = code
            with open(path, "w", encoding="utf-8") as f:
                json.dump(meta, f, indent=4)
            return


def write_docs(path, block):
    text = open(path, encoding="utf-8").read() if os.path.exists(path) else "# Testing\n"
    if BEGIN in text and END in text:
        text = re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _m: block, text, flags=re.S)
    else:
        text = text.rstrip("\n") + "\n\n## Mutation score\n\n" + block + "\n"
    with open(path, "w", encoding="utf-8") as f:
        f.write(text)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("modules", nargs="*", metavar="MODULE")
    ap.add_argument("--sample", type=int, default=20, metavar="N", help="mutants per package (default 20)")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--full", action="store_true", help="every mutant of the selection")
    ap.add_argument("--fresh", action="store_true", help="delete mutants/ first")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--recheck", nargs="+", metavar="TEST",
                    help="re-judge the sample's survivors against these test files/ids, or 'auto' "
                         "(RECHECK_TESTS: the files of the mutant's module), then report")
    ap.add_argument("--deselect", action="append", default=[], metavar="TEST_ID",
                    help="a pytest id --recheck leaves out (repeatable)")
    ap.add_argument("--jobs", type=int, default=1, metavar="N",
                    help="mutants run at once (mutmut --max-children; default 1)")
    ap.add_argument("--docs", default=os.path.join(ROOT, "docs", "testing.md"))
    a = ap.parse_args(argv)
    if a.jobs < 1:
        ap.error(f"--jobs {a.jobs}: accepted 1 or more")
    global JOBS
    JOBS = a.jobs
    DESELECT.extend(a.deselect)
    if shutil.which("nice") is None:
        sys.exit("needs nice(1)")
    if a.fresh and os.path.isdir(MUTANTS) and not a.report_only:
        shutil.rmtree(MUTANTS)
    if not a.report_only and not a.recheck:
        prepare()
    results = load_results()
    names = select(list(results), a.modules)
    populations = Counter(package_of(module_of(n)) for n in names)
    if a.full:
        chosen = defaultdict(list)
        for n in names:
            chosen[package_of(module_of(n))].append(n)
    else:
        chosen = sample(names, a.sample, a.seed)
    if a.recheck:
        surv = [n for pkg in chosen for n in chosen[pkg]
                if _STATUS.get(results.get(n)) in ("survived", "no tests") and n not in EQUIVALENT]
        recheck(surv, a.recheck)
        results = load_results()
    todo = [n for pkg in chosen for n in chosen[pkg] if results.get(n) is None]
    if todo and not a.report_only and not a.recheck:
        # in batches: a command line stays short, and what finished is stored if stopped
        for i in range(0, len(todo), 200):
            mutmut(todo[i:i + 200] if not a.full or a.modules else [])
            if a.full and not a.modules:
                break
        results = load_results()
    block = report(chosen, populations, results, seed=a.seed, full=a.full, modules=a.modules)
    print(block)
    write_docs(a.docs, block)
    print(f"written: {os.path.relpath(a.docs, ROOT)}")


if __name__ == "__main__":
    main()
