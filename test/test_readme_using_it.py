"""Every command of README's "Using it" block runs as pasted, in a fresh directory holding only the
repository's `examples/` (issue 9: `my_line.yaml` and `run.csv` used not to exist).

Fast lines run fully. Long lines run with a short `--duration` appended (the line allows it and
nothing else changes): `--rate-factor 1.0` paces the 240 s trip at real time; the 40-run sweep
runs 6 runs of 70 s (`--runs 6` after `--runs 40`: argparse keeps the last; its first leg ends at
~65 s, so `legs.0.stop_position_m` exists for the next line); `calibrate` fits on the first 20 s with at most 2 iterations (its full run is the
benchmark `benchmarks/calibration.py`). Each must exit 0 without a traceback."""
import os
import shlex
import subprocess
import sys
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


def test_every_using_it_line_runs_as_pasted(tmp_path):
    os.symlink(ROOT / "examples", tmp_path / "examples")
    env = dict(os.environ, MPLBACKEND="Agg")
    failures = []
    for words in using_it_lines():
        argv = [sys.executable, "-m", "twin_runtime.cli", *words[1:], *_extra(words)]
        r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                           timeout=600)
        if r.returncode != 0 or "Traceback" in r.stderr:
            failures.append(f"{shlex.join(words)}: rc {r.returncode}: "
                            f"{(r.stderr.strip().splitlines() or [''])[-1]}")
    assert not failures, "\n".join(failures)
    # what the lines leave behind is what they say
    assert (tmp_path / "bags" / "trip1" / "metadata.yaml").is_file()
    assert (tmp_path / "replay1" / "report.json").is_file()
    assert (tmp_path / "cal1" / "calibrated.yaml").is_file()
    assert (tmp_path / "bags" / "gen.csv").is_file()
