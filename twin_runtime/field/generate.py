"""Field data made by the twin itself, in a data logger's CSV format (tests, demos, calibration).

A twin graph is run on the local backend with the caller's hidden parameters (``--set``s: the
"real line" differs from the nominal twin) and its measurement chain (sensor noise, encoder
quantisation, a seed); listeners collect the topics that the logger records; the CSV is written in
the format of ``docs/replay.md`` ("The CSV format"): ``t_s`` then one column per signal.

What a logger does, and what :func:`write_log` reproduces:

* **its own clock** (``clock_offset_s`` = S): the logger started S seconds before the twin's t = 0
  (before the vehicle moved). The first S seconds are rows "at rest" (``rest_row(t)``: the
  caller's values for a system at rest, e.g. atmospheric pressure plus the sensor noise), and every
  twin sample, commands included, is written at ``t + S``.
* **its own rate** (``rate_hz``): measured signals are kept at the samples on the logger's time grid
  (t a multiple of 1/rate); commands are logged when they change (a row at the change's time, the
  measured cells empty), as ``test_replay_aeromovel`` shows a logger may do.
* ``transform``: per-column conversion (e.g. absolute -> gauge pressure).

Everything here is generic; the Aeromovel columns, rest state and noise switches are in
``aeromovel_twin.analysis.fieldgen``.
"""
from __future__ import annotations

import csv
import math
import os
from typing import Callable, Dict, Mapping, Optional, Sequence

import numpy as np

from twin_spec.errors import ParameterError

from ..backends.local import NULL_STREAM

__all__ = ["collect_run", "write_log", "GeneratorError"]


class GeneratorError(ParameterError):
    """A bad generator request (one line, exit status 2)."""


def _data(msg):
    return msg["data"] if isinstance(msg, dict) else msg.data


def collect_run(graph, topics: Sequence[str], *, params_files: Sequence[str] = (),
                sets: Sequence[str] = (), duration_s: Optional[float] = None, log_stream=None,
                log_level: str = "ERROR", with_summary: bool = True):
    """Run ``graph`` (name, path or GraphSpec) on the local backend, no recording; return
    ``(built, {topic: (t_ns int64 array, values list)})`` for the ``topics`` that were published.
    """
    from ..graph import build_local
    built = build_local(graph, params_files=params_files, sets=sets,
                        log_stream=NULL_STREAM if log_stream is None else log_stream,
                        log_level=log_level, with_summary=with_summary)
    cols: Dict[str, tuple] = {t: ([], []) for t in topics}

    def on_message(topic, msg, t_ns):
        ts, vs = cols[topic]
        ts.append(t_ns)
        vs.append(_data(msg))

    built.graph.add_listener(on_message, topics=list(topics))
    built.run(duration_s)
    return built, {t: (np.asarray(ts, dtype=np.int64), vs) for t, (ts, vs) in cols.items() if ts}


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return format(float(v), ".10g")


def _fmt_t(t_ns: int) -> str:
    s = f"{t_ns // 1_000_000_000}.{t_ns % 1_000_000_000:09d}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def write_log(path, series: Mapping[str, tuple], *, measured: Sequence[str],
              commands: Sequence[str] = (), clock_offset_s: float = 0.0,
              rate_hz: Optional[float] = None,
              rest_row: Optional[Callable[[float], Dict[str, float]]] = None,
              transform: Optional[Mapping[str, Callable[[float], float]]] = None,
              comments: Sequence[str] = ()) -> dict:
    """Write a logger CSV from ``series`` = {column: (t_ns array, values)} (twin times).

    ``measured``: columns sampled on the logger grid (``rate_hz``; None = every sample);
    ``commands``: columns logged on change. ``clock_offset_s`` >= 0: the logger's time of the
    twin's t = 0; the rows before it come from ``rest_row(t_s)`` (``{column: value}``, sampled at
    ``rate_hz``). Returns ``{"path", "rows", "columns", "start_s", "end_s", "offset_s"}``.
    """
    if not (isinstance(clock_offset_s, (int, float)) and math.isfinite(clock_offset_s)
            and clock_offset_s >= 0):
        raise GeneratorError(f"clock offset {clock_offset_s!r}: accepted a number >= 0 s")
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise GeneratorError(f"logger rate {rate_hz!r}: accepted a number > 0 Hz")
    off_ns = int(round(clock_offset_s * 1e9))
    period_ns = None if rate_hz is None else int(round(1e9 / rate_hz))
    transform = dict(transform or {})
    columns = [c for c in list(measured) + list(commands) if c in series]
    rows: Dict[int, Dict[str, str]] = {}
    for c in measured:
        if c not in series:
            continue
        t_ns, vals = series[c]
        f = transform.get(c)
        for t, v in zip(t_ns.tolist(), vals):
            if period_ns is not None and t % period_ns:
                continue
            rows.setdefault(t + off_ns, {})[c] = _fmt(f(v) if f else v)
    for c in commands:
        if c not in series:
            continue
        t_ns, vals = series[c]
        last = object()
        for t, v in zip(t_ns.tolist(), vals):
            if v == last:
                continue
            last = v
            rows.setdefault(t + off_ns, {})[c] = _fmt(v)
    if off_ns and rest_row is not None:
        step = period_ns or int(round(1e9 / 10.0))
        for t in range(0, off_ns, step):
            vals = rest_row(t / 1e9)
            rows[t] = {c: _fmt(transform[c](v) if c in transform else v)
                       for c, v in vals.items() if c in columns}
    if not rows:
        raise GeneratorError("the run produced no sample of the logged columns")
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = path + ".part"
    times = sorted(rows)
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        for line in comments:
            fh.write(f"# {line}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["t_s"] + columns)
        for t in times:
            r = rows[t]
            w.writerow([_fmt_t(t)] + [r.get(c, "") for c in columns])
    os.replace(tmp, path)
    return {"path": path, "rows": len(times), "columns": columns, "start_s": times[0] / 1e9,
            "end_s": times[-1] / 1e9, "offset_s": off_ns / 1e9}
