"""CDR (XCDR1, little endian) serialization of the few ROS 2 message types the twins use.

A serialized ROS 2 message, as rmw and rosbag2 store it, is a 4-byte encapsulation header
``00 01 00 00`` (CDR_LE, options 0) followed by the payload. Inside the payload every primitive is
aligned to its own size (1, 2, 4 or 8 bytes), the alignment being counted from the start of the
payload, i.e. from byte 4 of the buffer, not from byte 0. Strings are a uint32 length that counts the
terminating NUL, the UTF-8 bytes and the NUL. Sequences are a uint32 element count and the elements;
the padding before the first element is only written when there is one (so an empty trailing
``float64[]`` adds no padding). Nothing is padded after the last field.

Supported types (``TYPES``): std_msgs/msg/{Float64, Float64MultiArray, MultiArrayLayout,
MultiArrayDimension, Bool, String, UInt8, Int32, Header}, builtin_interfaces/msg/Time and
rosgraph_msgs/msg/Clock.

``serializer(type_name)`` returns ``f(msg) -> bytes`` for a message object with the std_msgs field
names (ours from ``twin_runtime.msg``, rosidl's, or anything duck-typed alike). The scalar types are a
single precompiled ``struct`` call: that is the recorder's hot path. ``deserializer(type_name)``
returns ``f(buffer) -> dict`` (nested dicts, ``float64[]`` as a list of float) for our own bag
reader. Errors are ``CdrError`` (a ``ValueError``) with a one-line message.
"""
from __future__ import annotations

import array
import struct
import sys

__all__ = ["CdrError", "HEADER", "TYPES", "serializer", "deserializer", "serialize", "deserialize",
           "float64_scalar", "float64_array"]

#: encapsulation header: representation identifier CDR_LE (0x0001, big endian), options 0x0000
HEADER = b"\x00\x01\x00\x00"

_BIG_ENDIAN_HOST = sys.byteorder == "big"


class CdrError(ValueError):
    """A message that cannot be serialized or a buffer that cannot be decoded (one-line text)."""


# ----------------------------------------------------------------------------------------------
# serialization

# header + one scalar: the payload starts at offset 0, which is aligned for every size, so no
# padding is ever needed; '<' gives standard sizes and no native alignment.
_S_F64 = struct.Struct("<4sd")
_S_BOOL = struct.Struct("<4s?")
_S_U8 = struct.Struct("<4sB")
_S_I32 = struct.Struct("<4si")
_S_TIME = struct.Struct("<4siI")          # builtin_interfaces/Time: int32 sec, uint32 nanosec
_U32 = struct.Struct("<I")
_U32_2 = struct.Struct("<II")


def _fail(type_name, msg, exc):
    return CdrError(f"cannot serialize {type_name}: {exc} (message {msg!r})")


def _scalar_encoder(type_name, fmt):
    """``f(msg) -> bytes`` of a message of one scalar ``data``: the header and the value in one
    precompiled struct call (the recorder's hot path)."""
    def encode(msg, _pack=fmt.pack, _h=HEADER):
        try:
            return _pack(_h, msg.data)
        except (struct.error, AttributeError, TypeError) as exc:
            raise _fail(type_name, msg, exc) from None
    return encode


def _ser_clock(msg, _pack=_S_TIME.pack, _h=HEADER):
    try:
        c = msg.clock
        return _pack(_h, c.sec, c.nanosec)
    except (struct.error, AttributeError, TypeError) as exc:
        raise _fail("rosgraph_msgs/msg/Clock", msg, exc) from None


def _ser_time(msg, _pack=_S_TIME.pack, _h=HEADER):
    try:
        return _pack(_h, msg.sec, msg.nanosec)
    except (struct.error, AttributeError, TypeError) as exc:
        raise _fail("builtin_interfaces/msg/Time", msg, exc) from None


class _Buf:
    """Growing payload buffer that tracks alignment relative to the payload start."""

    __slots__ = ("b",)

    def __init__(self):
        self.b = bytearray(HEADER)

    def align(self, n):
        pad = -(len(self.b) - 4) % n
        if pad:
            self.b += b"\x00" * pad

    def u32(self, v):
        self.align(4)
        self.b += _U32.pack(v)

    def string(self, s):
        raw = s.encode("utf-8")
        if b"\x00" in raw:
            raise CdrError(f"string {s!r} contains a NUL character")
        self.u32(len(raw) + 1)
        self.b += raw
        self.b += b"\x00"


def float64_array(values) -> bytes:
    """Little-endian float64 bytes of a sequence (array('d'), list, tuple, numpy array)."""
    if isinstance(values, array.array) and values.typecode == "d":
        arr = values
    else:
        tobytes = getattr(values, "tobytes", None)
        dtype = getattr(values, "dtype", None)
        if tobytes is not None and dtype is not None:        # numpy, without importing it
            if str(dtype) != "float64" or getattr(values, "ndim", 1) != 1:
                values = values.astype("<f8").ravel()
            if getattr(values.dtype, "byteorder", "=") == ">":
                values = values.astype("<f8")
            elif _BIG_ENDIAN_HOST and values.dtype.byteorder in ("=", "|"):
                values = values.astype("<f8")
            return values.tobytes()
        arr = array.array("d", values)
    if _BIG_ENDIAN_HOST:
        arr = array.array("d", arr)
        arr.byteswap()
    return arr.tobytes()


def _put_dimension(buf, d):
    buf.string(d.label)
    buf.align(4)
    buf.b += _U32_2.pack(d.size, d.stride)


def _put_layout(buf, layout):
    dims = layout.dim
    buf.u32(len(dims))
    for d in dims:
        _put_dimension(buf, d)
    buf.u32(layout.data_offset)


def _put_header(buf, msg):
    st = msg.stamp
    buf.b += struct.pack("<iI", st.sec, st.nanosec)
    buf.string(msg.frame_id)


def _buffered_encoder(type_name, put):
    """``f(msg) -> bytes`` of a message that ``put(buf, msg)`` writes into a ``_Buf``."""
    def encode(msg):
        try:
            buf = _Buf()
            put(buf, msg)
            return bytes(buf.b)
        except (struct.error, AttributeError, TypeError, UnicodeError) as exc:
            raise _fail(type_name, msg, exc) from None
    return encode


def _put_f64_seq(buf, data):
    raw = float64_array(data)
    n = len(raw) // 8
    buf.u32(n)
    if n:
        buf.align(8)
        buf.b += raw


_F64MA_PREFIX = {}     # n -> the bytes before the data of an empty-layout Float64MultiArray


def _f64ma_prefix(n):
    """Header, an empty layout (0 dims, data_offset 0), the length n and the pad to 8 of the data:
    what _put_layout and _put_f64_seq write before the doubles (cached per n)."""
    pre = HEADER + _U32.pack(0) + _U32.pack(0) + _U32.pack(n) + (b"\x00" * 4 if n else b"")
    if len(_F64MA_PREFIX) < 64:
        _F64MA_PREFIX[n] = pre
    return pre


def _ser_f64_multiarray(msg):
    try:
        layout = msg.layout
        if not layout.dim and layout.data_offset == 0:
            # the usual message (a plain vector): the same bytes as below, without the buffer
            raw = float64_array(msg.data)
            n = len(raw) >> 3
            pre = _F64MA_PREFIX.get(n)
            return (pre if pre is not None else _f64ma_prefix(n)) + raw
        buf = _Buf()
        _put_layout(buf, msg.layout)
        _put_f64_seq(buf, msg.data)
        return bytes(buf.b)
    except (struct.error, AttributeError, TypeError, ValueError, UnicodeError) as exc:
        if isinstance(exc, CdrError):
            raise
        raise _fail("std_msgs/msg/Float64MultiArray", msg, exc) from None


# ----------------------------------------------------------------------------------------------
# deserialization

class _Rd:
    """Payload cursor; offsets in ``pos`` are absolute in the buffer (payload starts at 4)."""

    __slots__ = ("buf", "pos", "type_name")

    def __init__(self, buf, type_name):
        buf = bytes(buf)
        if len(buf) < 4:
            raise CdrError(f"{type_name}: buffer of {len(buf)} bytes has no CDR header")
        if buf[0:2] != b"\x00\x01":
            raise CdrError(f"{type_name}: encapsulation {buf[0:2].hex()} is not CDR little endian "
                           "(00 01)")
        self.buf = buf
        self.pos = 4
        self.type_name = type_name

    def align(self, n):
        self.pos += -(self.pos - 4) % n

    def take(self, fmt: struct.Struct, align: int):
        self.align(align)
        end = self.pos + fmt.size
        if end > len(self.buf):
            raise CdrError(f"{self.type_name}: buffer ends at byte {len(self.buf)}, "
                           f"needed {end}")
        vals = fmt.unpack_from(self.buf, self.pos)
        self.pos = end
        return vals

    def u32(self):
        return self.take(_U32, 4)[0]

    def string(self):
        n = self.u32()
        end = self.pos + n
        if n == 0 or end > len(self.buf) or self.buf[end - 1] != 0:
            raise CdrError(f"{self.type_name}: bad string of length {n} at byte {self.pos}")
        s = self.buf[self.pos:end - 1].decode("utf-8")
        self.pos = end
        return s

    def f64_seq_bytes(self):
        n = self.u32()
        if n:
            self.align(8)
        end = self.pos + 8 * n
        if end > len(self.buf):
            raise CdrError(f"{self.type_name}: float64[{n}] runs past the buffer end")
        raw = self.buf[self.pos:end]
        self.pos = end
        return raw


_D_F64 = struct.Struct("<d")
_D_BOOL = struct.Struct("<B")
_D_U8 = struct.Struct("<B")
_D_I32 = struct.Struct("<i")
_D_TIME = struct.Struct("<iI")


def _scalar_decoder(type_name, fmt, convert=None):
    size = 4 + fmt.size

    def decode(buf):
        if len(buf) < size or buf[0:2] != b"\x00\x01":
            _Rd(buf, type_name).take(fmt, fmt.size)     # raises the precise error
        (v,) = fmt.unpack_from(buf, 4)
        return {"data": convert(v) if convert else v}

    return decode


def _f64_list(raw: bytes):
    arr = array.array("d")
    arr.frombytes(raw)
    if _BIG_ENDIAN_HOST:
        arr.byteswap()
    return arr.tolist()


def _get_dimension(rd):
    label = rd.string()
    size, stride = rd.take(_U32_2, 4)
    return {"label": label, "size": size, "stride": stride}


def _get_layout(rd):
    dims = [_get_dimension(rd) for _ in range(rd.u32())]
    return {"dim": dims, "data_offset": rd.u32()}


def _de_f64_multiarray(buf):
    rd = _Rd(buf, "std_msgs/msg/Float64MultiArray")
    layout = _get_layout(rd)
    return {"layout": layout, "data": _f64_list(rd.f64_seq_bytes())}


def float64_scalar(buf) -> float:
    """Fast path: the value of a serialized std_msgs/msg/Float64."""
    return _D_F64.unpack_from(buf, 4)[0]


def _de_layout(buf):
    return _get_layout(_Rd(buf, "std_msgs/msg/MultiArrayLayout"))


def _de_dimension(buf):
    return _get_dimension(_Rd(buf, "std_msgs/msg/MultiArrayDimension"))


def _de_string(buf):
    return {"data": _Rd(buf, "std_msgs/msg/String").string()}


def _get_time(rd):
    sec, nanosec = rd.take(_D_TIME, 4)
    return {"sec": sec, "nanosec": nanosec}


def _de_time(buf):
    return _get_time(_Rd(buf, "builtin_interfaces/msg/Time"))


def _de_clock(buf):
    return {"clock": _get_time(_Rd(buf, "rosgraph_msgs/msg/Clock"))}


def _de_header(buf):
    rd = _Rd(buf, "std_msgs/msg/Header")
    return {"stamp": _get_time(rd), "frame_id": rd.string()}


_SERIALIZERS = {
    "std_msgs/msg/Float64": _scalar_encoder("std_msgs/msg/Float64", _S_F64),
    "std_msgs/msg/Float64MultiArray": _ser_f64_multiarray,
    "std_msgs/msg/MultiArrayLayout": _buffered_encoder("std_msgs/msg/MultiArrayLayout", _put_layout),
    "std_msgs/msg/MultiArrayDimension": _buffered_encoder("std_msgs/msg/MultiArrayDimension",
                                                          _put_dimension),
    "std_msgs/msg/Bool": _scalar_encoder("std_msgs/msg/Bool", _S_BOOL),
    "std_msgs/msg/String": _buffered_encoder("std_msgs/msg/String",
                                             lambda buf, msg: buf.string(msg.data)),
    "std_msgs/msg/UInt8": _scalar_encoder("std_msgs/msg/UInt8", _S_U8),
    "std_msgs/msg/Int32": _scalar_encoder("std_msgs/msg/Int32", _S_I32),
    "std_msgs/msg/Header": _buffered_encoder("std_msgs/msg/Header", _put_header),
    "builtin_interfaces/msg/Time": _ser_time,
    "rosgraph_msgs/msg/Clock": _ser_clock,
}

_DESERIALIZERS = {
    "std_msgs/msg/Float64": _scalar_decoder("std_msgs/msg/Float64", _D_F64),
    "std_msgs/msg/Float64MultiArray": _de_f64_multiarray,
    "std_msgs/msg/MultiArrayLayout": _de_layout,
    "std_msgs/msg/MultiArrayDimension": _de_dimension,
    "std_msgs/msg/Bool": _scalar_decoder("std_msgs/msg/Bool", _D_BOOL, bool),
    "std_msgs/msg/String": _de_string,
    "std_msgs/msg/UInt8": _scalar_decoder("std_msgs/msg/UInt8", _D_U8),
    "std_msgs/msg/Int32": _scalar_decoder("std_msgs/msg/Int32", _D_I32),
    "std_msgs/msg/Header": _de_header,
    "builtin_interfaces/msg/Time": _de_time,
    "rosgraph_msgs/msg/Clock": _de_clock,
}

#: every ROS type name this module can (de)serialize
TYPES = tuple(_SERIALIZERS)


def _unknown(type_name):
    return CdrError(f"unsupported message type {type_name!r}; supported: " + ", ".join(TYPES))


def serializer(type_name: str):
    """``f(msg) -> bytes`` (header + CDR payload) for the ROS type name ``pkg/msg/Name``."""
    try:
        return _SERIALIZERS[type_name]
    except KeyError:
        raise _unknown(type_name) from None


def deserializer(type_name: str):
    """``f(buffer) -> dict`` for the ROS type name ``pkg/msg/Name``."""
    try:
        return _DESERIALIZERS[type_name]
    except KeyError:
        raise _unknown(type_name) from None


def serialize(type_name: str, msg) -> bytes:
    """Serialize ``msg`` (std_msgs field names) as ``type_name``."""
    return serializer(type_name)(msg)


def deserialize(type_name: str, buf) -> dict:
    """Decode a serialized ``type_name`` message into nested dicts."""
    return deserializer(type_name)(buf)
