"""ROS 2 params YAML files and ``--set`` overrides, loaded the same way by both backends.

A params file is ROS 2 params YAML::

    aeromovel_plant:              # node name ("/aeromovel_plant" and "/**" work too)
      ros__parameters:
        tick_s: 0.05
        vehicle:                  # nested mappings become dotted names: vehicle.mass_kg
          mass_kg: 10922.0

Several files merge in order (later wins), then ``--set node.key=value`` overrides (split at the
FIRST dot, because ROS node names have none; the value is parsed as a YAML scalar).

Wildcard sections (``/**:``, also ``**``, ``/**/*``, ``*``, ``/*``) go to every node, as in ROS 2;
``--set '/**.key=value'`` is the same for one key. Unknown keys follow rclpy, which ignores an
override a node never declares, and are stricter only where that cannot hurt: a key that reaches a
node only through wildcard sections is NOT an error for a node that does not declare it (a wildcard
section is meant for several nodes, each using its part), while a key in a node's own section (or
``--set node.key``) that the node does not declare is an error. ``ParamSet.for_node`` marks each
value's source with a :class:`ParamSource` (a ``str``: the file path or ``--set``) that says which
case it is; :func:`check_unknown_keys` reads it, on both backends.
"""
from __future__ import annotations

import copy
import difflib
import hashlib
import os
import re
from typing import Any, Dict, Iterable, List, Optional, Tuple

import yaml

from .errors import SET_SOURCE, ParameterError
from .values import flatten, unflatten


#: parameters every node has without declaring them itself
IMPLICIT_PARAMETERS = ("use_sim_time",)


# libyaml's parser when PyYAML was built with it (Debian/Ubuntu's python3-yaml and the PyPI wheels
# are): the same safe loading, ~10x faster than the pure-Python parser on our params files.
_SafeBase = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class RosSafeLoader(_SafeBase):
    """yaml.SafeLoader (safe loading: plain data only) that also reads ``1e3`` / ``1.5e-3`` as floats.

    PyYAML follows YAML 1.1, where a float needs a dot (``1e3`` is the string '1e3'); ROS 2's
    params parser (rcl_yaml_param_parser: strtol, then strtod) reads it as the double 1000.0. This
    loader resolves such scalars as floats so that both backends see the same values.
    """


RosSafeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


# launch_ros writes list parameters of a launch file to its temporary params file as Python
# tuples (yaml.dump: ``!!python/tuple [a, b]``); rcl reads them as sequences, and so do we.
RosSafeLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                              lambda loader, node: loader.construct_sequence(node))


def safe_load(stream):
    """``yaml.load`` with :class:`RosSafeLoader` (a SafeLoader: no Python objects)."""
    return yaml.load(stream, Loader=RosSafeLoader)  # noqa: S506 - SafeLoader subclass


# --------------------------------------------------------------------------- loading files

#: node keys of a params file (or ``--set`` node parts) that select every node (our nodes live in /)
WILDCARD_PATTERNS = ("/**", "**", "/**/*", "*", "/*")


def is_wildcard_pattern(pattern: str) -> bool:
    """Is a params-file node key a wildcard (``/**`` ...) rather than one node's own section?"""
    return isinstance(pattern, str) and pattern.strip() in WILDCARD_PATTERNS


class ParamSource(str):
    """The source label of a parameter value (a file path or ``--set``: this ``str``), with where the
    key was set for the node.

    ``wildcard_only``: every section that set the key for this node was a wildcard (``/**``);
    ``own`` / ``own_value``: the last source that set it in the node's own section and its value
    there (None when wildcard_only), which an "unknown key" error names.
    """

    def __new__(cls, source, own=None, own_value=None):
        self = super().__new__(cls, source)
        self.own = None if own is None else str(own)
        self.own_value = own_value
        return self

    @property
    def wildcard_only(self) -> bool:
        return self.own is None

    def __reduce__(self):
        return (ParamSource, (str(self), self.own, self.own_value))


def node_patterns_match(pattern: str, node_name: str, namespace: str = "/") -> bool:
    """Does a params-file node key (``name``, ``/name``, ``/ns/name``, ``/**``, ``**``) select us?"""
    p = pattern.strip()
    if p in WILDCARD_PATTERNS:
        return True
    fq = (namespace.rstrip("/") + "/" + node_name) if namespace else "/" + node_name
    if p == node_name or p == fq or p == "/" + node_name:
        return True
    return p.startswith("/**/") and p[4:] == node_name


def _yaml_error_line(path, exc: yaml.YAMLError) -> ParameterError:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).split("\n")[0]
    where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
    return ParameterError(f"{where}YAML syntax error: {problem}", file=path)


def read_yaml(path, what: str = "file") -> Any:
    """yaml.safe_load a file; every failure is a one-line ParameterError naming the file."""
    if not os.path.exists(path):
        raise ParameterError(f"{what} not found", file=path)
    if os.path.isdir(path):
        raise ParameterError(f"is a directory, expected a {what}", file=path)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            return safe_load(fh)
    except yaml.YAMLError as exc:
        raise _yaml_error_line(path, exc) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"cannot read: {exc}", file=path) from None


#: parsed params files by (path, content): a graph's nodes share its files, and a sweep builds the
#: same graph for every run (each file is parsed once, not once per node and run)
_PARSED: Dict[Tuple[str, bytes], List[Tuple[str, Dict[str, Any]]]] = {}


def load_params_file(path) -> List[Tuple[str, Dict[str, Any]]]:
    """Read one ROS 2 params file -> [(node pattern, {dotted key: value})] in file order (a fresh
    copy: the caller may change it)."""
    try:
        with open(path, "rb") as fh:
            key = (os.path.abspath(path), hashlib.sha1(fh.read()).digest())
    except OSError:
        return _parse_params_file(path)             # read_yaml says what is wrong
    if key not in _PARSED:
        _PARSED[key] = _parse_params_file(path)
    return copy.deepcopy(_PARSED[key])


def _parse_params_file(path) -> List[Tuple[str, Dict[str, Any]]]:
    data = read_yaml(path, "parameters file")
    if data is None:
        return []
    if not isinstance(data, dict):
        raise ParameterError("expected a mapping 'node_name: {ros__parameters: {...}}' at top level",
                             file=path)
    sections = []
    for pattern, body in data.items():
        if not isinstance(pattern, str):
            raise ParameterError(f"node name {pattern!r} is not a string", file=path)
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ParameterError(f"node '{pattern}': expected a 'ros__parameters:' mapping",
                                 file=path)
        extra = [k for k in body if k != "ros__parameters"]
        if extra:
            raise ParameterError(f"node '{pattern}': unexpected key '{extra[0]}' beside "
                                 "'ros__parameters' (namespaced sections are not supported)",
                                 file=path)
        params = body["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParameterError(f"node '{pattern}': 'ros__parameters' must be a mapping", file=path)
        sections.append((pattern, flatten(params)))
    return sections


def parse_set(text: str) -> Tuple[str, str, Any]:
    """``node.key=value`` -> (node, key, value); split at the first '=' and then the FIRST dot."""
    if "=" not in text:
        raise ParameterError(f"--set {text!r}: expected node.key=value")
    lhs, raw = text.split("=", 1)
    lhs = lhs.strip()
    if "." not in lhs:
        raise ParameterError(f"--set {text!r}: expected node.key=value (no '.' in {lhs!r})")
    node, key = lhs.split(".", 1)
    if not node or not key:
        raise ParameterError(f"--set {text!r}: expected node.key=value")
    raw = raw.strip()
    try:
        value = safe_load(raw) if raw else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, dict):
        raise ParameterError(f"--set {text!r}: value must be a scalar or a list")
    return node, key, value


class ParamSet:
    """Parameters from several files plus ``--set`` overrides, merged in the order added.

    ``for_node(name)`` -> {dotted key: (value, source)} where source is the file path (or '--set')
    that set the winning value.
    """

    def __init__(self):
        self._sections: List[Tuple[str, str, Dict[str, Any]]] = []  # (source, pattern, flat)

    def add_file(self, path) -> "ParamSet":
        path = os.fspath(path)
        for pattern, flat in load_params_file(path):
            self._sections.append((path, pattern, flat))
        return self

    def add_files(self, paths: Iterable) -> "ParamSet":
        for p in paths:
            self.add_file(p)
        return self

    def add_set(self, text: str) -> "ParamSet":
        node, key, value = parse_set(text)
        self._sections.append((SET_SOURCE, node, {key: value}))
        return self

    def patterns(self, sources: Optional[Iterable[str]] = None) -> List[Tuple[str, str]]:
        """(source, node pattern) of every section (optionally only from the given sources)."""
        src = None if sources is None else set(sources)
        return [(s, p) for s, p, _ in self._sections if src is None or s in src]

    def for_node(self, node_name: str, namespace: str = "/") -> Dict[str, Tuple[Any, str]]:
        """{dotted key: (value, ParamSource)} of every section that selects the node (later wins).

        The source is the winning file (or '--set'); its ``own`` is the last source that set the key
        in the node's own section, None if only wildcard sections did (see :class:`ParamSource`).
        """
        won: Dict[str, Tuple[Any, str]] = {}
        own: Dict[str, Tuple[Any, str]] = {}
        for source, pattern, flat in self._sections:
            if node_patterns_match(pattern, node_name, namespace):
                wild = is_wildcard_pattern(pattern)
                for k, v in flat.items():
                    won[k] = (v, source)
                    if not wild:
                        own[k] = (v, source)
        out: Dict[str, Tuple[Any, str]] = {}
        for k, (v, src) in won.items():
            own_value, own_source = own.get(k, (None, None))
            out[k] = (v, ParamSource(src, own_source, own_value))
        return out

    def wildcard(self) -> Dict[str, Tuple[Any, str]]:
        """{dotted key: (value, ParamSource)} of the wildcard (``/**``) sections only (later wins).

        What an observer that is no node of the graph (a summary hook) gets: the parameters every
        node shares, and none of a particular node's.
        """
        return {k: (v, ParamSource(source)) for source, pattern, flat in self._sections
                if is_wildcard_pattern(pattern) for k, v in flat.items()}


def node_section(paths, node_name: str, exclude: Iterable[str] = (), sets: Iterable[str] = ()) -> dict:
    """The nested parameters a node called ``node_name`` gets from ROS 2 params files (its own and
    the ``/**`` sections, later files winning) and ``--set``s, without the top-level keys in
    ``exclude`` (a node's own keys that are no model parameters). For notebooks and analysis
    commands, which build a model's parameters from what ``pneumatic-twins run`` reads. Raises
    ParameterError."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    skip = set(exclude)
    ps = ParamSet().add_files(paths)
    for s in sets:
        ps.add_set(s)
    section = ps.for_node(node_name)
    return unflatten({k: v for k, (v, _) in section.items() if k.split(".")[0] not in skip})


def other_node_keys(paths, taken_nodes: Iterable[str]) -> List[str]:
    """``node.key`` of every key the params files give to nodes other than ``taken_nodes`` (their
    own sections, not what ``/**`` gives every node), in file order, keys sorted per node: what a
    loader that reads only ``taken_nodes`` leaves unused. Raises ParameterError."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    ps = ParamSet().add_files(paths)
    taken = set(taken_nodes)
    shared = set(ps.for_node("__no_such_node__"))
    out = []
    for pat in dict.fromkeys(pat for _, pat in ps.patterns()):
        name = pat.lstrip("/")
        if pat in WILDCARD_PATTERNS or name in taken:
            continue
        out += [f"{name}.{k}" for k in sorted(ps.for_node(name)) if k not in shared]
    return out

def check_unknown_keys(node_name: str, overrides: Dict[str, Tuple[Any, str]],
                       declared: Iterable[str]) -> None:
    """Raise ParameterError for the first override key the node never declared.

    A key set for the node only by wildcard sections (its source a :class:`ParamSource` with
    ``wildcard_only``) is skipped: it is meant for the nodes that declare it (rclpy ignores it too).
    A key in the node's own section is an error, naming that section's file.
    """
    declared = set(declared)
    for key, (value, source) in overrides.items():
        if key in declared or key in IMPLICIT_PARAMETERS:
            continue
        if isinstance(source, ParamSource):
            if source.wildcard_only:
                continue
            source, value = source.own, source.own_value
        close = difflib.get_close_matches(key, sorted(declared), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ParameterError(f"unknown key, not declared by this node{hint}", file=source,
                             node=node_name, key=key, value=value, has_value=True)


def check_wildcard_keys_declared(wildcard: Dict[str, Tuple[Any, str]],
                                 declared_by_node: Dict[str, Iterable[str]],
                                 graph_name: str = "") -> None:
    """Raise ParameterError for the first wildcard (``/**``) key that NO node of a graph declares.

    ``wildcard``: {key: (value, source)} (``ParamSet.wildcard()``); ``declared_by_node``: {node
    name: declared names}. A key no node uses is a typo (``line.ppu`` for ``line.ppu_m``) that the
    per-node check lets through by design; a whole graph built in one process can still catch it.
    """
    declared = set(IMPLICIT_PARAMETERS)
    for names in declared_by_node.values():
        declared.update(names)
    for key, (value, source) in wildcard.items():
        if key in declared:
            continue
        close = difflib.get_close_matches(key, sorted(declared), n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        where = f" of graph '{graph_name}'" if graph_name else ""
        raise ParameterError(f"unknown key, declared by no node{where}{hint}", file=source,
                             node="/**", key=key, value=value, has_value=True)
