"""The one-line parameter errors: :class:`ParameterError` (file, node, key, value, accepted range;
exit status 2 in the CLI and the node executables; defined in ``twin_spec.errors``, the lowest
layer), :class:`GraphError`, and how a model's error is placed in its file and node.

    error: config/porto_alegre.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = -5.0: accepted > 0 kg
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

from twin_spec.errors import (API_SOURCE, BUILTIN_DEFAULT, ROS_ARGS, ROS_ARGS_P, SET_PARAMETER,
                              SET_SOURCE, SOURCE_LABELS, VARY_SOURCE, ParameterError,
                              display_path, format_value)

__all__ = ["SET_SOURCE", "BUILTIN_DEFAULT", "ROS_ARGS", "ROS_ARGS_P", "SET_PARAMETER",
           "VARY_SOURCE", "API_SOURCE", "SOURCE_LABELS", "ParameterError", "GraphError", "display_path", "format_value",
           "model_error_to_parameter_error"]


class GraphError(ParameterError):
    """A bad graph file, graph name, executable or wiring (one line, exit status 2)."""


def _set_key(key: str, overrides: Dict[str, Tuple[Any, str]]) -> Optional[str]:
    """The key of ``overrides`` that set a model's ``key`` (the node may strip or add a prefix:
    matched on the dotted suffix too), or None."""
    for candidate in (key, key.split(".", 1)[-1]):
        if candidate in overrides:
            return candidate
    for k in overrides:
        if k.endswith("." + key) or key.endswith("." + k):
            return k
    return None


def user_side(exc: BaseException, rank) -> BaseException:
    """A cross-field error (``twin_spec.cross_field_error``: the refusal seen from either field,
    ``exc`` and ``exc.other``) from the side of the key the user set: ``exc.other`` when
    ``rank(its key)`` is higher (0 not set, 1 set in a params file, 2 on the command line), else
    ``exc``."""
    other = getattr(exc, "other", None)
    if other is not None and rank(str(other.key)) > rank(str(exc.key)):
        return other
    return exc


def _rank(key: str, overrides: Dict[str, Tuple[Any, str]]) -> int:
    """0: ``key`` not set; 1: set in a params file; 2: on the command line (``--set``, ``-p``, a
    sweep's ``--vary``: a source label that is an option)."""
    found = _set_key(key, overrides)
    if found is None:
        return 0
    return 2 if str(overrides[found][1]) in (SET_SOURCE, ROS_ARGS_P, VARY_SOURCE) else 1


def model_error_to_parameter_error(exc: BaseException, node_name: str,
                                   overrides: Dict[str, Tuple[Any, str]],
                                   current: Optional[Dict[str, Any]] = None
                                   ) -> Optional[ParameterError]:
    """A model's ValueError with ``.key``/``.accepted`` (duck-typed: a ParameterError in its short
    form, no file and no node) -> ParameterError with file+node; a ParameterError placed already
    (file or node known, or no key) is returned as it is.

    ``overrides``: {key: (value, source)} for that node, to name the file that set the bad value.
    A cross-field error names the key the user set (:func:`user_side`): with only
    ``valve.y_crack`` set, ``key 'valve.y_crack' = 2.0: accepted < valve.y_full = 0.009 m``.
    Returns None when ``exc`` is not such an error.
    """
    if isinstance(exc, ParameterError) and (exc.file is not None or exc.node is not None
                                            or exc.key is None or exc.accepted is None):
        return exc
    if not isinstance(exc, ValueError):
        return None
    exc = user_side(exc, lambda k: _rank(k, overrides))
    key = getattr(exc, "key", None)
    accepted = getattr(exc, "accepted", None)
    if key is None or accepted is None:
        return None
    key = str(key)
    source = None
    found = _set_key(key, overrides)
    if found is not None:
        key, source = found, overrides[found][1]
    known = {**(current or {}), **{k: v for k, (v, _src) in overrides.items()}}  # overrides win
    has_value = hasattr(exc, "value") or key in known
    value = exc.value if hasattr(exc, "value") else known.get(key)
    return ParameterError(file=source or BUILTIN_DEFAULT, node=node_name, key=key, value=value,
                          accepted=str(accepted), has_value=has_value)
