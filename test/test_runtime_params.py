"""Parameters: ROS 2 params YAML loading, --set, and the one-line errors with exit status 2."""
import math
import os
from pathlib import Path

import pytest

from cli_helpers import run_cli
from twin_runtime.backends.local import LocalGraph
from twin_runtime.params import (ParamSet, ParameterError, coerce_value, declare_params, flatten,
                                 parse_set, unflatten)

HERE = Path(__file__).resolve().parent
DEMO = HERE / "data" / "demo.graph.yaml"


def cli(*args, cwd=None):
    """The CLI in this process, in ``cwd`` (cli_helpers)."""
    return run_cli(*args, cwd=cwd)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def assert_one_line_error(proc, *fragments):
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in proc.stderr
    for f in fragments:
        assert f in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ loader units

def test_files_merge_in_order_wildcards_and_nesting(tmp_path):
    a = write(tmp_path, "a.yaml", """
/**:
  ros__parameters: {shared: 1.0, tick_s: 0.1}
plant:
  ros__parameters:
    vehicle: {mass_kg: 10922.0, wheels: {count: 8}}
""")
    b = write(tmp_path, "b.yaml", """
/plant:
  ros__parameters: {tick_s: 0.05}
""")
    ps = ParamSet().add_files([a, b]).add_set("plant.vehicle.mass_kg=5000")
    got = ps.for_node("plant")
    assert got["tick_s"] == (0.05, str(b))
    assert got["shared"] == (1.0, str(a))
    assert got["vehicle.wheels.count"] == (8, str(a))
    assert got["vehicle.mass_kg"] == (5000, "--set")
    assert "vehicle.mass_kg" not in ps.for_node("other")
    assert ps.for_node("other")["tick_s"] == (0.1, str(a))


def test_set_splits_at_first_dot_and_parses_yaml_scalars():
    assert parse_set("plant.vehicle.mass_kg=1.5e3") == ("plant", "vehicle.mass_kg", 1500.0)
    assert parse_set("seq.mode=push") == ("seq", "mode", "push")
    assert parse_set("seq.on=true") == ("seq", "on", True)
    assert parse_set("seq.list=[1.0, 2.0]") == ("seq", "list", [1.0, 2.0])
    assert parse_set("n.expr=a=b") == ("n", "expr", "a=b")
    for bad in ("nodot=1", "n.k", ".k=1"):
        with pytest.raises(ParameterError):
            parse_set(bad)


def test_flatten_unflatten_roundtrip():
    tree = {"a": 1.0, "b": {"c": 2, "d": {"e": "x"}}}
    assert flatten(tree) == {"a": 1.0, "b.c": 2, "b.d.e": "x"}
    assert unflatten(flatten(tree)) == tree


def test_coerce_value_rules():
    assert coerce_value(1.0, 2) == 2.0 and isinstance(coerce_value(1.0, 2), float)
    assert coerce_value(1, 2) == 2
    assert coerce_value([1.0], [1, 2]) == [1.0, 2.0]
    for default, value in ((1, 2.5), (1.0, "x"), (True, 1), ("s", 1.0), ([1.0], 1.0),
                           (1.0, True), ([1.0], ["a"])):
        with pytest.raises(TypeError):
            coerce_value(default, value)


def test_declare_params_nested_defaults_and_overrides():
    g = LocalGraph(log_stream=None)
    n = g.create_node("n", parameters={"vehicle.mass_kg": (5000, "f.yaml")})
    vals = declare_params(n, {"tick_s": 0.05, "vehicle": {"mass_kg": 10922.0, "name": "v"},
                              "gains": (1.0, 2.0)})
    assert vals == {"tick_s": 0.05, "vehicle": {"mass_kg": 5000.0, "name": "v"},
                    "gains": [1.0, 2.0]}
    assert n.get_parameter("vehicle.mass_kg").value == 5000.0


def test_bad_files_are_one_line_errors(tmp_path):
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ParameterError) as ei:
        ParamSet().add_file(missing)
    assert "not found" in ei.value.line() and "\n" not in ei.value.line()
    broken = write(tmp_path, "broken.yaml", "plant:\n  ros__parameters: {a: 1\n")
    with pytest.raises(ParameterError) as ei:
        ParamSet().add_file(broken)
    assert "YAML syntax error" in ei.value.line() and "line " in ei.value.line()
    nosec = write(tmp_path, "nosec.yaml", "plant:\n  tick_s: 1.0\n")
    with pytest.raises(ParameterError) as ei:
        ParamSet().add_file(nosec)
    assert "ros__parameters" in ei.value.line()


# ------------------------------------------------------------------ the CLI error path

def test_wrong_type_in_params_file(tmp_path):
    f = write(tmp_path, "bad.yaml", "demo_gain:\n  ros__parameters:\n    gain: fast\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    line = assert_one_line_error(proc)
    assert line == (f"error: {f}: node 'demo_gain': key 'gain' = 'fast': "
                    "accepted a float, got a string")


def test_wrong_type_from_set():
    proc = cli("run", DEMO, "--set", "demo_source.tick_s=[1.0]", "--duration", "0.1")
    assert_one_line_error(proc, "--set", "node 'demo_source'", "key 'tick_s' = [1.0]",
                          "accepted a float, got a list")


def test_value_out_of_range_from_model_error(tmp_path):
    f = write(tmp_path, "neg.yaml", "demo_gain:\n  ros__parameters:\n    gain: -5.0\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    line = assert_one_line_error(proc)
    assert line == f"error: {f}: node 'demo_gain': key 'gain' = -5.0: accepted > 0 (dimensionless)"


def test_value_out_of_range_in_graph_params_names_that_file(tmp_path):
    """A bad value in the graph's own params file names that file (relative to the cwd)."""
    (tmp_path / "g.graph.yaml").write_text(
        "graph: g\nduration_s: 1.0\nnodes:\n"
        "  - {name: demo_source, executable: 'runtime_demo_nodes:DemoSourceNode', "
        "params: [p.yaml]}\n")
    write(tmp_path, "p.yaml", "demo_source:\n  ros__parameters:\n    tick_s: 0.0\n")
    proc = cli("run", "g.graph.yaml", cwd=tmp_path)
    line = assert_one_line_error(proc)
    assert line == "error: p.yaml: node 'demo_source': key 'tick_s' = 0.0: accepted > 0 s"


def test_unknown_key(tmp_path):
    f = write(tmp_path, "typo.yaml", "demo_gain:\n  ros__parameters:\n    gian: 2.0\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    assert_one_line_error(proc, str(f), "node 'demo_gain'", "key 'gian' = 2.0", "unknown key",
                          "did you mean 'gain'")


def test_unknown_nested_key_in_set():
    proc = cli("run", DEMO, "--set", "demo_gain.limits.middle=1.0", "--duration", "0.1")
    assert_one_line_error(proc, "--set", "key 'limits.middle'", "unknown key")


def test_missing_params_file(tmp_path):
    proc = cli("run", DEMO, "--params", tmp_path / "absent.yaml", "--duration", "0.1")
    assert_one_line_error(proc, "absent.yaml", "parameters file not found")


def test_yaml_syntax_error(tmp_path):
    f = write(tmp_path, "syntax.yaml", "demo_gain:\n  ros__parameters:\n    gain: [1.0\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    assert_one_line_error(proc, "syntax.yaml", "YAML syntax error", "line")


def test_section_for_a_node_not_in_the_graph(tmp_path):
    f = write(tmp_path, "other.yaml", "demo_gian:\n  ros__parameters:\n    gain: 2.0\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    assert_one_line_error(proc, "node 'demo_gian' is not in graph 'runtime_demo'")


def test_bad_graph_name_and_bad_graph_file(tmp_path):
    proc = cli("run", "no_such_twin")
    assert_one_line_error(proc, "unknown graph 'no_such_twin'")
    g = write(tmp_path, "bad.graph.yaml", "graph: x\nnodes:\n  - {name: a.b, executable: e}\n")
    proc = cli("run", g)
    assert_one_line_error(proc, "bad.graph.yaml", "accepted a ROS node name")
    g2 = write(tmp_path, "bad2.graph.yaml", "graph: x\nduration_s: 1.0\n"
               "nodes:\n  - {name: a, executable: no_such_executable}\n")
    proc = cli("run", g2)
    assert_one_line_error(proc, "unknown executable 'no_such_executable'")


@pytest.mark.parametrize("value", ["0", "-1.0", ".nan", ".inf"])
def test_a_graph_duration_that_is_no_positive_number_of_seconds_is_refused(tmp_path, value):
    """``duration_s`` is a number > 0 s: 0 (a run of no time) is refused like a negative one."""
    g = write(tmp_path, "dur.graph.yaml", f"graph: x\nduration_s: {value}\n"
              "nodes:\n  - {name: a, executable: no_such_executable}\n")
    proc = cli("run", g)
    assert_one_line_error(proc, "dur.graph.yaml", "'duration_s' = ", "accepted a number > 0 s")


def test_a_params_file_beside_the_graph_file_wins_over_a_shipped_one_of_that_name(tmp_path):
    """A graph's relative ``params`` entry is the file beside the graph file when there is one
    (a graph of one's own with its own porto_alegre.yaml); only a name with no such file beside
    it is the shipped config file of that name."""
    from twin_runtime.graph import config_dirs, load_graph
    own = write(tmp_path, "porto_alegre.yaml", "a:\n  ros__parameters: {x: 1.0}\n")
    g = write(tmp_path, "own.graph.yaml", "graph: x\nnodes:\n"
              "  - {name: a, executable: e, params: [porto_alegre.yaml]}\n")
    assert load_graph(g).nodes[0].params == [str(Path(own).resolve())]
    other = tmp_path / "sub"
    other.mkdir()
    g2 = write(other, "own.graph.yaml", "graph: x\nnodes:\n"
               "  - {name: a, executable: e, params: [porto_alegre.yaml]}\n")
    shipped = next(d / "porto_alegre.yaml" for d in config_dirs()
                   if (d / "porto_alegre.yaml").is_file())
    assert load_graph(g2).nodes[0].params == [str(shipped.resolve())]


# ------------------------------------------------------------------ wildcard (/**) sections

WILD = """
/**:
  ros__parameters: {shared: 1.0, both: 2.0}
plant:
  ros__parameters: {both: 3.0, own: 4.0}
"""


def test_for_node_marks_keys_only_wildcard_sections_set(tmp_path):
    from twin_runtime.params import ParamSource
    a = write(tmp_path, "a.yaml", WILD)
    b = write(tmp_path, "b.yaml", "/**:\n  ros__parameters: {both: 5.0}\n")
    ps = ParamSet().add_files([a, b]).add_set("/**.line.ppu_m=400.0")
    got = ps.for_node("plant")
    assert all(isinstance(src, ParamSource) for _, src in got.values())
    assert got["shared"] == (1.0, str(a)) and got["shared"][1].wildcard_only
    assert got["line.ppu_m"] == (400.0, "--set") and got["line.ppu_m"][1].wildcard_only
    value, src = got["both"]                 # the later /** wins the value ...
    assert (value, src) == (5.0, str(b))
    assert not src.wildcard_only and (src.own, src.own_value) == (str(a), 3.0)  # ... but it is own
    assert not got["own"][1].wildcard_only
    # what a summary hook gets: the /** sections only, nothing of plant's own section
    assert ps.wildcard() == {"shared": (1.0, str(a)), "both": (5.0, str(b)),
                             "line.ppu_m": (400.0, "--set")}


def test_unknown_key_check_skips_wildcard_keys_but_not_the_nodes_own(tmp_path):
    from twin_runtime.params import check_unknown_keys
    a = write(tmp_path, "a.yaml", WILD)
    b = write(tmp_path, "b.yaml", "/**:\n  ros__parameters: {both: 5.0}\n")
    ps = ParamSet().add_files([a, b])
    check_unknown_keys("plant", ps.for_node("plant"), ["own", "both"])   # 'shared' is /** only
    check_unknown_keys("other", ps.for_node("other"), [])                # every key is /** only
    with pytest.raises(ParameterError) as ei:                            # 'both' is in plant's own
        check_unknown_keys("plant", ps.for_node("plant"), ["own", "shared"])
    assert ei.value.line() == (f"error: {a}: node 'plant': key 'both' = 3.0: unknown key, "
                               "not declared by this node")
    ps.add_set("plant.extra=1.0")                                        # --set node.key: own too
    with pytest.raises(ParameterError) as ei:
        check_unknown_keys("plant", ps.for_node("plant"), ["own", "both"])
    assert ei.value.key == "extra" and ei.value.file == "--set"


def test_rclpy_backend_attribution_skips_wildcard_keys(tmp_path):
    """spin_node's unknown-key check: rclpy's overrides with our attribution's sources."""
    from twin_runtime.backends import rclpy_backend as rb
    from twin_runtime.params import check_unknown_keys
    f = write(tmp_path, "p.yaml", "/**:\n  ros__parameters: {line: {ppu_m: 400.0}}\n"
                                  "demo_gain:\n  ros__parameters: {gain: 2.0}\n")
    argv = ["prog", "--ros-args", "--params-file", str(f)]
    sources = rb.attribution(argv, "demo_gain")
    assert sources["line.ppu_m"][1].wildcard_only and not sources["gain"][1].wildcard_only
    check_unknown_keys("demo_gain", sources, ["gain"])                  # no error for line.ppu_m
    with pytest.raises(ParameterError):
        check_unknown_keys("demo_gain", sources, ["line.ppu_m"])        # gain is its own key


HOOK = '''
from twin_runtime.params import declare_params


class SharedHook:
    """Test summary hook: declares a key every demo node could share, and one of demo_gain's."""

    def __init__(self, node):
        self.values = declare_params(node, {"amplitude": 0.0, "gain": 1.0})

    def result(self):
        return {"hook": self.values}
'''


def _wild_build(tmp_path, monkeypatch, params_text, sets=()):
    from twin_runtime.graph import build_local
    write(tmp_path, "wild_hook.py", HOOK)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(HERE))
    write(tmp_path, "w.yaml", params_text)
    write(tmp_path, "w.graph.yaml",
          "graph: wild\nduration_s: 0.1\nsummary: 'wild_hook:SharedHook'\nnodes:\n"
          "  - {name: demo_source, executable: 'runtime_demo_nodes:DemoSourceNode', params: [w.yaml]}\n"
          "  - {name: demo_gain, executable: 'runtime_demo_nodes:DemoGainNode', params: [w.yaml]}\n"
          "  - {name: demo_sink, executable: 'runtime_demo_nodes:DemoSinkNode', params: [w.yaml]}\n")
    return build_local(str(tmp_path / "w.graph.yaml"), sets=list(sets), log_stream=open(os.devnull, "w"))


def test_a_wildcard_key_goes_to_the_nodes_that_declare_it_and_to_the_summary_hook(tmp_path,
                                                                                  monkeypatch):
    b = _wild_build(tmp_path, monkeypatch, "/**:\n  ros__parameters: {amplitude: 5.0}\n"
                                           "demo_gain:\n  ros__parameters: {gain: 3.0}\n")
    nodes = b.graph.nodes
    assert nodes["demo_source"].get_parameter("amplitude").value == 5.0
    assert not nodes["demo_gain"].has_parameter("amplitude")    # not declared: no error either
    assert not nodes["demo_sink"].has_parameter("amplitude")
    # the hook has the /** parameters and only those: amplitude, not demo_gain's gain
    assert b.summary_result() == {"hook": {"amplitude": 5.0, "gain": 1.0}}
    b = _wild_build(tmp_path, monkeypatch, "", sets=["/**.amplitude=6.0"])   # --set '/**.key=v'
    assert b.graph.nodes["demo_source"].get_parameter("amplitude").value == 6.0
    assert b.summary_result()["hook"]["amplitude"] == 6.0


def test_wildcard_key_no_node_declares_and_own_undeclared_key_are_errors(tmp_path, monkeypatch):
    with pytest.raises(ParameterError) as ei:
        _wild_build(tmp_path, monkeypatch, "/**:\n  ros__parameters: {amplitud: 5.0}\n")
    assert ei.value.line() == (f"error: {tmp_path / 'w.yaml'}: node '/**': key 'amplitud' = 5.0: "
                               "unknown key, declared by no node of graph 'wild'; "
                               "did you mean 'amplitude'?")
    with pytest.raises(ParameterError) as ei:      # demo_source declares it, demo_gain does not
        _wild_build(tmp_path, monkeypatch, "demo_gain:\n  ros__parameters: {amplitude: 5.0}\n")
    assert ei.value.node == "demo_gain" and ei.value.key == "amplitude"
    assert "not declared by this node" in ei.value.line()


def test_cli_wildcard_typo_is_one_line(tmp_path):
    f = write(tmp_path, "typo.yaml", "/**:\n  ros__parameters: {gian: 2.0}\n")
    proc = cli("run", DEMO, "--params", f, "--duration", "0.1")
    assert_one_line_error(proc, str(f), "node '/**'", "key 'gian' = 2.0",
                          "declared by no node of graph 'runtime_demo'", "did you mean 'gain'")


def test_flatten_specs_reads_the_ranges_and_units_of_dataclass_sections():
    from aeromovel_twin.model.params import AeromovelParams
    from twin_runtime.params import flatten, flatten_specs
    p = AeromovelParams()
    values, specs = flatten_specs({"plant": p, "tick_s": 0.05})
    assert values["plant.vehicle.mass_kg"] == p.vehicle.mass_kg
    assert values["tick_s"] == 0.05 and "tick_s" not in specs
    assert specs["plant.vehicle.mass_kg"]["unit"] == "kg"
    assert specs["plant.vehicle.mass_kg"]["lo"] == 0.0
    # the same leaves as the nested dict the dataclasses give
    assert flatten({"plant": p.to_dict()}) == {k: v for k, v in values.items() if k != "tick_s"}


def test_a_valid_but_implausible_value_runs_with_a_hint_naming_the_scale():
    """Tonnes typed as kg (10.9 for 10 900 kg) is inside the accepted range (> 0 kg): the run goes
    on, and the plant's log says which key, the typical range and the x 1000 that fits."""
    # the CLI in this process: the plant's log on its stderr
    r = run_cli("run", "aeromovel", "--duration", "0.2", "--set", "aeromovel_plant.vehicle.mass_kg=10.9")
    assert r.returncode == 0, r.stderr
    hints = [ln for ln in r.stderr.splitlines() if "hint:" in ln]
    assert len(hints) == 1, r.stderr
    assert ("[aeromovel_plant]: --set: hint: key 'vehicle.mass_kg' = 10.9 kg" in hints[0]
            and "(2000..30000 kg)" in hints[0] and "x 1000 gives 10900 kg" in hints[0])


def test_plausibility_hint_is_silent_inside_the_typical_range_and_finds_the_scale():
    from twin_spec import plausibility_hint
    md = {"unit": "Pa", "typical": (5.0e4, 1.1e5)}
    assert plausibility_hint("p", 101325.0, md) is None
    assert plausibility_hint("p", 5.0e4, md) is None                      # bounds included
    assert "x 1000 gives 101300 Pa" in plausibility_hint("p", 101.3, md)   # kPa typed as Pa
    assert "/ 100" not in plausibility_hint("p", 101.3, md)
    assert plausibility_hint("p", 3.0e7, md).endswith("(50000..110000 Pa)")  # no scale fits
    assert plausibility_hint("p", 1.0, {"unit": "Pa"}) is None            # no typical range


def test_a_params_file_rewritten_in_place_is_read_again_and_its_sections_are_fresh_copies(tmp_path):
    """load_params_file keeps parsed files (a sweep builds its graph per run): a file rewritten
    with content of the same length within the filesystem's timestamp resolution must still be
    read anew, and a caller changing the returned sections must not change the next call's."""
    from twin_runtime.params import load_params_file
    f = tmp_path / "p.yaml"
    f.write_text("n:\n  ros__parameters:\n    k: [1, 2]\n")
    first = load_params_file(f)
    assert first == [("n", {"k": [1, 2]})]
    first[0][1]["k"].append(3)
    assert load_params_file(f) == [("n", {"k": [1, 2]})]
    f.write_text("n:\n  ros__parameters:\n    k: [7, 2]\n")
    assert load_params_file(f) == [("n", {"k": [7, 2]})]


def test_a_section_under_any_namespace_selects_the_node_of_that_name(tmp_path):
    """A params file's '/**/name' section (ROS 2: the node 'name' in any namespace) sets the
    node's keys, beside its own '/name' section in file order; it does not select another node or
    a node whose name only ends in 'name'."""
    p = write(tmp_path, "ns.yaml", """
/**/plant:
  ros__parameters: {tick_s: 0.02, shared: 3}
/plant:
  ros__parameters: {tick_s: 0.05}
""")
    ps = ParamSet().add_file(p)
    got = ps.for_node("plant")
    assert got["tick_s"] == (0.05, str(p)) and got["shared"] == (3, str(p))
    assert ps.for_node("plant", "/line1")["shared"] == (3, str(p))
    assert ps.for_node("other") == {} and ps.for_node("myplant") == {}


def test_plausibility_hint_names_bar_cm2_and_rpm_only_for_their_units():
    """A bar typed for Pa (x 1e5), cm^2 for m^2 (/ 1e4) and rpm for rad/s (x pi/30) get their
    scale, each only for its own unit (a 10x slip of a value in m is not called rpm)."""
    from twin_spec import plausibility_hint
    bar = plausibility_hint("p_H", 1.01325, {"unit": "Pa abs", "typical": (2.0e4, 1.1e5)})
    assert bar.endswith("x 1e5 gives 101325 Pa abs: bar typed?")
    cm2 = plausibility_hint("S_C", 40.0, {"unit": "m^2", "typical": (1e-4, 1e-2)})
    assert cm2.endswith("/ 1e4 gives 0.004 m^2: cm^2 typed for m^2?")
    rpm = plausibility_hint("w", 1780.0, {"unit": "rad/s", "typical": (30.0, 600.0)})
    assert rpm.endswith(f"x pi/30 gives {1780.0 * math.pi / 30.0:g} rad/s: rpm typed for rad/s?")
    assert "rpm" not in plausibility_hint("y", 1780.0, {"unit": "m", "typical": (30.0, 600.0)})
    assert "bar" not in plausibility_hint("y", 1.01325, {"unit": "m", "typical": (2.0e4, 1.1e5)})


def test_the_antistall_twin_hints_at_a_piston_area_in_cm2_and_an_ambient_in_bar():
    """``--set antistall_plant.actuator.S_C=40`` (the paper's 40 cm^2 as m^2) and
    ``antistall_compressor.p_H=1.01325`` (bar) run, each with its one hint line."""
    r = run_cli("run", "antistall", "--duration", "0.05", "--set", "antistall_plant.actuator.S_C=40",
                "--set", "antistall_compressor.p_H=1.01325")
    assert r.returncode == 0, r.stderr
    hints = [ln for ln in r.stderr.splitlines() if "hint:" in ln]
    assert len(hints) == 2, r.stderr
    assert any("[antistall_plant]" in h and "'actuator.S_C' = 40 m^2" in h and "cm^2" in h for h in hints)
    assert any("[antistall_compressor]" in h and "'p_H' = 1.01325 Pa abs" in h and "bar" in h
               for h in hints)


@pytest.mark.parametrize("text", ["nan", "NaN", "-inf", "+Infinity"])
def test_nan_or_inf_as_plain_text_for_a_number_names_yamls_spelling(text):
    """``--set key=nan`` reaches the float key as the text 'nan' (YAML's NaN is .nan): the error
    says how YAML writes it; another text does not get that hint."""
    with pytest.raises(TypeError) as ei:
        coerce_value(1.0, text)
    assert str(ei.value) == ("a float, got a string (YAML writes NaN and infinity as .nan and "
                             ".inf)")
    with pytest.raises(TypeError) as ei:
        coerce_value(1.0, "nano")
    assert str(ei.value) == "a float, got a string"


def test_an_empty_params_file_runs_with_one_warning(tmp_path):
    """``--params`` of an empty file (or one of comments only) is valid YAML and sets nothing:
    the run goes on, and one warning line names the file."""
    for text in ("", "# nothing here\n"):
        f = write(tmp_path, "empty.yaml", text)
        r = run_cli("run", DEMO, "--params", f, "--duration", "0.1", "--quiet")
        assert r.returncode == 0, r.stderr
        assert [ln for ln in r.stderr.splitlines() if "warning" in ln] == [
            f"warning: --params {f}: the file has no parameters (empty, or comments only)"]


# ------------------------------------------------------------------ source labels (trial 3, 8)

class _RclpyLikeNode:
    """What declare_params reads of an rclpy.node.Node: ``_parameter_overrides`` (rcl's, without
    their source) and, when the backend gives it, its attribution of the ROS arguments."""

    def __init__(self, overrides, sources=None):
        import types
        self._parameter_overrides = {k: types.SimpleNamespace(value=v) for k, v in overrides.items()}
        if sources is not None:
            from twin_runtime.params.declare import RCLPY_SOURCES
            setattr(self, RCLPY_SOURCES, sources)
        self.lines = []
        self._params = {}

    def get_name(self):
        return "antistall_plant"

    def get_logger(self):
        import types
        return types.SimpleNamespace(warning=self.lines.append)

    def add_on_set_parameters_callback(self, callback):
        pass

    def declare_parameter(self, name, value, descriptor=None, ignore_override=False):
        import types
        self._params[name] = types.SimpleNamespace(value=value)
        return self._params[name]


def _hint_lines(node):
    from antistall_twin.model.params import AntistallParams
    declare_params(node, AntistallParams())
    return node.lines


def test_a_hint_names_its_values_source_with_the_one_label_of_that_source(tmp_path):
    """The hint line of an implausible value (S_C = 40 m^2, cm^2 typed) starts with the label of
    where the value came from, the label the error lines use: ``--set``, the file's path,
    ``--ros-args -p`` (the rclpy backend's attribution of a -p override), never ``None``; an rclpy
    node whose sources are not known says ``--ros-args``."""
    from twin_runtime.backends import rclpy_backend as rb
    from twin_runtime.params import ROS_ARGS, ROS_ARGS_P, SET_SOURCE
    hint = ("hint: key 'actuator.S_C' = 40 m^2 is outside what such a system has (0.0001..0.01 "
            "m^2); / 1e4 gives 0.004 m^2: cm^2 typed for m^2?")
    from antistall_twin.model.params import AntistallParams
    log = tmp_path / "log.txt"
    for source in (SET_SOURCE, str(tmp_path / "p.yaml")):
        with open(log, "w") as stream:
            g = LocalGraph(log_stream=stream)
            n = g.create_node("antistall_plant", parameters={"actuator.S_C": (40.0, source)})
            declare_params(n, AntistallParams())
        (line,) = [ln for ln in log.read_text().splitlines() if "hint:" in ln]
        assert line.endswith(f"[antistall_plant]: {source}: {hint}")
    argv = ["prog", "--ros-args", "-p", "actuator.S_C:=40.0"]
    sources = rb.attribution(argv, "antistall_plant")
    assert sources["actuator.S_C"] == (40.0, ROS_ARGS_P) and rb.ROS_ARGS_P == ROS_ARGS_P
    assert _hint_lines(_RclpyLikeNode({"actuator.S_C": 40.0}, sources)) == [f"{ROS_ARGS_P}: {hint}"]
    f = write(tmp_path, "p.yaml", "antistall_plant:\n  ros__parameters: {actuator: {S_C: 40.0}}\n")
    sources = rb.attribution(["prog", "--ros-args", "--params-file", str(f)], "antistall_plant")
    assert _hint_lines(_RclpyLikeNode({"actuator.S_C": 40.0}, sources)) == [f"{f}: {hint}"]
    assert _hint_lines(_RclpyLikeNode({"actuator.S_C": 40.0})) == [f"{ROS_ARGS}: {hint}"]
    # the error of a -p value names it with the same label
    err = rb.translate_parameter_exception(
        Exception("Invalid parameter value (40.0) for parameter. Reason: too big: actuator.S_C"),
        "antistall_plant", {"actuator.S_C": (40.0, ROS_ARGS_P)})
    assert err.line().startswith(f"error: {ROS_ARGS_P}: node 'antistall_plant': ")


def test_the_source_labels_are_one_table_and_shown_as_they_are():
    from twin_runtime.backends import local
    from twin_runtime.params import (API_SOURCE, BUILTIN_DEFAULT, ROS_ARGS, ROS_ARGS_P,
                                     SET_PARAMETER, SET_SOURCE, SOURCE_LABELS, VARY_SOURCE,
                                     display_path)
    assert SOURCE_LABELS == (SET_SOURCE, ROS_ARGS_P, ROS_ARGS, BUILTIN_DEFAULT, SET_PARAMETER,
                             VARY_SOURCE, API_SOURCE)
    g = local.LocalGraph(log_stream=None)     # the local backend's label of a value without one
    assert g.create_node("n", parameters={"k": 1.0})._overrides["k"] == (1.0, API_SOURCE)
    assert len(set(SOURCE_LABELS)) == len(SOURCE_LABELS)
    assert [display_path(s) for s in SOURCE_LABELS] == list(SOURCE_LABELS)   # no path made of one


# ------------------------------------------------------------------ cross-field refusals (trial 3, 9)

def _valve_error(**values):
    from antistall_twin.model.valve import ValveParams
    with pytest.raises(ParameterError) as e:
        ValveParams.from_dict(values)
    return e.value


def test_a_cross_field_refusal_names_the_key_the_user_set_with_its_source():
    """y_full > y_crack: with only valve.y_crack set, the line names valve.y_crack, its value and
    its source, bounded by y_full's value; with both set, the command line's key (a file's when
    both come from files) with its own source; with none, the check's own key, a built-in
    default."""
    from twin_runtime.params import BUILTIN_DEFAULT, ROS_ARGS_P, model_error_to_parameter_error
    exc = _valve_error(y_crack=2.0)
    place = lambda ov: model_error_to_parameter_error(exc, "antistall_valve", ov).line()  # noqa: E731
    assert place({"valve.y_crack": (2.0, ROS_ARGS_P)}) == (
        "error: --ros-args -p: node 'antistall_valve': key 'valve.y_crack' = 2.0: accepted < "
        "valve.y_full = 0.009 m")
    assert place({"valve.y_crack": (2.0, "--set"), "valve.y_full": (0.009, "cfg.yaml")}) == (
        "error: --set: node 'antistall_valve': key 'valve.y_crack' = 2.0: accepted < "
        "valve.y_full = 0.009 m")
    assert place({"valve.y_crack": (2.0, "a.yaml"), "valve.y_full": (0.009, "b.yaml")}) == (
        "error: b.yaml: node 'antistall_valve': key 'valve.y_full' = 0.009: accepted > "
        "valve.y_crack = 2 m")
    assert place({}).startswith(f"error: {BUILTIN_DEFAULT}: node 'antistall_valve': key 'valve.y_full'")


def test_the_key_set_in_a_cross_field_refusal_carries_its_own_plausibility_hint():
    """p2_0 > pH_0 with only pH_0 set to 6e6 Pa (x 100 too big): the line names pH_0 with pH_0's
    typical-range hint, not p2_0's."""
    from antistall_twin.model.params import AntistallParams
    from twin_runtime.params import SET_SOURCE, model_error_to_parameter_error
    with pytest.raises(ParameterError) as e:
        AntistallParams(pH_0=6.0e6)
    line = model_error_to_parameter_error(e.value, "antistall_plant",
                                          {"operating_point.pH_0": (6.0e6, SET_SOURCE)}).line()
    assert line == ("error: --set: node 'antistall_plant': key 'operating_point.pH_0' = 6000000.0: "
                    "accepted < operating_point.p2_0 = 500000 Pa abs (hint: key "
                    "'operating_point.pH_0' = 6e+06 Pa abs is outside what such a system has "
                    "(20000..110000 Pa abs); / 100 gives 60000 Pa abs: a percentage typed for a "
                    "fraction, or cm for m?)")


@pytest.mark.parametrize("build,key,other,bound", [
    ("valve", "valve.y_full", "valve.y_crack", "< valve.y_full = 0.009 m"),
    ("antistall", "operating_point.p2_0", "operating_point.pH_0",
     "< operating_point.p2_0 = 500000 Pa abs"),
    ("actuators", "actuators.valve_transition", "actuators.valve_deadband",
     "> actuators.valve_transition = 0.001 (a deadband narrower than its edges is no deadband)"),
    ("sensors", "speed_window_s", "sample_period_s", "a whole fraction of speed_window_s = 0.2 s"),
    ("plant_node", "aux_publish_period_s", "tick_s", "a whole fraction of aux_publish_period_s = 0.2 s"),
])
def test_every_cross_field_check_of_two_keys_can_name_either(build, key, other, bound):
    """Each two-key check of the models and nodes in twin_spec form (control/'s are the lead's):
    its error names ``key``, and ``.other`` the same refusal from the other key."""
    from aeromovel_twin.model.params import ActuatorParams
    from aeromovel_twin.model.sensors import SensorParams
    from aeromovel_twin.nodes.plant import PlantNodeParams
    from antistall_twin.model.params import AntistallParams
    from antistall_twin.model.valve import ValveParams
    bad = {"valve": lambda: ValveParams(y_crack=2.0), "antistall": lambda: AntistallParams(pH_0=6e5),
           "actuators": lambda: ActuatorParams(valve_deadband=0.0005),
           "sensors": lambda: SensorParams(sample_period_s=0.03),
           "plant_node": lambda: PlantNodeParams(tick_s=0.03)}[build]
    with pytest.raises(ParameterError) as e:
        bad()
    assert e.value.key == key and e.value.other.key == other
    assert e.value.other.accepted.startswith(bound)
