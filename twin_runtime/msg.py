"""Message classes for node code: the real ROS 2 ones when importable, else pure-Python twins.

Node code imports its message classes from here::

    from twin_runtime.msg import Float64, Float64MultiArray, Bool, String, UInt8, Int32, Clock

Where ROS 2 is sourced (``std_msgs``, ``rosgraph_msgs`` and ``builtin_interfaces`` importable) these
names are the real rosidl-generated classes. Elsewhere they are the small classes below, with the same
field names, defaults and ROS type names, and the same constructor checks as the generated classes
(keyword arguments only, ``float`` fields reject ``int``, ``float64[]`` stored as ``array.array('d')``),
so a node that runs here also runs under ROS 2.

``type_name(cls_or_msg)`` gives the ROS type name (``'std_msgs/msg/Float64'``) of either kind.
``USING_ROS`` is True when the real classes are in use. Set the environment variable
``PNEUMATIC_TWINS_PURE_MSGS=1`` to force the pure-Python classes (tests, benchmarks).
"""
from __future__ import annotations

import array
import math
from collections.abc import Sequence, Set
from collections import UserList

from twin_spec.switches import flag

__all__ = [
    "Float64", "Float64MultiArray", "MultiArrayLayout", "MultiArrayDimension", "Bool", "String",
    "UInt8", "Int32", "Clock", "Time", "Header", "type_name", "USING_ROS", "MESSAGE_TYPES",
]

_INT32_MIN, _INT32_MAX = -2 ** 31, 2 ** 31 - 1
_UINT32_MAX = 2 ** 32 - 1


_ARRAY = array.array


def _type_error(cls_name, field, expected, value):
    return TypeError(f"{cls_name}.{field} must be {expected}, not {type(value).__name__} ({value!r})")


def _float_seq(cls_name, field, value):
    """float64[] the way rosidl accepts it: array('d'), or a sequence/set of floats -> array('d')."""
    cls = value.__class__
    if cls is _ARRAY and value.typecode == "d":         # the nodes' usual data, kept as it is
        return value
    if cls is list or cls is tuple:                      # the common case, without the ABC checks
        for v in value:
            if not isinstance(v, float):
                break
        else:
            return array.array("d", value)
    if isinstance(value, array.array):
        if value.typecode != "d":
            raise _type_error(cls_name, field, "an array.array with typecode 'd'", value)
        return value
    if (isinstance(value, (Sequence, Set, UserList)) and not isinstance(value, (str, bytes))
            and all(isinstance(v, float) for v in value)):
        return array.array("d", value)
    raise _type_error(cls_name, field, "a sequence of float (use list(x) / x.tolist() for numpy)",
                      value)


class _PureMsg:
    """Common behaviour of the pure-Python messages: equality, repr, rosidl-style introspection."""

    __slots__ = ()
    _type = ""
    _fields_and_field_types: dict = {}

    @classmethod
    def get_fields_and_field_types(cls):
        return dict(cls._fields_and_field_types)

    def __eq__(self, other):
        if type(other) is not type(self):
            return False
        return all(getattr(self, f) == getattr(other, f) for f in self.__slots__)

    def __repr__(self):
        pkg, _, name = self._type.split("/")
        args = ", ".join(f"{f}={getattr(self, f)!r}" for f in self.__slots__)
        return f"{pkg}.msg.{name}({args})"

    __hash__ = None


class Float64(_PureMsg):
    """std_msgs/msg/Float64: ``data`` (float64)."""

    __slots__ = ("data",)
    _type = "std_msgs/msg/Float64"
    _fields_and_field_types = {"data": "double"}

    def __init__(self, *, data=0.0):
        if not isinstance(data, float):
            raise _type_error("Float64", "data", "float", data)
        self.data = data


def _int_in(v, lo, hi) -> bool:
    """v is an int (not a bool) in lo..hi."""
    return isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi


def _data_msg(name, ros_type, field_type, default, cls, expected, lo=None, hi=None):
    """A std_msgs message class of one field ``data`` (ROS type ``field_type``): an instance of
    ``cls``, in lo..hi when given (an int, not a bool); else the TypeError naming ``expected``."""
    def __init__(self, *, data=default):
        if not isinstance(data, cls) or (lo is not None and not _int_in(data, lo, hi)):
            raise _type_error(name, "data", expected, data)
        self.data = data
    return type(name, (_PureMsg,), {
        "__slots__": ("data",), "_type": ros_type, "_fields_and_field_types": {"data": field_type},
        "__init__": __init__, "__module__": __name__, "__qualname__": name,
        "__doc__": f"{ros_type}: ``data`` ({field_type}{', 0..255' if hi == 255 else ''})."})


Bool = _data_msg("Bool", "std_msgs/msg/Bool", "boolean", False, bool, "bool")
String = _data_msg("String", "std_msgs/msg/String", "string", "", str, "str")
UInt8 = _data_msg("UInt8", "std_msgs/msg/UInt8", "uint8", 0, int, "an int in 0..255", 0, 255)
Int32 = _data_msg("Int32", "std_msgs/msg/Int32", "int32", 0, int, "an int32", _INT32_MIN, _INT32_MAX)


class MultiArrayDimension(_PureMsg):
    """std_msgs/msg/MultiArrayDimension: ``label`` (string), ``size``, ``stride`` (uint32)."""

    __slots__ = ("label", "size", "stride")
    _type = "std_msgs/msg/MultiArrayDimension"
    _fields_and_field_types = {"label": "string", "size": "uint32", "stride": "uint32"}

    def __init__(self, *, label="", size=0, stride=0):
        if not isinstance(label, str):
            raise _type_error("MultiArrayDimension", "label", "str", label)
        for f, v in (("size", size), ("stride", stride)):
            if not _int_in(v, 0, _UINT32_MAX):
                raise _type_error("MultiArrayDimension", f, "a uint32 int", v)
        self.label = label
        self.size = size
        self.stride = stride


class MultiArrayLayout(_PureMsg):
    """std_msgs/msg/MultiArrayLayout: ``dim`` (MultiArrayDimension[]), ``data_offset`` (uint32)."""

    __slots__ = ("dim", "data_offset")
    _type = "std_msgs/msg/MultiArrayLayout"
    _fields_and_field_types = {"dim": "sequence<std_msgs/MultiArrayDimension>",
                               "data_offset": "uint32"}

    def __init__(self, *, dim=None, data_offset=0):
        dim = [] if dim is None else list(dim)
        if not all(isinstance(d, MultiArrayDimension) for d in dim):
            raise _type_error("MultiArrayLayout", "dim", "a list of MultiArrayDimension", dim)
        if not _int_in(data_offset, 0, math.inf):
            raise _type_error("MultiArrayLayout", "data_offset", "a uint32 int", data_offset)
        self.dim = dim
        self.data_offset = data_offset


_new = object.__new__


class Float64MultiArray(_PureMsg):
    """std_msgs/msg/Float64MultiArray: ``layout`` (MultiArrayLayout), ``data`` (float64[])."""

    __slots__ = ("layout", "data")
    _type = "std_msgs/msg/Float64MultiArray"
    _fields_and_field_types = {"layout": "std_msgs/MultiArrayLayout", "data": "sequence<double>"}

    def __init__(self, *, layout=None, data=None):
        if layout is None:              # MultiArrayLayout() without its checks (nothing to check)
            layout = _new(MultiArrayLayout)
            layout.dim = []
            layout.data_offset = 0
        elif not isinstance(layout, MultiArrayLayout):
            raise _type_error("Float64MultiArray", "layout", "a MultiArrayLayout", layout)
        self.layout = layout
        self.data = array.array("d") if data is None else _float_seq("Float64MultiArray", "data",
                                                                      data)


class Time(_PureMsg):
    """builtin_interfaces/msg/Time: ``sec`` (int32, s), ``nanosec`` (uint32, ns, < 1e9)."""

    __slots__ = ("sec", "nanosec")
    _type = "builtin_interfaces/msg/Time"
    _fields_and_field_types = {"sec": "int32", "nanosec": "uint32"}

    def __init__(self, *, sec=0, nanosec=0):
        if not _int_in(sec, _INT32_MIN, _INT32_MAX):
            raise _type_error("Time", "sec", "an int32", sec)
        if not _int_in(nanosec, 0, _UINT32_MAX):
            raise _type_error("Time", "nanosec", "a uint32 int", nanosec)
        self.sec = sec
        self.nanosec = nanosec


class Clock(_PureMsg):
    """rosgraph_msgs/msg/Clock: ``clock`` (builtin_interfaces/Time)."""

    __slots__ = ("clock",)
    _type = "rosgraph_msgs/msg/Clock"
    _fields_and_field_types = {"clock": "builtin_interfaces/Time"}

    def __init__(self, *, clock=None):
        if clock is None:
            clock = Time()
        elif not isinstance(clock, Time):
            raise _type_error("Clock", "clock", "a builtin_interfaces Time", clock)
        self.clock = clock


class Header(_PureMsg):
    """std_msgs/msg/Header: ``stamp`` (builtin_interfaces/Time), ``frame_id`` (string)."""

    __slots__ = ("stamp", "frame_id")
    _type = "std_msgs/msg/Header"
    _fields_and_field_types = {"stamp": "builtin_interfaces/Time", "frame_id": "string"}

    def __init__(self, *, stamp=None, frame_id=""):
        if stamp is None:
            stamp = Time()
        elif not isinstance(stamp, Time):
            raise _type_error("Header", "stamp", "a builtin_interfaces Time", stamp)
        if not isinstance(frame_id, str):
            raise _type_error("Header", "frame_id", "str", frame_id)
        self.stamp = stamp
        self.frame_id = frame_id


PURE_MESSAGE_TYPES = (Float64, Float64MultiArray, MultiArrayLayout, MultiArrayDimension, Bool,
                      String, UInt8, Int32, Clock, Time, Header)

USING_ROS = False
if not flag("PNEUMATIC_TWINS_PURE_MSGS"):
    try:  # the real classes, when ROS 2 is sourced
        from builtin_interfaces.msg import Time  # noqa: F811
        from rosgraph_msgs.msg import Clock  # noqa: F811
        from std_msgs.msg import (Bool, Float64, Float64MultiArray, Header, Int32,  # noqa: F811
                                  MultiArrayDimension, MultiArrayLayout, String, UInt8)
        USING_ROS = True
    except ImportError:
        pass

#: every message class this module exports (real or pure), for lookup by ROS type name
MESSAGE_TYPES = (Float64, Float64MultiArray, MultiArrayLayout, MultiArrayDimension, Bool, String,
                 UInt8, Int32, Clock, Time, Header)


def type_name(msg_or_cls) -> str:
    """ROS type name ``'pkg/msg/Name'`` of a message class or instance, ours or rosidl's."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    name = getattr(cls, "_type", None)
    if isinstance(name, str) and name.count("/") == 2:
        return name
    module = getattr(cls, "__module__", "") or ""
    parts = module.split(".")
    # rosidl: class std_msgs.msg._float64.Float64 -> std_msgs/msg/Float64
    if len(parts) >= 2 and parts[1] in ("msg", "srv", "action"):
        return f"{parts[0]}/{parts[1]}/{cls.__name__}"
    raise TypeError(f"not a ROS message class: {cls!r}")


def class_for(type_name_: str):
    """The message class (real or pure) for a ROS type name such as ``'std_msgs/msg/Float64'``."""
    for cls in MESSAGE_TYPES:
        if type_name(cls) == type_name_:
            return cls
    raise KeyError(f"unknown message type {type_name_!r}; known: "
                   + ", ".join(type_name(c) for c in MESSAGE_TYPES))
