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

Under pytest-xdist each worker is a session of its own: ``once_per_run`` makes the first worker
that needs a run compute it and leave it (pickled) in the run's shared temporary directory; the
others wait for it and load it, instead of computing it again.
"""
import os
import pickle
import warnings

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "config", "porto_alegre.yaml")

#: the closed-loop vehicle masses [kg]: empty, intermediate, loaded (= config/porto_alegre.yaml)
CLOSED_LOOP_MASSES = (5620.0, 8271.0, 10922.0)


def once_per_run(tmp_path_factory, name, compute):
    """``compute()`` once per pytest run, also across the xdist workers (see the docstring): its
    result comes back equal (a pickled copy in the other workers). Without xdist, or without
    ``fcntl`` (not POSIX), each session computes it itself."""
    try:
        import fcntl
    except ImportError:
        fcntl = None
    if not os.environ.get("PYTEST_XDIST_WORKER") or fcntl is None:
        return compute()
    shared = tmp_path_factory.getbasetemp().parent    # every worker's basetemp is one level down
    path = shared / f"{name}.pickle"
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)              # one worker computes; the others wait
        try:
            if path.exists():
                with open(path, "rb") as f:
                    return pickle.load(f)
            value = compute()
            with open(path.with_suffix(".tmp"), "wb") as f:
                pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(path.with_suffix(".tmp"), path)
            return value
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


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
def closed_loop_runs(tmp_path_factory):
    from aeromovel_twin.analysis.closed_loop import run_graph
    return once_per_run(tmp_path_factory, "closed_loop_runs", lambda: {
        m: run_graph(sets=[f"aeromovel_plant.vehicle.mass_kg={m}"]) for m in CLOSED_LOOP_MASSES})


def generated_field_run(directory, true_values, seed, duration_s=30.0, clock_offset_s=1.3):
    """A field run the twin makes with ``true_values`` ({--set key: value}) and sensor noise
    ``seed``, its logger started ``clock_offset_s`` early, written as a CSV in ``directory`` and
    imported as a bag there: (the generator's result, the bag's path)."""
    from aeromovel_twin.analysis import compare, fieldgen
    res = fieldgen.generate(str(directory / "leg.csv"),
                            sets=[f"{k}={v!r}" for k, v in true_values.items()], seed=seed,
                            clock_offset_s=clock_offset_s, duration_s=duration_s)
    bag = str(directory / "leg_bag")
    compare.import_csv(res["path"], bag)
    return res, bag
