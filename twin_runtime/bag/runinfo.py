"""What a bag carries about its run: the resolved parameters of every node, and the graph.

Every bag the project records (``pneumatic-twins run --record``, replay's ``twin_bag``, the
``recorder`` node under ``ros2 launch``) stores, in rosbag2's ``custom_data`` string map of
metadata.yaml (and of the MCAP's ``rosbag2`` metadata record):

* ``pneumatic_twins.params``: a ROS 2 params YAML text, one section per node of the graph with
  *every* parameter it declared (defaults, the graph's params files, ``--params`` and ``--set``
  resolved; ``use_sim_time`` left out), so that ``--params`` with this text rebuilds the run;
* ``pneumatic_twins.graph``: the graph's name; ``pneumatic_twins.graph_file``: its file.

``ros2 bag info`` and ``rosbags`` read metadata.yaml with the map as it is. ``plot`` and ``replay``
read it back (:func:`bag_params`): the bag's parameters are used unless ``--params`` is given, and
a difference between the two is said (:func:`differences`).
"""
from __future__ import annotations

import os
from typing import Dict, List, Optional, Tuple

__all__ = ["PARAMS_KEY", "GRAPH_KEY", "GRAPH_FILE_KEY", "resolved_params", "params_yaml",
           "custom_data_for", "bag_params", "differences", "write_params_file"]

PARAMS_KEY = "pneumatic_twins.params"
GRAPH_KEY = "pneumatic_twins.graph"
GRAPH_FILE_KEY = "pneumatic_twins.graph_file"
_SKIP = ("use_sim_time",)


def _plain(v):
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item") and not isinstance(v, (str, bytes)):
        try:
            return v.item()
        except (TypeError, ValueError):
            pass
    return v


def resolved_params(built, nodes=None) -> Dict[str, dict]:
    """``{node: {"ros__parameters": nested values}}`` of a graph built on the local backend
    (``twin_runtime.graph.build_local``): every parameter each node declared, as resolved.
    ``nodes``: the node names (default: the graph's nodes, not the summary hook)."""
    from ..params import unflatten
    g = built.graph
    names = list(nodes) if nodes is not None else [n.name for n in built.spec.nodes]
    out = {}
    for name in names:
        node = g.nodes.get(name)
        if node is None:
            continue
        flat = {k: _plain(node.get_parameter(k).value) for k in node.declared_parameter_names()
                if k not in _SKIP}
        out[name] = {"ros__parameters": unflatten(dict(sorted(flat.items())))}
    return out


def params_yaml(params: Dict[str, dict]) -> str:
    import yaml
    return yaml.safe_dump(params, sort_keys=False, default_flow_style=False)


def custom_data_for(built, nodes=None) -> Dict[str, str]:
    """The ``custom_data`` entries of a run of ``built``."""
    spec = built.spec
    data = {PARAMS_KEY: params_yaml(resolved_params(built, nodes)), GRAPH_KEY: str(spec.name)}
    if getattr(spec, "path", None):
        data[GRAPH_FILE_KEY] = os.fspath(spec.path)
    return data


def bag_params(bag) -> Tuple[Optional[dict], Optional[str]]:
    """``(params dict or None, graph name or None)`` stored in a bag (None for a bag without
    them: older bags, field imports)."""
    import yaml
    from .reader import custom_data
    cd = custom_data(bag)
    text = cd.get(PARAMS_KEY)
    params = None
    if text:
        try:
            params = yaml.safe_load(text)
        except yaml.YAMLError:
            params = None
        if not isinstance(params, dict):
            params = None
    return params, cd.get(GRAPH_KEY)


def write_params_file(params: Dict[str, dict], path, drop=()) -> str:
    """Write ``params`` (without the sections of ``drop``) as a params YAML file; its path."""
    kept = {k: v for k, v in params.items() if k.lstrip("/") not in set(drop)}
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(params_yaml(kept))
    return os.fspath(path)


def differences(a: Dict[str, dict], b: Dict[str, dict], limit: int = 5) -> List[str]:
    """``node.key: A vs B`` for the parameters that differ between two resolved sets (nodes in
    both), at most ``limit`` (then ``... and N more``)."""
    from ..params import flatten
    out = []
    for node in a:
        if node not in b:
            continue
        fa = flatten((a[node] or {}).get("ros__parameters", {}) or {})
        fb = flatten((b[node] or {}).get("ros__parameters", {}) or {})
        for k in sorted(set(fa) | set(fb)):
            if k in _SKIP:
                continue
            if fa.get(k, "(unset)") != fb.get(k, "(unset)"):
                out.append(f"{node}.{k}: {fa.get(k, '(unset)')!r} vs {fb.get(k, '(unset)')!r}")
    if len(out) > limit:
        out = out[:limit] + [f"... and {len(out) - limit} more"]
    return out
