"""The notebook API of antistall_twin (package-level names, load_params)."""
import pathlib

import pytest

import antistall_twin as at

CONFIG = pathlib.Path(__file__).resolve().parents[1] / "config" / "antistall.yaml"


def test_shipped_params_file_loads_to_the_default_set():
    assert at.load_params(CONFIG) == at.AntistallParams()


def test_bad_params_file_is_one_line_value_error(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("antistall_plant:\n  ros__parameters:\n    actuator:\n      S_C: 0.0\n")
    with pytest.raises(ValueError) as e:
        at.load_params(bad)
    text = str(e.value)
    assert "\n" not in text and "actuator.S_C" in text and "accepted" in text


def test_api_chain_steady_state_to_step_metrics_is_consistent():
    p = at.load_params(CONFIG)
    ss = at.steady_state(p)
    assert max(abs(v) for v in at.rhs(0.0, ss.x0, ss.u0, p)) < 1e-6
    tf = at.transfer_functions(p, xi=p.xi_low)
    m = at.step_metrics(tf["H_p"])
    assert m["stable"] and m["aperiodic"]          # the derived sign of (40): never periodic
    assert 1.5 < m["settling_time_s"] < 2.5


def test_unknown_api_name_raises_attribute_error():
    with pytest.raises(AttributeError):
        at.no_such_function


def test_load_params_reads_the_whole_file_and_says_what_it_ignored(tmp_path):
    """Issue 9 item 7: the other nodes' sections and the plant node's own keys are listed in one
    warning; several files, later winning, as the CLI reads them."""
    with pytest.warns(UserWarning) as rec:
        p = at.load_params(CONFIG)
    # the loader's one UserWarning (a ResourceWarning of another test's garbage may come too)
    text = str([r for r in rec if issubclass(r.category, UserWarning)][0].message)
    assert "\n" not in text
    for key in ("antistall_plant.tick_s", "antistall_compressor.mode", "antistall_valve.valve.y_crack"):
        assert key in text
    assert "actuator" not in text                       # model keys are read
    later = tmp_path / "later.yaml"
    later.write_text("antistall_plant:\n  ros__parameters:\n    actuator:\n      xi_low: 30000.0\n")
    q = at.load_params(CONFIG, later, warn=False)
    assert q.xi_low == 30000.0 and q.k_el == p.k_el
