"""``pneumatic-twins field import`` and ``field generate``: field data onto the twin's topic names
(entry point group ``pneumatic_twins.cli``; options: ``--help``).

The Aeromovel column mapping is ``aeromovel_twin.analysis.compare``, the generator
``aeromovel_twin.analysis.fieldgen``; the generic pieces are ``twin_runtime.field``. The CSV import
options and messages here are also those of ``replay`` and ``calibrate`` of a CSV. Exit status 0,
or 2 with one line ``error: ...`` for a user mistake (bad CSV, parameters, existing output).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

from twin_runtime.cli_args import add_graph_options, fail_line as _fail, is_bag_dir, \
    nonneg_float, nonneg_int, positive_float

__all__ = ["register", "cmd_field_import", "cmd_field_generate", "import_options", "alignment_line",
           "import_field_csv", "import_messages", "twin_module", "csv_target", "TWINS"]

#: twins with a field mapping: name -> module with import_csv() and replay()
TWINS = {"aeromovel": "aeromovel_twin.analysis.compare"}


def register(subparsers) -> None:
    """Add ``field import`` and ``field generate`` to the ``pneumatic-twins`` argument parser."""
    f = subparsers.add_parser(
        "field", help="import field data (a data logger's CSV) into a rosbag2 bag",
        description="Field data of a real run onto the twin's topic names under /field/...")
    fsub = f.add_subparsers(dest="field_command", metavar="COMMAND")
    fsub.required = True
    i = fsub.add_parser(
        "import", help="CSV -> bag with one /field/... topic per column",
        description="Write a CSV (a t_s column in s or ISO 8601 date-times, strictly increasing, "
                    "and the twin's signal "
                    "columns: for the Aeromovel x, v, a, p1al, p2al and optionally the commands "
                    "vp1, vp2, va1, va2, ppu_mode, blower_speed_radps, brake_pressure_pa; SI units, "
                    "Pa absolute; empty cells = no sample; a logger's own names mapped with "
                    "--columns) to a rosbag2 bag (metadata.yaml + MCAP) "
                    "with one topic per column under /field. See docs/replay.md.")
    i.add_argument("csv", metavar="CSV", help="the data logger's CSV file")
    i.add_argument("--out", metavar="BAG", required=True, help="new rosbag2 directory to write")
    i.add_argument("--twin", default="aeromovel", choices=sorted(TWINS),
                   help="which twin's column mapping (default: aeromovel)")
    import_options(i)
    i.set_defaults(func=cmd_field_import)
    _register_generate(fsub)


def _register_generate(fsub) -> None:
    """Add ``generate`` to the ``field`` subcommands."""
    g = fsub.add_parser(
        "generate", help="field data made by the twin (hidden parameters, sensor noise) as a "
                         "data logger's CSV",
        description="Run the Aeromovel twin (its round trip) with perturbed hidden parameters "
                    "(--set) and its sensor chain (3.2 cm encoder, 30 Pa pressure noise, --seed) "
                    "and write the CSV a data logger would (docs/replay.md 'The CSV format'): "
                    "measured x, v, a, p1al, p2al at --rate, the commands when they change; "
                    "pressures absolute (gauge with --gauge); --clock-offset S: the logger started "
                    "S s before the first command (S s at rest, everything after shifted by S). "
                    "For tests, demos and calibration against a known truth.")
    g.add_argument("--out", metavar="CSV", required=True, help="the CSV file to write")
    add_graph_options(g, params="params YAML for the 'real line', after the graph's own "
                                "(repeatable)",
                      sets="a hidden parameter of the 'real line' (repeatable), e.g. "
                           "aeromovel_plant.vehicle.mass_kg=12560.3",
                      duration="simulated seconds (default: the graph's, the 240 s round trip)")
    g.add_argument("--seed", metavar="N", type=nonneg_int, default=1,
                   help="sensor-noise seed (default 1; the twin's own default is 0)")
    g.add_argument("--gauge", action="store_true",
                   help="write pressures gauge (absolute - p_atm) instead of absolute")
    g.add_argument("--clock-offset", metavar="S", type=nonneg_float, default=0.0,
                   help="the logger started S s before the vehicle's first command (default 0)")
    g.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True,
                   help="pressure sensor noise on (default) or off (the encoder's quantisation "
                        "stays: it is the sensor's resolution)")
    g.add_argument("--encoder-phase", choices=("random", "half"), default="random",
                   help="phase of the encoder's pulse grid at the start: a uniform draw from "
                        "--seed (default) or the twin's fixed half pulse")
    g.add_argument("--rate", metavar="HZ", type=positive_float, default=10.0,
                   help="the logger's rate for the measured columns (default 10 Hz; the twin "
                        "samples at 20 Hz)")
    g.add_argument("--no-commands", action="store_true",
                   help="log the measured columns only (no vp1 ... brake_pressure_pa)")
    g.add_argument("--json", action="store_true", help="print the result as one JSON line")
    g.set_defaults(func=cmd_field_generate)


def import_options(p) -> None:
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
    p.add_argument("--columns", metavar="NEW=OLD[,NEW=OLD...]", type=column_map,
                   dest="columns", default=None,
                   help="the logger's column names mapped onto the twin's, e.g. "
                        "t_s=timestamp,x=pos_mm,v=speed_kmh,p1al=p_ch1_bar (NEW the twin's name, "
                        "OLD the CSV header's; the units file may use either)")
    p.add_argument("--force", action="store_true",
                   help="import a run that fails the plausibility checks (duration, sample rate, "
                        "travel against the line, v against dx/dt, pressures against the "
                        "blower's range...) as it is, with a warning per problem")


def column_map(text: str) -> dict:
    """``--columns t_s=timestamp,x=pos_mm`` -> {"t_s": "timestamp", "x": "pos_mm"} (argparse
    type: a malformed entry is one usage error, exit 2)."""
    out = {}
    for item in (s.strip() for s in str(text).split(",")):
        new, sep, old = item.partition("=")
        if not sep or not new.strip() or not old.strip():
            raise argparse.ArgumentTypeError(
                f"{item!r}: expected NEW=OLD (the twin's column = the CSV's), e.g. t_s=timestamp")
        if new.strip() in out:
            raise argparse.ArgumentTypeError(f"column '{new.strip()}' given twice")
        out[new.strip()] = old.strip()
    return out


def twin_module(twin: str):
    """The module of ``twin``'s field mapping (``TWINS``)."""
    import importlib
    return importlib.import_module(TWINS[twin])


def csv_target(field, out):
    """Where ``replay`` and ``calibrate`` import a CSV ``field`` (``OUT/field_bag``), or None for a
    field bag; ParameterError (one line) for a path that is neither, or an import already there."""
    from twin_runtime.params import ParameterError
    what = f"{field}: not a field bag (a rosbag2 directory) or a CSV file"
    if not os.path.exists(field):
        raise ParameterError(f"{what}: no such path")
    is_csv = os.path.isfile(field) and not (field.endswith(".mcap")
                                            and is_bag_dir(os.path.dirname(field) or "."))
    if not is_csv and not is_bag_dir(field):
        raise ParameterError(what)
    bag = os.path.join(out, "field_bag")
    if is_csv and os.path.exists(bag):
        raise ParameterError(f"{bag} already exists; choose a new --out or remove it first")
    return bag if is_csv else None


def alignment_line(al: dict) -> str:
    """The report's ``alignment`` entry as the line ``replay`` and ``calibrate`` print."""
    q = al.get("quality")
    return (f"alignment: field t = {al['offset_s']:g} s is the twin's t = 0 ({al['method']}"
            f"{'' if q is None else f', quality r = {q:.4f}'})")


def import_field_csv(mod, csv_path, bag, args):
    """The CSV imported to ``bag`` by the twin module ``mod`` with the import options of ``args``."""
    return mod.import_csv(csv_path, bag, units=getattr(args, "units", None),
                          time_base=getattr(args, "time_base", "auto"),
                          pressure=getattr(args, "pressure", None),
                          force=getattr(args, "force", False),
                          rename=getattr(args, "columns", None))


def import_messages(res, csv_path, twin, err=None) -> None:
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
    res = import_field_csv(twin_module(args.twin), args.csv, args.out, args)
    import_messages(res, args.csv, args.twin)
    print(f"{res['bag']}: {res['rows']} rows, t = {res['start_s']:g} .. {res['end_s']:g} s")
    width = max(len(t) for t in res["topics"])
    for topic, t in res["topics"].items():
        print(f"  {topic:<{width}}  {t['type']:<21}  {t['count']:>7}  (column {t['column']})")
    return 0


def cmd_field_generate(args) -> int:
    from aeromovel_twin.analysis import fieldgen
    try:
        res = fieldgen.generate(args.out, sets=args.sets, params_files=args.params,
                                seed=args.seed, gauge=args.gauge,
                                clock_offset_s=args.clock_offset, noise=args.noise,
                                duration_s=args.duration, rate_hz=args.rate,
                                commands=not args.no_commands,
                                random_phase=args.encoder_phase == "random")
    except OSError as exc:
        return _fail(exc)
    if args.json:
        print(json.dumps(res, default=str))
    else:
        print(f"{res['path']}: {res['rows']} rows, t = {res['start_s']:g} .. {res['end_s']:g} s "
              f"(logger clock; the twin's t = 0 at {res['offset_s']:g} s), columns "
              f"{', '.join(res['columns'])}; pressures {'gauge' if res['gauge'] else 'absolute'}, "
              f"noise {res['pressure_noise_std_pa']:g} Pa, seed {res['seed']}")
        print("hidden parameters: " + (", ".join(res["hidden"]) or "none"))
    return 0
