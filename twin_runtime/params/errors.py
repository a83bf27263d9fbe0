"""The one-line parameter errors: :class:`ParameterError` (file, node, key, value, accepted range;
exit status 2 in the CLI and the node executables) and how a model's error becomes one.

    error: config/porto_alegre.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = -5.0: accepted > 0 kg
"""
from __future__ import annotations

import array
import os
from typing import Any, Dict, Optional, Tuple

from twin_spec import ParameterError as _SpecParameterError

#: the source label of ``--set`` overrides
SET_SOURCE = "--set"

#: the source label used when a bad value is a node's built-in default (in no file)
BUILTIN_DEFAULT = "(built-in default)"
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
