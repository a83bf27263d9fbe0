"""The closed-loop graph's energy (issue 22, item 4) and a sample of its robustness matrix, on the
local backend (config/aeromovel_closed_loop.graph.yaml, actuators on, sensor noise on).

Tolerances: the round trip's energy moved by 1.4 % over the sensor noise's seeds 0-3 and by
3.8 % when the blower speed command changed by 2e-7 rad/s (a coarser inversion of eq. (18)
then: the valve positioners' quantised decisions move): the figure is held within 5 %."""
import pytest

from aeromovel_twin.analysis.closed_loop import run_graph
from aeromovel_twin.analysis.energy_floor import energy_floor

LOADED = "aeromovel_plant.vehicle.mass_kg=11500.0"
ACT = "aeromovel_plant.actuators"
#: the default loaded round trip's blower shaft energy, measured (benchmarks/aeromovel_control.py
#: --energy-only, docs/control.md "Energy") [kWh]
DEFAULT_KWH = 2.78


def _targets_met(summary):
    legs = summary["legs"]
    assert [leg["to"] for leg in legs] == ["Fazenda", "Gasometro"]
    for leg in legs:
        assert abs(leg["stop_error_m"]) <= 0.05
        assert leg["max_abs_acceleration_mps2"] <= 1.0 and leg["max_abs_jerk_mps3"] <= 1.0
    return legs


@pytest.fixture(scope="module")
def loaded():
    return run_graph(sets=[LOADED])[0]


def test_coordinated_mode_spends_a_third_of_the_throttling_mode_within_the_trip_time(loaded):
    """The default (cascade mode 2: blower speed and Vp1 coordinated) against mode 0 (the blower at
    a fixed 180 rad/s, Vp1 throttling), the same loaded round trip: the measured figure within
    5 %, less than 40 % of mode 0's, above the floor of its profile (a lower bound: no
    throttling, analysis.energy_floor), legs within the 72 s of the target, stops and comfort
    held."""
    legs = _targets_met(loaded)
    e = loaded["blower_energy_kwh"]
    assert e == pytest.approx(DEFAULT_KWH, rel=0.05)
    assert all(leg["trip_time_s"] <= 72.0 for leg in legs)
    throttling, _ = run_graph(sets=[LOADED, "aeromovel_trajectory_controller.cascade.mode=0"])
    assert e < 0.4 * throttling["blower_energy_kwh"]
    assert e > energy_floor(11500.0, 12.5)["kwh"]


def test_full_blower_speed_only_around_the_ppu_junction_saves_energy(loaded):
    """cascade.coord_inversion_lead_s / trail_s 2 s / 2 s (the default) against 3 s / 3 s (the
    earlier window): the pull's last metres before the PPU junction at full blower speed only
    throttle across Vp1 (the pull needs the cruise's flow; the full speed is the drive's spin-up
    for the push's filling after the junction): 0.137 kWh less per loaded round trip measured,
    held at > 0.07 (the sensor noise's seeds move the figure by ~0.04), the legs within 0.2 s of
    each other (the dip: test_aeromovel_closed_loop)."""
    legs = _targets_met(loaded)
    s, _ = run_graph(sets=[LOADED, "aeromovel_trajectory_controller.cascade.coord_inversion_lead_s=3.0",
                           "aeromovel_trajectory_controller.cascade.coord_inversion_trail_s=3.0"])
    legs3 = _targets_met(s)
    assert loaded["blower_energy_kwh"] < s["blower_energy_kwh"] - 0.07
    for a, b in zip(legs, legs3):
        assert abs(a["trip_time_s"] - b["trip_time_s"]) <= 0.2


def test_coasting_before_the_approach_saves_energy_and_still_stops_on_target(loaded):
    """profile.coast_m 120: the brake controller coasts (propulsion off) until its braking curve
    from the measured state meets the station: at least 0.3 kWh less per loaded round trip, the
    stops and comfort held (the legs ~1 s longer)."""
    s, _ = run_graph(sets=[LOADED, "aeromovel_trajectory_controller.profile.coast_m=120.0",
                           "aeromovel_trip_sequencer.closed_loop.braking_decel_min_mps2=0.2"])
    _targets_met(s)
    assert s["blower_energy_kwh"] < loaded["blower_energy_kwh"] - 0.3


def test_coasting_where_the_leg_time_allows_meets_its_trip_time_and_saves_energy(loaded):
    """profile.coast_trip_time_s 71 s (opt-in; with closed_loop.braking_decel_min_mps2 0.2): the
    loaded FG leg (70.0 s without) coasts from where its predicted time reaches 71 s and arrives
    within 0.3 s of it (the prediction: the design model's resistances, grade and the vented
    pipes' head losses); the GF leg (71.85 s) has no time to spare and does not coast; the round
    trip 0.17 kWh cheaper (measured 2.61 against 2.78), held at > 0.08; stops and comfort held."""
    s, _ = run_graph(sets=[LOADED, "aeromovel_trajectory_controller.profile.coast_trip_time_s=71.0",
                           "aeromovel_trip_sequencer.closed_loop.braking_decel_min_mps2=0.2"])
    gf, fg = _targets_met(s)
    gf0, fg0 = _targets_met(loaded)
    assert fg0["trip_time_s"] < 70.5 and abs(fg["trip_time_s"] - 71.0) <= 0.3
    assert gf["trip_time_s"] == pytest.approx(gf0["trip_time_s"], abs=0.1)
    assert s["blower_energy_kwh"] < loaded["blower_energy_kwh"] - 0.08


@pytest.mark.parametrize("case, sets", [
    ("valves 1 s full stroke, loaded", [LOADED, f"{ACT}.vp_stroke_time_s=1.0", f"{ACT}.va_stroke_time_s=1.0",
                                        f"{ACT}.ppu_stroke_time_s=1.0",
                                        "aeromovel_trajectory_controller.cascade.vp_stroke_time_s=1.0"]),
    ("blower flow and pressure -20 %, loaded", [LOADED, "aeromovel_plant.blower.mass_flow_max_kgps=23.44",
                                                "aeromovel_plant.blower.pressure_max_pa=19200.0"]),
    ("seal table, loaded", [LOADED, "aeromovel_plant.line.seal_positions_m=[0.0, 200.0, 450.0, 655.0]",
                            "aeromovel_plant.line.seal_friction_factor=[1.0, 1.4, 0.8, 1.2]",
                            "aeromovel_plant.line.seal_leak_factor=[1.0, 3.0, 1.5, 2.0]"]),
])
def test_robustness_matrix_sample_meets_every_target(case, sets):
    """Rows of benchmarks/aeromovel_control.py --matrix-only the coordinated mode makes pass (one
    set of gains): both stops within 5 cm, |a| and |jerk| within 1."""
    s, _ = run_graph(sets=sets)
    _targets_met(s)


def test_the_monte_carlo_run_a_2_s_no_catch_up_stopped_short_stops_within_5_cm():
    """Run 286 of the 1 000-run Monte Carlo (`sweep --seed 1`: 6 095 kg, its sensor-noise seed on
    both sensor nodes) stopped 0.069 m short of Fazenda with cascade.approach_preview_s 2 s; with
    the graph's 2.5 s (and with 0 s) within 0.005 m, as the other 999 runs (within 0.013 m)."""
    seed = 868746418
    s, _ = run_graph(sets=["aeromovel_plant.vehicle.mass_kg=6095.18642633225",
                           f"aeromovel_sensors.seed={seed}", f"aeromovel_sensors.wheel_sensor.seed={seed}"])
    _targets_met(s)
    assert abs(s["legs"][0]["stop_error_m"]) <= 0.02


def _benchmark_module(monkeypatch):
    """benchmarks/aeromovel_control.py as a module (its import sets PNEUMATIC_TWINS_PURE_MSGS by
    setdefault: restored after the test)."""
    import importlib.util
    import os
    from pathlib import Path
    monkeypatch.setenv("PNEUMATIC_TWINS_PURE_MSGS", os.environ.get("PNEUMATIC_TWINS_PURE_MSGS", "1"))
    path = Path(__file__).resolve().parent.parent / "benchmarks" / "aeromovel_control.py"
    spec = importlib.util.spec_from_file_location("_bench_aeromovel_control", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_energy_tradeoff_figure_shows_coinciding_curves_labels_once_and_the_targets(
        tmp_path, monkeypatch, saved_figures):
    """docs/img/control_energy_tradeoff.png's plot on rows like the measured ones: two variants
    with the same points for v_max <= 12 (coasting where there is no time to) are both visible
    (another marker, size and line style), each point's v_max label is drawn once and no two
    labels overlap, and the 1.9 kWh and 72 s targets are in the legend."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    bench = _benchmark_module(monkeypatch)
    modes = [m for m, _ in bench.ENERGY_MODES]
    vs = (11.0, 11.5, 12.0, 12.5, 13.0)
    table = {modes[0]: [(76.2, 8.80), (74.35, 8.32), (72.7, 8.26), (71.15, 8.02), (69.75, 7.69)],
             modes[1]: [(76.95, 2.54), (75.15, 2.68), (73.3, 2.74), (71.85, 2.78), (70.5, 2.85)],
             modes[2]: [(78.0, 2.19), (76.3, 2.32), (74.6, 2.35), (72.7, 2.41), (71.65, 2.50)],
             modes[3]: [(76.95, 2.54), (75.15, 2.68), (73.3, 2.74), (71.85, 2.61), (72.2, 2.40)]}
    floor = [(73.9, 1.85), (71.9, 1.94), (70.2, 2.04), (68.6, 2.13), (67.2, 2.23)]
    rows = [{"mode": m, "v_max_mps": v, "trip_time_s": t, "round_trip_kwh": e,
             "floor_leg_s": fl[0], "floor_kwh": fl[1]}
            for m, pts in table.items() for v, (t, e), fl in zip(vs, pts, floor)]
    bench.plot_energy_tradeoff(rows, str(tmp_path / "e.png"))
    fig = saved_figures[-1]
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    r = canvas.get_renderer()
    curves = {ln.get_label(): ln for ax in fig.axes for ln in ax.get_lines()
              if ln.get_label() in modes}
    a, b = curves[modes[1]], curves[modes[3]]
    shared = set(zip(a.get_xdata(), a.get_ydata())) & set(zip(b.get_xdata(), b.get_ydata()))
    assert len(shared) == 3
    assert (a.get_marker(), a.get_markersize(), a.get_linestyle()) != \
        (b.get_marker(), b.get_markersize(), b.get_linestyle())
    texts = [t for ax in fig.axes for t in ax.texts if t.get_visible()]
    labelled = [(t.xy, t.get_text()) for t in texts]
    points = {((t, e), f"{v:g}") for m, pts in table.items() for v, (t, e) in zip(vs, pts)}
    assert sorted(labelled) == sorted(points)          # every distinct point once
    boxes = [t.get_window_extent(r) for t in texts]
    assert not any(p.overlaps(q) for i, p in enumerate(boxes) for q in boxes[i + 1:])
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "target 1.9 kWh per round trip" in legend and "target 72 s per leg" in legend
