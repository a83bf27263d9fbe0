"""Shared logic of ``launch/<twin>.launch.py``: one ``launch_ros.actions.Node`` per graph-file node.

The launch files are shims::

    from twin_runtime.launch_support import twin_launch_description
    def generate_launch_description():
        return twin_launch_description("aeromovel")

They read the same graph file as ``pneumatic-twins run`` (from the installed share directory found
with ``ament_index_python``), so both launchers start the same nodes with the same parameters:
``parameters=[<params files>..., {'use_sim_time': True}]`` for every node, except the clock source
(the plant, which publishes ``/clock``): ``{'use_sim_time': False, 'real_time_factor': <launch
argument>}`` so that its timer paces the run in wall time (docs/architecture.md, "Time").

``launch_plan(spec)`` is the same description as plain data, testable without ROS.
"""
from __future__ import annotations

import os
from typing import Any, Dict, List, Optional

from .graph import GraphSpec, load_graph

PACKAGE = "pneumatic_twins"
RTF_ARGUMENT = "real_time_factor"
RTF_DEFAULT = "1.0"


def share_graph_file(twin: str) -> str:
    """``<share>/pneumatic_twins/config/<twin>.graph.yaml`` via ament_index (installed package)."""
    from ament_index_python.packages import get_package_share_directory
    return os.path.join(get_package_share_directory(PACKAGE), "config", f"{twin}.graph.yaml")


def launch_plan(spec: GraphSpec, real_time_factor: Any = RTF_DEFAULT,
                lockstep: bool = False, record: str = "",
                record_topics: Optional[List[str]] = None,
                record_info: Optional[Dict[str, str]] = None,
                duration_s: Optional[float] = None) -> List[Dict[str, Any]]:
    """[{package, executable, name, parameters, remappings}] for each node of the graph.

    ``duration_s``: the clock source ends the run after the tick that reaches it (its process
    exits 0, and the launch file ends the launch with it); None: the graph's ``duration_s``;
    0: runs on. The lockstep participants get it too (after the last tick the others ending is
    no departure to warn about).

    ``lockstep``: the clock source gets ``lockstep_role: clock`` and ``lockstep_peers`` (every
    node the graph file marks ``lockstep: true``, in file order); each participant gets
    ``lockstep_role: participant`` and, as ``lockstep_peers``, the participants before it
    (twin_runtime.clock). Peers are a comma-separated string ('' for none). A node's
    ``lockstep_optional`` topics (graph file) are given to it as ``lockstep_optional``: inputs
    that do not hold the start.

    ``record``: a bag directory: the ``recorder`` node (twin_runtime.bag.recorder_node) is added, last,
    recording ``record_topics`` (``name=type`` strings); in lockstep it is the last participant.
    ``record_info``: the bag's ``custom_data`` (:func:`graph_run_info`), given to the recorder as
    its ``custom_data`` parameter (``key=value`` strings)."""
    participants = [n.name for n in spec.nodes if n.lockstep and not n.clock_source]
    if duration_s is None:
        duration_s = spec.duration_s or 0.0
    if record:
        participants.append(RECORDER_NAME)
    plan = []
    for n in spec.nodes:
        if ":" in n.executable:
            raise ValueError(f"node '{n.name}': executable '{n.executable}' is a module:Class, "
                             "which ros2 launch cannot start (use a setup.py NODES name)")
        if n.clock_source:
            extra = {"use_sim_time": False, RTF_ARGUMENT: real_time_factor,
                     "duration_s": float(duration_s)}
            if lockstep and participants:
                extra.update({"lockstep_role": "clock", "lockstep_peers": ",".join(participants)})
        else:
            extra = {"use_sim_time": True}
            if lockstep and n.name in participants:
                before = participants[:participants.index(n.name)]
                extra.update({"lockstep_role": "participant", "lockstep_peers": ",".join(before),
                              "duration_s": float(duration_s)})
        if lockstep and n.lockstep_optional:
            extra["lockstep_optional"] = ",".join(n.lockstep_optional)
        plan.append({
            "package": PACKAGE,
            "executable": n.executable,
            "name": n.name,
            "parameters": list(n.params) + [extra],
            "remappings": list(n.remaps.items()),
        })
    if record:
        extra = {"use_sim_time": True, "bag": record, "topics": list(record_topics or [""])}
        if record_info:
            extra["custom_data"] = [f"{k}={v}" for k, v in record_info.items()]
        if lockstep:
            extra.update({"lockstep_role": "participant",
                          "lockstep_peers": ",".join(participants[:-1]),
                          "duration_s": float(duration_s)})
        plan.append({"package": PACKAGE, "executable": "recorder", "name": RECORDER_NAME,
                     "parameters": [extra], "remappings": []})
    return plan


RECORDER_NAME = "recorder"
RECORD_ARGUMENT = "record"


def graph_topics(spec: GraphSpec, built=None) -> List[str]:
    """``name=type`` of every topic the graph publishes, as ``pneumatic-twins run --record`` records
    them (the graph built on the local backend, nothing run)."""
    from .graph import build_local
    from .msg import type_name
    built = built if built is not None else build_local(spec, with_summary=False)
    return [f"{n}={type_name(t.msg_type)}" for n, t in sorted(built.graph.topics.items())
            if t.n_publishers]


def graph_run_info(spec: GraphSpec):
    """``(topics, custom_data)`` for the recorder node: the topics (:func:`graph_topics`) and the
    bag's ``custom_data`` (``twin_runtime.bag.runinfo``: every node's parameters resolved from the
    graph's params files and the defaults, as the launched nodes get them, and the graph), from one
    build of the graph on the local backend (nothing run)."""
    from .bag.runinfo import custom_data_for
    from .graph import build_local
    built = build_local(spec, with_summary=False)
    return graph_topics(spec, built), custom_data_for(built)


LOCKSTEP_ARGUMENT = "lockstep"
LOCKSTEP_DEFAULT = "true"


def _truthy(text: str, argument: str = "lockstep") -> bool:
    t = str(text).strip().lower()
    if t in ("true", "1", "yes", "on"):
        return True
    if t in ("false", "0", "no", "off"):
        return False
    raise ValueError(f"launch argument {argument}:={text!r}: accepted true or false")


COMPOSED_ARGUMENT = "composed"


def composed_plan(plan: List[Dict[str, Any]], lockstep: bool) -> Dict[str, Any]:
    """The plan of :func:`launch_plan` as one process (``composed:=true``): the executable
    ``composed_graph`` with ``--nodes name=executable,...`` (graph order), every params file of
    the plan once (each node reads its own sections and the ``/**`` ones), and one generated
    params file holding each node's own launch parameters under its name (launch_ros would give
    a dict to every node of the process, as ``/**``); remappings made node-specific
    (``-r node:from:=to``). Lockstep: every node gets ``lockstep_composed: true`` (the backend
    schedules the ticks in process, twin_runtime.clock.run_composed)."""
    import tempfile
    import yaml
    from .backends.rclpy_backend import COMPOSED_EXECUTABLE
    files: List[str] = []
    sections: Dict[str, Any] = {}
    ros_arguments: List[str] = []
    for e in plan:
        own: Dict[str, Any] = {}
        for p in e["parameters"]:
            if isinstance(p, dict):
                own.update(p)
            elif p not in files:
                files.append(p)
        if lockstep and "lockstep_role" in own:
            own["lockstep_composed"] = True
        sections[e["name"]] = {"ros__parameters": own}
        for old, new in e["remappings"]:
            ros_arguments += ["-r", f"{e['name']}:{old}:={new}"]
    fd, path = tempfile.mkstemp(prefix="pneumatic_twins_composed_", suffix=".yaml")
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        yaml.safe_dump(sections, f, sort_keys=False)
    return {"executable": COMPOSED_EXECUTABLE,
            "arguments": ["--nodes", ",".join(f"{e['name']}={e['executable']}" for e in plan)],
            "parameters": files + [path], "ros_arguments": ros_arguments, "file": path}


#: how long a reliable writer being deleted waits for its readers' acknowledgements (Cyclone DDS
#: ``Internal/WriterLingerDuration``, default 1 s) [s]. A reader killed with SIGKILL (the
#: recorder) never acknowledges: each of a node's publishers to it waited the full linger in
#: destroy_node, one after the other (the Aeromovel plant's ~30: far longer than launch's 5 s
#: SIGINT grace). A live reader on this machine acknowledges within milliseconds.
WRITER_LINGER_S = 0.1
CYCLONE_LINGER_XML = ("<CycloneDDS><Domain id=\"any\"><Internal><WriterLingerDuration>"
                      f"{int(round(WRITER_LINGER_S * 1000))} ms</WriterLingerDuration></Internal>"
                      "</Domain></CycloneDDS>")


def twin_launch_description(twin: str, graph_file: str = None):
    """The LaunchDescription of a twin (imports launch, launch_ros: a sourced ROS 2 only).

    Launch arguments: ``real_time_factor`` (the clock source's pacing; 0 = as fast as possible,
    with lockstep), ``lockstep`` (default true: every tick waits for the graph's participants),
    ``record`` (a bag directory: the recorder node), ``duration`` (simulated seconds; default
    the graph's ``duration_s``; 0 runs on), ``node_failure`` (end / continue) and ``without``
    (nodes not to start), each checked before any node starts (:func:`launch_arguments`). The launch ends when the clock source
    exits (at the duration; in lockstep after every participant, the recorder too, has the last
    tick), or when any node exits with a non-zero status before that
    (:func:`node_exit_ends_launch`: one line, launch's exit status 1; with
    ``node_failure:=continue`` only the clock source's): launch then stops the other nodes with
    SIGINT, each ends cleanly (the recorder closes its bag), a kill -9 of the recorder too: the
    nodes get Cyclone DDS's writer linger bounded to WRITER_LINGER_S, put first in
    ``CYCLONEDDS_URI`` (a configuration of the user's there comes after it and wins; other
    middlewares ignore the variable).
    """
    from launch import LaunchDescription
    from launch.actions import (AppendEnvironmentVariable, DeclareLaunchArgument, EmitEvent,
                                OpaqueFunction, RegisterEventHandler)
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch_ros.actions import Node
    from launch_ros.parameter_descriptions import ParameterValue

    spec = load_graph(graph_file or share_graph_file(twin))

    def nodes(context):
        # every argument given (a misspelt one too) and the declared ones' defaults
        args = launch_arguments(dict(context.launch_configurations), spec)
        rtf, lockstep, record = args[RTF_ARGUMENT], args[LOCKSTEP_ARGUMENT], args[RECORD_ARGUMENT]
        composed = args[COMPOSED_ARGUMENT]
        # the bag's topics and parameters of the whole graph: a node of one's own in place of a
        # left-out one publishes its topics
        topics, info = graph_run_info(spec) if record else (None, None)
        run = without_nodes(spec, args[WITHOUT_ARGUMENT])
        plan = launch_plan(run, rtf, lockstep, record, topics, info, args[DURATION_ARGUMENT])
        for e in plan:   # texts as they are (launch_ros would read a string parameter as YAML)
            e["parameters"] = [{k: (ParameterValue(v, value_type=List[str]) if k == "custom_data"
                                    else v) for k, v in p.items()} if isinstance(p, dict) else p
                               for p in e["parameters"]] if not composed else e["parameters"]
        if composed:
            c = composed_plan(plan, lockstep)
            clock = Node(package=PACKAGE, executable=c["executable"], arguments=c["arguments"],
                         parameters=c["parameters"], ros_arguments=c["ros_arguments"],
                         output="screen")
            actions = [(clock, COMPOSED_PROCESS_NAME)]
        else:
            actions = [(Node(package=e["package"], executable=e["executable"], name=e["name"],
                             parameters=e["parameters"], remappings=e["remappings"],
                             output="screen"), e["name"])
                       for e in plan]
            clock = next(action for (action, _), n in zip(actions, run.nodes) if n.clock_source)

        def on_exit(name, clock_source):
            def handle(event, ctx):
                if node_exit_ends_launch(name, event.returncode, ctx.is_shutdown, clock_source,
                                         args[NODE_FAILURE_ARGUMENT]):
                    return [EmitEvent(event=Shutdown(reason="the clock source ended the run"))]
                return None
            return handle

        handlers = [RegisterEventHandler(OnProcessExit(target_action=action,
                                                       on_exit=on_exit(name, action is clock)))
                    for action, name in actions]
        return [action for action, _ in actions] + handlers

    return LaunchDescription([DeclareLaunchArgument(name, default_value=default, description=text)
                              for name, (default, text) in ARGUMENTS.items()]
                             + [AppendEnvironmentVariable("CYCLONEDDS_URI", CYCLONE_LINGER_XML,
                                                          prepend=True, separator=","),
                                OpaqueFunction(function=nodes)])


def composed_graph_launch_text(processes: List[tuple], end_with: int = 0) -> str:
    """The text of a launch file that starts one ``composed_graph`` process per item of
    ``processes`` ([(arguments, parameters)]: ``--nodes name=executable,...`` and its params
    files) and ends the launch when process ``end_with`` (the clock source's) exits, as the
    twins' launch files do: nodes given as ``module:Class`` (benchmarks, tests) under ros2
    launch."""
    text = ["from launch import LaunchDescription",
            "from launch.actions import EmitEvent, RegisterEventHandler",
            "from launch.event_handlers import OnProcessExit",
            "from launch.events import Shutdown",
            "from launch_ros.actions import Node",
            "def generate_launch_description():",
            "    nodes = ["]
    for args, params in processes:
        text.append(f"        Node(package={PACKAGE!r}, executable='composed_graph', "
                    f"arguments={list(args)!r}, parameters={list(params)!r}, output='screen'),")
    text += ["    ]",
             f"    end = RegisterEventHandler(OnProcessExit(target_action=nodes[{end_with}], "
             "on_exit=[EmitEvent(event=Shutdown(reason='end'))]))",
             "    return LaunchDescription(nodes + [end])"]
    return "\n".join(text) + "\n"


DURATION_ARGUMENT = "duration"


def _duration(text: str, spec: GraphSpec) -> float:
    """The ``duration`` launch argument: '' -> the graph's duration_s, else a number >= 0."""
    if str(text).strip() == "":
        return float(spec.duration_s or 0.0)
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0 or value == float("inf"):
        raise ValueError(f"launch argument duration:={text!r}: accepted a number of simulated "
                         "seconds >= 0 (0 = run on)")
    return value


NODE_FAILURE_ARGUMENT = "node_failure"
NODE_FAILURE_CHOICES = ("end", "continue")
WITHOUT_ARGUMENT = "without"


def _without(text: str, spec: GraphSpec) -> List[str]:
    """The ``without`` launch argument: '' or comma-separated names of the graph's nodes to leave
    out (a controller of one's own takes over their topics), not the clock source."""
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    for name in names:
        if name not in spec.node_names:
            raise ValueError(f"launch argument {WITHOUT_ARGUMENT}:={text!r}: '{name}' is not a "
                             f"node of graph '{spec.name}' (accepted, comma-separated: "
                             f"{', '.join(n.name for n in spec.nodes if not n.clock_source)})")
        if spec.node(name).clock_source:
            raise ValueError(f"launch argument {WITHOUT_ARGUMENT}:={text!r}: '{name}' is the "
                             "clock source (the plant): the graph cannot run without it")
    return names


def without_nodes(spec: GraphSpec, names: List[str]) -> GraphSpec:
    """``spec`` without the nodes ``names`` (:func:`_without` checked them)."""
    import dataclasses
    return dataclasses.replace(spec, nodes=[n for n in spec.nodes if n.name not in names])

ARGUMENTS = {   # name: (default, description)
    RTF_ARGUMENT: (RTF_DEFAULT, "simulated seconds per wall second, applied by the clock source "
                   "(plant); 0 = as fast as possible (lockstep only)"),
    LOCKSTEP_ARGUMENT: (LOCKSTEP_DEFAULT, "true: the clock source advances a tick only after "
                        "every participant of the graph acknowledged the previous one (same "
                        "trip as the local backend)"),
    RECORD_ARGUMENT: ("", "a bag directory: add the project's recorder node (twin_runtime."
                      "recorder_node), the same bag format as pneumatic-twins run --record"),
    COMPOSED_ARGUMENT: ("false", "true: every node of the graph in one process on one executor "
                        "(the same nodes, parameters and topics; in lockstep the ticks are "
                        "scheduled in process, without acknowledgement messages)"),
    DURATION_ARGUMENT: ("", "simulated seconds after which the launch ends (default: the graph's "
                        "duration_s; 0 = run on until Ctrl-C)"),
    NODE_FAILURE_ARGUMENT: (NODE_FAILURE_CHOICES[0], "end: a node that exits with a non-zero "
                            "status while the launch runs ends the launch (exit status 1); "
                            "continue: the other nodes run on without it (fault injection; the "
                            "clock source's failure still ends it)"),
    WITHOUT_ARGUMENT: ("", "comma-separated nodes of the graph not to start (e.g. "
                       "aeromovel_trajectory_controller: your own node publishes its topics; "
                       "docs/control.md, \"Your own controller\")")}

#: the name the launch gives the one process of ``composed:=true`` (its nodes are the graph's)
COMPOSED_PROCESS_NAME = "composed_graph"


def _real_time_factor(text: str, lockstep: bool) -> float:
    """The ``real_time_factor`` launch argument: the clock source's accepted range
    (twin_runtime.clock.ClockParams), 0 only with lockstep."""
    from dataclasses import fields
    from twin_spec import accepted_text, check_value
    from .clock import ClockParams
    md = next(f.metadata for f in fields(ClockParams) if f.name == RTF_ARGUMENT)
    accepted = (f"accepted a number {accepted_text(md)} (simulated seconds per wall second; "
                "0 = as fast as possible, lockstep:=true only)")
    try:
        value = check_value(RTF_ARGUMENT, float(text), md)
    except ValueError:
        raise ValueError(f"launch argument {RTF_ARGUMENT}:={text!r}: {accepted}") from None
    if value == 0 and not lockstep:
        raise ValueError(f"launch argument {RTF_ARGUMENT}:={text!r} with lockstep:=false: "
                         f"accepted > 0 without lockstep (0 = as fast as possible needs "
                         "lockstep:=true)")
    return value


def _record(text: str) -> str:
    """The ``record`` launch argument: '' (no recorder) or the absolute path of a new bag, refused
    as the recorder node would refuse it (twin_runtime.bag.recorder.check_new_bag)."""
    if str(text).strip() == "":
        return ""
    from .bag.recorder import check_new_bag
    path = os.path.abspath(os.path.expanduser(str(text)))
    try:
        check_new_bag(path)
    except (ValueError, OSError) as exc:
        raise ValueError(f"launch argument {RECORD_ARGUMENT}:={text!r}: {exc}; accepted a path "
                         "that does not exist or an empty directory") from None
    return path


def launch_arguments(values: Dict[str, str], spec: GraphSpec) -> Dict[str, Any]:
    """Every launch argument (``{name: text}``, as ``ros2 launch`` gives them; a missing one is
    its default) checked and converted: ``real_time_factor`` (float), ``lockstep`` and
    ``composed`` (bool), ``record`` ('' or an absolute path), ``duration`` (simulated seconds),
    ``node_failure`` ('end' or 'continue'), ``without`` (a list of the graph's node names).
    A bad one, or a name close to one of them (a misspelling; other names are left alone: they
    may be an including launch file's): ValueError, one line naming the launch argument, its
    value and what is accepted, raised before any node is started (launch prints it and exits
    1)."""
    import difflib
    for name in sorted(set(values) - set(ARGUMENTS)):   # others: an including launch file's
        close = difflib.get_close_matches(name, list(ARGUMENTS), n=1, cutoff=0.8)
        if close:
            raise ValueError(f"launch argument {name}:={values[name]!r}: not an argument of "
                             f"these launch files (did you mean {close[0]}? accepted "
                             f"{', '.join(ARGUMENTS)})")
    v = {name: values.get(name, default) for name, (default, _) in ARGUMENTS.items()}
    lockstep = _truthy(v[LOCKSTEP_ARGUMENT], LOCKSTEP_ARGUMENT)
    failure = str(v[NODE_FAILURE_ARGUMENT]).strip().lower()
    if failure not in NODE_FAILURE_CHOICES:
        raise ValueError(f"launch argument {NODE_FAILURE_ARGUMENT}:="
                         f"{v[NODE_FAILURE_ARGUMENT]!r}: accepted "
                         f"{' or '.join(NODE_FAILURE_CHOICES)}")
    return {LOCKSTEP_ARGUMENT: lockstep,
            COMPOSED_ARGUMENT: _truthy(v[COMPOSED_ARGUMENT], COMPOSED_ARGUMENT),
            RTF_ARGUMENT: _real_time_factor(v[RTF_ARGUMENT], lockstep),
            DURATION_ARGUMENT: _duration(v[DURATION_ARGUMENT], spec),
            RECORD_ARGUMENT: _record(v[RECORD_ARGUMENT]),
            NODE_FAILURE_ARGUMENT: failure,
            WITHOUT_ARGUMENT: _without(v[WITHOUT_ARGUMENT], spec)}


class NodeExitError(RuntimeError):
    """A node's process ended with a non-zero status while the launch ran (one line)."""


def node_exit_ends_launch(name: str, returncode: Optional[int], shutting_down: bool,
                          clock_source: bool, node_failure: str = "end") -> bool:
    """What a node's process exit means for the launch. While the launch shuts down: nothing
    (False). A non-zero status before that: NodeExitError naming the node and its status
    (launch logs the line, shuts every other node down with SIGINT and exits 1), unless
    ``node_failure`` is 'continue' and the node is not the clock source (False: the others run
    on). Status 0: True for the clock source (the run's end: the launch file shuts the launch
    down), else False."""
    if shutting_down:
        return False
    if returncode and node_failure == "continue" and not clock_source:
        return False
    if returncode:
        how = f"status {returncode}"
        if returncode < 0:
            import signal
            try:
                how += f" (killed by {signal.Signals(-returncode).name})"
            except ValueError:
                pass
        raise NodeExitError(f"node '{name}' exited with {how} while the launch ran; "
                            "ending the launch")
    return clock_source
