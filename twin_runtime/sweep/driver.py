"""The sweep driver: validate, plan, run on an engine, journal the rows, write the tables.

    result = run_sweep(spec, out_dir, engine="local")      # SweepSpec (spec.py) with spec.graph set

Validation happens before the first run: the graph is built once with the fixed ``--params`` /
``--set`` (a bad file, key or value there is the usual one-line ParameterError) and every varied key
must be a parameter some node of the graph (or its summary hook) declares; a varied key no node
declares fails the whole sweep with the same kind of line (``--vary: node 'N': key 'K' ...``). A bad
VALUE of a varied key is a property of one run: that run is a failed row with the message.
"""
from __future__ import annotations

import difflib
import json
import os
import sys
import time
from typing import Dict, Optional

from ..cli_args import SignalHandlers, run_duration
from ..params import VARY_SOURCE, ParameterError, node_patterns_match, parse_set
from ..params.values import NAN_TEXT_HINT
from . import table as tbl
from ..backends.local import NULL_STREAM
from .engine import iter_rows, make_task
from .spec import SweepSpec, plan_runs

__all__ = ["run_sweep", "validate", "MANIFEST"]

MANIFEST = "sweep.json"
SEED_PARAM = "seed"


def validate(spec: SweepSpec, units: Optional[dict] = None):
    """Build the graph once (fixed overrides only); check the varied keys; return
    (GraphSpec, duration_s, seed_keys): the ``node.key`` of every parameter named ``seed``.
    ``units`` (a dict), when given, gets {varied key: the unit of its parameter spec}."""
    from ..graph import build_local, load_graph
    gspec = load_graph(spec.graph)
    duration = run_duration(gspec, spec.duration_s)
    built = build_local(gspec, params_files=spec.params, sets=spec.sets, log_stream=NULL_STREAM,
                        log_level="FATAL")
    declared = {name: set(node.declared_parameter_names())
                for name, node in built.graph.nodes.items()}
    for v in spec.vary:
        node, key, _ = parse_set(f"{v.key}=0")
        targets = [n for n in declared if node_patterns_match(node, n)]
        if not targets:
            raise ParameterError(f"--vary {v.key}: node '{node}' is not in graph '{gspec.name}' "
                                 f"(nodes: {', '.join(gspec.node_names)})")
        if not any(key in declared[n] for n in targets):
            names = sorted(set().union(*[declared[n] for n in targets]))
            close = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ParameterError(f"unknown key, not declared by this node{hint}", file=VARY_SOURCE,
                                 node=node, key=key, value=v.text, has_value=True)
        for n in targets:
            unit = _check_range(v, n, key, built.graph.nodes[n])
            if units is not None and unit:
                units.setdefault(v.key, unit)
    fixed = {parse_set(s)[0] + "." + parse_set(s)[1] for s in spec.sets}
    varied = {v.key for v in spec.vary}
    seed_keys = [f"{name}.{k}" for name in gspec.node_names for k in sorted(declared.get(name, ()))
                 if k.split(".")[-1] == SEED_PARAM and f"{name}.{k}" not in fixed | varied]
    return gspec, float(duration), seed_keys


def _check_range(v, node_name: str, key: str, node) -> None:
    """Refuse, before the first run, a varied range that reaches outside the key's accepted range
    (the spec of ``twin_spec.param``): every run it puts there would fail. A range inside it but
    outside what such a system has (a unit mix-up: tonnes typed as kg) gets the one hint line of
    ``twin_spec.plausibility_hint`` on stderr, as a run's ``--set`` does, and runs. Returns the
    key's unit ('' when its spec has none)."""
    from twin_spec import accepted_text, check_value, plausibility_hint
    entry = getattr(node, "_twin_params", None)
    md = entry.specs.get(key, (None, None))[1] if entry is not None else None
    if not md:
        return ""
    for x in v.extremes():
        try:
            check_value(key, x, md)
        except ParameterError:
            tip = (" (a normal reaches +-4 SD: use truncnormal:MEAN:SD:LO:HI to stay inside)"
                   if v.kind == "normal" else "")
            number = isinstance(x, (int, float)) and not isinstance(x, bool)
            why = (f"its value {x:g} is outside the accepted range{tip}" if number else
                   f"its value {x!r} is not a number ({NAN_TEXT_HINT})")
            raise ParameterError(why,
                                 file=VARY_SOURCE, node=node_name, key=key, value=v.text,
                                 accepted=accepted_text(md), has_value=True) from None
    hints = [h for h in (plausibility_hint(key, x, md) for x in v.extremes()) if h]
    if hints:
        print(f"--vary: node '{node_name}': {hints[0]}", file=sys.stderr)
    return md.get("unit", "") or ""


def _check_resume(out_dir: str, manifest: dict, resume: bool) -> Dict[int, dict]:
    path = os.path.join(out_dir, MANIFEST)
    if not os.path.exists(path):
        if resume and os.path.exists(os.path.join(out_dir, tbl.JOURNAL)):
            raise ParameterError(f"--resume: {path} is missing", file=out_dir)
        return {}
    if not resume:
        raise ParameterError("holds a sweep already: --resume to run the rest, or another --out",
                             file=out_dir)
    with open(path, encoding="utf-8") as f:
        old = json.load(f)
    before = {"cross": [], **old.get("spec", {})}     # a sweep.json from before --cross: none
    for k in ("graph", "vary", "runs", "seed", "lhs", "duration_s", "sets", "params", "collect",
              "cross"):
        if before.get(k) != manifest["spec"].get(k):
            raise ParameterError(f"--resume: the sweep there has a different '{k}' "
                                 f"({before.get(k)!r}, now {manifest['spec'].get(k)!r})",
                                 file=out_dir)
    return tbl.read_rows(out_dir)


class _Stop(SignalHandlers):
    """SIGINT and SIGTERM -> KeyboardInterrupt in the driver, remembered: the driver's loop
    checks ``requested`` after every row too, so a KeyboardInterrupt that a library swallows (an
    exception raised inside a ``__del__`` or an event-loop callback is only printed) cannot make
    the sweep carry on to its end."""

    requested = False

    def on_signal(self, signum):
        self.requested = True
        raise KeyboardInterrupt


def run_sweep(spec: SweepSpec, out_dir: str, *, engine: str = "local",
              workers: Optional[int] = None, scheduler: Optional[str] = None,
              resume: bool = False, record_failed: bool = False,
              record_every: Optional[int] = None, progress=None,
              flush_every_s: float = 5.0, limit: Optional[int] = None) -> dict:
    """Run the sweep; returns {"graph", "runs", "ok", "failed", "resumed", "wall_time_s",
    "interrupted", "table": {"csv", "parquet"}, "out", "engine"}. ``limit``: stop after that many
    new runs (for tests of --resume). ``progress(done, total, failed)`` is called after each row."""
    spec.check()
    units: dict = {}
    gspec, duration, seed_keys = validate(spec, units)
    plan = plan_runs(spec)
    keys = [v.key for v in spec.vary]
    os.makedirs(out_dir, exist_ok=True)
    manifest = {"spec": {**spec.to_json(), "graph": spec.graph, "duration_s": duration},
                "graph_name": gspec.name, "graph_path": gspec.path, "keys": keys,
                "seed_keys": seed_keys, "n_runs": len(plan), "units": units}
    done = _check_resume(out_dir, manifest, resume)
    with open(os.path.join(out_dir, MANIFEST), "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1)
    bags = os.path.join(out_dir, "bags")

    def task_of(run):
        rec = None
        every = record_every is not None and run["run"] % record_every == 0
        if record_failed or every:
            rec = os.path.join(bags, f"run_{run['run']:06d}")
            os.makedirs(bags, exist_ok=True)
        t = make_task(run, graph=gspec.path, params=spec.params, sets=spec.sets,
                      seed_keys=seed_keys, duration_s=duration, collect=spec.collect,
                      record=rec, record_failed=record_failed and not every)
        t["keep_bag"] = every
        return t

    todo = [r for r in plan if r["run"] not in done]
    if limit is not None:
        todo = todo[:limit]
    overrides = {r["run"]: r["overrides"] for r in plan}
    rows = dict(done)
    journal = tbl.Journal(out_dir)
    total = len(plan)
    n_failed = sum(1 for r in rows.values() if r.get("status") != "ok")
    t0 = time.perf_counter()
    last_flush = t0
    interrupted = False
    paths = None
    try:
        with _Stop() as stop:
            for row in iter_rows((task_of(r) for r in todo), engine, workers=workers,
                                 scheduler=scheduler,
                                 warm=(gspec.path, list(spec.params), list(spec.sets))):
                row["overrides"] = overrides[row["run"]]
                journal.append(row)
                rows[row["run"]] = row
                if row["status"] != "ok":
                    n_failed += 1
                if progress is not None:
                    progress(len(rows), total, n_failed)
                now = time.perf_counter()
                if now - last_flush >= flush_every_s:
                    tbl.write_tables(out_dir, rows, keys)
                    last_flush = now
                if stop.requested:
                    raise KeyboardInterrupt
    except KeyboardInterrupt:
        interrupted = True
    finally:
        journal.close()
        paths = tbl.write_tables(out_dir, rows, keys)
    wall = time.perf_counter() - t0
    return {"graph": gspec.name, "runs": len(rows), "planned": total,
            "ok": sum(1 for r in rows.values() if r.get("status") == "ok"),
            "failed": n_failed, "resumed": len(done), "wall_time_s": round(wall, 6),
            "interrupted": interrupted or len(rows) < total, "table": paths,
            "out": os.path.abspath(out_dir), "engine": engine}


def print_summary(result: dict, out=None) -> None:
    out = sys.stdout if out is None else out
    state = "interrupted" if result["interrupted"] else "done"
    out.write(f"{result['graph']}: sweep {state}: {result['runs']} / {result['planned']} runs, "
              f"{result['failed']} failed, {result['wall_time_s']:.1f} s wall"
              + (f" ({result['resumed']} from before)" if result["resumed"] else "") + "\n")
    for k, v in result["table"].items():
        if v:
            out.write(f"{k}: {v}\n")
    if result["table"] and result["table"].get("parquet") is None:
        out.write("parquet: not written: pyarrow is not installed (pip install "
                  "'pneumatic_twins[sweep]'); results.csv has the same table\n")
