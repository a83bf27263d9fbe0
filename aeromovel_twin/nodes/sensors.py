"""aeromovel_sensors: the line's measurement chain as a node (model: aeromovel_twin.model.sensors)."""
from __future__ import annotations

import math
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is

from twin_runtime.msg import Float64, Float64MultiArray
from twin_runtime.node import run_node
from twin_runtime.params import declare_params

from aeromovel_twin.model.params import LineParams
from aeromovel_twin.model.sensors import (AeromovelSensors, BaliseParams, BaliseReader, PhonicWheelSensor,
                                           SensorParams, WheelSensorParams)
from aeromovel_twin import topics as T

__all__ = ["AeromovelSensorsNode", "main", "TRUE_TOPICS", "MEASURED_TOPICS", "TRUE_WHEEL_SPEEDS",
           "MEASURED_WHEEL_SPEEDS"]

#: the plant's true wheel speeds (Float64MultiArray, rad/s per truck) and the phonic-wheel reading
TRUE_WHEEL_SPEEDS = T.WHEEL_SPEEDS
MEASURED_WHEEL_SPEEDS = T.MEASURED_WHEEL_SPEEDS

TRUE_TOPICS = {
    "position": T.POSITION,
    "p1al": T.P1AL,
    "p2al": T.P2AL,
    "ppu": T.PPU_DISTRIBUTION,
}
MEASURED_TOPICS = {
    "position_m": T.MEASURED_POSITION,
    "speed_mps": T.MEASURED_SPEED,
    "acceleration_mps2": T.MEASURED_ACCELERATION,
    "p1al_pa": T.MEASURED_P1AL,
    "p2al_pa": T.MEASURED_P2AL,
    "ppu_pa": T.MEASURED_PPU_PRESSURE,
}
_PRESSURES = ("p1al_pa", "p2al_pa", "ppu_pa")


class AeromovelSensorsNode:
    """Aeromovel sensors: 3.2 cm pulse encoder speed, integrated position, differentiated acceleration, noisy membrane pressures.

    Parameters (``aeromovel_sensors`` in config/porto_alegre.yaml): see ``SensorParams`` (with the
    pressure channels' zero offsets ``p1al_offset_pa``, ``p2al_offset_pa``, ``ppu_offset_pa``, the
    encoder's ``encoder_scale`` and its pulse-grid phase ``encoder_phase`` or
    ``encoder_random_phase``; all off by default), and the
    phonic-wheel sensor's ``wheel_sensor.*`` (``WheelSensorParams``: teeth, edge timer, jitter,
    timeout; ``wheel_sensor.enabled`` 1 by default). Subscribes the true position, the piston-face
    pressures p1al, p2al, the PPU distribution pressure p_0-1 and the true wheel speeds (/aeromovel/wheels/angular_speed); every
    ``sample_period_s`` publishes the measured values under ``/aeromovel/measured/...`` (nothing
    before the first true position arrives, no pressure before the first true pressure, no wheel
    speeds before the first true wheel speeds), the wheel speeds as
    /aeromovel/measured/wheel_speeds (Float64MultiArray, rad/s per truck).
    Balise reader (``balise.*``, ``BaliseParams``; off by default, on in the closed-loop graph):
    at the sample after the true position crosses a balise of ``line.balise_positions_m`` (the
    ``/**`` section) it publishes /aeromovel/measured/balise (Float64MultiArray [index, known
    position m, encoder position at the passage m]).
    """

    def __init__(self, node):
        self.node = node
        values = declare_params(node, [SensorParams(), {"wheel_sensor": WheelSensorParams(),
                                                        "balise": BaliseParams(), "line": LineParams()}])
        self.wheel_params = WheelSensorParams.from_dict(values.pop("wheel_sensor"))
        bal = BaliseParams.from_dict(values.pop("balise"))
        line = LineParams.from_dict(values.pop("line"))
        self.params = SensorParams.from_dict(values)
        self.wheels = PhonicWheelSensor(self.wheel_params) if self.wheel_params.enabled else None
        self._have_w = False
        self.model = AeromovelSensors(self.params)
        self.balise = (BaliseReader(line.balise_positions_m, bal.jitter_std_m, self.params.seed)
                       if bal.enabled and line.balise_positions_m else None)
        self._x_true = self._x_prev = self._enc_prev = math.nan
        self._clock = node.get_clock()
        # only the lag needs the arrival times
        self._lag = self.params.pressure_lag_s > 0.0
        self._lag_ppu = self.params.ppu_pressure_lag_s > 0.0
        self._have_x = False
        node.create_subscription(Float64, TRUE_TOPICS["position"], self._on_position, 10)
        for channel, (key, lag) in enumerate((("p1al", self._lag), ("p2al", self._lag),
                                              ("ppu", self._lag_ppu))):
            node.create_subscription(Float64, TRUE_TOPICS[key], self._on_pressure(channel, lag), 10)
        self._pubs = {k: node.create_publisher(Float64, topic, 10) for k, topic in MEASURED_TOPICS.items()}
        if self.wheels is not None:
            node.create_subscription(Float64MultiArray, TRUE_WHEEL_SPEEDS, self._on_wheels, 10)
            self._wheel_pub = node.create_publisher(Float64MultiArray, MEASURED_WHEEL_SPEEDS, 10)
        if self.balise is not None:
            self._balise_pub = node.create_publisher(Float64MultiArray, T.MEASURED_BALISE, 10)
        node.create_timer(self.params.sample_period_s, self._sample)

    def _now(self) -> float:
        return self._clock.now().nanoseconds * 1e-9

    def _on_position(self, msg):
        x = msg.data
        if math.isfinite(x):
            self.model.observe_position(0.0, x)      # the encoder needs no time stamp
            self._x_true = x
            self._have_x = True

    def _on_pressure(self, channel, lag):
        """The callback of a true pressure (AeromovelSensors.observe_pressure's channel)."""
        def cb(msg):
            self.model.observe_pressure(channel, self._now() if lag else 0.0, msg.data)
        return cb

    def _on_wheels(self, msg):
        # the edges are time-stamped on the sim clock (the true speeds arrive every plant tick)
        self.wheels.observe(self._now(), msg.data)
        self._have_w = True

    def _sample(self):
        if not self._have_x:
            return
        m = self.model.sample(self._now())
        for key, pub in self._pubs.items():      # a pressure only once it was observed
            v = getattr(m, key)
            if key not in _PRESSURES or math.isfinite(v):
                pub.publish(Float64(data=v))
        if self._have_w:
            self._wheel_pub.publish(Float64MultiArray(data=array("d", self.wheels.sample(m.t_s))))
        if self.balise is not None:
            tel = self.balise.step(self._x_prev, self._x_true, self._enc_prev, m.position_m)
            self._x_prev, self._enc_prev = self._x_true, m.position_m
            if tel is not None:
                self._balise_pub.publish(Float64MultiArray(data=[float(v) for v in tel]))


def main(args=None):
    run_node(AeromovelSensorsNode, "aeromovel_sensors", args)
