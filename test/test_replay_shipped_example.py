"""The shipped field example (examples/run.csv, examples/my_line.yaml) against the twin as it is now:
the log is a normal round trip made with ``fieldgen.EXAMPLE_HIDDEN``; the params file that README's
``calibrate`` line wrote for it replays the log to the sensor noise and its stated 95 % intervals
hold the hidden values; (``--runslow``) README's calibrate line, run whole, recovers them.

A stale example (made by an older twin: the model changed, the files did not) fails the replay by
orders of magnitude (x RMS 23 m for the previous example against ~0.015 m here)."""
import csv
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from aeromovel_twin import load_params
from aeromovel_twin.analysis import calibration, compare, fieldgen
from aeromovel_twin.analysis.summary import line_geometry

ROOT = Path(__file__).resolve().parent.parent
RUN_CSV = ROOT / "examples" / "run.csv"
MY_LINE = ROOT / "examples" / "my_line.yaml"
KEYS = list(fieldgen.EXAMPLE_HIDDEN)
NOISE_PA = 30.0                       # aeromovel_sensors.pressure_noise_std_pa (porto_alegre.yaml)
SIGMA_X_M = 0.032 / math.sqrt(12.0)   # the encoder's rounding over one 3.2 cm pulse
#: the Gasometro and Fazenda buffer faces (the run summary's: pipe end -+ vehicle.buffer_length_m):
#: a normal trip never goes past them
BUFFER_FACES_M = tuple(line_geometry(load_params(ROOT / "config" / "porto_alegre.yaml", warn=False))
                       ["buffer_faces_m"][k] for k in ("Gasometro", "Fazenda"))


def _log_column(name):
    with open(RUN_CSV, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    j = rows[0].index(name)
    return np.array([float(r[j]) for r in rows[1:] if r[j] != ""])


def _stated_intervals():
    """{key: (value, lo, hi)} from my_line.yaml's comment lines, the value from its YAML."""
    text = MY_LINE.read_text(encoding="utf-8")
    tree = yaml.safe_load(text)
    out = {}
    for key in KEYS:
        m = re.search(re.escape(key) + r": \S+ \(95 % CI (\S+) \.\. (\S+);", text)
        assert m, f"no interval comment for {key}"
        node, *path = key.split(".")
        v = tree[node]["ros__parameters"]
        for p in path:
            v = v[p]
        out[key] = (float(v), float(m.group(1)), float(m.group(2)))
    return out


def test_the_shipped_log_is_a_normal_round_trip_made_with_the_example_truth():
    head = RUN_CSV.read_text(encoding="utf-8").splitlines()[1]
    for key, value in fieldgen.EXAMPLE_HIDDEN.items():
        assert f"{key}={value:g}" in head, head
    x = _log_column("x")
    assert BUFFER_FACES_M[0] < x.min() and x.max() < BUFFER_FACES_M[1]    # no buffer impact
    assert abs(x[-1] - x[0]) < 3.0 and x.max() > 650.0                    # there and back


def test_the_shipped_params_state_intervals_that_hold_the_example_truth():
    for key, (value, lo, hi) in _stated_intervals().items():
        assert lo < value < hi
        assert lo <= fieldgen.EXAMPLE_HIDDEN[key] <= hi, (key, lo, hi)


def test_the_shipped_params_replay_the_shipped_log_to_the_sensor_noise(tmp_path):
    compare.import_csv(str(RUN_CSV), str(tmp_path / "field"))
    rep = compare.replay("aeromovel", str(tmp_path / "field"), str(tmp_path / "replay"),
                         params_files=[str(MY_LINE)], plots=False)
    s = rep["signals"]
    # the fit's residuals: x 1.17, p1al 0.99, p2al 1.01 x the noise (the encoder's random phase
    # adds up to 1/2 pulse of bias to x); a twin that no longer matches the log is metres off
    assert s["x"]["true"]["rms"] < 3.0 * SIGMA_X_M, s["x"]["true"]
    for k in ("p1al", "p2al"):
        assert s[k]["true"]["rms"] < 1.5 * NOISE_PA, (k, s[k]["true"])


@pytest.mark.slow
def test_the_readme_calibrate_line_recovers_the_example_truth_and_writes_my_line(tmp_path):
    """README's line (bags/field1 imported from examples/run.csv, the three keys from the
    defaults, the default search): every interval holds the truth, and my_line.yaml is its
    calibrated.yaml (the same estimates to a twentieth of a standard deviation)."""
    compare.import_csv(str(RUN_CSV), str(tmp_path / "field1"))
    rep = calibration.calibrate(str(tmp_path / "field1"), str(tmp_path / "cal1"), KEYS,
                                plots=False)
    assert rep["fit_ok"], rep["warning"]
    shipped = _stated_intervals()
    for key, truth in fieldgen.EXAMPLE_HIDDEN.items():
        e = rep["estimates"][key]
        assert e["ci95"][0] <= truth <= e["ci95"][1], (key, e)
        assert abs(e["value"] - shipped[key][0]) < 0.05 * e["std"], (key, e, shipped[key])
