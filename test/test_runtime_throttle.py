"""Throttled node warnings (twin_runtime.throttle): the first occurrence logged, repeats counted and
said with the next line or at the end; one bad --set gives a handful of lines, not one per tick."""
import io
import re

from twin_runtime.backends.local import LocalGraph
from twin_runtime.throttle import WarningThrottle, flush_all, parse_count
from twin_runtime import cli


def _node_warning_every_tick(period_s=5.0, same_period_s=60.0, text=lambda k: "bad value 7"):
    g = LocalGraph(log_stream=io.StringIO(), log_level="WARN")
    node = g.create_node("n")
    th = WarningThrottle(node, period_s, same_period_s)
    k = [0]

    def tick():
        k[0] += 1
        th.warning("/t", f"/t: {text(k[0])}")
    node.create_timer(0.05, tick)
    return g, th, k


def test_same_text_every_tick_is_logged_once_a_minute_and_the_counts_add_up():
    g, th, k = _node_warning_every_tick()
    g.run(int(12e9))                      # 240 ticks of 0.05 s
    flush_all(g.nodes)
    lines = [r.message for r in g.logs if r.level == "WARN"]
    assert k[0] == 240
    assert len(lines) == 2                # the first, then the final count
    assert lines[0] == "/t: bad value 7"
    assert re.fullmatch(r"/t: 239 more like this \(the last at t = 12\.000 s\)", lines[1])
    assert sum(parse_count(m)[1] for m in lines) == 240


def test_changing_text_is_logged_at_most_once_per_period_with_the_count_of_the_rest():
    g, th, k = _node_warning_every_tick(text=lambda k: f"value {k}")
    g.run(int(12e9))
    flush_all(g.nodes)
    recs = [r for r in g.logs if r.level == "WARN"]
    times = [r.t_ns / 1e9 for r in recs]
    assert times[:3] == [0.05, 5.05, 10.05]          # once per 5 s of sim time
    assert recs[1].message == "/t: value 101 (99 more like this in the last 5 s)"
    assert sum(parse_count(r.message)[1] for r in recs) == 240 == sum(th.total.values())


def test_parse_count_reads_both_forms():
    assert parse_count("x: y (4 more like this in the last 5 s)") == ("x: y", 5, None)
    assert parse_count("/t: 3 more like this (the last at t = 9.000 s)") == ("", 3, "/t")
    assert parse_count("plain") == ("plain", 1, None)


def test_one_bad_set_gives_a_handful_of_lines_not_one_per_command(capsys):
    """The trip sequencer republishes its commands every 0.25 s: a blower speed out of range warned
    each time was hundreds of identical lines for one --set; now 5 (first, one a minute, final)."""
    assert cli.main(["run", "aeromovel", "--quiet", "--json",
                     "--set", "aeromovel_trip_sequencer.blower_speed_radps=500.0"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "blower_speed_radps = 500" in ln
             or "/aeromovel/blower/speed_command:" in ln]
    print(f"\n{len(lines)} warning lines for one bad --set:\n" + "\n".join(lines))
    assert 1 <= len(lines) <= 6
    total = sum(parse_count(ln.split("]: ", 1)[1])[1] for ln in lines)
    assert total >= 240                   # every rejected command is counted


def test_a_second_flush_logs_nothing_more_and_the_counts_still_add_up():
    g, th, k = _node_warning_every_tick()
    g.run(int(2e9))                       # 40 ticks
    flush_all(g.nodes)
    flush_all(g.nodes)                    # idempotent: the end of a run said twice
    lines = [r.message for r in g.logs if r.level == "WARN"]
    assert len(lines) == 2 and th.pending() == {}
    assert sum(parse_count(m)[1] for m in lines) == k[0] == 40


def test_a_given_time_source_replaces_the_nodes_clock():
    """``now_ns`` (a clock source's sim time; under rclpy its node clock is the system's): the
    periods and the final count's time are on it, not on the node's clock (here still at 0)."""
    g = LocalGraph(log_stream=io.StringIO(), log_level="WARN")
    node = g.create_node("n")
    t = [0]
    th = WarningThrottle(node, 5.0, 60.0, now_ns=lambda: t[0])
    for k in range(100):                    # 0.1 s apart on the given time, 9.9 s in all
        t[0] = k * 100_000_000
        th.warning("/t", f"/t: value {k}")
    th.flush()
    lines = [r.message for r in g.logs if r.level == "WARN"]
    assert lines[0] == "/t: value 0"
    assert lines[1] == "/t: value 50 (49 more like this in the last 5 s)"
    assert lines[2] == "/t: 49 more like this (the last at t = 9.900 s)"
