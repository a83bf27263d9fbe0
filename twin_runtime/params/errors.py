"""The one-line parameter errors: :class:`ParameterError` (file, node, key, value, accepted range;
exit status 2 in the CLI and the node executables; defined in ``twin_spec.errors``, the lowest
layer), :class:`GraphError`, and how a model's error is placed in its file and node.

    error: config/porto_alegre.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = -5.0: accepted > 0 kg
"""
from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

from twin_spec.errors import SET_SOURCE, ParameterError, display_path, format_value

__all__ = ["SET_SOURCE", "BUILTIN_DEFAULT", "ParameterError", "GraphError", "display_path",
           "format_value", "model_error_to_parameter_error"]

#: the source label used when a bad value is a node's built-in default (in no file)
BUILTIN_DEFAULT = "(built-in default)"


class GraphError(ParameterError):
    """A bad graph file, graph name, executable or wiring (one line, exit status 2)."""


def model_error_to_parameter_error(exc: BaseException, node_name: str,
                                   overrides: Dict[str, Tuple[Any, str]],
                                   current: Optional[Dict[str, Any]] = None
                                   ) -> Optional[ParameterError]:
    """A model's ValueError with ``.key``/``.accepted`` (duck-typed: a ParameterError in its short
    form, no file and no node) -> ParameterError with file+node; a ParameterError placed already
    (file or node known, or no key) is returned as it is.

    ``overrides``: {key: (value, source)} for that node, to name the file that set the bad value.
    Returns None when ``exc`` is not such an error.
    """
    if isinstance(exc, ParameterError) and (exc.file is not None or exc.node is not None
                                            or exc.key is None or exc.accepted is None):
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
    known = {**(current or {}), **{k: v for k, (v, _src) in overrides.items()}}  # overrides win
    has_value = hasattr(exc, "value") or key in known
    value = exc.value if hasattr(exc, "value") else known.get(key)
    return ParameterError(file=source or BUILTIN_DEFAULT, node=node_name, key=key, value=value,
                          accepted=str(accepted), has_value=has_value)

