"""Node side: declaring a node's parameters from its spec (:func:`declare_params`, on both handles)
and live tuning: one on-set callback per node checks a set with the same spec as at start-up and
calls the node's hook.
"""
from __future__ import annotations

import array
from typing import Any, Callable, Dict, Optional, Tuple

from .errors import (BUILTIN_DEFAULT, ROS_ARGS, SET_PARAMETER, ParameterError, display_path,
                     user_side)
from .values import (coerce_value, make_descriptor, flatten_specs, _docstring_tree, section_leaves,
                     unflatten)


def _is_rclpy_node(node) -> bool:
    return any(c.__module__.startswith("rclpy") for c in type(node).__mro__)


#: on an rclpy node, {name: (value, source label)} of the command line's overrides when the backend
#: gives it (its attribution of ``-p`` and the ``--params-file``s: rcl does not say which set what)
RCLPY_SOURCES = "_twin_override_sources"


def _override_of(node, name):
    """(True, raw value, source or None) if a params file / -p / --set gives ``name``; None: an
    rclpy node whose backend did not say which of its ROS arguments gave it."""
    ov = getattr(node, "_overrides", None)          # LocalNode: {name: (value, source)}
    if isinstance(ov, dict) and name in ov:
        raw, source = ov[name]
        return True, raw, source
    ov = getattr(node, "_parameter_overrides", None)  # rclpy.node.Node: {name: Parameter}
    if isinstance(ov, dict) and name in ov:
        known = getattr(node, RCLPY_SOURCES, None) or {}
        return True, ov[name].value, known.get(name, (None, None))[1]
    return False, None, None


def _refused_sections(trees, prefix: str, values: Dict[str, Any]) -> set:
    """The dotted names of every section (a dataclass instance of the defaults) whose cross-field
    check refuses ``values`` ({dotted name: value}): the model will refuse them with its one error
    line, which carries the plausibility hint; a hint logged before it would be said twice."""
    import dataclasses
    refused = set()
    for tree in trees:
        for inst, names in section_leaves(tree, prefix):
            kw = {f: values[n] for f, n in names.items() if n in values}
            if not kw:
                continue
            try:
                dataclasses.replace(inst, **kw)
            except ValueError:
                refused.update(names.values())
            except Exception:  # noqa: BLE001 - not our check to judge: the hints are said
                pass
    return refused


def _checked(node_name, name, default, md, value, source, override=True):
    """``value`` of parameter ``name`` as the node gets it: an ``override`` converted to the
    default's type (an int where a float is declared), then held to the spec ``md``'s range;
    else ParameterError naming ``source``, the node, the key, the value and what is accepted."""
    from twin_spec import check_value
    try:
        if override:
            value = coerce_value(default, value)
        return check_value(name, value, md) if md else value
    except (TypeError, ParameterError) as exc:
        accepted = str(exc) if isinstance(exc, TypeError) else exc.accepted
        raise ParameterError(file=source, node=node_name, key=name, value=value,
                             accepted=accepted, has_value=True) from None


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
        default, md = self.specs[name]
        return _checked(self.node.get_name(), name, default, md, value, SET_PARAMETER)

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
            except ValueError as exc:     # a cross-field check: a ParameterError (short form)
                exc = user_side(exc, lambda k: int(k == name or name.endswith("." + k)))
                key = getattr(exc, "key", name)
                acc = getattr(exc, "accepted", str(exc))
                # the value of the key the check names (another key's: the one it holds now)
                shown = exc.value if key != name and getattr(exc, "has_value", False) else value
                err = ParameterError(file=SET_PARAMETER, node=self.node.get_name(), key=key,
                                     value=shown, accepted=acc, has_value=True)
                return _set_result(self.node, False, str(err))
        return _set_result(self.node, True, "")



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
    from twin_spec import plausibility_hint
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
    checked, hints = {}, {}
    for name, default in flat.items():
        if isinstance(default, tuple):
            default = list(default)
        if default is None:
            raise ValueError(f"declare_params: default of {name!r} is None; give a typed default")
        md = specs.get(name)
        has, raw, source = _override_of(node, name)
        checked[name] = (default, md, _checked(node_name, name, default, md,
                                              raw if has else default,
                                              source if has else BUILTIN_DEFAULT, override=has))
        hint = plausibility_hint(name, checked[name][2], md) if has and md else None
        if hint is not None:
            hints[name] = f"{display_path(ROS_ARGS if source is None else source)}: {hint}"
    if hints:
        refused = _refused_sections(trees, prefix, {n: v for n, (_d, _m, v) in checked.items()})
        for name, line in hints.items():
            if name not in refused:
                node.get_logger().warning(line)
    values = {}
    for name, (default, md, value) in checked.items():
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
