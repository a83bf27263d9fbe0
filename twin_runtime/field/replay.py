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

import json
import math
import os
from dataclasses import dataclass, replace
from typing import List, Optional, Sequence

import numpy as np

from ..params import ParameterError, read_yaml

__all__ = ["Signal", "ReplaySpec", "ReplayError", "replay", "compare_series", "error_stats",
           "plot_signal", "read_topics", "replay_graph", "PLAYER_NODE", "PLAYER_EXECUTABLE"]

PLAYER_NODE = "field_player"
PLAYER_EXECUTABLE = "twin_runtime.field.player:BagPlayerNode"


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
    #: the signal (a ``Signal.name``, e.g. ``v``) whose measured topic aligns the clocks when the
    #: field data hold no commands (``twin_runtime.field.align``); None: no estimate
    align_signal: Optional[str] = None


# ---------------------------------------------------------------------------------------- stats

def error_stats(t_field, y_field, t_twin, y_twin) -> dict:
    """Error e = twin - field at the field times (twin linearly interpolated; no extrapolation).

    Returns {n, rms, max_abs, t_max_abs_s, mean, t_start_s, t_end_s}; n = 0 (others None) when no
    field sample falls inside the twin's time span.
    """
    tf = np.asarray(t_field, float)
    yf = np.asarray(y_field, float)
    tt = np.asarray(t_twin, float)
    yt = np.asarray(y_twin, float)
    ok = np.isfinite(yf)
    if tt.size:
        ok &= (tf >= tt[0]) & (tf <= tt[-1])
    else:
        ok &= False
    tf, yf = tf[ok], yf[ok]
    if tf.size == 0:
        return {"n": 0, "rms": None, "max_abs": None, "t_max_abs_s": None, "mean": None,
                "t_start_s": None, "t_end_s": None}
    e = np.interp(tf, tt, yt) - yf
    k = int(np.argmax(np.abs(e)))
    return {"n": int(e.size), "rms": float(math.sqrt(float(np.mean(e * e)))),
            "max_abs": float(abs(e[k])), "t_max_abs_s": float(tf[k]), "mean": float(np.mean(e)),
            "t_start_s": float(tf[0]), "t_end_s": float(tf[-1])}


def read_topics(bag_path, topics, start_ns: int = 0) -> dict:
    """{topic: (t_s, values)} of Float64 topics in one pass over the bag (``read_series`` reads the
    bag once per topic). Topics without messages are absent. ``start_ns``: subtracted from the
    times (in integer ns, exactly); messages before it are left out."""
    from ..bag import reader as _bag
    cols: dict = {}
    if topics:
        for topic, t_ns, msg in _bag.read_messages(bag_path, topics=sorted(set(topics))):
            if t_ns < start_ns:
                continue
            ts, vs = cols.setdefault(topic, ([], []))
            ts.append(t_ns)
            vs.append(msg["data"] if isinstance(msg, dict) else msg.data)
    return {k: ((np.asarray(ts, dtype=np.int64) - start_ns) / 1e9, np.asarray(vs, dtype=float))
            for k, (ts, vs) in cols.items()}


def compare_series(field_bag, twin_bag, signals: Sequence[Signal], prefix: str = "/field",
                   start_s: float = 0.0):
    """{name: entry} for every signal present in the field bag, and the series read (for plots).

    ``start_s``: the field time of the twin's t = 0 (field times are shifted by it; earlier field
    samples are left out)."""
    from ..bag import reader as _bag
    from .importer import field_topic

    present_field = {t["name"] for t in _bag.info(field_bag)["topics"] if t["count"] > 0}
    present_twin = {t["name"] for t in _bag.info(twin_bag)["topics"] if t["count"] > 0}
    fdata = read_topics(field_bag, [field_topic(s.topic, prefix) for s in signals
                                    if field_topic(s.topic, prefix) in present_field],
                        int(round(start_s * 1e9)))
    tdata = read_topics(twin_bag, [t for s in signals for t in (s.topic, s.true_topic)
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
            entry[kind] = {"twin_topic": topic, **error_stats(tf, yf, tt, yt)}
            ser[kind] = (tt, yt)
        out[s.name] = entry
        series[s.name] = ser
    return out, series


# ---------------------------------------------------------------------------------------- plots

def plot_signal(name: str, entry: dict, ser: dict, path: str) -> str:
    """Overlay PNG: field, twin measured, twin true (top); errors twin - field (bottom)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10.0, 6.4), dpi=100)
    FigureCanvasAgg(fig)
    a1 = fig.add_subplot(2, 1, 1)
    a2 = fig.add_subplot(2, 1, 2, sharex=a1)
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
            ok = (tf >= tt[0]) & (tf <= tt[-1])
            a2.plot(tf[ok], np.interp(tf[ok], tt, yt) - yf[ok], **styles[kind],
                    label=f"twin ({kind}) - field: RMS {st['rms']:.4g} {unit}, "
                          f"max |e| {st['max_abs']:.4g} {unit} at {st['t_max_abs_s']:.2f} s")
    a2.axhline(0.0, color="0.3", lw=0.6)
    a1.set_ylabel(f"{entry['label']} [{unit}]")
    a2.set_ylabel(f"error [{unit}]")
    a2.set_xlabel("time t [s]")
    for ax in (a1, a2):
        ax.grid(True, lw=0.3, alpha=0.6)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8, framealpha=0.85)
    a1.set_title(f"{entry['label']}: field {entry['field_topic']} vs twin", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.93, hspace=0.22)
    fig.savefig(path)
    return path


# ---------------------------------------------------------------------------------------- replay

def _filtered_params(params_files, removed, out_dir) -> List[str]:
    """--params files with the sections of removed nodes dropped (copies in out_dir when needed)."""
    import yaml
    out = []
    for i, f in enumerate(params_files):
        data = read_yaml(f, "params file")
        if isinstance(data, dict) and any(k.lstrip("/") in removed for k in data):
            kept = {k: v for k, v in data.items() if k.lstrip("/") not in removed}
            copy = os.path.join(out_dir, f"params_{i}_{os.path.basename(f)}")
            with open(copy, "w", encoding="utf-8") as fh:
                yaml.safe_dump(kept, fh, sort_keys=False)
            out.append(copy)
        else:
            out.append(os.fspath(f))
    return out


def replay(graph, field_bag, out_dir, params_files: Sequence[str] = (), sets: Sequence[str] = (),
           *, spec: ReplaySpec, duration_s: Optional[float] = None,
           start_s: Optional[float] = None,
           plots: bool = True, log_stream=None) -> dict:
    """Re-run ``graph`` with the field run's inputs and compare it with ``field_bag``; see the
    module docstring. ``start_s`` [s]: the field time that is the twin's t = 0 (the player's
    ``start_s``; field samples before it are not compared; None: estimated,
    ``twin_runtime.field.align``, reported in ``alignment``); ``duration_s``: simulated seconds
    (default: the field run's last message time minus ``start_s``). Returns the report (also
    written to ``out_dir/report.json``)."""
    from ..bag import reader as _bag
    from .importer import field_topic
    from ..graph import GraphSpec, NodeSpec, build_local, load_graph
    from ..msg import type_name
    from ..bag.recorder import Recorder

    field_bag = os.path.abspath(os.fspath(field_bag))
    try:
        finfo = _bag.info(field_bag)
    except (ValueError, OSError) as exc:
        raise ReplayError(f"{field_bag}: cannot read the field bag: {str(exc).splitlines()[0]}"
                          ) from None
    present = {t["name"]: t for t in finfo["topics"] if t["count"] > 0}
    wanted = [field_topic(s.topic, spec.prefix) for s in spec.signals]
    if not any(t in present for t in wanted):
        raise ReplayError(f"{field_bag}: no measured field signal in the bag (expected any of "
                          f"{', '.join(wanted)}; it has {', '.join(sorted(present)) or 'none'})")
    commands = [field_topic(t, spec.prefix) for t in spec.command_topics]
    commands = [t for t in commands if t in present]
    gspec = graph if isinstance(graph, GraphSpec) else load_graph(graph)
    # time alignment (issue 9 item 4): --start is the manual override, else estimated
    from .align import align_for_replay, quality_of
    alignment = align_for_replay(gspec, field_bag, spec, commands, start_s, params_files, sets)
    start_s = alignment["offset_s"]
    os.makedirs(out_dir, exist_ok=True)
    out_dir = os.path.abspath(out_dir)
    twin_bag = os.path.join(out_dir, "twin_bag")
    if os.path.exists(twin_bag) and os.listdir(twin_bag):
        raise ReplayError(f"{twin_bag} already exists and is not empty; choose a new --out or "
                          "remove it first")
    notes: List[str] = []
    removed: List[str] = []
    params_files = [os.fspath(p) for p in params_files]
    sets = list(sets)
    if commands:
        import yaml
        removed = [n for n in spec.command_source if n in gspec.node_names]
        player_params = os.path.join(out_dir, "field_player.yaml")
        with open(player_params, "w", encoding="utf-8") as fh:
            yaml.safe_dump({PLAYER_NODE: {"ros__parameters": {
                "bag": field_bag, "topics": commands, "strip_prefix": spec.prefix,
                "start_s": float(start_s)}}}, fh, sort_keys=False)
        nodes = [n for n in gspec.nodes if n.name not in removed]
        nodes.append(NodeSpec(PLAYER_NODE, PLAYER_EXECUTABLE, [player_params], {}, False))
        gspec = replace(gspec, nodes=nodes)
        params_files = _filtered_params(params_files, set(removed), out_dir)
        kept_sets = []
        for s in sets:
            if s.split(".", 1)[0].lstrip("/") in removed:
                notes.append(f"--set {s} ignored: node '{s.split('.', 1)[0]}' is replaced by the "
                             "field commands")
            else:
                kept_sets.append(s)
        sets = list(spec.command_replay_sets) + kept_sets
        for s in spec.command_replay_sets:
            notes.append(f"--set {s}: the field commands are a recording, not a live controller")
        mode = "field_commands"
        notes.insert(0, f"replaced {', '.join(removed) or '(no node)'} by {PLAYER_NODE} playing "
                        f"{len(commands)} field command topic(s)")
    else:
        mode = "graph"
        notes.append(spec.field_only_note)
    if not (isinstance(start_s, (int, float)) and math.isfinite(start_s) and start_s >= 0):
        raise ReplayError(f"start_s = {start_s!r}: accepted a number >= 0 s")
    if duration_s is None:
        duration_s = finfo["end_ns"] / 1e9 - start_s
    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise ReplayError(f"{field_bag}: the field run has no length (last message at "
                          f"{finfo['end_ns'] / 1e9:g} s, start at {start_s:g} s); give a "
                          "duration")
    built = build_local(gspec, params_files=params_files, sets=sets,
                        log_stream=open(os.devnull, "w") if log_stream is None else log_stream,
                        log_level="WARN")
    g = built.graph
    try:
        rec = Recorder(twin_bag)
    except (ValueError, OSError) as exc:
        raise ReplayError(str(exc).splitlines()[0]) from None
    g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    try:
        built.run(duration_s)
    finally:
        rec.close()
    signals, series = compare_series(field_bag, twin_bag, spec.signals, spec.prefix, start_s)
    if alignment.get("quality") is None:
        alignment["quality"] = quality_of(series.get(spec.align_signal or "")
                                          or series.get(spec.signals[0].name))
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
        "error_definition": "e = twin - field at the field sample times (twin interpolated "
                            "linearly); rms = sqrt(mean e^2), max_abs = max |e| at t_max_abs_s, "
                            "mean = bias; SI units",
        "signals": signals,
        "plots": {},
    }
    try:
        report["twin_summary"] = built.summary_result()
    except Exception as exc:  # noqa: BLE001 - the summary is extra information
        report["twin_summary"] = {"error": str(exc).splitlines()[0]}
    if plots:
        for name, entry in signals.items():
            p = os.path.join(out_dir, f"replay_{name}.png")
            report["plots"][name] = plot_signal(name, entry, series[name], p)
    with open(os.path.join(out_dir, "report.json"), "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2, default=_json_default)
        fh.write("\n")
    return report


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return str(obj)


def replay_graph(graph, field_bag, out_dir, spec: ReplaySpec, params_files: Sequence[str] = (),
                 sets: Sequence[str] = (), start_s: float = 0.0) -> dict:
    """The graph a replay runs, for in-process callers that run it themselves (calibration,
    ``twin_runtime.field.calibrate``): the same substitution as :func:`replay` (with command topics
    in the field bag the command source is replaced by ``field_player``, its parameters written to
    ``out_dir/field_player.yaml``; the removed nodes' params sections and ``--set``s dropped; the
    spec's ``command_replay_sets`` first), without recording anything.

    Returns {"spec" (GraphSpec), "params_files", "sets", "mode", "removed", "commands", "notes"}.
    """
    from ..bag import reader as _bag
    from .importer import field_topic
    from ..graph import GraphSpec, NodeSpec, load_graph
    import yaml
    field_bag = os.path.abspath(os.fspath(field_bag))
    try:
        present = {t["name"] for t in _bag.info(field_bag)["topics"] if t["count"] > 0}
    except (ValueError, OSError) as exc:
        raise ReplayError(f"{field_bag}: cannot read the field bag: {str(exc).splitlines()[0]}"
                          ) from None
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
    player_params = os.path.join(os.path.abspath(out_dir), "field_player.yaml")
    with open(player_params, "w", encoding="utf-8") as fh:
        yaml.safe_dump({PLAYER_NODE: {"ros__parameters": {
            "bag": field_bag, "topics": commands, "strip_prefix": spec.prefix,
            "start_s": float(start_s)}}}, fh, sort_keys=False)
    nodes = [n for n in gspec.nodes if n.name not in removed]
    nodes.append(NodeSpec(PLAYER_NODE, PLAYER_EXECUTABLE, [player_params], {}, False))
    kept = []
    for s in sets:
        if s.split(".", 1)[0].lstrip("/") in removed:
            notes.append(f"--set {s} ignored: node '{s.split('.', 1)[0]}' is replaced by the "
                         "field commands")
        else:
            kept.append(s)
    notes.insert(0, f"replaced {', '.join(removed) or '(no node)'} by {PLAYER_NODE} playing "
                    f"{len(commands)} field command topic(s)")
    return {"spec": replace(gspec, nodes=nodes),
            "params_files": _filtered_params(params_files, set(removed), out_dir),
            "sets": list(spec.command_replay_sets) + kept, "mode": "field_commands",
            "removed": removed, "commands": commands, "notes": notes}
