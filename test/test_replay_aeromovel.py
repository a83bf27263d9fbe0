"""Replay of Aeromovel "field" data made by the twin itself (record a run, export its measured topics
to a CSV, import, replay): errors at the sensor-noise level; a 10 % heavier vehicle gives clearly
larger position errors; field commands replace the trip sequencer (the same commands reproduce the
run exactly; commands that never open Vp1 leave the vehicle where it is); report, plots and CLI."""
import csv
import json
import math
import os

import numpy as np
import pytest

from aeromovel_twin import topics as T
from aeromovel_twin.analysis import compare
from twin_runtime.field import importer as field
from twin_runtime.graph import build_local
from twin_runtime.msg import type_name
from twin_runtime.bag.recorder import Recorder
from twin_runtime.bag.reader import read_topics
from twin_runtime.field.replay import error_stats
from twin_runtime.cli import main as cli_main  # the real `pneumatic-twins` parser

DURATION_S = 20.0
NOISE_PA = 30.0          # pressure_noise_std_pa of config/porto_alegre.yaml (aeromovel_sensors)
MASS_KG = 10922.0        # vehicle.mass_kg of config/porto_alegre.yaml


def _record(path, sets):
    built = build_local("aeromovel", sets=sets, log_stream=open(os.devnull, "w"))
    rec = Recorder(path)
    built.graph.add_listener(rec.write, on_topic=lambda n, c: rec.add_topic(n, type_name(c)))
    built.run(DURATION_S)
    rec.close()
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two "field" runs (other sensor-noise seed than the replay's): nominal, and 10 % heavier;
    their measured signals, and the nominal run's commands, exported to CSVs."""
    d = tmp_path_factory.mktemp("replay")
    out = {"dir": d}
    for name, sets in (("nominal", ["aeromovel_sensors.seed=7"]),
                       ("heavy", ["aeromovel_sensors.seed=7",
                                  f"aeromovel_plant.vehicle.mass_kg={1.1 * MASS_KG}"])):
        bag = _record(str(d / f"{name}_run"), sets)
        out[name + "_run"] = bag
        out[name + "_csv"] = str(d / f"{name}.csv")
        field.export_csv(bag, out[name + "_csv"], compare.MEASURED_COLUMNS)
    out["commands_csv"] = str(d / "with_commands.csv")
    field.export_csv(out["nominal_run"], out["commands_csv"], compare.COLUMNS)
    return out


def _replay(runs, csv_path, name, time_base="auto", **kw):
    bag = str(runs["dir"] / f"{name}_field")
    compare.import_csv(csv_path, bag, time_base=time_base)
    return compare.replay("aeromovel", bag, str(runs["dir"] / name), plots=False, **kw)


def test_replay_of_the_twins_own_run_is_at_sensor_noise_level(runs):
    rep = _replay(runs, runs["nominal_csv"], "r_nominal")
    assert rep["mode"] == "graph" and rep["replaced_nodes"] == []
    assert "trip sequencer" in rep["notes"][0]
    s = rep["signals"]
    assert set(s) == {"x", "v", "a", "p1al", "p2al"}
    n = int(DURATION_S / 0.05)
    for key in ("p1al", "p2al"):
        # field noise alone against the true pressure: RMS = sigma; two independent noises: sqrt(2) sigma
        assert s[key]["true"]["n"] == n
        assert 0.85 * NOISE_PA < s[key]["true"]["rms"] < 1.15 * NOISE_PA, s[key]
        assert 0.85 * math.sqrt(2) * NOISE_PA < s[key]["measured"]["rms"] < \
            1.15 * math.sqrt(2) * NOISE_PA, s[key]
        assert abs(s[key]["measured"]["mean"]) < 0.2 * NOISE_PA
    # the encoder chain is noise-free: measured position and speed agree to the pulse quantum
    assert s["x"]["measured"]["max_abs"] < 0.032
    assert s["x"]["true"]["max_abs"] <= 0.016 + 1e-6          # half a pulse pitch (rounding)
    assert s["v"]["measured"]["max_abs"] < 0.16                # the speed quantum res / W
    # the report on disk is the report returned
    with open(os.path.join(runs["dir"], "r_nominal", "report.json")) as f:
        assert json.load(f)["signals"]["x"]["measured"]["n"] == s["x"]["measured"]["n"]


def test_heavier_field_vehicle_gives_clearly_larger_position_error(runs):
    nominal = _replay(runs, runs["nominal_csv"], "r_nominal2")["signals"]["x"]["true"]
    heavy = _replay(runs, runs["heavy_csv"], "r_heavy")["signals"]["x"]["true"]
    # the heavier vehicle is behind the twin: twin - field > 0, growing with time
    assert heavy["max_abs"] > 1.0 and heavy["max_abs"] > 50 * nominal["max_abs"]
    assert heavy["mean"] > 0.3
    assert heavy["t_max_abs_s"] > 0.8 * DURATION_S


def test_field_commands_replace_the_sequencer_and_reproduce_the_run(runs):
    rep = _replay(runs, runs["commands_csv"], "r_commands", sets=["aeromovel_sensors.seed=7"])
    assert rep["mode"] == "field_commands"
    assert rep["replaced_nodes"] == ["aeromovel_trip_sequencer"]
    assert set(rep["command_topics"]) == {"/field" + t for t in T.COMMANDS.values()}
    twin = read_topics(rep["twin_bag"], [T.POSITION, T.P1AL])
    orig = read_topics(runs["nominal_run"], [T.POSITION, T.P1AL])
    for topic in (T.POSITION, T.P1AL):        # same commands at the same times: the same run
        np.testing.assert_array_equal(twin[topic][0], orig[topic][0])
        np.testing.assert_allclose(twin[topic][1], orig[topic][1], rtol=0, atol=1e-9)
    assert rep["signals"]["p1al"]["measured"]["rms"] < 1e-6    # and the same sensor seed


def test_field_commands_logged_only_on_change_replay_without_tripping_the_watchdog(runs, tmp_path):
    """A logger that writes a command only when it changes: the plant's watchdog (0.5 s) is off
    during a command replay, so the held commands drive the same run."""
    src = runs["commands_csv"]
    dst = str(tmp_path / "on_change.csv")
    with open(src, newline="") as f:
        rows = list(csv.reader(f))
    cols = [rows[0].index(c) for c in compare.COMMAND_COLUMNS]
    last = {}
    for r in rows[1:]:
        for j in cols:
            if r[j] != "" and last.get(j) == r[j]:
                r[j] = ""                                   # a repeat: not logged
            elif r[j] != "":
                last[j] = r[j]
    with open(dst, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    rep = _replay(runs, dst, "r_on_change", sets=["aeromovel_sensors.seed=7"])
    assert rep["mode"] == "field_commands"
    assert any("command_timeout_s=0.0" in n for n in rep["notes"])
    from twin_runtime.bag.reader import read_messages
    status = [m["data"] if isinstance(m, dict) else m.data
              for *_, m in read_messages(rep["twin_bag"], [T.PLANT_STATUS])]
    assert len(status) > 0 and set(status) == {"ok"}
    twin = read_topics(rep["twin_bag"], [T.POSITION])[T.POSITION][1]
    orig = read_topics(runs["nominal_run"], [T.POSITION])[T.POSITION][1]
    np.testing.assert_allclose(twin, orig, rtol=0, atol=1e-9)


def test_field_commands_that_never_open_vp1_leave_the_vehicle_standing(runs, tmp_path):
    src = runs["commands_csv"]
    dst = str(tmp_path / "vp1_closed.csv")
    with open(src, newline="") as f:
        rows = list(csv.reader(f))
    j = rows[0].index("vp1")
    for r in rows[1:]:
        if r[j] != "":
            r[j] = "0.0"
    with open(dst, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    rep = _replay(runs, dst, "r_vp1_closed")
    assert rep["mode"] == "field_commands"
    x = read_topics(rep["twin_bag"], [T.POSITION])[T.POSITION][1]
    assert np.max(np.abs(x - x[0])) < 0.05                      # did not move
    # ...while the field vehicle (Vp1 open) travelled: the position error is the whole run's
    xf = read_topics(runs["nominal_run"], [T.POSITION])[T.POSITION][1]
    assert rep["signals"]["x"]["true"]["max_abs"] > 0.9 * (xf[-1] - xf[0]) > 50.0


def test_error_stats_against_a_hand_computed_case():
    t_f = np.array([0.0, 0.5, 1.0, 1.5, 3.0])          # 3.0 is outside the twin's span: left out
    y_f = np.array([0.0, 1.0, 1.0, 2.0, 9.0])
    st = error_stats(t_f, y_f, [0.0, 2.0], [0.0, 4.0])  # twin: y = 2 t
    e = np.array([0.0, 0.0, 1.0, 1.0])                  # twin - field at 0, 0.5, 1, 1.5
    assert st["n"] == 4
    assert st["rms"] == pytest.approx(math.sqrt(np.mean(e ** 2)))
    assert st["max_abs"] == 1.0 and st["t_max_abs_s"] == 1.0
    assert st["mean"] == pytest.approx(0.5)
    assert error_stats([5.0], [1.0], [0.0, 2.0], [0.0, 4.0])["n"] == 0


def test_replay_cli_from_a_csv_writes_report_and_plots(runs, tmp_path, capsys):
    out = str(tmp_path / "cli")
    assert cli_main(["replay", runs["nominal_csv"], "--out", out, "--duration", "5", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rep["field_bag"] == os.path.join(out, "field_bag") and rep["duration_s"] == 5.0
    assert rep["signals"]["x"]["measured"]["n"] == 100        # 5 s of field data compared
    for name in ("x", "v", "a", "p1al", "p2al"):
        with open(rep["plots"][name], "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    assert os.path.isfile(os.path.join(out, "report.json"))
    # again into the same directory: the twin bag exists -> one line, exit 2
    assert cli_main(["replay", os.path.join(out, "field_bag"), "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1
    assert cli_main(["replay", str(tmp_path / "nothing"), "--out", str(tmp_path / "o2")]) == 2
    assert "not a field bag" in capsys.readouterr().err
    assert cli_main(["replay", runs["nominal_csv"], "--out", str(tmp_path / "o3"),
                 "--set", "aeromovel_plant.vehicle.mass_kg=-5.0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "vehicle.mass_kg" in err and "accepted" in err


def test_start_s_aligns_a_field_log_that_starts_later(runs, tmp_path):
    """The same field data logged with t_s + 100 s, imported as they are (time base relative: the
    auto time base would rebase a log starting after 60 s) and replayed with start_s = 100 s
    compare the same as the original."""
    shifted = str(tmp_path / "shifted.csv")
    with open(runs["nominal_csv"], newline="") as f:
        rows = list(csv.reader(f))
    for r in rows[1:]:
        r[0] = repr(float(r[0]) + 100.0)
    with open(shifted, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    a = _replay(runs, runs["nominal_csv"], "r_unshifted")["signals"]
    b = _replay(runs, shifted, "r_shifted", start_s=100.0, time_base="relative")
    assert b["duration_s"] == pytest.approx(DURATION_S)
    for key in ("x", "p1al"):
        assert b["signals"][key]["true"]["n"] == a[key]["true"]["n"]
        assert b["signals"][key]["true"]["rms"] == pytest.approx(a[key]["true"]["rms"], rel=1e-6)


def test_params_and_sets_for_the_replaced_sequencer_do_not_stop_a_command_replay(runs):
    here = os.path.dirname(os.path.abspath(__file__))
    porto = os.path.join(os.path.dirname(here), "config", "porto_alegre.yaml")
    rep = _replay(runs, runs["commands_csv"], "r_params", params_files=[porto],
                  sets=["aeromovel_trip_sequencer.dwell_s=10.0", "aeromovel_sensors.seed=7"])
    assert rep["mode"] == "field_commands"
    assert any("dwell_s" in n and "ignored" in n for n in rep["notes"])
    assert rep["signals"]["x"]["true"]["max_abs"] <= 0.016 + 1e-6


# ------------------------------------------------- a field log against the twin's start (user trial)

def _edit_csv(src, dst, keep=lambda t: True, edit=None, drop_columns=()):
    """A copy of the CSV ``src`` with the rows whose time ``keep`` refuses left out, ``edit(ix, r)``
    applied to each row and ``drop_columns`` removed; returns the path and its data rows."""
    with open(src, newline="") as f:
        rows = [r for r in csv.reader(f) if r and not r[0].startswith("#")]
    head, body = rows[0], [r for r in rows[1:] if keep(float(r[0]))]
    ix = {c: i for i, c in enumerate(head)}
    for r in body:
        if edit:
            edit(ix, r)
    cols = [i for i, c in enumerate(head) if c not in drop_columns]
    with open(dst, "w", newline="") as f:
        w = csv.writer(f)
        for r in [head] + body:
            w.writerow([r[i] for i in cols])
    return str(dst), [dict(zip(head, r)) for r in body]


def test_the_twins_own_run_has_no_field_checks_and_field_times_are_twin_times_plus_start(
        runs, tmp_path):
    """A log that starts at rest where the twin starts gives no start or quality warning; every
    twin-clock time of the report has its field-clock twin = it + the alignment's start_s."""
    def later(ix, r):             # the logger started 2 s before the run
        r[ix["t_s"]] = repr(float(r[ix["t_s"]]) + 2.0)
    path, _ = _edit_csv(runs["commands_csv"], tmp_path / "later.csv", edit=later)
    rep = _replay(runs, path, "r_clock", time_base="relative")
    assert rep["checks"] == [] and "field log's clock" in rep["clocks"]
    start = rep["start_s"]
    assert start == pytest.approx(2.0) and rep["alignment"]["method"] == "command_edge"
    for name, entry in rep["signals"].items():
        for kind in ("measured", "true"):
            st = entry[kind]
            for key in ("t_max_abs_s", "t_start_s", "t_end_s"):
                assert st["field_" + key] == pytest.approx(st[key] + start, abs=1e-12), (name, key)
    assert rep["signals"]["x"]["measured"]["field_t_end_s"] == pytest.approx(DURATION_S + 2.0,
                                                                             abs=0.06)


def test_a_log_that_starts_mid_run_is_one_warning_naming_its_first_x_and_v(runs, tmp_path,
                                                                         capsys):
    """The log's first 12 s cut (the vehicle moving by then): one warning line naming the first
    sample's x and v (the CSV's first row) and that the log starts mid-run."""
    path, rows = _edit_csv(runs["commands_csv"], tmp_path / "mid.csv", keep=lambda t: t >= 12.0)
    first = next(r for r in rows if r["x"] not in ("", "nan"))
    assert float(first["v"]) > 1.0                        # moving: the case under test
    assert cli_main(["replay", path, "--out", str(tmp_path / "r"), "--force", "--duration", "4",
                     "--no-plots", "--time-base", "offset"]) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "does not start where the twin starts" in ln]
    assert len(lines) == 1, err
    assert f"x = {float(first['x']):.5g} m, v = {float(first['v']):.4g} m/s" in lines[0]
    assert "starts mid-run" in lines[0] and "--start" in lines[0]


def test_an_x_measured_from_fazenda_warns_at_the_start_and_in_the_alignment_quality(runs,
                                                                                  tmp_path):
    """x written from the other end (655 m - x), no v column: the start check names x at the
    other station, and the alignment quality (x against the twin's) is negative: 'x runs the
    other way'."""
    def from_fazenda(ix, r):
        if r[ix["x"]] not in ("", "nan"):
            r[ix["x"]] = repr(655.0 - float(r[ix["x"]]))
    path, _ = _edit_csv(runs["commands_csv"], tmp_path / "l14.csv", edit=from_fazenda,
                        drop_columns=("v", "a"))
    rep = _replay(runs, path, "r_fazenda")
    assert rep["alignment"]["quality"] < -0.9
    assert len(rep["checks"]) == 2, rep["checks"]
    assert "x = 655 m, v not logged" in rep["checks"][0]
    assert "is x measured from Fazenda?" in rep["checks"][0]
    assert "x runs the other way" in rep["checks"][1] and "< 0.9" in rep["checks"][1]


def test_the_start_check_tolerates_the_encoder_and_a_vehicle_at_rest():
    """compare.start_check against its thresholds: within START_X_TOL_M and START_V_TOL_MPS of the
    twin's start nothing; beyond either, one line."""
    tol_x, tol_v = compare.START_X_TOL_M, compare.START_V_TOL_MPS
    assert compare.start_check({"x": (0.0, 0.032, 0.0), "v": (0.0, 0.0, 0.0)}) is None
    assert compare.start_check({"x": (0.0, 0.99 * tol_x, 0.0), "v": (0.0, 0.99 * tol_v, 0.0)}) \
        is None
    assert "check the origin and sign of x" in compare.start_check({"x": (0.0, 1.01 * tol_x, 0.0)})
    assert "starts mid-run" in compare.start_check({"x": (0.0, 0.0, 0.0),
                                                    "v": (0.0, 1.01 * tol_v, 0.0)})
