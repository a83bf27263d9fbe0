"""Aeromovel subcommands of ``pneumatic-twins`` (entry point group ``pneumatic_twins.cli``).

``pneumatic-twins plot BAG --out DIR [--field BAG_OR_CSV] [--params FILE]...``: figures 9-11 of the paper from a recorded
run (see ``aeromovel_twin.analysis.plots``).

``pneumatic-twins summary BAG [--params FILE]... [--json]``: the run summary (events, legs,
warnings) of a recorded run, e.g. a ``ros2 bag record`` of a ``ros2 launch`` (see
``aeromovel_twin.analysis.summary.summary_from_bag``).
"""
from __future__ import annotations

import math
import os
import sys

from twin_runtime.cli_args import add_graph_options, fail_line as _fail, is_bag_dir as _is_bag

__all__ = ["register", "cmd_plot", "cmd_summary"]

_PARAMS_HELP = ("ROS 2 params YAML of the recorded run (repeatable), for the line geometry "
                "(/** line.*) and p_atm used to place events and draw gauge pressures; "
                "default: the parameters stored in the bag (every bag `pneumatic-twins run "
                "--record` writes has them), else the shipped Porto Alegre set; a difference "
                "between the bag's and --params is said")


def register(subparsers) -> None:
    """Add the Aeromovel subcommands to the ``pneumatic-twins`` argument parser."""
    p = subparsers.add_parser(
        "plot", help="draw figs. 9-11 of the Aeromovel paper from a recorded bag",
        description="Draw figures 9-11 of the Aeromovel paper (chamber pressures; acceleration and "
                    "speed; distance travelled) from a bag recorded with `pneumatic-twins run "
                    "aeromovel --record DIR`, twin (true) and measured (sensor model) signals together. "
                    "Writes fig9.png, fig10.png and fig11.png into --out.")
    p.add_argument("bag", metavar="BAG", help="rosbag2 directory (metadata.yaml + .mcap)")
    p.add_argument("--out", metavar="DIR", required=True, help="output directory for the PNG files")
    p.add_argument("--field", metavar="BAG_OR_CSV", default=None,
                   help="optional field data to overlay: a bag (its /field/aeromovel/... topics, else "
                        "the /aeromovel/... ones) or a CSV with a t_s column and columns x, v, a, "
                        "p1al, p2al (SI units, Pa abs)")
    p.add_argument("--field-start", metavar="S", type=float, default=0.0,
                   help="the field log's time [s] at the twin's t = 0 (the field is drawn S s "
                        "earlier: a logger started before the first command; what `replay` "
                        "reports as its offset, or gives --start; default 0)")
    add_graph_options(p, params=_PARAMS_HELP, sets=None)
    p.set_defaults(func=cmd_plot)

    s = subparsers.add_parser(
        "summary", help="the run summary (events, legs, warnings) of a recorded Aeromovel bag",
        description="The run summary that `pneumatic-twins run aeromovel --json` prints (events, "
                    "legs with stop errors, comfort and energy, warnings), from a recorded bag: "
                    "one made by `pneumatic-twins run --record`, or by `ros2 bag record` beside "
                    "`ros2 launch` (it needs the summary's topics: position, speed, phase, PPU "
                    "mode, Vp1 command, blower power, ...). Prints one line per leg and the "
                    "warnings; --json prints the summary as one JSON object.")
    s.add_argument("bag", metavar="BAG", help="rosbag2 directory (metadata.yaml + .mcap)")
    add_graph_options(s, params=_PARAMS_HELP, sets=None)
    s.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    s.set_defaults(func=cmd_summary)


def _bag_plant_params(bag):
    """The plant's AeromovelParams stored in the bag (``twin_runtime.bag.runinfo``), or None."""
    import tempfile

    from twin_runtime.bag.runinfo import bag_params, write_params_file
    from aeromovel_twin import PLANT_NODE, load_params
    params, _graph = bag_params(bag)
    if not params or PLANT_NODE not in params:
        return None
    with tempfile.TemporaryDirectory() as d:
        f = write_params_file({PLANT_NODE: params[PLANT_NODE]}, os.path.join(d, "bag_params.yaml"))
        try:
            return load_params(f, warn=False)
        except ValueError as e:
            raise ValueError(f"{bag}: the parameters stored in the bag: {e}") from None


def _differences(a, b, limit: int = 5):
    """'section.key: A vs B' for the model parameters that differ (at most ``limit``)."""
    from twin_runtime.params import flatten
    fa, fb = flatten(a.to_dict()), flatten(b.to_dict())
    out = [f"{k}: {fa[k]!r} vs {fb[k]!r}" for k in sorted(fa) if fa[k] != fb.get(k)]
    return out[:limit] + ([f"... and {len(out) - limit} more"] if len(out) > limit else [])


def _run_params(bag, params_files):
    """The AeromovelParams of a recorded run (its line geometry and p_atm): ``params_files``,
    else the bag's own, else the shipped set; a difference between the bag's and the files' is
    one note on stderr. ValueError (one line) for a bad file."""
    from aeromovel_twin import AeromovelParams, load_params
    stored = _bag_plant_params(bag)
    if params_files:
        p = load_params(*params_files, warn=False)
        if stored is not None:
            diff = _differences(stored, p)
            if diff:
                print(f"note: {bag} was recorded with other parameters than --params "
                      f"(bag vs --params): {'; '.join(diff)}; using --params", file=sys.stderr)
        return p
    return stored if stored is not None else AeromovelParams()


def cmd_summary(args) -> int:
    """Handler of ``pneumatic-twins summary``; returns the exit status."""
    import json

    from aeromovel_twin.analysis.summary import TOPICS, line_geometry, summary_from_bag
    from twin_runtime.bag import reader
    from twin_runtime.views.profile import profile_for_topics

    if not _is_bag(args.bag):
        return _fail(f"{args.bag}: not a rosbag2 directory (expected metadata.yaml and a .mcap file)")
    try:
        p = _run_params(args.bag, args.params)
    except ValueError as e:
        return _fail(e)
    try:
        present = {t["name"] for t in reader.info(args.bag).get("topics", ())}
        if TOPICS["position"] not in present or TOPICS["speed"] not in present:
            prof = profile_for_topics(present) or {}
            if prof.get("twin") not in (None, "aeromovel"):   # another twin's bag: what reads it
                return _fail(f"{args.bag}: a bag of the {prof['twin']} twin ({prof['prefix']}... "
                             "topics): `pneumatic-twins summary` reads "
                             f"Aeromovel bags; for this one use `pneumatic-twins bag info {args.bag}` "
                             f"(its topics) or `pneumatic-twins view {args.bag}` (its synoptic page)")
            return _fail(f"{args.bag}: no {TOPICS['position']} and {TOPICS['speed']} in this bag "
                         "(record them, e.g. `ros2 bag record -a`)")
        res = summary_from_bag(args.bag, line_geometry(p), p.vehicle.wheel_radius_m)
    except Exception as e:  # a corrupt or foreign bag: one line, no traceback
        return _fail(f"{args.bag}: cannot read the bag: {e}")
    for w in res.get("warnings", []):
        print(f"warning: {w}", file=sys.stderr)
    if args.json:
        print(json.dumps(res))
        return 0
    for i, leg in enumerate(res["legs"]):
        if leg["arrival_s"] is None:
            end = "no declared arrival"
        else:
            end = (f"arrival {leg['arrival_s']:.2f} s ({leg['trip_time_s']:.2f} s), stop error "
                   f"{leg['stop_error_m']:+.3f} m{' (reached)' if leg['reached'] else ''}")
        print(f"leg {i + 1} {leg['from']} -> {leg['to']}: departure {leg['departure_s']:.2f} s, "
              f"{end}, max speed {leg['max_speed_mps']:.2f} m/s, max |a| "
              f"{leg['max_abs_acceleration_mps2']:.2f} m/s^2, max |jerk| "
              f"{leg['max_abs_jerk_mps3']:.2f} m/s^3, blower {leg['blower_energy_kwh']:.3f} kWh")
    print(f"{len(res['legs'])} legs, {len(res['events'])} events, blower "
          f"{res['blower_energy_kwh']:.3f} kWh")
    return 0


def cmd_plot(args) -> int:
    """Handler of ``pneumatic-twins plot``; returns the exit status."""
    from aeromovel_twin.analysis import plots

    if not _is_bag(args.bag):
        return _fail(f"{args.bag}: not a rosbag2 directory (expected metadata.yaml and a .mcap file)")
    try:
        data = plots.series_from_bag(args.bag)
    except Exception as e:  # a corrupt or foreign bag: one line, no traceback
        return _fail(f"{args.bag}: cannot read the bag: {e}")
    if "x" not in data and "p1al" not in data:
        return _fail(f"{args.bag}: no Aeromovel topics (/aeromovel/vehicle/position, "
                     "/aeromovel/chamber1/pressure) in this bag")
    field = None
    if args.field_start != 0.0 and not args.field:
        return _fail("--field-start shifts the --field data: give --field too")
    if not math.isfinite(args.field_start):
        return _fail(f"--field-start {args.field_start}: accepted a finite number of seconds")
    if args.field:
        try:
            if args.field.endswith(".csv") and os.path.isfile(args.field):
                field = plots.series_from_csv(args.field)
            elif _is_bag(args.field):
                field = plots.field_series_from_bag(args.field)
            else:
                return _fail(f"{args.field}: --field needs a bag directory or a .csv file")
        except (OSError, ValueError) as e:
            return _fail(str(e))
        field = {k: (t - args.field_start, y) for k, (t, y) in field.items()}
    from aeromovel_twin.analysis.summary import line_geometry
    try:
        p = _run_params(args.bag, args.params)
    except ValueError as e:
        return _fail(e)
    try:
        events = plots.events_from_series(data, line_geometry(p))
        paths = plots.plot_all(data, args.out, events=events, field=field,
                               p_atm_pa=p.gas.atmospheric_pressure_pa)
    except OSError as e:
        return _fail(f"{args.out}: {e.strerror or e}")
    for p in paths:
        print(p)
    return 0
