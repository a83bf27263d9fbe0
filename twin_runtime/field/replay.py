"""Replay a field run through a twin and compare, signal by signal (generic; twins give the mapping).

    spec = ReplaySpec(signals=[Signal("x", "/aeromovel/measured/position",
                                      "/aeromovel/vehicle/position", "m", "position")],
                      command_topics=["/aeromovel/valves/vp1/command", ...],
                      command_source=["aeromovel_trip_sequencer"])
    report = replay("aeromovel", "runs/field1", "runs/replay1", spec=spec)

What it does
------------
1. Looks at the field bag (``/field/...`` topics, see ``twin_runtime.field.importer``). If it holds any of
   ``spec.command_topics`` (under the prefix), the graph's command source nodes
   (``spec.command_source``) are removed and a ``field_player`` node
   (``twin_runtime.field.player:BagPlayerNode``) is added that publishes those field commands on the
   twin's own command topics at their recorded times (mode ``"field_commands"``). Otherwise the graph
   runs as it is, its own command source included (mode ``"graph"``: the paper's procedure, not the
   field run's inputs; the report says so in ``note``).
2. Runs the graph on the local backend for the field run's length (its last message time) and
   records every topic to ``out_dir/twin_bag``.
3. For every signal of ``spec.signals`` whose field topic is in the field bag: the twin's measured
   topic (the sensor chain, what the field logger also saw) and its true topic are interpolated at
   the field sample times (``numpy.interp``, linear; field samples outside the twin's time span are
   left out), and the error e = twin - field is summarised: ``n``, ``rms`` = sqrt(mean e^2),
   ``max_abs`` = max |e| and ``t_max_abs_s`` (its time), ``mean`` (the bias, twin above field when
   > 0), all in the signal's SI unit.
4. Writes ``out_dir/report.json`` and one overlay PNG per signal, ``out_dir/replay_<name>.png``
   (field, twin measured, twin true; the errors below).

Errors a user can cause (bad bag, bad parameters, an existing twin_bag) are ``ParameterError`` /
``ReplayError`` with one-line messages.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Callable, List, Mapping, Optional, Sequence

import numpy as np

from ..backends.local import NULL_STREAM
from ..cli_args import SignalHandlers, json_default, signal_exit, signal_name
from ..params import ParameterError, read_yaml

__all__ = ["Signal", "ReplaySpec", "ReplayError", "ReplayInterrupted", "OutputGuard", "SignalStop",
           "check_run_length",
           "collect_warnings", "warning_line", "field_checks", "QUALITY_MIN",
           "CLOCKS", "time_label", "replay", "compare_series", "error_stats",
           "plot_signal", "replay_graph", "PLAYER_NODE", "PLAYER_EXECUTABLE"]

PLAYER_NODE = "field_player"
PLAYER_EXECUTABLE = "twin_runtime.field.player:BagPlayerNode"


#: an alignment quality (Pearson r of field and twin) below this is a warning in the report
QUALITY_MIN = 0.9


def field_checks(field_bag, twin: Mapping[str, tuple], spec: "ReplaySpec",
                 alignment: dict) -> List[str]:
    """One-line problems of the field log against the twin (the ``checks`` of the replay and
    calibration reports, printed as warnings): the spec's ``start_check`` on the log's first
    sample of each signal against the twin's first measured value (``twin`` {measured topic:
    (t, y)} of a twin run), and an alignment quality below :data:`QUALITY_MIN`."""
    from ..bag import reader as _bag
    from .importer import field_topic
    out = []
    present = {t["name"] for t in _bag.info(field_bag)["topics"] if t["count"] > 0}
    if spec.start_check is not None:
        ftopics = {s.name: field_topic(s.topic, spec.prefix) for s in spec.signals}
        fdata = _bag.read_topics(field_bag, [t for t in ftopics.values() if t in present])
        first = {s.name: (float(fdata[ftopics[s.name]][0][0]), float(fdata[ftopics[s.name]][1][0]),
                          float(np.asarray(twin[s.topic][1])[0]))
                 for s in spec.signals if ftopics[s.name] in fdata and s.topic in twin
                 and fdata[ftopics[s.name]][0].size and len(twin[s.topic][1])}
        problem = spec.start_check(first) if first else None
        if problem:
            out.append(problem)
    q = alignment.get("quality")
    if q is not None and q < QUALITY_MIN:
        out.append(f"alignment quality r = {q:.4f} < {QUALITY_MIN:g}: the field and twin "
                   f"signals do not have the same shape at field t = {alignment['offset_s']:g} s"
                   + (f"; {spec.reversed_hint}" if q < 0 else
                      ": check the start of the log and the alignment (--start S)"))
    return out


class ReplayError(ParameterError):
    """A replay that cannot be done (one line, exit status 2)."""


@dataclass(frozen=True)
class Signal:
    """One compared signal: ``name`` (short key, e.g. ``x``), ``topic`` (the twin's measured topic;
    the field bag holds it under the prefix), ``true_topic`` (the twin's true value, or None),
    ``unit`` (SI), ``label`` (for the plots)."""

    name: str
    topic: str
    true_topic: Optional[str]
    unit: str
    label: str = ""


@dataclass(frozen=True)
class ReplaySpec:
    """What a twin compares and replays: signals, its command topics, the node(s) that issue them."""

    signals: Sequence[Signal]
    command_topics: Sequence[str] = ()
    command_source: Sequence[str] = ()
    prefix: str = "/field"
    field_only_note: str = ("the field bag has no command topics: the twin ran its own command "
                            "source (the graph as it is), not the field run's inputs")
    #: ``--set`` values applied (before the user's) when the field commands replace the command
    #: source: e.g. a plant's command watchdog off, since a recording is no live controller and
    #: may hold a command for longer than the watchdog's timeout
    command_replay_sets: Sequence[str] = ()
    #: ``rules(built_graph) -> {twin command topic: twin_runtime.field.importer.CommandRule}``: what
    #: the twin can apply, for the resolved parameters (the replay lists what the field data hold
    #: beyond it: report ``rejected_commands``)
    command_rules: Optional[Callable] = None
    #: {twin command topic: CSV column name} (for the report)
    columns: Mapping[str, str] = field(default_factory=dict)
    #: the signal (a ``Signal.name``, e.g. ``v``) whose measured topic aligns the clocks when the
    #: field data hold no commands (``twin_runtime.field.align``); None: no estimate
    align_signal: Optional[str] = None
    #: the longest field run [s] replayed (or calibrated) without ``duration_s``: a longer one is
    #: refused (a log in ms read as s, a logger left running); None: no limit
    max_duration_s: Optional[float] = None
    #: ``start_check({name: (field t [s], field value, twin value)})`` -> a one-line problem or
    #: None: the field log's first sample of each signal against the twin's first measured value
    #: (a field log starts where the twin starts: e.g. at rest at the station); None: no check
    start_check: Optional[Callable] = None
    #: said after "alignment quality r = ... < QUALITY_MIN" when r < 0 (the field signal runs
    #: against the twin's: e.g. "is x measured from the other end?")
    reversed_hint: str = "the field signal runs against the twin's: is its sign or origin reversed?"


# ---------------------------------------------------------------------------------------- stats

#: the clocks of the report's times (``error_definition``'s companion in report.json)
CLOCKS = ("t_max_abs_s, t_start_s, t_end_s: the twin's clock (s from the twin's t = 0); "
          "field_t_max_abs_s, field_t_start_s, field_t_end_s: the same moments on the field "
          "log's clock (twin t + start_s: the CSV's t_s, after the import's rebase of an epoch, "
          "offset or ISO 8601 clock to its first sample)")


def error_stats(t_field, y_field, t_twin, y_twin, start_s: float = 0.0) -> dict:
    """Error e = twin - field at the field times (twin linearly interpolated; no extrapolation).

    Returns {n, rms, max_abs, t_max_abs_s, mean, t_start_s, t_end_s} (times on the twin's clock)
    and field_t_max_abs_s, field_t_start_s, field_t_end_s (the same + ``start_s``, the field time
    of the twin's t = 0: where to find the moment in the field log); n = 0 (others None) when no
    field sample falls inside the twin's time span.
    """
    tf = np.asarray(t_field, float)
    yf = np.asarray(y_field, float)
    tt = np.asarray(t_twin, float)
    yt = np.asarray(y_twin, float)
    ok = np.isfinite(yf) & (((tf >= tt[0]) & (tf <= tt[-1])) if tt.size else False)
    tf, yf = tf[ok], yf[ok]
    if tf.size == 0:
        return {"n": 0, "rms": None, "max_abs": None, "t_max_abs_s": None, "mean": None,
                "t_start_s": None, "t_end_s": None, "field_t_max_abs_s": None,
                "field_t_start_s": None, "field_t_end_s": None}
    e = np.interp(tf, tt, yt) - yf
    k = int(np.argmax(np.abs(e)))
    return {"n": int(e.size), "rms": float(math.sqrt(float(np.mean(e * e)))),
            "max_abs": float(abs(e[k])), "t_max_abs_s": float(tf[k]), "mean": float(np.mean(e)),
            "t_start_s": float(tf[0]), "t_end_s": float(tf[-1]),
            # on the field clock, to the bag's ns (3.8, not 3.8000000000000003)
            "field_t_max_abs_s": round(float(tf[k]) + start_s, 9),
            "field_t_start_s": round(float(tf[0]) + start_s, 9),
            "field_t_end_s": round(float(tf[-1]) + start_s, 9)}


def compare_series(field_bag, twin_bag, signals: Sequence[Signal], prefix: str = "/field",
                   start_s: float = 0.0):
    """{name: entry} for every signal present in the field bag, and the series read (for plots).

    ``start_s``: the field time of the twin's t = 0 (field times are shifted by it; earlier field
    samples are left out)."""
    from ..bag import reader as _bag
    from .importer import field_topic

    present_field = {t["name"] for t in _bag.info(field_bag)["topics"] if t["count"] > 0}
    present_twin = {t["name"] for t in _bag.info(twin_bag)["topics"] if t["count"] > 0}
    fdata = _bag.read_topics(field_bag, [field_topic(s.topic, prefix) for s in signals
                                    if field_topic(s.topic, prefix) in present_field],
                        int(round(start_s * 1e9)))
    tdata = _bag.read_topics(twin_bag, [t for s in signals for t in (s.topic, s.true_topic)
                                   if t is not None and t in present_twin])
    out, series = {}, {}
    for s in signals:
        ftopic = field_topic(s.topic, prefix)
        if ftopic not in fdata:
            continue
        tf, yf = fdata[ftopic]
        entry = {"field_topic": ftopic, "unit": s.unit, "label": s.label or s.name,
                 "field_n": int(tf.size)}
        ser = {"field": (tf, yf)}
        for kind, topic in (("measured", s.topic), ("true", s.true_topic)):
            if topic is None:
                continue
            if topic not in tdata:
                entry[kind] = {"twin_topic": topic, "n": 0, "missing": True}
                continue
            tt, yt = tdata[topic]
            entry[kind] = {"twin_topic": topic, **error_stats(tf, yf, tt, yt, start_s)}
            ser[kind] = (tt, yt)
        out[s.name] = entry
        series[s.name] = ser
    return out, series


# ---------------------------------------------------------------------------------------- plots

def overlay_figure():
    """The overlay layout of replay and calibration: (figure, signals axes, error axes below)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 6.4), dpi=100)
    FigureCanvasAgg(fig)
    a1 = fig.add_subplot(2, 1, 1)
    a2 = fig.add_subplot(2, 1, 2, sharex=a1)
    return fig, a1, a2


def error_curve(ax, field, twin, style, label):
    """twin - field on the field's samples inside the twin's time span (linear interpolation)."""
    tf, yf = field
    tt, yt = twin
    ok = (tf >= tt[0]) & (tf <= tt[-1])
    ax.plot(tf[ok], np.interp(tf[ok], tt, yt) - yf[ok], **style, label=label)


def finish_overlay(fig, a1, a2, ylabel, error_ylabel, xlabel, title, path) -> str:
    """Zero line, labels, grids, legends (where there is something to label), title; save."""
    a2.axhline(0.0, color="0.3", lw=0.6)
    a1.set_ylabel(ylabel)
    a2.set_ylabel(error_ylabel)
    a2.set_xlabel(xlabel)
    for ax in (a1, a2):
        ax.grid(True, lw=0.3, alpha=0.6)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8, framealpha=0.85)
    a1.set_title(title, fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.93, hspace=0.22)
    fig.savefig(path)
    return path


def time_label(start_s: float) -> str:
    """The x label of the replay and calibration plots: the twin's clock, and the field's."""
    return f"time t [s] (twin clock; field log time = t + {start_s:g} s)"


def plot_signal(name: str, entry: dict, ser: dict, path: str, start_s: float = 0.0) -> str:
    """Overlay PNG: field, twin measured, twin true (top); errors twin - field (bottom); times on
    the twin's clock (``start_s``: the field time of its t = 0, in the x label)."""
    fig, a1, a2 = overlay_figure()
    unit = entry["unit"]
    tf, yf = ser["field"]
    styles = {"measured": dict(color="tab:orange", lw=0.9), "true": dict(color="tab:blue", lw=1.4,
                                                                           ls="--")}
    a1.plot(tf, yf, color="tab:green", lw=1.0, label="field")
    for kind in ("measured", "true"):
        if kind not in ser:
            continue
        tt, yt = ser[kind]
        a1.plot(tt, yt, label=f"twin ({kind})", **styles[kind])
        st = entry[kind]
        if st.get("n"):
            error_curve(a2, (tf, yf), (tt, yt), styles[kind],
                        f"twin ({kind}) - field: RMS {st['rms']:.4g} {unit}, "
                        f"max |e| {st['max_abs']:.4g} {unit} at t = {st['t_max_abs_s']:.2f} s "
                        f"(field {st['t_max_abs_s'] + start_s:.2f} s)")
    finish_overlay(fig, a1, a2, f"{entry['label']} [{unit}]", f"error [{unit}]",
                   time_label(start_s),
                   f"{entry['label']}: field {entry['field_topic']} vs twin", path)
    return path


# ---------------------------------------------------------------------------------------- replay

def _filtered_params(params_files, removed, out_dir) -> List[str]:
    """--params files with the sections of removed nodes dropped (copies in out_dir when needed)."""
    from ..bag.runinfo import write_params_file
    out = []
    for i, f in enumerate(params_files):
        data = read_yaml(f, "params file")
        if isinstance(data, dict) and any(k.lstrip("/") in removed for k in data):
            out.append(write_params_file(
                data, os.path.join(out_dir, f"params_{i}_{os.path.basename(f)}"), drop=removed))
        else:
            out.append(os.fspath(f))
    return out


class ReplayInterrupted(Exception):
    """SIGINT / SIGTERM during a replay. During the twin's run: the twin bag is closed (readable)
    and the report covers the part that ran (``report_path``); before it (import, alignment,
    build): nothing is left (``twin_bag`` None)."""

    def __init__(self, signum: int, t_s: Optional[float], twin_bag: Optional[str],
                 messages: int = 0, duration_s: Optional[float] = None,
                 report_path: Optional[str] = None, phase: str = ""):
        self.signum = signum
        self.exit_code = signal_exit(signum)
        self.t_s = t_s
        self.twin_bag = twin_bag
        self.messages = messages
        self.report_path = report_path
        name = signal_name(signum)
        if twin_bag is None:
            text = (f"interrupted by {name} {phase or 'before the twin ran'}: nothing written "
                    "(what the command had created is removed)")
        else:
            of = f" of {duration_s:.3f} s" if duration_s is not None else ""
            text = (f"interrupted by {name} at t = {t_s:.3f} s{of}: the twin bag {twin_bag} is "
                    f"closed and readable ({messages} messages); ")
            text += (f"the report {report_path} compares t = 0 .. {t_s:.3f} s ('interrupted')"
                     if report_path else "no report written")
        super().__init__(text)

    def line(self) -> str:
        return "error: " + str(self)


class SignalStop(SignalHandlers):
    """SIGINT / SIGTERM handlers for a command (a context manager): before the twin runs, a signal
    raises :class:`ReplayInterrupted` where the command is (nothing is kept); while it runs
    (``stopper`` set: the graph's ``request_stop``), it stops the run after the current event; a
    second signal raises KeyboardInterrupt. ``phase`` names what is under way (for the line)."""

    def __init__(self):
        self.signum: Optional[int] = None
        self.stopper: Optional[Callable[[], None]] = None
        self.phase = ""

    def on_signal(self, sig):
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = sig
        if self.stopper is not None:
            self.stopper()
        else:
            raise ReplayInterrupted(sig, None, None, phase=self.phase)


class OutputGuard:
    """What a command (a replay, an import, a calibration) creates in ``out_dir`` is removed again
    if it fails: nothing is left half written, and a corrected rerun with the same ``--out`` works.
    ``out_dir`` itself goes when the guard created it; what was there before stays. An
    interruption (:class:`ReplayInterrupted`) with a twin bag keeps everything (it is readable)."""

    def __init__(self, out_dir):
        self.out_dir = os.path.abspath(os.fspath(out_dir))

    def __enter__(self):
        self.created_dir = not os.path.exists(self.out_dir)
        os.makedirs(self.out_dir, exist_ok=True)
        self.before = set(os.listdir(self.out_dir))
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None or (isinstance(exc, ReplayInterrupted) and exc.twin_bag is not None):
            return False
        import shutil
        if self.created_dir:
            shutil.rmtree(self.out_dir, ignore_errors=True)
            return False
        for name in set(os.listdir(self.out_dir)) - self.before if os.path.isdir(self.out_dir) else ():
            path = os.path.join(self.out_dir, name)
            if os.path.isdir(path):
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(OSError):
                    os.remove(path)
        return False


def collect_warnings(logs, min_level: str = "WARN") -> List[dict]:
    """Node log records (``LocalGraph.logs``) at ``min_level`` or above, deduplicated:
    ``[{"node", "message", "count", "first_t_s", "level"}]`` in order of first appearance. The
    counts of throttled warnings (``twin_runtime.throttle``: "(N more like this ...)" and the final
    "N more like this" lines) are added to the entry they stand for."""
    from ..backends.local import LEVELS
    from ..throttle import parse_count
    floor = LEVELS.get(min_level, 30)
    out: List[dict] = []
    index = {}
    for t_ns, level, node, message in logs:
        if LEVELS.get(level, 0) < floor:
            continue
        base, n, final_key = parse_count(message)
        if final_key is not None:
            target = next((e for e in reversed(out) if e["node"] == node
                           and e["message"].startswith(final_key)), None)
            if target is not None:
                target["count"] += n
                continue
            base, n = message, 1
        key = (node, base)
        e = index.get(key)
        if e is None:
            e = index[key] = {"node": node, "message": base, "count": 0,
                              "first_t_s": t_ns / 1e9, "level": level}
            out.append(e)
        e["count"] += n
    return out


def warning_line(w: dict) -> str:
    """One stderr line for a :func:`collect_warnings` entry."""
    times = f" ({w['count']} times, the first at t = {w['first_t_s']:.3f} s)" if w["count"] > 1 \
        else f" (at t = {w['first_t_s']:.3f} s)"
    word = "warning" if w.get("level", "WARN") == "WARN" else w.get("level", "WARN").lower()
    return f"{word}: {w['node']}: {w['message']}{times}"


def _field_bag_info(field_bag):
    """(the field bag's ``info``, {topic: its entry} of the topics with messages); ReplayError
    (one line) for a bag that cannot be read."""
    from ..bag import reader as _bag
    try:
        finfo = _bag.info(field_bag)
    except (ValueError, OSError) as exc:
        raise ReplayError(f"{field_bag}: cannot read the field bag: {str(exc).splitlines()[0]}"
                          ) from None
    return finfo, {t["name"]: t for t in finfo["topics"] if t["count"] > 0}


def _sets_without(sets, removed):
    """(the ``--set`` values kept, notes for those of the removed nodes, which are dropped)."""
    kept, notes = [], []
    for s in sets:
        if s.split(".", 1)[0].lstrip("/") in removed:
            notes.append(f"--set {s} ignored: node '{s.split('.', 1)[0]}' is replaced by the "
                         "field commands")
        else:
            kept.append(s)
    return kept, notes


#: a field bag whose times start later than this has an epoch or offset clock (not rebased)
MAX_START_S = 1e5


def replay(graph, field_bag, out_dir, params_files: Sequence[str] = (), sets: Sequence[str] = (),
           *, spec: ReplaySpec, duration_s: Optional[float] = None,
           start_s: Optional[float] = None,
           plots: bool = True, log_stream=None, field_lines: Optional[dict] = None,
           use_bag_params: bool = True, handle_signals: bool = False,
           import_notes: Sequence[str] = (), import_rejected: Sequence[dict] = ()) -> dict:
    """Re-run ``graph`` with the field run's inputs and compare it with ``field_bag``; see the
    module docstring. ``start_s`` [s]: the field time that is the twin's t = 0 (the player's
    ``start_s``; field samples before it are not compared; None: estimated,
    ``twin_runtime.field.align``, reported in ``alignment``); ``duration_s``: simulated seconds
    (default: the field run's last message time minus ``start_s``). ``field_lines``:
    {field topic: [CSV line of each message]} (``import_csv``'s ``lines``: the rejected commands
    then name their CSV row). ``use_bag_params``: a field bag that stores the parameters of its
    run (``twin_runtime.bag.runinfo``) replays with them unless ``params_files`` are given.
    ``handle_signals``: True (or the caller's :class:`SignalStop`, which then covers the
    caller's own steps too): SIGINT/SIGTERM during the run stop it, close the twin bag, write the
    report of the part that ran (``interrupted``) and raise :class:`ReplayInterrupted`; before the
    run nothing is kept. A field run longer than ``spec.max_duration_s`` is refused unless
    ``duration_s`` caps the twin. Returns the report (also written to ``out_dir/report.json``).
    Nothing is left in ``out_dir`` when it fails (:class:`OutputGuard`)."""
    from ..bag import reader as _bag, runinfo
    from .importer import check_commands, field_topic
    from ..graph import GraphSpec, build_local, load_graph
    from ..msg import type_name
    from ..bag.recorder import Recorder
    from ..throttle import flush_all

    field_bag = os.path.abspath(os.fspath(field_bag))
    # -- everything that can be checked before anything is written
    if start_s is not None and not (isinstance(start_s, (int, float)) and math.isfinite(start_s)
                                    and start_s >= 0):
        raise ReplayError(f"start_s = {start_s!r}: accepted a number >= 0 s (or none: estimated)")
    finfo, present = _field_bag_info(field_bag)
    wanted = [field_topic(s.topic, spec.prefix) for s in spec.signals]
    if not any(t in present for t in wanted):
        raise ReplayError(f"{field_bag}: no measured field signal in the bag (expected any of "
                          f"{', '.join(wanted)}; it has {', '.join(sorted(present)) or 'none'})")
    if finfo["start_ns"] / 1e9 > MAX_START_S and not start_s:
        raise ReplayError(f"{field_bag}: the field times start at {finfo['start_ns'] / 1e9:.3f} "
                          "s (an epoch or offset clock): import the CSV again (field import "
                          "rebases them: --time-base auto) or give --start")
    commands = [field_topic(t, spec.prefix) for t in spec.command_topics]
    commands = [t for t in commands if t in present]
    gspec = graph if isinstance(graph, GraphSpec) else load_graph(graph)
    if duration_s is not None and not (duration_s > 0 and math.isfinite(duration_s)):
        raise ReplayError(f"duration {duration_s!r}: accepted a finite number > 0 s")
    out_dir = os.path.abspath(os.fspath(out_dir))
    twin_bag = os.path.join(out_dir, "twin_bag")
    if os.path.exists(twin_bag) and os.listdir(twin_bag):
        raise ReplayError(f"{twin_bag} already exists and is not empty; choose a new --out or "
                          "remove it first")
    notes: List[str] = list(import_notes)
    stop = handle_signals if isinstance(handle_signals, SignalStop) else None
    if handle_signals and stop is None:
        with SignalStop() as own:
            return replay(graph, field_bag, out_dir, params_files, sets, spec=spec,
                          duration_s=duration_s, start_s=start_s, plots=plots,
                          log_stream=log_stream, field_lines=field_lines,
                          use_bag_params=use_bag_params, handle_signals=own,
                          import_notes=import_notes, import_rejected=import_rejected)
    if stop is not None:
        stop.phase = "before the twin ran (alignment, building the graph)"
    with OutputGuard(out_dir):
        removed: List[str] = []
        params_files = [os.fspath(p) for p in params_files]
        sets = list(sets)
        bag_params, bag_graph = runinfo.bag_params(field_bag) if use_bag_params else (None, None)
        if commands:
            removed = [n for n in spec.command_source if n in gspec.node_names]
        keep_nodes = [n.name for n in gspec.nodes if n.name not in removed]
        if bag_params is not None and bag_graph not in (None, gspec.name):
            notes.append(f"the field bag was recorded with graph '{bag_graph}', not "
                         f"'{gspec.name}': its stored parameters are not used")
            bag_params = None
        used_bag_params = bag_params is not None and not params_files
        if used_bag_params:
            p = os.path.join(out_dir, "field_bag_params.yaml")
            params_files = [runinfo.write_params_file(
                {k: v for k, v in bag_params.items() if k.lstrip("/") in keep_nodes}, p)]
            notes.append(f"parameters: the field bag's own (the run it recorded), written to {p}; "
                         "--params overrides them")
        # time alignment (issue 9 item 4), with the parameters the run uses: --start is the manual
        # override, else estimated
        from .align import align_for_replay, quality_of
        alignment = align_for_replay(gspec, field_bag, spec, commands, start_s, params_files, sets)
        start_s = alignment["offset_s"]
        if duration_s is None:
            duration_s = finfo["end_ns"] / 1e9 - start_s
            if not (duration_s > 0 and math.isfinite(duration_s)):
                end_s = finfo["end_ns"] / 1e9
                raise ReplayError(f"{field_bag}: --start {start_s:g} s is not before the field "
                                  f"run's last message at {end_s:g} s (accepted 0 <= --start < "
                                  f"{end_s:g})")
            check_run_length(field_bag, duration_s, spec)
        if commands:
            rg = replay_graph(gspec, field_bag, out_dir, spec, params_files, sets, start_s)
            gspec, params_files, sets = rg["spec"], rg["params_files"], rg["sets"]
            notes.insert(len(import_notes), rg["notes"][0])     # "replaced ... by field_player"
            notes.extend(rg["notes"][1:])
            for s in spec.command_replay_sets:
                notes.append(f"--set {s}: the field commands are a recording, not a live "
                             "controller")
            mode = "field_commands"
        else:
            mode = "graph"
            notes.append(spec.field_only_note)
        built = build_local(gspec, params_files=params_files, sets=sets,
                            log_stream=NULL_STREAM if log_stream is None else log_stream,
                            log_level="WARN")
        g = built.graph
        resolved = runinfo.resolved_params(built)
        if bag_params is not None and not used_bag_params:
            diff = runinfo.differences(bag_params, resolved)
            if diff:
                notes.append("the field bag was recorded with other parameters than these "
                             "(bag vs now): " + "; ".join(diff))
        # commands in the field data that the twin cannot apply (from the data, not the nodes)
        rejected: List[dict] = []
        if commands and spec.command_rules is not None:
            rules_by_topic = spec.command_rules(built)
            ftopics = {field_topic(t, spec.prefix): t for t in rules_by_topic}
            # {field topic: [(t_ns, value)]} of the field bag's command topics
            data = {t: list(zip(ts, vs)) for t, (ts, vs) in _bag.read_columns(
                field_bag, [t for t in commands if t in ftopics]).items()}
            col = {ft: spec.columns.get(t, t) for ft, t in ftopics.items()}
            rejected = check_commands(
                {col[ft]: v for ft, v in data.items()},
                {col[ft]: rules_by_topic[t] for ft, t in ftopics.items() if ft in data},
                {col[ft]: field_lines[ft] for ft in data if field_lines and ft in field_lines
                 and len(field_lines[ft]) == len(data[ft])} if field_lines else None)
            for r in rejected:
                r["topic"] = next(ft for ft in ftopics if col[ft] == r["column"])
        try:
            rec = Recorder(twin_bag, custom_data=runinfo.custom_data_for(built))
        except (ValueError, OSError) as exc:
            raise ReplayError(str(exc).splitlines()[0]) from None
        g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
        interrupted = None
        if stop is not None:
            stop.stopper = g.request_stop
        try:
            built.run(duration_s)
        except KeyboardInterrupt:
            import signal as _signal
            if stop is not None and stop.signum is None:
                stop.signum = _signal.SIGINT
            elif stop is None:
                raise
        finally:
            flush_all(g.nodes)
            rec.close()
            if stop is not None:    # a signal from now on: the report is finished first
                stop.stopper = lambda: None
        if stop is not None and stop.signum is not None:
            interrupted = {"signal": signal_name(stop.signum), "t_s": g.now_ns / 1e9,
                           "of_s": float(duration_s), "messages": sum(rec.counts.values())}
            plots = False
        warnings = collect_warnings(g.logs)
        signals, series = compare_series(field_bag, twin_bag, spec.signals, spec.prefix, start_s)
        if alignment.get("quality") is None:
            alignment["quality"] = quality_of(series.get(spec.align_signal or "")
                                              or series.get(spec.signals[0].name))
        checks = field_checks(field_bag, _bag.read_topics(twin_bag, [s.topic for s in spec.signals]),
                              spec, alignment)
        report = {
            "graph": gspec.name,
            "field_bag": field_bag,
            "twin_bag": twin_bag,
            "mode": mode,
            "replaced_nodes": removed,
            "command_topics": commands,
            "duration_s": float(duration_s),
            "start_s": float(start_s),
            "alignment": alignment,
            "notes": notes,
            "warnings": warnings,
            "checks": checks,
            "rejected_commands": list(import_rejected) if not rejected else rejected,
            "error_definition": "e = twin - field at the field sample times (twin interpolated "
                                "linearly); rms = sqrt(mean e^2), max_abs = max |e| at "
                                "t_max_abs_s, mean = bias; SI units",
            "clocks": CLOCKS,
            "signals": signals,
            "plots": {},
        }
        if interrupted is not None:
            report["interrupted"] = interrupted
            report["duration_s"] = interrupted["t_s"]
            notes.append(f"interrupted by {interrupted['signal']} at t = {interrupted['t_s']:.3f} "
                         f"s of {duration_s:g} s: the statistics cover the part that ran")
        try:
            report["twin_summary"] = built.summary_result()
        except Exception as exc:  # noqa: BLE001 - the summary is extra information
            report["twin_summary"] = {"error": str(exc).splitlines()[0]}
        if plots:
            for name, entry in signals.items():
                report["plots"][name] = plot_signal(name, entry, series[name],
                                                    os.path.join(out_dir, f"replay_{name}.png"),
                                                    float(start_s))
        with open(os.path.join(out_dir, "report.json"), "w", encoding="utf-8") as fh:
            json.dump(report, fh, indent=2, default=json_default)
            fh.write("\n")
        if stop is not None and stop.signum is not None:
            if interrupted is None:      # after the run: the bag and the report are complete
                interrupted = {"t_s": g.now_ns / 1e9, "messages": sum(rec.counts.values())}
            raise ReplayInterrupted(stop.signum, interrupted["t_s"], twin_bag,
                                    interrupted["messages"], float(duration_s),
                                    os.path.join(out_dir, "report.json"))
        if stop is not None:
            stop.stopper = None
    return report


def check_run_length(field_bag, duration_s: float, spec: ReplaySpec) -> None:
    """ReplayError when a field run of ``duration_s`` (no ``--duration`` given) is longer than
    ``spec.max_duration_s``: a log in ms read as s, a logger left running."""
    lim = spec.max_duration_s
    if lim is not None and duration_s > lim:
        raise ReplayError(f"{field_bag}: the field run lasts {duration_s:.6g} s after the start, "
                          f"longer than a run of this line can be ({lim:g} s): give --duration S "
                          "to run the twin for its first S s (or check the log's time unit)")


def replay_graph(graph, field_bag, out_dir, spec: ReplaySpec, params_files: Sequence[str] = (),
                 sets: Sequence[str] = (), start_s: float = 0.0) -> dict:
    """The graph a replay runs, for in-process callers that run it themselves (calibration,
    ``twin_runtime.field.calibrate``): the same substitution as :func:`replay` (with command topics
    in the field bag the command source is replaced by ``field_player``, its parameters written to
    ``out_dir/field_player.yaml``; the removed nodes' params sections and ``--set``s dropped; the
    spec's ``command_replay_sets`` first), without recording anything.

    Returns {"spec" (GraphSpec), "params_files", "sets", "mode", "removed", "commands", "notes"}.
    """
    from .importer import field_topic
    from ..graph import GraphSpec, NodeSpec, load_graph
    field_bag = os.path.abspath(os.fspath(field_bag))
    present = _field_bag_info(field_bag)[1]
    gspec = graph if isinstance(graph, GraphSpec) else load_graph(graph)
    commands = [t for t in (field_topic(c, spec.prefix) for c in spec.command_topics)
                if t in present]
    params_files = [os.fspath(p) for p in params_files]
    sets = list(sets)
    notes: List[str] = []
    if not commands:
        return {"spec": gspec, "params_files": params_files, "sets": sets, "mode": "graph",
                "removed": [], "commands": [], "notes": [spec.field_only_note]}
    os.makedirs(out_dir, exist_ok=True)
    removed = [n for n in spec.command_source if n in gspec.node_names]
    from ..bag.runinfo import write_params_file
    player_params = write_params_file(      # the field_player plays the field bag's commands
        {PLAYER_NODE: {"ros__parameters": {"bag": field_bag, "topics": commands,
                                           "strip_prefix": spec.prefix, "start_s": float(start_s)}}},
        os.path.join(os.path.abspath(out_dir), "field_player.yaml"))
    nodes = [n for n in gspec.nodes if n.name not in removed]
    nodes.append(NodeSpec(PLAYER_NODE, PLAYER_EXECUTABLE, [player_params], {}, False))
    kept, set_notes = _sets_without(sets, removed)
    notes.extend(set_notes)
    notes.insert(0, f"replaced {', '.join(removed) or '(no node)'} by {PLAYER_NODE} playing "
                    f"{len(commands)} field command topic(s)")
    return {"spec": replace(gspec, nodes=nodes),
            "params_files": _filtered_params(params_files, set(removed), out_dir),
            "sets": list(spec.command_replay_sets) + kept, "mode": "field_commands",
            "removed": removed, "commands": commands, "notes": notes}
