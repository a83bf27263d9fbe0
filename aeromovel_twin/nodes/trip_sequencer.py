"""aeromovel_trip_sequencer: the paper's open-loop trip procedure (section 4.2) as a node."""
from __future__ import annotations

import math

from twin_runtime.msg import Float64, String
from twin_runtime.node import run_node
from dataclasses import dataclass

from twin_runtime.params import declare_params
from twin_spec import Section, param

from aeromovel_twin.control.trip_sequencer import TripSequencer, TripSequencerParams
from aeromovel_twin.model.params import LineParams
from aeromovel_twin import topics as T

__all__ = ["TripSequencerNode", "main", "COMMAND_TOPICS", "MEASURED_TOPICS", "PHASE_TOPIC"]

#: command key (the fields of aeromovel_twin.model.plant.Inputs) -> (topic, message class)
COMMAND_TOPICS = {key: (topic, String if key in T.STRING_COMMANDS else Float64)
                  for key, topic in T.COMMANDS.items()}
MEASURED_TOPICS = {"position": T.MEASURED_POSITION, "speed": T.MEASURED_SPEED}
PHASE_TOPIC = T.PHASE



@dataclass(frozen=True)
class SequencerNodeParams(Section):
    """The node's own parameters (the procedure's are TripSequencerParams')."""

    tick_s: float = param(0.05, 0.001, 1.0, lo_open=False, unit="s",
                          description="period of the sequencer's timer [s]")
    republish_period_s: float = param(1.0, 0.0, 3600.0, lo_open=False, unit="s",
                                      description="period of the re-publication of the commands, "
                                                  "0 = never [s]")


NODE_DEFAULTS = SequencerNodeParams().to_dict()


class TripSequencerNode:
    """Aeromovel trip sequencer: pull, PPU inversion to push, Vp1 closed 90 m before the station, brake, stop, return.

    Wraps ``aeromovel_twin.control.trip_sequencer.TripSequencer`` on a timer of ``tick_s`` [s]
    (parameters: the procedure's, in the ``aeromovel_trip_sequencer`` section of
    config/porto_alegre.yaml, and the line geometry ``line.*``, every key of ``LineParams``, from the
    ``/**`` section that the plant and the run summary read too: the PPU and station positions it
    acts on are the plant's, ``TripSequencerParams.from_line``),
    driven by the MEASURED position and speed (``/aeromovel/measured/...``; it waits for the first
    measurement). Publishes ``/aeromovel/trip/phase`` and the commands only when they change, plus once
    at the start, and every ``republish_period_s`` [s] (0 = never) so that a subscriber that joined late
    (ROS 2 discovery) still gets them.
    """

    def __init__(self, node):
        self.node = node
        values = declare_params(node, [TripSequencerParams().procedure_dict(),
                                       SequencerNodeParams(), {"line": LineParams()}])
        tick = values.pop("tick_s")
        rep = values.pop("republish_period_s")
        self.line = LineParams.from_dict(values.pop("line"))
        self.sequencer = TripSequencer(TripSequencerParams.from_line(self.line, values))
        self.tick_s = float(tick)
        self._rep_ns = int(round(float(rep) * 1e9))
        self._clock = node.get_clock()
        self._x = None
        self._v = 0.0
        self._last = {}          # key -> last published value
        self._last_pub_ns = None
        self._pubs = {k: (node.create_publisher(cls, topic, 10), cls)
                      for k, (topic, cls) in COMMAND_TOPICS.items()}
        self._phase_pub = node.create_publisher(String, PHASE_TOPIC, 10)
        node.create_subscription(Float64, MEASURED_TOPICS["position"], self._on_position, 10)
        node.create_subscription(Float64, MEASURED_TOPICS["speed"], self._on_speed, 10)
        node.create_timer(self.tick_s, self._tick)

    def _on_position(self, msg):
        if math.isfinite(msg.data):
            self._x = msg.data

    def _on_speed(self, msg):
        if math.isfinite(msg.data):
            self._v = msg.data

    def _tick(self):
        if self._x is None:          # no measurement yet
            return
        now_ns = self._clock.now().nanoseconds
        phase, commands = self.sequencer.step(now_ns * 1e-9, self._x, self._v)
        everything = (self._last_pub_ns is None
                      or (self._rep_ns and now_ns - self._last_pub_ns >= self._rep_ns))
        last = self._last
        if everything or last.get("phase") != phase:
            self._phase_pub.publish(String(data=str(phase)))
            last["phase"] = phase
        for key, value in commands.items():
            entry = self._pubs.get(key)
            if entry is None:
                continue
            if everything or last.get(key) != value:
                pub, cls = entry
                pub.publish(cls(data=str(value)) if cls is String else cls(data=float(value)))
                last[key] = value
        if everything:
            self._last_pub_ns = now_ns


def main(args=None):
    run_node(TripSequencerNode, "aeromovel_trip_sequencer", args)
