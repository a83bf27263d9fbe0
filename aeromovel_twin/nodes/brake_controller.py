"""aeromovel_brake_controller: the station stop (air brake + discs), ABS and the mass estimate as a node.

Thin: the logic is ``aeromovel_twin.control.brake.StationStopController`` (with ``control.abs`` and
``control.mass_estimator``). Every ``tick_s`` the node hands it the latest MEASURED signals, the
reference and the phase, and publishes what it returns.

Subscribes: /aeromovel/measured/{position, speed, acceleration, chamber1/pressure,
chamber2/pressure} (Float64), /aeromovel/measured/wheel_speeds (Float64MultiArray, rad/s per truck),
/aeromovel/trajectory/reference (Float64MultiArray [x_ref_m, v_ref_mps, a_ref_mps2, target_m,
segment]), /aeromovel/trip/phase (String), and the commands /aeromovel/brake/pressure_command and
/aeromovel/valves/vp1/command (whoever publishes them: the mass estimate needs the brake pressure
commanded all trip long; Vp1 is closed from its last value at the braking entry),
/aeromovel/valves/{va1, va2}/command and /aeromovel/valves/{va1, va2}/position (the positioners'
feedback: the valves' stroke time is estimated from them, control.valve_stroke).

Publishes, on change and all again every ``republish_period_s`` (0.25 s: within the plant's 0.5 s
command watchdog and the sequencer's alive timeout), while it owns them (phases ``*_braking``,
``safe_stop``, ``stopped_*``, ``missed_stop``, ``done``): /aeromovel/valves/{vp1, va1, va2}/command and
/aeromovel/brake/pressure_command; all trip long: /aeromovel/control/mass_estimate (Float64, kg),
/aeromovel/control/abs_active (Bool), /aeromovel/control/wheel_slip (Float64MultiArray, measured
slip per truck).

Parameters: ``tick_s``, ``republish_period_s``; the sections ``brake_control.*`` (gains tunable), ``abs.*``,
``mass_estimator.*`` (twin_spec Sections: ranges and units in their descriptors; the tunable
ones may be set on the running node), and the line geometry ``line.*`` (the ``/**`` section).
A malformed message (non-finite value, wrong length) is ignored with a throttled warning; the
commands are never NaN.
"""
from __future__ import annotations

import math
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass
from functools import partial

from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params
from twin_runtime.republish import OnChange
from twin_spec import Section, param

from aeromovel_twin import topics as T
from aeromovel_twin.control.abs import AbsParams
from aeromovel_twin.control.ambient import AmbientParams
from aeromovel_twin.control.wheel_radius import WheelRadiusParams
from aeromovel_twin.control.brake import BrakeControlParams, BrakeMeasurements, StationStopController
from aeromovel_twin.control.mass_estimator import MassEstimatorParams, NominalVehicle
from aeromovel_twin.model.params import AeromovelParams, LineParams
from aeromovel_twin.nodes.position_fix import PositionFixParams, attach_position_fix

__all__ = ["BrakeControllerNode", "main", "OWNED_COMMANDS"]

OWNED_COMMANDS = ("vp1", "va1", "va2", "brake_pressure_pa")


@dataclass(frozen=True)
class BrakeNodeParams(Section):
    """The node's own parameters."""

    tick_s: float = param(0.05, 0.001, 1.0, lo_open=False, unit="s",
                          description="period of the controller's timer [s]")
    republish_period_s: float = param(0.25, 0.0, 60.0, lo_open=False, unit="s",
                                      description="the commands and the estimate, ABS and slip "
                                                  "topics are published on change and all again "
                                                  "every republish_period_s (0 = every tick); keep "
                                                  "it below the plant's command_timeout_s [s]")


NODE_DEFAULTS = BrakeNodeParams().to_dict()
_SECTIONS = {"brake_control": BrakeControlParams, "abs": AbsParams, "mass_estimator": MassEstimatorParams,
             "ambient": AmbientParams, "wheel_radius": WheelRadiusParams}


def finite_number(v) -> bool:
    """v is a finite int or float (not a bool)."""
    if type(v) is float:                # the usual case first
        return v - v == 0.0             # (inf - inf and NaN are NaN)
    return isinstance(v, int) and not isinstance(v, bool)


def wheel_speeds(d):
    """The two trucks' speeds of a wheel-speed message's data [rad/s], or None when it is not two
    finite numbers."""
    try:
        ok = len(d) == 2 and all(map(math.isfinite, d))
    except TypeError:
        ok = False
    return (float(d[0]), float(d[1])) if ok else None


def finite_callback(warnings, topic, store):
    """A subscription callback that hands a message's finite value to ``store``; else a warning on
    ``warnings`` (a twin_runtime.throttle.WarningThrottle: one per topic and 5 s of sim time)."""
    def cb(msg):
        v = msg.data
        if finite_number(v):
            store(float(v))
        else:
            warnings.warning(topic, f"{topic}: value {v!r} is not a finite number: ignored")
    return cb


def through_fix(fix, key, store):
    """``store`` for the measurement ``key``; the position and the speed through the balise fix."""
    f = {"position_m": fix.position, "speed_mps": fix.speed}.get(key)
    return store if f is None else (lambda v: store(f(v)))


def wheels_callback(warnings, store):
    """A callback of the measured wheel speeds: the two finite speeds [rad/s] to ``store``; else a
    throttled warning (``finite_callback``)."""
    topic = T.MEASURED_WHEEL_SPEEDS

    def cb(msg):
        w = wheel_speeds(msg.data)
        if w is None:
            warnings.warning(topic, f"{topic}: {list(msg.data)!r}: accepted 2 finite wheel speeds "
                                    "[rad/s]: ignored")
        else:
            store(w)
    return cb


class BrakeControllerNode:
    """Aeromovel brake controller: closed-loop station stop (air brake by Va1/Va2 with Vp1 closed, disc brakes), ABS per truck, online mass estimate."""

    def __init__(self, node):
        self.node = node
        values = declare_params(node, [BrakeNodeParams(),
                                       {"brake_control": BrakeControlParams(), "abs": AbsParams(),
                                        "mass_estimator": MassEstimatorParams(),
                                        "ambient": AmbientParams(), "wheel_radius": WheelRadiusParams(),
                                        "line": LineParams(), "position_fix": PositionFixParams()}],
                                on_change=self._on_parameter)
        self.tick_s = float(values.pop("tick_s"))
        self._out = OnChange(values.pop("republish_period_s"))
        self._owned = False
        self.line = LineParams.from_dict(values.pop("line"))
        self._sections = {k: cls.from_dict(values[k]) for k, cls in _SECTIONS.items()}
        self.ctrl = StationStopController(self._sections["brake_control"], self._sections["abs"],
                                          self._sections["mass_estimator"],
                                          NominalVehicle.from_plant(AeromovelParams()),
                                          self.line, self.tick_s, self._sections["ambient"],
                                          self._sections["wheel_radius"])
        self._clock = node.get_clock()
        self.m = BrakeMeasurements()
        self._ref_t = None
        self._warned = WarningThrottle(node)
        self._fix = attach_position_fix(node, values.pop("position_fix"), self.line,
                                        self._warned)     # the balise fix of the measured position
        sub = node.create_subscription
        for key, topic in (("position_m", T.MEASURED_POSITION), ("speed_mps", T.MEASURED_SPEED),
                           ("acceleration_mps2", T.MEASURED_ACCELERATION), ("p1al_pa", T.MEASURED_P1AL),
                           ("p2al_pa", T.MEASURED_P2AL), ("brake_command_pa", T.COMMANDS["brake_pressure_pa"]),
                           ("vp1_command", T.COMMANDS["vp1"])):
            store = through_fix(self._fix, key, partial(setattr, self.m, key))
            sub(Float64, topic, finite_callback(self._warned, topic, store), 10)
        # Va1's and Va2's commands (whoever sends them) and their positioners' feedback: the
        # valves' stroke estimate (control.valve_stroke)
        self.m.va_commands, self.m.va_positions = [math.nan, math.nan], [math.nan, math.nan]
        for i, name in enumerate(("va1", "va2")):
            for values, topic in ((self.m.va_commands, T.COMMANDS[name]),
                                  (self.m.va_positions, T.VALVE_POSITIONS[name + "_position"])):
                sub(Float64, topic, finite_callback(self._warned, topic,
                                                    partial(values.__setitem__, i)), 10)
        sub(Float64MultiArray, T.MEASURED_WHEEL_SPEEDS, wheels_callback(
            self._warned, lambda w: setattr(self.m, "wheel_speeds_radps", list(w))), 10)
        sub(Float64MultiArray, T.TRAJECTORY_REFERENCE, self._on_reference, 10)
        sub(String, T.PHASE, self._on_phase, 10)
        self._pubs = {k: node.create_publisher(Float64, T.COMMANDS[k], 10) for k in OWNED_COMMANDS}
        self._mass_pub = node.create_publisher(Float64, T.MASS_ESTIMATE, 10)
        self._abs_pub = node.create_publisher(Bool, T.ABS_ACTIVE, 10)
        self._slip_pub = node.create_publisher(Float64MultiArray, T.WHEEL_SLIP, 10)
        node.create_timer(self.tick_s, self._tick)

    # -- inputs -----------------------------------------------------------------------------
    def _on_reference(self, msg):
        d = msg.data
        try:
            # all finite, int(segment) in 0..3
            ok = len(d) == 5 and all(map(math.isfinite, d)) and -1.0 < d[4] < 4.0
        except TypeError:
            ok = False
        if not ok:
            self._warned.warning(T.TRAJECTORY_REFERENCE, f"{T.TRAJECTORY_REFERENCE}: {list(d)!r}: accepted "
                                 "[x_ref_m, v_ref_mps, a_ref_mps2, target_m, segment 0..3], all "
                                 "finite: ignored")
            return
        self._ref_t = self._clock.now().nanoseconds * 1e-9
        self.m.reference = [float(q) for q in d]

    def _on_phase(self, msg):
        self.m.phase = str(msg.data)

    def measurements(self) -> BrakeMeasurements:
        """What the node holds of its inputs, as the controller reads them."""
        return self.m

    def _on_parameter(self, name, value):
        """Live tuning (declare_params' hook, called for the tunable fields of the three sections
        with a value already checked against its spec): the section is rebuilt with it, so a
        cross-field check of the section refuses the change with its ParameterError."""
        sec, _, key = name.partition(".")
        built = dict(self._sections)
        built[sec] = _SECTIONS[sec].from_dict({**self._sections[sec].to_dict(), key: value})
        self._sections = built
        self.ctrl.set_params(built["brake_control"], built["abs"], built["mass_estimator"])
        self.ctrl.ambient.p = built["ambient"]
        self.ctrl.radius.p = built["wheel_radius"]

    # -- the tick ---------------------------------------------------------------------------
    def _tick(self):
        m = self.m
        if not math.isfinite(m.position_m):
            return
        now_ns = self._clock.now().nanoseconds
        m.t_s = t = now_ns * 1e-9
        m.reference_age_s = t - self._ref_t if self._ref_t is not None else math.inf
        self._publish(now_ns, self.ctrl.step(self.tick_s, m))

    def _publish(self, now_ns, cmd):
        """The owned commands, the estimate, ABS and slip of ``cmd`` (``BrakeCommands``): on
        change, and all every ``republish_period_s``."""
        out = self._out
        out.begin(now_ns)
        if cmd.owned != self._owned:
            # taking the commands over (another controller set them meanwhile): send them all
            out.forget()
            self._owned = cmd.owned
        if cmd.owned:
            for key, v in cmd.as_inputs().items():
                v = v if math.isfinite(v) else 0.0
                if out.changed(key, v):
                    self._pubs[key].publish(Float64(data=v))
        mh = cmd.mass_estimate_kg
        if math.isfinite(mh) and out.changed("mass", mh):
            self._mass_pub.publish(Float64(data=mh))
        if out.changed("abs", cmd.abs_active):
            self._abs_pub.publish(Bool(data=bool(cmd.abs_active)))
        slips = tuple(s if math.isfinite(s) else 0.0 for s in cmd.slips)
        if out.changed("slip", slips):
            self._slip_pub.publish(Float64MultiArray(data=array('d', slips)))


def main(args=None):
    run_node(BrakeControllerNode, "aeromovel_brake_controller", args)
