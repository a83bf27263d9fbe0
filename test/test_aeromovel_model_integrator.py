"""The Aeromovel plant on twin_numerics' one ROS34PW2 loop (PlantSimulator), against an independent
tight Radau solution, and the loop's rules on the path the plant runs (compiled where numba is)."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, compile_constants, input_tuple, rhs
from aeromovel_twin.model.simulator import JAC_INPUT_TOL, PlantSimulator
from aeromovel_twin.model.state import DEFAULT_ATOL, STATE_NAMES, S, initial_state
from twin_numerics import jit, stepper

TICK = 0.05
N_TICKS = 600


def _inputs(k):
    """A closed-loop-like command sequence: a positioner staircase on Vp1 (2 % steps every few
    ticks), the PPU pulling then pushing, a vent opening, the brake applied near the end."""
    vp1 = min(1.0, 0.02 * (k // 3))
    if k < 300:
        return Inputs(vp1=vp1, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    if k < 500:
        return Inputs(vp1=max(0.0, 1.0 - 0.02 * ((k - 300) // 2)), va2=0.5, ppu_mode="push",
                      blower_speed_radps=110.0)
    return Inputs(va1=1.0, va2=1.0, ppu_mode="off", brake_pressure_pa=min(4e6, 2e4 * (k - 500)))


@pytest.fixture(scope="module")
def radau_reference():
    """The state at every tick from scipy's Radau (rtol 1e-10, atol = DEFAULT_ATOL / 1e4) across
    the same zero-order-hold intervals: an independent implicit Runge-Kutta method, ~1e4 times
    tighter than the twin."""
    p = AeromovelParams()
    c = compile_constants(p)
    x = np.array(initial_state(p))
    atol = np.asarray(DEFAULT_ATOL) * 1e-4
    out = []
    for k in range(N_TICKS):
        U = input_tuple(_inputs(k))
        x = solve_ivp(lambda t, y: rhs(t, y, U, c), (TICK * k, TICK * (k + 1)), x, method="Radau",
                      rtol=1e-10, atol=atol).y[:, -1]
        out.append(x)
    return np.array(out)


def _twin(ticks, scale=1.0):
    """PlantSimulator's states at every tick, rtol and atol scaled by ``scale`` from the defaults."""
    sim = PlantSimulator(rtol=1e-6 * scale, atol=tuple(a * scale for a in DEFAULT_ATOL))
    return sim, np.array([sim.advance(TICK * (k + 1), _inputs(k)) for k in range(ticks)])


def _error_scale_units(x, ref, scale=1.0):
    """|x - ref| in units of the twin's error scale atol + rtol max|ref| (the largest |ref| up to
    that tick), per tick and state: a global error carries the local errors made while |x| was
    large, so a state passing through zero (the speed at a reversal) is measured against the
    scale its errors were made at, not against atol alone."""
    seen = np.maximum.accumulate(np.abs(ref), axis=0)
    return np.abs(x - ref) / (np.asarray(DEFAULT_ATOL) * scale + 1e-6 * scale * seen)


def test_the_plant_stepper_agrees_with_a_tight_radau_solution_tick_for_tick(radau_reference):
    """600 ticks of valve moves, a PPU reversal and a brake application: every state at every
    tick within 100 error-scale units (atol + rtol max|x|) of Radau's: the global error of a
    tolerance-controlled integration over ~2 000 steps (measured 5, the speed in the push phase,
    where the vehicle reverses through the seals' stiction band); the position within 1 mm, ~10
    atol (measured 0.12 mm: the paper's plant leaves its ten actuator states, at rest, out of the
    error norm; counted, they would dilute it and give 0.92 mm)."""
    sim, x = _twin(N_TICKS)
    err = _error_scale_units(x, radau_reference)
    assert err.max() < 100.0, (err.max(), np.unravel_index(err.argmax(), err.shape))
    assert np.max(np.abs(x[:, S.X] - radau_reference[:, S.X])) < 1e-3
    assert x[-1, S.X] > 10.0                              # it went somewhere
    assert sim.stats["advance_calls"] == N_TICKS and sim.stats["rejected"] > 0


def test_the_plant_stepper_converges_to_the_radau_solution_with_its_tolerances(radau_reference):
    """Tolerance proportionality on the propulsion (300 ticks): rtol and atol 100 times tighter
    make the largest deviation from Radau, in absolute units per state, at least 20 times smaller
    (measured ~150 times for the pressures, ~200 for position and speed)."""
    n = 300
    _, loose = _twin(n)
    _, tight = _twin(n, scale=1e-2)
    ref = radau_reference[:n]
    for i, name in enumerate(STATE_NAMES):
        e_loose = np.max(np.abs(loose[:, i] - ref[:, i]))
        e_tight = np.max(np.abs(tight[:, i] - ref[:, i]))
        if e_loose > 10 * np.asarray(DEFAULT_ATOL)[i] * 1e-2:       # above the reference's noise
            assert e_tight < e_loose / 20.0, (name, e_loose, e_tight)


def test_the_simulator_runs_the_one_loop_compiled_where_numba_is_there():
    """One loop: PlantSimulator's stepper is twin_numerics' ZohStepper, its loop the stepper's
    closure compiled (a numba dispatcher over that very code) with numba, the closure itself
    without it."""
    sim = PlantSimulator(AeromovelParams())
    assert type(sim._stepper) is stepper.ZohStepper
    loop = sim._stepper.loop
    code = getattr(loop, "py_func", loop).__code__
    assert code is stepper._loop(None, None).__code__
    assert hasattr(loop, "signatures") == jit.ENABLED


def test_a_large_input_change_refreshes_the_jacobian_at_the_new_input():
    """The rule ``jac_on_input_change`` on the plant's path: after an input move larger than
    JAC_INPUT_TOL the next advance evaluates the Jacobian afresh, at the new input (the one the
    stepper holds equals forward differences of the plant at the new input); a move within it
    keeps the Jacobian. A short interval (one tiny accepted step) so that no rejection or age
    refresh can stand in for the rule."""
    sim = PlantSimulator()
    u0 = Inputs(vp1=0.5, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    sim.advance(2.0, u0)
    sim.advance(2.0 + 1e-6, u0)          # a Jacobian held (an aged-out one is re-made here)
    st = sim._stepper
    j0 = st.stats["jac_evals"]
    small = Inputs(vp1=0.5 + 0.5 * JAC_INPUT_TOL, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    sim.advance(2.0 + 2e-6, small)
    assert st.stats["jac_evals"] == j0
    big = Inputs(vp1=1.0, va1=1.0, ppu_mode="push", blower_speed_radps=126.0)
    x_start = np.array(sim.x)
    rej = st.stats["rejected"]
    sim.advance(2.0 + 3e-6, big)
    assert st.stats["rejected"] == rej, "a rejection would refresh the Jacobian by itself"
    assert st.stats["jac_evals"] == j0 + 1
    # the held Jacobian is the plant's at (x_start, big): forward differences of rhs
    c, U = compile_constants(sim.p), input_tuple(big)
    f0 = np.array(rhs(0.0, x_start, U, c))
    J = np.empty((len(x_start), len(x_start)))
    for j in range(len(x_start)):
        d = math.sqrt(np.finfo(float).eps) * max(abs(x_start[j]), 1000.0 * DEFAULT_ATOL[j])
        xd = x_start.copy()
        xd[j] += d
        J[:, j] = (np.array(rhs(0.0, xd, U, c)) - f0) / (xd[j] - x_start[j])
    np.testing.assert_allclose(st.jacobian, J, rtol=1e-6, atol=1e-9 * np.abs(J).max())


def test_a_non_finite_start_or_a_time_going_back_is_refused():
    p = AeromovelParams()
    x0 = initial_state(p)
    x0[S.P1AL] = math.inf
    with pytest.raises(Exception, match="finite"):
        PlantSimulator(p, x0=x0)
    sim = PlantSimulator(p, t0=1.0)
    with pytest.raises(ValueError, match="before"):
        sim.advance(0.5, Inputs())
