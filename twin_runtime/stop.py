"""This process's request to stop (the rclpy backend's spin loops read it): the first SIGINT or
SIGTERM, or the clock source at the graph's duration. The first request wins."""
from __future__ import annotations

from typing import Optional

__all__ = ["STOP", "STOP_POLL_S", "request_stop"]


class _StopRequest:
    """Why this process stops spinning (None: it does not). The first request wins: the
    first SIGINT or SIGTERM (Ctrl-C in a terminal sends SIGINT to every process of the group, and
    ``ros2 launch`` forwards its own: a node gets it twice), or the clock source at the graph's
    duration (:func:`request_stop`). Later signals are ignored while the node shuts down, so that no
    ``KeyboardInterrupt`` interrupts the orderly end (the recorder closing its bag)."""

    def __init__(self):
        self.reason: Optional[str] = None
        #: the process's exit status for this stop (non-zero: the run failed, e.g. a lockstep
        #: participant never came)
        self.status = 0

    def request(self, reason: str, status: int = 0) -> None:
        if self.reason is None:
            self.reason = reason
            self.status = status

    def reset(self) -> None:
        self.reason, self.status = None, 0

    def on_signal(self, signum, frame) -> None:   # noqa: ARG002 - the signal module's signature
        import signal as _signal
        self.request(_signal.Signals(signum).name)


STOP = _StopRequest()
#: the longest a stop request waits to be seen while the executor idles [s]
STOP_POLL_S = 0.1


def request_stop(reason: str, status: int = 0) -> None:
    """Ask this rclpy process to end its spin and shut down cleanly (first request wins): the clock
    source calls it at the graph's duration (status 0) or when its lockstep start fails (status 1:
    the process exits with it), the signal handlers on SIGINT / SIGTERM."""
    STOP.request(reason, status)
