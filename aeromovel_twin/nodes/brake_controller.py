"""aeromovel_brake_controller: the station stop (air brake + discs), ABS and the mass estimate as a node.

Thin: the logic is ``aeromovel_twin.control.brake.StationStopController`` (with ``control.abs`` and
``control.mass_estimator``). Every ``tick_s`` the node hands it the latest MEASURED signals, the
reference and the phase, and publishes what it returns.

Subscribes: /aeromovel/measured/{position, speed, acceleration, chamber1/pressure,
chamber2/pressure} (Float64), /aeromovel/measured/wheel_speeds (Float64MultiArray, rad/s per truck),
/aeromovel/trajectory/reference (Float64MultiArray [x_ref_m, v_ref_mps, a_ref_mps2, target_m,
segment]), /aeromovel/trip/phase (String), and the commands /aeromovel/brake/pressure_command and
/aeromovel/valves/vp1/command (whoever publishes them: the mass estimate needs the brake pressure
commanded all trip long; Vp1 is closed from its last value at the braking entry).

Publishes, every tick while it owns them (phases ``*_braking``, ``safe_stop``, ``stopped_*``,
``done``): /aeromovel/valves/{vp1, va1, va2}/command and /aeromovel/brake/pressure_command; every
tick: /aeromovel/control/mass_estimate (Float64, kg), /aeromovel/control/abs_active (Bool),
/aeromovel/control/wheel_slip (Float64MultiArray, measured slip per truck).

Parameters: ``tick_s``; the sections ``brake_control.*`` (gains tunable), ``abs.*``,
``mass_estimator.*`` (twin_spec Sections: ranges and units in their descriptors; the tunable
ones may be set on the running node), and the line geometry ``line.*`` (the ``/**`` section).
A malformed message (non-finite value, wrong length) is ignored with a throttled warning; the
commands are never NaN.
"""
from __future__ import annotations

import dataclasses
import math

from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.params import declare_params, require_number

from aeromovel_twin import topics as T
from aeromovel_twin.control.abs import AbsParams
from aeromovel_twin.control.brake import BrakeControlParams, BrakeMeasurements, StationStopController
from aeromovel_twin.control.mass_estimator import MassEstimatorParams, NominalVehicle
from aeromovel_twin.model.params import AeromovelParams, LineParams

__all__ = ["BrakeControllerNode", "main", "MEASURED_WHEEL_SPEEDS", "REFERENCE", "MASS_ESTIMATE",
           "ABS_ACTIVE", "WHEEL_SLIP", "OWNED_COMMANDS"]

#: topics of the issue 7 contract (to move into aeromovel_twin/topics.py when the branches merge)
MEASURED_WHEEL_SPEEDS = getattr(T, "MEASURED_WHEEL_SPEEDS", "/aeromovel/measured/wheel_speeds")
REFERENCE = getattr(T, "TRAJECTORY_REFERENCE", "/aeromovel/trajectory/reference")
MASS_ESTIMATE = getattr(T, "MASS_ESTIMATE", "/aeromovel/control/mass_estimate")
ABS_ACTIVE = getattr(T, "ABS_ACTIVE", "/aeromovel/control/abs_active")
WHEEL_SLIP = getattr(T, "WHEEL_SLIP", "/aeromovel/control/wheel_slip")
OWNED_COMMANDS = ("vp1", "va1", "va2", "brake_pressure_pa")

NODE_DEFAULTS = {"tick_s": 0.05}
_SECTIONS = {"brake_control": BrakeControlParams, "abs": AbsParams, "mass_estimator": MassEstimatorParams}


class BrakeControllerNode:
    """Aeromovel brake controller: closed-loop station stop (air brake by Va1/Va2 with Vp1 closed, disc brakes), ABS per truck, online mass estimate."""

    def __init__(self, node):
        self.node = node
        self._log = node.get_logger()
        values = declare_params(node, {**NODE_DEFAULTS, "brake_control": BrakeControlParams(),
                                       "abs": AbsParams(), "mass_estimator": MassEstimatorParams(),
                                       "line": LineParams().to_dict()})
        tick = require_number("tick_s", values.pop("tick_s"), lambda v: 0.001 <= v <= 1.0,
                              ">= 0.001 s and <= 1 s")
        self.tick_s = float(tick)
        self.line = LineParams.from_dict(values.pop("line"))
        self._sections = {k: cls.from_dict(values[k]) for k, cls in _SECTIONS.items()}
        self.ctrl = StationStopController(self._sections["brake_control"], self._sections["abs"],
                                          self._sections["mass_estimator"],
                                          NominalVehicle.from_plant(AeromovelParams()), self.line,
                                          self.tick_s)
        self._clock = node.get_clock()
        self.m = BrakeMeasurements()
        self._have_x = False
        self._ref_t = None
        self._warned = {}
        self.last = None
        sub = node.create_subscription
        for key, topic in (("position_m", T.MEASURED_POSITION), ("speed_mps", T.MEASURED_SPEED),
                           ("acceleration_mps2", T.MEASURED_ACCELERATION), ("p1al_pa", T.MEASURED_P1AL),
                           ("p2al_pa", T.MEASURED_P2AL), ("brake_command_pa", T.COMMANDS["brake_pressure_pa"]),
                           ("vp1_command", T.COMMANDS["vp1"])):
            sub(Float64, topic, self._scalar(key, topic), 10)
        sub(Float64MultiArray, MEASURED_WHEEL_SPEEDS, self._on_wheels, 10)
        sub(Float64MultiArray, REFERENCE, self._on_reference, 10)
        sub(String, T.PHASE, self._on_phase, 10)
        self._pubs = {k: node.create_publisher(Float64, T.COMMANDS[k], 10) for k in OWNED_COMMANDS}
        self._mass_pub = node.create_publisher(Float64, MASS_ESTIMATE, 10)
        self._abs_pub = node.create_publisher(Bool, ABS_ACTIVE, 10)
        self._slip_pub = node.create_publisher(Float64MultiArray, WHEEL_SLIP, 10)
        if hasattr(node, "add_on_set_parameters_callback"):
            node.add_on_set_parameters_callback(self._on_set_parameters)
        node.create_timer(self.tick_s, self._tick)

    # -- inputs -----------------------------------------------------------------------------
    def _warn(self, topic, text):
        """One warning per topic and 5 s of sim time (throttled)."""
        now = self._now()
        last = self._warned.get(topic)
        if last is None or now - last >= 5.0:
            self._warned[topic] = now
            self._log.warning(f"{topic}: {text}")

    def _now(self):
        return self._clock.now().nanoseconds * 1e-9

    def _scalar(self, key, topic):
        def cb(msg):
            v = msg.data
            if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                setattr(self.m, key, float(v))
                if key == "position_m":
                    self._have_x = True
            else:
                self._warn(topic, f"value {v!r} is not a finite number: ignored")
        return cb

    def _on_wheels(self, msg):
        d = list(msg.data)
        if len(d) != 2 or not all(math.isfinite(w) for w in d):
            self._warn(MEASURED_WHEEL_SPEEDS, f"{d!r}: accepted 2 finite wheel speeds [rad/s]: ignored")
            return
        self.m.wheel_speeds_radps = d

    def _on_reference(self, msg):
        d = list(msg.data)
        if len(d) != 5 or not all(math.isfinite(q) for q in d) or int(d[4]) not in (0, 1, 2, 3):
            self._warn(REFERENCE, f"{d!r}: accepted [x_ref_m, v_ref_mps, a_ref_mps2, target_m, "
                                  "segment 0..3], all finite: ignored")
            return
        self.m.reference = d
        self._ref_t = self._now()

    def _on_phase(self, msg):
        self.m.phase = str(msg.data)

    def _on_set_parameters(self, params):
        """Live tuning of the tunable fields of the three sections (others: read at start-up)."""
        from twin_spec import ParameterError

        new = {k: s.to_dict() for k, s in self._sections.items()}
        for prm in params:
            sec, _, key = prm.name.partition(".")
            if sec not in new or key not in new[sec]:
                continue
            spec = {f.name: f.metadata for f in dataclasses.fields(_SECTIONS[sec])}
            if not spec[key].get("tunable"):
                return _result(False, f"{prm.name} is read at start-up only")
            new[sec][key] = prm.value
        try:
            built = {k: _SECTIONS[k].from_dict(v) for k, v in new.items()}
        except ParameterError as e:
            return _result(False, str(e))
        self._sections = built
        self.ctrl.set_params(built["brake_control"], built["abs"], built["mass_estimator"])
        return _result(True, "")

    # -- the tick ---------------------------------------------------------------------------
    def _tick(self):
        if not self._have_x:
            return
        m = self.m
        m.t_s = self._now()
        m.reference_age_s = (m.t_s - self._ref_t) if self._ref_t is not None else math.inf
        if self._ref_t is None:
            m.reference = None
        cmd = self.ctrl.step(self.tick_s, m)
        self.last = cmd
        if cmd.owned:
            for key, value in cmd.as_inputs().items():
                v = float(value)
                self._pubs[key].publish(Float64(data=v if math.isfinite(v) else 0.0))
        mh = cmd.mass_estimate_kg
        if math.isfinite(mh):
            self._mass_pub.publish(Float64(data=float(mh)))
        self._abs_pub.publish(Bool(data=bool(cmd.abs_active)))
        self._slip_pub.publish(Float64MultiArray(data=[float(s) if math.isfinite(s) else 0.0
                                                       for s in cmd.slips]))


def _result(ok, reason):
    try:
        from rcl_interfaces.msg import SetParametersResult
        return SetParametersResult(successful=ok, reason=reason)
    except ImportError:
        from types import SimpleNamespace
        return SimpleNamespace(successful=ok, reason=reason)


def main(args=None):
    run_node(BrakeControllerNode, "aeromovel_brake_controller", args)
