"""Issue 9, item 5: calibration on generated field data recovers known hidden parameters (a CI-sized
case: the first 30 s of the round trip, two parameters), the 95 % intervals are consistent, the
parallel and the serial evaluation give the same fit, the calibrated params file reproduces the
field run; bad --fit keys are one-line errors with exit status 2."""
import json
import math
import os
import subprocess

import pytest
import yaml

from aeromovel_twin.analysis import calibration, compare
from fixtures_runs import generated_field_run

MASS = "aeromovel_plant.vehicle.mass_kg"
KQM = "aeromovel_plant.valves.vp_k_qm"
TRUE = {MASS: 1.15 * 10922.0, KQM: 0.9 * 0.93}
NOISE_PA = 30.0
PULSE_M = 0.032


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    d = tmp_path_factory.mktemp("cal")
    res, bag = generated_field_run(d, TRUE, seed=11)
    # the encoder's pulse grid starts at a random phase phi: the position's rounding error is
    # uniform over [(phi - 1) res, phi res], RMS res sqrt(1/12 + (phi - 1/2)^2) about 0
    rms_x = PULSE_M * math.sqrt(1.0 / 12.0 + (res["encoder_phase"] - 0.5) ** 2)
    return {"dir": d, "csv": res["path"], "bag": bag, "rms_x": rms_x}


@pytest.fixture(scope="module")
def fitted(field):
    """The fit, evaluated in this process (test_serial_evaluation... holds the process pool's fit
    to this engine's)."""
    return calibration.calibrate(field["bag"], str(field["dir"] / "fit2"), [MASS, KQM],
                                 workers=1, plots=True)


def test_calibration_recovers_mass_and_valve_coefficient_within_two_percent(fitted, field):
    est = fitted["estimates"]
    for k, v in TRUE.items():
        assert abs(est[k]["value"] / v - 1) < 0.02, (k, est[k])
        assert est[k]["initial"] != pytest.approx(v, rel=0.05)        # it started far off
        lo, hi = est[k]["ci95"]
        assert lo < est[k]["value"] < hi
        # the interval is honest: it holds the truth (no model error here, only the noise)
        assert lo - 3 * (hi - lo) < v < hi + 3 * (hi - lo)
    assert fitted["cost_after"] < 1e-3 * fitted["cost_before"]
    assert abs(fitted["offset_s"] - 1.3) < 0.05 and fitted["alignment"]["method"] == "command_edge"
    # after the fit the errors are the sensor noise
    s = fitted["signals"]
    assert s["x"]["after"]["rms"] < 1.1 * field["rms_x"]
    for k in ("p1al", "p2al"):
        assert 0.85 * NOISE_PA < s[k]["after"]["rms"] < 1.15 * NOISE_PA
    # s^2 ~ 1: the weights are the noise
    assert 0.5 < fitted["s2"] < 1.5
    c = fitted["correlation"]
    assert c[MASS][MASS] == pytest.approx(1.0) and c[MASS][KQM] == pytest.approx(c[KQM][MASS])
    assert -1.0 <= c[MASS][KQM] <= 1.0
    # the search: a design of 8 points, then 2 local fits; it says why it stopped
    opt = fitted["optimizer"]
    assert opt["design_points"] == 8 and opt["local_fits"] == 2
    assert fitted["converged"] and fitted["fit_ok"] and fitted["warning"] is None
    assert fitted["nfev"] >= 2 and fitted["message"]
    assert fitted["runs"] > 1 + 2 + 8


def test_calibrated_params_file_is_read_by_the_twin_and_reproduces_the_field(fitted, field):
    path = fitted["calibrated_params"]
    with open(path) as f:
        tree = yaml.safe_load(f)
    v = tree["aeromovel_plant"]["ros__parameters"]
    assert v["vehicle"]["mass_kg"] == pytest.approx(fitted["estimates"][MASS]["value"])
    assert v["valves"]["vp_k_qm"] == pytest.approx(fitted["estimates"][KQM]["value"])
    rep = compare.replay("aeromovel", field["bag"], str(field["dir"] / "after"),
                         params_files=[path], plots=False)
    assert rep["signals"]["x"]["true"]["rms"] < 1.1 * field["rms_x"]
    for name in ("x", "p1al", "p2al"):
        assert os.path.exists(fitted["plots"][name])


def test_serial_evaluation_gives_the_same_fit_as_the_process_pool(field):
    """The same fit from both engines, on the first 12 s with both keys (a design of 8 points, the
    local fits, the Jacobians: every kind of batch the 30 s fit sends; the engines differ only in
    where a run is evaluated, not in how long it is)."""
    fits = [calibration.calibrate(field["bag"], str(field["dir"] / f"fit_w{w}"), [MASS, KQM],
                                  workers=w, plots=False, duration_s=12.0) for w in (2, 1)]
    pool, serial = fits
    assert pool["optimizer"]["workers"] == 2 and serial["optimizer"]["workers"] == 1
    assert pool["optimizer"]["design_points"] == 8 and pool["optimizer"]["local_fits"] == 2
    for k in TRUE:
        assert serial["estimates"][k]["value"] == pool["estimates"][k]["value"]
        assert serial["estimates"][k]["ci95"] == pool["estimates"][k]["ci95"]
    assert serial["runs"] == pool["runs"] and serial["nfev"] == pool["nfev"]


def _main(capsys, *args):
    """The CLI in this process (an exception would fail the test: no traceback reaches a user)."""
    from twin_runtime.cli import main
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return subprocess.CompletedProcess(args, rc, cap.out, cap.err)


@pytest.mark.parametrize("key,why", [
    ("aeromovel_plant.vehicle.mass_kgs", "unknown key: node 'aeromovel_plant' has no parameter"),
    ("no_such_node.mass_kg", "unknown key: no node 'no_such_node'"),
    ("mass_kg", "expected node.name"),
    ("aeromovel_plant.vehicle.mass_kg=1.0", "give the key only"),
    ("aeromovel_plant.vehicle.n_wheels", "not a float parameter (INTEGER"),
    ("field_player.bag", "not a float parameter (STRING"),
    ("aeromovel_trip_sequencer.brake_delay_s", "not fittable: node 'aeromovel_trip_sequencer' is "
                                               "replaced by the field commands"),
])
def test_bad_fit_key_is_one_line_error_with_exit_2(field, tmp_path, capsys, key, why):
    out = tmp_path / "bad"
    r = _main(capsys, "calibrate", field["csv"], "--fit", key, "--out", out, "--duration", "1", "--json")
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and why in lines[0], r.stderr
    assert key.split("=")[0] in lines[0]
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert not os.path.exists(out)                       # nothing left behind


def test_calibrate_cli_json_line_has_the_documented_keys(field, tmp_path, capsys):
    r = _main(capsys, "calibrate", field["bag"], "--fit", MASS, "--out", tmp_path / "c",
              "--duration", "12", "--serial", "--no-plots", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    for k in ("estimates", "cost_before", "cost_after", "runs", "wall_time_s", "offset_s",
              "correlation"):
        assert k in out
    e = out["estimates"][MASS]
    assert set(e) >= {"value", "initial", "ci95"} and e["initial"] == 10922.0
    assert abs(e["value"] / TRUE[MASS] - 1) < 0.03
    assert os.path.exists(tmp_path / "c" / "calibrated.yaml")
