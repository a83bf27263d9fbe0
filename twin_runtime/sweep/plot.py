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


def _edges(u):
    u = np.asarray(u, float)
    mid = (u[1:] + u[:-1]) / 2
    return np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])


def _uniform(u) -> bool:
    """Whether the sorted values ``u`` are equally spaced (within 1 %)."""
    d = np.diff(np.asarray(u, float))
    return d.size < 2 or float(np.ptp(d)) <= 0.01 * float(np.max(np.abs(d)))


def _axis_label(key: str, units: dict) -> str:
    """A varied key with its unit (``antistall_plant.operating_point.pH_0 [Pa abs]``)."""
    unit = (units or {}).get(key)
    return f"{key} [{unit}]" if unit else key


def _draw_map(ax, xs, ys, z, regions: bool, label: str, fail_xy=None):
    from matplotlib.colors import BoundaryNorm, ListedColormap
    cmap = norm = None
    if regions:
        cmap = ListedColormap(_REGION_COLOURS)
        norm = BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3)
    g = _grid(xs, ys, z)
    if g is not None:
        ux, uy, Z = g
        m = ax.pcolormesh(_edges(ux), _edges(uy), np.ma.masked_invalid(Z), cmap=cmap, norm=norm,
                          shading="flat")
        if not (_uniform(ux) and _uniform(uy)):     # a non-uniform grid: where the runs are
            ax.scatter(xs, ys, marker=".", c="k", s=12, label="run")
            if ux.size <= 12:
                ax.set_xticks(ux)
            if uy.size <= 12:
                ax.set_yticks(uy)
    else:
        m = ax.scatter(xs, ys, c=z, cmap=cmap, norm=norm, s=18)
    if fail_xy is not None and len(fail_xy[0]):
        ax.scatter(fail_xy[0], fail_xy[1], marker="x", c="k", s=20, label="failed")
        ax.legend(loc="upper right", fontsize=7)
    if regions:
        import matplotlib.patches as mpatches
        ax.legend(handles=[mpatches.Patch(color=c, label=r)
                           for c, r in zip(_REGION_COLOURS, REGIONS)], fontsize=7,
                  loc="upper left", framealpha=0.9)
        return None
    return m


def plot_table(table: str, *, hist: Optional[Sequence[str]] = None,
               scatter: Optional[Sequence[str]] = None, map_: Optional[Sequence[str]] = None,
               analytic: bool = False, out: Optional[str] = None) -> str:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = os.fspath(table)
    if not os.path.exists(table):
        raise ParameterError("no such sweep table or directory", file=table)
    cols = _Table(read_table(table), _listing(table))
    n = len(cols.get("run", []))
    ok = [s == "ok" for s in cols.get("status", ["ok"] * n)]
    man = _manifest(table)
    base = table if os.path.isdir(table) else os.path.dirname(os.path.abspath(table))
    if not (hist or scatter or map_):
        keys = (man or {}).get("keys") or []
        if len(keys) >= 2:
            raise ParameterError("give --hist FIELD..., --scatter FIELD... or --map X Y FIELD")
        hist = [c for c in cols if c not in ("run", "seed", "status", "error")
                and any(is_number(v) for v in cols[c])][:6]
    if map_:
        xk, yk, fk = map_
        X = _column(cols, xk, "key")
        Y = _column(cols, yk, "key")
        if "+" in fk:
            sk, pk = fk.split("+", 1)
            z = region_codes(_column(cols, sk, "field"), _column(cols, pk, "field"))
            regions = True
        else:
            raw = _column(cols, fk, "field")
            regions = False
            z = np.asarray([np.nan if v is None or isinstance(v, str) else float(v) for v in raw])
        sel = [i for i in range(n) if ok[i] and is_number(X[i]) and is_number(Y[i])]
        fails = [i for i in range(n) if not ok[i] and is_number(X[i]) and is_number(Y[i])]
        xs = np.asarray([X[i] for i in sel], float)
        ys = np.asarray([Y[i] for i in sel], float)
        ref = None
        if analytic:
            if man is None:
                raise ParameterError("--analytic needs the sweep's sweep.json next to the table",
                                     file=table)
            from .engine import sweep_hook
            hook = sweep_hook(man.get("graph_name", ""))
            fn = getattr(hook, "analytic_map", None) if hook is not None else None
            if fn is None:
                import importlib
                mod = importlib.import_module(hook.__module__) if hook is not None else None
                fn = getattr(mod, "analytic_map", None) if mod is not None else None
            if fn is not None:
                spec = man.get("spec", {})
                fine = [np.linspace(min(v), max(v), 61) if max(v) > min(v) else np.asarray([v[0]])
                        for v in ([x for x in X if is_number(x)], [y for y in Y if is_number(y)])]
                ref = fn(xk, yk, fine[0], fine[1],
                         _graph_params(man) + list(spec.get("params") or []),
                         list(spec.get("sets") or []))
            if ref is None:
                raise ParameterError(f"--analytic: graph '{man.get('graph_name')}' has no "
                                     f"analytic map over ({xk}, {yk})")
        refs = [] if ref is None else (ref if isinstance(ref, list) else [ref])
        ncol = 1 + len(refs)
        fig, axes = plt.subplots(1, ncol, figsize=(5.2 * ncol, 4.6), squeeze=False)
        ax = axes[0, 0]
        m = _draw_map(ax, xs, ys, z[sel], regions, fk,
                      ([X[i] for i in fails], [Y[i] for i in fails]))
        if m is not None:
            fig.colorbar(m, ax=ax, label=fk)
        units = (man or {}).get("units") or {}
        ax.set_xlabel(_axis_label(xk, units))
        ax.set_ylabel(_axis_label(yk, units))
        ax.set_title(f"sweep runs ({len(sel)} ok, {len(fails)} failed): {fk}", fontsize=9)
        for j, ref in enumerate(refs):
            ax2 = axes[0, 1 + j]
            rx, ry = np.asarray(ref["x"]), np.asarray(ref["y"])
            RX, RY = np.meshgrid(rx, ry)
            if ref.get("periodic") is not None:
                rz = region_codes(ref["stable"].ravel(), ref["periodic"].ravel())
                _draw_map(ax2, RX.ravel(), RY.ravel(), rz, True, "analytic")
            else:
                rz = ref["stable"].ravel().astype(float)
                mm = _draw_map(ax2, RX.ravel(), RY.ravel(), rz, False, "stable")
                fig.colorbar(mm, ax=ax2, label="stable (1) / unstable (0)")
            ax2.set_xlabel(_axis_label(xk, units))
            ax2.set_ylabel(_axis_label(yk, units))
            ax2.set_title(ref.get("title", "analytic"), fontsize=9)
            ax2.set_xlim(ax.get_xlim())
            ax2.set_ylim(ax.get_ylim())
        default = "map.png"
    elif scatter:
        names = list(scatter)
        data = [np.asarray([np.nan if not is_number(v) else v for v in _column(cols, c)], float)
                for c in names]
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
                if i == k - 1:
                    ax.set_xlabel(names[j], fontsize=7)
                if i != j and j == (1 if i == 0 else 0):      # the row's variable, off the diagonal
                    ax.set_ylabel(names[i], fontsize=7)
                ax.tick_params(labelsize=6)
        default = "scatter.png"
    else:
        names = list(hist)
        k = len(names)
        ncol = min(k, 3)
        nrow = (k + ncol - 1) // ncol
        fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
        for idx, c in enumerate(names):
            ax = axes[idx // ncol, idx % ncol]
            raw = _column(cols, c, "field")
            v = np.asarray([float(x) for x, o in zip(raw, ok) if o and is_number(x)], float)
            if v.size:
                ax.hist(v, bins=min(40, max(5, int(np.sqrt(v.size)) * 2)), color="C0")
                target = _target_of(cols, c, ok)
                if target is not None:                # a stop position: its station's position
                    ax.axvline(target, color="k", ls="--", lw=1.0, label=f"target {target:g}")
                    ax.legend(fontsize=7, loc="upper right")
                ax.set_title(f"{c}\nmean {np.mean(v):.5g}, sd {np.std(v, ddof=1) if v.size > 1 else 0:.3g}, "
                             f"n {v.size}", fontsize=8)
            ax.set_xlabel(c, fontsize=8)
            ax.set_ylabel("runs per bin", fontsize=8)
        for idx in range(k, nrow * ncol):
            axes[idx // ncol, idx % ncol].axis("off")
        default = "hist.png"
    fig.tight_layout()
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
