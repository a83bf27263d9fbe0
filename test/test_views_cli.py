"""The views' commands as a user runs them: `view GRAPH` runs and serves the page, `view BAG` serves
a bag until SIGINT (exit 130), a port in use or a directory that is no bag is one line and exit 2,
and the page and its files come over HTTP from 127.0.0.1."""
import json
import re
import signal
import socket
import subprocess
import sys
import urllib.request

import pytest

pytest.importorskip("websockets")


def _cli(*args):
    return [sys.executable, "-m", "twin_runtime.cli", *args]


def _url(proc):
    """The page's address, from the first line the command prints."""
    line = proc.stdout.readline()
    m = re.search(r"(http://127\.0\.0\.1:\d+/)", line)
    assert m, line + proc.stderr.read()
    return m.group(1)


def _get(url):
    with urllib.request.urlopen(url, timeout=10) as r:
        return r.status, r.headers.get("Content-Type"), r.read()


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    b = tmp_path_factory.mktemp("cli") / "bag"
    subprocess.run(_cli("run", "antistall", "--duration", "1", "--record", str(b), "--quiet"),
                   check=True, capture_output=True)
    return b


def test_view_bag_serves_the_page_and_its_data_until_sigint(bag):
    from websockets.sync.client import connect
    proc = subprocess.Popen(_cli("view", str(bag), "--port", "0"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        url = _url(proc)
        status, ctype, body = _get(url)
        assert status == 200 and ctype.startswith("text/html") and b"synoptic.js" in body
        status, ctype, body = _get(url + "assets/uPlot.iife.min.js")
        assert status == 200 and "javascript" in ctype and body.startswith(b"/*! https://github")
        with pytest.raises(urllib.error.HTTPError):
            _get(url + "assets/../synoptic_server.py")
        ws_url = url.replace("http://", "ws://") + "ws"
        with connect(ws_url) as ws:
            cfg = json.loads(ws.recv(timeout=10))
            samples = json.loads(ws.recv(timeout=10))
            ws.send("anything")                      # read and dropped: the server is read-only
        assert cfg["type"] == "config" and cfg["mode"] == "replay" and cfg["twin"] == "antistall"
        assert len(samples["samples"]["rod"][0]) == 100      # 1 s of the 100 Hz rod position
        proc.send_signal(signal.SIGINT)
        assert proc.wait(20) == 130
    finally:
        if proc.poll() is None:
            proc.kill()


def test_view_graph_runs_the_graph_and_stops_at_the_end_when_asked():
    r = subprocess.run(_cli("view", "antistall", "--port", "0", "--duration", "0.5",
                            "--rate-factor", "0", "--exit-at-end"),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "synoptic page (live antistall): http://127.0.0.1:" in r.stdout
    assert "run done at t = 0.500 s" in r.stdout


def _have_foxglove() -> bool:
    import importlib.util
    return importlib.util.find_spec("foxglove") is not None


@pytest.mark.parametrize("what", [
    "view-bag", "view-graph",
    pytest.param("bag-view", marks=pytest.mark.skipif(
        not _have_foxglove(), reason="the Foxglove view needs foxglove-sdk (the extra 'views')"))])
def test_a_server_on_a_port_in_use_is_one_line_and_exit_2(what, bag):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    port = str(s.getsockname()[1])
    args = {"view-bag": ("view", str(bag), "--port", port),
            "view-graph": ("view", "antistall", "--port", port, "--exit-at-end"),
            "bag-view": ("bag", "view", str(bag), "--port", port, "--exit-at-end")}[what]
    try:
        r = subprocess.run(_cli(*args), capture_output=True, text=True, timeout=120)
    finally:
        s.close()
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "in use" in lines[0] and port in lines[0], r.stderr


def test_view_of_a_directory_that_is_no_bag_nor_graph_is_one_line_exit_2(tmp_path):
    r = subprocess.run(_cli("view", str(tmp_path / "nothing")), capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_host_other_than_loopback_says_so_in_one_warning_line(bag):
    proc = subprocess.Popen(_cli("view", str(bag), "--port", "0", "--host", "0.0.0.0"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        proc.stdout.readline()
        proc.send_signal(signal.SIGINT)
        proc.wait(20)
        err = proc.stderr.read().strip().splitlines()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert len(err) == 1 and err[0].startswith("warning: --host 0.0.0.0")
