"""Issue 9, items 4 and 6: the field-data generator (twin with hidden parameters and sensor noise ->
a logger CSV, offset clock, gauge) and the time alignment of replay (first command edge; speed
cross-correlation when no command was logged)."""
import csv
import math
import os

import numpy as np
import pytest

from aeromovel_twin.analysis import compare, fieldgen
from cli_helpers import run_cli
from twin_runtime.field import align

NOISE_PA = 30.0                    # aeromovel_sensors.pressure_noise_std_pa (porto_alegre.yaml)
PULSE_M = 0.032                    # aeromovel_sensors.pulse_resolution_m
P_ATM = 101325.0
OFFSET_S = 3.7
HIDDEN = ["aeromovel_plant.vehicle.mass_kg=12560.3",      # +15 %
          "aeromovel_plant.valves.vp_k_qm=0.837"]          # -10 %


def _rows(path):
    with open(path, newline="") as f:
        lines = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    return lines[0], lines[1:]


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    d = tmp_path_factory.mktemp("gen")
    out = {"dir": d}
    out["abs"] = fieldgen.generate(str(d / "abs.csv"), sets=HIDDEN, seed=5,
                                   clock_offset_s=OFFSET_S, duration_s=20.0)
    out["gauge"] = fieldgen.generate(str(d / "gauge.csv"), sets=HIDDEN, seed=5,
                                     clock_offset_s=OFFSET_S, duration_s=20.0, gauge=True)
    return out


def test_generated_log_has_the_logger_clock_rest_period_and_rate(logs):
    header, rows = _rows(logs["abs"]["path"])
    assert header == ["t_s"] + list(compare.MEASURED_COLUMNS) + list(compare.COMMAND_COLUMNS)
    t = np.array([float(r[0]) for r in rows])
    assert t[0] == 0.0 and np.all(np.diff(t) > 0)
    assert abs(t[-1] - (20.0 + OFFSET_S)) < 1e-9
    ci = {c: header.index(c) for c in header}
    rest = [r for r in rows if float(r[0]) < OFFSET_S]
    assert len(rest) == 37                                   # 0.0 .. 3.6 s at 10 Hz
    for r in rest:                                           # at rest, nothing commanded yet
        assert float(r[ci["x"]]) == 0.0 and float(r[ci["v"]]) == 0.0
        assert all(r[ci[c]] == "" for c in compare.COMMAND_COLUMNS)
    p = np.array([float(r[ci["p1al"]]) for r in rest] + [float(r[ci["p2al"]]) for r in rest])
    assert abs(p.mean() - P_ATM) < 4 * NOISE_PA / math.sqrt(p.size)   # absolute, atmospheric
    assert 0.6 * NOISE_PA < p.std() < 1.4 * NOISE_PA                    # with the sensor noise
    # the commands: the first one after the offset, logged on change only
    cmd = [r for r in rows if r[ci["vp1"]] != ""]
    assert float(cmd[0][0]) > OFFSET_S and float(cmd[0][0]) - OFFSET_S <= 0.05 + 1e-9
    vals = [r[ci["vp1"]] for r in cmd]
    assert all(a != b for a, b in zip(vals, vals[1:]))
    # measured samples on the 10 Hz grid of the logger's clock
    meas = [float(r[0]) for r in rows if r[ci["x"]] != ""]
    assert all(abs(x * 10 - round(x * 10)) < 1e-6 for x in meas)


def test_gauge_log_is_the_absolute_log_minus_atmospheric_pressure(logs):
    ha, ra = _rows(logs["abs"]["path"])
    hg, rg = _rows(logs["gauge"]["path"])
    assert ha == hg and len(ra) == len(rg)
    j = ha.index("p1al")
    a = np.array([float(r[j]) for r in ra if r[j]])
    g = np.array([float(r[j]) for r in rg if r[j]])
    np.testing.assert_allclose(g, a - P_ATM, atol=1e-4)
    k = ha.index("x")
    assert [r[k] for r in ra] == [r[k] for r in rg]          # other columns unchanged


def test_generate_import_replay_with_the_true_parameters_is_at_noise_level(logs):
    """Round trip: generate -> import -> replay through a twin with the hidden parameters:
    the offset is found from the first command edge, the errors are the sensor noise."""
    d = logs["dir"]
    compare.import_csv(logs["abs"]["path"], str(d / "abs_bag"))
    rep = compare.replay("aeromovel", str(d / "abs_bag"), str(d / "rep_true"), sets=HIDDEN,
                         plots=False)
    al = rep["alignment"]
    assert al["method"] == "command_edge"
    assert abs(al["offset_s"] - OFFSET_S) < 0.05 and abs(al["offset_s"] - OFFSET_S) < 1e-9
    assert rep["start_s"] == al["offset_s"] and al["quality"] > 0.999
    s = rep["signals"]
    # rounding to a pulse from the grid's random phase phi: the error in [(phi - 1), phi] pulses
    phi = logs["abs"]["encoder_phase"]
    assert s["x"]["true"]["max_abs"] <= max(phi, 1.0 - phi) * PULSE_M + 1e-3
    assert s["x"]["true"]["rms"] < 1.1 * PULSE_M * math.sqrt(1.0 / 12.0 + (phi - 0.5) ** 2)
    for k in ("p1al", "p2al"):
        assert 0.85 * NOISE_PA < s[k]["true"]["rms"] < 1.15 * NOISE_PA, s[k]
    # the nominal twin (the hidden parameters unknown) is clearly off on the same data
    nom = compare.replay("aeromovel", str(d / "abs_bag"), str(d / "rep_nom"), plots=False)
    assert nom["signals"]["x"]["true"]["rms"] > 20 * s["x"]["true"]["rms"]


def test_manual_start_overrides_the_estimate(logs):
    d = logs["dir"]
    compare.import_csv(logs["abs"]["path"], str(d / "abs_bag2"))
    rep = compare.replay("aeromovel", str(d / "abs_bag2"), str(d / "rep_manual"), sets=HIDDEN,
                         start_s=3.0, duration_s=5.0, plots=False)
    assert rep["alignment"]["method"] == "manual" and rep["start_s"] == 3.0
    # field samples 3.0 .. 8.0 s are compared (twin t = 0 .. 5 s); with the field commands played
    # the twin waits at rest for them too, so a start before the true offset still matches
    h, rows = _rows(logs["abs"]["path"])
    j = h.index("x")
    tx = [float(r[0]) for r in rows if r[j] != ""]
    st = rep["signals"]["x"]["true"]
    assert st["n"] == sum(1 for t in tx if 3.0 + st["t_start_s"] <= t <= 8.0) > 40
    assert st["t_start_s"] < 0.2
    assert rep["signals"]["x"]["true"]["rms"] < 1.1 * PULSE_M / math.sqrt(12)


def test_speed_cross_correlation_recovers_the_offset_without_commands(tmp_path):
    """No command logged: the offset comes from the measured speed against a twin run (here the
    'line' is the nominal twin with another noise seed, offset 2.35 s, off the 0.1 s grid)."""
    res = fieldgen.generate(str(tmp_path / "meas.csv"), seed=9, clock_offset_s=2.35,
                            duration_s=25.0, commands=False)
    bag = str(tmp_path / "meas_bag")
    compare.import_csv(res["path"], bag)
    spec = compare.replay_spec()
    est = align.align_for_replay("aeromovel", bag, spec, [], None)
    assert est["method"] == "speed_xcorr"
    assert abs(est["offset_s"] - 2.35) < 0.05, est
    assert est["quality"] > 0.99


def test_xcorr_offset_finds_a_known_shift_of_a_smooth_profile():
    t = np.arange(0.0, 40.0, 0.05)
    y = np.clip(t - 1.0, 0.0, None) * np.exp(-t / 12.0)       # a speed-like rise and decay
    tf = np.arange(0.0, 45.0, 0.1)
    yf = np.interp(tf - 4.26, t, y, left=0.0)
    lag, r = align.xcorr_offset(tf, yf, t, y, max_lag_s=10.0)
    assert abs(lag - 4.26) < 0.01 and r > 0.999


def test_field_generate_cli_writes_the_csv_and_rejects_bad_input(tmp_path):
    out = tmp_path / "g.csv"
    r = run_cli("field", "generate", "--out", out, "--duration", "2", "--clock-offset", "0.5",
                "--no-noise", "--gauge")
    assert r.returncode == 0, r.stderr
    h, rows = _rows(out)
    j = h.index("p1al")
    assert float(rows[0][j]) == 0.0                           # gauge, no noise: exactly 0 at rest
    for bad, what in ((["--set", "aeromovel_plant.vehicle.mass_kg=-5.0"], "mass_kg"),
                      (["--clock-offset", "-1"], "clock-offset")):
        r = run_cli("field", "generate", "--out", tmp_path / "bad.csv", "--duration", "1", *bad)
        assert r.returncode == 2, r.stderr
        assert "Traceback" not in r.stderr and what in r.stderr
        assert not os.path.exists(tmp_path / "bad.csv")


@pytest.mark.parametrize("lag_s", [1.234, 0.871, 3.3333, 2.0])
def test_xcorr_offset_refines_the_lag_between_the_grid_points_to_a_tenth_of_a_millisecond(lag_s):
    """A smooth speed profile (a sin^2 bump, 10 Hz twin samples) and the same profile delayed by a
    lag off the 0.01 s grid (100 Hz field samples): the coarse and fine grids bracket it, the
    parabola through the correlation's peak and its neighbours moves it towards the true lag:
    within 0.1 ms (the parabola of a smooth peak: 1 us here; the fine grid alone is off by up
    to 5 ms)."""
    def v(t):
        return np.where((t > 0) & (t < 20.0), 12.0 * np.sin(np.pi * np.clip(t, 0, 20) / 20.0) ** 2, 0.0)
    tt = np.arange(0.0, 40.0, 0.1)
    tf = np.arange(0.0, 40.0, 0.01)
    lag, r = align.xcorr_offset(tf, v(tf - lag_s), tt, v(tt), max_lag_s=5.0)
    assert lag == pytest.approx(lag_s, abs=1e-4) and r > 0.999
