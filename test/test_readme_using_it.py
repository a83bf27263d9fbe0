"""Every command of README's "Using it" block runs as pasted, in a fresh directory holding only the
repository's `examples/` (issue 9: `my_line.yaml` and `run.csv` used not to exist).

Fast lines run fully. Long lines run with a short `--duration` appended (the line allows it and
nothing else changes): `--rate-factor 1.0` paces the 240 s trip at real time; the 40-run sweep
runs 6 runs of 70 s (`--runs 6` after `--runs 40`: argparse keeps the last; its first leg ends at
~65 s, so `legs.0.stop_position_m` exists for the next line); `calibrate` fits on the first 20 s with at most 2 iterations (the line run whole,
and that it recovers the example's truth: `test_replay_shipped_example.py`, `--runslow`; the
shipped params replayed against the shipped log there too, in the default run). Each must exit 0 without a traceback.

The lines fall into groups: a line joins the group of every earlier line that names one of its
paths (``bags/trip1``, ``plots/``, ``sw1``: what it reads or writes in the fresh directory). Each group
is one test case, its lines run one after the other in the README's order, as pasted, in a fresh
directory of its own (the groups name no path in common, so no line sees another group's files);
the cases run in parallel under pytest-xdist like any other tests."""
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


def line_groups(lines):
    """The lines' indexes in groups: each line with every earlier line it waits for (after_whom),
    transitively; the groups in the order of their first line, the lines in README order."""
    group = list(range(len(lines)))

    def root(i):
        while group[i] != i:
            i = group[i]
        return i
    for k, deps in enumerate(after_whom(lines)):
        for j in deps:
            group[root(k)] = root(j)
    out = {}
    for k in range(len(lines)):
        out.setdefault(root(k), []).append(k)
    return list(out.values())


#: what a line leaves behind (the line's first words -> a path it writes), checked in its group
LEAVES = {"run aeromovel --record bags/trip1": "bags/trip1/metadata.yaml",
          "replay bags/field1": "replay1/report.json",
          "calibrate bags/field1": "cal1/calibrated.yaml",
          "field generate --out bags/gen.csv": "bags/gen.csv"}


def test_the_lines_fall_into_groups_that_keep_each_line_after_the_lines_it_waits_for():
    lines = using_it_lines()
    groups = line_groups(lines)
    assert sorted(k for g in groups for k in g) == list(range(len(lines)))
    of = {k: n for n, g in enumerate(groups) for k in g}
    for k, deps in enumerate(after_whom(lines)):
        assert all(of[j] == of[k] and j < k for j in deps)
    assert all(g == sorted(g) for g in groups)
    # the chains of the docstring are one group each; independent lines are groups of their own
    joined = [shlex.join(w) for w in lines]
    for head in LEAVES:
        assert sum(ln.startswith("pneumatic-twins " + head) for ln in joined) == 1, head
    assert len(groups) > 4


_LINES = using_it_lines()
_GROUPS = line_groups(_LINES)


@pytest.mark.parametrize("group", _GROUPS,
                         ids=[f"{g[0]:02d}-" + "_".join(_LINES[g[0]][1:3]) for g in _GROUPS])
def test_every_using_it_line_runs_as_pasted(tmp_path, group):
    os.symlink(ROOT / "examples", tmp_path / "examples")
    env = dict(os.environ, MPLBACKEND="Agg")
    for k in group:
        words = _LINES[k]
        argv = [sys.executable, "-m", "twin_runtime.cli", *words[1:], *_extra(words)]
        r = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                           timeout=600)
        assert r.returncode == 0 and "Traceback" not in r.stderr, \
            (f"{shlex.join(words)}: rc {r.returncode}: "
             f"{(r.stderr.strip().splitlines() or [''])[-1]}")
        # what the line leaves behind is what it says
        for head, path in LEAVES.items():
            if shlex.join(words).startswith("pneumatic-twins " + head):
                assert (tmp_path / path).is_file(), (shlex.join(words), path)
