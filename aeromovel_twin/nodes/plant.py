"""aeromovel_plant: the Porto Alegre line model integrated in sim time; the twin's clock source."""
from __future__ import annotations

import math
import operator
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass

from numpy.linalg import LinAlgError
from twin_runtime.clock import ClockParams, ClockSource
from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.params import declare_params
from twin_runtime.throttle import WarningThrottle
from twin_spec import cross_field_error, param

from aeromovel_twin.model import plant as plant_model
from aeromovel_twin.model.plant import OUTPUT_INDEX
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.simulator import PlantSimulator
from aeromovel_twin.model.state import S
from aeromovel_twin.model.watchdog import CommandWatchdog, EmergencyBrake, SafeState, WatchdogParams
from aeromovel_twin import topics as T

__all__ = ["AeromovelPlantNode", "main", "OUTPUT_TOPICS", "COMMAND_TOPICS"]

#: plant output key (aeromovel_twin.model.plant.outputs) -> topic; std_msgs/Float64, SI units.
#: Published every tick: what the sensors, the sequencer and figs 9-11 use.
MAIN_TOPICS = {
    "position_m": T.POSITION,
    "speed_mps": T.SPEED,
    "acceleration_mps2": T.ACCELERATION,
    "p1al_pa": T.P1AL,
    "p2al_pa": T.P2AL,
    "ppu_distribution_pa": T.PPU_DISTRIBUTION,     # every tick: the PPU pressure sensor reads it
}
#: Published every ``aux_publish_period_s`` (default 0.2 s): the rest of the plant's state, with
#: the actuators' physical values (model/actuators.py; the commands are set-points)
AUX_TOPICS = {
    "p1_pa": T.P1,
    "p2_pa": T.P2,
    "ppu_outlet_pa": T.PPU_OUTLET,
    "ppu_inlet_pa": T.PPU_INLET,
    "blower_mass_flow_kgps": T.BLOWER_MASS_FLOW,
    "blower_power_w": T.BLOWER_POWER,
    "brake_pressure_pa": T.BRAKE_PRESSURE,
    "blower_speed_radps": T.BLOWER_SPEED,
    "blower_motor_torque_nm": T.BLOWER_TORQUE,
    **T.VALVE_POSITIONS,
}
PPU_VALVES_TOPIC = T.PPU_VALVE_POSITIONS    # Float64MultiArray [valves 1-4], every aux period
PPU_VALVE_KEYS = ("ppu_v1_position", "ppu_v2_position", "ppu_v3_position", "ppu_v4_position")
OUTPUT_TOPICS = {**MAIN_TOPICS, **AUX_TOPICS}
# their places in the plant's outputs tuple (PlantSimulator.output_values)
_CHECKED = tuple((key, OUTPUT_INDEX[key]) for key in OUTPUT_TOPICS)
_checked_values = operator.itemgetter(*(i for _, i in _CHECKED))   # out -> those values
_ppu_valve_values = operator.itemgetter(*(OUTPUT_INDEX[k] for k in PPU_VALVE_KEYS))
_WHEELS = OUTPUT_INDEX["wheel_speed_radps"]
WHEELS_TOPIC = T.WHEEL_SPEEDS      # std_msgs/Float64MultiArray [rad/s], every tick
CLOCK_TOPIC = T.CLOCK   # published by twin_runtime.clock.ClockSource
STATUS_TOPIC = T.PLANT_STATUS      # std_msgs/String: ok | fault: <reason>
REARM_TOPIC = T.PLANT_REARM        # std_msgs/Bool: True clears a latched safe state
EMERGENCY_TOPIC = T.ATP_EMERGENCY_BRAKE   # std_msgs/Bool: True latches the emergency brake
EMERGENCY_RESET_TOPIC = T.ATP_RESET       # std_msgs/Bool: True at standstill clears it

#: Inputs field -> (topic, message class)
COMMAND_TOPICS = {key: (topic, String if key in T.STRING_COMMANDS else Float64)
                  for key, topic in T.COMMANDS.items()}

@dataclass(frozen=True)
class PlantNodeParams(ClockParams):
    """The node's own parameters: the clock source's (tick_s, real_time_factor) and

    aux_publish_period_s: period of the auxiliary outputs, a whole multiple of tick_s [s].
    """

    aux_publish_period_s: float = param(0.2, 1e-4, 3600.0, lo_open=False, unit="s",
                                        description="period of the auxiliary outputs (pressures, "
                                                    "blower, wheels, brake), a whole multiple of "
                                                    "tick_s [s]")

    def _check(self):
        n = self.aux_publish_period_s / self.tick_s
        if not math.isfinite(n) or n < 1 - 1e-9 or abs(n - round(n)) >= 1e-6:   # inf: tick ~ 1e-310 s
            raise cross_field_error("aux_publish_period_s", self.aux_publish_period_s,
                                    f"a whole multiple of tick_s = {self.tick_s:g} s",
                                    "tick_s", self.tick_s,
                                    f"a whole fraction of aux_publish_period_s = "
                                    f"{self.aux_publish_period_s:g} s")


NODE_DEFAULTS = PlantNodeParams().to_dict()


class AeromovelPlantNode:
    """Aeromovel plant: vehicle, wheels, chambers, PPU, blower and valves of the Porto Alegre line; publishes /clock.

    Parameters (``aeromovel_plant`` in config/porto_alegre.yaml): every key of ``AeromovelParams``
    (dotted, e.g. ``vehicle.mass_kg``; the line geometry ``line.*`` comes from the file's ``/**``
    section, shared with the trip sequencer and the run summary), ``tick_s`` [s] (integration period and the period of /clock,
    position, speed, acceleration, the piston-face pressures and the PPU distribution pressure;
    default 0.05),
    ``aux_publish_period_s`` [s] (a whole multiple of tick_s, default 0.2: entrance and PPU
    inlet/outlet pressures, blower flow, power, speed and motor torque, brake pressure, the valves'
    actual openings; keeps the bag and the run lean) and
    ``real_time_factor`` [-] (tunable: wall pacing on rclpy, 0 = as fast as possible in lockstep;
    twin_runtime.clock). The node keeps its own sim time t: each tick advances the simulator to
    t + tick_s with the commands held (zero-order hold), publishes every output, then
    twin_runtime.clock.ClockSource publishes /clock.
    Commands go through ``model.plant.sanitize_inputs``: out of range is clamped, non-finite or an
    unknown PPU mode is rejected (previous value kept), with a warning each time.

    Command watchdog (``model.watchdog``; parameters ``command_timeout_s`` [s], default 0.5, 0 =
    off; ``safe_brake_pressure_pa`` [Pa], default 9.4e6; ``safe_vent_speed_mps`` [m/s], 0.5): a
    command topic silent for longer than the timeout (each topic armed by its first message;
    checked at every tick against the end of the tick to come) latches the safe state (Vp1 closed,
    the atmospheric valve ahead open and the one behind closed until |v| < 0.5 m/s, then both
    open, the brake at the hold pressure, PPU and blower as they were), logs one error and
    publishes ``fault: command timeout <topic> (<timeout> s)`` on /aeromovel/plant/status in that
    tick. The status is published on every change and every aux period (``ok`` otherwise).
    Commands that arrive while latched are kept, not applied (one throttled warning); ``True`` on
    /aeromovel/plant/rearm clears the latch and the commands received last apply again.

    Emergency brake (``model.watchdog.EmergencyBrake``; the ATP's demand): ``True`` on
    /aeromovel/atp/emergency_brake latches it: Vp1, Vp2, Va1, Va2 closed and the brake at
    ``brake.max_pressure_pa`` override every command and the safe state (Va1 and Va2 open once
    |v| < ``emergency_vent_speed_mps``, 0.1 m/s: the first stop); ``False`` is ignored
    while latched (a throttled warning); only ``True`` on /aeromovel/atp/reset (an operator's) at
    |v| <= ``emergency_reset_speed_mps`` (0.01 m/s) clears it. The status reads
    ``fault: emergency brake (ATP)`` while latched, when the command watchdog is idle. The demand
    topic is watched like a command topic (armed by its first message: a silent ATP latches the
    safe state).
    """

    def __init__(self, node):
        self.node = node
        self._log = node.get_logger()
        wd = WatchdogParams.from_dict(declare_params(node, WatchdogParams()))
        values = declare_params(node, [AeromovelParams(), PlantNodeParams()],
                                on_change=self._on_parameter)
        own = PlantNodeParams(**{k: values.pop(k) for k in NODE_DEFAULTS})
        tick, aux = own.tick_s, own.aux_publish_period_s
        self.params = AeromovelParams.from_dict(values)
        self.sim = PlantSimulator(self.params)
        self.tick_ns = int(round(tick * 1e9))
        self.aux_every = int(round(aux / tick))
        self.t_ns = 0
        self._k = 0
        self.u_cmd = plant_model.Inputs()  # the commands as received (sanitized)
        self.u = self.u_cmd                # the inputs applied (u_cmd, or the safe state)
        self.watchdog = CommandWatchdog([COMMAND_TOPICS[k][0] for k in COMMAND_TOPICS]
                                        + [EMERGENCY_TOPIC], int(round(wd.command_timeout_s * 1e9)))
        self.emergency = EmergencyBrake(self.params.brake.max_pressure_pa,
                                        wd.emergency_reset_speed_mps, wd.emergency_vent_speed_mps)
        self._safe_brake_pa = min(wd.safe_brake_pressure_pa, self.params.brake.max_pressure_pa)
        self._vent_speed = wd.safe_vent_speed_mps
        self.safe = None                   # SafeState while the fault is latched
        self._failures = 0
        self._good_values = self.sim.output_values(self.u)
        self._x = self.sim.x               # last good state
        self._main = [(OUTPUT_INDEX[key], node.create_publisher(Float64, topic, 10))
                      for key, topic in MAIN_TOPICS.items()]
        self._aux = [(OUTPUT_INDEX[key], node.create_publisher(Float64, topic, 10))
                     for key, topic in AUX_TOPICS.items()]
        self._wheels_pub = node.create_publisher(Float64MultiArray, WHEELS_TOPIC, 10)
        self._ppu_valves_pub = node.create_publisher(Float64MultiArray, PPU_VALVES_TOPIC, 10)
        self._status_pub = node.create_publisher(String, STATUS_TOPIC, 10)
        for key, (topic, cls) in COMMAND_TOPICS.items():
            node.create_subscription(cls, topic, self._command_callback(key), 10)
        node.create_subscription(Bool, REARM_TOPIC, self._on_rearm, 10)
        node.create_subscription(Bool, EMERGENCY_TOPIC, self._on_emergency, 10)
        node.create_subscription(Bool, EMERGENCY_RESET_TOPIC, self._on_emergency_reset, 10)
        # last: /clock, the pacing and (under ros2 launch) the lockstep handshake
        self.clock = ClockSource(node, tick, self._step, own.real_time_factor)
        # per topic: once, then once per 5 s with a count; on the plant's sim time (under rclpy its
        # node clock is the system's)
        self._warn = WarningThrottle(node, now_ns=lambda: self.clock.t_ns)

    @property
    def _good(self) -> dict:
        """The last good outputs, named (``plant.outputs``; tests and tools read them)."""
        return plant_model.outputs_dict(self._good_values)

    def _on_parameter(self, name, value):
        """Tunable parameters on a running node (twin_runtime.params.declare_params' hook)."""
        if name == "real_time_factor":
            self.clock.set_real_time_factor(value)

    # -- commands ---------------------------------------------------------------------------
    def _command_callback(self, key):
        topic = COMMAND_TOPICS[key][0]
        watchdog = self.watchdog

        def cb(msg):
            watchdog.received(topic, self.t_ns)
            if self.safe is not None:
                self._warn.warning("safe state latched", "safe state latched (" + watchdog.reason
                                   + f"): commands are ignored until {REARM_TOPIC} is True")
            value = msg.data
            if value == getattr(self.u_cmd, key):   # the same command again (a live stream):
                return                               # nothing to check or change (NaN != NaN)
            self._set_input(key, value)
        return cb

    def _set_input(self, key, value):
        new, warnings = plant_model.sanitize_inputs({key: value}, self.params, previous=self.u_cmd)
        for w in warnings:
            self._warn.warning(COMMAND_TOPICS[key][0], f"{COMMAND_TOPICS[key][0]}: {w}")
        if new != self.u_cmd:              # an unchanged command keeps the object (stepper cache)
            self.u_cmd = new
        if self.safe is None:
            self.u = self._applied()

    def _applied(self):
        """The inputs applied: the commands, or the safe state's (set in _check_watchdog), under
        the emergency brake while it is latched."""
        v = self._x[S.V]
        u = self.u_cmd if self.safe is None else self.safe.inputs(v)
        return self.emergency.inputs(u, v) if self.emergency.latched else u

    def _on_emergency(self, msg):
        self.watchdog.received(EMERGENCY_TOPIC, self.t_ns)
        if self.emergency.demand(bool(msg.data)):
            self._log.error(f"emergency brake at t = {self.t_ns * 1e-9:.3f} s (ATP): Vp1, Va1, Va2 "
                            f"closed, brake {self.emergency.brake_pa:g} Pa; reset at standstill on "
                            f"{EMERGENCY_RESET_TOPIC}")
            self.u = self._applied()
            self._publish_status()
        elif not msg.data and self.emergency.latched:
            self._warn.warning(EMERGENCY_TOPIC, f"{EMERGENCY_TOPIC} False while the emergency brake "
                               f"is latched: ignored (reset at standstill on {EMERGENCY_RESET_TOPIC})")

    def _on_emergency_reset(self, msg):
        if not msg.data or not self.emergency.latched:
            return
        v = float(self._x[S.V])
        if self.emergency.reset(v):
            self.u = self._applied()
            self._log.info(f"emergency brake reset at t = {self.t_ns * 1e-9:.3f} s")
            self._publish_status()
        else:
            self._warn.warning(EMERGENCY_RESET_TOPIC, f"{EMERGENCY_RESET_TOPIC} at |v| = {abs(v):.3f} "
                               f"m/s: refused (only at |v| <= {self.emergency.standstill_mps:g} m/s)")

    def _on_rearm(self, msg):
        if not msg.data:
            return
        was = self.watchdog.rearm(self.t_ns)
        if was or self.safe is not None:
            self.safe = None
            self.u = self._applied()
            self._log.info(f"re-armed at t = {self.t_ns * 1e-9:.3f} s: commands apply again")
            self._publish_status()

    def _publish_status(self):
        text = T.EMERGENCY_BRAKE_STATUS if self.emergency.latched else self.watchdog.status
        self._status_pub.publish(String(data=text))

    def _check_watchdog(self, t_next):
        """Latch the safe state if a command topic will have been silent for longer than the
        timeout at the end of the tick to come (t_next); the inputs of the safe state follow v."""
        reason = self.watchdog.check(t_next)
        if reason is not None:
            self.safe = SafeState(self.u, self._safe_brake_pa, self._vent_speed)
            self._log.error(f"safe state at t = {self.t_ns * 1e-9:.3f} s: {reason} (Vp1 closed, "
                            f"brake {self._safe_brake_pa:g} Pa); re-arm on {REARM_TOPIC}")
        if self.safe is not None:
            self.u = self._applied()
        return reason is not None

    # -- integration ------------------------------------------------------------------------
    def _step(self, t_next):
        """One tick (ClockSource): integrate to t_next [ns], publish the outputs."""
        # under the emergency brake the watchdog is idle (the brake already overrides every command)
        faulted = (self._check_watchdog(t_next) if self.watchdog.timeout_ns
                   and not self.emergency.latched else False)
        if self.emergency.latched and not self.emergency.vented:
            self.u = self._applied()           # the vent follows the speed
        sim = self.sim
        x_before = self._x
        try:
            x = sim.advance(t_next * 1e-9, self.u)
            if not all(map(math.isfinite, x)):
                raise FloatingPointError("non-finite state")
            out = sim.output_values(self.u)
            if not all(map(math.isfinite, _checked_values(out))):
                key, i = next((key, i) for key, i in _CHECKED if not math.isfinite(out[i]))
                raise FloatingPointError(f"{key} = {out[i]!r}")
            self._good_values = out
            self._x = x
        except (ArithmeticError, LinAlgError) as e:
            # hold the last good state over this tick; a fresh stepper from it goes on next tick
            self._warn.error("plant integration failed", f"plant integration failed at t = "
                             f"{t_next * 1e-9:.3f} s ({e}); holding the last good state")
            self._failures += 1
            self.sim = PlantSimulator(self.params, x0=x_before, t0=t_next * 1e-9)
        self.t_ns = t_next
        out = self._good_values
        for i, pub in self._main:
            pub.publish(Float64(data=float(out[i])))
        self._wheels_pub.publish(Float64MultiArray(data=array("d", (out[_WHEELS], out[_WHEELS + 1]))))
        if faulted:
            self._publish_status()
        self._k += 1
        if self._k >= self.aux_every:
            self._k = 0
            for i, pub in self._aux:
                pub.publish(Float64(data=float(out[i])))
            self._ppu_valves_pub.publish(Float64MultiArray(data=array("d", _ppu_valve_values(out))))
            if not faulted:
                self._publish_status()


def main(args=None):
    run_node(AeromovelPlantNode, "aeromovel_plant", args)
