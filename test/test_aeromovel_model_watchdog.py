"""The plant's command watchdog and safe state (aeromovel_twin.model.watchdog), without any node."""
import pytest

from aeromovel_twin.model.plant import Inputs
from aeromovel_twin.model.watchdog import CommandWatchdog, SafeState, WatchdogParams
from twin_spec import ParameterError

MS = 1_000_000
VP1, BRAKE = "/aeromovel/valves/vp1/command", "/aeromovel/brake/pressure_command"


def test_an_armed_topic_silent_for_longer_than_the_timeout_latches_the_fault():
    wd = CommandWatchdog([VP1, BRAKE], 500 * MS)
    wd.received(VP1, 100 * MS)
    wd.received(BRAKE, 300 * MS)
    assert wd.check(600 * MS) is None and wd.status == "ok"        # exactly the timeout: not longer
    reason = wd.check(600 * MS + 1)
    assert reason == f"command timeout {VP1} (0.50 s)"
    assert wd.latched and wd.status == "fault: " + reason
    assert wd.check(10_000 * MS) is None                             # reported once
    wd.received(VP1, 10_000 * MS)                                    # a late command: still latched
    assert wd.latched


def test_the_fault_names_the_topic_silent_longer_than_the_timeout_not_one_silent_exactly_that_long():
    """At 600 ms Vp1 (first in the order) has been silent exactly 500 ms, the brake 550 ms: the
    fault is the brake's; Vp1 is not silent for LONGER than the timeout."""
    wd = CommandWatchdog([VP1, BRAKE], 500 * MS)
    wd.received(VP1, 100 * MS)
    wd.received(BRAKE, 50 * MS)
    assert wd.check(600 * MS) == f"command timeout {BRAKE} (0.50 s)"


def test_a_topic_that_never_published_is_not_watched_and_zero_timeout_is_off():
    wd = CommandWatchdog([VP1, BRAKE], 500 * MS)
    assert wd.check(10**12) is None                                  # nothing armed
    wd.received(BRAKE, 0)
    assert wd.check(400 * MS) is None
    assert "brake" in wd.check(501 * MS)                             # only the armed one counts
    off = CommandWatchdog([VP1], 0)
    off.received(VP1, 0)
    assert off.check(10**12) is None and not off.enabled


def test_a_steady_stream_keeps_it_ok_and_rearm_restarts_the_count():
    wd = CommandWatchdog([VP1], 500 * MS)
    for k in range(100):                                             # every 0.25 s, as the sequencer
        wd.received(VP1, k * 250 * MS)
        assert wd.check(k * 250 * MS + 300 * MS) is None
    assert wd.check(99 * 250 * MS + 501 * MS)
    assert wd.rearm(40_000 * MS) is True and wd.status == "ok"
    assert wd.check(40_500 * MS) is None                             # silence counts from re-arm
    assert wd.check(40_500 * MS + 1) is not None                     # and trips again if it goes on


def test_safe_state_closes_vp1_opens_the_valve_ahead_brakes_and_vents_below_the_speed():
    u = Inputs(vp1=1.0, vp2=0.3, va1=1.0, va2=0.0, ppu_mode="pull", blower_speed_radps=126.0,
               brake_pressure_pa=0.0)
    s = SafeState(u, 9.4e6, 0.5)
    gf = s.inputs(12.0)                                              # towards Fazenda: Va2 ahead
    assert (gf.vp1, gf.vp2, gf.va1, gf.va2, gf.brake_pressure_pa) == (0.0, 0.0, 0.0, 1.0, 9.4e6)
    assert (gf.ppu_mode, gf.blower_speed_radps) == ("pull", 126.0)   # PPU and blower as they were
    assert s.inputs(11.0) is gf                                      # one object per pattern
    fg = SafeState(u, 9.4e6, 0.5).inputs(-8.0)                       # towards Gasometro: Va1 ahead
    assert (fg.va1, fg.va2) == (1.0, 0.0)
    vent = s.inputs(0.4)
    assert (vent.va1, vent.va2, vent.vp1) == (1.0, 1.0, 0.0)
    assert s.inputs(0.8) is vent                                     # vented stays vented


def test_watchdog_parameters_are_validated_with_unit():
    assert WatchdogParams().command_timeout_s == 0.5
    assert WatchdogParams().safe_brake_pressure_pa == 9.4e6
    with pytest.raises(ParameterError) as e:
        WatchdogParams(command_timeout_s=-1.0)
    assert e.value.key == "command_timeout_s" and "s" in e.value.accepted
    with pytest.raises(ParameterError):
        WatchdogParams.from_dict({"safe_brake_pressure_pa": float("nan")})
