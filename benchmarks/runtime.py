"""Benchmark of the embedded runtime and the recorder (run on demand; not a test).

    python benchmarks/runtime.py [--messages N] [--repeats R] [--json-only]

Measures, in one process:

* ``deliveries_per_s``: Float64 messages delivered per wall second through the local executor, one
  publisher fanning out to one subscriber (a 1 ms timer publishing ``--per-callback`` messages per
  callback);
* ``timer_callbacks_per_s``: timer callbacks per wall second (``--timers`` timers with trivial
  callbacks, periods 1..k ms);
* ``recorder_vs_raw_mcap``: Recorder throughput (serialization + sequence numbers + mcap Writer +
  summary and metadata.yaml) as a ratio to the ``mcap`` Writer alone writing the same messages already
  serialized to CDR, with the same writer settings, in the same run (goal >= 0.8). Recorder and raw
  runs alternate, ``--repeats`` pairs; the figure is the median over the pairs of the ratio of
  process CPU times (which other processes on a shared machine inflate far less than wall time);
  best-of-each ratios on CPU and wall time are reported too;
* ``deliveries_per_s_recording``: the fan-out of the first item with every message also recorded.

Wall-clock rates are best of 3 (deliveries, timers); each also has a ``*_per_cpu_s`` twin computed
from process CPU time, the steadier figure on a machine shared with other work.

The last line of stdout is one JSON object with those keys and the settings, machine and versions.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("PNEUMATIC_TWINS_PURE_MSGS", "1")

import mcap  # noqa: E402
import numpy as np  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from twin_runtime.bag import cdr  # noqa: E402
from twin_runtime.bag import definitions as msgdefs
from twin_runtime.backends.local import LocalGraph  # noqa: E402
from twin_runtime.msg import Float64, type_name  # noqa: E402
from twin_runtime.bag.recorder import CHUNK_SIZE, LIBRARY, Recorder, default_qos, metadata_yaml  # noqa: E402


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


# ----------------------------------------------------------------------------------------------
def bench_deliveries(per_callback: int, callbacks: int, recorder_dir=None):
    """(deliveries, wall s): one timer publishing ``per_callback`` Float64 per 1 ms tick."""
    g = LocalGraph(log_stream=None)
    pub_node = g.create_node("talker")
    sub_node = g.create_node("listener")
    pub = pub_node.create_publisher(Float64, "/bench/value", 10)
    received = [0]

    def on_msg(m, _r=received):
        _r[0] += 1

    sub_node.create_subscription(Float64, "/bench/value", on_msg, 10)
    msgs = [Float64(data=float(i)) for i in range(per_callback)]
    publish = pub.publish

    def tick():
        for m in msgs:
            publish(m)

    pub_node.create_timer(0.001, tick)
    rec = None
    if recorder_dir is not None:
        rec = Recorder(recorder_dir)
        g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    t0, c0 = time.perf_counter(), time.process_time()
    g.run(until_ns=callbacks * 1_000_000)
    if rec is not None:
        rec.close()
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    assert received[0] == per_callback * callbacks, received[0]
    return received[0], wall, cpu


def bench_timers(n_timers: int, sim_s: float):
    """(timer callbacks, wall s) for ``n_timers`` timers of periods 1..n ms, trivial callbacks."""
    g = LocalGraph(log_stream=None)
    node = g.create_node("timers")
    count = [0]

    def cb(_c=count):
        _c[0] += 1

    for k in range(n_timers):
        node.create_timer(0.001 * (k + 1), cb)
    t0, c0 = time.perf_counter(), time.process_time()
    g.run(until_ns=int(sim_s * 1e9))
    return count[0], time.perf_counter() - t0, time.process_time() - c0


# ----------------------------------------------------------------------------------------------
TOPICS = [("/clock", "rosgraph_msgs/msg/Clock")] + [
    (f"/bench/signal{i}", "std_msgs/msg/Float64") for i in range(7)]


def _stream(n_messages: int):
    """An interleaved plant-like stream: per 1 ms tick, /clock then 7 Float64 topics."""
    from twin_runtime.msg import Clock, Time
    out = []
    per_tick = len(TOPICS)
    for i in range(n_messages // per_tick):
        t = (i + 1) * 1_000_000
        sec, ns = divmod(t, 1_000_000_000)
        out.append((TOPICS[0][0], Clock(clock=Time(sec=sec, nanosec=ns)), t))
        for k in range(1, per_tick):
            out.append((TOPICS[k][0], Float64(data=101325.0 + 0.5 * i + k), t))
    return out


def run_recorder(path: Path, stream):
    """(wall s, CPU s) of recording ``stream`` from Recorder() to close()."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = Recorder(path)
    for name, type_name_ in TOPICS:
        rec.add_topic(name, type_name_)
    write = rec.write
    for topic, m, t in stream:
        write(topic, m, t)
    rec.close()
    return time.perf_counter() - t0, time.process_time() - c0


def run_raw(path: Path, serialized):
    """(wall s, CPU s) of the mcap Writer alone: same settings, schemas, channels, serialized CDR."""
    t0, c0 = time.perf_counter(), time.process_time()
    path.mkdir()
    with open(path / "raw.mcap", "wb") as f:
        w = Writer(f, chunk_size=CHUNK_SIZE, compression=CompressionType.NONE, enable_crcs=True)
        w.start(profile="ros2", library=LIBRARY)
        ids = {}
        schemas = {}
        for name, type_name_ in TOPICS:
            if type_name_ not in schemas:
                schemas[type_name_] = w.register_schema(
                    type_name_, "ros2msg", msgdefs.full_text(type_name_).encode())
            ids[name] = w.register_channel(name, "cdr", schemas[type_name_], {
                "offered_qos_profiles": metadata_yaml([default_qos(name)], top_key=False),
                "topic_type_hash": msgdefs.TYPE_HASHES[type_name_]})
        add = w.add_message
        seq = dict.fromkeys(ids, 0)
        for topic, data, t in serialized:
            s = seq[topic] + 1
            seq[topic] = s
            add(ids[topic], t, data, t, s)
        w.finish()
    return time.perf_counter() - t0, time.process_time() - c0


def bench_recorder(n_messages: int, repeats: int, tmp: Path):
    stream = _stream(n_messages)
    types = dict(TOPICS)
    serialized = [(tp, cdr.serialize(types[tp], m), t) for tp, m, t in stream]
    rec_wall, raw_wall, rec_cpu, raw_cpu = [], [], [], []
    for r in range(repeats):
        a, b = tmp / f"rec{r}", tmp / f"raw{r}"
        wall, cpu = run_recorder(a, stream)
        rec_wall.append(wall)
        rec_cpu.append(cpu)
        wall, cpu = run_raw(b, serialized)
        raw_wall.append(wall)
        raw_cpu.append(cpu)
        shutil.rmtree(a)
        shutil.rmtree(b)
    return {
        # CPU time of this (single-threaded) process: what other processes on a shared machine
        # do not inflate; the wall-clock figures are reported beside it
        # pairs run back to back see the same machine state: the median of their ratios is the
        # steadiest figure (best-of-each can pair a lucky run of one with an average run of the
        # other); best-of-each on CPU and on wall time are reported beside it
        "recorder_vs_raw_mcap": statistics.median(
            raw / rec for raw, rec in zip(raw_cpu, rec_cpu)),
        "recorder_vs_raw_mcap_best_cpu": min(raw_cpu) / min(rec_cpu),
        "recorder_vs_raw_mcap_best_wall": min(raw_wall) / min(rec_wall),
        "recorder_messages_per_cpu_s": len(stream) / min(rec_cpu),
        "raw_mcap_messages_per_cpu_s": len(stream) / min(raw_cpu),
        "recorder_messages_per_s": len(stream) / min(rec_wall),
        "raw_mcap_messages_per_s": len(stream) / min(raw_wall),
        "recorder_messages": len(stream),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--messages", type=int, default=100_000,
                    help="messages per recorder run (default 100000)")
    ap.add_argument("--repeats", type=int, default=9, help="recorder/raw pairs (default 9)")
    ap.add_argument("--per-callback", type=int, default=1000,
                    help="messages published per timer callback in the fan-out (default 1000)")
    ap.add_argument("--callbacks", type=int, default=300,
                    help="timer callbacks of the fan-out run (default 300)")
    ap.add_argument("--timers", type=int, default=10, help="timers in the timer run (default 10)")
    ap.add_argument("--timer-sim-s", type=float, default=20.0,
                    help="sim seconds of the timer run (default 20)")
    ap.add_argument("--json-only", action="store_true", help="print only the JSON line")
    args = ap.parse_args(argv)
    for name in ("messages", "repeats", "per_callback", "callbacks", "timers"):
        if getattr(args, name) <= 0:
            ap.error(f"--{name.replace('_', '-')} must be > 0")
    if not args.timer_sim_s > 0:
        ap.error("--timer-sim-s must be > 0")

    say = (lambda *a: None) if args.json_only else (lambda *a: print(*a, flush=True))
    result = {}
    tmp = Path(tempfile.mkdtemp(prefix="pt-bench-"))
    try:
        runs = [bench_deliveries(args.per_callback, args.callbacks) for _ in range(3)]
        n = runs[0][0]
        result["deliveries_per_s"] = n / min(r[1] for r in runs)
        result["deliveries_per_cpu_s"] = n / min(r[2] for r in runs)
        say(f"deliveries:       {result['deliveries_per_s']:12,.0f} /s  "
            f"({result['deliveries_per_cpu_s']:,.0f} /CPU-s; Float64, 1 publisher -> 1 subscriber, "
            f"{args.per_callback} per callback)")

        runs = [bench_timers(args.timers, args.timer_sim_s) for _ in range(3)]
        n = runs[0][0]
        result["timer_callbacks_per_s"] = n / min(r[1] for r in runs)
        result["timer_callbacks_per_cpu_s"] = n / min(r[2] for r in runs)
        say(f"timer callbacks:  {result['timer_callbacks_per_s']:12,.0f} /s  "
            f"({result['timer_callbacks_per_cpu_s']:,.0f} /CPU-s; {args.timers} timers)")

        rec = bench_recorder(args.messages, args.repeats, tmp)
        result.update(rec)
        say(f"recorder:         {rec['recorder_messages_per_cpu_s']:12,.0f} msg/CPU-s "
            f"({rec['recorder_messages_per_s']:,.0f} msg/s wall)")
        say(f"raw mcap Writer:  {rec['raw_mcap_messages_per_cpu_s']:12,.0f} msg/CPU-s "
            f"({rec['raw_mcap_messages_per_s']:,.0f} msg/s wall)")
        say(f"recorder / raw:   {rec['recorder_vs_raw_mcap']:12.3f}  (median of {args.repeats} "
            f"pairs, CPU time; best of each: CPU {rec['recorder_vs_raw_mcap_best_cpu']:.3f}, wall "
            f"{rec['recorder_vs_raw_mcap_best_wall']:.3f}; goal >= 0.8)")

        runs = [bench_deliveries(args.per_callback, max(1, args.callbacks // 3),
                                 recorder_dir=tmp / f"deliv{k}") for k in range(3)]
        n = runs[0][0]
        result["deliveries_per_s_recording"] = n / min(r[1] for r in runs)
        result["deliveries_per_cpu_s_recording"] = n / min(r[2] for r in runs)
        say(f"deliveries+rec:   {result['deliveries_per_s_recording']:12,.0f} /s  "
            f"({result['deliveries_per_cpu_s_recording']:,.0f} /CPU-s; every message also "
            "recorded)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    result.update({
        "settings": {"messages": args.messages, "repeats": args.repeats,
                     "per_callback": args.per_callback, "callbacks": args.callbacks,
                     "timers": args.timers, "timer_sim_s": args.timer_sim_s,
                     "chunk_size": CHUNK_SIZE, "compression": "none"},
        "machine": {"nproc": os.cpu_count(), "cpu": _cpu_model(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "mcap": getattr(mcap, "__version__", None) or _dist_version("mcap"),
                    "platform": platform.platform()},
        "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    })
    print(json.dumps(result, sort_keys=True))
    return 0


def _dist_version(name):
    try:
        from importlib.metadata import version
        return version(name)
    except Exception:  # noqa: BLE001
        return None


if __name__ == "__main__":
    sys.exit(main())
