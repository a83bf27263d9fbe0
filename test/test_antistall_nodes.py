"""Anti-stall graph on the local runtime: topics and rates, bag contents, input clamping, errors."""
import json
from pathlib import Path

import numpy as np
import pytest

from twin_runtime import cli as rt_cli
from twin_runtime.bag.reader import read_series

from antistall_twin.nodes import topics

PLANT = list(topics.PLANT_OUTPUTS.values()) + [topics.CLOCK]
VALVE = list(topics.VALVE_OUTPUTS.values())
COMPRESSOR = [topics.P2_TOTAL, topics.AMBIENT_PRESSURE]


def _run(capsys, *extra):
    rc = rt_cli.main(["run", "antistall", "--json", "--quiet", *extra])
    out, err = capsys.readouterr()
    return rc, out, err


def test_graph_run_publishes_every_topic_at_its_rate(capsys):
    rc, out, _ = _run(capsys, "--duration", "2")
    assert rc == 0
    summary = json.loads(out.strip().splitlines()[-1])
    msgs = summary["messages"]
    for t in PLANT + VALVE:          # plant tick 0.01 s; the valve answers every rod position
        assert msgs[t] == 200, t
    for t in COMPRESSOR:             # 100 Hz plus the value published at t = 0
        assert msgs[t] == 201, t


def test_recorded_run_is_physical(tmp_path, capsys):
    bag = tmp_path / "bag"
    rc, _, _ = _run(capsys, "--record", str(bag))
    assert rc == 0
    t, p2 = read_series(bag, topics.P2_TOTAL)
    _, pC = read_series(bag, topics.COMMAND_PRESSURE)
    _, y = read_series(bag, topics.ROD_POSITION)
    _, mb = read_series(bag, topics.BLEED_MASS_FLOW)
    _, Ma = read_series(bag, topics.MASS_FLOW)
    _, h = read_series(bag, topics.VALVE_OPENING)
    assert t[-1] == pytest.approx(10.0, abs=0.02)
    for arr in (pC, y, mb, Ma, h):
        assert np.all(np.isfinite(arr))
    assert np.all(mb <= 0.03 * Ma + 1e-12)             # paper: at most 3 % of M_a
    assert np.all((h >= 0) & (h <= 1))
    # starts at the steady state: the rod holds still during the first second (p2* constant)
    _, yt = read_series(bag, topics.ROD_POSITION)
    assert np.ptp(yt[:90]) < 1e-9
    # deceleration to 3 bar closes the valve (rod on its stop), acceleration to 6 bar opens it more
    ty = read_series(bag, topics.VALVE_OPENING)[0]
    assert h[np.searchsorted(ty, 4.9)] == 0.0
    assert h[-1] > h[0] > 0.0


def test_out_of_range_input_clamped_with_warning_never_nan(tmp_path, capsys):
    bag = tmp_path / "bag"
    rc = rt_cli.main(["run", "antistall", "--json", "--duration", "0.5", "--record", str(bag),
                      "--set", "antistall_compressor.mode=step",
                      "--set", "antistall_compressor.t_start=0.1",
                      "--set", "antistall_compressor.p2_final=9.0e7"])
    out, err = capsys.readouterr()
    assert rc == 0
    assert "clamped" in err
    _, pC = read_series(bag, topics.COMMAND_PRESSURE)
    assert np.all(np.isfinite(pC)) and pC.max() < 5.0e6


@pytest.mark.parametrize("setting,key", [
    ("antistall_plant.drossel6.d6=-0.001", "drossel6.d6"),
    ("antistall_plant.actuator.V_C0=0.0", "actuator.V_C0"),
    ("antistall_plant.actuator.xi=-1.0", "actuator.xi"),
    ("antistall_valve.valve.b_max=0.05", "valve.b_max"),
])
def test_bad_parameters_one_line_exit_2(capsys, setting, key):
    rc = rt_cli.main(["run", "antistall", "--duration", "0.1", "--set", setting])
    out, err = capsys.readouterr()
    assert rc == 2
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and key in lines[0] and "accepted" in lines[0]
    assert "Traceback" not in err


def test_compressor_replays_p2_from_a_bag(tmp_path, capsys):
    """mode 'series': p2* of a recorded run is replayed (times relative to its first message)."""
    src = tmp_path / "src"
    assert _run(capsys, "--duration", "4", "--record", str(src))[0] == 0
    dst = tmp_path / "dst"
    rc = rt_cli.main(["run", "antistall", "--json", "--quiet", "--duration", "3",
                      "--record", str(dst),
                      "--set", "antistall_compressor.mode=series",
                      "--set", f"antistall_compressor.bag.path={src}",
                      "--set", f"antistall_compressor.bag.topic={topics.P2_TOTAL}"])
    capsys.readouterr()
    assert rc == 0
    t0, v0 = read_series(src, topics.P2_TOTAL)
    t1, v1 = read_series(dst, topics.P2_TOTAL)
    assert np.allclose(v1, np.interp(t1 - t1[0], t0 - t0[0], v0), rtol=1e-12)
    assert v1.min() < 4.0e5          # the deceleration of the source run is in it


def test_valve_node_parameters_carry_their_range_and_unit():
    import os as _os
    from twin_runtime.backends.local import LocalGraph
    from antistall_twin.nodes.valve import AntistallValveNode
    g = LocalGraph(log_stream=open(_os.devnull, "w"))
    node = g.create_node("antistall_valve")
    AntistallValveNode(node)
    d = node.describe_parameter("valve.b_max")
    assert d.floating_point_range == [(0.0, 0.03)] and d.read_only
    assert "3 %" in d.description
    assert "[m]" in node.describe_parameter("valve.y_crack").description


def test_plant_starts_at_the_steady_state_of_the_compressors_ambient_pressure(tmp_path, capsys):
    """One operating point for the graph: with only the compressor's p_H changed (an altitude), the
    plant starts at the steady state of the inputs it receives, not of its own operating_point
    (which would be a start-up transient): the rod holds the steady position of
    (p2*(0), p_H) = (5 bar, 26 500 Pa) of the steady-state solver until the step."""
    from antistall_twin.cli import load_params_yaml
    from antistall_twin.model.steady import steady_state
    bag = tmp_path / "bag"
    rc, _, err = _run(capsys, "--duration", "0.8", "--record", str(bag),
                      "--set", "antistall_compressor.mode=step",
                      "--set", "antistall_compressor.p_H=26500.0")
    assert rc == 0 and "operating_point" not in err      # the plant's default: replaced, silently
    _, y = read_series(bag, topics.ROD_POSITION)
    p = load_params_yaml(Path(__file__).resolve().parent.parent / "config" / "antistall.yaml")
    y_ss = steady_state(p, 5.0e5, 26500.0).y
    assert np.ptp(y) < 1e-9
    assert y[0] == pytest.approx(y_ss, abs=1e-9)


def test_a_plant_operating_point_set_off_the_compressors_inputs_is_warned_once(capsys):
    """The trial's mismatch (only the plant's pH_0 set to an altitude): one warning naming both
    values and what to set; setting both to the same value is silent."""
    rc, _, err = _run(capsys, "--duration", "0.3",
                      "--set", "antistall_plant.operating_point.pH_0=26500.0")
    assert rc == 0
    lines = [ln for ln in err.splitlines() if "operating_point.pH_0" in ln]
    assert len(lines) == 1
    assert ("operating_point.pH_0 = 26500 Pa is not the p_H the compressor publishes on "
            "/antistall/ambient/pressure (101325 Pa)") in lines[0]
    assert "set antistall_compressor.p_H" in lines[0]
    rc, _, err = _run(capsys, "--duration", "0.3",
                      "--set", "antistall_plant.operating_point.pH_0=26500.0",
                      "--set", "antistall_compressor.p_H=26500.0")
    assert rc == 0 and "operating_point" not in err
