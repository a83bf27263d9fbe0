"""Calibration of twin parameters on a field run: weighted least squares on the replay errors.

    report = calibrate("aeromovel", "runs/field1", "runs/cal1",
                       ["aeromovel_plant.vehicle.mass_kg", "aeromovel_plant.valves.vp_k_qm"],
                       spec=compare.replay_spec(), sigmas=compare.noise_sigmas)

The model
---------
The twin is the replay graph (``twin_runtime.field.replay.replay_graph``: with field commands the
command source is replaced by the ``field_player``), run on the local backend without recording
(listeners keep the compared topics). For the fitted parameters theta (``--fit KEY``, KEY written
as in ``--set``: ``node.dotted.name``), the residuals are, for every fitted signal s and every
field sample time t_k inside the twin's run,

    r_sk(theta) = w_sk (y_twin,s(t_k; theta) - y_field,s(t_k)) / sigma_s

(twin: its true value, e.g. ``/aeromovel/vehicle/position``, linearly interpolated; sigma_s: the
sensor noise of s, ``sigmas``: for the Aeromovel the encoder's quantisation pulse/sqrt(12) and the
pressure sensors' ``pressure_noise_std_pa``; w_sk: 1, or for a ``quantised_signals`` signal
1/sqrt(k) in a run of k equal readings (:func:`run_weights`), times 1/sqrt(tau_s) once the
residuals' integrated autocorrelation time tau_s (:func:`integrated_time`) is above
:data:`TAU_REWEIGHT`). The variables are z = theta / theta_0 (theta_0: the start, or for a start
at 0 the typical range's larger end), inside a search box (:func:`search_box`: ``--bounds`` or
theta_0 / 4 .. theta_0 x 4 inside the declared range).

An ``observation`` maps the twin's true values to what the sensors read (offsets, scales): the
keys of its nodes act on the readings, not on the run (their derivatives cost no run). A key
``node.name[i]`` fits one element of a table parameter (the table set whole in each run), and
``smooth`` appends the second differences of a table's fitted elements over a prior standard
deviation (T1) to the residuals: a roughness penalty in the residuals' chi^2 units.

The search
----------
(1) One batch: the start, its forward-difference Jacobian (a key that a 10 % change moves by
chi^2 < 1 is not excited by the run: an error) and a scrambled Sobol design in the box
(:func:`_design`, log-uniform for positive keys). (2) ``polish`` local fits in parallel from the
best distinct points: ``scipy.optimize.least_squares`` (trf), forward differences with the
relative step ``diff_step`` (5e-3: the plant's adaptive solver has a fixed tolerance, so the
run-to-run noise of the residuals is ~1e-6 relative), stopped at the noise level: the
Gauss-Newton step left below :data:`STEP_SD_MAX` standard deviations (:func:`gauss_newton_step`)
or a chi^2 change below :data:`FTOL_CHI2`; while the best ends above the noise (s^2 above
:data:`RESTART_S2`: a local minimum), up to :data:`RESTART_ROUNDS` more rounds of ``polish`` fits
from the next best distinct design points (:func:`_distinct`). (3) The best one is the estimate. Every batch runs on
the sweep engine (``twin_runtime.sweep.engine.iter_rows(..., fn=_task)``: serial, its process pool,
or Dask); a task carries the whole problem (:class:`_Problem`, picklable).

Trust and uncertainty
---------------------
Per signal: residual RMS per reading over sigma, lag-1 autocorrelation, Ljung-Box (white-noise
signals only). ``fit_ok`` is false (one ``warning`` naming each problem) for an RMS above
:data:`RMS_MAX`, non-white residuals (p < :data:`WHITE_P_MIN`), a pair correlated beyond
:data:`CORR_MAX` with a wide interval (:data:`IDENT_REL_MAX`) or a near-singular J^T J
(unidentifiable keys get no interval), no convergence, an estimate on the box's edge, or another
start ending as well elsewhere. The covariance is the sandwich A^-1 B A^-1 (A = J^T J) with a
Newey-West long-run covariance B of the scores per signal (:func:`hac_covariance`), or, for a
signal whose error covariance Sigma_e the observation knows (the encoder's rounding over its
phase), B = (W J)^T Sigma_e (W J) (:func:`known_scores_cov`); 95 % interval theta +- 1.96 sd;
``profile``: the profile-likelihood interval of one key (:func:`_profile`).
"""
from __future__ import annotations

import json
import math
import os
import re
import time
from dataclasses import dataclass, replace
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from ..backends.local import NULL_STREAM
from ..bag.reader import read_topics
from ..params import ParameterError, type_word
from .replay import ReplayError, ReplaySpec, replay_graph

__all__ = ["FitParam", "CalibrationError", "resolve_fit", "run_twin", "calibrate",
           "DEFAULT_DIFF_STEP", "autocorrelation", "ljung_box", "hac_covariance", "hac_bandwidth",
           "search_box", "RMS_MAX", "WHITE_P_MIN", "CORR_MAX", "known_scores_cov",
           "speed_offset_hint", "SPEED_ALIGN_S_PER_PERCENT"]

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
    #: element of an array parameter (a table: ``node.name[i]``), else None
    index: Optional[int] = None
    #: the declared ``typical`` range (the scale of a parameter that starts at 0)
    typical: Optional[tuple] = None

    @property
    def base_key(self) -> str:
        """The parameter's key without the element index (``node.name``)."""
        return f"{self.node}.{self.name}"

    @property
    def natural_scale(self) -> float:
        """|theta_0|, or for a start at 0 the larger end of the typical range (an offset), or 1."""
        if self.initial != 0:
            return abs(self.initial)
        if self.typical:
            return max(abs(float(v)) for v in self.typical) or 1.0
        return 1.0


def resolve_fit(gspec, keys: Sequence[str], params_files=(), sets=(), removed=()):
    """Build the (replay) graph once and check every ``--fit KEY``: returns ([FitParam], built).

    A key is fittable when it names a node of the graph that declares it as a float parameter with
    a ``twin_spec`` range, or an element ``node.name[i]`` of such an array parameter (a table).
    Raises CalibrationError (one line, naming the key) otherwise: no dot, a value given, a
    duplicate, unknown node or parameter, not a float, an element of a scalar or outside the
    table, no declared range, or a node that the field commands replace."""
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
    built = build_local(gspec, params_files=params_files, sets=sets, log_stream=NULL_STREAM,
                        log_level="FATAL", with_summary=False)
    g = built.graph
    out = []
    for k in keys:
        node, name = k.split(".", 1)
        node = node.lstrip("/")
        index = None
        elem = _ELEMENT.match(name)
        if elem:
            name, index = elem.group(1), int(elem.group(2))
        if node not in g.nodes:
            raise CalibrationError(f"--fit {k}: unknown key: no node '{node}' in graph "
                                   f"'{gspec.name}' (nodes: {', '.join(sorted(g.nodes))})")
        handle = g.nodes[node]
        try:
            value = handle.get_parameter(name).value
        except ParameterError:
            raise CalibrationError(f"--fit {k}: unknown key: node '{node}' has no parameter "
                                   f"'{name}'") from None
        if index is not None:
            if not isinstance(value, (list, tuple)):
                raise CalibrationError(f"--fit {k}: '{name}' is not a table ({type_word(value)}): "
                                       f"fit it as {node}.{name}")
            if index >= len(value):
                raise CalibrationError(f"--fit {k}: the table has {len(value)} element(s) "
                                       f"(indices 0 .. {len(value) - 1})")
            value = value[index]
        if isinstance(value, bool) or not isinstance(value, float):
            raise CalibrationError(f"--fit {k}: not a float parameter ({type_word(value)}, "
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
        out.append(FitParam(k, node, name, float(value), lo, hi, md.get("unit", ""), index,
                            tuple(md["typical"]) if md.get("typical") else None))
    return out, built


#: ``name[i]``: element i of a table parameter
_ELEMENT = re.compile(r"^(.+)\[(\d+)\]$")


# --------------------------------------------------------------------------- one twin run

def run_twin(task: dict) -> dict:
    """One run of the replay graph with ``task["sets"]``; {topic: (t_s, values)} of
    ``task["topics"]``. Pure (picklable task in, arrays out): runs in a worker process."""
    from .generate import collect_run
    c0 = time.process_time()
    _built, cols = collect_run(task["spec"], list(task["topics"]),
                               params_files=task["params_files"], sets=task["sets"],
                               duration_s=task["duration_s"], log_level="FATAL",
                               with_summary=False)
    return {"series": {t: (ts / 1e9, np.asarray(vs, float)) for t, (ts, vs) in cols.items()},
            "cpu_s": time.process_time() - c0}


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


def with_tables(fitted, start_tables):
    """``fitted`` [(FitParam, value)] -> ([(scalar FitParam, value)], {``node.name``: the table
    whole}): each table of ``start_tables`` {``node.name``: its value in the fit's runs} with its
    fitted elements replaced, as a run and ``calibrated.yaml`` set it."""
    scalars, tables = [], {k: [float(v) for v in t] for k, t in start_tables.items()}
    for f, v in fitted:
        if f.index is None:
            scalars.append((f, float(v)))
        else:
            tables[f.base_key][f.index] = float(v)
    return scalars, tables


def calibrated_params(fit, values, start_tables, output_sets=()) -> dict:
    """The tree of ``calibrated.yaml``: the ``output_sets`` (``node.key=value``), then each fitted
    value over them; a table with fitted elements whole (:func:`with_tables`), as ``--params``
    sets it."""
    from ..params import parse_set, unflatten
    flat = {}
    for text in output_sets:
        node, key, value = parse_set(text)
        flat[f"{node}.ros__parameters.{key}"] = value
    scalars, tables = with_tables(zip(fit, values), start_tables)
    for f, v in scalars:
        flat[f"{f.node}.ros__parameters.{f.name}"] = v
    for k, t in tables.items():
        node, name = k.split(".", 1)
        flat[f"{node}.ros__parameters.{name}"] = t
    return unflatten(flat)


# --------------------------------------------------------------------------- the problem

class _Problem:
    """The weighted residuals of one calibration as a function of z = theta / theta_0 (picklable:
    it travels to the engine's workers). ``fixed`` {index: z} holds parameters at a value (the
    profile likelihood).

    ``observation`` (see :func:`calibrate`): the fitted keys of its ``nodes`` act on the readings,
    not on the run: the twin is run with the other keys only (a run is cached by their values, so
    the derivative by an offset costs no run) and ``observation.read`` maps the twin's series to
    the readings at ``obs_values``. ``arrays`` {``node.name``: the table's start value}: the tables
    with fitted elements, set whole in each run. ``smooth`` [(indices, sd)]: the second
    differences of the theta of those fitted keys, each over sd, appended to the residuals (a
    roughness penalty; :func:`calibrate`)."""

    def __init__(self, base, fit, scale, lo, hi, names, masks, sig_of, topic_of, diff_step,
                 observation=None, obs_values=None, arrays=None, smooth=()):
        self.base, self.fit, self.scale = base, list(fit), np.asarray(scale, float)
        self.keys = [f.key for f in self.fit]
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.names, self.masks, self.sig_of, self.topic_of = list(names), masks, sig_of, topic_of
        self.diff_step = float(diff_step)
        self.observation = observation
        self.obs_values = dict(obs_values or {})
        obs_nodes = set(getattr(observation, "nodes", ()))
        self.obs_idx = [i for i, f in enumerate(self.fit) if f.node in obs_nodes]
        self.run_idx = [i for i in range(len(self.fit)) if i not in self.obs_idx]
        self.arrays = {k: list(v) for k, v in (arrays or {}).items()}
        self.smooth = [(tuple(ix), float(sd)) for ix, sd in smooth]
        #: {signal: w}: 1 / sqrt(its residuals' integrated autocorrelation time) once measured
        self.weights: Dict[str, float] = {}
        #: {signal: per-sample weights}: a quantised signal's reading repeated k times (the
        #: vehicle standing: the encoder count does not change) is one reading, 1 / sqrt(k) each
        self.run_weights: Dict[str, np.ndarray] = {}
        self.runs = 0
        self.cpu_s = 0.0
        self._cache: Dict[tuple, np.ndarray] = {}
        self._series: Dict[tuple, dict] = {}

    @property
    def n_penalty(self) -> int:
        """Rows of the roughness penalty at the end of the residuals."""
        return sum(max(len(ix) - 2, 0) for ix, _sd in self.smooth)

    def sets_of(self, z) -> List[str]:
        """The ``--set``s of one run: the fitted keys that act on the run (tables whole)."""
        from ..sweep.spec import format_set
        scalars, tables = with_tables(((self.fit[i], z[i] * self.scale[i]) for i in self.run_idx),
                                      self.arrays)
        return [format_set(f.key, v) for f, v in scalars] + [format_set(k, t) for k, t in tables.items()]

    def readings_values(self, z) -> dict:
        """{``node.name``: value} of the observation's parameters at z."""
        vals = dict(self.obs_values)
        for i in self.obs_idx:
            vals[self.fit[i].key] = float(z[i] * self.scale[i])
        return vals

    def observed(self, series, z):
        """The twin's series as the sensors read them at z (``observation.read``)."""
        if self.observation is None:
            return series
        vals = self.readings_values(z)
        out = dict(series)
        for n, topic in self.topic_of.items():
            if topic in series:
                tt, yt = series[topic]
                out[topic] = (tt, self.observation.read(n, yt, vals))
        return out

    def weight_vector(self, n) -> np.ndarray:
        """The weight of each residual of signal n (1 / sigma, the correlation and run weights)."""
        w = np.full(self.masks[n][0].size, self.weights.get(n, 1.0) / self.sig_of[n])
        return w * self.run_weights[n] if n in self.run_weights else w

    def residual(self, series, z) -> np.ndarray:
        series = self.observed(series, z)
        parts = []
        for n in self.names:
            tt, yt = series[self.topic_of[n]]
            tf, yf = self.masks[n]
            parts.append((np.interp(tf, tt, yt) - yf) * self.weight_vector(n))
        theta = np.asarray(z, float) * self.scale
        for ix, sd in self.smooth:                       # (T1) second differences / sd
            t = theta[list(ix)]
            parts.append((t[:-2] - 2.0 * t[1:-1] + t[2:]) / sd)
        return np.concatenate(parts)

    def evaluate(self, z, keep_series: bool = False):
        """(r, series as read or None) at z (cached: the same run keys, the same run; the last
        few runs' series are kept, the residuals of every z)."""
        key = tuple(float(v) for v in z)
        run_key = tuple(key[i] for i in self.run_idx)
        r = self._cache.get(key)
        series = self._series.get(run_key)
        if series is None and (r is None or keep_series):
            res = run_twin(dict(self.base, sets=list(self.base["sets"]) + self.sets_of(z)))
            self.runs += 1
            self.cpu_s += res["cpu_s"]
            series = res["series"]
            self._series[run_key] = series
            while len(self._series) > len(self.fit) + 4:     # a Jacobian's runs, and a few
                self._series.pop(next(iter(self._series)))
        if r is None:
            r = self.residual(series, z)
            self._cache[key] = r
        return r, (self.observed(series, z) if keep_series else None)

    def steps(self, z, free):
        """Forward-difference points for the free parameters (backwards at the upper bound)."""
        h = self.diff_step * np.maximum(1.0, np.abs(z))
        out = []
        for i in free:
            zi = np.array(z, float)
            hi_i = h[i] if z[i] + h[i] <= self.hi[i] else -h[i]
            zi[i] += hi_i
            out.append((zi, hi_i))
        return out

    def jacobian(self, z, free) -> np.ndarray:
        r0 = self.evaluate(z)[0]
        return np.column_stack([(self.evaluate(zi)[0] - r0) / h for zi, h in self.steps(z, free)])

    def local_fit(self, z0, fixed=None, ftol=1e-8, max_nfev=30) -> dict:
        """Serial trf from z0 with ``fixed`` {index: z} held; the Jacobian (every parameter) at the
        solution; scipy's termination reason."""
        from scipy.optimize import least_squares
        fixed = dict(fixed or {})
        p = len(self.keys)
        free = [i for i in range(p) if i not in fixed]
        z0 = np.array(z0, float)
        for i, v in fixed.items():
            z0[i] = v

        def full(y):
            z = z0.copy()
            z[free] = y
            return z

        if not free:
            r = self.evaluate(z0)[0]
            return {"z": z0, "r": r, "cost": 0.5 * float(r @ r), "ls_status": 1, "nfev": 1,
                    "njev": 0, "message": "no free parameter: the cost at the fixed values"}
        y0 = np.clip(z0[free], self.lo[free], self.hi[free])
        last = {"nfev": 0, "njev": 0}

        def fun(y):
            last["nfev"] += 1
            return self.evaluate(full(y))[0]

        def jac(y):
            """The Jacobian at each new iterate (scipy's trf asks for it once per accepted step),
            and the stop once the Gauss-Newton step left is below STEP_SD_MAX standard
            deviations: at the noise level (scipy < 1.16 has no callback to do it in)."""
            last["njev"] += 1
            z = full(np.asarray(y, float))
            J = self.jacobian(z, free)
            last["step_sd"] = gauss_newton_step(J, self.evaluate(z)[0])
            if last["step_sd"] < STEP_SD_MAX:
                raise _AtNoise(np.array(y, float))
            return J

        try:
            sol = least_squares(fun, y0, jac=jac, bounds=(self.lo[free], self.hi[free]),
                                method="trf", x_scale=1.0, ftol=ftol, xtol=1e-12, gtol=1e-12,
                                max_nfev=max_nfev)
            y, status, msg = sol.x, int(sol.status), str(sol.message)
        except _AtNoise as stop:
            y, status = stop.y, -2
            msg = (f"the Gauss-Newton step left is {last['step_sd']:.2g} standard deviations "
                   f"(< {STEP_SD_MAX:g}): at the noise level")
        z = full(y)
        r = self.evaluate(z)[0]
        return {"z": z, "r": r, "cost": 0.5 * float(r @ r), "ls_status": status,
                "nfev": last["nfev"], "njev": last["njev"], "message": msg}


class _AtNoise(Exception):
    """A local fit reached the noise level at the iterate ``y`` (``_Problem.local_fit``)."""

    def __init__(self, y):
        super().__init__("at the noise level")
        self.y = y


def gauss_newton_step(J: np.ndarray, r: np.ndarray) -> float:
    """The largest |Gauss-Newton step| left at a point, in standard deviations of the estimate
    (s^2 (J^T J)^-1 with independent residuals: the smallest, so the strictest): the fit is at
    the noise level when it is small (the remaining error a fraction of the uncertainty)."""
    m, p = J.shape
    try:
        step = np.linalg.lstsq(J, -r, rcond=None)[0]
        s2 = float(r @ r) / max(m - p, 1)
        sd = np.sqrt(np.clip(np.diag(np.linalg.pinv(J.T @ J)) * s2, 1e-300, None))
    except np.linalg.LinAlgError:
        return float("inf")
    return float(np.max(np.abs(step) / sd))


#: the speed alignment's bias on a 240 s round trip per 1 % of vehicle mass the twin lacks
#: [s/%] (docs/replay.md "Time alignment": 1.70 .. 1.85 s at -/+8 %, 3.5 s at +15 %)
SPEED_ALIGN_S_PER_PERCENT = 0.22


def speed_offset_hint(offset_s: float) -> str:
    """The calibration problem said when the fit fails and the clock offset came from the speed
    (``speed_xcorr``: no commands in the log): the offset is biased by the very mismatch the fit
    is to find, so the fit cannot be trusted until the offset is known."""
    return (f"the clock offset {offset_s:g} s was estimated from the speed (speed_xcorr: the log "
            "has no commands), which a twin unlike the line biases (about "
            f"{SPEED_ALIGN_S_PER_PERCENT:g} s per 1 % of vehicle mass on a round trip): give "
            "--start S (the field time of the run's first command) or log the commands")


def _task(task: dict) -> dict:
    """One unit of work on the sweep engine's pool (``twin_runtime.sweep.engine``, ``fn=``):
    ``kind`` ``cost`` (the residuals at ``z``) or ``fit`` (a local least-squares fit from ``z``,
    ``fixed`` held; with ``jacobian`` the full Jacobian and the series at the solution)."""
    prob: _Problem = task["problem"]
    prob.runs, prob.cpu_s, prob._cache, prob._series = 0, 0.0, {}, {}
    out = {"run": task["run"], "status": "ok"}
    if task["kind"] == "cost":
        r, series = prob.evaluate(np.asarray(task["z"], float), task.get("series", False))
        out.update({"z": np.asarray(task["z"], float), "r": r, "series": series})
    else:
        fit = prob.local_fit(task["z"], task.get("fixed"), task["ftol"], task["max_nfev"])
        out.update(fit)
        if task.get("jacobian"):
            out["J"] = prob.jacobian(fit["z"], list(range(len(prob.keys))))
            out["series"] = prob.evaluate(fit["z"], keep_series=True)[1]
    out["runs"], out["cpu_s"] = prob.runs, prob.cpu_s
    return out


class _Engine:
    """Batches of tasks on the sweep engine (``serial``, ``local`` process pool, ``dask``)."""

    def __init__(self, engine: str, workers: int, scheduler: Optional[str], warm: tuple):
        self.engine, self.workers, self.scheduler, self.warm = engine, workers, scheduler, warm
        self.runs = 0
        self.cpu_s = 0.0
        self.batches = 0

    def map(self, tasks: List[dict]) -> List[dict]:
        from ..sweep.engine import iter_rows
        for k, t in enumerate(tasks):
            t.setdefault("run", k)
            t.setdefault("seed", 0)
        workers = 1 if self.engine == "serial" else min(self.workers, max(len(tasks), 1))
        engine = "serial" if workers == 1 and self.engine == "local" else self.engine
        rows = {row["run"]: row for row in iter_rows(
            tasks, engine, workers=workers, warm=self.warm, scheduler=self.scheduler, fn=_task)}
        self.batches += 1
        out = []
        for t in tasks:
            row = rows[t["run"]]
            if row.get("status") != "ok":
                raise CalibrationError(f"a twin run of the calibration failed: "
                                       f"{row.get('error', 'no result')}")
            self.runs += row["runs"]
            self.cpu_s += row["cpu_s"]
            out.append(row)
        return out


# --------------------------------------------------------------------------- statistics

def autocorrelation(r: np.ndarray, max_lag: int) -> np.ndarray:
    """rho_k, k = 0 .. max_lag, of a series about its mean (FFT; rho_0 = 1; zeros for a
    constant series)."""
    r = np.asarray(r, float) - float(np.mean(r))
    n = r.size
    f = np.fft.rfft(r, 2 * n)
    acov = np.fft.irfft(f * np.conj(f))[:max_lag + 1] / n
    return acov / acov[0] if acov[0] > 0 else np.zeros(max_lag + 1)


def ljung_box(r: np.ndarray, lags: int = 20):
    """(Q, p) of the Ljung-Box test of whiteness over ``lags`` lags: Q = n (n + 2) sum rho_k^2 /
    (n - k) ~ chi^2(lags) for white residuals (Ljung & Box 1978)."""
    from scipy.stats import chi2
    n = r.size
    h = min(lags, n - 2)
    if h < 1:
        return float("nan"), float("nan")
    rho = autocorrelation(r, h)[1:]
    q = float(n * (n + 2) * np.sum(rho ** 2 / (n - np.arange(1, h + 1))))
    return q, float(chi2.sf(q, h))


def run_weights(y: np.ndarray) -> np.ndarray:
    """1 / sqrt(k) for each sample of a run of k equal consecutive values: the run's weights
    squared sum to 1, one reading's worth (a quantised sensor repeating its reading while the
    quantity stands still says it once; its rounding error is the same in every repeat)."""
    y = np.asarray(y)
    if y.size == 0:
        return np.ones(0)
    change = np.concatenate([[True], y[1:] != y[:-1]])
    run_id = np.cumsum(change) - 1
    lengths = np.bincount(run_id)
    return 1.0 / np.sqrt(lengths[run_id].astype(float))


def integrated_time(r: np.ndarray) -> float:
    """The integrated autocorrelation time tau = 1 + 2 sum_{k=1}^{K} rho_k of a series, with
    Sokal's automatic window (the smallest K >= 5 tau_K); n / tau is its effective sample size."""
    n = r.size
    if n < 8:
        return 1.0
    rho = autocorrelation(r, n // 2)
    tau_k = 1.0 + 2.0 * np.cumsum(rho[1:])
    ks = np.arange(1, tau_k.size + 1)
    ok = np.nonzero(ks >= 5.0 * tau_k)[0]
    return float(tau_k[ok[0]] if ok.size else tau_k[-1])


def hac_bandwidth(r: np.ndarray) -> int:
    """The Bartlett bandwidth L of one signal's residuals: twice the first lag at which their
    autocorrelation falls inside the white-noise band 2 / sqrt(n) (at most n / 4)."""
    n = r.size
    if n < 8:
        return 0
    cap = max(n // 4, 1)
    rho = autocorrelation(r, cap)
    band = 2.0 / math.sqrt(n)
    below = np.nonzero(rho[1:] < band)[0]
    k0 = int(below[0]) + 1 if below.size else cap
    return int(min(cap, 2 * k0))


def hac_covariance(J: np.ndarray, r: np.ndarray, segments: Sequence[slice],
                   known: Optional[Dict[int, np.ndarray]] = None):
    """The covariance of the least-squares estimate with correlated residuals: the sandwich
    A^-1 B A^-1 (A = J^T J, every row: a roughness penalty's too) with B the Newey-West (Bartlett
    kernel) long-run covariance of the scores g_t = J_t r_t, summed over the signals
    (``segments``; independent of each other), each with its own bandwidth
    (:func:`hac_bandwidth`), or for a segment in ``known`` {segment index: B_k} the B_k given
    (a signal whose error covariance is known: J_k^T W Sigma_e W J_k, :func:`known_scores_cov`).
    Returns (cov, {segment index: L, None for a known one})."""
    A = J.T @ J
    p = J.shape[1]
    B = np.zeros((p, p))
    bands = {}
    known = known or {}
    for k, seg in enumerate(segments):
        if k in known:
            B += known[k]
            bands[k] = None
            continue
        g = J[seg] * r[seg][:, None]
        L = hac_bandwidth(r[seg])
        bands[k] = L
        Bk = g.T @ g
        for lag in range(1, L + 1):
            w = 1.0 - lag / (L + 1.0)
            G = g[lag:].T @ g[:-lag]
            Bk += w * (G + G.T)
        B += Bk
    Ai = np.linalg.pinv(A)
    return Ai @ B @ Ai, bands


def known_scores_cov(J_seg: np.ndarray, w: np.ndarray, sigma_e: np.ndarray) -> np.ndarray:
    """B_k = (W J_k)^T Sigma_e (W J_k) of one signal whose measurement errors e have the known
    covariance ``sigma_e`` (its units^2): its residuals are r = w (y_twin - y_field), so
    theta_hat - theta = -A^-1 J^T r carries -A^-1 J_k^T W e of the errors (J_k holds w once)."""
    g = J_seg * np.asarray(w, float)[:, None]
    return g.T @ np.asarray(sigma_e, float) @ g


# --------------------------------------------------------------------------- search box

def search_box(f: FitParam, factor: float, given=None):
    """(lo, hi) of one parameter's search: ``given`` (``--bounds``), else theta_0 / factor ..
    theta_0 x factor for a positive parameter (theta_0 +- (factor - 1) |theta_0| otherwise; a
    start at 0: +- (factor - 1) x the typical range's larger end), inside its declared range."""
    if given is not None:
        lo, hi = given
    elif f.initial > 0 and f.lo >= 0:
        lo, hi = f.initial / factor, f.initial * factor
    else:
        w = (factor - 1.0) * max(abs(f.initial), f.natural_scale)
        lo, hi = f.initial - w, f.initial + w
    return max(lo, f.lo), min(hi, f.hi)


def _parse_bounds(bounds, fit: Sequence[FitParam]):
    """{key: (lo, hi)} of ``--bounds KEY=LO:HI``; CalibrationError (one line) for a key not
    fitted, not two numbers, lo >= hi, outside the declared range, or excluding the start."""
    by_key = {f.key: f for f in fit}
    out = {}
    for b in bounds or ():
        key, sep, rng = str(b).partition("=")
        lo_t, sep2, hi_t = rng.partition(":")
        if not sep or not sep2:
            raise CalibrationError(f"--bounds {b}: expected KEY=LO:HI (e.g. "
                                   "aeromovel_plant.vehicle.mass_kg=8000:14000)")
        if key not in by_key:
            raise CalibrationError(f"--bounds {b}: '{key}' is not a fitted key (--fit "
                                   f"{' '.join(by_key)})")
        try:
            lo, hi = float(lo_t), float(hi_t)
        except ValueError:
            raise CalibrationError(f"--bounds {b}: LO and HI must be numbers") from None
        f = by_key[key]
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise CalibrationError(f"--bounds {b}: accepted finite LO < HI")
        if lo < f.lo or hi > f.hi:
            raise CalibrationError(f"--bounds {b}: outside the parameter's declared range "
                                   f"({f.lo:g} .. {f.hi:g} {f.unit})")
        if not lo < f.initial < hi:
            raise CalibrationError(f"--bounds {b}: the start value {f.initial:g} {f.unit} is not "
                                   f"inside {lo:g} .. {hi:g}: give a start inside (--set "
                                   f"{key}=...) or other bounds")
        out[key] = (lo, hi)
    return out


def _distinct(cand, chosen, n: int) -> list:
    """Up to n of ``cand`` [(cost, z)] (sorted by cost), in order, each more than 5 % (in log)
    from every point of ``chosen`` and from each other: the starts of a round of local fits."""
    out = []
    for c, z in cand:
        if all(np.max(np.abs(np.log(np.abs(z) + 1e-300) - np.log(np.abs(q) + 1e-300))) > 0.05
               for _c, q in list(chosen) + out):
            out.append((c, z))
        if len(out) >= n:
            break
    return out


def _design(p: int, n: int, seed: int) -> np.ndarray:
    """n points of a scrambled Sobol sequence in [0, 1)^p (scipy.stats.qmc; n a power of 2)."""
    from scipy.stats import qmc
    m = max(int(math.ceil(math.log2(max(n, 1)))), 0)
    return qmc.Sobol(d=p, scramble=True, seed=seed).random_base2(m)


# --------------------------------------------------------------------------- thresholds
#: a signal whose residual RMS is above this many sensor sigmas is not explained by the model
RMS_MAX = 2.0
#: Ljung-Box p-value below which white-noise residuals are not white (model error)
WHITE_P_MIN = 1e-4
#: whiteness is tested only where the residuals reach the noise (RMS / sigma above this): below it
#: (a noise-free log) they are numerics, not noise
WHITE_RMS_MIN = 0.5
#: |correlation| above this: the two parameters are not identified separately
CORR_MAX = 0.95
#: ... and one of the two is not pinned down: its 95 % half-width above this fraction of its
#: value (a correlation of 0.998 with 0.02 % intervals is a narrow valley the data still fix)
IDENT_REL_MAX = 0.10
#: a signal's residuals with an integrated autocorrelation time above this are down-weighted
#: (1 / sqrt(tau)) and the fit polished once more
TAU_REWEIGHT = 2.0
#: condition number of the scaled J^T J above this: near-singular
COND_MAX = 1e10
#: chi^2 change below this for a 10 % change of a parameter at the start: the run does not excite it
EXCITE_CHI2_MIN = 1.0
#: the trf stopping rule from the noise: stop when one step changes chi^2 by less than this
FTOL_CHI2 = 0.1
#: ... or when the Gauss-Newton step left is below this many standard deviations of the
#: estimate (the cost itself has a numerical floor: the adaptive solver's 1e-6 relative
#: run-to-run noise moves chi^2 by ~10 on a round trip, so ftol alone may never be met)
STEP_SD_MAX = 0.1
#: the best local fit's s^2 = chi^2 / (m - p) above this (RMS_MAX^2: the residuals above twice the
#: noise): it ended in a local minimum, and ``polish`` more local fits start from the next best
#: distinct design points ...
RESTART_S2 = RMS_MAX ** 2
#: ... at most this many times (measured: on a round trip with a buffer impact, local fits from
#: the start and the 16 design points: 11 ended at 9e3 x the noise's chi^2, 3 on the box's edge,
#: 3 at the truth, the third-best start the first of them)
RESTART_ROUNDS = 2


def calibrate(graph, field_bag, out_dir, fit_keys: Sequence[str], params_files: Sequence[str] = (),
              sets: Sequence[str] = (), *, spec: ReplaySpec,
              sigmas: Callable[[Callable[[str, str], object]], Dict[str, float]],
              fit_signals: Optional[Sequence[str]] = None, start_s: Optional[float] = None,
              duration_s: Optional[float] = None, workers: int = 2,
              diff_step: float = DEFAULT_DIFF_STEP, max_iterations: int = 30,
              plots: bool = True, progress=None, yaml_header: Sequence[str] = (),
              drop_nodes: Sequence[str] = (), white_signals: Optional[Sequence[str]] = None,
              starts: Optional[int] = None, polish: int = 2, bounds: Sequence[str] = (),
              search_factor: float = 4.0, profile: Optional[str] = None, seed: int = 0,
              engine: str = "local", scheduler: Optional[str] = None,
              fixed_sets: Sequence[str] = (), quantised_signals: Sequence[str] = (),
              observation=None, smooth: Sequence[tuple] = (),
              output_sets: Sequence[str] = ()) -> dict:
    """Fit ``fit_keys`` on ``field_bag`` (a bag with the spec's ``/field/...`` topics); see the
    module docstring. ``sigmas(get)`` -> {signal name: sigma} (``get(node, key)`` reads a resolved
    parameter of the twin); ``fit_signals``: the signals in the residuals (default: every signal
    that ``sigmas`` names and the field bag holds); ``white_signals``: those whose noise is white
    (their residuals are tested for whiteness; default: all); ``workers`` 1 = serial (in this
    process); ``engine`` ``local`` / ``dask`` (``scheduler``) / ``serial``: the sweep engine that
    runs the batches; ``starts``: the space-filling design's size (default 4 x the number of
    parameters, rounded up to a power of 2; 0: no design, a local fit from the start only);
    ``polish``: local fits from the best points; ``bounds`` [``KEY=LO:HI``]: the search box
    (default theta_0 / ``search_factor`` .. theta_0 x ``search_factor`` inside the declared
    range); ``profile``: a fitted key whose profile-likelihood interval is computed;
    ``progress``: a stream for a one-line status (a terminal's stderr), or None;
    ``drop_nodes``: nodes left out of the fit's runs when the field commands drive the twin and
    nothing compared comes from them (the Aeromovel sensors: the fit compares the twin's true
    values); ``fixed_sets``: the ``--set`` keys the replay itself fixes (not fittable).
    ``observation``: what the sensors do to the true values, for a dropped node whose keys are
    fitted (offsets, scales): an object with ``nodes`` (the node names), ``fittable`` (the
    parameter names that act on the readings), ``values(get)`` ->
    {``node.name``: value} (the resolved parameters it reads), ``read(name, y, values)`` -> the
    readings of signal ``name`` at the twin's true values y, and ``error_covariance(name, y,
    y0, values)`` -> the covariance matrix of the field readings' errors at the twin's values y
    (as read, at the field times; y0 its value at t = 0), or None (then Newey-West on the residuals). ``smooth``
    [(keys, sd)]: for fitted keys (a table's elements in knot order, at evenly spaced knots)
    the second differences theta_(i-1) - 2 theta_i + theta_(i+1) over ``sd`` are appended to the
    residuals (T1), a Gaussian prior of standard deviation sd on each in the residuals' chi^2
    units (docs/replay.md, "Fitting the seal table"). ``output_sets``: ``--set``s the caller
    chose for the fit (the seal table's knots) that ``calibrated.yaml`` must carry to mean the
    same twin (:func:`calibrated_params`).

    Writes ``out_dir/calibrated.yaml`` (a params file with the fitted values, for ``--params``),
    ``out_dir/calibration.json`` (the report) and ``out_dir/calib_<signal>.png`` (field, twin
    before and after; errors below). Returns the report."""
    from .align import align_for_replay, quality_of
    from .replay import check_run_length, error_stats
    t_wall = time.perf_counter()
    field_bag = os.path.abspath(os.fspath(field_bag))
    if not fit_keys:
        raise CalibrationError("--fit: give at least one parameter key")
    if engine not in ("local", "dask", "serial"):
        raise CalibrationError(f"engine {engine!r}: accepted local, dask, serial")
    os.makedirs(out_dir, exist_ok=True)
    out_dir = os.path.abspath(out_dir)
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
    fixed_by_replay = {s.split("=", 1)[0] for s in list(spec.command_replay_sets) + list(fixed_sets)}
    for k in fit_keys:
        if k in fixed_by_replay:
            raise CalibrationError(f"--fit {k}: not fittable: the replay fixes it for every run "
                                   "(the field commands are a recording, not a live controller)")
    dropped = [n for n in drop_nodes if rg["mode"] == "field_commands"]
    obs_nodes = set(getattr(observation, "nodes", ()))
    for k in fit_keys:
        node = k.split(".", 1)[0].lstrip("/")
        if node in dropped and node not in obs_nodes:
            raise CalibrationError(f"--fit {k}: not fittable: node '{node}' is not in the fit's "
                                   "runs (the fit compares the twin's true values, which its "
                                   "parameters do not change)")
    fit, built = resolve_fit(rg["spec"], fit_keys, rg["params_files"], rg["sets"], rg["removed"])
    box_given = _parse_bounds(bounds, fit)
    if profile is not None and profile not in [f.key for f in fit]:
        raise CalibrationError(f"--profile {profile}: not a fitted key (--fit "
                               f"{' '.join(f.key for f in fit)})")
    if not (math.isfinite(search_factor) and search_factor > 1.0):
        raise CalibrationError(f"--search-factor {search_factor!r}: accepted a number > 1")
    nodes = built.graph.nodes
    sig_of = sigmas(lambda node, key: nodes[node].get_parameter(key).value)
    names = [n for n in (fit_signals or list(sig_of)) if n in sig_of]
    field = _field_data(field_bag, spec, [s.name for s in spec.signals], start)
    names = [n for n in names if n in field]
    if not names:
        raise CalibrationError(f"{field_bag}: no fitted signal in the field data (fitted: "
                               f"{', '.join(fit_signals or list(sig_of))}; the field has "
                               f"{', '.join(field) or 'none'})")
    white = set(names if white_signals is None else white_signals)
    from ..bag import reader as _bag
    end_s = _bag.info(field_bag)["end_ns"] / 1e9
    dur = end_s - start if duration_s is None else float(duration_s)
    if not (math.isfinite(dur) and dur > 0):
        raise CalibrationError(f"{field_bag}: the field run has no length after the start "
                               f"({start:g} s); give a duration")
    if duration_s is None:
        check_run_length(field_bag, dur, spec)
    sig = {s.name: s for s in spec.signals}
    topic_of = {n: sig[n].true_topic or sig[n].topic for n in sig}
    run_spec = rg["spec"]
    if dropped:
        keep = {f.node for f in fit} - obs_nodes
        run_spec = replace(run_spec, nodes=[n for n in run_spec.nodes
                                            if n.name not in dropped or n.name in keep])
    base = {"spec": run_spec, "params_files": rg["params_files"], "sets": rg["sets"],
            "duration_s": dur, "topics": sorted(set(topic_of.values()))}
    # residual layout: field samples of the fitted signals inside [0, dur] (fixed once)
    masks, segments, at = {}, [], 0
    for n in names:
        tf, yf = field[n]
        ok = np.isfinite(yf) & (tf >= 0.0) & (tf <= dur)
        masks[n] = (tf[ok], yf[ok])
        segments.append(slice(at, at + int(ok.sum())))
        at += int(ok.sum())
    m = at
    p = len(fit)
    if m <= p:
        raise CalibrationError(f"{field_bag}: {m} field samples for {p} parameters")
    scale = np.array([f.natural_scale for f in fit])
    boxes = [search_box(f, search_factor, box_given.get(f.key)) for f in fit]
    lo = np.array([b[0] for b in boxes]) / scale
    hi = np.array([b[1] for b in boxes]) / scale
    z0 = np.array([f.initial for f in fit]) / scale
    obs_values = observation.values(lambda node, key: nodes[node].get_parameter(key).value) \
        if observation is not None else {}
    for f in fit:
        if f.node in obs_nodes and f.node in dropped and \
                f.name not in getattr(observation, "fittable", ()):
            raise CalibrationError(
                f"--fit {f.key}: not fittable: node '{f.node}' is not in the fit's runs and "
                f"'{f.name}' does not act on its readings (fittable there: "
                f"{', '.join(getattr(observation, 'fittable', ())) or 'none'})")
    start_tables = {}
    for f in fit:
        if f.index is not None:
            start_tables.setdefault(f.base_key, list(nodes[f.node].get_parameter(f.name).value))
    arrays = {k: t for k, t in start_tables.items() if k.split(".", 1)[0] not in obs_nodes}
    by_key = {f.key: i for i, f in enumerate(fit)}
    smooth_ix = []
    for keys_s, sd in smooth:
        miss = [k for k in keys_s if k not in by_key]
        if miss:
            raise CalibrationError(f"smoothing of {miss[0]}: not a fitted key")
        if not (isinstance(sd, (int, float)) and math.isfinite(sd) and sd > 0):
            raise CalibrationError(f"smoothing standard deviation {sd!r}: accepted a number > 0")
        smooth_ix.append(([by_key[k] for k in keys_s], float(sd)))
    prob = _Problem(base, fit, scale, lo, hi, names, masks, sig_of, topic_of, diff_step,
                    observation, obs_values, arrays, smooth_ix)
    prob.run_weights = {n: run_weights(masks[n][1]) for n in names if n in quantised_signals}
    warm = (graph, tuple(params_files), tuple(sets)) if isinstance(graph, str) else ()
    eng = _Engine("serial" if workers <= 1 and engine == "local" else engine, workers, scheduler,
                  warm)
    ftol = FTOL_CHI2 / m        # dF < ftol F with F ~ m / 2 at the noise: a chi^2 step < FTOL_CHI2 / 2

    def say(text):
        _progress(progress, f"calibrate: {text} ({eng.runs} runs, "
                            f"{time.perf_counter() - t_wall:.1f} s)")

    try:
        # stage 1: the start, its Jacobian (is every parameter excited?) and the design
        n_design = (4 * p if starts is None else int(starts))
        design = _design(p, n_design, seed) if n_design > 0 else np.zeros((0, p))
        pos = np.array([f.initial > 0 and b[0] > 0 for f, b in zip(fit, boxes)])
        log_lo, log_hi = np.log(np.where(pos, lo, 1.0)), np.log(np.where(pos, hi, 2.0))
        pts = [np.where(pos, np.exp(log_lo + u * (log_hi - log_lo)), lo + u * (hi - lo))
               for u in design]
        steps0 = prob.steps(z0, list(range(p)))
        say(f"the start, its Jacobian and {len(pts)} design points")
        rows = eng.map([{"kind": "cost", "problem": prob, "z": z0, "series": True}]
                       + [{"kind": "cost", "problem": prob, "z": zi} for zi, _h in steps0]
                       + [{"kind": "cost", "problem": prob, "z": z} for z in pts])
        r_before = rows[0]["r"]
        series_before = rows[0]["series"]
        J0 = np.column_stack([(rw["r"] - r_before) / h
                              for rw, (_zi, h) in zip(rows[1:1 + p], steps0)])
        chi2_10 = (0.1 * np.linalg.norm(J0, axis=0)) ** 2     # chi^2 change for 10 % of theta_0
        weak = [(f.key, c) for f, c in zip(fit, chi2_10) if not c >= EXCITE_CHI2_MIN]
        if weak:
            k, c = weak[0]
            raise CalibrationError(
                f"--fit {k}: the field run does not excite it: a 10 % change moves the weighted "
                f"errors by chi^2 = {c:.3g} (< {EXCITE_CHI2_MIN:g}, the noise) over {dur:g} s of "
                f"{', '.join(names)}: a longer run, more signals (--signals) or fewer keys")
        cand = [(0.5 * float(r_before @ r_before), z0)]
        cand += [(0.5 * float(rw["r"] @ rw["r"]), rw["z"]) for rw in rows[1 + p:]]
        cand.sort(key=lambda c: c[0])
        n_polish = max(1, int(polish))
        chosen = _distinct(cand, [], n_polish)
        if not any(np.array_equal(z, z0) for _c, z in chosen) and n_design == 0:
            chosen = [(cand[0][0], z0)]
        # stage 2: local least squares from the chosen points (in parallel), the Jacobian there;
        # while the best end is far above the noise (a local minimum: e.g. a buffer impact that
        # the twin reproduces at some parameters and not at others), another round from the next
        # best distinct points of the design
        def local_fits(starts):
            return eng.map([{"kind": "fit", "problem": prob, "z": z, "ftol": ftol,
                             "max_nfev": max_iterations, "jacobian": True} for _c, z in starts])

        say(f"{len(chosen)} local fit(s)")
        fits = local_fits(chosen)
        for _round in range(RESTART_ROUNDS):
            s2_best = 2.0 * min(f["cost"] for f in fits) / max(m - p, 1)
            if s2_best <= RESTART_S2:
                break
            more = _distinct(cand, chosen, n_polish)
            if not more:
                break
            say(f"{len(more)} more local fit(s): the best so far is at "
                f"{math.sqrt(s2_best):.3g} x the noise")
            fits += local_fits(more)
            chosen += more
        order = sorted(range(len(fits)), key=lambda i: fits[i]["cost"])
        best = first = fits[order[0]]
        z = np.asarray(best["z"], float)
        # stage 2b: correlated residuals carry less information than their number says: each
        # signal weighted by 1 / sqrt(tau), tau its residuals' integrated autocorrelation time
        # (the encoder's rounding, constant while the vehicle stands, would otherwise outweigh
        # the white pressures and bias the estimate), and the fit polished with those weights
        taus = {n: integrated_time(best["r"][seg]) for n, seg in zip(names, segments)}
        if max(taus.values()) > TAU_REWEIGHT:
            prob.weights = {n: 1.0 / math.sqrt(max(t, 1.0)) for n, t in taus.items()}
            say("the fit polished with the correlation weights")
            best = local_fits([(None, z)])[0]
            z = np.asarray(best["z"], float)
        wvec = np.concatenate([np.full(seg.stop - seg.start, prob.weights.get(n, 1.0))
                               for n, seg in zip(names, segments)] + [np.ones(prob.n_penalty)])
        r_before = r_before * wvec        # (the run weights are in it already)
        r_after = best["r"]
        series_after = best["series"]
        J = best["J"]
        # stage 3 (optional): the profile likelihood of one parameter
        prof = None
        if profile is not None:
            say(f"the profile of {profile}")
            prof = _profile(eng, prob, fit, z, J, r_after, segments, profile, ftol,
                            max_iterations, _known_blocks(prob, J, segments, series_after, z))
    finally:
        _progress(progress, "")      # the status line cleared
    dof = max(m - p, 1)
    s2 = float(r_after[:m] @ r_after[:m]) / dof      # the data's (the penalty rows after them)
    A = J.T @ J
    try:
        cov_naive_z = np.linalg.inv(A) * s2
    except np.linalg.LinAlgError:
        cov_naive_z = np.full((p, p), np.nan)
    known = _known_blocks(prob, J, segments, series_after, z)
    cov_z, bands = hac_covariance(J, r_after, segments, known)
    d = np.sqrt(np.clip(np.diag(A), 1e-300, None))
    cond = float(np.linalg.cond(A / np.outer(d, d))) if p > 1 else 1.0
    cov = cov_z * np.outer(scale, scale)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    sd_naive = np.sqrt(np.clip(np.diag(cov_naive_z * np.outer(scale, scale)), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    values = z * scale
    # goodness of fit, per signal
    gof, problems = {}, []
    for n, seg in zip(names, segments):
        rw = r_after[seg] / prob.weights.get(n, 1.0)          # residual / sigma x run weight
        rs = rw / prob.run_weights[n] if n in prob.run_weights else rw
        w2 = float(np.sum(prob.run_weights[n] ** 2)) if n in prob.run_weights else rs.size
        # RMS per reading (a repeated reading counted once)
        ratio = float(np.sqrt(np.sum(rw ** 2) / w2)) if rs.size else float("nan")
        q, pval = ljung_box(rs)
        rho1 = float(autocorrelation(rs, 1)[1]) if rs.size > 2 else float("nan")
        tested = n in white and ratio >= WHITE_RMS_MIN
        is_white = (not tested) or not (pval < WHITE_P_MIN)
        gof[n] = {"rms_over_sigma": ratio, "lag1_autocorrelation": rho1, "ljung_box_q": q,
                  "ljung_box_p": pval, "whiteness_tested": tested, "white": bool(is_white),
                  "hac_bandwidth": bands[names.index(n)], "n": int(rs.size),
                  "autocorrelation_time": taus[n], "weight": prob.weights.get(n, 1.0),
                  "effective_samples": float(w2 / max(taus[n], 1.0))}   # readings / tau
        if ratio > RMS_MAX:
            problems.append(f"{n} residual RMS {ratio:.3g} x its sensor noise (> {RMS_MAX:g})")
        elif not is_white:
            problems.append(f"{n} residuals not white (Ljung-Box p = {pval:.2g}, lag-1 "
                            f"autocorrelation {rho1:.2f})")
    misfit = bool(problems)      # residuals too large or not white (an offset error shows so)
    # identifiability
    unident = set()
    rel_half = np.where(values != 0, Z95 * sd / np.maximum(np.abs(values), 1e-300), np.inf)
    for i in range(p):
        for j in range(i + 1, p):
            if math.isfinite(corr[i, j]) and abs(corr[i, j]) > CORR_MAX and \
                    max(rel_half[i], rel_half[j]) > IDENT_REL_MAX:
                unident.update((fit[i].key, fit[j].key))
    if cond > COND_MAX or not np.all(np.isfinite(cov)):
        w, v = np.linalg.eigh(A / np.outer(d, d))
        unident.update(fit[i].key for i in range(p) if abs(v[i, 0]) > 0.3)
    if unident:
        pairs = [f"{fit[i].key} ~ {fit[j].key} {corr[i, j]:+.3f}" for i in range(p)
                 for j in range(i + 1, p) if math.isfinite(corr[i, j])
                 and abs(corr[i, j]) > CORR_MAX and fit[i].key in unident]
        problems.append("not identifiable from this run: " + ", ".join(sorted(unident))
                        + (f" (correlation {'; '.join(pairs)})" if pairs else
                           f" (J^T J condition number {cond:.3g})"))
    step_left = gauss_newton_step(J, r_after)
    conv = step_left < STEP_SD_MAX or (int(best["ls_status"]) > 0 and step_left < 1.0)
    if not conv:
        problems.append(f"the search did not converge ({best['message']}; {best['nfev']} "
                        f"evaluations; the Gauss-Newton step left is {step_left:.2g} standard "
                        "deviations): raise --max-iterations"
                        + (", or give the clock offset (below)"
                           if alignment.get("method") == "speed_xcorr" else ""))
    at_edge = [f.key for i, f in enumerate(fit)
               if z[i] <= lo[i] + 1e-6 * (hi[i] - lo[i]) or z[i] >= hi[i] - 1e-6 * (hi[i] - lo[i])]
    if at_edge:
        problems.append("at the edge of the search box: " + ", ".join(at_edge)
                        + " (--bounds KEY=LO:HI to widen it)")
    # other local minima as good as the best but elsewhere: the data do not decide
    for i in order[1:]:
        o = fits[i]
        dz = np.abs(np.asarray(o["z"]) - np.asarray(first["z"])) * scale   # same weights
        if o["cost"] - first["cost"] < 0.5 * s2 and np.any(dz > 3 * np.maximum(sd, 1e-300)):
            problems.append("another start ends as well elsewhere (cost "
                            f"{o['cost']:.6g} vs {best['cost']:.6g}): the minimum is not unique")
            break
    if (misfit or not conv) and alignment.get("method") == "speed_xcorr":
        problems.append(speed_offset_hint(start))
    fit_ok = not problems
    estimates = {}
    for i, f in enumerate(fit):
        ok_i = f.key not in unident
        estimates[f.key] = {
            "value": float(values[i]), "initial": f.initial,
            "ci95": ([float(values[i] - Z95 * sd[i]), float(values[i] + Z95 * sd[i])]
                     if ok_i else None),
            "std": float(sd[i]) if ok_i else None,
            "std_independent_residuals": float(sd_naive[i]),
            "identifiable": ok_i, "unit": f.unit,
            "bounds": [float(boxes[i][0]), float(boxes[i][1])],
            "declared_range": [f.lo if math.isfinite(f.lo) else None,
                               f.hi if math.isfinite(f.hi) else None]}
    if prof is not None:
        estimates[profile]["ci95_profile"] = prof["ci95"]
    stats = {}
    for n in sig:
        if n not in field:
            continue
        tf, yf = field[n]
        topic = topic_of[n]
        entry = {"unit": sig[n].unit, "fitted": n in names, "sigma": sig_of.get(n)}
        for label, ser in (("before", series_before), ("after", series_after)):
            if topic in ser:
                tt, yt = ser[topic]
                entry[label] = error_stats(tf, yf, tt, yt, start)
        if n in gof:
            entry["fit"] = gof[n]
        stats[n] = entry
    if alignment.get("quality") is None:
        a = spec.align_signal or spec.signals[0].name
        if a in field and topic_of.get(a) in series_before:
            alignment["quality"] = quality_of({"field": field[a],
                                               "measured": series_before[topic_of[a]]})
    from .replay import field_checks
    checks = field_checks(field_bag, series_before, spec, alignment)
    warning = None
    if not fit_ok:
        warning = "fit not trusted: " + "; ".join(problems)
    starts_rep = [{"start": {f.key: float(zz * sc) for f, zz, sc in zip(fit, c[1], scale)},
                   "start_cost": c[0],
                   "end": {f.key: float(zz * sc) for f, zz, sc in zip(fit, fr["z"], scale)},
                   "cost": fr["cost"], "converged": int(fr["ls_status"]) > 0,
                   "message": fr["message"], "nfev": fr["nfev"]}
                  for c, fr in zip(chosen, fits)]
    report = {
        "graph": rg["spec"].name, "field_bag": field_bag, "mode": rg["mode"],
        "fit": [f.key for f in fit], "signals_fitted": names,
        "estimates": estimates, "fit_ok": fit_ok, "warning": warning, "problems": problems,
        "cost_before": 0.5 * float(r_before @ r_before), "cost_after": 0.5 * float(r_after @ r_after),
        "residuals": m, "s2": s2,
        "correlation": {f.key: {g.key: (None if not math.isfinite(corr[i, j]) else float(corr[i, j]))
                                for j, g in enumerate(fit)} for i, f in enumerate(fit)},
        "condition_number": cond,
        "runs": eng.runs, "cpu_time_s": eng.cpu_s, "iterations": int(best["nfev"]),
        "converged": conv, "message": best["message"], "nfev": int(best["nfev"]),
        "step_left_sd": step_left,
        "optimizer": {"status": int(best["ls_status"]), "message": best["message"],
                      "nfev": int(best["nfev"]), "njev": int(best["njev"]), "ftol": ftol,
                      "ftol_chi2": FTOL_CHI2, "diff_step": diff_step, "workers": eng.workers,
                      "engine": eng.engine, "design_points": len(pts), "design": "sobol",
                      "seed": seed, "local_fits": len(fits), "batches": eng.batches,
                      "max_nfev_per_fit": max_iterations, "starts": starts_rep},
        "offset_s": start, "alignment": alignment, "duration_s": dur,
        "signals": stats, "notes": rg["notes"], "checks": checks,
        "interval_method": "sandwich covariance with a Newey-West (Bartlett) long-run variance "
                           "of the scores per signal (correlated residuals), or the signal's "
                           "known error covariance where the observation gives one (the "
                           "encoder's rounding over its unknown phase); std_independent_"
                           "residuals: the textbook s^2 (J^T J)^-1",
        "known_error_covariance": [names[k] for k in sorted(known)],
    }
    if prof is not None:
        report["profile"] = prof
    # the params file the twin reads with --params
    import yaml
    tree = calibrated_params(fit, values, start_tables, output_sets)
    ypath = os.path.join(out_dir, "calibrated.yaml")
    with open(ypath, "w", encoding="utf-8") as fh:
        for line in yaml_header:
            fh.write(f"# {line}\n")
        if warning:
            fh.write(f"# WARNING: {warning}\n")
        for f in fit:
            e = estimates[f.key]
            ci = (f"95 % CI {e['ci95'][0]:.6g} .. {e['ci95'][1]:.6g}" if e["ci95"] else
                  "not identifiable: no interval")
            fh.write(f"# {f.key}: {e['value']:.6g} ({ci}; before {f.initial:.6g}) {f.unit}\n")
        yaml.safe_dump(tree, fh, sort_keys=False)
    report["calibrated_params"] = ypath
    report["plots"] = {}
    if plots:
        for n, entry in stats.items():
            topic = topic_of[n]
            if topic in series_before and topic in series_after:
                report["plots"][n] = _plot(n, sig[n], entry, field[n], series_before[topic],
                                           series_after[topic],
                                           os.path.join(out_dir, f"calib_{n}.png"), start)
    report["wall_time_s"] = time.perf_counter() - t_wall
    with open(os.path.join(out_dir, "calibration.json"), "w", encoding="utf-8") as fh:
        json.dump(report, fh, indent=2, default=str)
        fh.write("\n")
    return report


def _known_blocks(prob, J, segments, series, z) -> Dict[int, np.ndarray]:
    """{segment index: B_k} of the fitted signals whose error covariance the observation knows
    (``error_covariance``), at the twin's series (as read) at the estimate z."""
    obs = prob.observation
    if obs is None or not hasattr(obs, "error_covariance"):
        return {}
    vals = prob.readings_values(z)
    out = {}
    for k, (n, seg) in enumerate(zip(prob.names, segments)):
        topic = prob.topic_of[n]
        if topic not in series:
            continue
        tt, yt = series[topic]
        S = obs.error_covariance(n, np.interp(prob.masks[n][0], tt, yt), float(yt[0]), vals)
        if S is not None:
            out[k] = known_scores_cov(J[seg], prob.weight_vector(n), S)
    return out


#: the profile grid, in standard deviations (the sandwich's) from the estimate
PROFILE_GRID = (-3.0, -2.0, -1.0, 1.0, 2.0, 3.0)


def _profile(eng, prob, fit, z, J, r, segments, key, ftol, max_nfev, known=None) -> dict:
    """Profile-likelihood interval of ``key``: the other parameters refitted with it held at the
    estimate +- (1, 2, 3) sandwich standard deviations (one parallel batch). With correlated
    residuals chi^2 differences are scaled by kappa = the sandwich variance of ``key`` / the
    independent-residual one (the variance inflation); the interval is where the signed root
    sqrt(2 dcost / (s^2 kappa)) reaches 1.96, interpolated linearly between grid points."""
    i = [f.key for f in fit].index(key)
    p = len(fit)
    m = r.size
    s2 = float(r @ r) / max(m - p, 1)
    cov_hac, _ = hac_covariance(J, r, segments, known)
    A = J.T @ J
    var_naive = float(np.linalg.pinv(A)[i, i]) * s2
    sd = math.sqrt(max(cov_hac[i, i], 1e-300))
    kappa = max(cov_hac[i, i] / var_naive, 1e-12) if var_naive > 0 else 1.0
    c0 = 0.5 * float(r @ r)
    grid = [g for g in (z[i] + c * sd for c in PROFILE_GRID) if prob.lo[i] <= g <= prob.hi[i]]
    rows = eng.map([{"kind": "fit", "problem": prob, "z": z, "fixed": {i: g}, "ftol": ftol,
                     "max_nfev": max_nfev} for g in grid])
    # (value, signed root of the scaled chi^2 increase, cost) per grid point
    pts = sorted((float(g), math.copysign(math.sqrt(max(0.0, 2.0 * (row["cost"] - c0))
                                                    / (s2 * kappa)), g - z[i]), float(row["cost"]))
                 for g, row in zip(grid, rows))
    sc = prob.scale[i]

    def crossing(side):
        sel = [(g, rt) for g, rt, _c in pts if (rt < 0 if side < 0 else rt > 0)]
        sel = sorted(sel, key=lambda t: abs(t[1]))
        if not sel:
            return None
        seq = [(z[i], 0.0)] + sel
        for (g1, r1), (g2, r2) in zip(seq, seq[1:]):
            if abs(r2) >= Z95:
                return float((g1 + (side * Z95 - r1) * (g2 - g1) / (r2 - r1)) * sc)
        (g1, r1), (g2, r2) = seq[-2], seq[-1]     # not reached: extrapolated from the last two
        return float((g1 + (side * Z95 - r1) * (g2 - g1) / (r2 - r1)) * sc) if r2 != r1 else None

    return {"key": key, "ci95": [crossing(-1), crossing(1)], "kappa": kappa,
            "points": [{"value": g * sc, "signed_root": rt, "cost": c} for g, rt, c in pts],
            "cost_min": c0, "s2": s2,
            "method": "profile likelihood: the other parameters refitted at each grid value; "
                      "chi^2 scaled by s^2 and by the variance inflation kappa of the "
                      "correlated residuals"}


def _plot(name, signal, entry, field, before, after, path, start_s=0.0) -> str:
    """Before/after overlay: field, twin before and after the fit (top); errors (bottom)."""
    from .replay import error_curve, finish_overlay, overlay_figure, time_label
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
                          time_label(start_s),
                          f"{signal.label or name}: field vs twin, before and after calibration",
                          path)
