"""The synoptic page (issue 24) driven in a real browser (headless Chromium through Playwright):
the page loads with no console errors; the replay slider seeks to a time and the pressures, the
vehicle marker and the phase shown are the bag's at that time (the bag read independently with
rosbags); the phase label changes at the PPU inversion; live, the vehicle marker follows
/aeromovel/vehicle/position within one frame; the anti-stall page shows the rod position; the page
keeps >= 20 frames/s with 100 Hz topics."""
import bisect
import os
import threading
import time

import pytest

pytest.importorskip("websockets")
rosbags_rosbag2 = pytest.importorskip("rosbags.rosbag2")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

from browser_helpers import Page, launch  # noqa: E402
from cli_helpers import run_cli  # noqa: E402

TS = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_JAZZY)
POSITION = "/aeromovel/vehicle/position"
P1, P2 = "/aeromovel/chamber1/pressure", "/aeromovel/chamber2/pressure"
PHASE = "/aeromovel/trip/phase"


def _series(bag, topics):
    """{topic: (times [s], values)} read with rosbags."""
    out = {t: ([], []) for t in topics}
    with rosbags_rosbag2.Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic in out]
        for c, t, raw in reader.messages(connections=conns):
            out[c.topic][0].append(t / 1e9)
            out[c.topic][1].append(TS.deserialize_cdr(raw, c.msgtype).data)
    return out


def _at(series, t):
    """The last value at or before t (what the page shows at t)."""
    ts, vs = series
    i = bisect.bisect_right(ts, t + 1e-12) - 1
    return vs[i]


def _record(tmp_path, graph, duration):
    bag = tmp_path / f"{graph}_bag"
    # the CLI in this process: a bag for the pages
    r = run_cli("run", graph, "--duration", duration, "--record", bag, "--quiet")
    assert r.returncode == 0, r.stderr
    return str(bag)


@pytest.fixture(scope="module")
def browser():
    pw, b = launch()
    yield b
    b.close()
    pw.stop()


@pytest.fixture
def new_page(browser):
    """``Page(browser, url, ...)`` for this test, closed after it (an open page goes on drawing
    its frames, taking the CPU from the tests after it)."""
    made = []

    def make(url, **kw):
        made.append(Page(browser, url, **kw))
        return made[-1]
    yield make
    for p in made:
        p.page.close()


@pytest.fixture(scope="module")
def aeromovel_bag(tmp_path_factory):
    from fixtures_runs import once_per_run       # one recording for every xdist worker
    return once_per_run(tmp_path_factory, "synoptic_aeromovel_bag",
                        lambda: _record(tmp_path_factory.mktemp("syn"), "aeromovel",
                                        70.0))   # past the PPU inversion


@pytest.fixture(scope="module")
def replay(aeromovel_bag):
    from twin_runtime.views.synoptic_data import BagData
    from twin_runtime.views.synoptic_server import SynopticServer
    server = SynopticServer(BagData(aeromovel_bag), port=0).start()
    yield server
    server.stop()


def test_replay_page_loads_without_console_errors(new_page, replay, tmp_path):
    page = new_page(replay.url)
    page.seek(47.0)
    page.page.wait_for_timeout(300)        # the strip charts redraw (10 Hz)
    page.screenshot("synoptic_aeromovel.png", tmp_path)
    assert page.errors == []
    assert page.text("#title") == "aeromovel (replay)"
    for el in ("#vehicle", "#valve-vp1", "#valve-va2", "#ppu", "#v-p1", "#v-p2",
               "#v-blower_speed", "#v-blower_power"):
        assert page.page.query_selector(el) is not None, el
    assert len(page.page.query_selector_all(".uplot")) == 3


def test_slider_seeks_and_the_pressures_shown_are_the_bags_at_that_time(new_page, replay,
                                                                         aeromovel_bag):
    s = _series(aeromovel_bag, [P1, P2, POSITION])
    page = new_page(replay.url)
    for t in (12.34, 30.0, 47.5, 61.02):
        page.seek(t)
        assert float(page.value("#time", "data-t")) == pytest.approx(t)
        assert float(page.value("#v-p1")) == _at(s[P1], t)
        assert float(page.value("#v-p2")) == _at(s[P2], t)
        x = float(page.value("#vehicle", "data-x-m"))
        assert x == _at(s[POSITION], t)
        # the marker drawn to scale: pipe ends at 40 and 960 px of the 1000-px view box
        px = float(page.value("#vehicle", "x")) + 8
        assert px == pytest.approx(40 + (x + 4.25) / (953.75 + 4.25) * 920, abs=0.01)
        assert page.text("#v-p1") == f"{_at(s[P1], t) * 1e-3:.3f} kPa"
    assert page.errors == []


def test_phase_label_changes_at_the_ppu_inversion(new_page, replay, aeromovel_bag):
    ts, phases = _series(aeromovel_bag, [PHASE])[PHASE]
    changes = [(ts[i], phases[i - 1], phases[i]) for i in range(1, len(ts))
               if phases[i] != phases[i - 1]]
    t_inv = next(t for t, a, b in changes if (a, b) == ("gf_pull", "gf_push"))
    assert 45.0 < t_inv < 55.0                  # past the PPU at 490.75 m (summary: 49.45 s)
    page = new_page(replay.url)
    page.seek(t_inv - 0.05)
    assert page.text("#phase") == "gf_pull"
    page.seek(t_inv)
    assert page.text("#phase") == "gf_push"
    x_at = float(page.value("#vehicle", "data-x-m"))
    assert x_at > 490.75                         # the vehicle is past the PPU
    assert page.errors == []


def test_play_pause_and_speed_advance_the_playhead(new_page, replay):
    page = new_page(replay.url)
    page.seek(10.0)
    page.page.select_option("#speed", "10")
    w0 = time.monotonic()
    page.page.click("#play")
    w1 = time.monotonic()
    page.page.wait_for_timeout(1000)
    w2 = time.monotonic()
    page.page.click("#play")                    # pause
    w3 = time.monotonic()
    t1 = float(page.value("#time", "data-t"))
    page.page.wait_for_timeout(300)
    assert float(page.value("#time", "data-t")) == t1          # paused
    # 10 sim s per wall s while playing: between the inner and the outer wall span of the clicks,
    # give or take a frame (1/20 s at the slowest the page may draw)
    assert 10.0 * (w2 - w1 - 0.05) <= t1 - 10.0 <= 10.0 * (w3 - w0 + 0.05)
    assert page.errors == []


def _live(graph, duration, rate_factor, bag):
    """Build ``graph`` with a recorder and the synoptic node on port 0; the run in a thread."""
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.graph import build_local
    from twin_runtime.msg import type_name
    from twin_runtime.views.cli import attach_view
    from twin_runtime.views.nodes import SynopticNode
    built = build_local(graph, log_level="WARN", log_stream=open(os.devnull, "w"))
    g = built.graph
    rec = Recorder(bag)
    g.add_listener(rec.write, on_topic=lambda name, cls: rec.add_topic(name, type_name(cls)))
    view = attach_view(built, SynopticNode, host="127.0.0.1", port=0, name="synoptic")

    def run():
        try:
            g.run(int(duration * 1e9), rate_factor=rate_factor)
        finally:
            rec.close()
    th = threading.Thread(target=run, daemon=True)
    return view, g, th


def test_live_vehicle_marker_follows_the_position_topic_within_one_frame(new_page, tmp_path):
    bag = str(tmp_path / "live_bag")
    view, g, th = _live("aeromovel", 12.0, 4.0, bag)
    try:
        page = new_page(view.server.url, wait_data=False)
        th.start()
        page.page.wait_for_function("window.synoptic.series.position !== undefined")
        seen = []
        for _ in range(12):
            page.page.wait_for_timeout(150)
            # inside one animation frame: what the marker shows, the latest sample received
            seen.append(page.page.evaluate("""() => new Promise(r => requestAnimationFrame(() => {
                const S = window.synoptic, v = document.getElementById('vehicle'),
                      s = S.series.position;
                r([parseFloat(v.getAttribute('data-x-m')), parseFloat(v.getAttribute('data-t')),
                   s.t[s.t.length - 1], s.v[s.v.length - 1]]); }))"""))
        th.join(30)
        assert page.errors == []
    finally:
        g.request_stop()
        view.close()
    pos = _series(bag, [POSITION])[POSITION]
    for x_shown, t_shown, t_latest, x_latest in seen:
        # the frame shows the newest sample the page has, and it is the twin's value at that time
        assert (x_shown, t_shown) == (x_latest, t_latest)
        assert x_shown == _at(pos, t_shown)
    assert len({t for _, t, _, _ in seen}) > 5                    # it moved on while we looked


def test_antistall_page_keeps_20_fps_with_100_hz_topics_and_shows_the_rod(new_page, tmp_path):
    bag = str(tmp_path / "as_bag")
    # 4 s at real time: the frame rate is read at 2.5 s, while the topics still stream
    view, g, th = _live("antistall", 4.0, 1.0, bag)
    try:
        page = new_page(view.server.url, wait_data=False)
        th.start()
        page.page.wait_for_timeout(2500)
        fps, frame_ms = page.page.evaluate("() => [window.synoptic.fps, window.synoptic.frameMs]")
        print(f"page: {fps:.1f} frames/s, {frame_ms:.2f} ms of work per frame")
        page.screenshot("synoptic_antistall.png", tmp_path)
        rod = page.page.evaluate("""() => new Promise(r => requestAnimationFrame(() => {
            const S = window.synoptic, s = S.series.rod;
            r([parseFloat(document.getElementById('v-rod').getAttribute('data-value')),
               s.v[s.v.length - 1], S.latestT]); }))""")
        for el in ("#distributor", "#sylphons", "#actuator", "#rod", "#v-p2", "#v-pc",
                   "#v-bleed"):
            assert page.page.query_selector(el) is not None, el
        assert page.errors == []
        th.join(30)
    finally:
        g.request_stop()
        view.close()
    # 20 frames/s: the page's work per frame within the 50 ms a frame then has (the frame rate
    # itself, measured by benchmarks/views.py, also depends on what else the machine runs)
    assert 0.0 < frame_ms < 50.0, (fps, frame_ms)
    assert rod[0] == rod[1]
    counts = _series(bag, ["/antistall/actuator/rod_position"])["/antistall/actuator/rod_position"]
    assert len(counts[0]) / 4.0 == pytest.approx(100.0, rel=0.05)   # a 100 Hz topic stream


# --- the page's data (twin_runtime.views.synoptic_data), no browser ------------------------------

def test_a_non_finite_sample_reaches_the_page_as_null_and_the_json_stays_strict():
    """value_of: NaN and +-inf of a Float64 are None (JSON null: the page shows no value), a Bool
    is 1.0 / 0.0, a String its text; the samples message of LiveData then encodes as strict JSON
    (no NaN token, which a browser's JSON.parse refuses)."""
    import json
    import math
    from twin_runtime.msg import Bool, Float64, String
    from twin_runtime.views.synoptic_data import LiveData, value_of
    assert [value_of(Float64(data=v)) for v in (math.nan, math.inf, -math.inf, 2.5)] == \
        [None, None, None, 2.5]
    assert (value_of(Bool(data=True)), value_of(Bool(data=False))) == (1.0, 0.0)
    assert value_of(String(data="gf_pull")) == "gf_pull"
    live = LiveData({"twin": "t", "charts": []}, {"p": "/p"}, {})
    for k, v in enumerate((101325.0, math.nan, 101300.0)):
        live.add("/p", k * 50_000_000, Float64(data=v))
    snap = live.snapshot()
    assert snap["samples"]["p"] == [[0.0, 0.05, 0.1], [101325.0, None, 101300.0]]
    json.dumps(snap, allow_nan=False)


def test_a_page_gets_each_sample_once_from_the_snapshot_then_only_the_new_ones():
    """LiveData hands a page that connects the last window (snapshot), then with each take() only
    what came since: the samples in the snapshot are not sent again."""
    from twin_runtime.msg import Float64
    from twin_runtime.views.synoptic_data import LiveData
    live = LiveData({"twin": "t", "charts": []}, {"x": "/x", "v": "/v"}, {})
    for k in range(3):
        live.add("/x", k * 100_000_000, Float64(data=float(k)))
    assert live.snapshot()["samples"] == {"x": [[0.0, 0.1, 0.2], [0.0, 1.0, 2.0]]}
    assert live.take() is None
    live.add("/v", 300_000_000, Float64(data=7.0))
    live.add("/other", 300_000_000, Float64(data=1.0))           # not a role: not sent
    assert live.take() == {"type": "samples", "samples": {"v": [[0.3], [7.0]]}}
    assert live.take() is None
