"""Issue 25: a calibration that never gives a confident wrong answer.

* the statistics against independent methods (a direct autocorrelation sum, the chi^2 law of the
  Ljung-Box statistic on white noise, the integrated autocorrelation time and the sandwich
  variance of an AR(1) regression against their closed forms and a Monte Carlo);
* a case built to fail (a hidden leakage the fit does not fit) is flagged: ``fit_ok`` false, one
  warning line, exit status 3 with ``--strict``;
* the bad inputs of item 8, one line each, exit status 2, nothing left behind;
* the profile-likelihood interval agrees with the sandwich interval on a well-posed fit;
* (slow) the 95 % intervals cover the truth on a small seeded sample of noise seeds.
"""
import json
import math
import os

import numpy as np
import pytest

from aeromovel_twin.analysis import calibration, compare, fieldgen
from twin_runtime.field import calibrate as cal

MASS = "aeromovel_plant.vehicle.mass_kg"
KQM = "aeromovel_plant.valves.vp_k_qm"
LEAK = "aeromovel_plant.leakage.piston_leak_area_m2"
TRUE = {MASS: 1.10 * 10922.0, KQM: 0.9 * 0.93}
DURATION_S = 30.0


# ---------------------------------------------------------------------- statistics

def test_autocorrelation_is_the_direct_sum():
    rng = np.random.default_rng(1)
    r = rng.standard_normal(500).cumsum()
    rho = cal.autocorrelation(r, 5)
    d = r - r.mean()
    direct = [float(d[k:] @ d[:d.size - k]) / float(d @ d) for k in range(6)]
    assert rho == pytest.approx(direct, rel=1e-10, abs=1e-12)


def test_ljung_box_p_values_of_white_noise_are_uniform_and_an_ar1_is_rejected():
    rng = np.random.default_rng(2)
    p = np.array([cal.ljung_box(rng.standard_normal(1000))[1] for _ in range(400)])
    # the chi^2(20) law: 5 % below 0.05 (binomial sd 1.1 %), 1 % below 0.01
    assert 0.02 < np.mean(p < 0.05) < 0.08 and np.mean(p < 0.01) < 0.03
    e = np.zeros(1000)
    w = rng.standard_normal(1000)
    for k in range(1, 1000):
        e[k] = 0.3 * e[k - 1] + w[k]
    assert cal.ljung_box(e)[1] < 1e-10


def test_ljung_box_q_is_its_formula_over_the_direct_autocorrelations():
    """Q = n (n + 2) sum_{k=1}^{h} rho_k^2 / (n - k) (Ljung & Box 1978) with rho_k the direct lag
    sums, on a short AR(1) (n = 60, h = 20: the 1 / (n - k) weights differ by up to 5 % from one
    lag to the next, so an index shifted by one is far outside the tolerance)."""
    from scipy.stats import chi2
    rng = np.random.default_rng(5)
    n, h = 60, 20
    e = np.zeros(n)
    w = rng.standard_normal(n)
    for k in range(1, n):
        e[k] = 0.5 * e[k - 1] + w[k]
    d = e - e.mean()
    rho = [float(d[k:] @ d[:n - k]) / float(d @ d) for k in range(1, h + 1)]
    q = n * (n + 2) * sum(r * r / (n - k) for k, r in enumerate(rho, start=1))
    got_q, got_p = cal.ljung_box(e, h)
    assert got_q == pytest.approx(q, rel=1e-9)
    assert got_p == pytest.approx(float(chi2.sf(q, h)), rel=1e-8)


def test_hac_covariance_is_the_bartlett_kernels_sum_written_out():
    """The Newey-West sandwich with the Bartlett weights 1 - l / (L + 1), l = 1 .. L, summed by
    hand over every pair of scores (g_t = J_t r_t) of one AR(1)-like signal, against
    hac_covariance with the bandwidth L it chose (L >= 2 here: the weights matter)."""
    rng = np.random.default_rng(6)
    n = 200
    t = np.linspace(-1.0, 1.0, n)
    J = np.column_stack([np.ones(n), t])
    r = np.zeros(n)
    w = rng.standard_normal(n)
    for k in range(1, n):
        r[k] = 0.8 * r[k - 1] + w[k]
    cov, bands = cal.hac_covariance(J, r, [slice(0, n)])
    L = bands[0]
    assert L >= 2
    g = J * r[:, None]
    B = np.zeros((2, 2))
    for a in range(n):
        for b in range(n):
            lag = abs(a - b)
            if lag <= L:
                B += (1.0 - lag / (L + 1.0)) * np.outer(g[a], g[b])
    Ai = np.linalg.inv(J.T @ J)
    assert cov == pytest.approx(Ai @ B @ Ai, rel=1e-9, abs=1e-15)


def test_integrated_time_of_an_ar1_is_its_closed_form():
    """tau = (1 + phi) / (1 - phi) for an AR(1) with coefficient phi (phi = 0.8: 9)."""
    rng = np.random.default_rng(3)
    phi, n = 0.8, 200_000
    w = rng.standard_normal(n)
    e = np.empty(n)
    e[0] = w[0] / math.sqrt(1 - phi ** 2)
    for k in range(1, n):
        e[k] = phi * e[k - 1] + w[k]
    assert cal.integrated_time(e) == pytest.approx((1 + phi) / (1 - phi), rel=0.08)
    assert cal.integrated_time(w) == pytest.approx(1.0, abs=0.1)


def test_sandwich_variance_of_a_regression_with_ar1_errors_matches_the_monte_carlo():
    """y = a + b t + AR(1) noise (phi 0.9): the naive s^2 (J^T J)^-1 is ~4 x too small for b;
    the Newey-West sandwich is within 25 % of the Monte-Carlo spread (400 replications)."""
    rng = np.random.default_rng(4)
    n, phi = 2000, 0.9
    t = np.linspace(-1, 1, n)
    J = np.column_stack([np.ones(n), t])
    est, sd_hac, sd_naive = [], [], []
    for _ in range(400):
        w = rng.standard_normal(n)
        e = np.empty(n)
        e[0] = w[0] / math.sqrt(1 - phi ** 2)
        for k in range(1, n):
            e[k] = phi * e[k - 1] + w[k]
        b, *_ = np.linalg.lstsq(J, e, rcond=None)
        r = e - J @ b
        cov, _bands = cal.hac_covariance(J, r, [slice(0, n)])
        s2 = float(r @ r) / (n - 2)
        est.append(b[1])
        sd_hac.append(math.sqrt(cov[1, 1]))
        sd_naive.append(math.sqrt(s2 * np.linalg.inv(J.T @ J)[1, 1]))
    mc = float(np.std(est))
    assert np.median(sd_naive) < 0.5 * mc
    assert np.median(sd_hac) == pytest.approx(mc, rel=0.25)


def test_a_repeated_reading_counts_once():
    w = cal.run_weights(np.array([0.0, 0.0, 0.0, 0.0, 0.032, 0.064, 0.064]))
    assert w == pytest.approx([0.5, 0.5, 0.5, 0.5, 1.0, 1 / math.sqrt(2), 1 / math.sqrt(2)])
    assert float(np.sum(w ** 2)) == pytest.approx(3.0)      # three distinct readings


# ---------------------------------------------------------------------- the CLI

@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("trust")
    good = fieldgen.generate(str(d / "good.csv"), sets=[f"{k}={v!r}" for k, v in TRUE.items()],
                             seed=21, clock_offset_s=1.0, duration_s=DURATION_S)
    # built to fail: the line leaks 3 x more than the twin, and the fit may only move the mass
    bad = fieldgen.generate(str(d / "bad.csv"), sets=[f"{MASS}={TRUE[MASS]!r}", f"{LEAK}=0.015"],
                            seed=22, clock_offset_s=1.0, duration_s=DURATION_S)
    for name in ("good", "bad"):
        compare.import_csv(str(d / f"{name}.csv"), str(d / f"{name}_bag"))
    return {"dir": d, "good": good["path"], "bad": bad["path"],
            "good_bag": str(d / "good_bag"), "bad_bag": str(d / "bad_bag")}


def _main(capsys, *args):
    """The CLI in this process. The fits run ``--serial`` (the engine is not what these tests
    check: test_field_calibration holds the process pool's fit to the serial one), so that
    they cost the runs only, not a pool's start-up beside the test runner's own workers."""
    from twin_runtime.cli import main
    rc = main([str(a) for a in args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_a_fit_built_to_fail_is_flagged_in_one_warning_line_and_strict_exits_3(logs, tmp_path,
                                                                             capsys):
    rc, out, err = _main(capsys, "calibrate", logs["bad_bag"], "--fit", MASS, "--out",
                         tmp_path / "c", "--no-plots", "--json", "--strict", "--serial")
    assert rc == 3, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: fit not trusted: "), err
    assert "x its sensor noise" in lines[0] or "not white" in lines[0]
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["fit_ok"] is False and rep["warning"] and rep["problems"]
    worst = max(e["fit"]["rms_over_sigma"] for e in rep["signals"].values() if e.get("fit"))
    assert worst > cal.RMS_MAX
    # without --strict the same fit exits 0 and still says so
    rc, out, err = _main(capsys, "calibrate", logs["bad_bag"], "--fit", MASS, "--out",
                         tmp_path / "c2", "--no-plots", "--json", "--serial")
    assert rc == 0 and err.startswith("warning: fit not trusted: ")
    saved = json.load(open(tmp_path / "c2" / "calibration.json"))
    assert saved["fit_ok"] is False
    assert "WARNING: fit not trusted" in open(tmp_path / "c2" / "calibrated.yaml").read()


def test_a_well_posed_fit_is_trusted_and_its_profile_interval_agrees(logs, tmp_path, capsys):
    rc, out, err = _main(capsys, "calibrate", logs["good_bag"], "--fit", MASS, KQM, "--out",
                         tmp_path / "g", "--no-plots", "--json", "--strict", "--profile", MASS,
                         "--serial")
    assert rc == 0, err
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["fit_ok"] and rep["converged"] and rep["warning"] is None
    assert {"converged", "message", "nfev"} <= set(rep)
    e = rep["estimates"][MASS]
    assert abs(e["value"] / TRUE[MASS] - 1) < 0.02
    lo, hi = e["ci95"]
    plo, phi = e["ci95_profile"]
    assert plo < e["value"] < phi
    # a nearly linear problem: the profile interval is the sandwich one within 30 %
    assert (phi - plo) == pytest.approx(hi - lo, rel=0.3)
    for n in ("p1al", "p2al"):
        f = rep["signals"][n]["fit"]
        assert 0.8 < f["rms_over_sigma"] < 1.2 and f["white"] and f["whiteness_tested"]


def test_the_independent_residual_std_is_s2_over_the_cost_curvature(logs, tmp_path, capsys):
    """``std_independent_residuals`` is the textbook sqrt(s^2 (J^T J)^-1). With one parameter
    J^T J is the cost's curvature, which the profile's grid measures on its own: at theta +- d
    (the +-1 sd points; their mean cancels the cubic term) var = s^2 d^2 / (2 dcost), measured
    within 2.5 %. On the fit built to fail s^2 is 13.5 (model error): the s^2 factor shows."""
    rc, out, err = _main(capsys, "calibrate", logs["bad_bag"], "--fit", MASS, "--out",
                         tmp_path / "p", "--no-plots", "--json", "--profile", MASS, "--serial")
    assert rc == 0, err
    rep = json.loads(out.strip().splitlines()[-1])
    e, prof = rep["estimates"][MASS], rep["profile"]
    assert rep["s2"] > 4.0
    near = sorted(prof["points"], key=lambda q: abs(q["value"] - e["value"]))[:2]
    assert near[0]["value"] < e["value"] < near[1]["value"] or \
        near[1]["value"] < e["value"] < near[0]["value"]
    d = 0.5 * (abs(near[0]["value"] - e["value"]) + abs(near[1]["value"] - e["value"]))
    dcost = 0.5 * (near[0]["cost"] + near[1]["cost"]) - prof["cost_min"]
    assert e["std_independent_residuals"] == pytest.approx(math.sqrt(rep["s2"] * d * d / (2.0 * dcost)),
                                                           rel=0.05)
    lo, hi = e["ci95"]
    assert 0.5 * (hi - lo) == pytest.approx(cal.Z95 * e["std"], rel=1e-12)


def test_two_starts_ending_as_well_at_different_masses_flag_the_minimum_as_not_unique(
        logs, tmp_path, monkeypatch):
    """A twin whose readings depend on the mass only through g(m) = (m - 10 000)(m - 15 000)
    (the true run's readings plus g times a constant per signal: a made-up twin with two exact
    minima, 5 000 kg apart) on the field run of the true parameters: the two local fits end one
    near each root, as well as each other, and the report says the minimum is not unique
    (a confident single answer would be wrong)."""
    real, base = cal.run_twin, {}
    roots = (10000.0, 15000.0)

    def two_minima(task):
        m = float([s_ for s_ in task["sets"] if s_.startswith(MASS + "=")][-1].split("=", 1)[1])
        if not base:
            rest = [s_ for s_ in task["sets"] if not s_.startswith(MASS + "=")]
            base.update(real(dict(task, sets=rest + [f"{k}={v!r}" for k, v in TRUE.items()])))
        g = (m - roots[0]) * (m - roots[1]) / 2.5e6
        return {"series": {topic: (t, y + g * (0.01 if "position" in topic else 30.0))
                           for topic, (t, y) in base["series"].items()}, "cpu_s": 0.0}

    monkeypatch.setattr(cal, "run_twin", two_minima)
    rep = calibration.calibrate(logs["good_bag"], str(tmp_path / "two"), [MASS], workers=1,
                                plots=False, bounds=[f"{MASS}=8000:17000"])
    assert rep["fit_ok"] is False
    assert any(p_.startswith("another start ends as well elsewhere") for p_ in rep["problems"])
    ends = sorted(st["end"][MASS] for st in rep["optimizer"]["starts"])
    sd = rep["estimates"][MASS]["std"]
    assert len(ends) == 2 and all(abs(e - r) < 3.0 * sd for e, r in zip(ends, roots))


@pytest.mark.parametrize("extra,why", [
    (["--fit", "aeromovel_sensors.pulse_resolution_m"], "not in the fit's runs"),
    (["--fit", "aeromovel_plant.command_timeout_s"], "the replay fixes it"),
    (["--fit", MASS, "--bounds", f"{MASS}=20000:30000"], "start value 10922 kg is not inside"),
    (["--fit", MASS, "--bounds", f"{MASS}=heavy"], "expected KEY=LO:HI"),
    (["--fit", MASS, "--bounds", f"{KQM}=0.5:1.5"], "is not a fitted key"),
    (["--fit", MASS, "--profile", KQM], "--profile"),
    (["--fit", MASS, "aeromovel_plant.vehicle.seal_coulomb_fg_n", "--starts", "0"],
     "does not excite it"),
])
def test_bad_calibration_input_is_one_line_with_exit_2(logs, tmp_path, capsys, extra, why):
    out = tmp_path / "bad"
    rc, stdout, err = _main(capsys, "calibrate", logs["good"], "--out", out, "--duration", "20",
                            "--no-plots", "--json", *extra)
    assert rc == 2, (stdout, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and why in lines[0], err
    assert "Traceback" not in err and stdout == ""
    assert not os.path.exists(out)


# ---------------------------------------------------------------------- coverage (slow)

PHASE = "aeromovel_sensors.encoder_phase"


@pytest.mark.slow
@pytest.mark.parametrize("signals", [["p1al", "p2al"], ["x", "p1al", "p2al"]],
                         ids=["pressures", "with_the_encoder"])
def test_intervals_cover_the_truth_on_a_seeded_sample_of_noise_seeds(tmp_path, signals):
    """10 seeds at one truth (30 s, mass and valve coefficient from the defaults; each seed draws
    the pressure noise and the encoder's phase; with the encoder the phase is fitted as a
    nuisance): each 95 % interval holds the truth in >= 8 of 10 runs (binomial 10, 0.95: >= 8
    with 99 %), and not by being huge (the estimates' spread is at least a third of the
    interval's sd)."""
    hits = {MASS: 0, KQM: 0}
    errs = {MASS: [], KQM: []}
    sds = {MASS: [], KQM: []}
    enc = "x" in signals
    for s in range(10):
        csv = str(tmp_path / f"s{s}.csv")
        fieldgen.generate(csv, sets=[f"{k}={v!r}" for k, v in TRUE.items()], seed=300 + s,
                          clock_offset_s=1.0, duration_s=DURATION_S)
        bag = str(tmp_path / f"s{s}_bag")
        compare.import_csv(csv, bag)
        rep = calibration.calibrate(bag, str(tmp_path / f"s{s}_cal"),
                                    [MASS, KQM] + ([PHASE] if enc else []), workers=2,
                                    plots=False, starts=0, polish=1, fit_signals=signals,
                                    bounds=[f"{PHASE}=0.0:0.999"] if enc else [])
        for k, v in TRUE.items():
            lo, hi = rep["estimates"][k]["ci95"]
            hits[k] += lo <= v <= hi
            errs[k].append(rep["estimates"][k]["value"] - v)
            sds[k].append(rep["estimates"][k]["std"])
    assert all(h >= 8 for h in hits.values()), hits
    for k in TRUE:
        assert np.std(errs[k]) > np.median(sds[k]) / 3, (k, np.std(errs[k]), np.median(sds[k]))


# ------------------------------------------ a failed fit whose clock offset came from the speed

def test_a_failed_fit_on_a_speed_aligned_offset_says_so_and_suggests_start(tmp_path, capsys,
                                                                          monkeypatch):
    """A log without commands whose clock offset the speed alignment got 1 s wrong (as it does
    for a twin ~4 % off the line's mass on a round trip, docs/replay.md): the fit is not trusted
    and its warning ends with the offset's origin and the remedy (--start S, or log the
    commands), not with "raise --max-iterations". The same wrong offset given by hand (--start)
    is no speed alignment: the warning does not say so."""
    from twin_runtime.field import align
    d = tmp_path
    fieldgen.generate(str(d / "nc.csv"), sets=[f"{MASS}={TRUE[MASS]!r}"], seed=23,
                      clock_offset_s=1.0, duration_s=DURATION_S, commands=False)
    compare.import_csv(str(d / "nc.csv"), str(d / "nc_bag"))
    real = align.align_for_replay

    def biased(graph, field_bag, spec, field_commands, start_s, *a, **kw):
        if start_s is not None:
            return real(graph, field_bag, spec, field_commands, start_s, *a, **kw)
        return {"offset_s": 2.0, "method": "speed_xcorr", "quality": 0.99}
    monkeypatch.setattr(align, "align_for_replay", biased)
    rc, out, err = _main(capsys, "calibrate", d / "nc_bag", "--fit", MASS, "--out", d / "c",
                         "--no-plots", "--json", "--serial")
    assert rc == 0 and err.startswith("warning: fit not trusted: "), err
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["fit_ok"] is False and rep["alignment"]["method"] == "speed_xcorr"
    assert rep["checks"] == []          # the log starts at rest at the twin's start
    assert rep["problems"][-1] == cal.speed_offset_hint(2.0)
    assert err.strip().endswith("give --start S (the field time of the run's first command) or "
                                "log the commands")
    rc, out, err = _main(capsys, "calibrate", d / "nc_bag", "--fit", MASS, "--out", d / "c2",
                         "--no-plots", "--json", "--serial", "--start", "2.0")
    rep = json.loads(out.strip().splitlines()[-1])
    assert rep["fit_ok"] is False and rep["alignment"]["method"] == "manual"
    assert "speed_xcorr" not in err and "estimated from the speed" not in err


def test_a_correlated_pair_is_not_identifiable_when_either_one_is_loose(tmp_path):
    """The ambient pressure and chamber 1's transmitter offset fitted on p1al alone (and x): both
    shift p1al alike (correlation -1.000). The ambient's interval is narrow beside its 1e5 Pa
    (a fraction of a percent) but the offset's is wider than the offset itself: the pair is not
    identifiable, both keys named, no interval given; one tight partner does not make the loose
    one identifiable (the rule: |correlation| > CORR_MAX and either half-width > IDENT_REL_MAX)."""
    from fixtures_runs import generated_field_run
    patm, off = "aeromovel_plant.gas.atmospheric_pressure_pa", "aeromovel_sensors.p1al_offset_pa"
    _res, bag = generated_field_run(tmp_path, {off: 40.0}, seed=4, duration_s=6.0)
    rep = calibration.calibrate(bag, str(tmp_path / "cal"), [patm, off], workers=1, plots=False,
                                fit_signals=("x", "p1al"), starts=2, polish=1,
                                bounds=[f"{patm}=99000:104000", f"{off}=-500:500"])
    assert abs(rep["correlation"][patm][off]) > cal.CORR_MAX
    est = rep["estimates"]
    rel = {k: cal.Z95 * est[k]["std_independent_residuals"] / abs(est[k]["value"]) for k in est}
    assert rel[patm] < cal.IDENT_REL_MAX < rel[off]                  # one tight, one loose
    for k in (patm, off):
        assert est[k]["identifiable"] is False and est[k]["ci95"] is None
    assert not rep["fit_ok"]
    (line,) = [q for q in rep["problems"] if q.startswith("not identifiable from this run: ")]
    assert patm in line and off in line
