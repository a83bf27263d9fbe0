"""ROS 2 parameters: files, values and specs, node-side declaration, and the one-line errors.

Four rooms, each with one job (imports point down the list):

* :mod:`.errors`: :class:`ParameterError` (file, node, key, value, accepted range: one line, exit
  status 2; the one class of ``twin_spec.errors``), :class:`GraphError`, and how a model's error
  is placed in its file and node;
* :mod:`.values`: nested trees and dotted names, the typing rules of overrides, descriptors from
  the ``twin_spec`` specs;
* :mod:`.files`: params YAML files, wildcard sections and ``--set`` overrides (``ParamSet``), and
  the unknown-key checks;
* :mod:`.declare`: :func:`declare_params` on a node handle and live tuning (the on-set callback).

Everything public is importable from ``twin_runtime.params``.
"""
from .errors import (
    API_SOURCE, BUILTIN_DEFAULT, GraphError, ParameterError, ROS_ARGS, ROS_ARGS_P, SET_PARAMETER,
    SET_SOURCE, SOURCE_LABELS, VARY_SOURCE, display_path, format_value, model_error_to_parameter_error)
from .files import (
    IMPLICIT_PARAMETERS, ParamSet, ParamSource, WILDCARD_PATTERNS, check_unknown_keys,
    check_wildcard_keys_declared, is_wildcard_pattern, load_params_file, node_patterns_match,
    node_section, other_node_keys, parse_set, read_yaml, safe_load)
from .values import (
    Descriptor, FieldsOf, check_parameter_name, coerce_value, describe, docstring_descriptions,
    flatten, flatten_specs, make_descriptor, type_word, unflatten)
from .declare import (SetParametersResult, declare_params)

__all__ = [
    "ParameterError", "GraphError", "ParamSet", "load_params_file", "parse_set", "flatten",
    "unflatten", "declare_params", "coerce_value", "format_value", "display_path",
    "node_patterns_match", "model_error_to_parameter_error", "check_unknown_keys",
    "node_section", "other_node_keys", "BUILTIN_DEFAULT",
    "ParamSource", "is_wildcard_pattern", "WILDCARD_PATTERNS", "check_wildcard_keys_declared",
    "Descriptor", "make_descriptor", "describe", "docstring_descriptions", "flatten_specs",
    "SET_PARAMETER", "SetParametersResult", "FieldsOf", "IMPLICIT_PARAMETERS", "SET_SOURCE",
    "safe_load", "read_yaml", "type_word", "check_parameter_name", "ROS_ARGS", "ROS_ARGS_P",
    "SOURCE_LABELS", "VARY_SOURCE", "API_SOURCE",
]
