"""The valves' stroke estimate from their positioners' feedback (control/valve_stroke.py) and the
brake controller's preview scheduled on it (control/brake.py)."""
import math

import pytest

from aeromovel_twin.control.brake import BrakeControlParams, StationStopController
from aeromovel_twin.control.valve_stroke import ValveStrokeEstimator
from aeromovel_twin.model.actuators import valve_rate

TICK_S, FEEDBACK_S = 0.05, 0.2      # the controller's tick; the plant publishes positions every 0.2 s


def _positioner(stroke_s, commands, z0=0.0, lag_s=0.05, deadband=0.005, width=0.001):
    """The plant's positioner law (A5)-(A6) (model.actuators.valve_rate), integrated finely (explicit
    Euler at 1 ms); per tick (t, command, position fed back: the last 0.2 s sample)."""
    z, out, fed = z0, [], z0
    h = 0.001
    for k, c in enumerate(commands):
        t = k * TICK_S
        if abs(t / FEEDBACK_S - round(t / FEEDBACK_S)) < 1e-9:
            fed = z
        out.append((t, c, fed))
        for _ in range(int(round(TICK_S / h))):
            z += h * valve_rate(z, c, 1.0 / stroke_s, lag_s, deadband, width)
    return out


def _estimate(samples, design_s=1.0):
    est = ValveStrokeEstimator(design_s)
    for t, c, q in samples:
        est.update(t, [c], [q])
    return est


@pytest.mark.parametrize("stroke_s", [0.5, 1.0, 3.0, 5.0])
def test_a_full_stroke_move_gives_the_positioners_rate_limit(stroke_s):
    """Open fully from shut, after a second at rest: the estimate is the stroke time within 2 %
    (the rate limit r tanh(e / (r tau)) is within 1.3 % of r while the set-point is 0.125 away)."""
    n_rest = int(1.0 / TICK_S)
    n_move = int((stroke_s + 2.0) / TICK_S)
    est = _estimate(_positioner(stroke_s, [0.0] * n_rest + [1.0] * n_move))
    assert est.measured
    assert est.stroke_s == pytest.approx(stroke_s, rel=0.02)


def test_a_modulating_valve_and_a_move_from_rest_never_read_faster_than_the_valve():
    """A set-point that changes every tick (the inner loops' modulation) gives no reading; the
    first feedback interval after a step from rest (the valve moved for only part of it) is not
    read either: no estimate below the true 3 s."""
    cmds = [0.5 + 0.4 * math.sin(0.7 * k) for k in range(200)]
    est = _estimate(_positioner(3.0, cmds, z0=0.5))
    assert not est.measured and est.stroke_s == 1.0
    est = _estimate(_positioner(3.0, [0.0] * 7 + [1.0] * 120))
    assert est.stroke_s >= 3.0 * 0.99


def test_the_estimate_is_the_fastest_move_seen_not_the_latest():
    """Two large moves read at the positioner's rate limit, the first at 2 s per stroke, the
    second at 5 s (a valve slowed by a load, a cold actuator): the estimate is the first one, the
    fastest (the rate limit), dt / move = 0.2 s / 0.1 to the last bit; then the 5 s move leaves it."""
    est = ValveStrokeEstimator(1.0)
    t = 0.0
    for q in (0.0, 0.1, 0.2, 0.3):           # opening towards 1.0: 0.1 per 0.2 s
        est.update(t, [1.0], [q])
        t += FEEDBACK_S
    assert est.measured and est.stroke_s == pytest.approx(FEEDBACK_S / 0.1, rel=1e-12)
    for q in (0.3, 0.26, 0.22, 0.18):        # closing towards 0.0: 0.04 per 0.2 s (5 s a stroke)
        est.update(t, [0.0], [q])
        t += FEEDBACK_S
    assert est.stroke_s == pytest.approx(FEEDBACK_S / 0.1, rel=1e-12)


def test_missing_or_non_finite_feedback_keeps_the_design_value():
    est = ValveStrokeEstimator(1.5)
    for k in range(20):
        est.update(k * TICK_S, None, None)
        est.update(k * TICK_S, [math.nan, 1.0], [0.2, math.inf])
    assert est.stroke_s == 1.5 and not est.measured


def test_the_air_brakes_preview_grows_with_the_measured_stroke():
    """preview = preview_s + preview_per_stroke sqrt(m_hat / preview_mass_ref_kg)
    (T - va_stroke_time_s), >= 0: 0.35 s at the design 1 s; at 3 s 0.85 s for the empty vehicle
    (5 620 kg) and sqrt(11 500 / 5 620) times the extension loaded; with preview_per_stroke 0 the
    fixed preview_s, with preview_mass_ref_kg 0 no mass scaling."""
    c = StationStopController()
    c.estimator.mass_kg = 5620.0
    assert c.preview_s() == pytest.approx(0.35)
    c.stroke.stroke_s = 3.0
    assert c.preview_s() == pytest.approx(0.35 + 0.25 * 2.0)
    c.estimator.mass_kg = 11500.0
    assert c.preview_s() == pytest.approx(0.35 + 0.25 * math.sqrt(11500.0 / 5620.0) * 2.0)
    c.stroke.stroke_s = 0.05
    assert c.preview_s() == pytest.approx(max(0.35 - 0.25 * math.sqrt(11500.0 / 5620.0) * 0.95, 0.0))
    fixed = StationStopController(BrakeControlParams(preview_per_stroke=0.0))
    fixed.stroke.stroke_s = 3.0
    assert fixed.preview_s() == pytest.approx(0.35)
    flat = StationStopController(BrakeControlParams(preview_mass_ref_kg=0.0))
    flat.stroke.stroke_s = 3.0
    flat.estimator.mass_kg = 11500.0
    assert flat.preview_s() == pytest.approx(0.35 + 0.25 * 2.0)


@pytest.mark.slow
@pytest.mark.parametrize("without, miss_m", [
    ("preview_mass_ref_kg=0.0", 0.025),     # the flat 0.25 s/s schedule: -0.036 m measured
    ("preview_per_stroke=0.0", 0.1),        # the fixed 0.35 s preview: -0.126 m measured
], ids=["flat schedule", "fixed preview"])
def test_with_3_s_valves_the_loaded_stop_needs_the_mass_scaled_preview_on_the_measured_stroke(
        without, miss_m):
    """The open-loop graph's 3 s strokes in the closed loop, loaded: with the preview on the
    measured stroke, scaled by sqrt(m_hat / 5 620 kg), the Fazenda stop is within 0.05 m (+0.002
    m measured). The flat schedule that suits the empty vehicle vents the heavier one's deeper
    vacuum too late: it stops short, by more than 10x the scaled stop's error and the sensor
    noise's few mm; with the fixed 0.35 s the vehicle rests short and is pulled back by it."""
    from aeromovel_twin.analysis.closed_loop import run_graph
    sets = ["aeromovel_plant.vehicle.mass_kg=11500.0"] + [
        f"aeromovel_plant.actuators.{k}_stroke_time_s=3.0" for k in ("vp", "va", "ppu")]
    scheduled, _ = run_graph(sets=sets)
    other, _ = run_graph(sets=sets + [f"aeromovel_brake_controller.brake_control.{without}"])
    assert abs(scheduled["legs"][0]["stop_error_m"]) <= 0.05
    assert other["legs"][0]["stop_error_m"] < -miss_m


def test_a_set_point_changed_inside_a_feedback_interval_is_not_timed():
    """The command steps from 0 to 1 at 0.25 s, inside the feedback interval 0.2-0.4 s: the valve
    moved for only part of the 0.4 s since its last change (0.15: a 2.7 s stroke, not its 1 s), so
    that interval gives no reading; the next, at the rate limit all along, gives 0.2 s / 0.2 = 1 s."""
    est = ValveStrokeEstimator(3.0)
    for t, c, q in ((0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.25, 1.0, 0.0), (0.3, 1.0, 0.0),
                    (0.4, 1.0, 0.15)):
        est.update(t, [c], [q])
    assert not est.measured and est.stroke_s == 3.0
    est.update(0.6, [1.0], [0.35])
    assert est.measured and est.stroke_s == pytest.approx(1.0, rel=1e-12)


def test_a_new_design_value_moves_the_estimate_only_until_one_is_measured():
    est = ValveStrokeEstimator(1.0)
    est.set_design(2.0)                      # nothing measured: the design value is the estimate
    assert est.stroke_s == 2.0 and est.design_s == 2.0 and not est.measured
    t = 0.0
    for q in (0.0, 0.25, 0.5):               # 0.25 per 0.2 s towards 1.0: 0.8 s a stroke
        est.update(t, [1.0], [q])
        t += FEEDBACK_S
    assert est.measured and est.stroke_s == pytest.approx(0.8, rel=1e-12)
    est.set_design(3.0)                      # live tuning: the measurement stands
    assert est.design_s == 3.0 and est.stroke_s == pytest.approx(0.8, rel=1e-12)
