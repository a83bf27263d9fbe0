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
* speed: the round trip as `pneumatic-twins run aeromovel_closed_loop --json` (in-process), with
  every topic recorded (`--record DIR`) and without: real-time factor by CPU time (the figure: this
  machine is shared) and by wall time, the best of ``--repeats`` runs each.

The last line is one JSON object with every figure.

    python benchmarks/aeromovel_control.py            # everything (~2-4 min)
    python benchmarks/aeromovel_control.py --quick    # the loaded/empty stops and the speed only
    python benchmarks/aeromovel_control.py --speed-only
"""
from __future__ import annotations

import argparse
import contextlib
import io
import json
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
from aeromovel_twin.analysis.energy_floor import energy_floor  # noqa: E402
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


PL = "aeromovel_plant"
ACT = PL + ".actuators"
#: the plant's off-nominal cases of issue 22's robustness matrix (the controllers unchanged: one set
#: of gains, their own estimates); each runs for the empty and the fully loaded vehicle
MATRIX_MASSES = (5620.0, 11500.0)
SEAL_TABLE = [f"{PL}.line.seal_positions_m=[0.0, 200.0, 450.0, 655.0]",
              f"{PL}.line.seal_friction_factor=[1.0, 1.4, 0.8, 1.2]",
              f"{PL}.line.seal_leak_factor=[1.0, 3.0, 1.5, 2.0]"]
WORST_LOADED = [f"{PL}.adhesion.friction_coefficient=0.015", f"{PL}.leakage.piston_leak_area_m2=0.015",
                f"{PL}.blower.mass_flow_max_kgps=23.44", f"{PL}.blower.pressure_max_pa=19200.0",
                f"{PL}.gas.atmospheric_pressure_pa=98325.0", f"{PL}.vehicle.wheel_radius_m=0.245"]
MATRIX = [
    ("nominal", []),
    ("mu 0.015", [f"{PL}.adhesion.friction_coefficient=0.015"]),
    ("piston leakage x3", [f"{PL}.leakage.piston_leak_area_m2=0.015"]),
    ("seal table (friction 0.8-1.4, leakage x1-x3)", SEAL_TABLE),
    ("blower flow and pressure -20 %", [f"{PL}.blower.mass_flow_max_kgps=23.44",
                                        f"{PL}.blower.pressure_max_pa=19200.0"]),
    ("ambient -3 kPa", [f"{PL}.gas.atmospheric_pressure_pa=98325.0"]),
    ("ambient +3 kPa", [f"{PL}.gas.atmospheric_pressure_pa=104325.0"]),
    ("wheel radius -2 %", [f"{PL}.vehicle.wheel_radius_m=0.245"]),
    ("wheel radius +2 %", [f"{PL}.vehicle.wheel_radius_m=0.255"]),
    ("encoder 0.1 m", ["aeromovel_sensors.pulse_resolution_m=0.1"]),
    ("valves 1 s full stroke", [f"{ACT}.vp_stroke_time_s=1.0", f"{ACT}.va_stroke_time_s=1.0",
                                f"{ACT}.ppu_stroke_time_s=1.0"]),
    ("valves 2 s", [f"{ACT}.vp_stroke_time_s=2.0", f"{ACT}.va_stroke_time_s=2.0",
                    f"{ACT}.ppu_stroke_time_s=2.0"]),
    ("valves 3 s (the open-loop graph's)", [f"{ACT}.vp_stroke_time_s=3.0", f"{ACT}.va_stroke_time_s=3.0",
                                            f"{ACT}.ppu_stroke_time_s=3.0"]),
    ("valves 5 s", [f"{ACT}.vp_stroke_time_s=5.0", f"{ACT}.va_stroke_time_s=5.0",
                    f"{ACT}.ppu_stroke_time_s=5.0"]),
    ("blower drive ramp 3x slower (45 s)", [f"{ACT}.blower_ramp_s=45.0"]),
    ("blower 500 kg m^2 on a 40 s ramp, lag 0.2 s, brake 0.6 s (the plant's defaults but the strokes)",
     [f"{ACT}.blower_inertia_kgm2=500.0", f"{ACT}.blower_ramp_s=40.0", f"{ACT}.valve_lag_s=0.2",
      f"{ACT}.brake_rise_time_s=0.6", f"{ACT}.brake_lag_s=0.1"]),
    ("worst 1: mu 0.015, leakage x3, blower -20 %, ambient -3 kPa, radius -2 %", WORST_LOADED),
    ("worst 2: mu 0.015, ambient +3 kPa, radius +2 %, encoder 0.1 m, seal table",
     [f"{PL}.adhesion.friction_coefficient=0.015", f"{PL}.gas.atmospheric_pressure_pa=104325.0",
      f"{PL}.vehicle.wheel_radius_m=0.255", "aeromovel_sensors.pulse_resolution_m=0.1", *SEAL_TABLE]),
    ("worst 3: valves 1 s, blower ramp 45 s, leakage x3, blower -20 %",
     [f"{ACT}.vp_stroke_time_s=1.0", f"{ACT}.va_stroke_time_s=1.0", f"{ACT}.ppu_stroke_time_s=1.0",
      f"{ACT}.blower_ramp_s=45.0", f"{PL}.leakage.piston_leak_area_m2=0.015",
      f"{PL}.blower.mass_flow_max_kgps=23.44", f"{PL}.blower.pressure_max_pa=19200.0"]),
]


def matrix(cases=MATRIX, masses=MATRIX_MASSES):
    """One closed-loop round trip per case and mass: per leg the stop error (None: no arrival
    within the 200 s, the stop position then), |a|, |jerk|, trip time, blower energy."""
    out = []
    for label, sets in cases:
        for m in masses:
            s, rec = run_graph(sets=[mass_set(m), *sets])
            legs = s["legs"]
            row = {"case": label, "mass_kg": m, "legs": [], "ok": len(legs) == 2}
            for leg in legs:
                err = leg["stop_error_m"]
                row["legs"].append({k: leg[k] for k in ("to", "stop_error_m", "stop_position_m",
                                                        "max_abs_acceleration_mps2", "max_abs_jerk_mps3",
                                                        "trip_time_s", "blower_energy_kwh")})
                row["ok"] = row["ok"] and err is not None and abs(err) <= 0.05 \
                    and leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0
            out.append(row)
            print("  " + matrix_line(row))
    return out


def _fmt(v, f):
    return "-" if v is None else format(v, f)


def matrix_line(row):
    """One markdown table row: case | mass | per leg stop error, |a|, |jerk| | ok."""
    cells = []
    for leg in row["legs"][:2]:
        err = leg["stop_error_m"]
        e = _fmt(err, "+.3f") if err is not None else f"no arrival ({_fmt(leg['stop_position_m'], '.2f')} m)"
        cells.append(f"{e} | {_fmt(leg['max_abs_acceleration_mps2'], '.2f')} | "
                     f"{_fmt(leg['max_abs_jerk_mps3'], '.2f')}")
    while len(cells) < 2:
        cells.append("no arrival | - | -")
    return (f"| {row['case']} | {row['mass_kg']:.0f} | " + " | ".join(cells)
            + f" | {'yes' if row['ok'] else '**no**'} |")


TC = "aeromovel_trajectory_controller"
#: the energy trade-off's controller variants: (label, --set strings)
ENERGY_MODES = (("Vp1 throttling, blower at 180 rad/s (mode 0)", [f"{TC}.cascade.mode=0"]),
                ("coordinated blower + Vp1 (mode 2, the default)", []),
                ("mode 2, coasting the last 120 m of the cruise",
                 [f"{TC}.profile.coast_m=120.0",
                  "aeromovel_trip_sequencer.closed_loop.braking_decel_min_mps2=0.2"]),
                ("mode 2, coasting where the leg time allows (71.5 s)",
                 [f"{TC}.profile.coast_trip_time_s=71.5",
                  "aeromovel_trip_sequencer.closed_loop.braking_decel_min_mps2=0.2"]))
V_MAX_SWEEP = (11.0, 11.5, 12.0, 12.5, 13.0)


def energy_tradeoff(mass=11500.0, v_maxes=V_MAX_SWEEP, modes=ENERGY_MODES):
    """Blower shaft energy per round trip [kWh] against the longer leg's trip time [s], per
    controller variant (``ENERGY_MODES``) over the profile's v_max (a ``--set`` of
    ``aeromovel_trajectory_controller.profile.v_max_mps``), with the round trip's stop errors and
    comfort figures, and the lower bound ``energy_floor`` of the same profile."""
    out = []
    for mode, extra in modes:
        for v in v_maxes:
            # long enough for the slowest round trip (two legs of ~100 s and the 30 s dwell)
            s, _ = run_graph(sets=[mass_set(mass), f"{TC}.profile.v_max_mps={v}", *extra], duration_s=280.0)
            legs = s["legs"]
            fl = energy_floor(mass, v)
            done = len(legs) == 2 and all(l["trip_time_s"] is not None for l in legs)
            row = {"mode": mode, "v_max_mps": v, "round_trip_kwh": s["blower_energy_kwh"],
                   "trip_time_s": max(l["trip_time_s"] for l in legs) if done else None,
                   "max_abs_stop_error_m": max(abs(l["stop_error_m"]) for l in legs) if done else None,
                   "max_abs_acceleration_mps2": max(l["max_abs_acceleration_mps2"] for l in legs),
                   "max_abs_jerk_mps3": max(l["max_abs_jerk_mps3"] for l in legs),
                   "floor_kwh": fl["kwh"], "floor_leg_s": max(fl["legs_s"])}
            out.append(row)
            print(f"  {mode:48s} v_max {v:4.1f} m/s: {row['round_trip_kwh']:.2f} kWh per round trip "
                  f"(floor {row['floor_kwh']:.2f}), longer leg {row['trip_time_s']} s, max |stop error| "
                  f"{row['max_abs_stop_error_m']} m, |a| {row['max_abs_acceleration_mps2']:.3f}, "
                  f"|jerk| {row['max_abs_jerk_mps3']:.3f}")
    return out


#: the trade-off's targets (issue 22): energy per round trip [kWh], time per leg [s]
ENERGY_TARGET_KWH = 1.9
LEG_TIME_TARGET_S = 72.0
#: a style per controller variant, in ENERGY_MODES' order: (marker, size, filled, line style);
#: the later variants smaller and filled, so a point two variants share shows both markers
_STYLES = (("o", 7, True, "-"), ("s", 10, False, "-"), ("^", 7, True, "--"), ("D", 4, True, ":"))


def _place_labels(fig, ax, points, taken):
    """Label each (x, y, text) point next to it, at the first of four offsets whose box overlaps no
    label placed before (``taken``: their window boxes), else not at all (a point two curves share
    is labelled once by the caller)."""
    r = fig.canvas.get_renderer()
    for x, y, text in points:
        for dx, dy, ha, va in ((4, 3, "left", "bottom"), (4, -3, "left", "top"),
                               (-4, 3, "right", "bottom"), (-4, -3, "right", "top")):
            t = ax.annotate(text, (x, y), textcoords="offset points", xytext=(dx, dy), fontsize=7,
                            ha=ha, va=va)
            box = t.get_window_extent(r)
            if not any(box.overlaps(b) for b in taken):
                taken.append(box)
                break
            t.remove()


def plot_energy_tradeoff(rows, path):
    """docs/img/control_energy_tradeoff.png from ``energy_tradeoff``'s rows: energy per round trip
    against the longer leg's time, one curve per controller variant (the labels: v_max [m/s]), on
    a y axis broken between the throttling mode 0 (~8 kWh) and the coordinated mode 2 (~2-3 kWh),
    with the profile's energy floor and the targets."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    curves = {m: [r for r in rows if r["mode"] == m and r["trip_time_s"] is not None] for m in modes}
    hi = [m for m in modes if curves[m] and min(r["round_trip_kwh"] for r in curves[m]) > 5.0]
    fig, (top, bot) = plt.subplots(2, 1, sharex=True, figsize=(7.6, 6.4),
                                   gridspec_kw={"height_ratios": (1, 2.6), "hspace": 0.06})
    handles = []
    for k, mode in enumerate(modes):
        marker, size, filled, ls = _STYLES[k % len(_STYLES)]
        colour = f"C{k}"
        rr = curves[mode]
        ax = top if mode in hi else bot
        (line,) = ax.plot([r["trip_time_s"] for r in rr], [r["round_trip_kwh"] for r in rr],
                          ls=ls, color=colour, marker=marker, ms=size, lw=1.8 if filled else 2.4,
                          mfc=colour if filled else "none", mec=colour, mew=1.5, label=mode,
                          zorder=2 + k)
        handles.append(line)
    fl = sorted({(r["floor_leg_s"], r["floor_kwh"]) for r in rows})
    (floor,) = bot.plot([q[0] for q in fl], [q[1] for q in fl], "k--", lw=1.0,
                        label="floor of the planned profile (energy_floor; its own leg time)")
    target = bot.axhline(ENERGY_TARGET_KWH, color="r", lw=0.9, ls="--",
                         label=f"target {ENERGY_TARGET_KWH:g} kWh per round trip")
    for ax in (top, bot):
        leg_line = ax.axvline(LEG_TIME_TARGET_S, color="k", lw=0.9, ls=":",
                              label=f"target {LEG_TIME_TARGET_S:g} s per leg")
        ax.grid(True, lw=0.3)
    handles += [floor, target, leg_line]
    # the broken y axis: the two panels' facing spines hidden, diagonal marks on the left and right
    top.spines["bottom"].set_visible(False)
    bot.spines["top"].set_visible(False)
    top.tick_params(bottom=False)
    kw = dict(marker=[(-1, -0.5), (1, 0.5)], markersize=10, linestyle="none", color="k", mec="k",
              mew=1, clip_on=False)
    top.plot([0, 1], [0, 0], transform=top.transAxes, **kw)
    bot.plot([0, 1], [1, 1], transform=bot.transAxes, **kw)
    lo = min([ENERGY_TARGET_KWH] + [q[1] for q in fl]
             + [r["round_trip_kwh"] for m in modes if m not in hi for r in curves[m]])
    top_hi = [r["round_trip_kwh"] for m in hi for r in curves[m]]
    bot.set_ylim(lo - 0.15, max([r["round_trip_kwh"] for m in modes if m not in hi
                                 for r in curves[m]] or [lo]) + 0.25)
    if top_hi:
        top.set_ylim(min(top_hi) - 0.4, max(top_hi) + 0.4)
    bot.set_xlabel("trip time of the longer leg [s] (labels: v_max [m/s], once where curves share "
                   "a point)")
    fig.supylabel("blower shaft energy per round trip [kWh]", fontsize=10)
    top.set_title("Closed loop, 11 500 kg, actuators on: energy vs trip time", fontsize=11)
    fig.legend(handles=handles, loc="lower center", ncol=2, fontsize=7.5, frameon=False)
    fig.subplots_adjust(left=0.1, right=0.98, top=0.94, bottom=0.24)
    fig.canvas.draw()
    taken = [t.get_window_extent() for ax in (top, bot)
             for t in ax.get_xticklabels() + ax.get_yticklabels()]
    for k, mode in enumerate(modes):
        ax = top if mode in hi else bot
        seen = set()
        for other in modes[:k]:          # a point an earlier curve has: labelled there
            seen |= {(r["trip_time_s"], r["round_trip_kwh"]) for r in curves[other]}
        pts = [(r["trip_time_s"], r["round_trip_kwh"], f"{r['v_max_mps']:g}") for r in curves[mode]
               if (r["trip_time_s"], r["round_trip_kwh"]) not in seen]
        _place_labels(fig, ax, pts, taken)
    fig.savefig(path, dpi=110)
    plt.close(fig)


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


def _cli_run(record):
    """One `pneumatic-twins run aeromovel_closed_loop --json --quiet` in this process (with
    ``--record`` into a temporary directory when ``record``): (summary, wall s, CPU s), both of the
    whole call (build, run, recorder close)."""
    from twin_runtime import cli

    tmp = tempfile.mkdtemp(prefix="aeromovel_cl_bench_")
    argv = ["run", "aeromovel_closed_loop", "--json", "--quiet"]
    if record:
        argv += ["--record", os.path.join(tmp, "bag")]
    out = io.StringIO()
    try:
        t0, c0 = time.perf_counter(), time.process_time()
        with contextlib.redirect_stdout(out):
            status = cli.main(argv)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if status not in (0, None):
        raise SystemExit(f"error: pneumatic-twins {' '.join(argv)} exited with {status}")
    return json.loads(out.getvalue().strip().splitlines()[-1]), wall, cpu


def speed(repeats=3):
    """The closed-loop round trip's real-time factor with and without recording (best of
    ``repeats`` by CPU time; every run's figure too)."""
    _cli_run(False)                        # the plant compiled or loaded from numba's cache
    res = {}
    for record, label in ((True, "recorded"), (False, "unrecorded")):
        best = None
        rates = []
        for _ in range(repeats):
            summary, wall, cpu = _cli_run(record)
            row = {"sim_time_s": summary["sim_time_s"], "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                   "rtf_wall": round(summary["sim_time_s"] / wall, 1),
                   "rtf_cpu": round(summary["sim_time_s"] / cpu, 1),
                   "messages": sum(summary["messages"].values())}
            rates.append(row["rtf_cpu"])
            if best is None or row["cpu_s"] < best["cpu_s"]:
                best = row
        best["rtf_cpu_all_runs"] = rates
        res[label] = best
        print(f"  closed loop {'with' if record else 'without'} recording: {best['sim_time_s']} s sim "
              f"in {best['cpu_s']:.2f} CPU-s / {best['wall_s']:.2f} s wall: {best['rtf_cpu']:.0f}x by "
              f"CPU, {best['rtf_wall']:.0f}x by wall ({best['messages']} messages; best of {repeats}, "
              f"every run by CPU: {rates})")
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="the loaded/empty stops and the speed only")
    ap.add_argument("--energy-only", action="store_true",
                    help="the energy-vs-trip-time trade-off only (a v_max sweep per controller variant) and the energy floor")
    ap.add_argument("--energy-plot", metavar="PNG", default=None,
                    help="with --energy-only: write the trade-off plot there (docs/img/control_energy_tradeoff.png)")
    ap.add_argument("--matrix-only", action="store_true",
                    help="the robustness matrix only (issue 22: a markdown table, docs/control.md)")
    ap.add_argument("--speed-only", action="store_true",
                    help="the speed figures only (the round trip with and without recording)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="runs of each speed figure, the best one by CPU time counts (default 3: "
                         "this kind of shared machine varies by 1.5-2x from run to run)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats {args.repeats}: accepted >= 1")
    print(f"machine: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}, "
          f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
    res = {}
    if args.energy_only:
        res["energy_floor"] = [energy_floor(11500.0, v) for v in V_MAX_SWEEP]
        for fl in res["energy_floor"]:
            print(f"  floor, 11 500 kg, v_max {fl['v_max_mps']:4.1f} m/s (profile legs {fl['legs_s']} s): "
                  f"{fl['kwh']:.3f} kWh = {fl['parts_kwh']}")
        res["energy_tradeoff"] = energy_tradeoff()
        if args.energy_plot:
            plot_energy_tradeoff(res["energy_tradeoff"], args.energy_plot)
        print(json.dumps(res))
        return 0
    if args.matrix_only:
        print("| case | mass [kg] | Fazenda: stop error [m] | \\|a\\| | \\|jerk\\| | Gasometro: stop error [m] "
              "| \\|a\\| | \\|jerk\\| | targets met |")
        print("|---|---|---|---|---|---|---|---|---|")
        res["matrix"] = matrix()
        print(json.dumps(res))
        return 0
    if args.speed_only:
        res["speed"] = speed(repeats=args.repeats)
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
    if not args.quick:
        print("robustness matrix (issue 22):")
        res["matrix"] = matrix()
    print("speed:")
    res["speed"] = speed(repeats=args.repeats)
    errs = [abs(r["stop_error_m"]) for r in res["stops"]]
    res["max_abs_stop_error_m"] = max(errs)
    res["max_abs_acceleration_mps2"] = max(r["max_abs_acceleration_mps2"] for r in res["stops"])
    res["max_abs_jerk_mps3"] = max(r["max_abs_jerk_mps3"] for r in res["stops"])
    res["max_ppu_dip_mps"] = max(r["ppu_dip_mps"] for r in res["stops"] if r["ppu_dip_mps"] is not None)
    print(f"summary: max |stop error| {res['max_abs_stop_error_m']:.4f} m (<= 0.05), max |a| "
          f"{res['max_abs_acceleration_mps2']:.3f} (<= 1), max |jerk| {res['max_abs_jerk_mps3']:.3f} (<= 1), "
          f"max PPU dip {res['max_ppu_dip_mps']:.3f} m/s (<= 0.5), real-time factor with recording "
          f"{res['speed']['recorded']['rtf_cpu']:.0f}x by CPU (>= 300), without "
          f"{res['speed']['unrecorded']['rtf_cpu']:.0f}x")
    print(json.dumps(res))


if __name__ == "__main__":
    main()
