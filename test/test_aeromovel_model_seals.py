"""Seals along the line (model/seals.py, ``line.seal_*``): a flat table is the paper's plant; a step
in the table changes the seal friction and the leaks where it should, and only there; the stepper
takes the table's kinks in its stride; bad tables are refused with the one-line error."""
import random

import numpy as np
import pytest
from scipy.integrate import quad

from aeromovel_twin.analysis.trip import simulate_trip
from aeromovel_twin.model.leakage import orifice_constants, orifice_flow
from aeromovel_twin.model.params import AeromovelParams, ParameterError
from aeromovel_twin.model.plant import Inputs, compile_constants, outputs, rhs
from aeromovel_twin.model.seals import leak_integral, seal_factor, table_arrays
from aeromovel_twin.model.state import S, initial_state

P = AeromovelParams()
PA = P.gas.atmospheric_pressure_pa


def _table(xs, fs, ls, p=P):
    return p.replace(**{"line.seal_positions_m": xs, "line.seal_friction_factor": fs,
                        "line.seal_leak_factor": ls})


def _state(p, x, v, rng):
    s = initial_state(p, x)
    s[S.V], s[S.W1], s[S.W2] = v, v / 0.25, v / 0.25
    for i in (S.P1AL, S.P2AL, S.PMT, S.P0, S.PM1, S.P01):
        s[i] = PA + rng.uniform(-12000.0, 12000.0)
    return s


@pytest.mark.parametrize("seed", range(3))
def test_a_flat_table_is_the_papers_plant_to_round_off(seed):
    """Three knots, every factor 1: the integral path of (S4) against the paper's esp_seal * L."""
    rng = random.Random(seed)
    flat = _table([-100.0, 300.0, 800.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0])
    c, cf = compile_constants(P), compile_constants(flat)
    for _ in range(30):
        x = _state(P, rng.uniform(2.0, 900.0), rng.uniform(-15.0, 15.0), rng)
        u = Inputs(vp1=rng.random(), va1=rng.random(), va2=rng.random(),
                   ppu_mode=rng.choice(["push", "pull", "off"]), blower_speed_radps=126.0)
        a, b = rhs(0.0, x, u, c), rhs(0.0, x, u, cf)
        for name, da, db in zip(S.__members__, a, b):
            assert db == pytest.approx(da, rel=1e-11, abs=1e-9), name


def test_a_step_in_the_table_changes_friction_and_leaks_where_it_should():
    """Friction x3 and leak area x2 from 300 m on (a 1 m ramp of the table): the seal force and
    the piston leak at the vehicle follow (S2), (S3); each chamber's slot leak is esp_seal times
    the integral of the leak factor over the chamber (S4), checked against quadrature."""
    xs, fs, ls = [299.5, 300.5], [1.0, 3.0], [1.0, 2.0]
    stepped = _table(xs, fs, ls)
    c, cs = compile_constants(P), compile_constants(stepped)
    rng = random.Random(4)
    u = Inputs(va1=1.0, ppu_mode="off")
    k, R, T = P.gas.heat_capacity_ratio, P.gas.gas_constant_jpkgk, P.gas.temperature_k
    csub, cch, rcrit, invk = orifice_constants(R, k, T)
    gap = P.leakage.discharge_coefficient * P.leakage.seal_gap_m
    for xv, f_exp, l_exp in ((200.0, 1.0, 1.0), (300.0, 2.0, 1.5), (450.0, 3.0, 2.0)):
        x = _state(P, xv, 8.0, rng)
        o, os_ = outputs(x, u, c), outputs(x, u, cs)
        assert os_["seal_friction_factor"] == pytest.approx(f_exp, rel=1e-12)
        assert os_["seal_force_n"] == pytest.approx(f_exp * o["seal_force_n"], rel=1e-12)
        assert os_["m_leak12_kgps"] == pytest.approx(l_exp * o["m_leak12_kgps"], rel=1e-12)
        lf = lambda s: float(np.interp(s, xs, ls))          # noqa: E731 (the table, independently)
        ln = P.line
        a1 = gap * quad(lf, ln.pipe_end_gasometro_m, xv, points=xs, limit=200)[0]
        a2 = gap * quad(lf, xv, ln.pipe_end_fazenda_m, points=xs, limit=200)[0]
        dlt = P.leakage.regularisation
        assert os_["m_atm1_kgps"] == pytest.approx(
            orifice_flow(a1, x[S.P1AL], PA, csub, cch, rcrit, invk, dlt), rel=1e-10)
        assert os_["m_atm2_kgps"] == pytest.approx(
            orifice_flow(a2, x[S.P2AL], PA, csub, cch, rcrit, invk, dlt), rel=1e-10)
        # and nothing else of the plant changed
        for key in ("pressure_force_n", "drag_force_n", "m_vp1_kgps", "m_va1_kgps"):
            assert os_[key] == o[key], key


def test_table_functions_match_numpy_interp_and_quadrature():
    line = _table([-50.0, 10.0, 400.0, 420.0], [2.0, 0.5, 1.0, 4.0], [0.1, 1.0, 3.0, 0.5]).line
    n, xs, fs, ls, cum = table_arrays(line)
    assert n == 4 and len(xs) == len(cum) == 16
    for x in np.linspace(-100.0, 600.0, 141):
        assert seal_factor(x, n, xs, fs) == pytest.approx(np.interp(x, xs[:n], fs[:n]), rel=1e-12)
        ref = quad(lambda s: float(np.interp(s, xs[:n], ls[:n])), xs[0], x, points=xs[:n], limit=200)[0]
        assert leak_integral(x, n, xs, ls, cum) == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_the_stepper_takes_the_kinks_of_a_table_in_its_stride():
    """The paper's GF leg with a table of kinks along it (friction x0.5-x3, leaks x0.2-x3): the
    vehicle slows where the seals drag more, and the stepper's work stays within 20 % of the flat
    plant's (each kink costs a rejected step or two, not a step per tick)."""
    xs = [50.0, 150.0, 250.0, 350.0, 450.0, 550.0]
    bumpy = _table(xs, [1.0, 3.0, 3.0, 0.5, 2.0, 1.0], [1.0, 3.0, 0.2, 2.0, 1.0, 1.0])
    flat = simulate_trip(P, duration_s=45.0)
    rough = simulate_trip(bumpy, duration_s=45.0)
    assert rough["stats"]["steps"] < 1.2 * flat["stats"]["steps"]
    assert rough["stats"]["rejected"] < flat["stats"]["rejected"] + 30

    x_f, x_r = flat["outputs"]["position_m"], rough["outputs"]["position_m"]
    assert x_r[-1] < x_f[-1] - 5.0            # the rough seals cost distance
    f = rough["outputs"]
    i = np.searchsorted(f["position_m"], 200.0)          # in the x3 stretch: 3 times the drag
    j = np.searchsorted(flat["outputs"]["position_m"], 200.0)
    assert rough["outputs"]["speed_mps"][i] < flat["outputs"]["speed_mps"][j]


@pytest.mark.parametrize("xs,fs,ls,key,part", [
    ([0.0, 0.0], [1.0, 1.0], [1.0, 1.0], "line.seal_positions_m", "strictly increasing"),
    ([0.0, 10.0], [1.0], [1.0, 1.0], "line.seal_friction_factor", "one factor per knot"),
    ([0.0, 10.0], [1.0, 1.0], [1.0, -1.0], "line.seal_leak_factor", ">= 0"),
    ([float(i) for i in range(17)], [1.0] * 17, [1.0] * 17, "line.seal_positions_m", "at most 16"),
    ([], [], [], "line.seal_positions_m", "non-empty list"),
    ([0.0, float("nan")], [1.0, 1.0], [1.0, 1.0], "line.seal_positions_m", "list of numbers"),
])
def test_bad_seal_tables_are_refused_with_one_line(xs, fs, ls, key, part):
    with pytest.raises(ParameterError) as ei:
        _table(xs, fs, ls)
    assert ei.value.key == key and part in ei.value.accepted and "\n" not in str(ei.value)
