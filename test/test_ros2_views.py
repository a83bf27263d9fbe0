"""The synoptic view under a real ROS 2 (Jazzy): `ros2 run pneumatic_twins synoptic` subscribes to a
launched twin's topics and serves them to the page's WebSocket with their sim times, and takes the
line geometry from the twin's params file (its /** section), as every node of the graph does.

Skipped (one reason line) when rclpy, the ros2 command or the built package is missing."""
import json
import socket
import time
import urllib.request

import pytest

import ros_helpers as h
from ros_helpers import daemon_stopped  # noqa: F401 - the module fixture

h.require_ros()
pytest.importorskip("websockets")


def _free_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _page_data(port, timeout_s=90.0, until=lambda cfg, samples: True):
    """(config, samples) from the page's WebSocket once ``until`` holds (polled)."""
    from websockets.sync.client import connect
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        try:
            with connect(f"ws://127.0.0.1:{port}/ws") as ws:
                cfg = json.loads(ws.recv(timeout=10))
                samples = json.loads(ws.recv(timeout=10))["samples"]
                last = (cfg, samples)
                if until(cfg, samples):
                    return last
        except (OSError, TimeoutError):
            pass
        time.sleep(1.0)
    raise AssertionError(f"the synoptic page's data not as expected within {timeout_s} s: {last}")


def test_ros2_run_synoptic_takes_the_line_from_the_params_file(tmp_path):
    from ament_index_python.packages import get_package_share_directory
    share = get_package_share_directory("pneumatic_twins")
    port = _free_port()
    with h.running(["ros2", "run", "pneumatic_twins", "synoptic", "--ros-args", "-p",
                    "twin:=aeromovel", "-p", f"port:={port}", "-p", "use_sim_time:=true",
                    "--params-file", f"{share}/config/porto_alegre.yaml"], tmp_path / "syn.log"):
        cfg, _samples = _page_data(port)
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10) as r:
            assert b"synoptic.js" in r.read()
    assert cfg["twin"] == "aeromovel" and cfg["mode"] == "live"
    assert cfg["geometry"]["ppu_m"] == 490.75 and cfg["geometry"]["va2_m"] == 835.75
    assert cfg["roles"]["position"] == "/aeromovel/vehicle/position"


def test_ros2_run_synoptic_serves_a_launched_twins_topics_in_sim_time(tmp_path):
    port = _free_port()
    with h.running(["ros2", "launch", "pneumatic_twins", "antistall.launch.py"],
                   tmp_path / "launch.log"), \
            h.running(["ros2", "run", "pneumatic_twins", "synoptic", "--ros-args", "-p",
                       "twin:=antistall", "-p", f"port:={port}", "-p", "use_sim_time:=true"],
                      tmp_path / "syn.log"):
        cfg, samples = _page_data(
            port, until=lambda c, s: "rod" in s and len(s["rod"][0]) > 100 and "p2" in s)
    assert cfg["twin"] == "antistall"
    t, y = samples["rod"]
    # stamped by the node's clock (/clock) when they arrive: in order, within a tick (0.01 s) of
    # the plant's ticks (the synoptic is no lockstep participant: it never holds the twin up)
    assert t == sorted(t)
    steps = [round(b - a, 6) for a, b in zip(t, t[1:])]
    assert max(steps) <= 0.02 + 1e-9, max(steps)
    assert (t[-1] - t[0]) / (len(t) - 1) == pytest.approx(0.01, rel=0.05)   # none lost
    assert all(isinstance(v, float) for v in y)
    # p2*: the compressor profile's levels (5 bar, then down to 3 and up to 6: config/antistall.yaml)
    p2 = samples["p2"][1]
    assert 2.9e5 <= min(p2) and max(p2) <= 6.1e5
