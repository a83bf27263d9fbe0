"""The one user-input error of the package: :class:`ParameterError` (exit status 2, one line).

Every error a user can cause (a bad parameter, parameters file, graph file, bag, field log, command
option) is this class or a subclass of it. The CLIs and the node executables catch this one base
class and print :meth:`ParameterError.line` (``error: ...``, never a line break, no traceback) with
exit status :attr:`ParameterError.exit_code` (2):

    error: config/porto_alegre.yaml: node 'aeromovel_plant': key 'vehicle.mass_kg' = -5.0: accepted > 0 kg

It lives here, in the lowest layer (pure Python, standard library only), so that the models and
controllers (``twin_spec`` users) and the runtime raise the same class. A model or controller does
not know the file or node of a value: it raises the short form ``ParameterError(KEY, VALUE,
ACCEPTED)``, which the runtime places (file and node, ``model_error_to_parameter_error``).
"""
from __future__ import annotations

import array
import os
from typing import Any, Optional

__all__ = ["ParameterError", "SET_SOURCE", "ROS_ARGS_P", "ROS_ARGS", "BUILTIN_DEFAULT",
           "SET_PARAMETER", "VARY_SOURCE", "API_SOURCE", "SOURCE_LABELS", "display_path",
           "format_value"]

# The source labels: where a parameter value came from, the first part of every message about it
# (an error line, a hint). One label per source, these and nowhere else; a params file is named by
# its path. What a user typed is named as typed; the others are in parentheses.

#: ``pneumatic-twins run|sweep|view ... --set node.key=value``
SET_SOURCE = "--set"
#: ``ros2 run ... --ros-args -p key:=value``
ROS_ARGS_P = "--ros-args -p"
#: the ROS command line of a node when it is not known whether ``-p`` or a ``--params-file`` (of
#: the command line or of a launch file) gave the value
ROS_ARGS = "--ros-args"
#: a node's built-in default (in no file, no option)
BUILTIN_DEFAULT = "(built-in default)"
#: a value set on the running node (``ros2 param set``, ``set_parameters``)
SET_PARAMETER = "(set on the running node)"
#: ``pneumatic-twins sweep ... --vary node.key=...`` (one run's value)
VARY_SOURCE = "--vary"
#: a value given to a node in Python (``LocalGraph.create_node(parameters=...)`` without a source)
API_SOURCE = "(api)"

SOURCE_LABELS = (SET_SOURCE, ROS_ARGS_P, ROS_ARGS, BUILTIN_DEFAULT, SET_PARAMETER, VARY_SOURCE,
                 API_SOURCE)

_NO_VALUE = object()


def display_path(path) -> str:
    """A path as the user should read it: relative to the working directory when inside it."""
    path = os.fspath(path)
    if path.startswith("(") or path in SOURCE_LABELS:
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


class ParameterError(ValueError):
    """A bad parameter, parameters file, graph file or other user input: one line, exit status 2.

    Two forms:

    * ``ParameterError(KEY, VALUE, ACCEPTED)``: a model's or controller's bad value (``key`` dotted
      as ``<section>.<field>``, ``accepted`` human text with the unit); the line is
      ``key 'K' = V: accepted A`` until the runtime places it in a file and node;
    * ``ParameterError(MESSAGE, file=, node=, key=, value=, accepted=)``: the line is
      ``FILE: node 'N': key 'K' = V: accepted A: MESSAGE``, each part only when given (``value``
      shown when given, or as ``has_value`` says).
    """

    exit_code = 2

    def __init__(self, *args, file=None, node: Optional[str] = None, key: Optional[str] = None,
                 value: Any = _NO_VALUE, accepted: Optional[str] = None, has_value: bool = None):
        message = ""
        if len(args) == 3:        # the short form of the models and controllers
            key, value, accepted = args
            key, accepted = str(key), str(accepted)
        elif len(args) == 1:
            message = args[0]
        elif args:
            raise TypeError("ParameterError(KEY, VALUE, ACCEPTED) or ParameterError(MESSAGE, ...)")
        given = value is not _NO_VALUE
        self.file = None if file is None else os.fspath(file)
        self.node = node
        self.key = key
        self.value = value if given else None
        self.accepted = accepted
        self.detail = message
        self.has_value = given if has_value is None else has_value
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

