"""aeromovel_atp: the independent overspeed / end-of-line protection (logic: aeromovel_twin.control.atp)."""
from __future__ import annotations

import math
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass

from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.params import declare_params
from twin_spec import Section, param

from aeromovel_twin.control.atp import ATP, ATPParams
from aeromovel_twin.model.params import LineParams
from aeromovel_twin import topics as T

__all__ = ["ATPNode", "main"]


@dataclass(frozen=True)
class ATPNodeParams(Section):
    """The node's own parameter: its sample period."""

    _name = ""
    tick_s: float = param(0.05, 1e-4, 10.0, unit="s",
                          description="sample period: reads the last measured position and speed, "
                                      "publishes the demand and the status [s]")


class ATPNode:
    """Aeromovel ATP: its own braking curve to the buffers and a line speed limit on the measured position and speed; latches the emergency brake.

    Parameters: ``tick_s`` [s] (0.05), ``atp.*`` (``ATPParams``: guaranteed emergency
    deceleration, reaction time, margin, tolerance, line speed limit, buffer length, standstill
    speed) and the line ``line.*`` (the ``/**`` section). Subscribes /aeromovel/measured/position
    and /aeromovel/measured/speed (the sensors'), /aeromovel/atp/reset (Bool, an operator's: True
    at standstill clears the trip). Every ``tick_s`` (once a position and a speed have arrived)
    publishes /aeromovel/atp/emergency_brake (Bool: False, or True from the trip on; the plant
    latches it) and /aeromovel/atp/status (Float64MultiArray [v_perm_mps, v_mps,
    distance_to_buffer_m, tripped]); /aeromovel/atp/fault (String) at the first sample (""), at the
    trip (the reason, also logged as an error) and at a reset (""). No controller publishes the
    demand topic; the plant ignores a False demand while latched.
    """

    def __init__(self, node):
        self.node = node
        values = declare_params(node, [ATPNodeParams(), {"atp": ATPParams(), "line": LineParams()}])
        self.atp = ATP(ATPParams.from_dict(values["atp"]), LineParams.from_dict(values["line"]))
        self._log = node.get_logger()
        self._x = self._v = math.nan
        self._fault_sent = None
        node.create_subscription(Float64, T.MEASURED_POSITION, self._on_x, 10)
        node.create_subscription(Float64, T.MEASURED_SPEED, self._on_v, 10)
        node.create_subscription(Bool, T.ATP_RESET, self._on_reset, 10)
        self._eb = node.create_publisher(Bool, T.ATP_EMERGENCY_BRAKE, 10)
        self._fault = node.create_publisher(String, T.ATP_FAULT, 10)
        self._status = node.create_publisher(Float64MultiArray, T.ATP_STATUS, 10)
        node.create_timer(float(values["tick_s"]), self._sample)

    def _on_x(self, msg):
        self._x = float(msg.data)

    def _on_v(self, msg):
        self._v = float(msg.data)

    def _on_reset(self, msg):
        if not msg.data:
            return
        if self.atp.reset(self._v):
            self._log.info("ATP reset by the operator at standstill")
        elif self.atp.tripped:
            self._log.warning(f"{T.ATP_RESET}: refused at |v| = {abs(self._v):.3f} m/s (only at "
                              f"|v| <= {self.atp.p.standstill_mps:g} m/s)")

    def _sample(self):
        if math.isnan(self._x) or math.isnan(self._v):
            return
        reason = self.atp.step(self._x, self._v)
        if reason is not None:
            self._log.error(f"ATP trip: {reason}: emergency brake")
        self._eb.publish(Bool(data=self.atp.tripped))
        self._status.publish(Float64MultiArray(data=array("d", self.atp.status)))
        if self.atp.fault != self._fault_sent:
            self._fault_sent = self.atp.fault
            self._fault.publish(String(data=self.atp.fault))


def main(args=None):
    run_node(ATPNode, "aeromovel_atp", args)
