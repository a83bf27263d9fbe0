"""PlantSimulator: the Aeromovel plant on twin_numerics' ZohStepper (no solver restart per tick).

    sim = PlantSimulator(AeromovelParams())
    sim.advance(0.05, Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0))
    sim.t, sim.x, sim.outputs(u)

The parameters are compiled once into a ``CompiledPlant`` and inputs into a tuple (cached per Inputs
object). The stepper is twin_numerics' one ROS34PW2 loop over the plant's equations
(``ZohStepper(..., compiled=True)``): with numba compiled with ``plant.model`` inlined and cached on
disk, without it the same loop as Python. Default tolerances: rtol 1e-6 and a per-state atol
(``state.DEFAULT_ATOL``: 1e-4 m, 1e-6 m/s: below the 1e-4 m/s stiction band of the seals,
1e-4 rad/s, 1 Pa).
"""
from __future__ import annotations

import math

import numpy as np

from twin_numerics import jit
from twin_numerics.stepper import ZohStepper

from .params import AeromovelParams, ParameterError
from .plant import Inputs, outputs_dict, compile_constants, input_tuple, model
from .state import ACTUATOR_STATES, DEFAULT_ATOL, JAC_SPARSITY, STATE_NAMES, initial_state

__all__ = ["PlantSimulator", "DEFAULT_ATOL", "plant_rhs"]


# A Jacobian is kept across input changes of up to 10 % of max(1, |u_i|) per input (ROS34PW2 is a
# W-method; the error control and the stepper's stall rule still refresh a Jacobian that costs
# steps), and after an input change the stepper starts from the step that followed the previous
# change: the closed loop's positioners move a valve every few ticks, each move starts a fast
# chamber-pressure transient, and the remembered cruise step (0.25 s) used to be rejected ~4
# times per move. docs/performance.md (closed loop) has the figures.
JAC_INPUT_TOL = 0.1


def plant_rhs(t, x, U, C):
    """dx/dt of ``plant.model`` (float64 array, state order) at state x (state order: a float64
    array compiled, a list of floats as Python), input tuple U (``input_tuple``) and constants C
    (``CompiledPlant.record``): the stepper's rhs."""
    return model(x, U, C)[0]


plant_rhs = jit.jitable(plant_rhs)


class PlantSimulator:
    """Integrates the plant across zero-order-hold input intervals.

    p: AeromovelParams; x0: initial state (default ``initial_state(p)``); rtol [-]; atol: scalar or
    per-state tuple (STATE_NAMES units); h_max: largest internal step [s]; t0: start time [s].
    """

    def __init__(self, p: AeromovelParams | None = None, x0=None, rtol=1e-6, atol=DEFAULT_ATOL,
                 h_max=None, t0=0.0, jac_max_age=None, jac_input_tol=None):
        self.p = p if p is not None else AeromovelParams()
        self.c = compile_constants(self.p)
        x0 = initial_state(self.p) if x0 is None else [float(v) for v in x0]
        if len(x0) != len(STATE_NAMES):
            raise ParameterError("x0", x0, f"{len(STATE_NAMES)} states ({', '.join(STATE_NAMES)})")
        if not all(math.isfinite(v) for v in x0):
            raise ParameterError("x0", x0, "finite values")
        tol = JAC_INPUT_TOL if jac_input_tol is None else jac_input_tol
        atol = np.broadcast_to(np.asarray(atol, dtype=float), (len(STATE_NAMES),)).copy()
        if not self.p.actuators.enabled:
            # the paper's ideal actuators: their states stay at rest, out of the error norm (an
            # RMS over the states: ten dormant ones would loosen the others' by sqrt(2))
            atol[list(ACTUATOR_STATES)] = math.inf
        self._stepper = ZohStepper(plant_rhs, t0, x0, self.c.record, rtol=rtol, atol=atol,
                                   h_max=h_max, autonomous=True, jac_max_age=jac_max_age,
                                   jac_input_tol=tol, h_input_change=True,
                                   jac_sparsity=JAC_SPARSITY, compiled=True)
        jit.say_compiling(self._stepper.loop, "the Aeromovel plant", "15-20 s")
        self._stepper.prepare(input_tuple(Inputs()))
        self._u_obj = None
        self._u_tup = None

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return self._stepper.t

    @property
    def x(self):
        """State as a list of floats (STATE_NAMES order)."""
        return self._stepper.x.tolist()

    @property
    def stats(self) -> dict:
        return self._stepper.stats

    def _tuple(self, u):
        if u is self._u_obj:
            return self._u_tup
        tup = u if type(u) is tuple else input_tuple(u)
        self._u_obj, self._u_tup = u, tup
        return tup

    def advance(self, t_end_s: float, u: Inputs):
        """Integrate to t_end_s [s] with u held constant; returns the state (list)."""
        self._stepper.advance(t_end_s, self._tuple(u))
        return self.x

    def outputs(self, u: Inputs) -> dict:
        """Named outputs at the current state (plant.outputs).

        The same model evaluation gives dx/dt at the current state, which the stepper takes as
        the first stage of the next ``advance`` with the same u (one rhs call fewer per tick)."""
        return outputs_dict(self.output_values(u))

    def output_values(self, u: Inputs) -> tuple:
        """The same outputs as the model's tuple, unnamed (``plant.OUTPUT_INDEX`` gives each
        one's place): the plant node's tick reads a few of them without building the dict."""
        U = self._tuple(u)
        d, o = model(self._stepper.x, U, self.c.record)
        self._stepper.provide_derivative(U, d)
        return o


def warm_up() -> float:
    """Compile (or load from numba's disk cache) the plant and its integrator now: one tick of the
    default plant. Returns the seconds it took (~20 s the first time after an install, well under
    1 s after). ``.ci/run`` calls it once per install, before the tests."""
    import time

    t0 = time.perf_counter()
    sim = PlantSimulator()
    u = Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=100.0)
    sim.advance(0.05, u)
    sim.outputs(u)
    return time.perf_counter() - t0
