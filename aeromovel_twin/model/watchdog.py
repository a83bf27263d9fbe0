"""The plant's command watchdog and safe state (issue 7, item 4): pure logic, no I/O, no ROS.

A command topic is *armed* by its first message. If an armed topic stays silent for longer than
``command_timeout_s``, the watchdog *latches* a fault: from then on the plant applies the safe state

* Vp1 (and Vp2) closed;
* the atmospheric valves as for braking: the one AHEAD of the vehicle in its direction of travel
  open, the one behind closed (the trapped chamber behind is the air brake of the open-loop stop,
  docs/model-notes.md Aeromovel §7) until |v| < ``vent_speed_mps`` (0.5 m/s), then both open (the
  vacuum behind is released, so the vehicle is not sucked back; latched: both stay open);
* the brake at the hold pressure ``safe_brake_pressure_pa`` (at once, no ramp);
* the PPU mode and the blower speed as they were when the fault latched,

and commands that keep arriving are stored but not applied (the node warns, throttled). Only a
re-arm (``rearm``; the plant's ``/aeromovel/plant/rearm`` topic) clears the latch: the commands
received last apply again from then on, and every armed topic's silence counts from the re-arm.

Times are integer nanoseconds (the plant's sim time), so that "longer than the timeout" is exact.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

from twin_spec import Section, param

__all__ = ["WatchdogParams", "CommandWatchdog", "SafeState", "EmergencyBrake",
           "DEFAULT_HOLD_PRESSURE_PA"]

#: the trip sequencer's hold pressure (config/porto_alegre.yaml, hold_pressure_pa) [Pa]
DEFAULT_HOLD_PRESSURE_PA = 9.4e6


@dataclass(frozen=True)
class WatchdogParams(Section):
    """Parameters of the plant's command watchdog (plant node, top-level keys)."""

    _name = ""
    command_timeout_s: float = param(
        0.5, 0.0, 60.0, lo_open=False, unit="s",
        description="a command topic silent for longer than this [s] -> safe state (0 = off)")
    safe_brake_pressure_pa: float = param(
        DEFAULT_HOLD_PRESSURE_PA, 0.0, 1e9, lo_open=False, unit="Pa",
        description="brake pressure of the safe state [Pa] (clamped to brake.max_pressure_pa)")
    safe_vent_speed_mps: float = param(
        0.5, 0.0, 10.0, lo_open=False, unit="m/s",
        description="in the safe state, both atmospheric valves open once |v| is below this [m/s]")
    emergency_vent_speed_mps: float = param(
        0.1, 0.0, 10.0, lo_open=False, unit="m/s",
        description="under the emergency brake, both atmospheric valves open once |v| is below "
                    "this (the first stop: the sealed chambers' air spring would push the vehicle "
                    "back) [m/s]")
    emergency_reset_speed_mps: float = param(
        0.01, 0.0, 1.0, lo_open=False, unit="m/s",
        description="the emergency brake's latch clears on /aeromovel/atp/reset only at |v| <= "
                    "this (standstill) [m/s]")


class CommandWatchdog:
    """Per-topic silence check with a latched fault.

    ``topics``: the watched names (in the order a fault names them); ``timeout_ns`` (0 = off).
    ``received(name, t_ns)`` on each message; ``check(t_ns)`` once per tick, returns the fault
    reason when the fault latches at this call (else None); ``rearm(t_ns)`` clears it.
    """

    __slots__ = ("topics", "timeout_ns", "last_ns", "latched", "reason", "_deadline")

    def __init__(self, topics, timeout_ns: int):
        self.topics = tuple(topics)
        self.timeout_ns = int(timeout_ns)
        self.last_ns = {}            # armed topics: name -> time of the last message [ns]
        self.latched = False
        self.reason = ""
        self._deadline = None        # earliest last_ns + timeout over the armed topics

    @property
    def enabled(self) -> bool:
        return self.timeout_ns > 0

    @property
    def status(self) -> str:
        """``ok`` or ``fault: <reason>`` (the text of /aeromovel/plant/status)."""
        return "fault: " + self.reason if self.latched else "ok"

    def received(self, name: str, t_ns: int) -> None:
        """A message on topic ``name`` at ``t_ns`` (arms the topic)."""
        self.last_ns[name] = t_ns
        self._deadline = None

    def check(self, t_ns: int):
        """Latch the fault if an armed topic has been silent for longer than the timeout at t_ns.

        Returns the reason (str) when the fault latches now, else None (also while latched)."""
        if self.latched or self.timeout_ns <= 0 or not self.last_ns:
            return None
        dl = self._deadline
        if dl is None:
            dl = self._deadline = min(self.last_ns.values()) + self.timeout_ns
        if t_ns <= dl:
            return None
        # the first silent topic names the fault: in the order of ``topics``, then any other
        for name in (*self.topics, *self.last_ns):
            last = self.last_ns.get(name)
            if last is not None and t_ns - last > self.timeout_ns:
                self.latched = True
                self.reason = f"command timeout {name} ({self.timeout_ns * 1e-9:.2f} s)"
                return self.reason
        return None  # pragma: no cover (dl is a min over last_ns)

    def rearm(self, t_ns: int) -> bool:
        """Clear the latch; every armed topic's silence counts from t_ns. Returns whether a fault
        was latched."""
        was = self.latched
        self.latched = False
        self.reason = ""
        for name in self.last_ns:
            if self.last_ns[name] < t_ns:
                self.last_ns[name] = t_ns
        self._deadline = None
        return was


class SafeState:
    """The plant inputs of the safe state, from the inputs at the fault and the vehicle's speed.

    ``inputs(v_mps)`` -> Inputs (called every tick while latched). ``u_fault``: the applied inputs
    when the fault latched (its PPU mode and blower speed are kept); ``brake_pa``: the hold
    pressure [Pa]; ``vent_speed_mps``: below it both atmospheric valves open (latched)."""

    __slots__ = ("u_fault", "brake_pa", "vent_speed_mps", "vented", "_cache")

    def __init__(self, u_fault, brake_pa: float, vent_speed_mps: float):
        self.u_fault = u_fault
        self.brake_pa = float(brake_pa)
        self.vent_speed_mps = float(vent_speed_mps)
        self.vented = False
        self._cache = {}

    def inputs(self, v_mps: float):
        if not self.vented and abs(v_mps) < self.vent_speed_mps:
            self.vented = True
        if self.vented:
            key = "vent"
            va1 = va2 = 1.0
        elif v_mps > 0.0:            # towards Fazenda: chamber 2 (Va2) is ahead
            key = "gf"
            va1, va2 = 0.0, 1.0
        else:                        # towards Gasometro: chamber 1 (Va1) is ahead
            key = "fg"
            va1, va2 = 1.0, 0.0
        u = self._cache.get(key)
        if u is None:                # one Inputs object per valve pattern (the stepper's cache)
            u = self._cache[key] = replace(self.u_fault, vp1=0.0, vp2=0.0, va1=va1, va2=va2,
                                           brake_pressure_pa=self.brake_pa)
        return u


class EmergencyBrake:
    """The plant's emergency-brake latch: the demand of the independent protection (the ATP,
    ``control/atp.py``) on ``/aeromovel/atp/emergency_brake`` (std_msgs/Bool).

    ``demand(on)``: True latches (returns True when it latches now); False is ignored while
    latched (returns False). While latched, ``inputs(u)`` overrides every other command and the
    watchdog's safe state: Vp1, Vp2, Va1 and Va2 closed (both chambers sealed: the air ahead of
    the piston is compressed, the air behind expands, both brake the vehicle) and the brake at
    ``brake_pa`` (its maximum pressure; with the actuators on the set-point goes through the brake
    cylinders' rate limit and lag, actuators.py (A12), no step), the PPU mode and the blower as
    commanded (they act on nothing with Vp1 closed); once |v| < ``vent_speed_mps`` (the first
    stop; latched) Va1 and Va2 open: the air compressed ahead and the vacuum behind, sealed, are
    a spring that would throw the vehicle back (49-65 m after a stop from 12 m/s; vented at
    0.1 m/s: 5-8 m), vented they decay (venting earlier, at 0.5 m/s, gives up braking the last
    metres: a trip 4 m before the Gasometro buffer face then reaches it). ``reset(v_mps)``: the operator's reset
    (``/aeromovel/atp/reset``), accepted only at standstill, |v| <= ``standstill_mps`` (returns
    whether the latch was cleared). Nothing a controller publishes clears the latch: not the
    commands, not the plant's re-arm (the trip sequencer's), not a False demand.
    """

    __slots__ = ("brake_pa", "standstill_mps", "vent_speed_mps", "latched", "vented", "_cache")

    def __init__(self, brake_pa: float, standstill_mps: float, vent_speed_mps: float = 0.1):
        self.brake_pa = float(brake_pa)
        self.standstill_mps = float(standstill_mps)
        self.vent_speed_mps = float(vent_speed_mps)
        self.latched = False
        self.vented = False
        self._cache = (None, None, None)

    def demand(self, on: bool) -> bool:
        if on and not self.latched:
            self.latched = True
            self.vented = False
            return True
        return False

    def reset(self, v_mps: float) -> bool:
        if self.latched and abs(v_mps) <= self.standstill_mps:
            self.latched = False
            return True
        return False

    def inputs(self, u, v_mps: float):
        """The applied inputs while latched at speed ``v_mps``, from the inputs ``u`` otherwise
        applied."""
        if not self.vented and abs(v_mps) < self.vent_speed_mps:
            self.vented = True
        key, vented, out = self._cache
        if key is not u or vented is not self.vented:   # one Inputs object per (u, vent)
            va = 1.0 if self.vented else 0.0
            out = replace(u, vp1=0.0, vp2=0.0, va1=va, va2=va, brake_pressure_pa=self.brake_pa)
            self._cache = (u, self.vented, out)
        return out
