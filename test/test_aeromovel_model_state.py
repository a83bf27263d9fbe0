"""The plant's state table: the Jacobian sparsity it declares (``state.DERIVATIVE_READS``) against
one-column differences of the plant's equations at random states, inputs and parameter sets."""
import numpy as np
import pytest

from aeromovel_twin.model.params import AeromovelParams
from aeromovel_twin.model.plant import compile_constants, derivative
from aeromovel_twin.model.state import DERIVATIVE_READS, JAC_SPARSITY, STATE, STATE_NAMES, S

SEAL_TABLE = {"line.seal_positions_m": [0.0, 200.0, 450.0, 655.0],
              "line.seal_friction_factor": [1.0, 1.4, 0.8, 1.2],
              "line.seal_leak_factor": [1.0, 3.0, 1.5, 2.0]}
FALLING = {"adhesion.falling_friction_ratio": 0.4, "adhesion.falling_friction_decay_spm": 0.6}


def _random_state(rng, p):
    x = np.empty(len(STATE))
    x[S.X] = rng.uniform(p.line.pipe_end_gasometro_m - 1.0, p.line.pipe_end_fazenda_m + 1.0)
    x[S.V] = rng.choice([rng.uniform(-15.0, 15.0), rng.uniform(-1e-4, 1e-4)])
    r = p.vehicle.wheel_radius_m if hasattr(p.vehicle, "wheel_radius_m") else 0.25
    for k in (S.W1, S.W2):
        x[k] = x[S.V] / r * rng.uniform(0.8, 1.2) + rng.uniform(-0.1, 0.1)
    for k in (S.P1AL, S.P2AL, S.PMT, S.P0, S.PM1, S.P01):
        x[k] = 101325.0 + rng.uniform(-40e3, 40e3)
    for k in (S.ZVP1, S.ZVP2, S.ZVA1, S.ZVA2, S.ZU1, S.ZU2, S.ZU3, S.ZU4):
        x[k] = rng.uniform(-0.1, 1.1)
    x[S.WBL] = rng.uniform(0.0, 200.0)
    x[S.PBR] = rng.uniform(0.0, 9e6)
    return x


ACTUATORS = {"actuators.enabled": 1}


@pytest.mark.parametrize("extra", [ACTUATORS, {**ACTUATORS, **SEAL_TABLE}, {**ACTUATORS, **FALLING},
                                   {"actuators.enabled": 0}],
                         ids=["actuators", "seal table", "falling friction", "the paper's ideal actuators"])
def test_every_dependence_of_the_plant_equations_is_in_the_declared_jacobian_sparsity(extra):
    """At 300 random states (pipe ends and buffers included, creeping and sliding wheels, valves
    closed to open) and random set-points, perturbing one state at a time (two step sizes) moves
    only the derivatives DERIVATIVE_READS says read it: a dependence left out would make the
    stepper's grouped differences mix two columns. Every declared entry is seen moving somewhere,
    so the table is not padded either (but the actuator rows with their own state: a valve at
    rest in its deadband has zero slope, and Vp2's opening feeds no flow on this line)."""
    p = AeromovelParams.from_dict(extra)
    C = compile_constants(p).record
    rng = np.random.default_rng(7)
    n = len(STATE)
    seen = np.zeros((n, n), bool)
    for _ in range(300):
        x = _random_state(rng, p)
        U = tuple(float(v) for v in rng.uniform(0.0, 1.0, 8)) + (rng.uniform(0.0, 200.0),
                                                                   rng.uniform(0.0, 9e6))
        f0 = derivative(x, U, C)
        for j in range(n):
            for rel in (1e-7, 1e-3):
                a = x.copy()
                a[j] += rel * max(abs(x[j]), 1.0)
                seen[:, j] |= derivative(a, U, C) != f0
    P = np.array(JAC_SPARSITY)
    missing = [(STATE_NAMES[i], STATE_NAMES[j]) for i, j in np.argwhere(seen & ~P)]
    assert not missing, f"d(row)/d(column) nonzero but not declared: {missing}"
    if extra == ACTUATORS:
        own = {(i, i) for i in range(int(S.ZVP1), n)}
        padded = [(STATE_NAMES[i], STATE_NAMES[j]) for i, j in np.argwhere(P & ~seen)
                  if (i, j) not in own]
        assert not padded, f"declared but never seen: {padded}"


def test_the_sparsity_table_names_every_state_once_and_groups_20_columns_in_10():
    """DERIVATIVE_READS has a row per state, names only known states, and each derivative
    reads its own state but x's (dx/dt = v); the stepper perturbs its 20 columns in 10 groups."""
    from twin_numerics.stepper import column_groups
    keys = [s.key for s in STATE]
    assert list(DERIVATIVE_READS) == keys
    for k, reads in DERIVATIVE_READS.items():
        assert set(reads.split()) <= set(keys), k
        assert (k in reads.split()) == (k != "X"), k
    assert len(column_groups(JAC_SPARSITY)) == 10
