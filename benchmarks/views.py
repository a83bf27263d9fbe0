"""Benchmark of the live views (issue 24; run on demand, not a test).

    python benchmarks/views.py [--graph aeromovel] [--repeats 7] [--no-browser]

* ``foxglove_cost``: what the Foxglove view adds to a run of the embedded runtime at --rate-factor 0
  (as fast as possible): the graph alone, then the same graph with the Foxglove view node
  (``run --live``'s) and a Foxglove WebSocket client (a separate process) subscribed to every
  channel; runs alternate, ``--repeats`` pairs; the figure is the median over the pairs of
  (time with the view / time without - 1), on process CPU time (the server's threads included) and
  on wall time. Target: < 10 %.
* ``synoptic_cost``: the same with the synoptic view node and a WebSocket client of its page data.
* ``page_fps``: the synoptic page in headless Chromium (Debian's, through Playwright) on a live run
  whose topics come at 100 Hz: the anti-stall graph paced at real time (every topic at 100 Hz) and
  the Aeromovel graph at --rate-factor 5 (its 20 Hz topics at 100 Hz); frames per second each
  second for 5 s (min and mean) and the page's own work per frame [ms]. Target: >= 20 frames/s.

The last line of stdout is one JSON object with the figures, the settings and the machine.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _machine import machine  # noqa: E402

from twin_runtime.graph import build_local  # noqa: E402
from twin_runtime.views.cli import attach_view  # noqa: E402
from twin_runtime.views.nodes import FoxgloveViewNode, SynopticNode  # noqa: E402

_CLIENT = r"""
import json, sys, time
from websockets.sync.client import connect
kind, port = sys.argv[1], int(sys.argv[2])
n = 0
if kind == "foxglove":
    ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"], max_size=None).__enter__()
    ws.recv(); adv = json.loads(ws.recv())
    ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": i + 1, "channelId": c["id"]} for i, c in enumerate(adv["channels"])]}))
else:
    ws = connect(f"ws://127.0.0.1:{port}/ws", max_size=None).__enter__()
print("ready", flush=True)
try:
    while True:
        ws.recv(); n += 1
except Exception:
    pass
print(n, flush=True)
"""


def _run(graph, view_cls=None, max_rate_hz=None):
    """(cpu s, wall s, messages to the client) of one run of ``graph`` at full speed."""
    built = build_local(graph, log_level="WARN", log_stream=open(os.devnull, "w"))
    client = view = None
    if view_cls is not None:
        view = attach_view(built, view_cls, host="127.0.0.1", port=0, name="view",
                           rate_factor=None, max_rate_hz=max_rate_hz)
        port = view.bridge.port if view_cls is FoxgloveViewNode else view.server.port
        kind = "foxglove" if view_cls is FoxgloveViewNode else "synoptic"
        client = subprocess.Popen([sys.executable, "-c", _CLIENT, kind, str(port)],
                                  stdout=subprocess.PIPE, text=True)
        assert client.stdout.readline().strip() == "ready"
        time.sleep(0.5)                   # the subscriptions are in place
    c0, w0 = time.process_time(), time.perf_counter()
    built.run()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    received = None
    if view is not None:
        time.sleep(0.3)
        view.close()
        try:
            received = int(client.communicate(timeout=10)[0].split()[-1])
        except (subprocess.TimeoutExpired, ValueError, IndexError):
            client.kill()
    return cpu, wall, received


def bench_cost(graph, view_cls, repeats, max_rate_hz=None):
    _run(graph)                            # numba cache, imports
    pairs = []
    for _ in range(repeats):
        base = _run(graph)
        with_view = _run(graph, view_cls, max_rate_hz)
        pairs.append((base, with_view))
    cpu = [w[0] / b[0] - 1.0 for b, w in pairs]
    wall = [w[1] / b[1] - 1.0 for b, w in pairs]
    return {"median_cpu_overhead": statistics.median(cpu),
            "median_wall_overhead": statistics.median(wall),
            "cpu_overheads": [round(x, 4) for x in cpu],
            "base_cpu_s": [round(b[0], 4) for b, _ in pairs],
            "view_cpu_s": [round(w[0], 4) for _, w in pairs],
            "messages_to_client": [w[2] for _, w in pairs]}


def bench_fps(graph, rate_factor, seconds=5.0):
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "test"))
    from browser_helpers import Page, launch
    built = build_local(graph, log_level="WARN", log_stream=open(os.devnull, "w"))
    view = attach_view(built, SynopticNode, host="127.0.0.1", port=0, name="synoptic",
                       rate_factor=rate_factor)
    pw, browser = launch()
    try:
        page = Page(browser, view.server.url, wait_data=False)
        th = threading.Thread(target=built.run, kwargs={"rate_factor": rate_factor}, daemon=True)
        th.start()
        page.page.wait_for_timeout(1500)
        fps, work = [], []
        for _ in range(int(seconds)):
            page.page.wait_for_timeout(1000)
            f, w = page.page.evaluate("() => [window.synoptic.fps, window.synoptic.frameMs]")
            fps.append(f)
            work.append(w)
        rates = page.page.evaluate("""() => { const S = window.synoptic, out = {};
            for (const r in S.series) { const t = S.series[r].t; const n = t.length;
              if (n > 20) { out[r] = (n - 1) / (t[n - 1] - t[0]) * 1.0; } } return out; }""")
        built.graph.request_stop()
        th.join(10)
        errors = list(page.errors)
    finally:
        view.close()
        browser.close()
        pw.stop()
    return {"graph": graph, "rate_factor": rate_factor, "fps_min": min(fps),
            "fps_mean": statistics.mean(fps), "frame_work_ms_max": max(work),
            "topic_rate_hz_sim": max(rates.values()) if rates else None,
            "topic_rate_hz_wall": (max(rates.values()) * rate_factor) if rates else None,
            "console_errors": errors}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--graph", default="aeromovel")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-browser", action="store_true")
    ap.add_argument("--max-rate", type=float, default=None,
                    help="the views' cap per topic [messages per wall s] (default: the tap's "
                         "UNPACED_MAX_RATE_HZ)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    out = {"graph": args.graph, "repeats": args.repeats, "max_rate_hz": args.max_rate}
    out["foxglove_cost"] = bench_cost(args.graph, FoxgloveViewNode, args.repeats, args.max_rate)
    print("foxglove:", json.dumps(out["foxglove_cost"]), flush=True)
    out["synoptic_cost"] = bench_cost(args.graph, SynopticNode, args.repeats, args.max_rate)
    print("synoptic:", json.dumps(out["synoptic_cost"]), flush=True)
    if not args.no_browser:
        out["page_fps"] = [bench_fps("antistall", 1.0), bench_fps("aeromovel", 5.0)]
        print("page:", json.dumps(out["page_fps"]), flush=True)
    out["machine"] = machine(load_average_1min_after=os.getloadavg()[0])
    out["machine"]["load_average_1min_before"] = load0
    print(json.dumps(out))


if __name__ == "__main__":
    main()
