"""Make a bag cut short whole again: ``pneumatic-twins bag recover BAG`` (what ``mcap recover`` does).

A recording killed hard (``kill -9``, a power cut) leaves an MCAP without summary and footer: the
project's reader still reads it (it scans record by record up to the last complete chunk,
``twin_runtime.bag.reader``), ``rosbags`` and ``ros2 bag info`` do not ("File end magic is
invalid"). :func:`recover` reads every complete record of the file (schemas, channels, messages;
a torn or CRC-failing chunk ends the readable part) and writes a **new complete MCAP** with the
``mcap`` library's Writer (chunked, uncompressed, CRCs, summary, message indexes, footer, the
``rosbag2`` metadata record), then replaces the old file with it (``keep_original``: the old one is
kept as ``<file>.orig``) and rewrites ``metadata.yaml`` from what was recovered (message counts,
start and duration; the topics' QoS and type hashes from the channels; ``custom_data`` kept from
the old metadata.yaml, or from the MCAP's own metadata record).
"""
from __future__ import annotations

import os
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from twin_spec.errors import ParameterError

from . import reader as _reader
from .recorder import CHUNK_SIZE, LIBRARY, _bag_info, _write_atomic, metadata_yaml

__all__ = ["recover", "RecoverError"]


class RecoverError(ParameterError):
    """A bag that cannot be recovered (one line, exit status 2)."""


def recover(bag, *, keep_original: bool = False) -> dict:
    """Rewrite the MCAP of ``bag`` (a directory or an .mcap file) as a complete file; see the
    module docstring. Returns ``{"bag", "file", "recovered": bool, "messages", "topics",
    "start_ns", "end_ns", "dropped_bytes", "original"}`` (``recovered`` False: the file was
    complete already and is left as it is)."""
    p = Path(bag)
    try:
        file = _reader.mcap_path(p)
    except _reader.BagError as exc:
        raise RecoverError(str(exc)) from None
    bag_dir = file.parent if p.is_file() else p
    size = file.stat().st_size
    if _reader._summary(file) is not None:
        inf = _reader.info(p)
        return {"bag": str(p), "file": str(file), "recovered": False,
                "messages": inf["message_count"], "topics": len(inf["topics"]),
                "start_ns": inf["start_ns"], "end_ns": inf["end_ns"], "dropped_bytes": 0,
                "original": None}
    old_custom = _reader.custom_data(p)
    scan = _reader._Scan(file)
    tmp = file.with_name(file.name + ".recovering")
    schemas, channels = {}, {}          # old id -> new id
    chan_meta = {}                      # new channel id -> (topic, type, metadata)
    schema_names = {}
    counts, t0, t1 = {}, None, None
    with open(tmp, "wb") as out:
        w = Writer(out, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE, enable_crcs=True)
        w.start(profile="ros2", library=LIBRARY)
        try:
            for rec in scan:
                if isinstance(rec, Schema):
                    if rec.id not in schemas:
                        schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                        schema_names[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    if rec.id not in channels:
                        cid = w.register_channel(rec.topic, rec.message_encoding,
                                                 schemas.get(rec.schema_id, 0),
                                                 dict(rec.metadata))
                        channels[rec.id] = cid
                        chan_meta[cid] = (rec.topic, schema_names.get(rec.schema_id, ""),
                                          dict(rec.metadata))
                        counts[cid] = 0
                elif isinstance(rec, Message):
                    cid = channels.get(rec.channel_id)
                    if cid is None:
                        continue
                    w.add_message(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
                    counts[cid] += 1
                    t0 = rec.log_time if t0 is None else min(t0, rec.log_time)
                    t1 = rec.log_time if t1 is None else max(t1, rec.log_time)
        except _reader.BagError as exc:
            out.close()
            os.remove(tmp)
            raise RecoverError(str(exc)) from None
        topics = [(topic, type_name, _reader._parse_qos(meta.get("offered_qos_profiles", "")),
                   meta.get("topic_type_hash", ""), counts[cid])
                  for cid, (topic, type_name, meta) in chan_meta.items()]
        info = _bag_info(file.name, topics, t0 or 0, t1 or 0, old_custom or None)
        w.add_metadata("rosbag2",
                       {"serialized_metadata": metadata_yaml(info, top_key=False).rstrip("\n")})
        w.finish()
    original = None
    if keep_original:
        original = file.with_name(file.name + ".orig")
        os.replace(file, original)
    os.replace(tmp, file)
    _write_atomic(bag_dir / "metadata.yaml", metadata_yaml(info))
    dropped = size - (scan.stopped_at or size) if scan.stopped_at is not None else 0
    return {"bag": str(p), "file": str(file), "recovered": True, "messages": sum(counts.values()),
            "topics": len(topics), "start_ns": t0 or 0, "end_ns": t1 or 0,
            "dropped_bytes": int(dropped), "original": None if original is None else str(original)}
