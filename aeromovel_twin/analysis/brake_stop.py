"""Standalone closed-loop runs of the brake controller on the real plant model (no ROS graph).

``simulate_brake_trip(mass_kg=...)`` runs a round trip: the paper's procedure (``TripSequencer``) for
departure, pull, PPU inversion and push, with a Vp1 speed limiter at ``v_max_mps`` as the stand-in
for the trajectory controller, and the brake controller (``StationStopController``) owning Vp1,
Va1, Va2 and the brake pressure in the braking and stopped phases. Everything the controller sees is
MEASURED: the encoder speed/position/acceleration and the noisy membrane pressures of
``AeromovelSensors`` and the phonic-wheel speeds of ``PhonicWheelSensor`` (noise on). The braking
phase starts at the stand-in reference's stopping distance from ``v_max_mps`` (+ ``entry_margin_m``).

``simulate_abs_stop(...)`` brakes from a speed with the discs only at full demand (valves open, no
air brake) with or without the ABS: the ABS target of issue 7.

``leg_metrics`` / comfort figures: |a| and |jerk| from the TRUE plant acceleration, box-filtered
over ``filter_s`` (0.5 s); the jerk is the derivative of the filtered acceleration.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from aeromovel_twin.control.abs import AbsParams
from aeromovel_twin.control.brake import (BrakeControlParams, BrakeMeasurements,
                                          StationStopController, StopReference)
from aeromovel_twin.control.mass_estimator import MassEstimatorParams, NominalVehicle
from aeromovel_twin.control.trip_sequencer import TripSequencer, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.sensors import (AeromovelSensors, PhonicWheelSensor, SensorParams,
                                          WheelSensorParams)
from aeromovel_twin.model.simulator import PlantSimulator

__all__ = ["SpeedLimiter", "simulate_brake_trip", "simulate_abs_stop", "comfort", "leg_metrics"]


class SpeedLimiter:
    """Stand-in propulsion (a PropulsionController): Vp1 = clamp(gain (v_max - |v|), 0, 1)."""

    def __init__(self, v_max_mps: float = 12.0, gain_spm: float = 1.0):
        self.v_max = float(v_max_mps)
        self.gain = float(gain_spm)

    def vp1_opening(self, phase, t_s, position_m, speed_mps):
        return min(max(self.gain * (self.v_max - abs(speed_mps)), 0.0), 1.0)


def comfort(t, a, filter_s: float = 0.5):
    """(max |a_f|, max |jerk|) of the acceleration a(t) box-filtered over filter_s [m/s^2, m/s^3]."""
    t = np.asarray(t, float)
    a = np.asarray(a, float)
    if t.size < 3:
        return 0.0, 0.0
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(filter_s / dt)))
    k = np.ones(n) / n
    af = np.convolve(a, k, mode="valid")
    j = np.diff(af) / dt
    return float(np.max(np.abs(af))), float(np.max(np.abs(j))) if j.size else 0.0


def _min_rim_ratio(v, w, r) -> float:
    """The smallest rim-speed ratio w r / |v| over the trucks while |v| >= 0.3 m/s (NaN: never)."""
    moving = np.abs(v) >= 0.3
    return float(np.min(np.abs(w[moving]) * r / np.abs(v[moving])[:, None])) if moving.any() else math.nan


def _params(p, mass_kg, mu):
    p = p if p is not None else AeromovelParams()
    if mass_kg is not None:
        p = replace(p, vehicle=replace(p.vehicle, mass_kg=float(mass_kg)))
    if mu is not None:
        p = replace(p, adhesion=replace(p.adhesion, friction_coefficient=float(mu)))
    return p


def leg_metrics(res, phase_braking, station_m):
    """Stop figures of one leg of a ``simulate_brake_trip`` result."""
    t, x, a = res["t"], res["x"], res["a"]
    ph = res["phase"]
    idx = [i for i, q in enumerate(ph) if q == phase_braking]
    if not idx:
        return None
    i0, i1 = idx[0], idx[-1]
    # the stop: where the vehicle rests when the sequencer declares it stopped (+ the dwell's end)
    j_end = i1 + 1
    while j_end < len(ph) and ph[j_end] == ph[min(i1 + 1, len(ph) - 1)]:
        j_end += 1
    x_stop = float(x[min(j_end - 1, len(x) - 1)])
    a_max, j_max = comfort(t[i0:i1 + 1], a[i0:i1 + 1])
    rim_ratio = _min_rim_ratio(res["v"][i0:i1 + 1], res["w"][i0:i1 + 1], res["wheel_radius_m"])
    return {"station_m": station_m, "entry_x_m": float(x[i0]), "entry_speed_mps": float(res["v"][i0]),
            "stop_position_m": x_stop, "stop_error_m": x_stop - station_m,
            "max_abs_acceleration_mps2": a_max, "max_abs_jerk_mps3": j_max,
            "braking_time_s": float(t[i1] - t[i0]),
            "abs_active_s": float(np.sum(res["abs_active"][i0:i1 + 1]) * res["tick_s"]),
            "min_rim_speed_ratio": rim_ratio,
            "mass_estimate_kg": float(res["mass_estimate_kg"][i0])}


def simulate_brake_trip(p: AeromovelParams | None = None, mass_kg: float | None = None,
                        estimator: bool = True, abs_on: bool = True, noise: bool = True, seed: int = 0,
                        tick_s: float = 0.05, v_max_mps: float = 12.0, entry_margin_m: float = 2.0,
                        dwell_s: float = 5.0, control: BrakeControlParams | None = None,
                        max_duration_s: float = 400.0, round_trip: bool = True,
                        inversion_after_ppu_m: float = 3.0) -> dict:
    """Round trip with the brake controller on the real plant; returns arrays and per-leg figures."""
    p = _params(p, mass_kg, None)
    cp = control if control is not None else BrakeControlParams()
    dist = StopReference.stopping_distance(v_max_mps, cp.decel_mps2, cp.jerk_mps3) + entry_margin_m
    sp = TripSequencerParams.from_line(p.line, brake_distance_m=dist, brake_distance_fg_m=dist,
                                       dwell_s=dwell_s, final_dwell_s=3.0, round_trip=int(round_trip),
                                       inversion_after_ppu_m=inversion_after_ppu_m)
    seq = TripSequencer(sp, propulsion=SpeedLimiter(v_max_mps))
    ep = MassEstimatorParams(enabled=int(bool(estimator)))
    ctrl = StationStopController(cp, AbsParams(enabled=int(bool(abs_on))), ep,
                                 NominalVehicle.from_plant(AeromovelParams()), p.line, tick_s)
    sim = PlantSimulator(p)
    sens = AeromovelSensors(SensorParams(sample_period_s=tick_s, seed=seed,
                                         pressure_noise_std_pa=30.0 if noise else 0.0))
    wheel = PhonicWheelSensor(WheelSensorParams(seed=seed + 1, edge_jitter_std_s=1e-5 if noise else 0.0))
    rec = {k: [] for k in ("t", "x", "v", "a", "w", "phase", "pbr", "va1", "va2", "mass_estimate_kg",
                           "abs_active", "buffer")}
    u = Inputs()
    last_brake_cmd = 0.0
    last_vp1 = 0.0
    n = int(round(max_duration_s / tick_s))
    done_k = None
    for k in range(n + 1):
        t = k * tick_s
        o = sim.outputs(u)
        sens.observe_position(t, o["position_m"])
        sens.observe_pressures(t, o["p1al_pa"], o["p2al_pa"])
        wheel.observe(t, o["wheel_speed_radps"])
        mm = sens.sample(t)
        wm = wheel.sample(t)
        phase, cmd = seq.step(t, mm.position_m, mm.speed_mps)
        bm = BrakeMeasurements(t, phase, mm.position_m, mm.speed_mps, mm.acceleration_mps2,
                               mm.p1al_pa, mm.p2al_pa, wm, None, 0.0, last_brake_cmd, last_vp1)
        bc = ctrl.step(tick_s, bm)
        if bc.owned:
            cmd.update(bc.as_inputs())
        last_brake_cmd = cmd["brake_pressure_pa"]
        last_vp1 = cmd["vp1"]
        u = Inputs(**cmd)
        for key, val in (("t", t), ("x", o["position_m"]), ("v", o["speed_mps"]),
                         ("a", o["acceleration_mps2"]), ("w", list(o["wheel_speed_radps"])),
                         ("phase", phase), ("pbr", cmd["brake_pressure_pa"]), ("va1", cmd["va1"]),
                         ("va2", cmd["va2"]), ("mass_estimate_kg", bc.mass_estimate_kg),
                         ("abs_active", bc.abs_active), ("buffer", o["buffer_force_n"])):
            rec[key].append(val)
        if phase == "done":
            done_k = k if done_k is None else done_k
            if k > done_k:
                break
        sim.advance(t + tick_s, u)
    res = {k: np.array(v) if k != "phase" else v for k, v in rec.items()}
    res["tick_s"] = tick_s
    res["wheel_radius_m"] = p.vehicle.wheel_radius_m
    res["legs"] = [m for m in (leg_metrics(res, "gf_braking", p.line.fazenda_m),
                               leg_metrics(res, "fg_braking", p.line.gasometro_m)) if m is not None]
    res["final_mass_estimate_kg"] = float(res["mass_estimate_kg"][-1])
    return res


def simulate_abs_stop(p: AeromovelParams | None = None, mass_kg: float | None = None, abs_on: bool = True,
                      speed_mps: float = 12.0, x0_m: float = 500.0, tick_s: float = 0.05,
                      seed: int = 0, noise: bool = True, max_duration_s: float = 120.0) -> dict:
    """Discs only at full demand (p_brake,max) from speed_mps, both atmospheric valves open, Vp1
    closed (no air brake), with or without the ABS. Returns t, x, v, w (true), the command, the
    stopping distance and the smallest rim-speed ratio w r / |v| while |v| >= 0.3 m/s."""
    p = _params(p, mass_kg, None)
    r = p.vehicle.wheel_radius_m
    from aeromovel_twin.model.state import S, initial_state
    x0 = initial_state(p, x0_m)         # volumes at p_atm, actuators at rest
    x0[S.V], x0[S.W1], x0[S.W2] = speed_mps, speed_mps / r, speed_mps / r
    sim = PlantSimulator(p, x0=x0)
    sens = AeromovelSensors(SensorParams(sample_period_s=tick_s, seed=seed,
                                         pressure_noise_std_pa=30.0 if noise else 0.0), x0_m=x0_m)
    wheel = PhonicWheelSensor(WheelSensorParams(seed=seed + 1, edge_jitter_std_s=1e-5 if noise else 0.0))
    from aeromovel_twin.control.abs import AbsController
    veh = NominalVehicle.from_plant(AeromovelParams())
    ctl = AbsController(AbsParams(enabled=int(bool(abs_on))), 2, veh.max_brake_pressure_pa, r)
    demand = veh.max_brake_pressure_pa
    u = Inputs(va1=1.0, va2=1.0)
    ts, xs, vs, wsl, pc, act = [], [], [], [], [], []
    n = int(round(max_duration_s / tick_s))
    # the encoder needs one window before it reads a speed: let it count at the entry speed first
    for k in range(n + 1):
        t = k * tick_s
        o = sim.outputs(u)
        sens.observe_position(t, o["position_m"])
        wheel.observe(t, o["wheel_speed_radps"])
        mm = sens.sample(t)
        wm = wheel.sample(t)
        v_meas = mm.speed_mps if k >= sens.p.window_samples else speed_mps
        pcmd = ctl.step(tick_s, 1.0, v_meas, wm, demand) if abs_on else demand
        u = Inputs(va1=1.0, va2=1.0, brake_pressure_pa=pcmd)
        ts.append(t)
        xs.append(o["position_m"])
        vs.append(o["speed_mps"])
        wsl.append(list(o["wheel_speed_radps"]))
        pc.append(pcmd)
        act.append(ctl.active if abs_on else False)
        if abs(o["speed_mps"]) < 1e-3 and k > 10:
            break
        sim.advance(t + tick_s, u)
    v = np.array(vs)
    w = np.array(wsl)
    ratio = _min_rim_ratio(v, w, r)
    return {"t": np.array(ts), "x": np.array(xs), "v": v, "w": w, "pbr": np.array(pc),
            "abs_active": np.array(act), "stopping_distance_m": float(xs[-1] - x0_m),
            "stop_time_s": float(ts[-1]), "min_rim_speed_ratio": float(ratio)}


def brake_figures(masses=(5620.0, 8000.0, 10922.0), seed: int = 0,
                  fixed_masses=(5620.0, 10922.0), abs_masses=(5620.0, 10922.0)) -> dict:
    """The issue-7 brake figures (standalone, noise on): per mass [kg] and leg the stop error and
    comfort maxima with the estimator on (``masses``); with it off (``fixed_masses``: fixed gains,
    m_hat = the loaded vehicle); the ABS stop with and without the ABS (``abs_masses``)."""
    out = {"scheduled": {}, "fixed_gains": {}, "abs": {}}
    for m in masses:
        out["scheduled"][m] = simulate_brake_trip(mass_kg=m, seed=seed)["legs"]
    for m in fixed_masses:
        out["fixed_gains"][m] = simulate_brake_trip(mass_kg=m, seed=seed, estimator=False)["legs"]
    for m in abs_masses:
        out["abs"][m] = {k: simulate_abs_stop(mass_kg=m, abs_on=on, seed=seed)
                         for k, on in (("abs", True), ("locked", False))}
    return out


def main():   # python -m aeromovel_twin.analysis.brake_stop
    f = brake_figures()
    keys = ("stop_error_m", "max_abs_acceleration_mps2", "max_abs_jerk_mps3", "mass_estimate_kg",
            "entry_speed_mps")
    for label in ("scheduled", "fixed_gains"):
        for m, legs in f[label].items():
            for L in legs:
                print(f"{label:12s} {m:8.0f} kg to {L['station_m']:5.0f} m: "
                      + "  ".join(f"{k} {L[k]:.4f}" for k in keys))
    for m, r in f["abs"].items():
        print(f"ABS {m:.0f} kg: with ABS {r['abs']['stopping_distance_m']:.2f} m (min w r/v "
              f"{r['abs']['min_rim_speed_ratio']:.3f}), held at full pressure "
              f"{r['locked']['stopping_distance_m']:.2f} m (min w r/v {r['locked']['min_rim_speed_ratio']:.3f})")


if __name__ == "__main__":
    main()
