"""The compiled plant integrator (model/integrator.py) against the Python ZohStepper it copies."""
import math

import numpy as np
import pytest

from aeromovel_twin.model.integrator import PlantIntegrator
from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, compile_constants, input_tuple, rhs
from aeromovel_twin.model.simulator import JAC_INPUT_TOL, PlantSimulator
from aeromovel_twin.model.state import DEFAULT_ATOL, S, initial_state
from twin_numerics import jit
from twin_numerics.stepper import ZohStepper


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


def test_compiled_plant_integrator_matches_the_python_stepper_step_for_step():
    p = AeromovelParams()
    c = compile_constants(p)
    x0 = initial_state(p)
    fast = PlantIntegrator(c, 0.0, x0, rtol=1e-6, atol=DEFAULT_ATOL, jac_input_tol=JAC_INPUT_TOL)
    ref = ZohStepper(rhs, 0.0, x0, c, rtol=1e-6, atol=DEFAULT_ATOL, state_as="list",
                     autonomous=True, jac_input_tol=JAC_INPUT_TOL, h_input_change=True)
    worst = 0.0
    first_apart = None
    for k in range(600):
        U = input_tuple(_inputs(k))
        t = 0.05 * (k + 1)
        a = fast.advance(t, U)
        b = ref.advance(t, U)
        if k % 4 == 0:          # the outputs' derivative handed over, as PlantSimulator does
            fast.provide_derivative(U, rhs(t, list(a), U, c))
            ref.provide_derivative(U, rhs(t, list(b), U, c))
        if first_apart is None and fast.stats != ref.stats:
            first_apart = k
        sc = np.asarray(DEFAULT_ATOL) + 1e-6 * np.abs(b)
        worst = max(worst, float(np.max(np.abs(a - b) / sc)))
    assert fast.t == ref.t
    # the same algorithm: the same steps, rejections, Jacobians and LUs through the propulsion
    # (measured: identical for the first 502 ticks); once the brake locks the wheels, a step-size
    # decision at a near tie can flip on the last bit of the error estimate (LAPACK's LU against
    # the kernel's), and the two then take different but equally valid steps (measured 2269
    # against 2111 steps, states 5.8 error-scale units apart)
    assert first_apart is None or first_apart >= 300, first_apart
    for key in ("steps", "rejected", "jac_evals", "lu_decompositions", "rhs_calls"):
        assert abs(fast.stats[key] - ref.stats[key]) <= 0.15 * ref.stats[key], key
    assert fast.stats["advance_calls"] == ref.stats["advance_calls"] == 600
    assert fast.stats["steps"] > 600 and fast.stats["rejected"] > 0
    # both within the tolerance of the same solution: apart by a few error-scale units at most
    assert worst < 20.0, worst
    assert abs(a[S.X] - b[S.X]) < 1e-4 and a[S.X] > 10.0


@pytest.mark.skipif(not jit.ENABLED, reason="numba not importable: the Python stepper runs")
def test_the_simulator_runs_the_compiled_integrator_where_numba_is_there():
    sim = PlantSimulator(AeromovelParams())
    assert type(sim._stepper) is PlantIntegrator


def test_a_non_finite_start_or_a_time_going_back_is_refused():
    p = AeromovelParams()
    c = compile_constants(p)
    x0 = initial_state(p)
    x0[S.P1AL] = math.inf
    with pytest.raises(ValueError, match="finite"):
        PlantIntegrator(c, 0.0, x0, rtol=1e-6, atol=DEFAULT_ATOL)
    fast = PlantIntegrator(c, 1.0, initial_state(p), rtol=1e-6, atol=DEFAULT_ATOL)
    with pytest.raises(ValueError, match="before"):
        fast.advance(0.5, input_tuple(Inputs()))
