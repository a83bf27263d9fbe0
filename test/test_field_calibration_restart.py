"""The calibration's restart rounds (twin_runtime.field.calibrate, "The search"): while the best local
fit ends above twice the noise, more local fits start from the next best distinct design points,
at most RESTART_ROUNDS times; (``--runslow``) on a round trip whose outcome changes in kind with
the parameters (a buffer impact at the truth), where the first two fits end in a local minimum at
~200 x the noise, the next round reaches the truth."""
import numpy as np
import pytest

from aeromovel_twin.analysis import calibration, fieldgen
from fixtures_runs import generated_field_run
from twin_runtime.field import calibrate as cal

MASS = "aeromovel_plant.vehicle.mass_kg"
LEAK = "aeromovel_plant.leakage.piston_leak_area_m2"
KQM = "aeromovel_plant.valves.vp_k_qm"


def test_distinct_starts_skip_points_within_five_percent_of_those_already_used():
    z = [np.array(v) for v in ([1.0, 1.0], [1.02, 0.99], [1.5, 1.0], [1.0, 0.5], [0.5, 0.5])]
    cand = [(float(k), v) for k, v in enumerate(z)]
    first = cal._distinct(cand, [], 2)
    assert [c for c, _ in first] == [0.0, 2.0]             # 1 is within 5 % of 0
    second = cal._distinct(cand, first, 2)
    assert [c for c, _ in second] == [3.0, 4.0]
    assert cal._distinct(cand, first + second, 2) == []    # nothing left: no more rounds


def test_fits_stopped_above_the_noise_get_restart_rounds_from_the_next_design_points(tmp_path):
    """One evaluation per local fit cannot reach the noise from the design's points: the search
    runs 1 + RESTART_ROUNDS local fits (polish 1) from distinct starts, then stops."""
    _res, bag = generated_field_run(tmp_path, {MASS: 1.1 * 10922.0, KQM: 0.9 * 0.93}, seed=4,
                                    duration_s=6.0)
    rep = calibration.calibrate(bag, str(tmp_path / "cal"), [MASS, KQM], workers=1, plots=False,
                                max_iterations=1, starts=4, polish=1)
    opt = rep["optimizer"]
    assert opt["local_fits"] == 1 + cal.RESTART_ROUNDS
    # each round starts from points no earlier round used: one reported start per local fit,
    # all distinct (a round that forgot its predecessors' starts would fit the same point twice)
    assert len(opt["starts"]) == opt["local_fits"]
    starts = [np.log([s["start"][MASS], s["start"][KQM]]) for s in opt["starts"]]
    for i in range(len(starts)):
        for j in range(i):
            assert np.max(np.abs(starts[i] - starts[j])) > 0.05
    assert all(2.0 * s["cost"] / (rep["residuals"] - 2) > cal.RESTART_S2 for s in opt["starts"])


@pytest.mark.slow
def test_round_trip_with_a_buffer_impact_recovers_the_truth_from_the_second_round(tmp_path):
    """Issue 9's example truth (mass +15 %, leakage x2, valve -10 %): the vehicle hits the
    Gasometro buffer at 3.4 m/s and bounces back. README's three-key fit from the defaults:
    each 95 % interval holds the truth, the fit is trusted, and it took a second round."""
    truth = {MASS: 1.15 * 10922.0, LEAK: 0.01, KQM: 0.837}
    res = fieldgen.generate(str(tmp_path / "regen.csv"), sets=[f"{k}={v!r}" for k, v in
                                                                  truth.items()],
                            seed=3, clock_offset_s=3.7)
    from aeromovel_twin.analysis import compare
    compare.import_csv(res["path"], str(tmp_path / "bag"))
    rep = calibration.calibrate(str(tmp_path / "bag"), str(tmp_path / "cal"), list(truth),
                                plots=False)
    assert rep["fit_ok"], rep["warning"]
    for k, v in truth.items():
        lo, hi = rep["estimates"][k]["ci95"]
        assert lo <= v <= hi, (k, lo, hi)
    assert rep["optimizer"]["local_fits"] > 2
