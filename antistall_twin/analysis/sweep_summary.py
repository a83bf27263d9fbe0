"""What a sweep run of the anti-stall graph reports: the rod response and its stability verdicts.

The anti-stall graph has no run-summary hook (``pneumatic-twins run antistall --json`` reports times
and message counts only). A sweep over (S_C, xi) or (d6, d8) needs, for each run, whether the
valve's command system is stable and whether it answers periodically (oscillating) or aperiodically,
the two regions of the paper's fig. 4. :class:`AntistallSweepSummary` is the sweep hook of the
graph (entry point group ``pneumatic_twins.sweep``, name ``antistall``): ``twin_runtime.sweep``
builds it on the built graph before the run and merges its ``result()`` into the run's row.

Two independent verdicts per run, both in the row:

* ``run.*`` -- from the simulated rod position y(t) of the run itself (the non-linear plant, end stops
  included). The response analysed is the one after the LAST change of the compressor pressure p2*
  (for ``antistall_compressor.mode: step`` the step at ``t_start``). With y_s = y at that change,
  y_f = y at the end of the run, step = y_f - y_s:

  - ``run.overshoot_pct`` = max over the window of (y - y_f) / step, in % (0 when never past y_f);
  - ``run.periodic``: overshoot > 0.1 % (the threshold of ``quality.metrics_from_data``: an
    aperiodic second-order response never passes its final value);
  - ``run.settling_time_s``: 2 % settling time after the change (``quality.SETTLING``), None if
    not settled;
  - ``run.opening_time_s``: the valve opening time t_90 [s], from the change until the rod first
    covers 90 % of its travel y_s -> y_f (``quality.opening_time``), None without travel;
  - ``run.tail_ptp_m``: peak-to-peak of y over the last 20 % of the window;
  - ``run.stable``: y finite, no integration failure logged by the plant, and the tail settled:
    ``tail_ptp <= 2 % |step|`` (at least 1e-9 m), or the response decays: ``tail_ptp <= 0.5 x`` the
    largest |y - y_f| before the tail (a slow but stable mode still creeping towards y_f passes). A
    growing or limit-cycle oscillation fails both (its tail swings as wide as before), and so does an
    unstable rod running away (its tail holds most of the excursion). A rod that ran into an end stop and stays there
    is reported by ``run.at_stop`` (then the linear verdict is what tells).

* ``linear.*`` -- from the plant's parameters in that run (after every override), independent of the
  simulation: the 5-state linearised model (15)-(28) at the steady state of the final p2*:
  ``linear.stable`` (all eigenvalues in the left half plane), ``linear.periodic`` (a complex pair
  among the eigenvalues: an oscillatory mode; ``linear.slowest_pole_re`` the slowest mode's decay), and the
  simplified model's fig. 4b verdicts (``simplified.stable``, ``simplified.periodic``, convention
  ``derived``: ``maps.stability_map_sc_xi`` at the run's point).

:func:`analytic_map` is what ``pneumatic-twins sweep-plot --analytic`` draws next to the map of the
runs: the analytic fig. 4 map (``maps.stability_map_sc_xi`` / ``stability_map_d6_d8``) over the swept
ranges, for the plant parameters of the sweep's graph and fixed overrides.
"""
from __future__ import annotations

import contextlib

import numpy as np

from antistall_twin.nodes import topics as T
from .plots import S_C_DISPLAY
from .quality import opening_time

__all__ = ["AntistallSweepSummary", "response_verdicts", "analytic_map", "SETTLING",
           "PERIODIC_OVERSHOOT_PCT", "TAIL_FRACTION", "TAIL_SETTLED"]

SETTLING = 0.02              # 2 % settling band (quality.SETTLING)
PERIODIC_OVERSHOOT_PCT = 0.1  # % of the step: past the final value = periodic (quality.metrics_from_data)
TAIL_FRACTION = 0.2          # the last 20 % of the analysed window ...
TAIL_SETTLED = 0.02          # ... must stay within 2 % of the step (peak to peak), or
DECAY = 0.5                  # ... move less than half the largest deviation from y_f before it


def response_verdicts(t, y, t_change: float, y_max: float | None = None) -> dict:
    """Verdicts of a sampled rod response ``y(t)`` after the input change at ``t_change`` (see module)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    out = {"t_change_s": float(t_change), "overshoot_pct": None, "settling_time_s": None,
           "opening_time_s": None, "tail_ptp_m": None, "step_m": None, "periodic": None, "stable": False, "at_stop": False}
    if y.size == 0 or not np.all(np.isfinite(y)):
        return out
    i0 = int(np.searchsorted(t, t_change, side="left"))
    i0 = min(max(i0 - 1, 0), y.size - 1)     # the last sample before the change
    w_t, w_y = t[i0:], y[i0:]
    if w_y.size < 5:
        return out
    y_s, y_f = float(w_y[0]), float(w_y[-1])
    step = y_f - y_s
    n_tail = max(int(round(TAIL_FRACTION * w_y.size)), 2)
    tail = w_y[-n_tail:]
    ptp = float(np.max(tail) - np.min(tail))
    scale = max(abs(step), 1e-9)
    over = max(float(np.max((w_y - y_f) / step)) * 100.0, 0.0) if abs(step) > 1e-12 else 0.0
    band = SETTLING * scale
    outside = np.nonzero(np.abs(w_y - y_f) > band)[0]
    settled_at = None
    if outside.size == 0:
        settled_at = 0.0
    elif outside[-1] + 1 < w_y.size:
        settled_at = float(w_t[outside[-1] + 1] - w_t[0])
    dev_max = float(np.max(np.abs(w_y[:-n_tail] - y_f))) if w_y.size > n_tail else 0.0
    at_stop = bool(y_max is not None and (abs(y_f) <= 1e-6 or abs(y_f - y_max) <= 1e-6))
    t90 = opening_time(w_t, w_y, y_s, y_f)      # from w_t[0]; reported from the change
    out.update(overshoot_pct=round(over, 6), settling_time_s=settled_at,
               opening_time_s=None if t90 is None else max(t90 + float(w_t[0]) - t_change, 0.0),
               tail_ptp_m=ptp, step_m=step, periodic=bool(over > PERIODIC_OVERSHOOT_PCT),
               stable=bool(ptp <= TAIL_SETTLED * scale or ptp <= DECAY * dev_max),
               at_stop=at_stop)
    return out


def _linear_verdicts(p, p2: float, pH: float) -> dict:
    """Stability and periodicity of the linearised 5-state model (``linear``) and of the
    simplified model (``simplified``)."""
    from antistall_twin.model.linear import linearize
    from antistall_twin.model.steady import steady_state
    from .maps import stability_map_sc_xi
    lin = {"stable": None, "periodic": None, "slowest_pole_re": None}
    out = {"linear": lin, "simplified": {"stable": None, "periodic": None}}
    try:
        ss = steady_state(p, p2, pH)
        lm = linearize(p, ss=ss)
    except Exception:  # noqa: BLE001 - no steady state: no linear verdict
        return out
    ev = np.linalg.eigvals(lm.A)
    lin["stable"] = bool(np.all(ev.real < 0))
    lin["periodic"] = bool(np.any(np.abs(ev.imag) > 1e-9 * np.maximum(1.0, np.abs(ev))))
    lin["slowest_pole_re"] = float(ev[np.argmax(ev.real)].real)
    with contextlib.suppress(Exception):        # no simplified model there: no verdict
        m = stability_map_sc_xi(p, [p.S_C], [p.xi])
        out["simplified"] = {"stable": bool(m["stable"][0, 0]),
                             "periodic": bool(m["periodic"][0, 0])}
    return out


class AntistallSweepSummary:
    """Sweep hook of the anti-stall graph: ``AntistallSweepSummary(built)`` before the run, then
    ``result()`` -> {"run": {...}, "linear": {...}, "simplified": {...}} (flattened by the sweep)."""

    def __init__(self, built):
        from antistall_twin.nodes.plant import AntistallPlantNode
        self._plant = next((inst for inst in built.instances.values()
                            if isinstance(inst, AntistallPlantNode)), None)
        self._built = built
        self._t: list = []
        self._y: list = []
        self._p2_last = None
        self._pH = None
        self._t_change = 0.0
        built.graph.add_listener(self._on_message, topics=[T.ROD_POSITION, T.P2_TOTAL,
                                                            T.AMBIENT_PRESSURE])

    def _on_message(self, topic, msg, t_ns):
        if topic == T.ROD_POSITION:
            self._t.append(t_ns * 1e-9)
            self._y.append(msg.data)
        elif topic == T.P2_TOTAL:
            if self._p2_last is not None and msg.data != self._p2_last:
                self._t_change = t_ns * 1e-9
            self._p2_last = msg.data
        else:
            self._pH = msg.data

    def result(self) -> dict:
        p = None if self._plant is None else self._plant.p
        v = response_verdicts(self._t, self._y, self._t_change, None if p is None else p.y_max)
        failures = 0 if self._plant is None else int(getattr(self._plant, "_failures", 0))
        if failures:
            v["stable"] = False
        run = {"integration_failures": failures, "y_final_m": self._y[-1] if self._y else None,
               **v}
        out = {"run": run}
        if p is not None and self._p2_last is not None:
            out.update(_linear_verdicts(p, self._p2_last, self._pH if self._pH else p.pH_0))
        return out


# map planes: (x key, y key) of the plant -> (map function plane, field names)
#: sweep-plot draws these keys in another unit than their parameter's: {key: (unit, factor)}
DISPLAY_UNITS = {"antistall_plant.actuator.S_C": S_C_DISPLAY}

_PLANES = {
    ("actuator.S_C", "actuator.xi"): "sc_xi",
    ("drossel6.d6", "drossel8.d8"): "d6_d8",
}


def analytic_map(x_key: str, y_key: str, xs, ys, params_files=(), sets=()) -> dict | None:
    """The analytic fig. 4 map over the swept ranges, or None when (x_key, y_key) is no fig. 4 plane.

    Keys are as in ``--vary`` (``antistall_plant.actuator.S_C``); ``params_files`` / ``sets``: the
    sweep's fixed parameters (the plant's params of the graph plus ``--params`` / ``--set``).
    Returns a list of maps {"x", "y", "stable", "periodic" (or None), "title"} with (ny, nx) bool
    grids: for (S_C, xi) fig. 4b with the derived sign (what the plant integrates) and with the
    paper's printed sign; for (d6, d8) fig. 4a of the 5-state model.
    """
    from twin_runtime.params import node_section

    from antistall_twin.model.params import AntistallParams
    from .maps import stability_map_sc_xi, stability_map_d6_d8

    def plant_key(k):
        node, _, rest = k.partition(".")
        return rest if node == "antistall_plant" else None

    kx, ky = plant_key(x_key), plant_key(y_key)
    swap = False
    plane = _PLANES.get((kx, ky))
    if plane is None and (ky, kx) in _PLANES:
        plane, swap = _PLANES[(ky, kx)], True
    if plane is None:
        return None
    p = AntistallParams.from_dict(node_section(params_files, "antistall_plant",
                                               ("tick_s", "real_time_factor", "rtol"), sets))
    xs = np.asarray(xs, float)
    ys = np.asarray(ys, float)
    a, b = (ys, xs) if swap else (xs, ys)
    maps = []
    if plane == "sc_xi":
        for conv, what in (("derived", "derived sign: the twin's physics"),
                           ("paper", "printed sign of (46)-(47)")):
            m = stability_map_sc_xi(p, a, b, convention=conv)
            maps.append((m["stable"], m["periodic"], f"fig. 4b, simplified model, {what}"))
    else:
        m = stability_map_d6_d8(p, a, b)
        maps.append((m["stable_full"], None, "fig. 4a, 5-state linear model (Routh)"))
    def oriented(g):            # a map computed over (y, x) back to the sweep's (x, y)
        return g.T if swap and g is not None else g
    return [{"x": xs, "y": ys, "stable": oriented(s), "periodic": oriented(per), "title": title}
            for s, per, title in maps]
