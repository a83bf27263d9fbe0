"""Benchmark of twin_numerics.ZohStepper on a stiff n = 8 pneumatic test problem (run on demand).

    /work/venv/bin/python benchmarks/numerics.py [--quick]

The problem imitates the Aeromovel plant's stiffness: a blower feeds a 0.02 m^3 outlet volume, a
valve (opening u, the ZOH input) into a 0.1 m^3 distribution volume and on into two 600 m^3 chambers
on both sides of a 10 t piston-driven vehicle, with orifices regularised by reg_root. Isothermal
volumes: dp/dt = R T / V * sum(m_in) [Pa/s]. Eigenvalues span ~1e-2 .. ~1e4 1/s.
The controller tick is 0.05 s over 240 s simulated (4800 advance() calls), as in the twin.
Prints CPU time (process time: the machine may be shared), real-time factor, steps, rejections,
Jacobians, LUs, rhs calls, the time per accepted step with and without the rhs, and the error
against scipy Radau at rtol 1e-10. The rhs is Python, so the stepper's loop runs as Python (the
anti-stall twin's path; the Aeromovel plant runs the same loop compiled: benchmarks/aeromovel.py
--breakdown, "model loop").
"""
import math
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp

from twin_numerics import ZohStepper, reg_root

RT = 287.0 * 293.15     # J/kg (R_air * T)
P_ATM = 101325.0        # Pa
V = (0.02, 0.1, 600.0, 600.0, 0.05, 0.05)  # m^3: outlet, distribution, chamber 1, chamber 2, 2 PPU
K = (0.03, 0.8, 0.8, 0.05, 0.02)           # kg/(s Pa^0.5)
A_PISTON = 2.0          # m^2
MASS = 10922.0          # kg
C_VISC = 400.0          # N s/m
F_COUL = 1500.0         # N
DELTA = 50.0            # Pa, reg_root transition


def rhs(t, x, u, p):
    """State: p_out, p_dist, p1, p2, p_a, p_b [Pa], position s [m], speed v [m/s]; u = valve opening."""
    p_out, p_dist, p1, p2, pa, pb, s, v = x
    m_blow = 40.0 * (1.0 - (p_out - P_ATM) / 8000.0)                   # kg/s, linear fan curve
    m_valve = K[0] * u * reg_root(p_out - p_dist, DELTA)
    m_in1 = K[1] * reg_root(p_dist - p1, DELTA)
    m_leak = K[3] * reg_root(p1 - p2, DELTA)
    m_out2 = K[2] * reg_root(p2 - P_ATM, DELTA)
    m_a = K[4] * reg_root(p_out - pa, DELTA)
    m_b = K[4] * reg_root(pa - pb, DELTA) - K[4] * reg_root(pb - P_ATM, DELTA)
    m_relief = 0.01 * reg_root(p_out - P_ATM, DELTA)
    V1 = 600.0 + A_PISTON * s
    V2 = 600.0 - A_PISTON * s
    force = A_PISTON * (p1 - p2) - C_VISC * v - F_COUL * math.tanh(v / 0.01)
    return [RT / V[0] * (m_blow - m_valve - m_a - m_relief),
            RT / V[1] * (m_valve - m_in1),
            (RT * (m_in1 - m_leak) - p1 * A_PISTON * v) / V1,
            (RT * (m_leak - m_out2) + p2 * A_PISTON * v) / V2,
            RT / V[4] * (m_a - K[4] * reg_root(pa - pb, DELTA)),
            RT / V[5] * m_b,
            v,
            force / MASS]


X0 = [P_ATM + 5000.0, P_ATM, P_ATM, P_ATM, P_ATM, P_ATM, 0.0, 0.0]
ATOL = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1e-4, 1e-4]


def u_of_tick(k, tick, mode):
    t = k * tick
    if mode == "piecewise":          # valve moves every 10 s (sequencer-like)
        return [1.0, 0.6, 0.0, 0.3][int(t // 10.0) % 4]
    return 0.5 + 0.4 * math.sin(0.05 * t)   # "every-tick": controller output changes every tick


def run(mode, duration=240.0, tick=0.05, **kw):
    s = ZohStepper(rhs, 0.0, X0, None, rtol=kw.pop("rtol", 1e-6), atol=ATOL, state_as="list",
                   autonomous=True, **kw)
    nt = int(round(duration / tick))
    t0 = time.process_time()
    for k in range(nt):
        s.advance((k + 1) * tick, u_of_tick(k, tick, mode))
    return s, time.process_time() - t0


def reference(mode, duration, tick):
    x = np.array(X0)
    for k in range(int(round(duration / tick))):
        u = u_of_tick(k, tick, mode)
        sol = solve_ivp(lambda t, y: rhs(t, y, u, None), (k * tick, (k + 1) * tick), x,
                        method="Radau", rtol=1e-10, atol=np.array(ATOL) * 1e-4)
        x = sol.y[:, -1]
    return x


def main(argv):
    quick = "--quick" in argv
    duration = 24.0 if quick else 240.0
    tick = 0.05
    xs = [float(v) for v in X0]
    t0 = time.process_time()
    for _ in range(2000):
        rhs(0.0, xs, 0.5, None)
    t_rhs = (time.process_time() - t0) / 2000
    print(f"rhs alone: {t_rhs * 1e6:.1f} us/call (n = 8, pure Python math)")
    print(f"duration {duration} s simulated, tick {tick} s ({int(duration / tick)} advance calls)")
    hdr = ("mode", "options", "CPU s", "x real", "steps", "rej", "jac", "LU", "rhs",
           "us/step", "us/step-rhs")
    print("%-10s %-22s %7s %7s %6s %4s %5s %5s %6s %8s %11s" % hdr)
    cases = [
        ("piecewise", {}),
        ("every-tick", {}),
        ("every-tick", {"jac_on_input_change": False}),
        ("piecewise", {"rtol": 1e-4}),
        ("every-tick", {"rtol": 1e-4, "jac_on_input_change": False}),
    ]
    results = {}
    for mode, opts in cases:
        s, wall = run(mode, duration, tick, **dict(opts))
        st = s.stats
        per = wall / max(st["steps"], 1)
        per_ex = (wall - st["rhs_calls"] * t_rhs) / max(st["steps"], 1)
        label = ",".join(f"{k}={v}" for k, v in opts.items()).replace("jac_on_input_change", "jac_on_u")
        print("%-10s %-22s %7.3f %7.0f %6d %4d %5d %5d %6d %8.1f %11.1f" % (
            mode, label or "-", wall, duration / wall, st["steps"], st["rejected"],
            st["jac_evals"], st["lu_decompositions"], st["rhs_calls"], per * 1e6, per_ex * 1e6))
        results[(mode, tuple(sorted(opts.items())))] = s.x
    if quick:
        return
    for mode in ("piecewise", "every-tick"):
        t0 = time.process_time()
        ref = reference(mode, duration, tick)
        wall = time.process_time() - t0
        print(f"[{mode}] Radau rtol 1e-10 restarted per tick: {wall:.1f} CPU s; final state "
              f"p1 = {ref[2]:.2f} Pa, s = {ref[6]:.4f} m, v = {ref[7]:.5f} m/s")
        for (m, opts), x in results.items():
            if m != mode:
                continue
            err = np.abs(x - ref)
            print(f"   {dict(opts)!s:45s} max |dp| = {err[:6].max():.3g} Pa, "
                  f"|ds| = {err[6]:.3g} m, |dv| = {err[7]:.3g} m/s")


if __name__ == "__main__":
    main(sys.argv[1:])
