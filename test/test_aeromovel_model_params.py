"""Parameters: the shipped YAML equals the dataclass defaults; bad values are rejected with key/accepted."""
import math
import os

import pytest
import yaml

from aeromovel_twin.control.trip_sequencer import LINE_KEYS, TripSequencerParams
from aeromovel_twin.model.params import AeromovelParams, LineParams, ParameterError
from aeromovel_twin.model.plant import Inputs, sanitize_inputs

YAML = os.path.join(os.path.dirname(__file__), "..", "config", "porto_alegre.yaml")
#: where the graph's params differ from the dataclass defaults, and why: the defaults are the
#: paper's plant (ideal actuators) and the procedure calibrated on it; the graph runs the plant
#: with its actuators (docs/model-notes.md Aeromovel §13), whose open-loop procedure has
#: its brake points, vent speed and dwell re-calibrated to the paper's timeline
GRAPH_PLANT = {"actuators.enabled": 1}
GRAPH_SEQUENCER = {"brake_distance_m": 104.0, "brake_distance_fg_m": 156.0, "vent_speed_mps": 2.0,
                   "dwell_s": 73.0}


def _yaml():
    with open(YAML) as fh:
        return yaml.safe_load(fh)


def test_yaml_equals_dataclass_defaults():
    y = _yaml()
    d = dict(y["aeromovel_plant"]["ros__parameters"])
    shared = y["/**"]["ros__parameters"]
    # the line geometry has one source, the /** section every node reads (not the plant's own)
    assert "line" not in d and set(shared) == {"line"}
    d["line"] = shared["line"]
    defaults = AeromovelParams().to_dict()
    for sect, vals in defaults.items():
        assert sect in d, sect
        for k, v in vals.items():
            y = d[sect][k]
            v = GRAPH_PLANT.get(f"{sect}.{k}", v)
            if isinstance(v, tuple):           # a table: a list in YAML
                assert isinstance(y, list) and all(type(e) is float for e in y), f"{sect}.{k}"
                y = tuple(y)
            assert type(y) is type(v), f"{sect}.{k}: YAML {y!r} ({type(y).__name__}) vs {v!r}"
            assert y == pytest.approx(v, rel=1e-12), f"{sect}.{k}"
    plant_keys = {k for k in d if k not in defaults}
    assert plant_keys <= {"tick_s", "aux_publish_period_s", "real_time_factor", "use_sim_time",
                          "command_timeout_s", "safe_brake_pressure_pa", "safe_vent_speed_mps"}
    # every plant value builds the dataclass
    AeromovelParams.from_dict({k: v for k, v in d.items() if k in defaults})


def test_yaml_sequencer_section_equals_defaults_without_line_positions():
    s = _yaml()["aeromovel_trip_sequencer"]["ros__parameters"]
    defaults = TripSequencerParams().procedure_dict()
    assert set(GRAPH_SEQUENCER) <= set(defaults)
    for k, v in defaults.items():
        v = GRAPH_SEQUENCER.get(k, v)
        assert s[k] == pytest.approx(v) and type(s[k]) is type(v), k
    # no duplicate of the line: the positions are line.* of the /** section
    assert not set(s) & set(LINE_KEYS) and "line" not in s
    # republish_period_s: below the plant's command timeout, so the watchdog stays fed
    assert set(s) == set(defaults) | {"tick_s", "republish_period_s"}


def test_sequencer_positions_come_from_the_line():
    line = AeromovelParams().line
    assert {k: getattr(TripSequencerParams(), k) for k in LINE_KEYS} == \
        {k: getattr(line, k) for k in LINE_KEYS}
    moved = LineParams(ppu_m=400.0, fazenda_m=700.0, va2_m=800.0)
    sp = TripSequencerParams.from_line(moved, {"dwell_s": 5.0})
    assert (sp.ppu_m, sp.fazenda_m, sp.gasometro_m, sp.dwell_s) == (400.0, 700.0, 0.0, 5.0)
    assert TripSequencerParams.for_line(AeromovelParams(line=moved)) == TripSequencerParams.from_line(moved)
    with pytest.raises(ParameterError) as ei:        # a position is not the procedure's to set
        TripSequencerParams.from_line(moved, ppu_m=490.75)
    assert ei.value.key == "ppu_m" and "line.ppu_m" in ei.value.accepted
    with pytest.raises(ParameterError) as ei:
        TripSequencerParams.from_line(moved, {"dwel_s": 3.0})
    assert ei.value.key == "dwel_s"
    # the pure closed loop refuses a sequencer on another line than the plant's
    from aeromovel_twin.analysis.trip import simulate_trip
    with pytest.raises(ParameterError) as ei:
        simulate_trip(AeromovelParams(line=moved), TripSequencerParams(), duration_s=0.1)
    assert ei.value.key in LINE_KEYS and "from_line" in ei.value.accepted


def test_paper_values_with_unit_slips_corrected():
    p = AeromovelParams()
    assert p.vehicle.mass_kg == 10922.0                    # "10.922 kg"
    W = p.vehicle.mass_kg * p.gas.gravity_mps2 / p.vehicle.n_wheels
    assert W / p.gas.gravity_mps2 == pytest.approx(1365.25)  # "1.365 kg" per wheel
    assert p.adhesion.shear_modulus_pa == 8.27e10
    assert p.leakage.seal_gap_m == 3e-5 and p.leakage.piston_leak_area_m2 == 0.005
    assert p.vehicle.drag_coefficient == 0.2
    ln = p.line
    assert ln.ppu_m - ln.va1_m == pytest.approx(495.0)       # PPU-Va1
    assert ln.va2_m - ln.ppu_m == pytest.approx(345.0)       # PPU-Va2 (L1)
    assert ln.fazenda_m - ln.gasometro_m == pytest.approx(655.0)
    assert ln.pipe_end_fazenda_m - ln.pipe_end_gasometro_m == pytest.approx(958.0)
    assert (ln.gasometro_m - ln.pipe_end_gasometro_m) * p.chambers.pipe_area_m2 == pytest.approx(4.25)
    # GF: the whole pipe ahead of the vehicle at Gasometro = V_o2 + A L1 of the paper (609 + 345)
    assert (ln.pipe_end_fazenda_m - ln.gasometro_m) == pytest.approx(609.0 + 345.0, abs=0.5)


@pytest.mark.parametrize("key,value,accepted_part", [
    ("vehicle.mass_kg", -5.0, "> 0 kg"),
    ("ppu.outlet_volume_m3", 0.0, "> 0 m^3"),
    ("line.maintenance_volume_m3", 0.0, "> 0 m^3"),
    ("blower.efficiency", 1.5, "<= 1"),
    ("vehicle.mass_kg", float("nan"), "> 0 kg"),
    ("vehicle.mass_kg", "heavy", "> 0 kg"),
    ("vehicle.n_wheels", 7, "even"),
    ("line.ppu_m", 700.0, "between the stations"),
])
def test_bad_values_raise_parameter_error(key, value, accepted_part):
    sect, _, k = key.partition(".")
    with pytest.raises(ParameterError) as ei:
        AeromovelParams.from_dict({sect: {k: value}})
    e = ei.value
    assert isinstance(e, ValueError)
    assert e.key == key
    assert accepted_part in e.accepted
    assert "\n" not in str(e)


def test_unknown_keys_raise():
    with pytest.raises(ParameterError) as ei:
        AeromovelParams.from_dict({"vehicle": {"mass_kgs": 1.0}})
    assert ei.value.key == "vehicle.mass_kgs" and "mass_kg" in ei.value.accepted
    with pytest.raises(ParameterError) as ei:
        AeromovelParams.from_dict({"vehicel": {"mass_kg": 1.0}})
    assert ei.value.key == "vehicel"
    with pytest.raises(ParameterError) as ei:
        TripSequencerParams.from_dict({"dwel_s": 3.0})
    assert ei.value.key == "dwel_s"


def test_round_trip_dict_and_dotted_keys():
    p = AeromovelParams.from_dict({"vehicle.mass_kg": 5620.0, "gas": {"temperature_k": 300.0}})
    assert p.vehicle.mass_kg == 5620.0 and p.gas.temperature_k == 300.0
    assert AeromovelParams.from_dict(p.to_dict()) == p
    assert p.replace(vehicle__mass_kg=7000.0).vehicle.mass_kg == 7000.0


def test_sequencer_bad_values():
    with pytest.raises(ParameterError) as ei:
        TripSequencerParams(vp1_opening=2.0)
    assert ei.value.key == "vp1_opening" and ei.value.accepted == ">= 0 and <= 1"
    with pytest.raises(ParameterError):
        TripSequencerParams(round_trip=3)


def test_sanitize_inputs_clamps_and_rejects():
    p = AeromovelParams()
    prev = Inputs(vp1=0.5, ppu_mode="pull", blower_speed_radps=126.0)
    u, w = sanitize_inputs({"vp1": 1.7, "va1": -0.2, "blower_speed_radps": float("nan"),
                            "brake_pressure_pa": 1e12, "ppu_mode": "sideways"}, p, prev)
    assert u.vp1 == 1.0 and u.va1 == 0.0
    assert u.blower_speed_radps == 126.0            # non-finite: previous kept
    assert u.brake_pressure_pa == p.brake.max_pressure_pa
    assert u.ppu_mode == "pull"                     # unknown mode: previous kept
    assert len(w) == 5 and all("\n" not in s for s in w)
    u, w = sanitize_inputs(Inputs(ppu_mode="push_pull"), p, prev)
    assert u.ppu_mode == "pull" and "two PPUs" in w[0]
    u, w = sanitize_inputs(Inputs(vp1=0.3, ppu_mode="push"), p, prev)
    assert w == [] and u.vp1 == 0.3 and u.ppu_mode == "push"
    assert all(math.isfinite(getattr(u, f)) for f in ("vp1", "va1", "blower_speed_radps"))


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_params_replace_of_an_unknown_key_names_key_value_and_accepted():
    from aeromovel_twin.model.params import AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams().replace(**{"vehicle.no_such_key": 5.0})
    assert (e.value.key, e.value.value, e.value.accepted) == ("vehicle.no_such_key", 5.0,
                                                             "a known parameter")


def test_sanitize_inputs_keeps_the_previous_value_of_a_non_number_and_a_non_finite_input():
    from aeromovel_twin.model.params import AeromovelParams
    from aeromovel_twin.model.plant import Inputs, sanitize_inputs
    prev = Inputs(vp1=0.4, blower_speed_radps=100.0)
    u, w = sanitize_inputs({"vp1": "open", "blower_speed_radps": math.inf}, AeromovelParams(), prev)
    assert u.vp1 == 0.4 and u.blower_speed_radps == 100.0
    assert any("vp1 = 'open' is not a number: kept 0.4" in s for s in w)
    assert any("blower_speed_radps = inf is not finite: kept 100.0" in s for s in w)


def test_from_dict_unknown_section_lists_the_known_ones():
    from aeromovel_twin.model.params import SUBSYSTEMS, AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams.from_dict({"no_such_section": {"a": 1.0}})
    assert e.value.accepted == "a known section: " + ", ".join(SUBSYSTEMS)


def test_odd_wheel_count_error_carries_the_value():
    from aeromovel_twin.model.params import AeromovelParams, ParameterError
    with pytest.raises(ParameterError) as e:
        AeromovelParams().replace(**{"vehicle.n_wheels": 7})
    assert (e.value.key, e.value.value) == ("vehicle.n_wheels", 7)
    assert "even integer" in e.value.accepted


def test_seal_factors_are_accepted_from_zero_to_one_hundred_inclusive():
    """seal_friction_factor / seal_leak_factor: factors >= 0 and <= 100 per knot, so 0 (a seal
    with no friction or no leak there) and 100 are accepted at a knot, -0.1 and 100.5 refused
    naming the key and the bound they cross."""
    knots = {"seal_positions_m": [0.0, 300.0, 600.0], "seal_friction_factor": [1.0] * 3,
             "seal_leak_factor": [1.0] * 3}
    for key in ("seal_friction_factor", "seal_leak_factor"):
        p = AeromovelParams.from_dict({"line": {**knots, key: [0.0, 1.0, 100.0]}})
        assert getattr(p.line, key) == (0.0, 1.0, 100.0)
        for bad, said in ((-0.1, ">= 0"), (100.5, "<= 100")):
            with pytest.raises(ParameterError) as e:
                AeromovelParams.from_dict({"line": {**knots, key: [1.0, bad, 1.0]}})
            assert e.value.key == f"line.{key}" and said in e.value.accepted
