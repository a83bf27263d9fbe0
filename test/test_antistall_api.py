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


def test_load_params_of_the_shipped_file_says_nothing(recwarn):
    """Trial 3, 12: README's notebook example. The other nodes' sections of the same file
    (antistall_compressor, antistall_valve) and the plant node's own keys (tick_s, rtol) are no
    "ignored parameters": no warning."""
    assert at.load_params(CONFIG) == at.AntistallParams()
    assert not [w for w in recwarn if issubclass(w.category, UserWarning)]


def test_load_params_names_a_wildcard_key_the_model_does_not_take(tmp_path):
    """A key only ``/**`` gives (meant for every node) that the model does not take is left out
    and named in the one warning; a key of the plant's own section the model does not know is a
    one-line error naming it; several files, later winning, as the CLI reads them."""
    from twin_spec import IgnoredParametersWarning
    shared = tmp_path / "shared.yaml"
    shared.write_text("/**:\n  ros__parameters:\n    use_sim_time: true\n    lockstep_peer: x\n"
                      "    actuator:\n      xi_low: 30000.0\n")
    with pytest.warns(IgnoredParametersWarning) as rec:
        p = at.load_params(CONFIG, shared)
    assert p.xi_low == 30000.0 and p.k_el == at.AntistallParams().k_el   # /** model keys are read
    (w,) = [r for r in rec if issubclass(r.category, UserWarning)]
    text = str(w.message)
    assert "\n" not in text and text.endswith(
        "ignored 1 key(s) of the /** section(s) that the antistall_plant model does not take: "
        "lockstep_peer")
    typo = tmp_path / "typo.yaml"
    typo.write_text("antistall_plant:\n  ros__parameters:\n    actuator:\n      xi_lo: 3.0\n")
    with pytest.raises(ValueError) as e:
        at.load_params(CONFIG, typo)
    assert "\n" not in str(e.value) and "key 'actuator.xi_lo' = 3.0" in str(e.value)
    later = tmp_path / "later.yaml"
    later.write_text("antistall_plant:\n  ros__parameters:\n    actuator:\n      xi_low: 20000.0\n")
    assert at.load_params(CONFIG, shared, later, warn=False).xi_low == 20000.0
