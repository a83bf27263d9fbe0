"""Valve law (19), compressible orifice (sec. 3.4), blower (18) with the fan laws, mass balance."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aeromovel_twin.model.blower import (PSI_K, PSI_SHUTOFF, blower_flow, blower_power,
                                         blower_speed_for_flow)
from aeromovel_twin.model.leakage import orifice_constants, orifice_flow
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, compile_constants, initial_state, input_tuple, outputs, rhs
from aeromovel_twin.model.state import S
from aeromovel_twin.model.valves import valve_flow

R, K, T = 286.9, 1.4, 293.2
OC = orifice_constants(R, K, T)


def test_valve_law_antisymmetric_exact_and_regularised():
    k, d = 0.93, 10.0
    for dp in (-5000.0, -37.0, -3.0, 0.0, 0.4, 9.99, 2500.0):
        a = valve_flow(k, 0.7, 1e5 + dp, 1e5, d)
        b = valve_flow(k, 0.7, 1e5, 1e5 + dp, d)
        assert a == pytest.approx(-b, abs=1e-15)
    # exact eq. (19) beyond the band
    assert valve_flow(k, 0.5, 102500.0, 1e5, d) == pytest.approx(k * 0.5 * math.sqrt(2500.0))
    # finite, positive slope at dp = 0, and continuous at the band edge
    h = 1e-6
    slope0 = (valve_flow(k, 1.0, 1e5 + h, 1e5, d) - valve_flow(k, 1.0, 1e5 - h, 1e5, d)) / (2 * h)
    assert 0.0 < slope0 < 10 * k / math.sqrt(d)
    edge_in = valve_flow(k, 1.0, 1e5 + d * (1 - 1e-9), 1e5, d)
    assert edge_in == pytest.approx(k * math.sqrt(d), rel=1e-6)
    assert valve_flow(k, 0.0, 2e5, 1e5, d) == 0.0


def test_orifice_antisymmetric_choked_and_incompressible_limit():
    A = 0.01
    c_sub, c_ch, r_crit, inv_k = OC
    for pa, pb in ((101325.0, 95000.0), (3e5, 101325.0), (101325.0, 101326.0)):
        assert orifice_flow(A, pa, pb, *OC, 1e-5) == pytest.approx(-orifice_flow(A, pb, pa, *OC, 1e-5))
    # choked: independent of the downstream pressure, = A p_u sqrt(k/RT) (2/(k+1))^((k+1)/(2(k-1)))
    m1 = orifice_flow(A, 5e5, 1e5, *OC, 1e-5)
    m2 = orifice_flow(A, 5e5, 0.5e5, *OC, 1e-5)
    assert m1 == pytest.approx(m2)
    assert m1 == pytest.approx(A * 5e5 * math.sqrt(K / (R * T)) * (2 / (K + 1)) ** ((K + 1) / (2 * (K - 1))))
    # continuous at the critical ratio
    pu = 2e5
    below = orifice_flow(A, pu, pu * r_crit * (1 - 1e-9), *OC, 1e-5)
    above = orifice_flow(A, pu, pu * r_crit * (1 + 1e-9), *OC, 1e-5)
    assert below == pytest.approx(above, rel=1e-6)
    # small dp: Bernoulli A sqrt(2 rho dp) (independent incompressible formula), within 1 %
    dp = 500.0
    rho = 101325.0 / (R * T)
    m = orifice_flow(A, 101325.0 + dp, 101325.0, *OC, 1e-5)
    assert m == pytest.approx(A * math.sqrt(2 * rho * dp), rel=0.01)


BL = dict(m_max=30.0, p_max=24000.0, omega_max=186.4, rho_blow=1.2)


def _bl(dp, omega, rho=1.2):
    return blower_flow(dp, rho, omega, BL["m_max"], BL["p_max"], BL["omega_max"], BL["rho_blow"])


def test_blower_curve_is_eq18_and_extends_c1():
    # eq. (18) itself on the fitted range
    for psi in (-0.5, 0.0, 0.3, 0.8, 0.94):
        dp = psi * BL["p_max"]
        expect = BL["m_max"] * (0.2523 + math.sqrt(0.5618 - 0.5556 * psi))
        assert _bl(dp, BL["omega_max"]) == pytest.approx(expect, rel=1e-9)
    # free delivery ~ m_max
    assert _bl(0.0, BL["omega_max"]) == pytest.approx(1.0018 * BL["m_max"], rel=1e-3)
    # C1 at psi_k, zero flow at the shut-off, reverse flow beyond; monotone decreasing in dp
    pk = PSI_K * BL["p_max"]
    h = 1e-3
    left = (_bl(pk - h, 186.4) - _bl(pk - 2 * h, 186.4)) / h
    right = (_bl(pk + 2 * h, 186.4) - _bl(pk + h, 186.4)) / h
    assert left == pytest.approx(right, rel=1e-3)
    assert _bl(PSI_SHUTOFF * BL["p_max"], 186.4) == pytest.approx(0.0, abs=1e-9)
    assert _bl(1.5 * BL["p_max"], 186.4) < 0.0
    dps = np.linspace(-10000, 40000, 501)
    m = [_bl(d, 126.0) for d in dps]
    assert np.all(np.diff(m) < 0)
    # a stopped fan is a resistance: no flow at dp = 0, finite everywhere
    assert _bl(0.0, 0.0) == pytest.approx(0.0, abs=1e-6)
    assert _bl(1000.0, 0.0) < 0.0 < _bl(-1000.0, 0.0)


@pytest.mark.parametrize("rho", [1.0, 1.2, 1.45])
def test_blower_speed_for_flow_inverts_eq18_on_both_branches_and_saturates(rho):
    """The closed-form inverse against blower_flow itself: every (dp, omega) of a grid over the
    fitted curve and the extension (psi from 0 to the shut-off) maps back to its omega to 1e-9
    relative; out of reach it gives omega_max (or 0 when the stopped fan passes m already)."""
    inv = lambda m, dp: blower_speed_for_flow(m, dp, rho, BL["m_max"], BL["p_max"],  # noqa: E731
                                              BL["omega_max"], BL["rho_blow"])
    branches = set()
    for omega in np.linspace(5.0, BL["omega_max"], 23):
        s = omega / BL["omega_max"]
        for psi in np.linspace(0.0, 0.999 * PSI_SHUTOFF, 37):
            dp = psi * s * s * BL["p_max"] * rho / BL["rho_blow"]
            m = blower_flow(dp, rho, omega, BL["m_max"], BL["p_max"], BL["omega_max"], BL["rho_blow"])
            branches.add(psi <= PSI_K)
            assert inv(m, dp) == pytest.approx(omega, rel=1e-9, abs=1e-9)
    assert branches == {True, False}
    full = blower_flow(5000.0, rho, BL["omega_max"], BL["m_max"], BL["p_max"], BL["omega_max"],
                       BL["rho_blow"])
    assert inv(1.01 * full, 5000.0) == BL["omega_max"]
    assert inv(-1.0, 0.0) == 0.0
    # a stopped fan against a rise passes reverse flow: asking for less than that is speed 0
    back = blower_flow(5000.0, rho, 0.0, BL["m_max"], BL["p_max"], BL["omega_max"], BL["rho_blow"])
    assert inv(back - 0.1, 5000.0) == 0.0 and inv(back + 0.1, 5000.0) > 0.0


@pytest.mark.parametrize("dp1", [0.0, 3000.0, 7000.0, 12000.0, 16000.0])
def test_fan_laws(dp1):
    w1, w2 = 126.0, 160.0
    r = w2 / w1
    m1, m2 = _bl(dp1, w1), _bl(dp1 * r * r, w2)
    assert m2 == pytest.approx(r * m1, rel=1e-9)            # flow ~ w at matched pressure ~ w^2
    if m1 > 0:
        P1, P2 = blower_power(dp1, m1, 1.2, 0.75), blower_power(dp1 * r * r, m2, 1.2, 0.75)
        assert P2 == pytest.approx(r ** 3 * P1, rel=1e-9)   # power ~ w^3
    # density: flow scales with rho_d / rho_blow at the same normalised pressure
    m_rho = blower_flow(dp1 * 0.9, 1.08, w1, 30.0, 24000.0, 186.4, 1.2)
    assert m_rho == pytest.approx(0.9 * m1, rel=1e-9)


def _mass_balance_case(mode, va1, va2, actuators=0):
    """Vehicle held (huge seal friction): volumes fixed. Integrate the plant with the boundary flows
    alongside; sum of p_i V_i / (k R T) over all volumes must change by the integrated net inflow.
    With the actuators on, the valves stroke and the blower's drive changes speed meanwhile."""
    p = AeromovelParams().replace(**{"vehicle.seal_coulomb_gf_n": 1e7, "vehicle.seal_coulomb_fg_n": 1e7,
                                     "actuators.enabled": actuators,
                                     "actuators.initial_blower_speed_radps": 100.0})
    c = compile_constants(p)
    u = Inputs(vp1=1.0, va1=va1, va2=va2, ppu_mode=mode, blower_speed_radps=126.0)
    U = input_tuple(u)
    x0 = initial_state(p, 300.0)
    o0 = outputs(x0, U, c)
    vols = [o0["chamber1_volume_m3"], o0["chamber2_volume_m3"], p.line.maintenance_volume_m3,
            p.ppu.outlet_volume_m3, p.ppu.inlet_volume_m3, p.ppu.distribution_volume_m3]
    kRT = K * R * T

    def boundary(x):
        o = outputs(x, U, c)
        return (-o["m_va1_kgps"] - o["m_va2_kgps"] + o["m_v1_kgps"] - o["m_v3_kgps"]
                - o["m_atm1_kgps"] - o["m_atm2_kgps"])

    n = len(x0)

    def f(t, y):
        x = y[:n].tolist()
        return list(rhs(t, x, U, c)) + [boundary(x)]

    sol = solve_ivp(f, (0.0, 5.0), x0 + [0.0], method="Radau", rtol=1e-9, atol=1e-9)
    assert sol.success
    y = sol.y[:, -1]
    assert abs(y[0] - 300.0) < 1e-3      # held
    mass = lambda z: sum(pi * Vi for pi, Vi in zip(z[4:10], vols)) / kRT
    dm = mass(y) - mass(sol.y[:, 0])
    assert abs(dm) > 1.0                 # something happened
    assert dm == pytest.approx(y[n], rel=1e-5, abs=1e-6)
    return sol


@pytest.mark.parametrize("actuators", [0, 1])
@pytest.mark.parametrize("mode,va1,va2", [("pull", 1.0, 0.0), ("push", 0.0, 1.0), ("push", 0.0, 0.0)])
def test_mass_balance_against_integrated_flows(mode, va1, va2, actuators):
    sol = _mass_balance_case(mode, va1, va2, actuators)
    if actuators:      # the valves and the blower did move meanwhile (from their initial state)
        assert np.ptp(sol.y[S.WBL]) > 10.0 and np.ptp(sol.y[S.ZVP1]) > 0.5


def test_printed_k_qm_cannot_drive_the_trip_ours_does():
    """Decision (notes §3): with the paper's K_qm = 0.026 kg/(s Pa^0.5) at full opening the valves pass
    too little air to move the loaded vehicle at the reported speeds; the physical 1 m^2 valve
    (Cd A sqrt(2 rho) = 0.93) reaches the PPU region."""
    from aeromovel_twin.model.simulator import PlantSimulator

    u = Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    speeds = {}
    for k in (0.026, 0.93):
        p = AeromovelParams().replace(**{"valves.vp_k_qm": k, "valves.va_k_qm": k, "valves.ppu_k_qm": k})
        sim = PlantSimulator(p)
        for i in range(1, 31):
            sim.advance(float(i), u)
        speeds[k] = sim.x[1]
    assert speeds[0.026] < 2.0
    assert speeds[0.93] > 10.0
