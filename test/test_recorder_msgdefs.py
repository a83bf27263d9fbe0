"""ros2msg schema texts: rosbag2's layout, the right fields, decodable by independent readers."""
import re

import pytest

from twin_runtime import msg
from twin_runtime.bag import cdr
from twin_runtime.bag import definitions as msgdefs

rosbags_typesys = pytest.importorskip("rosbags.typesys")
TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)

RECORDED_TYPES = ["std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray", "std_msgs/msg/Bool",
                  "std_msgs/msg/String", "std_msgs/msg/UInt8", "std_msgs/msg/Int32",
                  "rosgraph_msgs/msg/Clock", "std_msgs/msg/Header"]


def _sections(text):
    """Split a full definition into [(type or None for the root, text)]."""
    parts = text.split("\n" + "=" * 80 + "\n")
    out = [(None, parts[0])]
    for p in parts[1:]:
        head, _, body = p.partition("\n")
        assert head.startswith("MSG: "), head
        out.append((head[5:], body))
    return out


def _fields(text):
    """(type, name) of every field line of a .msg text (comments and blank lines dropped)."""
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            typ, name = line.split()[:2]
            out.append((typ, name))
    return out


@pytest.mark.parametrize("type_name", RECORDED_TYPES)
def test_type_hashes_match_rosbags_rihs01(type_name):
    assert msgdefs.TYPE_HASHES[type_name] == TS.hash_rihs01(type_name)
    assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", msgdefs.TYPE_HASHES[type_name])


@pytest.mark.parametrize("type_name", RECORDED_TYPES)
def test_fields_agree_with_the_jazzy_type_store(type_name):
    """Every section's field names are those of the Jazzy type (rosbags' independent store)."""
    for dep, body in _sections(msgdefs.full_text(type_name)):
        name = type_name if dep is None else dep.replace("/", "/msg/", 1)
        ours = [n for _t, n in _fields(body)]
        theirs = [f[0] for f in TS.get_msgdef(name).fields]
        assert ours == theirs, name


def test_float64multiarray_layout_is_rosbag2s():
    """Root text first, then each dependency once, depth first in sorted order, delimited by a
    newline, 80 '=' and 'MSG: pkg/Type' (the name as the .msg writes it, package-qualified)."""
    text = msgdefs.full_text("std_msgs/msg/Float64MultiArray")
    secs = _sections(text)
    assert [s[0] for s in secs] == [None, "std_msgs/MultiArrayLayout",
                                    "std_msgs/MultiArrayDimension"]
    assert secs[0][1] == msgdefs.MSG_TEXTS["std_msgs/msg/Float64MultiArray"]
    assert "\n\n" + "=" * 80 + "\nMSG: std_msgs/MultiArrayLayout\n" in text
    assert text.count("MSG: ") == 2
    assert text.endswith("uint32 stride\n")


def test_clock_and_scalars():
    clock = _sections(msgdefs.full_text("rosgraph_msgs/msg/Clock"))
    assert [s[0] for s in clock] == [None, "builtin_interfaces/Time"]
    for t in ["std_msgs/msg/Float64", "std_msgs/msg/Bool", "std_msgs/msg/UInt8"]:
        assert "MSG:" not in msgdefs.full_text(t)


def _mcap_ros2_decode(type_name, data):
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory
    schema = Schema(id=1, name=type_name, encoding="ros2msg",
                    data=msgdefs.full_text(type_name).encode())
    return DecoderFactory().decoder_for("cdr", schema)(data)


def test_mcap_ros2_decodes_our_bytes_with_our_schemas():
    """mcap_ros2 (Foxglove's decoder) parses our schema text and reads our CDR bytes back."""
    m = msg.Float64MultiArray(
        layout=msg.MultiArrayLayout(dim=[msg.MultiArrayDimension(label="cell", size=3, stride=3)],
                                    data_offset=0),
        data=[1.0, 2.0, 3.5])
    d = _mcap_ros2_decode("std_msgs/msg/Float64MultiArray",
                          cdr.serialize("std_msgs/msg/Float64MultiArray", m))
    assert list(d.data) == [1.0, 2.0, 3.5]
    assert d.layout.dim[0].label == "cell" and d.layout.dim[0].size == 3
    c = _mcap_ros2_decode("rosgraph_msgs/msg/Clock",
                          cdr.serialize("rosgraph_msgs/msg/Clock",
                                        msg.Clock(clock=msg.Time(sec=12, nanosec=34))))
    assert (c.clock.sec, c.clock.nanosec) == (12, 34)
    for type_name, value in [("std_msgs/msg/Float64", 3.25), ("std_msgs/msg/Int32", -9),
                             ("std_msgs/msg/UInt8", 200), ("std_msgs/msg/Bool", True),
                             ("std_msgs/msg/String", "brake")]:
        cls = msg.class_for(type_name)
        assert _mcap_ros2_decode(type_name, cdr.serialize(type_name, cls(data=value))).data == value


def test_unknown_type_is_a_clear_error():
    with pytest.raises(KeyError, match="no message definition for 'nav_msgs/msg/Odometry'"):
        msgdefs.full_text("nav_msgs/msg/Odometry")
