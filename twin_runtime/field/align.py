"""Time alignment of a field log with the twin: the field time of the twin's t = 0 (``start_s``).

A data logger has its own clock: it may have been started seconds before the vehicle's controller
issued its first command (or by an unknown trigger). Two estimators, chosen by what the field data
hold:

``command_edge`` (the field data hold commands)
    offset = (time of the first field command message) - (time of the first command the twin's own
    command source issues, from a short run of the graph as it is: e.g. the trip sequencer's first
    tick, 0.05 s). A command is an event with an exact time stamp in both clocks, so the estimate
    is exact to the logger's time stamp; no model parameter enters it (a heavier vehicle does not
    move the edge), which is why it is preferred whenever commands were logged.

``speed_xcorr`` (measured signals only)
    offset = the lag that maximises the normalised cross-correlation (Pearson r) of the field's
    measured speed with the speed of a twin run of the graph as it is, over lags 0 .. ``max_lag_s``:
    a coarse pass on a 0.1 s grid, then a 0.01 s grid around the best coarse lag, then a parabola
    through the peak and its neighbours (sub-grid). The speed profile is the signal with the
    clearest shape at the start of a run (pressures move before the vehicle does, positions are a
    ramp that correlates with everything); its accuracy depends on how close the twin is to the
    line: a mismatched mass stretches the profile and biases the estimate (0.36 s for a vehicle
    15 % heavier than the twin on 25 s of data; on a 240 s round trip about 0.22 s per 1 % of
    mass, 1.8 s at +/-8 %: docs/replay.md "Time alignment"); shorter windows or the pressures (which react to
    the first command before the vehicle moves) were tried and are worse (ramps that any lag fits).

``quality`` (both): Pearson r of field and twin speed (or position when the field has no speed) at
the estimated offset, over the samples both cover (1 = same shape).
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from ..backends.local import NULL_STREAM

__all__ = ["first_message_s", "twin_first_command_s", "xcorr_offset", "pearson",
           "estimate_offset", "quality_of"]


def first_message_s(bag, topics: Sequence[str]) -> Optional[float]:
    """Time [s] of the earliest message on any of ``topics`` in ``bag`` (None: no message)."""
    from ..bag import reader as _bag
    best = min((t_ns for _topic, t_ns, _msg in _bag.read_messages(bag, topics=sorted(set(topics)))),
               default=None)
    return None if best is None else best / 1e9


def twin_first_command_s(graph, command_topics: Sequence[str], *, params_files=(), sets=(),
                         horizon_s: float = 2.0) -> Optional[float]:
    """Time [s] of the first message the graph (as it is) publishes on any of ``command_topics``
    within ``horizon_s`` of simulated time (None: none)."""
    from ..graph import build_local
    built = build_local(graph, params_files=params_files, sets=sets,
                        log_stream=NULL_STREAM, log_level="FATAL", with_summary=False)
    first = []

    def on_message(_topic, _msg, t_ns):
        if not first:
            first.append(t_ns)
            built.graph.request_stop()

    built.graph.add_listener(on_message, topics=list(command_topics))
    built.run(horizon_s)
    return first[0] / 1e9 if first else None


def pearson(a, b) -> Optional[float]:
    """Pearson correlation coefficient of two equally long series (None if one is constant)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3:
        return None
    a = a[ok] - a[ok].mean()
    b = b[ok] - b[ok].mean()
    den = math.sqrt(float(np.dot(a, a)) * float(np.dot(b, b)))
    return None if den == 0.0 else float(np.dot(a, b) / den)


def _score(tf, yf, tt, yt, lag, dt):
    """Pearson r of field(t + lag) and twin(t) on a dt grid over the overlap."""
    t0 = max(tt[0], tf[0] - lag)
    t1 = min(tt[-1], tf[-1] - lag)
    if t1 - t0 < 10 * dt:
        return -2.0
    g = np.arange(t0, t1, dt)
    r = pearson(np.interp(g + lag, tf, yf), np.interp(g, tt, yt))
    return -2.0 if r is None else r


def xcorr_offset(t_field, y_field, t_twin, y_twin, max_lag_s: float, min_lag_s: float = 0.0):
    """(lag [s], r at the lag): the field time of the twin's t = 0 that best aligns the two series
    (see the module docstring: coarse 0.1 s, fine 0.01 s, parabolic peak)."""
    tf, yf = np.asarray(t_field, float), np.asarray(y_field, float)
    tt, yt = np.asarray(t_twin, float), np.asarray(y_twin, float)
    coarse = np.arange(min_lag_s, max_lag_s + 1e-9, 0.1)
    sc = [_score(tf, yf, tt, yt, lag, 0.05) for lag in coarse]
    best = float(coarse[int(np.argmax(sc))])
    fine = np.arange(max(min_lag_s, best - 0.15), min(max_lag_s, best + 0.15) + 1e-9, 0.01)
    sf = np.array([_score(tf, yf, tt, yt, lag, 0.01) for lag in fine])
    k = int(np.argmax(sf))
    lag = float(fine[k])
    if 0 < k < len(fine) - 1:
        y0, y1, y2 = sf[k - 1], sf[k], sf[k + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            lag += 0.5 * (y0 - y2) / den * 0.01
    return lag, float(sf[k])


def estimate_offset(graph, field_bag, *, field_commands: Sequence[str], command_topics: Sequence[str],
                    speed_topic: str, field_speed_topic: str, params_files=(), sets=(),
                    max_lag_s: Optional[float] = None) -> dict:
    """``{"offset_s", "method", "quality"}`` (quality None until :func:`quality_of` fills it for
    ``command_edge``; ``speed_xcorr`` gives it): see the module docstring.

    ``field_commands``: the command topics present in the field bag (``/field/...``);
    ``command_topics``: the same commands as the twin publishes them."""
    from ..bag.reader import read_topics
    if field_commands:
        tf = first_message_s(field_bag, field_commands)
        tt = twin_first_command_s(graph, command_topics, params_files=params_files, sets=sets)
        if tf is not None and tt is not None:
            return {"offset_s": max(0.0, round(tf - tt, 9)), "method": "command_edge",
                    "quality": None, "field_first_command_s": tf, "twin_first_command_s": tt}
    fdata = read_topics(field_bag, [field_speed_topic])
    if field_speed_topic not in fdata:
        return {"offset_s": 0.0, "method": "none", "quality": None,
                "reason": f"no field commands and no {field_speed_topic}: not estimated"}
    tf, yf = fdata[field_speed_topic]
    end = float(tf[-1])
    from .generate import collect_run
    _built, data = collect_run(graph, [speed_topic], params_files=params_files, sets=sets,
                               duration_s=end)
    if speed_topic not in data:
        return {"offset_s": 0.0, "method": "none", "quality": None,
                "reason": f"the twin published no {speed_topic}: not estimated"}
    t_ns, v = data[speed_topic]
    lag, r = xcorr_offset(tf, yf, t_ns / 1e9, np.asarray(v, float),
                          max_lag_s=0.5 * end if max_lag_s is None else max_lag_s)
    return {"offset_s": float(round(max(0.0, lag), 4)), "method": "speed_xcorr",
            "quality": float(r)}


def quality_of(series: dict) -> Optional[float]:
    """Pearson r of field vs twin (measured) at the field times, from ``compare_series``'s series of
    one signal ({"field": (t, y), "measured": (t, y)})."""
    if not series or "field" not in series or "measured" not in series:
        return None
    tf, yf = series["field"]
    tt, yt = series["measured"]
    ok = (tf >= tt[0]) & (tf <= tt[-1]) if len(tt) else np.zeros(len(tf), bool)
    if ok.sum() < 3:
        return None
    return pearson(yf[ok], np.interp(tf[ok], tt, yt))


def align_for_replay(graph, field_bag, spec, field_commands: Sequence[str], start_s,
                     params_files=(), sets=()) -> dict:
    """The ``alignment`` entry of a replay report for ``twin_runtime.field.replay.replay``:
    ``start_s`` given (``--start``, the manual override) -> ``method: "manual"``; None -> estimated
    (:func:`estimate_offset`; the spec's ``align_signal`` names the speed signal)."""
    if start_s is not None:
        return {"offset_s": start_s, "method": "manual", "quality": None}
    from .importer import field_topic
    sig = {s.name: s for s in spec.signals}.get(getattr(spec, "align_signal", None) or "")
    if sig is None:
        return {"offset_s": 0.0, "method": "none", "quality": None,
                "reason": "the twin's replay spec names no alignment signal"}
    return estimate_offset(graph, field_bag, field_commands=field_commands,
                           command_topics=list(spec.command_topics), speed_topic=sig.topic,
                           field_speed_topic=field_topic(sig.topic, spec.prefix),
                           params_files=params_files, sets=sets)
