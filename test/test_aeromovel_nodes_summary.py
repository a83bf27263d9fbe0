"""TripEvents / TripSummary (aeromovel_twin.analysis.summary) on a synthetic message stream."""
import math

import numpy as np
import pytest

from aeromovel_twin.analysis.summary import TOPICS, TripEvents

GEO = {"ppu_m": 300.0, "ramp_m": (60.0, 80.0), "stations": {"Gasometro": 20.0, "Fazenda": 675.0}}
DT = 0.05


def _stream():
    """A round trip: GF leg 0..100 s (sin speed profile), a 20 s stop, FG leg 120..220 s.

    Speed profile v = A sin(pi t / 100) so that the GF leg covers exactly 655 m: A = 655 pi / 200.
    Blower power 200 kW constant. PPU pull until 50 s, push until 100 s; Vp1 closed at 80 s.
    """
    A = 655.0 * math.pi / 200.0
    t = np.round(np.arange(0.0, 240.0 + 1e-9, DT), 10)
    v = np.where(t <= 100, A * np.sin(np.pi * t / 100), 0.0)
    v = np.where((t >= 120) & (t <= 220), -A * np.sin(np.pi * (t - 120) / 100), v)
    x = 20.0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * DT)])
    msgs = []
    for ti, xi, vi in zip(t, x, v):
        msgs += [(TOPICS["position"], ti, xi), (TOPICS["speed"], ti, vi), (TOPICS["power"], ti, 2e5)]
    cmds = [(0.0, "ppu_mode", "pull"), (0.0, "vp1", 1.0), (0.0, "phase", "gf_pull"),
            (50.0, "ppu_mode", "push"), (50.0, "phase", "gf_push"), (80.0, "vp1", 0.0),
            (80.0, "phase", "gf_braking"), (100.0, "phase", "stopped_fazenda"),
            (120.0, "ppu_mode", "pull"), (120.0, "vp1", 1.0), (120.0, "phase", "fg_pull"),
            (170.0, "ppu_mode", "push"), (170.0, "phase", "fg_push"), (200.0, "vp1", 0.0),
            (220.0, "phase", "stopped_gasometro")]
    msgs += [(TOPICS[k], tc, val) for tc, k, val in cmds]
    msgs.sort(key=lambda m: m[1])      # stable: same-time messages keep their order
    return msgs, t, x, v


def _run():
    det = TripEvents(GEO)
    msgs, t, x, v = _stream()
    for topic, ti, val in msgs:
        det.feed(topic, ti, val)
    return det.result(), t, x, v


def test_events_are_found_at_the_right_times_and_places():
    res, t, x, v = _run()
    names = [e["name"] for e in res["events"]]
    for required in ("ramp", "ppu_crossing", "ppu_inversion", "vp1_closed", "stopped"):
        assert required in names
    by = lambda n: [e for e in res["events"] if e["name"] == n]   # noqa: E731
    # the PPU junction is crossed twice, once each way, where x(t) = 300 m
    cross = by("ppu_crossing")
    assert len(cross) == 2
    for e in cross:
        assert abs(e["x_m"] - 300.0) < 0.5
        assert abs(np.interp(e["t_s"], t, x) - e["x_m"]) < 1e-3     # x_m is x at t_s
    # analytic crossing time of the GF leg: 20 + 327.5 (1 - cos(pi t/100)) = 300
    t_gf = 100.0 / math.pi * math.acos(1 - 280.0 / 327.5)
    assert abs(cross[0]["t_s"] - t_gf) <= DT
    assert [e["t_s"] for e in by("ppu_inversion")] == [50.0, 170.0]
    assert [e["t_s"] for e in by("vp1_closed")] == [80.0, 200.0]
    ramps = by("ramp")
    assert len(ramps) == 2 and all(60.0 <= e["x_m"] <= 80.0 for e in ramps)
    stops = by("stopped")
    assert len(stops) == 2
    assert 99.0 < stops[0]["t_s"] <= 100.0 + DT and 219.0 < stops[1]["t_s"] <= 220.0 + DT


def test_legs_have_stations_times_speeds_and_energy():
    res, t, x, v = _run()
    legs = res["legs"]
    assert [(l["from"], l["to"]) for l in legs] == [("Gasometro", "Fazenda"), ("Fazenda", "Gasometro")]
    gf, fg = legs
    assert gf["departure_s"] < 1.0 and 119.9 < fg["departure_s"] < 121.0
    assert gf["stop_position_m"] == pytest.approx(675.0, abs=0.05)
    assert fg["stop_position_m"] == pytest.approx(20.0, abs=0.05)
    assert gf["max_speed_mps"] == pytest.approx(np.max(np.abs(v)), rel=1e-4)
    # energy: 200 kW from the run start (GF) / the previous arrival (FG) to the arrival
    assert gf["blower_energy_kwh"] == pytest.approx(2e5 * gf["arrival_s"] / 3.6e6, rel=1e-6)
    assert fg["blower_energy_kwh"] == pytest.approx(2e5 * (fg["arrival_s"] - gf["arrival_s"]) / 3.6e6,
                                                    rel=1e-6)


def test_an_unfinished_leg_has_no_arrival():
    det = TripEvents(GEO)
    for k in range(100):
        ti = k * DT
        det.feed(TOPICS["position"], ti, 20.0 + 0.5 * ti ** 2)
        det.feed(TOPICS["speed"], ti, ti)
        det.feed(TOPICS["power"], ti, 1000.0)
    res = det.result()
    assert len(res["legs"]) == 1
    leg = res["legs"][0]
    # the target station is known at the departure (the next one in the direction of travel);
    # without an arrival there is no stop position, error or verdict: the warning says where the
    # vehicle is when the run ends (x(4.95 s) = 20 + 4.95^2 / 2, at 4.95 m/s)
    assert leg["arrival_s"] is None and leg["to"] == "Fazenda" and leg["from"] == "Gasometro"
    assert leg["stop_position_m"] is None and leg["stop_error_m"] is None and leg["reached"] is None
    x_end = 20.0 + 0.5 * (99 * DT) ** 2
    assert res["warnings"] == [f"leg 1 Gasometro -> Fazenda has no declared arrival: at the run's "
                               f"end the vehicle is at {x_end:.2f} m (at 4.95 m/s), "
                               f"{675.0 - x_end:.2f} m short of Fazenda"]
    assert leg["blower_energy_kwh"] == pytest.approx(1000.0 * 99 * DT / 3.6e6)
    assert not [e for e in res["events"] if e["name"] == "stopped"]


def test_non_finite_samples_do_not_create_events():
    det = TripEvents(GEO)
    det.feed(TOPICS["position"], 0.0, 290.0)
    det.feed(TOPICS["position"], 0.1, math.nan)
    det.feed(TOPICS["speed"], 0.1, math.nan)
    det.feed(TOPICS["power"], 0.1, math.inf)
    det.feed(TOPICS["position"], 0.2, 295.0)
    assert det.result() == {"events": [], "legs": [], "blower_energy_kwh": 0.0}


def test_a_wobble_after_the_stop_is_not_a_departure():
    det = TripEvents(GEO)
    for ti, v in ([(k * DT, 2.0) for k in range(1, 20)] + [(1.0, 0.0)]
                  + [(1.0 + k * DT, 0.08 * math.sin(k)) for k in range(1, 40)]):   # |v| < V_MOVING
        det.feed(TOPICS["position"], ti, 20.0 + 2.0 * min(ti, 1.0))
        det.feed(TOPICS["speed"], ti, v)
    res = det.result()
    assert [e["name"] for e in res["events"]] == ["departure", "stopped"]
    assert len(res["legs"]) == 1 and res["legs"][0]["departure_s"] == pytest.approx(DT)


def test_vp1_closed_is_a_closure_held_two_seconds_not_the_cascades_flicker():
    """Vp1 shut for 0.3 s and 1.9 s while the vehicle accelerates (the closed loop's cascade does
    this) are not events; a closure held 2 s is one, at the time it closed, in time order among
    the other events; a closure the run ends within its hold is one too."""
    from aeromovel_twin.analysis.summary import VP1_CLOSED_HOLD_S
    assert VP1_CLOSED_HOLD_S == 2.0
    det = TripEvents(GEO)
    vp1 = TOPICS["vp1"]
    t = 0.0
    schedule = [(0.0, 0.5), (3.0, 0.0), (3.3, 0.4), (6.0, 0.0), (7.9, 0.6), (10.0, 0.0)]
    for k in range(int(13.0 / DT) + 1):
        t = k * DT
        u = [u for t0, u in schedule if t0 <= t + 1e-9][-1]
        det.feed(TOPICS["position"], t, 30.0 + t)
        det.feed(vp1, t, u)
        if k == int(11.0 / DT):
            det.feed(TOPICS["ppu_mode"], t, "pull")
            det.feed(TOPICS["ppu_mode"], t, "push")        # an event inside the hold
    ev = [(e["name"], e["t_s"], e["x_m"]) for e in det.result()["events"]]
    assert ev == [("vp1_closed", 10.0, 40.0), ("ppu_inversion", 11.0, 41.0)]
    det = TripEvents(GEO)
    for t, u in ((0.0, 0.5), (1.0, 0.0), (2.5, 0.0)):          # the run ends 1.5 s after
        det.feed(vp1, t, u)
    assert [(e["name"], e["t_s"]) for e in det.result()["events"]] == [("vp1_closed", 1.0)]
