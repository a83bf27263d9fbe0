"""Field CSV import (twin_runtime.field.importer, aeromovel_twin.analysis.compare): round trip read back by the
independent rosbags reader, export -> import exactness, one-line errors for bad CSVs, and the
`field import` subcommand."""
import os

import pytest

from aeromovel_twin.analysis import compare
from twin_runtime.field import importer as field
from twin_runtime.field.importer import FieldError
from twin_runtime.cli import main as cli_main  # the real `pneumatic-twins` parser

rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)

HERE = os.path.dirname(os.path.abspath(__file__))
SMALL = os.path.join(HERE, "data", "field_small.csv")
F = "/field"


def _rosbags_read(bag):
    """{topic: (type, [(t_ns, data)])} through rosbags (not our reader)."""
    out = {}
    with rosbags_rosbag2.Reader(bag) as reader:
        for conn in reader.connections:
            out[conn.topic] = (conn.msgtype, [])
        for conn, t_ns, raw in reader.messages():
            msg = TS.deserialize_cdr(raw, conn.msgtype)
            out[conn.topic][1].append((t_ns, msg.data))
    return out


def test_aeromovel_csv_round_trip_through_rosbags(tmp_path):
    bag = str(tmp_path / "field1")
    res = compare.import_csv(SMALL, bag)
    assert res["ignored"] == ["logger_temperature_c"]
    got = _rosbags_read(bag)
    assert set(got) == {F + "/aeromovel/measured/position", F + "/aeromovel/measured/speed",
                        F + "/aeromovel/measured/chamber1/pressure",
                        F + "/aeromovel/valves/vp1/command", F + "/aeromovel/ppu/mode",
                        F + "/aeromovel/blower/speed_command"}
    ns = lambda *ts: [int(round(t * 1e9)) for t in ts]          # noqa: E731
    typ, x = got[F + "/aeromovel/measured/position"]
    assert typ == "std_msgs/msg/Float64"
    assert x == list(zip(ns(0.0, 0.05, 0.1, 0.25, 1.0), [0.0, 0.0, 0.001, 0.004, 0.032]))
    # empty cells are no sample: p1al has 4 messages, vp1 3, the blower 2
    typ, p1 = got[F + "/aeromovel/measured/chamber1/pressure"]
    assert p1 == list(zip(ns(0.0, 0.05, 0.1, 1.0), [101325.0, 101318.5, 101290.25, 101001.0]))
    assert got[F + "/aeromovel/valves/vp1/command"][1] == list(zip(ns(0.0, 0.25, 1.0),
                                                                   [1.0, 0.5, 0.0]))
    assert len(got[F + "/aeromovel/blower/speed_command"][1]) == 2
    typ, mode = got[F + "/aeromovel/ppu/mode"]
    assert typ == "std_msgs/msg/String"
    assert mode == list(zip(ns(0.0, 0.25, 1.0), ["pull", "push", "off"]))
    # the counts the importer reports are the bag's
    assert {t: v["count"] for t, v in res["topics"].items()} == \
        {t: len(v[1]) for t, v in got.items()}


def test_generic_import_detects_string_columns_and_prefix(tmp_path):
    csv = tmp_path / "g.csv"
    csv.write_text("t_s,a,state\n0.5,1.5,idle\n0.75,,run\n2,3e2,\n")
    res = field.import_csv(csv, tmp_path / "b", {"a": "/plant/a", "state": "/plant/state"},
                           prefix="/field")
    assert res["topics"]["/field/plant/a"]["type"] == "std_msgs/msg/Float64"
    assert res["topics"]["/field/plant/state"]["type"] == "std_msgs/msg/String"
    got = _rosbags_read(str(tmp_path / "b"))
    assert got["/field/plant/a"][1] == [(500_000_000, 1.5), (2_000_000_000, 300.0)]
    assert got["/field/plant/state"][1] == [(500_000_000, "idle"), (750_000_000, "run")]


def test_export_then_import_gives_the_same_messages(tmp_path):
    bag1, bag2 = str(tmp_path / "b1"), str(tmp_path / "b2")
    compare.import_csv(SMALL, bag1)
    cols = {k: F + v for k, v in compare.COLUMNS.items()}
    n = field.export_csv(bag1, tmp_path / "out.csv", cols)
    assert n == 5
    compare.import_csv(tmp_path / "out.csv", bag2)
    assert _rosbags_read(bag1) == _rosbags_read(bag2)


@pytest.mark.parametrize("text, words", [
    ("x,v\n1,2\n", ["bad.csv", "no 't_s' column"]),
    ("t_s,x\n0,1\n0.1,2\n0.1,3\n", ["bad.csv: line 4", "strictly increasing"]),
    ("t_s,x\n0,1\n0.2,2\n0.1,3\n", ["bad.csv: line 4", "0.1", "0.2"]),
    ("t_s,x\n0,1\n0.1,1,5\n", ["bad.csv: line 3", "3 cells"]),
    ("t_s,x\n0,1\n0.1,abc\n", ["bad.csv: line 3", "column 'x'", "'abc'", "not a finite number"]),
    ("t_s,x\n0,1\nzero,2\n", ["bad.csv: line 3", "t_s = 'zero'"]),
    ("t_s,x\n-1,1\n", ["line 2", "negative"]),
    ("t_s,x\n0,inf\n", ["line 2", "column 'x'", "not a finite number"]),
    ("", ["bad.csv", "empty CSV"]),
    ("t_s,x\n", ["bad.csv", "no data rows"]),
])
def test_bad_csv_is_one_line_error_naming_file_and_line(tmp_path, text, words):
    csv = tmp_path / "bad.csv"
    csv.write_text(text)
    with pytest.raises(FieldError) as e:
        compare.import_csv(csv, tmp_path / "bag")
    msg = str(e.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    assert not (tmp_path / "bag").exists()          # nothing written on error


def test_missing_mapped_column_is_an_error(tmp_path):
    csv = tmp_path / "m.csv"
    csv.write_text("t_s,x\n0,1\n")
    with pytest.raises(FieldError, match=r"m\.csv: no column 'p1al' \(columns: t_s, x\)"):
        field.import_csv(csv, tmp_path / "bag", {"x": "/a/x", "p1al": "/a/p"})


def test_field_import_cli(tmp_path, capsys):
    bag = str(tmp_path / "fb")
    assert cli_main(["field", "import", SMALL, "--out", bag]) == 0
    out, err = capsys.readouterr()
    assert "/field/aeromovel/ppu/mode" in out and "std_msgs/msg/String" in out
    assert "logger_temperature_c" in err and "skipped" in err
    # the bag exists now: a second import is refused with one line
    assert cli_main(["field", "import", SMALL, "--out", bag]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "not empty" in err
    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,x\n0,1\n0,2\n")
    assert cli_main(["field", "import", str(bad), "--out", str(tmp_path / "b2")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "line 3" in err
    none = tmp_path / "none.csv"
    none.write_text("t_s,foo\n0,1\n")
    assert cli_main(["field", "import", str(none), "--out", str(tmp_path / "b3")]) == 2
    assert "no Aeromovel column" in capsys.readouterr().err


def test_declared_units_are_converted_to_si_by_their_definitions(tmp_path):
    """Each declared unit (the units file's map) by its definition, read back with rosbags: rpm
    x 2 pi / 60 rad/s, km/h / 3.6, percent / 100, kPa x 1000 Pa, mm x 1e-3 m (the values chosen
    so that a wrong factor cannot round to the right one)."""
    import math
    csv = tmp_path / "units.csv"
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0, 101.325), (0.05, 10.0, 3.6, 25.0, 600.0, 101.0),
            (0.1, 25.0, 7.2, 50.0, 1200.0, 100.5), (0.15, 45.0, 10.8, 100.0, 1203.0, 100.25)]
    csv.write_text("t_s,x,v,vp1,blower_speed_radps,p1al\n"
                   + "".join(",".join(repr(v) for v in r) + "\n" for r in rows))
    units = {"x": "mm", "v": "km/h", "vp1": "percent", "blower_speed_radps": "rpm",
             "p1al": "kPa_abs"}
    bag = str(tmp_path / "bag")
    compare.import_csv(str(csv), bag, units=units)
    got = {t: [v for _t, v in d] for t, (_typ, d) in _rosbags_read(bag).items()}
    expect = {"/aeromovel/measured/position": [r[1] * 1e-3 for r in rows],
              "/aeromovel/measured/speed": [r[2] / 3.6 for r in rows],
              "/aeromovel/valves/vp1/command": [r[3] / 100.0 for r in rows],
              "/aeromovel/blower/speed_command": [r[4] * 2.0 * math.pi / 60.0 for r in rows],
              "/aeromovel/measured/chamber1/pressure": [r[5] * 1e3 for r in rows]}
    for topic, values in expect.items():
        assert got[F + topic] == pytest.approx(values, rel=1e-12, abs=1e-12), topic


def test_the_other_declared_units_are_converted_by_their_definitions_too(tmp_path):
    """The rest of the units map by definition, read back with rosbags: cm x 1e-2 m, mm/s x 1e-3
    m/s, g x 9.80665 m/s^2 (standard gravity), % / 100, bar x 1e5 Pa, psi x 6894.757293168361 Pa
    (0.45359237 kg x 9.80665 m/s^2 / 0.0254^2 m^2)."""
    psi = 0.45359237 * 9.80665 / 0.0254 ** 2
    csv = tmp_path / "units2.csv"
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0, 1.01325, 14.696), (0.05, 1000.0, 3600.0, 0.05, 25.0, 1.01, 14.65),
            (0.1, 2500.0, 7200.0, 0.1, 50.0, 1.005, 14.6), (0.15, 4500.0, 10800.0, 0.02, 100.0, 1.0025, 14.7)]
    csv.write_text("t_s,x,v,a,vp1,p1al,p2al\n"
                   + "".join(",".join(repr(v) for v in r) + "\n" for r in rows))
    units = {"x": "cm", "v": "mm/s", "a": "g", "vp1": "%", "p1al": "bar_abs", "p2al": "psi_abs"}
    bag = str(tmp_path / "bag")
    compare.import_csv(str(csv), bag, units=units)
    got = {t: [v for _t, v in d] for t, (_typ, d) in _rosbags_read(bag).items()}
    expect = {"/aeromovel/measured/position": [r[1] * 1e-2 for r in rows],
              "/aeromovel/measured/speed": [r[2] * 1e-3 for r in rows],
              "/aeromovel/measured/acceleration": [r[3] * 9.80665 for r in rows],
              "/aeromovel/valves/vp1/command": [r[4] / 100.0 for r in rows],
              "/aeromovel/measured/chamber1/pressure": [r[5] * 1e5 for r in rows],
              "/aeromovel/measured/chamber2/pressure": [r[6] * psi for r in rows]}
    for topic, values in expect.items():
        assert got[F + topic] == pytest.approx(values, rel=1e-12, abs=1e-12), topic


def test_the_absolute_and_gauge_flags_decide_the_reference_of_an_undeclared_pressure(tmp_path):
    """--absolute / --gauge (``pressure=``) are the reference of every pressure column whose unit
    does not say: a column near 0 Pa at rest stays as it is with 'absolute' (no detection: the
    user said so; --force for the implausible level) and gets p_atm added with 'gauge'."""
    csv = tmp_path / "p.csv"
    values = [12.0, 15.5, 20.25, 18.0, 14.0]
    csv.write_text("t_s,p1al\n" + "".join(f"{0.05 * i!r},{v!r}\n" for i, v in enumerate(values)))
    p_atm = 101325.0
    for flag, offset in (("absolute", 0.0), ("gauge", p_atm)):
        bag = str(tmp_path / f"bag_{flag}")
        compare.import_csv(str(csv), bag, pressure=flag, force=True)
        (_typ, data), = _rosbags_read(bag).values()
        assert [v for _t, v in data] == pytest.approx([v + offset for v in values], abs=1e-9), flag


def test_the_start_check_gets_each_signals_first_field_sample_and_the_twins_first_value(tmp_path):
    """field_checks hands the spec's start_check {name: (field t, field value, twin value)}: the
    log's first sample of each signal against the twin's first measured VALUE (a twin whose line
    starts at x = 100 m, its first sample at t = 0.05 s: 100, not 0.05), and its problem line is
    the first check."""
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.field.replay import ReplaySpec, Signal, field_checks
    from twin_runtime.msg import Float64
    topic = "/aeromovel/measured/position"
    bag = str(tmp_path / "field")
    rec = Recorder(bag)
    rec.add_topic(F + topic, "std_msgs/msg/Float64")
    for k, x in enumerate((100.5, 100.5, 101.0)):
        rec.write(F + topic, Float64(data=x), 200_000_000 + 50_000_000 * k)
    rec.close()
    seen = []

    def check(first):
        seen.append(first)
        return "the first x is 0.5 m off"
    spec = ReplaySpec(signals=[Signal("x", topic, None, "m")], start_check=check)
    twin = {topic: ([0.05, 0.1, 0.15], [100.0, 100.0, 100.2])}
    assert field_checks(bag, twin, spec, {"quality": None}) == ["the first x is 0.5 m off"]
    assert seen == [{"x": (pytest.approx(0.2), 100.5, 100.0)}]
