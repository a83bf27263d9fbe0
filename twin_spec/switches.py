"""The environment variables the package reads: ONE table (``SWITCHES``) and ONE function (``env``).

Every read of ``os.environ`` in the package goes through :func:`env`, which refuses a name that is
not in the table, so the table (and the README's "Environment switches" table, which a test holds
equal to it) lists all of them. Pure Python, no imports beyond the standard library.
"""
from __future__ import annotations

import os
from typing import NamedTuple

__all__ = ["Switch", "SWITCHES", "env", "flag"]


class Switch(NamedTuple):
    """One environment variable: ``name``, ``default`` (when unset), who reads it and what it does."""

    name: str
    default: str
    read_by: str
    effect: str


#: every environment variable the package reads
SWITCHES = (
    Switch("NUMBA_DISABLE_JIT", "0", "twin_numerics.jit",
           "1: numba's own switch; nothing is compiled, the same code runs as Python (as without numba)"),
    Switch("NUMBA_CACHE_DIR", "", "twin_numerics.jit",
           "numba's cache goes to `$NUMBA_CACHE_DIR/numba/<hash>` (default "
           "`$XDG_CACHE_HOME/pneumatic_twins/numba/<hash>`): one directory per compiled function, "
           "`<hash>` a hash of every source file its call graph reaches"),
    Switch("XDG_CACHE_HOME", "", "twin_numerics.jit",
           "base of the default numba cache (default `~/.cache`)"),
    Switch("PNEUMATIC_TWINS_PURE_MSGS", "0", "twin_runtime.msg",
           "1: the package's own message classes even where ROS 2's are importable"),
    Switch("PNEUMATIC_TWINS_DEBUG", "0", "twin_runtime.cli",
           "1: a CLI error prints its traceback, not only the one-line message"),
    Switch("AMENT_PREFIX_PATH", "", "twin_runtime.graph",
           "set by a sourced ROS 2 workspace: where installed graph files are found"),
)

_BY_NAME = {s.name: s for s in SWITCHES}


def env(name: str) -> str:
    """The value of the environment variable ``name`` (one of ``SWITCHES``), or its default."""
    try:
        default = _BY_NAME[name].default
    except KeyError:
        raise KeyError(f"{name!r} is not in twin_spec.switches.SWITCHES: add it there (and to the "
                       "README's table) before reading it") from None
    return os.environ.get(name, default)


def flag(name: str) -> bool:
    """True when the switch ``name`` is set to anything but '' or '0'."""
    return env(name) not in ("", "0")
