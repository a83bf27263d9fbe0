"""pneumatic-twins sweep (issue 10): specs and plans, reproducibility, the seed reaching the sensor
noise, failure rows, --resume, the local pool and a Dask LocalCluster giving the serial table, bags on
request, the bad-key error before any run, the anti-stall verdicts, sweep-plot."""
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from twin_runtime import cli as cli_mod
from twin_runtime.params import ParameterError, parse_set
from twin_runtime.sweep import table as tbl
from twin_runtime.sweep.driver import run_sweep, validate
from twin_runtime.sweep.engine import flatten_summary, select_fields
from twin_runtime.sweep.spec import (SweepSpec, format_set, load_spec_file, parse_vary, plan_runs,
                                     run_seed)

HERE = Path(__file__).resolve().parent
CONFIG = HERE.parent / "config"

STEP = ["antistall_compressor.mode=step"]


def antistall_spec(vary, runs=1, seed=0, duration=0.3, **kw):
    return SweepSpec(graph="antistall", vary=[parse_vary(v) for v in vary], runs=runs, seed=seed,
                     duration_s=duration, sets=list(STEP), **kw)


def table_wo_wall(out):
    t = tbl.read_table(out)          # results.parquet with pyarrow, else results.csv
    t.pop("wall_time_s")
    t.pop("cpu_time_s")
    return t


# --------------------------------------------------------------------------- specs, plans

def test_vary_kinds_and_grid_product_first_key_slowest():
    spec = SweepSpec(vary=[parse_vary("a.x=list:1,2"), parse_vary("a.y=linspace:0:1:3"),
                           parse_vary("a.z=uniform:10:20")], runs=2, seed=4)
    plan = plan_runs(spec)
    assert len(plan) == 2 * 3 * 2
    assert [p["overrides"]["a.x"] for p in plan] == [1] * 6 + [2] * 6
    assert [p["overrides"]["a.y"] for p in plan[:6]] == [0.0, 0.0, 0.5, 0.5, 1.0, 1.0]
    z = [p["overrides"]["a.z"] for p in plan]
    assert all(10 <= v < 20 for v in z) and len(set(z)) == len(z)
    assert [p["run"] for p in plan] == list(range(12))
    assert plan == plan_runs(spec)                       # a pure function of the spec
    assert [p["seed"] for p in plan] == [run_seed(4, i) for i in range(12)]
    assert len({p["seed"] for p in plan}) == 12


def test_lhs_puts_one_draw_in_each_stratum_each_key_shuffled_on_its_own():
    n = 20
    spec = SweepSpec(vary=[parse_vary("a.u=uniform:0:1"), parse_vary("a.n=normal:5:2"),
                           parse_vary("a.t=truncnormal:0:1:-0.5:2")], runs=n, seed=1, lhs=True)
    plan = plan_runs(spec)
    from scipy import stats
    u = np.array([p["overrides"]["a.u"] for p in plan])
    nn = stats.norm.cdf([p["overrides"]["a.n"] for p in plan], 5, 2)
    t = np.array([p["overrides"]["a.t"] for p in plan])
    tt = stats.truncnorm.cdf(t, -0.5, 2.0)
    strata = [tuple(np.floor(col * n).astype(int)) for col in (u, nn, tt)]
    for st in strata:
        assert sorted(st) == list(range(n))
    assert t.min() >= -0.5 and t.max() <= 2.0
    # the strata paired at random: each key's own permutation of them (in stratum order they
    # would be perfectly correlated from key to key)
    assert len(set(strata)) == 3 and tuple(range(n)) not in strata


@pytest.mark.parametrize("text", ["a.x", "a.x=unif:0:1", "a.x=uniform:1:0", "a.x=normal:0:-1",
                                  "a.x=linspace:0:1:2.5", "a.x=list:", "a.x=uniform:0:b",
                                  "nodot=list:1"])
def test_bad_vary_spec_is_one_line_parameter_error(text):
    with pytest.raises(ParameterError) as e:
        parse_vary(text)
    assert "\n" not in e.value.line() and e.value.line().startswith("error: ")


@pytest.mark.parametrize("text", ["a.x=uniform:2:2", "a.x=truncnormal:5:1:3:3"])
def test_a_random_range_of_no_width_is_refused_as_lo_not_below_hi(text):
    """uniform:LO:HI and truncnormal's bounds need LO < HI: equal bounds (no range to draw from)
    are the same one-line refusal as reversed ones; a width of 1e-9 is a range."""
    with pytest.raises(ParameterError) as e:
        parse_vary(text)
    assert e.value.line().endswith("accepted LO < HI"), e.value.line()
    assert parse_vary("a.x=uniform:2:2.000000001").args == (2.0, 2.000000001)


def test_the_linear_verdicts_slowest_pole_is_the_rightmost_eigenvalue_of_the_nonlinear_jacobian():
    """``linear.slowest_pole_re`` is the real part of the pole nearest the imaginary axis (the
    largest real part: the mode that decays last), checked against the eigenvalues of the
    non-linear model's central-difference Jacobian at the same steady state (independent of the
    analytic linearisation; the poles span -2.5e5 .. -1 1/s)."""
    from antistall_twin.analysis.sweep_summary import _linear_verdicts
    from antistall_twin.model.linear import numeric_jacobian
    from antistall_twin.model.params import AntistallParams
    from antistall_twin.model.steady import steady_state
    p = AntistallParams()
    ev = np.linalg.eigvals(numeric_jacobian(p, steady_state(p, p.p2_0, p.pH_0))[0])
    lin = _linear_verdicts(p, p.p2_0, p.pH_0)["linear"]
    assert lin["slowest_pole_re"] == pytest.approx(float(np.max(ev.real)), rel=1e-5)
    assert lin["stable"] is bool(np.max(ev.real) < 0.0) is True


def test_format_set_reads_back_exactly():
    for v in (0.1, 1e-05, 12345.678901234567, -3.0, 7, "step", True, 2.5e-300):
        assert parse_set(format_set("n.k", v))[2] == v


def test_flatten_names_events_and_indexes_legs():
    s = {"events": [{"name": "ramp", "t_s": 1.0}, {"name": "stop", "t_s": 2.0},
                    {"name": "ramp", "t_s": 3.0}], "legs": [{"x": 1.5}], "arr": np.float64(2.0)}
    f = flatten_summary(s)
    assert f == {"events.ramp.0.t_s": 1.0, "events.stop.0.t_s": 2.0, "events.ramp.1.t_s": 3.0,
                 "legs.0.x": 1.5, "arr": 2.0}
    assert select_fields(f, ["events.ramp", "legs.0.x", "missing"]) == {
        "events.ramp.0.t_s": 1.0, "events.ramp.1.t_s": 3.0, "legs.0.x": 1.5, "missing": None}


def test_spec_file(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("vary:\n  antistall_plant.actuator.xi: [20000.0, 90000.0]\n"
                 "  antistall_plant.actuator.S_C: uniform:0.003:0.005\nruns: 3\nseed: 7\n"
                 "set: [antistall_compressor.mode=step]\nduration_s: 0.5\n")
    s = load_spec_file(p)
    assert [v.kind for v in s.vary] == ["list", "uniform"] and s.runs == 3 and s.seed == 7
    assert len(plan_runs(s)) == 6
    p.write_text("vary: {a.x: 'uniform:2:1'}\n")
    with pytest.raises(ParameterError) as e:
        load_spec_file(p)
    assert "s.yaml" in e.value.line()


# --------------------------------------------------------------------------- runs

def test_same_seed_same_table_other_seed_other_draws(tmp_path):
    vary = ["antistall_plant.actuator.xi=uniform:20000:100000"]
    a, b, c = (run_sweep(antistall_spec(vary, runs=3, seed=s, duration=1.3), str(tmp_path / d),
                         engine="serial") for s, d in ((11, "a"), (11, "b"), (12, "c")))
    assert a["ok"] == b["ok"] == 3 and a["failed"] == 0
    ta, tb, tc = (table_wo_wall(str(tmp_path / d)) for d in "abc")
    assert ta == tb
    assert ta["antistall_plant.actuator.xi"] != tc["antistall_plant.actuator.xi"]
    assert ta["run.y_final_m"] != tc["run.y_final_m"]      # the xi reached the plant
    cols = list(ta)
    assert cols[:6] == ["run", "antistall_plant.actuator.xi", "seed", "status", "error",
                        "sim_time_s"]


def test_run_seed_reaches_the_sensor_noise(tmp_path):
    """The sweep sets every node's `seed` parameter to the run's seed: same seed, same noise."""
    graph = tmp_path / "noise.graph.yaml"
    nodes = "".join(f"  - name: {n}\n    executable: {n}\n    params: [{CONFIG / 'porto_alegre.yaml'}]\n"
                    for n in ("aeromovel_plant", "aeromovel_sensors", "aeromovel_trip_sequencer"))
    graph.write_text(f"graph: noise\nduration_s: 0.3\nsummary: sweep_helpers:MeasuredNoise\n"
                     f"nodes:\n{nodes}")
    spec = SweepSpec(graph=str(graph), runs=3, seed=5)
    _, _, seed_keys = validate(spec)
    # the membrane sensors' noise and the phonic wheels' edge jitter
    assert seed_keys == ["aeromovel_sensors.seed", "aeromovel_sensors.wheel_sensor.seed"]
    run_sweep(spec, str(tmp_path / "a"), engine="serial")
    t = tbl.read_table(str(tmp_path / "a"))
    p = [[t[f"p1al_pa.{k}"][i] for k in range(5)] for i in range(3)]
    assert p[0] != p[1] != p[2]
    spec2 = SweepSpec(graph=str(graph), runs=3, seed=5,
                      sets=[f"aeromovel_sensors.seed={run_seed(5, 1)}"])
    _, _, keys2 = validate(spec2)
    assert keys2 == ["aeromovel_sensors.wheel_sensor.seed"]   # a fixed seed is left alone
    run_sweep(spec2, str(tmp_path / "b"), engine="serial")
    t2 = tbl.read_table(str(tmp_path / "b"))
    assert [t2[f"p1al_pa.{k}"][0] for k in range(5)] == p[1]


def test_bad_combination_is_a_failed_row_and_the_sweep_goes_on(tmp_path):
    # each value is inside its own range; 9e4 Pa is below the ambient pH_0: a cross-field error
    res = run_sweep(antistall_spec(["antistall_plant.operating_point.p2_0=list:5e5,9e4,4.5e5"]),
                    str(tmp_path / "s"), engine="serial")
    assert (res["runs"], res["ok"], res["failed"]) == (3, 2, 1)
    t = tbl.read_table(str(tmp_path / "s"))
    assert t["status"] == ["ok", "failed", "ok"]
    assert t["error"][0] is None and t["error"][2] is None
    err = t["error"][1]
    assert ("antistall_plant" in err and "operating_point.p2_0" in err and "90000" in err
            and "> operating_point.pH_0 = 101325 Pa" in err)
    assert t["run.y_final_m"][1] is None and t["run.y_final_m"][0] is not None


@pytest.mark.parametrize("vary, bad", [
    ("aeromovel_plant.vehicle.mass_kg=uniform:-100:5620", "-100"),
    ("aeromovel_plant.vehicle.mass_kg=list:5620,0", "0"),
    ("aeromovel_plant.vehicle.mass_kg=linspace:-10:10:3", "-10"),
    ("aeromovel_plant.vehicle.mass_kg=normal:6000:2000", "-2000"),
    ("aeromovel_plant.vehicle.mass_kg=truncnormal:6000:500:-1:9000", "-1"),
])
def test_a_varied_range_outside_the_accepted_one_is_refused_before_the_first_run(tmp_path, capsys,
                                                                                  vary, bad):
    out = tmp_path / "s"
    rc = cli_mod.main(["sweep", "aeromovel", "--out", str(out), "--vary", vary, "--runs", "3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("error: --vary: node 'aeromovel_plant': key 'vehicle.mass_kg'")
    assert f"accepted > 0 kg: its value {bad} is outside" in err[0]
    assert ("use truncnormal" in err[0]) == vary.split("=")[1].startswith("normal")
    assert not out.exists()


@pytest.mark.parametrize("item", ["nan", "abc"])
def test_a_listed_value_that_is_not_a_number_is_refused_in_one_line(tmp_path, capsys, item):
    """``list:nan,5`` (YAML reads nan as text) is the one-line error, not a traceback."""
    out = tmp_path / "s"
    rc = cli_mod.main(["sweep", "aeromovel", "--out", str(out), "--vary",
                       f"aeromovel_plant.vehicle.mass_kg=list:{item},5620", "--runs", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("error: --vary: node 'aeromovel_plant': key 'vehicle.mass_kg'")
    assert f"its value '{item}' is not a number" in err[0]
    assert not out.exists()


def test_a_varied_range_in_tonnes_for_kg_runs_with_the_hint_line(tmp_path, capsys):
    """``uniform:5.62:10.922`` for mass_kg (tonnes typed) is inside the accepted range: the sweep
    runs, after one hint line naming the key and the x 1000 that fits, as ``run --set`` says."""
    out = tmp_path / "s"
    rc = cli_mod.main(["sweep", "aeromovel", "--out", str(out), "--vary",
                       "aeromovel_plant.vehicle.mass_kg=uniform:5.62:10.922", "--runs", "1",
                       "--duration", "0.1"])
    err = capsys.readouterr().err
    assert rc == 0, err
    (h,) = [ln for ln in err.splitlines() if "hint:" in ln]
    assert h == ("--vary: node 'aeromovel_plant': hint: key 'vehicle.mass_kg' = 5.62 kg is outside "
                 "what such a system has (2000..30000 kg); x 1000 gives 5620 kg: tonnes, kPa or "
                 "km typed?")


def test_resume_runs_the_rest_and_gives_the_uninterrupted_table(tmp_path):
    vary = ["antistall_plant.actuator.xi=linspace:20000:100000:5"]
    full = run_sweep(antistall_spec(vary), str(tmp_path / "full"), engine="serial")
    out = str(tmp_path / "part")

    def interrupt(done, total, failed):          # Ctrl-C (SIGTERM too) after the second row
        if done == 2:
            raise KeyboardInterrupt
    part = run_sweep(antistall_spec(vary), out, engine="local", workers=2, progress=interrupt)
    assert part["runs"] == 2 and part["interrupted"]
    assert len(tbl.read_table(out)["run"]) == 2           # what finished is in the table
    with open(os.path.join(out, tbl.JOURNAL), "a") as f:
        f.write('{"run": 4, "seed": 1, "sta')               # a line torn by a kill
    with pytest.raises(ParameterError, match="--resume"):
        run_sweep(antistall_spec(vary), out, engine="serial")
    with pytest.raises(ParameterError, match="different 'vary'"):
        run_sweep(antistall_spec(["antistall_plant.actuator.xi=linspace:20000:100000:6"]), out,
                  engine="serial", resume=True)
    rest = run_sweep(antistall_spec(vary), out, engine="serial", resume=True)
    assert (rest["resumed"], rest["runs"], rest["interrupted"]) == (2, 5, False)
    assert full["runs"] == 5
    assert table_wo_wall(out) == table_wo_wall(str(tmp_path / "full"))


def test_local_pool_gives_the_serial_table(tmp_path):
    spec = lambda: antistall_spec(["antistall_plant.actuator.xi=uniform:20000:100000"], runs=4,
                                  seed=3)
    run_sweep(spec(), str(tmp_path / "serial"), engine="serial")
    res = run_sweep(spec(), str(tmp_path / "local"), engine="local", workers=2)
    assert res["ok"] == 4
    assert table_wo_wall(str(tmp_path / "local")) == table_wo_wall(str(tmp_path / "serial"))


def test_dask_local_cluster_gives_the_serial_table(tmp_path):
    pytest.importorskip("distributed")
    spec = lambda: antistall_spec(["antistall_plant.operating_point.p2_0=list:5e5,9e4,4.5e5"])
    run_sweep(spec(), str(tmp_path / "serial"), engine="serial")
    res = run_sweep(spec(), str(tmp_path / "dask"), engine="dask", workers=1)
    assert (res["ok"], res["failed"]) == (2, 1)
    assert table_wo_wall(str(tmp_path / "dask")) == table_wo_wall(str(tmp_path / "serial"))
    # an existing cluster, by its scheduler address (--scheduler)
    import logging
    from distributed import LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None,
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},   # not port 8787: a
                      silence_logs=logging.ERROR) as cluster:  # sweep beside it (xdist) warned
        run_sweep(spec(), str(tmp_path / "sched"), engine="dask",
                  scheduler=cluster.scheduler_address)
    assert table_wo_wall(str(tmp_path / "sched")) == table_wo_wall(str(tmp_path / "serial"))


def test_a_dask_sweep_beside_another_cluster_prints_nothing_on_stderr(tmp_path):
    """The sweep's LocalCluster takes no fixed port: with 8787 (distributed's default HTTP port)
    held by another process, e.g. another cluster, it used to warn on stderr."""
    pytest.importorskip("distributed")
    import socket
    import subprocess
    import sys
    held = socket.socket()
    try:
        held.bind(("0.0.0.0", 8787))
        held.listen()
    except OSError:
        pass                                  # already held by someone else: the same situation
    try:
        r = subprocess.run([sys.executable, "-m", "twin_runtime.cli", "sweep", "antistall", "--out",
                            str(tmp_path / "s"), "--engine", "dask", "--workers", "1", "--runs", "2",
                            "--duration", "0.05",
                            "--vary", "antistall_plant.actuator.xi=list:20000.0,30000.0"],
                           capture_output=True, text=True, timeout=300)
    finally:
        held.close()
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""


def test_bags_only_for_failed_and_every_kth_run(tmp_path):
    pytest.importorskip("mcap")
    out = str(tmp_path / "s")
    spec = antistall_spec(["antistall_plant.actuator.xi=list:20000.0,30000.0,40000.0,50000.0"],
                          duration=0.05)
    run_sweep(spec, out, engine="serial", record_every=3)
    t = tbl.read_table(out)
    assert sorted(os.listdir(os.path.join(out, "bags"))) == ["run_000000", "run_000003"]
    assert os.path.exists(os.path.join(out, "bags", "run_000003", "metadata.yaml"))
    out2 = str(tmp_path / "f")
    run_sweep(antistall_spec(["antistall_plant.operating_point.p2_0=list:5e5,9e4"], duration=0.05),
              out2, engine="serial", record_failed=True)
    assert os.listdir(os.path.join(out2, "bags")) in ([], ["run_000001"])
    assert not os.path.exists(os.path.join(out2, "bags", "run_000000"))
    assert t["status"] == ["ok"] * 4
    run_sweep(antistall_spec(["antistall_plant.actuator.xi=list:1.0"]), str(tmp_path / "n"),
              engine="serial")
    assert not os.path.exists(os.path.join(str(tmp_path / "n"), "bags"))


# --------------------------------------------------------------------------- CLI

def test_cli_bad_key_fails_before_the_first_run_with_one_line(tmp_path, capsys):
    out = tmp_path / "s"
    rc = cli_mod.main(["sweep", "antistall", "--out", str(out), "--vary",
                       "antistall_plant.actuator.S_X=list:0.003,0.004"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith("error: --vary: node 'antistall_plant': key 'actuator.S_X'")
    assert "did you mean 'actuator.S_C'" in err[0]
    assert not (out / tbl.JOURNAL).exists()
    rc = cli_mod.main(["sweep", "antistall", "--out", str(out), "--set",
                       "antistall_plant.actuator.nope=1.0", "--vary",
                       "antistall_plant.actuator.xi=list:1.0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "actuator.nope" in err[0]
    rc = cli_mod.main(["sweep", "antistall", "--out", str(out), "--vary",
                       "antistall_plant.actuator.xi=gauss:1:2"])
    assert rc == 2 and "unknown kind" in capsys.readouterr().err


def test_cli_json_line(tmp_path, capsys):
    rc = cli_mod.main(["sweep", "antistall", "--out", str(tmp_path / "s"), "--vary",
                       "antistall_plant.actuator.xi=list:30000.0,60000.0", "--set", STEP[0],
                       "--duration", "0.2", "--engine", "serial", "--json",
                       "--collect", "run.stable", "linear"])
    lines = capsys.readouterr().out.strip().splitlines()
    assert rc == 0 and len(lines) == 1
    res = json.loads(lines[0])
    assert (res["runs"], res["failed"]) == (2, 0) and res["wall_time_s"] > 0
    assert res["table"]["csv"].endswith("results.csv")
    cols = list(tbl.read_table(res["table"]["csv"]))
    assert [c for c in cols if "." in c and not c.startswith("antistall_plant")] == [
        "run.stable", "linear.stable", "linear.periodic", "linear.slowest_pole_re"]


# --------------------------------------------------------------------------- anti-stall verdicts

def test_response_verdicts_on_known_responses():
    from antistall_twin.analysis.sweep_summary import response_verdicts
    t = np.linspace(0, 10, 2001)
    y0, dy = 1e-3, 5e-4
    step = t >= 1.0
    tau = np.where(step, t - 1.0, 0.0)
    aper = y0 + dy * (1 - np.exp(-3 * tau)) * step
    osc = y0 + dy * (1 - np.exp(-0.8 * tau) * np.cos(6 * tau)) * step
    grow = y0 + dy * (1 - np.exp(0.3 * tau) * np.cos(6 * tau)) * step
    a, o, g = (response_verdicts(t, y, 1.0) for y in (aper, osc, grow))
    assert (a["stable"], a["periodic"]) == (True, False)
    assert (o["stable"], o["periodic"]) == (True, True) and o["overshoot_pct"] > 10
    assert g["stable"] is False
    assert a["settling_time_s"] == pytest.approx(-math.log(0.02) / 3, abs=0.02)


def test_antistall_runs_agree_with_the_linear_model(tmp_path):
    """At the default set the twin is stable and aperiodic (docs/model-notes.md, fig. 4b with the
    derived sign): the run's verdict and the linearised model's agree over an (S_C, xi) grid."""
    run_sweep(antistall_spec(["antistall_plant.actuator.S_C=list:0.003,0.005",
                              "antistall_plant.actuator.xi=list:26320.0,98230.0"], duration=3.0),
              str(tmp_path / "s"), engine="serial")
    t = tbl.read_table(str(tmp_path / "s"))
    assert t["status"] == ["ok"] * 4
    assert t["run.stable"] == t["linear.stable"] == t["simplified.stable"] == [True] * 4
    assert t["run.periodic"] == t["simplified.periodic"] == [False] * 4
    assert all(s > 0 for s in t["run.step_m"])


def test_sweep_plot_map_with_analytic_and_hist(tmp_path, capsys, saved_figures):
    out = str(tmp_path / "s")
    run_sweep(antistall_spec(["antistall_plant.actuator.S_C=list:0.003,0.005",
                              "antistall_plant.actuator.xi=list:30000.0,90000.0"], duration=0.2),
              out, engine="serial")
    png = str(tmp_path / "map.png")
    rc = cli_mod.main(["sweep-plot", out, "--map", "antistall_plant.actuator.S_C",
                       "antistall_plant.actuator.xi", "run.stable+run.periodic", "--analytic",
                       "--out", png])
    assert rc == 0 and os.path.getsize(png) > 10000
    saved = saved_figures
    rc = cli_mod.main(["sweep-plot", os.path.join(out, "results.csv"), "--hist", "run.y_final_m"])
    assert rc == 0 and os.path.exists(os.path.join(out, "hist.png"))
    ax = saved[-1].axes[0]
    assert ax.get_xlabel() == "run.y_final_m [m]" and ax.get_ylabel() == "runs per bin"
    assert sum(p.get_height() for p in ax.patches) == 4            # every run in one bin
    rc = cli_mod.main(["sweep-plot", out, "--hist", "nope"])
    assert rc == 2 and "'nope' is not in the table" in capsys.readouterr().err


def test_sweep_plot_unknown_field_names_the_closest_and_where_all_are_listed(tmp_path):
    """A field not in the table: one line with the closest names ("did you mean") and the file
    whose first line lists every column, not the 70 names themselves."""
    from twin_runtime.params import display_path
    from twin_runtime.sweep.plot import plot_table
    names = ["run", "seed", "status"] + [f"run.metric_{i:02d}" for i in range(60)] + [
        "run.y_final_m", "run.y_max_m", "aeromovel_plant.vehicle.mass_kg"]
    d = tmp_path / "sw"
    d.mkdir()
    (d / "results.csv").write_text(",".join(names) + "\n" + ",".join(["0", "1", "ok"] + ["1.0"] * (
        len(names) - 3)) + "\n")
    for table in (str(d), str(d / "results.csv")):
        with pytest.raises(ParameterError) as e:
            plot_table(table, hist=["run.y_finl_m"], out=str(tmp_path / "h.png"))
        line = e.value.line()
        assert "\n" not in line and line.startswith("error: field 'run.y_finl_m' is not in the table; "
                                                    "did you mean 'run.y_final_m'")
        assert line.endswith(f"(all {len(names)} columns: the first line of "
                             f"{display_path(d / 'results.csv')})")
        assert "run.metric_07" not in line          # not the whole list
    with pytest.raises(ParameterError) as e:     # the last part of a dotted name is matched too
        plot_table(str(d), hist=["mass_kg"], out=str(tmp_path / "h.png"))
    assert "did you mean 'aeromovel_plant.vehicle.mass_kg'?" in e.value.line()


def test_summary_says_when_the_parquet_table_was_not_written():
    import io
    from twin_runtime.sweep.driver import print_summary
    res = {"graph": "g", "interrupted": False, "runs": 1, "planned": 1, "failed": 0,
           "wall_time_s": 1.0, "resumed": 0, "table": {"csv": "s/results.csv", "parquet": None}}
    buf = io.StringIO()
    print_summary(res, buf)
    lines = buf.getvalue().splitlines()
    assert lines[1] == "csv: s/results.csv"
    assert lines[2].startswith("parquet: not written: pyarrow is not installed")
    buf = io.StringIO()
    print_summary({**res, "table": {"csv": "c", "parquet": "p"}}, buf)
    assert "not written" not in buf.getvalue() and "parquet: p" in buf.getvalue()


def test_ctrl_c_on_a_dask_sweep_ends_it_cleanly_without_worker_tracebacks(tmp_path):
    """A terminal's Ctrl-C is SIGINT to the whole process group: the driver, the LocalCluster's
    nannies and workers. Only the driver acts on it: exit 130, the rows done are in the table,
    and nothing on stderr (it used to be ~45 lines of KeyboardInterrupt tracebacks). One worker:
    its nanny and worker take the signal as each of several would (the same handler in every
    worker process), and each worker more is a process start (~1.5 CPU-s) and nothing else."""
    pytest.importorskip("distributed")
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "s"
    proc = subprocess.Popen(
        [sys.executable, "-m", "twin_runtime.cli", "sweep", "aeromovel", "--out", str(out),
         "--engine", "dask", "--workers", "1", "--runs", "400", "--duration", "30",
         "--vary", "aeromovel_plant.vehicle.mass_kg=uniform:5620:10922"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    journal = out / tbl.JOURNAL
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and len(journal.read_text().splitlines()) >= 4:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=600)    # the runs in flight end first
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert stderr == ""
    assert "sweep interrupted" in stdout
    t = tbl.read_table(str(out))
    assert 4 <= len(t["run"]) < 400 and set(t["status"]) == {"ok"}


def test_the_results_table_has_each_runs_last_journal_row(tmp_path):
    """A run journaled twice (a failed attempt, then the resumed run's success) is one row of the
    table with the second attempt's status and fields; a torn last line (a kill mid-write) is
    skipped: read back with the csv module."""
    import csv
    rows = [{"run": 0, "overrides": {"k": 1.0}, "seed": 7, "status": "ok", "fields": {"e": 1.5}},
            {"run": 1, "overrides": {"k": 2.0}, "seed": 8, "status": "error", "error": "boom",
             "fields": {}},
            {"run": 1, "overrides": {"k": 2.0}, "seed": 8, "status": "ok", "fields": {"e": 2.5}}]
    with open(tmp_path / tbl.JOURNAL, "w") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
        f.write('{"run": 1, "status": "er')
    got = tbl.read_rows(str(tmp_path))
    assert sorted(got) == [0, 1] and got[1]["status"] == "ok" and got[1]["fields"] == {"e": 2.5}
    out = tbl.write_tables(str(tmp_path), got, ["k"])
    with open(out["csv"], newline="") as f:
        table = list(csv.DictReader(f))
    assert [(r["run"], r["status"], r["error"], r["e"]) for r in table] == [("0", "ok", "", "1.5"),
                                                                        ("1", "ok", "", "2.5")]


def test_truncnormal_draws_stay_in_their_bounds_with_the_truncated_normals_mean():
    """truncnormal:MEAN:SD:LO:HI with MEAN, SD other than 0, 1 (scipy's bounds are in standard
    units): 2000 draws inside [LO, HI], their mean the truncated normal's
    mu + sd (phi(a) - phi(b)) / (Phi(b) - Phi(a)) within 4 standard errors."""
    n = 2000
    t = np.array([p["overrides"]["a.t"] for p in
                  plan_runs(SweepSpec(vary=[parse_vary("a.t=truncnormal:10:2:9:14")], runs=n, seed=3))])
    assert t.min() >= 9.0 and t.max() <= 14.0
    a, b = (9.0 - 10.0) / 2.0, (14.0 - 10.0) / 2.0
    phi = lambda z: math.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)
    Phi = lambda z: 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))
    Z = Phi(b) - Phi(a)
    mean = 10.0 + 2.0 * (phi(a) - phi(b)) / Z
    var = 4.0 * (1.0 + (a * phi(a) - b * phi(b)) / Z - ((phi(a) - phi(b)) / Z) ** 2)
    assert abs(t.mean() - mean) < 4.0 * math.sqrt(var / n)


def test_a_linspace_of_no_points_is_refused_before_any_run():
    with pytest.raises(ParameterError) as e:
        parse_vary("a.x=linspace:0:1:0")
    assert "N = '0': accepted an integer >= 1" in e.value.line()


def test_region_codes_unstable_whatever_the_periodicity_unknown_without_stability():
    from twin_runtime.sweep.plot import region_codes
    z = region_codes([False, False, True, True, True, None], [None, True, True, False, None, True])
    np.testing.assert_array_equal(z, [0.0, 0.0, 1.0, 2.0, np.nan, np.nan])


def test_the_map_grid_puts_each_value_in_the_row_of_its_y_and_the_column_of_its_x():
    from twin_runtime.sweep.plot import _grid
    xs = np.array([1.0, 2.0, 3.0] * 2)
    ys = np.repeat([10.0, 20.0], 3)
    order = [4, 0, 5, 2, 1, 3]                              # the runs in any order
    ux, uy, Z = _grid(xs[order], ys[order], (100.0 * xs + ys)[order])
    assert Z.shape == (2, 3)
    np.testing.assert_array_equal(Z, 100.0 * ux[None, :] + uy[:, None])


def test_sweep_plot_marks_a_stop_positions_target_and_labels_the_scatters_diagonal(
        tmp_path, saved_figures):
    """A stop-position histogram draws its leg's target (the one value of legs.0.target_m) as a
    dashed line; a scatter matrix's diagonal histograms count runs ('runs per bin'), and each
    row's variable names the y axis of an off-diagonal cell, with its unit as the histograms'."""
    from twin_runtime.sweep.plot import plot_table
    csv = tmp_path / "results.csv"
    rows = ["run,status,m,legs.0.stop_position_m,legs.0.target_m"]
    rows += [f"{k},ok,{5620 + 100 * k},{655.0 + 0.01 * (k - 5)},655.0" for k in range(10)]
    csv.write_text("\n".join(rows) + "\n")
    saved = saved_figures
    plot_table(str(csv), hist=["legs.0.stop_position_m"], out=str(tmp_path / "h.png"))
    ax = saved[-1].axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "target 655"]
    assert list(line.get_xdata()) == [655.0, 655.0]
    plot_table(str(csv), scatter=["m", "legs.0.stop_position_m"], out=str(tmp_path / "s.png"))
    a = np.array(saved[-1].axes).reshape(2, 2)
    assert a[0, 0].get_ylabel() == "runs per bin" and a[1, 1].get_ylabel() == "runs per bin"
    assert a[0, 1].get_ylabel() == "m" and a[1, 0].get_ylabel() == "legs.0.stop_position_m [m]"
    assert a[1, 0].get_xlabel() == "m" and a[1, 1].get_xlabel() == "legs.0.stop_position_m [m]"


def test_varying_only_the_plants_operating_point_changes_nothing_and_is_warned_in_the_row(tmp_path):
    """The trial's sweep of the plant's operating_point.pH_0 (the compressor still publishing
    101 325 Pa): the plant starts at the steady state of what it receives, so every row answers
    the same (no false altitude trend), and the rows whose pH_0 is off say so in log.warnings."""
    spec = antistall_spec(["antistall_plant.operating_point.pH_0=list:101325.0,26500.0"],
                          duration=1.5)
    spec.sets.append("antistall_compressor.t_start=0.5")
    run_sweep(spec, str(tmp_path / "s"), engine="serial")
    t = tbl.read_table(str(tmp_path / "s"))
    assert t["status"] == ["ok"] * 2
    assert t["log.warnings"] == [0, 1]
    for k in ("run.y_final_m", "run.step_m", "run.settling_time_s"):
        assert t[k][1] == pytest.approx(t[k][0], rel=1e-9), k


def test_response_verdicts_valve_opening_time_of_a_first_order_response():
    """run.opening_time_s of y = y_s + dy (1 - exp(-(t - 1)/tau)): t_90 = tau ln 10 after the
    change (for a falling response too)."""
    from antistall_twin.analysis.sweep_summary import response_verdicts
    t = np.linspace(0, 6, 1201)
    tau = 0.4
    tt = np.clip(t - 1.0, 0.0, None)
    for dy in (5e-4, -5e-4):
        v = response_verdicts(t, 1e-3 + dy * (1 - np.exp(-tt / tau)), 1.0)
        assert v["opening_time_s"] == pytest.approx(tau * math.log(10.0), abs=2e-3)
    assert response_verdicts(t, np.full_like(t, 1e-3), 1.0)["opening_time_s"] is None


def test_sweep_plot_map_axes_carry_the_units_and_a_non_uniform_grid_its_real_values(
        tmp_path, saved_figures):
    """The trial's altitude map: the axes name the varied keys with the units of their parameter
    specs, and the non-uniform p_H grid (26 500, 54 000, 101 325 Pa) is drawn at its values: ticks
    there, cell edges at the midpoints (unequal widths), a dot at each run."""
    out = str(tmp_path / "s")
    run_sweep(antistall_spec(["antistall_compressor.p_H=list:101325.0,54000.0,26500.0",
                              "antistall_plant.drossel1.d1=list:0.0008,0.0012"], duration=0.1),
              out, engine="serial")
    saved = saved_figures
    rc = cli_mod.main(["sweep-plot", out, "--map", "antistall_compressor.p_H",
                       "antistall_plant.drossel1.d1", "run.y_final_m"])
    assert rc == 0
    ax = saved[-1].axes[0]
    assert ax.get_xlabel() == "antistall_compressor.p_H [Pa abs]"
    assert ax.get_ylabel() == "antistall_plant.drossel1.d1 [m]"
    assert list(ax.get_xticks()) == [26500.0, 54000.0, 101325.0]
    mesh = ax.collections[0]
    xe = np.unique(mesh.get_coordinates()[..., 0])
    np.testing.assert_allclose(xe[1:-1], [40250.0, 77662.5])
    runs = ax.collections[1].get_offsets()
    assert len(runs) == 6 and set(np.asarray(runs)[:, 0]) == {26500.0, 54000.0, 101325.0}


def test_response_settling_time_is_the_first_sample_inside_the_band_for_good():
    """An aperiodic step y0 + dy (1 - exp(-3 tau)) on a coarse 0.1 s grid (the change at 1 s):
    |y - y_f| = dy exp(-3 tau) leaves the 2 % band at tau = ln(50) / 3 = 1.304 s; the settling time
    counts from the last sample before the change (0.9 s) to the first sample inside the band
    after it (2.4 s): 1.5 s exactly, not one sample earlier."""
    from antistall_twin.analysis.sweep_summary import SETTLING, response_verdicts
    t = np.round(np.arange(0.0, 20.05, 0.1), 10)
    tau = np.where(t >= 1.0, t - 1.0, 0.0)
    y = 1e-3 + 5e-4 * (1.0 - np.exp(-3.0 * tau))
    t_in = t[t >= 1.0 + math.log(1.0 / SETTLING) / 3.0][0]
    assert t_in == pytest.approx(2.4)
    v = response_verdicts(t, y, 1.0)
    assert v["settling_time_s"] == pytest.approx(t_in - 0.9, abs=1e-9)
    assert v["step_m"] == pytest.approx(5e-4, rel=1e-12) and v["overshoot_pct"] == 0.0


# --------------------------------------------------------------------------- paired comparisons

def test_cross_gives_every_level_of_the_key_the_draws_and_seeds_of_its_first_level():
    """--cross KEY (common random numbers): a crossed key's levels share the random draws and the
    run seeds, the other grid keys keep their own, and the crossed key's first level has exactly
    the runs of the sweep without --cross (the first key varying slowest there too)."""
    vary = [parse_vary("a.y=list:1,2"), parse_vary("a.mode=list:0,2,5"),
            parse_vary("a.m=uniform:5620:11500"), parse_vary("a.n=normal:0:1")]
    crossed = plan_runs(SweepSpec(vary=vary, runs=3, seed=2, cross=["a.mode"]).check())
    plain = plan_runs(SweepSpec(vary=vary, runs=3, seed=2).check())
    assert len(crossed) == len(plain) == 2 * 3 * 3
    assert [p["overrides"]["a.mode"] for p in crossed] == [p["overrides"]["a.mode"] for p in plain]
    by_seed = {}
    for p in crossed:
        by_seed.setdefault(p["seed"], []).append(p["overrides"])
    assert len(by_seed) == 2 * 3                      # one seed per (y, draw), not per run
    for runs in by_seed.values():
        assert sorted(o["a.mode"] for o in runs) == [0, 2, 5]
        assert len({(o["a.y"], o["a.m"], o["a.n"]) for o in runs}) == 1
    first = [(p["seed"], p["overrides"]) for p in crossed if p["overrides"]["a.mode"] == 0]
    assert first == [(p["seed"], p["overrides"]) for p in plain if p["overrides"]["a.mode"] == 0]
    masses_y = [{o["a.m"] for o in (p["overrides"] for p in crossed) if o["a.y"] == y}
                for y in (1, 2)]
    assert not masses_y[0] & masses_y[1]              # the uncrossed grid key: its own draws
    for cross, match in ((["a.m"], "random key"), (["a.q"], "not a varied key")):
        with pytest.raises(ParameterError, match=match) as e:
            SweepSpec(vary=vary, cross=cross).check()
        assert e.value.line().startswith(f"error: --cross {cross[0]}: ")


def test_a_crossed_closed_loop_sweep_pairs_the_modes_by_seed_with_the_same_masses(tmp_path, capsys):
    """The trial's comparison of cascade modes 0 and 2 over random masses, with --cross: each seed
    runs once in each mode with the same mass (what the run got: the row's overrides), the
    masses differ from seed to seed; sweep.json keeps the crossing and --resume checks it."""
    out = str(tmp_path / "cmp")
    mode, mass = "aeromovel_trajectory_controller.cascade.mode", "aeromovel_plant.vehicle.mass_kg"
    args = ["sweep", "aeromovel_closed_loop", "--out", out, "--vary", f"{mode}=list:0,2",
            "--vary", f"{mass}=uniform:5620:11500", "--runs", "3", "--seed", "2",
            "--duration", "0.2", "--engine", "serial", "--quiet"]
    assert cli_mod.main(args + ["--cross", mode]) == 0
    t = tbl.read_table(out)
    assert t["status"] == ["ok"] * 6
    pairs = {}
    for s, md, m in zip(t["seed"], t[mode], t[mass]):
        pairs.setdefault(s, {})[md] = m
    assert len(pairs) == 3 and all(sorted(p) == [0, 2] for p in pairs.values())
    assert all(p[0] == p[2] for p in pairs.values())
    assert len({p[0] for p in pairs.values()}) == 3
    with open(os.path.join(out, "sweep.json")) as f:
        assert json.load(f)["spec"]["cross"] == [mode]
    capsys.readouterr()
    assert cli_mod.main(args + ["--resume"]) == 2              # the same sweep but not crossed
    assert "different 'cross'" in capsys.readouterr().err


def _paired_table(tmp_path):
    """A hand-made table of a crossed sweep: modes 0 and 2, seeds 11..15 in each, a field in kWh,
    one failed run (left out of every statistic)."""
    rng = np.random.default_rng(4)
    e0 = 8.0 + rng.normal(0, 0.05, 5)
    e2 = e0 - 5.5 + rng.normal(0, 0.2, 5)
    rows = ["run,mode,mass_kg,seed,status,energy_kwh,x_pct"]
    for k, (mode, e) in enumerate([(0, v) for v in e0] + [(2, v) for v in e2]):
        rows.append(f"{k},{mode},{6000 + 500 * (k % 5)},{11 + k % 5},ok,{float(e)!r},"
                    f"{-0.0076875 * (k % 3)!r}")
    rows.append("10,2,6000,99,failed,,")
    csv = tmp_path / "results.csv"
    csv.write_text("\n".join(rows) + "\n")
    return csv


def test_sweep_plot_hist_by_key_gives_each_groups_mean_sd_and_the_paired_difference(
        tmp_path, saved_figures):
    """--hist FIELD --by KEY: one histogram per value of KEY; each group's legend line has its
    mean (4 significant digits at least) and sd (3) of the ok runs, against numpy on the table;
    two levels paired by seed get the per-seed difference in the title; the x axis has the unit."""
    import re
    csv = _paired_table(tmp_path)
    t = tbl.read_table(str(csv))
    rc = cli_mod.main(["sweep-plot", str(csv), "--hist", "energy_kwh", "--by", "mode",
                       "--out", str(tmp_path / "h.png")])
    assert rc == 0
    ax = saved_figures[-1].axes[0]
    assert ax.get_xlabel() == "energy_kwh [kWh]"
    leg = ax.get_legend()
    assert leg.get_title().get_text() == "mode"
    num = r"(-?[0-9.]+(?:e[-+]?\d+)?)"
    for text, level in zip([x.get_text() for x in leg.get_texts()], (0, 2)):
        v = np.array([e for e, m, s in zip(t["energy_kwh"], t["mode"], t["status"])
                      if m == level and s == "ok"])
        got = re.fullmatch(rf"{level}: mean {num}, sd {num}, n (\d+)", text)
        assert got, text
        assert float(got[1]) == pytest.approx(v.mean(), rel=5e-4)
        assert float(got[2]) == pytest.approx(v.std(ddof=1), rel=5e-3)
        assert int(got[3]) == 5
    e = {(m, s): x for m, s, x, st in zip(t["mode"], t["seed"], t["energy_kwh"], t["status"])
         if st == "ok"}
    d = np.array([e[(2, s)] - e[(0, s)] for s in range(11, 16)])
    got = re.search(rf"paired by seed, 2 - 0: mean {num}, sd {num}, n 5", ax.get_title())
    assert got, ax.get_title()
    assert float(got[1]) == pytest.approx(d.mean(), rel=5e-4)
    assert float(got[2]) == pytest.approx(d.std(ddof=1), rel=5e-3)
    # without --by: the title rounded (the trial's "mean -0.0076875" had all its digits)
    plot_table = __import__("twin_runtime.sweep.plot", fromlist=["plot_table"]).plot_table
    plot_table(str(csv), hist=["x_pct"], out=str(tmp_path / "h2.png"))
    ax = saved_figures[-1].axes[0]
    v = np.array([x for x, s in zip(t["x_pct"], t["status"]) if s == "ok"])
    assert ax.get_title() == f"x_pct\nmean {v.mean():.4g}, sd {v.std(ddof=1):.3g}, n 10"
    assert ax.get_xlabel() == "x_pct [%]"
    assert cli_mod.main(["sweep-plot", str(csv), "--scatter", "mode", "--by", "mode"]) == 2


def test_sweep_plot_map_on_a_few_levels_ticks_them_and_the_colorbar_has_the_unit(
        tmp_path, saved_figures):
    """The trial's --map of the 0/2 mode key against random masses: ticks at 0 and 2 (not 0.5,
    1.5), no minor ticks; the mass axis and the colorbar carry their units; the same ticks in a
    scatter matrix's cells."""
    csv = _paired_table(tmp_path)
    assert cli_mod.main(["sweep-plot", str(csv), "--map", "mode", "mass_kg", "energy_kwh",
                         "--out", str(tmp_path / "m.png")]) == 0
    fig = saved_figures[-1]
    ax = fig.axes[0]
    assert list(ax.get_xticks()) == [0.0, 2.0]
    assert [x.get_text() for x in ax.get_xticklabels()] == ["0", "2"]
    assert len(ax.xaxis.get_minorticklocs()) == 0
    assert ax.get_ylabel() == "mass_kg [kg]"
    assert fig.axes[1].get_ylabel() == "energy_kwh [kWh]"          # the colorbar
    assert cli_mod.main(["sweep-plot", str(csv), "--scatter", "mode", "energy_kwh",
                         "--out", str(tmp_path / "s.png")]) == 0
    a = np.array(saved_figures[-1].axes).reshape(2, 2)
    assert list(a[1, 0].get_xticks()) == [0.0, 2.0] and list(a[0, 1].get_yticks()) == [0.0, 2.0]


def _drawn(fig):
    """The saved (closed) figure drawn again on an Agg canvas: its renderer, to measure texts."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


def _boxes(r, texts):
    return [t.get_window_extent(r) for t in texts if t.get_visible() and t.get_text()]


def test_the_anti_stall_map_is_in_cm2_as_fig4b_on_a_log_xi_axis_without_overprinted_labels(
        tmp_path, saved_figures):
    """sweeps.md's worked example on a coarser grid: S_C in cm^2, the unit of antistall analyze's
    fig. 4b (and the paper), ticks at the swept areas; xi's 10 values over 2.8 decades on a log axis
    with a tick at each, no two visible tick labels overlapping, the two ends labelled; the
    legend outside every panel."""
    from antistall_twin.analysis.plots import plot_fig4b
    from antistall_twin.model.params import AntistallParams
    out = str(tmp_path / "s")
    # the worked example's 8 values and two more near its top, where labels would touch
    xis = [200.0, 1000.0, 3000.0, 10000.0, 30000.0, 60000.0, 90000.0, 100000.0, 110000.0, 120000.0]
    run_sweep(antistall_spec(["antistall_plant.actuator.S_C=list:0.003,0.005",
                              "antistall_plant.actuator.xi=list:" + ",".join(map(str, xis))],
                             duration=0.1), out, engine="serial")
    assert cli_mod.main(["sweep-plot", out, "--map", "antistall_plant.actuator.S_C",
                         "antistall_plant.actuator.xi", "run.stable+run.periodic", "--analytic",
                         "--out", str(tmp_path / "map.png")]) == 0
    fig = saved_figures[-1]
    panels = [a for a in fig.axes if a.get_title()]
    assert len(panels) == 3
    plot_fig4b(AntistallParams(), str(tmp_path / "fig4b.png"), n=20)
    fig4b_unit = saved_figures[-1].axes[0].get_xlabel().split("[")[1]
    r = _drawn(fig)
    for ax in panels:
        assert ax.get_xlabel() == f"antistall_plant.actuator.S_C [{fig4b_unit}"
        np.testing.assert_allclose(ax.get_xticks(), [30.0, 50.0])
        assert ax.get_yscale() == "log"
        np.testing.assert_allclose(ax.get_yticks(), xis)
        assert len(ax.yaxis.get_minorticklocs()) == 0
        shown = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
        assert shown[0] == "200" and shown[-1] == "120000"
        assert set(shown) <= {f"{x:g}" for x in xis}
        boxes = _boxes(r, ax.get_yticklabels())
        assert all(not a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1:])
    legend = fig.legends[0].get_window_extent(r)
    assert [t.get_text() for t in fig.legends[0].get_texts()][:3] == \
        ["unstable", "stable, periodic", "stable, aperiodic"]
    assert not any(legend.overlaps(ax.get_window_extent(r)) for ax in panels)
