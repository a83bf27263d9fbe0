"""Property-based tests (hypothesis, issue 11 item 3) of the I/O edges: CDR round trips of random
messages through rosbags (both directions, byte for byte), and fuzzing of what a user types or
hands over: the params YAML (``--params``), ``--set`` values and field CSVs (``field import``).
Any input gives either a valid run (exit 0) or the one-line error with exit 2, never a traceback:
the CLI's ``main`` is called in-process with short durations (budget: conftest.py's ``ci`` profile).
"""
import os
import shutil
import tempfile

import numpy as np
import pytest
import yaml

hypothesis = pytest.importorskip("hypothesis")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
from hypothesis import example, given, strategies as st  # noqa: E402

from twin_runtime import msg  # noqa: E402
from twin_runtime.bag import cdr  # noqa: E402
from cli_helpers import run_cli  # noqa: E402
from rosbags_helpers import plain as _plain  # noqa: E402

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
T = TS.types
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# --- CDR -----------------------------------------------------------------------------------------

f64 = st.floats(allow_nan=False)                    # NaN != NaN: compared as bytes below anyway
text = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
               max_size=40)
u32 = st.integers(0, 2 ** 32 - 1)
i32 = st.integers(-2 ** 31, 2 ** 31 - 1)


@st.composite
def message(draw):
    """(type name, our message, the same as a rosbags object)."""
    kind = draw(st.sampled_from(["Float64", "Bool", "String", "UInt8", "Int32", "Time", "Clock",
                                 "Header", "Float64MultiArray", "MultiArrayDimension"]))
    if kind in ("Float64", "Bool", "String", "UInt8", "Int32"):
        v = draw({"Float64": f64, "Bool": st.booleans(), "String": text,
                  "UInt8": st.integers(0, 255), "Int32": i32}[kind])
        name = f"std_msgs/msg/{kind}"
        return name, getattr(msg, kind)(data=v), T[name](data=v)
    if kind in ("Time", "Clock", "Header"):
        sec, ns = draw(i32), draw(u32)
        theirs_t = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=ns)
        if kind == "Time":
            return "builtin_interfaces/msg/Time", msg.Time(sec=sec, nanosec=ns), theirs_t
        if kind == "Clock":
            return ("rosgraph_msgs/msg/Clock", msg.Clock(clock=msg.Time(sec=sec, nanosec=ns)),
                    T["rosgraph_msgs/msg/Clock"](clock=theirs_t))
        frame = draw(text)
        return ("std_msgs/msg/Header", msg.Header(stamp=msg.Time(sec=sec, nanosec=ns), frame_id=frame),
                T["std_msgs/msg/Header"](stamp=theirs_t, frame_id=frame))
    dims = draw(st.lists(st.tuples(text, u32, u32), max_size=3))
    ours_d = [msg.MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims]
    theirs_d = [T["std_msgs/msg/MultiArrayDimension"](label=a, size=b, stride=c) for a, b, c in dims]
    if kind == "MultiArrayDimension":
        a, b, c = draw(st.tuples(text, u32, u32))
        return ("std_msgs/msg/MultiArrayDimension", msg.MultiArrayDimension(label=a, size=b, stride=c),
                T["std_msgs/msg/MultiArrayDimension"](label=a, size=b, stride=c))
    data = draw(st.lists(f64, max_size=12))
    off = draw(u32)
    return ("std_msgs/msg/Float64MultiArray",
            msg.Float64MultiArray(layout=msg.MultiArrayLayout(dim=ours_d, data_offset=off), data=data),
            T["std_msgs/msg/Float64MultiArray"](
                layout=T["std_msgs/msg/MultiArrayLayout"](dim=theirs_d, data_offset=off),
                data=np.array(data, dtype=np.float64)))


@given(message())
def test_cdr_round_trip_of_random_messages_through_rosbags(case):
    type_name, ours, theirs = case
    raw = cdr.serialize(type_name, ours)
    assert raw == bytes(TS.serialize_cdr(theirs, type_name))           # the same bytes
    assert _plain(TS.deserialize_cdr(raw, type_name)) == _plain(theirs)  # rosbags reads ours
    assert cdr.deserialize(type_name, bytes(TS.serialize_cdr(theirs, type_name))) == _plain(theirs)


@given(st.sampled_from(cdr.TYPES), st.binary(max_size=64))
def test_cdr_decoder_on_random_bytes_is_a_value_or_a_cdr_error(type_name, raw):
    try:
        cdr.deserialize(type_name, raw)
    except cdr.CdrError as e:
        assert "\n" not in str(e)


# --- CLI fuzzing ---------------------------------------------------------------------------------

def _run_cli(argv):
    """(exit code, stdout, stderr) of ``pneumatic-twins ARGV`` in this process (cli_helpers); an
    exception other than argparse's SystemExit propagates (that is the traceback a user would see)."""
    r = run_cli(*argv)
    return r.returncode, r.stdout, r.stderr


def _assert_valid_or_one_line_error(rc, err, *words):
    assert "Traceback" not in err
    assert rc in (0, 2), (rc, err)
    if rc == 2:
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert lines, "exit 2 without a message"
        last = lines[-1]
        if not last.startswith("usage:") and "error:" not in last:
            assert any(w in last for w in words if w), (last, words)


def _param_keys(path):
    """node -> its parameter keys (dotted) in a shipped params file."""
    doc = yaml.safe_load(open(path))
    keys = {}

    def walk(d, prefix, node):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.", node)
            else:
                keys.setdefault(node, []).append(f"{prefix}{k}")
    for node, sec in doc.items():
        walk(sec.get("ros__parameters", {}), "", node)
    return keys


ANTI_KEYS = _param_keys(os.path.join(ROOT, "config", "antistall.yaml"))
AERO_KEYS = _param_keys(os.path.join(ROOT, "config", "porto_alegre.yaml"))

yaml_value = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10 ** 12, 10 ** 12).map(str),
    st.sampled_from(["", "~", "null", "true", "no", "[1, 2]", "[]", "{a: 1}", "'x'", "\"\"",
                     "1e400", "-1e400", ".nan", ".inf", "-0.0", "0x10", "1_000", "[", "{", ": :",
                     "- a", "@", "push", "pull", "off", "2020-01-01", "!!binary aGk=", "&a 1",
                     "*a", "1.0.0", "5e5", "0.0", "-1.0", "1e-300"]),
    text,
)


@st.composite
def set_arg(draw, keys, twin):
    node = draw(st.sampled_from(sorted(keys) + ["no_such_node"]))
    key = draw(st.sampled_from(keys.get(node, ["x"]) + ["no_such_key", "real_time_factor"]))
    return f"{node}.{key}={draw(yaml_value)}", key


@given(set_arg(ANTI_KEYS, "antistall"))
def test_antistall_set_fuzz_is_a_run_or_a_one_line_error(arg):
    text_arg, key = arg
    rc, _out, err = _run_cli(["run", "antistall", "--duration", "0.03", "--quiet", "--set", text_arg])
    _assert_valid_or_one_line_error(rc, err, key, key.split(".")[-1], text_arg.split("=")[0])


@given(set_arg(AERO_KEYS, "aeromovel"))
def test_aeromovel_set_fuzz_is_a_run_or_a_one_line_error(arg):
    text_arg, key = arg
    rc, _out, err = _run_cli(["run", "aeromovel", "--duration", "0.1", "--quiet", "--set", text_arg])
    _assert_valid_or_one_line_error(rc, err, key, key.split(".")[-1], text_arg.split("=")[0])


def _yaml_or_text(s):
    try:
        return yaml.safe_load(s)
    except yaml.YAMLError:
        return s


@st.composite
def params_yaml(draw):
    """A params file: mostly structured (random nodes, groups, keys and values), sometimes raw text."""
    if draw(st.integers(0, 9)) == 0:
        return draw(st.text(max_size=80))
    doc = {}
    for node in draw(st.lists(st.sampled_from(sorted(ANTI_KEYS) + ["/**", "ghost"]), max_size=3)):
        entries = {}
        for key in draw(st.lists(st.sampled_from(ANTI_KEYS.get(node, ["a.b"]) + ["zz"]),
                                 min_size=1, max_size=4)):
            d = entries
            *groups, last = key.split(".")
            for g in groups:
                d = d.setdefault(g, {}) if isinstance(d.get(g, {}), dict) else {}
            d[last] = _yaml_or_text(draw(yaml_value)) if draw(st.booleans()) else draw(yaml_value)
        doc[node] = ({"ros__parameters": entries} if draw(st.integers(0, 5)) else entries)
    try:
        return yaml.safe_dump(doc)
    except yaml.YAMLError:
        return "a: [\n"


@given(params_yaml())
def test_antistall_params_yaml_fuzz_is_a_run_or_a_one_line_error(text_yaml):
    d = tempfile.mkdtemp()
    try:
        path = os.path.join(d, "fuzz.yaml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(text_yaml)
        rc, _out, err = _run_cli(["run", "antistall", "--duration", "0.03", "--quiet",
                                  "--params", path])
        _assert_valid_or_one_line_error(rc, err, "fuzz.yaml")
    finally:
        shutil.rmtree(d)


CSV_COLUMNS = ["x", "v", "a", "p1al", "p2al", "vp1", "va1", "ppu_mode", "blower_speed_radps",
               "brake_pressure_pa", "junk"]
cell = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                 st.integers(-5, 10 ** 6).map(str),
                 st.sampled_from(["", " ", "push", "pull", "1,5", "\"2\"", "nan", "1e999", "-",
                                  "0x1", "1_0", "é", "\t3"]))


#: a time cell: anything but a time past 2**64 ns (1.8e10 s), which the importer does not catch
#: yet (test_field_import_of_a_time_past_uint64_ns_is_a_one_line_error below)
time_cell = st.one_of(st.floats(max_value=1.8e10).map(repr),
                      st.sampled_from(["", "nan", "inf", "-1", "abc", "1e999"]))


@st.composite
def field_csv(draw):
    cols = ["t_s"] + draw(st.lists(st.sampled_from(CSV_COLUMNS), max_size=5))
    if draw(st.integers(0, 6)) == 0:
        cols = draw(st.lists(st.sampled_from(CSV_COLUMNS + ["t_s", ""]), max_size=4))
    lines = [",".join(cols)]
    t = 0.0
    for _ in range(draw(st.integers(0, 6))):
        if draw(st.integers(0, 5)) == 0:
            tt = draw(time_cell)
        else:
            t += draw(st.floats(0.0, 1.0))
            tt = repr(t)
        n = len(cols) - 1 + draw(st.sampled_from([0, 0, 0, 0, 1, -1]))
        lines.append(",".join([tt] + [draw(cell) for _ in range(max(n, 0))]))
    if draw(st.booleans()):
        lines.insert(0, "# a comment line")
    return "\n".join(lines) + ("\n" if draw(st.booleans()) else "")


@given(field_csv())
def test_field_csv_fuzz_is_an_import_or_a_one_line_error(text_csv):
    d = tempfile.mkdtemp()
    try:
        path = os.path.join(d, "log.csv")
        with open(path, "w", encoding="utf-8") as f:
            f.write(text_csv)
        rc, _out, err = _run_cli(["field", "import", path, "--out", os.path.join(d, "bag")])
        _assert_valid_or_one_line_error(rc, err, "log.csv")
        if rc == 0:
            assert os.path.exists(os.path.join(d, "bag", "metadata.yaml"))
        else:
            assert not os.path.exists(os.path.join(d, "bag", "metadata.yaml"))
    finally:
        shutil.rmtree(d)


@example("--set no_such_node.x=\r: node 'no_such_node' is not in graph", "\x1e\u2028\x0b")
@given(st.text(max_size=30), st.text(max_size=30))
def test_parameter_error_line_is_one_line_for_any_text(detail, value):
    """Regression (found by the --set fuzz above): a --set argument with a carriage return or
    another str.splitlines break (\\r, \\x1e, \\u2028 ...) printed a broken "one-line" error."""
    from twin_runtime.params import ParameterError
    line = ParameterError(detail, key="a.b", value=value).line()
    assert line.startswith("error: ") and len(line.splitlines()) == 1


def test_field_import_of_a_time_past_uint64_ns_is_a_one_line_error(tmp_path):
    """Found by the CSV fuzz: t_s = 18446744074.0 s (> 2**64 ns). The recorder refuses it with a
    RecorderError; the importer (its time-base check, issue 9) gives a valid run or one line."""
    csv = tmp_path / "log.csv"
    csv.write_text("t_s,x\n18446744074.0,0.0")
    rc, _out, err = _run_cli(["field", "import", str(csv), "--out", str(tmp_path / "bag")])
    _assert_valid_or_one_line_error(rc, err, "log.csv")
    csv.write_text("t_s,x\n18446744074.0,0.0\n18446744075.0,1.0")     # taken as relative times
    rc, _out, err = _run_cli(["field", "import", str(csv), "--out", str(tmp_path / "bag2"),
                              "--time-base", "relative"])
    assert rc == 2 and "uint64" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "bag2").exists()


@pytest.mark.parametrize("key, value", [("aeromovel_sensors.sample_period_s", "2.2250738585e-313"),
                                        ("aeromovel_plant.tick_s", "5e-324")])
def test_a_denormal_period_is_a_one_line_error_not_an_overflow(key, value):
    """Regression (found by the --set fuzz): speed_window_s / sample_period_s (and
    aux_publish_period_s / tick_s) overflowed to inf and round(inf) raised OverflowError."""
    rc, _out, err = _run_cli(["run", "aeromovel", "--duration", "0.1", "--quiet",
                              "--set", f"{key}={value}"])
    assert rc == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_recorder_refuses_a_time_past_uint64_ns(tmp_path):
    """Regression (found by the CSV fuzz): a plain int >= 2**64 skipped the recorder's time check
    and failed inside struct.pack; it is a RecorderError now, like a negative time."""
    from twin_runtime.bag.recorder import Recorder, RecorderError
    rec = Recorder(tmp_path / "b")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    for t in (2 ** 64, -1):
        with pytest.raises(RecorderError, match="0..2\\*\\*64-1"):
            rec.write("/x", msg.Float64(data=1.0), t)
        with pytest.raises(RecorderError, match="0..2\\*\\*64-1"):
            rec.write_serialized("/x", cdr.serialize("std_msgs/msg/Float64", msg.Float64(data=1.0)), t)
    rec.write("/x", msg.Float64(data=1.0), 2 ** 64 - 1)
    rec.close()
