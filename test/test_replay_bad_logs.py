"""Bad field logs, as a line's data logger writes them (issue 9): every one gives a one-line error or
one-line warnings/notes with the documented exit status, no traceback, and nothing half written (a
failed import or replay leaves no output directory; a corrected rerun works). Replay reports node
warnings (deduplicated, counted) and the field commands the twin cannot apply (per column, first
row); SIGINT/SIGTERM during replay leave a closed twin bag that rosbags opens, rc 130/143."""
import csv
import json
import os
import signal
import subprocess
import sys

import pytest

from aeromovel_twin.analysis import compare
from twin_runtime.bag.recorder import Recorder
from twin_runtime.field import importer as field
from twin_runtime.graph import build_local
from twin_runtime.msg import type_name
from twin_runtime.cli import main as cli_main  # the real `pneumatic-twins` parser

DURATION_S = 6.0
P_ATM = 101325.0


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A 6 s "field" run of the twin (commands and measured signals) exported to the CSV format."""
    d = tmp_path_factory.mktemp("badlogs")
    built = build_local("aeromovel", sets=["aeromovel_sensors.seed=7"],
                        log_stream=open(os.devnull, "w"))
    rec = Recorder(str(d / "run"))
    built.graph.add_listener(rec.write, on_topic=lambda n, c: rec.add_topic(n, type_name(c)))
    built.run(DURATION_S)
    rec.close()
    path = d / "clean.csv"
    field.export_csv(str(d / "run"), str(path), compare.COLUMNS)
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {"dir": d, "clean": str(path), "header": rows[0], "rows": rows[1:]}


def _variant(log, name, edit=None, units_row=None, sidecar=None):
    h = log["header"]
    ix = {c: i for i, c in enumerate(h)}
    rows = [list(r) for r in log["rows"]]
    for r in rows:
        if edit:
            edit(ix, r)
    path = log["dir"] / f"{name}.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(h)
        if units_row:
            w.writerow([units_row.get(c, "") for c in h])
        w.writerows(rows)
    if sidecar:
        (log["dir"] / f"{name}.units.yaml").write_text(sidecar)
    return str(path)


def _scale(cols, f=None, add=0.0):
    def edit(ix, r):
        for c in cols:
            if r[ix[c]]:
                r[ix[c]] = repr(float(r[ix[c]]) * (f or 1.0) + add)
    return edit


def _text(col, old, new):
    def edit(ix, r):
        if r[ix[col]] == old:
            r[ix[col]] = new
    return edit


def _time(add):
    def edit(ix, r):
        r[0] = repr(float(r[0]) + add)
    return edit


def _replay(capsys, csv_path, out, *extra, plots=False):
    """``replay CSV --out OUT --json EXTRA``; without the overlay PNGs unless ``plots`` (they are
    drawn last, after every line, rc, report and bag these tests check: half of each 6 s
    replay's CPU time; test_a_failed_replay_leaves_nothing_and_the_corrected_rerun_works and
    test_replay_aeromovel.py draw them)."""
    rc = cli_main(["replay", csv_path, "--out", str(out), "--json", *extra, *(() if plots else ("--no-plots",))])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    report = json.loads(cap.out.strip().splitlines()[-1]) if rc == 0 else None
    return rc, [ln for ln in cap.err.splitlines() if ln], report


GAUGE = ["p1al", "p2al"]


@pytest.fixture(scope="module")
def clean_report(log, tmp_path_factory):
    """The replay report of the clean log (what the converted logs must replay like)."""
    import contextlib
    import io
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        assert cli_main(["replay", log["clean"], "--out", str(tmp_path_factory.mktemp("clean")),
                     "--json", "--no-plots"]) == 0
    return json.loads(out.getvalue().strip().splitlines()[-1])


# (name, edit, units_row, sidecar, extra args, expected: rc, stderr lines with these words)
CASES = [
    ("upper_case_mode", _text("ppu_mode", "pull", "PULL"), None, None, [],
     0, [["note:", "ppu_mode", "case-insensitively", "'PULL' read as 'pull'", "line 2"]]),
    ("percent_valves", _scale(["vp1"], 100.0), None, None, [],
     0, [["warning:", "column 'vp1'", "line 2", "100.0", "accepted [0, 1]", "percent?"],
         ["warning: aeromovel_plant:", "vp1", "clamped", "times"]]),
    ("unknown_mode", _text("ppu_mode", "pull", "pul"), None, None, [],
     0, [["warning:", "column 'ppu_mode'", "line 2", "'pul'", "unknown", "accepted push, pull, off"],
         ["warning: aeromovel_plant:", "ppu_mode"]]),
    ("brake_out_of_range", _text("brake_pressure_pa", "0.0", "1e8"), None, None, [],
     0, [["warning:", "column 'brake_pressure_pa'", "line 2", "accepted [0, 9.4e+06] Pa"],
         ["warning: aeromovel_plant:", "brake_pressure_pa", "clamped"]]),
    ("epoch_clock", _time(1.718e9), None, None, [],
     0, [["note:", "epoch time base", "2024-06-10", "rebased to the first sample"]]),
    ("offset_clock", _time(5000.0), None, None, [],
     0, [["note:", "offset time base", "5000.05", "rebased"]]),
    ("gauge_detected", _scale(GAUGE, add=-P_ATM), None, None, [],
     0, [["note:", "p1al gauge", "p2al gauge", "p_atm = 101325 Pa"]]),
    ("gauge_forced", _scale(GAUGE, add=-P_ATM), None, None, ["--gauge"],
     0, [["note:", "p1al, p2al: gauge pressures converted to absolute"]]),
    ("kpa_gauge_sidecar", _scale(GAUGE, 1e-3, add=-P_ATM * 1e-3), None,
     "p1al: kPa_gauge\np2al: kPa_gauge\n", [],
     0, [["note:", "gauge pressures converted"], ["note:", "converted to SI", "p1al [kPa_gauge]"]]),
    ("units_row", _scale(["vp1", "va1"], 100.0), {"t_s": "s", "vp1": "percent", "va1": "%"}, None,
     [], 0, [["note:", "converted to SI", "vp1 [percent]", "va1 [%]"]]),
    ("ambiguous_pressure", _scale(GAUGE, add=-50000.0), None, None, [],
     2, [["error:", "line 2", "column 'p1al'", "neither near 0 (gauge) nor near 1e5",
          "--gauge / --absolute"]]),
    ("unknown_unit", None, None, "v: furlong/fortnight\n", [],
     2, [["error:", "units.yaml: column 'v'", "'furlong/fortnight' unknown", "km/h"]]),
    ("unit_conflict", None, {"t_s": "s", "v": "km/h"}, "v: m/s\n", [],
     2, [["error:", "column 'v'", "'m/s'", "units row says 'km/h'"]]),
    ("gauge_units_vs_absolute_flag", None, None, "p1al: Pa_gauge\n", ["--absolute"],
     2, [["error:", "column 'p1al'", "Pa_gauge", "--absolute"]]),
    ("epoch_kept_relative", _time(1.718e9), None, None, ["--time-base", "relative"],
     2, [["error:", "1718000000.050 s", "epoch or offset clock", "--time-base auto"]]),
    ("epoch_forced_on_a_relative_log", None, None, None, ["--time-base", "epoch"],
     2, [["error:", "line 2", "not a Unix epoch time"]]),
    ("start_after_the_end", None, None, None, ["--start", "50"],
     2, [["error:", "--start 50 s is not before", "6 s"]]),
]


@pytest.mark.parametrize("name,edit,units_row,sidecar,extra,rc,expect", CASES,
                         ids=[c[0] for c in CASES])
def test_bad_field_log_gives_one_line_each_and_the_documented_rc(log, capsys, tmp_path, name,
                                                                 edit, units_row, sidecar, extra,
                                                                 rc, expect):
    path = _variant(log, name, edit, units_row, sidecar)
    out = tmp_path / "out"
    got_rc, lines, report = _replay(capsys, path, out, *extra)
    assert got_rc == rc, lines
    for words in expect:
        assert any(all(w in ln for w in words) for ln in lines), (words, lines)
    if rc != 0:
        assert len(lines) == 1, lines                       # one line, nothing else
        assert not out.exists()                             # nothing half written
    else:
        assert len(lines) == len(expect), lines             # nothing but what is expected
        assert (out / "twin_bag").is_dir() and (out / "report.json").is_file()
        assert report["duration_s"] == pytest.approx(DURATION_S - 0.05, abs=0.06)
        assert report["plots"] == {} and not list(out.glob("*.png"))     # --no-plots


def test_gauge_log_replays_like_the_absolute_one(log, clean_report, capsys, tmp_path):
    """Gauge pressures detected and converted: the pressure errors are those of the absolute log
    (at the sensor noise level, ~30 Pa), not ~1e5 Pa."""
    a = clean_report
    _, _, g = _replay(capsys, _variant(log, "gauge2", _scale(GAUGE, add=-P_ATM)), tmp_path / "g")
    for s in GAUGE:
        ra, rg = a["signals"][s]["true"]["rms"], g["signals"][s]["true"]["rms"]
        assert rg == pytest.approx(ra, abs=1e-6) and rg < 100.0


def test_percent_valves_declared_as_percent_replay_like_the_fractions(log, clean_report, capsys,
                                                                      tmp_path):
    a = clean_report
    p = _variant(log, "pct_declared", _scale(["vp1", "va1"], 100.0),
                 sidecar="vp1: percent\nva1: percent\n")
    rc, lines, b = _replay(capsys, p, tmp_path / "pct")
    assert rc == 0 and b["rejected_commands"] == [] and b["warnings"] == []
    assert b["signals"]["x"]["true"]["rms"] == pytest.approx(a["signals"]["x"]["true"]["rms"])


def test_report_lists_rejected_commands_per_column_and_node_warnings_with_counts(log, capsys,
                                                                                 tmp_path):
    rc, _, rep = _replay(capsys, _variant(log, "pct2", _scale(["vp1", "va1"], 100.0)),
                         tmp_path / "o")
    assert rc == 0
    rej = {r["column"]: r for r in rep["rejected_commands"]}
    assert set(rej) == {"vp1", "va1"}
    assert rej["vp1"]["first_row"] == 2 and rej["vp1"]["value"] == 100.0
    assert rej["vp1"]["count"] == rej["vp1"]["of"] > 1
    warns = {w["message"].split(":")[0]: w for w in rep["warnings"]}
    w = warns["/aeromovel/valves/vp1/command"]
    assert w["node"] == "aeromovel_plant" and w["first_t_s"] == pytest.approx(0.05)
    # every clamped command counted (one per message the plant received), in few log lines
    assert w["count"] == rej["vp1"]["of"]
    saved = json.loads((tmp_path / "o" / "report.json").read_text())
    assert saved["warnings"] == rep["warnings"]


def test_a_failed_replay_leaves_nothing_and_the_corrected_rerun_works(log, capsys, tmp_path):
    out = tmp_path / "o"
    rc, lines, _ = _replay(capsys, log["clean"], out, "--start", "99")
    assert rc == 2 and len(lines) == 1 and not out.exists()
    rc, lines, _ = _replay(capsys, log["clean"], out, "--set", "aeromovel_plant.vehicle.mass_kg=-1.0")
    assert rc == 2 and len(lines) == 1 and not out.exists()
    out.mkdir()
    (out / "mine.txt").write_text("kept")
    rc, lines, _ = _replay(capsys, log["clean"], out, "--start", "99")
    assert rc == 2 and sorted(os.listdir(out)) == ["mine.txt"]    # only what was there before
    rc, lines, rep = _replay(capsys, log["clean"], out, "--start", "1", plots=True)
    assert rc == 0 and rep["start_s"] == 1.0 and (out / "twin_bag").is_dir()
    # without --no-plots: one overlay PNG per compared signal, named in the report
    assert rep["plots"] and set(rep["plots"]) == set(rep["signals"])
    assert all(os.path.isfile(f) and f.endswith(".png") for f in rep["plots"].values())


def test_field_import_of_a_bad_log_leaves_no_bag_and_says_the_time_base(log, capsys, tmp_path):
    bag = tmp_path / "fb"
    p = _variant(log, "amb2", _scale(GAUGE, add=-50000.0))
    assert cli_main(["field", "import", p, "--out", str(bag)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "column 'p1al'" in err and not bag.exists()
    assert cli_main(["field", "import", _variant(log, "ep2", _time(1.718e9)), "--out", str(bag)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "epoch time base" in err
    from twin_runtime.bag.reader import custom_data, info
    assert info(bag)["start_ns"] == 0                       # rebased to the first sample
    assert json.loads(custom_data(bag)["pneumatic_twins.import"])["time_base"]["kind"] == "epoch"


@pytest.mark.parametrize("sig,rc", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_during_replay_closes_a_readable_twin_bag_and_says_so(log, tmp_path, sig, rc):
    """A real signal to a replay subprocess (a long graph-mode replay), sent once its twin bag has
    a complete chunk on disk (a file-size condition, no sleep): rc 130/143, one line, rosbags
    opens the bag."""
    from bag_kill_helpers import CHUNK, _wait_for
    out = tmp_path / "o"
    p = _variant(log, "measured_only_long", None)
    cmd = [sys.executable, "-c", "import sys; from twin_runtime.cli import main; "
           "sys.exit(main(sys.argv[1:]))", "replay", p, "--out", str(out), "--duration", "600"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mcap = out / "twin_bag" / "twin_bag_0.mcap"
    try:
        assert _wait_for(proc, lambda: mcap.exists() and mcap.stat().st_size > CHUNK, 120)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = err.decode()
    assert proc.returncode == rc, err
    assert err.count("\n") == 1 and "closed and readable" in err and "Traceback" not in err
    from rosbags.rosbag2 import Reader
    with Reader(out / "twin_bag") as r:
        assert r.message_count > 1000
    # the report says where it stopped and compares the part that ran
    rep = json.load(open(out / "report.json"))
    stop = rep["interrupted"]
    assert stop["signal"] == signal.Signals(sig).name and stop["of_s"] == 600.0
    assert 0 < stop["t_s"] < 600 and f"t = {stop['t_s']:.3f} s of 600.000 s" in err
    assert "report.json compares t = 0 .. " in err
    assert rep["duration_s"] == stop["t_s"]
    n = rep["signals"]["x"]["true"]["n"]
    assert 0 < n <= stop["t_s"] / 0.05 + 2           # field samples inside the part that ran
