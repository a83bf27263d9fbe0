"""Eqs. (11), (13) after issue 7 item 6: the entrance pressure that Vp1's flow sees carries the head
loss of the moving air between the PPU junction and the piston (|x - x_ppu|), not over the whole
chamber length to the closed pipe end; the atmospheric valves see the loss over their own distance
to the piston. docs/model-notes.md (Aeromovel §2)."""
import pytest

from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, initial_state, outputs
from twin_numerics.regroot import reg_root

U = Inputs(vp1=1.0, va1=1.0, va2=1.0, ppu_mode="pull", blower_speed_radps=126.0)


def _state(p, x, v, p1al=101325.0 + 3000.0, p2al=101325.0 - 6000.0):
    s = initial_state(p)
    s[0], s[1], s[4], s[5] = x, v, p1al, p2al
    s[9] = 101325.0 - 9000.0                       # distribution volume below the chamber
    return s


def _loss(p, length, v, p_al):
    """(11)/(13) written out: f L v|v| p_al / (2 D R T) [Pa]."""
    g, ch = p.gas, p.chambers
    return ch.friction_factor * length * v * abs(v) * p_al / (
        2.0 * ch.hydraulic_diameter_m * g.gas_constant_jpkgk * g.temperature_k)


@pytest.mark.parametrize("x,v", [(300.0, 15.0), (100.0, 8.0), (480.0, -12.0)])
def test_vp1_entrance_pressure_ahead_depends_on_the_distance_to_the_ppu_not_the_chamber_length(x, v):
    p = AeromovelParams()
    s = _state(p, x, v)
    o = outputs(s, U, p)
    d = p.line.ppu_m - x                                       # junction ahead: chamber 2
    assert o["p2_pa"] == pytest.approx(s[5] - _loss(p, d, v, s[5]), rel=1e-12)
    assert o["p1_pa"] == s[4]            # chamber 1's point closest to the PPU is its piston face
    # a longer pipe beyond the PPU (a longer chamber 2) changes nothing Vp1 sees ...
    longer = p.replace(**{"line.pipe_end_fazenda_m": 1500.0})
    assert outputs(s, U, longer)["p2_pa"] == o["p2_pa"]
    # ... the distance to the junction does, in proportion
    moved = p.replace(**{"line.ppu_m": p.line.ppu_m + 100.0})
    o2 = outputs(s, U, moved)
    assert (s[5] - o2["p2_pa"]) / (s[5] - o["p2_pa"]) == pytest.approx((d + 100.0) / d, rel=1e-9)
    # and Vp1's flow into chamber 2 is (19) on that pressure (junction fully on the ahead side)
    k = p.valves.vp_k_qm
    assert o["m_vp1_ch2_kgps"] == pytest.approx(
        k * reg_root(s[9] - o["p2_pa"], p.valves.regularisation_pa), rel=1e-12)


@pytest.mark.parametrize("x,v", [(600.0, 14.0), (640.0, -13.0)])
def test_vp1_entrance_pressure_behind_uses_the_junction_to_piston_distance(x, v):
    p = AeromovelParams()
    s = _state(p, x, v)
    o = outputs(s, U, p)
    d = x - p.line.ppu_m                                       # junction behind: chamber 1
    assert o["p1_pa"] == pytest.approx(s[4] + _loss(p, d, v, s[4]), rel=1e-12)
    assert o["p2_pa"] == s[5]
    shorter = p.replace(**{"line.pipe_end_gasometro_m": -50.0, "line.va1_m": -50.0})
    assert outputs(s, U, shorter)["p1_pa"] == o["p1_pa"]      # chamber 1's length is irrelevant


def test_atmospheric_valves_see_the_loss_over_their_own_distance_to_the_piston():
    p = AeromovelParams()
    x, v = 600.0, 14.0
    s = _state(p, x, v)
    o = outputs(s, U, p)
    assert o["p_va1_pa"] == pytest.approx(s[4] + _loss(p, x - p.line.va1_m, v, s[4]), rel=1e-12)
    assert o["p_va2_pa"] == pytest.approx(s[5] - _loss(p, p.line.va2_m - x, v, s[5]), rel=1e-12)
    # Va2 sits 118 m before the Fazenda pipe end: the old whole-chamber loss was larger
    assert s[5] - o["p_va2_pa"] < _loss(p, p.line.pipe_end_fazenda_m - x, v, s[5])


def test_entrance_pressures_are_continuous_across_the_junction_band():
    p = AeromovelParams()
    for v in (13.0, -13.0):
        for eps in (1e-6, 1e-3):
            lo = outputs(_state(p, p.line.ppu_m - eps, v), U, p)
            hi = outputs(_state(p, p.line.ppu_m + eps, v), U, p)
            for k in ("p1_pa", "p2_pa", "m_vp1_kgps"):
                assert lo[k] == pytest.approx(hi[k], abs=1e3 * eps + 1e-9), (k, v, eps)


def test_no_head_loss_at_rest():
    p = AeromovelParams()
    s = _state(p, 300.0, 0.0)
    o = outputs(s, U, p)
    assert (o["p1_pa"], o["p2_pa"], o["p_va1_pa"], o["p_va2_pa"]) == (s[4], s[5], s[4], s[5])
