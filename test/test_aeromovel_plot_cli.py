"""`pneumatic-twins plot BAG --out DIR`: figs 9-11 from a small bag written with the recorder."""
import argparse
import math

import numpy as np
import pytest

from aeromovel_twin import cli as aero_cli
from aeromovel_twin.analysis import plots
from twin_runtime.msg import Float64, String

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _write_bag(path, field_prefix=""):
    from twin_runtime.bag.recorder import Recorder

    rec = Recorder(str(path))
    T = plots.TOPICS
    topics = {k: (field_prefix + v, "std_msgs/msg/String" if k in ("phase", "ppu_mode")
                  else "std_msgs/msg/Float64") for k, v in T.items()}
    for topic, type_name in topics.values():
        rec.add_topic(topic, type_name)
    dt = 0.1
    for k in range(0, 1201):              # 120 s: out 0..50 s, stop, back 60..110 s
        t = k * dt
        ns = int(round(t * 1e9))
        if t <= 50:
            v = 8 * math.sin(math.pi * t / 50)
        elif 60 <= t <= 110:
            v = -8 * math.sin(math.pi * (t - 60) / 50)
        else:
            v = 0.0
        x = 20 + (400 / math.pi) * (1 - math.cos(math.pi * min(t, 50) / 50)) \
            - (400 / math.pi) * (1 - math.cos(math.pi * min(max(t - 60, 0), 50) / 50))
        vals = {"x": x, "v": v, "a": 0.0, "p1al": 101325 + 2000 * math.sin(t / 9),
                "p2al": 101325 - 1500.0, "power": 1.5e5}
        for key, val in vals.items():
            rec.write(topics[key][0], Float64(data=float(val)), ns)
        if k % 2 == 0:
            for key in ("x", "v", "a", "p1al", "p2al"):
                rec.write(topics[key + "_m"][0], Float64(data=float(vals[key]) + 0.01), ns)
    for t, mode in ((0.0, "pull"), (25.0, "push"), (60.0, "pull"), (85.0, "push")):
        rec.write(topics["ppu_mode"][0], String(data=mode), int(t * 1e9))
    for t, phase in ((0.0, "gf_pull"), (25.0, "gf_push"), (50.05, "stopped_fazenda"),
                     (60.0, "fg_pull"), (110.05, "stopped_gasometro")):
        rec.write(topics["phase"][0], String(data=phase), int(t * 1e9))
    rec.close()


def _parse(argv):
    parser = argparse.ArgumentParser(prog="pneumatic-twins")
    sub = parser.add_subparsers(dest="command")
    aero_cli.register(sub)
    return parser.parse_args(argv)


def _is_png(path):
    with open(path, "rb") as f:
        return f.read(8) == PNG_MAGIC


def test_plot_writes_the_three_figures(tmp_path):
    bag = tmp_path / "run"
    _write_bag(bag)
    out = tmp_path / "figs"
    from twin_runtime import cli          # the real `pneumatic-twins` parser, plugin via entry point
    assert cli.main(["plot", str(bag), "--out", str(out)]) == 0
    for name in ("fig9.png", "fig10.png", "fig11.png"):
        p = out / name
        assert p.exists() and p.stat().st_size > 20000 and _is_png(p)


def test_series_from_bag_reads_true_measured_and_phases(tmp_path):
    bag = tmp_path / "run"
    _write_bag(bag)
    data = plots.series_from_bag(str(bag))
    assert len(data["x"][0]) == 1201 and len(data["x_m"][0]) == 601
    assert data["phase"][1][0] == "gf_pull" and data["ppu_mode"][1][-1] == "push"
    assert plots.return_start_s(data) == pytest.approx(50.05)


def test_cumulative_distance_inverts_the_return():
    t = np.linspace(0, 100, 1001)
    x = 20 + np.where(t < 50, 10 * t, 500 - 10 * (t - 50))
    d = plots.cumulative_distance(t, x, 50.0)
    assert np.all(np.diff(d) >= -1e-9) and d[-1] == pytest.approx(1000.0)
    v = plots.signed_for_return(t, np.gradient(x, t), 50.0)
    assert np.all(v > -1e-9) and np.mean(v > 0) > 0.99


def test_field_overlay_from_csv(tmp_path):
    bag = tmp_path / "run"
    _write_bag(bag)
    csv = tmp_path / "field.csv"
    t = np.arange(0, 100, 0.5)
    with open(csv, "w") as f:
        f.write("t_s,x,v,p1al\n")
        for ti in t:
            f.write(f"{ti},{20 + 3 * ti},{3.0},{101325 + 500}\n")
    out = tmp_path / "figs"
    args = _parse(["plot", str(bag), "--out", str(out), "--field", str(csv)])
    assert args.func(args) == 0
    assert all((out / n).exists() for n in ("fig9.png", "fig10.png", "fig11.png"))


def test_not_a_bag_is_one_line_and_exit_2(tmp_path, capsys):
    args = _parse(["plot", str(tmp_path / "nothing"), "--out", str(tmp_path / "o")])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "rosbag2" in err[0]


def test_field_topics_under_a_prefix_are_read_separately(tmp_path):
    bag = tmp_path / "field"
    _write_bag(bag, field_prefix="/field")
    assert plots.series_from_bag(str(bag)) == {}                 # no twin topics in a field bag
    field = plots.series_from_bag(str(bag), prefix="/field")
    assert len(field["v"][0]) == 1201 and field["ppu_mode"][1][0] == "pull"


def test_params_of_the_run_place_the_events_and_bad_ones_are_one_line(tmp_path, capsys):
    bag = tmp_path / "run"
    _write_bag(bag)
    from aeromovel_twin.analysis import plots
    from aeromovel_twin.analysis.summary import line_geometry
    from aeromovel_twin.model.params import LineParams
    data = plots.series_from_bag(str(bag))
    default = [e for e in plots.events_from_series(data) if e["name"] == "ppu_crossing"]
    moved = [e for e in plots.events_from_series(data, line_geometry(LineParams(ppu_m=200.0)))
             if e["name"] == "ppu_crossing"]
    # the synthetic run goes 20 m -> 275 m: it never reaches the Porto Alegre PPU (490.75 m)
    assert not default and moved and abs(moved[0]["x_m"] - 200.0) < 5.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("aeromovel_plant:\n  ros__parameters:\n    vehicle:\n      mass_kg: -5.0\n")
    args = _parse(["plot", str(bag), "--out", str(tmp_path / "o"), "--params", str(bad)])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "vehicle.mass_kg" in err[0]


def test_an_imported_field_bag_overlays_its_measured_signals(tmp_path):
    from aeromovel_twin.analysis.compare import import_csv
    csv = tmp_path / "field.csv"
    csv.write_text("t_s,x,v,p1al\n0.0,0.0,0.0,101325.0\n1.0,0.5,1.0,101400.0\n2.0,2.0,2.0,101500.0\n")
    bag = tmp_path / "field"
    import_csv(str(csv), str(bag))
    field = plots.field_series_from_bag(str(bag))
    assert set(field) >= {"x", "v", "p1al"}
    t, x = field["x"]
    assert list(t) == [0.0, 1.0, 2.0] and list(x) == [0.0, 0.5, 2.0]


def test_spread_labels_keeps_the_gap_stays_inside_and_centres_crowds():
    t = np.array([0.5, 47.0, 48.0, 49.0, 120.0, 239.5])
    x = plots.spread_labels(t, 3.0, 0.0, 240.0)
    assert np.all(np.diff(x) >= 3.0 - 1e-9) and x[0] >= 0.0 and x[-1] <= 240.0
    assert x[4] == 120.0                                   # a lone mark keeps its place
    assert np.mean(x[1:4]) == pytest.approx(48.0)          # a crowd is centred on its marks
    assert x[0] == pytest.approx(0.5) and x[-1] == pytest.approx(239.5)
    crowded_end = plots.spread_labels(np.array([238.0, 239.0, 240.0]), 3.0, 0.0, 240.0)
    assert crowded_end[-1] == pytest.approx(240.0) and np.all(np.diff(crowded_end) >= 3.0 - 1e-9)


def test_event_labels_and_legends_never_cover_the_data_or_each_other():
    """The paper's crowded instants (PPU crossing, inversion and Vp1 closed within 6 s, twice):
    every label sits in the strip above the top panel, no two overlap, every legend is outside
    every panel."""
    t = np.linspace(0.0, 240.0, 2401)
    data = {k: (t, 101325.0 + 1e4 * np.sin(t / 20.0)) for k in ("p1al", "p2al", "p1al_m", "p2al_m")}
    data.update({k: (t, np.sin(t / 30.0)) for k in ("x", "v", "a", "x_m", "v_m", "a_m")})
    data["phase"] = (np.array([0.0, 47.0, 53.0, 65.0]),
                     ["gf_pull", "gf_push", "gf_braking", "stopped_fazenda"])
    events = [{"name": n, "t_s": ts} for n, ts in
              (("ramp", 23.0), ("ppu_crossing", 47.0), ("ppu_inversion", 50.0),
               ("vp1_closed", 52.5), ("stopped", 65.0), ("ppu_crossing", 167.0),
               ("ppu_inversion", 170.0), ("ramp", 191.0), ("vp1_closed", 172.0),
               ("stopped", 209.0))]
    for name, fig in plots.figures(data, events).items():
        fig.canvas.draw()
        r = fig.canvas.get_renderer()
        axes = fig.axes
        labels = [c for c in axes[0].get_children() if getattr(c, "get_gid", lambda: None)()
                  == "event-label"]
        assert len(labels) == len(events), name
        boxes = [lab.get_window_extent(r) for lab in labels]
        for i, a in enumerate(boxes):
            assert a.y0 >= axes[0].get_window_extent(r).y1, (name, labels[i].get_text())
            for b in boxes[i + 1:]:
                assert not a.overlaps(b), (name, labels[i].get_text())
            assert a.y1 <= fig.bbox.y1                     # inside the figure, under the title
            assert not a.overlaps(fig._suptitle.get_window_extent(r)), name
        for ax in axes:
            leg = ax.get_legend()
            if leg is not None:
                lb = leg.get_window_extent(r)
                assert not any(lb.overlaps(other.get_window_extent(r)) for other in axes), name
                assert lb.x1 <= fig.bbox.x1, name


def test_series_from_bag_reads_the_references_v_ref_for_fig_10(tmp_path):
    """A closed-loop bag's /aeromovel/trajectory/reference [x, v, a, target, segment]: the series
    ``v_ref`` is its element 1 at each message's time, and fig. 10 draws it (a line labelled
    'reference v_ref')."""
    from twin_runtime.bag.recorder import Recorder
    from twin_runtime.msg import Float64MultiArray
    from aeromovel_twin import topics as TT
    bag = tmp_path / "cl"
    rec = Recorder(str(bag))
    rec.add_topic(TT.TRAJECTORY_REFERENCE, "std_msgs/msg/Float64MultiArray")
    rec.add_topic(TT.SPEED, "std_msgs/msg/Float64")
    for k in range(50):
        t_ns = k * 100_000_000
        rec.write(TT.TRAJECTORY_REFERENCE, Float64MultiArray(data=[0.5 * k, 0.25 * k, 0.1, 655.0, 0.0]), t_ns)
        rec.write(TT.SPEED, Float64(data=0.2 * k), t_ns)
    rec.close()
    data = plots.series_from_bag(str(bag))
    t, v_ref = data["v_ref"]
    assert np.allclose(t, np.arange(50) * 0.1) and np.allclose(v_ref, 0.25 * np.arange(50))
    ax = plots.figures(data)["fig10"].axes[1]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("reference v_ref")]
    assert np.allclose(line.get_ydata(), 0.25 * np.arange(50))


@pytest.fixture(scope="module")
def summary_trip(tmp_path_factory):
    """The open-loop round trip recorded with the summary's topics and /clock only: (bag, the
    live run's --json)."""
    import json
    from cli_helpers import run_cli
    from aeromovel_twin.analysis.summary import TOPICS as ST
    bag = tmp_path_factory.mktemp("summary") / "trip"
    live = run_cli("run", "aeromovel", "--json", "--quiet", "--record", bag,
                   "--topics", "/clock", *ST.values())
    assert live.returncode == 0, live.stderr
    return bag, json.loads(live.stdout.strip().splitlines()[-1])


def test_summary_of_a_recorded_bag_is_the_runs_own_summary(summary_trip, tmp_path):
    """``pneumatic-twins summary BAG --json`` of a bag that recorded only the summary's topics
    gives the events, legs and energy that the live run's ``--json`` printed (the same detector
    fed in the bag's order); the text form has a line per leg; a directory that is not a bag,
    and a bag without position and speed, are one-line errors with exit 2."""
    import json
    from cli_helpers import run_cli
    bag, live = summary_trip
    r = run_cli("summary", bag, "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["legs"] == live["legs"] and got["events"] == live["events"]
    assert got["blower_energy_kwh"] == live["blower_energy_kwh"] > 0.0
    text = run_cli("summary", bag).stdout.splitlines()
    assert text[0].startswith("leg 1 Gasometro -> Fazenda: departure ") and "(reached)" in text[0]
    assert text[1].startswith("leg 2 Fazenda -> Gasometro") and text[2].startswith("2 legs, 12 events")
    r = run_cli("summary", tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "not a rosbag2 directory" in r.stderr
    other = tmp_path / "other"
    assert run_cli("run", "antistall", "--duration", "0.05", "--quiet", "--record", other).returncode == 0
    r = run_cli("summary", other)       # an anti-stall bag: what reads it instead
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert r.stderr.startswith(f"error: {other}: a bag of the antistall twin (/antistall/... topics): "
                               "`pneumatic-twins summary` reads Aeromovel bags; for this one use "
                               f"`pneumatic-twins bag info {other}`")
    assert run_cli("bag", "info", other).returncode == 0        # the command it names reads it
    part = tmp_path / "part"             # an Aeromovel bag without position and speed
    assert run_cli("run", "aeromovel", "--duration", "0.05", "--quiet", "--record", part,
                   "--topics", "/clock", "/aeromovel/blower/shaft_power").returncode == 0
    r = run_cli("summary", part)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "/aeromovel/vehicle/position" in r.stderr


def test_summary_of_a_ros2_bag_record_bag_is_on_the_sim_clock(summary_trip, tmp_path):
    """A bag that ``ros2 bag record`` made logs wall-clock receive times (epoch ns, the run paced at
    a varying real-time factor): its summary is still the live run's, every time, energy and jerk
    on the sim clock of its /clock (it used to say "departure 1798170090.21 s", |jerk| 212 m/s^3
    and a third of the energy)."""
    import json
    from cli_helpers import run_cli
    from bag_copy_helpers import wall_stamped_copy
    bag, live = summary_trip
    wall = tmp_path / "wall"
    wall.mkdir()
    wall_stamped_copy(bag, wall / "wall_0.mcap", seed=3)
    r = run_cli("summary", wall, "--json")
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["legs"] == live["legs"] and got["events"] == live["events"]
    assert got["blower_energy_kwh"] == live["blower_energy_kwh"]


def test_field_start_draws_the_field_on_the_twins_clock(tmp_path, monkeypatch, capsys):
    """A logger that started 3.7 s before the twin's t = 0: ``--field-start 3.7`` draws each field
    sample 3.7 s earlier (its values unchanged); without --field it is a one-line error."""
    bag = tmp_path / "run"
    _write_bag(bag)
    csv = tmp_path / "field.csv"
    csv.write_text("t_s,x,v\n" + "".join(f"{3.7 + 0.5 * k},{20 + k},{2.0}\n" for k in range(20)))
    seen = {}
    monkeypatch.setattr(plots, "plot_all", lambda data, out, events, field, p_atm_pa:
                        seen.update(field) or [])
    args = _parse(["plot", str(bag), "--out", str(tmp_path / "o"), "--field", str(csv),
                   "--field-start", "3.7"])
    assert args.func(args) == 0
    t, x = seen["x"]
    assert np.allclose(t, 0.5 * np.arange(20)) and np.allclose(x, 20 + np.arange(20))
    args = _parse(["plot", str(bag), "--out", str(tmp_path / "o"), "--field-start", "3.7"])
    assert args.func(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: --field-start shifts the --field data: give --field too"]


def test_the_trips_end_is_shaded_as_a_stop():
    """The phases gf_pull, gf_braking, stopped_fazenda, fg_pull, done: 'done' (the trip's end, at
    rest) is shaded like a stop up to the last sample, not left blank."""
    t = np.array([0.0, 40.0, 60.0, 100.0, 170.0])
    data = {"phase": (t, ["gf_pull", "gf_braking", "stopped_fazenda", "fg_pull", "done"]),
            "x": (np.array([0.0, 200.0]), np.array([0.0, 0.0]))}
    spans = plots._phase_spans(data)
    texts = [plots._PHASE_SHADES[j][2] for _, _, j in spans]
    assert texts == ["PPU pull", "braking", "stopped", "PPU pull", "stopped"]
    assert spans[-1][:2] == (170.0, 200.0)


def test_summary_of_a_wall_stamped_bag_without_clock_says_to_record_clock(summary_trip, tmp_path):
    """The same ros2 bag record bag without /clock: nothing to carry its wall-clock times to the
    sim time; the summary says so in its first warning (and names the topic to record)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from aeromovel_twin.analysis.summary import summary_from_bag
    from bag_copy_helpers import wall_stamped_copy
    bag, _ = summary_trip
    wall = tmp_path / "wall.mcap"
    wall_stamped_copy(bag, wall, seed=4)
    noclock = tmp_path / "noclock.mcap"
    with open(wall, "rb") as f, open(noclock, "wb") as out:
        rd = make_reader(f)
        summ = rd.get_summary()
        wr = Writer(out)
        wr.start("ros2", "test")
        sids = {i: wr.register_schema(sc.name, sc.encoding, sc.data) for i, sc in summ.schemas.items()}
        cids = {i: wr.register_channel(c.topic, c.message_encoding, sids[c.schema_id], c.metadata)
                for i, c in summ.channels.items() if c.topic != "/clock"}
        for _sc, ch, m in rd.iter_messages(log_time_order=True):
            if ch.id in cids:
                wr.add_message(cids[ch.id], log_time=m.log_time, data=m.data, publish_time=m.log_time)
        wr.finish()
    res = summary_from_bag(noclock)
    assert res["warnings"][0].startswith("the bag's times start at 1798")
    assert "record /clock too" in res["warnings"][0]
    assert not any("times start" in w for w in summary_from_bag(wall).get("warnings", []))
