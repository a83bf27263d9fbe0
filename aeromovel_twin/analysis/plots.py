"""Figures 9-11 of the Aeromovel paper (001, section 5) from a recorded run.

* fig9.png: pressures on the piston faces, (a) chamber 1 (p1al) and (b) chamber 2 (p2al), true and
  measured, as gauge pressure (p - p_atm) in kPa;
* fig10.png: (a) acceleration and (b) speed of the vehicle, true and measured;
* fig11.png: distance travelled, cumulative.

As the paper does, the kinematic signals change sign on the return trip so that speeds are positive
and the distance is cumulative: the return starts at the first stop (the first ``stopped_*`` phase, else
the first ``stopped`` event, else the largest excursion from the start position). Trip events (ramp, PPU
crossing, PPU inversion, Vp1 closed, stopped) are drawn as labelled vertical lines.

Matplotlib is used through ``Figure`` + the Agg canvas (no pyplot state, no backend switch), which
works the same from matplotlib 3.6 on. The data come as a dict topic -> (t_s, values) (see
``series_from_bag``) so the module is usable on arrays from ``simulate_trip`` as well.
"""
from __future__ import annotations

import os

import numpy as np
from aeromovel_twin import topics as T

__all__ = ["TOPICS", "series_from_bag", "field_series_from_bag", "figures", "plot_all", "spread_labels",
           "return_start_s", "signed_for_return",
           "cumulative_distance", "P_ATM_PA"]

P_ATM_PA = 101325.0   # reference of the gauge pressures drawn [Pa] (standard atmosphere)

TOPICS = {
    "x": T.POSITION,
    "v": T.SPEED,
    "a": T.ACCELERATION,
    "p1al": T.P1AL,
    "p2al": T.P2AL,
    "x_m": T.MEASURED_POSITION,
    "v_m": T.MEASURED_SPEED,
    "a_m": T.MEASURED_ACCELERATION,
    "p1al_m": T.MEASURED_P1AL,
    "p2al_m": T.MEASURED_P2AL,
    "power": T.BLOWER_POWER,
    "phase": T.PHASE,
    "ppu_mode": T.COMMANDS["ppu_mode"],
    "vp1": T.COMMANDS["vp1"],
    "v_ref": T.TRAJECTORY_REFERENCE,      # the closed loop's reference: its v_ref (element 1)
}
_STRING_TOPICS = ("phase", "ppu_mode")
_REFERENCE_V = 1      # v_ref's index in /aeromovel/trajectory/reference [x, v, a, target, segment]


def series_from_bag(path: str, prefix: str = "") -> dict:
    """Read the topics of ``TOPICS`` from a rosbag2 directory: {key: (t_s, values)}.

    String topics come back as (t_s, list of str). ``prefix`` (e.g. "/field") reads the same topic
    names under that prefix (field data imported next to the twin's topics). Missing topics are
    absent. One pass of ``twin_runtime.bag.reader.read_columns`` over the wanted topics (``read_series``
    scans the whole file once per topic, which is ~7x slower for the dozen topics drawn here).
    """
    from twin_runtime.bag import reader as bag

    names = {k: prefix + v for k, v in TOPICS.items()}
    wanted = {v: k for k, v in names.items()}
    present = {t["name"] for t in bag.info(path).get("topics", ())}
    cols = bag.read_columns(path, [t for t in wanted if t in present])
    out: dict = {}
    for topic, (ts, vs) in cols.items():
        key, t = wanted[topic], np.asarray(ts, dtype=np.int64) / 1e9
        if key == "v_ref":
            vs = [v[_REFERENCE_V] if len(v) > _REFERENCE_V else np.nan for v in vs]
        out[key] = (t, list(vs)) if key in _STRING_TOPICS else (t, np.asarray(vs, dtype=float))
    return out


def field_series_from_bag(path: str) -> dict:
    """The field signals of a bag for the overlay: its ``/field/aeromovel/...`` topics (else its
    ``/aeromovel/...`` ones), keyed like the twin's true signals (x, v, a, p1al, p2al).

    A bag made by ``pneumatic-twins field import`` holds what the line measured
    (``/field/aeromovel/measured/...``): those are the field's x, v, ... (a true-signal topic in the
    same bag, if any, is kept only where no measured one exists).
    """
    data = series_from_bag(path, prefix="/field") or series_from_bag(path)
    measured = {k[:-2]: v for k, v in data.items() if k.endswith("_m")}
    return {**{k: v for k, v in data.items() if not k.endswith("_m")}, **measured}


def series_from_csv(path: str) -> dict:
    """Field data from a CSV file: a header row with ``t_s`` and any of the keys or topic names of
    ``TOPICS`` (e.g. ``t_s,x,v,a,p1al,p2al`` or ``/aeromovel/vehicle/speed``). SI units, Pa absolute."""
    import csv

    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty CSV")
    head = [h.strip() for h in rows[0]]
    if "t_s" not in head:
        raise ValueError(f"{path}: the header needs a 't_s' column (got {', '.join(head)})")
    by_topic = {v: k for k, v in TOPICS.items()}
    values = []
    for line_no, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(head):
            raise ValueError(f"{path}: line {line_no}: {len(r)} columns, the header has {len(head)}")
        try:
            values.append([float(c) if c.strip() else np.nan for c in r])
        except ValueError:
            raise ValueError(f"{path}: line {line_no}: not a number in {','.join(r)!r}") from None
    data = np.array(values, float)
    if data.size == 0:
        raise ValueError(f"{path}: no data rows")
    t = data[:, head.index("t_s")]
    out = {}
    for j, h in enumerate(head):
        key = by_topic.get(h, h)
        if key in TOPICS and key not in _STRING_TOPICS:
            ok = np.isfinite(data[:, j])
            out[key] = (t[ok], data[ok, j])
    return out


# -- return-trip sign and cumulative distance ---------------------------------------------------
def return_start_s(data: dict, events: list | None = None) -> float | None:
    """Time [s] at which the return trip starts (the first stop), or None for a one-way run."""
    if "phase" in data:
        for t, name in zip(*data["phase"]):
            if str(name).startswith("stopped"):
                return float(t)
    for e in events or ():
        if e["name"] == "stopped":
            return float(e["t_s"])
    if "x" in data and len(data["x"][0]) > 2:
        t, x = data["x"]
        i = int(np.argmax(np.abs(x - x[0])))
        if 0 < i < len(x) - 1 and abs(x[-1] - x[i]) > 1.0:
            return float(t[i])
    return None


def signed_for_return(t, y, t_ret):
    """y with its sign inverted after t_ret (the paper's convention for the return trip)."""
    y = np.asarray(y, float)
    if t_ret is None:
        return y
    return np.where(np.asarray(t) >= t_ret, -y, y)


def cumulative_distance(t, x, t_ret):
    """Cumulative distance travelled [m]: x - x(0) on the way out, then back-travel added on the return."""
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if x.size == 0:
        return x
    d = x - x[0]
    if t_ret is None:
        return np.abs(d) if d[np.argmax(np.abs(d))] < 0 else d
    x_turn = np.interp(t_ret, t, x)
    out_sign = 1.0 if x_turn >= x[0] else -1.0
    d_turn = abs(x_turn - x[0])
    return np.where(t < t_ret, out_sign * d, d_turn + out_sign * (x_turn - x))


# -- drawing ------------------------------------------------------------------------------------
#: figure width and the strip above the top panel that holds the event labels [in]
_WIDTH_IN, _LABEL_STRIP_IN, _TITLE_IN = 12.0, 0.95, 0.35
#: the right margin that holds the legends, outside the data [figure fraction]
_RIGHT = 0.80


def _new_figure(rows):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(_WIDTH_IN, 3.2 * rows + _LABEL_STRIP_IN + _TITLE_IN + 0.5), dpi=110)
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


_EVENT_STYLE = {"ramp": ("tab:brown", "ramp"), "ppu_crossing": ("tab:purple", "PPU"),
                "ppu_inversion": ("tab:red", "pull->push"), "vp1_closed": ("tab:olive", "Vp1 closed"),
                "stopped": ("black", "stop"), "buffer_impact": ("tab:red", "buffer hit"),
                "atp_trip": ("tab:red", "ATP trip"), "plant_fault": ("tab:red", "plant fault"),
                "trip_fault": ("tab:red", "trip fault")}


#: (words of the phase names, colour, legend text): the trip's end (``done``) is a stop too
_PHASE_SHADES = ((("pull",), "tab:blue", "PPU pull"), (("push",), "tab:orange", "PPU push"),
                 (("braking",), "tab:red", "braking"), (("stopped", "done"), "0.5", "stopped"))


def _phase_spans(data):
    """[(t0, t1, shade index)] of the sequencer phases (from the phase topic), for the shading; a
    phase re-published unchanged continues its span."""
    if "phase" not in data:
        return []
    t, names = data["phase"]
    t_end = max((float(v[0][-1]) for k, v in data.items() if k != "phase" and len(v[0])),
                default=float(t[-1]) if len(t) else 0.0)
    spans = []
    for i, (t0, name) in enumerate(zip(t, names)):
        t1 = float(t[i + 1]) if i + 1 < len(t) else t_end
        for j, (words, _, _) in enumerate(_PHASE_SHADES):
            if any(w in str(name) for w in words):
                if spans and spans[-1][2] == j and spans[-1][1] == float(t0):
                    spans[-1] = (spans[-1][0], t1, j)    # the phase re-sent: one span goes on
                else:
                    spans.append((float(t0), t1, j))
                break
    return spans


def _shade_phases(ax, spans, legend=False):
    used = set()
    for t0, t1, j in spans:
        _, color, text = _PHASE_SHADES[j]
        lab = text if (legend and j not in used) else None
        used.add(j)
        ax.axvspan(t0, t1, color=color, alpha=0.1, lw=0, zorder=-1, label=lab)


def spread_labels(t, gap, lo, hi):
    """Label positions for marks at sorted times ``t``: at least ``gap`` apart, inside [lo, hi],
    each as near its mark as that allows (a run of crowded marks gets its labels centred on them)."""
    t = np.asarray(t, float)
    n = t.size
    gap = min(gap, (hi - lo) / max(n - 1, 1))
    clusters = []                        # [first mark, last mark, position of the first label]
    for i in range(n):
        clusters.append([i, i, t[i]])
        while len(clusters) > 1:
            (a0, a1, a_x), (_, b1, b_x) = clusters[-2], clusters[-1]
            if a_x + (a1 - a0 + 1) * gap <= b_x:
                break
            clusters[-2:] = [[a0, b1, t[a0:b1 + 1].mean() - 0.5 * (b1 - a0) * gap]]
    x = np.empty(n)
    for first, last, left in clusters:
        x[first:last + 1] = left + gap * np.arange(last - first + 1)
    x[0] = max(x[0], lo)                 # the ends: pushed inside, the neighbours made room
    for i in range(1, n):
        x[i] = max(x[i], x[i - 1] + gap)
    x[-1] = min(x[-1], hi)
    for i in range(n - 2, -1, -1):
        x[i] = min(x[i], x[i + 1] - gap)
    return x


def _mark_events(ax, events, label=True):
    """Dotted vertical lines at the trip events; on the top panel, their labels in the strip above
    the data, spread apart where events crowd, each joined to its line by a thin leader."""
    marks = [(e["t_s"], _EVENT_STYLE[e["name"]]) for e in sorted(events, key=lambda e: e["t_s"])
             if e["name"] in _EVENT_STYLE]
    for t_s, (color, _) in marks:
        ax.axvline(t_s, color=color, lw=0.8, ls=":", zorder=0)
    if not label or not marks:
        return
    x0, x1 = ax.get_xlim()
    gap = 0.0135 * (x1 - x0)            # one rotated 7-pt label on a 12 in wide axes, and a bit
    xs = spread_labels([m[0] for m in marks], gap, x0, x1)
    trans = ax.get_xaxis_transform()
    for (t_s, (color, text)), x in zip(marks, xs):
        ax.annotate(text, xy=(t_s, 1.0), xycoords=trans, xytext=(x, 1.06), textcoords=trans,
                    rotation=90, ha="center", va="bottom", fontsize=7, color=color,
                    annotation_clip=False, gid="event-label",
                    arrowprops=dict(arrowstyle="-", color=color, lw=0.5, shrinkA=0, shrinkB=0))


def _plot(ax, data, key, f=None, **kw):
    if key not in data:
        return
    t, y = data[key]
    y = np.asarray(y, float)
    ax.plot(t, f(t, y) if f else y, **kw)


def _finish(fig, ax_list, title):
    """Grids, legends in the right margin (never over the data), the x label, the title."""
    for ax in ax_list:
        ax.grid(True, lw=0.3, alpha=0.6)
        handles, _ = ax.get_legend_handles_labels()
        if handles:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                      fontsize=8, framealpha=0.85)
    ax_list[-1].set_xlabel("time t [s]")
    fig.suptitle(title, fontsize=11)
    # fixed margins (tight_layout costs more than the drawing itself here): the title, then the
    # strip of event labels above the top panel
    h = fig.get_figheight()
    fig.subplots_adjust(left=0.09, right=_RIGHT, bottom=0.55 / h,
                        top=1.0 - (_TITLE_IN + _LABEL_STRIP_IN) / h, hspace=0.25)


def figures(data: dict, events: list | None = None, field: dict | None = None,
            p_atm_pa: float = P_ATM_PA) -> dict:
    """Figs. 9, 10 and 11 as matplotlib ``Figure`` objects: {"fig9": Figure, ...}.

    data: {key: (t_s, values)} with the keys of ``TOPICS`` (true and measured); events: the trip
    events (``TripEvents.result()["events"]``) for the markers; field: optional measured field data
    with the same keys, drawn as a third line.
    """
    events = list(events or ())
    field = field or {}
    t_ret = return_start_s(data, events)
    spans = _phase_spans(data)
    sgn = lambda t, y: signed_for_return(t, y, t_ret)             # noqa: E731
    kpa = lambda t, y: (y - p_atm_pa) / 1000.0                    # noqa: E731
    figs = {}

    # fig 9: chamber pressures
    fig, (a1, a2) = _new_figure(2)
    for ax, k, name in ((a1, "p1al", "(a) chamber 1, $p_{1al}$"),
                        (a2, "p2al", "(b) chamber 2, $p_{2al}$")):
        # true drawn wide underneath, measured thin on top: the 30 Pa noise is narrower than a line
        _plot(ax, data, k, kpa, color="tab:blue", lw=2.2, alpha=0.75, label="twin (true)")
        _plot(ax, data, k + "_m", kpa, color="tab:orange", lw=0.6, label="measured (sensor model)")
        _plot(ax, field, k, kpa, color="tab:green", lw=0.8, label="field")
        ax.set_ylabel(f"{name}\n$p - p_{{atm}}$ [kPa]")
        _shade_phases(ax, spans, legend=ax is a2)
    for ax in (a1, a2):
        _mark_events(ax, events, label=ax is a1)
    _finish(fig, [a1, a2], f"Fig. 9: chamber pressures (gauge, p_atm = {p_atm_pa / 1000:.3f} kPa)")
    figs["fig9"] = fig

    # fig 10: acceleration and speed
    fig, (a1, a2) = _new_figure(2)
    _plot(a1, data, "a_m", sgn, color="tab:orange", lw=0.5, alpha=0.45, label="measured (forward difference)")
    _plot(a1, data, "a", sgn, color="tab:blue", lw=1.2, label="twin (true)")
    _plot(a1, field, "a", sgn, color="tab:green", lw=0.8, label="field")
    a1.set_ylabel("(a) acceleration [m/s$^2$]")
    _plot(a2, data, "v_m", sgn, color="tab:orange", lw=0.8, alpha=0.9, label="measured (3.2 cm pulses)")
    _plot(a2, data, "v", sgn, color="tab:blue", lw=1.2, label="twin (true)")
    _plot(a2, data, "v_ref", sgn, color="black", lw=0.8, ls="--", label="reference v_ref (closed loop)")
    _plot(a2, field, "v", sgn, color="tab:green", lw=0.8, label="field")
    a2.set_ylabel("(b) speed [m/s]")
    for ax in (a1, a2):
        _shade_phases(ax, spans, legend=ax is a2)
        _mark_events(ax, events, label=ax is a1)
    note = " (signs inverted on the return trip)" if t_ret is not None else ""
    _finish(fig, [a1, a2], "Fig. 10: acceleration and speed of the vehicle" + note)
    figs["fig10"] = fig

    # fig 11: cumulative distance
    fig, (a1,) = _new_figure(1)
    for src, key, style in ((data, "x_m", dict(color="tab:orange", lw=0.9, label="measured (integrated)")),
                            (data, "x", dict(color="tab:blue", lw=1.3, ls="--", label="twin (true)")),
                            (field, "x", dict(color="tab:green", lw=0.9, label="field"))):
        if key in src:
            t, x = src[key]
            a1.plot(t, cumulative_distance(t, x, t_ret), **style)
    a1.set_ylabel("distance travelled [m]")
    _shade_phases(a1, spans, legend=True)
    _mark_events(a1, events)
    _finish(fig, [a1], "Fig. 11: distance travelled (cumulative)")
    figs["fig11"] = fig
    return figs


def plot_all(data: dict, out_dir: str, events: list | None = None, field: dict | None = None,
             p_atm_pa: float = P_ATM_PA) -> list[str]:
    """Write fig9.png, fig10.png, fig11.png (:func:`figures`) into out_dir; returns their paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, fig in figures(data, events, field, p_atm_pa).items():
        paths.append(os.path.join(out_dir, f"{name}.png"))
        fig.savefig(paths[-1])
    return paths


def events_from_series(data: dict, geometry: dict | None = None) -> list:
    """Run the summary's event detector over recorded series (all topics merged in time order)."""
    from .summary import TOPICS as ST, TripEvents, line_geometry

    det = TripEvents(geometry or line_geometry())
    keymap = {"x": ST["position"], "v": ST["speed"], "power": ST["power"], "phase": ST["phase"],
              "ppu_mode": ST["ppu_mode"], "vp1": ST["vp1"]}
    stream = []
    for key, topic in keymap.items():
        if key in data:
            t, v = data[key]
            stream.extend((float(ti), i, topic, vi) for i, (ti, vi) in enumerate(zip(t, v)))
    order = {ST["position"]: 0, ST["ppu_mode"]: 1, ST["vp1"]: 2, ST["phase"]: 3, ST["power"]: 4,
             ST["speed"]: 5}
    stream.sort(key=lambda r: (r[0], order[r[2]], r[1]))
    for t, _, topic, v in stream:
        det.feed(topic, t, v)
    return det.result()["events"]
