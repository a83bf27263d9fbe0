"""Import plausibility (issue 25, item 1): a logger CSV with a unit or scale mistake is refused with
one line naming the column, what it looks like and the fix, exit status 2 and nothing written,
unless --force; the delimiter (',' ';' tab) is sniffed and said in a note. Each case is the
example run (examples/run.csv, a generated 243.7 s round trip) written with one mistake."""
import csv
import os

import pytest

from cli_helpers import run_cli

HERE = os.path.dirname(os.path.abspath(__file__))
EXAMPLE = os.path.join(HERE, "..", "examples", "run.csv")


def _cli(*args):
    """(rc, stdout, stderr) of the CLI in this process (cli_helpers)."""
    r = run_cli(*args)
    return r.returncode, r.stdout, r.stderr


@pytest.fixture(scope="module")
def example():
    rows = [r for r in csv.reader(open(EXAMPLE, newline="")) if r and not r[0].startswith("#")]
    return rows[0], rows[1:]


def _write(path, example, edit=None, delimiter=","):
    header, body = example
    ix = {c: i for i, c in enumerate(header)}
    with open(path, "w", newline="") as f:
        w = csv.writer(f, delimiter=delimiter)
        w.writerow(header)
        for r in body:
            r = list(r)
            if edit:
                edit(ix, r)
            w.writerow(r)
    return str(path)


def _scale(col, factor):
    def edit(ix, r):
        if r[ix[col]] not in ("", "nan"):
            r[ix[col]] = repr(float(r[ix[col]]) * factor)
    return edit


def _ms(ix, r):
    r[ix["t_s"]] = repr(round(float(r[ix["t_s"]]) * 1000.0, 6))


def _nan(col):
    def edit(ix, r):
        r[ix[col]] = "nan"
    return edit


MISTAKES = {
    # name: (edit, words in the one line: the column, what it looks like, the fix)
    "time_in_ms": (_ms, ["t_s spans 243 700 s", "milliseconds?", "`t_s: ms`"]),
    "position_in_mm": (_scale("x", 1000.0), ["column 'x'", "958 m long", "`x: mm`"]),
    "pressure_kpa_as_pa": (lambda ix, r: (_scale("p1al", 1e-3)(ix, r), _scale("p2al", 1e-3)(ix, r)),
                           ["column 'p1al'", "101.3", "when read as kPa", "`p1al: kPa`",
                            "(and 1 more problem)"]),
    "speed_in_kmh": (_scale("v", 3.6), ["column 'v' is 3.6 x the speed from dx/dt",
                                        "`v: km/h`"]),
    "acceleration_all_nan": (_nan("a"), ["column 'a' has no finite value", "remove the column"]),
}


@pytest.mark.parametrize("name", sorted(MISTAKES))
def test_a_unit_mistake_is_one_line_naming_the_column_and_the_fix_rc2_nothing_written(
        example, tmp_path, name):
    edit, words = MISTAKES[name]
    path = _write(tmp_path / f"{name}.csv", example, edit)
    out = tmp_path / "bag"
    rc, _, err = _cli("field", "import", path, "--out", str(out))
    assert rc == 2, err
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    for w in words + ["--force imports it as it is"]:
        assert w in err, (w, err)
    assert not out.exists()


def test_force_imports_the_implausible_run_with_a_warning_per_problem(example, tmp_path):
    path = _write(tmp_path / "ms.csv", example, _ms)
    out = tmp_path / "bag"
    rc, stdout, err = _cli("field", "import", path, "--out", str(out), "--force")
    assert rc == 0, err
    warns = [ln for ln in err.splitlines() if ln.startswith("warning: ")]
    assert len(warns) == 2 and all("(--force: imported as it is)" in w for w in warns)
    assert "243700 s" in stdout and (out / "metadata.yaml").exists()


def test_declaring_the_units_the_lines_name_imports_the_run_as_the_si_one(example, tmp_path):
    """The fix the line names works: t_s in ms and x in mm with 't_s: ms' / 'x: mm' in the
    sidecar import to the same times and positions as the SI CSV."""
    from twin_runtime.bag import reader
    path = _write(tmp_path / "msmm.csv", example,
                  lambda ix, r: (_ms(ix, r), _scale("x", 1000.0)(ix, r)))
    (tmp_path / "msmm.units.yaml").write_text("t_s: ms\nx: mm\n")
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "b"))
    assert rc == 0, err
    assert "t_s: milliseconds, converted to s" in err and "x [mm]" in err
    rc, _, err = _cli("field", "import", EXAMPLE, "--out", str(tmp_path / "ref"))
    assert rc == 0, err
    topic = "/field/aeromovel/measured/position"
    a = list(reader.read_messages(str(tmp_path / "b"), topics=[topic]))
    b = list(reader.read_messages(str(tmp_path / "ref"), topics=[topic]))
    assert len(a) == len(b) > 2000
    for (_, ta, ma), (_, tb, mb) in zip(a, b):
        assert abs(ta - tb) <= 1          # ns: 0.1 s steps in ms and s are both exact decimals
        assert ma["data"] == pytest.approx(mb["data"], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("delimiter,word", [(";", "delimiter ';'"), ("\t", "delimiter tab")])
def test_semicolon_and_tab_files_are_sniffed_said_in_a_note_and_import_like_the_comma_one(
        example, tmp_path, delimiter, word):
    from twin_runtime.bag import reader
    path = _write(tmp_path / "d.csv", example, None, delimiter)
    rc, stdout, err = _cli("field", "import", path, "--out", str(tmp_path / "b"))
    assert rc == 0, err
    assert err.count("\n") == 1 and word in err and "sniffed" in err
    ref = reader.info(str(tmp_path / "b"))
    assert sum(t["count"] for t in ref["topics"]) > 12000


def test_a_semicolon_file_with_decimal_commas_reads_the_numbers(example, tmp_path):
    from twin_runtime.field.importer import read_csv_table
    header, body = example
    path = tmp_path / "dc.csv"
    path.write_text(";".join(header) + "\n" + "\n".join(";".join(c.replace(".", ",") for c in r)
                                                        for r in body) + "\n")
    h, rows, t_ns, _ = read_csv_table(str(path))
    assert h == header and len(rows) == len(body)
    assert t_ns[1] == 100_000_000 and rows[1][header.index("p1al")] == body[1][header.index("p1al")]


def test_replay_refuses_a_run_longer_than_the_line_allows_and_duration_caps_it(example, tmp_path):
    """The ms log forced through the import is 67.7 h long: replay refuses it (one line, rc 2,
    nothing left) instead of simulating it; --duration caps the twin."""
    path = _write(tmp_path / "ms.csv", example, _ms)
    out = tmp_path / "r"
    rc, _, err = _cli("replay", path, "--out", str(out), "--force", "--start", "3.7")
    assert rc == 2, err
    line = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(line) == 1 and "longer than a run of this line can be (3600 s)" in line[0]
    assert "--duration" in line[0] and not out.exists()
    rc, _, err = _cli("replay", path, "--out", str(out), "--force", "--start", "3.7",
                      "--duration", "2")
    assert rc == 0, err
    import json
    assert json.load(open(out / "report.json"))["duration_s"] == 2.0


def test_calibrate_refuses_a_run_longer_than_the_line_allows(example, tmp_path):
    path = _write(tmp_path / "ms.csv", example, _ms)
    out = tmp_path / "c"
    rc, _, err = _cli("calibrate", path, "--out", str(out), "--force", "--start", "3.7",
                      "--fit", "aeromovel_plant.vehicle.mass_kg", "--no-plots")
    assert rc == 2, err
    line = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(line) == 1 and "longer than a run of this line can be" in line[0], err
    assert not out.exists()


def test_a_gauge_pressure_log_that_rests_near_one_pascal_is_not_taken_for_bar(example, tmp_path):
    """The example's pressures written as gauge Pa whose median at rest is 1.0 Pa (0.7 .. 1.2 is
    what the atmosphere reads in bar): they vary by kPa over the run (span >= 1), which no bar log
    of this line does, so the import reads them as gauge Pa: it runs, without a 'bar?' line."""
    header, body = example
    ix = {c: i for i, c in enumerate(header)}
    t = [float(r[ix["t_s"]]) for r in body]
    rest = [float(r[ix["p1al"]]) for r, ti in zip(body, t) if ti - t[0] <= 2.0 and r[ix["p1al"]] not in ("", "nan")]
    p_rest = sorted(rest)[len(rest) // 2]

    def gauge(ix, r):
        for c in ("p1al", "p2al"):
            if r[ix[c]] not in ("", "nan"):
                r[ix[c]] = repr(float(r[ix[c]]) - p_rest + 1.0)
    path = _write(tmp_path / "gauge.csv", example, gauge)
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"))
    assert rc == 0, err
    assert "bar" not in err


# ------------------------------------------------------------ a real logger's CSV (user trial)

def _logger_csv(path, example, zone="", drop=None):
    """The example run as a logger writes it: ISO 8601 times (from 2026-06-10 08:13:20 UTC, in
    ``zone``), x in mm as pos_mm, v in kph as speed_kph, pressures in bar; ``drop(k, row)`` may
    edit the k-th row's cells {column: text}. Returns the path and the example's t_s values."""
    import datetime as dt
    header, body = example
    ix = {c: i for i, c in enumerate(header)}
    t0 = dt.datetime(2026, 6, 10, 8, 13, 20, tzinfo=dt.timezone.utc)
    tz = {"": dt.timezone.utc, "Z": dt.timezone.utc,
          "+02:00": dt.timezone(dt.timedelta(hours=2))}[zone]
    times = []
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["timestamp", "pos_mm", "speed_kph", "p_ch1_bar", "p_ch2_bar"])
        k = 0
        for r in body:
            if r[ix["x"]] in ("", "nan"):
                continue
            t = float(r[ix["t_s"]])
            when = (t0 + dt.timedelta(seconds=t)).astimezone(tz)
            stamp = when.strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + ("" if zone == "" else zone)
            cells = {"timestamp": stamp, "pos_mm": repr(float(r[ix["x"]]) * 1e3),
                     "speed_kph": repr(float(r[ix["v"]]) * 3.6),
                     "p_ch1_bar": repr(float(r[ix["p1al"]]) / 1e5),
                     "p_ch2_bar": repr(float(r[ix["p2al"]]) / 1e5)}
            if drop:
                drop(k, cells)
            w.writerow([cells[c] for c in ("timestamp", "pos_mm", "speed_kph", "p_ch1_bar",
                                           "p_ch2_bar")])
            times.append(t)
            k += 1
    return str(path), times


LOGGER_COLUMNS = "t_s=timestamp,x=pos_mm,v=speed_kph,p1al=p_ch1_bar,p2al=p_ch2_bar"


def _logger_import(path, bag, tmp_path):
    """``field import`` of a :func:`_logger_csv` file with its columns and units."""
    units = tmp_path / "logger.units.yaml"
    units.write_text("x: mm\nv: kph\np1al: bar\np2al: bar\n")
    return _cli("field", "import", path, "--out", str(bag), "--columns", LOGGER_COLUMNS,
                "--units", str(units))


@pytest.mark.parametrize("zone", ["", "Z", "+02:00"])
def test_columns_map_a_loggers_header_with_iso_times_and_kph_onto_the_twin(example, tmp_path,
                                                                           zone):
    """--columns NEW=OLD renames the logger's header; its ISO 8601 times (a space, no zone = UTC,
    Z, +02:00) are rebased to the first sample like epoch seconds; kph is km/h. Read back with
    rosbags: every time is the example's t_s minus its first (to the ms the stamps keep), v the
    km/h value / 3.6."""
    path, times = _logger_csv(tmp_path / "line_log.csv", example, zone)
    units = tmp_path / "u.yaml"
    units.write_text("pos_mm: mm\nv: kph\np1al: bar\np_ch2_bar: bar\n")   # either name
    rc, out, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"), "--columns",
                        LOGGER_COLUMNS, "--units", str(units))
    assert rc == 0, err
    assert "ISO 8601 date-times" in err and "rebased to the first sample" in err
    assert ("UTC assumed" in err) == (zone == "")
    from test_replay_field import _rosbags_read
    got = _rosbags_read(str(tmp_path / "bag"))
    header, body = example
    ix = {c: i for i, c in enumerate(header)}
    rows = [r for r in body if r[ix["x"]] not in ("", "nan")]
    tv = got["/field/aeromovel/measured/speed"][1]
    assert len(tv) == len(rows)
    for (t_ns, v), r, t in zip(tv, rows, times):
        assert abs(t_ns / 1e9 - (t - times[0])) <= 1e-3 + 1e-9      # ms stamps
        assert v == pytest.approx(float(r[ix["v"]]), rel=1e-12, abs=1e-12)
    x = got["/field/aeromovel/measured/position"][1]
    assert x[-1][1] == pytest.approx(float(rows[-1][ix["x"]]), abs=1e-9)


def test_a_missing_time_column_lists_the_columns_and_names_the_columns_option(example, tmp_path):
    path, _ = _logger_csv(tmp_path / "line_log.csv", example)
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"))
    assert rc == 2
    line = err.strip().splitlines()
    assert len(line) == 1 and "no 't_s' column" in line[0]
    assert "timestamp, pos_mm, speed_kph" in line[0] and "--columns t_s=timestamp" in line[0]
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"), "--columns",
                      "t_s=timestamp,x=posmm")
    assert rc == 2 and err.count("\n") == 1
    assert "--columns x=posmm: no column 'posmm'" in err and "pos_mm" in err
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"), "--columns", "x")
    assert rc == 2 and "expected NEW=OLD" in err and "Traceback" not in err
    assert not (tmp_path / "bag").exists()


def test_an_iso_time_column_with_a_number_later_is_one_line_naming_the_row(example, tmp_path):
    def numeric(k, cells):
        if k == 5:
            cells["timestamp"] = "1781079200.5"
    path, _ = _logger_csv(tmp_path / "mixed.csv", example, drop=numeric)
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"), "--columns",
                      LOGGER_COLUMNS)
    assert rc == 2 and "line 7: t_s = '1781079200.5' is not an ISO 8601 date-time" in err


def test_a_pressure_dropout_written_as_zero_names_its_first_row_and_time(example, tmp_path):
    """p1al = 0.0 (bar, absolute) for rows 600 .. 609 of the data: the refusal names the file's
    row of the first (1-based with the header: data row 600 is line 602) and its time cell."""
    def dropout(k, cells):
        if 600 <= k < 610:
            cells["p_ch1_bar"] = "0.0"
    path, _ = _logger_csv(tmp_path / "l4.csv", example, drop=dropout)
    stamp = list(csv.reader(open(path)))[601][0]
    rc, _, err = _logger_import(path, tmp_path / "bag", tmp_path)
    assert rc == 2, err
    assert "column 'p1al' reaches 0 Pa absolute at line 602 (t_s = " + stamp + ")" in err
    assert "(and 9 more samples)" in err and "dropout written as 0" in err


def test_a_gap_longer_than_five_sample_periods_is_one_note_naming_where_and_how_long(example,
                                                                                    tmp_path):
    """Blank p1al cells for 40 rows (a dropout left empty, 4.1 s at 10 Hz): one note with the
    rows around it and its length; the rest of the file (10 Hz) gives no note."""
    def blank(k, cells):
        if 600 <= k < 640:
            cells["p_ch1_bar"] = ""
    path, times = _logger_csv(tmp_path / "l5.csv", example, drop=blank)
    rc, _, err = _logger_import(path, tmp_path / "bag", tmp_path)
    assert rc == 0, err
    gaps = [ln for ln in err.splitlines() if "gap of" in ln]
    assert len(gaps) == 1, err
    rows = list(csv.reader(open(path)))
    expect = times[640] - times[599]
    assert f"gap of {expect:.6g} s" in gaps[0] and "in p1al" in gaps[0]
    assert f"after line 601 (t_s = {rows[600][0]}) until line 642 (t_s = {rows[641][0]})" \
        in gaps[0]


def test_v_against_an_x_measured_from_the_other_end_says_x_may_be_reversed(example, tmp_path):
    """x written from Fazenda (655 m - x) with v as it is: v is -1 x dx/dt, and the hint says
    that x (not v) runs against the twin's first trip."""
    def from_fazenda(ix, r):
        if r[ix["x"]] not in ("", "nan"):
            r[ix["x"]] = repr(655.0 - float(r[ix["x"]]))
    path = _write(tmp_path / "l13.csv", example, from_fazenda)
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag"))
    assert rc == 2
    assert "column 'v' is -1 x the speed from dx/dt of x" in err
    assert "is x measured from the other end (Fazenda)" in err

    def v_reversed(ix, r):
        if r[ix["v"]] not in ("", "nan"):
            r[ix["v"]] = repr(-float(r[ix["v"]]))
    path = _write(tmp_path / "vneg.csv", example, v_reversed)
    rc, _, err = _cli("field", "import", path, "--out", str(tmp_path / "bag2"))
    assert rc == 2 and "'v' has its sign reversed" in err


def test_a_position_column_out_of_the_line_at_one_end_only_is_a_problem():
    """x logged in mm from the Gasometro station (0 m: never below the line's start) leaves
    the line only at its Fazenda end: that is enough for the problem line, with the unit that
    brings it back inside (the check of aeromovel_twin.analysis.compare.plausibility directly)."""
    import numpy as np
    from aeromovel_twin.analysis.compare import LINE_MARGIN_M, plausibility
    from aeromovel_twin.model.params import AeromovelParams
    p = AeromovelParams()
    unit, factor = "mm", 1e3
    t = np.linspace(0.0, 120.0, 2401)
    x_m = 655.0 * 0.5 * (1.0 - np.cos(np.pi * t / 120.0))           # 0 .. 655 m, smooth
    lo = p.line.pipe_end_gasometro_m - LINE_MARGIN_M
    assert x_m.min() * factor >= lo                                 # inside at the low end
    (line,) = plausibility(p).check({"x": (t, x_m * factor)})
    assert line.startswith("column 'x' spans 0 .. 655 000 m") and f"`x: {unit}`" in line, line
    assert plausibility(p).check({"x": (t, x_m)}) == []            # the same run in m passes
