"""Chambers (12)/(14) adiabatic invariant, vehicle (1) standstill under Coulomb friction, wheels (2)-(6)."""
import math

import pytest

from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.state import S
from aeromovel_twin.model.plant import Inputs, initial_state, outputs
from aeromovel_twin.model.simulator import PlantSimulator

PATM = 101325.0


def _closed(**extra):
    """No leakage, valves closed, branch tiny, no friction, level straight track."""
    d = {"leakage.piston_leak_area_m2": 0.0, "leakage.seal_gap_m": 0.0,
         "line.maintenance_volume_m3": 1e-6, "vehicle.seal_coulomb_gf_n": 0.0,
         "vehicle.seal_coulomb_fg_n": 0.0, "vehicle.seal_viscous_nspm": 0.0,
         "vehicle.drag_coefficient": 0.0, "line.ramp_slope_deg": 0.0, "line.curve_radius_m": 1e12}
    d.update(extra)
    return AeromovelParams().replace(**d)


def _run(sim, u, t_end, dt=0.05):
    n = int(round((t_end - sim.t) / dt))
    t0 = sim.t
    for i in range(1, n + 1):
        sim.advance(t0 + i * dt, u)
    return sim.x


def test_closed_chambers_compress_adiabatically():
    p = _closed()
    x0 = initial_state(p, 200.0)
    x0[1] = 8.0
    x0[2] = x0[3] = 8.0 / p.vehicle.wheel_radius_m
    sim = PlantSimulator(p, x0=x0, rtol=1e-8, atol=1e-6)
    u = Inputs()  # everything closed, PPU off
    A, xeG, xeF, k = 1.0, p.line.pipe_end_gasometro_m, p.line.pipe_end_fazenda_m, 1.4
    inv0 = (PATM * (200.0 - xeG) ** k, PATM * (xeF - 200.0) ** k)
    xs = []
    for t in (5.0, 10.0, 20.0, 40.0):
        x = _run(sim, u, t)
        xs.append(x[0])
        assert x[4] * (A * (x[0] - xeG)) ** k == pytest.approx(inv0[0], rel=1e-5)
        assert x[5] * (A * (xeF - x[0])) ** k == pytest.approx(inv0[1], rel=1e-5)
    assert max(xs) - min(xs) > 20.0           # the vehicle really moved (an air-spring oscillation)


def test_rest_with_equal_pressures_stays_at_rest():
    p = AeromovelParams()
    for x0 in (0.0, 300.0, 655.0):
        sim = PlantSimulator(p, x0=initial_state(p, x0))
        x = _run(sim, Inputs(va1=1.0, va2=1.0), 20.0)
        assert x[0] == pytest.approx(x0, abs=1e-9) and abs(x[1]) < 1e-9
        assert all(abs(pi - PATM) < 1e-6 for pi in x[S.P1AL:S.P01 + 1])


def _held_pressure_case(dp):
    """Closed chambers, no leaks, level pipe, chamber 1 (and the branch on its side) at p_atm + dp."""
    p = AeromovelParams().replace(**{"leakage.piston_leak_area_m2": 0.0, "leakage.seal_gap_m": 0.0})
    x0 = initial_state(p, 300.0)
    x0[4] = PATM + dp
    x0[6] = PATM + dp        # the maintenance branch (x = 30 m) belongs to chamber 1 here
    return p, x0


def test_standstill_under_coulomb_friction_holds_and_releases():
    p, x0 = _held_pressure_case(0.5 * 476.0 / 0.98)     # half of F_seal11
    sim = PlantSimulator(p, x0=x0)
    x = _run(sim, Inputs(), 20.0)
    assert abs(x[0] - 300.0) < 5e-3 and abs(x[1]) < 1e-3   # stays (creep within the tanh band)
    # above F_seal: it moves off with a = (F - F_seal) / m_eff
    F = 3.0 * 476.0
    p, x0 = _held_pressure_case(F / 0.98)
    sim = PlantSimulator(p, x0=x0)
    x = _run(sim, Inputs(), 1.0)
    m_eff = p.vehicle.mass_kg + p.vehicle.n_wheels * p.vehicle.wheel_inertia_kgm2 / p.vehicle.wheel_radius_m ** 2
    a_expect = (F - 476.0) / m_eff
    assert x[1] == pytest.approx(a_expect * 1.0, rel=0.06)   # the closed chambers soften F a little
    assert x[0] - 300.0 == pytest.approx(0.5 * a_expect, rel=0.08)


def test_free_rolling_keeps_slip_near_zero():
    p = _closed(**{"line.maintenance_volume_m3": 88.0})
    x0 = initial_state(p, 200.0)
    x0[1] = 10.0
    x0[2] = x0[3] = 10.0 / p.vehicle.wheel_radius_m * 0.98     # start with 2 % creep
    sim = PlantSimulator(p, x0=x0)
    u = Inputs(va1=1.0, va2=1.0)
    _run(sim, u, 5.0)
    o = sim.outputs(u)
    assert all(abs(s) < 1e-4 for s in o["slip"])
    assert o["speed_mps"] > 9.0


def _brake_case(p_br, v0=8.0, t=2.0):
    # no pneumatic force (tiny piston area): the wheels alone decelerate the vehicle
    p = _closed(**{"line.maintenance_volume_m3": 88.0, "vehicle.piston_area_m2": 1e-9})
    x0 = initial_state(p, 200.0)
    x0[1] = v0
    x0[2] = x0[3] = v0 / p.vehicle.wheel_radius_m
    sim = PlantSimulator(p, x0=x0)
    u = Inputs(va1=1.0, va2=1.0, brake_pressure_pa=p_br)
    _run(sim, u, t)
    return p, sim, u


def test_high_brake_pressure_slides_at_the_adhesion_limit_and_locks():
    # 9.4 MPa: brake torque ~ 87-100 N m > adhesion limit mu W r = 83.7 N m per wheel: macroscopic
    # slip, the contact force saturates at mu W per wheel and the vehicle decelerates at mu g
    p, sim, u = _brake_case(9.4e6, t=5.0)
    o = sim.outputs(u)
    mu, g = p.adhesion.friction_coefficient, p.gas.gravity_mps2
    assert all(s > 0.1 for s in o["slip"])
    assert o["adhesion_force_n"] == pytest.approx(mu * p.vehicle.mass_kg * g, rel=0.01)
    assert o["acceleration_mps2"] == pytest.approx(-mu * g, rel=0.02)
    # a higher pressure (out of the sanitised range, fed to the model directly) locks the wheels
    p, sim, u = _brake_case(15e6, t=5.0)
    o = sim.outputs(u)
    assert all(abs(w) < 0.05 for w in o["wheel_speed_radps"])  # locked (within the stiction band)
    assert o["speed_mps"] > 5.0                                # the vehicle still slides
    assert o["acceleration_mps2"] == pytest.approx(-mu * g, rel=0.02)


def test_moderate_brake_pressure_rolls_with_small_creep():
    p_br = 4e6
    p, sim, u = _brake_case(p_br)
    o = sim.outputs(u)
    assert all(0.0 < s < 1e-3 for s in o["slip"])             # rolling, slightly slower than the rail
    # deceleration from the brake torque (6) through the wheels, including their inertia
    b = p.brake
    gam = (b.disc_coulomb_coefficient + b.disc_viscous_coefficient_spr * o["wheel_speed_radps"][0]) \
        * b.piston_area_m2 * p_br * b.calliper_radius_m
    v = p.vehicle
    m_eff = v.mass_kg + v.n_wheels * v.wheel_inertia_kgm2 / v.wheel_radius_m ** 2
    assert o["acceleration_mps2"] == pytest.approx(-v.n_wheels * gam / v.wheel_radius_m / m_eff, rel=0.02)


def test_outputs_have_the_contract_keys_and_are_finite():
    p = AeromovelParams()
    o = outputs(initial_state(p), Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0), p)
    for k in ("position_m", "speed_mps", "acceleration_mps2", "p1al_pa", "p2al_pa", "p1_pa", "p2_pa",
              "ppu_outlet_pa", "ppu_inlet_pa", "ppu_distribution_pa", "blower_mass_flow_kgps",
              "blower_power_w", "wheel_speed_radps", "brake_pressure_pa"):
        assert k in o
    assert all(math.isfinite(v) for v in o.values() if isinstance(v, float))


@pytest.mark.parametrize("v", [0.5, -0.5, 3.0, -3.0])
def test_the_seal_friction_of_each_direction_is_its_own_coulomb_force(v):
    """F_seal11 (GF, x' > 0) and F_seal12 (FG, x' < 0) set apart (600 N, 300 N): the plant's
    seal force is F_c tanh(x' / v_s) + B_seal x' with the F_c of the direction of travel
    (eq. (1), vehicle.py), times the seal table's friction factor (1 on a flat table)."""
    p = AeromovelParams().replace(**{"vehicle.seal_coulomb_gf_n": 600.0,
                                     "vehicle.seal_coulomb_fg_n": 300.0})
    x = initial_state(p, 300.0)
    x[S.V] = v
    x[S.W1] = x[S.W2] = v / p.vehicle.wheel_radius_m
    o = outputs(x, Inputs(), p)
    f_c = 600.0 if v > 0 else 300.0
    expect = f_c * math.tanh(v / p.vehicle.stiction_speed_mps) + p.vehicle.seal_viscous_nspm * v
    assert o["seal_friction_factor"] == 1.0
    assert o["seal_force_n"] == pytest.approx(expect, rel=1e-12)
