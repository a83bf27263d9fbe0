"""Efficiency contracts of twin_numerics.ZohStepper (issue 11 item 4): step counts, rejections,
rhs calls, Jacobian evaluations and LU decompositions on reference problems, bounded so that a change
that costs speed fails here.

Each figure below is what the stepper does today (measured 2026-12-16, docs/testing.md "Numerics
contracts"); the bound is the figure + MARGIN (10 %). On the fixed reference problems (a smooth
decay, Robertson) a count more than 10 % BELOW its figure fails too: the numerics changed (or a
counter broke), and the figures are to be re-measured and restated here and in docs/testing.md.
The Aeromovel trip is bounded from above only, by ``AEROMOVEL_TRIP`` (one number per count: an
analytic plant Jacobian may lower them; update the figure when it lands). The accuracy of each run
is asserted alongside, so that a cheaper but wrong integration does not pass either.
"""
import math

import pytest

from twin_numerics import ZohStepper

MARGIN = 0.10

#: smooth decay x1' = -x1, x2' = -10 x2 + x1 over [0, 10] s, rtol 1e-6, atol 1e-9
DECAY_ONE_CALL = {"steps": 475, "rejected": 0, "rhs_calls": 2038, "jac_evals": 46,
                  "lu_decompositions": 80}
#: the same in 100 advance() calls of 0.1 s (a controller tick)
DECAY_TICKS = {"steps": 511, "rejected": 0, "rhs_calls": 2173, "jac_evals": 43,
               "lu_decompositions": 72}
#: Robertson's problem to t = 40 s, rtol 1e-6, atol (1e-8, 1e-14, 1e-6), finite-difference Jacobian
ROBERTSON_FD = {"steps": 257, "rejected": 19, "rhs_calls": 1809, "jac_evals": 181,
                "lu_decompositions": 267}
#: the same with the analytic Jacobian (3 rhs calls fewer per Jacobian)
ROBERTSON_JAC = {"steps": 257, "rejected": 19, "rhs_calls": 1266, "jac_evals": 181,
                 "lu_decompositions": 267}
#: non-autonomous x' = cos t + u over 10 ticks of 0.5 s, u stepping 0 -> 0.1 at t = 2.5 s,
#: rtol 1e-8, atol 1e-10 (the time-derivative term and the Jacobian refresh on an input change)
NONAUT_ROS34PW2 = {"steps": 1177, "rejected": 2, "rhs_calls": 4942, "jac_evals": 114,
                   "lu_decompositions": 305}
#: the Aeromovel open-loop round trip (simulate_trip defaults: tick 0.05 s, rtol 1e-6, 212.55 s):
#: UPPER bounds only. The lead's analytic plant Jacobian changes rhs_calls and maybe jac_evals:
#: update these figures then (and docs/testing.md).
# rhs_calls: 20 118 before the actuator states (issue 22: 10 more states, so each forward-difference
# Jacobian costs 10 more rhs calls: 430 Jacobians, 23 793 calls; the paper's plant, actuators off)
AEROMOVEL_TRIP = {"steps": 4844, "rejected": 108, "rhs_calls": 23793, "jac_evals": 458,
                  "lu_decompositions": 778}


def _check(stats, figures, two_sided=True):
    for key, fig in figures.items():
        hi = math.ceil(fig * (1.0 + MARGIN)) if fig else 0
        lo = math.floor(fig * (1.0 - MARGIN))
        assert stats[key] <= hi, f"{key} = {stats[key]} > {hi} (figure {fig} + {MARGIN:.0%})"
        if two_sided:
            assert stats[key] >= lo, (f"{key} = {stats[key]} < {lo} (figure {fig} - {MARGIN:.0%}): "
                                      "re-measure and restate the figures")


def _decay(t, x, u, p):
    return [-x[0], -10.0 * x[1] + x[0]]


def _decay_exact(t):
    x1 = math.exp(-t)
    return x1, (math.exp(-t) - math.exp(-10.0 * t)) / 9.0


@pytest.mark.parametrize("ticks, figures", [(1, DECAY_ONE_CALL), (100, DECAY_TICKS)])
def test_smooth_decay_step_and_jacobian_counts(ticks, figures):
    s = ZohStepper(_decay, 0.0, [1.0, 0.0], None, rtol=1e-6, atol=1e-9)
    for k in range(1, ticks + 1):
        s.advance(10.0 * k / ticks, 0.0)
    assert s.stats["advance_calls"] == ticks
    _check(s.stats, figures)
    x1, x2 = _decay_exact(10.0)
    assert s.x[0] == pytest.approx(x1, rel=1e-4) and s.x[1] == pytest.approx(x2, rel=1e-4)


def _rob(t, y, u, p):
    y1, y2, y3 = y
    return [-0.04 * y1 + 1e4 * y2 * y3, 0.04 * y1 - 1e4 * y2 * y3 - 3e7 * y2 * y2, 3e7 * y2 * y2]


def _rob_jac(t, y, u, p):
    _y1, y2, y3 = y
    return [[-0.04, 1e4 * y3, 1e4 * y2], [0.04, -1e4 * y3 - 6e7 * y2, -1e4 * y2], [0.0, 6e7 * y2, 0.0]]


@pytest.mark.parametrize("jac, figures", [(None, ROBERTSON_FD), (_rob_jac, ROBERTSON_JAC)])
def test_robertson_step_and_jacobian_counts(jac, figures):
    s = ZohStepper(_rob, 0.0, [1.0, 0.0, 0.0], None, rtol=1e-6, atol=[1e-8, 1e-14, 1e-6], jac=jac,
                   state_as="list")
    s.advance(40.0, 0.0)
    _check(s.stats, figures)
    # Hairer & Wanner's reference solution at t = 40
    assert s.x[0] == pytest.approx(0.7158270687, rel=1e-4)
    assert s.x[1] == pytest.approx(9.185534764e-6, rel=1e-3)
    assert s.x[2] == pytest.approx(0.2841637457, rel=1e-4)
    assert sum(s.x) == pytest.approx(1.0, abs=1e-9)       # mass is conserved by every stage


def _cos(t, x, u, p):
    return [math.cos(t) + u]


def test_non_autonomous_problem_with_an_input_step_counts():
    s = ZohStepper(_cos, 0.0, [0.0], None, rtol=1e-8, atol=1e-10)
    for k in range(1, 11):
        s.advance(0.5 * k, 0.1 if k > 5 else 0.0)
    _check(s.stats, NONAUT_ROS34PW2)
    assert s.x[0] == pytest.approx(math.sin(5.0) + 0.1 * 2.5, abs=2e-6)


def test_aeromovel_trip_step_and_jacobian_counts_do_not_grow(paper_trip):
    r = paper_trip                                    # simulate_trip(): AeromovelParams()
    _check(r["stats"], AEROMOVEL_TRIP, two_sided=False)
    assert r["stats"]["advance_calls"] == pytest.approx(r["t"][-1] / 0.05, abs=1)
    # the trip it costs that much for: both legs arrive at their stations
    assert [leg["reached"] for leg in r["legs"]] == [True, True]
