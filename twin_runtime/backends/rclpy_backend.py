"""The rclpy backend: one node per process on a real ``rclpy.node.Node`` (``ros2 run`` / ``ros2 launch``).

``spin_node(cls, name, args)`` does ``rclpy.init(args=args)``, creates ``Node(name)`` (the launch file's
``name=`` and ``--ros-args --params-file`` act as usual), builds ``cls(node)``, spins it in a
``SingleThreadedExecutor`` and shuts down cleanly on Ctrl-C or an external shutdown.

Parameter errors give the same single line as the local backend (docs/architecture.md) and exit
status 2: the params files named on the command line are read once more with
:mod:`twin_runtime.params`, only to say which file set the bad value, and to find keys the node never
declared (rclpy itself silently ignores those).

The helpers that need no rclpy (argument parsing, translating rclpy's parameter exceptions) are
plain functions, tested without ROS.
"""
from __future__ import annotations

import re
import sys
from typing import Any, Dict, List, Optional, Tuple

from ..params import (ParameterError, ParamSet, check_unknown_keys, model_error_to_parameter_error,
                     BUILTIN_DEFAULT, ROS_ARGS, ROS_ARGS_P)
from ..params.declare import RCLPY_SOURCES
from ..stop import STOP, STOP_POLL_S

RCLPY_MISSING = ("rclpy not found: source ROS 2 Jazzy (source /opt/ros/jazzy/setup.bash) "
                 "or use `pneumatic-twins run`")
#: parameters the launch files pass (launch_support): never reported as unknown on rclpy
LAUNCH_PARAMETERS = ("use_sim_time", "real_time_factor", "lockstep_role", "lockstep_peers",
                     "lockstep_optional", "lockstep_timeout_s", "lockstep_start_timeout_s",
                     "duration_s", "lockstep_composed")

_TYPE_EXC = re.compile(r"Trying to set parameter '(?P<key>[^']+)' to '(?P<value>.*)' of type "
                       r"'(?P<got>[A-Z_]+)', expecting type '(?:Type\.)?(?P<want>[A-Z_]+)'")
_VALUE_EXC = re.compile(r"Invalid parameter value \((?P<value>.*)\) for parameter\. "
                        r"Reason: (?P<reason>.*): (?P<key>[^:]+)$")


def _ros_sections(argv: Optional[List[str]]) -> Tuple[List[str], List[str]]:
    """(the arguments inside the ``--ros-args`` sections of a command line, the others), argv[0]
    (the program) left out; a section ends at ``--`` or the end, as ``rclpy.utilities.
    remove_ros_args`` splits them, without rclpy."""
    inside: List[str] = []
    outside: List[str] = []
    in_ros = False
    for a in list(argv or [])[1:]:
        if a == "--ros-args":
            in_ros = True
        elif a == "--" and in_ros:
            in_ros = False
        else:
            (inside if in_ros else outside).append(a)
    return inside, outside


def ros_params_from_args(argv: Optional[List[str]]) -> Tuple[List[str], List[Tuple[str, str]]]:
    """From a command line, the ``--params-file`` paths and ``-p name:=value`` pairs of its
    ``--ros-args`` sections, in order."""
    files: List[str] = []
    pairs: List[Tuple[str, str]] = []
    ros = _ros_sections(argv)[0]
    i = 0
    while i < len(ros):
        a = ros[i]
        if a == "--params-file" and i + 1 < len(ros):
            files.append(ros[i + 1])
            i += 1
        elif a in ("-p", "--param") and i + 1 < len(ros):
            if ":=" in ros[i + 1]:
                k, v = ros[i + 1].split(":=", 1)
                pairs.append((k, v))
            i += 1
        i += 1
    return files, pairs


#: what a node executable accepts besides ROS arguments
NODE_USAGE = ("accepted: ROS arguments only (--ros-args -p key:=value, --params-file FILE, "
              "-r from:=to, ...; -h for this line)")


def non_ros_args(argv: Optional[List[str]]) -> List[str]:
    """The arguments of a command line (``argv[0]``, the program, left out) outside its
    ``--ros-args`` sections, as ``rclpy.utilities.remove_ros_args`` leaves them."""
    return _ros_sections(argv)[1]


def check_node_arguments(name: str, argv: Optional[List[str]],
                         allowed: Tuple[str, ...] = ()) -> Optional[int]:
    """A node executable's own arguments: None when there are none (``allowed``: options that take
    one value, such as composed_graph's ``--nodes``); else the exit status after one line on
    stderr: 0 for ``-h`` / ``--help`` (the usage line), 2 for an unknown argument (named)."""
    rest = non_ros_args(argv)
    i = 0
    while i < len(rest):
        a = rest[i]
        if a in allowed:
            i += 2
            continue
        if a in ("-h", "--help"):
            print(f"usage: {name} [--ros-args ...]: a node of pneumatic_twins; {NODE_USAGE}")
            return 0
        print(f"error: node '{name}': unknown argument '{a}'; {NODE_USAGE}", file=sys.stderr)
        return 2
    return None


def attribution(argv, node_name: str, namespace: str = "/") -> Dict[str, Tuple[Any, str]]:
    """{key: (value, source file)} as our loader reads the command line's params files."""
    files, pairs = ros_params_from_args(argv)
    pset = ParamSet()
    for f in files:
        try:
            pset.add_file(f)
        except ParameterError as exc:
            # a missing file or a YAML syntax error is fatal (rcl would fail less clearly); a
            # structure our loader does not know (namespaced sections) is left to rcl
            if "not found" in exc.detail or "YAML syntax" in exc.detail \
                    or "cannot read" in exc.detail:
                raise
    out = pset.for_node(node_name, namespace)
    import yaml
    from ..params import safe_load
    for k, v in pairs:
        try:
            out[k] = (safe_load(v), ROS_ARGS_P)
        except yaml.YAMLError:
            out[k] = (v, ROS_ARGS_P)
    return out


def translate_parameter_exception(exc: BaseException, node_name: str,
                                  sources: Dict[str, Tuple[Any, str]]) -> Optional[ParameterError]:
    """rclpy's InvalidParameterTypeException / InvalidParameterValueException text -> one line."""
    text = str(exc)
    m = _TYPE_EXC.search(text)
    if m:
        key = m.group("key")
        value, source = sources.get(key, (m.group("value"), None))
        want, got = m.group("want"), m.group("got")
        hint = " (write 2.0, not 2, for a float)" if (want, got) == ("DOUBLE", "INTEGER") else ""
        return ParameterError(file=source or ROS_ARGS, node=node_name, key=key, value=value,
                              accepted=f"type {want}, got {got}{hint}", has_value=True)
    m = _VALUE_EXC.search(text)
    if m:
        key = m.group("key").strip()
        value, source = sources.get(key, (m.group("value"), None))
        return ParameterError(file=source or ROS_ARGS, node=node_name, key=key, value=value,
                              accepted=m.group("reason"), has_value=True)
    if type(exc).__name__.endswith("ParameterException") or "parameter" in text.lower():
        return ParameterError(f"{type(exc).__name__}: {text}", node=node_name)
    return None


def _with_source(exc: ParameterError, node_name: str,
                 sources: Dict[str, Tuple[Any, str]]) -> ParameterError:
    """The error with the node and, when the node code did not know it, the file that set the key
    (our attribution of the command line's params files)."""
    if exc.node is not None and exc.file is not None:
        return exc
    file = exc.file
    if file is None and exc.key is not None:
        file = sources.get(exc.key, (None, ROS_ARGS))[1]
    return ParameterError(exc.detail, file=file, node=exc.node or node_name, key=exc.key,
                          value=exc.value, accepted=exc.accepted, has_value=exc.has_value)


def _log_fatal(node, line: str) -> None:
    """A fatal start-up problem: through the node's logger (so that /rosout and the launch log see
    it; on the console that is the logger's ``[FATAL] [...] [node]: ...`` line), then the one
    line itself on stderr, last."""
    try:
        node.get_logger().fatal(line)
    except Exception:  # noqa: BLE001 - a handle without a logger: stderr says it
        pass
    sys.stderr.flush()
    print(line, file=sys.stderr)   # last: the line a script reads


# ---------------------------------------------------------------------------------------------
# stopping: the first SIGINT / SIGTERM, or the graph's end; repeats ignored

def _install_signal_handlers() -> None:
    """Our SIGINT and SIGTERM handlers (rclpy's are off: ``SignalHandlerOptions.NO``): they only
    note the request; the spin loop sees it within STOP_POLL_S and the node ends in order, with
    its context still valid (no publish on an invalid context, no KeyboardInterrupt)."""
    import signal
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, STOP.on_signal)


def _launched_by_ros2_launch(ppid: int) -> bool:
    """True when process ``ppid`` is ``ros2 launch`` (its command line, Linux /proc)."""
    import os
    try:
        with open(f"/proc/{ppid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return False
    for i, a in enumerate(argv[:3]):
        if os.path.basename(a) == b"ros2":
            return argv[i + 1:i + 2] == [b"launch"]
    return False


def _end_with_the_launch() -> None:
    """Under ``ros2 launch``: this node gets SIGTERM when the launch process ends (Linux
    ``PR_SET_PDEATHSIG``). ``ros2 launch`` answers a SIGTERM of its own by exiting at once without
    stopping its nodes ("using SIGTERM can result in orphaned processes"); so the nodes stop with
    it, cleanly (the recorder closes its bag), instead of running on orphaned."""
    import os
    import signal
    if not sys.platform.startswith("linux"):
        return
    ppid = os.getppid()
    if not _launched_by_ros2_launch(ppid):
        return
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGTERM), 0, 0, 0)      # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return
    if os.getppid() != ppid:        # the launch ended before the request took effect
        STOP.request("SIGTERM")


def _guard_publishers(node) -> None:
    """Every publisher the node creates from now on drops what it is given once the node's
    context is shut down (an external ``rclpy.shutdown``), instead of raising ``RCLError:
    publisher's context is invalid`` in a callback."""
    from rclpy.node import Node
    context = node.context

    def create_publisher(*a, **k):
        pub = Node.create_publisher(node, *a, **k)
        publish = pub.publish

        def guarded(msg):
            if context.ok():
                publish(msg)
        pub.publish = guarded
        return pub
    node.create_publisher = create_publisher


def _is_stopping(context) -> bool:
    return STOP.reason is not None or not context.ok()


def _build_node(cls, name: str, argv, node_kwargs=None):
    """``(node, instance, status)``: the rclpy node ``name`` with ``cls(node)`` built on it, or
    ``(node or None, None, 2)`` after the one-line parameter error (logged)."""
    from rclpy.node import Node
    try:
        from rclpy.exceptions import ParameterException
    except ImportError:  # pragma: no cover - very old rclpy
        ParameterException = ValueError  # noqa: N806
    node = Node(name, **(node_kwargs or {}))
    _guard_publishers(node)
    node_name = node.get_name()
    try:
        sources = attribution(argv, node_name, node.get_namespace())
    except ParameterError as exc:
        print(exc.line(), file=sys.stderr)
        return node, None, 2
    setattr(node, RCLPY_SOURCES, sources)     # the hints name the -p / file that set a value
    try:
        instance = cls(node)
    except ParameterException as exc:
        err = translate_parameter_exception(exc, node_name, sources)
        if err is None:
            raise
        _log_fatal(node, err.line())
        return node, None, 2
    except ValueError as exc:     # a ParameterError, or a model's error naming key and accepted
        current = {k: p.value for k, p in getattr(node, "_parameters", {}).items()}
        err = model_error_to_parameter_error(exc, node_name, sources, current)
        if err is None:
            raise
        _log_fatal(node, _with_source(err, node_name, sources).line())
        return node, None, 2
    # keys in the params files for this node that it never declared (rclpy ignores them)
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    declared = set(getattr(node, "_parameters", {}))
    # the launch file gives the clock source real_time_factor; a node without it ignores it
    merged = {k: sources.get(k, (getattr(p, "value", None), BUILTIN_DEFAULT))
              for k, p in overrides.items() if k not in LAUNCH_PARAMETERS}
    try:
        check_unknown_keys(node_name, merged, declared)
    except ParameterError as exc:
        _log_fatal(node, exc.line())
        return node, None, 2
    return node, instance, 0


def _end_node(node, instance) -> None:
    """The orderly end of one node: its ``close()`` (the recorder closes its bag), the repeats of
    throttled warnings not said yet (twin_runtime.throttle), ``destroy_node``."""
    close = getattr(instance, "close", None)
    if callable(close):
        try:
            close()
        except Exception as exc:  # noqa: BLE001 - say it, end the others anyway
            print(f"error: node '{node.get_name()}': close failed: {exc}", file=sys.stderr)
    try:
        from ..throttle import flush_all
        flush_all([node])
    except Exception:  # noqa: BLE001 - shutting down anyway
        pass
    try:
        node.destroy_node()
    except Exception:  # noqa: BLE001 - shutting down anyway
        pass


def spin_node(cls, name: str, args=None) -> int:
    """Run one node class on rclpy until SIGINT / SIGTERM, the graph's end or an external
    shutdown; end it in order (``close()``, ``destroy_node``). Returns the exit status: 0 for each
    of those ends, 2 for a parameter error."""
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
    except ImportError:
        print(RCLPY_MISSING, file=sys.stderr)
        return 2
    argv = sys.argv if args is None else list(args)
    try:  # a missing params file or a YAML syntax error: our one line, before rcl fails on it
        attribution(argv, name)
    except ParameterError as exc:
        print(exc.line(), file=sys.stderr)
        return 2

    STOP.reset()
    _install_signal_handlers()
    _end_with_the_launch()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = instance = None
    status = 0
    try:
        node, instance, status = _build_node(cls, name, argv)
        if status:
            return status
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        from ..clock import lockstep_config_of
        cfg = lockstep_config_of(node)
        context = node.context
        try:
            if cfg.role == "participant":
                # lockstep (twin_runtime.clock): the backend gates the node's clock per tick
                from ..clock import LockstepGate, spin_lockstep
                spin_lockstep(executor, LockstepGate(node, cfg),
                              lambda: not _is_stopping(context),
                              getattr(instance, "lockstep_tick", None))
            else:
                while not _is_stopping(context):
                    executor.spin_once(timeout_sec=STOP_POLL_S)
        finally:
            executor.shutdown()
        if STOP.reason is not None:
            node.get_logger().info(f"stopping ({STOP.reason})")
        status = STOP.status        # non-zero: the clock source's lockstep start failed
    except ExternalShutdownException:
        status = 0
    finally:
        if node is not None:
            _end_node(node, instance)
        rclpy.try_shutdown()
    return status


# ---------------------------------------------------------------------------------------------
# composed: every node of a graph in one process, one SingleThreadedExecutor

COMPOSED_EXECUTABLE = "composed_graph"


def parse_composed_nodes(text: str) -> List[Tuple[str, str]]:
    """``name=executable,name=executable`` (the launch file's ``--nodes``) -> [(name, exe)]."""
    out = []
    for item in filter(None, str(text).split(",")):
        name, sep, exe = item.partition("=")
        if not sep or not name or not exe:
            raise ValueError(f"--nodes item {item!r}: accepted name=executable")
        out.append((name, exe))
    if not out:
        raise ValueError("--nodes: no node given (name=executable,...)")
    return out


def spin_composed(nodes: List[Tuple[str, str]], args=None) -> int:
    """Every node of ``nodes`` ([(name, executable)], graph order) in this process on one
    SingleThreadedExecutor, with the same parameters, topics and shutdown as one process per
    node; in lockstep the ticks are scheduled in process (twin_runtime.clock.run_composed)."""
    try:
        import rclpy
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
    except ImportError:
        print(RCLPY_MISSING, file=sys.stderr)
        return 2
    from ..graph import resolve_executable
    from ..params import GraphError
    argv = sys.argv if args is None else list(args)
    try:
        classes = [(name, resolve_executable(exe, node=name)) for name, exe in nodes]
        for name, _ in nodes:
            attribution(argv, name)
    except (GraphError, ParameterError) as exc:
        print(exc.line(), file=sys.stderr)
        return 2
    STOP.reset()
    _install_signal_handlers()
    _end_with_the_launch()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    built = []
    status = 0
    try:
        for name, cls in classes:
            node, instance, status = _build_node(cls, name, argv)
            if node is not None:
                built.append((node, instance))
            if status:
                return status
        executor = SingleThreadedExecutor()
        for node, _ in built:
            executor.add_node(node)
        from ..clock import COMPOSED_CLOCKS, ComposedParticipant, lockstep_config_of, run_composed
        context = built[0][0].context
        try:
            clocks = [c for c in COMPOSED_CLOCKS if any(c.node is n for n, _ in built)]
            if clocks:
                at = next(k for k, (n, _) in enumerate(built) if n is clocks[0].node)
                participants = [ComposedParticipant(n, i, before_clock=k < at)
                                for k, (n, i) in enumerate(built)
                                if lockstep_config_of(n).role == "participant"]
                run_composed(executor, clocks[0], participants, lambda: not _is_stopping(context))
            while not _is_stopping(context):
                executor.spin_once(timeout_sec=STOP_POLL_S)
        finally:
            executor.shutdown()
        built[0][0].get_logger().info(f"stopping ({STOP.reason})")
        status = STOP.status
    except ExternalShutdownException:
        status = 0
    finally:
        for node, instance in reversed(built):
            _end_node(node, instance)
        rclpy.try_shutdown()
    return status


def composed_main(args=None) -> None:
    """``composed_graph --nodes name=exe,... --ros-args ...`` (the launch file's
    ``composed:=true``)."""
    argv = list(sys.argv if args is None else args)
    status = check_node_arguments(COMPOSED_EXECUTABLE, argv, allowed=("--nodes",))
    if status is not None:
        sys.exit(status)
    try:
        i = argv.index("--nodes")
        nodes = parse_composed_nodes(argv[i + 1])
    except (ValueError, IndexError) as exc:
        text = str(exc) if isinstance(exc, ValueError) and "--nodes" in str(exc) else \
            "missing --nodes name=executable,..."
        print(f"error: {COMPOSED_EXECUTABLE}: {text}", file=sys.stderr)
        sys.exit(2)
    if len(nodes) == 1:            # one node: the process of ros2 run (lockstep by the gate)
        from ..graph import resolve_executable
        from ..params import GraphError
        try:
            cls = resolve_executable(nodes[0][1], node=nodes[0][0])
        except GraphError as exc:
            print(exc.line(), file=sys.stderr)
            sys.exit(2)
        sys.exit(spin_node(cls, nodes[0][0], argv))
    sys.exit(spin_composed(nodes, argv))
