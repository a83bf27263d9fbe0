"""antistall_twin.analysis.calibrate, the module whose output is the shipped default set (issue 11:
"modules no test imports"): the calibration reproduces AntistallParams' defaults (to the 4
significant digits config/antistall.yaml holds), the set it gives meets the fig. 5 targets (10 %
overshoot and 1.2 s settling at xi_low, aperiodic and 2.5 s at xi_high), and its closed forms agree
with independent formulas."""
import math

import pytest

from antistall_twin.analysis.calibrate import (TARGETS, Y0_TARGET, ZETA_HIGH, _round, calibrate,
                                               normalised_settling, zeta_for_overshoot)
from antistall_twin.analysis.quality import step_metrics
from antistall_twin.model.linear import linearize
from antistall_twin.model.params import AntistallParams
from antistall_twin.model.simplified import transfer_functions


@pytest.fixture(scope="module")
def calibrated():
    return calibrate()


def test_calibration_reproduces_the_shipped_default_set(calibrated):
    q, _ = calibrated
    d = AntistallParams()
    for key in ("V_C0", "k_el", "F0", "xi_low", "xi_high", "xi", "k_stop"):
        assert _round(getattr(q, key)) == getattr(d, key), key
    assert q.xi == q.xi_high                                  # the default friction: high
    assert linearize(q).ss.y == pytest.approx(Y0_TARGET, rel=1e-9)   # rod at 40 % of the stroke


def test_calibrated_set_meets_the_fig5_targets(calibrated):
    q, rep = calibrated
    lo = step_metrics(transfer_functions(q, "paper", xi=q.xi_low)["H_p"])
    hi = step_metrics(transfer_functions(q, "paper", xi=q.xi_high)["H_p"])
    assert lo["overshoot_pct"] == pytest.approx(TARGETS["overshoot_low_pct"], abs=0.05)
    assert lo["settling_time_s"] == pytest.approx(TARGETS["settling_low_s"], rel=2e-3)
    assert not lo["aperiodic"] and lo["stable"]
    assert hi["overshoot_pct"] == 0.0 and hi["aperiodic"] and hi["stable"]
    assert hi["settling_time_s"] == pytest.approx(TARGETS["settling_high_s"], rel=2e-3)
    # the report's closed-form pieces: T_xi = xi / k_el, the time constants positive
    assert rep["T_xi_low"] == pytest.approx(q.xi_low / q.k_el)
    assert rep["T_xi_high"] == pytest.approx(q.xi_high / q.k_el)
    assert rep["zeta_high"] == ZETA_HIGH and rep["tau_1"] > 0 and rep["tau_2"] > 0


@pytest.mark.parametrize("os_pct", [1.0, 10.0, 25.0, 60.0])
def test_zeta_for_overshoot_inverts_the_overshoot_formula(os_pct):
    z = zeta_for_overshoot(os_pct)
    assert 0.0 < z < 1.0
    assert 100.0 * math.exp(-z * math.pi / math.sqrt(1.0 - z * z)) == pytest.approx(os_pct, rel=1e-12)


def test_normalised_settling_against_the_underdamped_step_response():
    """omega_n t_s of the 2 % band, by a fine scan of the exact step response
    1 - exp(-z w t) (cos(wd t) + z / sqrt(1 - z^2) sin(wd t)) at omega_n = 1."""
    z = zeta_for_overshoot(10.0)
    wd = math.sqrt(1.0 - z * z)
    last = 0.0
    for i in range(1, 200001):
        t = i * 1e-4
        y = 1.0 - math.exp(-z * t) * (math.cos(wd * t) + z / wd * math.sin(wd * t))
        if abs(y - 1.0) > 0.02:
            last = t
    assert normalised_settling(z) == pytest.approx(last, abs=2e-3)


def test_unreachable_targets_are_a_clear_error():
    with pytest.raises(ValueError, match="targets unreachable"):
        calibrate(targets={"settling_low_s": 3.0, "settling_high_s": 2.5})   # low slower than high


def test_calibration_report_gives_the_friction_time_constants_behind_xi_low_and_xi_high(calibrated):
    """T_xi = xi / k_el [s]: the report's T_xi_low/T_xi_high are the friction levels of the set."""
    q, rep = calibrated
    assert rep["T_xi_low"] == pytest.approx(q.xi_low / q.k_el, rel=1e-12)
    assert rep["T_xi_high"] == pytest.approx(q.xi_high / q.k_el, rel=1e-12)
    assert rep["xi_low"] == q.xi_low and rep["xi_high"] == q.xi_high and rep["k_el"] == q.k_el
