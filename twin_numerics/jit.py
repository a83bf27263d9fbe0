"""``jit``: compile a scalar numerics function with numba (nopython, cached on disk), or leave it as
Python where numba is absent or switched off.

The Aeromovel plant's equations and its integrator kernel run ~20 times faster compiled
(docs/performance.md, closed loop). The functions stay valid Python: with numba missing, or with
``NUMBA_DISABLE_JIT=1`` (numba's own switch, e.g. for coverage and mutation testing), ``jit``
returns the function unchanged and everything runs as Python, only slower. ``ENABLED`` says which.

Compiled code is cached in the package's ``__pycache__`` (numba's ``cache=True``): the first run
after an install compiles (~15-20 s for the plant), later runs load the cache.

Applied as ``f = jit(f)`` after the definition, not as a decorator: mutmut (benchmarks/mutation.py,
which runs with ``NUMBA_DISABLE_JIT=1``) does not mutate decorated functions.
"""
from __future__ import annotations

import os

__all__ = ["jit", "ENABLED"]

try:  # pragma: no cover - which branch runs depends on the machine
    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        raise ImportError("NUMBA_DISABLE_JIT")
    import numba as _numba
except ImportError:  # pragma: no cover
    _numba = None

ENABLED = _numba is not None


def jit(fn):
    """``numba.njit(cache=True)(fn)`` when numba is there, else ``fn`` itself."""
    if _numba is None:
        return fn
    return _numba.njit(cache=True)(fn)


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
        import sys
        sys.stderr.write(f"pneumatic_twins: compiling {what} with numba (the first run after an "
                         f"install or an edit, ~{seconds}; cached on disk for the next runs)\n")
        sys.stderr.flush()
