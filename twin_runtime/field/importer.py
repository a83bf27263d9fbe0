"""Field data import: a data logger's CSV -> a rosbag2 bag with one topic per column under ``/field``.

    import_csv("run.csv", "runs/field1", {"x": "/aeromovel/measured/position",
                                         "ppu_mode": "/aeromovel/ppu/mode"})
    # -> runs/field1/ (metadata.yaml + field1_0.mcap): /field/aeromovel/measured/position (Float64),
    #    /field/aeromovel/ppu/mode (String), stamped by the CSV's t_s column

CSV format
----------
* A header row naming the columns; one of them is the time column (``t_s``, seconds, finite,
  strictly increasing from row to row; an epoch or offset clock is rebased to the first sample,
  ``time_base``; ISO 8601 date-times too, UTC when they name no zone). An optional second header
  row of units (its ``t_s`` cell ``s``). A logger's own names are mapped onto these with
  ``rename`` ({twin's name: the logger's}, ``--columns t_s=timestamp,x=pos_mm``).
* Units per column (``units`` / the ``<csv>.units.yaml`` sidecar / the units row), converted to SI
  (:data:`UNITS`); measured pressures gauge or absolute (declared, forced, or detected from the
  first seconds at rest); commands the twin cannot apply listed per column with the first row
  (``command_rules``: ``rejected``). See :func:`import_csv` and docs/replay.md.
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

import contextlib
import csv
import datetime as _dt
import math
import os
import re
from dataclasses import dataclass
from decimal import ROUND_HALF_EVEN, Decimal, InvalidOperation
from typing import Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from twin_spec.errors import ParameterError

__all__ = ["FieldError", "read_csv_table", "import_csv", "export_csv",
           "field_topic", "TIME_COLUMN", "TIME_BASES", "UNITS", "CommandRule", "check_commands",
           "rejected_line", "gap_notes", "units_sidecar", "read_units_file", "Plausibility",
           "DELIMITERS"]

TIME_COLUMN = "t_s"
FLOAT = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
_MISSING = ("", "nan", "NaN", "NAN")
_D0 = Decimal(0)
_D1 = Decimal(1)
_NS = Decimal(1_000_000_000)


class FieldError(ParameterError):
    """A bad field-data file or mapping (one-line message naming the file; exit status 2)."""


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


# ---------------------------------------------------------------------------------- units
#: quantity -> {unit: (factor to SI, pressure reference or None)}; "" = the SI unit
_PRESSURE_UNITS = {"pa": 1.0, "kpa": 1e3, "hpa": 1e2, "mbar": 1e2, "bar": 1e5, "mpa": 1e6,
                   "psi": 6894.757293168361}
UNITS = {
    "time": {"": 1.0, "s": 1.0, "ms": 1e-3},
    "position": {"": 1.0, "m": 1.0, "mm": 1e-3, "cm": 1e-2, "km": 1e3},
    "speed": {"": 1.0, "m/s": 1.0, "km/h": 1 / 3.6, "kmh": 1 / 3.6, "kph": 1 / 3.6, "mm/s": 1e-3},
    "acceleration": {"": 1.0, "m/s^2": 1.0, "m/s2": 1.0, "g": 9.80665},
    "opening": {"": 1.0, "1": 1.0, "fraction": 1.0, "ratio": 1.0, "percent": 0.01, "%": 0.01},
    "angular_speed": {"": 1.0, "rad/s": 1.0, "rpm": 2 * math.pi / 60.0},
    "pressure": {"": 1.0, **_PRESSURE_UNITS},
    "pressure_abs": {"": 1.0, **_PRESSURE_UNITS},
    "text": {"": 1.0},
}
_UNIT_SPELLING = {"pa": "Pa", "kpa": "kPa", "hpa": "hPa", "mbar": "mbar", "bar": "bar",
                  "mpa": "MPa", "psi": "psi"}
#: auto time base: a first sample at or after this is a Unix epoch stamp (1973-03-03)
EPOCH_MIN_S = 1e8
#: auto time base: a first sample later than this is a clock offset (rebased); earlier starts
#: are kept (the vehicle at rest until then; ``--start`` or the alignment deal with them)
OFFSET_MIN_S = 60.0
#: gauge/absolute detection: the first seconds of each pressure column (the vehicle at rest)
REST_WINDOW_S = 2.0
GAUGE_MAX_PA = 2.0e4          # |median at rest| below: gauge
ABSOLUTE_RANGE_PA = (7.0e4, 1.2e5)   # median at rest inside: absolute (sea level to ~3000 m)
TIME_BASES = ("auto", "relative", "epoch", "offset")


def _parse_unit(kind: str, text, where: str):
    """(factor to SI, reference 'gauge'/'abs'/None, canonical spelling); FieldError if unknown."""
    raw = "" if text is None else str(text).strip()
    u = raw.strip("[]() ").replace(" ", "")
    ref = None
    if kind in ("pressure_abs", "pressure"):
        low = u.lower()
        for suffix, r in (("_gauge", "gauge"), ("_abs", "abs"), ("(g)", "gauge"), ("(a)", "abs")):
            if low.endswith(suffix):
                ref, u = r, u[:-len(suffix)]
                break
        if ref == "abs" and kind == "pressure":
            raise FieldError(f"{where}: unit {raw!r}: this pressure is a command (gauge, "
                             "relative to the ambient): accepted Pa, kPa, bar, MPa, psi, "
                             "optionally with _gauge")
    table = UNITS.get(kind, {"": 1.0})
    key = u.lower() if kind in ("pressure_abs", "pressure") else u
    if key not in table:
        names = [k for k in table if k]
        if kind == "pressure_abs":
            names = [f"{_UNIT_SPELLING[k]}[_abs|_gauge]" for k in _PRESSURE_UNITS]
        elif kind == "pressure":
            names = [_UNIT_SPELLING[k] for k in _PRESSURE_UNITS]
        raise FieldError(f"{where}: unit {raw!r} unknown for a {kind.replace('_', ' ')} column "
                         f"(accepted: {', '.join(names) or 'none (a text column)'})")
    spelled = _UNIT_SPELLING.get(key, key) if kind in ("pressure_abs", "pressure") else key
    return table[key], ref, spelled + ({"gauge": "_gauge", "abs": "_abs"}.get(ref, "")
                                       if spelled else "")


def units_sidecar(csv_path) -> Optional[str]:
    """``run.units.yaml`` next to ``run.csv`` (None when there is none)."""
    root, _ = os.path.splitext(os.fspath(csv_path))
    return next((c for c in (root + ".units.yaml", root + ".units.yml") if os.path.isfile(c)), None)


def read_units_file(path) -> Dict[str, str]:
    """``{column: unit}`` from a small YAML map (``p1al: kPa_gauge``); FieldError (one line)."""
    import yaml
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f)
    except OSError as exc:
        raise FieldError(f"{path}: cannot read the units file: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f": line {mark.line + 1}" if mark is not None else ""
        raise FieldError(f"{path}{where}: not a YAML map of column: unit "
                         f"({str(exc).splitlines()[0]})") from None
    if doc is None:
        return {}
    if not isinstance(doc, dict) or not all(isinstance(k, str) for k in doc):
        raise FieldError(f"{path}: expected a YAML map of column: unit (e.g. 'p1al: kPa_gauge')")
    out = {}
    for k, v in doc.items():
        if isinstance(v, (dict, list)):
            raise FieldError(f"{path}: column '{k}': unit {v!r} is not a text")
        out[k] = "" if v is None else str(v)
    return out


# ---------------------------------------------------------------------------------- reading

#: delimiters a logger may use (sniffed from the header row)
DELIMITERS = (",", ";", "\t")
_DELIM_NAME = {",": "','", ";": "';'", "\t": "tab"}
_DECIMAL_COMMA = __import__("re").compile(r"^[+-]?\d+,\d*(?:[eE][+-]?\d+)?$")


def _sniff(text: str) -> str:
    """The delimiter of the header row (the first line that is not blank or a comment): the one of
    ``,`` ``;`` tab that splits it into the most cells (a one-column file: ``,``)."""
    for line in text.splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            counts = {d: line.count(d) for d in DELIMITERS}
            best = max(DELIMITERS, key=lambda d: (counts[d], d == ","))
            return best if counts[best] else ","
    return ","


#: header names a logger may give its time column (the missing-time-column error suggests it)
_TIME_NAMES = ("timestamp", "time", "t", "datetime", "date_time", "time_s", "t[s]", "zeit",
               "tempo", "temps")


def _renamed(path, head_line, header, rename):
    """The header with ``rename`` ({twin's name: the logger's name}, ``--columns NEW=OLD``)
    applied; FieldError (one line) for a logger name that is not in the header."""
    if not rename:
        return header
    inverse = {}
    for new, old in rename.items():
        if old not in header:
            raise FieldError(f"{path}: line {head_line}: --columns {new}={old}: no column "
                             f"'{old}' in the header (columns: {', '.join(header) or 'none'})")
        if old in inverse:
            raise FieldError(f"{path}: --columns: column '{old}' mapped twice ({inverse[old]}, "
                             f"{new})")
        inverse[old] = new
    return [inverse.get(h, h) for h in header]


def _read_lines(path: str, time_column: str, notes: Optional[List[str]] = None,
                rename: Optional[Mapping[str, str]] = None):
    """(header line number, header cells, [(line number, cells)]) of a CSV whose delimiter is
    sniffed (``,`` ``;`` tab: :func:`_sniff`); a ``;`` or tab file whose numbers use a decimal
    comma (``0,05``) is read with a decimal point. ``notes`` gets one line for a delimiter other
    than ``,`` (and for the decimal comma). ``rename`` {twin's name: the logger's name}
    (``--columns``) renames header cells."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            text = f.read()
        delim = _sniff(text)
        raw = list(csv.reader(text.splitlines(), delimiter=delim))
    except OSError as exc:
        raise FieldError(f"{path}: cannot read the CSV: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error) as exc:
        raise FieldError(f"{path}: not a text CSV file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    lines = [(i, [c.strip() for c in r]) for i, r in enumerate(raw, start=1)
             if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not lines:
        raise FieldError(f"{path}: empty CSV (expected a header row with '{time_column}')")
    comma = False
    if delim != ",":
        comma = any(_DECIMAL_COMMA.match(c) for _, r in lines[1:50] for c in r)
        if comma:
            lines = [(i, [c.replace(",", ".") if _DECIMAL_COMMA.match(c) else c for c in r])
                     for i, r in lines]
        if notes is not None:
            notes.append(f"delimiter {_DELIM_NAME[delim]} (sniffed from the header row)"
                         + ("; decimal comma read as a decimal point" if comma else ""))
    head_line, header = lines[0]
    header = _renamed(path, head_line, header, rename)
    if time_column not in header:
        guess = next((h for h in header if h.lower() in _TIME_NAMES), "NAME")
        raise FieldError(f"{path}: line {head_line}: no '{time_column}' column in the header "
                         f"(columns: {', '.join(header) or 'none'}; delimiter "
                         f"{_DELIM_NAME[delim]}): name the logger's columns with --columns "
                         f"{time_column}={guess}[,x=...] (the twin's name = the logger's)")
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise FieldError(f"{path}: line {head_line}: column '{dup[0]}' appears twice in the header")
    return head_line, header, lines[1:]


def _is_time_unit(cell: str) -> bool:
    return cell.strip("[]() ").replace(" ", "") in ("s", "ms", "sec")


def _split_units_row(path, header, body, time_column):
    """The optional second header row of units (its time cell is a time unit: ``s``, ``[s]``,
    ``ms``): ``({column: unit}, line number or None, the data lines)``."""
    ti = header.index(time_column)
    if body and len(body[0][1]) == len(header) and _is_time_unit(body[0][1][ti]):
        line_no, cells = body[0]
        units = {h: c for h, c in zip(header, cells)}
        units[time_column] = units[time_column].strip("[]() ").replace("sec", "s")
        return units, line_no, body[1:]
    return {}, None, body


def _decide_time_base(path, time_column, first_text, first, line_no, time_base):
    """(kind, shift as Decimal seconds, note or None)."""
    if time_base not in TIME_BASES:
        raise FieldError(f"time base {time_base!r}: accepted {', '.join(TIME_BASES)}")
    kind = time_base
    if time_base == "auto":
        kind = "epoch" if first >= EPOCH_MIN_S else "offset" if first > OFFSET_MIN_S else "relative"
    if kind == "epoch" and first < EPOCH_MIN_S:
        raise FieldError(f"{path}: line {line_no}: {time_column} = {first_text} is not a Unix "
                         f"epoch time (>= {EPOCH_MIN_S:g} s, after 1973-03-03): give "
                         "--time-base offset or relative")
    if kind == "relative":
        return kind, _D0, None
    if kind == "epoch":
        when = _dt.datetime.fromtimestamp(float(first), tz=_dt.timezone.utc)
        note = (f"{time_column}: epoch time base (first sample {first_text} s = "
                f"{when:%Y-%m-%dT%H:%M:%SZ}): rebased to the first sample (t = 0)")
    else:
        note = (f"{time_column}: offset time base (first sample at {first_text} s): rebased to "
                "the first sample (t = 0)")
    return kind, first, note


def read_csv_table(csv_path, time_column: str = TIME_COLUMN, *, time_base: str = "relative",
                   time_unit: str = "s", rename: Optional[Mapping[str, str]] = None):
    """Read a field CSV: ``(header, rows, t_ns, line_numbers)``.

    ``rows`` are lists of stripped cells; ``t_ns`` the time column in integer ns (checked: numbers,
    finite, strictly increasing; >= 0 for the ``relative`` time base). ``time_base``: ``relative``
    (times as they are), ``auto``, ``epoch``, ``offset`` (rebased to the first sample, see
    :func:`import_csv`). An optional units row right after the header (its time cell ``s``,
    ``[s]`` or ``ms``) is skipped (``import_csv`` reads its units). Raises FieldError (one line)
    for an unreadable or empty file, a missing time column, a row with the wrong number of cells
    or a bad time.
    """
    info = _read_table(os.fspath(csv_path), time_column, time_base, time_unit, rename)
    return info["header"], info["rows"], info["t_ns"], info["lines"]


_ISO = re.compile(
    r"^(\d{4}-\d{2}-\d{2}[T ]\d{2}:\d{2}(?::\d{2})?)(\.\d+)?(Z|[+-]\d{2}(?::?\d{2})?)?$")


def _iso_seconds(text: str) -> Optional[Decimal]:
    """Seconds since 1970-01-01T00:00Z of an ISO 8601 date-time (``2026-06-10 08:13:20.000``,
    ``T`` or a space, optional fraction of any length (kept exactly), optional ``Z`` or
    ``+hh:mm``; no zone: UTC), or None when ``text`` is not one."""
    m = _ISO.match(text)
    if m is None:
        return None
    zone = (m.group(3) or "Z").replace(":", "")
    zone = "+00:00" if zone == "Z" else zone[:3] + ":" + (zone[3:] or "00")
    try:
        when = _dt.datetime.fromisoformat(m.group(1).replace(" ", "T") + zone)
    except ValueError:
        return None
    delta = when - _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)
    whole = Decimal(delta.days * 86400 + delta.seconds) + Decimal(delta.microseconds) / 10 ** 6
    return whole + (Decimal("0" + m.group(2)) if m.group(2) else _D0)


def _read_table(path, time_column, time_base, time_unit="s", rename=None):
    read_notes: List[str] = []
    head_line, header, body = _read_lines(path, time_column, read_notes, rename)
    row_units, units_line, body = _split_units_row(path, header, body, time_column)
    ti = header.index(time_column)
    tu = row_units.get(time_column) or time_unit
    if row_units.get(time_column) and time_unit not in ("s", row_units[time_column]):
        raise FieldError(f"{path}: line {units_line}: column '{time_column}': unit "
                         f"{row_units[time_column]!r} but the units file says {time_unit!r}: "
                         "give one")
    scale = {"s": _D1, "ms": Decimal("0.001")}.get(tu)
    if scale is None:
        raise FieldError(f"{path}: column '{time_column}': unit {tu!r} unknown for the time "
                         "column (accepted: s, ms)")
    rows, times, numbers, texts = [], [], [], []
    iso = None          # the first row decides: ISO 8601 date-times or numbers
    for line_no, r in body:
        if len(r) != len(header):
            raise FieldError(f"{path}: line {line_no}: {len(r)} cells, the header has {len(header)}")
        t = None
        if iso is None:
            iso = _iso_seconds(r[ti]) is not None
        if iso:
            t = _iso_seconds(r[ti])
            if t is None:
                raise FieldError(f"{path}: line {line_no}: {time_column} = {r[ti]!r} is not an "
                                 "ISO 8601 date-time like the first row's (YYYY-MM-DD hh:mm:ss"
                                 "[.fff][Z|+hh:mm])")
        else:
            try:
                t = Decimal(r[ti]) * scale
            except (InvalidOperation, ValueError):
                t = None
        if t is None or not t.is_finite():
            raise FieldError(f"{path}: line {line_no}: {time_column} = {r[ti]!r} is not a finite "
                             "number (seconds) or an ISO 8601 date-time")
        rows.append(r)
        times.append(t)
        numbers.append(line_no)
        texts.append(r[ti])
    if not rows:
        raise FieldError(f"{path}: no data rows after the header")
    if iso:
        if time_base == "relative":
            raise FieldError(f"{path}: line {numbers[0]}: {time_column} = {texts[0]!r}: ISO "
                             "8601 date-times are clock times, rebased to the first sample: "
                             "--time-base auto (or epoch, offset), not relative")
        kind, shift = "iso8601", times[0]
        zoned = bool(_ISO.match(texts[0]).group(3))
        note = (f"{time_column}: ISO 8601 date-times (first sample {texts[0]}"
                + ("" if zoned else ", no time zone: UTC assumed")
                + "): rebased to the first sample (t = 0)")
        tu = "s"
    else:
        kind, shift, note = _decide_time_base(path, time_column, texts[0], times[0], numbers[0],
                                              time_base)
    t_ns, prev = [], None
    for t, text, line_no in zip(times, texts, numbers):
        if kind == "relative" and t < 0:
            raise FieldError(f"{path}: line {line_no}: {time_column} = {text} is negative "
                             "(times are seconds from the start of the run, >= 0; a clock "
                             "offset: --time-base offset)")
        tn = int(((t - shift) * _NS).to_integral_value(rounding=ROUND_HALF_EVEN))
        if tn >= 2 ** 64:       # a bag time is uint64 ns (584 years)
            raise FieldError(f"{path}: line {line_no}: {time_column} = {text} is {tn / 1e9:.6g} s "
                             f"from the start: beyond a bag's uint64 ns time (584 years; an epoch "
                             "clock: --time-base auto or epoch)")
        if prev is not None and tn <= prev[0]:
            raise FieldError(f"{path}: line {line_no}: {time_column} = {text} is not after the "
                             f"previous row's {prev[1]} (the time column must be strictly "
                             "increasing)")
        prev = (tn, text)
        t_ns.append(tn)
    return {"header": header, "rows": rows, "t_ns": t_ns, "lines": numbers,
            "row_units": row_units, "units_line": units_line, "head_line": head_line,
            "time_base": {"kind": kind, "shift_s": float(shift), "first_s": texts[0],
                          "unit": tu}, "time_note": note, "read_notes": read_notes}


# ---------------------------------------------------------------------------------- checks

@dataclass(frozen=True)
class CommandRule:
    """What the twin accepts on one command column: a closed range ``[lo, hi]`` (SI, after the unit
    conversion) or a set of ``choices`` (text; matched case-insensitively at import: a logger
    writing ``PULL`` means ``pull``); ``action`` says what the twin does with a value it cannot
    apply (for the report: 'clamped', 'kept the previous command')."""

    lo: Optional[float] = None
    hi: Optional[float] = None
    unit: str = ""
    choices: Tuple[str, ...] = ()
    rejected_choices: Tuple[str, ...] = ()
    action: str = ""

    def accepted(self) -> str:
        if self.choices:
            return ", ".join(c for c in self.choices if c not in self.rejected_choices)
        u = f" {self.unit}" if self.unit else ""
        return f"[{self.lo:g}, {self.hi:g}]{u}"

    def problem(self, value) -> Optional[str]:
        """None when the twin can apply ``value``, else what is wrong (short)."""
        if self.choices:
            v = str(value)
            if v not in self.choices or v in self.rejected_choices:
                return "unknown" if v not in self.choices else "not supported"
            return None
        try:
            f = float(value)
        except (TypeError, ValueError):
            return "not a number"
        if not math.isfinite(f):
            return "not finite"
        if (self.lo is not None and f < self.lo) or (self.hi is not None and f > self.hi):
            return "out of range"
        return None


def check_commands(series: Mapping[str, Sequence], rules: Mapping[str, CommandRule],
                   lines: Optional[Mapping[str, Sequence[int]]] = None) -> List[dict]:
    """The commands a twin cannot apply, per column: ``series`` {column: [(t_ns, value)]} (in time
    order), ``rules`` {column: CommandRule}, ``lines`` {column: [CSV line of each value]} (None:
    a bag, no lines). One dict per offending column: ``column``, ``count`` (values it cannot
    apply), ``of`` (values in the column), ``first_row`` (CSV line, or None), ``first_t_s``,
    ``value`` (the first offending value), ``problem``, ``accepted``, ``action`` and ``hint``."""
    out = []
    for col, rule in rules.items():
        s = series.get(col)
        if not s:
            continue
        bad = [(k, tv) for k, tv in enumerate(s) if rule.problem(tv[1]) is not None]
        if not bad:
            continue
        k, (t_ns, v) = bad[0]
        ln = lines.get(col) if lines else None
        hint = ""
        if not rule.choices:
            with contextlib.suppress(TypeError, ValueError):
                if rule.hi == 1.0 and 1.0 < float(v) <= 100.0:
                    hint = f"percent? declare '{col}: percent' in the units file"
        out.append({"column": col, "count": len(bad), "of": len(s),
                    "first_row": (ln[k] if ln is not None else None), "first_t_s": t_ns / 1e9,
                    "value": v, "problem": rule.problem(v), "accepted": rule.accepted(),
                    "action": rule.action, "hint": hint})
    return out


def rejected_line(r: dict, where: str = "") -> str:
    """One line for one entry of :func:`check_commands`."""
    at = (f"line {r['first_row']}" if r.get("first_row") is not None
          else f"t = {r['first_t_s']:g} s")
    text = (f"{where}{'' if not where else ': '}column '{r['column']}': {r['count']} of {r['of']} "
            f"values the twin cannot apply, the first at {at}: {r['value']!r} "
            f"({r['problem']}; accepted {r['accepted']})")
    if r.get("action"):
        text += f"; the twin {r['action']}"
    if r.get("hint"):
        text += f"; {r['hint']}"
    return text


# ---------------------------------------------------------------------------------- plausibility

def _fmt_big(v: float) -> str:
    """243500 -> '243 500' (a thin-space thousands separator, as in the messages)."""
    return f"{v:,.0f}".replace(",", " ") if abs(v) >= 1e4 else f"{v:.4g}"


#: a measured pressure written without a unit that reads as the atmosphere in another unit:
#: (unit, factor to Pa); bar only when the column varies by less than 1 (a gauge log at rest
#: has a median of a few Pa, so 0.7 .. 1.2 alone does not say bar)
_PRESSURE_GUESSES = (("kPa", 1e3), ("hPa", 1e2), ("bar", 1e5))


def _pressure_unit_guess(series, med: float):
    """(unit, factor) when ``med`` (Pa, the median at rest) is the atmosphere in kPa/hPa/bar."""
    vals = [v for _, v in series]
    span = (max(vals) - min(vals)) if vals else 0.0
    return next(((unit, factor) for unit, factor in _PRESSURE_GUESSES
                 if ABSOLUTE_RANGE_PA[0] <= med * factor <= ABSOLUTE_RANGE_PA[1]
                 and not (unit == "bar" and span >= 1.0)), None)


@dataclass(frozen=True)
class Plausibility:
    """What a field run of a twin can be, checked at import (:func:`import_csv`).

    max_duration_s: the longest run [s] (the time column's span); min_rate_hz, max_rate_hz: the
    logger's sample rate (the median step of the time column) [1/s]. A span or a step that is
    out of range but fits once read in milliseconds says "milliseconds? declare `t_s: ms`".
    check: ``check({column: (t_s array, SI values array)}, where)`` -> [one-line problems] (the
    twin's physics: travel against the line, speeds against dx/dt, pressures against the
    blower...); ``where(column, k)`` is ``"line 602 (t_s = 60100)"``, the CSV row of the k-th
    value of the column (its own time text), for a problem at one sample."""

    max_duration_s: float
    min_rate_hz: float = 1.0
    max_rate_hz: float = 1e4
    check: Optional[Callable[[Dict[str, Tuple[np.ndarray, np.ndarray]]], List[str]]] = None

    def time_problems(self, t_ns: Sequence[int], column: str = TIME_COLUMN,
                      unit: str = "s") -> List[str]:
        if len(t_ns) < 2:
            return [f"column '{column}': one sample: a field run needs at least two"]
        t = np.asarray(t_ns, dtype=np.float64) / 1e9
        span = float(t[-1] - t[0])
        step = float(np.median(np.diff(t)))
        rate = 1.0 / step
        ok_span = span <= self.max_duration_s
        ok_rate = self.min_rate_hz <= rate <= self.max_rate_hz
        if ok_span and ok_rate:
            return []
        looks = (f"{column} spans {_fmt_big(span)} s"
                 + (f" ({span / 3600:.3g} h)" if span >= 3600 else "")
                 + f" at {rate:.3g} samples/s")
        if unit == "s" and span / 1e3 <= self.max_duration_s and \
                self.min_rate_hz <= rate * 1e3 <= self.max_rate_hz:
            return [f"{looks}: milliseconds? declare `{column}: ms` (in the units file, or ms "
                    "in a units row)"]
        if not ok_span:
            return [f"{looks}: longer than a field run of this line can be (at most "
                    f"{self.max_duration_s:g} s): split the log, or check the time unit"]
        return [f"{looks}: the logger's rate must be {self.min_rate_hz:g} .. "
                f"{self.max_rate_hz:g} samples/s (check the time unit)"]


#: a gap in a measured column longer than this many median sample periods is a note at import
GAP_PERIODS = 5.0
#: at most this many gap notes (then one line with the count of the others)
GAP_NOTES_MAX = 3


def gap_notes(columns: Mapping[str, Tuple[Sequence[int], Sequence[int]]],
              t_ns: Sequence[int] = (), time_column: str = TIME_COLUMN,
              time_text: Optional[Mapping[int, str]] = None) -> List[str]:
    """One note line per gap in time longer than :data:`GAP_PERIODS` x the median sample period
    of the file (``t_ns``, the time column): a logger dropout, blank cells or missing rows.
    ``columns`` {column: (t_ns of its values, CSV line of each)} (measured columns; commands
    logged on change have gaps by design); the same gap in several columns is one line naming
    them. At most :data:`GAP_NOTES_MAX` lines, then one with the count of the others."""
    if len(t_ns) < 3:
        return []
    period = float(np.median(np.diff(np.asarray(t_ns, dtype=np.float64)))) / 1e9
    limit = GAP_PERIODS * period
    text = time_text or {}
    gaps: Dict[Tuple[int, int], List] = {}
    for c, (times, lines) in columns.items():
        if len(times) < 2:
            continue
        d = np.diff(np.asarray(times, dtype=np.float64)) / 1e9
        for k in np.flatnonzero(d > limit):
            key = (lines[k], lines[k + 1])
            gaps.setdefault(key, [float(d[k]), []])[1].append(c)
    out = []
    for (l0, l1), (dt, cols) in sorted(gaps.items())[:GAP_NOTES_MAX]:
        out.append(f"gap of {dt:.6g} s ({dt / period:.3g} x the median sample period "
                   f"{period:.6g} s) in {', '.join(cols)}: no value after line {l0} "
                   f"({time_column} = {text.get(l0, '?')}) until line {l1} ({time_column} = "
                   f"{text.get(l1, '?')}): not compared there")
    if len(gaps) > GAP_NOTES_MAX:
        out.append(f"and {len(gaps) - GAP_NOTES_MAX} more gap(s) longer than {GAP_PERIODS:g} x "
                   "the median sample period")
    return out


# ---------------------------------------------------------------------------------- import

def import_csv(csv_path, bag_dir, columns: Mapping[str, str], prefix: str = "/field", *,
               time_column: str = TIME_COLUMN, types: Optional[Mapping[str, str]] = None,
               required: Sequence[str] = (), quantities: Optional[Mapping[str, str]] = None,
               units=None, time_base: str = "auto", pressure: Optional[str] = None,
               atmospheric_pa: float = 101325.0,
               command_rules: Optional[Mapping[str, CommandRule]] = None,
               custom_data: Optional[Mapping[str, str]] = None,
               plausibility: Optional["Plausibility"] = None,
               force: bool = False,
               rename: Optional[Mapping[str, str]] = None) -> Dict[str, object]:
    """Write the CSV's mapped columns to a new rosbag2 bag ``bag_dir``, one topic per column.

    columns: {CSV column: topic}; each column named here must be in the CSV (else FieldError),
        unless ``required`` is given, in which case only those must be and the other mapped columns
        are taken when present.
    prefix: put in front of every topic (``/field``; ``""`` for none).
    types: {column: "float" | "string"} to force a column's message type (default: detected).
    quantities: {column: kind} (``position``, ``speed``, ``acceleration``, ``opening``,
        ``angular_speed``, ``pressure`` (a gauge command), ``pressure_abs`` (a measured pressure,
        absolute or gauge), ``text``): which units a column may declare (:data:`UNITS`); columns
        without a kind take no unit (SI as they are).
    units: {column: unit} or the path of a YAML file (``p1al: kPa_gauge``); default: the CSV's
        ``<name>.units.yaml`` sidecar if there is one. The CSV's own units row (a second header row
        whose time cell is ``s``) is read too; a column given two different units is an error.
    time_base: ``auto`` (default), ``relative``, ``epoch``, ``offset``. ``auto``: a first sample
        at or after :data:`EPOCH_MIN_S` (1e8 s) is an epoch stamp, one after :data:`OFFSET_MIN_S`
        (60 s) a clock offset; both are rebased to the first sample (t = 0) and said in ``notes``;
        otherwise the times are kept (``relative``: never rebased; negative times are errors).
    pressure: None (detect), ``"gauge"`` or ``"absolute"``: the reference of the ``pressure_abs``
        columns whose unit does not say (``kPa`` vs ``kPa_gauge``). Detected from the median of
        the first :data:`REST_WINDOW_S` s of the column (the vehicle at rest): within
        :data:`GAUGE_MAX_PA` of 0 -> gauge, inside :data:`ABSOLUTE_RANGE_PA` -> absolute, else an
        error naming the column and the row. Gauge values get ``atmospheric_pa`` added (the twin
        compares absolute pressures).
    command_rules: {column: CommandRule}: values the twin cannot apply are listed in ``rejected``
        (one entry per column, the first offending row); text values matching a choice but for the
        case are lower-cased (said in ``notes``).
    custom_data: extra rosbag2 ``custom_data`` for the bag (the import's own decisions are stored
        under ``pneumatic_twins.import``, a JSON text).
    plausibility: what a run of this twin can be (:class:`Plausibility`: duration, sample rate,
        and the twin's own check of the SI values); a numeric column without a finite value and
        a measured pressure that reads as kPa/hPa/bar without a unit are checked always. The
        first problem is a FieldError (one line: the column, what it looks like, the fix, "(and
        N more)"), unless ``force``: then every problem is in the result's ``warnings`` and the
        data are imported as they are.
    rename: {twin's name: the logger's name} (``--columns t_s=timestamp,x=pos_mm``): the
        logger's header cells renamed before anything else (``columns``, ``units``, the messages
        use the twin's names; a units entry may name a column either way).
    Returns ``{"bag": path, "topics": {topic: {"column", "type", "count"}}, "ignored": [columns],
    "rows": n, "start_s", "end_s", "notes": [one-line strings], "rejected": [check_commands
    entries], "time_base": {...}, "units": {column: unit}, "lines": {topic: [CSV line of each
    message]}}``. Every error is raised before the bag directory is created.
    """
    import json

    from ..bag.recorder import Recorder
    from ..msg import Float64, String

    path = os.fspath(csv_path)
    if pressure not in (None, "gauge", "absolute"):
        raise FieldError(f"pressure reference {pressure!r}: accepted 'gauge' or 'absolute'")
    if units is None:
        units = units_sidecar(path)
    units_src = None
    if isinstance(units, (str, os.PathLike)):
        units_src = os.fspath(units)
        units = read_units_file(units_src)
    units = dict(units or {})
    if rename:
        back = {old: new for new, old in rename.items()}
        units = {back.get(c, c): u for c, u in units.items()}
    t_unit = str(units.pop(time_column, "") or "").strip().strip("[]() ") or "s"
    if t_unit not in ("s", "ms"):
        raise FieldError(f"{units_src or 'units'}: column '{time_column}': unit {t_unit!r} "
                         "unknown for the time column (accepted: s, ms)")
    table = _read_table(path, time_column, time_base, t_unit, rename)
    header, rows, t_ns, line_nos = table["header"], table["rows"], table["t_ns"], table["lines"]
    notes: List[str] = list(table["read_notes"])
    if table["time_note"]:
        notes.append(table["time_note"])
    if table["time_base"]["unit"] == "ms":
        notes.append(f"{time_column}: milliseconds, converted to s")
    problems: List[str] = []
    if plausibility is not None:
        problems += plausibility.time_problems(t_ns, time_column, table["time_base"]["unit"])
    types = dict(types or {})
    quantities = dict(quantities or {})
    rules = dict(command_rules or {})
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
    # units: the CSV's units row, the sidecar or --units file; one unit per column
    declared: Dict[str, Tuple[str, str]] = {}     # column -> (unit, where)
    for c, u in table["row_units"].items():
        if c != time_column and u:
            declared[c] = (u, f"{path}: line {table['units_line']}: column '{c}'")
    for c, u in units.items():
        where = f"{units_src or 'units'}: column '{c}'"
        if c not in header:
            raise FieldError(f"{where}: no such column in {path} (columns: {', '.join(header)})")
        if c in declared and str(u).strip() and declared[c][0] != str(u).strip():
            raise FieldError(f"{where}: unit {u!r} but the CSV's units row says "
                             f"{declared[c][0]!r} (line {table['units_line']}): give one")
        if str(u).strip():
            declared[c] = (str(u).strip(), where)
    conv: Dict[str, Tuple[float, Optional[str], str]] = {}
    for c, (u, where) in declared.items():
        if c not in use:
            continue
        kind = quantities.get(c)
        if kind is None:
            if u not in ("", "SI", "si"):
                raise FieldError(f"{where}: unit {u!r}: this column takes no unit (SI as it is)")
            continue
        conv[c] = _parse_unit(kind, u, where)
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
    series, lines_of = [], []
    for j, c, topic, is_str in plan:
        out, lns = [], []
        factor = conv.get(c, (1.0, None, ""))[0]
        for r, tn, line_no in zip(rows, t_ns, line_nos):
            cell = r[j]
            if is_str:
                if cell != "":
                    out.append((tn, cell))
                    lns.append(line_no)
                continue
            if cell in _MISSING:
                continue
            v = _number(cell)
            if v is None or not math.isfinite(v):
                raise FieldError(f"{path}: line {line_no}: column '{c}' = {cell!r} is not a "
                                 "finite number")
            out.append((tn, v * factor if factor != 1.0 else v))
            lns.append(line_no)
        series.append(out)
        lines_of.append(lns)
    by_col = {p[1]: k for k, p in enumerate(plan)}
    # gauge or absolute pressure columns
    refs: Dict[str, str] = {}
    gauge_cols, detected = [], []
    for c, k in by_col.items():
        if quantities.get(c) != "pressure_abs" or plan[k][3]:
            continue
        ref = conv.get(c, (1.0, None, ""))[1]
        s = series[k]
        med, first_line = None, None
        if s:
            t_end = s[0][0] + int(REST_WINDOW_S * 1e9)
            window = [v for tn, v in s if tn <= t_end]
            med = float(np.median(window))
            first_line = lines_of[k][0]
        if ref is not None and pressure is not None and ref != {"gauge": "gauge",
                                                                 "absolute": "abs"}[pressure]:
            raise FieldError(f"column '{c}': the units say {conv[c][2]} but --{pressure} was "
                             "given: give one")
        if ref is None and pressure is not None:
            ref = "gauge" if pressure == "gauge" else "abs"
        scaled = _pressure_unit_guess(s, med) if c not in conv and med is not None else None
        if scaled is not None:
            unit, factor = scaled
            problems.append(
                f"column '{c}': {med:.6g} at rest (the median of its first {REST_WINDOW_S:g} s) "
                f"is {med * factor:.6g} Pa, the atmosphere, when read as {unit}: {unit}? "
                f"declare `{c}: {unit}` in the units file")
        if ref is None and med is not None:
            if abs(med) <= GAUGE_MAX_PA:
                ref = "gauge"
            elif ABSOLUTE_RANGE_PA[0] <= med <= ABSOLUTE_RANGE_PA[1]:
                ref = "abs"
            else:
                raise FieldError(
                    f"{path}: line {first_line}: column '{c}': {med:.6g} Pa at rest (the median "
                    f"of its first {REST_WINDOW_S:g} s) is neither near 0 (gauge) nor near "
                    "1e5 Pa (absolute): declare it ('" + c + ": Pa_gauge' or '" + c
                    + ": Pa_abs' in the units file) or give --gauge / --absolute")
            detected.append((c, ref, med))
        if ref is None:
            ref = "abs"
        refs[c] = "gauge" if ref == "gauge" else "absolute"
        if ref == "gauge":
            gauge_cols.append(c)
            series[k] = [(tn, v + atmospheric_pa) for tn, v in s]
    if detected and gauge_cols:     # absolute is the documented default: said only when gauge
        notes.append("pressure reference detected from the first " f"{REST_WINDOW_S:g} s at rest: "
                     + ", ".join(f"{c} {'gauge' if r == 'gauge' else 'absolute'} "
                                 f"(median {m:.6g} Pa)" for c, r, m in detected)
                     + (f"; gauge values converted to absolute with p_atm = {atmospheric_pa:g} Pa"
                        if gauge_cols else "") + " (--gauge / --absolute to force)")
    elif gauge_cols:
        notes.append(f"{', '.join(gauge_cols)}: gauge pressures converted to absolute with "
                     f"p_atm = {atmospheric_pa:g} Pa")
    conv_notes = [f"{c} [{conv[c][2]}]" for c in by_col if c in conv and conv[c][0] != 1.0]
    if conv_notes:
        notes.append("converted to SI: " + ", ".join(conv_notes))
    # text choices matched case-insensitively (a logger writing PULL means pull)
    for c, rule in rules.items():
        k = by_col.get(c)
        if k is None or not rule.choices:
            continue
        lower = {ch.lower(): ch for ch in rule.choices}
        fixed, first = 0, None
        new = []
        for (tn, v), ln in zip(series[k], lines_of[k]):
            if isinstance(v, str) and v not in rule.choices and v.strip().lower() in lower:
                fixed += 1
                if first is None:
                    first = (ln, v)
                v = lower[v.strip().lower()]
            new.append((tn, v))
        series[k] = new
        if fixed:
            notes.append(f"column '{c}': {fixed} value(s) matched case-insensitively (the first "
                         f"at line {first[0]}: {first[1]!r} read as {lower[first[1].strip().lower()]!r})")
    for c, k in by_col.items():
        if not plan[k][3] and not series[k]:
            problems.append(f"column '{c}' has no finite value (every cell empty or nan): "
                            "remove the column or fill it")
    time_text = dict(zip(line_nos, (r[header.index(time_column)] for r in rows)))

    def where(c: str, k: int) -> str:
        """'line 602 (t_s = 60100)': the CSV row of the k-th value of column c."""
        ln = lines_of[by_col[c]][k]
        return f"line {ln} ({time_column} = {time_text[ln]})"

    notes += gap_notes({c: ([tn for tn, _ in series[k]], lines_of[k]) for c, k in by_col.items()
                        if not plan[k][3] and c not in rules},
                       t_ns, time_column, time_text)
    if plausibility is not None and plausibility.check is not None:
        problems += plausibility.check(
            {c: (np.array([tn for tn, _ in series[k]], float) / 1e9,
                 np.array([v for _, v in series[k]], float))
             for c, k in by_col.items() if not plan[k][3] and series[k]}, where)
    warnings: List[str] = []
    if problems and not force:
        more = len(problems) - 1
        raise FieldError(f"{path}: {problems[0]}" + (f" (and {more} more problem"
                                                     f"{'s' if more > 1 else ''})" if more else "")
                         + "; --force imports it as it is")
    if problems:
        warnings = [f"{p} (--force: imported as it is)" for p in problems]
    rejected = check_commands({c: series[k] for c, k in by_col.items()}, rules,
                              {c: lines_of[k] for c, k in by_col.items()})
    decisions = {"csv": os.path.abspath(path), "time_base": table["time_base"],
                 "columns": dict(rename or {}),
                 "units": {c: conv[c][2] for c in conv}, "pressure_reference": refs,
                 "atmospheric_pa": atmospheric_pa if gauge_cols else None}
    data = {"pneumatic_twins.import": json.dumps(decisions, sort_keys=True)}
    data.update(custom_data or {})
    try:
        rec = Recorder(bag_dir, custom_data=data)
    except (ValueError, OSError) as exc:
        raise FieldError(str(exc).splitlines()[0]) from None
    result = {}
    try:
        with rec:
            for (j, c, topic, is_str), _ in zip(plan, series):
                rec.add_topic(topic, STRING if is_str else FLOAT)
            # merged in time order (then column order): the bag's log-time order
            merged = sorted(((tn, k, v) for k, s in enumerate(series) for tn, v in s),
                            key=lambda e: (e[0], e[1]))
            for tn, k, v in merged:
                rec.write(plan[k][2], String(data=v) if plan[k][3] else Float64(data=v), tn)
    except BaseException:
        import shutil
        shutil.rmtree(os.fspath(bag_dir), ignore_errors=True)   # nothing written half
        raise
    for (j, c, topic, is_str), s in zip(plan, series):
        result[topic] = {"column": c, "type": STRING if is_str else FLOAT, "count": len(s)}
    ignored = [h for h in header if h != time_column and h not in use]
    return {"bag": os.path.abspath(os.fspath(bag_dir)), "topics": result, "ignored": ignored,
            "rows": len(rows), "start_s": t_ns[0] / 1e9, "end_s": t_ns[-1] / 1e9,
            "notes": notes, "rejected": rejected, "time_base": table["time_base"],
            "units": decisions["units"], "pressure_reference": refs,
            "lines": {plan[k][2]: lines_of[k] for k in range(len(plan))}, "warnings": warnings}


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
    for topic, (times, values) in _bag.read_columns(bag_dir, [t for _, t in cols]).items():
        for t_ns, data in zip(times, values):
            row = rows.setdefault(t_ns, [""] * len(cols))
            row[index[topic]] = repr(float(data)) if isinstance(data, (int, float)) else str(data)
    with open(os.fspath(csv_path), "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow([time_column] + [c for c, _ in cols])
        for t_ns in sorted(rows):
            w.writerow([repr(t_ns / 1e9)] + rows[t_ns])
    return len(rows)
