"""The paper's round trip (section 4.2) through the pure-Python closed loop, and the sequencer logic.

Two plants: the open-loop graph's (config/porto_alegre.yaml: the actuators on, the procedure's
brake points, vent speed and dwell calibrated for them) and the paper's (``AeromovelParams()``:
ideal actuators, the procedure's defaults). Both hold the paper's timeline; the graph's shows the
pressure peak at the PPU inversion that the paper measured and its model lacks (fig. 9).
"""
import os
import warnings

import numpy as np
import pytest

from aeromovel_twin import load_params
from aeromovel_twin.analysis.trip import replay_timeline, simulate_trip
from aeromovel_twin.control.trip_sequencer import PHASES, OpenLoopBrake, TripSequencer, TripSequencerParams
from aeromovel_twin.model.state import DEFAULT_ATOL

CONFIG = os.path.join(os.path.dirname(__file__), "..", "config", "porto_alegre.yaml")

# the paper's reported times (section 5, fig. 9-10) [s] and our tolerance
PAPER = {"ramp": 23.0, "ppu_crossing_gf": 47.0, "ppu_inversion_gf": 50.0, "ppu_crossing_fg": 167.0}
TOL_S = 3.0
STOP_TOL_M = 2.0


def _graph_params():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # the file's node-only keys
        return load_params(CONFIG)


@pytest.fixture(scope="module")
def trip(graph_trip):
    """The open-loop graph's round trip (actuators on): the session's ``graph_trip``."""
    assert _graph_params().actuators.enabled == 1
    return graph_trip


@pytest.fixture(scope="module")
def ideal_trip(paper_trip):
    """The paper's plant (ideal actuators) with the procedure's defaults: ``paper_trip``."""
    return paper_trip


@pytest.fixture(scope="module")
def graph_ideal_trip():
    """The graph's procedure on the graph's plant with its actuators off (for the peak)."""
    return simulate_trip(_graph_params().replace(**{"actuators.enabled": 0}), duration_s=60.0)


def _ev(trip, name):
    return [e for e in trip["events"] if e["name"] == name]


@pytest.mark.parametrize("which", ["graph", "ideal"])
def test_round_trip_reproduces_the_paper_timeline(which, trip, ideal_trip):
    trip = trip if which == "graph" else ideal_trip
    brake_distance = (_graph_params().trip_sequencer if which == "graph"
                      else TripSequencerParams()).brake_distance_m
    ramp = _ev(trip, "ramp")
    cross = _ev(trip, "ppu_crossing")
    inv = _ev(trip, "ppu_inversion")
    stops = _ev(trip, "stopped")
    assert ramp[0]["t_s"] == pytest.approx(PAPER["ramp"], abs=TOL_S)
    assert len(cross) == 2
    assert cross[0]["t_s"] == pytest.approx(PAPER["ppu_crossing_gf"], abs=TOL_S)
    assert cross[1]["t_s"] == pytest.approx(PAPER["ppu_crossing_fg"], abs=TOL_S)
    assert inv[0]["t_s"] == pytest.approx(PAPER["ppu_inversion_gf"], abs=TOL_S)
    assert inv[0]["t_s"] > cross[0]["t_s"]                  # inversion after the crossing (pull -> push)
    # stops at both stations, in order, once each
    assert len(stops) == 2
    assert stops[0]["x_m"] == pytest.approx(655.0, abs=STOP_TOL_M)
    assert stops[1]["x_m"] == pytest.approx(0.0, abs=STOP_TOL_M)
    legs = trip["legs"]
    assert [(l["from"], l["to"]) for l in legs] == [("Gasometro", "Fazenda"), ("Fazenda", "Gasometro")]
    # the Vp1 command closes brake_distance_m before Fazenda on the GF leg (paper: 90 m with its
    # ideal valves; 104 m for the graph's 3 s stroke)
    vp1 = _ev(trip, "vp1_closed")
    assert vp1[0]["x_m"] == pytest.approx(655.0 - brake_distance, abs=1.0)
    # the phases come in the documented order and the run ends
    assert [ph for _, ph in trip["phases"]] == list(PHASES[1:])
    # physically sane all along: inside the pipe, finite, pressures within the blower's reach
    o = trip["outputs"]
    assert np.all(np.isfinite(trip["state"]))
    assert o["position_m"].min() > -2.5 and o["position_m"].max() < 660.0
    for k in ("p1al_pa", "p2al_pa"):
        assert np.all(np.abs(o[k] - 101325.0) < 30000.0)
    assert 5.0 < max(l["max_speed_mps"] for l in legs) < 20.0


def test_zoh_agrees_with_radau_on_the_first_seconds(trip):
    """The twin's integrator vs an independent stiff solver (scipy Radau) on the same command timeline."""
    p = _graph_params()
    cmds = [c for c in trip["commands"] if c[0] <= 12.0]
    t1, x1 = replay_timeline(p, cmds, 12.0, sample_s=0.5, method="zoh")
    t2, x2 = replay_timeline(p, cmds, 12.0, sample_s=0.5, method="Radau", rtol=1e-8,
                             atol=[a / 100.0 for a in DEFAULT_ATOL])
    assert np.max(np.abs(x1[:, 0] - x2[:, 0])) < 0.05          # position [m]
    assert np.max(np.abs(x1[:, 4:10] - x2[:, 4:10])) < 20.0    # pressures [Pa]
    assert np.max(np.abs(x1[:, 10:18] - x2[:, 10:18])) < 1e-3  # valve travels [-]
    assert np.max(np.abs(x1[:, 18] - x2[:, 18])) < 0.01        # blower speed [rad/s]
    # and the replay reproduces the closed loop itself
    i = np.searchsorted(trip["t"], 12.0)
    assert x1[-1, 0] == pytest.approx(trip["state"][i, 0], abs=1e-3)


def test_sequencer_phases_and_commands():
    sp = TripSequencerParams(dwell_s=5.0, final_dwell_s=1.0, stop_hold_s=0.5)
    seq = TripSequencer(sp)
    ph, c = seq.step(0.0, 0.0, 0.0)
    assert ph == "gf_pull" and c["vp1"] == 1.0 and c["va1"] == 1.0 and c["va2"] == 0.0
    assert c["ppu_mode"] == "pull" and c["brake_pressure_pa"] == 0.0 and c["blower_speed_radps"] == 126.0
    ph, c = seq.step(40.0, sp.ppu_m + 10.0, 14.0)        # crossed, not yet inverted
    assert ph == "gf_pull"
    ph, c = seq.step(41.0, sp.ppu_m + sp.inversion_after_ppu_m, 14.0)
    assert ph == "gf_push" and c["va1"] == 0.0 and c["va2"] == 1.0 and c["ppu_mode"] == "push"
    ph, c = seq.step(45.0, sp.fazenda_m - sp.brake_distance_m, 12.0)
    assert ph == "gf_braking" and c["vp1"] == 0.0 and c["brake_pressure_pa"] == 0.0   # delay
    ph, c = seq.step(45.0 + sp.brake_delay_s + sp.brake_ramp_s / 2, 600.0, 8.0)
    assert c["brake_pressure_pa"] == pytest.approx(sp.brake_pressure_pa / 2)
    assert c["va1"] == 0.0                                 # the air brake: chamber 1 closed
    ph, c = seq.step(60.0, 654.0, 0.3)
    assert c["va1"] == 1.0                                 # vented below vent_speed_mps
    seq.step(60.1, 654.0, 0.0)
    ph, c = seq.step(60.7, 654.0, 0.0)
    assert ph == "stopped_fazenda" and c["brake_pressure_pa"] == sp.hold_pressure_pa
    ph, c = seq.step(66.0, 654.0, 0.0)
    assert ph == "fg_pull" and c["va2"] == 1.0 and c["va1"] == 0.0 and c["ppu_mode"] == "pull"
    ph, c = seq.step(90.0, sp.ppu_m - sp.inversion_after_ppu_m, -14.0)
    assert ph == "fg_push" and c["va2"] == 0.0 and c["va1"] == 1.0 and c["ppu_mode"] == "push"
    ph, c = seq.step(100.0, sp.gasometro_m + sp.brake_distance_fg_m, -13.0)
    assert ph == "fg_braking" and c["vp1"] == 0.0 and c["va2"] == 0.0
    seq.step(120.0, 1.0, 0.0)
    ph, c = seq.step(120.6, 1.0, 0.0)
    assert ph == "stopped_gasometro"
    ph, c = seq.step(122.0, 1.0, 0.0)
    assert ph == "done"
    assert [p for _, p in seq.transitions] == list(PHASES[1:])
    # garbage measurements do not move the state machine
    ph2, c2 = seq.step(float("nan"), float("nan"), float("inf"))
    assert ph2 == "done" and all(v == v for v in c2.values() if isinstance(v, float))


def test_brake_protocol_is_pluggable():
    class Const:
        def reset(self, t_s, position_m, speed_mps, target_m):
            self.target = target_m

        def brake_pressure(self, t_s, position_m, speed_mps):
            return 1.23e6

    b = Const()
    seq = TripSequencer(TripSequencerParams(round_trip=0), brake=b)
    seq.step(0.0, 0.0, 0.0)
    seq.step(1.0, 600.0, 10.0)
    seq.step(2.0, 600.0, 10.0)
    ph, c = seq.step(3.0, 600.0, 10.0)
    assert ph == "gf_braking" and c["brake_pressure_pa"] == 1.23e6 and b.target == 655.0
    ol = OpenLoopBrake(1e6, 2.0, 1.0)
    ol.reset(10.0, 0, 0, 0)
    assert ol.brake_pressure(10.5, 0, 0) == 0.0 and ol.brake_pressure(12.0, 0, 0) == 5e5
    assert ol.brake_pressure(20.0, 0, 0) == 1e6


def _window(trip, key, t0, t1):
    t = trip["t"]
    m = (t >= t0) & (t <= t1)
    return t[m], trip["outputs"][key][m] - 101325.0


def test_graph_shows_the_pressure_peak_at_the_ppu_inversion(trip, graph_ideal_trip):
    """Fig. 9 (t ~ 50 s): the paper measured a pressure peak at the GF inversion (pull -> push)
    that its model lacks, and blames "the time response of the flow-directional valves". The
    chamber ahead (2) is closed from the PPU crossing to the inversion (Va2 shut, the PPU's
    junction behind the vehicle) and the vehicle compresses it. With the actuators it keeps
    rising while Va2 and the PPU's valves stroke: the peak comes after the inversion command,
    ~10 % higher and ~1.8 times as wide as with valves that switch at once, which peak at the
    command (docs/model-notes.md, Aeromovel §13, with the figures)."""
    t_inv = _ev(trip, "ppu_inversion")[0]["t_s"]
    t_inv_i = _ev(graph_ideal_trip, "ppu_inversion")[0]["t_s"]
    assert t_inv_i == pytest.approx(t_inv, abs=0.6)
    t, p2 = _window(trip, "p2al_pa", t_inv - 3.0, t_inv + 4.0)
    ti, p2i = _window(graph_ideal_trip, "p2al_pa", t_inv_i - 3.0, t_inv_i + 4.0)
    peak, peak_i = p2.max(), p2i.max()
    t_peak, t_peak_i = t[np.argmax(p2)], ti[np.argmax(p2i)]
    assert 1.04 * peak_i < peak < 1.3 * peak_i
    assert 10e3 < peak < 15e3                               # Pa gauge
    assert abs(t_peak_i - t_inv_i) <= 0.1                  # ideal valves: at the command
    assert t_inv + 0.2 < t_peak < t_inv + 1.5               # the valves' strokes: after it
    width = np.ptp(t[p2 > 0.5 * peak])
    width_i = np.ptp(ti[p2i > 0.5 * peak_i])
    assert width > 1.5 * width_i


def test_the_actuators_cost_the_stepper_few_steps(trip, ideal_trip):
    """The regularised actuators (smooth rate limits, deadbands, end stops) keep the Rosenbrock-W
    stepper's work close to the ideal plant's on the same round trip: the transients of the valve
    strokes and the drive cost a few hundred steps, not a step per tick."""
    s, si = trip["stats"], ideal_trip["stats"]
    assert s["steps"] < 1.25 * si["steps"]
    assert s["rejected"] < 0.05 * s["steps"]
    assert s["jac_evals"] < 3.0 * si["jac_evals"]


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_replay_timeline_holds_the_defaults_before_the_first_command():
    from aeromovel_twin.analysis.trip import replay_timeline
    from aeromovel_twin.model.params import AeromovelParams
    p = AeromovelParams()
    cmds = [(1.0, {"vp1": 1.0, "ppu_mode": "pull", "blower_speed_radps": 126.0})]
    t, x = replay_timeline(p, cmds, 3.0)
    t0, x0 = replay_timeline(p, [(0.0, {})] + cmds, 3.0)
    assert t[0] == 0.0 and np.array_equal(t, t0) and np.array_equal(x, x0)
    i1 = int(round(1.0 / 0.05))
    assert np.all(x[: i1 + 1, 4:10] == p.gas.atmospheric_pressure_pa)   # nothing before t = 1 s
    assert x[-1, 9] != p.gas.atmospheric_pressure_pa                   # the PPU works after


def test_replay_timeline_switches_a_command_at_its_own_time_between_grid_points():
    """Commands at 0.07 s and 0.33 s on a 0.1 s output grid: the ZOH replay steps to each change
    and switches there, as scipy's Radau restarted at each change does (rtol 1e-10, atol / 1000:
    the reference). The chamber and PPU pressures agree within 5 Pa (the replay's own error
    control: rtol 1e-9 and the pressures' atol of 1 Pa over a few dozen steps); a switch at the
    grid point before a change moves them by more than 100 Pa."""
    from aeromovel_twin.model.params import AeromovelParams
    p = AeromovelParams()
    cmds = [(0.07, {"vp1": 1.0, "ppu_mode": "push", "blower_speed_radps": 126.0}),
            (0.33, {"vp1": 0.3, "ppu_mode": "push", "blower_speed_radps": 80.0})]
    t, x = replay_timeline(p, cmds, 0.6, sample_s=0.1, rtol=1e-9)
    tr, xr = replay_timeline(p, cmds, 0.6, sample_s=0.1, method="Radau", rtol=1e-10,
                             atol=[a / 1000.0 for a in DEFAULT_ATOL])
    assert np.allclose(t, np.arange(7) * 0.1) and np.array_equal(t, tr)
    assert np.all(x[0, 4:10] == p.gas.atmospheric_pressure_pa)
    assert np.max(np.abs(x[1:, 4:10] - p.gas.atmospheric_pressure_pa)) > 400.0   # it responds
    assert np.max(np.abs(x[:, 4:10] - xr[:, 4:10])) < 5.0


def test_simulate_trip_takes_the_tick_of_its_params_and_an_explicit_tick_wins():
    """A TripParams (what load_params gives) carries the sequencer's tick of its file: the trip
    acts and samples at it; an explicit tick_s argument overrides it."""
    from aeromovel_twin.analysis.trip import TripParams
    p = TripParams(tick_s=0.1)
    res = simulate_trip(p, duration_s=1.0, events=False)
    assert res["tick_s"] == 0.1 and np.allclose(np.diff(res["t"]), 0.1) and res["t"][-1] == pytest.approx(1.0)
    res = simulate_trip(p, tick_s=0.25, duration_s=1.0, events=False)
    assert res["tick_s"] == 0.25 and np.allclose(res["t"], [0.0, 0.25, 0.5, 0.75, 1.0])
