"""Our CDR codec against an independent encoder/decoder (rosbags, the ROS 2 Jazzy type store)."""
import array
import math

import numpy as np
import pytest

rosbags_typesys = pytest.importorskip("rosbags.typesys")

from twin_runtime import msg  # noqa: E402
from twin_runtime.bag import cdr
from rosbags_helpers import plain as _plain

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
T = TS.types


def _dims(*specs):
    return [msg.MultiArrayDimension(label=l, size=s, stride=st) for l, s, st in specs]


# (type name, our message, the same message as a rosbags object)
CASES = [
    ("std_msgs/msg/Float64", msg.Float64(data=0.0), T["std_msgs/msg/Float64"](data=0.0)),
    ("std_msgs/msg/Float64", msg.Float64(data=-1.25e5), T["std_msgs/msg/Float64"](data=-1.25e5)),
    ("std_msgs/msg/Float64", msg.Float64(data=101325.0), T["std_msgs/msg/Float64"](data=101325.0)),
    ("std_msgs/msg/Bool", msg.Bool(data=True), T["std_msgs/msg/Bool"](data=True)),
    ("std_msgs/msg/Bool", msg.Bool(data=False), T["std_msgs/msg/Bool"](data=False)),
    ("std_msgs/msg/UInt8", msg.UInt8(data=255), T["std_msgs/msg/UInt8"](data=255)),
    ("std_msgs/msg/Int32", msg.Int32(data=-2 ** 31), T["std_msgs/msg/Int32"](data=-2 ** 31)),
    ("std_msgs/msg/Int32", msg.Int32(data=123456), T["std_msgs/msg/Int32"](data=123456)),
    ("std_msgs/msg/String", msg.String(data=""), T["std_msgs/msg/String"](data="")),
    ("std_msgs/msg/String", msg.String(data="abc"), T["std_msgs/msg/String"](data="abc")),
    ("std_msgs/msg/String", msg.String(data="vp1 open: Δp=2 kPa"),
     T["std_msgs/msg/String"](data="vp1 open: Δp=2 kPa")),
    ("rosgraph_msgs/msg/Clock", msg.Clock(clock=msg.Time(sec=240, nanosec=999_999_999)),
     T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=240,
                                                                         nanosec=999_999_999))),
    ("builtin_interfaces/msg/Time", msg.Time(sec=-3, nanosec=7),
     T["builtin_interfaces/msg/Time"](sec=-3, nanosec=7)),
    ("std_msgs/msg/Header", msg.Header(stamp=msg.Time(sec=1, nanosec=2), frame_id="guideway"),
     T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                              frame_id="guideway")),
]

# Float64MultiArray layouts chosen so that label lengths leave every possible padding before the
# uint32 fields and the float64 data (alignment counted from the payload start, not the buffer)
LAYOUTS = [
    ([], 0, []),
    ([], 0, [1.5]),
    ([], 0, [0.25, -1.0, 3.0, 1e-9, 7.0]),     # the recorder's fast path: empty layout
    ([], 1, [2.0, 4.0]),                      # a data_offset: not the fast path
    ([("", 0, 0)], 3, []),
    ([("a", 2, 2)], 0, [1.0, 2.0]),
    ([("ab", 2, 6), ("xyz", 3, 3)], 1, [float(i) for i in range(7)]),
    ([("abc", 1, 1)], 0, [math.pi]),
    ([("abcd", 4, 4), ("e", 1, 1), ("fghijk", 9, 9)], 2, [-0.5, 1e-300, 1e300]),
]
for dims, offset, data in LAYOUTS:
    CASES.append((
        "std_msgs/msg/Float64MultiArray",
        msg.Float64MultiArray(layout=msg.MultiArrayLayout(dim=_dims(*dims), data_offset=offset),
                              data=data),
        T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](
                dim=[T["std_msgs/msg/MultiArrayDimension"](label=l, size=s, stride=st)
                     for l, s, st in dims], data_offset=offset),
            data=np.array(data, dtype=np.float64)),
    ))


@pytest.mark.parametrize("type_name,ours,theirs", CASES,
                         ids=[f"{c[0].split('/')[-1]}-{i}" for i, c in enumerate(CASES)])
def test_bytes_equal_rosbags_serialize_cdr(type_name, ours, theirs):
    data = cdr.serialize(type_name, ours)
    assert data[:4] == cdr.HEADER
    assert data == bytes(TS.serialize_cdr(theirs, type_name))


@pytest.mark.parametrize("type_name,ours,theirs", CASES,
                         ids=[f"{c[0].split('/')[-1]}-{i}" for i, c in enumerate(CASES)])
def test_decode_equals_rosbags_decode(type_name, ours, theirs):
    raw = bytes(TS.serialize_cdr(theirs, type_name))
    decoded = cdr.deserialize(type_name, raw)
    assert decoded == _plain(TS.deserialize_cdr(raw, type_name))


def test_float64_array_inputs_give_the_same_bytes():
    """array('d'), list, tuple and numpy (any dtype/order) encode the same float64[]."""
    values = [0.25, -3.0, 7.5]
    ref = cdr.float64_array(array.array("d", values))
    assert cdr.float64_array(values) == ref
    assert cdr.float64_array(tuple(values)) == ref
    assert cdr.float64_array(np.array(values)) == ref
    assert cdr.float64_array(np.array(values, dtype=">f8")) == ref
    assert cdr.float64_array(np.array(values, dtype=np.float32)) == ref
    assert cdr.float64_array(np.array(values)[::-1][::-1]) == ref


class _Duck:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def test_duck_typed_messages_serialize_like_real_ones():
    duck = _Duck(layout=_Duck(dim=[_Duck(label="x", size=2, stride=2)], data_offset=0),
                 data=np.array([1.0, 2.0]))
    real = msg.Float64MultiArray(layout=msg.MultiArrayLayout(dim=_dims(("x", 2, 2))),
                                 data=[1.0, 2.0])
    assert (cdr.serialize("std_msgs/msg/Float64MultiArray", duck)
            == cdr.serialize("std_msgs/msg/Float64MultiArray", real))
    assert cdr.serialize("std_msgs/msg/Float64", _Duck(data=2.5)) == \
        cdr.serialize("std_msgs/msg/Float64", msg.Float64(data=2.5))


def test_float64_scalar_fast_path():
    raw = cdr.serialize("std_msgs/msg/Float64", msg.Float64(data=-42.125))
    assert cdr.float64_scalar(raw) == -42.125
    assert len(raw) == 12


@pytest.mark.parametrize("type_name,bad", [
    ("std_msgs/msg/UInt8", _Duck(data=256)),
    ("std_msgs/msg/Int32", _Duck(data=2 ** 31)),
    ("std_msgs/msg/Float64", _Duck(data="1.0")),
    ("std_msgs/msg/Float64", object()),
    ("std_msgs/msg/String", _Duck(data="a\x00b")),
])
def test_bad_messages_raise_one_line_cdr_error(type_name, bad):
    with pytest.raises(cdr.CdrError) as exc:
        cdr.serialize(type_name, bad)
    assert "\n" not in str(exc.value)
    assert type_name in str(exc.value) or "NUL" in str(exc.value)


@pytest.mark.parametrize("type_name,raw", [
    ("std_msgs/msg/Float64", b"\x00\x01\x00\x00\x00\x00"),          # short
    ("std_msgs/msg/Float64", b"\x00\x00\x00\x00" + b"\x00" * 8),     # big-endian CDR
    ("std_msgs/msg/String", b"\x00\x01\x00\x00\x09\x00\x00\x00abc"),  # length past the end
    ("std_msgs/msg/Float64MultiArray", b"\x00\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x00"
                                       b"\x05\x00\x00\x00"),           # 5 doubles missing
])
def test_corrupt_buffers_raise_cdr_error(type_name, raw):
    with pytest.raises(cdr.CdrError):
        cdr.deserialize(type_name, raw)


def test_unknown_type_is_a_clear_error():
    with pytest.raises(cdr.CdrError, match="unsupported message type 'geometry_msgs/msg/Twist'"):
        cdr.serializer("geometry_msgs/msg/Twist")
