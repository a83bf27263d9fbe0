"""twin_numerics.stepper._close: the "same input" test behind ``jac_input_tol`` (a small input move
keeps the Jacobian), at its edges: the relative-or-absolute scale max(1, |a|, |b|), the inclusive
bound, sequences, and everything that is not a float sequence counting as not close."""
import math

import pytest

from twin_numerics.stepper import _close


@pytest.mark.parametrize("a, b, tol, expected", [
    (1.0, 1.0005, 1e-3, True),
    (1.0, 1.002, 1e-3, False),
    (0.0, 5e-4, 1e-3, True),             # absolute below 1: the scale is 1
    (0.0, 2e-3, 1e-3, False),
    (1000.0, 1000.5, 1e-3, True),        # relative above 1: 0.5 <= 1e-3 * 1000.5
    (1000.0, 1002.0, 1e-3, False),
    (-1000.0, -1000.5, 1e-3, True),      # |a|, |b|: the sign does not matter
    (0.0, 0.5, 0.5, True),               # the bound is inclusive
    (0.0, 0.5000001, 0.5, False),
    (1.0, 1.0, 0.0, True),
    (2.0, 1.0, 0.6, True),               # scale max(|a|, |b|) = 2, not |b| = 1
    (1.0, 2.0, 0.6, True),
    (1.0, 2.0, 0.4, False),
    ((1.0, 2.0), (1.0, 2.0005), 1e-3, True),
    ((1.0, 2.0), (1.0, 2.01), 1e-3, False),
    ((1.0, 2.0), (1.01, 2.0), 1e-3, False),   # every entry, not only the last
    ((1.0,), [1.0], 1e-3, True),
    ((1.0, 2.0), (1.0,), 1e-3, False),
    ((), (), 1e-3, True),
    (1.0, (1.0,), 1e-3, False),
    (1, 1, 1e-3, False),                 # ints are not the float inputs it compares
    ((1.0, "a"), (1.0, "a"), 1e-3, False),
    (math.nan, math.nan, 1e-3, False),
    ((math.nan,), (1.0,), 1.0, False),
    (None, None, 1e-3, False),
])
def test_close(a, b, tol, expected):
    assert _close(a, b, tol) is expected
