"""aeromovel_trajectory_controller: the leg's jerk-limited profile tracked by the cascade controller.

Thin: the logic is ``aeromovel_twin.control.trajectory.TrajectoryController`` (``control.profile``,
``control.propulsion``). Every ``tick_s`` the node hands it the phase, the set-point and the latest
MEASURED signals and publishes what it returns.
"""
from __future__ import annotations

from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass
from functools import partial

from twin_runtime.msg import Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params
from twin_runtime.republish import OnChange
from twin_spec import Section, param

from aeromovel_twin.control.ambient import AmbientParams
from aeromovel_twin.control.profile import ProfileLimits
from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController, setpoint_problem
from aeromovel_twin.control.brake import HOLD_PHASES
from aeromovel_twin.control.trip_sequencer import BRAKE_PHASES
from aeromovel_twin.nodes.brake_controller import finite_callback, through_fix, wheels_callback
from aeromovel_twin.model.params import AeromovelParams, LineParams
from aeromovel_twin.nodes.position_fix import PositionFixParams, attach_position_fix
from aeromovel_twin import topics as T

__all__ = ["TrajectoryControllerNode", "main", "PPU_PRESSURE"]

COMMAND_TOPICS = {key: (topic, String if key in T.STRING_COMMANDS else Float64)
                  for key, topic in T.COMMANDS.items()}
#: the PPU distribution pressure the cascade reads: the transmitter's, not the plant's true value
PPU_PRESSURE = T.MEASURED_PPU_PRESSURE


@dataclass(frozen=True)
class TrajectoryNodeParams(Section):
    """The node's own parameters."""

    tick_s: float = param(0.05, 0.001, 1.0, lo_open=False, unit="s",
                          description="period of the controller's timer [s]")
    air_brake_stand_in: int = param(0, 0, 1, lo_open=False, integer=True,
                                    description="1 = also brake in the braking phases (a graph "
                                                "without the brake controller), 0 = no")
    republish_period_s: float = param(0.25, 0.0, 60.0, lo_open=False, unit="s",
                                      description="the reference and the commands are published on "
                                                  "change and all again every republish_period_s "
                                                  "(0 = every tick); keep it below the plant's "
                                                  "command_timeout_s [s]")


NODE_DEFAULTS = TrajectoryNodeParams().to_dict()
_SECTIONS = {"profile": ProfileLimits, "cascade": CascadeParams, "ambient": AmbientParams}
_MEASURED = (("position_m", T.MEASURED_POSITION), ("speed_mps", T.MEASURED_SPEED),
             ("p1al_pa", T.MEASURED_P1AL), ("p2al_pa", T.MEASURED_P2AL),
             ("ppu_distribution_pa", PPU_PRESSURE),
             ("vp1_position", T.VALVE_POSITIONS["vp1_position"]))


class TrajectoryControllerNode:
    """Aeromovel trajectory controller: jerk-limited station-to-station profile, cascade tracking on Vp1 (or the blower speed).

    Parameters: ``profile.*`` (``control.profile.ProfileLimits``: v_max_mps 12, a_max_mps2 1,
    j_max_mps3 1), ``cascade.*`` (``control.propulsion.CascadeParams``: mode 0 = Vp1 aperture,
    1 = blower speed; the gains), ``tick_s`` [s], ``republish_period_s`` [s] and
    ``air_brake_stand_in`` (1 = also brake in the braking phases with ``AirBrakeStandIn``, for a
    graph without the brake controller), the line ``line.*`` (the ``/**`` section). The
    controller's model of the pneumatics is the default ``AeromovelParams`` on that line (a design
    model: it never reads the plant's parameters or its mass; the mass comes from
    ``cascade.nominal_mass_kg`` until ``/aeromovel/control/mass_estimate`` arrives).

    Subscribes the phase and set-point of the sequencer (``/aeromovel/trip/phase``,
    ``/aeromovel/trip/setpoint`` [target_m, stop_now, speed_limit_mps]; a set-point off the line,
    with stop_now other than 0 or 1 or malformed is rejected with a throttled warning,
    ``control.trajectory.setpoint_problem``), the measured position, speed and piston-face pressures
    (``/aeromovel/measured/...``), the measured wheel speeds (the cascade's slide limiter: a wheel
    slide is a throttled warning), the PPU distribution pressure (``PPU_PRESSURE``), Vp1's position
    feedback (its stroke, for the departure's rate-aware inversion) and the mass estimate. Every tick (once a phase, a set-point and a measurement have arrived) computes, and
    publishes on change and all again every ``republish_period_s`` (0.25 s: within the plant's
    0.5 s command watchdog), ``/aeromovel/trajectory/reference`` [x_ref, v_ref, a_ref, target,
    segment] and the commands it owns in that phase (vp1, va1, va2, ppu_mode, blower speed, brake
    in waiting and propelling; ppu_mode and blower speed only in braking/stopped/done; nothing in
    safe_stop). A malformed set-point, measurement or mass estimate is ignored with a throttled
    warning.
    """

    def __init__(self, node):
        self.node = node
        values = declare_params(node, [{"profile": ProfileLimits(), "cascade": CascadeParams(),
                                        "ambient": AmbientParams()},
                                       TrajectoryNodeParams(), {"line": LineParams(),
                                                                "position_fix": PositionFixParams()}],
                                on_change=self._on_parameter)
        tick = values.pop("tick_s")
        stand_in = int(values.pop("air_brake_stand_in"))
        self._out = OnChange(values.pop("republish_period_s"))
        self._owned = None       # the command keys owned at the last tick
        self.model_params = AeromovelParams(line=LineParams.from_dict(values["line"]))
        self.ctl = TrajectoryController(ProfileLimits.from_dict(values["profile"]),
                                        CascadeParams.from_dict(values["cascade"]), self.model_params,
                                        ambient=AmbientParams.from_dict(values["ambient"]))
        self.brake = AirBrakeStandIn(self.ctl.cascade) if stand_in else None
        self._clock = node.get_clock()
        self._phase = None
        self._setpoint = None
        self._meas = {}
        self._warned = WarningThrottle(node)
        self._fix = attach_position_fix(node, values["position_fix"], self.model_params.line,
                                        self._warned)     # the balise fix of the measured position
        self._ref_pub = node.create_publisher(Float64MultiArray, T.TRAJECTORY_REFERENCE, 10)
        self._pubs = {k: node.create_publisher(cls, topic, 10) for k, (topic, cls) in COMMAND_TOPICS.items()}
        node.create_subscription(String, T.PHASE, self._on_phase, 10)
        node.create_subscription(Float64MultiArray, T.TRIP_SETPOINT, self._on_setpoint, 10)
        for key, topic in _MEASURED:
            store = through_fix(self._fix, key, partial(self._meas.__setitem__, key))
            node.create_subscription(Float64, topic, finite_callback(self._warned, topic, store), 10)
        node.create_subscription(Float64, T.MASS_ESTIMATE,
                                 finite_callback(self._warned, T.MASS_ESTIMATE, self.ctl.set_mass), 10)
        node.create_subscription(Float64MultiArray, T.MEASURED_WHEEL_SPEEDS, wheels_callback(
            self._warned, partial(self._meas.__setitem__, "wheel_speeds_radps")), 10)
        self._sliding = False
        self._coast_warned = 0         # the leg (ctl.legs_planned) last warned of
        node.create_timer(float(tick), self._tick)

    def _on_parameter(self, name, value):
        """Live tuning (declare_params' hook, for the tunable fields of ``profile`` and ``cascade``,
        the value already checked against its spec): the section is rebuilt with it (its
        cross-field checks may refuse it); the cascade uses it from the next tick, the profile
        limits from the next planned leg."""
        sec, _, key = name.partition(".")
        current = {"profile": self.ctl.limits, "cascade": self.ctl.cascade.p,
                   "ambient": self.ctl.ambient.p}[sec]
        new = _SECTIONS[sec].from_dict({**current.to_dict(), key: value})
        if sec == "profile":
            self.ctl.limits = new
        elif sec == "ambient":
            self.ctl.ambient.p = new
        else:
            self.ctl.cascade.p = new

    # -- inputs -----------------------------------------------------------------------------
    def _on_phase(self, msg):
        self._phase = str(msg.data)

    def _on_setpoint(self, msg):
        d = msg.data
        problem = setpoint_problem(d, self.model_params.line)
        if problem is None:
            self._setpoint = tuple(float(q) for q in d)
        else:
            self._warned.warning(T.TRIP_SETPOINT, f"{T.TRIP_SETPOINT}: malformed set-point "
                                 f"rejected: {problem}")

    # -- the tick ---------------------------------------------------------------------------
    def _ready(self):
        """A phase, a set-point and the position and pressure measurements have arrived."""
        meas = self._meas
        return (self._phase is not None and self._setpoint is not None and "position_m" in meas
                and "p1al_pa" in meas and "p2al_pa" in meas)

    def _tick(self):
        if not self._ready():
            return
        meas = self._meas
        meas.setdefault("speed_mps", 0.0)
        now_ns = self._clock.now().nanoseconds
        t = now_ns * 1e-9
        phase = self._phase
        ref, cmd = self.ctl.update(t, phase, self._setpoint, meas)
        if self.brake is not None and (phase in BRAKE_PHASES or phase in HOLD_PHASES):
            cmd.update(self.brake.step(t, phase, ref[:3], ref[4], meas["position_m"],
                                       meas["speed_mps"], meas["p1al_pa"], meas["p2al_pa"]))
        cas = self.ctl.cascade
        if cas.sliding and not self._sliding:
            self._warned.warning("wheel slide", f"wheel slide in {phase}: measured slip above "
                                 f"cascade.slide_slip = {cas.p.slide_slip:g}: the commanded "
                                 f"acceleration is limited (now {cas.slide_cap:.2f} m/s^2)")
        self._sliding = cas.sliding
        short = self.ctl.coast_target_short_s
        if short is not None and self.ctl.legs_planned != self._coast_warned:
            self._coast_warned = self.ctl.legs_planned
            lim = self.ctl.limits
            self._warned.warning("coast", f"profile.coast_trip_time_s = {lim.coast_trip_time_s:g} s "
                                 f"is shorter than the leg planned at t = {t:.2f} s without a coast "
                                 f"({short:.1f} s at v_max_mps = {lim.v_max_mps:g} m/s): no coast "
                                 f"on this leg (raise coast_trip_time_s or v_max_mps)")
        self._publish(now_ns, ref, cmd)

    def _publish(self, now_ns, ref, cmd):
        """The reference and the owned commands ``cmd``: on change, and all every
        ``republish_period_s``."""
        out = self._out
        out.begin(now_ns)
        if out.changed("reference", tuple(ref)):
            self._ref_pub.publish(Float64MultiArray(data=array('d', ref)))
        owned = tuple(cmd)
        if owned != self._owned:
            # another controller may have set these topics meanwhile: send them all again
            out.forget()
            self._owned = owned
        for key, v in cmd.items():
            if out.changed(key, v):
                self._pubs[key].publish(String(data=v) if key in T.STRING_COMMANDS
                                        else Float64(data=float(v)))


def main(args=None):
    run_node(TrajectoryControllerNode, "aeromovel_trajectory_controller", args)
