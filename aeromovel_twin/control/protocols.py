"""The small protocols behind which the trip's controllers live (issue 7, structure).

``BrakeController`` and ``PropulsionController`` are the laws the open-loop ``TripSequencer`` calls
(``OpenLoopBrake`` and the fixed Vp1 opening are its defaults). The closed-loop controllers run as
nodes of their own (aeromovel_trajectory_controller, aeromovel_brake_controller); their pure logic is
``control.propulsion.CascadeController`` (``TrackingController`` below) and the brake helper's
``control.brake``. Pure: no ROS, no I/O.
"""
from __future__ import annotations

from typing import Protocol

__all__ = ["BrakeController", "PropulsionController", "TrackingController"]


class BrakeController(Protocol):
    """Brake pressure law used in the braking phases (the later closed-loop / ABS controller)."""

    def reset(self, t_s: float, position_m: float, speed_mps: float, target_m: float) -> None:
        """Called when a braking phase starts (target_m: the station position)."""

    def brake_pressure(self, t_s: float, position_m: float, speed_mps: float) -> float:
        """Brake pressure command [Pa]."""


class PropulsionController(Protocol):
    """Vp1 opening law while propelling (default: the fixed ``vp1_opening``)."""

    def vp1_opening(self, phase: str, t_s: float, position_m: float, speed_mps: float) -> float:
        """Vp1 opening [0..1]."""



class TrackingController(Protocol):
    """A closed-loop propulsion law: the commands it owns for one tick (``CascadeController``)."""

    def step(self, t_s: float, phase: str, ref, x: float, v: float, p1al: float, p2al: float,
             p_dist=None) -> dict:
        """Commands (keys of model.plant.Inputs) from the reference (x_ref, v_ref, a_ref) and
        the measured position, speed and piston-face pressures."""

    def set_mass(self, m_kg: float) -> None:
        """A mass estimate [kg] for the feedforward."""
