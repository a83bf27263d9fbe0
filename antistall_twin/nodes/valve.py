"""antistall_valve: rod position -> valve opening, bleed mass flow, compressor operating point and stall margin."""
import math

from twin_runtime.msg import Float64
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params

from antistall_twin.model.valve import ValveParams, valve_state
from . import topics

__all__ = ["AntistallValveNode", "main"]


class AntistallValveNode:
    """Anti-stall valve: opening and bleed flow (<= 3 % of M_a) from the rod position; stall margin on a compressor map.

    Parameters (``antistall_valve`` in config/antistall.yaml): ``valve.*`` and ``compressor.*`` of
    ``antistall_twin.model.valve.ValveParams`` (the compressor map is an assumption, see that
    module). On every rod-position message it publishes opening [-], bleed mass flow [kg/s],
    compressor mass flow M_a [kg/s], pressure ratio [-], stall margin [-] and its gain from the
    bleed [-], using the latest p2* and p_H.
    """

    def __init__(self, node):
        self.node = node
        self._warn = WarningThrottle(node)
        self.vp = ValveParams.from_dict(declare_params(node, ValveParams()))
        self.p2 = None
        self.pH = 101325.0
        self._pubs = {k: node.create_publisher(Float64, t, 10) for k, t in topics.VALVE_OUTPUTS.items()}
        for topic, attr in ((topics.P2_TOTAL, "p2"), (topics.AMBIENT_PRESSURE, "pH")):
            node.create_subscription(Float64, topic,
                                     lambda m, t=topic, a=attr: self._on_pressure(t, a, m), 10)
        node.create_subscription(Float64, topics.ROD_POSITION, self._on_y, 10)

    def _on_pressure(self, topic, attr, msg):
        """p2* or p_H [Pa abs]: a finite value > 0, else rejected (throttled warning)."""
        if math.isfinite(msg.data) and msg.data > 0:
            setattr(self, attr, float(msg.data))
        else:
            self._warn.warning(topic, f"{topic}: {msg.data!r} rejected")

    def _on_y(self, msg):
        if self.p2 is None or not math.isfinite(msg.data):
            return
        s = valve_state(float(msg.data), self.p2, self.pH, self.vp)
        for key, pub in self._pubs.items():
            pub.publish(Float64(data=float(s[key])))


def main(args=None):
    run_node(AntistallValveNode, "antistall_valve", args)
