"""Every command of README's "Using it" block runs as pasted, in a fresh directory holding only the
repository's `examples/` (issue 9: `my_line.yaml` and `run.csv` used not to exist).

Fast lines run fully. Long lines run with a short `--duration` appended (the line allows it and
nothing else changes): `--rate-factor 1.0` paces the 240 s trip at real time; the 40-run sweep
runs 6 runs of 70 s (`--runs 6` after `--runs 40`: argparse keeps the last; its first leg ends at
~65 s, so `legs.0.stop_position_m` exists for the next line); `calibrate` fits on the first 20 s with at most 2 iterations (its full run is the
benchmark `benchmarks/calibration.py`). Each must exit 0 without a traceback.

The lines run in the README's order, two at a time (the machine's two cores): a line starts only
after every earlier line that names one of its paths (``bags/trip1``, ``plots/``, ``sw1``: what it
reads or writes in the fresh directory) has ended, as pasted one after the other."""
import os
import shlex
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: first words of a line -> what is appended to keep the test short (see the docstring)
SHORTEN = {
    ("run", "aeromovel", "--params"): ["--duration", "0.5"],
    ("sweep", "aeromovel"): ["--duration", "70", "--runs", "6"],
    ("calibrate",): ["--duration", "20", "--max-iterations", "2"],
}


def using_it_lines():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("## Using it", 1)[1].split("```", 2)[1]
    lines = []
    for raw in block.splitlines():
        words = shlex.split(raw, comments=True)
        if words:
            lines.append(words)
    return lines


def test_the_using_it_block_is_found_and_uses_the_shipped_examples():
    lines = using_it_lines()
    assert len(lines) >= 15 and all(w[0] == "pneumatic-twins" for w in lines)
    files = [a for w in lines for a in w if a.startswith("examples/")]
    assert "examples/run.csv" in files and "examples/my_line.yaml" in files
    for f in files:
        assert (ROOT / f).is_file(), f


def _extra(words):
    for head, extra in SHORTEN.items():
        if tuple(words[1:1 + len(head)]) == head:
            return extra
    return []


#: the options whose value is a path a line writes
_OUTPUT_OPTIONS = ("--out", "--record", "--plots")


def _paths(words, written):
    """The paths of the fresh directory a line names (``a/b`` of ``a/b/c``): the values of the
    output options, its arguments with a '/' (not the shipped ``examples/``), and any argument an
    earlier line wrote (``sw1``)."""
    out = set()
    for i, a in enumerate(words[1:], start=1):
        if a.startswith("-") or a.startswith("examples/"):
            continue
        if "/" in a or words[i - 1] in _OUTPUT_OPTIONS or a in written:
            out.add("/".join(a.rstrip("/").split("/")[:2]))
    return out


def after_whom(lines):
    """For each line, the earlier lines that name one of its paths (it waits for all of them)."""
    deps, named, written = [], [], set()
    for words in lines:
        mine = _paths(words, written)
        deps.append([j for j, theirs in enumerate(named) if theirs & mine])
        named.append(mine)
        written |= mine
    return deps


def test_the_lines_wait_for_the_lines_that_write_what_they_read():
    deps = after_whom(using_it_lines())
    lines = [shlex.join(w) for w in using_it_lines()]
    at = {name: next(i for i, ln in enumerate(lines) if ln.startswith("pneumatic-twins " + name))
          for name in ("run aeromovel --record", "bag info", "plot", "field import", "replay",
                       "calibrate", "sweep aeromovel", "sweep-plot")}
    assert at["run aeromovel --record"] in deps[at["bag info"]]
    assert at["run aeromovel --record"] in deps[at["plot"]]
    assert {at["field import"], at["replay"]} <= set(deps[at["calibrate"]])
    assert at["sweep aeromovel"] in deps[at["sweep-plot"]]


def test_every_using_it_line_runs_as_pasted(tmp_path):
    os.symlink(ROOT / "examples", tmp_path / "examples")
    env = dict(os.environ, MPLBACKEND="Agg")
    lines = using_it_lines()
    deps = after_whom(lines)
    done = []

    def run(k):
        for j in deps[k]:
            done[j].result()
        words = lines[k]
        argv = [sys.executable, "-m", "twin_runtime.cli", *words[1:], *_extra(words)]
        r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                           timeout=600)
        if r.returncode != 0 or "Traceback" in r.stderr:
            return (f"{shlex.join(words)}: rc {r.returncode}: "
                    f"{(r.stderr.strip().splitlines() or [''])[-1]}")
        return None

    with ThreadPoolExecutor(max_workers=2) as pool:   # FIFO: a line's deps started before it
        for k in range(len(lines)):
            done.append(pool.submit(run, k))
        failures = [f for f in (d.result() for d in done) if f]
    assert not failures, "\n".join(failures)
    # what the lines leave behind is what they say
    assert (tmp_path / "bags" / "trip1" / "metadata.yaml").is_file()
    assert (tmp_path / "replay1" / "report.json").is_file()
    assert (tmp_path / "cal1" / "calibrated.yaml").is_file()
    assert (tmp_path / "bags" / "gen.csv").is_file()
