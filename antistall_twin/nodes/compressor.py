"""antistall_compressor: the compressor delivery pressure p2* (and ambient p_H) the twin is fed with."""
from dataclasses import dataclass

from twin_runtime.msg import Float64
from twin_runtime.node import run_node
from twin_runtime.params import declare_params
from twin_spec import Section, param

from antistall_twin.model.inputs import PressureProgramme
from antistall_twin.model.params import ParameterError
from . import topics

__all__ = ["CompressorNode", "main", "DEFAULTS", "CompressorParams"]


@dataclass(frozen=True)
class CompressorParams(Section):
    """The compressor node's numeric parameters."""

    rate_hz: float = param(100.0, 0.1, 10000.0, lo_open=False, unit="Hz",
                           description="publishing rate [Hz]")
    p2_0: float = param(5.0e5, 0.0, unit="Pa abs",
                        description="constant p2*, and start value of step/ramp [Pa abs]")
    p2_final: float = param(5.25e5, 0.0, unit="Pa abs",
                            description="end value of step/ramp [Pa abs]")
    t_start: float = param(1.0, 0.0, lo_open=False, unit="s",
                           description="time of the step / start of the ramp [s]")
    ramp_s: float = param(2.0, 0.0, unit="s", description="ramp duration [s]")
    p_H: float = param(101325.0, 0.0, unit="Pa abs", tunable=True, typical=(2.0e4, 1.1e5),
                       description="ambient pressure (constant flight regime) [Pa abs]")


DEFAULTS = {
    "mode": "profile",        # constant | step | ramp | profile | series (from a bag)
    **CompressorParams().to_dict(),
    # engine deceleration to 3 bar, then acceleration to 6 bar (times s, pressures Pa abs)
    "profile": {"t_s": [0.0, 1.0, 3.0, 5.0, 7.0, 10.0],
                "p2_pa": [5.0e5, 5.0e5, 3.0e5, 3.0e5, 6.0e5, 6.0e5]},
    "bag": {"path": "", "topic": "/field/antistall/compressor/p2_total"},
}


class CompressorNode:
    """Anti-stall compressor: publishes p2* (step, ramp, acceleration profile or bag replay) and p_H.

    Parameters (``antistall_compressor`` in config/antistall.yaml): see ``DEFAULTS``. Mode
    ``series`` replays ``bag.topic`` of the rosbag2 directory ``bag.path`` (times relative to its
    first message, linear interpolation, last value held). Publishes at ``rate_hz`` on
    /antistall/compressor/p2_total and /antistall/ambient/pressure [Pa abs]. ``p_H`` is tunable
    (``ros2 param set /antistall_compressor p_H 90000.0`` takes effect at the next publication).
    """

    def __init__(self, node):
        self.node = node
        other = {k: val for k, val in DEFAULTS.items() if k not in CompressorParams().to_dict()}
        v = declare_params(node, [CompressorParams(), other], on_change=self._on_parameter)
        rate = float(v["rate_hz"])
        pH = float(v["p_H"])
        times, values = v["profile"]["t_s"], v["profile"]["p2_pa"]
        if v["mode"] == "series":
            times, values = self._read_bag(v["bag"]["path"], v["bag"]["topic"])
        self.programme = PressureProgramme(v["mode"], v["p2_0"], v["p2_final"], v["t_start"],
                                           v["ramp_s"], times, values)
        self.p_H = pH
        self._p2 = node.create_publisher(Float64, topics.P2_TOTAL, 10)
        self._pH = node.create_publisher(Float64, topics.AMBIENT_PRESSURE, 10)
        self._publish()              # the value at t = 0, so the plant holds it from the start
        node.create_timer(1.0 / rate, self._publish)

    @staticmethod
    def _read_bag(path, topic):
        if not path:
            raise ParameterError("bag.path", path, "the path of a rosbag2 directory (mode series)")
        from twin_runtime.bag.reader import read_series, BagError
        try:
            t, vals = read_series(path, topic)
        except (BagError, OSError, ValueError) as e:
            raise ParameterError("bag.path", path, f"a readable bag with topic {topic} ({e})") from None
        t = [float(x - t[0]) for x in t]
        return t, [float(x) for x in vals]

    def _on_parameter(self, name, value):
        """Tunable parameters on a running node (twin_runtime.params.declare_params' hook)."""
        if name == "p_H":
            self.p_H = float(value)

    def _publish(self):
        t = self.node.get_clock().now().nanoseconds * 1e-9
        self._p2.publish(Float64(data=float(self.programme(t))))
        self._pH.publish(Float64(data=float(self.p_H)))


def main(args=None):
    run_node(CompressorNode, "antistall_compressor", args)
