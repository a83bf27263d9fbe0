"""Bags that carry their run (issue 9, item 3): every recorded bag stores the resolved parameters of
every node and the graph in rosbag2's custom_data; plot and replay use them unless --params is
given (and say when the two differ); a bag cut short by a real kill -9 is made whole again by
`pneumatic-twins bag recover`, so that rosbags reads it."""
import os

import pytest
import yaml

from twin_runtime import cli
from twin_runtime.bag import reader, runinfo

MY_LINE = "/**:\n  ros__parameters:\n    line:\n      ppu_m: 400.0\n"


@pytest.fixture(scope="module")
def my_line_bag(tmp_path_factory):
    d = tmp_path_factory.mktemp("runinfo")
    params = d / "my_line.yaml"
    params.write_text(MY_LINE)
    bag = d / "bag"
    assert cli.main(["run", "aeromovel", "--duration", "3", "--quiet", "--record", str(bag),
                     "--params", str(params),
                     "--set", "aeromovel_plant.vehicle.mass_kg=12000.0"]) == 0
    return {"dir": d, "bag": bag, "params": params}


def test_recorded_bag_stores_every_nodes_resolved_parameters_and_the_graph(my_line_bag):
    bag = my_line_bag["bag"]
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    cd = meta["custom_data"]                       # rosbag2's string map, in metadata.yaml
    assert cd["pneumatic_twins.graph"] == "aeromovel"
    params, graph = runinfo.bag_params(bag)
    assert graph == "aeromovel"
    assert set(params) == {"aeromovel_plant", "aeromovel_trip_sequencer", "aeromovel_sensors"}
    plant = params["aeromovel_plant"]["ros__parameters"]
    assert plant["vehicle"]["mass_kg"] == 12000.0                   # the --set
    assert plant["line"]["ppu_m"] == 400.0                          # the --params file
    assert params["aeromovel_trip_sequencer"]["ros__parameters"]["line"]["ppu_m"] == 400.0
    assert plant["vehicle"]["piston_area_m2"] == 0.98               # a default, resolved too
    # the same map in the MCAP's rosbag2 metadata record (a bag whose metadata.yaml is lost)
    (bag / "metadata.yaml").rename(bag / "metadata.yaml.away")
    try:
        assert reader.custom_data(bag) == cd
    finally:
        (bag / "metadata.yaml.away").rename(bag / "metadata.yaml")


def test_stored_parameters_rebuild_the_run(my_line_bag, tmp_path):
    """--params with the stored text gives the same resolved parameters (and the same trip)."""
    params, _ = runinfo.bag_params(my_line_bag["bag"])
    f = runinfo.write_params_file(params, tmp_path / "stored.yaml")
    bag2 = tmp_path / "again"
    assert cli.main(["run", "aeromovel", "--duration", "3", "--quiet", "--record", str(bag2),
                     "--params", f]) == 0
    assert runinfo.bag_params(bag2)[0] == params
    a = reader.read_series(my_line_bag["bag"], "/aeromovel/vehicle/position")[1]
    b = reader.read_series(bag2, "/aeromovel/vehicle/position")[1]
    assert (a == b).all()


def test_plot_uses_the_bags_parameters_and_says_when_params_differ(my_line_bag, tmp_path, capsys,
                                                                  monkeypatch):
    from aeromovel_twin.analysis import summary
    seen = []
    real = summary.line_geometry
    monkeypatch.setattr(summary, "line_geometry", lambda p: seen.append(p.line.ppu_m) or real(p))
    assert cli.main(["plot", str(my_line_bag["bag"]), "--out", str(tmp_path / "a")]) == 0
    assert "note" not in capsys.readouterr().err
    here = os.path.dirname(os.path.abspath(__file__))
    porto = os.path.join(os.path.dirname(here), "config", "porto_alegre.yaml")
    assert cli.main(["plot", str(my_line_bag["bag"]), "--out", str(tmp_path / "b"),
                     "--params", porto]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line.ppu_m: 400.0 vs 490.75" in err and "using --params" in err
    assert seen == [400.0, 490.75]        # the bag's line by default, --params when given


def test_replay_uses_the_field_bags_parameters_unless_params(my_line_bag, tmp_path):
    """A field bag that stores the parameters of its run (here: measured signals of the my_line
    run, imported with its stored parameters) replays with them; --params wins, and the
    difference is said in the notes; the twin bag stores what was used."""
    from aeromovel_twin.analysis import compare
    from twin_runtime.field import importer as field
    params, _ = runinfo.bag_params(my_line_bag["bag"])
    csv = tmp_path / "m.csv"
    field.export_csv(my_line_bag["bag"], csv, compare.MEASURED_COLUMNS)
    fb = tmp_path / "fb"
    field.import_csv(csv, fb, compare.MEASURED_COLUMNS, custom_data={
        runinfo.PARAMS_KEY: runinfo.params_yaml(params), runinfo.GRAPH_KEY: "aeromovel"})
    rep = compare.replay("aeromovel", fb, tmp_path / "r1", plots=False)
    assert any(n.startswith("parameters: the field bag's own") for n in rep["notes"])
    used, _ = runinfo.bag_params(rep["twin_bag"])
    assert used["aeromovel_plant"] == params["aeromovel_plant"]
    # the run replayed with its own parameters: the same sensors' seed too, so exactly the run
    assert rep["signals"]["x"]["measured"]["max_abs"] == 0.0
    rep2 = compare.replay("aeromovel", fb, tmp_path / "r2", plots=False,
                          params_files=[str(my_line_bag["params"])])
    assert not any(n.startswith("parameters: the field bag's own") for n in rep2["notes"])
    assert any("other parameters" in n and "vehicle.mass_kg: 12000.0 vs 10922.0" in n
               for n in rep2["notes"]), rep2["notes"]
    rep3 = compare.replay("aeromovel", fb, tmp_path / "r3", plots=False, use_bag_params=False)
    assert runinfo.bag_params(rep3["twin_bag"])[0]["aeromovel_plant"]["ros__parameters"][
        "vehicle"]["mass_kg"] == 10922.0


def test_bag_recover_after_a_real_kill_9_gives_a_bag_rosbags_reads(tmp_path, capsys):
    from bag_kill_helpers import killed_recording
    from rosbags.rosbag2 import Reader
    bag = tmp_path / "cut"
    killed_recording(bag)
    before = reader.info(bag)
    assert before["complete"] is False and before["message_count"] > 1000
    with pytest.raises(Exception, match="File end magic is invalid"):
        with Reader(bag) as r:
            r.message_count
    stored = reader.custom_data(bag)
    assert runinfo.PARAMS_KEY in stored        # written at open: a killed bag keeps its params
    assert cli.main(["bag", "recover", str(bag)]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and f"recovered {before['message_count']} messages" in out
    after = reader.info(bag)
    assert after["complete"] is True and after["source"] == "metadata.yaml"
    assert after["message_count"] == before["message_count"]
    assert {t["name"]: t["count"] for t in after["topics"]} == \
        {t["name"]: t["count"] for t in before["topics"]}
    with Reader(bag) as r:
        assert r.message_count == before["message_count"]
        n = sum(1 for _ in r.messages())
    assert n == before["message_count"]
    assert reader.custom_data(bag) == stored
    assert cli.main(["bag", "recover", str(bag)]) == 0          # complete now: nothing to do
    assert "nothing to do" in capsys.readouterr().out
    assert cli.main(["bag", "recover", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_differences_name_a_key_set_on_one_side_only_and_count_the_rest():
    a = {"n": {"ros__parameters": {"x": 1.0, "g": {"y": 2}}},
         "only_in_a": {"ros__parameters": {"q": 1}}}
    b = {"n": {"ros__parameters": {"x": 1.0, "g": {"y": 3}, "z": "on", "use_sim_time": True}}}
    assert runinfo.differences(a, b) == ["n.g.y: 2 vs 3", "n.z: '(unset)' vs 'on'"]
    assert runinfo.differences(b, a) == ["n.g.y: 3 vs 2", "n.z: 'on' vs '(unset)'"]
    many = {"n": {"ros__parameters": {f"k{i}": i for i in range(7)}}}
    assert runinfo.differences(many, {"n": {"ros__parameters": {}}}, limit=5) == (
        [f"n.k{i}: {i} vs '(unset)'" for i in range(5)] + ["... and 2 more"])


def test_write_params_file_drops_a_section_by_its_name_with_or_without_the_slash(tmp_path):
    keep = {"ros__parameters": {"seed": 3}}
    params = {"/aeromovel_plant": {"ros__parameters": {"a": 1}}, "aeromovel_sensors": keep,
              "summary": {"ros__parameters": {"b": 2}}}
    path = runinfo.write_params_file(params, tmp_path / "p.yaml", drop=("aeromovel_plant", "summary"))
    assert yaml.safe_load(open(path, encoding="utf-8")) == {"aeromovel_sensors": keep}
