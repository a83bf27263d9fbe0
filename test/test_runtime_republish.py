"""twin_runtime.republish.OnChange: on change, and every key again every period."""
import math

import pytest

from twin_runtime.republish import OnChange

MS = 1_000_000


def _ticks(out, values, tick_ms=50):
    """Which ticks send the key 'k' for a value per tick."""
    sent = []
    for i, v in enumerate(values):
        out.begin(i * tick_ms * MS)
        if out.changed("k", v):
            sent.append(i)
    return sent


def test_a_held_value_is_sent_once_then_refreshed_every_period():
    assert _ticks(OnChange(0.25), [1.0] * 12) == [0, 5, 10]      # 0.25 s refresh at 50 ms ticks


def test_every_change_is_sent_at_once():
    assert _ticks(OnChange(10.0), [1.0, 1.0, 2.0, 2.0, 1.0, math.nan, math.nan]) == [0, 2, 4, 5, 6]


def test_period_zero_sends_every_tick_and_a_clock_going_back_refreshes():
    assert _ticks(OnChange(0.0), [3.0] * 4) == [0, 1, 2, 3]
    out = OnChange(1.0)
    out.begin(5_000 * MS)
    assert out.changed("k", 1.0)
    out.begin(5_050 * MS)
    assert not out.changed("k", 1.0)
    out.begin(0)                         # a new run on the same node
    assert out.everything and out.changed("k", 1.0)


def test_forget_resends_and_keys_are_independent():
    out = OnChange(10.0)
    out.begin(0)
    assert out.changed("a", 1.0) and out.changed("b", (1.0, 2.0))
    out.begin(50 * MS)
    assert not out.changed("a", 1.0) and out.changed("b", (1.0, 2.5)) and not out.changed("a", 1.0)
    out.forget()
    assert out.changed("a", 1.0)


def test_a_negative_period_is_refused():
    with pytest.raises(ValueError, match="period_s"):
        OnChange(-0.1)
