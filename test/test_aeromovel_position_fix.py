"""The balise position fix (issue 22, item 3): the balise reader's telegrams (the crossing, the
encoder position interpolated at it, the seeded jitter), the fix (F1)-(F2) against a drifting
encoder, its deadband and refusals; the closed loop with the encoder's wheel-radius drift (needs the
encoder scale of model/sensors.py, skipped without it)."""
import io
import math

import numpy as np
import pytest

from aeromovel_twin.control.position_fix import PositionFix, PositionFixParams
from aeromovel_twin.model.params import LineParams
from aeromovel_twin.model.sensors import BaliseReader
from twin_spec import ParameterError

LINE = LineParams()


def test_default_balises_are_150_m_and_30_m_before_each_station_and_bad_ones_are_refused():
    assert LINE.balise_positions_m == (LINE.gasometro_m + 30.0, LINE.gasometro_m + 150.0,
                                       LINE.fazenda_m - 150.0, LINE.fazenda_m - 30.0)
    for bad, accepted in (((30.0, 20.0), "increasing"), ((1000.0,), "inside the pipe")):
        with pytest.raises(ParameterError) as e:
            LineParams(balise_positions_m=bad)
        assert e.value.key == "line.balise_positions_m" and accepted in e.value.accepted


def test_reader_reports_the_encoder_position_at_the_crossing_once_per_passage():
    r = BaliseReader((30.0, 150.0, 505.0, 625.0), jitter_std_m=0.0)
    assert r.step(29.0, 29.9, 29.0, 29.9) is None
    # crossing 30 m at 40 % of the sample: the encoder's position interpolated there
    i, b, e = r.step(29.9, 30.15, 29.872, 30.136)
    assert (i, b) == (0, 30.0) and e == pytest.approx(29.872 + 0.4 * (30.136 - 29.872), rel=1e-12)
    assert r.step(30.15, 31.0, 30.136, 31.0) is None              # once
    assert r.step(31.0, 29.5, 31.0, 29.5)[0] == 0                 # back over it: again
    assert r.step(600.0, 700.0, 600.0, 700.0)[1] == 625.0
    assert r.step(140.0, 160.0, 140.0, 160.0)[:2] == (1, 150.0)
    assert r.step(5.0, 5.0, 5.0, 5.0) is None and r.step(math.nan, 1.0, 0.0, 1.0) is None


def test_reader_jitter_is_seeded_gaussian_with_its_standard_deviation():
    r = BaliseReader((30.0,), jitter_std_m=0.01, seed=7)
    det = []
    for k in range(4000):                  # back and forth over the balise, exact encoder
        a, b = (29.0, 31.0) if k % 2 == 0 else (31.0, 29.0)
        det.append(r.step(a, b, a, b)[2] - 30.0)
    det = np.array(det)
    # the mean of 4000 N(0, 0.01) draws: within 4 sigma / sqrt(n); the std within 5 %
    assert abs(det.mean()) < 4 * 0.01 / math.sqrt(det.size) and det.std() == pytest.approx(0.01, rel=0.05)
    r2 = BaliseReader((30.0,), jitter_std_m=0.01, seed=7)
    assert r2.step(29.0, 31.0, 29.0, 31.0)[2] - 30.0 == det[0]      # the same seed, the same draw


@pytest.mark.parametrize("s", [1.02, 0.97])
def test_fix_removes_the_encoder_drift_from_the_second_balise_on(s):
    """An encoder reading s times the true distance from x0 = 0; fixes at 30 m then 625 m."""
    fix = PositionFix(PositionFixParams(), (30.0, 625.0))
    enc = lambda x: s * x
    assert fix.position(enc(20.0)) == pytest.approx(s * 20.0)          # before any fix: the encoder
    assert fix.telegram([0, 30.0, enc(30.0)]) is None
    # after one fix: offset only, the drift grows again with (s - 1) per metre
    assert fix.position(enc(300.0)) == pytest.approx(30.0 + s * 270.0, rel=1e-12)
    assert fix.telegram([1, 625.0, enc(625.0)]) is None
    assert fix.scale == pytest.approx(s, rel=1e-12)                    # (F2)
    for x in (655.0, 400.0, 0.0):                                      # (F1): the true position
        assert fix.position(enc(x)) == pytest.approx(x, abs=1e-9)


def test_fix_below_the_deadband_is_not_applied_and_bad_telegrams_are_refused():
    fix = PositionFix(PositionFixParams(deadband_m=0.05), (30.0, 625.0))
    assert fix.telegram([0, 30.0, 30.03]) is None and fix.fixes == 0   # 3 cm: the encoder's noise
    assert fix.position(100.0) == 100.0
    assert "not a balise" in fix.telegram([0, 31.0, 30.0])
    assert "not a balise" in fix.telegram([5, 30.0, 30.0])
    assert "expected" in fix.telegram([0, 30.0])
    assert "refused" in fix.telegram([1, 625.0, 700.0])                # 75 m: a misread
    assert fix.fixes == 0
    off = PositionFix(PositionFixParams(enabled=0), (30.0, 625.0))
    assert off.telegram([0, 30.0, 33.0]) is None and off.position(50.0) == 50.0


CONTROLLERS = ("aeromovel_trip_sequencer", "aeromovel_trajectory_controller",
               "aeromovel_brake_controller")


@pytest.mark.parametrize("radius_m", [0.2425, 0.2575])
def test_closed_loop_with_a_3_percent_wheel_radius_error_stops_near_the_stations_with_the_fix(radius_m):
    """The wheel radius 3 % off in the plant and, the encoder being on a wheel, its scale
    0.25 / r: without the fix the loaded vehicle stops ~19.6 m off Fazenda; with it within 0.15 m
    at both stations (measured: 0.009-0.113 m, docs/control.md "Position fix")."""
    from twin_runtime.graph import build_local

    def run(fix):
        sets = ["aeromovel_plant.vehicle.mass_kg=11500.0",
                f"aeromovel_plant.vehicle.wheel_radius_m={radius_m}",
                f"aeromovel_sensors.encoder_scale={0.25 / radius_m!r}"]
        sets += [f"{n}.position_fix.enabled={fix}" for n in CONTROLLERS]
        b = build_local("aeromovel_closed_loop", sets=sets, log_stream=io.StringIO())
        b.run(None)
        return [leg["stop_error_m"] for leg in b.summary_result()["legs"]]
    with_fix, without = run(1), run(0)
    print(f"radius {radius_m} m: stop errors with the fix {with_fix}, without {without}")
    assert len(with_fix) == 2 and all(abs(e) <= 0.15 for e in with_fix)
    assert abs(without[0]) > 10.0


def test_a_passage_inside_the_deadband_still_ends_the_scale_baseline():
    """Started 2 m before the first balise with an encoder 2 % long: at 30 m it reads 30.04 m,
    inside the 5 cm deadband (no fix applied), but that passage is one end of (F2)'s baseline: at
    625 m the scale is (e_1 - e_0) / (625 - 30) = 1.02 and the position is exact from there on."""
    s, x0 = 1.02, 28.0
    enc = lambda x: x0 + s * (x - x0)
    fix = PositionFix(PositionFixParams(), (30.0, 625.0))
    assert fix.telegram([0, 30.0, enc(30.0)]) is None and fix.fixes == 0
    assert fix.telegram([1, 625.0, enc(625.0)]) is None and fix.fixes == 1
    assert fix.scale == pytest.approx(s, rel=1e-12)
    for x in (655.0, 400.0, 28.0):
        assert fix.position(enc(x)) == pytest.approx(x, abs=1e-9)
