"""Compiling with numba where it is there, the same code as Python where it is not.

Three wrappers, applied as ``f = jit(f)`` / ``f = jitable(f)`` after the definition (not as
decorators: mutmut, benchmarks/mutation.py, does not mutate decorated functions), and a factory:

* ``jit(fn)``: an entry point called from Python (``plant.model``): an ``Entry`` that calls
  ``numba.njit(cache=True)(fn)``, made on the first call. Compiled code that names an ``Entry``
  calls its compiled function (numba types an ``Entry`` as its dispatcher), so a name imported at
  any time is the same object everywhere: nothing is rebound.
* ``jitable(fn)``: a function that compiled code calls (the subsystem equations, ``reg_root``, the
  stepper's helpers): registered with numba (``numba.extending.register_jitable``) and compiled
  into each compiled caller; Python callers call the plain function (no dispatch cost).
* ``compiled(factory, *fns)``: ``factory(*fns)`` is a closure over jitable functions (the stepper's
  loop over a model's rhs, ``twin_numerics.stepper``); with numba the closure is compiled with
  them inlined and cached on disk, one per distinct ``fns``; without numba it is returned as it is.

Without numba, or with ``NUMBA_DISABLE_JIT=1`` (numba's own switch, read through
``twin_spec.switches``), every wrapper returns the function unchanged and everything runs as
Python, only slower. ``ENABLED`` says which.

The cache. numba checks a cached function only against its own file, not against the functions it
calls in other files; so each compiled function gets a cache directory named after a hash of
every source file its compiled call graph reaches (``sources(fn)``: the files of the functions it
names, of those they name, recursively through globals, closures and modules' attributes, and of
the project modules each of those files imports) and of the Python, numba and numpy versions:
``<base>/pneumatic_twins/numba/<hash>`` with ``<base>`` ``$NUMBA_CACHE_DIR``, else
``$XDG_CACHE_HOME`` or ``~/.cache`` (``cache_dir(fn)``). An edit to any compiled-in helper
compiles afresh (~15-20 s for the Aeromovel plant; ~0.3 s to load after).

numba itself is imported on first need (the first call of an entry point or a compiled loop being
built), not at import: a process that compiles nothing (the sensors, the sequencer, the anti-stall
twin, a CLI that refuses a parameter) does not pay its ~0.4 s import.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
import types
from pathlib import Path

from twin_spec.switches import env, flag

__all__ = ["jit", "jitable", "compiled", "materialize", "ENABLED", "Entry",
           "sources", "cache_dir", "will_compile", "say_compiling"]

#: numba is there and not switched off (found without importing it)
ENABLED = not flag("NUMBA_DISABLE_JIT") and importlib.util.find_spec("numba") is not None

#: the directory the project's packages live in (the clone, or site-packages once installed)
_ROOT = Path(__file__).resolve().parent.parent


def _top_levels():
    """The project's top-level packages (its distribution's top_level.txt), or None (unknown:
    every file under _ROOT counts as the project's)."""
    try:
        from importlib.metadata import distribution
        text = distribution("pneumatic_twins").read_text("top_level.txt")
    except Exception:  # noqa: BLE001 - not installed: a bare clone on sys.path
        return None
    return frozenset(text.split()) if text else None


#: the project's top-level packages: their source files are hashed into the cache key
_TOPS = _top_levels()

_numba = None        # the numba module once imported
_pending = []        # jitable functions to register with numba when it is imported
_compiled = {}       # (factory, fns) -> compiled closure


def _numba_in():
    """Import numba (once), register the pending jitable functions and teach numba the Entry type."""
    global _numba
    if _numba is None:
        import numba
        import numba.extending

        @numba.extending.typeof_impl.register(Entry)
        def _typeof_entry(val, c):
            return numba.types.Dispatcher(val.dispatcher_())

        for f in _pending:
            numba.extending.register_jitable(f)
        _pending.clear()
        _numba = numba
    return _numba


def _version(dist):
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:  # noqa: BLE001
        return ""


def _own_file(obj):
    """The project source file defining obj (a function, class or module), or None."""
    try:
        f = inspect.getsourcefile(obj)
    except Exception:  # noqa: BLE001 - built-in or without a file: not a project source
        return None
    if f is None:
        return None
    p = Path(f).resolve()
    if _ROOT not in p.parents:
        return None
    top = p.relative_to(_ROOT).parts[0]
    return p if _TOPS is None or top.removesuffix(".py") in _TOPS else None


def _code_names(code):
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _code_names(c)
    return names


def sources(fn) -> tuple:
    """Every project source file that compiling ``fn`` (an Entry, a dispatcher or a function) may
    compile in: the files of the functions in its call graph (globals, closure cells, attributes
    of the modules it names), and of the project modules and objects those files import (where
    the constants it reads come from). Sorted paths."""
    files = set()
    modules_seen = set()
    seen = set()
    stack = [fn]
    while stack:
        f = stack.pop()
        f = getattr(f, "py_func", f)               # an Entry or a numba dispatcher
        if not isinstance(f, types.FunctionType) or id(f) in seen:
            continue
        seen.add(id(f))
        path = _own_file(f)
        if path is None:
            continue
        files.add(path)
        mod = sys.modules.get(f.__module__)
        if mod is not None and mod.__name__ not in modules_seen:
            modules_seen.add(mod.__name__)
            for v in vars(mod).values():           # what the file imports from the project
                src = _own_file(v) if isinstance(v, (types.ModuleType, type, types.FunctionType)) else None
                if src is not None:
                    files.add(src)
        g = f.__globals__
        names = _code_names(f.__code__)
        cands = [g[n] for n in names if n in g]
        cands += [c.cell_contents for c in (f.__closure__ or ())]
        for v in cands:
            if isinstance(v, types.ModuleType):     # mod.func(...): its functions by name
                if _own_file(v) is not None:
                    files.add(_own_file(v))
                    stack.extend(getattr(v, n) for n in names if hasattr(v, n))
            else:
                stack.append(v)
    return tuple(sorted(files))


def cache_key(fn) -> str:
    """A hash of ``sources(fn)``'s contents (and their paths below the project root) and of the
    Python, numba and numpy versions."""
    h = hashlib.sha256()
    h.update(f"{sys.version_info[:2]} {_version('numba')} {_version('numpy')}".encode())
    for p in sources(fn):
        h.update(str(p.relative_to(_ROOT)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def cache_dir(fn) -> str:
    """The directory numba caches ``fn``'s compiled code in (created): ``<base>/pneumatic_twins/
    numba/<cache_key(fn)>``; a temporary directory when the base is not writable."""
    base = env("NUMBA_CACHE_DIR") or os.path.join(
        env("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "pneumatic_twins")
    d = Path(base) / "numba" / cache_key(fn)
    try:
        d.mkdir(parents=True, exist_ok=True)
        if not os.access(d, os.W_OK):
            raise OSError(d)
    except OSError:
        uid = os.getuid() if hasattr(os, "getuid") else 0
        d = Path(tempfile.gettempdir()) / f"pneumatic_twins-numba-{uid}" / d.name
        d.mkdir(parents=True, exist_ok=True)
    return str(d)


def _njit_cached(fn):
    """numba.njit(cache=True)(fn) with its cache in ``cache_dir(fn)`` (numba reads the directory
    when the dispatcher is made)."""
    numba = _numba_in()
    old = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = cache_dir(fn)
    try:
        return numba.njit(cache=True)(fn)
    finally:
        numba.config.CACHE_DIR = old


class Entry:
    """A jit entry point: calls go to its numba dispatcher, made on the first call (or when a
    compiled caller names it)."""

    def __init__(self, fn):
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self.dispatcher = None

    def dispatcher_(self):
        """The numba dispatcher (made now if not yet)."""
        if self.dispatcher is None:
            self.dispatcher = _njit_cached(self.py_func)
        return self.dispatcher

    def __call__(self, *args):
        return (self.dispatcher or self.dispatcher_())(*args)

    def __repr__(self):
        return f"<jit entry point {self.py_func.__module__}.{self.py_func.__qualname__}>"


def materialize(fn=None):
    """The numba dispatcher of ``fn`` (an Entry); any other object (a dispatcher, a plain
    function) as it is. Without ``fn``: numba imported and the jitable functions registered (for
    code that compiles its own callers of them), when numba is on."""
    if type(fn) is Entry:
        return fn.dispatcher_()
    if fn is None and ENABLED:
        _numba_in()
    return fn


def jit(fn):
    """An entry point called from Python: an ``Entry`` (compiled on first call), ``fn`` itself
    without numba."""
    return Entry(fn) if ENABLED else fn


def jitable(fn):
    """``fn``, registered with numba (when it is imported) so that compiled code can call it."""
    if ENABLED:
        if _numba is None:
            _pending.append(fn)
        else:
            _numba.extending.register_jitable(fn)
    return fn


def compiled(factory, *fns):
    """``factory(*fns)``: a closure over the jitable functions ``fns``; with numba compiled (one
    dispatcher per process and distinct ``fns``, cached on disk in ``cache_dir`` of it), without
    numba the closure itself."""
    if not ENABLED:
        return factory(*fns)
    key = (factory, fns)
    d = _compiled.get(key)
    if d is None:
        d = _compiled[key] = _njit_cached(factory(*fns))
    return d


def will_compile(fn) -> bool:
    """True when the first call of ``fn`` (an Entry or a dispatcher) in this process will compile
    it: numba is on, nothing is compiled for it yet and its on-disk cache holds no entry (numba's
    own index, which it checks against the file's stamp). False when unsure."""
    fn = materialize(fn)
    if not hasattr(fn, "signatures") or fn.signatures:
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
        d = getattr(getattr(materialize(fn), "stats", None), "cache_path", "numba's cache")
        sys.stderr.write(f"pneumatic_twins: compiling {what} with numba (the first run after an "
                         f"install or an edit, ~{seconds}; cached in {d})\n")
        sys.stderr.flush()
