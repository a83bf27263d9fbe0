"""One run of a sweep as a pure function, and the engines that spread runs over processes.

:func:`run_one` (task dict -> row dict) is the only thing an engine executes: it builds the graph on
the local backend with the task's ``--set`` overrides (``twin_runtime.graph.build_local``), runs it
for the duration, and returns the flattened summary. Same task, same row (the local backend is
deterministic and the run's seed reaches every ``seed`` parameter), in whatever process it runs: so
the serial loop, the local process pool and Dask workers give the same table.

Engines (:func:`iter_rows` picks one): ``serial`` (this process), ``local``
(``concurrent.futures.ProcessPoolExecutor``, forkserver start method, one worker per core) and
``dask`` (``distributed.Client`` on ``--scheduler ADDRESS``, or a ``LocalCluster`` of single-threaded
worker processes when no address is given). Both pools keep at most ``2 x workers`` runs in flight,
so the driver holds a bounded number of tasks and futures whatever the sweep's size.
"""
from __future__ import annotations

import contextlib
import functools
import itertools
import os
import shutil
import signal
import time
from typing import Callable, Dict, Iterable, Iterator, List, Optional, Sequence

from ..backends.local import NULL_STREAM

__all__ = ["run_one", "flatten_summary", "select_fields", "iter_rows", "make_task"]


@functools.lru_cache(maxsize=None)
def _spec(graph: str):
    from ..graph import load_graph
    return load_graph(graph)


@functools.lru_cache(maxsize=None)
def sweep_hook(graph_name: str):
    """The graph's sweep hook class (entry point group ``pneumatic_twins.sweep``) or None."""
    from importlib import metadata as md

    from ..graph import import_target
    ep = next((e for e in md.entry_points(group="pneumatic_twins.sweep")
               if e.name == graph_name), None)
    return None if ep is None else import_target(ep.value)


def flatten_summary(obj, prefix: str = "", out: Optional[dict] = None) -> dict:
    """Nested summary -> {dotted.field: scalar}. Lists are indexed (``legs.0.stop_position_m``);
    a list of mappings that all have a ``name`` is keyed by name and then indexed in order of
    appearance (``events.ppu_crossing.0.t_s``). Non-scalar leaves (arrays) are left out."""
    out = {} if out is None else out
    if isinstance(obj, dict):
        for k, v in obj.items():
            flatten_summary(v, f"{prefix}{k}.", out)
        return out
    if isinstance(obj, (list, tuple)):
        if obj and all(isinstance(x, dict) and isinstance(x.get("name"), str) for x in obj):
            seen: Dict[str, int] = {}
            for x in obj:
                n = seen.get(x["name"], 0)
                seen[x["name"]] = n + 1
                rest = {k: v for k, v in x.items() if k != "name"}
                flatten_summary(rest, f"{prefix}{x['name']}.{n}.", out)
        else:
            for i, x in enumerate(obj):
                flatten_summary(x, f"{prefix}{i}.", out)
        return out
    key = prefix[:-1]
    import numpy as np
    if isinstance(obj, np.generic):
        obj = obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        out[key] = obj
    return out


def select_fields(fields: dict, collect: Optional[Iterable[str]]) -> dict:
    """The fields named by ``collect`` (a name, or a prefix of dotted names); all when None."""
    if not collect:
        return fields
    pats = list(collect)
    out = {k: v for k, v in fields.items() if any(k == p or k.startswith(p + ".") for p in pats)}
    for p in pats:   # a named field the run did not produce is an empty cell, not a missing column
        if p not in out and not any(k.startswith(p + ".") for k in out):
            out[p] = None
    return out


def _error_line(exc: BaseException) -> str:
    line = getattr(exc, "line", None)
    if callable(line):
        try:
            text = line()
        except Exception:  # noqa: BLE001
            text = str(exc)
        if text.startswith("error: "):
            text = text[len("error: "):]
    else:
        text = f"{type(exc).__name__}: {exc}"
    return " ".join(text.split("\n"))[:1000]


def make_task(run: dict, *, graph: str, params: List[str], sets: List[str], seed_keys: List[str],
              duration_s: float, collect, record: Optional[str] = None,
              record_failed: bool = False) -> dict:
    """The picklable task of one run (a plan entry + what every run shares)."""
    return {"run": run["run"], "overrides": run["overrides"], "seed": run["seed"],
            "graph": graph, "params": list(params), "sets": list(sets),
            "seed_keys": list(seed_keys), "duration_s": float(duration_s),
            "collect": None if collect is None else list(collect), "record": record,
            "record_failed": bool(record_failed)}


def run_one(task: dict) -> dict:
    """One run: build the graph with the task's overrides and seed, run it, flatten its summary.

    Returns {"run", "seed", "status" ("ok" | "failed"), "error", "fields": {...}, "wall_time_s",
    "cpu_time_s" (this process's CPU time for the run), "bag"}. Never raises for a bad combination or a failing run: the message goes in ``error``.
    """
    from ..graph import build_local
    from .spec import format_set
    t0 = time.perf_counter()
    c0 = time.process_time()
    row = {"run": task["run"], "seed": task["seed"], "status": "ok", "error": None, "fields": {},
           "wall_time_s": None, "cpu_time_s": None, "bag": None}
    recorder = None
    bag = task.get("record")
    try:
        spec = _spec(task["graph"])
        sets = list(task["sets"]) + [format_set(k, task["seed"]) for k in task["seed_keys"]]
        sets += [format_set(k, v) for k, v in task["overrides"].items()]
        built = build_local(spec, params_files=task["params"], sets=sets, log_stream=NULL_STREAM,
                            log_level="FATAL")
        hook_cls = sweep_hook(spec.name)
        hook = hook_cls(built) if hook_cls is not None else None
        if bag:
            from ..msg import type_name
            from ..bag.recorder import Recorder
            if os.path.exists(bag):
                shutil.rmtree(bag)
            recorder = Recorder(bag)
            built.graph.add_listener(recorder.write, on_topic=lambda name, cls:
                                     recorder.add_topic(name, type_name(cls)))
        built.run(task["duration_s"])
        if recorder is not None:
            recorder.close()
            recorder = None
        result = {"sim_time_s": built.graph.now_ns / 1e9}
        result.update(built.summary_result())
        if hook is not None:
            result.update(hook.result())
        levels = [r.level for r in built.graph.logs]
        result["log"] = {"warnings": levels.count("WARN"),
                         "errors": levels.count("ERROR") + levels.count("FATAL")}
        row["fields"] = select_fields(flatten_summary(result), task["collect"])
    except Exception as exc:  # noqa: BLE001 - a failing run is a row, the sweep goes on
        row["status"] = "failed"
        row["error"] = _error_line(exc)
        row["fields"] = select_fields({}, task["collect"]) if task["collect"] else {}
        if recorder is not None:
            with contextlib.suppress(Exception):
                recorder.close()
    if bag and os.path.exists(bag):
        keep = row["status"] == "failed" or not task.get("record_failed") or task.get("keep_bag")
        if keep:
            row["bag"] = bag
        else:
            shutil.rmtree(bag, ignore_errors=True)
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - c0
    return row


# --------------------------------------------------------------------------- engines

def _serial(tasks: Iterable[dict], fn: Callable[[dict], dict] = run_one, **_kw) -> Iterator[dict]:
    for t in tasks:
        yield fn(t)


def _warm(graph: Optional[str] = None, params: Sequence[str] = (), sets: Sequence[str] = ()):
    """Worker start-up: import the runtime and, given the graph, build it once (no run) so that the
    node modules are imported before the first task (that cost is the engine's, not a run's)."""
    import numpy  # noqa: F401
    import scipy.integrate  # noqa: F401

    from ..graph import build_local
    if graph:
        with contextlib.suppress(Exception):        # a bad graph: the runs report it
            build_local(_spec(graph), params_files=params, sets=sets, log_stream=NULL_STREAM,
                        log_level="FATAL")


def _windowed(submit: Callable, wait_one: Callable, tasks: Iterable[dict], window: int):
    """Keep ``window`` tasks in flight; yield rows as they finish."""
    pending = {}
    it = iter(tasks)
    while True:
        for t in itertools.islice(it, window - len(pending)):
            pending[submit(t)] = t
        if not pending:
            return
        fut = wait_one(pending)
        task = pending.pop(fut)
        try:
            yield fut.result()
        except Exception as exc:  # noqa: BLE001 - the worker died: the run is a failed row
            yield {"run": task["run"], "seed": task["seed"], "status": "failed",
                   "error": f"engine: {_error_line(exc)}", "fields": {}, "wall_time_s": None,
                   "cpu_time_s": None, "bag": None}


def _local(tasks: Iterable[dict], workers: Optional[int] = None, warm: tuple = (),
           fn: Callable[[dict], dict] = run_one, **_kw) -> Iterator[dict]:
    import concurrent.futures as cf
    import multiprocessing as mp
    n = workers or os.cpu_count() or 1
    if n == 1:
        yield from _serial(tasks, fn)
        return
    method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
    ctx = mp.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(["twin_runtime.sweep.engine", "numpy", "scipy.integrate"])
    with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_warm,
                                initargs=tuple(warm)) as pool:
        def wait_one(pending):
            done, _ = cf.wait(list(pending), return_when=cf.FIRST_COMPLETED)
            return next(iter(done))
        try:
            yield from _windowed(lambda t: pool.submit(fn, t), wait_one, tasks, 2 * n)
        except BaseException:   # Ctrl-C: drop the queued runs, let the running ones end
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _quiet_distributed_logs():
    """Run on each worker and nanny of the sweep's own LocalCluster just before it closes."""
    import logging
    logging.disable(logging.CRITICAL)


def _cut_sync_cancel(record) -> bool:
    """Logging filter: drop the client event loop's ERROR for a Ctrl-C that came inside a wait
    before distributed's sync() began its call (its cancel callback then meets an unset
    ``future``: a NameError traceback, a race seen under load); everything else passes."""
    exc = record.exc_info[1] if record.exc_info else None
    return not (isinstance(exc, NameError) and "'future'" in str(exc))


def _dask(tasks: Iterable[dict], workers: Optional[int] = None, scheduler: Optional[str] = None,
          warm: tuple = (), fn: Callable[[dict], dict] = run_one, **_kw) -> Iterator[dict]:
    try:
        import logging

        from distributed import Client, LocalCluster, wait
    except ImportError as exc:
        from ..params import ParameterError
        raise ParameterError(f"--engine dask needs dask[distributed] ({exc}): "
                             "pip install 'pneumatic_twins[sweep]'") from None
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="20s")
    else:
        # the workers ignore SIGINT (a terminal's Ctrl-C reaches the whole process group): the
        # driver alone handles it and closes the cluster, as the local pool does, without a
        # KeyboardInterrupt traceback from every worker and nanny
        old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            # no dashboard; the scheduler's own HTTP routes on a free loopback port (by default
            # 8787: a second sweep, or anything else on that port, made it warn on stderr)
            cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                                   processes=True, dashboard_address=None,
                                   scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                                   silence_logs=logging.ERROR)
        finally:
            signal.signal(signal.SIGINT, old)
        client = Client(cluster)
    logging.getLogger("tornado.application").addFilter(_cut_sync_cancel)
    try:
        client.run(_warm, *warm)
        n = sum(w.get("nthreads", 1) for w in client.scheduler_info()["workers"].values()) or 1

        def submit(t):
            return client.submit(fn, t, pure=False, key=f"pneumatic-twins-run-{t['run']}-"
                                 f"{os.getpid()}-{time.monotonic_ns()}")

        def wait_one(pending):
            done = wait(list(pending), return_when="FIRST_COMPLETED").done
            return next(iter(done))

        yield from _windowed(submit, wait_one, tasks, 2 * n)
    finally:
        if cluster is not None:
            # our own workers and nannies go quiet before the cluster closes: a worker whose
            # heartbeat meets the closed scheduler logs an ERROR traceback otherwise (the rows
            # already hold every run's outcome; a user's --scheduler workers are left as they are)
            for nanny in (False, True):
                with contextlib.suppress(Exception):   # a worker already gone needs no silencing
                    client.run(_quiet_distributed_logs, nanny=nanny)
        client.close()
        if cluster is not None:
            cluster.close()
        logging.getLogger("tornado.application").removeFilter(_cut_sync_cancel)


ENGINES = {"serial": _serial, "local": _local, "dask": _dask}


def iter_rows(tasks: Iterable[dict], engine: str = "local", **kw) -> Iterator[dict]:
    """Rows of the tasks, in the order they finish, from the named engine. ``fn=`` another pure
    top-level function of a task dict (default :func:`run_one`; the calibration's fits use it);
    a task carries ``run`` and ``seed`` (a worker that dies gives a failed row with them)."""
    return ENGINES[engine](tasks, **kw)

