"""aeromovel_brake_controller: the station stop (air brake + discs), ABS and the mass estimate as a node.

Thin: the logic is ``aeromovel_twin.control.brake.StationStopController`` (with ``control.abs`` and
``control.mass_estimator``), run as its compiled twin ``control.brake_kernel.CompiledStationStop``
when numba is on (the same commands, ~10x cheaper a tick). Every ``tick_s`` the node hands it the
latest MEASURED signals, the reference and the phase, and publishes what it returns.

Subscribes: /aeromovel/measured/{position, speed, acceleration, chamber1/pressure,
chamber2/pressure} (Float64), /aeromovel/measured/wheel_speeds (Float64MultiArray, rad/s per truck),
/aeromovel/trajectory/reference (Float64MultiArray [x_ref_m, v_ref_mps, a_ref_mps2, target_m,
segment]), /aeromovel/trip/phase (String), and the commands /aeromovel/brake/pressure_command and
/aeromovel/valves/vp1/command (whoever publishes them: the mass estimate needs the brake pressure
commanded all trip long; Vp1 is closed from its last value at the braking entry).

Publishes, on change and all again every ``republish_period_s`` (0.25 s: within the plant's 0.5 s
command watchdog and the sequencer's alive timeout), while it owns them (phases ``*_braking``,
``safe_stop``, ``stopped_*``, ``done``): /aeromovel/valves/{vp1, va1, va2}/command and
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

from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params
from twin_runtime.republish import OnChange
from twin_numerics import jit
from twin_spec import Section, param

from aeromovel_twin import topics as T
from aeromovel_twin.control import brake_kernel as K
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
#: the compiled tick (control.brake_kernel) when numba is on, the Python controller otherwise
USE_COMPILED = jit.ENABLED
#: the measurement slots of the compiled tick, by the name of the Python's BrakeMeasurements field
_SLOTS = {"position_m": K.M_X, "speed_mps": K.M_V, "acceleration_mps2": K.M_A, "p1al_pa": K.M_P1,
          "p2al_pa": K.M_P2, "brake_command_pa": K.M_BRAKE_CMD, "vp1_command": K.M_VP1_CMD}
_REF0, _REF1, _REF2, _REF3, _REF4 = range(K.M_REF, K.M_REF + 5)    # the reference's slots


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
_SECTIONS = {"brake_control": BrakeControlParams, "abs": AbsParams, "mass_estimator": MassEstimatorParams}


class BrakeControllerNode:
    """Aeromovel brake controller: closed-loop station stop (air brake by Va1/Va2 with Vp1 closed, disc brakes), ABS per truck, online mass estimate."""

    def __init__(self, node):
        self.node = node
        self._log = node.get_logger()
        values = declare_params(node, [BrakeNodeParams(),
                                       {"brake_control": BrakeControlParams(), "abs": AbsParams(),
                                        "mass_estimator": MassEstimatorParams(),
                                        "line": LineParams()}],
                                on_change=self._on_parameter)
        self.tick_s = float(values.pop("tick_s"))
        self._out = OnChange(values.pop("republish_period_s"))
        self._owned = False
        self.line = LineParams.from_dict(values.pop("line"))
        self._sections = {k: cls.from_dict(values[k]) for k, cls in _SECTIONS.items()}
        cls = K.CompiledStationStop if USE_COMPILED else StationStopController
        self.ctrl = cls(self._sections["brake_control"], self._sections["abs"],
                        self._sections["mass_estimator"], NominalVehicle.from_plant(AeromovelParams()),
                        self.line, self.tick_s)
        self._clock = node.get_clock()
        self.m = BrakeMeasurements()
        # the compiled tick's inputs, written through a memoryview (half numpy's cost a value)
        self._q = memoryview(self.ctrl.meas) if USE_COMPILED else None
        self._phase_code = K.phase_code(self.m.phase)
        self._have_x = False
        self._ref_t = None
        self._warned = WarningThrottle(node)
        self._sent = None         # the published part of the last tick's outputs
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
        node.create_timer(self.tick_s, self._tick)

    # -- inputs -----------------------------------------------------------------------------
    def _warn(self, topic, text):
        """One warning per topic and 5 s of sim time (twin_runtime.throttle: then a count)."""
        self._warned.warning(topic, f"{topic}: {text}")

    def _scalar(self, key, topic):
        q, i, m = self._q, _SLOTS[key], self.m
        is_x = key == "position_m"

        def cb(msg):
            v = msg.data
            if (type(v) is float and v - v == 0.0) or (      # finite float: the usual case
                    isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)):
                if q is not None:
                    q[i] = v
                else:
                    setattr(m, key, float(v))
                if is_x:
                    self._have_x = True
            else:
                self._warn(topic, f"value {v!r} is not a finite number: ignored")
        return cb

    def _on_wheels(self, msg):
        d = msg.data
        try:
            w0, w1 = d
            ok = w0 - w0 + w1 - w1 == 0.0          # both finite (inf - inf and NaN are NaN)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self._warn(MEASURED_WHEEL_SPEEDS, f"{list(d)!r}: accepted 2 finite wheel speeds [rad/s]: ignored")
            return
        q = self._q
        if q is not None:
            q[K.M_HAS_WS] = 1.0
            q[K.M_W0] = w0
            q[K.M_W1] = w1
        else:
            self.m.wheel_speeds_radps = [w0, w1]

    def _on_reference(self, msg):
        d = msg.data
        try:
            x, v, a, tgt, seg = d
            # all finite (a difference with itself is 0 only then), int(segment) in 0..3
            ok = x - x + v - v + a - a + tgt - tgt + seg - seg == 0.0 and -1.0 < seg < 4.0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            self._warn(REFERENCE, f"{list(d)!r}: accepted [x_ref_m, v_ref_mps, a_ref_mps2, target_m, "
                                  "segment 0..3], all finite: ignored")
            return
        self._ref_t = self._clock.now().nanoseconds * 1e-9
        q = self._q
        if q is not None:
            q[K.M_HAS_REF] = 1.0
            q[_REF0] = x
            q[_REF1] = v
            q[_REF2] = a
            q[_REF3] = tgt
            q[_REF4] = seg
        else:
            self.m.reference = [x, v, a, tgt, seg]

    def _on_phase(self, msg):
        phase = str(msg.data)
        self.m.phase = phase
        self._phase_code = K.phase_code(phase)

    def measurements(self) -> BrakeMeasurements:
        """What the node holds of its inputs, as the controller reads them."""
        return self.m if self._q is None else self.ctrl.measurements(self.m.phase)

    def _on_parameter(self, name, value):
        """Live tuning (declare_params' hook, called for the tunable fields of the three sections
        with a value already checked against its spec): the section is rebuilt with it, so a
        cross-field check of the section refuses the change with its ParameterError."""
        sec, _, key = name.partition(".")
        built = dict(self._sections)
        built[sec] = _SECTIONS[sec].from_dict({**self._sections[sec].to_dict(), key: value})
        self._sections = built
        self.ctrl.set_params(built["brake_control"], built["abs"], built["mass_estimator"])

    # -- the tick ---------------------------------------------------------------------------
    def _tick(self):
        if not self._have_x:
            return
        now_ns = self._clock.now().nanoseconds
        self._publish(now_ns, self._compute(now_ns))

    def _compute(self, now_ns):
        """The controller's outputs at ``now_ns`` [ns] (``brake_kernel.OUT_KEYS`` order)."""
        t = now_ns * 1e-9
        age = t - self._ref_t if self._ref_t is not None else math.inf
        q = self._q
        if q is not None:
            o = self.ctrl.tick(self.tick_s, self._phase_code, t, age)
        else:
            m = self.m
            m.t_s = t
            m.reference_age_s = age
            if self._ref_t is None:
                m.reference = None
            o = K.commands_row(self.ctrl.step(self.tick_s, m))
        return o

    def _publish(self, now_ns, o):
        """The owned commands, the estimate, ABS and slip of the outputs ``o``: on change, and all
        every ``republish_period_s``."""
        sent = o[:K.O_SLIP1 + 1]          # what the topics carry (the rest is diagnostics)
        out = self._out
        if not out.begin(now_ns) and sent == self._sent:
            return              # every value as sent or checked last tick (a NaN never compares equal)
        self._sent = sent
        vp1, va1, va2, pbr, owned, mh, active, s0, s1 = sent
        owned = owned != 0.0
        changed = out.changed
        isfinite = math.isfinite
        if owned != self._owned:
            # taking the commands over (another controller set them meanwhile): send them all
            out.forget()
            self._owned = owned
        if owned:
            pubs = self._pubs
            for key, v in zip(OWNED_COMMANDS, (vp1, va1, va2, pbr)):
                v = v if isfinite(v) else 0.0
                if changed(key, v):
                    pubs[key].publish(Float64(data=v))
        if isfinite(mh) and changed("mass", mh):
            self._mass_pub.publish(Float64(data=mh))
        active = active != 0.0
        if changed("abs", active):
            self._abs_pub.publish(Bool(data=active))
        slips = (s0 if isfinite(s0) else 0.0, s1 if isfinite(s1) else 0.0)
        if changed("slip", slips):
            self._slip_pub.publish(Float64MultiArray(data=array('d', slips)))


def main(args=None):
    run_node(BrakeControllerNode, "aeromovel_brake_controller", args)
