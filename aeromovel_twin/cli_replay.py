"""Field data subcommands of ``pneumatic-twins`` (entry point group ``pneumatic_twins.cli``).

    pneumatic-twins field import CSV --out BAG [--twin aeromovel]
    pneumatic-twins replay FIELD_BAG_OR_CSV --out DIR [--params FILE]... [--set node.key=value]...
                           [--duration S] [--start S] [--json]

The Aeromovel column mapping is ``aeromovel_twin.analysis.compare``; the generic pieces are
``twin_runtime.field.importer``, ``twin_runtime.field.player`` and ``twin_runtime.field.replay``. Exit status 0, or 2 with
one line ``error: ...`` for a user mistake (bad CSV, bag, parameters, existing output).
"""
from __future__ import annotations

import json
import os
import sys

from twin_runtime.cli import fail_line as _fail, is_bag_dir as _is_bag, positive_float

__all__ = ["register", "cmd_field_import", "cmd_replay", "TWINS"]

#: twins with a field mapping: name -> module with import_csv() and replay()
TWINS = {"aeromovel": "aeromovel_twin.analysis.compare"}


def register(subparsers) -> None:
    """Add ``field import`` and ``replay`` to the ``pneumatic-twins`` argument parser."""
    f = subparsers.add_parser(
        "field", help="import field data (a data logger's CSV) into a rosbag2 bag",
        description="Field data of a real run onto the twin's topic names under /field/...")
    fsub = f.add_subparsers(dest="field_command", metavar="COMMAND")
    fsub.required = True
    i = fsub.add_parser(
        "import", help="CSV -> bag with one /field/... topic per column",
        description="Write a CSV (a t_s column in s, strictly increasing, and the twin's signal "
                    "columns: for the Aeromovel x, v, a, p1al, p2al and optionally the commands "
                    "vp1, vp2, va1, va2, ppu_mode, blower_speed_radps, brake_pressure_pa; SI units, "
                    "Pa absolute; empty cells = no sample) to a rosbag2 bag (metadata.yaml + MCAP) "
                    "with one topic per column under /field. See docs/replay.md.")
    i.add_argument("csv", metavar="CSV", help="the data logger's CSV file")
    i.add_argument("--out", metavar="BAG", required=True, help="new rosbag2 directory to write")
    i.add_argument("--twin", default="aeromovel", choices=sorted(TWINS),
                   help="which twin's column mapping (default: aeromovel)")
    _import_options(i)
    i.set_defaults(func=cmd_field_import)
    from aeromovel_twin.cli_calib import register_field_generate   # issue 9: field generate
    register_field_generate(fsub)

    r = subparsers.add_parser(
        "replay", help="re-run the twin with a field run's inputs and report the errors",
        description="Re-run the Aeromovel twin on a field run (a bag with /field/... topics, or a "
                    "CSV, imported on the fly to DIR/field_bag). With command columns/topics the "
                    "trip sequencer is replaced by the field commands; without, the graph runs as "
                    "it is. Records DIR/twin_bag, writes DIR/report.json (per signal: n, RMS, "
                    "max |error| and its time, mean = bias; e = twin - field, SI units) and one "
                    "overlay PNG per signal (DIR/replay_<signal>.png).")
    r.add_argument("field", metavar="FIELD_BAG_OR_CSV", help="field bag directory or CSV file")
    r.add_argument("--out", metavar="DIR", required=True, help="output directory")
    r.add_argument("--params", metavar="FILE", action="append", default=[],
                   help="extra ROS 2 params YAML for the twin, after the graph's own (repeatable)")
    r.add_argument("--set", metavar="NODE.KEY=VALUE", action="append", default=[], dest="sets",
                   help="override one twin parameter (repeatable)")
    r.add_argument("--duration", metavar="S", type=positive_float,
                   help="simulated seconds to run (default: the field run's length)")
    r.add_argument("--start", metavar="S", type=float, default=None,
                   help="field time [s] that is the twin's t = 0 (the manual override; default: "
                        "estimated from the first command edge, or by cross-correlating the "
                        "measured speed with a twin run when no command was logged; "
                        "report.json 'alignment')")
    r.add_argument("--json", action="store_true",
                   help="print the report as one JSON object on the last line of stdout")
    _import_options(r)
    r.set_defaults(func=cmd_replay)


def _import_options(p) -> None:
    """The CSV import options (``field import`` and ``replay`` of a CSV)."""
    from twin_runtime.field.importer import TIME_BASES
    p.add_argument("--time-base", choices=TIME_BASES, default="auto", dest="time_base",
                   help="the CSV's t_s: auto (default: a first sample >= 1e8 s is an epoch stamp, "
                        "one after 60 s a clock offset; both rebased to the first sample), "
                        "relative (as it is), epoch, offset (rebased to the first sample)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--gauge", action="store_const", const="gauge", dest="pressure",
                   help="the pressure columns (p1al, p2al) are gauge (p_atm is added)")
    g.add_argument("--absolute", action="store_const", const="absolute", dest="pressure",
                   help="the pressure columns are absolute (default: detected from the first "
                        "2 s at rest: near 0 gauge, near 1e5 Pa absolute, else an error)")
    p.add_argument("--units", metavar="FILE",
                   help="YAML map column: unit (t_s: ms, x: mm, p1al: kPa_gauge, vp1: percent, "
                        "v: km/h ...); default: CSV_NAME.units.yaml next to the CSV, if any")
    p.add_argument("--force", action="store_true",
                   help="import a run that fails the plausibility checks (duration, sample rate, "
                        "travel against the line, v against dx/dt, pressures against the "
                        "blower's range...) as it is, with a warning per problem")




def _module(twin: str):
    import importlib
    return importlib.import_module(TWINS[twin])


def _import(mod, csv_path, bag, args):
    return mod.import_csv(csv_path, bag, units=getattr(args, "units", None),
                          time_base=getattr(args, "time_base", "auto"),
                          pressure=getattr(args, "pressure", None),
                          force=getattr(args, "force", False))


def _import_messages(res, csv_path, twin, err=None) -> None:
    """The import's notes, skipped columns and rejected commands: one stderr line each."""
    from twin_runtime.field.importer import rejected_line
    err = sys.stderr if err is None else err
    for n in res.get("notes", []):
        print(f"note: {csv_path}: {n}", file=err)
    for c in res["ignored"]:
        print(f"warning: {csv_path}: column '{c}' is not an {twin} field signal; skipped",
              file=err)
    for w in res.get("warnings", []):
        print(f"warning: {csv_path}: {w}", file=err)
    for r in res.get("rejected", []):
        print("warning: " + rejected_line(r, str(csv_path)), file=err)


def cmd_field_import(args) -> int:
    """Handler of ``pneumatic-twins field import``."""
    from twin_runtime.field.importer import FieldError
    try:
        res = _import(_module(args.twin), args.csv, args.out, args)
    except FieldError as exc:
        return _fail(exc)
    _import_messages(res, args.csv, args.twin)
    print(f"{res['bag']}: {res['rows']} rows, t = {res['start_s']:g} .. {res['end_s']:g} s")
    width = max(len(t) for t in res["topics"])
    for topic, t in res["topics"].items():
        print(f"  {topic:<{width}}  {t['type']:<21}  {t['count']:>7}  (column {t['column']})")
    return 0


def _fmt(v, unit):
    return "-" if v is None else f"{v:.4g} {unit}"


def print_report(report: dict, out=None) -> None:
    out = sys.stdout if out is None else out
    out.write(f"replay of {report['field_bag']} through graph '{report['graph']}' "
              f"({report['duration_s']:g} s, mode {report['mode']})\n")
    for n in report["notes"]:
        out.write(f"note: {n}\n")
    al = report.get("alignment")
    if al:
        q = al.get("quality")
        out.write(f"alignment: field t = {al['offset_s']:g} s is the twin's t = 0 ({al['method']}"
                  f"{'' if q is None else f', quality r = {q:.4f}'})\n")
    out.write(f"{'signal':<6} {'vs':<9} {'n':>6} {'RMS':>14} {'max |e|':>14} {'at [s]':>8} "
              f"{'mean (bias)':>14}\n")
    for name, e in report["signals"].items():
        for kind in ("measured", "true"):
            st = e.get(kind)
            if st is None:
                continue
            t = "-" if st.get("t_max_abs_s") is None else f"{st['t_max_abs_s']:.2f}"
            out.write(f"{name:<6} {kind:<9} {st.get('n', 0):>6} {_fmt(st.get('rms'), e['unit']):>14} "
                      f"{_fmt(st.get('max_abs'), e['unit']):>14} {t:>8} "
                      f"{_fmt(st.get('mean'), e['unit']):>14}\n")
    out.write(f"twin bag: {report['twin_bag']}\n")
    for p in report["plots"].values():
        out.write(f"plot: {p}\n")
    out.write(f"report: {os.path.join(os.path.dirname(report['twin_bag']), 'report.json')}\n")


def cmd_replay(args) -> int:
    """Handler of ``pneumatic-twins replay``: rc 0; 2 (one line) for a bad CSV, bag, parameter or
    output (nothing is left in --out); 130 / 143 for SIGINT / SIGTERM (the twin bag closed and
    readable, one line)."""
    from twin_runtime.field.importer import FieldError, rejected_line
    from twin_runtime.field.replay import OutputGuard, ReplayInterrupted, SignalStop, \
        warning_line
    from twin_runtime.backends.local import CallbackError
    from twin_runtime.params import ParameterError
    mod = _module("aeromovel")
    field = args.field
    if not os.path.exists(field):
        return _fail(f"{field}: not a field bag (a rosbag2 directory) or a CSV file: no such path")
    is_csv = os.path.isfile(field) and not (field.endswith(".mcap")
                                            and _is_bag(os.path.dirname(field) or "."))
    if not is_csv and not _is_bag(field):
        return _fail(f"{field}: not a field bag (a rosbag2 directory) or a CSV file")
    if is_csv and os.path.exists(os.path.join(args.out, "field_bag")):
        return _fail(f"{os.path.join(args.out, 'field_bag')} already exists; choose a new --out or "
                     "remove it first")
    res = None
    try:
        with SignalStop() as stop, OutputGuard(args.out) as guard:
            if is_csv:
                stop.phase = "during the import"
                bag = guard.track(os.path.join(args.out, "field_bag"))
                res = _import(mod, field, bag, args)
                field = bag
            report = mod.replay("aeromovel", field, args.out, args.params, args.sets,
                                duration_s=args.duration, start_s=args.start,
                                field_lines=res["lines"] if res else None,
                                handle_signals=stop,
                                import_notes=[f"import: {n}" for n in res["notes"]] if res else (),
                                import_rejected=res["rejected"] if res else ())
    except ReplayInterrupted as exc:
        print(exc.line(), file=sys.stderr)
        return exc.exit_code
    except ParameterError as exc:
        return _fail(exc.line())
    except (FieldError, OSError) as exc:
        return _fail(exc)
    except CallbackError as exc:
        print(exc.line(), file=sys.stderr)
        return exc.exit_code
    if res:
        _import_messages(res, args.field, "aeromovel")
    for w in report["warnings"]:
        print(warning_line(w), file=sys.stderr)
    if not res:        # the import said these already
        for r in report["rejected_commands"]:
            print("warning: " + rejected_line(r, report["field_bag"]), file=sys.stderr)
    if args.json:
        sys.stdout.write(json.dumps(report, default=str) + "\n")
    else:
        print_report(report)
    return 0
