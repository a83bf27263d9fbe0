"""twin_runtime.msg: fields, defaults, type names and rosidl-like constructor checks."""
import array

import numpy as np
import pytest

from twin_runtime import msg as m


def test_type_names():
    assert m.type_name(m.Float64) == "std_msgs/msg/Float64"
    assert m.type_name(m.Float64(data=1.0)) == "std_msgs/msg/Float64"
    assert m.type_name(m.Float64MultiArray) == "std_msgs/msg/Float64MultiArray"
    assert m.type_name(m.Clock) == "rosgraph_msgs/msg/Clock"
    assert m.type_name(m.Time) == "builtin_interfaces/msg/Time"
    for cls in (m.Bool, m.String, m.UInt8, m.Int32, m.Header, m.MultiArrayLayout,
                m.MultiArrayDimension):
        assert m.type_name(cls) == "std_msgs/msg/" + cls.__name__
        assert m.class_for(m.type_name(cls)) is cls
    with pytest.raises(TypeError):
        m.type_name(int)


def test_rosidl_module_layout_is_understood():
    """A rosidl class lives in pkg.msg._module: its type name comes from there."""
    cls = type("Float64", (), {"__module__": "std_msgs.msg._float64"})
    assert m.type_name(cls) == "std_msgs/msg/Float64"


@pytest.mark.skipif(m.USING_ROS, reason="real ROS message classes in use")
def test_defaults_and_fields_match_std_msgs():
    assert m.Float64().data == 0.0
    assert m.Bool().data is False
    assert m.String().data == ""
    assert m.UInt8().data == 0 and m.Int32().data == 0
    a = m.Float64MultiArray()
    assert isinstance(a.data, array.array) and a.data.typecode == "d" and len(a.data) == 0
    assert a.layout.dim == [] and a.layout.data_offset == 0
    c = m.Clock()
    assert (c.clock.sec, c.clock.nanosec) == (0, 0)
    h = m.Header()
    assert h.frame_id == "" and h.stamp.sec == 0
    d = m.MultiArrayDimension(label="wheels", size=8, stride=8)
    assert (d.label, d.size, d.stride) == ("wheels", 8, 8)
    assert m.Float64.get_fields_and_field_types() == {"data": "double"}


@pytest.mark.skipif(m.USING_ROS, reason="real ROS message classes in use")
def test_constructor_checks_like_rosidl():
    with pytest.raises(TypeError):
        m.Float64(data=1)          # rosidl rejects int for float64
    with pytest.raises(TypeError):
        m.Float64(1.0)             # keyword arguments only, as rosidl
    assert m.Float64(data=np.float64(2.5)).data == 2.5   # numpy scalar is a float
    with pytest.raises(TypeError):
        m.Float64MultiArray(data=np.array([1.0, 2.0]))   # rosidl: no ndarray, use .tolist()
    assert list(m.Float64MultiArray(data=np.array([1.0, 2.0]).tolist()).data) == [1.0, 2.0]
    # a list or tuple of floats is the fast path; one int or bool in it is refused as by rosidl
    for bad in ([1.0, 2], (1.0, True), [3]):
        with pytest.raises(TypeError):
            m.Float64MultiArray(data=bad)
    assert list(m.Float64MultiArray(data=(1.0, np.float64(2.0))).data) == [1.0, 2.0]
    assert list(m.Float64MultiArray(data=[]).data) == []
    a, b = m.Float64MultiArray(data=[1.0]), m.Float64MultiArray()
    assert a.layout == m.MultiArrayLayout() and a.layout is not b.layout   # a fresh default layout
    a.layout.dim.append(m.MultiArrayDimension(label="x", size=1, stride=1))
    assert b.layout.dim == []
    with pytest.raises(TypeError):
        m.UInt8(data=256)
    with pytest.raises(TypeError):
        m.Bool(data=1)
    with pytest.raises(TypeError):
        m.String(data=3)


@pytest.mark.skipif(m.USING_ROS, reason="real ROS message classes in use")
def test_equality_and_repr():
    assert m.Float64(data=1.0) == m.Float64(data=1.0)
    assert m.Float64(data=1.0) != m.Float64(data=2.0)
    assert m.Float64(data=1.0) != m.String(data="1.0")
    assert repr(m.Float64(data=1.0)) == "std_msgs.msg.Float64(data=1.0)"


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_header_frame_id_type_error_names_the_field_and_the_value():
    # the pure-Python class (under a sourced ROS 2, msg.Header is rosidl's own)
    pure_header = {c.__name__: c for c in m.PURE_MESSAGE_TYPES}["Header"]
    with pytest.raises(TypeError, match=r"Header\.frame_id must be str, not int \(5\)"):
        pure_header(frame_id=5)
