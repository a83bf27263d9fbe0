"""Helpers of test_sweep.py: a summary hook that reports the first noisy sensor samples."""
from aeromovel_twin import topics as T


class MeasuredNoise:
    """Summary hook: the first 5 measured chamber-1 pressures [Pa] (they carry the sensor noise)."""

    def __init__(self, node):
        from twin_runtime.msg import Float64
        self.samples = []
        node.create_subscription(Float64, T.MEASURED_P1AL, self._cb, 10)

    def _cb(self, msg):
        if len(self.samples) < 5:
            self.samples.append(msg.data)

    def result(self):
        return {"p1al_pa": list(self.samples)}
