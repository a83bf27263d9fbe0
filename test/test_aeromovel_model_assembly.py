"""The plant rhs equals a second assembly of (1)-(22) written here (the equations written out, or the
per-subsystem functions called with the parameters directly), and the restructured plant (issue 7:
state table, PlantConstants, every subsystem function called) is the plant before the restructure to
rounding (test/data/aeromovel_rhs_golden.json, made at commit 20e3d84 on another machine: equal to
the last bit there; libm's last bit may differ by CPU make and version)."""
import json
import os
import math
import random

import numpy as np
import pytest

from aeromovel_twin.model import adhesion, blower, brake, leakage, ppu, valves, vehicle
from aeromovel_twin.model.line import curvature_max, slope_sin_max, smooth_box
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import STATE_NAMES, Inputs, compile_constants, input_tuple, outputs, rhs
from aeromovel_twin.model.simulator import DEFAULT_ATOL
from aeromovel_twin.model.state import STATE, S, initial_state

GOLDEN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "aeromovel_rhs_golden.json")


def reference_rhs(x, u, p):
    v_, ad, br, ch, pu, bl, va, lk, ln, gs = (p.vehicle, p.adhesion, p.brake, p.chambers, p.ppu,
                                              p.blower, p.valves, p.leakage, p.line, p.gas)
    R, k, T, pa, g = (gs.gas_constant_jpkgk, gs.heat_capacity_ratio, gs.temperature_k,
                      gs.atmospheric_pressure_pa, gs.gravity_mps2)
    xp, v, w1, w2, p1al, p2al, pmt, p0, pin, pd = x
    A = ch.pipe_area_m2
    L1, L2 = xp - ln.pipe_end_gasometro_m, ln.pipe_end_fazenda_m - xp
    V1, V2 = A * L1, A * L2
    # (11), (13) over the moving air between each port and the piston: the PPU junction on its
    # side (the piston face on the other), Va1 in chamber 1, Va2 in chamber 2
    def ep(p_al, length, sign):         # (11), (13) written out
        return p_al + sign * ch.friction_factor * length * v * abs(v) * p_al / (
            2.0 * ch.hydraulic_diameter_m * R * T)
    p1 = ep(p1al, max(xp - ln.ppu_m, 0.0), +1)
    p2 = ep(p2al, max(ln.ppu_m - xp, 0.0), -1)
    pa1 = ep(p1al, max(xp - ln.va1_m, 0.0), +1)
    pa2 = ep(p2al, max(ln.va2_m - xp, 0.0), -1)

    def share(xj):
        s = (xp - xj) / ln.junction_band_m + 0.5
        s = min(max(s, 0.0), 1.0)
        return s * s * (3 - 2 * s)

    d = va.regularisation_pa
    s_ppu, s_mt = share(ln.ppu_m), share(ln.maintenance_m)
    vp1_1 = valves.valve_flow(va.vp_k_qm, u.vp1 * s_ppu, pd, p1, d)
    vp1_2 = valves.valve_flow(va.vp_k_qm, u.vp1 * (1 - s_ppu), pd, p2, d)
    va1 = valves.valve_flow(va.va_k_qm, u.va1, pa1, pa, d)
    va2 = valves.valve_flow(va.va_k_qm, u.va2, pa2, pa, d)
    o1, o2, o3, o4 = ppu.ppu_valve_openings(u.ppu_mode)
    m1v = valves.valve_flow(va.ppu_k_qm, o1, pa, pin, d)
    m2v = valves.valve_flow(va.ppu_k_qm, o2, pd, pin, d)
    m3v = valves.valve_flow(va.ppu_k_qm, o3, p0, pa, d)
    m4v = valves.valve_flow(va.ppu_k_qm, o4, p0, pd, d)
    rho_d = p0 / (R * T)
    mbl = blower.blower_flow(p0 - pin, rho_d, u.blower_speed_radps, bl.mass_flow_max_kgps,
                             bl.pressure_max_pa, bl.omega_max_radps, bl.reference_density_kgpm3)
    oc = leakage.orifice_constants(R, k, T)
    cd, dl = lk.discharge_coefficient, lk.regularisation
    m12 = leakage.orifice_flow(cd * lk.piston_leak_area_m2, p1al, p2al, *oc, dl)
    ma1 = leakage.orifice_flow(cd * lk.seal_gap_m * L1, p1al, pa, *oc, dl)
    ma2 = leakage.orifice_flow(cd * lk.seal_gap_m * L2, p2al, pa, *oc, dl)
    mb1 = valves.valve_flow(va.junction_k_qm, s_mt, pmt, p1al, d)
    mb2 = valves.valve_flow(va.junction_k_qm, 1 - s_mt, pmt, p2al, d)
    m1 = vp1_1 - va1 - m12 - ma1 + mb1                    # (21)
    m2 = vp1_2 - va2 + m12 - ma2 + mb2                    # (22)
    RkT = R * k * T
    dp1 = (-p1al * k * A * v + RkT * m1) / V1                   # (12) written out
    dp2 = (p2al * k * A * v + RkT * m2) / V2                    # (14)
    dpmt = -RkT * (mb1 + mb2) / ln.maintenance_volume_m3
    dp0 = RkT * (mbl - m3v - m4v) / pu.outlet_volume_m3         # (15)
    dpin = RkT * (m1v + m2v - mbl) / pu.inlet_volume_m3         # (16)
    dpd = RkT * (m4v - m2v - vp1_1 - vp1_2) / pu.distribution_volume_m3   # (17)
    W = v_.mass_kg * g / v_.n_wheels
    ke = adhesion.eps_gain(ad.shear_modulus_pa, ad.half_axis_a_m, ad.half_axis_b_m, ad.kalker_c11, W,
                           ad.friction_coefficient)
    r = v_.wheel_radius_m
    dws, Fs = [], []
    for w in (w1, w2):
        F = adhesion.adhesion_force(adhesion.creep(v, w, r, ad.slip_speed_reg_mps), W,
                                    ad.friction_coefficient, ke)
        G = ((br.disc_coulomb_coefficient + br.disc_viscous_coefficient_spr * abs(w))   # (6)
             * br.piston_area_m2 * u.brake_pressure_pa * br.calliper_radius_m
             * math.tanh(w / br.stiction_speed_radps))
        dws.append(brake.wheel_accel(w, G, v_.wheel_viscous_nmspr, 0.0, F, r, v_.wheel_inertia_kgm2))
        Fs.append(F)
    tr = ln.transition_m
    sin_phi = slope_sin_max(ln) * smooth_box(xp, ln.ramp_start_m, ln.ramp_end_m, tr)
    kappa = curvature_max(ln) * smooth_box(xp, ln.curve_start_m, ln.curve_end_m, tr)
    F_adh = v_.n_wheels // 2 * sum(Fs)
    F_seal = vehicle.seal_friction(v, v_.seal_coulomb_gf_n, v_.seal_coulomb_fg_n, v_.seal_viscous_nspm,
                                   v_.stiction_speed_mps)
    F_drag = vehicle.drag_force(v, v_.wind_speed_mps, v_.drag_coefficient, v_.frontal_area_m2,
                                gs.air_density_kgpm3)
    F_ext = vehicle.curve_force(v, v_.mass_kg, ad.friction_coefficient, kappa)
    acc = ((v_.piston_area_m2 * (p1al - p2al) - F_seal - F_drag - F_adh - F_ext) / v_.mass_kg
           - g * sin_phi)                                                              # (1)
    return [v, acc, dws[0], dws[1], dp1, dp2, dpmt, dp0, dpin, dpd]


@pytest.mark.parametrize("seed", range(6))
def test_plant_rhs_equals_the_subsystem_assembly(seed):
    rng = random.Random(seed)
    p = AeromovelParams()
    for _ in range(40):
        xp = rng.choice([rng.uniform(5.0, 900.0), 490.75 + rng.uniform(-1, 1), 30 + rng.uniform(-1, 1),
                         150.0, 300.0])
        v = rng.uniform(-15, 15)
        w = v / 0.25 * rng.choice([1.0, 0.99, 0.5, 0.0])
        x = [xp, v, w, w * rng.uniform(0.9, 1.0)] + [101325.0 + rng.uniform(-12000, 12000) for _ in range(6)]
        u = Inputs(vp1=rng.random(), va1=rng.choice([0.0, 1.0]), va2=rng.random(),
                   ppu_mode=rng.choice(["push", "pull", "off"]),
                   blower_speed_radps=rng.choice([0.0, 126.0, 186.4]),
                   brake_pressure_pa=rng.choice([0.0, 4e6, 9.4e6]))
        got, ref = rhs(0.0, x, u, p), reference_rhs(x, u, p)
        for name, a, b in zip(STATE_NAMES, got, ref):
            assert a == pytest.approx(b, rel=1e-9, abs=1e-9), (name, x, u)


def _flat(v):
    return [float(e) for e in v] if isinstance(v, (list, tuple)) else [float(v)]


def test_restructured_plant_equals_the_plant_before_the_restructure_to_rounding():
    """100 states (junction bands, buffers, ramp, curve, standstill; loaded and empty vehicle):
    every derivative and every scalar output within 1e-12 relative (a few ulps through the ~50
    operations of an equation; a changed equation or constant moves them by far more) or 1e-9 in
    its unit (where terms of ~1e5 cancel to ~0)."""
    golden = json.load(open(GOLDEN))
    p = AeromovelParams()
    empty = p.replace(**{"vehicle.mass_kg": 5620.0})
    cp, ce = compile_constants(p), compile_constants(empty)
    for case in golden["cases"]:
        c = ce if case["empty"] else cp
        u = Inputs(**case["u"])
        # the golden states predate the actuators: theirs at rest (actuators.enabled 0, the
        # paper's plant: they do not enter, and do not move)
        x = case["x"] + initial_state(p)[len(case["x"]):]
        want = case["rhs"] + [0.0] * (len(x) - len(case["x"]))
        assert rhs(0.0, x, u, c) == pytest.approx(want, rel=1e-12, abs=1e-9), case["x"]
        o = outputs(x, u, c)
        for k, want in case["outputs"].items():
            assert _flat(o[k]) == pytest.approx(_flat(want), rel=1e-12, abs=1e-9), (k, case["x"])


def test_the_state_table_is_the_one_source_of_order_names_tolerances_and_start():
    assert [int(s) for s in S] == list(range(len(STATE)))
    assert STATE_NAMES == tuple(s.name for s in STATE) and DEFAULT_ATOL == tuple(s.atol for s in STATE)
    p = AeromovelParams()
    x0 = initial_state(p, 12.5)
    assert x0[S.X] == 12.5 and x0[S.V] == x0[S.W1] == 0.0
    assert x0[S.P01] == p.gas.atmospheric_pressure_pa
    # _core reads and writes the state by S: the derivative of x is v, wherever x sits
    x = list(x0)
    x[S.V] = 3.25
    assert rhs(0.0, x, Inputs(), p)[S.X] == 3.25


def test_constants_are_named_and_not_cached_by_identity():
    p = AeromovelParams()
    c = compile_constants(p)
    assert c.m == p.vehicle.mass_kg and c.x_ppu == p.line.ppu_m and c.k_vp == p.valves.vp_k_qm
    assert c.constants._fields[0] == "A" and len(c.constants) == len(c.constants._fields)
    heavier = p.replace(**{"vehicle.mass_kg": 20000.0})
    assert compile_constants(heavier).m == 20000.0                 # a new set, a new compile
    assert compile_constants(p) == c and compile_constants(p) is not c
    x = initial_state(p, 300.0)
    x[S.V] = 5.0                                                    # the mass acts: lower accel
    assert rhs(0.0, x, Inputs(), compile_constants(heavier))[S.V] != rhs(0.0, x, Inputs(), c)[S.V]


def test_every_subsystem_function_is_called_by_the_plant(monkeypatch):
    """Editing a subsystem function changes the plant (no inlined copies left)."""
    from aeromovel_twin.model import chambers, line, plant
    wanted = {vehicle: vehicle.__all__, brake: brake.__all__, chambers: ["entrance_pressure"],
              valves: ["valve_flow", "shared_valve_flow"], adhesion: ["creep", "adhesion_force"],
              leakage: ["orifice_flow"], blower: ["blower_flow", "blower_power"],
              line: ["smooth_box", "junction_share"]}
    called = set()
    for mod, names in wanted.items():
        for n in names:
            assert getattr(plant, n) is getattr(mod, n), f"{mod.__name__}.{n} is not the plant's"
            monkeypatch.setattr(plant, n, lambda *a, _f=getattr(mod, n), _n=n: (called.add(_n), _f(*a))[1])
    # the set-up-time functions are the plant's too
    for mod, n in ((chambers, "head_loss_gain"), (adhesion, "eps_gain"), (leakage, "orifice_constants"),
                   (line, "slope_sin_max"), (line, "curvature_max"), (ppu, "ppu_valve_openings")):
        assert getattr(plant, n) is getattr(mod, n)
    p = AeromovelParams()
    # the model's Python source (numba compiles it with the functions it found at compile time;
    # its py_func looks them up at call time, so the patched ones are seen)
    model = getattr(plant.model, "py_func", plant.model)
    for xp, v in ((300.0, 5.0), (150.0, 5.0), (600.0, -5.0), (-3.0, -1.0)):   # curve, ramp, buffer
        x = initial_state(p, 300.0)
        x[S.X], x[S.V] = xp, v
        u = Inputs(vp1=1.0, va1=1.0, va2=1.0, ppu_mode="pull", blower_speed_radps=126.0,
                   brake_pressure_pa=1e6)
        model(np.array(x, float), input_tuple(u), (compile_constants(p).constants,))   # C[0]: fields
    assert called == {n for names in wanted.values() for n in names}
