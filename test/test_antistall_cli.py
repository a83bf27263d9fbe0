"""`pneumatic-twins antistall analyze`: JSON keys and values, params file, plots, user errors."""
import argparse
import json
import os

import pytest

from antistall_twin import cli as as_cli
from twin_runtime import cli as rt_cli

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIG = os.path.join(HERE, "..", "config", "antistall.yaml")


def _parser():
    parser = argparse.ArgumentParser(prog="pneumatic-twins")
    as_cli.register(parser.add_subparsers())
    return parser


def _analyze(capsys, *argv):
    args = _parser().parse_args(["antistall", "analyze", *argv])
    rc = args.func(args)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_report_has_the_issue_keys_and_fig5_numbers(capsys):
    rc, out, _ = _analyze(capsys, "--json", "--params", CONFIG)
    assert rc == 0
    r = json.loads(out)
    for key in ("transfer_function", "poles", "damping_ratio", "natural_frequency_rad_s", "stable",
                "conditions", "cases", "paper_sign"):
        assert key in r
    for tf in ("H_p", "H_H"):
        assert set(r["transfer_function"][tf]) == {"num", "den"}
    for c in ("condition_44", "condition_47"):
        assert {"lhs", "rhs", "holds"} <= set(r["conditions"][c])
    assert [c["xi"] for c in r["cases"]] == pytest.approx([2.632e4, 9.823e4])
    for c in r["cases"]:
        assert {"xi", "transfer_function", "poles", "overshoot_pct", "rise_time_s",
                "settling_time_s", "aperiodic"} <= set(c)
        assert c["transfer_function"]["den"][0] > 0 and len(c["transfer_function"]["den"]) == 3
    lo, hi = r["cases"]
    assert lo["paper_sign"]["overshoot_pct"] == pytest.approx(10.0, abs=1.0)
    assert lo["paper_sign"]["settling_time_s"] == pytest.approx(1.2, rel=0.05)
    assert hi["paper_sign"]["aperiodic"] and hi["paper_sign"]["settling_time_s"] == pytest.approx(2.5, rel=0.05)
    assert lo["aperiodic"] and hi["aperiodic"] and r["stable"]
    assert lo["nonlinear"]["settling_time_s"] == pytest.approx(lo["settling_time_s"], rel=0.06)


def test_xi_cases_and_text_report(capsys):
    rc, out, _ = _analyze(capsys, "--xi", "1000", "--xi", "50000")
    assert rc == 0
    assert "H_p(s)" in out and "(47)" in out and "50000" in out.replace("5e+04", "50000")


def test_plugin_through_pneumatic_twins_and_plots(tmp_path, capsys):
    rc = rt_cli.main(["antistall", "analyze", "--json", "--xi", "26320", "--plots", str(tmp_path)])
    out, _ = capsys.readouterr()
    assert rc == 0
    r = json.loads(out)
    for name in ("fig4a.png", "fig4b.png", "fig5.png", "bode_hp.png"):
        path = tmp_path / name
        assert path.stat().st_size > 10000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(r["plots"]) == 4


@pytest.mark.parametrize("body,key", [
    ("antistall_plant:\n  ros__parameters:\n    drossel6:\n      d6: -0.001\n", "drossel6.d6"),
    ("antistall_plant:\n  ros__parameters:\n    actuator:\n      V_C0: 0.0\n", "actuator.V_C0"),
    ("antistall_plant:\n  ros__parameters:\n    actuator:\n      xi: -3.0\n", "actuator.xi"),
    ("antistall_plant:\n  ros__parameters:\n    actuator:\n      mass: 3.0\n", "actuator.mass"),
    ("other_node:\n  ros__parameters: {}\n", None),
    ("antistall_plant: [\n", None),
])
def test_bad_params_file_one_line_exit_2(tmp_path, capsys, body, key):
    f = tmp_path / "bad.yaml"
    f.write_text(body)
    rc, out, err = _analyze(capsys, "--params", str(f))
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(f) in lines[0]
    if key:
        assert f"key '{key}'" in lines[0] and "accepted" in lines[0]


def test_missing_params_file(capsys):
    rc, _, err = _analyze(capsys, "--params", "/nonexistent/antistall.yaml")
    assert rc == 2 and len(err.strip().splitlines()) == 1


def test_shipped_config_equals_builtin_defaults():
    """config/antistall.yaml holds the calibrated set the code defaults to (no drift)."""
    import yaml
    from antistall_twin.model import AntistallParams
    from antistall_twin.model.valve import ValveParams
    from antistall_twin.nodes.compressor import DEFAULTS
    assert as_cli.load_params_yaml(CONFIG) == AntistallParams()
    with open(CONFIG) as fh:
        data = yaml.safe_load(fh)
    assert ValveParams.from_dict(data["antistall_valve"]["ros__parameters"]) == ValveParams()
    assert data["antistall_compressor"]["ros__parameters"] == DEFAULTS


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_antistall_text_report_step_table_has_its_columns_and_the_fig5_figures():
    """The text report (`antistall analyze` without --json) is read by people: its step table
    names each column with its unit, and the printed-sign rows show fig. 5's targets."""
    from antistall_twin.analysis.report import analyze, format_text
    from antistall_twin.model import AntistallParams
    text = format_text(analyze(AntistallParams(), nonlinear=False))
    lines = text.splitlines()
    (i,) = [k for k, ln in enumerate(lines) if ln.strip().startswith("xi [N s/m]")]
    assert lines[i].split() == ["xi", "[N", "s/m]", "model", "overshoot", "%", "rise", "s",
                                "settle", "s", "t_90", "s", "aperiodic,", "judged", "by"]
    rows = _step_rows(lines[i + 1:i + 7])
    assert rows[("2.632e+04", "H_p printed sign")][0] == "10.00"     # overshoot %
    assert rows[("2.632e+04", "H_p printed sign")][2] == "1.200"     # 2 % settling [s]
    assert rows[("9.823e+04", "H_p printed sign")][2] == "2.501"
    assert rows[("9.823e+04", "H_p printed sign")][-1] == "yes: real poles"
    assert rows[("2.632e+04", "H_p printed sign")][-1] == "no: complex poles"
    assert not any(ln.strip().startswith("note:") for ln in lines)


def _step_rows(lines):
    """{(xi, model): [overshoot, rise, settle, t_90, verdict]} of the text report's step table."""
    import re
    row = re.compile(r"^\s*(\S+)\s+(.+?)\s+(\S+)\s+(\S+)\s+(\S+)\s+(\S+) (yes|no)(: .*)$")
    out = {}
    for ln in lines:
        m = row.match(ln)
        if m:
            out[(m.group(1), m.group(2))] = [*m.group(3, 4, 5, 6), m.group(7) + m.group(8)]
    return out


def test_antistall_text_report_says_how_each_row_judges_aperiodic(capsys):
    """Trial 3, 13: at p_H = 26500 Pa the printed-sign H_p at xi_high has a complex pole pair
    whose overshoot rounds to 0.00: its row says the poles decided ("no: complex poles") and a note
    says why the overshoot column shows 0.00, while the sampled non-linear run, judged by its
    overshoot, says so ("yes: overshoot < 0.1 %"); the JSON keys stay."""
    import math
    rc, out, _ = _analyze(capsys, "--set", "antistall_plant.operating_point.pH_0=26500.0")
    assert rc == 0
    lines = out.splitlines()
    rows = _step_rows(lines)
    printed, nonlin = rows[("9.823e+04", "H_p printed sign")], rows[("9.823e+04", "non-linear 1 % step")]
    assert printed[0] == "0.00" and printed[-1] == "no: complex poles"
    assert nonlin[-1] == "yes: overshoot < 0.1 %"
    rc, js, _ = _analyze(capsys, "--json", "--set", "antistall_plant.operating_point.pH_0=26500.0")
    case = [c for c in json.loads(js)["cases"] if c["xi"] > 5e4][0]["paper_sign"]
    assert case["aperiodic"] is False and "overshoot_pct" in case
    (a, b), (c, d) = case["poles"]                    # a complex pair: overshoot in closed form
    assert b != 0.0 and a == c
    zeta = -a / math.hypot(a, b)
    assert 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta)) < 0.005
    assert [ln.strip() for ln in lines if ln.strip().startswith("note:")] == [
        "note: 'no: complex poles' with overshoot 0.00: a pole pair so well damped that its "
        "overshoot is below 0.005 % (docs/model-notes.md, step quality)"]


def test_cross_field_error_on_a_pressure_typed_in_bar_carries_the_unit_hint(tmp_path, capsys):
    """The trial's bad.yaml: operating_point.p2_0 = 5.0 (bar typed for Pa) fails the cross-field
    check p2_0 > pH_0; the one error line carries the same hint as a load-time implausible value."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("antistall_plant:\n  ros__parameters:\n    operating_point:\n      p2_0: 5.0\n")
    rc, _, err = _analyze(capsys, "--params", str(bad))
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "accepted > operating_point.pH_0 = 101325 Pa abs" in err
    assert "x 1e5 gives 500000 Pa abs: bar typed?" in err


def test_analyze_set_moves_the_operating_point_like_a_params_file(tmp_path, capsys):
    """`analyze --set antistall_plant.operating_point.pH_0=...` (cli_args.add_graph_options) is
    the same analysis as a params file with that value; a --set for another node is refused."""
    alt = tmp_path / "alt.yaml"
    alt.write_text("antistall_plant:\n  ros__parameters:\n    operating_point:\n"
                   "      pH_0: 26500.0\n")
    rc, out_set, _ = _analyze(capsys, "--json", "--set",
                              "antistall_plant.operating_point.pH_0=26500.0")
    assert rc == 0
    rc, out_file, _ = _analyze(capsys, "--json", "--params", CONFIG, "--params", str(alt))
    assert rc == 0
    a, b = json.loads(out_set), json.loads(out_file)
    assert a["operating_point"]["p_H_Pa"] == b["operating_point"]["p_H_Pa"] == 26500.0
    assert a["operating_point"]["y_m"] == pytest.approx(b["operating_point"]["y_m"], rel=1e-9)
    rc, _, err = _analyze(capsys, "--set", "antistall_compressor.p_H=26500.0")
    assert rc == 2 and "accepted antistall_plant.KEY=VALUE" in err


def test_valve_opening_time_is_the_time_to_90_percent_of_the_final_travel(capsys):
    """t_90 (opening_time_s) of the derived H_p against scipy's step response of the same
    transfer function, root-found; the 5-state and non-linear models agree within 1 %."""
    import numpy as np
    from scipy import signal
    from scipy.optimize import brentq
    rc, out, _ = _analyze(capsys, "--json")
    assert rc == 0
    for case in json.loads(out)["cases"]:
        tf = case["transfer_function"]
        sys_ = signal.lti(tf["num"], tf["den"])
        k = np.polyval(tf["num"], 0.0) / np.polyval(tf["den"], 0.0)
        T = np.linspace(1e-6, 20.0, 2001)
        _, y = signal.step(sys_, T=T)
        i = int(np.argmax(y >= 0.9 * k))
        t90 = brentq(lambda t: np.interp(t, T, y) - 0.9 * k, T[i - 1], T[i])
        assert case["opening_time_s"] == pytest.approx(t90, rel=2e-3)
        assert case["rise_time_s"] < case["opening_time_s"] < case["settling_time_s"]
        assert case["nonlinear"]["opening_time_s"] == pytest.approx(
            case["full_linear"]["opening_time_s"], rel=0.01)
