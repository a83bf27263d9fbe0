"""What each twin shows: its view profile, from the entry point group ``pneumatic_twins.views``.

A profile (``aeromovel_twin.view.PROFILE``, ``antistall_twin.view.PROFILE``) is a plain dict: the twin's
name, its topic prefix, ``roles`` (synoptic element -> topic), ``charts`` (the synoptic's strip
charts), ``plots`` (the Foxglove / PlotJuggler layouts' tabs of plots: ``[tab, [[title, topics]]]``), whether it has a 3D ``scene``, and where
the geometry the views draw comes from (``params_node``'s ``params_prefix``.* parameters, the keys
``params_keys``). The twins own them; twin_runtime looks them up and never imports a twin.
"""
from __future__ import annotations

from importlib import metadata as _md
from typing import Dict, Iterable, List, Optional

__all__ = ["GROUP", "profiles", "profile_for_topics", "profile_named", "geometry_from_params",
           "role_topics", "plot_topics"]

GROUP = "pneumatic_twins.views"


def profiles() -> Dict[str, dict]:
    """{twin name: profile} of every installed view profile, sorted by name."""
    return {ep.name: ep.load() for ep in sorted(_md.entry_points(group=GROUP), key=lambda e: e.name)}


def profile_named(name: str) -> dict:
    """The profile of twin ``name``; ValueError (one line) naming the known ones."""
    known = profiles()
    if name not in known:
        raise ValueError(f"no view profile for twin {name!r} (known: {', '.join(known) or 'none'})")
    return known[name]


def profile_for_topics(topics: Iterable[str]) -> Optional[dict]:
    """The profile whose topic prefix most of ``topics`` carry (None when none does)."""
    topics = list(topics)
    n, best = max(((sum(t.startswith(prof["prefix"]) for t in topics), prof)
                   for prof in profiles().values()), key=lambda c: c[0], default=(0, None))
    return best if n > 0 else None


def geometry_from_params(profile: dict, params: Optional[dict]) -> Dict[str, float]:
    """``{key: value}`` of the profile's geometry keys from resolved parameters ``{node:
    {"ros__parameters": {...}}}`` (twin_runtime.bag.runinfo.resolved_params or a bag's); keys that
    are missing are left out."""
    node, prefix = profile.get("params_node"), profile.get("params_prefix")
    if not node or not params:
        return {}
    section = None
    for name, sec in params.items():
        if name.lstrip("/") == node:
            section = (sec or {}).get("ros__parameters", {}) or {}
    if section is None:
        return {}
    tree = section.get(prefix, {}) if prefix else section
    tree = tree if isinstance(tree, dict) else {}
    return {k: float(tree[k]) for k in profile.get("params_keys", ())
            if isinstance(tree.get(k), (int, float))}


def role_topics(profile: dict, available: Iterable[str]) -> Dict[str, str]:
    """{role: topic} of the profile's roles whose topic is in ``available``."""
    avail = set(available)
    return {r: t for r, t in profile["roles"].items() if t in avail}


def plot_topics(profile: dict) -> List[str]:
    """Every topic the profile's layout plots name, in order, once."""
    return list(dict.fromkeys(t for _tab, plots in profile["plots"] for _title, topics in plots
                              for t in topics))
