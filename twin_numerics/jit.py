"""Compiling the Aeromovel plant with numba, or leaving it as Python where numba is absent or off.

Two wrappers, applied as ``f = jit(f)`` / ``f = jitable(f)`` after the definition (not as
decorators: mutmut, benchmarks/mutation.py, does not mutate decorated functions):

* ``jit``: an entry point called from Python (``plant.model``, the integrator's kernel):
  ``numba.njit(cache=True)``. A call from Python costs ~0.1-0.5 µs of dispatch (0.14 µs for
  ``reg_root``'s two floats, ~0.5 µs with three arrays), more when it boxes a result tuple.
* ``jitable``: a function that compiled code calls (the subsystem equations, ``reg_root``, the
  kernel's helpers): ``numba.extending.register_jitable``. It stays the plain Python function for
  Python callers (the controllers, the anti-stall twin: no dispatch cost) and is compiled into each
  compiled caller.

``entry_point(dispatcher, *example)`` gives the compiled function of one signature, for a hot
caller that always passes the same types (the controllers' ticks): no type dispatch per call.

The plant's equations and its integrator loop run ~20 times faster compiled, the brake and
trajectory controllers' ticks ~10 times (docs/performance.md, closed loop). With numba missing, or ``NUMBA_DISABLE_JIT=1`` (numba's own switch, e.g. for coverage
and mutation testing), both wrappers return the function unchanged and everything runs as Python,
only slower. ``ENABLED`` says which.

The compiled code is cached on disk (~15-20 s to compile after an install or an edit, ~0.3 s to
load). numba checks a cached function only against its own file, not against the functions it
calls in other files; so the cache lives in a directory named after a hash of every source file
of ``twin_numerics``, ``aeromovel_twin/model`` and the controllers' kernels
(``aeromovel_twin/control/*_kernel.py``) and of the Python, numba and numpy versions
(``CACHE_DIR``, under ``$XDG_CACHE_HOME`` or ``~/.cache``: ``pneumatic_twins/numba/<hash>``): an
edit anywhere in the model compiles afresh.
A ``NUMBA_CACHE_DIR`` set by the user is left alone.

numba itself is imported on first need (``materialize``: the first call of an entry point, a
PlantSimulator or a compiled controller being built), not at import: a process that runs neither
the plant nor a compiled controller tick (the sensors, the sequencer, the anti-stall twin, a CLI
that refuses a parameter) does not pay its ~0.4 s import. Until then an entry point is a ``_Entry`` that forwards calls; ``materialize`` makes
every entry point its numba dispatcher and rebinds the names in this project's modules to it, so
that compiled callers see dispatchers.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["jit", "jitable", "materialize", "entry_point", "ENABLED", "CACHE_DIR", "will_compile", "say_compiling"]

#: numba is there and not switched off (found without importing it)
ENABLED = (os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")
           and importlib.util.find_spec("numba") is not None)

_HERE = Path(__file__).resolve().parent
#: the source files whose compiled code is cached together (what the compiled functions can call)
SOURCES = (tuple(sorted(_HERE.glob("*.py")))
           + tuple(sorted((_HERE.parent / "aeromovel_twin" / "model").glob("*.py")))
           + tuple(sorted((_HERE.parent / "aeromovel_twin" / "control").glob("*_kernel.py"))))
#: the packages whose module globals ``materialize`` rebinds
_OWN = ("twin_numerics", "aeromovel_twin")

_numba = None        # the numba module once materialized
_pending = []        # jitable functions to register with numba
_entries = []        # every jit entry point (_Entry)
CACHE_DIR = None


def _version(dist):
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:  # noqa: BLE001
        return ""


def _cache_dir():
    h = hashlib.sha256()
    h.update(f"{sys.version_info[:2]} {_version('numba')} {_version('numpy')}".encode())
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


class _Entry:
    """A jit entry point before ``materialize``: calls go to its numba dispatcher (made then)."""

    def __init__(self, fn):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.dispatcher = None

    def __call__(self, *args):
        return (self.dispatcher or materialize(self))(*args)

    def __repr__(self):
        return f"<jit entry point {self.py_func.__module__}.{self.py_func.__qualname__}>"


def materialize(fn=None):
    """Import numba, register the jitable functions, make every entry point its dispatcher and
    rebind the names in this project's modules; returns the dispatcher of ``fn`` (an entry point,
    a dispatcher or a plain function: returned as it is) or None. Without numba: ``fn`` itself."""
    global _numba, CACHE_DIR
    if ENABLED and _numba is None:
        import numba
        import numba.extending
        if os.environ.get("NUMBA_CACHE_DIR"):
            CACHE_DIR = os.environ["NUMBA_CACHE_DIR"]
        else:
            CACHE_DIR = _cache_dir()
            numba.config.CACHE_DIR = CACHE_DIR      # read when a cached function is created
        for f in _pending:
            numba.extending.register_jitable(f)
        _pending.clear()
        _numba = numba
    if _numba is not None and any(e.dispatcher is None for e in _entries):
        for e in _entries:
            if e.dispatcher is None:
                e.dispatcher = _numba.njit(cache=True)(e.py_func)
        for name, mod in list(sys.modules.items()):
            if mod is None or not name.startswith(_OWN):
                continue
            for k, v in list(vars(mod).items()):
                if type(v) is _Entry and v.dispatcher is not None:
                    setattr(mod, k, v.dispatcher)
    if type(fn) is _Entry:
        return fn.dispatcher if fn.dispatcher is not None else fn.py_func
    return fn


def entry_point(fn, *args):
    """``fn(*args)`` once (it compiles the dispatcher ``fn`` for the types of ``args``, or loads it
    from the cache), then the compiled function of that signature, to be called without numba's
    type dispatch: ~0.2 µs less a call (what a controller's tick, 4 000 calls a trip, saves);
    numba's ``Dispatcher.overloads[signature].entry_point``. The caller must pass the same types
    as ``args`` (the same float64 arrays, floats and ints): nothing checks them. Without numba
    (``fn`` a plain function) ``fn`` itself, after the same call."""
    fn(*args)
    overloads = getattr(fn, "overloads", None)
    if overloads is None:
        return fn
    return overloads[tuple(fn.typeof_pyval(a) for a in args)].entry_point


def jit(fn):
    """An entry point called from Python: ``numba.njit(cache=True)(fn)`` once materialized, ``fn``
    itself without numba."""
    if not ENABLED:
        return fn
    e = _Entry(fn)
    _entries.append(e)
    if _numba is not None:          # numba already in: no need to wait
        materialize()
        return e.dispatcher
    return e


def jitable(fn):
    """``fn``, registered with numba (when it is imported) so that compiled code can call it."""
    if ENABLED:
        if _numba is None:
            _pending.append(fn)
        else:
            _numba.extending.register_jitable(fn)
    return fn


def will_compile(fn) -> bool:
    """True when the first call of the entry point ``fn`` in this process will compile it: numba
    is on, nothing is compiled for it yet and its on-disk cache holds no entry for this source
    (numba's own index, which it checks against the file's stamp). False when unsure."""
    fn = materialize(fn)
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
