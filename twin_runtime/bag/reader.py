"""Read rosbag2 MCAP bags: messages as dicts, numpy series, and what ``ros2 bag info`` prints.

* ``read_messages(path, topics=None)`` -> iterator of ``(topic, t_ns, msg_dict)``, in log-time order,
  ``t_ns`` the sim time (``sim_time_ns``). ``path`` is a bag directory or an ``.mcap`` file.
* ``read_series(path, topic)`` -> ``(t_s, values)`` numpy arrays: 1-D for Float64 (and Bool, UInt8,
  Int32), 2-D (messages x elements) for Float64MultiArray.
* ``info(path) -> dict`` and ``format_info(info) -> str``.

A finished MCAP is read through its summary (the ``mcap`` library's indexed reader). A file without
a valid footer or summary (a process killed with SIGKILL, a disk that filled up) is scanned record by
record instead, and reading stops quietly at the first incomplete or corrupt record: everything up to
the last complete chunk is returned. ``info`` takes metadata.yaml when it agrees with the MCAP, and
otherwise (missing, or stale: the zero-count file the recorder writes at open) rebuilds the same
information from the MCAP summary or from a scan.

**Sim time.** The project's recorder logs each message at the sim time it was published (a /clock
message is logged at its own value). ``ros2 bag record`` logs the wall-clock time it received it; the
reader then carries every log time through the bag's /clock (``sim_time_ns``), so that every reading
function gives the twin's time whichever recorder made the bag.

Messages of the types in ``twin_runtime.bag.cdr.TYPES`` are decoded by our CDR decoder; other types
(bags from elsewhere) by ``mcap_ros2``'s dynamic decoder, turned into dicts.
"""
from __future__ import annotations

import datetime as _dt
import functools
import io
import struct
from pathlib import Path

import numpy as np
import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk

from twin_spec.errors import ParameterError

from . import cdr
from ..lockstep_traffic import ACK_PREFIX     # the lockstep handshake's topics: not the run's data

__all__ = ["BagError", "read_messages", "read_series", "read_columns", "read_topics", "info", "format_info",
           "mcap_path", "custom_data", "sim_time_ns"]

_MAGIC = b"\x89MCAP0\r\n"
_HDR = struct.Struct("<BQ")
_NO_START = 9223372036854775807
#: libyaml's parser when PyYAML has it (the same safe loading, ~10x faster: a bag's metadata.yaml
#: is read by every info, mcap_path and read call)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


class BagError(ParameterError):
    """A bag that cannot be found or read (one-line message, exit status 2)."""


# ----------------------------------------------------------------------------------------------
# locating the files

def _metadata(bag_dir: Path):
    p = bag_dir / "metadata.yaml"
    if not p.is_file():
        return None
    try:
        with open(p, encoding="utf-8") as f:
            doc = yaml.load(f, Loader=_YAML_LOADER)
        return doc["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return None


def mcap_path(path) -> Path:
    """The MCAP file of a bag directory (or ``path`` itself when it is an ``.mcap`` file)."""
    p = Path(path)
    if p.is_file():
        return p
    if not p.is_dir():
        raise BagError(f"no bag at '{p}': not a directory or .mcap file")
    meta = _metadata(p)
    if meta:
        for rel in meta.get("relative_file_paths") or []:
            if (p / rel).is_file() and str(rel).endswith(".mcap"):
                return p / rel
    files = sorted(p.glob("*.mcap"))
    if not files:
        raise BagError(f"no .mcap file in bag directory '{p}'")
    if len(files) > 1:
        raise BagError(f"bag directory '{p}' holds {len(files)} .mcap files; split bags are not "
                       "supported")
    return files[0]


# ----------------------------------------------------------------------------------------------
# raw access: the indexed path and the scanning path

class _Scan:
    """Walk an MCAP record by record, yielding Schema / Channel / Message records in file order.

    Stops without error at the first record that is incomplete (file cut short) or corrupt (CRC).
    After iteration, ``complete`` tells whether the footer was reached.
    """

    def __init__(self, file: Path):
        self.file = file
        self.complete = False
        self.stopped_at = None

    def __iter__(self):
        with open(self.file, "rb") as f:
            if f.read(8) != _MAGIC:
                raise BagError(f"'{self.file}' is not an MCAP file (bad magic)")
            in_summary = False
            while True:
                pos = f.tell()
                head = f.read(9)
                if len(head) < 9:
                    self.stopped_at = pos
                    return
                opcode, length = _HDR.unpack(head)
                body = f.read(length)
                if len(body) < length:
                    self.stopped_at = pos
                    return
                if opcode == Opcode.FOOTER:
                    self.complete = f.read(8) == _MAGIC
                    return
                if opcode == Opcode.DATA_END:
                    in_summary = True
                    continue
                if in_summary:
                    continue
                try:
                    records = self._parse(opcode, body, length)
                except Exception:      # noqa: BLE001 - any decode failure ends the readable part
                    self.stopped_at = pos
                    return
                yield from records

    @staticmethod
    def _parse(opcode, body, length):
        stream = ReadDataStream(io.BytesIO(body))
        if opcode == Opcode.CHUNK:
            chunk = Chunk.read(stream)
            return [r for r in breakup_chunk(chunk, validate_crc=True)
                    if isinstance(r, (Schema, Channel, Message))]
        if opcode == Opcode.MESSAGE:
            return [Message.read(stream, length)]
        if opcode == Opcode.SCHEMA:
            return [Schema.read(stream)]
        if opcode == Opcode.CHANNEL:
            return [Channel.read(stream)]
        return []


def _summary(file: Path):
    """The MCAP summary, or None when the file has no valid footer/summary."""
    try:
        with open(file, "rb") as f:
            f.seek(0, io.SEEK_END)
            if f.tell() < 8 + 9 + 20 + 8:
                return None
            f.seek(-8, io.SEEK_END)
            if f.read(8) != _MAGIC:
                return None
            f.seek(0)
            return make_reader(f).get_summary()
    except (McapError, OSError, struct.error, ValueError, EOFError):
        return None


def _iter_raw(path, topics=None):
    """(topic, t_ns, schema name, cdr bytes) for every message, in log-time order when indexed."""
    file = mcap_path(path)
    wanted = None if topics is None else set([topics] if isinstance(topics, str) else topics)
    summary = _summary(file)
    if summary is not None and summary.chunk_indexes:
        with open(file, "rb") as f:
            reader = make_reader(f)
            for schema, channel, message in reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), log_time_order=True):
                yield (channel.topic, message.log_time, schema.name if schema else "",
                       message.data)
        return
    schemas, channels = {}, {}
    for rec in _Scan(file):
        if isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None or (wanted is not None and ch.topic not in wanted):
                continue
            sc = schemas.get(ch.schema_id)
            yield ch.topic, rec.log_time, sc.name if sc else "", rec.data
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        else:
            schemas[rec.id] = rec


# ----------------------------------------------------------------------------------------------
# decoding

def _to_dict(obj):
    """mcap_ros2 dynamic message objects -> nested dicts and lists."""
    if isinstance(obj, (list, tuple)):
        return [_to_dict(v) for v in obj]
    if isinstance(obj, (bytes, bytearray)):
        return list(obj)
    slots = getattr(type(obj), "__slots__", None)
    if slots:
        return {s: _to_dict(getattr(obj, s)) for s in slots}
    if hasattr(obj, "__dict__") and not isinstance(obj, type):
        return {k: _to_dict(v) for k, v in vars(obj).items() if not k.startswith("_")}
    return obj


class _Decoders:
    def __init__(self, file: Path):
        self.file = file
        self.ours: dict = {}
        self.foreign = None

    def decode(self, schema_name, data):
        fn = self.ours.get(schema_name)
        if fn is None:
            if schema_name in cdr.TYPES:
                fn = self.ours[schema_name] = cdr.deserializer(schema_name)
            else:
                return self._foreign(schema_name, data)
        return fn(data)

    def _foreign(self, schema_name, data):
        if self.foreign is None:
            from mcap_ros2.decoder import DecoderFactory
            factory = DecoderFactory()
            self.foreign = {}
            summary = _summary(self.file)
            schemas = list(summary.schemas.values()) if summary else \
                [r for r in _Scan(self.file) if isinstance(r, Schema)]
            for sc in schemas:
                dec = factory.decoder_for("cdr", sc)
                if dec is not None:
                    self.foreign[sc.name] = dec
        dec = self.foreign.get(schema_name)
        if dec is None:
            raise BagError(f"cannot decode messages of type {schema_name!r}")
        return _to_dict(dec(data))


CLOCK_TOPIC = "/clock"
_CLOCK = struct.Struct("<iI")      # rosgraph_msgs/Clock after the 4-byte CDR header: sec, nanosec


def _clock_samples(file: Path):
    """(log ns, /clock value ns) int64 arrays of the bag's /clock messages: read once per file
    version (every reading function of one bag asks for them)."""
    st = file.stat()
    return _clock_samples_of(str(file), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=16)
def _clock_samples_of(path: str, _size: int, _mtime_ns: int):
    """:func:`_clock_samples` of ``path`` as it is at (size, mtime): the cache key."""
    file = Path(path)
    log, val = [], []
    for _topic, t_ns, _schema, data in _iter_raw(file, [CLOCK_TOPIC]):
        sec, nsec = _CLOCK.unpack_from(bytes(data), 4)
        log.append(t_ns)
        val.append(sec * 1_000_000_000 + nsec)
    return np.asarray(log, dtype=np.int64), np.asarray(val, dtype=np.int64)


class BagTimingWarning(UserWarning):
    """A wall-stamped bag (``ros2 bag record``) whose recorder did not keep up with the run:
    messages mapped to the tick of another of their topic, /clock samples missing."""


#: an interval between two /clock samples longer than this many ticks (the median interval) counts
#: as /clock samples missing
GAP_FACTOR = 1.5


def timing_problems(log, val, topics) -> dict:
    """What a wall-stamped bag's times say about its recorder keeping up: ``{"clock_missing": n,
    "shared": n, "worst": (topic, shared) or None}``. ``log``, ``val``: the /clock samples (log
    time, value); ``topics``: {topic: sim times [ns] of its messages, as the reader maps them}.

    * ``clock_missing``: /clock is strictly periodic (one sample per tick): an interval of k >
      GAP_FACTOR ticks between two of its values is k-1 samples the recorder did not get;
    * ``shared``: a message at the same sim time as the one before it on its topic. No node of
      the graph publishes a topic twice in one tick (the project's recorder never writes such a
      pair): the recorder received it late, in a burst, and it was mapped to a later /clock
      sample. A topic published in bursts (its median interval 0: /rosout, /parameter_events)
      is not looked at.

    Gaps in a topic are not counted: the controllers publish some topics at changing rates (every
    tick while braking, every fifth tick else), so a gap is no sign of loss."""
    out = {"clock_missing": 0, "shared": 0, "worst": None}
    dv = np.diff(np.unique(np.asarray(val, dtype=np.int64)))
    if len(dv):
        step = np.median(dv)
        out["clock_missing"] = int(np.sum(np.round(dv[dv > GAP_FACTOR * step] / step) - 1))
    worst = 0
    for topic, t in topics.items():
        d = np.diff(np.asarray(t, dtype=np.int64))
        if not len(d) or np.median(d) <= 0:
            continue
        shared = int(np.sum(d == 0))
        out["shared"] += shared
        if shared > worst:
            worst, out["worst"] = shared, (topic, shared)
    return out


def timing_warning_text(name: str, problems: dict) -> str:
    """The one line of :class:`BagTimingWarning` (empty when nothing is wrong)."""
    if not (problems["shared"] or problems["clock_missing"]):
        return ""
    parts = []
    if problems["shared"]:
        topic, shared = problems["worst"]
        parts.append(f"{problems['shared']} messages at the sim time of the one before on their "
                     f"topic (most on {topic}: {shared})")
    if problems["clock_missing"]:
        parts.append(f"{problems['clock_missing']} /clock ticks missing")
    return (f"{name}: the recorder (ros2 bag record) did not keep up with the run: "
            + "; ".join(parts) + "; the sim times read from it are approximate; record with the "
            "launch's record:=DIR (the project's recorder: in lockstep it loses nothing) or at a "
            "real_time_factor ros2 bag record follows (1 on one machine)")


def _check_timing(file: Path) -> None:
    """Warn once per file version (:class:`BagTimingWarning`) when a wall-stamped bag shows its
    recorder did not keep up (:func:`timing_problems`)."""
    st = file.stat()
    _check_timing_of(str(file), st.st_size, st.st_mtime_ns)


def _log_times_by_topic(file: Path) -> dict:
    """{topic: sorted log times [ns]} of every message: from the chunks' message indexes when the
    MCAP has them (rosbag2's MCAP plugin writes them; nothing decompressed), else from the
    messages themselves."""
    summary = _summary(file)
    parts: dict = {}
    if summary is not None and summary.chunk_indexes and \
            all(ci.message_index_offsets for ci in summary.chunk_indexes):
        with open(file, "rb") as f:
            for ci in summary.chunk_indexes:
                for channel_id, offset in ci.message_index_offsets.items():
                    f.seek(offset)
                    opcode, length = _HDR.unpack(f.read(9))
                    body = f.read(length)
                    if opcode != Opcode.MESSAGE_INDEX or len(body) < length:
                        raise BagError(f"'{file}': a message index is not where the summary says")
                    # channel id (u16), the records' byte length (u32), (log time, offset) u64 pairs
                    n = struct.unpack_from("<I", body, 2)[0] // 16
                    times = np.frombuffer(body, dtype="<u8", count=2 * n, offset=6)[0::2]
                    parts.setdefault(summary.channels[channel_id].topic, []).append(times)
        return {t: np.sort(np.concatenate(v).astype(np.int64)) for t, v in parts.items()}
    for topic, t_ns, _schema, _data in _iter_raw(file):
        parts.setdefault(topic, []).append(t_ns)
    return {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in parts.items()}


@functools.lru_cache(maxsize=16)
def _check_timing_of(path: str, _size: int, _mtime_ns: int) -> None:
    log, val = _clock_samples(Path(path))
    by_topic = {t: v for t, v in _log_times_by_topic(Path(path)).items()
                if t != CLOCK_TOPIC and not t.startswith(ACK_PREFIX)}
    text = timing_warning_text(Path(path).parent.name if Path(path).parent.joinpath(
        "metadata.yaml").exists() else Path(path).name,
        timing_problems(log, val, {k: _nearest_clock(log, val, v)
                                   for k, v in by_topic.items()}))
    if text:
        import warnings
        warnings.warn(BagTimingWarning(text), stacklevel=4)


def _nearest_clock(log, val, t_ns):
    """The value of the /clock sample (``log``, ``val``) logged nearest to each log time."""
    t = np.asarray(t_ns, dtype=np.int64)
    k = np.clip(np.searchsorted(log, t), 1, len(log) - 1) if len(log) > 1 else np.zeros_like(t)
    if len(log) > 1:
        k = np.where(t - log[k - 1] < log[k] - t, k - 1, k)
    s = val[k]
    return int(s) if s.ndim == 0 else s


def sim_time_ns(path):
    """The bag's log time -> sim time [ns]: None when they are the same (no /clock, or every /clock
    message logged at its own value: the project's recorder), else a function of an int or an int
    array of log times giving the value of the /clock message logged nearest to each. The plant
    publishes a tick's outputs, then its /clock; the other nodes answer within the tick: so a
    message received within half a tick of a /clock belongs to that tick (an interpolation would
    spread one tick's messages over the receive jitter and turn it into spurious jerk). A bag
    whose recorder did not keep up (messages bunched or lost) is warned of, once
    (:class:`BagTimingWarning`)."""
    file = mcap_path(path)
    log, val = _clock_samples(file)
    if not len(log) or np.array_equal(log, val):
        return None
    _check_timing(file)
    return functools.partial(_nearest_clock, log, val)


def read_messages(path, topics=None):
    """Iterate ``(topic, t_ns, msg_dict)`` over the bag (optionally only ``topics``); ``t_ns`` the
    sim time (:func:`sim_time_ns`)."""
    file = mcap_path(path)
    decoders = _Decoders(file)
    to_sim = sim_time_ns(file)
    for topic, t_ns, schema_name, data in _iter_raw(file, topics):
        yield topic, t_ns if to_sim is None else to_sim(t_ns), decoders.decode(schema_name, data)


_SCALAR_DTYPES = {
    "std_msgs/msg/Float64": ("<f8", 8),
    "std_msgs/msg/Int32": ("<i4", 4),
    "std_msgs/msg/UInt8": ("u1", 1),
    "std_msgs/msg/Bool": ("u1", 1),
}


def read_series(path, topic: str):
    """``(t_s, values)``: sim time in s and the values of ``topic`` as numpy arrays.

    Float64 / Int32 / UInt8 / Bool topics give 1-D values; Float64MultiArray gives a 2-D array
    (one row per message; every message must have the same length).
    """
    file = mcap_path(path)
    times, chunks, type_seen = [], [], None
    for _topic, t_ns, schema_name, data in _iter_raw(file, [topic]):
        if type_seen is None:
            type_seen = schema_name
            if schema_name not in _SCALAR_DTYPES and schema_name != "std_msgs/msg/Float64MultiArray":
                raise BagError(f"topic {topic!r} has type {schema_name}; read_series reads Float64, "
                               "Float64MultiArray, Int32, UInt8 and Bool topics")
        times.append(t_ns)
        chunks.append(data)
    if type_seen is None:
        names = sorted({t["name"] for t in info(path)["topics"]})
        raise BagError(f"no messages on topic {topic!r} in '{path}'; topics: "
                       + (", ".join(names) or "none"))
    to_sim = sim_time_ns(file)
    t_ns = np.asarray(times, dtype=np.int64)
    t_s = (t_ns if to_sim is None else to_sim(t_ns)) / 1e9
    if type_seen in _SCALAR_DTYPES:
        dtype, size = _SCALAR_DTYPES[type_seen]
        raw = b"".join(bytes(d[4:4 + size]) for d in chunks)
        values = np.frombuffer(raw, dtype=dtype).astype(np.float64 if dtype == "<f8" else dtype)
        if type_seen == "std_msgs/msg/Bool":
            values = values.astype(bool)
        return t_s, values
    rows = [np.asarray(cdr.deserialize(type_seen, d)["data"], dtype=np.float64) for d in chunks]
    lengths = {len(r) for r in rows}
    if len(lengths) != 1:
        raise BagError(f"topic {topic!r}: Float64MultiArray lengths vary ({sorted(lengths)}); "
                       "use read_messages")
    return t_s, np.vstack(rows) if rows else np.empty((0, 0))


def read_columns(path, topics, start_ns: int = 0) -> dict:
    """{topic: ([t_ns], [data])} of the ``data`` field of ``topics`` (Float64, String ...) in one
    pass over the bag (``read_series`` reads the bag once per topic), messages before ``start_ns``
    left out. Topics without messages are absent."""
    cols: dict = {}
    if topics:
        for topic, t_ns, msg in read_messages(path, topics=sorted(set(topics))):
            if t_ns >= start_ns:
                ts, vs = cols.setdefault(topic, ([], []))
                ts.append(t_ns)
                vs.append(msg["data"])
    return cols


def read_topics(path, topics, start_ns: int = 0) -> dict:
    """{topic: (t_s, values)} of Float64 topics (:func:`read_columns`); ``start_ns``: subtracted
    from the times (in integer ns, exactly); messages before it are left out."""
    return {k: ((np.asarray(ts, dtype=np.int64) - start_ns) / 1e9, np.asarray(vs, dtype=float))
            for k, (ts, vs) in read_columns(path, topics, start_ns).items()}


# ----------------------------------------------------------------------------------------------
# info

def _parse_qos(value):
    if isinstance(value, str):
        try:
            value = yaml.load(value, Loader=_YAML_LOADER) if value.strip() else []
        except yaml.YAMLError:
            return []
    return value if isinstance(value, list) else []


def _topic(name, type_name, count, serialization, qos, type_hash) -> dict:
    """One entry of ``info``'s topics (from metadata.yaml or from the MCAP's channels)."""
    return {"name": name, "type": type_name, "count": int(count),
            "serialization_format": serialization, "offered_qos_profiles": _parse_qos(qos),
            "type_description_hash": type_hash}


def _from_metadata(meta: dict) -> dict:
    topics = [_topic(tm.get("name", ""), tm.get("type", ""), entry.get("message_count", 0),
                     tm.get("serialization_format", "cdr"), tm.get("offered_qos_profiles", []),
                     tm.get("type_description_hash", ""))
              for entry in meta.get("topics_with_message_count") or []
              for tm in [entry.get("topic_metadata", {})]]
    count = int(meta.get("message_count", 0))
    start = int((meta.get("starting_time") or {}).get("nanoseconds_since_epoch", 0))
    duration = int((meta.get("duration") or {}).get("nanoseconds", 0))
    if count == 0 or start == _NO_START:
        start, duration = 0, 0
    return {"storage_identifier": meta.get("storage_identifier", "mcap"),
            "ros_distro": meta.get("ros_distro", "") or "",
            "version": meta.get("version"),
            "message_count": count, "start_ns": start, "end_ns": start + duration,
            "duration_ns": duration, "topics": topics}


def _from_channels(channels, schemas, counts, start, end) -> dict:
    topics = [_topic(ch.topic, sc.name if sc else "", counts.get(cid, 0), ch.message_encoding,
                     ch.metadata.get("offered_qos_profiles", ""), ch.metadata.get("topic_type_hash", ""))
              for cid, ch in sorted(channels.items()) for sc in [schemas.get(ch.schema_id)]]
    total = sum(t["count"] for t in topics)
    if total == 0:
        start = end = 0
    return {"storage_identifier": "mcap", "ros_distro": "", "version": None,
            "message_count": total, "start_ns": start, "end_ns": end, "duration_ns": end - start,
            "topics": topics}


def _scan_info(file: Path) -> dict:
    scan = _Scan(file)
    channels, schemas, counts = {}, {}, {}
    start = end = None
    for rec in scan:
        if isinstance(rec, Message):
            counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            t = rec.log_time
            start = t if start is None else min(start, t)
            end = t if end is None else max(end, t)
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        else:
            schemas[rec.id] = rec
    out = _from_channels(channels, schemas, counts, start or 0, end or 0)
    out["complete"] = scan.complete
    return out


def _agrees(a: dict, b: dict) -> bool:
    if a["message_count"] != b["message_count"]:
        return False
    ca = {t["name"]: t["count"] for t in a["topics"]}
    cb = {t["name"]: t["count"] for t in b["topics"]}
    return ca == cb


def info(path, *, _scan_only: bool = False) -> dict:
    """Bag information: files, size, storage id, distro, times, counts and topics.

    Keys: ``path``, ``files`` (relative paths), ``bag_size`` (bytes), ``storage_identifier``,
    ``ros_distro``, ``message_count``, ``start_ns``, ``end_ns``, ``duration_ns``, ``topics``
    (list of dicts: name, type, count, serialization_format, offered_qos_profiles,
    type_description_hash), ``source`` (``metadata.yaml``, ``mcap summary`` or ``mcap scan``) and
    ``complete`` (False when the MCAP has no valid summary: an interrupted recording).
    """
    p = Path(path)
    file = mcap_path(p)
    bag_dir = file.parent if p.is_file() else p
    meta = None if _scan_only else _metadata(bag_dir)
    from_meta = None
    if meta:
        try:
            from_meta = _from_metadata(meta)
        except (AttributeError, TypeError, ValueError):
            from_meta = None
    summary = None if _scan_only else _summary(file)
    if summary is not None and summary.statistics is not None:
        st = summary.statistics
        from_mcap = _from_channels(summary.channels, summary.schemas, st.channel_message_counts,
                                   st.message_start_time, st.message_end_time)
        complete, source = True, "mcap summary"
    else:
        from_mcap = _scan_info(file)
        complete, source = from_mcap.pop("complete"), "mcap scan"
    if from_meta is not None and _agrees(from_meta, from_mcap):
        result, source = from_meta, "metadata.yaml"
    else:
        result = from_mcap
        if from_meta is not None:
            result["ros_distro"] = from_meta["ros_distro"]
    result.update({
        "custom_data": _custom_data(meta, file),
        "path": str(p),
        "files": [file.name],
        "bag_size": file.stat().st_size,
        "source": source,
        "complete": complete,
    })
    return result


def _custom_data(meta, file: Path) -> dict:
    """rosbag2's ``custom_data`` map: metadata.yaml's, else the MCAP's ``rosbag2`` metadata
    record's (a bag whose metadata.yaml is lost), else {}."""
    if meta and isinstance(meta.get("custom_data"), dict):
        return {str(k): str(v) for k, v in meta["custom_data"].items()}
    try:
        with open(file, "rb") as f:
            for rec in make_reader(f).iter_metadata():
                if rec.name == "rosbag2":
                    doc = yaml.load(rec.metadata.get("serialized_metadata", ""),
                                    Loader=_YAML_LOADER) or {}
                    cd = doc.get("custom_data") if isinstance(doc, dict) else None
                    if isinstance(cd, dict):
                        return {str(k): str(v) for k, v in cd.items()}
    except (McapError, OSError, struct.error, ValueError, EOFError, yaml.YAMLError,
            AttributeError, KeyError):
        pass
    return {}


def custom_data(path) -> dict:
    """The bag's rosbag2 ``custom_data`` ({str: str}; {} when it has none)."""
    p = Path(path)
    file = mcap_path(p)
    return _custom_data(_metadata(file.parent if p.is_file() else p), file)


def _format_size(n: int) -> str:
    # rosbag2_py format_file_size: B without decimals, then KiB.. with one decimal
    size, units, i = float(n), ("B", "KiB", "MiB", "GiB", "TiB"), 0
    while size >= 1024 and i < 4:
        size /= 1024
        i += 1
    return f"{size:.0f} {units[i]}" if i == 0 else f"{size:.1f} {units[i]}"


def _format_time(ns: int) -> str:
    sec, frac = divmod(int(ns), 1_000_000_000)
    when = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc) + _dt.timedelta(seconds=sec)
    date = f"{when:%b} {when.day:2d} {when.year}"
    return f"{date} {when:%H:%M:%S}.{frac:09d} ({sec}.{frac:09d})"


def format_info(inf: dict) -> str:
    """The text ``ros2 bag info`` prints for this bag (times in UTC: sim time has no zone)."""
    pad = " " * 19
    sec, frac = divmod(int(inf["duration_ns"]), 1_000_000_000)
    lines = [""]
    files = inf.get("files") or []
    lines.append("Files:             " + (files[0] if files else ""))
    lines += [pad + f for f in files[1:]]
    lines.append(f"Bag size:          {_format_size(inf.get('bag_size', 0))}")
    lines.append(f"Storage id:        {inf.get('storage_identifier', 'mcap')}")
    lines.append(f"ROS Distro:        {inf.get('ros_distro') or 'unknown'}")
    lines.append(f"Duration:          {sec}.{frac:09d}s")
    lines.append(f"Start:             {_format_time(inf['start_ns'])}")
    lines.append(f"End:               {_format_time(inf['end_ns'])}")
    lines.append(f"Messages:          {inf['message_count']}")
    topics = inf.get("topics") or []
    rows = [f"Topic: {t['name']} | Type: {t['type']} | Count: {t['count']} | "
            f"Serialization Format: {t['serialization_format']}" for t in topics]
    lines.append("Topic information: " + (rows[0] if rows else ""))
    lines += [pad + r for r in rows[1:]]
    lines.append("Service:           0")
    lines.append("Service information: ")
    text = "\n".join(lines) + "\n"
    if not inf.get("complete", True):
        text += ("\nNote: the MCAP has no summary (recording interrupted); counts are from a scan "
                 "up to the last complete chunk.\n")
    return text
