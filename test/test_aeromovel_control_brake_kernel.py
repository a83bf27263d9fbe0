"""control.brake_kernel: the compiled brake tick is the Python StationStopController, tick for tick.

Each scenario runs the Python controller where it normally runs (the closed-loop graph, the brake
helper's round trip on the stand-in reference, the ABS at full demand on a slippery rail, a
trajectory controller that stops answering) and records every tick's measurements and commands;
the same measurements are then replayed into a fresh CompiledStationStop and every output compared,
bit for bit.
"""
import dataclasses
import io
import math

import numpy as np
import pytest

from aeromovel_twin.control import brake_kernel as K
from aeromovel_twin.control.abs import AbsParams
from aeromovel_twin.control.brake import BrakeControlParams, BrakeMeasurements, StationStopController
from aeromovel_twin.control.mass_estimator import MassEstimatorParams, NominalVehicle
from aeromovel_twin.model.params import AeromovelParams, LineParams
from aeromovel_twin.nodes import brake_controller as brake_node
from twin_numerics import jit

_row = K.commands_row


def _same(a, b):
    return np.array_equal(np.asarray(a, float), np.asarray(b, float), equal_nan=True)


@pytest.fixture
def recorder(monkeypatch):
    """Wraps StationStopController.step: every controller's (constructor args, [(dt, m, out)])."""
    runs = []
    init, step = StationStopController.__init__, StationStopController.step

    def rec_init(self, *args, **kw):
        init(self, *args, **kw)
        self._rec = {"args": (self.p, self.abs.p, self.estimator.p, self.veh, self.line,
                              self.estimator.tick_s), "ticks": [], "params": []}
        runs.append(self._rec)

    def rec_step(self, dt, m):
        copy = dataclasses.replace(m, wheel_speeds_radps=None if m.wheel_speeds_radps is None
                                   else list(m.wheel_speeds_radps),
                                   reference=None if m.reference is None else list(m.reference))
        out = step(self, dt, m)
        self._rec["ticks"].append((dt, copy, _row(out)))
        return out

    monkeypatch.setattr(StationStopController, "__init__", rec_init)
    monkeypatch.setattr(StationStopController, "step", rec_step)
    return runs


def _replay(run):
    """The recorded ticks into a CompiledStationStop: (expected, got) arrays, one row a tick."""
    c = K.CompiledStationStop(*run["args"])
    want, got = [], []
    for dt, m, out in run["ticks"]:
        want.append(out)
        got.append(c.step(dt, m))
    return np.array(want), np.array(got)


def _assert_same(run, min_ticks):
    want, got = _replay(run)
    assert len(want) >= min_ticks
    both_nan = np.isnan(want) & np.isnan(got)
    close = (got == want) | both_nan              # bit for bit: the same operations in the same order
    if not close.all():
        k, j = np.argwhere(~close)[0]
        pytest.fail(f"tick {k}: {K.OUT_KEYS[j]} compiled {got[k, j]!r} != python {want[k, j]!r}")
    return want


needs_numba = pytest.mark.skipif(not jit.ENABLED, reason="numba not importable: the node runs the Python controller")


def _graph_run(sets=()):
    from twin_runtime.graph import build_local
    b = build_local("aeromovel_closed_loop", sets=list(sets), log_stream=io.StringIO())
    b.run()
    return b


@needs_numba
def test_compiled_brake_tick_matches_the_python_controller_through_the_closed_loop_round_trip(recorder, monkeypatch):
    monkeypatch.setattr(brake_node, "USE_COMPILED", False)   # the node runs (and records) the Python one
    _graph_run(["aeromovel_plant.vehicle.mass_kg=5620.0"])
    (run,) = recorder
    want = _assert_same(run, min_ticks=3900)
    owned = want[:, K.OUT_KEYS.index("owned")]
    assert owned.sum() > 1000 and (owned == 0).sum() > 1000      # braking, holds and propulsion
    assert np.ptp(want[:, K.OUT_KEYS.index("mass_estimate_kg")]) > 1000.0   # the estimate moved


@needs_numba
def test_compiled_brake_tick_matches_on_the_stand_in_reference_with_abs_events(recorder):
    from aeromovel_twin.analysis.brake_stop import simulate_brake_trip
    from aeromovel_twin.model.params import AdhesionParams
    p = AeromovelParams(adhesion=dataclasses.replace(AdhesionParams(), friction_coefficient=0.012))
    # the controller assumes the design mu 0.025 and (estimator off) the loaded vehicle: the
    # empty one on a rail of mu 0.012 gets more disc force than it can take and slips
    simulate_brake_trip(p, mass_kg=5620.0, estimator=False, dwell_s=2.0,
                        control=BrakeControlParams(disc_share=1.0))
    (run,) = recorder
    want = _assert_same(run, min_ticks=1000)
    assert want[:, K.OUT_KEYS.index("abs_active")].any()               # the ABS acted


@needs_numba
def test_compiled_brake_tick_matches_when_the_reference_stops_and_the_estimator_is_off(recorder, monkeypatch):
    monkeypatch.setattr(brake_node, "USE_COMPILED", False)
    from twin_runtime.graph import build_local
    b = build_local("aeromovel_closed_loop", sets=["aeromovel_brake_controller.mass_estimator.enabled=0"],
                    log_stream=io.StringIO())
    b.graph.remove_node_at("aeromovel_trajectory_controller", 40.0)
    b.run(80.0)
    (run,) = recorder
    want = _assert_same(run, min_ticks=1500)
    assert (want[:, K.OUT_KEYS.index("mass_estimate_kg")] == 10922.0).all()


@needs_numba
def test_compiled_brake_tick_keeps_its_last_commands_without_a_usable_measurement():
    c = K.CompiledStationStop(BrakeControlParams(), AbsParams(), MassEstimatorParams(),
                              NominalVehicle.from_plant(), LineParams())
    py = StationStopController(BrakeControlParams(), AbsParams(), MassEstimatorParams(),
                               NominalVehicle.from_plant(), LineParams())
    m = BrakeMeasurements(t_s=1.0, phase="gf_braking", position_m=600.0, speed_mps=8.0,
                          acceleration_mps2=-0.5, p1al_pa=1.0e5, p2al_pa=1.02e5,
                          wheel_speeds_radps=[32.0, 32.0], reference=None)
    first = c.step(0.05, m)
    assert _same(first, _row(py.step(0.05, m)))
    for bad in (math.nan, math.inf):
        m2 = dataclasses.replace(m, t_s=1.05, speed_mps=bad)
        assert _same(c.step(0.05, m2), first)             # the last commands, no NaN
        assert _same(_row(py.step(0.05, m2)), first)
    assert all(math.isfinite(v) for v in first[:K.O_SLIP1 + 1])


@needs_numba
def test_compiled_brake_takes_new_parameters_like_the_python_controller():
    args = (BrakeControlParams(), AbsParams(), MassEstimatorParams(), NominalVehicle.from_plant(), LineParams())
    c, py = K.CompiledStationStop(*args), StationStopController(*args)
    new = dataclasses.replace(BrakeControlParams(), kx_1ps2=2.0, comfort_decel_mps2=0.5)
    off = dataclasses.replace(MassEstimatorParams(), enabled=0, initial_mass_kg=8000.0)
    c.set_params(new, None, off)
    py.set_params(new, None, off)
    assert c.mass_kg == py.mass_kg == 8000.0
    m = BrakeMeasurements(t_s=1.0, phase="fg_braking", position_m=700.0, speed_mps=-9.0,
                          acceleration_mps2=0.4, p1al_pa=1.03e5, p2al_pa=0.99e5,
                          wheel_speeds_radps=[-36.0, -36.1], reference=[690.0, -8.9, 0.5, 20.0, 2.0],
                          reference_age_s=0.05)
    for k in range(40):
        m = dataclasses.replace(m, t_s=1.0 + 0.05 * k, position_m=700.0 - 0.45 * k)
        assert _same(c.step(0.05, m), _row(py.step(0.05, m)))


def test_phase_codes_separate_what_the_controller_tells_apart():
    from aeromovel_twin.control.brake import BRAKING_PHASES, HOLD_PHASES
    codes = [K.phase_code(p) for p in BRAKING_PHASES]
    assert len(set(codes)) == len(BRAKING_PHASES) and max(codes) < K.PHASE_HOLD
    assert {K.phase_code(p) for p in HOLD_PHASES} == {K.PHASE_HOLD}
    assert K.phase_code("gf_push") == K.phase_code("no such phase") == K.PHASE_OTHER


def test_the_parameter_vector_fills_every_entry_of_its_layout():
    par = K.pack_params(BrakeControlParams(), AbsParams(), MassEstimatorParams(), NominalVehicle.from_plant(),
                        LineParams(), 0.05, __import__("aeromovel_twin.control.line_model",
                                                       fromlist=["LineShape"]).LineShape(LineParams()))
    assert par.shape == (K.P_N,) and np.isfinite(par).all()
    assert par[K.P_NW] == 40 and par[K.P_NL] == 4           # 2 s and 0.2 s at 0.05 s
    assert par[K.P_THREE] == 3.0


@needs_numba
def test_the_compiled_stop_reference_is_the_python_one_bit_for_bit():
    """The stand-in reference's cubes are libm's pow in Python: so they are in the kernel (a
    literal ``** 3`` compiles to two multiplications, the last bit off for ~1 value in 4)."""
    import numba
    from aeromovel_twin.control.brake import StopReference
    jit.materialize()
    dist = numba.njit(lambda u, a, j: K.stop_distance(u, a, j, 3.0))
    plan = numba.njit(lambda u, D, a, j: K.stop_plan(u, D, a, j, 1.0, 0.15, 3.0))
    at = numba.njit(lambda q, tau: K.stop_at(q[0], q[1], q[2], q[3], q[4], q[5], tau, 3.0))
    rng = np.random.default_rng(7)
    for u, a, j, D, f in rng.uniform((0.1, 0.15, 0.3, 1.0, 0.0), (15.0, 1.0, 1.0, 200.0, 1.2),
                                     size=(20000, 5)):
        assert dist(u, a, j) == StopReference.stopping_distance(u, a, j)
        ref = StopReference(u, D, a, j)
        assert plan(u, D, a, j) == (ref.u0, ref.a, ref.t1, ref.t2, ref.cruise_s)
        q = np.array([ref.u0, ref.a, ref.j, ref.t1, ref.t2, ref.cruise_s])
        assert at(q, f * ref.total) == ref.at(f * ref.total)
