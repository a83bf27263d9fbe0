"""ROS 2 parameters YAML, loaded the same way by both backends, and the one-line parameter errors.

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

Every user mistake becomes a :class:`ParameterError` whose ``line()`` is the single line the CLI and
the node executables print before exiting with status 2 (docs/architecture.md)::

    error: config/porto_alegre.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = -5.0: accepted > 0 kg
"""
from __future__ import annotations

import array
import dataclasses
import difflib
import math
import os
import re
from typing import Any, Callable, Dict, Iterable, List, Optional, Tuple

import yaml

from twin_spec import ParameterError as _SpecParameterError

__all__ = [
    "ParameterError", "GraphError", "ParamSet", "load_params_file", "parse_set", "flatten", "unflatten",
    "declare_params", "coerce_value", "format_value", "display_path", "node_patterns_match",
    "model_error_to_parameter_error", "check_unknown_keys", "require_number",
    "NodeParameterValueError", "node_section", "other_node_keys", "BUILTIN_DEFAULT", "ParamSource",
    "is_wildcard_pattern", "WILDCARD_PATTERNS", "check_wildcard_keys_declared",
    "Descriptor", "make_descriptor", "describe", "docstring_descriptions", "flatten_specs",
    "SET_PARAMETER", "SetParametersResult", "FieldsOf",
]

#: the source label used when a bad value is a node's built-in default (in no file)
BUILTIN_DEFAULT = "(built-in default)"
#: the source label of ``--set`` overrides
SET_SOURCE = "--set"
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


def display_path(path) -> str:
    """A path as the user should read it: relative to the working directory when inside it."""
    path = os.fspath(path)
    if path.startswith("(") or path == SET_SOURCE:
        return path
    try:
        rel = os.path.relpath(path)
    except ValueError:  # other drive on Windows
        return path
    return path if rel.startswith("..") else rel


def format_value(value) -> str:
    """A parameter value as written in the error line (YAML-like: strings quoted)."""
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, array.array):
        value = list(value)
    return str(value)


class ParameterError(Exception):
    """A bad parameter, parameters file or graph file: one line for the user, exit status 2.

    With ``key`` given the line is ``FILE: node 'N': key 'K' = V: accepted A``; otherwise
    ``FILE: message`` (or just the message when no file is known).
    """

    exit_code = 2

    def __init__(self, message: str = "", *, file=None, node: Optional[str] = None,
                 key: Optional[str] = None, value: Any = None, accepted: Optional[str] = None,
                 has_value: bool = None):
        self.file = None if file is None else os.fspath(file)
        self.node = node
        self.key = key
        self.value = value
        self.accepted = accepted
        self.detail = message
        self.has_value = (value is not None) if has_value is None else has_value
        super().__init__(self._text())

    def _text(self) -> str:
        parts = []
        if self.file:
            parts.append(display_path(self.file))
        if self.node is not None:
            parts.append(f"node '{self.node}'")
        if self.key is not None:
            kv = f"key '{self.key}'"
            if self.has_value:
                kv += f" = {format_value(self.value)}"
            parts.append(kv)
        if self.accepted is not None:
            parts.append(f"accepted {self.accepted}")
        if self.detail:
            parts.append(self.detail)
        return ": ".join(parts) if parts else "parameter error"

    def line(self) -> str:
        """The single line to print (``error: ...``), never containing a line break: every
        character ``str.splitlines`` breaks at (\\n, \\r, \\v, \\f, \\x1c-\\x1e, \\x85, \\u2028,
        \\u2029: a ``--set`` argument or a YAML string may carry them) becomes a space."""
        return "error: " + " ".join(str(self).splitlines())


class GraphError(ParameterError):
    """A bad graph file, graph name, executable or wiring (one line, exit status 2)."""


# --------------------------------------------------------------------------- flatten / unflatten

class FieldsOf:
    """Some fields of a dataclass instance, with their specs: ``declare_params(node,
    FieldsOf(TripSequencerParams(), exclude=LINE_KEYS))`` declares the others' values with their
    descriptors (fields the node takes from elsewhere, e.g. the line, stay out)."""

    def __init__(self, instance, exclude=()):
        self.instance = instance
        self.exclude = frozenset(exclude)

    def fields(self):
        return [f for f in dataclasses.fields(self.instance) if f.name not in self.exclude]


def _items(tree):
    """(key, value, spec metadata or None) of a mapping or of a dataclass instance (its fields)."""
    if isinstance(tree, FieldsOf):
        return [(f.name, getattr(tree.instance, f.name), dict(f.metadata) or None)
                for f in tree.fields()]
    if dataclasses.is_dataclass(tree) and not isinstance(tree, type):
        return [(f.name, getattr(tree, f.name), dict(f.metadata) or None)
                for f in dataclasses.fields(tree)]
    return [(k, v, None) for k, v in tree.items()]


def _is_tree(v) -> bool:
    return isinstance(v, (dict, FieldsOf)) or (dataclasses.is_dataclass(v)
                                                and not isinstance(v, type))


def flatten_specs(tree, prefix: str = "") -> Tuple[Dict[str, Any], Dict[str, dict]]:
    """Like :func:`flatten`, and also {dotted.name: twin_spec metadata} for the leaves that are
    ``twin_spec.param`` fields of a dataclass in ``tree`` (a nested mapping whose values may be
    dataclass instances, e.g. ``{**AeromovelParams().sections(), "tick_s": 0.05}``)."""
    out: Dict[str, Any] = {}
    specs: Dict[str, dict] = {}
    for k, v, md in _items(tree):
        group = md.get("group") if md else None
        name = f"{prefix}{group}.{k}" if group else f"{prefix}{k}"
        if _is_tree(v):
            sub, sub_specs = flatten_specs(v, name + ".")
            out.update(sub)
            specs.update(sub_specs)
        else:
            out[name] = v
            if md:
                specs[name] = md
    return out, specs


def flatten(tree, prefix: str = "") -> Dict[str, Any]:
    """Nested mapping (or dataclass instance) -> {dotted.name: value} (the names rclpy gives nested
    YAML parameters)."""
    return flatten_specs(tree, prefix)[0]


def unflatten(flat: Dict[str, Any]) -> dict:
    """{dotted.name: value} -> nested dict."""
    tree: dict = {}
    for name, value in flat.items():
        node = tree
        *heads, last = name.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[last] = value
    return tree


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
    if p.startswith("/**/") and p[4:] == node_name:
        return True
    return False


def _yaml_error_line(path, exc: yaml.YAMLError) -> ParameterError:
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).split("\n")[0]
    where = f"line {mark.line + 1} column {mark.column + 1}: " if mark is not None else ""
    return ParameterError(f"{where}YAML syntax error: {problem}", file=path)


def read_yaml(path, what: str = "file") -> Any:
    """yaml.safe_load a file; every failure is a one-line ParameterError naming the file."""
    if not os.path.exists(path):
        return _raise(ParameterError(f"{what} not found", file=path))
    if os.path.isdir(path):
        return _raise(ParameterError(f"is a directory, expected a {what}", file=path))
    try:
        with open(path, "r", encoding="utf-8") as fh:
            return safe_load(fh)
    except yaml.YAMLError as exc:
        raise _yaml_error_line(path, exc) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(f"cannot read: {exc}", file=path) from None


def _raise(exc):
    raise exc


def load_params_file(path) -> List[Tuple[str, Dict[str, Any]]]:
    """Read one ROS 2 params file -> [(node pattern, {dotted key: value})] in file order."""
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

    def add_dict(self, node: str, values: dict, source: str = "(api)") -> "ParamSet":
        self._sections.append((source, node, flatten(values)))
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
        out: Dict[str, Tuple[Any, str]] = {}
        for source, pattern, flat in self._sections:
            if is_wildcard_pattern(pattern):
                for k, v in flat.items():
                    out[k] = (v, ParamSource(source))
        return out


def node_section(paths, node_name: str, exclude: Iterable[str] = ()) -> dict:
    """The nested parameters a node called ``node_name`` gets from ROS 2 params files (its own and
    the ``/**`` sections, later files winning), without the top-level keys in ``exclude`` (a node's
    own keys that are no model parameters). For notebooks and analysis commands, which build a
    model's parameters from the same files ``pneumatic-twins run`` reads. Raises ParameterError."""
    if isinstance(paths, (str, os.PathLike)):
        paths = [paths]
    skip = set(exclude)
    section = ParamSet().add_files(paths).for_node(node_name)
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

# --------------------------------------------------------------------------- typing rules

def _kind(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    if isinstance(value, str):
        return "str"
    if isinstance(value, (bytes, bytearray)):
        return "bytes"
    if isinstance(value, (list, tuple, array.array)):
        return "list"
    return type(value).__name__


def _kind_text(kind: str) -> str:
    return {"float": "a float", "int": "an integer", "bool": "a bool (true/false)",
            "str": "a string", "list": "a list", "bytes": "bytes"}.get(kind, kind)


def coerce_value(default, value):
    """Apply rclpy's static typing to an override: the default's type decides.

    Local-backend leniency (docs/architecture.md): an int where a float is declared is converted.
    Returns the converted value or raises TypeError whose text is the 'accepted ...' part.
    """
    if default is None:
        return value
    dk, vk = _kind(default), _kind(value)
    if dk == "float":
        if vk == "float":
            return value
        if vk == "int":
            return float(value)
    elif dk == vk and dk != "list":
        return value
    elif dk == "list":
        if vk != "list":
            raise TypeError(f"{_kind_text('list')}, got {_kind_text(vk)}")
        items = list(value)
        dflt = list(default)
        if not dflt:
            kinds = {_kind(v) for v in items}
            if len(kinds) > 1 and kinds != {"int", "float"}:
                raise TypeError("a list of one element type")
            return [float(v) for v in items] if kinds == {"int", "float"} else items
        ek = _kind(dflt[0])
        out = []
        for v in items:
            k = _kind(v)
            if ek == "float" and k in ("float", "int"):
                out.append(float(v))
            elif k == ek:
                out.append(v)
            else:
                raise TypeError(f"a list of {ek}, got an element {format_value(v)} "
                                f"({_kind_text(k)})")
        return out
    raise TypeError(f"{_kind_text(dk)}, got {_kind_text(vk)}")


def check_parameter_name(name: str) -> None:
    if not isinstance(name, str) or not name or name.startswith(".") or name.endswith(".") \
            or ".." in name or any(c.isspace() for c in name):
        raise ParameterError(f"invalid parameter name {name!r}")


# --------------------------------------------------------------------------- helpers for nodes

def docstring_descriptions(cls) -> Dict[str, str]:
    """{field: one-line text} from a dataclass docstring's ``name: text [unit]`` lines.

    A line ``    name: text`` (or ``a, b, c: text`` for several fields) starts an entry; deeper
    indented lines continue it. The text is collapsed to one line."""
    doc = getattr(cls, "__doc__", None) or ""
    out: Dict[str, str] = {}
    names: List[str] = []
    indent = None
    for raw in doc.splitlines():
        m = re.match(r"^(\s*)([A-Za-z_][A-Za-z0-9_]*(?:,\s*[A-Za-z_][A-Za-z0-9_]*)*):\s+(\S.*)$", raw)
        if m and (indent is None or len(m.group(1)) <= indent):
            indent = len(m.group(1))
            names = [n.strip() for n in m.group(2).split(",")]
            for n in names:
                out[n] = m.group(3).strip()
            continue
        lead = len(raw) - len(raw.lstrip())
        if names and raw.strip() and indent is not None and lead > indent:
            for n in names:
                out[n] += " " + raw.strip()
        else:
            names = []
    return out


def _docstring_tree(tree, prefix: str = "") -> Dict[str, str]:
    """{dotted name: docstring text} for the fields of the dataclasses in a defaults tree."""
    out: Dict[str, str] = {}
    if isinstance(tree, FieldsOf) or (dataclasses.is_dataclass(tree) and not isinstance(tree, type)):
        inst = tree.instance if isinstance(tree, FieldsOf) else tree
        docs = docstring_descriptions(type(inst))
        for f in (tree.fields() if isinstance(tree, FieldsOf) else dataclasses.fields(tree)):
            v = getattr(inst, f.name)
            if _is_tree(v):
                out.update(_docstring_tree(v, f"{prefix}{f.name}."))
            elif f.name in docs:
                out[f"{prefix}{f.name}"] = docs[f.name]
    elif isinstance(tree, dict):
        for k, v in tree.items():
            if _is_tree(v):
                out.update(_docstring_tree(v, f"{prefix}{k}."))
    return out


def describe(md: Optional[dict], text: str = "") -> str:
    """The one-line description of a parameter: its text (the spec's ``description``, else the
    docstring's), then ``[unit]`` when the text does not say it; the accepted range goes to the
    descriptor's ``additional_constraints``."""
    md = md or {}
    desc = " ".join((md.get("description") or text or "").split())
    unit = md.get("unit") or ""
    if unit and f"[{unit}]" not in desc:
        desc = (desc + " " if desc else "") + f"[{unit}]"
    if md.get("tunable"):
        desc += " (tunable on a running node)"
    return desc


#: bounds of a ROS 2 integer_range when the spec leaves a side open
INT64_MIN, INT64_MAX = -(2 ** 63), 2 ** 63 - 1


@dataclasses.dataclass
class Descriptor:
    """A ParameterDescriptor as plain data (rcl_interfaces/msg/ParameterDescriptor's fields).

    ``floating_point_range`` / ``integer_range``: [(from_value, to_value)] or []. The local
    backend enforces it as rclpy does; on rclpy :meth:`to_ros` makes the message."""

    name: str
    type: str                      # BOOL INTEGER DOUBLE STRING ..._ARRAY (rclpy Parameter.Type names)
    description: str = ""
    additional_constraints: str = ""
    read_only: bool = True
    floating_point_range: List[Tuple[float, float]] = dataclasses.field(default_factory=list)
    integer_range: List[Tuple[int, int]] = dataclasses.field(default_factory=list)

    def to_ros(self):
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
        from rclpy.parameter import Parameter as RosParameter
        d = ParameterDescriptor(name=self.name, type=int(RosParameter.Type[self.type].value),
                                description=self.description,
                                additional_constraints=self.additional_constraints,
                                read_only=self.read_only)
        if self.floating_point_range:
            lo, hi = self.floating_point_range[0]
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi),
                                                         step=0.0)]
        if self.integer_range:
            lo, hi = self.integer_range[0]
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        return d


def type_word(value) -> str:
    """rclpy's Parameter.Type name of a Python value (as ``ros2 param describe`` prints it)."""
    if isinstance(value, bool):
        return "BOOL"
    if isinstance(value, int):
        return "INTEGER"
    if isinstance(value, float):
        return "DOUBLE"
    if isinstance(value, str):
        return "STRING"
    if isinstance(value, (bytes, bytearray)):
        return "BYTE_ARRAY"
    if isinstance(value, (list, tuple, array.array)):
        v = list(value)
        if v and isinstance(v[0], bool):
            return "BOOL_ARRAY"
        if v and isinstance(v[0], int):
            return "INTEGER_ARRAY"
        if v and isinstance(v[0], str):
            return "STRING_ARRAY"
        return "DOUBLE_ARRAY"
    return "NOT_SET"


def make_descriptor(name: str, default, md: Optional[dict], text: str = "") -> Descriptor:
    """The descriptor of one parameter from its twin_spec metadata (None: no spec)."""
    from twin_spec import accepted_text
    md = md or {}
    d = Descriptor(name=name, type=type_word(default), description=describe(md, text),
                   read_only=not md.get("tunable", False))
    lo, hi = md.get("lo"), md.get("hi")
    if md and (lo is not None or hi is not None):
        d.additional_constraints = f"accepted {accepted_text(md)}"
        if md.get("integer"):
            ilo = INT64_MIN if lo is None else int(math.floor(lo)) + (1 if md.get("lo_open", True)
                                                                     and float(lo).is_integer() else 0)
            ihi = INT64_MAX if hi is None else int(math.ceil(hi)) - (1 if md.get("hi_open", False)
                                                                    and float(hi).is_integer() else 0)
            d.integer_range = [(ilo, ihi)]
        else:
            d.floating_point_range = [(-math.inf if lo is None else float(lo),
                                       math.inf if hi is None else float(hi))]
    return d


def _is_rclpy_node(node) -> bool:
    return any(c.__module__.startswith("rclpy") for c in type(node).__mro__)


def _override_of(node, name):
    """(True, raw value, source or None) if a params file / -p / --set gives ``name``."""
    ov = getattr(node, "_overrides", None)          # LocalNode: {name: (value, source)}
    if isinstance(ov, dict) and name in ov:
        raw, source = ov[name]
        return True, raw, source
    ov = getattr(node, "_parameter_overrides", None)  # rclpy.node.Node: {name: Parameter}
    if isinstance(ov, dict) and name in ov:
        return True, ov[name].value, None
    return False, None, None


class _TunableRegistry:
    """Per node: the spec of every parameter declared through declare_params and the on-change
    hooks; one on-set callback that validates tunable values with the same spec on both backends."""

    def __init__(self, node):
        self.node = node
        self.specs: Dict[str, Tuple[Any, Optional[dict]]] = {}   # name -> (default, md)
        self.hooks: Dict[str, Callable] = {}
        self.declared = set()     # rclpy calls on-set callbacks while declaring too: skip those
        node.add_on_set_parameters_callback(self.on_set)

    def check(self, name, value):
        """The value as the node gets it, or ParameterError (runtime one-line form)."""
        from twin_spec import check_value, ParameterError as SpecError
        default, md = self.specs[name]
        try:
            value = coerce_value(default, value)
        except TypeError as exc:
            raise ParameterError(file=SET_PARAMETER, node=self.node.get_name(), key=name,
                                 value=value, accepted=str(exc), has_value=True) from None
        if md:
            try:
                value = check_value(name, value, md)
            except SpecError as exc:
                raise ParameterError(file=SET_PARAMETER, node=self.node.get_name(), key=name,
                                     value=value, accepted=exc.accepted, has_value=True) from None
        return value

    def on_set(self, parameters):
        changes = []
        for p in parameters:
            if p.name not in self.declared:
                continue
            try:
                value = self.check(p.name, p.value)
            except ParameterError as exc:
                return _set_result(self.node, False, str(exc))
            changes.append((p.name, value))
        for name, value in changes:
            hook = self.hooks.get(name)
            if hook is None:
                continue
            try:
                hook(name, value)
            except ValueError as exc:     # a cross-field check: twin_spec.ParameterError
                key = getattr(exc, "key", name)
                acc = getattr(exc, "accepted", str(exc))
                err = ParameterError(file=SET_PARAMETER, node=self.node.get_name(), key=key,
                                     value=value, accepted=acc, has_value=True)
                return _set_result(self.node, False, str(err))
        return _set_result(self.node, True, "")


#: the source label of a value set on a running node (``ros2 param set``)
SET_PARAMETER = "(set on the running node)"


class SetParametersResult:
    """rcl_interfaces' SetParametersResult look-alike, what a set returns on the local backend."""

    __slots__ = ("successful", "reason")

    def __init__(self, successful=True, reason=""):
        self.successful = successful
        self.reason = reason


def _set_result(node, ok: bool, reason: str):
    if _is_rclpy_node(node):
        from rcl_interfaces.msg import SetParametersResult as RosResult
        return RosResult(successful=ok, reason=reason)
    return SetParametersResult(ok, reason)


def declare_params(node, defaults, prefix: str = "", on_change: Optional[Callable] = None) -> dict:
    """Declare every key of a (nested) defaults tree as a dotted parameter; return nested values.

    ``defaults``: a mapping, a dataclass instance (``twin_spec.Section``, or a dataclass of them
    such as ``AeromovelParams()``), or a list of those (merged). The ``twin_spec.param`` metadata
    of dataclass fields (``flatten_specs``) becomes each parameter's descriptor (:func:`make_descriptor`:
    description with the unit, ``floating_point_range``/``integer_range``, ``read_only`` unless
    ``tunable``), on both backends; a field without a ``description`` takes its line of the
    dataclass docstring (``name: text [unit]``, :func:`docstring_descriptions`). Parameters of
    plain mappings get a read-only descriptor without a range.

    Overrides (params files, ``-p``, ``--set``) are checked here, the same way on both backends:
    an int where a float is declared is converted; another type, or a value outside the spec's
    range, raises :class:`ParameterError` naming the node, key, value and accepted range.

    Tunable parameters: ``on_change(name, value)`` is the node's hook, called from the on-set
    callback (``ros2 param set``, ``set_parameters``) with the validated new value before it is
    stored; raising ``twin_spec.ParameterError`` (cross-field check) refuses the change with its
    text. Values set on a running node are checked with the same spec as at start-up.

    Works on both handles (``rclpy.node.Node`` and ``LocalNode``). Tuples become lists, arrays
    coming back from rclpy (``array.array``) become lists, so the result is plain Python data.
    """
    from twin_spec import ParameterError as SpecError
    from twin_spec import check_value, plausibility_hint
    trees = defaults if isinstance(defaults, list) else [defaults]
    flat: Dict[str, Any] = {}
    specs: Dict[str, dict] = {}
    docs: Dict[str, str] = {}
    for tree in trees:
        f, s = flatten_specs(tree, prefix)
        flat.update(f)
        specs.update(s)
        docs.update(_docstring_tree(tree, prefix))
    reg = getattr(node, "_twin_params", None)
    if reg is None:
        reg = _TunableRegistry(node)
        node._twin_params = reg
    rclpy_node = _is_rclpy_node(node)
    node_name = node.get_name()
    values = {}
    for name, default in flat.items():
        if isinstance(default, tuple):
            default = list(default)
        if default is None:
            raise ValueError(f"declare_params: default of {name!r} is None; give a typed default")
        md = specs.get(name)
        value = default
        has, raw, source = _override_of(node, name)
        if has:
            try:
                value = coerce_value(default, raw)
            except TypeError as exc:
                raise ParameterError(file=source, node=node_name, key=name, value=raw,
                                     accepted=str(exc), has_value=True) from None
        if md:
            try:
                value = check_value(name, value, md)
            except SpecError as exc:
                raise ParameterError(file=source if has else BUILTIN_DEFAULT, node=node_name,
                                     key=name, value=value, accepted=exc.accepted,
                                     has_value=True) from None
            hint = plausibility_hint(name, value, md) if has else None
            if hint is not None:
                node.get_logger().warning(f"{source}: {hint}")
        desc = make_descriptor(name, value, md, docs.get(name, ""))
        reg.specs[name] = (default, md)
        if on_change is not None and md and md.get("tunable"):
            reg.hooks[name] = on_change
        ros_desc = desc.to_ros() if rclpy_node else desc
        value = node.declare_parameter(name, value, ros_desc, ignore_override=True).value
        reg.declared.add(name)
        if isinstance(value, (array.array, tuple)):
            value = list(value)
        values[name[len(prefix):] if prefix else name] = value
    return unflatten(values)


def model_error_to_parameter_error(exc: BaseException, node_name: str,
                                   overrides: Dict[str, Tuple[Any, str]],
                                   current: Optional[Dict[str, Any]] = None
                                   ) -> Optional[ParameterError]:
    """A model's ValueError with ``.key``/``.accepted`` (duck-typed) -> ParameterError with file+node.

    ``overrides``: {key: (value, source)} for that node, to name the file that set the bad value.
    Returns None when ``exc`` is not such an error.
    """
    if isinstance(exc, ParameterError):
        return exc
    if not isinstance(exc, ValueError):
        return None
    key = getattr(exc, "key", None)
    accepted = getattr(exc, "accepted", None)
    if key is None or accepted is None:
        return None
    key = str(key)
    source = None
    for candidate in (key, key.split(".", 1)[-1]):
        if candidate in overrides:
            source = overrides[candidate][1]
            key = candidate
            break
    if source is None:
        # the model may use a prefix the node strips (or adds): match on the dotted suffix
        for k, (_, src) in overrides.items():
            if k.endswith("." + key) or key.endswith("." + k):
                source, key = src, k
                break
    if hasattr(exc, "value"):
        value = exc.value
    elif key in overrides:
        value = overrides[key][0]
    elif current and key in current:
        value = current[key]
    else:
        value = None
    has_value = hasattr(exc, "value") or key in overrides or bool(current and key in current)
    return ParameterError(file=source or BUILTIN_DEFAULT, node=node_name, key=key, value=value,
                          accepted=str(accepted), has_value=has_value)



#: a node's own parameter out of range: the one model/controller parameter error class,
#: ``twin_spec.ParameterError(key, value, accepted)`` (kept under this name for node code)
NodeParameterValueError = _SpecParameterError


def require_number(key: str, value: Any, ok, accepted: str) -> float:
    """``float(value)`` for a node parameter that must be a finite number (not a bool) with
    ``ok(value)`` true; else twin_spec.ParameterError naming ``accepted`` (text with unit).

    Prefer a ``twin_spec.Section`` of ``param`` fields passed to :func:`declare_params` (the one
    way to state a parameter: it also gives the ROS descriptor); no shipped node uses this any
    more."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not ok(value):
        raise NodeParameterValueError(key, value, accepted)
    return float(value)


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


def is_finite_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
