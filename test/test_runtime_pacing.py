"""The paced run's check of its requested real-time factor (twin_runtime.pacing), on a fake wall
clock: the ticks behind are counted by hand from the sim and wall times the test gives."""
import time

from twin_runtime import pacing
from twin_runtime.pacing import PaceMonitor

TICK = 15_625_000               # 1/64 s: the fake wall's sums are exact in binary
W = 1 / 64                      # the wall time of one tick at 1x [s]


class FakeWall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _run(monitor, wall, rtf, ticks, wall_per_tick, sim0=0):
    sim = sim0
    for _ in range(ticks):
        wall.t += wall_per_tick
        sim += TICK
        monitor.tick(sim, rtf)
    return sim


def test_a_run_at_half_the_requested_factor_counts_the_ticks_behind_and_warns_once_per_period():
    """Requested 2x, each 1/64 s tick taking 1/64 s of wall (1x): a 5 s window holds 320 ticks =
    5 s of sim where 10 s were asked for: 320 ticks behind, "running at 1x of the requested 2x".
    Four more windows within the 30 s: counted, not said; the next line gives the total and the
    windows unsaid."""
    wall, lines = FakeWall(), []
    m = PaceMonitor(TICK, lines.append, now=wall)
    sim = _run(m, wall, 2.0, 321, W)            # the first tick opens the window
    assert m.behind_ticks == 320 and m.slow_windows == 1
    assert lines == ["real_time_factor: running at 1x of the requested 2x over the last 5.0 s "
                     "(320 ticks behind, 320 in all): this machine cannot keep up; lower "
                     "real_time_factor (lockstep: 0 runs as fast as possible)"]
    sim = _run(m, wall, 2.0, 5 * 320, W, sim)   # 5 windows more, 25 s: the 30 s not yet over
    assert m.behind_ticks == 6 * 320 and len(lines) == 1
    _run(m, wall, 2.0, 320, W, sim)             # at 30 s after the first line: said
    assert m.behind_ticks == 7 * 320 and len(lines) == 2
    assert "(320 ticks behind, 2240 in all; 5 more slow windows since the last warning)" \
        in lines[1]


def test_a_run_that_keeps_its_factor_or_is_unpaced_says_nothing():
    """At the requested 2x (1/128 s of wall per 1/64 s tick), at 0.96 of it (within TOLERANCE 0.95)
    and unpaced (factor 0): no warning, nothing counted. A change of factor opens a new window:
    a slow stretch before it is not measured against the new factor."""
    wall, lines = FakeWall(), []
    m = PaceMonitor(TICK, lines.append, now=wall)
    sim = _run(m, wall, 2.0, 3000, W / 2)
    sim = _run(m, wall, 2.0, 3000, W / 2 / 0.96, sim)
    sim = _run(m, wall, 0.0, 3000, 4 * W, sim)
    sim = _run(m, wall, 1.0, 256, W, sim)        # 4 s at 1x...
    _run(m, wall, 0.5, 1000, 2 * W, sim)         # ...then 0.5x asked and kept
    assert lines == [] and m.behind_ticks == 0


def test_the_local_backends_paced_run_warns_when_its_timer_callback_is_slower_than_the_tick(
        monkeypatch):
    """pneumatic-twins run --rate-factor on the local backend: a 10 ms timer whose callback takes
    20 ms of wall time cannot run at 1x (at most 0.5x): one [WARN] [pacing] line naming
    --rate-factor (a 0.2 s window, so that the test is short)."""
    from twin_runtime.backends.local import LocalGraph
    monkeypatch.setattr(pacing, "WINDOW_S", 0.2)
    g = LocalGraph(log_stream=None)
    node = g.create_node("slow")
    node.create_timer(0.01, lambda: time.sleep(0.02))
    g.run(until_ns=500_000_000, rate_factor=1.0)
    warns = [r for r in g.logs if r.level == "WARN" and r.node == "pacing"]
    assert warns, g.logs
    assert warns[0].message.startswith("--rate-factor: running at ") and \
        "x of the requested 1x" in warns[0].message and "lower --rate-factor" in warns[0].message
    achieved = float(warns[0].message.split("running at ")[1].split("x")[0])
    assert achieved <= 0.5 * 1.01          # 10 ms of sim per >= 20 ms of wall (2 digits printed)
