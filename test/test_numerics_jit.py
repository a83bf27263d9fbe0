"""twin_numerics.jit: the cache follows every model source; called functions stay plain Python."""
import types

import pytest

from twin_numerics import jit


def test_the_cache_directory_follows_every_model_source(tmp_path, monkeypatch):
    """numba checks a cached function only against its own file: the directory's hash covers the
    files it calls too, so an edit to a subsystem function cannot leave stale compiled code."""
    a, b = tmp_path / "valves.py", tmp_path / "plant.py"
    a.write_text("def valve_flow(): return 1.0\n")
    b.write_text("def model(): return valve_flow()\n")
    monkeypatch.setattr(jit, "SOURCES", (a, b))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    d1 = jit._cache_dir()
    assert d1.startswith(str(tmp_path / "cache" / "pneumatic_twins" / "numba"))
    a.write_text("def valve_flow(): return 2.0\n")          # the callee edited, not the caller
    d2 = jit._cache_dir()
    assert d2 != d1
    a.write_text("def valve_flow(): return 1.0\n")
    assert jit._cache_dir() == d1                          # back to the same source: the same cache


def test_the_sources_hashed_are_the_numerics_and_the_model():
    names = {(p.parent.name, p.name) for p in jit.SOURCES}
    for want in (("twin_numerics", "regroot.py"), ("twin_numerics", "stepper.py"),
                 ("model", "plant.py"), ("model", "valves.py"), ("model", "integrator.py")):
        assert want in names


@pytest.mark.skipif(not jit.ENABLED, reason="numba not importable")
def test_functions_compiled_code_calls_stay_plain_python_and_entry_points_compile():
    from aeromovel_twin.model import integrator, plant, valves
    from twin_numerics.regroot import reg_root
    jit.materialize()                                    # numba in, entry points rebound
    for f in (valves.valve_flow, reg_root, integrator._step):
        assert type(f) is types.FunctionType             # no dispatch cost for Python callers
    for f in (plant.model, integrator.advance_kernel):
        assert hasattr(f, "signatures") and f.py_func.__name__ in ("model", "advance_kernel")


def test_numba_is_imported_only_by_a_process_that_integrates_the_plant():
    """The controllers, the sensors and the anti-stall twin start without numba (~0.4 s)."""
    import subprocess
    import sys
    code = ("import sys; import aeromovel_twin.nodes.trajectory_controller, "
            "aeromovel_twin.nodes.brake_controller, antistall_twin.nodes.plant; "
            "print('numba' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False"


def _scale_into(k, x, out):
    for i in range(x.shape[0]):
        out[i] = k * x[i]
    return out[0] + k


@pytest.mark.skipif(not jit.ENABLED, reason="numba not importable")
def test_an_entry_point_is_the_compiled_signature_of_its_example_call():
    """``entry_point`` compiles for the example's types and returns the compiled function of that
    signature (no dispatcher), which computes what the dispatcher and the Python function do;
    the example's own arrays are written as the call writes them."""
    import numpy as np
    import numba
    disp = numba.njit(_scale_into)
    disp(2, np.zeros(2), np.zeros(2))                # another signature compiled first (int k)
    x, scratch = np.array([1.5, -2.0, 3.0]), np.zeros(3)
    f = jit.entry_point(disp, 0.5, x, scratch)
    assert f is not disp and not hasattr(f, "signatures")
    assert list(scratch) == [0.75, -1.0, 1.5]
    out, out_py = np.zeros(3), np.zeros(3)
    assert f(2.5, x, out) == _scale_into(2.5, x, out_py) == 6.25     # (the int overload: 5.0)
    assert list(out) == list(out_py) == [3.75, -5.0, 7.5]


def test_without_numba_an_entry_point_is_the_function_itself():
    import numpy as np
    out = np.zeros(1)
    assert jit.entry_point(_scale_into, 2.0, np.ones(1), out) is _scale_into and out[0] == 2.0
