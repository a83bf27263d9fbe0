"""What every ``pneumatic-twins`` subcommand shares, defined once: the argparse types (one-line
usage errors), the graph options (``--params``, ``--set``, ``--duration``), the one-line failure
and the user-error exit status. The subcommands' modules import it; it imports none of them."""
from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Optional

__all__ = ["EXIT_USER", "positive_float", "nonneg_float", "nonneg_int", "positive_int",
           "add_graph_options", "is_bag_dir", "fail_line"]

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


def nonneg_int(text: str) -> int:
    """argparse type: an integer >= 0 (a seed)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: accepted an integer >= 0")
    return v


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (workers, iterations)."""
    v = nonneg_int(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: accepted an integer >= 1")
    return v


def add_graph_options(p, *, params: str, sets: str, duration: Optional[str] = None,
                      duration_default=None) -> None:
    """The options of every command that builds a graph, defined once: ``--params FILE``
    (repeatable, ``args.params``), ``--set NODE.KEY=VALUE`` (repeatable, ``args.sets``) and, when
    ``duration`` (its help) is given, ``--duration S`` (> 0, ``args.duration``). The help texts
    say what each means for the command."""
    p.add_argument("--params", metavar="FILE", action="append", default=[], help=params)
    p.add_argument("--set", metavar="NODE.KEY=VALUE", action="append", default=[], dest="sets",
                   help=sets)
    if duration is not None:
        p.add_argument("--duration", metavar="S", type=positive_float, default=duration_default,
                       help=duration)


def is_bag_dir(path: str) -> bool:
    """A rosbag2 directory: it holds a metadata.yaml or an .mcap file."""
    return os.path.isdir(path) and (os.path.exists(os.path.join(path, "metadata.yaml"))
                                    or any(f.endswith(".mcap") for f in os.listdir(path)))


def fail_line(msg) -> int:
    """Print ``msg`` as one ``error: ...`` line on stderr; return the user-error exit status (2)."""
    msg = " ".join(str(msg).split("\n"))
    print(msg if msg.startswith("error:") else f"error: {msg}", file=sys.stderr)
    return EXIT_USER
