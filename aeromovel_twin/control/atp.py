"""The independent overspeed / end-of-line protection (ATP, issue 22 item 5): pure logic, no ROS.

What a train-protection system does, on the twin's line: from its OWN reading of the measured
position x and speed v (the sensors' topics, not a controller's estimate) it supervises

* a permitted speed towards each end of the line, the braking curve to the buffer face ahead
  (the pipe end minus the buffers' length, where ``vehicle.buffer_force`` starts), with the
  distance d left to it and the margin d_m kept before it:

      D = d - d_m,       v_perm(D) = sqrt((a t_r)^2 + 2 a D) - a t_r      (D > 0; 0 otherwise)  (ATP1)

  the speed from which the vehicle, running on at v for the reaction time t_r (the valves' and
  the brake cylinders' travel until the emergency brake bites) and then decelerating at the
  guaranteed emergency deceleration a = ``a_ebd_mps2``, stops at D: v t_r + v^2 / (2 a) = D.
  With t_r = 0 it is sqrt(2 a D);
* an absolute line speed limit ``v_max_mps``.

A violation latches the trip: towards a buffer (``end_of_line``) a speed above the trip speed

      v_trip = min(v_perm(D) + ``speed_tolerance_mps``, v_perm(d))                       (ATP2)

(the tolerance for the speed noise and the service curve's spread, but never so much that a trip
at v_trip would stop past the buffer face itself, D = d), or any motion towards the buffer
faster than ``standstill_mps`` inside the margin (D <= 0: a creep there trips; the curve
permits nothing), or |v| > ``v_max_mps`` (``overspeed``). The trip: the emergency-brake demand is True from
then on (the plant's latch, ``model.watchdog.EmergencyBrake``: both chambers sealed, the brake at
its maximum) and the fault names the cause once. Only ``reset`` at standstill (|v| <=
``standstill_mps``, an operator's command) clears it. The curve's guaranteed deceleration, the
reaction time and the margin are argued in docs/model-notes.md ("The emergency brake and the
ATP's braking curve") from the emergency stops measured on the twin.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from twin_spec import ParameterError, Section, param

from aeromovel_twin.model.params import LineParams, VehicleParams

__all__ = ["ATPParams", "ATP", "permitted_speed"]


@dataclass(frozen=True)
class ATPParams(Section):
    """The ATP's parameters (``atp.*`` of the aeromovel_atp node)."""

    _name = "atp"
    a_ebd_mps2: float = param(
        1.0, 0.05, 5.0, unit="m/s^2",
        description="guaranteed emergency deceleration of the braking curve (ATP1) [m/s^2]: below "
                    "the least the emergency brake achieves, loaded and empty, mu 0.015-0.025 "
                    "(docs/model-notes.md)")
    reaction_time_s: float = param(
        0.5, 0.0, 10.0, lo_open=False, unit="s",
        description="the vehicle runs on at its speed this long before the curve's deceleration "
                    "(valve stroke, brake cylinders, the sensors' sample) [s]")
    margin_m: float = param(
        0.5, 0.0, 100.0, lo_open=False, unit="m",
        description="the curve stops the vehicle this far before the buffer face [m]")
    speed_tolerance_mps: float = param(
        0.5, 0.0, 10.0, lo_open=False, unit="m/s",
        description="a trip when the speed towards a buffer exceeds the permitted speed by more "
                    "than this (the encoder's speed noise, the service curve's spread), capped "
                    "at the speed the curve stops at the buffer face (ATP2) [m/s]")
    v_max_mps: float = param(
        13.5, 0.1, 100.0, unit="m/s",
        description="absolute line speed limit: |v| above it trips (the profile's cruise is "
                    "12 m/s) [m/s]")
    buffer_length_m: float = param(
        VehicleParams().buffer_length_m, 0.0, 100.0, lo_open=False, unit="m",
        description="the end buffers' length before each pipe end (the plant's "
                    "vehicle.buffer_length_m): the curve ends at the buffer face [m]")
    standstill_mps: float = param(
        0.01, 0.0, 1.0, lo_open=False, unit="m/s",
        description="the operator's reset is accepted at |v| <= this [m/s]")


def permitted_speed(distance_m: float, a_mps2: float, t_r_s: float) -> float:
    """(ATP1): the speed [m/s] from which running on for t_r_s and then braking at a_mps2 stops
    within distance_m [m] (0 when distance_m <= 0)."""
    if distance_m <= 0.0:
        return 0.0
    at = a_mps2 * t_r_s
    return math.sqrt(at * at + 2.0 * a_mps2 * distance_m) - at


class ATP:
    """The protection's state: ``step(x_m, v_mps)`` once per sample returns the fault text when
    the trip latches at this sample (else None); ``tripped``, ``fault``, ``status`` (v_perm, v,
    d, tripped) of the last sample; ``reset(v_mps)`` at standstill."""

    def __init__(self, params: ATPParams | None = None, line: LineParams | None = None):
        self.p = params if params is not None else ATPParams()
        self.line = line if line is not None else LineParams()
        #: the buffer faces [m]: towards Gasometro (-x) and towards Fazenda (+x)
        self.face_g = self.line.pipe_end_gasometro_m + self.p.buffer_length_m
        self.face_f = self.line.pipe_end_fazenda_m - self.p.buffer_length_m
        if not self.face_g < self.line.gasometro_m:
            raise ParameterError("atp.buffer_length_m", self.p.buffer_length_m,
                                 f"< the {self.line.gasometro_m - self.line.pipe_end_gasometro_m:g} m "
                                 "between the Gasometro pipe end and the station")
        if not self.face_f > self.line.fazenda_m:
            raise ParameterError("atp.buffer_length_m", self.p.buffer_length_m,
                                 f"< the {self.line.pipe_end_fazenda_m - self.line.fazenda_m:g} m "
                                 "between Fazenda and its pipe end")
        self.tripped = False
        self.fault = ""
        self.status = (math.nan, math.nan, math.nan, 0.0)

    def curve(self, x_m: float, direction: int) -> tuple:
        """(v_perm [m/s], distance to the buffer face ahead [m]) at x_m moving in ``direction``
        (+1 towards Fazenda, -1 towards Gasometro)."""
        d = self.face_f - x_m if direction > 0 else x_m - self.face_g
        p = self.p
        return permitted_speed(d - p.margin_m, p.a_ebd_mps2, p.reaction_time_s), d

    def trip_speed(self, v_perm: float, d_m: float) -> float:
        """(ATP2): the speed [m/s] above which the ATP trips, at the permitted speed v_perm and
        the distance d_m [m] to the buffer face: the tolerance on top of the curve, capped at the
        speed that the curve's deceleration stops exactly at the face."""
        p = self.p
        return min(v_perm + p.speed_tolerance_mps,
                   permitted_speed(d_m, p.a_ebd_mps2, p.reaction_time_s))

    def step(self, x_m: float, v_mps: float):
        if not (math.isfinite(x_m) and math.isfinite(v_mps)):
            return None                       # no reading: the plant's watchdog covers silence
        p = self.p
        direction = 1 if v_mps >= 0.0 else -1
        v_perm, d = self.curve(x_m, direction)
        reason = None
        if not self.tripped:
            if abs(v_mps) > p.v_max_mps:
                reason = (f"overspeed: |v| = {abs(v_mps):.2f} m/s > v_max {p.v_max_mps:g} m/s "
                          f"at x = {x_m:.2f} m")
            elif d - p.margin_m <= 0.0 and abs(v_mps) > p.standstill_mps:
                reason = (f"end_of_line: moving at {abs(v_mps):.2f} m/s inside the "
                          f"{p.margin_m:g} m margin")
            elif abs(v_mps) > self.trip_speed(v_perm, d):
                reason = (f"end_of_line: |v| = {abs(v_mps):.2f} m/s > permitted {v_perm:.2f} + "
                          f"{p.speed_tolerance_mps:g} m/s")
            if reason is not None and reason.startswith("end_of_line"):
                end = "Fazenda" if direction > 0 else "Gasometro"
                reason += f" at x = {x_m:.2f} m, {d:.2f} m before the {end} buffer"
            if reason is not None:
                self.tripped = True
                self.fault = reason
        self.status = (v_perm, v_mps, d, 1.0 if self.tripped else 0.0)
        return reason

    def reset(self, v_mps: float) -> bool:
        """The operator's reset: clears the trip at standstill only (returns whether it did)."""
        if self.tripped and math.isfinite(v_mps) and abs(v_mps) <= self.p.standstill_mps:
            self.tripped = False
            self.fault = ""
            return True
        return False
