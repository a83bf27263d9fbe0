"""aeromovel_trajectory_controller: the leg's jerk-limited profile tracked by the cascade controller."""
from __future__ import annotations

import math
from array import array   # Float64MultiArray data: rosidl takes an array('d') as it is
from dataclasses import dataclass

from twin_runtime.msg import Float64, Float64MultiArray, String
from twin_runtime.node import run_node
from twin_runtime.throttle import WarningThrottle
from twin_runtime.params import declare_params
from twin_runtime.republish import OnChange
from twin_spec import Section, param
from twin_numerics import jit

from aeromovel_twin.control.profile import ProfileLimits
from aeromovel_twin.control.propulsion import AirBrakeStandIn, CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.control import trajectory_kernel as K
from aeromovel_twin.control.trajectory_kernel import CompiledTrajectoryController
from aeromovel_twin.control.trip_sequencer import BRAKE_PHASES
from aeromovel_twin.model.params import AeromovelParams, LineParams
from aeromovel_twin import topics as T

__all__ = ["TrajectoryControllerNode", "main"]

COMMAND_TOPICS = {key: (topic, String if key in T.STRING_COMMANDS else Float64)
                  for key, topic in T.COMMANDS.items()}
_PPU = K.O_CMD + K.C_PPU         # the one string command (ppu_mode) in the outputs
#: the compiled controller's input slots of the measurements
_INPUT_SLOTS = {"position_m": K.I_X, "speed_mps": K.I_V, "p1al_pa": K.I_P1, "p2al_pa": K.I_P2,
                "ppu_distribution_pa": K.I_PD}
assert [k for k in K.COMMAND_KEYS if COMMAND_TOPICS[k][1] is String] == ["ppu_mode"]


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
_SECTIONS = {"profile": ProfileLimits, "cascade": CascadeParams}


class TrajectoryControllerNode:
    """Aeromovel trajectory controller: jerk-limited station-to-station profile, cascade tracking on Vp1 (or the blower speed).

    Parameters: ``profile.*`` (``control.profile.ProfileLimits``: v_max_mps 12, a_max_mps2 1,
    j_max_mps3 1), ``cascade.*`` (``control.propulsion.CascadeParams``: mode 0 = Vp1 aperture,
    1 = blower speed; the gains), ``tick_s`` [s], ``republish_period_s`` [s] and ``air_brake_stand_in`` (1 = also brake in the
    braking phases with ``AirBrakeStandIn``, for a graph without the brake controller), the line
    ``line.*`` (the ``/**`` section). The controller's model of the pneumatics is the default
    ``AeromovelParams`` on that line (a design model: it never reads the plant's parameters or its
    mass; the mass comes from ``cascade.nominal_mass_kg`` until ``/aeromovel/control/mass_estimate``
    arrives).
    With numba on (``twin_numerics.jit.ENABLED``) and ``air_brake_stand_in`` 0 the tick runs compiled
    (``control.trajectory_kernel.CompiledTrajectoryController``: the same references and commands,
    bit for bit, as ``control.trajectory.TrajectoryController``, which runs otherwise).

    Subscribes the phase and set-point of the sequencer (``/aeromovel/trip/phase``,
    ``/aeromovel/trip/setpoint``), the measured position, speed and piston-face pressures
    (``/aeromovel/measured/...``), the PPU distribution pressure and the mass estimate. Every tick
    (once a phase, a set-point and a measurement have arrived) computes, and publishes on change
    and all again every ``republish_period_s`` (0.25 s: within the plant's 0.5 s command watchdog),
    ``/aeromovel/trajectory/reference`` [x_ref, v_ref, a_ref, target, segment] and the commands it
    owns in that phase (contract7.md: vp1, va1, va2, ppu_mode, blower speed, brake in waiting and
    propelling; ppu_mode and blower speed only in braking/stopped/done; nothing in safe_stop).
    """

    def __init__(self, node):
        self.node = node
        self._log = node.get_logger()
        values = declare_params(node, [{"profile": ProfileLimits(), "cascade": CascadeParams()},
                                       TrajectoryNodeParams(), {"line": LineParams()}],
                                on_change=self._on_parameter)
        tick = values.pop("tick_s")
        stand_in = values.pop("air_brake_stand_in")
        self._out = OnChange(values.pop("republish_period_s"))
        self._owned = None       # the ownership code (trajectory_kernel.OWNED_KEYS) of the last tick
        self._last = None        # the outputs of the last tick
        line = LineParams.from_dict(values["line"])
        self.model_params = AeromovelParams(line=line)
        # the tick compiled (control.trajectory_kernel, the same results) unless numba is off or
        # the Python stand-in brake shares the Python cascade
        cls = CompiledTrajectoryController if jit.ENABLED and not int(stand_in) else TrajectoryController
        self.ctl = cls(ProfileLimits.from_dict(values["profile"]),
                       CascadeParams.from_dict(values["cascade"]), self.model_params)
        self.brake = AirBrakeStandIn(self.ctl.cascade) if int(stand_in) else None
        # the compiled controller ticks on the inputs the callbacks fill and hands its output
        # vector over as it is (tick_list)
        self._flat = self.brake is None and isinstance(self.ctl, K.CompiledTrajectoryController)
        # its inputs, written through a memoryview (half numpy's cost a value)
        self._inputs = memoryview(self.ctl.inputs) if self._flat else None
        self._clock = node.get_clock()
        self._phase = None
        self._phase_code = None
        self._ready = False
        self._setpoint = None
        self._meas = {}
        self._warned = WarningThrottle(node)
        self._ref_pub = node.create_publisher(Float64MultiArray, T.TRAJECTORY_REFERENCE, 10)
        pubs = {k: node.create_publisher(cls, topic, 10) for k, (topic, cls) in COMMAND_TOPICS.items()}
        # per ownership code (control.trajectory_kernel.OWNED_KEYS): (key, slot in the outputs, publisher)
        self._owned_pubs = {code: tuple((k, K.COMMAND_SLOTS[k], pubs[k]) for k in keys)
                            for code, keys in K.OWNED_KEYS.items()}
        node.create_subscription(String, T.PHASE, self._on_phase, 10)
        node.create_subscription(Float64MultiArray, T.TRIP_SETPOINT, self._on_setpoint, 10)
        for key, topic in (("position_m", T.MEASURED_POSITION), ("speed_mps", T.MEASURED_SPEED),
                           ("p1al_pa", T.MEASURED_P1AL), ("p2al_pa", T.MEASURED_P2AL),
                           ("ppu_distribution_pa", T.PPU_DISTRIBUTION)):
            node.create_subscription(Float64, topic, self._on_meas(key), 10)
        node.create_subscription(Float64, T.MASS_ESTIMATE, self._on_mass, 10)
        node.create_timer(float(tick), self._tick)

    def _on_parameter(self, name, value):
        """Live tuning (declare_params' hook, for the tunable fields of ``profile`` and ``cascade``,
        the value already checked against its spec): the section is rebuilt with it (its
        cross-field checks may refuse it); the cascade uses it from the next tick, the profile
        limits from the next planned leg."""
        sec, _, key = name.partition(".")
        cls = _SECTIONS[sec]
        current = self.ctl.limits if sec == "profile" else self.ctl.cascade.p
        new = cls.from_dict({**current.to_dict(), key: value})
        if sec == "profile":
            self.ctl.limits = new
        else:
            self.ctl.cascade.p = new

    def _on_phase(self, msg):
        self._phase = str(msg.data)
        self._phase_code = K.phase_code(self._phase)

    def _on_setpoint(self, msg):
        d = msg.data
        try:
            target, stop_now = d[0], d[1]
            ok = target - target + stop_now - stop_now == 0.0     # both finite
        except (TypeError, IndexError):
            ok = False
        if ok:
            self._setpoint = (target, stop_now)
            inputs = self._inputs
            if inputs is not None:
                inputs[K.I_TARGET] = target
                inputs[K.I_STOP_NOW] = 1.0 if stop_now else 0.0
        else:
            self._warned.warning(T.TRIP_SETPOINT, f"{T.TRIP_SETPOINT}: malformed set-point "
                                 f"{list(d)!r} rejected (accepted [target_m, stop_now] finite)")

    def _on_meas(self, key):
        meas = self._meas
        inputs = self._inputs
        slot = _INPUT_SLOTS[key]
        pd = key == "ppu_distribution_pa"

        def cb(msg):
            v = msg.data
            if math.isfinite(v):
                meas[key] = v
                if inputs is not None:
                    inputs[slot] = v
                    if pd:
                        inputs[K.I_HAVE_PD] = 1.0
        return cb

    def _on_mass(self, msg):
        inputs = self._inputs
        if inputs is not None:  # handed to set_mass by the next tick (trajectory_kernel.step)
            inputs[K.I_MASS] = msg.data
            inputs[K.I_MASS_NEW] = 1.0
        else:
            self.ctl.set_mass(msg.data)

    def _tick(self):
        now_ns = self._clock.now().nanoseconds
        o = self._compute(now_ns)
        if o is not None:
            self._publish(now_ns, o)

    def _compute(self, now_ns):
        """The controller's outputs at ``now_ns`` [ns] (``trajectory_kernel.outputs_list`` order),
        or None until a phase, a set-point and the measurements have arrived."""
        meas = self._meas
        if not self._ready:     # a phase, a set-point and the measurements (once: they stay)
            if self._phase is None or self._setpoint is None or "position_m" not in meas \
                    or "p1al_pa" not in meas or "p2al_pa" not in meas:
                return None
            meas.setdefault("speed_mps", 0.0)
            self._ready = True
        t = now_ns * 1e-9
        phase = self._phase
        if self._flat:
            o = self.ctl.tick_list(t, self._phase_code)      # on the inputs the callbacks filled
        else:
            ref, cmd = self.ctl.update(t, phase, self._setpoint, meas)
            if self.brake is not None and (phase in BRAKE_PHASES or phase.startswith("stopped")
                                           or phase == "done"):
                cmd.update(self.brake.step(t, phase, ref[:3], ref[4], meas["position_m"],
                                           meas["speed_mps"], meas["p1al_pa"], meas["p2al_pa"]))
            o = K.outputs_list(ref, cmd)
        return o

    def _publish(self, now_ns, o):
        """The reference and the owned commands of the outputs ``o``: on change, and all every
        ``republish_period_s``."""
        out = self._out
        everything = out.begin(now_ns)
        last = self._last
        if not everything and o == last:
            return              # every value as sent or checked last tick (a NaN never compares equal)
        self._last = o
        changed = out.changed
        ref = o[:5]             # (a new list each tick: OnChange keeps it as sent)
        if changed("reference", ref):
            self._ref_pub.publish(Float64MultiArray(data=array('d', ref)))
        owned = o[K.O_OWNED]
        if owned != self._owned:
            # another controller may have set these topics meanwhile: send them all again
            out.forget()
            self._owned = owned
        elif not everything and o[K.O_CMD:K.O_OWNED] == last[K.O_CMD:K.O_OWNED]:
            return              # the commands as sent or checked last tick
        for key, i, pub in self._owned_pubs[owned]:
            v = o[i]
            if changed(key, v):
                pub.publish(String(data=K.PPU_MODES[int(v)]) if i == _PPU else Float64(data=v))


def main(args=None):
    run_node(TrajectoryControllerNode, "aeromovel_trajectory_controller", args)
