"""The paper's open-loop trip procedure (section 4.2) as a pure state machine.

Round trip from Gasometro: the blower runs at 126 rad/s, Va1 is open; at ``start_s`` Vp1 opens fully
with the PPU in pull (it exhausts the pipe ahead of the vehicle). When the vehicle has passed the
PPU junction by ``inversion_after_ppu_m`` the PPU inverts to push, Va1 closes and Va2 opens. At
``brake_distance_m`` before Fazenda, Vp1 closes and the brake command starts. Once stopped the
vehicle waits ``dwell_s`` (both atmospheric valves open, vents the chambers) and returns with the
valves inverted (Va2 open and pull; past the PPU push with Va2 closed and Va1 open; brake before
Gasometro), then ``done``.

Phases: waiting, gf_pull, gf_push, gf_braking, stopped_fazenda, fg_pull, fg_push, fg_braking,
stopped_gasometro, done.

``step(t_s, position_m, speed_mps) -> (phase, commands)``; commands has the keys of
``aeromovel_twin.model.plant.Inputs`` (vp1, vp2, va1, va2, ppu_mode, blower_speed_radps,
brake_pressure_pa).

Brake: the paper's "brake control system" is a closed loop we do not have yet (the later
trajectory-control / ABS / adaptive-stop issue). The stand-in here is ``OpenLoopBrake``: after
``brake_delay_s`` in the braking phase the pressure ramps linearly to ``brake_pressure_pa`` in
``brake_ramp_s`` and stays there; its level and delay are calibrated so that the loaded vehicle
stops at the station (docs/model-notes.md (Aeromovel)). Any object with the ``BrakeController``
protocol can replace it (``TripSequencer(params, brake=...)``), and a ``PropulsionController`` can
replace the fixed Vp1 opening: room for the closed-loop trip control.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import ParameterError, Section, param

from aeromovel_twin.control.protocols import BrakeController, PropulsionController
from aeromovel_twin.model.params import LineParams

__all__ = ["TripSequencerParams", "TripSequencer", "OpenLoopBrake", "BrakeController",
           "ClosedLoopParams", "ClosedLoopSequencer", "STOP_REQUESTS", "CLOSED_LOOP_PHASES",
           "PROPEL_PHASES", "BRAKE_PHASES", "PropulsionController", "PHASES", "LINE_KEYS",
           "station_name", "stop_verdict"]

#: the sequencer's fields that are line positions: always taken from a LineParams (``from_line``)
LINE_KEYS = ("ppu_m", "gasometro_m", "fazenda_m")
_LINE = LineParams()

PHASES = ("waiting", "gf_pull", "gf_push", "gf_braking", "stopped_fazenda", "fg_pull", "fg_push",
          "fg_braking", "stopped_gasometro", "done")


@dataclass(frozen=True)
class TripSequencerParams(Section):
    """Parameters of the trip procedure (SI units; a ``twin_spec`` section without a key prefix:
    the node's keys are the field names).

    ppu_m, gasometro_m, fazenda_m: line positions the sequencer uses [m]. They are the plant's
        ``LineParams`` values, not parameters of their own: build with ``from_line(line, ...)`` (the
        node does so from the ``line.*`` parameters every node shares, the ``/**`` section);
        the defaults are those of ``LineParams()``.
    The others: see each field's description.
    """

    _name = ""
    start_s: float = param(0.0, 0.0, 1e6, lo_open=False, unit="s",
                           description="time Vp1 opens (departure) [s]")
    blower_speed_radps: float = param(126.0, 0.0, 1e4, lo_open=False, unit="rad/s",
                                      description="blower speed for the whole trip [rad/s]")
    vp1_opening: float = param(1.0, 0.0, 1.0, lo_open=False,
                               description="Vp1 opening while propelling, open loop [0..1]")
    ppu_m: float = param(_LINE.ppu_m, None, unit="m", description="PPU junction (from line.ppu_m) [m]")
    gasometro_m: float = param(_LINE.gasometro_m, None, unit="m",
                               description="Gasometro station (from line.gasometro_m) [m]")
    fazenda_m: float = param(_LINE.fazenda_m, None, unit="m",
                             description="Fazenda station (from line.fazenda_m) [m]")
    inversion_after_ppu_m: float = param(40.0, -200.0, 200.0, lo_open=False, unit="m",
                                         description="distance past the PPU junction at which the PPU inverts pull -> push [m]")
    brake_distance_m: float = param(90.0, 0.0, 1000.0, lo_open=False, unit="m",
                                    description="open loop: Vp1 closes this far before Fazenda [m] (paper: 90)")
    brake_distance_fg_m: float = param(125.0, 0.0, 1000.0, lo_open=False, unit="m",
                                       description="open loop: the same before Gasometro [m] (calibrated)")
    vent_speed_mps: float = param(0.5, 0.0, 50.0, lo_open=False, unit="m/s",
                                  description="open loop: below this |v| the atmospheric valve behind opens while braking [m/s]")
    brake_delay_s: float = param(2.5, 0.0, 600.0, lo_open=False, unit="s",
                                 description="open loop: delay of the brake ramp after Vp1 closes [s]")
    brake_ramp_s: float = param(2.0, 0.0, 600.0, lo_open=False, unit="s",
                                description="open loop: duration of the brake pressure ramp [s]")
    brake_pressure_pa: float = param(9.4e6, 0.0, 1e9, lo_open=False, unit="Pa",
                                     description="open loop: brake pressure level [Pa]")
    hold_pressure_pa: float = param(9.4e6, 0.0, 1e9, lo_open=False, unit="Pa",
                                    description="brake pressure while waiting or stopped [Pa]")
    stop_speed_mps: float = param(0.05, 0.0, 10.0, unit="m/s",
                                  description="|v| below which the vehicle counts as stopped [m/s]")
    stop_hold_s: float = param(1.0, 0.0, 600.0, lo_open=False, unit="s",
                               description="time |v| must stay below stop_speed_mps [s]")
    dwell_s: float = param(78.0, 0.0, 1e5, lo_open=False, unit="s",
                           description="stop at Fazenda before the return [s]")
    final_dwell_s: float = param(2.0, 0.0, 1e5, lo_open=False, unit="s",
                                 description="time stopped at Gasometro before done [s]")
    round_trip: int = param(1, 0, 1, lo_open=False, integer=True,
                            description="1 = return to Gasometro, 0 = stop after the GF leg")

    def __post_init__(self):
        if isinstance(self.round_trip, bool):
            object.__setattr__(self, "round_trip", int(self.round_trip))
        super().__post_init__()

    def _check(self):
        if not self.gasometro_m < self.ppu_m < self.fazenda_m:
            raise ParameterError("ppu_m", self.ppu_m, "between gasometro_m and fazenda_m (m)")

    def procedure_dict(self) -> dict:
        """``to_dict()`` without the line positions (LINE_KEYS): the node's own parameters."""
        return {k: v for k, v in self.to_dict().items() if k not in LINE_KEYS}

    @classmethod
    def from_line(cls, line: LineParams, d=None, **kw) -> "TripSequencerParams":
        """Positions (LINE_KEYS) from a ``LineParams``; the procedure's values from ``d`` / kw
        (unknown keys raise; a position given there raises too: the line is its one source)."""
        if not isinstance(line, LineParams):
            raise ParameterError("line", line, "a LineParams")
        d = {**dict(d or {}), **kw}
        for k in LINE_KEYS:
            if k in d:
                raise ParameterError(k, d[k], f"no value here: it is line.{k} of the line")
        return cls.from_dict({**d, **{k: getattr(line, k) for k in LINE_KEYS}})

    @classmethod
    def for_line(cls, plant_params, **kw) -> "TripSequencerParams":
        """``from_line`` with the line of a plant's ``AeromovelParams`` (or a ``LineParams``)."""
        return cls.from_line(getattr(plant_params, "line", plant_params), **kw)


class OpenLoopBrake:
    """Stand-in for the brake control system: delay, then a linear ramp to a fixed level [Pa]."""

    def __init__(self, level_pa: float, ramp_s: float, delay_s: float = 0.0):
        self.level_pa = float(level_pa)
        self.ramp_s = float(ramp_s)
        self.delay_s = float(delay_s)
        self._t0 = 0.0

    def reset(self, t_s, position_m, speed_mps, target_m):
        self._t0 = float(t_s)

    def brake_pressure(self, t_s, position_m, speed_mps):
        dt = t_s - self._t0 - self.delay_s
        if dt <= 0.0:
            return 0.0
        if self.ramp_s <= 0.0 or dt >= self.ramp_s:
            return self.level_pa
        return self.level_pa * dt / self.ramp_s


class TripSequencer:
    """The round-trip procedure; ``step`` is called once per controller tick with the measured
    position [m] and speed [m/s] and returns (phase, commands)."""

    def __init__(self, params: TripSequencerParams | None = None, brake: BrakeController | None = None,
                 propulsion: PropulsionController | None = None):
        self.p = params if params is not None else TripSequencerParams()
        self.brake = brake if brake is not None else OpenLoopBrake(
            self.p.brake_pressure_pa, self.p.brake_ramp_s, self.p.brake_delay_s)
        self.propulsion = propulsion
        self.phase = "waiting"
        self.phase_t0 = 0.0
        self._slow_since = None
        self._vented = False
        self.transitions = []   # (t_s, phase)

    def _enter(self, phase, t_s, x, v):
        self.phase = phase
        self.phase_t0 = t_s
        self._slow_since = None
        self._vented = False
        self.transitions.append((t_s, phase))
        if phase in ("gf_braking", "fg_braking"):
            target = self.p.fazenda_m if phase == "gf_braking" else self.p.gasometro_m
            self.brake.reset(t_s, x, v, target)

    def _stopped(self, t_s, v):
        if abs(v) < self.p.stop_speed_mps:
            if self._slow_since is None:
                self._slow_since = t_s
            return t_s - self._slow_since >= self.p.stop_hold_s
        self._slow_since = None
        return False

    def step(self, t_s: float, position_m: float, speed_mps: float):
        """Advance the state machine; returns (phase, commands dict)."""
        p = self.p
        x, v, t = float(position_m), float(speed_mps), float(t_s)
        if not (math.isfinite(x) and math.isfinite(v) and math.isfinite(t)):
            return self.phase, self.commands(t, x if math.isfinite(x) else 0.0, 0.0)
        # transitions (at most one per tick, in order)
        ph = self.phase
        if ph == "waiting" and t >= p.start_s:
            self._enter("gf_pull", t, x, v)
        elif ph == "gf_pull" and x >= p.ppu_m + p.inversion_after_ppu_m:
            self._enter("gf_push", t, x, v)
        elif ph == "gf_push" and x >= p.fazenda_m - p.brake_distance_m:
            self._enter("gf_braking", t, x, v)
        elif ph == "gf_braking" and self._stopped(t, v):
            self._enter("stopped_fazenda", t, x, v)
        elif ph == "stopped_fazenda" and p.round_trip and t - self.phase_t0 >= p.dwell_s:
            self._enter("fg_pull", t, x, v)
        elif ph == "stopped_fazenda" and not p.round_trip and t - self.phase_t0 >= p.final_dwell_s:
            self._enter("done", t, x, v)
        elif ph == "fg_pull" and x <= p.ppu_m - p.inversion_after_ppu_m:
            self._enter("fg_push", t, x, v)
        elif ph == "fg_push" and x <= p.gasometro_m + p.brake_distance_fg_m:
            self._enter("fg_braking", t, x, v)
        elif ph == "fg_braking" and self._stopped(t, v):
            self._enter("stopped_gasometro", t, x, v)
        elif ph == "stopped_gasometro" and t - self.phase_t0 >= p.final_dwell_s:
            self._enter("done", t, x, v)
        return self.phase, self.commands(t, x, v)

    def _vp1(self, t, x, v):
        if self.propulsion is not None:
            u = float(self.propulsion.vp1_opening(self.phase, t, x, v))
            return min(max(u, 0.0), 1.0) if math.isfinite(u) else 0.0
        return self.p.vp1_opening

    def _vent(self, v):
        """Latched: the rear atmospheric valve opens once |v| < vent_speed_mps while braking."""
        if not self._vented and abs(v) < self.p.vent_speed_mps:
            self._vented = True
        return self._vented

    def commands(self, t_s: float, x: float, v: float) -> dict:
        """The commands of the current phase (keys of plant.Inputs)."""
        p = self.p
        ph = self.phase
        c = {"vp1": 0.0, "vp2": 0.0, "va1": 0.0, "va2": 0.0, "ppu_mode": "pull",
             "blower_speed_radps": p.blower_speed_radps, "brake_pressure_pa": p.hold_pressure_pa}
        if ph == "waiting":
            c["va1"] = 1.0
        elif ph == "gf_pull":
            c.update(vp1=self._vp1(t_s, x, v), va1=1.0, brake_pressure_pa=0.0)
        elif ph == "gf_push":
            c.update(vp1=self._vp1(t_s, x, v), va2=1.0, ppu_mode="push", brake_pressure_pa=0.0)
        elif ph == "gf_braking":
            c.update(va2=1.0, ppu_mode="push",
                     brake_pressure_pa=self.brake.brake_pressure(t_s, x, v))
            if self._vent(v):
                c["va1"] = 1.0
        elif ph in ("stopped_fazenda", "stopped_gasometro", "done"):
            c.update(va1=1.0, va2=1.0, ppu_mode="pull" if ph == "stopped_fazenda" else "push")
            if ph == "done":
                c["blower_speed_radps"] = p.blower_speed_radps
        elif ph == "fg_pull":
            c.update(vp1=self._vp1(t_s, x, v), va2=1.0, brake_pressure_pa=0.0)
        elif ph == "fg_push":
            c.update(vp1=self._vp1(t_s, x, v), va1=1.0, ppu_mode="push", brake_pressure_pa=0.0)
        elif ph == "fg_braking":
            c.update(va1=1.0, ppu_mode="push",
                     brake_pressure_pa=self.brake.brake_pressure(t_s, x, v))
            if self._vent(v):
                c["va2"] = 1.0
        return c


# ---------------------------------------------------------------------------------------------
# Closed-loop mode (issue 7, item 3; supervision: issue 22, item 5)

STOP_REQUESTS = ("next_station", "immediate", "cancel")
#: phases in which the trajectory controller propels (it owns vp1, va1, va2 and the brake)
PROPEL_PHASES = ("gf_pull", "gf_push", "fg_pull", "fg_push")
BRAKE_PHASES = ("gf_braking", "fg_braking")
#: stopped between stations after an ``immediate`` request; stopped outside the station's arrival
#: window (a fault, then the recovery creep)
CLOSED_LOOP_PHASES = PHASES + ("stopped_line", "missed_stop", "safe_stop")


@dataclass(frozen=True)
class ClosedLoopParams(Section):
    """Closed-loop mode of the sequencer (keys ``closed_loop.*``)."""

    _name = "closed_loop"
    inversion_after_ppu_m: float = param(1.5, -50.0, 50.0, lo_open=False, unit="m",
                                         description="distance past the PPU junction at which the PPU inverts pull -> push [m] (closed loop: just past the junction band)")
    rearm_after_s: float = param(1.0, 0.0, 600.0, lo_open=False, unit="s",
                                 description="after a plant fault: time at rest with the controllers alive before the sequencer re-arms the plant [s]")
    alive_timeout_s: float = param(0.5, 0.0, 60.0, unit="s",
                                   description="a controller whose reference is older than this counts as absent [s]")
    arrival_window_m: float = param(0.30, 0.0, 1000.0, unit="m",
                                    description="an arrival is declared only at rest within +-this of the station [m]")
    missed_stop_wait_s: float = param(2.0, 0.0, 600.0, lo_open=False, unit="s",
                                      description="time at rest in missed_stop before the recovery creep [s]")
    creep_speed_mps: float = param(0.3, 0.0, 5.0, unit="m/s",
                                   description="speed limit of the recovery creep to the station [m/s]")
    max_creeps: int = param(3, 0, 100, lo_open=False, integer=True,
                            description="recovery creeps per station before the vehicle stays in missed_stop (a cancel request allows as many again)")
    braking_decel_min_mps2: float = param(0.5, 0.0, 5.0, unit="m/s^2",
                                          description="a reference's braking segment is accepted only where the measured speed needs at least this deceleration to stop at its target [m/s^2]")
    braking_slack_m: float = param(5.0, 0.0, 1000.0, lo_open=False, unit="m",
                                   description="distance added to that stopping distance (tracking error, slow approaches) [m]")
    target_tolerance_m: float = param(1.0, 0.0, 100.0, lo_open=False, unit="m",
                                      description="a reference's target farther than this from the leg's station is inconsistent (unless stopping on the line) [m]")


def station_name(leg: str) -> str:
    """The station a leg goes to: ``gf`` -> Fazenda, ``fg`` -> Gasometro."""
    return "Fazenda" if leg == "gf" else "Gasometro"


def stop_verdict(x_m: float, target_m: float, direction: float, station: str) -> str:
    """Where a stop at x_m ended against target_m for a travel in ``direction`` (+1 towards +x):
    "0.40 m past Fazenda", "302.00 m short of Fazenda"."""
    err = (x_m - target_m) * (1.0 if direction >= 0.0 else -1.0)
    return f"{abs(err):.2f} m {'past' if err > 0.0 else 'short of'} {station}"


class ClosedLoopSequencer:
    """The trip's mode logic in closed loop: phases and the set-points handed to the loops.

    The loops themselves run in the controller nodes; this keeps the phases of the open-loop
    procedure (``PHASES``) plus ``stopped_line`` (stopped between stations after an ``immediate``
    stop request), ``missed_stop`` (stopped outside the arrival window of the station) and
    ``safe_stop`` (the plant reported a fault: it holds its safe state). Each
    ``step(t_s, x_m, v_mps, segment, ref_age_s, ref_target_m)`` (the MEASURED position and speed,
    the trajectory reference's segment, age and target) returns (phase, setpoint, rearm) where
    setpoint = (target_m, stop_now, speed_limit_mps) for the trajectory controller (stop_now = 1:
    re-plan a comfortable stop from the measured state; speed_limit_mps > 0: plan the leg with
    at most this speed, the recovery creep; 0: the profile's own limit) and rearm is True on the
    one tick at which the plant is re-armed.

    * waiting -> gf_pull at ``start_s``; ``*_pull`` -> ``*_push`` once past the PPU junction by
      ``closed_loop.inversion_after_ppu_m``; propelling -> ``*_braking`` when the reference's
      segment becomes 2 (decelerate), if that is consistent with the state: its target is the
      leg's station within ``target_tolerance_m`` (or any target while an immediate stop is
      latched) and the measured speed needs at least ``braking_decel_min_mps2`` to stop there,
      v^2 / (2 d) + ``braking_slack_m`` >= the distance left; an inconsistent one is rejected
      (``rejected`` says why, for the node's throttled warning);
    * braking -> stopped when |v| < stop_speed_mps for stop_hold_s: ``stopped_<station>`` only
      within +-``arrival_window_m`` of the station; an immediate stop elsewhere is ``stopped_line``;
      any other stop is ``missed_stop``: ``fault_text`` names it ("missed_stop: stopped 0.40 m past
      Fazenda ..."), and after ``missed_stop_wait_s`` at rest the sequencer sends the vehicle
      creeping to the station (the propelling phase of the direction it must move in, speed limit
      ``creep_speed_mps``), at most ``max_creeps`` times; at the station the dwell, then the return
      leg (``round_trip``) or ``done``;
    * stop requests (``request(kind)``) latch in every phase: ``next_station``: the vehicle stops at
      the station it is going to and stays there; ``immediate``: stop_now is set (while propelling
      the trajectory controller plans a comfort stop and the brake controller takes it to rest,
      ``stopped_line``; while braking the stop goes on; at rest the vehicle stays); either blocks
      every departure (start, dwell end, resume, creep) until ``cancel``, which clears both and,
      stopped between stations, resumes the leg;
    * ``fault(reason)`` (the plant's status): -> safe_stop. Once the vehicle is at rest for
      ``rearm_after_s`` and a controller reference is fresh again (ref_age_s <= alive_timeout_s),
      the sequencer re-arms the plant and resumes the leg from where the vehicle stands (or stays
      at rest, ``stopped_line``, while a stop request is latched). A fault a re-arm cannot clear
      (``fault(reason, rearm_clears=False)``: the ATP's emergency brake, which only its reset at
      standstill clears) holds the safe stop, with no re-arm, until the plant reports ``ok``
      (``plant_ok``).
    """

    def __init__(self, params: TripSequencerParams | None = None,
                 closed: ClosedLoopParams | None = None):
        self.p = params if params is not None else TripSequencerParams()
        self.c = closed if closed is not None else ClosedLoopParams()
        self.phase = "waiting"
        self.phase_t0 = 0.0
        self.transitions = []
        self.leg = "gf"                 # the leg in progress or the next one
        self.hold_at_station = False    # next_station request pending/served
        self.stop_now = False           # immediate request latched
        self.faulted = False
        self.fault_held = False         # the plant's fault is one a re-arm cannot clear
        #: the supervision fault in force ("missed_stop: ..."; "" when none)
        self.fault_text = ""
        #: why this step rejected the reference (None when it did not)
        self.rejected = None
        self._slow_since = None
        self._line_stop = False         # the braking in progress is an immediate stop
        self._creeping = False          # the leg in progress is a recovery creep
        self._creeps = 0                # recovery creeps to this station so far
        self._missed_text = ""          # the verdict of the last missed stop

    # -- events -----------------------------------------------------------------------------
    def request(self, kind: str) -> bool:
        """A stop request (``STOP_REQUESTS``); returns False (ignored) for anything else."""
        if kind not in STOP_REQUESTS:
            return False
        if kind == "next_station":
            self.hold_at_station = True
        elif kind == "immediate":
            self.stop_now = True
            if self.phase in PROPEL_PHASES:
                self._line_stop = True
        else:
            self.hold_at_station = False
            self.stop_now = False
            self._creeps = 0
            if self.phase == "missed_stop":
                self._set_missed_text()
        return True

    def fault(self, reason: str, rearm_clears: bool = True) -> None:
        """The plant reported ``fault: ...``: it applies its safe state; the sequencer stops.
        ``rearm_clears`` False (the ATP's emergency brake): the sequencer's re-arm cannot clear
        it, so none is tried until the plant reports ``ok`` (:meth:`plant_ok`)."""
        self.faulted = True
        self.fault_held = not rearm_clears

    def plant_ok(self) -> None:
        """The plant reported ``ok``: a held fault is gone (the safe stop may re-arm)."""
        self.fault_held = False

    def target_m(self) -> float:
        return self.p.fazenda_m if self.leg == "gf" else self.p.gasometro_m

    def setpoint(self):
        """(target_m, stop_now, speed_limit_mps) of the current state."""
        return (self.target_m(), 1.0 if self.stop_now else 0.0,
                self.c.creep_speed_mps if self._creeping else 0.0)

    # -- state machine ----------------------------------------------------------------------
    def _enter(self, phase, t):
        self.phase = phase
        self.phase_t0 = t
        self._slow_since = None
        self.transitions.append((t, phase))

    def _stopped(self, t, v):
        if abs(v) < self.p.stop_speed_mps:
            if self._slow_since is None:
                self._slow_since = t
            return t - self._slow_since >= self.p.stop_hold_s
        self._slow_since = None
        return False

    def _direction(self):
        return 1.0 if self.leg == "gf" else -1.0

    def _past_ppu(self, x, direction):
        """True once x is past the PPU junction (in ``direction``) by ``inversion_after_ppu_m``."""
        if direction > 0.0:
            return x >= self.p.ppu_m + self.c.inversion_after_ppu_m
        return x <= self.p.ppu_m + -self.c.inversion_after_ppu_m

    def _propel_phase(self, x, direction=None):
        """pull before the PPU junction (in the direction of motion), push after it."""
        d = self._direction() if direction is None else direction
        return f"{'gf' if d > 0.0 else 'fg'}_{'push' if self._past_ppu(x, d) else 'pull'}"

    def _moving_direction(self):
        """+1 / -1: the direction of the propelling or braking phase in progress."""
        return 1.0 if self.phase.startswith("gf") else -1.0

    def _toward(self, x):
        """+1 / -1: the direction from x to the leg's station (the leg's when already there)."""
        gap = self.target_m() - x
        return self._direction() if abs(gap) <= 1e-9 else (1.0 if gap > 0.0 else -1.0)

    def _may_depart(self):
        return not self.stop_now and not self.hold_at_station

    def _braking_consistent(self, x, v, ref_target):
        """None when a reference's segment 2 fits the state, else why not."""
        c = self.c
        target = self.target_m() if ref_target is None else float(ref_target)
        if not math.isfinite(target):
            return f"segment 2 with a target {target!r}"
        if not self.stop_now and abs(target - self.target_m()) > c.target_tolerance_m:
            return (f"segment 2 towards {target:.2f} m, the leg goes to {station_name(self.leg)} "
                    f"at {self.target_m():.2f} m")
        left = (target - x) * self._moving_direction()
        reach = v * v / (2.0 * c.braking_decel_min_mps2) if c.braking_decel_min_mps2 > 0.0 else math.inf
        if left > reach + c.braking_slack_m:
            return (f"segment 2 with {left:.1f} m left to {target:.2f} m at {abs(v):.2f} m/s "
                    f"(accepted within {reach + c.braking_slack_m:.1f} m)")
        return None

    def _arrive(self, t, x):
        """At rest after a braking phase: the station, the line stop or a missed stop."""
        station = station_name(self.leg)
        target = self.target_m()
        if abs(x - target) <= self.c.arrival_window_m:
            self._line_stop = False
            self._creeping = False
            self._creeps = 0
            self.fault_text = ""
            self._enter("stopped_fazenda" if self.leg == "gf" else "stopped_gasometro", t)
        elif self._line_stop:
            self._line_stop = False
            self._creeping = False
            self._enter("stopped_line", t)
        else:
            self._creeping = False
            self._missed_text = (f"missed_stop: stopped {stop_verdict(x, target, self._direction(), station)}"
                                 f" at {x:.2f} m (arrival window +-{self.c.arrival_window_m:g} m)")
            self._set_missed_text()
            self._enter("missed_stop", t)

    @property
    def creeps_left(self) -> int:
        """Recovery creeps still allowed to this station (``max_creeps`` less those made)."""
        return max(0, self.c.max_creeps - self._creeps)

    def _set_missed_text(self):
        """fault_text of the missed stop in force: its verdict, and once no creep is left, that
        the vehicle stays (until a cancel request)."""
        self.fault_text = self._missed_text if self.creeps_left else (
            f"{self._missed_text}; recovery creeps exhausted ({self._creeps} of max_creeps "
            f"{self.c.max_creeps}): the vehicle stays here until a cancel request")

    def step(self, t_s, x_m, v_mps, segment=None, ref_age_s=math.inf, ref_target_m=None):
        p, c = self.p, self.c
        t, x, v = float(t_s), float(x_m), float(v_mps)
        rearm = False
        self.rejected = None
        if not (math.isfinite(t) and math.isfinite(x) and math.isfinite(v)):
            return self.phase, self.setpoint(), False
        ph = self.phase
        if self.faulted and ph not in ("safe_stop", "done"):
            self._line_stop = False
            self._creeping = False
            self._enter("safe_stop", t)
        elif ph == "safe_stop":
            if self._stopped(t, v) and t - self.phase_t0 >= c.rearm_after_s \
                    and ref_age_s <= c.alive_timeout_s and not self.fault_held:
                rearm = True
                self.faulted = False
                self._enter(self._propel_phase(x, self._toward(x)) if self._may_depart()
                            else "stopped_line", t)
        elif ph == "waiting":
            if t >= p.start_s and self._may_depart():
                self.leg = "gf"
                self._enter(self._propel_phase(x), t)
        elif ph in PROPEL_PHASES:
            # segment 2 (decelerate): round(segment) == 2, i.e. 1.5 <= segment <= 2.5 (halves to
            # even); False for NaN and inf
            if segment is not None and 1.5 <= segment <= 2.5:
                why = self._braking_consistent(x, v, ref_target_m)
                if why is None:
                    self._enter(f"{ph[:2]}_braking", t)
                else:
                    self.rejected = why
            if self.phase == ph and ph.endswith("pull") and self._past_ppu(x, self._moving_direction()):
                self._enter(self._propel_phase(x, self._moving_direction()), t)
        elif ph in BRAKE_PHASES:
            if self._stopped(t, v):
                self._arrive(t, x)
        elif ph == "stopped_line":
            if self._may_depart():
                self._enter(self._propel_phase(x, self._toward(x)), t)
        elif ph == "missed_stop":
            if self._stopped(t, v) and t - self.phase_t0 >= c.missed_stop_wait_s \
                    and not self.stop_now and self._creeps < c.max_creeps:
                self._creeps += 1
                self._creeping = True
                self._enter(self._propel_phase(x, self._toward(x)), t)
        elif ph == "stopped_fazenda" and not self.hold_at_station and not self.stop_now:
            if p.round_trip and t - self.phase_t0 >= p.dwell_s:
                self.leg = "fg"
                self._enter(self._propel_phase(x), t)
            elif not p.round_trip and t - self.phase_t0 >= p.final_dwell_s:
                self._enter("done", t)
        elif ph == "stopped_gasometro" and t - self.phase_t0 >= p.final_dwell_s \
                and self._may_depart():
            self._enter("done", t)
        return self.phase, self.setpoint(), rearm
