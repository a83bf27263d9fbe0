"""The viewer layouts (issue 24): the Foxglove layout files shipped in layouts/ are the ones built
from the twins' view profiles and name only topics the graphs publish (or the view's own 3D scene);
the synoptic's topics are published too; `layout plotjuggler BAG` writes a PlotJuggler layout whose
curves are topics of the bag and whose data file is the bag's MCAP."""
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cli_helpers import run_cli
from twin_runtime.graph import build_local
from twin_runtime.views.plotjuggler import curve_topics, layout_xml
from twin_runtime.views.profile import plot_topics, profiles

ROOT = Path(__file__).resolve().parent.parent
GRAPHS = {"aeromovel": ["aeromovel", "aeromovel_closed_loop"], "antistall": ["antistall"]}


def _published(graph):
    g = build_local(graph, log_level="WARN", log_stream=open(os.devnull, "w")).graph
    return {n for n, t in g.topics.items() if t.n_publishers}


@pytest.fixture(scope="module")
def published():
    return {g: _published(g) for gs in GRAPHS.values() for g in gs}


def test_every_twin_has_a_profile_and_a_shipped_foxglove_layout():
    assert set(profiles()) == set(GRAPHS)
    for twin in GRAPHS:
        assert (ROOT / "layouts" / f"{twin}.foxglove.json").is_file()


@pytest.mark.parametrize("twin", sorted(GRAPHS))
def test_shipped_foxglove_layout_is_the_one_built_from_the_profile(twin):
    pytest.importorskip("foxglove")
    from twin_runtime.views.layouts import layout_json
    shipped = (ROOT / "layouts" / f"{twin}.foxglove.json").read_text(encoding="utf-8")
    assert shipped == layout_json(profiles()[twin]), \
        "regenerate: python -m twin_runtime.views.layouts layouts"


@pytest.mark.parametrize("twin", sorted(GRAPHS))
def test_layouts_and_synoptic_name_only_topics_the_graphs_publish(twin, published):
    from twin_runtime.views.foxglove_bridge import scene_topic
    from twin_runtime.views.layouts import layout_topics
    prof = profiles()[twin]
    shipped = (ROOT / "layouts" / f"{twin}.foxglove.json").read_text(encoding="utf-8")
    named = set(layout_topics(shipped))
    assert set(plot_topics(prof)) <= named          # the plots are in the file
    own = {scene_topic(prof)} if prof.get("scene") else set()
    assert own <= named
    for graph in GRAPHS[twin]:
        assert named - own <= published[graph], graph
        assert set(prof["roles"].values()) <= published[graph], graph


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    out = {}
    for twin in GRAPHS:
        bag = tmp_path_factory.mktemp("pj") / twin
        # the CLI in this process (cli_helpers): these bags are the layouts' input, not a test
        # of the executable
        r = run_cli("run", twin, "--duration", "2", "--record", bag, "--quiet")
        assert r.returncode == 0, r.stderr
        out[twin] = bag
    return out


@pytest.mark.parametrize("twin", sorted(GRAPHS))
def test_plotjuggler_layout_references_only_the_bags_topics_and_its_mcap(twin, bags):
    from twin_runtime.bag.reader import info, mcap_path
    bag = bags[twin]
    r = run_cli("layout", "plotjuggler", bag)
    assert r.returncode == 0, r.stderr
    path = bag / "layout.xml"
    text = path.read_text(encoding="utf-8")
    assert text == layout_xml(bag)
    root = ET.fromstring(text)
    in_bag = {t["name"] for t in info(bag)["topics"]}
    curves = curve_topics(text)
    assert curves and set(curves) <= in_bag
    assert set(curves) == set(plot_topics(profiles()[twin])) & in_bag
    # the structure PlotJuggler reads: splitter counts and sizes match their plots
    for split in root.iter("DockSplitter"):
        n = int(split.get("count"))
        assert len(split.findall("DockArea")) == n == len(split.get("sizes").split(";"))
        assert sum(float(s) for s in split.get("sizes").split(";")) == pytest.approx(1.0, abs=1e-5)
    for plot in root.iter("plot"):
        rng = plot.find("range")
        assert float(rng.get("bottom")) < float(rng.get("top"))
    files = [fi.get("filename") for fi in root.iter("fileInfo")]
    assert [os.path.normpath(bag / f) for f in files] == [os.path.normpath(mcap_path(bag))]
    assert root.find("previouslyLoaded_Datafiles/fileInfo/plugin").get("ID") == "DataLoad MCAP"


def test_plotjuggler_layout_of_a_directory_that_is_no_bag_is_one_line_exit_2(tmp_path):
    r = run_cli("layout", "plotjuggler", tmp_path)      # test_cli_user_errors: the executable's rc
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "not a rosbag2 directory" in r.stderr


def test_view_geometry_takes_integer_and_float_parameters_of_the_profiles_node():
    """A params file may give a line position as an integer (``ppu_m: 500``): the views read it
    as 500.0 like a float; other nodes' sections, missing keys and non-numbers are left out."""
    from twin_runtime.views.profile import geometry_from_params
    prof = profiles()["aeromovel"]
    params = {"/aeromovel_plant": {"ros__parameters": {"line": {
        "ppu_m": 500, "fazenda_m": 655.25, "gasometro_m": "far"}}},
        "aeromovel_sensors": {"ros__parameters": {"line": {"ramp_start_m": 7.0}}}}
    geo = geometry_from_params(prof, params)
    assert geo == {"ppu_m": 500.0, "fazenda_m": 655.25}
    assert isinstance(geo["ppu_m"], float)
