"""Recorder -> rosbag2 directory -> read back by rosbags (independent reader) and by our reader."""
import io
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from twin_runtime import msg
from twin_runtime.bag import reader as bag
from twin_runtime.bag.recorder import BagExistsError, Recorder, RecorderError
from rosbags_helpers import plain as _plain

rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")
TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)

TOPICS = {
    "/clock": "rosgraph_msgs/msg/Clock",
    "/aeromovel/vehicle/position": "std_msgs/msg/Float64",
    "/aeromovel/chamber1/pressure": "std_msgs/msg/Float64",
    "/aeromovel/brake/active": "std_msgs/msg/Bool",
    "/aeromovel/trip/state": "std_msgs/msg/String",
    "/aeromovel/valves/mode": "std_msgs/msg/UInt8",
    "/aeromovel/blower/count": "std_msgs/msg/Int32",
    "/aeromovel/ppu/pressures": "std_msgs/msg/Float64MultiArray",
}


def _messages(n=300):
    """A deterministic interleaved stream (topic, msg, t_ns, expected plain value)."""
    out = []
    for i in range(n):
        t = i * 10_000_000 + 7                      # 10 ms sim ticks, odd ns on purpose
        sec, ns = divmod(t, 1_000_000_000)
        out.append(("/clock", msg.Clock(clock=msg.Time(sec=sec, nanosec=ns)), t,
                    {"clock": {"sec": sec, "nanosec": ns}}))
        x = 0.01 * i * i
        out.append(("/aeromovel/vehicle/position", msg.Float64(data=x), t, {"data": x}))
        p = 101325.0 + 17.5 * np.sin(i / 7.0)
        out.append(("/aeromovel/chamber1/pressure", msg.Float64(data=float(p)), t,
                    {"data": float(p)}))
        if i % 3 == 0:
            b = i % 2 == 0
            out.append(("/aeromovel/brake/active", msg.Bool(data=b), t, {"data": b}))
        if i % 50 == 0:
            s = f"leg {i // 50}: cruise Δp"
            out.append(("/aeromovel/trip/state", msg.String(data=s), t, {"data": s}))
        if i % 4 == 0:
            out.append(("/aeromovel/valves/mode", msg.UInt8(data=i % 256), t, {"data": i % 256}))
            out.append(("/aeromovel/blower/count", msg.Int32(data=-i * 1000), t,
                        {"data": -i * 1000}))
        if i % 5 == 0:
            vals = [float(i), float(i) + 0.5, -float(i)]
            dims = [msg.MultiArrayDimension(label="ppu", size=3, stride=3)]
            out.append(("/aeromovel/ppu/pressures",
                        msg.Float64MultiArray(layout=msg.MultiArrayLayout(dim=dims), data=vals), t,
                        {"layout": {"dim": [{"label": "ppu", "size": 3, "stride": 3}],
                                    "data_offset": 0}, "data": vals}))
    return out


def _record(path, stream, topics=None, chunk_size=None):
    kw = {} if chunk_size is None else {"chunk_size": chunk_size}
    rec = Recorder(path, topics=topics, **kw)
    for name, type_name in TOPICS.items():
        rec.add_topic(name, type_name)
    for topic, m, t, _ in stream:
        rec.write(topic, m, t)
    rec.close()
    return rec


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "trip"
    stream = _messages()
    _record(path, stream, chunk_size=4096)          # several chunks
    return path, stream


def test_rosbags_reads_back_every_topic_type_count_and_value(recorded):
    path, stream = recorded
    with rosbags_rosbag2.Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        got = [(c.topic, t, _plain(TS.deserialize_cdr(raw, c.msgtype)))
               for c, t, raw in reader.messages()]
        assert reader.ros_distro == "jazzy"
        assert reader.message_count == len(stream)
    assert types == TOPICS
    expected_counts = {name: sum(1 for s in stream if s[0] == name) for name in TOPICS}
    assert counts == expected_counts
    assert all(v > 0 for v in counts.values())
    assert got == [(topic, t, value) for topic, _m, t, value in stream]


def test_our_reader_matches_the_stream(recorded):
    path, stream = recorded
    assert list(bag.read_messages(path)) == [(tp, t, v) for tp, _m, t, v in stream]
    only = list(bag.read_messages(path, topics=["/aeromovel/brake/active"]))
    assert only == [(tp, t, v) for tp, _m, t, v in stream if tp == "/aeromovel/brake/active"]


def test_rosbags_sees_qos_and_type_hashes(recorded):
    path, _ = recorded
    with rosbags_rosbag2.Reader(path) as reader:
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
        digests = {c.topic: c.digest for c in reader.connections}
    clock, pos = qos["/clock"], qos["/aeromovel/vehicle/position"]
    assert (clock.reliability.name, clock.depth) == ("BEST_EFFORT", 1)
    assert (pos.reliability.name, pos.durability.name, pos.depth) == ("RELIABLE", "VOLATILE", 10)
    assert digests["/clock"] == TS.hash_rihs01("rosgraph_msgs/msg/Clock")


def test_metadata_yaml_fields_agree_with_the_mcap(recorded):
    from mcap.reader import make_reader
    path, stream = recorded
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["ros_distro"] == "jazzy"
    assert meta["relative_file_paths"] == ["trip_0.mcap"]
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["custom_data"] is None
    with open(path / "trip_0.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        header = reader.get_header()
        stats = summary.statistics
        assert header.profile == "ros2"
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        by_topic = {c.topic: stats.channel_message_counts.get(c.id, 0)
                    for c in summary.channels.values()}
        rosbag2_meta = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    assert meta["message_count"] == stats.message_count == len(stream)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time == 7
    assert meta["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    assert {e["topic_metadata"]["name"]: e["message_count"]
            for e in meta["topics_with_message_count"]} == by_topic
    for e in meta["topics_with_message_count"]:
        tm = e["topic_metadata"]
        assert tm["serialization_format"] == "cdr"
        assert tm["type"] == TOPICS[tm["name"]]
        assert isinstance(tm["offered_qos_profiles"], list)
        assert tm["offered_qos_profiles"][0]["history"] == "keep_last"
        assert tm["type_description_hash"] == TS.hash_rihs01(tm["type"])
    (f0,) = meta["files"]
    assert f0["path"] == "trip_0.mcap" and f0["message_count"] == len(stream)
    # the copy rosbag2 keeps inside the MCAP says the same
    assert len(rosbag2_meta) == 1
    inner = yaml.safe_load(rosbag2_meta[0].metadata["serialized_metadata"])
    assert inner == meta


def test_info_and_format_info(recorded):
    path, stream = recorded
    inf = bag.info(path)
    assert inf["source"] == "metadata.yaml" and inf["complete"]
    assert inf["message_count"] == len(stream)
    text = bag.format_info(inf)
    lines = text.splitlines()
    assert lines[1] == "Files:             trip_0.mcap"
    assert "Storage id:        mcap" in lines
    assert "ROS Distro:        jazzy" in lines
    assert f"Messages:          {len(stream)}" in lines
    assert "Duration:          2.990000000s" in lines      # (299 * 10 ms)
    assert "Start:             Jan  1 1970 00:00:00.000000007 (0.000000007)" in lines
    for name, type_name in TOPICS.items():
        n = sum(1 for s in stream if s[0] == name)
        assert (f"Topic: {name} | Type: {type_name} | Count: {n} | Serialization Format: cdr"
                in text)


def test_read_series(recorded):
    path, stream = recorded
    t, x = bag.read_series(path, "/aeromovel/vehicle/position")
    exp = [(tt, v["data"]) for tp, _m, tt, v in stream if tp == "/aeromovel/vehicle/position"]
    assert x.dtype == np.float64 and x.shape == (len(exp),)
    np.testing.assert_array_equal(t, np.array([e[0] for e in exp]) / 1e9)
    np.testing.assert_array_equal(x, [e[1] for e in exp])
    t2, arr = bag.read_series(path, "/aeromovel/ppu/pressures")
    assert arr.shape == (60, 3)
    np.testing.assert_array_equal(arr[:, 1], np.arange(0, 300, 5) + 0.5)
    _, b = bag.read_series(path, "/aeromovel/brake/active")
    assert b.dtype == bool and b[0] and not b[1]
    with pytest.raises(bag.BagError, match="no messages on topic '/nope'"):
        bag.read_series(path, "/nope")
    with pytest.raises(bag.BagError, match="std_msgs/msg/String"):
        bag.read_series(path, "/aeromovel/trip/state")


def test_two_recordings_are_byte_identical(tmp_path):
    stream = _messages(120)
    _record(tmp_path / "a" / "run", stream, chunk_size=2048)
    _record(tmp_path / "b" / "run", stream, chunk_size=2048)
    for name in ("run_0.mcap", "metadata.yaml"):
        a = (tmp_path / "a" / "run" / name).read_bytes()
        b = (tmp_path / "b" / "run" / name).read_bytes()
        assert a == b, name
    assert b"mcap-python" not in (tmp_path / "a" / "run" / "run_0.mcap").read_bytes()


def _record_adding_late(path, stream, chunk_size):
    """As _record, but each topic is added at its first message: its schema and channel records
    land between messages of an open chunk (as a publisher that appears during a run)."""
    rec = Recorder(path, chunk_size=chunk_size)
    for topic, m, t, _ in stream:
        if topic not in rec.counts:
            rec.add_topic(topic, TOPICS[topic])
        rec.write(topic, m, t)
    rec.close()
    return rec


@pytest.mark.parametrize("record", [_record, _record_adding_late], ids=["topics_first", "topics_late"])
def test_fast_message_path_writes_the_same_bytes_as_the_mcap_library(tmp_path, monkeypatch, record):
    """The recorder's packed Message-record path (one struct.pack per message, the open chunk's
    records pending in a list) against the mcap Writer's own add_message: the same file, byte for
    byte, over several chunks and every type, also with channels registered inside a chunk."""
    from twin_runtime.bag import recorder as recorder_mod
    stream = _messages(300)
    fast = record(tmp_path / "fast" / "run", stream, chunk_size=2048)
    assert fast._add.__name__ == "add"                  # the fast path was taken
    monkeypatch.setattr(recorder_mod._FastMessages, "for_writer",
                        classmethod(lambda cls, writer, chunk_size: None))
    lib = record(tmp_path / "lib" / "run", stream, chunk_size=2048)
    assert lib._add.__name__ == "add_message"
    for name in ("run_0.mcap", "metadata.yaml"):
        a = (tmp_path / "fast" / "run" / name).read_bytes()
        b = (tmp_path / "lib" / "run" / name).read_bytes()
        assert a == b, name


def test_refuses_to_overwrite_a_non_empty_directory(tmp_path):
    path = tmp_path / "bag"
    path.mkdir()
    Recorder(path).close()                     # empty directory: fine
    with pytest.raises(BagExistsError) as exc:
        Recorder(path)
    assert "already exists and is not empty" in str(exc.value)
    assert "\n" not in str(exc.value)
    assert (path / "bag_0.mcap").stat().st_size > 0   # untouched


def test_topic_filter_records_only_the_named_topics(tmp_path):
    stream = _messages(40)
    keep = ["/clock", "/aeromovel/ppu/pressures"]
    rec = _record(tmp_path / "f", stream, topics=keep)
    assert sorted(rec.counts) == sorted(keep)
    with rosbags_rosbag2.Reader(tmp_path / "f") as reader:
        assert sorted(c.topic for c in reader.connections) == sorted(keep)
        assert reader.message_count == sum(1 for s in stream if s[0] in keep)


def test_close_is_idempotent_and_late_writes_are_dropped(tmp_path):
    rec = Recorder(tmp_path / "c")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    rec.write("/x", msg.Float64(data=1.0), 5)
    rec.close()
    size = (tmp_path / "c" / "c_0.mcap").stat().st_size
    rec.close()
    rec.write("/x", msg.Float64(data=2.0), 6)
    assert rec.dropped_after_close == 1
    assert (tmp_path / "c" / "c_0.mcap").stat().st_size == size
    assert [v for _tp, _t, v in bag.read_messages(tmp_path / "c")] == [{"data": 1.0}]


def test_misuse_gives_one_line_errors(tmp_path):
    rec = Recorder(tmp_path / "m")
    with pytest.raises(RecorderError, match="not added"):
        rec.write("/x", msg.Float64(data=1.0), 0)
    with pytest.raises(RecorderError, match="unsupported message type"):
        rec.add_topic("/t", "geometry_msgs/msg/Twist")
    with pytest.raises(RecorderError, match="absolute name"):
        rec.add_topic("x", "std_msgs/msg/Float64")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    with pytest.raises(RecorderError, match="already recorded as std_msgs/msg/Float64"):
        rec.add_topic("/x", "std_msgs/msg/Bool")
    with pytest.raises(RecorderError, match="time -1 ns"):
        rec.write("/x", msg.Float64(data=1.0), -1)
    rec.close()


def test_metadata_at_open_has_zero_counts_and_the_topics(tmp_path):
    rec = Recorder(tmp_path / "o")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    rec.write("/x", msg.Float64(data=1.0), 5)
    meta = yaml.safe_load((tmp_path / "o" / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["message_count"] == 0 and info["relative_file_paths"] == ["o_0.mcap"]
    assert [e["topic_metadata"]["name"] for e in info["topics_with_message_count"]] == ["/x"]
    rec.close()
    meta = yaml.safe_load((tmp_path / "o" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["message_count"] == 1


# ----------------------------------------------------------------------------------------------
# interrupted recordings

def _chunk_extents(mcap_file):
    """[(end offset of chunk, messages in it)] from the finished file's chunk index."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Chunk, Message
    from mcap.stream_reader import breakup_chunk
    data = mcap_file.read_bytes()
    summary = make_reader(io.BytesIO(data)).get_summary()
    out = []
    for ci in summary.chunk_indexes:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(data[ci.chunk_start_offset + 9:])))
        n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
        out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return data, out


def test_file_cut_short_reads_up_to_the_last_complete_chunk(tmp_path):
    """Simulated kill -9: the MCAP truncated anywhere still reads, a prefix of what was written,
    holding at least every message of the chunks that lie wholly before the cut."""
    stream = _messages(200)
    full = tmp_path / "full"
    _record(full, stream, chunk_size=2048)
    data, chunks = _chunk_extents(full / "full_0.mcap")
    assert len(chunks) >= 8
    expected = [(tp, t, v) for tp, _m, t, v in stream]
    cuts = sorted({8, 30, len(data) - 1, len(data) - 30}
                  | {end + d for end, _n in chunks for d in (-1, 0, 1, 40)})
    for k, cut in enumerate(cuts):
        cut = min(cut, len(data) - 1)
        d = tmp_path / f"cut{k}"
        d.mkdir()
        (d / f"cut{k}_0.mcap").write_bytes(data[:cut])
        got = list(bag.read_messages(d))
        assert got == expected[:len(got)], cut
        must = sum(n for end, n in chunks if end <= cut)
        assert len(got) >= must, cut
        inf = bag.info(d)                     # no metadata.yaml: scanned
        assert inf["source"] == "mcap scan" and inf["message_count"] == len(got)
        assert not inf["complete"]


def test_sigkill_leaves_a_bag_readable_up_to_the_last_chunk(tmp_path):
    """A real hard kill: the child records N messages, says so, and is killed with SIGKILL."""
    n = 5000
    child = textwrap.dedent(f"""
        import sys
        from twin_runtime.bag.recorder import Recorder
        from twin_runtime.msg import Float64
        rec = Recorder(sys.argv[1], chunk_size=4096)
        rec.add_topic("/x", "std_msgs/msg/Float64")
        for i in range({n}):
            rec.write("/x", Float64(data=float(i)), i * 1000)
        print("written", flush=True)
        sys.stdin.read()
    """)
    path = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", child, str(path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "written"
    finally:
        proc.kill()
        proc.wait()
    t, x = bag.read_series(path, "/x")
    assert n - 4096 // 30 <= len(x) < n        # at most one ~4 KiB chunk (>= 30 B/message) lost
    np.testing.assert_array_equal(x, np.arange(len(x), dtype=float))
    inf = bag.info(path)                       # metadata.yaml is the zero-count one: stale
    assert inf["source"] == "mcap scan" and inf["message_count"] == len(x)
    assert not inf["complete"]
    assert "Count: %d" % len(x) in bag.format_info(inf)


def _interrupt_a_write(rec, monkeypatch):
    """A KeyboardInterrupt escaping ``rec.write`` half way (inside the record's append): the
    recorder is left with its open chunk torn."""
    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(rec, "_add", boom)
    with pytest.raises(KeyboardInterrupt):
        rec.write("/x", msg.Float64(data=400.0), 400)


def test_keyboardinterrupt_inside_write_still_closes_to_a_valid_bag(tmp_path, monkeypatch):
    """An exception escaping write() half way: close() drops the open chunk and seals the file
    with a footer, so rosbags (which needs a footer) reads it, and metadata.yaml matches."""
    rec = Recorder(tmp_path / "k", chunk_size=1024)
    rec.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(400):
        rec.write("/x", msg.Float64(data=float(i)), i)
    _interrupt_a_write(rec, monkeypatch)
    rec.close()
    rec.close()
    with rosbags_rosbag2.Reader(tmp_path / "k") as reader:
        vals = [TS.deserialize_cdr(raw, c.msgtype).data for c, _t, raw in reader.messages()]
        assert reader.message_count == len(vals)
    assert 300 < len(vals) < 400
    assert vals == [float(i) for i in range(len(vals))]
    inf = bag.info(tmp_path / "k")
    assert inf["source"] == "metadata.yaml" and inf["message_count"] == len(vals)


def test_close_requested_during_write_is_deferred(tmp_path, monkeypatch):
    """A signal handler calling close() while write() is inside the mcap writer: the close
    happens right after that write, and the message in flight is kept."""
    rec = Recorder(tmp_path / "d")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    real_add = rec._add

    def add_with_signal(*a):
        rec.close()                 # what a SIGTERM handler would do, mid-write
        assert not rec.closed
        real_add(*a)

    monkeypatch.setattr(rec, "_add", add_with_signal)
    rec.write("/x", msg.Float64(data=3.0), 1)
    assert rec.closed
    assert list(bag.read_messages(tmp_path / "d")) == [("/x", 1, {"data": 3.0})]
    assert bag.info(tmp_path / "d")["source"] == "metadata.yaml"


def test_info_falls_back_when_metadata_is_missing(recorded, tmp_path):
    path, stream = recorded
    d = tmp_path / "nometa"
    d.mkdir()
    (d / "x.mcap").write_bytes((path / "trip_0.mcap").read_bytes())
    inf = bag.info(d)
    assert inf["source"] == "mcap summary" and inf["complete"]
    assert inf["message_count"] == len(stream)
    assert {t["name"]: t["type"] for t in inf["topics"]} == TOPICS
    assert inf["topics"][0]["offered_qos_profiles"][0]["depth"] == 1
    assert inf["files"] == ["x.mcap"]
    # a .mcap path works too
    assert bag.info(d / "x.mcap")["message_count"] == len(stream)


def test_missing_bag_is_a_one_line_error(tmp_path):
    with pytest.raises(bag.BagError, match="no bag at"):
        bag.info(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(bag.BagError, match="no .mcap file"):
        list(bag.read_messages(tmp_path / "empty"))
    os.makedirs(tmp_path / "junk")
    (tmp_path / "junk" / "j.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(bag.BagError, match="not an MCAP file"):
        list(bag.read_messages(tmp_path / "junk"))


# ----------------------------------------------------------------------------------------------
# bags written by someone else

def test_our_reader_reads_a_rosbags_written_bag_with_a_foreign_type(tmp_path):
    """Field data recorded elsewhere: a rosbags-written MCAP bag (its own metadata.yaml and
    schemas) with one of our types and one we have no codec for (decoded by mcap_ros2)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    T = TS.types
    path = tmp_path / "field"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c1 = w.add_connection("/field/chamber1/pressure", "std_msgs/msg/Float64", typestore=TS)
        c2 = w.add_connection("/field/imu/accel", "geometry_msgs/msg/Vector3", typestore=TS)
        for i in range(20):
            t = 1_700_000_000_000_000_000 + i * 50_000_000
            w.write(c1, t, bytes(TS.serialize_cdr(T["std_msgs/msg/Float64"](data=1e5 + i),
                                                  "std_msgs/msg/Float64")))
            if i % 2 == 0:
                v = T["geometry_msgs/msg/Vector3"](x=float(i), y=0.5, z=-9.81)
                w.write(c2, t, bytes(TS.serialize_cdr(v, "geometry_msgs/msg/Vector3")))
    inf = bag.info(path)
    assert inf["message_count"] == 30 and inf["source"] == "metadata.yaml"
    assert {t["name"]: t["count"] for t in inf["topics"]} == {"/field/chamber1/pressure": 20,
                                                             "/field/imu/accel": 10}
    assert "Count: 20" in bag.format_info(inf)
    t, p = bag.read_series(path, "/field/chamber1/pressure")
    np.testing.assert_array_equal(p, 1e5 + np.arange(20))
    assert t[1] - t[0] == pytest.approx(0.05)
    accel = [m for tp, _t, m in bag.read_messages(path, ["/field/imu/accel"])]
    assert accel[2] == {"x": 4.0, "y": 0.5, "z": -9.81}


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_read_series_of_an_empty_bag_names_no_topic(tmp_path):
    rec = Recorder(tmp_path / "empty")
    rec.close()
    with pytest.raises(bag.BagError, match=r"no messages on topic '/x'.*; topics: none$"):
        bag.read_series(tmp_path / "empty", "/x")


def _bag(path, n=50):
    rec = Recorder(path, chunk_size=512)
    rec.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(n):
        rec.write("/x", msg.Float64(data=float(i)), i * 1_000_000)
    rec.close()
    return path


def test_format_info_notes_an_interrupted_recording_only(tmp_path):
    p = _bag(tmp_path / "b")
    complete = bag.format_info(bag.info(p))
    assert "recording interrupted" not in complete
    (mcap,) = list(p.glob("*.mcap"))
    raw = mcap.read_bytes()
    mcap.write_bytes(raw[: len(raw) // 2])          # cut short: no summary, no footer
    (p / "metadata.yaml").unlink()
    inf = bag.info(p)
    assert inf["complete"] is False
    text = bag.format_info(inf)
    assert "recording interrupted" in text and "last complete chunk" in text


def test_a_message_at_time_zero_is_recorded_and_read_back_with_its_type(tmp_path):
    """A run starts at t = 0 ns: the recorder takes it (0..2**64-1), and the CDR decoder gives the
    message's own types back (a Bool is a bool, not 0/1)."""
    from twin_runtime.bag.cdr import deserialize, serialize
    rec = Recorder(tmp_path / "b")
    rec.add_topic("/flag", "std_msgs/msg/Bool")
    rec.write("/flag", msg.Bool(data=True), np.int64(0))          # numpy times are accepted too
    rec.write_serialized("/flag", serialize("std_msgs/msg/Bool", msg.Bool(data=False)), 50_000_000)
    rec.close()
    t, v = bag.read_series(tmp_path / "b", "/flag")
    assert list(t) == [0.0, 0.05] and [bool(x) for x in v] == [True, False]
    d = deserialize("std_msgs/msg/Bool", serialize("std_msgs/msg/Bool", msg.Bool(data=True)))
    assert d == {"data": True} and type(d["data"]) is bool


def test_format_info_lists_every_file_of_a_split_bag():
    """A bag split into several files (rosbag2 --max-bag-size): each file on its own line, as
    ``ros2 bag info`` prints them."""
    inf = {"duration_ns": 2_000_000_000, "start_ns": 0, "end_ns": 2_000_000_000, "message_count": 3,
           "files": ["b_0.mcap", "b_1.mcap", "b_2.mcap"], "topics": []}
    lines = bag.format_info(inf).splitlines()
    i = lines.index("Files:             b_0.mcap")
    assert lines[i + 1:i + 3] == [" " * 19 + "b_1.mcap", " " * 19 + "b_2.mcap"]


def test_an_unchunked_mcap_of_another_writer_is_read_record_by_record(tmp_path):
    """MCAPs written without chunks (mcap Writer(use_chunking=False), as other tools may) hold
    their Message records at the top level: the reader's record scan gives every one."""
    from mcap.writer import Writer
    from twin_runtime.bag.cdr import serialize
    from twin_runtime.bag.definitions import full_text
    path = tmp_path / "u.mcap"
    with open(path, "wb") as f:
        w = Writer(f, use_chunking=False)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("std_msgs/msg/Float64", "ros2msg", full_text("std_msgs/msg/Float64").encode())
        cid = w.register_channel("/x", "cdr", sid)
        for k in range(3):
            w.add_message(cid, log_time=k * 10**8, publish_time=k * 10**8, sequence=k + 1,
                          data=serialize("std_msgs/msg/Float64", msg.Float64(data=float(k))))
        w.finish()
    t, v = bag.read_series(path, "/x")
    assert list(t) == [0.0, 0.1, 0.2] and list(v) == [0.0, 1.0, 2.0]


def test_read_columns_and_read_topics_start_at_the_message_at_exactly_start_ns(recorded):
    """read_columns(start_ns) keeps the messages at t >= start_ns (the one at exactly start_ns
    included), read_topics gives their times minus start_ns in seconds: both against rosbags'
    reader of the same bag, for a start on a message's time stamp and one a nanosecond after it."""
    path, stream = recorded
    topic = "/aeromovel/vehicle/position"
    with rosbags_rosbag2.Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        ref = [(t, TS.deserialize_cdr(raw, c.msgtype).data) for c, t, raw in reader.messages(connections=conns)]
    t_start = ref[5][0]
    for start in (t_start, t_start + 1):
        want = [(t, v) for t, v in ref if t >= start]
        ts, vs = bag.read_columns(path, [topic], start_ns=start)[topic]
        assert list(zip(ts, vs)) == want
        t_s, v = bag.read_topics(path, [topic], start_ns=start)[topic]
        assert t_s.tolist() == [(t - start) / 1e9 for t, _ in want]
        assert v.tolist() == [x for _, x in want]
    assert len(bag.read_columns(path, [topic], start_ns=t_start)[topic][0]) == len(ref) - 5


def test_bag_info_prints_the_size_in_binary_units_as_ros2_bag_info():
    """rosbag2's format_file_size: bytes without decimals, then KiB, MiB, GiB (1024 each) with
    one decimal."""
    inf = {"duration_ns": 0, "start_ns": 0, "end_ns": 0, "message_count": 0, "topics": []}
    for size, text in ((1023, "1023 B"), (1024, "1.0 KiB"), (3 * 2**20 + 2**19, "3.5 MiB"),
                       (10 * 2**30, "10.0 GiB"), (5 * 2**40, "5.0 TiB")):
        assert f"\nBag size:          {text}\n" in bag.format_info({**inf, "bag_size": size})


def test_a_wall_stamped_bag_reads_on_the_sim_clock_of_its_clock_topic(tmp_path):
    """A bag that ``ros2 bag record`` made logs the wall-clock receive time: every reader function
    gives the sim time of the bag's /clock instead (the /clock logged nearest each message), so
    read_series, read_messages and read_topics of the wall-stamped copy equal those of the bag the
    project's recorder wrote; a bag logged on the sim clock is read as it is (no mapping)."""
    from bag_copy_helpers import wall_stamped_copy
    from twin_runtime.bag.reader import read_messages, read_series, read_topics, sim_time_ns
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.msg import Clock, Float64, Time
    src = tmp_path / "sim"
    rec = Recorder(str(src))
    rec.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    rec.add_topic("/y", "std_msgs/msg/Float64")
    for k in range(1, 201):
        ns = k * 50_000_000
        rec.write("/x", Float64(data=0.5 * k), ns)              # the plant's output, then its clock
        rec.write("/clock", Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)), ns)
        if k % 3 == 0:
            rec.write("/y", Float64(data=-float(k)), ns)       # another node's answer in the tick
    rec.close()
    assert sim_time_ns(src) is None
    wall = tmp_path / "wall.mcap"
    stamps = wall_stamped_copy(src, wall)
    assert min(stamps.values()) > 10**18                       # an epoch clock, not the sim's
    to_sim = sim_time_ns(wall)
    assert to_sim is not None and to_sim(stamps[50_000_000]) == 50_000_000
    for topic in ("/x", "/y"):
        ts, vs = read_series(src, topic)
        tw, vw = read_series(wall, topic)
        assert np.array_equal(tw, ts) and np.array_equal(vw, vs)
    assert list(read_messages(wall, ["/x", "/y"])) == list(read_messages(src, ["/x", "/y"]))
    a, b = read_topics(src, ["/y"]), read_topics(wall, ["/y"])
    assert np.array_equal(a["/y"][0], b["/y"][0])


def _tick_bag(path, n=200):
    """The project's recorder: /x every 50 ms tick (the plant's output, then its /clock), /y
    every third tick (another node's answer)."""
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.msg import Clock, Float64, Time
    rec = Recorder(str(path))
    rec.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    rec.add_topic("/x", "std_msgs/msg/Float64")
    rec.add_topic("/y", "std_msgs/msg/Float64")
    for k in range(1, n + 1):
        ns = k * 50_000_000
        rec.write("/x", Float64(data=0.5 * k), ns)
        rec.write("/clock", Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)), ns)
        if k % 3 == 0:
            rec.write("/y", Float64(data=-float(k)), ns)
    rec.close()
    return path


def test_a_wall_stamped_bag_whose_recorder_fell_behind_is_warned_of_once_with_the_counts(
        tmp_path):
    """A ros2 bag record that did not keep up: of /x (one message per tick) 2 messages received
    late, with the next tick's /clock, and the /clock samples of ticks 40 and 100 not received
    (neither a multiple of 3: no /y there), and 3 /x messages dropped. By hand: each late /x
    shares the sim time of the next /x (2); the /x of a tick without its /clock goes to the
    nearest other /clock sample, the tick before or after, and shares its sim time with that
    tick's /x (2 more); /clock has 2 ticks missing; a dropped /x only leaves a gap, not counted
    (topics with changing rates have those too). read_series warns once (BagTimingWarning, one
    line naming the bag, the counts, the topic and the remedies), not again on the next reads;
    a wall-stamped copy without losses, and a good closed-loop bag with its irregular topics, are
    not warned of."""
    import warnings
    from bag_copy_helpers import wall_stamped_copy
    from twin_runtime.bag.reader import BagTimingWarning, read_series
    src = _tick_bag(tmp_path / "sim")
    tick = 50_000_000
    clean = tmp_path / "clean.mcap"
    wall_stamped_copy(src, clean, seed=5)
    lossy = tmp_path / "lossy.mcap"
    wall_stamped_copy(src, lossy, seed=5,
                      drop={("/x", k * tick) for k in (20, 60, 150)}
                      | {("/clock", k * tick) for k in (40, 100)},
                      late={("/x", k * tick) for k in (140, 170)})
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        read_series(clean, "/x")
        read_series(lossy, "/x")
        read_series(lossy, "/y")
    timing = [str(w.message) for w in seen if issubclass(w.category, BagTimingWarning)]
    assert timing == [
        "lossy.mcap: the recorder (ros2 bag record) did not keep up with the run: 4 messages at "
        "the sim time of the one before on their topic (most on /x: 4); 2 /clock ticks missing; "
        "the sim times read from it are approximate; record with the launch's record:=DIR (the "
        "project's recorder: in lockstep it loses nothing) or at a real_time_factor ros2 bag "
        "record follows (1 on one machine)"]


def test_a_good_wall_stamped_bag_with_topics_at_changing_rates_is_not_warned_of(tmp_path):
    """A topic published every tick for a while, then every fifth tick (a controller's rate
    change), recorded without losses: its gaps are no warning."""
    import warnings
    from bag_copy_helpers import wall_stamped_copy
    from twin_runtime.bag.reader import BagTimingWarning, read_series
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.msg import Clock, Float64, Time
    src = tmp_path / "sim"
    rec = Recorder(str(src))
    rec.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    rec.add_topic("/u", "std_msgs/msg/Float64")
    for k in range(1, 301):
        ns = k * 50_000_000
        if k < 100 or k % 5 == 0:
            rec.write("/u", Float64(data=float(k)), ns)
        rec.write("/clock", Clock(clock=Time(sec=ns // 10**9, nanosec=ns % 10**9)), ns)
    rec.close()
    wall = tmp_path / "wall.mcap"
    wall_stamped_copy(src, wall, seed=2)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        t, _ = read_series(wall, "/u")
    assert not [w for w in seen if issubclass(w.category, BagTimingWarning)]
    assert len(t) == 99 + 41                    # 1..99, then 100, 105 .. 300: none lost


def test_timing_problems_count_clock_ticks_missing_and_leave_bursty_topics_alone():
    """/clock every 10 ms with the samples of 30 and 60-70 ms gone: 3 ticks missing (hand count);
    /rosout, three messages at one instant (median interval 0), is no sign of loss."""
    from twin_runtime.bag.reader import timing_problems
    val = np.array([10, 20, 40, 50, 80, 90]) * 1_000_000
    out = timing_problems(val + 10**18, val, {"/rosout": np.array([5, 5, 5, 9]) * 10**6})
    assert out == {"clock_missing": 3, "shared": 0, "worst": None}


def test_an_interrupted_bag_keeps_in_metadata_yaml_the_topics_that_had_no_message_yet(
        tmp_path, monkeypatch):
    """A write() interrupted half way (the torn-file path of close()): metadata.yaml, written from
    a scan of the file, still lists every added topic, also one added late whose channel record
    was in the dropped chunk, with count 0, as the metadata written at its add_topic did (read
    with a plain YAML parser, and by rosbags)."""
    import yaml
    rec = Recorder(tmp_path / "k", chunk_size=1024)
    rec.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(400):
        rec.write("/x", msg.Float64(data=float(i)), i)
    rec.add_topic("/quiet", "std_msgs/msg/String")      # its channel in the chunk the tear drops
    _interrupt_a_write(rec, monkeypatch)
    rec.close()
    meta = yaml.safe_load((tmp_path / "k" / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    counts = {t["topic_metadata"]["name"]: (t["topic_metadata"]["type"], t["message_count"])
              for t in meta["topics_with_message_count"]}
    assert counts["/quiet"] == ("std_msgs/msg/String", 0)
    assert counts["/x"][0] == "std_msgs/msg/Float64" and 300 < counts["/x"][1] < 400
    assert meta["message_count"] == counts["/x"][1]
    with rosbags_rosbag2.Reader(tmp_path / "k") as reader:
        assert {c.topic for c in reader.connections} >= {"/x"}
        assert reader.message_count == counts["/x"][1]


def test_the_log_times_of_a_wall_stamped_bag_from_its_message_indexes_are_rosbags_times(tmp_path):
    """_log_times_by_topic (the chunks' message indexes, nothing decompressed) gives per topic
    the log times rosbags (an independent reader) reads from the messages."""
    from pathlib import Path
    from bag_copy_helpers import wall_stamped_copy
    from rosbags.highlevel import AnyReader
    from twin_runtime.bag.reader import _log_times_by_topic
    src = _tick_bag(tmp_path / "sim")
    wall = tmp_path / "w"
    wall.mkdir()
    wall_stamped_copy(src, wall / "w_0.mcap", seed=1,
                      late={("/x", k * 50_000_000) for k in (30, 31)})
    ours = _log_times_by_topic(wall / "w_0.mcap")
    with AnyReader([wall / "w_0.mcap"]) as r:
        theirs = {}
        for c, t, _ in r.messages():
            theirs.setdefault(c.topic, []).append(t)
    assert sorted(ours) == sorted(theirs)
    for topic, ts in theirs.items():
        assert ours[topic].tolist() == sorted(ts)
