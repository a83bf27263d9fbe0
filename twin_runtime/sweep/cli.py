"""``pneumatic-twins sweep`` and ``pneumatic-twins sweep-plot`` (CLI plugin ``sweep``, setup.py;
options: ``--help``).

Exit status: 0 the sweep ran (failed runs are rows, counted in the summary); 2 a user error before
the first run (one line); 130 interrupted (the table holds what finished: ``--resume`` runs the rest).
"""
from __future__ import annotations

import json
import os
import sys

from ..cli_args import add_graph_options, nonneg_int, positive_int
from ..params import ParameterError
from ..progress import ProgressBar

class SweepProgress(ProgressBar):
    """The runtime's progress bar counting runs instead of sim time, with an ETA."""

    def __init__(self, total: int, stream=None, **kw):
        super().__init__(total, stream, **kw)
        self.failed = 0

    def runs(self, done: int, total: int, failed: int) -> None:
        self.failed = failed
        self.update(done)

    def _text(self, frac: float, wall: float) -> str:
        eta = (wall / frac - wall) if frac > 0 else float("nan")
        eta_text = "--:--" if eta != eta else f"{int(eta // 60):d}:{int(eta % 60):02d}"
        return f"{self._last_ns}/{self.total_ns} runs, {self.failed} failed, ETA {eta_text} "


def _add_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep", help="run a graph many times over varied parameters (grid / Monte Carlo)",
        description="Run GRAPH once per combination of the varied parameters on the local backend, "
                    "spread over a process pool or a Dask cluster; one row per run in "
                    "DIR/results.parquet and DIR/results.csv. docs/sweeps.md")
    p.add_argument("graph", metavar="GRAPH", help="twin name or path of a <name>.graph.yaml")
    p.add_argument("spec", metavar="SPEC.yaml", nargs="?",
                   help="sweep spec file (vary, runs, seed, set, collect ...); options add to it")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory of the sweep")
    p.add_argument("--vary", metavar="KEY=SPEC", action="append", default=[],
                   help="list:a,b,c | linspace:LO:HI:N | uniform:LO:HI | normal:MEAN:SD | "
                        "truncnormal:MEAN:SD:LO:HI (KEY as in --set; repeatable)")
    p.add_argument("--runs", metavar="N", type=positive_int,
                   help="runs per grid point (random draws; default 1)")
    p.add_argument("--seed", metavar="S", type=nonneg_int,
                   help="sweep seed: run i gets a seed from (S, i), also for the sensor noise")
    p.add_argument("--lhs", action="store_true", help="draw the random keys as a Latin hypercube")
    p.add_argument("--cross", metavar="KEY", nargs="+", action="extend", default=[],
                   help="grid keys (list: / linspace:) whose values all get the same random draws "
                        "and seeds of the other keys (paired runs, common random numbers)")
    add_graph_options(p, params="extra ROS 2 params YAML for every run (as in `run`)",
                      sets="fixed override for every run (as in `run`)",
                      duration="simulated seconds per run (default: the graph's duration_s)")
    p.add_argument("--collect", metavar="FIELD", nargs="+",
                   help="summary fields to keep (dotted names or prefixes; default all scalars)")
    p.add_argument("--engine", choices=("local", "dask", "serial"), default="local",
                   help="local: process pool (default); dask: a Dask cluster (--scheduler, or a "
                        "LocalCluster); serial: this process")
    p.add_argument("--workers", metavar="N", type=positive_int,
                   help="processes of the local pool / LocalCluster workers (default: the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler address (tcp://host:8786) for --engine dask")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in DIR: run only what is not in its table")
    p.add_argument("--record-failed", action="store_true",
                   help="keep a bag (DIR/bags/run_NNNNNN) of every failed run")
    p.add_argument("--record-every", metavar="K", type=positive_int,
                   help="keep a bag of every K-th run (run %% K == 0)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON summary line (runs, failed, wall time, table paths)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no summary text")
    p.set_defaults(func=cmd_sweep)


def build_spec(args):
    from .spec import SweepSpec, load_spec_file, parse_vary
    spec = load_spec_file(args.spec) if args.spec else SweepSpec()
    spec.graph = args.graph
    vary = [parse_vary(t) for t in args.vary]
    keys = {v.key for v in vary}
    spec.vary = [v for v in spec.vary if v.key not in keys] + vary
    for name, value in (("runs", args.runs), ("seed", args.seed), ("duration_s", args.duration)):
        if value is not None:          # an option given overrides the spec file
            setattr(spec, name, value)
    spec.lhs = spec.lhs or args.lhs
    spec.cross = list(dict.fromkeys(list(spec.cross) + list(args.cross)))
    spec.sets = list(spec.sets) + list(args.sets)
    spec.params = [os.path.abspath(p) for p in list(spec.params) + list(args.params)]
    if args.collect:
        spec.collect = list(args.collect)
    return spec.check()


def cmd_sweep(args) -> int:
    from .driver import print_summary, run_sweep
    spec = build_spec(args)
    if args.scheduler and args.engine != "dask":
        raise ParameterError("--scheduler is for --engine dask")
    err = sys.stderr
    show = not args.json and not args.quiet and hasattr(err, "isatty") and err.isatty()
    bar = None
    if show:
        from .spec import plan_runs
        bar = SweepProgress(len(plan_runs(spec)), err, delay_s=0.5)
    try:
        result = run_sweep(spec, args.out, engine=args.engine, workers=args.workers,
                           scheduler=args.scheduler, resume=args.resume,
                           record_failed=args.record_failed, record_every=args.record_every,
                           progress=None if bar is None else bar.runs)
    finally:
        if bar is not None:
            bar.finish()
    if args.json:
        sys.stdout.write(json.dumps(result) + "\n")
    elif not args.quiet:
        print_summary(result)
    sys.stdout.flush()
    return 130 if result["interrupted"] and result["runs"] < result["planned"] else 0


# --------------------------------------------------------------------------- sweep-plot

def _add_plot(sub) -> None:
    p = sub.add_parser(
        "sweep-plot", help="histograms, scatter matrix or a 2-D map of a sweep's table",
        description="Plot a sweep table (DIR, DIR/results.parquet or DIR/results.csv): "
                    "histograms of fields (--by KEY: one per value of KEY), a scatter matrix, or "
                    "the map of one field over two "
                    "swept keys (with --analytic, next to the twin's analytic map when it has one, "
                    "e.g. the anti-stall fig. 4 maps).")
    p.add_argument("table", metavar="TABLE", help="sweep directory or results table")
    p.add_argument("--hist", metavar="FIELD", nargs="+", help="histogram of each field")
    p.add_argument("--by", metavar="KEY",
                   help="with --hist: one histogram per value of KEY (a varied key), overlaid, "
                        "each group's mean, sd and n in the legend")
    p.add_argument("--scatter", metavar="FIELD", nargs="+",
                   help="scatter matrix of these columns (keys and fields)")
    p.add_argument("--map", metavar=("X", "Y", "FIELD"), nargs=3,
                   help="FIELD over the swept keys X and Y (a bool field: two regions)")
    p.add_argument("--analytic", action="store_true",
                   help="with --map: the twin's analytic map of the same plane beside it")
    p.add_argument("--out", metavar="PNG", help="image file (default: next to the table)")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args) -> int:
    from .plot import plot_table
    path = plot_table(args.table, hist=args.hist, scatter=args.scatter, map_=args.map,
                      analytic=args.analytic, out=args.out, by=args.by)
    print(path)
    return 0


def register(sub) -> None:
    _add_sweep(sub)
    _add_plot(sub)

