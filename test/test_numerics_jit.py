"""twin_numerics.jit: the cache key follows every compiled-in source; names are never rebound;
called functions stay plain Python."""
import importlib.util
import subprocess
import sys
import types
from pathlib import Path

import pytest

from twin_numerics import jit


def _module(tmp_path, name, text):
    path = tmp_path / f"{name}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return path, mod


def test_the_cache_key_follows_a_compiled_in_helper_in_another_file(tmp_path, monkeypatch):
    """numba checks a cached function only against its own file: the key of its cache directory
    hashes every file its call graph reaches, so an edit to a helper in another file (not the
    caller's) gives another key, and the edit undone gives the first one back."""
    monkeypatch.setattr(jit, "_ROOT", tmp_path)
    monkeypatch.setattr(jit, "_TOPS", None)
    monkeypatch.setattr(sys, "path", [str(tmp_path)] + sys.path)
    helper, _ = _module(tmp_path, "jit_key_helper", "def valve_flow(x):\n    return 1.0 * x\n")
    _, caller = _module(tmp_path, "jit_key_caller",
                        "from jit_key_helper import valve_flow\n\n"
                        "def model(x):\n    return valve_flow(x) + 1.0\n")
    try:
        assert set(jit.sources(caller.model)) == {helper, tmp_path / "jit_key_caller.py"}
        k1 = jit.cache_key(caller.model)
        helper.write_text("def valve_flow(x):\n    return 2.0 * x\n")      # the callee edited
        k2 = jit.cache_key(caller.model)
        assert k2 != k1
        helper.write_text("def valve_flow(x):\n    return 1.0 * x\n")
        assert jit.cache_key(caller.model) == k1                            # the same source again
    finally:
        sys.modules.pop("jit_key_helper", None)
        sys.modules.pop("jit_key_caller", None)


def test_the_plant_loops_key_covers_the_model_files_and_changes_with_valves_py(monkeypatch):
    """The Aeromovel's compiled loop (the stepper's closure over plant_rhs): its sources are the
    stepper's, the simulator's, plant.py and every subsystem module the model calls (derived from
    the call graph, no list), and an edit of model/valves.py changes its key."""
    from aeromovel_twin.model.simulator import plant_rhs
    from twin_numerics.stepper import _loop, _no_jac
    loop = _loop(plant_rhs, _no_jac)
    names = {(p.parent.name, p.name) for p in jit.sources(loop)}
    for want in (("twin_numerics", "stepper.py"), ("twin_numerics", "regroot.py"),
                 ("model", "simulator.py"), ("model", "plant.py"), ("model", "valves.py"),
                 ("model", "vehicle.py"), ("model", "adhesion.py"), ("model", "leakage.py"),
                 ("model", "state.py")):
        assert want in names, want
    k1 = jit.cache_key(loop)
    valves = next(p for p in jit.sources(loop) if p.name == "valves.py")
    read = Path.read_bytes
    monkeypatch.setattr(Path, "read_bytes",
                        lambda self: read(self) + (b"\n# edited\n" if self == valves else b""))
    assert jit.cache_key(loop) != k1


@pytest.mark.skipif(not jit.ENABLED, reason="numba not importable")
def test_functions_compiled_code_calls_stay_plain_python_and_entry_points_compile():
    from aeromovel_twin.model import plant, valves
    from twin_numerics import stepper
    from twin_numerics.regroot import reg_root
    for f in (valves.valve_flow, reg_root, stepper.lu_factor, stepper._combine):
        assert type(f) is types.FunctionType             # no dispatch cost for Python callers
    d = jit.materialize(plant.model)
    assert hasattr(d, "signatures") and d.py_func.__name__ == "model"


@pytest.mark.skipif(not jit.ENABLED, reason="numba not importable")
def test_a_name_imported_before_numba_is_in_is_the_same_entry_point_after():
    """No rebinding of module globals: a process imports plant.model before numba is imported;
    after the plant has been compiled and run, the name still is the module's object (an Entry,
    numba typing it as its dispatcher inside compiled callers)."""
    code = ("import sys\n"
            "from aeromovel_twin.model.plant import model\n"
            "assert 'numba' not in sys.modules\n"
            "from aeromovel_twin.model import plant\n"
            "from aeromovel_twin.model.simulator import warm_up\n"
            "warm_up()\n"
            "assert 'numba' in sys.modules\n"
            "print(model is plant.model, type(model).__name__, model.dispatcher is not None)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["True", "Entry", "True"]


def test_numba_is_imported_only_by_a_process_that_integrates_the_plant():
    """The controllers, the sensors and the anti-stall twin start without numba (~0.4 s)."""
    code = ("import sys; import aeromovel_twin.nodes.trajectory_controller, "
            "aeromovel_twin.nodes.brake_controller, antistall_twin.nodes.plant; "
            "print('numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"
