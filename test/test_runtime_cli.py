"""`pneumatic-twins`: JSON summary, nodes listing, --help, recording determinism, SIGINT/SIGTERM."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from cli_helpers import run_cli
from twin_runtime import cli as cli_mod
from twin_runtime.graph import build_local, load_graph

HERE = Path(__file__).resolve().parent
DEMO = HERE / "data" / "demo.graph.yaml"
EXECUTABLES = ["aeromovel_atp", "aeromovel_brake_controller", "aeromovel_plant", "aeromovel_sensors",
               "aeromovel_trajectory_controller", "aeromovel_trip_sequencer",
               "antistall_compressor", "antistall_plant", "antistall_valve", "field_player",
               "recorder", "synoptic"]

try:
    import twin_runtime.bag.recorder  # noqa: F401
    HAVE_RECORDER = True
except ImportError:
    HAVE_RECORDER = False
needs_recorder = pytest.mark.skipif(not HAVE_RECORDER, reason="twin_runtime.bag.recorder not there yet")


def env():
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(HERE), e.get("PYTHONPATH", "")])
    return e


def cli(*args):
    """The CLI in this process (cli_helpers); the signal tests below run the executable in a
    process of its own."""
    return run_cli(*args)


@pytest.fixture
def demo_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))


def test_json_summary_is_the_last_stdout_line():
    proc = cli("run", DEMO, "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    assert summary["graph"] == "runtime_demo"
    assert summary["sim_time_s"] == 1.0                       # the graph's duration_s
    assert summary["wall_time_s"] > 0 and summary["real_time_factor"] > 0
    assert summary["bag"] is None and summary["interrupted"] is False
    # 10 ms source tick over 1 s: 100 of each; 50 ms heartbeat: 20 (+1 at construction)
    assert summary["messages"] == {"/clock": 100, "/demo/flag": 20, "/demo/scaled": 100,
                                   "/demo/status": 21, "/demo/value": 100, "/demo/vector": 100}
    # the summary hook's result is merged in: gain 3 x amplitude 2 x t = 1 s
    assert summary["demo"] == {"scaled_count": 100, "last_scaled": pytest.approx(6.0)}


def test_duration_and_set_override_change_the_run():
    proc = cli("run", DEMO, "--json", "--duration", "0.5", "--set", "demo_gain.gain=1",
               "--set", "demo_gain.limits.high=0.5")
    assert proc.returncode == 0, proc.stderr
    s = json.loads(proc.stdout.strip().splitlines()[-1])
    assert s["sim_time_s"] == 0.5 and s["messages"]["/clock"] == 50
    assert s["demo"]["last_scaled"] == 0.5                     # clipped at limits.high


def test_text_summary_without_json(demo_on_path, capsys):
    assert cli_mod.main(["run", str(DEMO), "--duration", "0.2", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "runtime_demo: ran 0.200 s sim time" in out and "/demo/scaled" in out


def test_text_summary_counts_every_message_of_every_topic(demo_on_path, capsys):
    """The text summary's ``messages (N):`` is the number of messages, the sum of its per-topic
    lines: 100 + 20 + 100 + 21 + 100 + 100 = 441 over the demo's 1 s (the JSON counts above)."""
    assert cli_mod.main(["run", str(DEMO), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    head = [ln for ln in lines if ln.startswith("messages (")]
    assert head == ["messages (441):"]
    k = lines.index(head[0])
    per_topic = [int(ln.split()[1]) for ln in lines[k + 1:k + 7]]
    assert per_topic == [100, 20, 100, 21, 100, 100] and sum(per_topic) == 441


def test_nodes_lists_every_executable():
    proc = cli("nodes")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    names = [ln.split()[0] for ln in lines]
    assert names == EXECUTABLES
    for ln in lines:
        text = ln.split(None, 1)[1]
        # a description, or (while a module is still missing) a line that says so
        assert text and (not text.startswith("(") or text.startswith("(cannot import"))


@pytest.mark.parametrize("argv", [[], ["run"], ["bag"], ["bag", "info"], ["nodes"]])
def test_help_everywhere(argv):
    proc = cli(*argv, "--help")
    assert proc.returncode == 0 and proc.stdout.startswith("usage: pneumatic-twins")


def test_callback_exception_stops_run_with_clear_error():
    proc = cli("run", DEMO, "--set", "demo_sink.fail_at_s=0.3", "--json")
    assert proc.returncode == 1
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("error: node 'demo_sink'")
    assert "/demo/scaled" in last and "RuntimeError: demo failure" in last
    assert "t = 0.3 s" in last


def test_python_api_build_and_run(demo_on_path):
    built = build_local(load_graph(str(DEMO)), log_stream=None)
    sink = built.instances["demo_sink"]
    built.run(0.05)
    # delivery order inside one tick: /demo/value reaches the sink (subscribed 2nd) after the
    # gain node (subscribed 1st) published /demo/scaled, which is queued behind it
    assert [r[1] for r in sink.received[:2]] == ["/demo/value", "/demo/scaled"]
    assert built.summary_result()["demo"]["scaled_count"] == 5


# ------------------------------------------------------------------ recording

@needs_recorder
def test_two_recorded_runs_give_identical_bags(tmp_path, demo_on_path):
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
        status = cli_mod.main(["run", str(DEMO), "--record", str(tmp_path / run / "bag"),
                               "--quiet", "--json"])
        assert status == 0
    files_a = sorted(p.name for p in (tmp_path / "a" / "bag").iterdir())
    files_b = sorted(p.name for p in (tmp_path / "b" / "bag").iterdir())
    assert files_a == files_b == ["bag_0.mcap", "metadata.yaml"]
    for name in files_a:
        assert (tmp_path / "a" / "bag" / name).read_bytes() == \
            (tmp_path / "b" / "bag" / name).read_bytes(), name


@needs_recorder
def test_record_topics_filter_and_counts(tmp_path, demo_on_path, capsys):
    bag = tmp_path / "bag"
    assert cli_mod.main(["run", str(DEMO), "--record", str(bag), "--topics", "/demo/scaled",
                         "/clock", "--json", "--duration", "0.3"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["bag"] == str(bag.resolve())
    from twin_runtime.bag.reader import info
    meta = info(str(bag))
    text = json.dumps(meta)
    assert "/demo/scaled" in text and "/clock" in text and "/demo/value" not in text
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {"/demo/scaled": 30, "/clock": 30}


@needs_recorder
def test_record_refuses_existing_bag(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "something").write_text("x")
    proc = cli("run", DEMO, "--record", bag, "--duration", "0.1")
    assert proc.returncode == 2 and proc.stderr.startswith("error: ")
    assert len(proc.stderr.strip().splitlines()) == 1


@needs_recorder
def test_overwrite_replaces_a_bag_and_refuses_any_other_directory(tmp_path):
    bag = tmp_path / "bag"
    first = cli("run", DEMO, "--record", bag, "--duration", "0.2")
    assert first.returncode == 0, first.stderr
    again = cli("run", DEMO, "--record", bag, "--duration", "0.5", "--overwrite", "--json")
    assert again.returncode == 0, again.stderr
    from rosbags.rosbag2 import Reader
    with Reader(bag) as reader:                       # the second run's bag, not the first's
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts["/demo/value"] == 50
    # a directory that holds anything but a bag is never deleted
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    proc = cli("run", DEMO, "--record", mine, "--duration", "0.1", "--overwrite")
    assert proc.returncode == 2 and "not a bag directory" in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1
    assert (mine / "notes.txt").read_text() == "keep me"
    # --overwrite alone is a user error
    proc = cli("run", DEMO, "--duration", "0.1", "--overwrite")
    assert proc.returncode == 2 and "--record" in proc.stderr


def _interrupted_run(tmp_path, sig):
    """Start a paced run, wait (blocking on its stderr, no sleeps) for a log line from inside the
    run loop, send ``sig``; return (process, stdout, bag path)."""
    bag = tmp_path / "bag"
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin_runtime.cli", "run", str(DEMO), "--record", str(bag),
         "--duration", "1000", "--rate-factor", "5", "--json",
         "--set", "demo_sink.log_every=4"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env())
    try:
        for line in proc.stderr:
            if "[demo_sink]: beat 8" in line:      # sim t = 0.4 s: well inside the run
                break
        else:
            pytest.fail(f"run ended early: {proc.wait()}")
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc, out, err, bag


@needs_recorder
@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_leaves_a_readable_bag(tmp_path, sig, code):
    proc, out, err, bag = _interrupted_run(tmp_path, sig)
    assert proc.returncode == code, err
    assert "Traceback" not in err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["interrupted"] is True
    assert 0.4 <= summary["sim_time_s"] < 1000
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        last_value = None
        n = 0
        for conn, t_ns, raw in reader.messages():
            m = store.deserialize_cdr(raw, conn.msgtype)
            n += 1
            if conn.topic == "/demo/value":
                last_value = (t_ns, m.data)
    # everything published up to the interruption is in the bag, and nothing else
    assert counts == {k: v for k, v in summary["messages"].items()}
    assert n == sum(summary["messages"].values())
    t_last, v_last = last_value
    assert v_last == pytest.approx(2.0 * t_last / 1e9)        # amplitude 2 x sim time
    assert t_last == round(summary["sim_time_s"] * 1e9)


def test_topics_without_record_is_a_user_error():
    proc = cli("run", DEMO, "--topics", "/clock", "--duration", "0.1")
    assert proc.returncode == 2 and "--record" in proc.stderr


def test_progress_bar_draws_and_clears():
    import io
    from twin_runtime.progress import ProgressBar
    buf = io.StringIO()
    bar = ProgressBar(10 * 10**9, buf, delay_s=0.0, interval_s=0.0)
    bar.update(5 * 10**9)
    assert "50.0%" in buf.getvalue() and "sim      5.00 / 10.00 s" in buf.getvalue()
    log = bar.stream(buf)
    log.write("[WARN] something\n")                    # clears the bar before a log line
    assert buf.getvalue().endswith("\r\033[K[WARN] something\n")
    bar.finish()
    bar.update(6 * 10**9)                              # disabled after finish
    assert "60.0%" not in buf.getvalue()
    quiet = io.StringIO()
    slow = ProgressBar(10**9, quiet, delay_s=3600.0)   # short runs show nothing
    slow.update(5 * 10**8)
    assert quiet.getvalue() == ""


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_known_graphs_are_the_shipped_graph_files_sorted():
    from twin_runtime.graph import known_graphs
    names = known_graphs()
    assert names == sorted(names)
    assert {"aeromovel", "aeromovel_closed_loop", "antistall"} <= set(names)
