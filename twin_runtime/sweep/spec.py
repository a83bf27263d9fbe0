"""Sweep specs: what varies, how, and the list of runs (pure: no graph, no I/O but reading YAML).

A varied key is a ``--set`` key (``node.dotted.key``, ``/**.key`` for every node) and a SPEC
(``_USAGE``: grid ``list``, ``linspace``; random ``uniform``, ``normal``, ``truncnormal``, the last
by scipy.stats.truncnorm). The grid keys combine as a product (the first key varies slowest); at
every grid point there are ``runs`` (N) runs, whose random keys are drawn independently (or, with
``lhs``, as a Latin hypercube over the N runs of that grid point: each key's N draws fall one in
each of N equal-probability strata, the strata paired at random). All random draws are made by
inverse CDF from uniforms of one ``numpy.random.Generator`` seeded with (S, grid point), so the
plan is a pure function of the spec.

``cross`` (``--cross KEY``): grid keys whose levels share the random draws (common random numbers,
for comparing settings): every level of a crossed key gets the draws AND the run seeds of its first
level, so the runs of one draw differ in the crossed keys only (same masses, same sensor noise);
the other grid keys keep their own draws. Without ``cross`` nothing changes (run ``i`` at grid point
``g``: draws from (S, g), seed (S, i)); with it the runs at a crossed key's first value are exactly
the runs the same sweep without ``cross`` makes there.

Run ``i`` gets the seed :func:`run_seed` (S, i): numpy ``SeedSequence([S, i])``, 31 bits, which the
engine passes to every parameter named ``seed`` of the graph's nodes (the sensor noise) unless the
sweep sets that key itself. docs/sweeps.md has the SPEC table and a spec file (YAML: the keys of
:func:`load_spec_file`, the same as the command line's options).
"""
from __future__ import annotations

import itertools
import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from ..params import ParameterError, parse_set, read_yaml

__all__ = ["Vary", "SweepSpec", "parse_vary", "load_spec_file", "run_seed", "plan_runs",
           "format_set", "GRID_KINDS", "RANDOM_KINDS"]

GRID_KINDS = ("list", "linspace")
RANDOM_KINDS = ("uniform", "normal", "truncnormal")
#: the numbers each kind takes, by name
_ARGS = {"linspace": ("LO", "HI", "N"), "uniform": ("LO", "HI"), "normal": ("MEAN", "SD"),
         "truncnormal": ("MEAN", "SD", "LO", "HI")}
_USAGE = ("list:a,b,c | linspace:LO:HI:N | uniform:LO:HI | normal:MEAN:SD | "
          "truncnormal:MEAN:SD:LO:HI")


@dataclass(frozen=True)
class Vary:
    """One varied key: ``kind`` in GRID_KINDS + RANDOM_KINDS, ``args`` its numbers (or values)."""

    key: str
    kind: str
    args: Tuple[Any, ...]
    text: str

    @property
    def is_grid(self) -> bool:
        return self.kind in GRID_KINDS

    def grid_values(self) -> List[Any]:
        if self.kind == "list":
            return list(self.args)
        lo, hi, n = self.args
        return [float(v) for v in np.linspace(lo, hi, int(n))]

    def extremes(self) -> List[Any]:
        """The values a run can get that decide whether every run is valid: the grid values, the
        bounds of uniform and truncnormal, mean -+ 4 SD of a normal (a draw outside it has odds of
        6e-5)."""
        if self.kind == "list":
            return list(self.args)
        if self.kind == "linspace":
            return self.grid_values()
        if self.kind == "normal":
            mean, sd = self.args
            return [mean - 4.0 * sd, mean + 4.0 * sd]
        lo, hi = self.args[-2:]
        return [lo, hi]

    def from_uniform(self, u: np.ndarray) -> np.ndarray:
        """Random values from uniforms u in (0, 1) (inverse CDF: the same for iid draws and LHS)."""
        if self.kind == "uniform":
            lo, hi = self.args
            return lo + (hi - lo) * u
        from scipy import stats
        if self.kind == "normal":
            mean, sd = self.args
            return stats.norm.ppf(u, loc=mean, scale=sd)
        mean, sd, lo, hi = self.args
        return stats.truncnorm.ppf(u, (lo - mean) / sd, (hi - mean) / sd, loc=mean, scale=sd)


def _num(text: str, what: str, full: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(f"--vary {full}: {what} = {text!r} is not a number "
                             f"(accepted {_USAGE})") from None
    if not math.isfinite(v):
        raise ParameterError(f"--vary {full}: {what} = {text!r}: accepted a finite number")
    return v


def parse_vary(text: str) -> Vary:
    """``KEY=SPEC`` -> Vary; every malformed spec is a one-line ParameterError."""
    if "=" not in text:
        raise ParameterError(f"--vary {text!r}: expected KEY=SPEC with SPEC {_USAGE}")
    key, spec = text.split("=", 1)
    key, spec = key.strip(), spec.strip()
    # the key as --set takes it (node.key), checked with the same parser
    parse_set(f"{key}=0")
    kind, _, rest = spec.partition(":")
    kind = kind.strip().lower()
    full = f"{key}={spec}"
    if kind == "list":
        items = [s.strip() for s in rest.split(",")]
        if not rest.strip() or any(s == "" for s in items):
            raise ParameterError(f"--vary {full}: list needs values a,b,c")
        values = tuple(parse_set(f"{key}={s}")[2] for s in items)
        return Vary(key, "list", values, spec)
    if kind not in _ARGS:
        raise ParameterError(f"--vary {full}: unknown kind {kind!r} (accepted {_USAGE})")
    parts = rest.split(":") if rest else []
    if len(parts) != len(_ARGS[kind]):
        raise ParameterError(f"--vary {full}: {kind} takes {len(_ARGS[kind])} numbers "
                             f"(accepted {_USAGE})")
    nums = [_num(p.strip(), n, full) for p, n in zip(parts, _ARGS[kind])]
    if kind == "linspace":
        if nums[2] != int(nums[2]) or nums[2] < 1:
            raise ParameterError(f"--vary {full}: N = {parts[2]!r}: accepted an integer >= 1")
        nums[2] = int(nums[2])
    elif kind == "uniform" and not nums[1] > nums[0]:
        raise ParameterError(f"--vary {full}: accepted LO < HI")
    elif kind in ("normal", "truncnormal") and not nums[1] > 0:
        raise ParameterError(f"--vary {full}: SD = {parts[1]!r}: accepted > 0")
    if kind == "truncnormal" and not nums[3] > nums[2]:
        raise ParameterError(f"--vary {full}: accepted LO < HI")
    return Vary(key, kind, tuple(nums), spec)


@dataclass
class SweepSpec:
    """Everything that decides the runs of a sweep (what ``DIR/sweep.json`` stores for --resume)."""

    graph: Optional[str] = None
    vary: List[Vary] = field(default_factory=list)
    runs: int = 1
    seed: int = 0
    lhs: bool = False
    duration_s: Optional[float] = None
    sets: List[str] = field(default_factory=list)
    params: List[str] = field(default_factory=list)
    collect: Optional[List[str]] = None
    cross: List[str] = field(default_factory=list)

    def check(self) -> "SweepSpec":
        keys = [v.key for v in self.vary]
        dup = sorted({k for k in keys if keys.count(k) > 1})
        if dup:
            raise ParameterError(f"--vary {dup[0]}: varied twice")
        if isinstance(self.runs, bool) or not isinstance(self.runs, int) or self.runs < 1:
            raise ParameterError(f"--runs {self.runs!r}: accepted an integer >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"--seed {self.seed!r}: accepted an integer >= 0")
        for s in self.sets:
            parse_set(s)
        fixed = {s.split("=", 1)[0].strip() for s in self.sets}
        both = sorted(fixed & set(keys))
        if both:
            raise ParameterError(f"--set {both[0]}: the key is varied too (--vary)")
        grid = [v.key for v in self.vary if v.is_grid]
        for k in self.cross:
            if k not in keys:
                raise ParameterError(f"--cross {k}: not a varied key (accepted a grid key of "
                                     f"--vary, list or linspace: {', '.join(grid) or 'none'})")
            if k not in grid:
                raise ParameterError(f"--cross {k}: a random key; accepted a grid key (list: or "
                                     f"linspace:) whose levels share the other keys' draws")
        if len(set(self.cross)) != len(self.cross):
            raise ParameterError(f"--cross {self.cross}: a key given twice")
        return self

    def to_json(self) -> dict:
        return {"graph": self.graph, "vary": {v.key: v.text for v in self.vary},
                "runs": self.runs, "seed": self.seed, "lhs": self.lhs,
                "duration_s": self.duration_s, "sets": list(self.sets),
                "params": list(self.params), "collect": self.collect, "cross": list(self.cross)}


def load_spec_file(path) -> SweepSpec:
    """Read a YAML sweep spec (see the module); one-line ParameterError naming the file."""
    path = os.fspath(path)
    data = read_yaml(path, "sweep spec")
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParameterError("expected a mapping (graph, vary, runs, seed, ...)", file=path)
    allowed = {"graph", "vary", "runs", "seed", "lhs", "duration_s", "set", "params", "collect",
               "cross"}
    bad = sorted(set(data) - allowed)
    if bad:
        raise ParameterError(f"unknown key '{bad[0]}' (allowed: {', '.join(sorted(allowed))})",
                             file=path)
    vary_raw = data.get("vary") or {}
    if not isinstance(vary_raw, dict):
        raise ParameterError("'vary' must map KEY: SPEC", file=path)
    vary = []
    for k, v in vary_raw.items():
        if isinstance(v, list):
            v = "list:" + ",".join(json.dumps(x) if isinstance(x, str) else repr(x) for x in v)
        try:
            vary.append(parse_vary(f"{k}={v}"))
        except ParameterError as exc:
            raise ParameterError(str(exc), file=path) from None
    base = os.path.dirname(os.path.abspath(path))

    def _list(name):
        v = data.get(name) or []
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise ParameterError(f"'{name}' must be a list of strings", file=path)
        return v

    dur = data.get("duration_s")
    if dur is not None and (isinstance(dur, bool) or not isinstance(dur, (int, float))
                            or not dur > 0 or not math.isfinite(dur)):
        raise ParameterError(f"'duration_s' = {dur!r}: accepted a number > 0 s", file=path)
    spec = SweepSpec(graph=data.get("graph"), vary=vary, runs=data.get("runs", 1),
                     seed=data.get("seed", 0), lhs=bool(data.get("lhs", False)),
                     duration_s=None if dur is None else float(dur), sets=_list("set"),
                     params=[p if os.path.isabs(p) else os.path.join(base, p)
                             for p in _list("params")],
                     collect=_list("collect") or None, cross=_list("cross"))
    try:
        return spec.check()
    except ParameterError as exc:
        raise ParameterError(str(exc), file=path) from None


def run_seed(seed: int, i: int) -> int:
    """The seed of run ``i`` of a sweep with seed ``seed`` (31 bits, independent streams)."""
    return int(np.random.SeedSequence([int(seed), int(i)]).generate_state(1, np.uint32)[0] >> 1)


def _lhs(rng: np.random.Generator, n: int, k: int) -> np.ndarray:
    """(n, k) Latin hypercube in (0, 1): column j has one point in each [m/n, (m+1)/n)."""
    u = (rng.random((n, k)) + np.arange(n)[:, None]) / n
    for j in range(k):
        u[:, j] = u[rng.permutation(n), j]
    return u


def _draws(spec: SweepSpec, rand: List[Vary], g: int) -> List[np.ndarray]:
    """The random keys' ``spec.runs`` values at grid point ``g`` (columns in ``rand``'s order)."""
    n = spec.runs
    rng = np.random.default_rng([int(spec.seed), g, 0x5EED])
    u = _lhs(rng, n, len(rand)) if spec.lhs else rng.random((n, len(rand)))
    u = np.clip(u, 1e-12, 1.0 - 1e-12)
    return [v.from_uniform(u[:, j]) for j, v in enumerate(rand)]


def plan_runs(spec: SweepSpec) -> List[Dict[str, Any]]:
    """[{"run": i, "overrides": {key: value}, "seed": s}, ...] for every run of the sweep.

    A grid point's draws and seeds are those of its *base point*, the point with every crossed key
    (``spec.cross``) at its first value: itself when nothing is crossed."""
    grid = [v for v in spec.vary if v.is_grid]
    rand = [v for v in spec.vary if not v.is_grid]
    levels = [v.grid_values() for v in grid]
    points = list(itertools.product(*levels)) if grid else [()]
    index = {p: g for g, p in enumerate(itertools.product(*[range(len(lv)) for lv in levels]))}
    crossed = [v.key in spec.cross for v in grid]
    n = spec.runs
    plan = []
    cache: Dict[int, List[np.ndarray]] = {}
    i = 0
    for at in itertools.product(*[range(len(lv)) for lv in levels]):
        point = points[index[at]]
        base = index[tuple(0 if c else a for a, c in zip(at, crossed))]
        if rand and base not in cache:
            cache[base] = _draws(spec, rand, base)
        cols = cache.get(base)
        for r in range(n):
            ov = {v.key: val for v, val in zip(grid, point)}
            ov.update({v.key: float(cols[j][r]) for j, v in enumerate(rand)})
            plan.append({"run": i, "overrides": {k: ov[k] for k in [v.key for v in spec.vary]},
                         "seed": run_seed(spec.seed, base * n + r)})
            i += 1
    return plan


def format_set(key: str, value) -> str:
    """``key=value`` that parse_set reads back as exactly ``value`` (floats by repr, strings quoted)."""
    if isinstance(value, float):
        text = repr(value)
        if "e" in text and "." not in text.split("e")[0]:
            text = text.replace("e", ".0e", 1)    # 1e-05 -> 1.0e-05 (YAML 1.1 needs the dot)
        return f"{key}={text}"
    if isinstance(value, str):
        return f"{key}={json.dumps(value)}"
    if isinstance(value, (list, tuple)):
        return f"{key}={json.dumps(list(value))}"
    if isinstance(value, bool):
        return f"{key}={'true' if value else 'false'}"
    return f"{key}={value}"
