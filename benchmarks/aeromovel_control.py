"""Benchmark of the Aeromovel closed loop (issue 7): every target measured and printed (not a test).

Runs config/aeromovel_closed_loop.graph.yaml on the local backend (deterministic, sensor noise on:
30 Pa on the membrane pressures, the 3.2 cm encoder, the phonic wheels' edge jitter):

* stop error at both stations for 5 620 / 7 000 / 8 271 / 9 500 / 10 922 kg, one set of gains;
  the same with the brake controller's mass estimator off (fixed gains for the loaded vehicle);
* comfort: max |a| and |jerk| of the TRUE plant acceleration filtered over 0.5 s (the run
  summary's figures, departure to arrival), and the jolt in the 1 s after the arrival;
* PPU inversion: the speed dip after each PPU crossing at cruise;
* ABS at full brake demand on mu = 0.025 (the brake helper's ``simulate_abs_stop``): the lowest
  rim-speed ratio w r / |v| while |v| >= 0.3 m/s and the stopping distance, with and without ABS,
  on the paper's adhesion law (2) (a plateau) and with Polach's falling friction (P) (A 0.4,
  B 0.6 s/m: a peak, where an ABS can gain distance);
* watchdog: the trajectory controller removed at 40 s (cruise) and the brake controller at 62 s
  (braking): fault latency, buffer force, position range, final state;
* speed: the round trip with every topic recorded (`pneumatic-twins run aeromovel_closed_loop
  --record DIR --json` in-process, the method of benchmarks/aeromovel.py), real-time factor by wall
  and by CPU time; the CPU share of the controller nodes' ticks (trajectory controller, brake
  controller, closed-loop sequencer) in the run without recording and in the recorded run, and the
  same with the three nodes' subscription callbacks counted as theirs (~16 deliveries a tick); each
  controller's tick and the logic call inside it in µs per tick (the rest is the node side);
  and, measured directly with no timer inside the graph, what the controllers add to the graph's
  run time: the closed-loop run against the same graph with the three controller nodes replaced
  by a player of their recorded messages (the plant and sensors then publish the same messages,
  checked by a sha256), without and with recording. This last one is the issue's "the
  controllers add less than 15 % to the graph's run time" read literally: it also counts the
  deliveries into the controllers, their timers and the building of their messages.

The last line is one JSON object with every figure.

    python benchmarks/aeromovel_control.py            # everything (~1-2 min)
    python benchmarks/aeromovel_control.py --quick    # the loaded/empty stops and the speed only
    python benchmarks/aeromovel_control.py --speed-only
    python benchmarks/aeromovel_control.py --floor         # the floors of the design: the node
                                                           # structure, the inputs and outputs,
                                                           # the least output stage
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
os.environ.setdefault("PNEUMATIC_TWINS_PURE_MSGS", "1")

from aeromovel_twin.analysis.closed_loop import ppu_inversion_dips, run_graph  # noqa: E402
from aeromovel_twin.model.params import LineParams  # noqa: E402

LINE = LineParams()
TICK_S = 0.05
MASSES = (5620.0, 7000.0, 8271.0, 9500.0, 10922.0)


def mass_set(m):
    return f"aeromovel_plant.vehicle.mass_kg={m}"


def stop_jolt(rec, arrival_s, window_s=0.5, after_s=1.0):
    """Max |jerk| of the 0.5 s-filtered true acceleration in the after_s following the arrival."""
    n = int(round(window_s / TICK_S))
    a = rec["a"]
    af = np.convolve(a, np.ones(n) / n, mode="full")[:len(a)]
    j = np.r_[0.0, np.diff(af) / TICK_S]
    t = rec["t"]
    m = (t > arrival_s) & (t <= arrival_s + after_s)
    return float(np.abs(j[m]).max()) if m.any() else 0.0


def stops(sets_extra=(), masses=MASSES, label="estimator on"):
    out = []
    for m in masses:
        s, rec = run_graph(sets=[mass_set(m), *sets_extra])
        dips = ppu_inversion_dips(rec, LINE.ppu_m)
        for leg, dip in zip(s["legs"], dips + [None] * 2):
            row = {"mass_kg": m, "to": leg["to"], "stop_error_m": leg["stop_error_m"],
                   "max_abs_acceleration_mps2": leg["max_abs_acceleration_mps2"],
                   "max_abs_jerk_mps3": leg["max_abs_jerk_mps3"],
                   "stop_jolt_jerk_mps3": round(stop_jolt(rec, leg["arrival_s"]), 4),
                   "speed_tracking_rms_mps": leg["speed_tracking_rms_mps"],
                   "speed_tracking_max_mps": leg["speed_tracking_max_mps"],
                   "trip_time_s": leg["trip_time_s"], "blower_energy_kwh": leg["blower_energy_kwh"],
                   "abs_active_s": leg["abs_active_s"], "max_wheel_slip": leg["max_wheel_slip"],
                   "ppu_dip_mps": None if dip is None else round(dip["dip_mps"], 4)}
            out.append(row)
            print(f"  [{label}] {m:7.0f} kg -> {leg['to']:9s}: stop error {leg['stop_error_m']:+.4f} m, "
                  f"|a| {leg['max_abs_acceleration_mps2']:.3f} m/s^2, |jerk| {leg['max_abs_jerk_mps3']:.3f} "
                  f"m/s^3 (stop jolt {row['stop_jolt_jerk_mps3']:.3f}), tracking rms "
                  f"{leg['speed_tracking_rms_mps']} / max {leg['speed_tracking_max_mps']} m/s, PPU dip "
                  f"{row['ppu_dip_mps']} m/s, trip {leg['trip_time_s']} s, {leg['blower_energy_kwh']} kWh")
    return out


FALLING_FRICTION = {"falling_friction_ratio": 0.4, "falling_friction_decay_spm": 0.6}


def abs_figures():
    from dataclasses import replace

    from aeromovel_twin.analysis.brake_stop import simulate_abs_stop
    from aeromovel_twin.model.params import AeromovelParams

    p0 = AeromovelParams()
    laws = (("", "(2) as printed (a plateau)", p0),
            ("falling_", "(2) with Polach's falling friction (P), A 0.4, B 0.6 s/m (a peak)",
             replace(p0, adhesion=replace(p0.adhesion, **FALLING_FRICTION))))
    res = {}
    for prefix, label, p in laws:
        print(f"  adhesion {label}:")
        for m in (5620.0, 10922.0):
            for on in (True, False):
                r = simulate_abs_stop(p=p, mass_kg=m, abs_on=on)
                moving = np.abs(r["v"]) >= 0.3
                w_min = float(np.min(r["w"][moving])) if moving.any() else float("nan")
                res[f"{prefix}{int(m)}_{'abs' if on else 'no_abs'}"] = {
                    "stopping_distance_m": round(r["stopping_distance_m"], 4),
                    "min_rim_speed_ratio": round(r["min_rim_speed_ratio"], 4),
                    "min_wheel_speed_radps_while_v_ge_0p3": round(w_min, 4),
                    "abs_active_s": round(float(np.sum(r["abs_active"]) * TICK_S), 3)}
                print(f"    ABS {'on ' if on else 'off'} {m:7.0f} kg, full demand from 12 m/s: stopping "
                      f"distance {r['stopping_distance_m']:.3f} m, min w r/|v| (|v| >= 0.3) "
                      f"{r['min_rim_speed_ratio']:.4f}, min wheel speed {w_min:.3f} rad/s")
    return res


def watchdog(node, t_rm, duration):
    s, rec = run_graph(stop_nodes=[(node, t_rm)], duration_s=duration)
    faults = [(t, txt) for t, txt in rec["status"] if txt != "ok"]
    t_f = faults[0][0] if faults else None
    i = int(np.searchsorted(rec["t"], t_rm))
    row = {"node": node, "removed_at_s": t_rm, "speed_at_removal_mps": round(float(rec["v"][i]), 3),
           "fault_latency_s": None if t_f is None else round(t_f - t_rm, 4),
           "fault": faults[0][1] if faults else None,
           "max_abs_buffer_force_n": float(np.abs(rec["buffer"]).max()),
           "x_min_m": round(float(rec["x"].min()), 3), "x_max_m": round(float(rec["x"].max()), 3),
           "final_speed_mps": round(float(rec["v"][-1]), 5), "final_phase": rec["phase"][-1]}
    print(f"  watchdog: {node} removed at {t_rm} s ({row['speed_at_removal_mps']} m/s): fault after "
          f"{row['fault_latency_s']} s (limit 0.5 s + one tick), buffer force max "
          f"{row['max_abs_buffer_force_n']} N, x in [{row['x_min_m']}, {row['x_max_m']}] m (pipe "
          f"{LINE.pipe_end_gasometro_m}..{LINE.pipe_end_fazenda_m}), final v {row['final_speed_mps']} m/s, "
          f"phase {row['final_phase']}")
    return row


def _controller_ticks():
    """(class, method) of the three controller nodes' ticks."""
    from aeromovel_twin.nodes.brake_controller import BrakeControllerNode
    from aeromovel_twin.nodes.trajectory_controller import TrajectoryControllerNode
    from aeromovel_twin.nodes.trip_sequencer import TripSequencerNode
    return [(TrajectoryControllerNode, "_tick"), (BrakeControllerNode, "_tick"),
            (TripSequencerNode, "_tick_closed")]


CONTROLLER_NODES = ("aeromovel_trajectory_controller", "aeromovel_brake_controller",
                    "aeromovel_trip_sequencer")
#: the node that replays the controllers' messages in ``_replay_graph``
REPLAY_NODE = "controllers_replay"


def _timed_subscriptions(clock, spent, calls, key):
    """(LocalNode, "create_subscription", orig, replacement): with the replacement set, the
    subscription callbacks of the controller nodes add their time to ``spent[key]`` (``_timed``,
    as ``_timer``'s wrappers: ``_timer_cost_s`` is its cost too)."""
    from twin_runtime.backends.local import LocalNode
    orig = LocalNode.create_subscription

    def create_subscription(self, msg_type, topic, callback, *a, **k):
        if self._name in CONTROLLER_NODES:
            callback = _timed(callback, clock, spent, calls, key)
        return orig(self, msg_type, topic, callback, *a, **k)
    return LocalNode, "create_subscription", orig, create_subscription


def _controller_logic():
    """(class, method) of the pure logic each of those ticks calls once (control/): the compiled
    ticks where the nodes run them (numba on)."""
    from aeromovel_twin.control.brake import StationStopController
    from aeromovel_twin.control.brake_kernel import CompiledStationStop
    from aeromovel_twin.control.trajectory import TrajectoryController
    from aeromovel_twin.control.trip_sequencer import ClosedLoopSequencer
    from aeromovel_twin.control.trajectory_kernel import CompiledTrajectoryController
    from aeromovel_twin.nodes import brake_controller
    from twin_numerics import jit
    brake = (CompiledStationStop, "tick") if brake_controller.USE_COMPILED else (StationStopController, "step")
    trajectory = (CompiledTrajectoryController, "tick_list") if jit.ENABLED else (TrajectoryController, "update")
    return [trajectory, brake, (ClosedLoopSequencer, "step")]


CONTROLLER_NAMES = ("trajectory", "brake", "sequencer")


def per_tick_breakdown(repeats=5):
    """µs per tick of each controller node's tick and of the logic call inside it, the best of
    ``repeats`` runs (no recording) each, ticks and logic timed in separate runs (no nesting), the
    perf_counter timer's own cost subtracted; the node side (clock, change detection, messages)
    is the difference."""
    from twin_runtime.graph import build_local

    acc = {}
    wrap = _timer(time.perf_counter, acc, {})
    own, _ = _timer_cost_s(wrap, acc, "calibration")
    best = {}
    n_ticks = int(round(200.0 / TICK_S))        # the round trip's 200 s
    for kind, targets in (("tick", _controller_ticks()), ("logic", _controller_logic())):
        saved = []
        for (cls, name), who in zip(targets, CONTROLLER_NAMES):
            orig, timed = wrap(cls, name, (kind, who))
            saved.append((cls, name, orig))
            setattr(cls, name, timed)
        try:
            for _ in range(repeats):
                for who in CONTROLLER_NAMES:
                    acc[(kind, who)] = 0.0
                build_local("aeromovel_closed_loop", log_stream=io.StringIO()).run()
                for who in CONTROLLER_NAMES:
                    us = 1e6 * (acc[(kind, who)] / n_ticks - own)
                    best[(kind, who)] = min(best.get((kind, who), math.inf), us)
        finally:
            for cls, name, orig in saved:
                setattr(cls, name, orig)
    row = {f"{who}_{kind}_us": round(best[(kind, who)], 2)
           for kind in ("tick", "logic") for who in CONTROLLER_NAMES}
    row["node_side_us"] = round(sum(best[("tick", w)] - best[("logic", w)] for w in CONTROLLER_NAMES), 2)
    row["ticks_us"] = round(sum(best[("tick", w)] for w in CONTROLLER_NAMES), 2)
    print("  per tick (best of %d runs each, us): " % repeats + ", ".join(
        f"{w} {best[('tick', w)]:.1f} (its logic {best[('logic', w)]:.1f})" for w in CONTROLLER_NAMES)
        + f"; the three {row['ticks_us']:.1f}, of which the node side {row['node_side_us']:.1f}")
    return row


def _timer(clock, spent, calls):
    """``wrap(cls, name, key) -> (orig, timed)``: ``timed`` calls ``orig`` and adds its time by
    ``clock`` to ``spent[key]`` and one to ``calls[key]`` (the caller sets ``cls.name = timed``)."""
    def wrap(cls, name, key):
        orig = getattr(cls, name)
        return orig, _timed(orig, clock, spent, calls, key)
    return wrap


def _timed(fn, clock, spent, calls, key):
    """``fn`` adding its time by ``clock`` to ``spent[key]`` and one to ``calls[key]`` per call."""
    def timed(*a, **k):
        c0 = clock()
        try:
            return fn(*a, **k)
        finally:
            spent[key] += clock() - c0
            calls[key] = calls.get(key, 0) + 1
    return timed


def _timer_cost_s(wrap, spent, key):
    """What a timer wrapper (``_timer``'s ``wrap``) counts of itself inside the timed part, and
    costs outside it (by process time), per call [s]: measured around an empty method."""
    class _Empty:
        def tick(self):
            pass
    _, w = wrap(_Empty, "tick", key)
    e = _Empty()
    spent[key] = 0.0
    n = 20000
    c0 = time.process_time()
    for _ in range(n):
        w(e)
    total = time.process_time() - c0
    inside = spent[key] / n
    spent[key] = 0.0
    return inside, (total - inside * n) / n


def speed(repeats=2):
    """The round trip with recording, and where its CPU time goes: inside the plant's integrator
    (PlantSimulator.advance/outputs), inside the recorder (Recorder.write: CDR + MCAP records) and
    inside the controller nodes' ticks (their share of the rest of this recorded run)."""
    import importlib.util

    from aeromovel_twin.model.simulator import PlantSimulator
    from twin_runtime.bag.recorder import Recorder

    # benchmarks/aeromovel.py: the same run_graph as issue 4's figures
    spec = importlib.util.spec_from_file_location("bench_aeromovel", os.path.join(ROOT, "benchmarks", "aeromovel.py"))
    bm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bm)

    spent = {}
    calls = {}
    timed = _timer(time.process_time, spent, calls)
    inside_s, outside_s = _timer_cost_s(timed, spent, "calibration")
    wrapped = [(PlantSimulator, "advance", "plant"), (PlantSimulator, "outputs", "plant"),
               (Recorder, "write", "recorder")]
    wrapped += [(cls, name, "controllers") for cls, name in _controller_ticks()]
    subs = _timed_subscriptions(time.process_time, spent, calls, "callbacks")
    best = None
    rates = []
    for i in range(repeats + 1):
        # run 0..repeats-1 plain (the figure), the last one with the timers (their cost is in it)
        instrument = i == repeats
        spent.update(plant=0.0, recorder=0.0, controllers=0.0, callbacks=0.0)
        calls.clear()
        saved = []
        if instrument:
            for cls, name, key in wrapped:
                orig, w = timed(cls, name, key)
                saved.append((cls, name, orig))
                setattr(cls, name, w)
            saved.append(subs[:3])
            setattr(subs[0], subs[1], subs[3])
        bag = tempfile.mkdtemp(prefix="aeromovel_cl_bench_")
        try:
            shutil.rmtree(bag)
            summary, wall = bm.run_graph(None, bag, graph="aeromovel_closed_loop")
        finally:
            shutil.rmtree(bag, ignore_errors=True)
            for cls, name, orig in saved:
                setattr(cls, name, orig)
        if instrument:
            best["plant_cpu_s"] = spent["plant"]
            best["recorder_cpu_s"] = spent["recorder"]
            best["instrumented_cpu_s"] = summary["_cpu_s"]
            # the controllers' ticks against the rest of the recorded run, each side without
            # what the timers cost (measured around an empty method)
            n_ctl, n_cb, n_all = calls.get("controllers", 0), calls.get("callbacks", 0), sum(calls.values())
            ctl = spent["controllers"] - n_ctl * inside_s
            cb = spent["callbacks"] - n_cb * inside_s
            rest = summary["_cpu_s"] - spent["controllers"] - n_all * outside_s \
                - (n_all - n_ctl) * inside_s        # the callbacks' own time is in the rest here
            best["recorded_controllers_cpu_s"] = ctl
            best["recorded_controllers_share_of_rest"] = ctl / rest
            best["recorded_callbacks_cpu_s"] = cb
            best["recorded_controllers_with_callbacks_share_of_rest"] = (ctl + cb) / (rest - cb)
            break
        row = {"sim_time_s": summary["sim_time_s"], "wall_s": wall, "cpu_s": summary["_cpu_s"],
               "rtf_wall": summary["sim_time_s"] / wall, "rtf_cpu": summary["sim_time_s"] / summary["_cpu_s"],
               "messages": sum(summary["messages"].values())}
        rates.append(round(row["rtf_cpu"], 1))
        if best is None or row["cpu_s"] < best["cpu_s"]:
            best = row
    best["rtf_cpu_all_runs"] = rates
    floor = best["plant_cpu_s"] + best["recorder_cpu_s"]
    best["rtf_ceiling_plant_and_recorder"] = best["sim_time_s"] / floor
    print(f"  closed loop + recording: {best['sim_time_s']} s sim in {best['wall_s']:.2f} s wall / "
          f"{best['cpu_s']:.2f} CPU-s: {best['rtf_wall']:.1f}x wall, {best['rtf_cpu']:.1f}x CPU "
          f"({best['messages']} messages; best of {repeats}, every run by CPU: {rates})")
    print(f"  of an instrumented run's {best['instrumented_cpu_s']:.2f} CPU-s: plant integrator "
          f"{best['plant_cpu_s']:.2f}, recorder {best['recorder_cpu_s']:.2f}: with every node and "
          f"delivery free the graph would run at {best['rtf_ceiling_plant_and_recorder']:.0f}x; "
          f"controllers' ticks {best['recorded_controllers_cpu_s']:.3f} CPU-s = "
          f"{100 * best['recorded_controllers_share_of_rest']:.1f} % on top of the rest of this "
          f"recorded run; with their subscription callbacks ({best['recorded_callbacks_cpu_s']:.3f} "
          f"CPU-s) {100 * best['recorded_controllers_with_callbacks_share_of_rest']:.1f} %")
    return best


def controller_share(repeats=2):
    """CPU seconds inside the controller nodes' ticks vs the whole graph run (no recording)."""
    from twin_runtime.graph import build_local

    spent = {"t": 0.0}
    calls = {}
    wrap = _timer(time.process_time, spent, calls)
    # the timing itself costs: measured around an empty method, subtracted per call
    per_call_inside, per_call_outside = _timer_cost_s(wrap, spent, "t")

    best = None
    subs = _timed_subscriptions(time.process_time, spent, calls, "cb")
    for _ in range(repeats):
        saved = [subs[:3]]
        setattr(subs[0], subs[1], subs[3])
        for cls, name in _controller_ticks():
            orig, timed = wrap(cls, name, "t")
            saved.append((cls, name, orig))
            setattr(cls, name, timed)
        spent["t"] = spent["cb"] = 0.0
        calls.clear()
        try:
            c0 = time.process_time()
            b = build_local("aeromovel_closed_loop", log_stream=io.StringIO())
            b.run()
            total = time.process_time() - c0
        finally:
            for cls, name, orig in saved:
                setattr(cls, name, orig)
        # the controllers' own time (minus what the timer counts of itself) against the rest of
        # the graph (minus the wrapper's cost outside the timed part)
        n, n_cb = calls.get("t", 0), calls.get("cb", 0)
        ctl = spent["t"] - n * per_call_inside
        cb = spent["cb"] - n_cb * per_call_inside
        # (the callbacks' own time is in the rest of the first share, out of it in the second)
        rest = total - spent["t"] - (n + n_cb) * per_call_outside - n_cb * per_call_inside
        row = {"total_cpu_s": total, "controllers_cpu_s": ctl, "calls": n,
               "timer_overhead_us_per_call": 1e6 * (per_call_inside + per_call_outside),
               "controllers_share_of_rest": ctl / rest,
               "callbacks_cpu_s": cb, "callback_calls": n_cb,
               "controllers_with_callbacks_share_of_rest": (ctl + cb) / (rest - cb)}
        if best is None or total < best["total_cpu_s"]:
            best = row
    # the open-loop graph, same local backend, for comparison
    c0 = time.process_time()
    b = build_local("aeromovel", log_stream=io.StringIO())
    b.run(best and 200.0)
    best["open_loop_cpu_s_200s"] = time.process_time() - c0
    print(f"  controllers' ticks: {best['controllers_cpu_s']:.3f} CPU-s of {best['total_cpu_s']:.3f} "
          f"(= {100 * best['controllers_share_of_rest']:.1f} % on top of the rest of the graph; "
          f"{best['calls']} calls, timing overhead {best['timer_overhead_us_per_call']:.2f} us per call "
          f"subtracted); with their subscription callbacks ({best['callbacks_cpu_s']:.3f} CPU-s, "
          f"{best['callback_calls']} calls) {100 * best['controllers_with_callbacks_share_of_rest']:.1f} %; the "
          f"open-loop graph over the same 200 s: {best['open_loop_cpu_s_200s']:.3f} CPU-s")
    return best


@contextlib.contextmanager
def _published_by_others(skip, on_skipped=None):
    """While active: a sha256 of every message published by a node not in ``skip`` (its topic and
    data, in publish order; ``.hexdigest()`` after the run), and ``on_skipped(publisher, msg)`` for
    the others."""
    import hashlib

    from twin_runtime.backends.local import LocalPublisher

    h = hashlib.sha256()
    orig = LocalPublisher.publish

    def publish(self, msg):
        if self._node in skip:
            if on_skipped is not None:
                on_skipped(self, msg)
        else:
            h.update(self._topic.name.encode())
            h.update(repr(getattr(msg, "data", msg)).encode())
        orig(self, msg)
    LocalPublisher.publish = publish
    try:
        yield h
    finally:
        LocalPublisher.publish = orig


def _capture_controller_messages():
    """One closed-loop run (no recording): every message each controller node publishes, as
    {node: {t_ns: [(topic, msg_type, msg), ...]}} in publish order, and the sha256 of every other
    node's messages (``_published_by_others``)."""
    from twin_runtime.graph import build_local

    by_node = {n: {} for n in CONTROLLER_NODES}
    b = build_local("aeromovel_closed_loop", log_stream=io.StringIO())

    def keep(pub, msg):
        by_node[pub._node].setdefault(b.graph.now_ns, []).append((pub._topic.name, pub._type, msg))
    with _published_by_others(CONTROLLER_NODES, keep) as h:
        b.run()
    return by_node, h.hexdigest()


def _publishers(node, by_t):
    """{topic: publisher} on ``node`` for every topic of the recorded messages ``by_t``
    ({t_ns: [(topic, type, msg)]})."""
    pubs = {}
    for msgs in by_t.values():
        for topic, cls, _ in msgs:
            if topic not in pubs:
                pubs[topic] = node.create_publisher(cls, topic, 10)
    return pubs


def _player_class(by_t):
    """A node class that publishes the recorded messages ``by_t`` ({t_ns: [(topic, type, msg)]},
    the message objects built beforehand) at their times, from one timer at the controllers' tick."""
    ns = int(round(TICK_S * 1e9))
    assert all(t > 0 and t % ns == 0 for t in by_t), "a controller message off its tick: not replayable"

    class Player:
        def __init__(self, node):
            pubs = _publishers(node, by_t)
            at = {t: [(pubs[topic].publish, msg) for topic, _, msg in msgs] for t, msgs in by_t.items()}
            clock = node.get_clock()

            def play():
                for publish, msg in at.get(clock.now().nanoseconds, ()):
                    publish(msg)
            node.create_timer(TICK_S, play)
    return Player


def _replay_graph(by_node, replaced=CONTROLLER_NODES):
    """The closed-loop graph with the controller nodes ``replaced`` swapped for ONE player of their
    recorded messages, in the place of the first of them (they follow one another in the graph
    file, and each publishes from its timer only: the timers fire in graph-file order, so the
    messages of one instant, node after node, are in the order they were published, and the other
    nodes see them at the same point of each tick). Returns the BuiltGraph; its player node is
    ``REPLAY_NODE``."""
    from twin_runtime.graph import NodeSpec

    def rewrite(nodes, mod):
        names = [n.name for n in nodes]
        where = sorted(names.index(r) for r in replaced)
        assert where == list(range(where[0], where[0] + len(where))), "replaced nodes not consecutive"
        merged = {}
        for i in where:
            for t, msgs in by_node[names[i]].items():
                merged.setdefault(t, []).extend(msgs)
        setattr(mod, "Player", _player_class(merged))
        kept = [n for n in nodes if n.name not in replaced]
        kept.insert(where[0], NodeSpec(name=REPLAY_NODE, executable=f"{mod.__name__}:Player"))
        return kept
    return _rebuilt_graph("_aeromovel_control_players", rewrite)


def _rebuilt_graph(module_name, rewrite):
    """The closed-loop graph with its node list replaced by ``rewrite(nodes, module)``, whose new
    NodeSpecs name classes that ``rewrite`` put into ``module`` (registered as ``module_name``)."""
    import dataclasses
    import types

    from twin_runtime.graph import build_local, load_graph

    mod = types.ModuleType(module_name)
    sys.modules[module_name] = mod
    spec = load_graph("aeromovel_closed_loop")
    return build_local(dataclasses.replace(spec, nodes=rewrite(list(spec.nodes), mod)),
                       log_stream=io.StringIO())


def _plant_digest(b, skip):
    """Runs the built graph ``b``: the sha256 of every message its nodes not in ``skip`` publish
    (``_published_by_others``), to compare with ``_capture_controller_messages``' one."""
    with _published_by_others(skip) as h:
        b.run()
    return h.hexdigest()


def _cpu_of_run(build, record):
    """Process CPU seconds of ``build()``'s run (and of closing its recorder when ``record``)."""
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.msg import type_name

    b = build()
    tmp = rec = None
    if record:
        # (in memory where there is a tmpfs: the page cache's writes to a disk vary by 2x here)
        tmp = tempfile.mkdtemp(prefix="bench_ctl_", dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
        rec = Recorder(os.path.join(tmp, "bag"))
        b.graph.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    c0 = time.process_time()
    b.run()
    if rec is not None:
        rec.close()
    cpu = time.process_time() - c0
    if tmp:
        shutil.rmtree(tmp, ignore_errors=True)
    return cpu


def controllers_added(repeats=5, per_node=False):
    """What the controllers add to the graph's run time, measured directly (no timers inside the
    graph): the CPU time of the closed-loop run against the same graph with the three controller
    nodes replaced by one player of their recorded messages (the plant, sensors and summary then see
    the same messages at the same times: checked by the sha256 of everything they publish), both
    without and with recording (the Recorder as `run --record`, closed included), best of
    ``repeats`` runs each, interleaved. ``per_node``: also each controller alone replaced (what
    that one adds; without recording)."""
    from twin_runtime.graph import build_local

    by_node, digest = _capture_controller_messages()
    variants = {"all": CONTROLLER_NODES}
    if per_node:
        variants.update({n: (n,) for n in CONTROLLER_NODES})
    same = all(_plant_digest(_replay_graph(by_node, replaced), {REPLAY_NODE, *CONTROLLER_NODES})
               == digest for replaced in variants.values())
    if not same:
        print("  WARNING: a replayed graph's plant/sensors messages differ from the closed "
              "loop's: the figures below are not valid")

    builds = {("closed", False): lambda: build_local("aeromovel_closed_loop", log_stream=io.StringIO()),
              ("all", False): lambda: _replay_graph(by_node)}
    builds[("closed", True)] = builds[("closed", False)]
    builds[("all", True)] = builds[("all", False)]
    for name, replaced in variants.items():
        if name != "all":
            builds[(name, False)] = lambda replaced=replaced: _replay_graph(by_node, replaced)
    best, runs = {}, {}
    for _ in range(repeats):
        for (kind, record), build in builds.items():
            cpu = _cpu_of_run(build, record)
            runs.setdefault((kind, record), []).append(round(cpu, 3))
            best[(kind, record)] = min(best.get((kind, record), math.inf), cpu)
    row = {"replay_identical": same,
           "n_controller_messages": sum(len(m) for v in by_node.values() for m in v.values())}
    for record, label in ((False, "unrecorded"), (True, "recorded")):
        c, r = best[("closed", record)], best[("all", record)]
        row[f"{label}_closed_cpu_s"] = c
        row[f"{label}_without_controllers_cpu_s"] = r
        row[f"{label}_added"] = (c - r) / r
        row[f"{label}_runs_closed"] = runs[("closed", record)]
        row[f"{label}_runs_without"] = runs[("all", record)]
        # each closed-loop run against the replay run next to it in time (the host's load drifts
        # slowly): the median of those ratios, less sensitive to a few lucky runs than the best
        pairs = sorted(a / b - 1.0 for a, b in zip(runs[("closed", record)], runs[("all", record)]))
        row[f"{label}_added_median_of_pairs"] = pairs[len(pairs) // 2]
    text = ""
    if per_node:
        c = best[("closed", False)]
        row["per_node_cpu_s"] = {n: c - best[(n, False)] for n in CONTROLLER_NODES}
        text = "; each alone (without recording): " + ", ".join(
            f"{n.replace('aeromovel_', '')} {1e3 * v:.0f} ms ({1e6 * v / (200.0 / TICK_S):.1f} us a tick)"
            for n, v in row["per_node_cpu_s"].items())
    print(f"  the controllers add (closed loop vs the same graph with their messages replayed, "
          f"best of {repeats} CPU-s each, {'identical' if same else 'DIFFERENT'} plant/sensor messages): "
          f"without recording {row['unrecorded_closed_cpu_s']:.3f} vs "
          f"{row['unrecorded_without_controllers_cpu_s']:.3f} = +{100 * row['unrecorded_added']:.1f} %; "
          f"with recording {row['recorded_closed_cpu_s']:.3f} vs "
          f"{row['recorded_without_controllers_cpu_s']:.3f} = +{100 * row['recorded_added']:.1f} %; "
          f"median of the run-by-run ratios +{100 * row['unrecorded_added_median_of_pairs']:.1f} % / "
          f"+{100 * row['recorded_added_median_of_pairs']:.1f} %" + text)
    return row


IO_PREFIX = "io_only_"


def _recorded_outputs(node, by_t):
    """``emit(now_ns)``: builds (fresh objects from their values, as a controller builds them from
    its outputs) and publishes, from ``node``, the messages ``by_t`` ({t_ns: [(topic, type, msg)]})
    recorded at ``now_ns``."""
    from array import array

    from twin_runtime.msg import Float64MultiArray

    pubs = _publishers(node, by_t)
    at = {t: [(pubs[topic].publish, cls, list(msg.data) if cls is Float64MultiArray else msg.data)
              for topic, cls, msg in msgs] for t, msgs in by_t.items()}

    def emit(now_ns):
        for publish, cls, data in at.get(now_ns, ()):
            publish(cls(data=array('d', data)) if cls is Float64MultiArray else cls(data=data))
    return emit


def _io_only_class(by_t, topics):
    """A node class with a controller's subscriptions (``topics``: [(msg_type, topic)]) and its
    outputs (``by_t``: its recorded messages, {t_ns: [(topic, type, msg)]}) and nothing between:
    each callback does the least a node does with an input (a Float64 checked finite and stored,
    anything else stored), and the timer, at the controllers' tick, reads the clock and builds and
    publishes the messages the controller published at that instant (``_recorded_outputs``). What
    three controllers with no control logic and no change detection would cost."""
    from twin_runtime.msg import Float64

    class IoOnly:
        def __init__(self, node):
            store = [0.0] * len(topics)
            for i, (cls, topic) in enumerate(topics):
                if cls is Float64:
                    def cb(msg, i=i):
                        v = msg.data
                        if v - v == 0.0:
                            store[i] = v
                else:
                    def cb(msg, i=i):
                        store[i] = msg.data
                node.create_subscription(cls, topic, cb, 10)
            emit = _recorded_outputs(node, by_t)
            clock = node.get_clock()
            node.create_timer(TICK_S, lambda: emit(clock.now().nanoseconds))
    return IoOnly


def _swapped_graph(module_name, swap):
    """The closed-loop graph with each controller node's NodeSpec replaced, in its place, by
    ``swap(spec, module)`` (``_rebuilt_graph``)."""
    return _rebuilt_graph(module_name, lambda nodes, mod: [
        swap(n, mod) if n.name in CONTROLLER_NODES else n for n in nodes])


def _io_only_graph(by_node, subs):
    """The closed-loop graph with each controller node swapped, in its place, for an
    ``_io_only_class`` node (named ``IO_PREFIX`` + its name) with its subscriptions ``subs[name]``
    and its recorded messages ``by_node[name]``."""
    from twin_runtime.graph import NodeSpec

    def swap(n, mod):
        cls_name = f"IoOnly_{CONTROLLER_NODES.index(n.name)}"
        setattr(mod, cls_name, _io_only_class(by_node[n.name], subs[n.name]))
        return NodeSpec(name=IO_PREFIX + n.name, executable=f"{mod.__name__}:{cls_name}")
    return _swapped_graph("_aeromovel_control_io_only", swap)


def _least_outputs_graph(by_node):
    """The closed-loop graph with the three controller nodes as they are (names, parameters,
    subscriptions, readiness checks, control logic) but the least output stage: each tick's
    outputs are computed and dropped, and the node publishes instead the messages it published at
    that tick in the closed loop (``_recorded_outputs``; no change detection, no ownership rules).
    The node classes' ``_publish`` / ``_publish_closed`` are what is swapped."""
    import dataclasses

    from aeromovel_twin.nodes.brake_controller import BrakeControllerNode
    from aeromovel_twin.nodes.trajectory_controller import TrajectoryControllerNode
    from aeromovel_twin.nodes.trip_sequencer import TripSequencerNode

    classes = {"aeromovel_trajectory_controller": (TrajectoryControllerNode, "_publish"),
               "aeromovel_brake_controller": (BrakeControllerNode, "_publish"),
               "aeromovel_trip_sequencer": (TripSequencerNode, "_publish_closed")}
    assert set(classes) == set(CONTROLLER_NODES)

    def swap(n, mod):
        base, method = classes[n.name]
        recorded = by_node[n.name]

        def __init__(self, node):
            base.__init__(self, node)
            self._emit_recorded = _recorded_outputs(node, recorded)

        def publish(self, now_ns, *outputs):
            self._emit_recorded(now_ns)
        cls = type(f"LeastOutputs{base.__name__}", (base,), {"__init__": __init__, method: publish})
        setattr(mod, cls.__name__, cls)
        return dataclasses.replace(n, executable=f"{mod.__name__}:{cls.__name__}")
    return _swapped_graph("_aeromovel_control_least_outputs", swap)


def _controller_subscriptions():
    """{controller node: [(msg_type, topic)]}, read from a built closed-loop graph."""
    from twin_runtime.graph import build_local

    closed = build_local("aeromovel_closed_loop", log_stream=io.StringIO()).graph
    return {n: [(t.msg_type, t.name) for t in closed.topics.values() for o in t.owners if o == n]
            for n in CONTROLLER_NODES}


def node_floor(repeats=12):
    """What the design's node structure costs before any control logic, without and with
    recording, best of ``repeats`` each, interleaved:

    * ``empty``: the replayed graph (the controllers' messages from one player, ``_replay_graph``)
      plus three EMPTY nodes with the three controllers' timers (each reading the clock) and their
      subscriptions (no-op callbacks; taken from a built closed-loop graph);
    * ``io_only``: the closed-loop graph with the three controllers swapped for nodes with their
      subscriptions and their outputs and no control logic (``_io_only_class``: inputs checked
      and stored, the recorded outputs built and published at the controllers' ticks; the plant's
      messages are then the closed loop's, checked by the sha256);
    * ``least_outputs``: the three controllers as they are but for their output stage, which only
      builds and publishes their recorded messages (``_least_outputs_graph``; same check);

    each against the replayed graph (``replay``) and the closed loop (``closed``)."""
    from twin_runtime.graph import build_local

    subs = _controller_subscriptions()
    by_node, digest = _capture_controller_messages()
    io_same = (_plant_digest(_io_only_graph(by_node, subs), {IO_PREFIX + n for n in CONTROLLER_NODES})
               == digest and _plant_digest(_least_outputs_graph(by_node), set(CONTROLLER_NODES)) == digest)
    if not io_same:
        print("  WARNING: the io-only or least-outputs graph's plant/sensors messages differ from "
              "the closed loop's")

    def with_empty_nodes():
        b = _replay_graph(by_node)
        for name, topics in subs.items():
            node = b.graph.create_node(f"empty_{name}")
            for cls, topic in topics:
                node.create_subscription(cls, topic, lambda msg: None, 10)
            clock = node.get_clock()
            node.create_timer(TICK_S, lambda clock=clock: clock.now().nanoseconds)
        return b

    builds = {"closed": lambda: build_local("aeromovel_closed_loop", log_stream=io.StringIO()),
              "replay": lambda: _replay_graph(by_node), "empty": with_empty_nodes,
              "io_only": lambda: _io_only_graph(by_node, subs),
              "least_outputs": lambda: _least_outputs_graph(by_node)}
    best = {}
    for _ in range(repeats):
        for record in (False, True):
            for kind, build in builds.items():
                best[(kind, record)] = min(best.get((kind, record), math.inf),
                                           _cpu_of_run(build, record))
    n = 200.0 / TICK_S
    row = {"plant_messages_identical": io_same}
    for record, label in ((False, "unrecorded"), (True, "recorded")):
        r = best[("replay", record)]
        for kind in builds:
            row[f"{label}_{kind}_cpu_s"] = best[(kind, record)]
            if kind != "replay":
                row[f"{label}_{kind}_added"] = (best[(kind, record)] - r) / r
                row[f"{label}_{kind}_added_us_per_tick"] = 1e6 * (best[(kind, record)] - r) / n
        print(f"  {label} (best of {repeats}): against the graph with the controllers' messages "
              f"replayed ({r:.3f} CPU-s), three empty nodes with their timers and "
              f"{sum(map(len, subs.values()))} subscriptions add "
              f"+{row[f'{label}_empty_added_us_per_tick']:.1f} us a tick "
              f"(+{100 * row[f'{label}_empty_added']:.1f} %); three nodes with their inputs and "
              f"outputs and no control logic "
              f"+{row[f'{label}_io_only_added_us_per_tick']:.1f} us a tick "
              f"(+{100 * row[f'{label}_io_only_added']:.1f} %); the controllers with the least "
              f"output stage (their inputs and logic as they are) "
              f"+{row[f'{label}_least_outputs_added_us_per_tick']:.1f} us a tick "
              f"(+{100 * row[f'{label}_least_outputs_added']:.1f} %); the controllers "
              f"+{row[f'{label}_closed_added_us_per_tick']:.1f} us a tick "
              f"(+{100 * row[f'{label}_closed_added']:.1f} %)")
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the loaded/empty stops and the speed only")
    ap.add_argument("--speed-only", action="store_true",
                    help="the speed figures only (the round trip with recording, the controllers' share)")
    ap.add_argument("--repeats", type=int, default=5,
                    help="runs of each speed figure, the best one counts (default 5: this kind of "
                         "shared machine varies by 1.5-2x from run to run)")
    ap.add_argument("--per-node", action="store_true",
                    help="also what each controller node alone adds (replaying only its messages; "
                         "noisier: each is a few ms)")
    ap.add_argument("--floor", action="store_true",
                    help="only what three empty nodes with the controllers' timers and "
                         "subscriptions add (the node structure's floor), three nodes with "
                         "their inputs and outputs but no control logic, and the controllers "
                         "with the least output stage")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: accepted >= 1")
    print(f"machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    res = {}
    if args.floor:
        res["floor"] = node_floor(repeats=max(args.repeats, 12))
        print(json.dumps(res))
        return 0
    if args.speed_only:
        res["speed"] = speed(repeats=args.repeats)
        res["controllers"] = controller_share(repeats=args.repeats)
        res["controllers"]["per_tick"] = per_tick_breakdown(repeats=args.repeats)
        res["controllers"]["added"] = controllers_added(repeats=args.repeats, per_node=args.per_node)
        print(json.dumps(res))
        return 0
    print("stop error, comfort, tracking, PPU dip (one set of gains, sensor noise on):")
    res["stops"] = stops(masses=(5620.0, 10922.0) if args.quick else MASSES)
    print("the same controller with the mass estimator off (fixed gains for the loaded vehicle):")
    res["stops_estimator_off"] = stops(["aeromovel_brake_controller.mass_estimator.enabled=0"],
                                       masses=(5620.0, 10922.0), label="estimator off")
    if not args.quick:
        print("ABS at full brake demand, mu = 0.025:")
        res["abs"] = abs_figures()
        print("watchdog:")
        res["watchdog"] = [watchdog("aeromovel_trajectory_controller", 40.0, 80.0),
                           watchdog("aeromovel_brake_controller", 62.0, 100.0)]
    print("speed:")
    res["speed"] = speed(repeats=args.repeats)
    res["controllers"] = controller_share(repeats=args.repeats)
    res["controllers"]["per_tick"] = per_tick_breakdown(repeats=args.repeats)
    res["controllers"]["added"] = controllers_added(repeats=args.repeats, per_node=args.per_node)
    errs = [abs(r["stop_error_m"]) for r in res["stops"]]
    res["max_abs_stop_error_m"] = max(errs)
    res["max_abs_acceleration_mps2"] = max(r["max_abs_acceleration_mps2"] for r in res["stops"])
    res["max_abs_jerk_mps3"] = max(r["max_abs_jerk_mps3"] for r in res["stops"])
    res["max_ppu_dip_mps"] = max(r["ppu_dip_mps"] for r in res["stops"] if r["ppu_dip_mps"] is not None)
    print(f"summary: max |stop error| {res['max_abs_stop_error_m']:.4f} m (<= 0.05), max |a| "
          f"{res['max_abs_acceleration_mps2']:.3f} (<= 1), max |jerk| {res['max_abs_jerk_mps3']:.3f} (<= 1), "
          f"max PPU dip {res['max_ppu_dip_mps']:.3f} m/s (<= 0.5), rtf with recording "
          f"{res['speed']['rtf_wall']:.1f}x wall / {res['speed']['rtf_cpu']:.1f}x CPU (>= 200), controllers "
          f"+{100 * res['controllers']['controllers_share_of_rest']:.1f} % by their ticks, "
          f"+{100 * res['controllers']['added']['unrecorded_added']:.1f} % / "
          f"+{100 * res['controllers']['added']['recorded_added']:.1f} % to the graph's run time "
          f"without / with recording (< 15 %)")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
