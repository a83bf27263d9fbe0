"""aeromovel_trip_sequencer: the trip procedure as a node, open loop (the paper's section 4.2) or closed loop (issue 7)."""
from __future__ import annotations

import math
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass

from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import FieldsOf, declare_params
from twin_spec import ParameterError, Section, param

from aeromovel_twin.control.trip_sequencer import (LINE_KEYS, ClosedLoopParams, ClosedLoopSequencer,
                                                   STOP_REQUESTS, TripSequencer, TripSequencerParams)
from aeromovel_twin.model.params import LineParams
from aeromovel_twin.nodes.position_fix import PositionFixParams, attach_position_fix
from aeromovel_twin import topics as T

__all__ = ["TripSequencerNode", "main", "COMMAND_TOPICS", "MEASURED_TOPICS", "PHASE_TOPIC", "MODES"]

#: command key (the fields of aeromovel_twin.model.plant.Inputs) -> (topic, message class)
COMMAND_TOPICS = {key: (topic, String if key in T.STRING_COMMANDS else Float64)
                  for key, topic in T.COMMANDS.items()}
MEASURED_TOPICS = {"position": T.MEASURED_POSITION, "speed": T.MEASURED_SPEED}
PHASE_TOPIC = T.PHASE
#: the ``mode`` parameter: which controllers the trip runs with
MODES = ("open_loop", "closed_loop")


@dataclass(frozen=True)
class SequencerNodeParams(Section):
    """The node's own parameters (the procedure's are TripSequencerParams')."""

    tick_s: float = param(0.05, 0.001, 1.0, lo_open=False, unit="s",
                          description="period of the sequencer's timer [s]")
    republish_period_s: float = param(1.0, 0.0, 3600.0, lo_open=False, unit="s",
                                      description="period of the re-publication of the commands, "
                                                  "0 = never [s]")


NODE_DEFAULTS = {**SequencerNodeParams().to_dict(), "mode": "open_loop"}


class TripSequencerNode:
    """Aeromovel trip sequencer: pull, PPU inversion to push, braking, stop, return; open loop (paper) or closed loop (mode).

    Parameters: ``mode`` (``open_loop``: the paper's procedure, this node commands every valve and
    the brake itself (``TripSequencer`` with ``OpenLoopBrake``); ``closed_loop``: the mode logic
    only (``ClosedLoopSequencer``): it publishes the phase and the set-point for the controller
    nodes (on change and every ``republish_period_s``) and commands nothing itself), the procedure's keys
    (``TripSequencerParams``, section ``aeromovel_trip_sequencer`` of config/porto_alegre.yaml),
    ``closed_loop.*`` (``ClosedLoopParams``), the line geometry ``line.*`` (the ``/**`` section the
    plant and the run summary read too), ``tick_s`` [s] and ``republish_period_s`` [s].

    Open loop: driven by the MEASURED position and speed; publishes ``/aeromovel/trip/phase`` and the
    commands when they change, once at the start and every ``republish_period_s`` (0 = never).

    Closed loop: also subscribes ``/aeromovel/trajectory/reference`` (segment 2 starts the braking
    phase when it is consistent with the state; an inconsistent or malformed reference is rejected
    with a throttled warning), ``/aeromovel/plant/status`` (``fault: ...`` -> ``safe_stop``) and
    ``/aeromovel/trip/stop_request`` (``next_station`` | ``immediate`` | ``cancel``; anything else is
    rejected with a throttled warning); publishes the phase and ``/aeromovel/trip/setpoint``
    [target_m, stop_now, speed_limit_mps] on change and every ``republish_period_s``,
    ``/aeromovel/trip/fault`` (the supervision fault, "" when none: a missed stop) on change and
    with the phase, and ``/aeromovel/plant/rearm`` True when it re-arms the plant after a fault (at
    rest for ``closed_loop.rearm_after_s``, both controllers alive again: a reference and a mass
    estimate younger than ``closed_loop.alive_timeout_s``).
    """

    def __init__(self, node):
        self.node = node
        self._log = node.get_logger()
        values = declare_params(node, [FieldsOf(TripSequencerParams(), exclude=LINE_KEYS),
                                       SequencerNodeParams(),
                                       {"mode": "open_loop", "closed_loop": ClosedLoopParams(),
                                        "line": LineParams(), "position_fix": PositionFixParams()}])
        tick = values.pop("tick_s")
        rep = values.pop("republish_period_s")
        mode = values.pop("mode")
        closed = values.pop("closed_loop")
        if mode not in MODES:
            raise ParameterError("mode", mode, " or ".join(MODES))
        self.mode = mode
        self.line = LineParams.from_dict(values.pop("line"))
        fix = values.pop("position_fix")
        params = TripSequencerParams.from_line(self.line, values)
        self.tick_s = float(tick)
        self._rep_ns = int(round(float(rep) * 1e9))
        self._clock = node.get_clock()
        self._x = None
        self._v = 0.0
        self._last = {}          # key -> last published value
        self._last_pub_ns = None
        self._phase_out = _sender(node.create_publisher(String, PHASE_TOPIC, 10), String)
        self._fix = attach_position_fix(node, fix, self.line, WarningThrottle(node))   # balise fix
        node.create_subscription(Float64, MEASURED_TOPICS["position"], self._on_position, 10)
        node.create_subscription(Float64, MEASURED_TOPICS["speed"], self._on_speed, 10)
        if mode == "open_loop":
            self.sequencer = TripSequencer(params)
            self._pubs = {k: _sender(node.create_publisher(cls, topic, 10), cls)
                          for k, (topic, cls) in COMMAND_TOPICS.items()}
            node.create_timer(self.tick_s, self._tick)
        else:
            self.sequencer = ClosedLoopSequencer(params, ClosedLoopParams.from_dict(closed))
            self._segment = None
            self._ref_target = None
            self._ref_ns = None
            self._brake_ns = None
            self._rejected = WarningThrottle(node)
            pub = node.create_publisher(Float64MultiArray, T.TRIP_SETPOINT, 10)
            self._setpoint_out = lambda v: pub.publish(Float64MultiArray(data=array('d', v)))
            self._fault_out = _sender(node.create_publisher(String, T.TRIP_FAULT, 10), String)
            self._rearm_pub = node.create_publisher(Bool, T.PLANT_REARM, 10)
            node.create_subscription(Float64MultiArray, T.TRAJECTORY_REFERENCE, self._on_ref, 10)
            # the brake controller's heartbeat: its mass estimate, published every tick
            node.create_subscription(Float64, T.MASS_ESTIMATE, self._on_brake_alive, 10)
            node.create_subscription(String, T.PLANT_STATUS, self._on_status, 10)
            node.create_subscription(String, T.STOP_REQUEST, self._on_request, 10)
            node.create_timer(self.tick_s, self._tick_closed)

    def _on_position(self, msg):
        if math.isfinite(msg.data):
            self._x = self._fix.position(msg.data)

    def _on_speed(self, msg):
        if math.isfinite(msg.data):
            self._v = self._fix.speed(msg.data)

    # -- closed loop ------------------------------------------------------------------------
    def _on_ref(self, msg):
        d = msg.data
        try:
            ok = len(d) == 5 and math.isfinite(d[3]) and math.isfinite(d[4])
        except TypeError:
            ok = False
        if not ok:
            self._rejected.warning(T.TRAJECTORY_REFERENCE, f"{T.TRAJECTORY_REFERENCE}: {list(d)!r} "
                                   "rejected (accepted [x_ref_m, v_ref_mps, a_ref_mps2, target_m, "
                                   "segment], target and segment finite)")
            return
        self._ref_target = d[3]
        self._segment = d[4]
        self._ref_ns = self._clock.now().nanoseconds

    def _on_brake_alive(self, msg):
        self._brake_ns = self._clock.now().nanoseconds

    def _on_status(self, msg):
        s = str(msg.data)
        if s.startswith("fault"):
            if not self.sequencer.faulted and self.sequencer.phase != "safe_stop":
                self._log.warning(f"plant {s}: safe stop")
            self.sequencer.fault(s, rearm_clears=s != T.EMERGENCY_BRAKE_STATUS)
        else:
            self.sequencer.plant_ok()

    def _on_request(self, msg):
        kind = str(msg.data).strip()
        if not self.sequencer.request(kind):
            self._rejected.warning(T.STOP_REQUEST, f"{T.STOP_REQUEST}: {msg.data!r} rejected "
                                   f"(accepted {', '.join(STOP_REQUESTS)})")
        else:
            self._log.info(f"stop request: {kind}")

    def _tick_closed(self):
        if self._x is None:
            return
        now_ns = self._clock.now().nanoseconds
        self._publish_closed(now_ns, *self._compute_closed(now_ns))

    def _compute_closed(self, now_ns):
        """(phase, setpoint, rearm) of ``ClosedLoopSequencer.step`` at ``now_ns`` [ns]."""
        # both controllers must be alive (fresh reference AND fresh brake heartbeat) to re-arm
        age = (max(now_ns - self._ref_ns, now_ns - self._brake_ns) * 1e-9
               if self._ref_ns is not None and self._brake_ns is not None else math.inf)
        seq = self.sequencer
        out = seq.step(now_ns * 1e-9, self._x, self._v, self._segment, age, self._ref_target)
        if seq.rejected:
            self._rejected.warning("reference", f"{T.TRAJECTORY_REFERENCE}: rejected in phase "
                                   f"{seq.phase}: {seq.rejected}")
        return out

    def _publish_closed(self, now_ns, phase, setpoint, rearm):
        """The re-arm, and the phase and set-point on change and every ``republish_period_s``."""
        if rearm:
            self._log.info("plant re-armed after the fault; resuming the leg")
            self._rearm_pub.publish(Bool(data=True))
        # on change, and every republish_period_s for late joiners (the controllers keep the last
        # value; only the command topics must be live every tick, for the plant's watchdog)
        everything = self._refresh_due(now_ns)
        self._send(everything, "phase", phase, self._phase_out)
        # setpoint: (target_m, stop_now, speed_limit_mps), floats (ClosedLoopSequencer.step)
        self._send(everything, "setpoint", setpoint, self._setpoint_out)
        fault = self.sequencer.fault_text
        if fault != self._last.get("fault", ""):
            if fault and self.sequencer.creeps_left:
                self._log.warning(f"{fault}: recovery creep after "
                                  f"{self.sequencer.c.missed_stop_wait_s:g} s at rest")
            elif fault:
                self._log.warning(fault)
            else:
                self._log.info("supervision fault cleared")
        self._send(everything, "fault", fault, self._fault_out)
        if everything:
            self._last_pub_ns = now_ns

    def _send(self, everything, key, value, publish):
        """``publish(value)`` when it differs from the last one sent under ``key`` ("" before the
        first), or when ``everything`` is due."""
        if everything or self._last.get(key, "") != value:
            publish(value)
            self._last[key] = value

    def _refresh_due(self, now_ns):
        """True when this tick publishes everything: the first one, then every
        ``republish_period_s`` (never again with 0)."""
        return (self._last_pub_ns is None
                or bool(self._rep_ns and now_ns - self._last_pub_ns >= self._rep_ns))

    # -- open loop --------------------------------------------------------------------------
    def _tick(self):
        if self._x is None:          # no measurement yet
            return
        now_ns = self._clock.now().nanoseconds
        phase, commands = self.sequencer.step(now_ns * 1e-9, self._x, self._v)
        everything = self._refresh_due(now_ns)
        self._send(everything, "phase", phase, self._phase_out)
        for key, value in commands.items():
            out = self._pubs.get(key)
            if out is not None:
                self._send(everything, key, value, out)
        if everything:
            self._last_pub_ns = now_ns


def _sender(pub, cls):
    """``publish(value)`` on ``pub``: a String of its text, else a ``cls`` of its float."""
    if cls is String:
        return lambda v: pub.publish(String(data=str(v)))
    return lambda v: pub.publish(cls(data=float(v)))


def main(args=None):
    run_node(TripSequencerNode, "aeromovel_trip_sequencer", args)
