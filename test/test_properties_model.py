"""Property-based tests (hypothesis, issue 11 item 3) of the physics invariants that hold at every
state and input, not only at the points the other tests chose: the Aeromovel plant's instantaneous
mass balance, the antisymmetry and sign of the valve law (19), the orifice and reg_root, the
adiabatic p V^k of closed chambers (12)/(14), and the anti-stall steady state and its analytic
Jacobian (15)-(28) at random admissible parameter sets. Budget: the ``ci`` profile of conftest.py."""
import math

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import assume, given, strategies as st  # noqa: E402

from twin_numerics.regroot import reg_root  # noqa: E402

from aeromovel_twin.model.leakage import orifice_constants, orifice_flow  # noqa: E402
from aeromovel_twin.model.line import junction_share  # noqa: E402
from aeromovel_twin.model.params import AeromovelParams  # noqa: E402
from aeromovel_twin.model.plant import (Inputs, compile_constants, input_tuple,  # noqa: E402
                                        rhs_and_outputs)
from aeromovel_twin.model.state import S  # noqa: E402
from aeromovel_twin.model.valves import shared_valve_flow, valve_flow  # noqa: E402

P = AeromovelParams()
C = compile_constants(P)
R, K, T = P.gas.gas_constant_jpkgk, P.gas.heat_capacity_ratio, P.gas.temperature_k
A_PIPE = P.chambers.pipe_area_m2
XG, XF = P.line.pipe_end_gasometro_m, P.line.pipe_end_fazenda_m

#: the graph's plant: actuators on and a seal table that varies along the line
P_ON = P.replace(**{"actuators.enabled": 1, "line.seal_positions_m": [100.0, 300.0, 700.0],
                    "line.seal_friction_factor": [1.0, 2.5, 0.5],
                    "line.seal_leak_factor": [1.0, 3.0, 0.2]})
C_ON = compile_constants(P_ON)

pressure = st.floats(0.85e5, 1.25e5)
opening = st.floats(0.0, 1.0)
modes = st.sampled_from(["push", "pull", "push_pull", "off"])


@st.composite
def plant_point(draw, params=P, x_min=None):
    """A random state well inside the pipe (no end buffer) and random admissible inputs."""
    x = [0.0] * len(S)
    lo = params.line.pipe_end_gasometro_m + 6.0 if x_min is None else x_min
    x[S.X] = draw(st.floats(lo,
                            params.line.pipe_end_fazenda_m - 6.0))
    v = draw(st.floats(-16.0, 16.0))
    x[S.V] = v
    r = params.vehicle.wheel_radius_m
    x[S.W1] = v / r * draw(st.floats(0.9, 1.1))
    x[S.W2] = v / r * draw(st.floats(0.9, 1.1))
    for i in (S.P1AL, S.P2AL, S.PMT, S.P0, S.PM1, S.P01):
        x[i] = draw(pressure)
    for i in (S.ZVP1, S.ZVP2, S.ZVA1, S.ZVA2, S.ZU1, S.ZU2, S.ZU3, S.ZU4):   # valve travels
        x[i] = draw(st.floats(-0.02, 1.02))
    x[S.WBL] = draw(st.floats(0.0, params.blower.omega_max_radps))
    x[S.PBR] = draw(st.floats(0.0, params.brake.max_pressure_pa))
    u = Inputs(vp1=draw(opening), vp2=draw(opening), va1=draw(opening), va2=draw(opening),
               ppu_mode=draw(modes),
               blower_speed_radps=draw(st.floats(0.0, params.blower.omega_max_radps)),
               brake_pressure_pa=draw(st.floats(0.0, params.brake.max_pressure_pa)))
    return x, u


@given(plant_point())
def test_plant_mass_balance_holds_at_every_state_and_input(point):
    """sum over the six volumes of (V dp/dt + k p dV/dt) / (k R T) (the mass rate of an adiabatic
    volume) equals the net inflow through the boundary (Va1, Va2, PPU valves 1 and 3 to the
    atmosphere, the leaks to the atmosphere): the internal flows cancel, whatever the state."""
    _mass_balance(point, C)


@given(plant_point(P_ON))
def test_plant_mass_balance_holds_with_the_actuators_and_a_seal_table(point):
    """The same balance on the graph's plant: the valves' openings are actuator states (A7) and
    the leak areas follow the seal table (S3), (S4); the actuator derivatives are finite and the
    valves move towards their set-points."""
    x, u = point
    d = _mass_balance(point, C_ON)
    target = {S.ZVP1: u.vp1, S.ZVA1: u.va1, S.ZVA2: u.va2}
    for i, sp in target.items():       # a valve far from its set-point moves towards it
        if abs(sp - x[i]) > 0.05:
            assert d[i] * (sp - x[i]) > 0.0


def _mass_balance(point, C):
    x, u = point
    d, o = rhs_and_outputs(list(x), input_tuple(u), C)
    V1, V2 = o["chamber1_volume_m3"], o["chamber2_volume_m3"]
    assert V1 == pytest.approx(A_PIPE * (x[S.X] - XG)) and V2 == pytest.approx(A_PIPE * (XF - x[S.X]))
    v = x[S.V]
    volumes = ((S.P1AL, V1, A_PIPE * v), (S.P2AL, V2, -A_PIPE * v),
               (S.PMT, P.line.maintenance_volume_m3, 0.0), (S.P0, P.ppu.outlet_volume_m3, 0.0),
               (S.PM1, P.ppu.inlet_volume_m3, 0.0), (S.P01, P.ppu.distribution_volume_m3, 0.0))
    stored = sum((Vi * d[i] + K * x[i] * dVi) / (K * R * T) for i, Vi, dVi in volumes)
    boundary = (-o["m_va1_kgps"] - o["m_va2_kgps"] + o["m_v1_kgps"] - o["m_v3_kgps"]
                - o["m_atm1_kgps"] - o["m_atm2_kgps"])
    scale = 1.0 + sum(abs(o[k]) for k in o if k.startswith("m_") and isinstance(o[k], float))
    assert stored == pytest.approx(boundary, abs=1e-9 * scale)
    # each chamber's own balance: (21), (22) net flows
    assert (V1 * d[S.P1AL] + K * x[S.P1AL] * A_PIPE * v) / (K * R * T) == pytest.approx(
        o["m1_kgps"], abs=1e-9 * scale)
    assert (V2 * d[S.P2AL] - K * x[S.P2AL] * A_PIPE * v) / (K * R * T) == pytest.approx(
        o["m2_kgps"], abs=1e-9 * scale)
    assert all(math.isfinite(di) for di in d)
    return d


_CLOSED = P.replace(**{"leakage.piston_leak_area_m2": 0.0, "leakage.seal_gap_m": 0.0})


@given(plant_point(_CLOSED, x_min=P.line.maintenance_m + P.line.junction_band_m + 1.0))
def test_closed_chambers_keep_p_v_to_the_k_at_every_state(point):
    """Every valve closed, no leak, the maintenance branch (behind the vehicle) at chamber 1's
    pressure: each chamber is
    a closed adiabatic volume, d(p V^k)/dt = V^(k-1) (V dp/dt + k p dV/dt) = 0 (12), (14)."""
    x, u = point
    u = Inputs(ppu_mode="off", blower_speed_radps=u.blower_speed_radps,
               brake_pressure_pa=u.brake_pressure_pa)
    c = compile_constants(_CLOSED)
    x[S.PMT] = x[S.P1AL]      # the branch at its chamber's pressure: no flow through the junction
    d, _ = rhs_and_outputs(list(x), input_tuple(u), c)
    v = x[S.V]
    L1, L2 = x[S.X] - XG, XF - x[S.X]
    for i, L, dV in ((S.P1AL, L1, A_PIPE * v), (S.P2AL, L2, -A_PIPE * v)):
        V = A_PIPE * L
        rate = V * d[i] + K * x[i] * dV
        assert rate == pytest.approx(0.0, abs=1e-9 * K * x[i] * A_PIPE * (abs(v) + 1.0))


dp_values = st.floats(-3e4, 3e4)
k_qm = st.floats(1e-3, 5.0)
band = st.floats(1e-3, 1e3)


@given(k_qm, opening, pressure, dp_values, band)
def test_valve_law_is_antisymmetric_and_flows_down_the_pressure(k, u, p, dp, d):
    dp = (p + dp) - p               # the difference the law sees, in floating point
    a = valve_flow(k, u, p + dp, p, d)
    b = valve_flow(k, u, p, p + dp, d)
    assert a == -b
    assert a == 0.0 or math.copysign(1.0, a) == math.copysign(1.0, dp)
    assert abs(a) <= k * u * math.sqrt(abs(dp)) * 1.5 + 1e-12     # within the band: below sqrt
    if abs(dp) >= d:                                               # eq. (19) exactly
        assert a == pytest.approx(k * u * math.copysign(math.sqrt(abs(dp)), dp), rel=1e-12)


@given(k_qm, opening, st.floats(0.0, 1.0), pressure, dp_values, band)
def test_shared_valve_shares_add_up_to_the_whole_valve(k, u, share, p, dp, d):
    whole = valve_flow(k, u, p + dp, p, d)
    parts = shared_valve_flow(k, u, share, p + dp, p, d) + shared_valve_flow(k, u, 1.0 - share,
                                                                             p + dp, p, d)
    assert parts == pytest.approx(whole, rel=1e-12, abs=1e-15)


@given(st.floats(-5e3, 5e3), st.floats(0.0, 1.0))
def test_junction_shares_are_complementary_and_monotone(dx, frac):
    bw = 1.0 + 10.0 * frac
    s = junction_share(dx, bw)
    assert 0.0 <= s <= 1.0
    assert s + junction_share(-dx, bw) == pytest.approx(1.0, abs=1e-12)
    assert junction_share(dx + 0.1, bw) >= s


OC = orifice_constants(R, K, T)


@given(st.floats(0.0, 0.1), st.floats(2e4, 6e5), st.floats(2e4, 6e5), st.floats(1e-7, 1e-3))
def test_orifice_is_antisymmetric_signed_and_bounded_by_the_choked_flow(area, pa, pb, d):
    a = orifice_flow(area, pa, pb, *OC, d)
    assert a == -orifice_flow(area, pb, pa, *OC, d)
    assert a == 0.0 or math.copysign(1.0, a) == math.copysign(1.0, pa - pb)
    assert abs(a) <= area * max(pa, pb) * OC[1] * (1.0 + 1e-12)   # never above the choked flow
    # more upstream pressure never gives less flow
    assert orifice_flow(area, max(pa, pb) * 1.01, min(pa, pb), *OC, d) >= abs(a) - 1e-15


@given(st.floats(-1e6, 1e6), st.floats(1e-6, 1e4))
def test_reg_root_is_odd_monotone_and_exact_outside_its_band(z, d):
    r = reg_root(z, d)
    assert r == -reg_root(-z, d)
    assert reg_root(z + abs(z) * 1e-6 + 1e-9, d) >= r
    if abs(z) >= d:
        assert r == pytest.approx(math.copysign(math.sqrt(abs(z)), z), rel=1e-12)
    else:
        assert abs(r) <= math.sqrt(d) * (1.0 + 1e-12)


# --- anti-stall: steady state and Jacobian at random admissible parameter sets ------------------

from antistall_twin.analysis.sampling import _SPREAD  # noqa: E402
from antistall_twin.model import (AntistallParams, linearize, numeric_jacobian, rhs,  # noqa: E402
                                  steady_state)
from antistall_twin.model.steady import SteadyStateError  # noqa: E402

_BASE = AntistallParams()


@st.composite
def antistall_set(draw):
    kw = {k: getattr(_BASE, k) * math.exp(draw(st.floats(math.log(lo), math.log(hi))))
          for k, (lo, hi) in _SPREAD.items()}
    y_frac = draw(st.floats(0.1, 0.9))
    try:
        q = _BASE.replace(**kw)
        ss = steady_state(q)
    except (ValueError, SteadyStateError):
        assume(False)
    F0 = q.S_C * (ss.p_C - ss.u0[1]) - q.k_el * y_frac * q.y_max
    assume(F0 > 0 and 1e-7 < ss.xf < q.x_s)
    q = q.replace(F0=F0)
    return q, steady_state(q), y_frac


@given(antistall_set())
def test_antistall_steady_state_is_a_rest_point_with_ordered_pressures(case):
    q, ss, y_frac = case
    pC, pA, pB, y, v = ss.x0
    p2, pH = ss.u0
    assert pH < pB < pC < p2 and pA == pytest.approx(pC, rel=1e-12)
    assert v == 0.0 and y == pytest.approx(y_frac * q.y_max, rel=1e-6)
    f = rhs(0.0, list(ss.x0), ss.u0, q)
    # dp/dt relative to the pressure span per second, dy/dt and dv/dt absolute
    span = p2 - pH
    assert max(abs(f[0]), abs(f[1]), abs(f[2])) < 1e-6 * span
    assert abs(f[3]) == 0.0 and abs(f[4]) < 1e-6 * q.S_C * span / q.m1
    (Q1, Q2, Q3, Q4, Q5) = ss.Q
    assert Q1 == pytest.approx(Q2 + Q3, rel=1e-6) and Q5 == pytest.approx(Q2 + Q3, rel=1e-6)


def _rel_err(A, B):
    scale = np.maximum(np.abs(A).max(axis=1, keepdims=True), 1e-300)
    return float(np.max(np.abs(A - B) / scale))


@given(antistall_set())
def test_antistall_analytic_jacobian_matches_central_differences(case):
    q, ss, _ = case
    lm = linearize(q, ss=ss)
    Ax, Bu, Cx, _Du = numeric_jacobian(q, ss)
    assert _rel_err(lm.A, Ax) < 1e-4
    assert _rel_err(lm.B, Bu) < 1e-4
    assert _rel_err(lm.C, Cx) < 1e-5
    # the linear model is stable at every admissible operating point (Routh, the paper's claim)
    assert np.all(np.linalg.eigvals(lm.A).real < 0.0)
