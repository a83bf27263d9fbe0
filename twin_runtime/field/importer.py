"""Field data import: a data logger's CSV -> a rosbag2 bag with one topic per column under ``/field``.

    import_csv("run.csv", "runs/field1", {"x": "/aeromovel/measured/position",
                                         "ppu_mode": "/aeromovel/ppu/mode"})
    # -> runs/field1/ (metadata.yaml + field1_0.mcap): /field/aeromovel/measured/position (Float64),
    #    /field/aeromovel/ppu/mode (String), stamped by the CSV's t_s column

CSV format
----------
* A header row naming the columns; one of them is the time column (``t_s``, seconds from the start
  of the run, >= 0, finite, strictly increasing from row to row).
* Every other column that ``columns`` maps becomes one topic, ``prefix + topic`` (a topic that
  already starts with the prefix is kept as it is). Columns the mapping does not name are ignored
  (``import_csv`` returns their names so that a caller can warn).
* A cell may be empty (or ``nan``): no message on that topic at that time (loggers that sample
  signals at different rates, commands logged only when they change).
* Column types: numbers -> ``std_msgs/msg/Float64``; a column without a single number (``push``,
  ``pull``...) -> ``std_msgs/msg/String``; ``types={column: "float"|"string"}`` forces the type. A
  numeric column with a cell that is not a finite number is an error naming the file, the line and
  the column.

Every problem is a :class:`FieldError` (a ValueError) with a one-line message that names the file (and
line), e.g. ``run.csv: line 7: t_s = 1.2 is not after the previous row's 1.25 (strictly increasing)``.

The bag is written by :class:`twin_runtime.bag.recorder.Recorder` (sim-time stamps = the CSV times), so it
reads back with ``twin_runtime.bag.reader``, ``rosbags``, ``ros2 bag info`` like any recording.
"""
from __future__ import annotations

import csv
import math
import os
from typing import Dict, Mapping, Optional, Sequence

__all__ = ["FieldError", "read_csv_table", "import_csv", "export_csv", "field_topic", "TIME_COLUMN"]

TIME_COLUMN = "t_s"
FLOAT = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
_MISSING = ("", "nan", "NaN", "NAN")


class FieldError(ValueError):
    """A bad field-data file or mapping (one-line message naming the file)."""


def field_topic(topic: str, prefix: str = "/field") -> str:
    """``prefix + topic`` (``/field/aeromovel/...``); a topic already under the prefix is kept."""
    prefix = prefix.rstrip("/")
    if not topic.startswith("/"):
        topic = "/" + topic
    if not prefix or topic == prefix or topic.startswith(prefix + "/"):
        return topic
    return prefix + topic


def _number(text: str) -> Optional[float]:
    try:
        return float(text)
    except ValueError:
        return None


def read_csv_table(csv_path, time_column: str = TIME_COLUMN):
    """Read a field CSV: ``(header, rows, t_ns, line_numbers)``.

    ``rows`` are lists of stripped cells; ``t_ns`` the time column in integer ns (checked: numbers,
    finite, >= 0, strictly increasing). Raises FieldError (one line) for an unreadable or empty
    file, a missing time column, a row with the wrong number of cells or a bad time.
    """
    path = os.fspath(csv_path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            raw = list(csv.reader(f))
    except OSError as exc:
        raise FieldError(f"{path}: cannot read the CSV: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise FieldError(f"{path}: not a text CSV file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    lines = [(i, [c.strip() for c in r]) for i, r in enumerate(raw, start=1)
             if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not lines:
        raise FieldError(f"{path}: empty CSV (expected a header row with '{time_column}')")
    head_line, header = lines[0]
    if time_column not in header:
        raise FieldError(f"{path}: line {head_line}: no '{time_column}' column in the header "
                         f"(columns: {', '.join(header) or 'none'})")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise FieldError(f"{path}: line {head_line}: column '{dup[0]}' appears twice in the header")
    ti = header.index(time_column)
    rows, t_ns, numbers = [], [], []
    prev = None
    for line_no, r in lines[1:]:
        if len(r) != len(header):
            raise FieldError(f"{path}: line {line_no}: {len(r)} cells, the header has {len(header)}")
        t = _number(r[ti])
        if t is None or not math.isfinite(t):
            raise FieldError(f"{path}: line {line_no}: {time_column} = {r[ti]!r} is not a finite "
                             "number (seconds)")
        if t < 0:
            raise FieldError(f"{path}: line {line_no}: {time_column} = {r[ti]} is negative "
                             "(times are seconds from the start of the run, >= 0)")
        tn = int(round(t * 1e9))
        if prev is not None and tn <= prev[0]:
            raise FieldError(f"{path}: line {line_no}: {time_column} = {r[ti]} is not after the "
                             f"previous row's {prev[1]} (the time column must be strictly "
                             "increasing)")
        prev = (tn, r[ti])
        rows.append(r)
        t_ns.append(tn)
        numbers.append(line_no)
    if not rows:
        raise FieldError(f"{path}: no data rows after the header")
    return header, rows, t_ns, numbers


def import_csv(csv_path, bag_dir, columns: Mapping[str, str], prefix: str = "/field", *,
               time_column: str = TIME_COLUMN, types: Optional[Mapping[str, str]] = None,
               required: Sequence[str] = ()) -> Dict[str, object]:
    """Write the CSV's mapped columns to a new rosbag2 bag ``bag_dir``, one topic per column.

    columns: {CSV column: topic}; each column named here must be in the CSV (else FieldError),
        unless ``required`` is given, in which case only those must be and the other mapped columns
        are taken when present.
    prefix: put in front of every topic (``/field``; ``""`` for none).
    types: {column: "float" | "string"} to force a column's message type (default: detected).
    Returns ``{"bag": path, "topics": {topic: {"column", "type", "count"}}, "ignored": [columns],
    "rows": n, "start_s", "end_s"}``.
    """
    from ..bag.recorder import Recorder
    from ..msg import Float64, String

    path = os.fspath(csv_path)
    header, rows, t_ns, line_nos = read_csv_table(path, time_column)
    types = dict(types or {})
    mapped = {c: t for c, t in columns.items() if c != time_column}
    must = list(required) if required else list(mapped)
    for c in must:
        if c not in header:
            raise FieldError(f"{path}: no column '{c}' (columns: {', '.join(header)})")
    use = [c for c in mapped if c in header]
    if not use:
        raise FieldError(f"{path}: none of the columns {', '.join(mapped) or '(none given)'} is in "
                         f"the CSV (columns: {', '.join(header)})")
    for c, ty in types.items():
        if ty not in ("float", "string"):
            raise FieldError(f"column '{c}': type {ty!r}: accepted 'float' or 'string'")
    plan = []          # (column index, column, topic, is_string)
    for c in use:
        j = header.index(c)
        ty = types.get(c)
        if ty is None:
            cells = [r[j] for r in rows if r[j] not in _MISSING]
            ty = "string" if cells and all(_number(s) is None for s in cells) else "float"
        plan.append((j, c, field_topic(mapped[c], prefix), ty == "string"))
    topics = [p[2] for p in plan]
    dup = sorted({t for t in topics if topics.count(t) > 1})
    if dup:
        raise FieldError(f"{path}: two columns map to the topic {dup[0]}")
    # values first (every error before the bag directory is created)
    series = []
    for j, c, topic, is_str in plan:
        out = []
        for r, tn, line_no in zip(rows, t_ns, line_nos):
            cell = r[j]
            if is_str:
                if cell != "":
                    out.append((tn, String(data=cell)))
                continue
            if cell in _MISSING:
                continue
            v = _number(cell)
            if v is None or not math.isfinite(v):
                raise FieldError(f"{path}: line {line_no}: column '{c}' = {cell!r} is not a "
                                 "finite number")
            out.append((tn, Float64(data=v)))
        series.append(out)
    try:
        rec = Recorder(bag_dir)
    except (ValueError, OSError) as exc:
        raise FieldError(str(exc).splitlines()[0]) from None
    result = {}
    with rec:
        for (j, c, topic, is_str), _ in zip(plan, series):
            rec.add_topic(topic, STRING if is_str else FLOAT)
        # merged in time order (then column order): the bag's log-time order
        merged = sorted(((tn, k, m) for k, s in enumerate(series) for tn, m in s),
                        key=lambda e: (e[0], e[1]))
        for tn, k, m in merged:
            rec.write(plan[k][2], m, tn)
    for (j, c, topic, is_str), s in zip(plan, series):
        result[topic] = {"column": c, "type": STRING if is_str else FLOAT, "count": len(s)}
    ignored = [h for h in header if h != time_column and h not in use]
    return {"bag": os.path.abspath(os.fspath(bag_dir)), "topics": result, "ignored": ignored,
            "rows": len(rows), "start_s": t_ns[0] / 1e9, "end_s": t_ns[-1] / 1e9}


def export_csv(bag_dir, csv_path, columns: Mapping[str, str], *,
               time_column: str = TIME_COLUMN) -> int:
    """The inverse of :func:`import_csv`: ``{column: topic}`` of a bag -> a CSV in the same format
    (one row per distinct message time, ``t_s`` first, empty cells where a topic has no message at
    that time; floats written with ``repr`` so that they read back exactly). Topics missing from the
    bag are left out. Returns the number of rows."""
    from ..bag import reader as _bag
    present = {t["name"] for t in _bag.info(bag_dir)["topics"]}
    cols = [(c, t) for c, t in columns.items() if t in present]
    index = {t: k for k, (c, t) in enumerate(cols)}
    rows: Dict[int, list] = {}
    for topic, t_ns, msg in _bag.read_messages(bag_dir, topics=[t for _, t in cols]):
        data = msg["data"] if isinstance(msg, dict) else msg.data
        row = rows.setdefault(t_ns, [""] * len(cols))
        row[index[topic]] = repr(float(data)) if isinstance(data, (int, float)) else str(data)
    with open(os.fspath(csv_path), "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([time_column] + [c for c, _ in cols])
        for t_ns in sorted(rows):
            w.writerow([repr(t_ns / 1e9)] + rows[t_ns])
    return len(rows)
