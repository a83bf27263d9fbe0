"""Run summary of an Aeromovel trip: the events and legs that ``pneumatic-twins run aeromovel --json`` adds.

``TripEvents`` is the pure logic, fed one sample at a time with ``feed(topic, t_s, value)``: the plots
and tests use it directly on bag data or synthetic streams. ``TripSummary(node)`` is the summary hook
named in ``config/aeromovel.graph.yaml``: it subscribes to the topics below with a node handle and feeds
them in; it reads the line geometry from the ``line.*`` parameters of that handle (the ``/**``
section of the params files, which the plant and the trip sequencer read too).

Events (each ``{"name", "t_s", "x_m"}``, x_m the true vehicle position at that time):

* ``ramp``: the vehicle enters the 3 deg ramp section of the line (from either side);
* ``ppu_crossing``: the vehicle position crosses the PPU junction;
* ``ppu_inversion``: the PPU mode command changes from ``pull`` to ``push`` (the mid-leg inversion);
* ``vp1_closed``: the Vp1 opening command falls from > 0 to 0 and stays there for
  ``VP1_CLOSED_HOLD_S`` (2 s) or to the end of the run: the propulsion's end (the open-loop
  procedure's one closure per leg; in the closed loop the cascade also shuts Vp1 for tenths of
  a second while it accelerates, 27 times in the loaded round trip: those are not events);
* ``buffer_impact``: the vehicle enters an end buffer (its face: the pipe end plus the buffers'
  length, where ``vehicle.buffer_force`` starts); the leg's ``buffer_impact_mps`` and a warning
  give the speed;
* ``atp_trip``: the ATP (``/aeromovel/atp/fault``) reports a new fault, its text in ``reason``
  ("overspeed: |v| = 13.60 m/s > v_max 13.5 m/s at x = 150.14 m: emergency brake");
  ``missed_stop``-type supervision faults of the trip sequencer (``/aeromovel/trip/fault``) are
  ``trip_fault`` and the plant's own faults (``/aeromovel/plant/status``: a command timeout, its
  safe state) ``plant_fault``, each with its ``reason`` (the plant's status during the ATP's
  emergency brake is that trip, not another event); each adds a line to ``result()["warnings"]``;
* ``stopped``: the vehicle, after moving faster than ``V_MOVING_MPS``, slows below ``V_STOP_MPS``;
* ``departure``: the vehicle, at rest, first exceeds ``V_DEPART_MPS`` and then goes on to exceed
  ``V_MOVING_MPS`` without falling back below ``V_STOP_MPS`` (opens a leg; a brake or buffer wobble
  after a stop is not a departure).

Legs (one per departure; issue 7 item 5, the same keys in the open-loop and the closed-loop graph).
A leg ends at a DECLARED arrival: the trip phase (``/aeromovel/trip/phase``) becoming ``stopped_*``
or ``done`` (the sequencer declares a station arrival only inside its arrival window); a stop
before that (a missed stop) and the recovery creep after it belong to the leg, and a departure
while the phase is ``stopped_*`` or ``done`` (a wobble at rest) opens no leg. Without phase
messages a leg ends at its ``stopped`` event.

* ``from``: the station of the last declared stop (``stopped_fazenda`` -> Fazenda; ``line`` after
  ``stopped_line``, a resume after a stop between stations); without one (no sequencer: a replay
  of field commands) the previous leg's target when it is still the nearest station (a leg that
  overran it departs from it), else the station within ``REACHED_TOL_M`` of the departure
  position, else ``line``; ``to``: the TARGET station: the station nearest to the trajectory
  reference's ``target_m`` when a reference (``/aeromovel/trajectory/reference``) is published
  during the leg (closed loop), else the next station in the direction of travel other than
  ``from`` (open loop: after an overrun of Fazenda the way back goes to Gasometro, though Fazenda
  lies ahead), or ``line`` when every station is behind (a vehicle running away towards a line
  end: no ``target_m``; its warning says how far past the nearest station it is); ``target_m``
  its position;
* ``departure_s``, ``arrival_s`` (the last ``stopped`` event of the leg; None if the run ended
  first), ``trip_time_s`` (arrival - departure), ``stop_position_m`` (true position at the declared
  arrival), ``stop_error_m`` (signed, reached - target), ``reached`` (|stop_error_m| <=
  ``REACHED_TOL_M``); a leg that stops farther than that from its station is NOT reported as
  reached: ``reached`` is False and ``result()["warnings"]`` has a line with the target and the
  reached position, "stopped 28.00 m short of Fazenda" or "... past Fazenda" along the direction
  of travel;
* ``max_speed_mps`` (largest |v|); ``max_abs_acceleration_mps2`` and ``max_abs_jerk_mps3``: the
  comfort figures from the TRUE plant acceleration, filtered over ``COMFORT_WINDOW_S`` (0.5 s) by a
  moving mean, the jerk as the time derivative of that mean ((a(t) - a(t - 0.5 s)) / 0.5 s);
* ``speed_tracking_rms_mps`` / ``speed_tracking_max_mps``: v_ref - v (true speed) over the leg
  while a reference is published (None without one);
* ``blower_energy_kwh``: the blower shaft power integrated (trapezoidal rule) from the end of the
  previous leg (the run start for the first leg) to its end, so that the legs add up;
  ``result()["blower_energy_kwh"]`` is the whole run's (a round trip's: both legs and what follows
  the last arrival);
* ``abs_active_s``: time with the ABS active (``/aeromovel/control/abs_active``, any truthy sample
  held until the next; 0 when nothing publishes it); ``max_wheel_slip``: largest |creep| of eq. (4),
  (v - w r) / max(|v|, |w r|), over the trucks from the TRUE wheel speeds while |v| >= 0.3 m/s;
  from ``SLIDE_SLIP`` (0.2: far past the adhesion's peak, a few hundredths) the leg slid, and a
  warning says so ("leg 1 Gasometro -> Fazenda: the wheels slid (max slip 1.00: locked)");
* ``buffer_impact_mps``: the largest |v| at which the vehicle entered an end buffer during the
  leg (0 when it did not); each impact adds a line to ``result()["warnings"]``, "leg 2 Fazenda ->
  Gasometro hit the Gasometro buffer at 7.80 m/s (x = -2.25 m)".
"""
from __future__ import annotations

import math
from aeromovel_twin import topics as T

__all__ = ["TripEvents", "TripSummary", "summary_from_bag", "line_geometry", "TOPICS",
           "V_MOVING_MPS", "V_STOP_MPS", "V_DEPART_MPS", "REACHED_TOL_M", "COMFORT_WINDOW_S",
           "VP1_CLOSED_HOLD_S"]

V_MOVING_MPS = 0.2    # a vehicle faster than this is "moving" [m/s]
V_STOP_MPS = 0.01     # a moving vehicle slower than this has "stopped" [m/s]
V_DEPART_MPS = 0.05   # a vehicle at rest faster than this has "departed" [m/s]
REACHED_TOL_M = 2.0   # a leg stopping farther than this from its station has not reached it [m]
COMFORT_WINDOW_S = 0.5   # moving-mean window of the comfort figures [s]
SLIP_MIN_SPEED_MPS = 0.3  # slip is reported while |v| >= this [m/s]
SLIDE_SLIP = 0.2      # a leg whose max_wheel_slip reaches this slid: a warning [-]
REF_FRESH_S = 0.25    # a reference older than this is not used for the tracking figures [s]
VP1_CLOSED_HOLD_S = 2.0   # Vp1 shut at least this long is a ``vp1_closed`` event [s]
WALL_CLOCK_NS = 10 ** 17  # a bag time past this (3.2 years) is a wall clock, not a run's sim time [ns]

TOPICS = {
    "position": T.POSITION,
    "speed": T.SPEED,
    "power": T.BLOWER_POWER,
    "phase": T.PHASE,
    "ppu_mode": T.COMMANDS["ppu_mode"],
    "vp1": T.COMMANDS["vp1"],
    "acceleration": T.ACCELERATION,
    "reference": T.TRAJECTORY_REFERENCE,
    "wheels": T.WHEEL_SPEEDS,
    "abs": T.ABS_ACTIVE,
    "atp_fault": T.ATP_FAULT,
    "trip_fault": T.TRIP_FAULT,
    "plant_status": T.PLANT_STATUS,
}
#: the key of each topic of TOPICS (TripEvents.handler: its method ``_on_<key>``)
_TOPIC_KEY = {topic: key for key, topic in TOPICS.items()}
#: message type per key (the others are Float64)
_STRING_KEYS = ("phase", "ppu_mode", "atp_fault", "trip_fault", "plant_status")
#: the fault topics: key -> (event name, the texts that are no fault)
_FAULTS = {"atp_fault": ("atp_trip", ("",)), "trip_fault": ("trip_fault", ("",)),
           "plant_status": ("plant_fault", ("", "ok", T.EMERGENCY_BRAKE_STATUS))}
_FAULT_LABEL = {"atp_trip": "ATP trip", "trip_fault": "trip sequencer fault",
                "plant_fault": "plant fault"}
_ARRAY_KEYS = ("reference", "wheels")


def _wheel_radius_m():
    from aeromovel_twin.model.params import VehicleParams
    return VehicleParams().wheel_radius_m


def line_geometry(params=None) -> dict:
    """Positions along the line coordinate x [m] that the summary needs, from the model's line params.

    ``params``: a ``LineParams``, or an ``AeromovelParams`` (its ``.line``, and its
    ``.vehicle.buffer_length_m``; the default buffers' length with a ``LineParams``); None: the
    Porto Alegre defaults. Returns {"ppu_m": float, "ramp_m": (start, end), "stations": {name: x},
    "buffer_faces_m": {name: x}} (the buffer faces at each end, named by the station there).
    """
    from aeromovel_twin.model.params import LineParams, VehicleParams
    if params is None:
        params = LineParams()
    line = getattr(params, "line", params)
    buffer_m = getattr(params, "vehicle", VehicleParams()).buffer_length_m
    return {
        "ppu_m": float(line.ppu_m),
        "ramp_m": (float(min(line.ramp_start_m, line.ramp_end_m)),
                   float(max(line.ramp_start_m, line.ramp_end_m))),
        "stations": {"Gasometro": float(line.gasometro_m), "Fazenda": float(line.fazenda_m)},
        "buffer_faces_m": {"Gasometro": float(line.pipe_end_gasometro_m + buffer_m),
                           "Fazenda": float(line.pipe_end_fazenda_m - buffer_m)},
    }


def _declared(phase: str) -> bool:
    """The trip phase is a declared stop (``stopped_*``, ``done``)."""
    return phase.startswith("stopped") or phase == "done"


class TripEvents:
    """Pure event and leg detector; feed it (topic, t_s, value) in time order."""

    def __init__(self, geometry: dict, wheel_radius_m: float | None = None):
        self.wheel_radius_m = float(wheel_radius_m) if wheel_radius_m is not None else _wheel_radius_m()
        self._acc = []          # (t, a) samples in the comfort window
        self._acc_sum = 0.0
        self._acc_mean = None   # (t, filtered a) of the previous sample
        self._ref = None        # (t, v_ref, target_m)
        self._abs = None        # (t, active) last ABS sample
        self.ppu_m = float(geometry["ppu_m"])
        self.ramp_m = tuple(float(v) for v in geometry["ramp_m"])
        self.stations = dict(geometry["stations"])
        #: the buffer faces (none in a geometry without them: no buffer events)
        faces = geometry.get("buffer_faces_m", {})
        self._face_g, self._face_f = faces.get("Gasometro"), faces.get("Fazenda")
        self._impacts = []      # (leg index, station, |v| [m/s], x [m]) per buffer entry
        self.events: list[dict] = []
        self.legs: list[dict] = []
        self.phases: list[tuple[float, str]] = []
        self._x = None          # last true position [m]
        self._moving = False
        self._at_rest = True
        self._pending = None    # (t, x) when a vehicle at rest first exceeded V_DEPART_MPS
        self._leg = None        # the open leg
        self._mode = None
        self._vp1 = None
        self._vp1_shut = None   # the vp1_closed event waiting for its hold: {name, t_s, x_m}
        self._t_p = None        # last power sample (t, P)
        self._p = None
        self._energy_j = 0.0    # blower energy since the last arrival [J]
        self._v = None          # last true speed [m/s]
        self._stop_t = None     # the last stop of the open leg [s]
        self._rest_t = None     # the last time |v| fell below V_STOP_MPS [s]
        self._v_prev_abs = None
        self._fault_text = {}   # the last text per fault topic key
        self._faults = []       # (event, warning line) per new fault

    # -- helpers ----------------------------------------------------------------------------
    def _event(self, name, t_s, x_m=None, emit=True):
        """The event ``name`` at t_s, at x_m (the last position if None), appended to ``events``
        (or only returned, ``emit`` False)."""
        x = self._x if x_m is None else x_m
        e = {"name": name, "t_s": round(float(t_s), 4),
             "x_m": None if x is None else round(float(x), 4)}
        if emit:
            self.events.append(e)
        return e

    @staticmethod
    def _insert(events, e):
        """``e`` into the time-ordered list ``events``, after the events at or before its time."""
        k = len(events)
        while k and events[k - 1]["t_s"] > e["t_s"]:
            k -= 1
        events.insert(k, e)

    def _nearest_station(self, x):
        if x is None or not self.stations:
            return None
        return min(self.stations, key=lambda k: abs(self.stations[k] - x))

    def _leg_target(self, leg):
        """A leg's target station: the one nearest the trajectory reference's target when one
        was published during it (closed loop), else the one chosen at its departure."""
        tref = leg.get("_target_ref")
        return leg["to"] if tref is None else self._nearest_station(tref)

    # -- input ------------------------------------------------------------------------------
    def feed(self, topic: str, t_s: float, value) -> None:
        """One message: topic name (see ``TOPICS``), time [s], value (float, or str for phase/mode)."""
        handler = self.handler(topic)
        if handler is not None:
            handler(t_s, value)

    def handler(self, topic: str):
        """The method that takes ``(t_s, value)`` of one topic of ``TOPICS`` (None for any other):
        what ``feed`` calls, for a caller that feeds one topic many times."""
        name = _TOPIC_KEY.get(topic)
        return None if name is None else getattr(self, "_on_" + name)

    def _on_power(self, t_s, value):
        p = float(value)
        t_s = float(t_s)
        if math.isfinite(p):
            if self._t_p is not None and t_s > self._t_p:
                self._energy_j += 0.5 * (p + self._p) * (t_s - self._t_p)
            self._t_p, self._p = t_s, p

    def _on_phase(self, t_s, value):
        value = str(value)
        if not self.phases or self.phases[-1][1] != value:
            self.phases.append((float(t_s), value))
            if _declared(value) and self._leg is not None and self._stop_t is not None:
                self._close_leg(float(t_s))

    def _fault(self, key, t_s, value):
        """A fault topic's text: a new fault (a text that is no fault's, other than the last)
        is an event with its ``reason`` and a warning."""
        text = str(value).strip()
        name, none = _FAULTS[key]
        if text != self._fault_text.get(key) and text not in none:
            e = self._event(name, t_s)
            e["reason"] = text
            where = "" if e["x_m"] is None else f" (x = {e['x_m']:.2f} m)"
            why = text[len("fault: "):] if text.startswith("fault: ") else text
            self._faults.append(f"{_FAULT_LABEL[name]} at {e['t_s']:.2f} s{where}: {why}")
        self._fault_text[key] = text

    def _on_atp_fault(self, t_s, value):
        self._fault("atp_fault", t_s, value)

    def _on_trip_fault(self, t_s, value):
        self._fault("trip_fault", t_s, value)

    def _on_plant_status(self, t_s, value):
        self._fault("plant_status", t_s, value)

    def _on_ppu_mode(self, t_s, value):
        mode = str(value)
        if self._mode == "pull" and mode == "push":
            self._event("ppu_inversion", t_s)
        self._mode = mode

    def _on_vp1(self, t_s, value):
        u = float(value)
        if self._vp1 is not None and self._vp1 > 0.0 and u <= 0.0:
            self._vp1_shut = self._event("vp1_closed", t_s, emit=False)
        elif u > 0.0:
            self._vp1_shut = None                   # opened again within the hold: no event
        self._vp1 = u
        self._vp1_held(t_s)

    def _vp1_held(self, t_s):
        """The pending closure of Vp1 is an event once it has been shut VP1_CLOSED_HOLD_S (at
        any message: the command topic may publish on change only)."""
        shut = self._vp1_shut
        if shut is not None and float(t_s) - shut["t_s"] >= VP1_CLOSED_HOLD_S - 1e-9:
            self._insert(self.events, shut)
            self._vp1_shut = None

    def _on_reference(self, t_s, value):
        d = list(value)
        if len(d) >= 4 and math.isfinite(d[1]) and math.isfinite(d[3]):
            self._ref = (float(t_s), float(d[1]), float(d[3]))
            if self._leg is not None and self._leg["arrival_s"] is None:
                self._leg["_target_ref"] = float(d[3])

    def _on_abs(self, t_s, value):
        t_s = float(t_s)
        on = bool(value) if not isinstance(value, float) else (math.isfinite(value) and value > 0.5)
        if self._abs is not None and self._abs[1] and self._leg is not None:
            self._leg["abs_active_s"] += max(0.0, t_s - self._abs[0])
        self._abs = (t_s, on)

    def _on_acceleration(self, t_s, a):
        t_s, a = float(t_s), float(a)
        if not math.isfinite(a):
            return
        buf = self._acc
        buf.append((t_s, a))
        self._acc_sum += a
        while buf and buf[0][0] <= t_s - COMFORT_WINDOW_S + 1e-9:
            self._acc_sum -= buf.pop(0)[1]
        mean = self._acc_sum / len(buf)
        leg = self._leg
        full = buf and t_s - buf[0][0] >= COMFORT_WINDOW_S - 0.1 - 1e-9
        if leg is not None and not self._at_rest:
            leg["max_abs_acceleration_mps2"] = max(leg["max_abs_acceleration_mps2"], abs(mean))
            if self._acc_mean is not None and t_s > self._acc_mean[0] and full:
                j = (mean - self._acc_mean[1]) / (t_s - self._acc_mean[0])
                leg["max_abs_jerk_mps3"] = max(leg["max_abs_jerk_mps3"], abs(j))
        self._acc_mean = (t_s, mean)

    def _on_wheels(self, t_s, w):
        w = list(w)
        leg = self._leg
        v = self._v
        if leg is None or self._at_rest or v is None or abs(v) < SLIP_MIN_SPEED_MPS:
            return
        r = self.wheel_radius_m
        for wi in w:
            if not math.isfinite(wi):
                continue
            u = wi * r
            den = max(abs(v), abs(u))
            if den > 0.0:
                leg["max_wheel_slip"] = max(leg["max_wheel_slip"], abs(v - u) / den)

    def _on_position(self, t_s, x):
        t_s, x = float(t_s), float(x)
        if self._vp1_shut is not None:
            self._vp1_held(t_s)
        if not math.isfinite(x):
            return
        if self._x is not None:
            x0 = self._x
            if (x0 - self.ppu_m) * (x - self.ppu_m) < 0.0 or (x == self.ppu_m != x0):
                self._event("ppu_crossing", t_s, x)
            a, b = self.ramp_m
            if not (a <= x0 <= b) and a <= x <= b:
                self._event("ramp", t_s, x)
            g, f = self._face_g, self._face_f
            if g is not None and x < g <= x0:
                self._buffer_impact(t_s, x, "Gasometro")
            elif f is not None and x > f >= x0:
                self._buffer_impact(t_s, x, "Fazenda")
        self._x = x

    def _buffer_impact(self, t_s, x, end):
        """The vehicle entered the end buffer at ``end`` (at the last speed sample)."""
        self._event("buffer_impact", t_s, x)
        s = abs(self._v) if self._v is not None else 0.0
        leg = self._leg if self._leg is not None else (self.legs[-1] if self.legs else None)
        if leg is not None:
            leg["buffer_impact_mps"] = max(leg["buffer_impact_mps"], round(s, 4))
        self._impacts.append((len(self.legs) - 1 if leg is not None else None, end, s, x))

    def _departure_station(self, x0):
        """Where a leg departs from: the station of the last declared stop (``stopped_<station>``;
        ``line`` after ``stopped_line``); without one, the previous leg's target station when it
        is still the nearest station to x0 (the leg stopped short of it or past it: the vehicle
        departs from there, e.g. back after an overrun); else the station within REACHED_TOL_M
        of x0, else ``line``."""
        for _, ph in reversed(self.phases):
            if ph == "stopped_line":
                return "line"
            if ph.startswith("stopped_"):
                name = ph[len("stopped_"):]
                for k in self.stations:
                    if k.lower() == name:
                        return k
                break
        near = self._nearest_station(x0)
        if (near is not None and self.legs and self.legs[-1]["arrival_s"] is not None
                and self._leg_target(self.legs[-1]) == near):
            return near
        if near is not None and x0 is not None and abs(self.stations[near] - x0) <= REACHED_TOL_M:
            return near
        return "line"

    def _target_station(self, x0, v, departs_from=None):
        """The next station in the direction of travel from x0 (farther than REACHED_TOL_M), not
        the station ``departs_from`` (a vehicle that overran its station and goes back departs
        from it, towards the other one); if none, the nearest one when it is ahead or within
        REACHED_TOL_M (a creep onto it), else ``line`` (every station behind)."""
        if x0 is None:
            return self._nearest_station(x0)
        ahead = {k: xs for k, xs in self.stations.items()
                 if (xs - x0) * v > 0.0 and abs(xs - x0) > REACHED_TOL_M and k != departs_from}
        if not ahead:
            near = self._nearest_station(x0)
            if near is not None and (self.stations[near] - x0) * math.copysign(1.0, v) < -REACHED_TOL_M:
                return "line"       # every station behind: running away towards a line end
            return near
        return min(ahead, key=lambda k: abs(ahead[k] - x0))

    def _on_speed(self, t_s, v):
        t_s, v = float(t_s), float(v)
        if not math.isfinite(v):
            return
        self._v = v
        s = abs(v)
        if self._at_rest:
            if self._pending is None and s > V_DEPART_MPS:
                self._pending = (t_s, self._x)          # maybe a departure ...
            elif self._pending is not None and s < V_STOP_MPS:
                self._pending = None                    # ... or only a settling wobble
            if self._pending is not None and s > V_MOVING_MPS and self._leg is not None:
                self._pending = None                    # moving on in the open leg (a creep)
                self._at_rest = False
            elif self._pending is not None and s > V_MOVING_MPS and self.phases \
                    and _declared(self.phases[-1][1]):
                self._pending = None                    # a wobble at a declared stop: no leg
            elif self._pending is not None and s > V_MOVING_MPS:
                t0, x0 = self._pending                  # confirmed: the leg starts at t0
                self._pending = None
                self._at_rest = False
                self._event("departure", t0, x0)
                frm = self._departure_station(x0)
                to = self._target_station(x0, v, frm)
                self._leg = {"from": frm, "to": to, "_x0": x0, "_dir": math.copysign(1.0, v),
                             "target_m": self.stations.get(to),
                             "departure_s": round(float(t0), 4), "arrival_s": None,
                             "trip_time_s": None, "stop_position_m": None, "stop_error_m": None,
                             "reached": None, "max_speed_mps": 0.0,
                             "max_abs_acceleration_mps2": 0.0, "max_abs_jerk_mps3": 0.0,
                             "speed_tracking_rms_mps": None, "speed_tracking_max_mps": None,
                             "blower_energy_kwh": None, "abs_active_s": 0.0, "max_wheel_slip": 0.0,
                             "buffer_impact_mps": 0.0,
                             "_se2": 0.0, "_n": 0, "_emax": 0.0}
                self.legs.append(self._leg)
        leg = self._leg
        if leg is not None and not self._at_rest:
            leg["max_speed_mps"] = max(leg["max_speed_mps"], round(s, 4))
            ref = self._ref
            if ref is not None and t_s - ref[0] <= REF_FRESH_S:
                e = ref[1] - v
                leg["_se2"] += e * e
                leg["_n"] += 1
                leg["_emax"] = max(leg["_emax"], abs(e))
        if s < V_STOP_MPS and self._v_prev_abs is not None and self._v_prev_abs >= V_STOP_MPS:
            self._rest_t = t_s                  # (a creep's end too, slower than V_MOVING_MPS)
        self._v_prev_abs = s
        if s > V_MOVING_MPS:
            self._moving = True
        elif self._moving and s < V_STOP_MPS:
            self._moving = False
            self._at_rest = True
            self._event("stopped", t_s)
            if self._leg is not None:
                self._stop_t = t_s
                if not self.phases or _declared(self.phases[-1][1]):
                    self._close_leg(t_s)        # no sequencer (or the phase came first)

    def _close_leg(self, t_s):
        """The open leg ends at t_s [s] (a declared arrival): arrival at its last stop, the position
        now, the energy up to now."""
        leg = self._leg
        t_arr = self._stop_t if self._rest_t is None else max(self._stop_t, self._rest_t)
        if self._t_p is not None and t_s > self._t_p:   # power held up to the end of the leg
            self._energy_j += self._p * (t_s - self._t_p)
            self._t_p = t_s
        leg.update(arrival_s=round(float(t_arr), 4),
                   trip_time_s=round(float(t_arr) - leg["departure_s"], 4),
                   stop_position_m=None if self._x is None else round(self._x, 4),
                   blower_energy_kwh=round(self._energy_j / 3.6e6, 6))
        self._energy_j = 0.0
        self._leg = None
        self._stop_t = None

    # -- output -----------------------------------------------------------------------------
    def result(self) -> dict:
        """{"events": [...], "legs": [...], "warnings": [...]} (plain JSON data; "warnings" only
        when a leg stopped farther than REACHED_TOL_M from its target station, its wheels slid,
        the vehicle hit a buffer, the ATP, the sequencer or the plant reported a fault, or the run
        ended in a leg without a declared arrival)."""
        from aeromovel_twin.control.trip_sequencer import stop_verdict
        legs = []
        names = []              # "leg 2 Fazenda -> Gasometro" per leg, for the warnings
        warnings = list(self._faults)   # the faults first: they explain what follows
        # the run's energy: the closed legs' and what came after the last arrival (or the open leg's)
        total_j = self._energy_j
        for i, leg in enumerate(self.legs):
            leg = dict(leg)
            if leg["blower_energy_kwh"] is None:     # run ended before the arrival
                leg["blower_energy_kwh"] = round(self._energy_j / 3.6e6, 6)
            else:
                total_j += leg["blower_energy_kwh"] * 3.6e6
            x0 = leg.pop("_x0", None)
            travel = leg.pop("_dir", 1.0)
            leg["to"] = self._leg_target(leg)
            tref = leg.pop("_target_ref", None)
            if tref is not None:                     # closed loop: the reference's target
                leg["target_m"] = tref
            n, se2, emax = leg.pop("_n"), leg.pop("_se2"), leg.pop("_emax")
            if n:
                leg["speed_tracking_rms_mps"] = round(math.sqrt(se2 / n), 4)
                leg["speed_tracking_max_mps"] = round(emax, 4)
            for k in ("max_abs_acceleration_mps2", "max_abs_jerk_mps3", "abs_active_s",
                      "max_wheel_slip"):
                leg[k] = round(leg[k], 4)
            if leg["target_m"] is not None:
                leg["target_m"] = round(float(leg["target_m"]), 4)
            name = f"leg {i + 1} {leg['from']} -> {leg['to']}"
            names.append(name)
            if leg["stop_position_m"] is not None and leg["target_m"] is not None:
                err = leg["stop_position_m"] - leg["target_m"]
                leg["stop_error_m"] = round(err, 4)
                leg["reached"] = abs(err) <= REACHED_TOL_M
                if not leg["reached"]:
                    direction = leg["target_m"] - x0 if x0 is not None else err
                    warnings.append(
                        f"{name} stopped "
                        f"{stop_verdict(leg['stop_position_m'], leg['target_m'], direction, leg['to'])}: "
                        f"target {leg['target_m']:.2f} m, reached {leg['stop_position_m']:.2f} m "
                        f"(tolerance {REACHED_TOL_M:g} m)")
            if leg["arrival_s"] is None and self._x is not None:
                state = ("at rest" if self._v is not None and abs(self._v) < V_STOP_MPS
                         else f"at {abs(self._v or 0.0):.2f} m/s")
                if leg["target_m"] is not None:
                    where = ", " + stop_verdict(self._x, leg["target_m"],
                                                leg["target_m"] - (self._x if x0 is None else x0),
                                                leg["to"])
                else:                                # running away: from the nearest station
                    near = self._nearest_station(self._x)
                    where = ("" if near is None else ", moving away from every station, "
                             + stop_verdict(self._x, self.stations[near], travel, near))
                warnings.append(f"{name} has no declared arrival: at the run's end the vehicle "
                                f"is at {self._x:.2f} m ({state}){where}")
            if leg["max_wheel_slip"] >= SLIDE_SLIP:
                slip = leg["max_wheel_slip"]
                how = ": locked" if 0.99 <= slip <= 1.0 else ": turning backwards" if slip > 1.0 else ""
                warnings.append(f"{name}: the wheels slid (max slip {slip:.2f}{how})")
            legs.append(leg)
        for i, end, s, x in self._impacts:
            where = "" if i is None else names[i] + " "
            warnings.append(f"{where}hit the {end} buffer at {s:.2f} m/s (x = {x:.2f} m)")
        events = list(self.events)
        if self._vp1_shut is not None:              # shut up to the end of the run
            self._insert(events, dict(self._vp1_shut))
        out = {"events": events, "legs": legs,
               "blower_energy_kwh": round(total_j / 3.6e6, 6)}
        if warnings:
            out["warnings"] = warnings
        return out


def summary_from_bag(path, geometry: dict | None = None, wheel_radius_m: float | None = None) -> dict:
    """The run summary (``TripEvents.result()``: events, legs, energy, warnings) of a recorded
    bag: its ``TOPICS`` fed in the bag's order (log time, then the order they were written: the
    order a live summary node receives them), so that a bag that ``ros2 bag record`` made of a
    ``ros2 launch`` run has the summary ``pneumatic-twins run --json`` prints. ``geometry``:
    :func:`line_geometry` of the run's parameters (default: Porto Alegre's)."""
    from twin_runtime.bag.reader import read_messages
    det = TripEvents(geometry or line_geometry(), wheel_radius_m)
    first_ns = None
    for topic, t_ns, msg in read_messages(path, list(_TOPIC_KEY)):   # those the bag has
        first_ns = t_ns if first_ns is None else first_ns
        det.feed(topic, t_ns * 1e-9, msg["data"])
    res = det.result()
    if first_ns is not None and first_ns > WALL_CLOCK_NS:
        res.setdefault("warnings", []).insert(0, (
            f"the bag's times start at {first_ns * 1e-9:.0f} s: wall-clock receive times, and "
            "no /clock in the bag to carry them to the sim time; record /clock too (ros2 bag "
            "record /clock ...)"))
    return res


class TripSummary:
    """Summary hook of the Aeromovel graph: events and legs of the trip (for `pneumatic-twins run --json`).

    Built by ``pneumatic-twins run`` (twin_runtime.graph.build_local) on a node handle that carries
    the graph's wildcard parameters only: the ``/**:`` sections of the graph's params files and of
    ``--params`` files, and ``--set '/**.key=value'``. It declares the line geometry ``line.*``
    (every key of ``aeromovel_twin.model.params.LineParams``, validated the same way) and takes the
    PPU, ramp and station positions from it, so its ``ppu_crossing`` and ``ramp`` events and its
    stations are those of the line the plant and the trip sequencer run on (they read the same
    ``/**`` section). A bad value is the usual one-line parameter error. ``line`` is the LineParams
    in use.
    """

    def __init__(self, node):
        from twin_runtime.msg import Bool, Float64, Float64MultiArray, String
        from twin_runtime.params import declare_params

        from aeromovel_twin.model.params import LineParams

        self._node = node
        self._clock = node.get_clock()
        values = declare_params(node, {"line": LineParams().to_dict()})
        self.line = LineParams.from_dict(values["line"])
        self.events = TripEvents(line_geometry(self.line))
        for key, topic in TOPICS.items():
            msg_type = (String if key in _STRING_KEYS else Float64MultiArray if key in _ARRAY_KEYS
                        else Bool if key == "abs" else Float64)
            node.create_subscription(msg_type, topic, self._callback(topic), 100)

    def _callback(self, topic):
        handle = self.events.handler(topic)
        clock = self._clock

        def cb(msg):
            handle(clock.now().nanoseconds * 1e-9, msg.data)
        return cb

    def result(self) -> dict:
        res = self.events.result()
        log = self._node.get_logger()
        for w in res.get("warnings", []):
            log.warning(w)
        return res
