"""``pneumatic-twins sweep-plot``: histograms, a scatter matrix, or a 2-D map of one field.

The map (``--map X Y FIELD``) shows FIELD of every ok run at its (X, Y) point; a grid sweep over X
and Y draws it as cells (pcolormesh), a random one as coloured points. A bool FIELD (``run.stable``)
gives two regions; two bool fields joined by ``+`` (``run.stable+run.periodic``) give the three
regions of the paper's fig. 4 (unstable / stable periodic / stable aperiodic). Failed runs are drawn
as crosses. The axes are labelled with the varied keys and their units (``units`` of sweep.json:
the parameter specs'); a grid cell spans the midpoints between neighbouring swept values, and a
non-uniform grid (26 500, 54 000, 101 325 Pa) has its ticks at the swept values and a dot at each
run's point, so the cells are not read as equal steps. ``--analytic`` adds, beside it, the twin's analytic map of the same plane, asked from the
graph's sweep hook module (``analytic_map(x_key, y_key, xs, ys, params_files, sets)`` -> a map or a
list of maps, one panel each; the anti-stall hook draws fig. 4b over (S_C, xi), with the derived and
the printed sign, and fig. 4a over (d6, d8)).
"""
from __future__ import annotations

import difflib
import json
import math
import os
from typing import List, Optional, Sequence

import numpy as np

from ..params import ParameterError, display_path
from .table import CSV, is_number, read_table

__all__ = ["plot_table", "region_codes", "REGIONS"]

REGIONS = ["unstable", "stable, periodic", "stable, aperiodic"]
_REGION_COLOURS = ["#d62728", "#ff7f0e", "#2ca02c"]


def region_codes(stable, periodic) -> np.ndarray:
    """0 unstable, 1 stable periodic, 2 stable aperiodic (NaN where unknown)."""
    s = np.asarray([np.nan if v is None else float(bool(v)) for v in stable], float)
    p = np.asarray([np.nan if v is None else float(bool(v)) for v in periodic], float)
    out = np.where(s == 0, 0.0, np.where(p == 1, 1.0, 2.0))
    return np.where(np.isnan(s) | ((s == 1) & np.isnan(p)), np.nan, out)


class _Table(dict):
    """{column: [values]} of a results table, with ``listing``: where the user reads every column
    name (the CSV's first line)."""

    def __init__(self, cols, listing: str):
        super().__init__(cols)
        self.listing = listing


def _column(cols, name, what="column"):
    """``cols[name]``; else one line with the closest column names and where to read them all."""
    if name not in cols:
        known = [c for c in cols if c not in ("error",)]
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        if not close:          # a field named without its prefix (``y_final_m`` for run.y_final_m)
            close = [c for c in known if c.rsplit(".", 1)[-1] == name.rsplit(".", 1)[-1]][:3]
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        where = getattr(cols, "listing", None)
        every = f" (all {len(known)} columns: {where})" if where else ""
        raise ParameterError(f"{what} '{name}' is not in the table{hint}{every}")
    return cols[name]


def _listing(table: str) -> Optional[str]:
    """Where the column names of ``table`` are listed: the first line of its CSV."""
    d = table if os.path.isdir(table) else os.path.dirname(os.path.abspath(table))
    csv_path = table if table.endswith(".csv") else os.path.join(d, CSV)
    if not os.path.exists(csv_path):
        return None
    return f"the first line of {display_path(csv_path)}"


def _manifest(table_path: str) -> Optional[dict]:
    d = table_path if os.path.isdir(table_path) else os.path.dirname(os.path.abspath(table_path))
    path = os.path.join(d, "sweep.json")
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    return None


def _grid(xs, ys, zs):
    """(ux, uy, Z) if the points fill a full grid (each (x, y) once), else None."""
    ux, uy = np.unique(xs), np.unique(ys)
    if ux.size * uy.size != len(xs) or ux.size < 2 or uy.size < 2:
        return None
    Z = np.full((uy.size, ux.size), np.nan)
    for x, y, z in zip(xs, ys, zs):
        Z[np.searchsorted(uy, y), np.searchsorted(ux, x)] = z
    return ux, uy, Z


def _edges(u, log: bool = False):
    """Cell edges of the sorted values ``u``: the midpoints between neighbours (geometric ones on
    a log axis), the outer edges as far out as the first inner one."""
    u = np.asarray(u, float)
    if log:
        return np.exp(_edges(np.log(u)))
    mid = (u[1:] + u[:-1]) / 2
    return np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])


def _uniform(u, log: bool = False) -> bool:
    """Whether the sorted values ``u`` are equally spaced (within 1 %; in log on a log axis)."""
    u = np.asarray(u, float)
    d = np.diff(np.log(u) if log else u)
    return d.size < 2 or float(np.ptp(d)) <= 0.01 * float(np.max(np.abs(d)))


#: a field's unit from the last part of its name (the summaries' naming: legs.0.arrival_s,
#: legs.0.blower_energy_kwh, run.overshoot_pct); the longer suffixes first
_SUFFIX_UNITS = (("_mps3", "m/s^3"), ("_mps2", "m/s^2"), ("_mps", "m/s"), ("_kwh", "kWh"),
                 ("_pct", "%"), ("_kg", "kg"), ("_pa", "Pa"), ("_s", "s"), ("_m", "m"))
#: at most this many distinct values on an axis, repeated over the runs, is a set of levels
#: (a list: key, an enum): ticks at the values
_LEVELS_MAX = 12


def _unit(name: str, units: dict) -> str:
    """The unit of a column: a varied key's from its parameter spec (``units`` of sweep.json),
    a field's from its name's suffix (``_SUFFIX_UNITS``); '' when it has none."""
    if (units or {}).get(name):
        return units[name]
    last = name.rsplit(".", 1)[-1]
    for suffix, unit in _SUFFIX_UNITS:
        if last.endswith(suffix) and len(last) > len(suffix):
            return unit
    return ""


def _quantity(name: str, units: dict, display: Optional[dict] = None):
    """(axis label, factor) of a column: ``name [unit]``, and the factor its values are drawn with
    when the twin shows it in another unit than its parameter's (the sweep hook module's
    ``DISPLAY_UNITS``: the anti-stall S_C in cm^2 as fig. 4b and the paper)."""
    if display and name in display:
        unit, factor = display[name]
    else:
        unit, factor = _unit(name, units), 1.0
    return (f"{name} [{unit}]" if unit else name), float(factor)


def _stats(v) -> str:
    """``mean M, sd S, n N`` of the values: the sd to 3 significant digits, the mean to 4, or to as
    many as show the sd's second digit (a stop at 654.995 m with an sd of 1.5 mm)."""
    v = np.asarray(v, float)
    mean = float(np.mean(v))
    sd = float(np.std(v, ddof=1)) if v.size > 1 else float("nan")
    digits = 4
    if sd > 0 and mean != 0 and math.isfinite(sd):
        digits = int(min(10, max(4, math.ceil(math.log10(abs(mean) / sd)) + 2)))
    return f"mean {mean:.{digits}g}, sd {'-' if not math.isfinite(sd) else format(sd, '.3g')}, n {v.size}"


def _levels(values) -> Optional[np.ndarray]:
    """The distinct values of an axis when they are levels (at most _LEVELS_MAX, each repeated or
    part of a grid), else None."""
    u = np.unique(np.asarray(values, float))
    return u if 1 <= u.size <= _LEVELS_MAX and u.size < len(values) else None


def _log_axis(u) -> bool:
    """A log axis for swept values that span more than 1.5 decades unevenly (the friction xi
    200 .. 120 000 N s/m): on a linear one the low values' cells are slivers, their labels overprint."""
    u = np.asarray(u, float)
    return (u.size >= 3 and bool(np.all(u > 0)) and u[-1] / u[0] >= 10 ** 1.5
            and not _uniform(u))


class _MapAxes:
    """How one map axis is drawn: its scale and, for levels, ticks at the values."""

    def __init__(self, values, label: str, factor: float):
        self.values = np.asarray(values, float) * factor
        self.label = label
        self.factor = factor
        self.levels = _levels(self.values) if len(self.values) else None
        self.log = self.levels is not None and _log_axis(self.levels)

    def fine(self, raw):
        """61 samples over the raw (parameter-unit) range for an analytic map."""
        lo, hi = min(raw), max(raw)
        if not hi > lo:
            return np.asarray([lo], float)
        return np.geomspace(lo, hi, 61) if self.log else np.linspace(lo, hi, 61)

    def apply(self, ax, which: str) -> None:
        axis = ax.xaxis if which == "x" else ax.yaxis
        (ax.set_xlabel if which == "x" else ax.set_ylabel)(self.label)
        if self.log:
            (ax.set_xscale if which == "x" else ax.set_yscale)("log")
        if self.levels is not None:
            from matplotlib.ticker import NullLocator
            axis.set_ticks(self.levels, labels=[f"{v:g}" for v in self.levels])
            axis.set_minor_locator(NullLocator())     # no log minor labels between the levels


def _thin_tick_labels(fig, axes_levels) -> None:
    """Blank the level tick labels that would overprint another on any panel that shares the axis
    (drawn once to measure them; the two ends are kept); the ticks stay, and a dot at each run."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for which in ("x", "y"):
        group = [(ax, levels) for ax, w, levels in axes_levels if w == which]
        if not group:
            continue
        texts = [f"{v:g}" for v in group[0][1]]
        for ax, _ in group:
            labels = (ax.xaxis if which == "x" else ax.yaxis).get_ticklabels()[:len(texts)]
            kept = []
            # the two ends first (the range), then the levels between in order
            for k in dict.fromkeys([0, len(labels) - 1, *range(1, len(labels) - 1)]):
                if k < 0 or not texts[k]:
                    continue
                box = labels[k].get_window_extent(r)
                if any(box.x0 < b.x1 + 2 and b.x0 < box.x1 + 2 and box.y0 < b.y1 + 1
                       and b.y0 < box.y1 + 1 for b in kept):
                    texts[k] = ""
                else:
                    kept.append(box)
        for ax, levels in group:
            (ax.xaxis if which == "x" else ax.yaxis).set_ticks(levels, labels=texts)


def _draw_map(ax, xs, ys, z, regions: bool, *, xlog=False, ylog=False, dots=True):
    """One map panel; returns (the mappable for a colorbar or None, legend handles)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap
    cmap = norm = None
    handles = []
    if regions:
        import matplotlib.patches as mpatches
        cmap = ListedColormap(_REGION_COLOURS)
        norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3)
        handles = [mpatches.Patch(color=c, label=r) for c, r in zip(_REGION_COLOURS, REGIONS)]
    g = _grid(xs, ys, z)
    if g is not None:
        ux, uy, Z = g
        m = ax.pcolormesh(_edges(ux, xlog), _edges(uy, ylog), np.ma.masked_invalid(Z), cmap=cmap,
                          norm=norm, shading="flat")
        if dots and not (_uniform(ux, xlog) and _uniform(uy, ylog)):   # where the runs are
            handles.append(ax.scatter(xs, ys, marker=".", c="k", s=12, label="run"))
    else:
        m = ax.scatter(xs, ys, c=z, cmap=cmap, norm=norm, s=18)
    return (None if regions else m), handles


def _hook_attr(man: Optional[dict], name: str):
    """An attribute of the graph's sweep hook module (``analytic_map``, ``DISPLAY_UNITS``) or None."""
    if not man:
        return None
    from .engine import sweep_hook
    hook = sweep_hook(man.get("graph_name", ""))
    if hook is None:
        return None
    found = getattr(hook, name, None)
    if found is None:
        import importlib
        found = getattr(importlib.import_module(hook.__module__), name, None)
    return found


def _numbers(raw) -> np.ndarray:
    return np.asarray([np.nan if v is None or isinstance(v, str) else float(v) for v in raw])


def group_stats(cols, field: str, by: str, ok=None) -> List[tuple]:
    """[(value of ``by``, the ok runs' numeric ``field`` values), ...] in the order of the values
    (what ``--hist FIELD --by KEY`` draws; the legend has each group's _stats)."""
    field_v, by_v = cols[field], cols[by]
    ok = [True] * len(field_v) if ok is None else ok
    groups: dict = {}
    for x, b, o in zip(field_v, by_v, ok):
        if o and is_number(x) and b is not None:
            groups.setdefault(b, []).append(float(x))
    return [(b, np.asarray(groups[b])) for b in sorted(groups, key=lambda b: (str(type(b)), b))]


def _paired_difference(cols, field: str, by: str, ok, levels) -> Optional[np.ndarray]:
    """With two levels whose ok runs have the same seeds, each once (``sweep --cross``): the
    per-seed differences second - first, else None."""
    if len(levels) != 2 or "seed" not in cols:
        return None
    per = []
    for lv in levels:
        d = {}
        for x, b, s, o in zip(cols[field], cols[by], cols["seed"], ok):
            if o and b == lv and is_number(x):
                if s in d:
                    return None
                d[s] = float(x)
        per.append(d)
    if not per[0] or set(per[0]) != set(per[1]):
        return None
    return np.asarray([per[1][s] - per[0][s] for s in per[0]])


def plot_table(table: str, *, hist: Optional[Sequence[str]] = None,
               scatter: Optional[Sequence[str]] = None, map_: Optional[Sequence[str]] = None,
               analytic: bool = False, out: Optional[str] = None, by: Optional[str] = None) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = os.fspath(table)
    if not os.path.exists(table):
        raise ParameterError("no such sweep table or directory", file=table)
    if by is not None and not hist:
        raise ParameterError(f"--by {by}: accepted with --hist FIELD... (one histogram per value)")
    cols = _Table(read_table(table), _listing(table))
    n = len(cols.get("run", []))
    ok = [s == "ok" for s in cols.get("status", ["ok"] * n)]
    man = _manifest(table)
    units = (man or {}).get("units") or {}
    display = _hook_attr(man, "DISPLAY_UNITS") or {}
    base = table if os.path.isdir(table) else os.path.dirname(os.path.abspath(table))
    if not (hist or scatter or map_):
        keys = (man or {}).get("keys") or []
        if len(keys) >= 2:
            raise ParameterError("give --hist FIELD..., --scatter FIELD... or --map X Y FIELD")
        hist = [c for c in cols if c not in ("run", "seed", "status", "error")
                and any(is_number(v) for v in cols[c])][:6]
    level_axes = []
    legend_handles: list = []
    if map_:
        xk, yk, fk = map_
        X = _column(cols, xk, "key")
        Y = _column(cols, yk, "key")
        if "+" in fk:
            sk, pk = fk.split("+", 1)
            z = region_codes(_column(cols, sk, "field"), _column(cols, pk, "field"))
            regions = True
            zlabel, zf = fk, 1.0
        else:
            regions = False
            zlabel, zf = _quantity(fk, units, display)
            z = _numbers(_column(cols, fk, "field")) * zf
        sel = [i for i in range(n) if ok[i] and is_number(X[i]) and is_number(Y[i])]
        fails = [i for i in range(n) if not ok[i] and is_number(X[i]) and is_number(Y[i])]
        ax_x = _MapAxes([X[i] for i in sel + fails], *_quantity(xk, units, display))
        ax_y = _MapAxes([Y[i] for i in sel + fails], *_quantity(yk, units, display))
        xs = np.asarray([X[i] for i in sel], float) * ax_x.factor
        ys = np.asarray([Y[i] for i in sel], float) * ax_y.factor
        ref = None
        if analytic:
            if man is None:
                raise ParameterError("--analytic needs the sweep's sweep.json next to the table",
                                     file=table)
            fn = _hook_attr(man, "analytic_map")
            if fn is not None:
                spec = man.get("spec", {})
                ref = fn(xk, yk, ax_x.fine([x for x in X if is_number(x)]),
                         ax_y.fine([y for y in Y if is_number(y)]),
                         _graph_params(man) + list(spec.get("params") or []),
                         list(spec.get("sets") or []))
            if ref is None:
                raise ParameterError(f"--analytic: graph '{man.get('graph_name')}' has no "
                                     f"analytic map over ({xk}, {yk})")
        refs = [] if ref is None else (ref if isinstance(ref, list) else [ref])
        ncol = 1 + len(refs)
        fig, axes = plt.subplots(1, ncol, figsize=(5.2 * ncol, 5.0), squeeze=False,
                                 sharex=True, sharey=True)
        ax = axes[0, 0]
        m, handles = _draw_map(ax, xs, ys, z[sel], regions, xlog=ax_x.log, ylog=ax_y.log)
        legend_handles += handles
        if m is not None:
            fig.colorbar(m, ax=ax, label=zlabel)
        if fails:
            legend_handles.append(ax.scatter(
                np.asarray([X[i] for i in fails], float) * ax_x.factor,
                np.asarray([Y[i] for i in fails], float) * ax_y.factor,
                marker="x", c="k", s=20, label="failed"))
        ax.set_title(f"sweep runs ({len(sel)} ok, {len(fails)} failed): {fk}", fontsize=9)
        for j, ref in enumerate(refs):
            ax2 = axes[0, 1 + j]
            RX, RY = np.meshgrid(np.asarray(ref["x"], float) * ax_x.factor,
                                 np.asarray(ref["y"], float) * ax_y.factor)
            if ref.get("periodic") is not None:
                rz = region_codes(ref["stable"].ravel(), ref["periodic"].ravel())
                _, handles = _draw_map(ax2, RX.ravel(), RY.ravel(), rz, True, dots=False,
                                       xlog=ax_x.log, ylog=ax_y.log)
                legend_handles += handles
            else:
                rz = ref["stable"].ravel().astype(float)
                mm, _ = _draw_map(ax2, RX.ravel(), RY.ravel(), rz, False, dots=False,
                                  xlog=ax_x.log, ylog=ax_y.log)
                fig.colorbar(mm, ax=ax2, label="stable (1) / unstable (0)")
            ax2.set_title(ref.get("title", "analytic"), fontsize=9)
        for a in axes[0]:
            ax_x.apply(a, "x")
            ax_y.apply(a, "y")
            a.yaxis.set_tick_params(labelleft=True)
        level_axes = [(a, w, lv.levels) for a in axes[0] for w, lv in (("x", ax_x), ("y", ax_y))
                      if lv.levels is not None]
        default = "map.png"
    elif scatter:
        names = list(scatter)
        qty = [_quantity(c, units, display) for c in names]
        data = [np.asarray([np.nan if not is_number(v) else v for v in _column(cols, c)], float) * f
                for c, (_, f) in zip(names, qty)]
        k = len(names)
        fig, axes = plt.subplots(k, k, figsize=(2.4 * k + 1, 2.4 * k + 1), squeeze=False)
        for i in range(k):
            for j in range(k):
                ax = axes[i, j]
                if i == j:
                    v = data[i][np.isfinite(data[i])]
                    ax.hist(v, bins=min(30, max(5, int(np.sqrt(max(v.size, 1))))), color="C0")
                    ax.set_ylabel("runs per bin", fontsize=7)   # the diagonal counts runs
                else:
                    ax.scatter(data[j], data[i], s=6, alpha=0.7)
                    for axis, col in ((ax.xaxis, data[j]), (ax.yaxis, data[i])):
                        lv = _levels(col[np.isfinite(col)])
                        if lv is not None:          # a list: key, an enum: ticks at its values
                            axis.set_ticks(lv, labels=[f"{v:g}" for v in lv])
                if i == k - 1:
                    ax.set_xlabel(qty[j][0], fontsize=7)
                if i != j and j == (1 if i == 0 else 0):      # the row's variable, off the diagonal
                    ax.set_ylabel(qty[i][0], fontsize=7)
                ax.tick_params(labelsize=6)
        default = "scatter.png"
    else:
        names = list(hist)
        if by is not None:
            _column(cols, by, "key")
        k = len(names)
        ncol = min(k, 3)
        nrow = (k + ncol - 1) // ncol
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, (4.2 if by else 3.2) * nrow),
                                 squeeze=False)
        for idx, c in enumerate(names):
            ax = axes[idx // ncol, idx % ncol]
            raw = _column(cols, c, "field")
            label, f = _quantity(c, units, display)
            v = np.asarray([float(x) for x, o in zip(raw, ok) if o and is_number(x)], float) * f
            if v.size:
                bins = np.histogram_bin_edges(v, bins=min(40, max(5, int(np.sqrt(v.size)) * 2)))
                target = _target_of(cols, c, ok)
                if target is not None:                # a stop position: its station's position
                    ax.axvline(target * f, color="k", ls="--", lw=1.0, label=f"target {target:g}")
                if by is None:
                    ax.hist(v, bins=bins, color="C0")
                    ax.set_title(f"{c}\n{_stats(v)}", fontsize=8)
                    if target is not None:
                        ax.legend(fontsize=7, loc="upper right")
                else:
                    groups = group_stats(cols, c, by, ok)
                    for gi, (lv, gv) in enumerate(groups):
                        colour = f"C{gi % 10}"
                        name = f"{lv:g}" if is_number(lv) else f"{lv}"
                        ax.hist(gv * f, bins=bins, histtype="stepfilled", alpha=0.35, color=colour)
                        ax.hist(gv * f, bins=bins, histtype="step", lw=1.5, color=colour,
                                label=f"{name}: {_stats(gv * f)}")
                    title = c
                    d = _paired_difference(cols, c, by, ok, [g[0] for g in groups])
                    if d is not None:
                        title += (f"\npaired by seed, {groups[1][0]:g} - {groups[0][0]:g}: "
                                  f"{_stats(d * f)}")
                    ax.set_title(title, fontsize=8)
                    ax.legend(title=by, fontsize=7, title_fontsize=7, loc="upper center",
                              bbox_to_anchor=(0.5, -0.2), frameon=False)
                ax.xaxis.get_major_formatter().set_useOffset(False)
                ax.tick_params(labelsize=7)
            ax.set_xlabel(label, fontsize=8)
            ax.set_ylabel("runs per bin", fontsize=8)
        for idx in range(k, nrow * ncol):
            axes[idx // ncol, idx % ncol].axis("off")
        default = "hist.png"
    if legend_handles:      # below the panels, outside the data
        seen = dict.fromkeys(h.get_label() for h in legend_handles)
        handles = [next(h for h in legend_handles if h.get_label() == lab) for lab in seen]
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8,
                   frameon=False)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
    else:
        fig.tight_layout()
    if level_axes:
        _thin_tick_labels(fig, level_axes)
    path = out or os.path.join(base, default)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _target_of(cols, name: str, ok) -> Optional[float]:
    """The target a histogrammed ``legs.N.stop_position_m`` is aimed at: the one value of its
    ``legs.N.target_m`` column over the runs that passed (None if there is none or it varies)."""
    if not name.endswith("stop_position_m"):
        return None
    tcol = cols.get(name[:-len("stop_position_m")] + "target_m")
    if tcol is None:
        return None
    vals = {float(x) for x, o in zip(tcol, ok) if o and is_number(x)}
    return vals.pop() if len(vals) == 1 else None


def _graph_params(man: dict) -> List[str]:
    """The params files the graph's nodes read (what every run started from)."""
    path = man.get("graph_path")
    if not path:
        return []
    from ..graph import load_graph
    return list(dict.fromkeys(f for nd in load_graph(path).nodes for f in nd.params))
