"""Calibration of twin parameters on a field run: weighted least squares on the replay errors.

    report = calibrate("aeromovel", "runs/field1", "runs/cal1",
                       ["aeromovel_plant.vehicle.mass_kg", "aeromovel_plant.valves.vp_k_qm"],
                       spec=compare.replay_spec(), sigmas=compare.noise_sigmas)

The model
---------
The twin is the replay graph (``twin_runtime.field.replay.replay_graph``: with field commands the
command source is replaced by the ``field_player``), run in-process on the local backend without
recording (listeners keep the compared topics). For the fitted parameters theta (``--fit KEY``, KEY
written as in ``--set``: ``node.dotted.name``), the residuals are, for every fitted signal s and
every field sample time t_k inside the twin's run,

    r_sk(theta) = (y_twin,s(t_k; theta) - y_field,s(t_k)) / sigma_s

(twin: its true value, e.g. ``/aeromovel/vehicle/position``, linearly interpolated; sigma_s: the
sensor noise of s, ``sigmas``: for the Aeromovel the encoder's quantisation pulse/sqrt(12) and the
pressure sensors' ``pressure_noise_std_pa``). ``scipy.optimize.least_squares`` (trf) minimises
cost = 1/2 sum r^2 within the parameters' declared ranges (the ``twin_spec`` lo/hi of each
parameter, as the node declared it); the variables are theta / theta_0 (``x_scale`` 1).

The Jacobian
------------
Forward differences, one twin run per parameter, with the relative step ``diff_step`` (default
5e-3): the plant's adaptive solver has a fixed tolerance (rtol 1e-6), so the run-to-run numerical
noise of the residuals is ~1e-6 relative and a step 5000 times larger keeps it below 1e-3 of a
derivative while the forward-difference bias stays ~diff_step. The columns are independent runs:
they are evaluated by a process pool (``workers``, default 2) *together with* the residual at the
trial point (speculatively: trf needs the Jacobian at an accepted point, most points are), so one
iteration costs one round of n+1 parallel runs.

Uncertainty
-----------
At the solution, s^2 = sum r^2 / (m - n) (m residuals, n parameters; ~1 when the sigmas are the
noise), the covariance C = (J^T J)^-1 s^2 (J of the last accepted point), the 95 % interval
theta +- 1.96 sqrt(C_ii) and the correlations C_ij / sqrt(C_ii C_jj).
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, replace
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from ..params import ParameterError
from .replay import ReplayError, ReplaySpec, read_topics, replay_graph

__all__ = ["FitParam", "CalibrationError", "resolve_fit", "run_twin", "calibrate",
           "DEFAULT_DIFF_STEP"]

DEFAULT_DIFF_STEP = 5e-3
Z95 = 1.959963984540054


class CalibrationError(ReplayError):
    """A calibration that cannot be done (one line, exit status 2)."""


@dataclass(frozen=True)
class FitParam:
    """One fitted parameter: ``key`` (``node.name``), its value before the fit, its bounds."""

    key: str
    node: str
    name: str
    initial: float
    lo: float
    hi: float
    unit: str = ""


class _Null:
    def write(self, text):
        return len(text)

    def flush(self):
        pass


def _type_word(v) -> str:
    from ..params import type_word
    return type_word(v)


def resolve_fit(gspec, keys: Sequence[str], params_files=(), sets=(), removed=()):
    """Build the (replay) graph once and check every ``--fit KEY``: returns ([FitParam], built).

    A key is fittable when it names a node of the graph that declares it as a float parameter with
    a ``twin_spec`` range. Raises CalibrationError (one line, naming the key) otherwise: no dot,
    a value given, a duplicate, unknown node or parameter, not a float, no declared range, or a
    node that the field commands replace."""
    from ..graph import build_local
    from twin_spec import accepted_text
    seen = set()
    for k in keys:
        if "=" in k:
            raise CalibrationError(f"--fit {k}: give the key only (node.name, as in --set, "
                                   "without '=value')")
        if "." not in k or k.startswith(".") or k.endswith("."):
            raise CalibrationError(f"--fit {k}: expected node.name (as in --set, e.g. "
                                   "aeromovel_plant.vehicle.mass_kg)")
        if k in seen:
            raise CalibrationError(f"--fit {k}: given twice")
        seen.add(k)
        if k.split(".", 1)[0].lstrip("/") in removed:
            raise CalibrationError(f"--fit {k}: not fittable: node '{k.split('.', 1)[0]}' is "
                                   "replaced by the field commands in this replay")
    built = build_local(gspec, params_files=params_files, sets=sets, log_stream=_Null(),
                        log_level="FATAL", with_summary=False)
    g = built.graph
    out = []
    for k in keys:
        node, name = k.split(".", 1)
        node = node.lstrip("/")
        if node not in g.nodes:
            raise CalibrationError(f"--fit {k}: unknown key: no node '{node}' in graph "
                                   f"'{gspec.name}' (nodes: {', '.join(sorted(g.nodes))})")
        handle = g.nodes[node]
        try:
            value = handle.get_parameter(name).value
        except ParameterError:
            raise CalibrationError(f"--fit {k}: unknown key: node '{node}' has no parameter "
                                   f"'{name}'") from None
        if isinstance(value, bool) or not isinstance(value, float):
            raise CalibrationError(f"--fit {k}: not a float parameter ({_type_word(value)}, "
                                   f"value {value!r}): only real-valued parameters are fitted")
        reg = getattr(handle, "_twin_params", None)
        md = reg.specs.get(name, (None, None))[1] if reg is not None else None
        if not md or (md.get("lo") is None and md.get("hi") is None):
            raise CalibrationError(f"--fit {k}: not fittable: the parameter has no declared range "
                                   "(a twin_spec param with lo/hi gives the fit its bounds)")
        lo = -math.inf if md.get("lo") is None else float(md["lo"])
        hi = math.inf if md.get("hi") is None else float(md["hi"])
        # open bounds: a hair inside (the node would refuse the bound itself)
        if md.get("lo_open", True) and math.isfinite(lo):
            lo += max(abs(lo), 1.0) * 1e-9
        if md.get("hi_open", False) and math.isfinite(hi):
            hi -= max(abs(hi), 1.0) * 1e-9
        if not lo < value < hi:
            raise CalibrationError(f"--fit {k}: its value {value!r} is at the edge of its range "
                                   f"({accepted_text(md)}); set an inner start value with --set")
        out.append(FitParam(k, node, name, float(value), lo, hi, md.get("unit", "")))
    return out, built


# --------------------------------------------------------------------------- one twin run

def run_twin(task: dict) -> dict:
    """One run of the replay graph with ``task["sets"]``; {topic: (t_s, values)} of
    ``task["topics"]``. Pure (picklable task in, arrays out): runs in a worker process."""
    from ..graph import build_local
    built = build_local(task["spec"], params_files=task["params_files"], sets=task["sets"],
                        log_stream=_Null(), log_level="FATAL", with_summary=False)
    topics = list(task["topics"])
    cols = {t: ([], []) for t in topics}

    def on_message(topic, msg, t_ns):
        ts, vs = cols[topic]
        ts.append(t_ns)
        vs.append(msg["data"] if isinstance(msg, dict) else msg.data)

    built.graph.add_listener(on_message, topics=topics)
    c0 = time.process_time()
    built.run(task["duration_s"])
    return {"series": {t: (np.asarray(ts, dtype=np.int64) / 1e9, np.asarray(vs, float))
                       for t, (ts, vs) in cols.items() if ts},
            "cpu_s": time.process_time() - c0}


def _warm(spec, params_files, sets):
    import numpy  # noqa: F401
    import scipy.integrate  # noqa: F401
    from ..graph import build_local
    try:
        build_local(spec, params_files=params_files, sets=sets, log_stream=_Null(),
                    log_level="FATAL", with_summary=False)
    except Exception:  # noqa: BLE001 - the runs report it
        pass


class _Runner:
    """Evaluates batches of parameter vectors: a process pool (``workers`` > 1) or in-process."""

    def __init__(self, base: dict, workers: int):
        self.base = base
        self.workers = max(1, int(workers))
        self.pool = None
        self.runs = 0
        self.cpu_s = 0.0
        if self.workers > 1:
            import concurrent.futures as cf
            import multiprocessing as mp
            method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            ctx = mp.get_context(method)
            if method == "forkserver":
                ctx.set_forkserver_preload(["twin_runtime.field.calibrate", "numpy",
                                            "scipy.integrate"])
            self.pool = cf.ProcessPoolExecutor(
                max_workers=self.workers, mp_context=ctx, initializer=_warm,
                initargs=(base["spec"], base["params_files"], base["sets"]))

    def run(self, set_lists: List[List[str]]) -> List[dict]:
        tasks = [dict(self.base, sets=list(self.base["sets"]) + s) for s in set_lists]
        if self.pool is None:
            res = [run_twin(t) for t in tasks]
        else:
            res = list(self.pool.map(run_twin, tasks))
        self.runs += len(res)
        self.cpu_s += sum(r["cpu_s"] for r in res)
        return res

    def close(self):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None


# --------------------------------------------------------------------------- calibration

def _field_data(field_bag, spec: ReplaySpec, names, start_s):
    from .importer import field_topic
    sig = {s.name: s for s in spec.signals}
    topics = {n: field_topic(sig[n].topic, spec.prefix) for n in names}
    data = read_topics(field_bag, list(topics.values()), int(round(start_s * 1e9)))
    return {n: data[t] for n, t in topics.items() if t in data}


def _progress(stream, text):
    if stream is not None:
        stream.write("\r\033[K" + text)
        stream.flush()


def calibrate(graph, field_bag, out_dir, fit_keys: Sequence[str], params_files: Sequence[str] = (),
              sets: Sequence[str] = (), *, spec: ReplaySpec,
              sigmas: Callable[[Callable[[str, str], object]], Dict[str, float]],
              fit_signals: Optional[Sequence[str]] = None, start_s: Optional[float] = None,
              duration_s: Optional[float] = None, workers: int = 2,
              diff_step: float = DEFAULT_DIFF_STEP, max_iterations: int = 12,
              plots: bool = True, progress=None, yaml_header: Sequence[str] = (),
              drop_nodes: Sequence[str] = ()) -> dict:
    """Fit ``fit_keys`` on ``field_bag`` (a bag with the spec's ``/field/...`` topics); see the
    module docstring. ``sigmas(get)`` -> {signal name: sigma} (``get(node, key)`` reads a resolved
    parameter of the twin); ``fit_signals``: the signals in the residuals (default: every signal
    that ``sigmas`` names and the field bag holds); ``workers`` 1 = serial (in this process);
    ``progress``: a stream for a one-line status (a terminal's stderr), or None;
    ``drop_nodes``: nodes left out of the fit's runs when the field commands drive the twin and
    nothing compared comes from them (the Aeromovel sensors: the fit compares the twin's true
    values; a third of a run's CPU); a node with a fitted key stays.

    Writes ``out_dir/calibrated.yaml`` (a params file with the fitted values, for ``--params``),
    ``out_dir/calibration.json`` (the report) and ``out_dir/calib_<signal>.png`` (field, twin
    before and after; errors below). Returns the report."""
    from scipy.optimize import least_squares
    from .align import align_for_replay, quality_of
    from .replay import error_stats
    t_wall = time.perf_counter()
    field_bag = os.path.abspath(os.fspath(field_bag))
    os.makedirs(out_dir, exist_ok=True)
    out_dir = os.path.abspath(out_dir)
    if not fit_keys:
        raise CalibrationError("--fit: give at least one parameter key")
    # the graph with the field commands played, the clock offset
    rg0 = replay_graph(graph, field_bag, out_dir, spec, params_files, sets, 0.0)
    from ..graph import load_graph, GraphSpec
    gspec = graph if isinstance(graph, GraphSpec) else load_graph(graph)
    alignment = align_for_replay(gspec, field_bag, spec, rg0["commands"], start_s,
                                 params_files, sets)
    start = float(alignment["offset_s"])
    if not (math.isfinite(start) and start >= 0):
        raise CalibrationError(f"start_s = {start!r}: accepted a number >= 0 s")
    rg = replay_graph(graph, field_bag, out_dir, spec, params_files, sets, start)
    fit, built = resolve_fit(rg["spec"], fit_keys, rg["params_files"], rg["sets"], rg["removed"])
    nodes = built.graph.nodes
    sig_of = sigmas(lambda node, key: nodes[node].get_parameter(key).value)
    names = [n for n in (fit_signals or list(sig_of)) if n in sig_of]
    field = _field_data(field_bag, spec, [s.name for s in spec.signals], start)
    names = [n for n in names if n in field]
    if not names:
        raise CalibrationError(f"{field_bag}: no fitted signal in the field data (fitted: "
                               f"{', '.join(fit_signals or list(sig_of))}; the field has "
                               f"{', '.join(field) or 'none'})")
    from ..bag import reader as _bag
    end_s = _bag.info(field_bag)["end_ns"] / 1e9
    dur = end_s - start if duration_s is None else float(duration_s)
    if not (math.isfinite(dur) and dur > 0):
        raise CalibrationError(f"{field_bag}: the field run has no length after the start "
                               f"({start:g} s); give a duration")
    sig = {s.name: s for s in spec.signals}
    true_topics = [sig[n].true_topic or sig[n].topic for n in sig]
    run_spec = rg["spec"]
    if rg["mode"] == "field_commands" and drop_nodes:
        keep = {f.node for f in fit}
        run_spec = replace(run_spec, nodes=[n for n in run_spec.nodes
                                            if n.name not in drop_nodes or n.name in keep])
    base = {"spec": run_spec, "params_files": rg["params_files"], "sets": rg["sets"],
            "duration_s": dur, "topics": sorted(set(true_topics))}
    # residual layout: field samples of the fitted signals inside [0, dur] (fixed once)
    masks = {}
    for n in names:
        tf, yf = field[n]
        ok = np.isfinite(yf) & (tf >= 0.0) & (tf <= dur)
        masks[n] = (tf[ok], yf[ok])
    m = sum(v[0].size for v in masks.values())
    p = len(fit)
    if m <= p:
        raise CalibrationError(f"{field_bag}: {m} field samples for {p} parameters")
    scale = np.array([abs(f.initial) if f.initial != 0 else 1.0 for f in fit])
    lo = np.array([f.lo for f in fit]) / scale
    hi = np.array([f.hi for f in fit]) / scale
    z0 = np.array([f.initial for f in fit]) / scale

    from ..sweep.spec import format_set

    def sets_of(z):
        return [format_set(f.key, float(zi * si)) for f, zi, si in zip(fit, z, scale)]

    def residual(series):
        parts = []
        for n in names:
            tt, yt = series[sig[n].true_topic or sig[n].topic]
            tf, yf = masks[n]
            parts.append((np.interp(tf, tt, yt) - yf) / sig_of[n])
        return np.concatenate(parts)

    cache: Dict[tuple, dict] = {}
    runner = _Runner(base, workers)
    state = {"iter": 0, "best": math.inf}

    def steps(z):
        h = diff_step * np.maximum(1.0, np.abs(z))
        out = []
        for i in range(p):
            zi = z.copy()
            hi_i = h[i] if z[i] + h[i] <= hi[i] else -h[i]      # at the upper bound: backwards
            zi[i] += hi_i
            out.append((zi, hi_i))
        return out

    def evaluate(points):
        todo = [z for z in points if tuple(z) not in cache]
        uniq = list({tuple(z): z for z in todo}.values())
        if uniq:
            for z, res in zip(uniq, runner.run([sets_of(z) for z in uniq])):
                cache[tuple(z)] = {"r": residual(res["series"]), "series": res["series"]}
        return [cache[tuple(z)] for z in points]

    def fun(z):
        z = np.asarray(z, float)
        # speculative: the Jacobian's columns at z, in the same parallel round
        evaluate([z] + [zi for zi, _h in steps(z)])
        r = cache[tuple(z)]["r"]
        c = 0.5 * float(r @ r)
        state["best"] = min(state["best"], c)
        _progress(progress, f"calibrate: {runner.runs} runs, cost {c:.6g} (best "
                            f"{state['best']:.6g}), {time.perf_counter() - t_wall:.1f} s")
        return r

    def jac(z):
        z = np.asarray(z, float)
        st = steps(z)
        res = evaluate([z] + [zi for zi, _h in st])
        r0 = res[0]["r"]
        return np.column_stack([(rr["r"] - r0) / h for rr, (_zi, h) in zip(res[1:], st)])

    try:
        r_before = fun(z0)
        series_before = cache[tuple(z0)]["series"]
        sol = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf", x_scale=1.0,
                            ftol=1e-3, xtol=1e-3, gtol=1e-8, max_nfev=max_iterations)
        z = np.asarray(sol.x, float)
        r_after = cache[tuple(z)]["r"] if tuple(z) in cache else fun(z)
        series_after = cache[tuple(z)]["series"]
        J = jac(z)
    finally:
        runner.close()
        if progress is not None:
            progress.write("\r\033[K")
            progress.flush()
    dof = max(m - p, 1)
    s2 = float(r_after @ r_after) / dof
    try:
        cov_z = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        cov_z = np.full((p, p), np.nan)
    cov = cov_z * np.outer(scale, scale)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.full((p, p), np.nan)
    values = z * scale
    estimates = {}
    for i, f in enumerate(fit):
        estimates[f.key] = {"value": float(values[i]), "initial": f.initial,
                            "ci95": [float(values[i] - Z95 * sd[i]), float(values[i] + Z95 * sd[i])],
                            "std": float(sd[i]), "unit": f.unit,
                            "bounds": [f.lo if math.isfinite(f.lo) else None,
                                       f.hi if math.isfinite(f.hi) else None]}
    stats = {}
    for n in sig:
        if n not in field:
            continue
        tf, yf = field[n]
        topic = sig[n].true_topic or sig[n].topic
        entry = {"unit": sig[n].unit, "fitted": n in names,
                 "sigma": sig_of.get(n)}
        for label, ser in (("before", series_before), ("after", series_after)):
            if topic in ser:
                tt, yt = ser[topic]
                entry[label] = error_stats(tf, yf, tt, yt)
        stats[n] = entry
    if alignment.get("quality") is None:
        a = spec.align_signal or spec.signals[0].name
        if a in field:
            tt_topic = sig[a].true_topic or sig[a].topic
            if tt_topic in series_before:
                alignment["quality"] = quality_of({"field": field[a],
                                                   "measured": series_before[tt_topic]})
    report = {
        "graph": rg["spec"].name, "field_bag": field_bag, "mode": rg["mode"],
        "fit": [f.key for f in fit], "signals_fitted": names,
        "estimates": estimates,
        "cost_before": 0.5 * float(r_before @ r_before), "cost_after": 0.5 * float(r_after @ r_after),
        "residuals": m, "s2": s2,
        "correlation": {f.key: {g.key: (None if not math.isfinite(corr[i, j]) else float(corr[i, j]))
                                for j, g in enumerate(fit)} for i, f in enumerate(fit)},
        "runs": runner.runs, "cpu_time_s": runner.cpu_s, "iterations": int(sol.nfev),
        "optimizer": {"status": int(sol.status), "message": str(sol.message), "nfev": int(sol.nfev),
                      "njev": int(sol.njev or 0), "diff_step": diff_step, "workers": runner.workers},
        "offset_s": start, "alignment": alignment, "duration_s": dur,
        "signals": stats, "notes": rg["notes"],
    }
    # the params file the twin reads with --params
    import yaml
    tree: Dict[str, dict] = {}
    for f, v in zip(fit, values):
        node = tree.setdefault(f.node, {"ros__parameters": {}})["ros__parameters"]
        *heads, last = f.name.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = float(v)
    ypath = os.path.join(out_dir, "calibrated.yaml")
    with open(ypath, "w", encoding="utf-8") as fh:
        for line in yaml_header:
            fh.write(f"# {line}\n")
        for f in fit:
            e = estimates[f.key]
            fh.write(f"# {f.key}: {e['value']:.6g} (95 % CI {e['ci95'][0]:.6g} .. "
                     f"{e['ci95'][1]:.6g}; before {f.initial:.6g}) {f.unit}\n")
        yaml.safe_dump(tree, fh, sort_keys=False)
    report["calibrated_params"] = ypath
    report["plots"] = {}
    if plots:
        for n, entry in stats.items():
            topic = sig[n].true_topic or sig[n].topic
            if topic in series_before and topic in series_after:
                report["plots"][n] = _plot(n, sig[n], entry, field[n], series_before[topic],
                                           series_after[topic],
                                           os.path.join(out_dir, f"calib_{n}.png"))
    report["wall_time_s"] = time.perf_counter() - t_wall
    with open(os.path.join(out_dir, "calibration.json"), "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2, default=str)
        fh.write("\n")
    return report


def _plot(name, signal, entry, field, before, after, path) -> str:
    """Before/after overlay: field, twin before and after the fit (top); errors (bottom)."""
    from .replay import error_curve, finish_overlay, overlay_figure
    fig, a1, a2 = overlay_figure()
    tf, yf = field
    unit = signal.unit
    a1.plot(tf, yf, color="tab:green", lw=1.0, label="field")
    for label, twin, style in (("before", before, dict(color="tab:red", lw=0.9, ls="--")),
                               ("after", after, dict(color="tab:blue", lw=1.2))):
        a1.plot(*twin, label=f"twin {label} calibration", **style)
        st = entry.get(label) or {}
        error_curve(a2, field, twin, style,
                    f"{label}: RMS {st.get('rms', float('nan')):.4g} {unit}")
    return finish_overlay(fig, a1, a2, f"{signal.label or name} [{unit}]", f"twin - field [{unit}]",
                          "time t [s] (twin clock)",
                          f"{signal.label or name}: field vs twin, before and after calibration",
                          path)
