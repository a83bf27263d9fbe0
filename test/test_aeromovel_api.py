"""The notebook API of aeromovel_twin (package-level names, load_params)."""
import pathlib

import pytest

import aeromovel_twin as am

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config" / "porto_alegre.yaml"
#: the graphs' plant: the defaults (the paper's plant) with the actuators on (docs/model-notes.md
#: Aeromovel §13)
GRAPH_PLANT = {"actuators.enabled": 1}


def test_shipped_params_file_loads_to_the_default_set_including_the_shared_line():
    assert am.load_params(CONFIG) == am.AeromovelParams().replace(**GRAPH_PLANT)


def test_a_later_file_moves_the_line_for_the_plant(tmp_path):
    moved = tmp_path / "moved.yaml"
    moved.write_text("/**:\n  ros__parameters:\n    line:\n      ppu_m: 400.0\n")
    p = am.load_params(CONFIG, moved)
    assert p.line.ppu_m == 400.0 and p.vehicle.mass_kg == am.AeromovelParams().vehicle.mass_kg


def test_bad_value_is_one_line_value_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("aeromovel_plant:\n  ros__parameters:\n    vehicle:\n      mass_kg: -5.0\n")
    with pytest.raises(ValueError) as e:
        am.load_params(bad)
    assert "\n" not in str(e.value) and "vehicle.mass_kg" in str(e.value)


def test_unknown_api_name_raises_attribute_error():
    with pytest.raises(AttributeError):
        am.no_such_function


MY_SEQUENCER = """aeromovel_trip_sequencer:
  ros__parameters:
    brake_distance_m: 60.0
    dwell_s: 10.0
"""


def test_load_params_carries_the_sequencer_section_and_gives_the_clis_trip(tmp_path, capsys):
    """Issue 9 item 7: a file with an aeromovel_trip_sequencer section gives the same stops through
    the Python API (load_params -> simulate_trip) as through `pneumatic-twins run` (within 0.05 m:
    the CLI's sequencer acts on the measured position, a 3.2 cm encoder), not the default
    procedure's (tens of metres apart)."""
    import json
    from twin_runtime import cli
    f = tmp_path / "seq.yaml"
    f.write_text(MY_SEQUENCER)
    p = am.load_params(CONFIG, f, warn=False)
    assert p.trip_sequencer.brake_distance_m == 60.0 and p.trip_sequencer.dwell_s == 10.0
    assert p.tick_s == 0.05 and p == am.AeromovelParams().replace(**GRAPH_PLANT)   # the graph's plant
    api = [leg["stop_position_m"] for leg in am.simulate_trip(p)["legs"]]
    default = [leg["stop_position_m"] for leg in am.simulate_trip(p.plant())["legs"]]
    assert cli.main(["run", "aeromovel", "--params", str(f), "--json", "--quiet"]) == 0
    run = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    via_cli = [leg["stop_position_m"] for leg in run["legs"]]
    print(f"\nstops: API {api}, CLI {via_cli}, without the section {default}")
    assert len(api) == len(via_cli) == 2
    assert all(abs(a - b) <= 0.05 for a, b in zip(api, via_cli))
    assert abs(api[0] - default[0]) > 10.0


def test_the_shipped_file_loads_silently_and_lists_the_other_nodes_keys_it_left(recwarn):
    """config/porto_alegre.yaml (the README's notebook line): no warning, its other nodes' keys
    and the plant node's own are in ``.ignored``, what the model reads is not."""
    p = am.load_params(CONFIG)
    assert not [r for r in recwarn if issubclass(r.category, UserWarning)]
    for key in ("aeromovel_plant.command_timeout_s", "aeromovel_sensors.seed",
                "aeromovel_trip_sequencer.republish_period_s"):
        assert key in p.ignored
    assert "aeromovel_plant.vehicle.mass_kg" not in p.ignored
    assert not any(k.startswith("aeromovel_trip_sequencer.dwell_s") for k in p.ignored)


def test_a_section_of_no_node_of_the_graphs_is_said_in_one_warning(tmp_path):
    """A mistyped node name's keys are read by nobody: one warning line naming them; the
    sensors' section in the same file (a node of the graph) is not."""
    f = tmp_path / "typo.yaml"
    f.write_text("aeromovel_plnat:\n  ros__parameters:\n    vehicle:\n      mass_kg: 5620.0\n"
                 "aeromovel_sensors:\n  ros__parameters:\n    seed: 3\n")
    with pytest.warns(UserWarning) as rec:
        p = am.load_params(f)
    (text,) = [str(r.message) for r in rec if issubclass(r.category, UserWarning)]
    assert "\n" not in text and "aeromovel_plnat.vehicle.mass_kg" in text
    assert "aeromovel_sensors" not in text and "aeromovel_sensors.seed" in p.ignored
    assert p.vehicle.mass_kg == am.AeromovelParams().vehicle.mass_kg


def test_load_params_replace_keeps_the_sequencer_part():
    import dataclasses
    p = am.load_params(CONFIG, warn=False)
    q = p.replace(vehicle__mass_kg=12000.0)
    assert q.trip_sequencer == p.trip_sequencer and q.vehicle.mass_kg == 12000.0
    r = dataclasses.replace(p, vehicle=q.vehicle)
    assert r.trip_sequencer == p.trip_sequencer and r == q


def test_load_params_bad_sequencer_value_is_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("aeromovel_trip_sequencer:\n  ros__parameters:\n    dwell_s: -1.0\n")
    with pytest.raises(ValueError) as e:
        am.load_params(bad)
    assert "\n" not in str(e.value) and "aeromovel_trip_sequencer" in str(e.value) \
        and "dwell_s" in str(e.value)
