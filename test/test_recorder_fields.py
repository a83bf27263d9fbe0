"""Each field the recorder writes, read back with the mcap library's own readers (indexed and
streaming) and with rosbags, and compared with what was written (issue 11 item 2): log_time and
publish_time, the per-channel sequence, channel and schema records (topic, encodings, schema text,
QoS and type-hash metadata), the chunk and message indexes, the statistics, metadata.yaml's message
counts, starting_time and duration, the per-topic counts; plus a bag of a real Aeromovel run whose
per-topic counts and times are compared with the messages the graph published."""
import os
from collections import Counter, defaultdict

import pytest
import yaml

from test_recorder_bag import TOPICS, _messages, _record

from twin_runtime.bag.definitions import full_text
from twin_runtime.msg import type_name
from twin_runtime.bag.recorder import Recorder, default_qos

mcap_reader = pytest.importorskip("mcap.reader")
mcap_stream = pytest.importorskip("mcap.stream_reader")
mcap_records = pytest.importorskip("mcap.records")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("fields") / "run"
    stream = _messages(200)
    _record(path, stream, chunk_size=2048)
    return path, stream


def _mcap(path):
    (f,) = [p for p in os.listdir(path) if p.endswith(".mcap")]
    return path / f


def test_log_time_publish_time_and_sequence_of_every_message(bag):
    path, stream = bag
    with open(_mcap(path), "rb") as f:
        got = [(ch.topic, m.log_time, m.publish_time, m.sequence, m.data)
               for _s, ch, m in mcap_reader.make_reader(f).iter_messages(log_time_order=False)]
    assert len(got) == len(stream)
    seq = Counter()
    for (topic, log_t, pub_t, sq, data), (s_topic, _m, t, _v) in zip(got, stream):
        seq[topic] += 1
        assert (topic, log_t, pub_t, sq) == (s_topic, t, t, seq[topic])
        assert data[:4] == b"\x00\x01\x00\x00"           # CDR little-endian encapsulation header
    # rosbags sees the same times, in the same order
    with rosbags_rosbag2.Reader(path) as r:
        assert [(c.topic, t) for c, t, _raw in r.messages()] == [(g[0], g[1]) for g in got]


def test_streaming_and_indexed_mcap_readers_agree_record_by_record(bag):
    """The indexed reader goes through the summary (chunk indexes, message indexes); the stream
    reader reads every record in file order: both must give the same messages, and the summary's
    records must describe the chunks that are there."""
    path, stream = bag
    with open(_mcap(path), "rb") as f:
        indexed = [(ch.id, m.log_time, m.sequence, bytes(m.data))
                   for _s, ch, m in mcap_reader.make_reader(f).iter_messages(log_time_order=True)]
        f.seek(0)
        summary = mcap_reader.make_reader(f).get_summary()
    R = mcap_records
    chunks, streamed, msg_index = [], [], defaultdict(int)
    with open(_mcap(path), "rb") as f:
        records = list(mcap_stream.StreamReader(f, skip_magic=False, emit_chunks=False).records)
    kinds = Counter(type(r).__name__ for r in records)
    with open(_mcap(path), "rb") as f:
        for r in mcap_stream.StreamReader(f, emit_chunks=True).records:
            if isinstance(r, R.Chunk):
                chunks.append(r)
            elif isinstance(r, R.MessageIndex):
                msg_index[r.channel_id] += len(r.records)
    for r in records:
        if isinstance(r, R.Message):
            streamed.append((r.channel_id, r.log_time, r.sequence, bytes(r.data)))
    assert sorted(streamed) == sorted(indexed) and len(streamed) == len(stream)
    assert kinds["Header"] == 1 and kinds["Footer"] == 1 and kinds["Statistics"] == 1
    assert len(chunks) > 3 and len(summary.chunk_indexes) == len(chunks)
    for ci, ch in zip(summary.chunk_indexes, chunks):
        assert (ci.message_start_time, ci.message_end_time) == (ch.message_start_time,
                                                                ch.message_end_time)
        assert ci.compression == ch.compression and ci.uncompressed_size == ch.uncompressed_size
    stats = summary.statistics
    assert stats.chunk_count == len(chunks)
    assert stats.channel_count == len(TOPICS) and stats.schema_count == len(set(TOPICS.values()))
    assert dict(msg_index) == dict(stats.channel_message_counts)
    assert sum(stats.channel_message_counts.values()) == stats.message_count == len(stream)


def test_channel_and_schema_records(bag):
    path, _ = bag
    with open(_mcap(path), "rb") as f:
        summary = mcap_reader.make_reader(f).get_summary()
    topics = {c.topic: c for c in summary.channels.values()}
    assert set(topics) == set(TOPICS)
    for topic, ch in topics.items():
        sch = summary.schemas[ch.schema_id]
        assert ch.message_encoding == "cdr" and sch.encoding == "ros2msg"
        assert sch.name == TOPICS[topic]
        assert sch.data.decode() == full_text(TOPICS[topic])
        # rosbags parses the schema text to the same fields as its own Jazzy type store
        parsed = rosbags_typesys.get_types_from_msg(sch.data.decode(), sch.name)
        assert parsed[sch.name] == TS.fielddefs[sch.name]
        assert ch.metadata["topic_type_hash"] == TS.hash_rihs01(TOPICS[topic])
        qos = yaml.safe_load(ch.metadata["offered_qos_profiles"])
        assert qos == [default_qos(topic)]
    # one schema record per type, shared by the channels of that type
    assert len(summary.schemas) == len(set(TOPICS.values()))


def test_metadata_yaml_counts_and_times_agree_with_mcap_and_rosbags(bag):
    path, stream = bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    times = [t for _tp, _m, t, _v in stream]
    counts = Counter(tp for tp, *_ in stream)
    assert meta["message_count"] == len(stream)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert meta["duration"]["nanoseconds"] == max(times) - min(times)
    assert {e["topic_metadata"]["name"]: e["message_count"]
            for e in meta["topics_with_message_count"]} == counts
    (f0,) = meta["files"]
    assert f0["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert f0["duration"]["nanoseconds"] == max(times) - min(times)
    with rosbags_rosbag2.Reader(path) as r:
        assert r.start_time == min(times)
        assert r.end_time == max(times) + 1          # rosbags: end exclusive
        assert r.message_count == len(stream)
        assert {c.topic: c.msgcount for c in r.connections} == counts


def test_a_recorded_aeromovel_run_has_every_published_message(tmp_path):
    """The recorder on a real graph run: per-topic counts, first and last times equal what the
    graph published, read back by rosbags."""
    from twin_runtime.graph import build_local
    b = build_local(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                 "config", "aeromovel.graph.yaml"), log_stream=open(os.devnull, "w"))
    seen = defaultdict(list)
    rec = Recorder(tmp_path / "trip")

    def listen(topic, msg, t_ns):
        if topic not in rec.counts:
            rec.add_topic(topic, type_name(msg))
        rec.write(topic, msg, t_ns)
        seen[topic].append(t_ns)
    b.graph.add_listener(listen)
    b.run(3.0)
    rec.close()
    with rosbags_rosbag2.Reader(tmp_path / "trip") as r:
        got = defaultdict(list)
        for c, t, _raw in r.messages():
            got[c.topic].append(t)
    assert dict(got) == dict(seen)
    meta = yaml.safe_load((tmp_path / "trip" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == sum(len(v) for v in seen.values())
