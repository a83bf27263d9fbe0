"""What every ``pneumatic-twins`` subcommand shares, defined once: the argparse types (one-line
usage errors), the graph options (``--params``, ``--set``, ``--duration``), the one-line failure
and the user-error exit status. The subcommands' modules import it; it imports none of them."""
from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from typing import Optional

__all__ = ["EXIT_USER", "positive_float", "nonneg_float", "nonneg_int", "positive_int",
           "add_graph_options", "is_bag_dir", "fail_line", "SignalHandlers", "signal_exit",
           "signal_name", "json_default", "run_duration"]

#: the exit status of a user error (bad graph, parameters, arguments): one line, no traceback
EXIT_USER = 2


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (for durations, rates), else a one-line usage error."""
    v = _number(text)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted a finite number > 0")
    return v


def nonneg_float(text: str, unit: str = "") -> float:
    """argparse type: a finite number >= 0 (a start time, an offset), else a one-line usage error
    (``unit``, e.g. " N s/m", ends the accepted range)."""
    v = _number(text)
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"{text!r}: accepted a finite number >= 0{unit}")
    return v


def _int_at_least(lo: int, what: str):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"{text!r}: accepted an integer >= {lo}")
        return v
    parse.__doc__ = f"argparse type: an integer >= {lo} ({what}), else a one-line usage error."
    return parse


nonneg_int = _int_at_least(0, "a seed")
positive_int = _int_at_least(1, "workers, iterations, runs")


def add_graph_options(p, *, params: str, sets: Optional[str],
                      duration: Optional[str] = None) -> None:
    """The options of every command that builds a graph or reads a run's parameters, defined
    once: ``--params FILE`` (repeatable, ``args.params``), when ``sets`` (its help) is given
    ``--set NODE.KEY=VALUE`` (repeatable, ``args.sets``) and, when ``duration`` is given,
    ``--duration S`` (> 0, ``args.duration``). The help texts say what each means for the
    command."""
    p.add_argument("--params", metavar="FILE", action="append", default=[], help=params)
    if sets is not None:
        p.add_argument("--set", metavar="NODE.KEY=VALUE", action="append", default=[],
                       dest="sets", help=sets)
    if duration is not None:
        p.add_argument("--duration", metavar="S", type=positive_float, help=duration)


def run_duration(spec, duration_s: Optional[float]) -> float:
    """``--duration`` (when given) or the graph's ``duration_s``; ParameterError if neither."""
    if duration_s is None:
        duration_s = spec.duration_s
    if duration_s is None:
        from twin_spec.errors import ParameterError
        raise ParameterError(f"graph '{spec.name}' has no duration_s: give --duration S",
                             file=spec.path)
    return duration_s


def is_bag_dir(path: str) -> bool:
    """A rosbag2 directory: it holds a metadata.yaml or an .mcap file."""
    return os.path.isdir(path) and (os.path.exists(os.path.join(path, "metadata.yaml"))
                                    or any(f.endswith(".mcap") for f in os.listdir(path)))


def fail_line(msg) -> int:
    """Print ``msg`` as one ``error: ...`` line on stderr; return the user-error exit status (2)."""
    msg = " ".join(str(msg).split("\n"))
    print(msg if msg.startswith("error:") else f"error: {msg}", file=sys.stderr)
    return EXIT_USER


def signal_exit(signum: int) -> int:
    """The exit status of a command stopped by signal ``signum``: 130 (SIGINT), 143 (SIGTERM)."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    """``SIGINT``, ``SIGTERM`` (the number for a signal without a name)."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return str(signum)


class SignalHandlers:
    """``with`` block: SIGINT and SIGTERM call the subclass's ``on_signal(signum)`` instead of
    raising KeyboardInterrupt; the previous handlers come back at the end. Outside the main
    thread (no handler can be installed there) nothing changes."""

    def on_signal(self, signum: int) -> None:
        raise NotImplementedError

    def __enter__(self):
        self._old = {}
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, lambda signum, _frame: self.on_signal(signum))
            except (ValueError, OSError):      # not in the main thread
                pass
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        self._old = {}
        return False


def json_default(obj):
    """``json.dump(..., default=json_default)`` of the reports: numpy scalars and arrays as
    numbers and lists, sets and tuples as lists, anything else as its text."""
    import numpy as np
    if isinstance(obj, (np.generic, np.ndarray)):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return str(obj)
