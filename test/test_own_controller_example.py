"""The shipped example of a controller of one's own (examples/own_controller/, docs/control.md
"Your own controller"): its graph file names a module beside it (no PYTHONPATH) and the shipped
parameter files by name (not beside it), runs on the embedded runtime, and the run summary judges
it like the shipped controllers: the stop at Fazenda within the reached tolerance, its speed under
the ATP's limit, no ATP trip and no plant fault; its parameters take --set like any node's."""
import json
import os

import pytest

from cli_helpers import run_cli
from twin_runtime.graph import load_graph

EXAMPLE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                       "examples", "own_controller", "speed_pi.graph.yaml")


def test_the_graph_finds_the_module_beside_it_and_the_shipped_params_by_name():
    spec = load_graph(EXAMPLE)
    plant = spec.node("aeromovel_plant")
    assert [os.path.basename(p) for p in plant.params] == ["porto_alegre.yaml"]
    assert os.path.isfile(plant.params[0]) and os.path.dirname(plant.params[0]) != os.path.dirname(EXAMPLE)
    assert spec.node("speed_pi").executable == "speed_pi:SpeedPI"


@pytest.fixture(scope="module")
def example_run():
    r = run_cli("run", EXAMPLE, "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_the_example_controller_stops_at_fazenda_without_tripping_the_atp(example_run):
    from aeromovel_twin.analysis.summary import REACHED_TOL_M
    from aeromovel_twin.control.atp import ATPParams
    leg = example_run["legs"][0]
    assert (leg["from"], leg["to"], leg["reached"]) == ("Gasometro", "Fazenda", True)
    assert abs(leg["stop_error_m"]) <= REACHED_TOL_M
    assert leg["max_speed_mps"] < ATPParams().v_max_mps
    names = {e["name"] for e in example_run["events"]}
    assert not names & {"atp_trip", "plant_fault"} and "ppu_inversion" in names


def test_the_example_controllers_parameters_take_set(example_run):
    """v_ref_mps 6 in place of 10: a lower peak speed on the same leg (the PI overshoots its
    reference on this plant: the chambers' air takes seconds to follow Vp1)."""
    r = run_cli("run", EXAMPLE, "--json", "--quiet", "--duration", "40",
                "--set", "speed_pi.v_ref_mps=6.0")
    assert r.returncode == 0, r.stderr
    leg = json.loads(r.stdout.strip().splitlines()[-1])["legs"][0]
    assert leg["max_speed_mps"] < example_run["legs"][0]["max_speed_mps"] - 2.0
