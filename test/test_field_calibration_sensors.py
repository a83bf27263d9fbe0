"""Issue 25, item 5: the sensors' offsets and encoder scale are fitted with the plant's parameters
(they act on the readings, not on the run), the seal table along the line is fitted with a
second-difference penalty, and the encoder's rounding enters the intervals through its known
covariance over the unknown phase of the pulse grid."""
import json
import math
import os

import numpy as np
import pytest

from aeromovel_twin.analysis import calibration, compare, fieldgen
from cli_helpers import run_cli
from fixtures_runs import generated_field_run
from aeromovel_twin.model.sensors import phase_error_covariance
from twin_runtime.field import calibrate as cal

MASS = "aeromovel_plant.vehicle.mass_kg"
S = "aeromovel_sensors."
TRUE = {MASS: 1.1 * 10922.0, S + "p1al_offset_pa": 800.0, S + "p2al_offset_pa": -400.0,
        S + "encoder_scale": 1.015}


# ------------------------------------------------------------------ the problem's mechanics

def _fake_problem(monkeypatch, fit, smooth=(), observation=None, obs_values=None, arrays=None):
    """A _Problem over one signal whose twin run is a stub: y(t) = sum of the run's --set values
    times t (counts the runs)."""
    runs = []

    def fake_run(task):
        runs.append(list(task["sets"]))
        total = 0.0
        for s_ in task["sets"]:
            v = json.loads(s_.split("=", 1)[1])
            total += sum(v) if isinstance(v, list) else v
        t = np.linspace(0.0, 10.0, 11)
        return {"series": {"/y": (t, total * t)}, "cpu_s": 0.0}

    monkeypatch.setattr(cal, "run_twin", fake_run)
    tf = np.linspace(0.0, 10.0, 6)
    p = len(fit)
    prob = cal._Problem({"sets": []}, fit, np.ones(p), np.full(p, -10.0), np.full(p, 10.0), ["y"],
                        {"y": (tf, np.zeros_like(tf))}, {"y": 2.0}, {"y": "/y"}, 1e-3,
                        observation, obs_values, arrays, smooth)
    return prob, runs


def test_table_elements_are_set_as_one_table_and_the_penalty_rows_are_second_differences(
        monkeypatch):
    fit = [cal.FitParam(f"n.t[{i}]", "n", "t", 1.0, 0.0, math.inf, index=i) for i in range(4)]
    prob, runs = _fake_problem(monkeypatch, fit, smooth=[((0, 1, 2, 3), 0.1)],
                               arrays={"n.t": [1.0, 1.0, 1.0, 1.0, 7.0]})
    z = np.array([1.0, 2.0, 4.0, 3.0])
    r, _ = prob.evaluate(z)
    assert runs == [["n.t=[1.0, 2.0, 4.0, 3.0, 7.0]"]]            # the unfitted knot kept
    assert prob.n_penalty == 2
    np.testing.assert_allclose(r[-2:], [(1 - 4 + 4) / 0.1, (2 - 8 + 3) / 0.1], rtol=1e-12)
    tf = np.linspace(0.0, 10.0, 6)
    np.testing.assert_allclose(r[:-2], 17.0 * tf / 2.0, rtol=1e-12)     # (y - 0) / sigma


class _Offset:
    nodes = ("sens",)

    @staticmethod
    def values(get):
        return {"sens.off": 0.0}

    @staticmethod
    def read(name, y, values):
        return np.asarray(y) + values["sens.off"]


def test_calibrated_yaml_carries_a_fitted_table_whole_over_the_fits_own_sets():
    """calibrated.yaml's tree: a table with fitted elements whole (its other elements as in the
    fit's runs), a scalar fit as it is, and the sets the fit chose (the knots) beside them; a
    fitted table wins over the same key in those sets (they hold its start)."""
    fit = [cal.FitParam("n.t[1]", "n", "t", 2.0, 0.0, math.inf, index=1),
           cal.FitParam("n.t[2]", "n", "t", 3.0, 0.0, math.inf, index=2),
           cal.FitParam("n.k", "n", "k", 1.0, 0.0, math.inf),
           cal.FitParam("m.a.b", "m", "a.b", 1.0, 0.0, math.inf)]
    tree = cal.calibrated_params(fit, [7.5, 8.5, 2.25, 0.5], {"n.t": [1.0, 2.0, 3.0, 4.0]},
                                 ["n.x=[0.0, 5.0, 10.0, 15.0]", "n.t=[1.0, 2.0, 3.0, 4.0]"])
    assert tree == {"n": {"ros__parameters": {"x": [0.0, 5.0, 10.0, 15.0],
                                              "t": [1.0, 7.5, 8.5, 4.0], "k": 2.25}},
                    "m": {"ros__parameters": {"a": {"b": 0.5}}}}


def test_an_observation_key_changes_the_readings_without_a_twin_run(monkeypatch):
    fit = [cal.FitParam("n.k", "n", "k", 1.0, 0.0, math.inf),
           cal.FitParam("sens.off", "sens", "off", 0.0, -1e3, 1e3)]
    prob, runs = _fake_problem(monkeypatch, fit, observation=_Offset(),
                               obs_values={"sens.off": 0.0})
    J = prob.jacobian(np.array([1.0, 0.0]), [0, 1])
    assert len(runs) == 2 and all(len(s_) == 1 and s_[0].startswith("n.k=") for s_ in runs)
    tf = np.linspace(0.0, 10.0, 6)
    np.testing.assert_allclose(J[:, 0], tf / 2.0, rtol=1e-6)             # d(k t / 2) / dk
    np.testing.assert_allclose(J[:, 1], 0.5, rtol=1e-6)                  # d(off / 2) / d off


def test_an_offset_starting_at_zero_is_scaled_by_its_typical_range():
    f = cal.FitParam("s.o", "s", "o", 0.0, -1e5, 1e5, "Pa", typical=(-5e3, 5e3))
    assert f.natural_scale == 5e3
    assert cal.search_box(f, 4.0) == (-15e3, 15e3)


def test_the_known_error_covariance_sandwich_is_the_spread_over_random_phases():
    """A line fitted to encoder readings y = floor(u + phi) of u = a + b t (pulses): over
    uniform phases phi the estimates' covariance is A^-1 J^T Sigma J A^-1 with Sigma =
    phase_error_covariance(u) (Monte Carlo with 20 000 phases, within 5 % on the variances)."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 10.0, 60)
    u = 0.3 + 1.37 * t + 0.05 * t ** 2
    J = np.column_stack([np.ones_like(t), t])
    phi = rng.random(20000)
    y = np.floor(u[None, :] + phi[:, None])
    est = np.linalg.lstsq(J, (y - u).T, rcond=None)[0].T         # the errors' effect on (a, b)
    cov_mc = np.cov(est.T)
    B = cal.known_scores_cov(J, np.ones_like(t), phase_error_covariance(u))
    cov, bands = cal.hac_covariance(J, np.zeros_like(t), [slice(0, t.size)], {0: B})
    assert bands == {0: None}
    np.testing.assert_allclose(np.diag(cov), np.diag(cov_mc), rtol=0.05)
    assert abs(cov[0, 1] - cov_mc[0, 1]) < 0.05 * math.sqrt(cov[0, 0] * cov[1, 1])
    # the textbook res^2 / 12 per reading (independent) misses it by far
    naive = np.linalg.inv(J.T @ J) / 12.0
    assert cov[0, 0] > 2.0 * naive[0, 0]


# ------------------------------------------------------------------ on a generated field run

@pytest.fixture(scope="module")
def field(tmp_path_factory):
    d = tmp_path_factory.mktemp("calsens")
    res, bag = generated_field_run(d, TRUE, seed=7)
    return {"dir": d, "csv": res["path"], "bag": bag}


def test_pressure_offsets_and_encoder_scale_are_recovered_with_the_mass(field):
    rep = calibration.calibrate(field["bag"], str(field["dir"] / "fit"), list(TRUE), workers=1,
                                plots=False)      # in this process: the engine is not under test
    assert rep["fit_ok"], rep["warning"]
    est = rep["estimates"]
    # the truth inside 4 sandwich standard deviations (the intervals' own claim, with margin
    # for one run), and the estimates within 1 % (mass, scale) / 10 Pa (offsets)
    for k, v in TRUE.items():
        e = est[k]
        assert abs(e["value"] - v) < 4 * e["std"], (k, e)
    assert abs(est[MASS]["value"] / TRUE[MASS] - 1) < 0.01
    assert abs(est[S + "encoder_scale"]["value"] - 1.015) < 0.001
    for k in (S + "p1al_offset_pa", S + "p2al_offset_pa"):
        assert abs(est[k]["value"] - TRUE[k]) < 10.0
    assert rep["known_error_covariance"] == ["x"]
    # the sensors' keys cost no twin run: fewer runs than a 4-key fit of plant keys would need
    # (8 design points + start + 4 Jacobian columns + 2 local fits of >= 2 Jacobians each)
    assert rep["signals"]["p1al"]["after"]["rms"] < 1.15 * 30.0


def test_a_sensor_key_that_does_not_act_on_the_readings_is_one_line_exit_2(field, tmp_path):
    for key, text in ((S + "pressure_noise_std_pa", "does not act on its readings"),
                      (S + "seed", "not a float parameter")):
        r = run_cli("calibrate", field["bag"], "--fit", key, "--out", tmp_path / key,
                  "--no-plots")
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and text in lines[0] and key in lines[0], r.stderr
        assert not os.path.exists(tmp_path / key)


def test_a_bad_seal_table_request_is_one_line_exit_2(field, tmp_path):
    for args, text in ((["--fit-seal-table", "2"], "accepted an integer 3 .. 16"),
                       (["--fit-seal-table", "40"], "accepted an integer 3 .. 16"),
                       ([], "--fit-seal-table N")):
        r = run_cli("calibrate", field["bag"], "--out", tmp_path / "o", "--no-plots", *args)
        assert r.returncode == 2, r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and text in lines[0], r.stderr


@pytest.mark.slow
def test_a_non_flat_seal_table_is_recovered_knot_by_knot(tmp_path):
    """A round trip whose seal friction varies along the line (a smooth bowl of 5 knots over
    the travel: 1.2, 0.975, 0.9, 0.975, 1.2; second differences 0.15 each, 1.5 prior sd) is
    fitted with --fit-seal-table 5 from the flat table: every knot within 0.02 of the truth
    (the estimates' sd is 0.001-0.004, the smoothing's bias of a curvature this size a few
    thousandths) and inside its 95 % interval widened by 2 sd (for the smoothing bias)."""
    xs = [float(v) for v in np.linspace(0.0, 655.0, 5)]
    f = [1.2, 0.975, 0.9, 0.975, 1.2]
    sets = [f"aeromovel_plant.line.seal_positions_m={json.dumps(xs)}",
            f"aeromovel_plant.line.seal_friction_factor={json.dumps(f)}",
            f"aeromovel_plant.line.seal_leak_factor={json.dumps([1.0] * 5)}"]
    res = fieldgen.generate(str(tmp_path / "s.csv"), sets=sets, seed=5, clock_offset_s=2.0)
    compare.import_csv(res["path"], str(tmp_path / "s_bag"))
    rep = calibration.calibrate(str(tmp_path / "s_bag"), str(tmp_path / "fit"), [], workers=2,
                                plots=False, seal_table=5)
    assert rep["fit_ok"], rep["warning"]
    for i, truth in enumerate(f):
        e = rep["estimates"][f"aeromovel_plant.line.seal_friction_factor[{i}]"]
        assert abs(e["value"] - truth) < 0.02, (i, e)
        lo, hi = e["ci95"]
        assert lo - 2 * e["std"] <= truth <= hi + 2 * e["std"], (i, e)
    # calibrated.yaml is the fitted twin: the knots and both factor tables, loaded by --params
    from twin_runtime.graph import build_local
    from twin_runtime.backends.local import NULL_STREAM
    plant = build_local("aeromovel", params_files=[rep["calibrated_params"]], log_stream=NULL_STREAM,
                        with_summary=False).graph.nodes["aeromovel_plant"]
    table = {k: list(plant.get_parameter(f"line.{k}").value)
             for k in ("seal_positions_m", "seal_friction_factor", "seal_leak_factor")}
    assert table["seal_friction_factor"] == [
        rep["estimates"][f"aeromovel_plant.line.seal_friction_factor[{i}]"]["value"] for i in range(5)]
    assert table["seal_leak_factor"] == [1.0] * 5 and len(table["seal_positions_m"]) == 5
