"""Parameter values and their specs: nested trees <-> dotted names, the typing rules both backends
apply to overrides (an int where a float is declared is converted, another type refused), and the
ROS 2 descriptors made from a ``twin_spec.param`` field (description with unit, range, read-only).
"""
from __future__ import annotations

import array
import dataclasses
import math
import re
from typing import Any, Dict, List, Optional, Tuple

from .errors import ParameterError, format_value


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


def section_leaves(tree, prefix: str = "") -> List[Tuple[Any, Dict[str, str]]]:
    """(dataclass instance, {field: dotted name}) of every dataclass in ``tree`` with leaf fields
    (named as :func:`flatten_specs` names them): the sections whose checks a set of values passes
    through."""
    out: List[Tuple[Any, Dict[str, str]]] = []
    inst = tree.instance if isinstance(tree, FieldsOf) else tree
    leaves: Dict[str, str] = {}
    for k, v, md in _items(tree):
        group = md.get("group") if md else None
        name = f"{prefix}{group}.{k}" if group else f"{prefix}{k}"
        if _is_tree(v):
            out += section_leaves(v, name + ".")
        else:
            leaves[k] = name
    if leaves and dataclasses.is_dataclass(inst) and not isinstance(inst, type):
        out.append((inst, leaves))
    return out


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


# --------------------------------------------------------------------------- typing rules

#: (Python types, kind) in the order tested (a bool is an int too)
_KINDS = ((bool, "bool"), (int, "int"), (float, "float"), (str, "str"),
          ((bytes, bytearray), "bytes"), ((list, tuple, array.array), "list"))


def _kind(value) -> str:
    return next((k for types, k in _KINDS if isinstance(value, types)), type(value).__name__)


def _kind_text(kind: str) -> str:
    return {"float": "a float", "int": "an integer", "bool": "a bool (true/false)",
            "str": "a string", "list": "a list", "bytes": "bytes"}.get(kind, kind)


#: what a NaN or an infinity typed as plain text (``nan``, ``inf``) for a number is told
NAN_TEXT_HINT = "YAML writes NaN and infinity as .nan and .inf"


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
    hint = ""
    if dk in ("float", "int") and vk == "str" and value.strip().lower().lstrip("+-") in (
            "nan", "inf", "infinity"):
        hint = f" ({NAN_TEXT_HINT})"
    raise TypeError(f"{_kind_text(dk)}, got {_kind_text(vk)}{hint}")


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
    if not _is_tree(tree):
        return out
    inst = tree.instance if isinstance(tree, FieldsOf) else tree
    docs = {} if isinstance(tree, dict) else docstring_descriptions(type(inst))
    for k, v, _md in _items(tree):
        if _is_tree(v):
            out.update(_docstring_tree(v, f"{prefix}{k}."))
        elif k in docs:
            out[f"{prefix}{k}"] = docs[k]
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


_WORDS = {"bool": "BOOL", "int": "INTEGER", "float": "DOUBLE", "str": "STRING",
          "bytes": "BYTE_ARRAY"}


def type_word(value) -> str:
    """rclpy's Parameter.Type name of a Python value (as ``ros2 param describe`` prints it): a list
    is typed by its first element (empty: DOUBLE_ARRAY)."""
    kind = _kind(value)
    if kind == "list":
        v = list(value)
        first = _kind(v[0]) if v else "float"
        return {"bool": "BOOL_ARRAY", "int": "INTEGER_ARRAY", "str": "STRING_ARRAY"}.get(
            first, "DOUBLE_ARRAY")
    return _WORDS.get(kind, "NOT_SET")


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
