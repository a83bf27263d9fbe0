"""The data of the synoptic page: what the browser is sent, live or from a bag (plain dicts, JSON).

Messages to the page (``type``):

* ``config``: ``mode`` (live | replay), ``twin``, ``roles`` ({role: topic} present), ``charts`` and
  ``geometry`` (the profile's, twin_runtime.views.profile), ``window_s`` (the strip charts' span),
  ``t_start``/``t_end`` [s] (replay);
* ``samples``: ``{role: [[t_s...], [value...]]}``, each role's samples in time order (numbers, or
  strings for String topics; None for a non-finite number). The page shows at time t the last
  sample at or before t.

``LiveData`` collects them from a running graph (``add(topic, t_ns, msg)``, called by the view
node's TopicTap in the runtime's thread) and hands the page the last ``window_s`` on connect
(``snapshot``) and then what came since (``take``). ``BagData`` reads a bag's role topics once
(twin_runtime.bag.reader) and sends them whole: the page plays them back itself (slider, play/pause,
speed), so a seek is exact and nothing the browser does reaches the server.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from typing import Dict, Optional

from .profile import geometry_from_params, profile_for_topics, role_topics

__all__ = ["LiveData", "BagData", "value_of", "WINDOW_S"]

WINDOW_S = 60.0


def value_of(msg):
    """The shown value of a message: ``data`` as float (Float64, Int32, UInt8, Bool) or str."""
    v = msg.data if hasattr(msg, "data") else msg["data"]
    if isinstance(v, str):
        return v
    if isinstance(v, bool):
        return 1.0 if v else 0.0
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _config(mode: str, profile: dict, roles: Dict[str, str], geometry, **extra) -> dict:
    cfg = {"type": "config", "mode": mode, "twin": profile["twin"], "roles": roles,
           "charts": profile["charts"], "geometry": geometry, "window_s": WINDOW_S}
    cfg.update(extra)
    return cfg


class LiveData:
    """Samples of a live graph's role topics for the page (thread-safe)."""

    def __init__(self, profile: dict, roles: Dict[str, str], geometry: Dict[str, float],
                 window_s: float = WINDOW_S):
        self.profile = profile
        self.roles = dict(roles)
        self.geometry = dict(geometry)
        self.window_ns = int(window_s * 1e9)
        self._role_of = {t: r for r, t in self.roles.items()}
        self._history = {r: deque() for r in self.roles}
        self._pending = {r: ([], []) for r in self.roles}
        self._lock = threading.Lock()
        self.received = 0

    def add(self, topic: str, t_ns: int, msg) -> None:
        role = self._role_of.get(topic)
        if role is None:
            return
        v = value_of(msg)
        t_s = t_ns / 1e9
        with self._lock:
            h = self._history[role]
            h.append((t_ns, v))
            while h and h[0][0] < t_ns - self.window_ns:
                h.popleft()
            p = self._pending[role]
            p[0].append(t_s)
            p[1].append(v)
            self.received += 1

    def config(self) -> dict:
        return _config("live", self.profile, self.roles, self.geometry)

    def snapshot(self) -> dict:
        """The last window of every role (what a page that connects now starts from)."""
        with self._lock:
            samples = {r: [[t / 1e9 for t, _ in h], [v for _, v in h]]
                       for r, h in self._history.items() if h}
            # what is in the history is in the snapshot: not sent again by take()
            self._pending = {r: ([], []) for r in self.roles}
        return {"type": "samples", "samples": samples}

    def take(self) -> Optional[dict]:
        """The samples since the last take (or snapshot), None when there are none."""
        with self._lock:
            pending = {r: [t, v] for r, (t, v) in self._pending.items() if t}
            if not pending:
                return None
            self._pending = {r: ([], []) for r in self.roles}
        return {"type": "samples", "samples": pending}


class BagData:
    """A bag's role topics, read once, for the replay page."""

    def __init__(self, bag, profile: Optional[dict] = None):
        from ..bag.reader import info, read_columns
        from ..bag.runinfo import bag_params
        from .errors import ViewError
        inf = info(bag)
        topics = [t["name"] for t in inf["topics"]]
        self.profile = profile or profile_for_topics(topics)
        if self.profile is None:
            raise ViewError(f"{bag}: no twin's topics in this bag (topics: "
                            f"{', '.join(sorted(topics)) or 'none'})")
        self.roles = role_topics(self.profile, topics)
        params, _graph = bag_params(bag)
        self.geometry = geometry_from_params(self.profile, params)
        cols = read_columns(bag, list(self.roles.values()))
        self.samples = {r: [[t_ns / 1e9 for t_ns in cols[t][0]],
                            [value_of({"data": v}) for v in cols[t][1]]]
                        for r, t in self.roles.items() if t in cols}
        self.t_start = inf["start_ns"] / 1e9 if inf.get("start_ns") is not None else 0.0
        self.t_end = inf["end_ns"] / 1e9 if inf.get("end_ns") is not None else 0.0

    def config(self) -> dict:
        return _config("replay", self.profile, self.roles, self.geometry, t_start=self.t_start,
                       t_end=self.t_end)

    def snapshot(self) -> dict:
        return {"type": "samples", "samples": self.samples}

    def take(self) -> Optional[dict]:
        return None
