"""Test helper (not a test module): the ``pneumatic-twins`` CLI run in the test's process.

For the tests that check what the CLI prints and its exit status, not a fresh process: the
README's lines, signals, an executable's exit status, imports and the environment keep their
subprocess (docs/testing.md, "Order and balance"). test_cli_user_errors holds every executable to
the same exit status as ``main``'s return value."""
import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def run_cli(*args, cwd=None) -> subprocess.CompletedProcess:
    """``twin_runtime.cli.main(args)`` in this process, in ``cwd`` (this directory on sys.path:
    the demo graphs' node modules); its exit status (argparse's ``--help`` and usage errors exit,
    as they do there) and what it printed, as a CompletedProcess. An exception fails the test: no
    traceback reaches a user."""
    from twin_runtime.cli import main
    out, err = io.StringIO(), io.StringIO()
    here = os.getcwd()
    added = str(HERE) not in sys.path
    if added:
        sys.path.insert(0, str(HERE))
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main([str(a) for a in args])
            except SystemExit as e:
                rc = e.code
    finally:
        os.chdir(here)
        if added:
            sys.path.remove(str(HERE))
    return subprocess.CompletedProcess(args, rc, out.getvalue(), err.getvalue())
