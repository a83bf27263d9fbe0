"""Graph files (``config/<twin>.graph.yaml``): find, load, validate, and build them on the local backend.

Schema (docs/architecture.md)::

    graph: aeromovel
    description: one line
    duration_s: 240.0                 # default for `pneumatic-twins run` without --duration
    summary: aeromovel_twin.analysis.summary:TripSummary   # optional
    nodes:
      - name: aeromovel_plant         # ROS node name (no dots)
        executable: aeromovel_plant   # a setup.py NODES key (entry point group pneumatic_twins.nodes),
                                      # or module:Class (a module beside the graph file too)
        params: [porto_alegre.yaml]   # ROS 2 params YAML, relative to the graph file (else a
                                      # shipped config file of that name)
        remaps: {}                    # from-topic: to-topic
        clock_source: true            # optional: the node that publishes /clock (the plant); the
                                      # launch file gives it use_sim_time false + real_time_factor.
                                      # Default: the node whose executable ends in "_plant".
        lockstep: true                # optional: a lockstep participant under ros2 launch
                                      # (twin_runtime.clock): the clock source waits for its
                                      # acknowledgement of every tick; participants act in the
                                      # order of this list, as on the local backend.
        lockstep_optional: [/aeromovel/plant/rearm]   # optional: inputs of the node that do not
                                      # hold the lockstep start (nothing in the graph publishes
                                      # them: operator commands, stop requests)

Summary hook: ``summary: module:Class`` is an observer that ``pneumatic-twins run`` builds (ros2 launch
does not) after the nodes, as ``Class(handle)`` on a node handle named ``<graph>_summary``. The handle
carries the graph's wildcard parameters, the ``/**:`` sections of the graph's params files, of
``--params`` files and ``--set '/**.key=value'`` (and nothing of a particular node's section), so the
hook can declare the parameters every node shares (the Aeromovel line geometry ``line.*``) and agree
with the nodes. Its ``result() -> dict`` is merged into the run summary.

Unknown keys: a key in a node's own section that the node never declares stops the build; a ``/**``
key is only an error when no node of the graph (nor the hook) declares it.

GRAPH (a CLI argument) is a twin's name or a path. A name is looked up as ``<name>.graph.yaml`` in,
in order: the installed share directory (``ament_index_python``, when importable), the package's own
``config/`` next to the source (a source tree or an editable install), and
``sys.prefix/share/pneumatic_twins/config`` (a pip install).
"""
from __future__ import annotations

import functools
import importlib
import importlib.util
import os
import re
import sys
from dataclasses import dataclass, field
from importlib import metadata as _md
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from twin_spec.switches import env

from .params import (GraphError, ParameterError, ParamSet, model_error_to_parameter_error,
                     read_yaml, node_patterns_match, SET_SOURCE, parse_set,
                     check_wildcard_keys_declared)

PACKAGE = "pneumatic_twins"
NODES_GROUP = "pneumatic_twins.nodes"
CLI_GROUP = "pneumatic_twins.cli"
GRAPH_SUFFIX = ".graph.yaml"

_TOP_KEYS = {"graph", "description", "duration_s", "summary", "nodes"}
_NODE_KEYS = {"name", "executable", "params", "remaps", "clock_source", "lockstep",
              "lockstep_optional"}
_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass
class NodeSpec:
    """One node of a graph file; ``params`` are absolute paths."""

    name: str
    executable: str
    params: List[str] = field(default_factory=list)
    remaps: Dict[str, str] = field(default_factory=dict)
    clock_source: bool = False
    lockstep: bool = False
    lockstep_optional: List[str] = field(default_factory=list)


@dataclass
class GraphSpec:
    """A loaded graph file."""

    name: str
    path: str
    nodes: List[NodeSpec]
    description: str = ""
    duration_s: Optional[float] = None
    summary: Optional[str] = None

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    @property
    def node_names(self) -> List[str]:
        return [n.name for n in self.nodes]


# --------------------------------------------------------------------------- finding graph files

def config_dirs() -> List[Path]:
    """Where twin names are looked up, in order (existing directories only, no duplicates)."""
    dirs: List[Path] = []
    try:
        from ament_index_python.packages import get_package_share_directory
        try:
            dirs.append(Path(get_package_share_directory(PACKAGE)) / "config")
        except Exception:  # noqa: BLE001 - PackageNotFoundError, or a broken index
            pass
    except ImportError:
        # the ament index by hand (what ament_index_python does): a colcon install sourced
        # without ROS 2 still finds its share directory
        for prefix in filter(None, env("AMENT_PREFIX_PATH").split(os.pathsep)):
            marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages"
            if (marker / PACKAGE).is_file():
                dirs.append(Path(prefix) / "share" / PACKAGE / "config")
                break
    dirs.append(Path(__file__).resolve().parent.parent / "config")
    dirs.append(Path(sys.prefix) / "share" / PACKAGE / "config")
    out: List[Path] = []
    for d in dirs:
        if d.is_dir() and d.resolve() not in [o.resolve() for o in out]:
            out.append(d)
    return out


def known_graphs() -> List[str]:
    names = set()
    for d in config_dirs():
        names.update(p.name[:-len(GRAPH_SUFFIX)] for p in d.glob("*" + GRAPH_SUFFIX))
    return sorted(names)


def find_graph(name_or_path: str) -> Path:
    """A twin name or a graph file path -> the graph file's path (GraphError if none)."""
    text = os.fspath(name_or_path)
    p = Path(text)
    looks_like_path = (os.sep in text or "/" in text or text.endswith((".yaml", ".yml")))
    if p.is_file():
        return p
    if looks_like_path:
        raise GraphError("graph file not found", file=text)
    for d in config_dirs():
        cand = d / f"{text}{GRAPH_SUFFIX}"
        if cand.is_file():
            return cand
    known = known_graphs()
    where = ", ".join(str(d) for d in config_dirs()) or "no config directory found"
    raise GraphError(f"unknown graph '{text}' (known: {', '.join(known) or 'none'}; "
                     f"looked in {where})")


def _params_path(base: Path, name: str) -> str:
    """A graph file's ``params`` entry: an absolute path as it is; a relative one next to the graph
    file, else (a graph of one's own naming a shipped file, ``porto_alegre.yaml``) in the first
    config directory that has it (:func:`config_dirs`), else next to the graph file (its reading
    then says it is not found)."""
    if os.path.isabs(name):
        return name
    own = (base / name).resolve()
    if not own.exists():
        for d in config_dirs():
            if (d / name).is_file():
                return str((d / name).resolve())
    return str(own)


def load_graph(name_or_path: str) -> GraphSpec:
    """Read and validate a graph file; every problem is a one-line GraphError naming the file."""
    path = find_graph(name_or_path)
    data = read_yaml(path, "graph file")
    if not isinstance(data, dict):
        raise GraphError("expected a mapping with 'graph' and 'nodes'", file=path)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise GraphError(f"unknown key '{unknown[0]}' (allowed: {', '.join(sorted(_TOP_KEYS))})",
                         file=path)
    name = data.get("graph")
    if not isinstance(name, str) or not name:
        raise GraphError("'graph' must be a non-empty string (the graph's name)", file=path)
    desc = data.get("description", "") or ""
    if not isinstance(desc, str):
        raise GraphError("'description' must be a string", file=path)
    dur = data.get("duration_s")
    if dur is not None:
        if isinstance(dur, bool) or not isinstance(dur, (int, float)) or not dur > 0 \
                or dur != dur or dur == float("inf"):
            raise GraphError(f"'duration_s' = {dur!r}: accepted a number > 0 s", file=path)
        dur = float(dur)
    summary = data.get("summary")
    if summary is not None and (not isinstance(summary, str) or ":" not in summary):
        raise GraphError(f"'summary' = {summary!r}: accepted 'module:Class'", file=path)
    nodes_raw = data.get("nodes")
    if not isinstance(nodes_raw, list) or not nodes_raw:
        raise GraphError("'nodes' must be a non-empty list", file=path)
    base = path.resolve().parent
    nodes: List[NodeSpec] = []
    seen = set()
    for i, n in enumerate(nodes_raw):
        where = f"nodes[{i}]"
        if not isinstance(n, dict):
            raise GraphError(f"{where}: expected a mapping with name and executable", file=path)
        bad = sorted(set(n) - _NODE_KEYS)
        if bad:
            raise GraphError(f"{where}: unknown key '{bad[0]}' (allowed: "
                             f"{', '.join(sorted(_NODE_KEYS))})", file=path)
        nname = n.get("name")
        if not isinstance(nname, str) or not _NODE_NAME.match(nname):
            raise GraphError(f"{where}: 'name' = {nname!r}: accepted a ROS node name (letters, "
                             "digits, '_'; no dots)", file=path)
        if nname in seen:
            raise GraphError(f"{where}: two nodes named '{nname}'", file=path)
        seen.add(nname)
        exe = n.get("executable")
        if not isinstance(exe, str) or not exe:
            raise GraphError(f"node '{nname}': 'executable' must be a string", file=path)
        params = n.get("params", []) or []
        if isinstance(params, str):
            params = [params]
        if not isinstance(params, list) or not all(isinstance(x, str) for x in params):
            raise GraphError(f"node '{nname}': 'params' must be a list of file names", file=path)
        remaps = n.get("remaps", {}) or {}
        if not isinstance(remaps, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                   for k, v in remaps.items()):
            raise GraphError(f"node '{nname}': 'remaps' must map topic names to topic names",
                             file=path)
        clock = n.get("clock_source", False)
        if not isinstance(clock, bool):
            raise GraphError(f"node '{nname}': 'clock_source' must be true or false", file=path)
        lockstep = n.get("lockstep", False)
        if not isinstance(lockstep, bool):
            raise GraphError(f"node '{nname}': 'lockstep' must be true or false", file=path)
        optional = n.get("lockstep_optional", []) or []
        if not isinstance(optional, list) or not all(isinstance(x, str) and x.startswith("/")
                                                     for x in optional):
            raise GraphError(f"node '{nname}': 'lockstep_optional' must be a list of absolute "
                             "topic names (/twin/...)", file=path)
        nodes.append(NodeSpec(nname, exe, [_params_path(base, x) for x in params], dict(remaps),
                              clock, lockstep, list(optional)))
    if not any(n.clock_source for n in nodes):
        for n in nodes:
            if n.executable.endswith("_plant") or n.executable.split(":")[-1].endswith("PlantNode"):
                n.clock_source = True
                break
    return GraphSpec(name=name, path=str(path), nodes=nodes, description=desc, duration_s=dur,
                     summary=summary)


# --------------------------------------------------------------------------- executables

@functools.lru_cache(maxsize=1)
def _node_entry_points() -> Tuple[Any, ...]:
    # read once per process: importlib.metadata scans every installed distribution (~5 ms, once
    # per node and graph build otherwise: a sweep builds the graph for every run)
    return tuple(sorted(_md.entry_points(group=NODES_GROUP), key=lambda e: e.name))


def node_entry_points() -> Dict[str, Any]:
    """{executable name: EntryPoint} of group ``pneumatic_twins.nodes`` (sorted by name)."""
    return {ep.name: ep for ep in _node_entry_points()}


def cli_entry_points() -> List[Any]:
    return sorted(_md.entry_points(group=CLI_GROUP), key=lambda e: e.name)


def import_target(target: str, graph_file=None):
    """'package.module:Attr' -> the attribute (ImportError/AttributeError propagate). A module
    that is not importable but is a file beside the graph file (``my_controller.py`` for
    ``my_controller:MyNode``) is loaded from there: a graph file of one's own can name a node of
    one's own without a PYTHONPATH."""
    module, _, attr = target.partition(":")
    try:
        obj = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        beside = Path(graph_file).resolve().parent / f"{module}.py" if graph_file else None
        if exc.name != module or beside is None or not beside.is_file():
            raise
        spec = importlib.util.spec_from_file_location(module, beside)
        obj = importlib.util.module_from_spec(spec)
        sys.modules[module] = obj
        try:
            spec.loader.exec_module(obj)
        except BaseException:
            del sys.modules[module]
            raise
    for part in attr.split("."):
        obj = getattr(obj, part)
    return obj


def resolve_executable(executable: str, *, graph_file=None, node: Optional[str] = None):
    """An executable name (entry point) or 'module:Class' -> the node class (GraphError if not)."""
    label = f"node '{node}': " if node else ""
    if ":" in executable:
        target = executable
    else:
        eps = node_entry_points()
        if executable not in eps:
            raise GraphError(f"{label}unknown executable '{executable}' (known: "
                             f"{', '.join(eps) or 'none: is pneumatic_twins installed?'})",
                             file=graph_file)
        target = eps[executable].value
    try:
        return import_target(target, graph_file if ":" in executable else None)
    except (ImportError, AttributeError) as exc:
        raise GraphError(f"{label}executable '{executable}' ({target}) cannot be loaded: "
                         f"{type(exc).__name__}: {exc}", file=graph_file) from exc


# --------------------------------------------------------------------------- building

def graph_params(spec: GraphSpec, node: NodeSpec, params_files: Sequence[str] = (),
                 sets: Sequence[str] = ()) -> Dict[str, Tuple[Any, str]]:
    """{key: (value, source)} for one node: its graph params files, then --params, then --set."""
    ps = ParamSet().add_files(node.params).add_files(params_files)
    for s in sets:
        ps.add_set(s)
    return ps.for_node(node.name)


def wildcard_params(spec: GraphSpec, params_files: Sequence[str] = (),
                    sets: Sequence[str] = ()) -> Dict[str, Tuple[Any, str]]:
    """{key: (value, source)} of the graph's wildcard (``/**``) sections, the shared parameters.

    Files in the order the nodes name them (each once), then ``--params`` files, then ``--set``
    (only ``--set '/**.key=value'`` is a wildcard). What the summary hook gets.
    """
    files: List[str] = []
    for n in spec.nodes:
        for f in n.params:
            if f not in files:
                files.append(f)
    ps = ParamSet().add_files(files).add_files(params_files)
    for s in sets:
        ps.add_set(s)
    return ps.wildcard()


def check_cli_params(spec: GraphSpec, params_files: Sequence[str], sets: Sequence[str]) -> None:
    """Sections of --params files and --set targets must name nodes of the graph."""
    names = spec.node_names
    for f in params_files:
        for source, pattern in ParamSet().add_file(f).patterns():
            if not any(node_patterns_match(pattern, n) for n in names):
                raise ParameterError(f"node '{pattern}' is not in graph '{spec.name}' "
                                     f"(nodes: {', '.join(names)})", file=source)
    for s in sets:
        node, key, _ = parse_set(s)
        if not any(node_patterns_match(node, n) for n in names):
            raise ParameterError(f"--set {s}: node '{node}' is not in graph '{spec.name}' "
                                 f"(nodes: {', '.join(names)})")


def construct_node(cls, handle, overrides: Dict[str, Tuple[Any, str]]):
    """``cls(handle)``, turning model parameter errors into ParameterError (file + node)."""
    name = handle.get_name()
    try:
        return cls(handle)
    except ValueError as exc:     # a ParameterError, or a model's error naming key and accepted
        current = {k: handle.get_parameter(k).value for k in handle.declared_parameter_names()}
        err = model_error_to_parameter_error(exc, name, overrides, current)
        if err is None:
            raise
        if err.node is None:
            raise ParameterError(err.detail, file=err.file, node=name, key=err.key,
                                 value=err.value, accepted=err.accepted,
                                 has_value=err.has_value) from None
        raise err from None


class BuiltGraph:
    """A graph built on the local backend: ``graph`` (LocalGraph), ``instances``, ``summary``."""

    def __init__(self, spec: GraphSpec, graph, instances: Dict[str, Any], summary=None):
        self.spec = spec
        self.graph = graph
        self.instances = instances
        self.summary = summary

    def run(self, duration_s: Optional[float] = None, **kw) -> int:
        d = self.spec.duration_s if duration_s is None else duration_s
        return self.graph.run(None if d is None else int(round(d * 1e9)), **kw)

    def summary_result(self) -> dict:
        if self.summary is None:
            return {}
        res = self.summary.result()
        if not isinstance(res, dict):
            raise GraphError(f"summary hook {self.spec.summary} result() returned "
                             f"{type(res).__name__}, expected a dict", file=self.spec.path)
        return res


def build_local(graph_or_spec, *, params_files: Sequence[str] = (), sets: Sequence[str] = (),
                log_stream=None, log_level: str = "INFO", with_summary: bool = True,
                graph=None) -> BuiltGraph:
    """Load (if needed) and construct every node of a graph on a new LocalGraph."""
    from .backends.local import LocalGraph
    spec = graph_or_spec if isinstance(graph_or_spec, GraphSpec) else load_graph(graph_or_spec)
    params_files = [os.fspath(p) for p in params_files]
    check_cli_params(spec, params_files, sets)
    g = graph if graph is not None else LocalGraph(log_stream=log_stream, log_level=log_level)
    classes = {n.name: resolve_executable(n.executable, graph_file=spec.path, node=n.name)
               for n in spec.nodes}
    instances: Dict[str, Any] = {}
    declared: Dict[str, List[str]] = {}
    for n in spec.nodes:
        overrides = graph_params(spec, n, params_files, sets)
        handle = g.create_node(n.name, parameters=overrides, remaps=n.remaps)
        instances[n.name] = construct_node(classes[n.name], handle, overrides)
        handle.check_unknown_parameters()
        declared[n.name] = handle.declared_parameter_names()
    shared = wildcard_params(spec, params_files, sets)
    summary = None
    if with_summary and spec.summary:
        try:
            cls = import_target(spec.summary)
        except (ImportError, AttributeError) as exc:
            raise GraphError(f"summary hook '{spec.summary}' cannot be loaded: "
                             f"{type(exc).__name__}: {exc}", file=spec.path) from exc
        sname = f"{spec.name}_summary" if _NODE_NAME.match(f"{spec.name}_summary") else "summary"
        # the hook gets the shared /** parameters (and only those): it may declare e.g. line.*
        handle = g.create_node(sname, parameters=shared)
        summary = construct_node(cls, handle, shared)
        handle.check_unknown_parameters()
        declared[sname] = handle.declared_parameter_names()
    if summary is not None or not spec.summary:
        # a /** key that no node (nor the hook) declares is a typo; unknowable without the hook
        check_wildcard_keys_declared(shared, declared, spec.name)
    return BuiltGraph(spec, g, instances, summary)


__all__ = ["NodeSpec", "GraphSpec", "BuiltGraph", "config_dirs", "known_graphs", "find_graph",
           "load_graph", "node_entry_points", "cli_entry_points", "import_target",
           "resolve_executable", "graph_params", "wildcard_params", "check_cli_params", "construct_node",
           "build_local", "SET_SOURCE"]
