"""``pneumatic-twins``: run a twin's node graph in one process (``run``), inspect bags (``bag info``,
``bag recover``, ``bag view``), list node executables (``nodes``); ``--help`` of each gives its options.

Twins add their own subcommands through the entry point group ``pneumatic_twins.cli``: a function
``register(subparsers)`` that adds parsers and sets ``func=handler`` on them (``parser.set_defaults``);
``handler(args)`` returns the exit status (None = 0).

Exit status: 0 done; 1 a node callback raised (a bug: traceback + one line); 2 user error (bad
graph, parameters, arguments: one line, no traceback); 130 / 143 interrupted by SIGINT / SIGTERM (the
bag is closed and readable, the summary printed).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from typing import List, Optional

from twin_spec.switches import flag

from .cli_args import EXIT_USER, SignalHandlers, add_graph_options, fail_line, json_default, \
    nonneg_float, run_duration, signal_exit
from .params import ParameterError

# --------------------------------------------------------------------------- run

def _add_run(sub) -> None:
    p = sub.add_parser(
        "run", help="run a node graph on the embedded (local) runtime",
        description="Run every node of a graph in this process, in simulated time, as fast as "
                    "possible (or paced with --rate-factor). GRAPH is a twin name (aeromovel, "
                    "antistall) or the path of a graph file.")
    p.add_argument("graph", metavar="GRAPH", help="twin name or path of a <name>.graph.yaml")
    add_graph_options(p, params="extra ROS 2 params YAML applied after the graph's own (repeatable)",
                      sets="override one parameter (split at the first dot; value parsed as YAML)",
                      duration="simulated seconds to run (default: the graph's duration_s)")
    p.add_argument("--record", metavar="DIR",
                   help="record to a rosbag2 directory (metadata.yaml + MCAP), sim-time stamps")
    p.add_argument("--overwrite", action="store_true",
                   help="with --record: replace the bag already in DIR (only a bag directory: "
                        "metadata.yaml and .mcap files) instead of refusing")
    p.add_argument("--topics", metavar="T", nargs="+",
                   help="record only these topics (default: every topic)")
    p.add_argument("--rate-factor", metavar="X", type=nonneg_float,
                   help="pace the run at X simulated seconds per wall second (default: as fast "
                        "as possible, or 1 with --live; 0: as fast as possible)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON summary object as the last line of stdout")
    p.add_argument("--quiet", action="store_true",
                   help="only warnings and errors from nodes; no progress bar")
    p.add_argument("--stop-node", metavar="NAME@T_S", action="append", default=[],
                   dest="stop_nodes",
                   help="remove node NAME from the graph at sim time T_S seconds (its timers, "
                        "subscriptions and publishers stop; e.g. a controller failing mid-trip: "
                        "--stop-node aeromovel_trip_sequencer@30); repeatable")
    p.add_argument("--live", action="store_true",
                   help="serve the run to Foxglove as it happens: a Foxglove WebSocket server "
                        "with every topic (ros2msg + CDR) and the twin's 3D scene, paced at "
                        "--rate-factor (default 1)")
    from .views.cli import add_server_args
    add_server_args(p, 8765, "Foxglove server (--live)")
    p.set_defaults(func=cmd_run)


class _Interrupt(SignalHandlers):
    """SIGINT/SIGTERM during a run: stop the executor after the current event."""

    def __init__(self, graph):
        self.graph = graph
        self.signum = None

    def on_signal(self, signum):
        if self.signum is not None:  # second signal: give up on a clean stop
            raise KeyboardInterrupt
        self.signum = signum
        self.graph.request_stop()


def _open_recorder(path: str, topics, overwrite: bool = False):
    try:
        from .bag.recorder import Recorder, remove_bag
    except ImportError as exc:
        raise ParameterError(f"--record needs twin_runtime.bag.recorder: {exc}") from None
    try:
        if overwrite:
            remove_bag(path)
        return Recorder(path, topics=topics)
    except (ValueError, OSError) as exc:  # RecorderError / BagExistsError are ValueErrors
        text = str(exc).split("\n")[0]
        if text.startswith("error: "):
            text = text[len("error: "):]
        raise ParameterError(text, file=None if path in text else path) from None


def parse_stop_node(text: str, nodes) -> tuple:
    """``NAME@T_S`` -> (name, t_s); ParameterError (one line) for a bad form, name or time."""
    name, sep, t_text = str(text).rpartition("@")
    if not sep or not name:
        raise ParameterError(f"--stop-node {text!r}: accepted NAME@T_S (a node of the graph and "
                             "a sim time in s, e.g. aeromovel_trip_sequencer@30)")
    if name not in nodes:
        raise ParameterError(f"--stop-node {text!r}: no node named {name!r} in the graph "
                             f"(nodes: {', '.join(nodes)})")
    try:
        t_s = float(t_text)
    except ValueError:
        t_s = math.nan
    if not (math.isfinite(t_s) and t_s >= 0.0):
        raise ParameterError(f"--stop-node {text!r}: time {t_text!r}: accepted a finite number "
                             ">= 0 (s)")
    return name, t_s


def run_graph(args, out=None, err=None) -> int:
    """The body of ``pneumatic-twins run``; returns the exit status."""
    from .graph import build_local, load_graph
    from .msg import type_name
    from .progress import ProgressBar
    from .throttle import flush_all
    out = sys.stdout if out is None else out
    err = sys.stderr if err is None else err

    if args.topics and not args.record:
        raise ParameterError("--topics selects what --record records: give --record DIR too")
    if getattr(args, "overwrite", False) and not args.record:
        raise ParameterError("--overwrite replaces the bag of --record: give --record DIR too")
    if not getattr(args, "live", True) and (args.port != 8765 or args.host != "127.0.0.1"):
        raise ParameterError("--port and --host are the Foxglove server's: give --live too")
    spec = load_graph(args.graph)
    until_ns = int(round(run_duration(spec, args.duration) * 1e9))
    show_bar = (not args.json and not args.quiet and hasattr(err, "isatty") and err.isatty())
    bar = ProgressBar(until_ns, err, enabled=show_bar)
    log_stream = bar.stream(err) if show_bar else err
    built = build_local(spec, params_files=args.params, sets=args.sets, log_stream=log_stream,
                        log_level="WARN" if args.quiet else "INFO")
    g = built.graph
    from .params import load_params_file
    for f in args.params or ():
        if not load_params_file(f):
            print(f"warning: --params {f}: the file has no parameters (empty, or comments only)",
                  file=err)
    for text in getattr(args, "stop_nodes", None) or []:
        name, t_s = parse_stop_node(text, list(g.nodes))
        if t_s * 1e9 > until_ns:
            print(f"warning: --stop-node {text}: {t_s:g} s is after the run's end "
                  f"({until_ns / 1e9:g} s): {name} is not removed", file=err)
        g.remove_node_at(name, t_s)
    recorder = None
    bag_path = None
    if args.record:
        recorder = _open_recorder(args.record, args.topics, getattr(args, "overwrite", False))
        from .bag.runinfo import custom_data_for
        recorder.set_custom_data(custom_data_for(built))   # the run's parameters and graph
        bag_path = os.path.abspath(args.record)
        g.add_listener(recorder.write, topics=args.topics,
                       on_topic=lambda name, cls: recorder.add_topic(name, type_name(cls)))
        for t in [t for t in args.topics or () if t not in g.message_counts()]:
            print(f"warning: --topics: no node publishes '{t}'", file=err)
    rate_factor = args.rate_factor or None         # 0: as fast as possible
    view = None
    if getattr(args, "live", False):
        if args.rate_factor is None:
            rate_factor = 1.0
        # the Foxglove view node (it warns of a --host other than 127.0.0.1, logs its address)
        from .views.cli import attach_view
        from .views.nodes import FoxgloveViewNode
        view = attach_view(built, FoxgloveViewNode, host=args.host, port=args.port,
                           name="foxglove_view", rate_factor=rate_factor)
    status = 0
    wall0 = time.perf_counter()
    try:
        with _Interrupt(g) as intr:
            try:
                g.run(until_ns, rate_factor=rate_factor, progress=bar.update)
            finally:
                if view is not None:
                    view.close()
                bar.finish()
                flush_all(g.nodes)      # the counts of throttled warnings not said yet
                if recorder is not None:
                    recorder.close()
        if intr.signum is not None:
            status = signal_exit(intr.signum)
    except KeyboardInterrupt:
        if recorder is not None:
            recorder.close()
        status = 130
    wall = time.perf_counter() - wall0
    sim_s = g.now_ns / 1e9
    result = {
        "graph": spec.name,
        "sim_time_s": sim_s,
        "wall_time_s": round(wall, 6),
        "real_time_factor": (sim_s / wall) if wall > 0 else None,
        "messages": g.message_counts(),
        "bag": bag_path,
        "interrupted": status != 0,
    }
    if getattr(g, "removed_nodes", None):
        result["removed_nodes"] = {n: t / 1e9 for n, t in g.removed_nodes.items()}
    extra = built.summary_result()
    for k, v in extra.items():
        if k in result:
            k = f"summary_{k}"
        result[k] = v
    if args.json:
        out.write(json.dumps(result, default=json_default) + "\n")
    else:
        _print_text(result, out, extra)
    out.flush()
    return status


def _print_text(result: dict, out, extra: dict) -> None:
    rtf = result["real_time_factor"]
    state = "interrupted at" if result["interrupted"] else "ran"
    out.write(f"{result['graph']}: {state} {result['sim_time_s']:.3f} s sim time in "
              f"{result['wall_time_s']:.3f} s wall" + (f" (x{rtf:,.0f} real time)\n" if rtf
                                                        else "\n"))
    counts = result["messages"]
    if counts:
        width = max(len(t) for t in counts)
        out.write(f"messages ({sum(counts.values())}):\n")
        for t, c in counts.items():
            out.write(f"  {t:<{width}}  {c}\n")
    if result["bag"]:
        out.write(f"bag: {result['bag']}\n")
    for k, v in extra.items():
        out.write(f"{k}: {json.dumps(v, default=json_default)}\n")


def cmd_run(args) -> int:
    from .backends.local import CallbackError
    try:
        return run_graph(args)
    except CallbackError as exc:       # a node's bug: its traceback, then the one line
        traceback.print_exception(type(exc.original), exc.original,
                                  exc.original.__traceback__, file=sys.stderr)
        print(exc.line(), file=sys.stderr)
        return exc.exit_code


# --------------------------------------------------------------------------- bag, nodes

def _add_bag(sub) -> None:
    p = sub.add_parser("bag", help="inspect rosbag2 recordings",
                       description="Inspect rosbag2 directories written by `run --record`.")
    bsub = p.add_subparsers(dest="bag_command", metavar="COMMAND")
    bsub.required = True
    i = bsub.add_parser("info", help="what `ros2 bag info` prints",
                        description="Print the bag's files, size, duration, start, end, message "
                                    "count and topics with types and counts.")
    i.add_argument("dir", metavar="DIR", help="rosbag2 directory")
    i.set_defaults(func=cmd_bag_info)
    r = bsub.add_parser("recover", help="make a bag cut short (kill -9) whole again",
                        description="Rewrite the MCAP of a bag whose recording was killed (no "
                                    "summary/footer: rosbags says 'File end magic is invalid') "
                                    "as a new complete MCAP with every complete chunk's messages, "
                                    "and rewrite metadata.yaml (counts, times), as `mcap recover` "
                                    "does; rosbags and `ros2 bag info` then read it. A complete "
                                    "bag is left as it is.")
    r.add_argument("dir", metavar="BAG", help="rosbag2 directory (or its .mcap file)")
    r.add_argument("--keep-original", action="store_true",
                   help="keep the cut file as <file>.orig next to the new one")
    r.set_defaults(func=cmd_bag_recover)
    from .views.cli import add_bag_view
    add_bag_view(bsub)


def _bag_error(path, exc) -> int:
    """The first line of a bag reader's or recovery's error, naming the bag; exit status 2."""
    msg = str(exc).split("\n")[0]
    return fail_line(msg if msg.startswith("error:") else f"{path}: {msg}")


def cmd_bag_recover(args) -> int:
    from .bag.recover import recover
    try:
        res = recover(args.dir, keep_original=args.keep_original)
    except (ValueError, OSError) as exc:
        return _bag_error(args.dir, exc)
    span = f"t = {res['start_ns'] / 1e9:.9g} .. {res['end_ns'] / 1e9:.9g} s"
    if not res["recovered"]:
        print(f"{res['bag']}: complete already (summary and footer; {res['messages']} messages, "
              f"{span}): nothing to do")
        return 0
    print(f"{res['bag']}: recovered {res['messages']} messages on {res['topics']} topics "
          f"({span}) into a complete MCAP {res['file']}; {res['dropped_bytes']} bytes after the "
          "last complete chunk dropped; metadata.yaml rewritten"
          + (f"; the cut file kept as {res['original']}" if res["original"] else ""))
    return 0


def cmd_bag_info(args) -> int:
    try:
        from .bag.reader import format_info, info
    except ImportError as exc:
        return fail_line(f"bag info needs twin_runtime.bag.reader: {exc}")
    try:
        text = format_info(info(args.dir))
    except (ValueError, OSError) as exc:
        return _bag_error(args.dir, exc)
    print(text.rstrip("\n"))
    return 0


def _add_nodes(sub) -> None:
    p = sub.add_parser("nodes", help="list the node executables",
                       description="List every node executable (entry point group "
                                   "pneumatic_twins.nodes) with its one-line description.")
    p.set_defaults(func=cmd_nodes)


def describe_nodes() -> List[str]:
    """One line per node executable: name, then the class docstring's first line (or why not)."""
    from .graph import import_target, node_entry_points
    eps = node_entry_points()
    if not eps:
        return ["(no node executables found: is pneumatic_twins installed? pip install -e .)"]
    width = max(len(n) for n in eps)
    lines = []
    for name, ep in eps.items():
        try:
            cls = import_target(ep.value)
            doc = (cls.__doc__ or "").strip().splitlines()
            text = doc[0].strip() if doc else "(no description)"
        except Exception as exc:  # noqa: BLE001 - a broken module must not break the listing
            text = f"(cannot import {ep.value}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        lines.append(f"{name:<{width}}  {text}")
    return lines


def cmd_nodes(args) -> int:
    for line in describe_nodes():
        print(line)
    return 0


# --------------------------------------------------------------------------- plugins, main

def _add_plugins(sub) -> None:
    from .graph import cli_entry_points
    for ep in cli_entry_points():
        try:
            register = ep.load()
            register(sub)
        except Exception as exc:  # noqa: BLE001 - one broken plugin must not break the CLI
            reason = f"{type(exc).__name__}: {exc}".splitlines()[0]
            try:
                p = sub.add_parser(ep.name, help=f"(plugin failed to load: {reason})",
                                   description=f"The {ep.name} plugin ({ep.value}) failed to "
                                               f"load: {reason}")
            except argparse.ArgumentError:
                continue
            p.add_argument("rest", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
            p.set_defaults(func=lambda a, _n=ep.name, _r=reason: _plugin_failed(_n, _r))


def _plugin_failed(name: str, reason: str) -> int:
    return fail_line(f"the {name} plugin failed to load: {reason}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pneumatic-twins",
        description="Digital twins of the Aeromovel people mover and a jet-engine anti-stall "
                    "valve system: run their ROS 2 node graphs without ROS, record rosbag2 MCAP "
                    "bags, and the twins' own analysis commands.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    _add_run(sub)
    _add_bag(sub)
    _add_nodes(sub)
    _add_plugins(sub)
    return parser


def _one_line_warnings():
    """A warnings context in which a bag's BagTimingWarning prints as its one line
    (``warning: ...`` on stderr), without Python's file:line prefix and source line."""
    import warnings
    from .bag.reader import BagTimingWarning
    ctx = warnings.catch_warnings()
    ctx.__enter__()
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, BagTimingWarning):
            print(f"warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)
    warnings.showwarning = show
    return ctx


def main(argv: Optional[List[str]] = None) -> int:
    ctx = _one_line_warnings()
    try:
        return _main(argv)
    finally:
        ctx.__exit__(None, None, None)


def _main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return EXIT_USER
    try:
        status = func(args)
    except ParameterError as exc:
        if flag("PNEUMATIC_TWINS_DEBUG"):
            traceback.print_exc()
        print(exc.line(), file=sys.stderr)
        return EXIT_USER
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:  # Ctrl-C outside a run loop (imports, node construction)
        print("interrupted", file=sys.stderr)
        return 130
    return 0 if status is None else int(status)


if __name__ == "__main__":
    sys.exit(main())
