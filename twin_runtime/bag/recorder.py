"""Record topics to a rosbag2 directory: ``metadata.yaml`` + one MCAP file, in simulated time.

    rec = Recorder("runs/trip1", topics=None)          # None: every topic added
    rec.add_topic("/aeromovel/vehicle/position", "std_msgs/msg/Float64")
    rec.write("/aeromovel/vehicle/position", Float64(data=1.0), t_ns)
    rec.close()                                          # idempotent

What is written, and why
------------------------
* The directory ``<path>/`` holds ``<dirname>_0.mcap`` and ``metadata.yaml``, as
  ``ros2 bag record -s mcap`` lays it out, so ``ros2 bag info/play``, PlotJuggler, Foxglove and the
  ``rosbags`` library open it. An existing non-empty directory is never overwritten
  (``BagExistsError``, one line).
* MCAP written by the ``mcap`` library's ``Writer``: its records, chunks, indexes and summary.
  Only the Message records of the open chunk are packed here (one ``struct.pack`` each, kept in a
  list until the chunk is handed to the Writer: ``_FastMessages``, ~0.4 us a message against the
  library's ~5 us; the same bytes, a test compares them). Profile ``ros2``; one schema per type with
  encoding ``ros2msg`` and the full definition (``twin_runtime.bag.definitions``); one channel per topic with
  message encoding ``cdr`` and the channel metadata rosbag2 writes (``offered_qos_profiles`` as a
  YAML list, ``topic_type_hash``). Messages: ``log_time = publish_time = t_ns`` (sim time, ns) and a
  per-topic ``sequence`` starting at 1.
* Chunked, **uncompressed**: rosbag2's own MCAP plugin writes uncompressed chunks by default
  (``compression: None`` in rosbag2_storage_mcap), every reader handles them, the hot path pays no
  compression cost, and a bag cut short loses nothing but the tail. Chunks are small
  (``CHUNK_SIZE`` = 64 KiB, ~1500 Float64 messages) and each one reaches the operating system as soon
  as it is complete (unbuffered ``os.write``), so a hard kill loses at most the chunk being filled
  (plus the summary and the final metadata.yaml; ``twin_runtime.bag.reader`` still reads such a bag, up to
  the last complete chunk). Chunk CRCs are on, so a torn chunk is detected, not misread.
* ``metadata.yaml`` (rosbag2 format version 9, as Jazzy writes it) is written when the recorder
  opens, again (zero counts) before the first message that follows one or more ``add_topic``
  calls, and by ``close()``; ``close()`` also stores it in the MCAP as the
  ``rosbag2`` metadata record (``serialized_metadata``), as rosbag2 does.
* Deterministic: no wall-clock time, host name or random id anywhere; the header's library string
  is fixed (``LIBRARY``). The same messages give byte-identical files.

Interruption
------------
``close()`` may be called from a SIGINT/SIGTERM handler path. If it interrupts a ``write()`` in
progress it is deferred to the end of that write. If an exception (``KeyboardInterrupt``) escaped a
``write()`` half way, the message in flight may be incomplete in the writer's memory: ``close()``
then drops the chunk being filled, ends the file with a valid footer (no summary: readers scan it)
and writes metadata.yaml from what is in the file.
"""
from __future__ import annotations

import json
import operator
import os
import re
import struct
from itertools import chain
from pathlib import Path

from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer, MessageIndex, Opcode
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from . import cdr
from . import definitions as msgdefs

__all__ = ["Recorder", "RecorderError", "BagExistsError", "check_new_bag", "remove_bag", "CHUNK_SIZE", "LIBRARY", "ROS_DISTRO",
           "METADATA_VERSION", "default_qos", "qos_profile", "metadata_yaml"]

CHUNK_SIZE = 64 * 1024
LIBRARY = "pneumatic_twins twin_runtime.bag.recorder"
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
#: rmw's "infinite" duration as Jazzy reports it for offered QoS (RMW_DURATION_INFINITE)
INFINITE = (9223372036, 854775807)
#: starting_time rosbag2 writes for a bag without messages (time_point::max)
NO_START = 9223372036854775807

_MAGIC = b"\x89MCAP0\r\n"


class RecorderError(ValueError):
    """A recorder misuse (one-line message)."""


class BagExistsError(RecorderError, FileExistsError):
    """The bag directory exists and is not empty."""


def check_new_bag(path) -> Path:
    """``Path(path)`` if a recorder may write a new bag there (it does not exist, or is an empty
    directory, names a directory, and the nearest existing directory above it is a writable
    directory), else BagExistsError / RecorderError (one line). The
    recorder's own check, also run by the launch files on ``record:=`` before any node starts."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise BagExistsError(f"bag path '{p}' exists and is not a directory")
        if any(p.iterdir()):
            raise BagExistsError(f"bag directory '{p}' already exists and is not empty;"
                                 " choose a new path or remove it first")
    if p.name in ("", ".", ".."):
        raise RecorderError(f"bag path '{path}' must name a directory")
    parent = p.parent                   # the directory that will hold the new ones
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise RecorderError(f"cannot create bag '{p}': '{parent}' is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise RecorderError(f"cannot create bag '{p}': '{parent}' is not writable")
    return p


def remove_bag(path) -> bool:
    """Delete the rosbag2 directory ``path`` (its ``metadata.yaml`` and ``*.mcap`` files).

    For ``run --overwrite``: refuses (BagExistsError, one line) a directory holding anything else,
    so that a mistyped path never deletes a user's files. Returns False when ``path`` did not exist.
    """
    path = Path(path)
    if not path.exists():
        return False
    if not path.is_dir():
        raise BagExistsError(f"bag path '{path}' exists and is not a directory")
    foreign = sorted(e.name for e in path.iterdir()
                     if not (e.is_file() and (e.name == "metadata.yaml" or e.suffix == ".mcap")))
    if foreign:
        raise BagExistsError(f"--overwrite: '{path}' is not a bag directory (it holds "
                             f"{', '.join(foreign[:3])}{' ...' if len(foreign) > 3 else ''}); "
                             "refusing to delete it")
    for e in path.iterdir():
        e.unlink()
    path.rmdir()
    return True


# ----------------------------------------------------------------------------------------------
# QoS and metadata.yaml

def qos_profile(*, reliability="reliable", durability="volatile", history="keep_last", depth=10):
    """One offered QoS profile, as a dict in rosbag2 version-9 form (string enums)."""
    if reliability not in ("reliable", "best_effort"):
        raise RecorderError(f"QoS reliability {reliability!r}: accepted 'reliable', 'best_effort'")
    if durability not in ("volatile", "transient_local"):
        raise RecorderError(f"QoS durability {durability!r}: accepted 'volatile', 'transient_local'")
    if history not in ("keep_last", "keep_all"):
        raise RecorderError(f"QoS history {history!r}: accepted 'keep_last', 'keep_all'")
    if not isinstance(depth, int) or isinstance(depth, bool) or depth < 0:
        raise RecorderError(f"QoS depth {depth!r}: accepted an int >= 0")
    sec, nsec = INFINITE
    return {
        "history": history, "depth": depth, "reliability": reliability, "durability": durability,
        "deadline": {"sec": sec, "nsec": nsec}, "lifespan": {"sec": sec, "nsec": nsec},
        "liveliness": "automatic", "liveliness_lease_duration": {"sec": sec, "nsec": nsec},
        "avoid_ros_namespace_conventions": False,
    }


def default_qos(topic: str) -> dict:
    """``/clock``: the ROS clock QoS (best effort, depth 1); anything else: plant outputs
    (reliable, volatile, depth 10)."""
    if topic == "/clock":
        return qos_profile(reliability="best_effort", depth=1)
    return qos_profile()


_PLAIN = re.compile(r"^[A-Za-z0-9_/][A-Za-z0-9_/.\-]*$")
_RESERVED = frozenset(("true", "false", "yes", "no", "on", "off", "null", "y", "n", "~"))


def _scalar(v) -> str:
    """A YAML scalar the way yaml-cpp emits it (plain when safe, else double quoted)."""
    if v is None:
        return "~"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    s = str(v)
    if s == "":
        return '""'
    if _PLAIN.match(s) and s.lower() not in _RESERVED and not re.match(r"^[-+]?[0-9.]", s):
        return s
    return json.dumps(s)


def _emit(value, indent: int, out: list):
    """Block-style YAML, yaml-cpp layout: 2-space maps, sequences indented under their key."""
    pad = " " * indent
    if isinstance(value, dict):
        for k, v in value.items():
            if isinstance(v, (dict, list)) and v:
                out.append(f"{pad}{k}:")
                _emit(v, indent + 2, out)
            elif isinstance(v, (list, dict)):
                out.append(f"{pad}{k}: {'[]' if isinstance(v, list) else '{}'}")
            else:
                out.append(f"{pad}{k}: {_scalar(v)}")
    elif isinstance(value, list):
        for item in value:
            if isinstance(item, (dict, list)) and item:
                sub: list = []
                _emit(item, indent + 2, sub)
                first = sub[0]
                out.append(f"{pad}- {first[indent + 2:]}")
                out.extend(sub[1:])
            else:
                out.append(f"{pad}- {_scalar(item)}")
    else:
        out.append(pad + _scalar(value))


def metadata_yaml(info: dict, *, top_key: bool = True) -> str:
    """metadata.yaml text for a bag-information dict (the rosbag2 ``BagMetadata`` fields)."""
    out: list = ["rosbag2_bagfile_information:"] if top_key else []
    _emit(info, 2 if top_key else 0, out)
    return "\n".join(out) + "\n"


def _bag_info(file_name: str, topics: list, start: int, end: int, custom_data=None) -> dict:
    """``topics``: list of (name, type, qos list, hash, count); ``custom_data``: {str: str} or
    None (rosbag2's ``custom_data`` map)."""
    total = sum(t[4] for t in topics)
    if total:
        starting, duration = start, end - start
    else:
        starting, duration = NO_START, 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": starting},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": {"name": name, "type": type_name, "serialization_format": "cdr",
                                "offered_qos_profiles": qos, "type_description_hash": thash},
             "message_count": count}
            for name, type_name, qos, thash, count in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name,
                   "starting_time": {"nanoseconds_since_epoch": starting},
                   "duration": {"nanoseconds": duration},
                   "message_count": total}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }


def _write_atomic(path: Path, text: str):
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8", newline="\n") as f:
        f.write(text)
    os.replace(tmp, path)


_T_END = 2 ** 64    # MCAP times are uint64 ns


def _check_time(topic, t_ns) -> int:
    """Sim time as a plain int in 0..2**64-1 (numpy integers accepted), else RecorderError."""
    try:
        t = operator.index(t_ns)
    except TypeError:
        t = None
    if t is None or not 0 <= t < _T_END:
        raise RecorderError(f"topic {topic!r}: time {t_ns!r} ns is not an int in 0..2**64-1")
    return t


# ----------------------------------------------------------------------------------------------
# the output stream

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")    # opcode, record length, channel, sequence, log, publish


class _PackedMessageIndex(MessageIndex):
    """MessageIndex whose record body is one struct.pack (the library writes 2 calls per entry)."""

    def write(self, stream):
        recs = self.records
        body = struct.pack(f"<HI{2 * len(recs)}Q", self.channel_id, 16 * len(recs),
                           *chain.from_iterable(recs))
        stream.start_record(Opcode.MESSAGE_INDEX)
        stream.write(body)
        stream.finish_record()


class _FastMessages:
    """A drop-in for ``writer.add_message`` (chunked Writer) that packs each Message record with one
    ``struct.pack`` and keeps the records of the open chunk in a list (with their index entries
    and time range) instead of the library's six ``write*`` calls, a seek back for the length and
    the statistics' and chunk builder's bookkeeping per message. :meth:`sync` hands what is
    pending to the Writer's chunk builder and statistics, exactly as ``add_message`` would have
    left them; the recorder calls it before anything else writes into the chunk (a schema, a
    channel) and before ``finish``. The same bytes, statistics and message indexes
    (``test_recorder_bag`` compares the files byte for byte), ~5x cheaper per message. It reaches
    the Writer's private chunk builder: :meth:`for_writer` returns None (use ``add_message``)
    when this mcap version lays it out otherwise."""

    @classmethod
    def for_writer(cls, writer, chunk_size):
        cb = getattr(writer, "_Writer__chunk_builder", None)
        stats = getattr(writer, "_Writer__statistics", None)
        finalize = getattr(writer, "_Writer__finalize_chunk", None)
        if (cb is None or stats is None or finalize is None
                or not hasattr(cb, "record_writer") or not hasattr(cb, "message_indices")
                or not hasattr(getattr(cb, "record_writer"), "_buffer")
                or int(Opcode.MESSAGE) != 5):
            return None
        return cls(cb, stats, finalize, chunk_size)

    def __init__(self, cb, stats, finalize, chunk_size):
        parts = []                  # the pending Message records' bytes (head, data, head, ...)
        index = {}                  # channel id -> [(log time, offset in the chunk)] pending
        # offset of the next record in the chunk builder's buffer (read at the first pending
        # one: a schema or channel may have been written there since), pending count, time range
        pos, n, t_lo, t_hi = 0, 0, _T_END, -1
        pack = _MESSAGE_HEAD.pack
        opcode = int(Opcode.MESSAGE)
        append = parts.append

        def add(channel_id, log_time, data, publish_time, sequence=0):
            nonlocal pos, n, t_lo, t_hi
            if not n:
                pos = cb.record_writer._buffer.tell()
            recs = index.get(channel_id)
            if recs is None:
                recs = index[channel_id] = []
            recs.append((log_time, pos))
            size = len(data)
            append(pack(opcode, 22 + size, channel_id, sequence, log_time, publish_time))
            append(data)
            pos += 31 + size
            n += 1
            if log_time < t_lo:
                t_lo = log_time
            if log_time > t_hi:
                t_hi = log_time
            if pos > chunk_size:
                sync()
                finalize()

        def sync():
            """The pending records into the chunk builder, its index and the statistics."""
            nonlocal n, t_lo, t_hi
            if not n:
                return
            if stats.message_count == 0 or t_lo < stats.message_start_time:
                stats.message_start_time = t_lo
            if t_hi > stats.message_end_time:
                stats.message_end_time = t_hi
            if cb.num_messages == 0 or t_lo < cb.message_start_time:
                cb.message_start_time = t_lo
            if t_hi > cb.message_end_time:
                cb.message_end_time = t_hi
            stats.message_count += n
            cb.num_messages += n
            counts = stats.channel_message_counts
            indices = cb.message_indices
            for channel_id, recs in index.items():
                counts[channel_id] += len(recs)
                have = indices.get(channel_id)
                if have:
                    have.records.extend(recs)
                else:
                    indices[channel_id] = _PackedMessageIndex(channel_id=channel_id, records=recs)
            cb.record_writer._buffer.write(b"".join(parts))
            parts.clear()
            index.clear()
            n, t_lo, t_hi = 0, _T_END, -1

        self.add, self.sync = add, sync


def _nothing():
    """The library path's sync: its add_message leaves nothing pending."""


class _FdStream:
    """Unbuffered binary file: what the mcap Writer writes reaches the OS at once (one ``os.write``
    per chunk), so a hard kill cannot lose a completed chunk in a user-space buffer."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0),
                          0o644)
        self.pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        n = len(view)
        done = 0
        while done < n:
            done += os.write(self.fd, view[done:])
        self.pos += n
        return n

    def tell(self) -> int:
        return self.pos

    def flush(self):
        pass

    def close(self):
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


# ----------------------------------------------------------------------------------------------

class Recorder:
    """Writes a rosbag2 directory (metadata.yaml + ``<dirname>_0.mcap``) of sim-time messages.

    ``path``: the bag directory (created; must not exist or be empty). ``topics``: record only these
    exact topic names (None or empty: all). ``chunk_size`` in bytes (uncompressed chunk payload).
    ``custom_data``: {str: str} stored as rosbag2's ``custom_data`` in metadata.yaml (from the
    first write on, so that a bag cut short keeps it) and in the MCAP's ``rosbag2`` metadata
    record; e.g. ``pneumatic_twins.params`` (the resolved parameters, a params YAML text) and
    ``pneumatic_twins.graph`` (``twin_runtime.bag.runinfo``). :meth:`set_custom_data` adds keys.
    """

    def __init__(self, path, topics=None, *, chunk_size: int = CHUNK_SIZE, custom_data=None):
        self.path = check_new_bag(path)
        self.filter = frozenset(topics) if topics else None
        self.file_name = f"{self.path.name}_0.mcap"
        self.file_path = self.path / self.file_name
        self.metadata_path = self.path / "metadata.yaml"
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            self._stream = _FdStream(self.file_path)
        except OSError as exc:
            raise RecorderError(f"cannot create bag '{self.path}': {exc.strerror or exc}") from None
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=CompressionType.NONE, enable_crcs=True)
        self._writer.start(profile="ros2", library=LIBRARY)
        fast = _FastMessages.for_writer(self._writer, chunk_size)
        self._add = fast.add if fast is not None else self._writer.add_message
        self._sync = fast.sync if fast is not None else _nothing
        self._schemas: dict = {}        # type name -> schema id
        self._topics: dict = {}         # topic -> [channel id, serialize, count] or None (filtered)
        self._ready: dict = {}          # the same lists, of the topics write() takes at once
        self._meta: list = []           # (topic, type, qos list, hash) in add order
        self._t_min = 2 ** 64          # no message yet: min > max
        self._t_max = -1
        self._writing = False
        self._close_pending = False
        self._torn = False
        self.closed = False
        self.dropped_after_close = 0
        self._meta_dirty = False
        self.custom_data = {}
        if custom_data:
            self.set_custom_data(custom_data, write=False)
        self._write_metadata()

    def set_custom_data(self, data, *, write: bool = True) -> None:
        """Add ``{key: text}`` to the bag's ``custom_data`` (strings only; rosbag2's map type)."""
        for k, v in dict(data).items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise RecorderError(f"custom_data {k!r}: keys and values must be strings "
                                    f"(rosbag2's custom_data is a string map), got "
                                    f"{type(v).__name__}")
            self.custom_data[k] = v
        if write and not self.closed:
            self._write_metadata()

    # ------------------------------------------------------------------------------------------
    def add_topic(self, topic: str, type_name: str, qos=None) -> bool:
        """Register ``topic`` with ROS type ``type_name`` (``std_msgs/msg/Float64``).

        ``qos``: None (``default_qos(topic)``), a dict of ``qos_profile`` keywords, or a list of
        full profile dicts. Returns False when the topic filter excludes the topic.
        """
        if self.closed:
            raise RecorderError(f"cannot add topic {topic!r}: the recorder is closed")
        if not isinstance(topic, str) or not topic.startswith("/"):
            raise RecorderError(f"topic name {topic!r} must be an absolute name starting with '/'")
        if self.filter is not None and topic not in self.filter:
            self._topics[topic] = None
            return False
        known = next((m for m in self._meta if m[0] == topic), None)
        if known is not None:
            if known[1] != type_name:
                raise RecorderError(f"topic {topic!r} already recorded as {known[1]}, not "
                                    f"{type_name}")
            return True
        try:
            serialize = cdr.serializer(type_name)
            definition = msgdefs.full_text(type_name)
        except (cdr.CdrError, KeyError) as exc:
            raise RecorderError(f"topic {topic!r}: {exc.args[0]}") from None
        if qos is None:
            profiles = [default_qos(topic)]
        elif isinstance(qos, dict):
            profiles = [qos_profile(**qos)]
        else:
            profiles = [dict(p) for p in qos]
        thash = msgdefs.TYPE_HASHES.get(type_name, "")
        self._sync()                    # the messages so far go into the chunk before the channel
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            schema_id = self._writer.register_schema(type_name, SchemaEncoding.ROS2,
                                                     definition.encode("utf-8"))
            self._schemas[type_name] = schema_id
        channel_id = self._writer.register_channel(
            topic, MessageEncoding.CDR, schema_id,
            {"offered_qos_profiles": metadata_yaml(profiles, top_key=False).rstrip("\n"),
             "topic_type_hash": thash})
        self._topics[topic] = [channel_id, serialize, 0]
        self._ready = {}                # the next write() rewrites metadata.yaml first
        self._meta.append((topic, type_name, profiles, thash))
        # the topic list survives a hard kill (counts stay zero): metadata.yaml is rewritten
        # before the next message is recorded (once for a batch of topics, not once per topic)
        self._meta_dirty = True
        return True

    # ------------------------------------------------------------------------------------------
    def write(self, topic: str, msg, t_ns: int):
        """Record ``msg`` on ``topic`` at sim time ``t_ns`` (int ns, >= 0)."""
        st = self._ready.get(topic)
        if st is None:
            return self._write_unready(topic, msg, t_ns)
        if t_ns.__class__ is not int or not 0 <= t_ns < _T_END:
            t_ns = _check_time(topic, t_ns)
        data = st[1](msg)
        seq = st[2] + 1
        self._writing = True
        try:
            self._add(st[0], t_ns, data, t_ns, seq)
        except BaseException:
            self._torn = True
            raise
        self._writing = False
        st[2] = seq
        if t_ns > self._t_max:
            self._t_max = t_ns
        if t_ns < self._t_min:
            self._t_min = t_ns
        if self._close_pending:
            self.close()

    def _write_unready(self, topic, msg, t_ns):
        """write() of a topic not in ``_ready`` (the recorded topics while the recorder is open
        and metadata.yaml lists them all): refused when filtered, unknown or after close; else the
        first message after an ``add_topic``: metadata.yaml is rewritten, then it is written."""
        if self._topics.get(topic) is None or self.closed:
            return self._write_refused(topic)
        if self._meta_dirty:
            self._meta_dirty = False
            self._write_metadata()
        self._ready = {name: st for name, st in self._topics.items() if st is not None}
        return self.write(topic, msg, t_ns)

    def _write_refused(self, topic):
        """write() of a filtered, unknown or post-close topic."""
        if topic in self._topics and self._topics[topic] is None:
            return              # filtered out
        if self.closed:
            self.dropped_after_close += 1
            return
        raise RecorderError(f"topic {topic!r} was not added to the recorder "
                            "(call add_topic first)")

    def write_serialized(self, topic: str, data: bytes, t_ns: int):
        """Record an already CDR-serialized message (header included)."""
        st = self._topics.get(topic)
        if st is None or self.closed:
            if topic not in self._topics and not self.closed:
                raise RecorderError(f"topic {topic!r} was not added to the recorder")
            return
        if t_ns.__class__ is not int or not 0 <= t_ns < _T_END:
            t_ns = _check_time(topic, t_ns)
        if self._meta_dirty:
            self._meta_dirty = False
            self._write_metadata()
        seq = st[2] + 1
        self._add(st[0], t_ns, data, t_ns, seq)
        st[2] = seq
        if t_ns > self._t_max:
            self._t_max = t_ns
        if t_ns < self._t_min:
            self._t_min = t_ns

    # ------------------------------------------------------------------------------------------
    @property
    def counts(self) -> dict:
        """Messages written so far, per recorded topic."""
        return {m[0]: self._topics[m[0]][2] for m in self._meta}

    def info(self) -> dict:
        """The bag-information dict metadata.yaml is written from (current counts)."""
        topics = [(name, type_name, qos, thash, self._topics[name][2])
                  for name, type_name, qos, thash in self._meta]
        t0, t1 = (self._t_min, self._t_max) if self._t_max >= 0 else (0, 0)
        return _bag_info(self.file_name, topics, t0, t1, self.custom_data)

    def _write_metadata(self, info=None):
        _write_atomic(self.metadata_path, metadata_yaml(info or self.info()))

    def close(self):
        """Finish the MCAP (summary, indexes) and rewrite metadata.yaml. Idempotent."""
        if self.closed:
            return
        if self._writing and not self._torn:
            self._close_pending = True        # called from a signal handler inside write()
            return
        self.closed = True
        self._ready = {}
        self._close_pending = False
        if self._torn:
            self._close_torn()
            return
        try:
            self._sync()
            info = self.info()
            self._writer.add_metadata(
                "rosbag2", {"serialized_metadata": metadata_yaml(info, top_key=False).rstrip("\n")})
            self._writer.finish()
        finally:
            self._stream.close()
        self._write_metadata(info)

    def _close_torn(self):
        """End the file after an interrupted write: drop the open chunk, add DataEnd + Footer."""
        try:
            rb = RecordBuilder()
            DataEnd(0).write(rb)
            Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(rb)
            self._stream.write(rb.end() + _MAGIC)
        finally:
            self._stream.close()
        from .reader import info as bag_info   # late import: bag imports this module
        try:
            scanned = bag_info(self.path, _scan_only=True)
        except Exception:                  # noqa: BLE001 - leave the zero-count metadata
            return
        topics = [(t["name"], t["type"], t["offered_qos_profiles"], t["type_description_hash"],
                   t["count"]) for t in scanned["topics"]]
        known = {t[0] for t in topics}
        topics += [(n, ty, q, h, 0) for n, ty, q, h in self._meta if n not in known]
        self._write_metadata(_bag_info(self.file_name, topics, scanned["start_ns"],
                                       scanned["end_ns"], self.custom_data))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
