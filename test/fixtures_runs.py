"""The standard runs, each run once per test session (pytest plugin loaded by ``conftest.py``).

Session-scoped fixtures returning plain data (dicts of arrays, run summaries), for the tests of
several files that need the same run (same graph or model, same parameters). A test must not
modify what it gets (the next test reads the same objects).

* ``paper_trip``: ``simulate_trip(AeromovelParams())``, the paper's plant (ideal actuators) with the
  procedure's defaults, pure Python (no graph);
* ``graph_trip``: ``simulate_trip(load_params("config/porto_alegre.yaml"))``, the open-loop graph's
  plant and sequencer section (actuators on), pure Python;
* ``closed_loop_runs``: ``{mass_kg: (summary, recording)}`` of the closed-loop graph
  (``aeromovel_twin.analysis.closed_loop.run_graph``) for the empty, an intermediate and the loaded
  vehicle (``CLOSED_LOOP_MASSES``; the loaded one is the shipped parameters' mass, so
  ``closed_loop_runs[10922.0]`` is the nominal closed-loop run).
"""
import os
import warnings

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "config", "porto_alegre.yaml")

#: the closed-loop vehicle masses [kg]: empty, intermediate, loaded (= config/porto_alegre.yaml)
CLOSED_LOOP_MASSES = (5620.0, 8271.0, 10922.0)


@pytest.fixture(scope="session")
def paper_trip():
    from aeromovel_twin.analysis.trip import simulate_trip
    from aeromovel_twin.model.params import AeromovelParams
    return simulate_trip(AeromovelParams())


def graph_params():
    """The open-loop graph's TripParams (config/porto_alegre.yaml), its node-only keys unsaid."""
    from aeromovel_twin import load_params
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_params(CONFIG)


@pytest.fixture(scope="session")
def graph_trip():
    from aeromovel_twin.analysis.trip import simulate_trip
    return simulate_trip(graph_params())


@pytest.fixture(scope="session")
def closed_loop_runs():
    from aeromovel_twin.analysis.closed_loop import run_graph
    return {m: run_graph(sets=[f"aeromovel_plant.vehicle.mass_kg={m}"]) for m in CLOSED_LOOP_MASSES}
