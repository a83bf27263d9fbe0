"""``recorder``: the project's bag recorder (twin_runtime.bag.recorder) as a ROS 2 node, so that one bag
format serves both backends.

``ros2 launch pneumatic_twins aeromovel.launch.py record:=runs/trip1`` adds it (off by default):
it subscribes to every topic the graph publishes (``topics``: ``name=type`` strings, the topics
``pneumatic-twins run --record`` records, computed by the launch file from the same graph) with
serialized (raw) subscriptions, and writes each message's CDR bytes at the node's ROS time (sim
time, ``use_sim_time``). In lockstep it is the last participant: the messages of a tick arrive
before it lets the tick through, so they are stamped with the time of the tick that caused them,
as the local backend stamps them.

Ending: on SIGINT, SIGTERM (once; repeats are ignored while it ends) or when the launch ends with
the graph, the backend stops spinning and calls :meth:`RecorderNode.close`: a complete bag (MCAP
summary and footer, metadata.yaml with the counts). Until then each 64 KiB chunk reaches the file as
soon as it is complete (the same ``Recorder`` as ``pneumatic-twins run --record``), so a SIGKILL
loses at most the chunk being filled (``pneumatic-twins bag recover`` adds the footer).

Parameters: ``bag`` (the rosbag2 directory to create; required), ``topics`` (``name=type`` list),
``custom_data`` (``key=value`` list: the bag's rosbag2 custom_data; the launch file gives it the
graph's resolved parameters, ``twin_runtime.bag.runinfo``).
The local backend has its recorder already (``pneumatic-twins run --record``): this node refuses to
run there.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass

from ..msg import class_for
from ..node import run_node
from ..params import ParameterError, declare_params

__all__ = ["RecorderNode", "main"]


@dataclass
class _Topic:
    name: str
    type_name: str


class RecorderNode:
    """Recorder: writes the graph's topics to a rosbag2 bag (MCAP) in sim time, with the project's recorder."""

    def __init__(self, node):
        self.node = node
        v = declare_params(node, {"bag": "", "topics": [""], "custom_data": [""]})
        if not v["bag"]:
            raise ParameterError(node=node.get_name(), key="bag", value="",
                                 accepted="the path of a new rosbag2 directory", has_value=True)
        if not any(c.__module__.startswith("rclpy") for c in type(node).__mro__):
            raise ParameterError("the recorder node runs under ROS 2; on the local backend use "
                                 "`pneumatic-twins run GRAPH --record DIR`", node=node.get_name())
        topics = []
        for item in v["topics"]:
            if not item:
                continue
            if "=" not in item:
                raise ParameterError(node=node.get_name(), key="topics", value=item,
                                     accepted="'name=type' items (std_msgs/msg/Float64)",
                                     has_value=True)
            name, type_ = item.split("=", 1)
            topics.append(_Topic(name, type_))
        from .recorder import Recorder
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        try:
            self.recorder = Recorder(v["bag"])
        except (ValueError, OSError) as exc:
            raise ParameterError(str(exc), node=node.get_name(), key="bag", value=v["bag"],
                                 has_value=True) from None
        # the run's parameters and graph (the launch file's twin_runtime.launch_support.graph_run_info)
        data = {}
        for item in v["custom_data"]:
            if item:
                k, sep, val = item.partition("=")
                if not sep:
                    raise ParameterError(node=node.get_name(), key="custom_data", value=item,
                                         accepted="'key=value' items", has_value=True)
                data[k] = val
        if data:
            self.recorder.set_custom_data(data)
        self._clock = node.get_clock()
        self.messages = 0
        # lockstep: what arrives between two ticks belongs to the next tick (the plant's outputs
        # of tick k come before /clock = k, the participants' after): kept, then written at the
        # tick's time when the backend lets the tick through (lockstep_tick), as the local
        # backend stamps them
        from ..clock import lockstep_config_of
        self._pending = [] if lockstep_config_of(node).role == "participant" else None
        self._last_clock = None
        for t in topics:
            cls = _ros_class(t.type_name)
            self.recorder.add_topic(t.name, t.type_name)
            qos = QoSProfile(depth=1000, reliability=(ReliabilityPolicy.BEST_EFFORT
                                                      if t.name == "/clock"
                                                      else ReliabilityPolicy.RELIABLE))
            node.create_subscription(cls, t.name, self._writer(t.name), qos, raw=True)

    def _writer(self, topic):
        write = self.recorder.write_serialized
        clock = self._clock
        pending = self._pending
        if pending is not None:
            if topic == "/clock":
                def keep_clock(data):
                    data = bytes(data)
                    if data != self._last_clock:     # not a re-sent /clock (lockstep waits)
                        self._last_clock = data
                        pending.append((topic, data))
                return keep_clock
            return lambda data: pending.append((topic, bytes(data)))

        def cb(data):
            write(topic, bytes(data), clock.now().nanoseconds)
            self.messages += 1
        return cb

    def lockstep_tick(self, t_ns: int) -> None:
        """The backend's lockstep gate let tick ``t_ns`` through and ran its callbacks: write what
        arrived for it, stamped ``t_ns``, before the tick is acknowledged."""
        pending = self._pending
        write = self.recorder.write_serialized
        for topic, data in pending:
            write(topic, data, t_ns)
        self.messages += len(pending)
        pending.clear()

    def close(self):
        """Called by the rclpy backend once the node has stopped spinning (SIGINT, SIGTERM, the
        graph's end): what arrived for a tick not let through yet (stamped with its /clock when
        that came, else the node's time), the MCAP summary and footer, then metadata.yaml
        (idempotent)."""
        if self._pending:
            t_ns = self._clock.now().nanoseconds
            for topic, data in self._pending:
                if topic == "/clock" and len(data) >= 12:       # CDR header, int32 sec, uint32 ns
                    sec, nsec = struct.unpack_from("<iI", data, 4)
                    t_ns = max(t_ns, sec * 1_000_000_000 + nsec)
            self.lockstep_tick(t_ns)
        self.recorder.close()
        self.node.get_logger().info(f"bag closed: {self.recorder.path} "
                                    f"({self.messages} messages)")


def _ros_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Name`` (our twin_runtime.msg class on ROS is it)."""
    pkg, _, name = type_name.split("/")
    import importlib
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        return class_for(type_name)


def main(args=None):
    run_node(RecorderNode, "recorder", args)
