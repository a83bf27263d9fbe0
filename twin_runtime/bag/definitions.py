"""Full ``ros2msg`` message definitions, as rosbag2 writes them into MCAP schemas.

rosbag2 (``rosbag2_cpp`` LocalMessageDefinitionSource, the ``ros2 bag record -s mcap`` path) stores for
each type the text of its installed ``.msg`` file verbatim, then, for every non-primitive field type,
recursively and depth first in sorted order, each dependency once: a newline, a line of 80 ``=``,
a line ``MSG: <type as written in the .msg, package-qualified>`` and that dependency's ``.msg`` text.
The schema record has ``name`` = the type (``std_msgs/msg/Float64``), ``encoding`` = ``ros2msg`` and
``data`` = this text in UTF-8. Readers that decode without the ROS type installed (Foxglove,
PlotJuggler, mcap_ros2, rosbags) parse exactly this text.

``MSG_TEXTS`` holds the field declarations of the Jazzy interfaces (std_msgs, builtin_interfaces,
rosgraph_msgs), written here without the comments of the installed ``.msg`` files: every reader parses
the fields, and the type hashes (computed from the fields alone) are unchanged, so the schemas decode
exactly as rosbag2's; only the comment lines differ from what ``ros2 bag record`` stores.
``TYPE_HASHES`` are the REP-2011 type description hashes (``RIHS01_``) Jazzy reports for them, as
written to ``type_description_hash`` in metadata.yaml and ``topic_type_hash`` in the channel metadata.

``full_text(type_name) -> str`` composes the complete definition.
"""
from __future__ import annotations

import re

__all__ = ["MSG_TEXTS", "TYPE_HASHES", "DELIMITER", "full_text", "dependencies"]

DELIMITER = "=" * 80

#: field declarations of the ROS 2 Jazzy interfaces (no comments), by full type name
MSG_TEXTS = {
    "std_msgs/msg/Float64": "float64 data\n",
    "std_msgs/msg/Float64MultiArray": "MultiArrayLayout layout\nfloat64[] data\n",
    "std_msgs/msg/MultiArrayLayout": "MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/msg/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/msg/Bool": "bool data\n",
    "std_msgs/msg/String": "string data\n",
    "std_msgs/msg/UInt8": "uint8 data\n",
    "std_msgs/msg/Int32": "int32 data\n",
    "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
    "rosgraph_msgs/msg/Clock": "builtin_interfaces/Time clock\n",
}

#: REP-2011 type description hashes of the Jazzy types (checked against rosbags' hash_rihs01 in
#: test/test_recorder_msgdefs.py)
TYPE_HASHES = {
    "std_msgs/msg/Float64":
        "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    "std_msgs/msg/Float64MultiArray":
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    "std_msgs/msg/MultiArrayLayout":
        "RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6",
    "std_msgs/msg/MultiArrayDimension":
        "RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe",
    "std_msgs/msg/Bool":
        "RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "std_msgs/msg/UInt8":
        "RIHS01_6138bd83d8c3569cb80a667db03cfc1629f529fee79d944c39c34e352e72f010",
    "std_msgs/msg/Int32":
        "RIHS01_b6578ded3c58c626cfe8d1a6fb6e04f706f97e9f03d2727c9ff4e74b1cef0deb",
    "std_msgs/msg/Header":
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    "builtin_interfaces/msg/Time":
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    "rosgraph_msgs/msg/Clock":
        "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
}

_PRIMITIVES = frozenset(("bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"))
# a field line's type, as rosbag2 finds it: start of a line, the type, optional [..], whitespace
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")


def _key(type_name: str) -> str:
    """``pkg/Name`` or ``pkg/msg/Name`` -> ``pkg/msg/Name`` (the key of MSG_TEXTS)."""
    parts = type_name.split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return type_name


def dependencies(type_name: str) -> list:
    """Field types of ``type_name`` that are messages, as the .msg names them, sorted."""
    package = type_name.split("/")[0]
    deps = set()
    for m in _FIELD_TYPE.finditer(_text(type_name)):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)


def _text(type_name: str) -> str:
    try:
        return MSG_TEXTS[_key(type_name)]
    except KeyError:
        raise KeyError(f"no message definition for {type_name!r}; known: "
                       + ", ".join(MSG_TEXTS)) from None


def full_text(type_name: str) -> str:
    """The complete ``ros2msg`` definition of ``type_name`` (``pkg/msg/Name``)."""
    seen = set()

    def append(name: str) -> str:
        result = _text(name)
        for dep in dependencies(name):
            if dep not in seen:
                seen.add(dep)
                result += "\n" + DELIMITER + "\nMSG: " + dep + "\n" + append(dep)
        return result

    return append(type_name)
