"""Compiling the Aeromovel plant with numba, or leaving it as Python where numba is absent or off.

Two wrappers, applied as ``f = jit(f)`` / ``f = jitable(f)`` after the definition (not as
decorators: mutmut, benchmarks/mutation.py, does not mutate decorated functions):

* ``jit``: an entry point called from Python (``plant.model``, the integrator's kernel):
  ``numba.njit(cache=True)``. A call from Python costs ~1-3 µs of dispatch.
* ``jitable``: a function that compiled code calls (the subsystem equations, ``reg_root``, the
  kernel's helpers): ``numba.extending.register_jitable``. It stays the plain Python function for
  Python callers (the controllers, the anti-stall twin: no dispatch cost) and is compiled into each
  compiled caller.

The plant's equations and its integrator loop run ~20 times faster compiled (docs/performance.md,
closed loop). With numba missing, or ``NUMBA_DISABLE_JIT=1`` (numba's own switch, e.g. for coverage
and mutation testing), both wrappers return the function unchanged and everything runs as Python,
only slower. ``ENABLED`` says which.

The compiled code is cached on disk (~15-20 s to compile after an install or an edit, ~0.3 s to
load). numba checks a cached function only against its own file, not against the functions it
calls in other files; so the cache lives in a directory named after a hash of every source file
of ``twin_numerics`` and ``aeromovel_twin/model`` and of the Python, numba and numpy versions
(``CACHE_DIR``, under ``$XDG_CACHE_HOME`` or ``~/.cache``: ``pneumatic_twins/numba/<hash>``): an
edit anywhere in the model compiles afresh.
A ``NUMBA_CACHE_DIR`` set by the user is left alone.
"""
from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["jit", "jitable", "ENABLED", "CACHE_DIR", "will_compile", "say_compiling"]

try:  # pragma: no cover - which branch runs depends on the machine
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        raise ImportError("NUMBA_DISABLE_JIT")
    import numba as _numba
    import numba.extending as _extending
except ImportError:  # pragma: no cover
    _numba = _extending = None

ENABLED = _numba is not None

_HERE = Path(__file__).resolve().parent
#: the source files whose compiled code is cached together (what the compiled functions can call)
SOURCES = tuple(sorted(_HERE.glob("*.py"))) + tuple(sorted((_HERE.parent / "aeromovel_twin" / "model").glob("*.py")))


def _cache_dir():
    h = hashlib.sha256()
    import numpy
    h.update(f"{sys.version_info[:2]} {getattr(_numba, '__version__', '')} {numpy.__version__}".encode())
    for p in SOURCES:
        h.update(p.name.encode())
        try:
            h.update(p.read_bytes())
        except OSError:
            pass
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    d = Path(base) / "pneumatic_twins" / "numba" / h.hexdigest()[:16]
    try:
        d.mkdir(parents=True, exist_ok=True)
        if not os.access(d, os.W_OK):
            raise OSError(d)
    except OSError:
        d = Path(tempfile.gettempdir()) / f"pneumatic_twins-numba-{os.getuid() if hasattr(os, 'getuid') else 0}" / d.name
        d.mkdir(parents=True, exist_ok=True)
    return str(d)


CACHE_DIR = None
if ENABLED:
    if os.environ.get("NUMBA_CACHE_DIR"):
        CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
    else:
        CACHE_DIR = _cache_dir()
        _numba.config.CACHE_DIR = CACHE_DIR      # read when a cached function is created


def jit(fn):
    """``numba.njit(cache=True)(fn)`` when numba is there, else ``fn`` itself."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True)(fn)


def jitable(fn):
    """``fn``, registered with numba so that compiled code can call it (compiled into the caller)."""
    if _extending is None:
        return fn
    return _extending.register_jitable(fn)


def will_compile(fn) -> bool:
    """True when the first call of the jit function ``fn`` in this process will compile it: numba
    is on, nothing is compiled for it yet and its on-disk cache holds no entry for this source
    (numba's own index, which it checks against the file's stamp). False when unsure."""
    if _numba is None or not hasattr(fn, "signatures") or fn.signatures:
        return False
    try:
        return not fn._cache._cache_file._load_index()
    except Exception:  # noqa: BLE001 - numba internals moved: say nothing rather than fail
        return False


_said = set()


def say_compiling(fn, what: str, seconds: str) -> None:
    """One line on stderr, once per process and ``what``, when ``fn``'s first call will compile."""
    if what not in _said and will_compile(fn):
        _said.add(what)
        sys.stderr.write(f"pneumatic_twins: compiling {what} with numba (the first run after an "
                         f"install or an edit, ~{seconds}; cached in {CACHE_DIR})\n")
        sys.stderr.flush()
