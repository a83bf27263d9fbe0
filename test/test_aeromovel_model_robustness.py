"""The plant never goes NaN: random (sanitised) commands every tick, and from odd initial states."""
import math
import random

import pytest

from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import Inputs, initial_state, sanitize_inputs
from aeromovel_twin.model.simulator import PlantSimulator
from aeromovel_twin.model.state import S


@pytest.mark.parametrize("actuators", [0, 1])
@pytest.mark.parametrize("seed", [1, 2])
def test_random_commands_keep_the_state_finite_and_in_the_pipe(seed, actuators):
    rng = random.Random(seed)
    p = AeromovelParams().replace(**{"actuators.enabled": actuators})
    sim = PlantSimulator(p, x0=initial_state(p, 300.0))
    prev = Inputs()
    modes = ["push", "pull", "off", "push_pull", "bogus"]
    u = prev
    for k in range(1, 601):
        if k % 20 == 1:   # a new random command every second, some of them bad
            raw = {"vp1": rng.choice([0.0, 0.3, 1.0, 1.5, float("nan")]),
                   "va1": rng.choice([0.0, 1.0, -1.0]), "va2": rng.choice([0.0, 1.0]),
                   "ppu_mode": rng.choice(modes),
                   "blower_speed_radps": rng.choice([0.0, 126.0, 186.4, 1e4, float("inf")]),
                   "brake_pressure_pa": rng.choice([0.0, 4e6, 9.4e6, -1.0])}
            u, _ = sanitize_inputs(raw, p, prev)
            prev = u
        x = sim.advance(k * 0.05, u)
        assert all(math.isfinite(v) for v in x), (k, x)
        assert p.line.pipe_end_gasometro_m < x[0] < p.line.pipe_end_fazenda_m
        assert all(v > 0.0 for v in x[S.P1AL:S.P01 + 1])       # absolute pressures stay positive
    o = sim.outputs(u)
    assert all(math.isfinite(v) for v in o.values() if isinstance(v, float))
    if actuators:      # the actuators' physical values stay in their ranges
        assert all(-1e-9 <= o[k] <= 1.0 + 1e-9 for k in o if k.endswith("_position"))
        assert 0.0 <= o["brake_pressure_pa"] <= p.brake.max_pressure_pa * (1 + 1e-9)
        assert -1e-6 <= o["blower_speed_radps"] <= p.blower.omega_max_radps * (1 + 1e-9)
