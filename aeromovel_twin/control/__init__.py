"""Aeromovel controllers, pure (no ROS, no I/O): the paper's open-loop trip procedure and the
closed-loop ones of issue 7 (docs/control.md): motion profile, cascade tracking, mode logic, and the
brake controller's station stop, ABS and mass estimator (``brake``, ``abs``, ``mass_estimator``)."""
from .profile import ProfileLimits, plan_rest_to_rest, plan_stop
from .propulsion import CascadeController, CascadeParams
from .protocols import BrakeController, PropulsionController, TrackingController
from .trajectory import TrajectoryController
from .trip_sequencer import (PHASES, ClosedLoopParams, ClosedLoopSequencer, OpenLoopBrake,
                             TripSequencer, TripSequencerParams)

__all__ = ["PHASES", "BrakeController", "OpenLoopBrake", "PropulsionController", "TrackingController",
           "TripSequencer", "TripSequencerParams", "ClosedLoopParams", "ClosedLoopSequencer",
           "ProfileLimits", "plan_rest_to_rest", "plan_stop", "CascadeController", "CascadeParams",
           "TrajectoryController"]
