"""The compiled trajectory controller (control/trajectory_kernel.py) against the Python reference
(control/trajectory.py: TrajectoryController with the CascadeController and the Profile).

Realistic inputs: the closed-loop graph on the local backend with the node's controller replaced by
a recording TrajectoryController (its constructor arguments, every ``update`` with a copy of the
measurements and every ``set_mass`` from the mass-estimate subscription, in order). A fresh Python
and a fresh compiled controller are then driven in lockstep with those calls (some altered: a stop
request, unknown phases, non-finite measurements, live tuning) and must give the same references
and commands BIT FOR BIT (the kernel makes the same operations in the same order; no tolerance),
the same profile and the same internal clock. Without numba the kernel runs as Python on the same
arrays and the same tests hold; the node tests need numba (the node picks the compiled controller
only then).
"""
import array
import io
import math
import struct

import pytest

from twin_numerics import jit
from twin_runtime.backends.local import LocalGraph, Parameter
from twin_runtime.graph import build_local

from aeromovel_twin.analysis.closed_loop import run_graph
from aeromovel_twin.control import trajectory_kernel as tk
from aeromovel_twin.control.profile import DECELERATE, ProfileLimits
from aeromovel_twin.control.propulsion import CascadeParams
from aeromovel_twin.control.trajectory import TrajectoryController
from aeromovel_twin.control.trip_sequencer import BRAKE_PHASES, PROPEL_PHASES
from aeromovel_twin.nodes import trajectory_controller as tn

needs_numba = pytest.mark.skipif(not jit.ENABLED, reason="numba absent or off: the node runs "
                                                         "the Python controller")
CONFIGS = {"vp1": [],
           "blower_speed": ["aeromovel_trajectory_controller.cascade.mode=1"],
           "blower_margin": ["aeromovel_trajectory_controller.cascade.blower_margin_pa=2000.0"]}


def _recording_class(calls, made):
    class Recording(TrajectoryController):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            made.append((args, kw))

        def set_mass(self, m_kg):
            calls.append(("set_mass", m_kg))
            super().set_mass(m_kg)

        def update(self, t_s, phase, setpoint, meas):
            args = (t_s, phase, tuple(setpoint), dict(meas))
            ref, cmd = super().update(t_s, phase, setpoint, meas)
            calls.append(("update", args))
            return ref, cmd
    return Recording


def _record(sets=(), requests=()):
    """Run the closed-loop trip with a recording Python controller in the node: (constructor
    arguments, calls, every message of the graph [(topic, t_ns, data)])."""
    calls, made, messages = [], [], []
    rec = _recording_class(calls, made)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(tn, "TrajectoryController", rec)
        mp.setattr(tn, "CompiledTrajectoryController", rec)
        if requests:
            run_graph(sets=sets, requests=requests)
        else:
            messages = _messages(sets)[1]
    assert len(made) == 1
    return made[0], calls, messages


def _messages(sets=()):
    b = build_local("aeromovel_closed_loop", sets=list(sets), log_stream=io.StringIO())
    out = []

    def on(topic, msg, t_ns):
        d = getattr(msg, "data", None)      # (the /clock has none: its time is t_ns)
        out.append((topic, t_ns, tuple(d) if isinstance(d, (list, tuple, array.array)) else d))
    b.graph.add_listener(on)
    b.run()
    return b.instances["aeromovel_trajectory_controller"], out


@pytest.fixture(scope="module")
def recorded():
    return {name: _record(sets) for name, sets in CONFIGS.items()}


def _bits(v):
    return "nan" if math.isnan(v) else struct.pack("<d", v)


def _same(a, b):
    """The same string, or the same float bit for bit (the sign of a zero too)."""
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return _bits(float(a)) == _bits(float(b))


def _assert_same_tick(py_out, c_out, where):
    (ref, cmd), (ref2, cmd2) = py_out, c_out
    assert len(ref2) == 5 and all(_same(a, b) for a, b in zip(ref, ref2)), \
        f"{where}: reference {ref} (Python) != {ref2} (compiled)"
    assert list(cmd) == list(cmd2), f"{where}: command keys {list(cmd)} != {list(cmd2)}"
    assert all(_same(cmd[k], cmd2[k]) for k in cmd), f"{where}: commands {cmd} != {cmd2}"


def _lockstep(made, calls, between=None):
    """Drive a fresh Python and a fresh compiled controller with ``calls``; every reference,
    command, profile and profile time compared. ``between(i, py, c)`` runs before call i.
    Returns (py, compiled, [(call, Python result)])."""
    args, kw = made
    py = TrajectoryController(*args, **kw)
    c = tk.CompiledTrajectoryController(*args, **kw)
    results = []
    for i, (kind, a) in enumerate(calls):
        if between is not None:
            between(i, py, c)
        if kind == "set_mass":
            py.set_mass(a)
            c.set_mass(a)
            assert _same(py.cascade.mass_kg, c.cascade.mass_kg)
            continue
        where = f"call {i}: t = {a[0]!r} s, phase {a[1]!r}"
        out = py.update(*a)
        out2 = c.update(*a)
        _assert_same_tick(out, out2, where)
        results.append((a, out))
        assert (py.profile is None) == (c.profile is None), where
        if py.profile is not None:
            assert py.profile.pieces == c.profile.pieces, where
            assert _same(py.profile.target_m, c.profile.target_m), where
            assert _same(py._tau, c._S[tk.S_TAU]), where
        assert _same(py.cascade._int, c._S[tk.S_INT]), where
    return py, c, results


@pytest.mark.parametrize("config", sorted(CONFIGS))
def test_compiled_trajectory_tick_matches_the_python_controller_tick_for_tick(recorded, config):
    made, calls, _ = recorded[config]
    _, c, results = _lockstep(made, calls)
    # the trip went through every kind of phase, and the mass estimate was taken mid-trip
    phases = {a[1] for a, _ in results}
    assert set(PROPEL_PHASES) | set(BRAKE_PHASES) | {"stopped_fazenda", "done"} <= phases
    kinds = [k for k, _ in calls]
    first_mass = kinds.index("set_mass")
    assert "update" in kinds[:first_mass] and "update" in kinds[first_mass:]
    assert c.cascade.mass_kg != CascadeParams().nominal_mass_kg
    # the blower-speed paths of the cascade did run
    blower = {cmd["blower_speed_radps"] for a, (_, cmd) in results if a[1] in PROPEL_PHASES}
    omega_fixed = min(CascadeParams().blower_speed_radps, made[0][2].blower.omega_max_radps)
    if config == "vp1":
        assert blower == {omega_fixed}
    else:
        assert len(blower) > 10 and min(blower) < omega_fixed


@needs_numba
def test_the_node_with_the_compiled_controller_publishes_the_same_messages(recorded):
    _, _, python_messages = recorded["vp1"]
    traj, compiled_messages = _messages(CONFIGS["vp1"])
    assert isinstance(traj.ctl, tk.CompiledTrajectoryController)
    assert len(compiled_messages) == len(python_messages) > 70000
    assert compiled_messages == python_messages


def test_an_immediate_stop_mid_leg_replans_the_same_comfort_stop():
    made, calls, _ = _record(requests=[(30.0, "immediate"), (45.0, "cancel")])
    stops = []

    def watch(i, py, c):
        if i and calls[i - 1][0] == "update" and c.profile is not None and \
                all(seg == DECELERATE for _, _, seg in c.profile.pieces):
            stops.append(c.profile)
    _, _, results = _lockstep(made, calls, between=watch)
    assert any(bool(a[2][1]) for a, _ in results)
    # a plan_stop profile (decelerate only) ending between the stations, not at one
    ends = {round(p.target_m, 6) for p in stops}
    assert any(100.0 < e < 900.0 for e in ends), ends


def test_a_stop_request_raised_and_dropped_within_a_propelling_phase(recorded):
    # the set-point's stop_now up for 2 s in gf_pull, then down in the same phase (the re-plan to
    # the station waits for the tick after the drop), then again in fg_push
    made, calls, _ = recorded["vp1"]
    windows = [(_index_of(calls, "gf_pull", 300), 40), (_index_of(calls, "fg_push", 100), 20)]
    up = {_next(calls, i, n) for i, w in windows for n in range(w)}

    def alter(i, t, phase, sp, meas):
        return t, phase, (sp[0], 1.0 if i in up else sp[1]), meas
    plans = []

    def watch(i, py, c):
        if not plans or plans[-1] is not c.profile:
            plans.append(c.profile)
    _lockstep(made, _altered(calls, alter), between=watch)
    segments = [{seg for _, _, seg in p.pieces} for p in plans if p is not None]
    assert segments.count({DECELERATE}) == 2          # two plan_stop comfort stops


def _altered(calls, alter):
    """calls with the update arguments replaced by alter(i, t, phase, setpoint, meas) -> args."""
    out = []
    for i, (kind, a) in enumerate(calls):
        out.append((kind, a) if kind != "update" else ("update", alter(i, *a)))
    return out


def _waiting_first(calls, n=20):
    """calls with the first n updates in "waiting" (the closed-loop trip departs at once)."""
    return _altered(calls, lambda i, t, phase, sp, meas: (t, "waiting" if i < n else phase, sp,
                                                          meas))


def _index_of(calls, phase, k):
    """The call index of the k-th update in ``phase``."""
    return [i for i, (kind, a) in enumerate(calls) if kind == "update" and a[1] == phase][k]


def _next(calls, i, n=1):
    """The call index of the n-th update after call i (n < 0: before); set_mass calls skipped."""
    ups = [j for j, (kind, _) in enumerate(calls) if kind == "update"]
    return ups[ups.index(i) + n]


def test_unknown_phase_strings_behave_as_in_the_python_controller(recorded):
    made, calls, _ = recorded["vp1"]
    calls = _waiting_first(calls)
    i_gf = _index_of(calls, "gf_pull", 40)
    i_fg = _index_of(calls, "fg_push", 40)
    i_wait = _index_of(calls, "waiting", 5)
    bogus = {i_gf: "coasting", _next(calls, i_gf, 2): "GF_PULL", i_fg: "fg_coasting",
             _next(calls, i_fg, 2): "", i_wait: "fg"}
    # a non-finite tick returns the cascade's last commands
    nan_after = {_next(calls, i_fg), _next(calls, i_wait)}

    def alter(i, t, phase, sp, meas):
        if i in nan_after:
            meas = {**meas, "p1al_pa": math.nan}
        return t, bogus.get(i, phase), sp, meas
    altered = _altered(calls, alter)
    _, _, results = _lockstep(made, altered)
    by_t = {a[0]: (a, out) for a, out in results}
    for i in bogus:
        assert list(by_t[altered[i][1][0]][1][1]) == ["ppu_mode", "blower_speed_radps"]
    # after "fg_coasting" (starts with "fg": the idle commands vent chamber 2) the NaN tick in
    # fg_push gives those idle commands back
    cmd = by_t[altered[_next(calls, i_fg)][1][0]][1][1]
    assert (cmd["va1"], cmd["va2"], cmd["vp1"]) == (0.0, 1.0, 0.0)


def test_non_finite_measurements_give_the_last_commands_never_nan(recorded):
    made, calls, _ = recorded["vp1"]
    calls = _waiting_first(calls)
    i_push = _index_of(calls, "gf_push", 30)
    i_brake = _index_of(calls, "gf_braking", 10)
    i_wait = _index_of(calls, "waiting", 0)
    held = [_next(calls, i_push, n) for n in range(4)]
    bad = {i_wait: ("p2al_pa", math.nan),                  # before any commands: the idle ones
           held[0]: ("p1al_pa", math.nan), held[1]: ("speed_mps", math.inf),
           held[2]: ("p2al_pa", -math.inf), held[3]: ("position_m", math.nan),
           _next(calls, i_push, 5): ("ppu_distribution_pa", math.nan),   # used as it is
           i_brake: ("position_m", math.inf)}

    def alter(i, t, phase, sp, meas):
        if i in bad:
            k, v = bad[i]
            meas = {**meas, k: v}
        return t, phase, sp, meas
    altered = _altered(calls, alter)
    _, _, results = _lockstep(made, altered)
    for a, (ref, cmd) in results:
        assert all(math.isfinite(v) for v in cmd.values() if not isinstance(v, str)), (a, cmd)
    out = {a[0]: res for a, res in results}
    last_finite = out[calls[_next(calls, i_push, -1)][1][0]][1]
    for i in held:     # the commands of the last finite tick, held
        assert out[calls[i][1][0]][1] == last_finite
    assert out[calls[i_wait][1][0]][1]["va1"] == 1.0                # the idle commands
    # a non-finite position where a leg starts: both refuse it (plan_rest_to_rest)
    i_dep = _index_of(calls, "gf_pull", 0)
    args, kw = made
    for ctl in (TrajectoryController(*args, **kw), tk.CompiledTrajectoryController(*args, **kw)):
        t, _, sp, meas = calls[i_dep][1]
        with pytest.raises(ValueError, match="x0_m"):
            ctl.update(t, "gf_pull", sp, {**meas, "position_m": math.nan})


def test_live_tuning_of_the_cascade_and_the_limits_reaches_the_compiled_tick(recorded):
    made, calls, _ = recorded["vp1"]
    i_gf = _index_of(calls, "gf_pull", 60)
    i_fg = _index_of(calls, "fg_pull", 0)
    tuned = CascadeParams(k_v_1ps=0.9, k_p_1ps=6.0, valve_step=0.0, blower_margin_pa=500.0)
    slow = ProfileLimits(v_max_mps=8.0)

    def between(i, py, c):
        if i == i_gf:
            py.cascade.p = c.cascade.p = tuned
        if i == i_fg:
            py.limits = c.limits = slow
    py, c, results = _lockstep(made, calls, between=between)
    assert c.cascade.p is tuned and c._P[tk.P_K_V] == 0.9 and c._P[tk.P_BLOWER_MARGIN] == 500.0
    # the tuning changed the commands and the second leg's profile
    _, _, untuned = _lockstep(made, calls[:i_gf + 20])
    n = len(untuned)
    assert [out for _, out in results[:n]] != [out for _, out in untuned]
    t_fg = calls[i_fg][1][0]
    assert max(abs(ref[1]) for a, (ref, _) in results if a[0] >= t_fg) <= 8.0 + 1e-9


def _node(**params):
    g = LocalGraph(log_stream=io.StringIO())
    node = g.create_node("aeromovel_trajectory_controller", parameters=params)
    return node, tn.TrajectoryControllerNode(node)


@needs_numba
def test_the_node_tunes_the_compiled_controller_and_keeps_the_python_one_for_the_stand_in():
    node, traj = _node()
    assert isinstance(traj.ctl, tk.CompiledTrajectoryController) and traj.brake is None
    assert node.set_parameters([Parameter("cascade.k_v_1ps", value=0.9)])[0].successful
    assert traj.ctl.cascade.p.k_v_1ps == 0.9 and traj.ctl._P[tk.P_K_V] == 0.9
    assert node.set_parameters([Parameter("profile.v_max_mps", value=9.0)])[0].successful
    assert traj.ctl.limits.v_max_mps == 9.0
    _, traj = _node(air_brake_stand_in=1)
    assert type(traj.ctl) is TrajectoryController
    assert traj.brake is not None and traj.brake.c is traj.ctl.cascade


def test_the_kernel_layout_is_one_slot_per_name():
    def slots(prefix):
        return sorted(v for k, v in vars(tk).items() if k.startswith(prefix) and type(v) is int)
    assert slots("S_") == list(range(tk.S_LAST + 1)) + [tk.S_PIECES]
    assert tk.S_PIECES == tk.S_LAST + tk.N_CMD
    assert tk.N_S == tk.S_PIECES + tk.MAX_PIECES * tk.PIECE_SIZE
    assert slots("P_") == list(range(tk.N_P))
    assert slots("O_") == list(range(tk.O_CMD + 1)) + [tk.O_OWNED]
    assert tk.O_OWNED == tk.O_CMD + tk.N_CMD and tk.N_O == tk.O_OWNED + 1
    assert len(tk.pack_params(CascadeParams(), tk.AeromovelParams(), (0.5, 1.5))) == tk.N_P


def test_a_mass_estimate_in_the_inputs_is_set_by_the_next_tick_as_set_mass_between_ticks(recorded):
    """The node hands the mass estimate over in ``inputs`` (I_MASS, I_MASS_NEW) and ``step`` calls
    set_mass first: the same ticks as set_mass called between them, also for estimates the
    cascade refuses (outside 0.3-3 x nominal, NaN)."""
    made, calls, _ = recorded["vp1"]
    args, kw = made
    direct = tk.CompiledTrajectoryController(*args, **kw)
    slots = tk.CompiledTrajectoryController(*args, **kw)
    n_mass = 0
    for kind, a in calls:
        if kind == "set_mass":
            n_mass += 1
            m = {7: 100.0, 9: math.nan, 11: 1e6}.get(n_mass, a)     # a few refused ones
            direct.set_mass(m)
            slots.inputs[tk.I_MASS] = m
            slots.inputs[tk.I_MASS_NEW] = 1.0
            continue
        out, out2 = direct.update(*a), slots.update(*a)
        assert slots.inputs[tk.I_MASS_NEW] == 0.0
        _assert_same_tick(out, out2, f"t = {a[0]!r} s")
        assert _same(direct.cascade.mass_kg, slots.cascade.mass_kg)
    assert n_mass > 11 and slots.cascade.mass_kg != CascadeParams().nominal_mass_kg
