"""``pneumatic-twins replay`` (entry point group ``pneumatic_twins.cli``; options: ``--help``).

The Aeromovel column mapping is ``aeromovel_twin.analysis.compare``; the generic pieces are
``twin_runtime.field.importer``, ``twin_runtime.field.player`` and ``twin_runtime.field.replay``. Exit status 0, or 2 with
one line ``error: ...`` for a user mistake (bad CSV, bag, parameters, existing output).
"""
from __future__ import annotations

import json
import os
import sys

from aeromovel_twin.cli_field import alignment_line, csv_target, import_field_csv, \
    import_messages, import_options, twin_module
from twin_runtime.cli_args import add_graph_options, fail_line as _fail

__all__ = ["register", "cmd_replay"]


def register(subparsers) -> None:
    """Add ``replay`` to the ``pneumatic-twins`` argument parser (entry point)."""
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
    add_graph_options(r, params="extra ROS 2 params YAML for the twin, after the graph's own "
                                "(repeatable)",
                      sets="override one twin parameter (repeatable)",
                      duration="simulated seconds to run (default: the field run's length)")
    r.add_argument("--start", metavar="S", type=float, default=None,
                   help="field time [s] that is the twin's t = 0 (the manual override; default: "
                        "estimated from the first command edge, or by cross-correlating the "
                        "measured speed with a twin run when no command was logged; "
                        "report.json 'alignment')")
    r.add_argument("--json", action="store_true",
                   help="print the report as one JSON object on the last line of stdout")
    r.add_argument("--no-plots", action="store_true",
                   help="no overlay PNGs (report.json and the twin's bag only; 'plots' is {})")
    import_options(r)
    r.set_defaults(func=cmd_replay)


def _fmt(v, unit):
    return "-" if v is None else f"{v:.4g} {unit}"


def print_report(report: dict, out=None) -> None:
    out = sys.stdout if out is None else out
    out.write(f"replay of {report['field_bag']} through graph '{report['graph']}' "
              f"({report['duration_s']:g} s, mode {report['mode']})\n")
    for n in report["notes"]:
        out.write(f"note: {n}\n")
    if report.get("alignment"):
        out.write(alignment_line(report["alignment"]) + "\n")
    out.write(f"{'signal':<6} {'vs':<9} {'n':>6} {'RMS':>14} {'max |e|':>14} {'at t [s]':>8} "
              f"{'field t':>8} {'mean (bias)':>14}\n")
    for name, e in report["signals"].items():
        for kind in ("measured", "true"):
            st = e.get(kind)
            if st is None:
                continue
            t = "-" if st.get("t_max_abs_s") is None else f"{st['t_max_abs_s']:.2f}"
            ft = "-" if st.get("field_t_max_abs_s") is None else f"{st['field_t_max_abs_s']:.2f}"
            out.write(f"{name:<6} {kind:<9} {st.get('n', 0):>6} {_fmt(st.get('rms'), e['unit']):>14} "
                      f"{_fmt(st.get('max_abs'), e['unit']):>14} {t:>8} {ft:>8} "
                      f"{_fmt(st.get('mean'), e['unit']):>14}\n")
    out.write(f"twin bag: {report['twin_bag']}\n")
    for p in report["plots"].values():
        out.write(f"plot: {p}\n")
    out.write(f"report: {os.path.join(os.path.dirname(report['twin_bag']), 'report.json')}\n")


def cmd_replay(args) -> int:
    """Handler of ``pneumatic-twins replay``: rc 0; 2 (one line) for a bad CSV, bag, parameter or
    output (nothing is left in --out); 130 / 143 for SIGINT / SIGTERM (the twin bag closed and
    readable, one line)."""
    from twin_runtime.field.importer import rejected_line
    from twin_runtime.field.replay import OutputGuard, ReplayInterrupted, SignalStop, \
        warning_line
    from twin_runtime.backends.local import CallbackError
    mod = twin_module("aeromovel")
    field, bag, res = args.field, csv_target(args.field, args.out), None
    try:
        with SignalStop() as stop, OutputGuard(args.out):
            if bag:
                stop.phase = "during the import"
                res = import_field_csv(mod, field, os.path.abspath(bag), args)
                field = os.path.abspath(bag)
            report = mod.replay("aeromovel", field, args.out, args.params, args.sets,
                                duration_s=args.duration, start_s=args.start,
                                plots=not args.no_plots,
                                field_lines=res["lines"] if res else None,
                                handle_signals=stop,
                                import_notes=[f"import: {n}" for n in res["notes"]] if res else (),
                                import_rejected=res["rejected"] if res else ())
    except (ReplayInterrupted, CallbackError) as exc:
        print(exc.line(), file=sys.stderr)
        return exc.exit_code
    except OSError as exc:
        return _fail(exc)
    if res:
        import_messages(res, args.field, "aeromovel")
    for w in report["warnings"]:
        print(warning_line(w), file=sys.stderr)
    for c in report.get("checks", []):
        print(f"warning: {report['field_bag']}: {c}", file=sys.stderr)
    if not res:        # the import said these already
        for r in report["rejected_commands"]:
            print("warning: " + rejected_line(r, report["field_bag"]), file=sys.stderr)
    if args.json:
        sys.stdout.write(json.dumps(report, default=str) + "\n")
    else:
        print_report(report)
    return 0
