"""package.xml (catkin_pkg) names every dependency the code imports; the launch files' plan."""
import ast
import sys
import types
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HERE = Path(__file__).resolve().parent

# top-level import name -> the package.xml key that provides it
MODULE_TO_KEY = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "numba": "python3-numba",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mcap": "mcap-ros2-support",          # no rosdep key of its own; mcap-ros2-support needs it
    "mcap_ros2": "mcap-ros2-support",
    "control": "python-control-pip",
    "rclpy": "rclpy",
    "std_msgs": "std_msgs",
    "rosgraph_msgs": "rosgraph_msgs",
    "builtin_interfaces": "builtin_interfaces",
    "rcl_interfaces": "rcl_interfaces",
    "launch": "launch",
    "launch_ros": "launch_ros",
    "ament_index_python": "ament_index_python",
    "pytest": "python3-pytest",
    "rosbags": "python3-rosbags-pip",
    "catkin_pkg": "python3-catkin-pkg",
    "hypothesis": "python3-hypothesis",
    "websockets": "python3-websockets",
}
OWN = {"twin_runtime", "twin_numerics", "twin_spec", "aeromovel_twin", "antistall_twin"}
# packaging only (setup.py): colcon/ament_python provide it, no exec dependency
BUILD_ONLY = {"setuptools"}
# optional: imported lazily by one feature, installed with a pip extra of setup.py (not package.xml)
OPTIONAL_EXTRAS = {"distributed": "sweep", "pyarrow": "sweep", "foxglove": "views",
                   "playwright": "browser-test"}


def python_files():
    # mutants/: the copy mutmut (benchmarks/mutation.py) works in, not part of the package
    skip = {".git", "build", "install", "log", ".venv", "venv", "__pycache__", "mutants"}
    for p in ROOT.rglob("*.py"):
        rel = p.relative_to(ROOT)
        if any(part in skip or part.endswith(".egg-info") for part in rel.parts):
            continue
        yield p


def imported_top_modules(path):
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name.split(".")[0], node.lineno
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module.split(".")[0], node.lineno


def local_test_modules():
    return {p.stem for p in HERE.glob("*.py")}


def local_benchmark_modules():
    return {p.stem for p in (ROOT / "benchmarks").glob("*.py")}


def test_package_xml_parses_with_catkin_pkg():
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    pkg = catkin_pkg.parse_package(str(ROOT / "package.xml"))
    assert pkg.package_format == 3
    assert pkg.name == "pneumatic_twins"
    assert pkg.get_build_type() == "ament_python"
    exec_deps = {d.name for d in pkg.exec_depends}
    for key in ("rclpy", "std_msgs", "rosgraph_msgs", "launch", "launch_ros",
                "ament_index_python", "python3-numpy", "python3-scipy", "python3-yaml",
                "python3-matplotlib"):
        assert key in exec_deps, key
    assert "python3-pytest" in {d.name for d in pkg.test_depends}


def test_every_third_party_import_is_a_declared_dependency():
    catkin_pkg = pytest.importorskip("catkin_pkg.package")
    pkg = catkin_pkg.parse_package(str(ROOT / "package.xml"))
    exec_deps = {d.name for d in pkg.exec_depends}
    test_deps = {d.name for d in pkg.test_depends} | exec_deps
    stdlib = set(sys.stdlib_module_names)
    tests_local = local_test_modules()
    problems = []
    for path in python_files():
        rel = path.relative_to(ROOT)
        in_tests = rel.parts[0] in ("test", "benchmarks")
        for mod, line in imported_top_modules(path):
            if mod in stdlib or mod in OWN or mod == "__future__":
                continue
            if rel.parts[0] == "test" and mod in tests_local:
                continue
            if rel.parts[0] == "benchmarks" and mod in local_benchmark_modules() | tests_local:
                continue      # a sibling module (benchmarks/_machine.py) or a test helper
            if rel.name == "setup.py" and mod in BUILD_ONLY:
                continue
            if mod in OPTIONAL_EXTRAS:
                extra = OPTIONAL_EXTRAS[mod]
                line_of_extra = [t for t in (ROOT / "setup.py").read_text().splitlines()
                                 if f'"{extra}":' in t]
                if not any(mod in t or (mod == "distributed" and "dask[distributed]" in t)
                           for t in line_of_extra):
                    problems.append(f"{rel}:{line}: import {mod}: not in setup.py extra '{extra}'")
                continue
            key = MODULE_TO_KEY.get(mod)
            if key is None:
                problems.append(f"{rel}:{line}: import {mod}: no package.xml key known for it "
                                f"(add it to package.xml and to MODULE_TO_KEY)")
            elif key not in (test_deps if in_tests else exec_deps):
                kind = "test_depend" if in_tests else "exec_depend"
                problems.append(f"{rel}:{line}: import {mod}: {key} is not a {kind}")
    assert not problems, "\n".join(problems)


# ------------------------------------------------------------------ launch files

def test_launch_plan_of_demo_graph():
    from twin_runtime.graph import load_graph
    from twin_runtime.launch_support import launch_plan
    spec = load_graph(str(HERE / "data" / "demo.graph.yaml"))
    # the demo graph uses module:Class executables, which ros2 launch cannot start
    with pytest.raises(ValueError):
        launch_plan(spec)
    for n in spec.nodes:
        n.executable = n.name
    plan = launch_plan(spec, real_time_factor="RTF")
    assert [p["name"] for p in plan] == ["demo_source", "demo_gain", "demo_sink"]
    src, gain, sink = plan
    params_file = str((HERE / "data" / "demo.yaml").resolve())
    assert src["parameters"] == [params_file, {"use_sim_time": False, "real_time_factor": "RTF",
                                               "duration_s": spec.duration_s}]
    assert launch_plan(spec, duration_s=0)[0]["parameters"][1]["duration_s"] == 0.0   # runs on
    assert gain["parameters"] == [params_file, {"use_sim_time": True}]
    assert gain["remappings"] == [("/scaled", "/demo/scaled")]
    assert all(p["package"] == "pneumatic_twins" for p in plan)


def _fake_launch_modules(monkeypatch):
    """Stand-ins with the real constructors' keyword names (launch, launch_ros, Jazzy)."""
    made = []

    class Rec:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs
            made.append(self)

    class Node(Rec):
        def __init__(self, *, executable, package=None, name=None, namespace=None,
                     exec_name=None, parameters=None, remappings=None, ros_arguments=None,
                     arguments=None, **kwargs):
            super().__init__(executable=executable, package=package, name=name,
                             parameters=parameters, remappings=remappings,
                             arguments=arguments, ros_arguments=ros_arguments, **kwargs)

    class ParameterValue(Rec):
        def __init__(self, value, *, value_type=None):
            super().__init__(value, value_type=value_type)

    class DeclareLaunchArgument(Rec):
        def __init__(self, name, *, default_value=None, description=None, choices=None,
                     **kwargs):
            super().__init__(name, default_value=default_value, description=description)

    class OpaqueFunction(Rec):
        def __init__(self, *, function, args=None, kwargs=None):
            super().__init__(function=function)

    class OnProcessExit(Rec):
        def __init__(self, *, target_action=None, on_exit=None, **kwargs):
            super().__init__(target_action=target_action, on_exit=on_exit)

    class RegisterEventHandler(Rec):
        def __init__(self, event_handler, **kwargs):
            super().__init__(event_handler)

    class EmitEvent(Rec):
        def __init__(self, *, event, **kwargs):
            super().__init__(event=event)

    class Shutdown(Rec):
        def __init__(self, *, reason="reason not given", **kwargs):
            super().__init__(reason=reason)

    class AppendEnvironmentVariable(Rec):
        def __init__(self, name, value, prepend=False, separator=":", **kwargs):
            super().__init__(name, value, prepend=prepend, separator=separator)

    mods = {
        "launch": types.SimpleNamespace(LaunchDescription=Rec),
        "launch.actions": types.SimpleNamespace(DeclareLaunchArgument=DeclareLaunchArgument,
                                                OpaqueFunction=OpaqueFunction,
                                                RegisterEventHandler=RegisterEventHandler,
                                                EmitEvent=EmitEvent,
                                                AppendEnvironmentVariable=AppendEnvironmentVariable),
        "launch.event_handlers": types.SimpleNamespace(OnProcessExit=OnProcessExit),
        "launch.events": types.SimpleNamespace(Shutdown=Shutdown),
        "launch_ros": types.SimpleNamespace(),
        "launch_ros.actions": types.SimpleNamespace(Node=Node),
        "launch_ros.parameter_descriptions": types.SimpleNamespace(ParameterValue=ParameterValue),
    }
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)
    return made


def _context(arguments):
    """A launch context as the OpaqueFunction gets it: the launch arguments given."""
    return types.SimpleNamespace(launch_configurations=dict(arguments))


def test_launch_description_uses_launch_ros_api(monkeypatch, tmp_path):
    from twin_runtime.launch_support import twin_launch_description
    _fake_launch_modules(monkeypatch)
    g = tmp_path / "t.graph.yaml"
    (tmp_path / "p.yaml").write_text("plant:\n  ros__parameters: {tick_s: 0.05}\n")
    g.write_text("graph: t\nnodes:\n"
                 "  - {name: plant, executable: t_plant, params: [p.yaml]}\n"
                 "  - {name: ctl, executable: t_ctl, remaps: {/a: /b}}\n")
    ld = twin_launch_description("t", graph_file=str(g))
    (arg, lockstep_arg, record_arg, composed_arg, duration_arg, failure_arg, without_arg,
     linger, opaque) = ld.args[0]
    # Cyclone DDS's writer linger bounded, first in CYCLONEDDS_URI: the user's own comes after
    assert linger.args[0] == "CYCLONEDDS_URI" and "<WriterLingerDuration>100 ms<" in linger.args[1]
    assert linger.kwargs == {"prepend": True, "separator": ","}
    assert failure_arg.args == ("node_failure",) and failure_arg.kwargs["default_value"] == "end"
    assert without_arg.args == ("without",) and without_arg.kwargs["default_value"] == ""
    assert composed_arg.args == ("composed",) and composed_arg.kwargs["default_value"] == "false"
    assert record_arg.args == ("record",) and record_arg.kwargs["default_value"] == ""
    assert duration_arg.args == ("duration",) and duration_arg.kwargs["default_value"] == ""
    assert arg.args == ("real_time_factor",) and arg.kwargs["default_value"] == "1.0"
    assert lockstep_arg.args == ("lockstep",) and lockstep_arg.kwargs["default_value"] == "true"
    # the nodes are made once the launch arguments are known (OpaqueFunction)
    plant, ctl, on_plant, on_ctl = opaque.kwargs["function"](_context(
        {"real_time_factor": "10", "lockstep": "true", "record": "", "duration": "12.5",
         "composed": "false"}))
    # the clock source's exit (at the duration) ends the launch; another node's exit 0 does not,
    # a non-zero one does (launch_support.node_exit_ends_launch)
    handler = on_plant.args[0]
    assert handler.kwargs["target_action"] is plant
    running = types.SimpleNamespace(is_shutdown=False)
    ended = handler.kwargs["on_exit"](types.SimpleNamespace(returncode=0), running)
    assert ended[0].kwargs["event"].args == ()
    assert on_ctl.args[0].kwargs["target_action"] is ctl
    assert on_ctl.args[0].kwargs["on_exit"](types.SimpleNamespace(returncode=0), running) is None
    with pytest.raises(RuntimeError, match="node 'ctl' exited with status 2"):
        on_ctl.args[0].kwargs["on_exit"](types.SimpleNamespace(returncode=2), running)
    assert plant.kwargs["package"] == "pneumatic_twins"
    assert plant.kwargs["executable"] == "t_plant" and plant.kwargs["name"] == "plant"
    p_file, p_dict = plant.kwargs["parameters"]
    assert p_file == str((tmp_path / "p.yaml").resolve())
    assert p_dict == {"use_sim_time": False, "real_time_factor": 10.0,   # no participant declared
                      "duration_s": 12.5}
    assert ctl.kwargs["parameters"] == [{"use_sim_time": True}]
    assert ctl.kwargs["remappings"] == [("/a", "/b")]
    # without:=ctl: the plant alone (and its exit handler)
    only = opaque.kwargs["function"](_context({"without": "ctl"}))
    assert [a.kwargs["name"] for a in only if "name" in a.kwargs] == ["plant"] and len(only) == 2
    g.write_text("graph: t\nnodes:\n"
                 "  - {name: plant, executable: t_plant, params: [p.yaml]}\n"
                 "  - {name: a, executable: t_a, lockstep: true}\n"
                 "  - {name: b, executable: t_b, lockstep: true}\n")
    ld = twin_launch_description("t", graph_file=str(g))
    fn = ld.args[0][-1].kwargs["function"]
    plant, a, b, *_ = fn(_context({"real_time_factor": "0", "lockstep": "true", "record": "",
                                   "duration": "0", "composed": "false"}))
    assert plant.kwargs["parameters"][1] == {"use_sim_time": False, "real_time_factor": 0.0,
                                             "duration_s": 0.0,
                                             "lockstep_role": "clock", "lockstep_peers": "a,b"}
    assert a.kwargs["parameters"] == [{"use_sim_time": True, "lockstep_role": "participant",
                                       "lockstep_peers": "", "duration_s": 0.0}]
    assert b.kwargs["parameters"][0]["lockstep_peers"] == "a"
    plant, a, b, *_ = fn(_context({"real_time_factor": "1", "lockstep": "false", "record": "",
                                   "duration": "", "composed": "false"}))
    assert "lockstep_role" not in plant.kwargs["parameters"][1]
    assert plant.kwargs["parameters"][1]["duration_s"] == 0.0     # the graph has none: runs on
    assert a.kwargs["parameters"] == [{"use_sim_time": True}]
    with pytest.raises(ValueError, match="lockstep"):
        fn(_context({"real_time_factor": "1", "lockstep": "maybe", "record": "", "duration": "",
                     "composed": "false"}))
    with pytest.raises(ValueError, match=r"duration:='-3': accepted a number .* >= 0"):
        fn(_context({"real_time_factor": "1", "lockstep": "true", "record": "", "duration": "-3",
                     "composed": "false"}))
    # composed:=true: one process, every node's own parameters under its name, remaps made
    # node-specific; the launch still ends with it
    import yaml
    (only, on_end) = fn(_context({"real_time_factor": "0", "lockstep": "true", "record": "",
                                  "duration": "5", "composed": "true"}))
    assert only.kwargs["executable"] == "composed_graph"
    assert only.kwargs["name"] is None          # a name would rename every node of the process
    assert only.kwargs["arguments"] == ["--nodes", "plant=t_plant,a=t_a,b=t_b"]
    assert on_end.args[0].kwargs["target_action"] is only
    *files, own = only.kwargs["parameters"]
    assert files == [str((tmp_path / "p.yaml").resolve())]
    sections = yaml.safe_load(open(own))
    assert sections["a"]["ros__parameters"] == {"use_sim_time": True,
                                                "lockstep_role": "participant",
                                                "lockstep_peers": "", "duration_s": 5.0,
                                                "lockstep_composed": True}
    assert sections["plant"]["ros__parameters"]["duration_s"] == 5.0


def test_launch_files_are_shims():
    for twin in ("aeromovel", "antistall"):
        text = (ROOT / "launch" / f"{twin}.launch.py").read_text()
        tree = ast.parse(text)
        funcs = [n.name for n in tree.body if isinstance(n, ast.FunctionDef)]
        assert funcs == ["generate_launch_description"]
        assert f'twin_launch_description("{twin}")' in text


def test_shipped_twin_graphs_launch_plans():
    """Each config/<twin>.graph.yaml: executables are setup.py NODES, one clock source, and a
    launch file exists for it."""
    from twin_runtime.graph import load_graph, node_entry_points
    from twin_runtime.launch_support import launch_plan
    graphs = sorted((ROOT / "config").glob("*.graph.yaml"))
    if not graphs:
        pytest.skip("no twin graph files yet")
    eps = node_entry_points()
    for g in graphs:
        spec = load_graph(str(g))
        plan = launch_plan(spec)
        assert all(p["executable"] in eps for p in plan), g.name
        clock = [p["name"] for p in plan if p["parameters"][-1]["use_sim_time"] is False]
        assert len(clock) == 1, (g.name, clock)
        assert "real_time_factor" in plan[[p["name"] for p in plan].index(clock[0])]["parameters"][-1]
        assert (ROOT / "launch" / f"{spec.name}.launch.py").is_file(), spec.name


def test_launch_plan_recorder_is_the_last_lockstep_participant():
    """record:=DIR adds the project's recorder node; in lockstep the clock source waits for it
    and it comes after every participant of the graph file (it stamps what they published)."""
    from twin_runtime.graph import load_graph
    from twin_runtime.launch_support import launch_plan, graph_topics
    spec = load_graph("aeromovel")
    topics = graph_topics(spec)
    assert "/clock=rosgraph_msgs/msg/Clock" in topics
    assert "/aeromovel/trip/phase=std_msgs/msg/String" in topics
    plan = launch_plan(spec, 0.0, lockstep=True, record="/tmp/x", record_topics=topics)
    assert [p["name"] for p in plan] == ["aeromovel_plant", "aeromovel_sensors",
                                        "aeromovel_trip_sequencer", "recorder"]
    assert plan[0]["parameters"][-1]["lockstep_peers"] == \
        "aeromovel_sensors,aeromovel_trip_sequencer,recorder"
    rec = plan[-1]
    assert rec["executable"] == "recorder" and rec["parameters"][0]["bag"] == "/tmp/x"
    assert rec["parameters"][0]["lockstep_peers"] == "aeromovel_sensors,aeromovel_trip_sequencer"
    assert rec["parameters"][0]["topics"] == topics
    assert "recorder" not in [p["name"] for p in launch_plan(spec, 1.0, lockstep=True)]


def test_each_lockstep_participant_waits_for_the_participants_before_it_and_not_itself():
    """In lockstep a participant's ``lockstep_peers`` are the participants ahead of it in the
    graph file (it acts after them within a tick): the first none, the next the first, the
    recorder every one of the graph's; never the node itself."""
    from twin_runtime.graph import load_graph
    from twin_runtime.launch_support import launch_plan
    spec = load_graph("aeromovel")
    plan = launch_plan(spec, 0.0, lockstep=True, record="/tmp/x", record_topics=[])
    peers = {e["name"]: e["parameters"][-1].get("lockstep_peers") for e in plan}
    assert peers["aeromovel_sensors"] == ""
    assert peers["aeromovel_trip_sequencer"] == "aeromovel_sensors"
    assert peers["recorder"] == "aeromovel_sensors,aeromovel_trip_sequencer"
    for name, text in peers.items():
        assert name not in text.split(","), name


def test_every_input_nothing_in_the_graph_publishes_is_marked_lockstep_optional():
    """The lockstep start waits for the publishers of a node's inputs; an input no node of the
    graph publishes (re-arm, stop requests: an operator's) would hold it until the timeout, so the
    graph file marks it ``lockstep_optional`` and the launch plan passes it to that node. Checked
    against the graph built on the local backend (who publishes and subscribes what)."""
    from twin_runtime.graph import build_local, load_graph
    from twin_runtime.launch_support import launch_plan
    for g in sorted((ROOT / "config").glob("*.graph.yaml")):
        spec = load_graph(str(g))
        built = build_local(spec, with_summary=False)
        unpublished = {name for name, t in built.graph.topics.items()
                       if t.n_publishers == 0 and t.n_subscribers}
        marked = {t for n in spec.nodes for t in n.lockstep_optional}
        assert marked == unpublished, g.name
        plan = {p["name"]: p["parameters"][-1] for p in launch_plan(spec, 0.0, lockstep=True)}
        for n in spec.nodes:
            assert plan[n.name].get("lockstep_optional", "") == ",".join(n.lockstep_optional)


def test_lockstep_optional_must_be_topic_names(tmp_path):
    from twin_runtime.graph import load_graph
    from twin_runtime.params import GraphError
    g = tmp_path / "t.graph.yaml"
    g.write_text("graph: t\nnodes:\n"
                 "  - {name: plant, executable: t_plant, lockstep_optional: [rearm]}\n")
    with pytest.raises(GraphError, match="'lockstep_optional' must be a list of absolute topic"):
        load_graph(str(g))
