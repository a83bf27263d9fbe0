"""The results table of a sweep: a journal written row by row, and the CSV / Parquet built from it.

``DIR/rows.jsonl`` gets one JSON line per finished run, flushed at once (floats by repr: exact), so
an interrupted sweep keeps every run that finished; a line cut by a kill is ignored when read back.
``DIR/results.csv`` and ``DIR/results.parquet`` are rebuilt from the rows (atomically: written to a
temporary file, then renamed) every few seconds during the sweep and at its end. One row per run,
sorted by run; columns: ``run``, the varied keys, ``seed``, ``status``, ``error``, the collected
fields (in the order the runs produce them), ``wall_time_s`` and ``cpu_time_s`` (the run's own wall
and CPU time in its worker: the only columns that differ between two runs of the same sweep).
"""
from __future__ import annotations

import contextlib
import csv
import json
import math
import os
from typing import Dict, Iterable, List

__all__ = ["Journal", "read_rows", "table_columns", "write_csv", "write_parquet", "write_tables",
           "read_table"]

JOURNAL = "rows.jsonl"
CSV = "results.csv"
PARQUET = "results.parquet"


class Journal:
    """Append-only row journal (``DIR/rows.jsonl``)."""

    def __init__(self, directory: str):
        self.path = os.path.join(directory, JOURNAL)
        self._f = open(self.path, "a", encoding="utf-8")

    def append(self, row: dict) -> None:
        self._f.write(json.dumps(row, separators=(",", ":")) + "\n")
        self._f.flush()

    def close(self) -> None:
        self._f.close()


def read_rows(directory: str) -> Dict[int, dict]:
    """{run: row} of the journal (the last row of a run wins; a torn last line is skipped)."""
    path = os.path.join(directory, JOURNAL)
    rows: Dict[int, dict] = {}
    if not os.path.exists(path):
        return rows
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict) and isinstance(row.get("run"), int):
                rows[row["run"]] = row
    return rows


def table_columns(rows: List[dict], keys: List[str]) -> List[str]:
    fields = dict.fromkeys(k for r in rows for k in r.get("fields", {}))
    return ["run", *keys, "seed", "status", "error", *fields, "wall_time_s", "cpu_time_s"]


def _records(rows: Iterable[dict], keys: List[str]):
    for r in rows:
        ov = r.get("overrides", {})
        rec = {"run": r["run"], **{k: ov.get(k) for k in keys}, "seed": r.get("seed"),
               "status": r.get("status"), "error": r.get("error")}
        rec.update(r.get("fields", {}))
        rec.update(wall_time_s=r.get("wall_time_s"), cpu_time_s=r.get("cpu_time_s"))
        yield rec


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return json.dumps(list(v))
    return str(v)


def write_csv(path: str, rows: List[dict], keys: List[str]) -> None:
    cols = table_columns(rows, keys)
    tmp = path + ".tmp"
    with open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for rec in _records(rows, keys):
            w.writerow([_cell(rec.get(c)) for c in cols])
    os.replace(tmp, path)


def write_parquet(path: str, rows: List[dict], keys: List[str]) -> bool:
    """Write the Parquet table; False (and nothing written) when pyarrow is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = table_columns(rows, keys)
    recs = list(_records(rows, keys))
    arrays = []
    for c in cols:
        vals = [r.get(c) for r in recs]
        try:
            arr = pa.array(vals)
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError, OverflowError):
            arr = pa.array([None if v is None else _cell(v) for v in vals], pa.string())
        if pa.types.is_null(arr.type):
            arr = pa.array(vals, pa.string())
        arrays.append(arr)
    table = pa.Table.from_arrays(arrays, names=cols)
    tmp = path + ".tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return True


def write_tables(directory: str, rows: Dict[int, dict], keys: List[str]) -> dict:
    ordered = [rows[k] for k in sorted(rows)]
    out = {"csv": os.path.join(directory, CSV), "parquet": None}
    write_csv(out["csv"], ordered, keys)
    pq_path = os.path.join(directory, PARQUET)
    if write_parquet(pq_path, ordered, keys):
        out["parquet"] = pq_path
    return out


def _parse_csv_cell(text: str):
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    with contextlib.suppress(ValueError):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_table(path: str) -> Dict[str, list]:
    """{column: [values]} of a results table (.parquet with pyarrow, or .csv), in run order."""
    path = os.fspath(path)
    if os.path.isdir(path):
        cand = os.path.join(path, PARQUET)
        path = cand if os.path.exists(cand) else os.path.join(path, CSV)
    if path.endswith(".parquet"):
        import pyarrow.parquet as pq
        return pq.read_table(path).to_pydict()
    with open(path, newline="", encoding="utf-8") as f:
        r = csv.reader(f)
        header = next(r)
        cols: Dict[str, list] = {h: [] for h in header}
        for line in r:
            for h, cell in zip(header, line):
                cols[h].append(_parse_csv_cell(cell))
    return cols


def is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
