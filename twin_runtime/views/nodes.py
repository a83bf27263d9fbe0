"""The views as nodes of a graph: subscribers like any other node (DESIGN.md), read-only.

``SynopticNode`` (executable ``synoptic``: ``ros2 run pneumatic_twins synoptic``, or added to the
embedded runtime by ``pneumatic-twins view GRAPH``) serves the synoptic page of the topics it
subscribes to; ``FoxgloveViewNode`` (added by ``pneumatic-twins run GRAPH --live``) serves them to
Foxglove. Both subscribe through a TopicTap (twin_runtime.views.tap).

Parameters:

* ``twin``: the view profile (aeromovel, antistall); '' = the one whose prefix the topics carry;
* ``topics``: ``name=pkg/msg/Type`` items to subscribe to; empty = the profile's roles (the
  synoptic under ``ros2 run``: its topics and types are the profile's);
* ``host`` (default 127.0.0.1; another address is one warning line), ``port``;
* ``max_rate_hz``: the TopicTap cap per topic per wall second (default 0: every message; the CLI
  gives twin_runtime.views.tap.UNPACED_MAX_RATE_HZ to a run as fast as possible);
* the profile's geometry (``line.gasometro_m`` ... for the Aeromovel: under ROS 2 the twin's params
  file gives them through its ``/**`` section; NaN = not drawn).
"""
from __future__ import annotations

import math

from ..params import ParameterError
from .errors import LOCALHOST, ViewError, warn_host
from .profile import profile_for_topics, profile_named, role_topics
from .tap import TopicTap, parse_topics_param

__all__ = ["SynopticNode", "FoxgloveViewNode", "main"]


class _ViewNode:
    DEFAULT_PORT = 0

    def __init__(self, node):
        self.node = node
        name = node.get_name()

        def p(key, default):
            node.declare_parameter(key, default)
            return node.get_parameter(key).value

        twin = p("twin", "")
        raw_topics = p("topics", [""])    # a bad override: the ParameterError of the declaration
        try:
            topics = parse_topics_param(raw_topics)
        except ValueError as exc:
            raise ParameterError(str(exc), node=name, key="topics") from None
        self.host = p("host", LOCALHOST)
        self.port = int(p("port", self.DEFAULT_PORT))
        if not 0 <= self.port <= 65535:
            raise ParameterError(node=name, key="port", value=self.port,
                                 accepted="0..65535 (0: any free port)", has_value=True)
        max_rate = float(p("max_rate_hz", 0.0))
        try:
            self.profile = profile_named(twin) if twin else profile_for_topics(t for t, _ in topics)
        except ValueError as exc:
            raise ParameterError(str(exc), node=name, key="twin") from None
        if self.profile is None:
            raise ParameterError("no twin's topics among 'topics': give 'twin'", node=name,
                                 key="twin")
        prefix = self.profile.get("params_prefix")
        self.geometry = {}
        for k in self.profile.get("params_keys", ()):
            v = float(p(f"{prefix}.{k}", math.nan))
            if math.isfinite(v):
                self.geometry[k] = v
        if not topics:
            types = self.profile.get("types", {})
            topics = [(t, types.get(r, "std_msgs/msg/Float64"))
                      for r, t in self.profile["roles"].items()]
        warn_host(self.host)
        self.topics = topics
        try:
            self._start(max_rate)
        except ViewError as exc:
            raise ParameterError(str(exc), node=name) from None


class SynopticNode(_ViewNode):
    """Synoptic: serves the twin's synoptic web page (plant, valves, vehicle, strip charts) on 127.0.0.1."""

    DEFAULT_PORT = 8080

    def _start(self, max_rate):
        from .synoptic_data import LiveData
        from .synoptic_server import SynopticServer
        roles = role_topics(self.profile, [t for t, _ in self.topics])
        self.data = LiveData(self.profile, roles, self.geometry)
        self.server = SynopticServer(self.data, host=self.host, port=self.port).start()
        wanted = set(roles.values())
        self.tap = TopicTap(self.node, [t for t in self.topics if t[0] in wanted],
                            self.data.add, max_rate)
        self.node.get_logger().info(f"synoptic page: {self.server.url}")

    def close(self):
        self.tap.close()
        self.server.stop()


class FoxgloveViewNode(_ViewNode):
    """Foxglove view: a Foxglove WebSocket server with every topic (ros2msg + CDR) and the 3D scene."""

    DEFAULT_PORT = 8765

    def _start(self, max_rate):
        from .foxglove_bridge import FoxgloveBridge
        capped = max_rate > 0      # the tap's ticker sends the queue: one thread, not two
        self.bridge = FoxgloveBridge(host=self.host, port=self.port, profile=self.profile,
                                     geometry=self.geometry, sender_thread=not capped)
        for name, type_name in self.topics:
            self.bridge.add_topic(name, type_name)
        self.tap = TopicTap(self.node, self.topics, self.bridge.publish, max_rate,
                            on_tick=self.bridge.flush if capped else None)
        self.node.get_logger().info(f"Foxglove server: ws://{self.host}:{self.bridge.port}")

    def close(self):
        self.tap.close()
        self.bridge.stop()


def main(args=None):
    from ..node import run_node
    run_node(SynopticNode, "synoptic", args)
