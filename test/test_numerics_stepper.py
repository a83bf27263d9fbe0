"""Tests of twin_numerics.stepper.ZohStepper against independent references."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin_numerics.stepper import ZohStepper, column_groups


def robertson(t, y, u, p):
    """Robertson kinetics (Hairer & Wanner, Solving ODEs II, sec. IV.1)."""
    return [-0.04 * y[0] + 1e4 * y[1] * y[2],
            0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,
            3e7 * y[1] ** 2]


def robertson_jac(t, y, u, p):
    return [[-0.04, 1e4 * y[2], 1e4 * y[1]],
            [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
            [0.0, 6e7 * y[1], 0.0]]


@pytest.fixture(scope="module")
def robertson_ref():
    sol = solve_ivp(lambda t, y: robertson(t, y, None, None), (0.0, 40.0), [1.0, 0.0, 0.0],
                    method="Radau", rtol=1e-10, atol=[1e-14, 1e-18, 1e-14], dense_output=True)
    return sol


def _run_robertson(rtol, **kw):
    s = ZohStepper(robertson, 0.0, [1.0, 0.0, 0.0], None, rtol=rtol, atol=[1e-8, 1e-12, 1e-8], **kw)
    out = []
    for k in range(1, 41):
        out.append(s.advance(float(k), 0.0))
    return s, np.array(out)


@pytest.mark.parametrize("use_jac", [False, True])
def test_robertson_matches_radau(robertson_ref, use_jac):
    s, out = _run_robertson(1e-5, jac=robertson_jac if use_jac else None)
    ref = robertson_ref.sol(np.arange(1.0, 41.0)).T
    relerr = np.abs(out - ref) / np.abs(ref)
    assert relerr.max() < 1e-4
    # mass conservation: sum of the rates is zero, the linearly implicit method keeps it to rounding
    assert np.abs(out.sum(axis=1) - 1.0).max() < 1e-12
    assert s.t == 40.0


def test_error_scales_with_tolerance(robertson_ref):
    ref = robertson_ref.sol(40.0)
    errs = []
    for rtol in (1e-3, 1e-5):
        s, out = _run_robertson(rtol)
        errs.append(np.max(np.abs(out[-1] - ref) / np.abs(ref)))
    assert errs[1] < errs[0] / 20.0  # measured 83x for ros34pw2 (tolerance-proportional)


def test_stiff_linear_system_matches_expm():
    from scipy.linalg import expm
    rng = np.random.default_rng(3)
    lam = -np.logspace(-1, 6, 8)  # eigenvalues spanning 1e-1 .. 1e6 (1/s)
    Q, _ = np.linalg.qr(rng.normal(size=(8, 8)))
    A = Q @ np.diag(lam) @ Q.T
    b = rng.normal(size=8)

    def rhs(t, x, u, p):
        return A @ x + b * u

    x0 = rng.normal(size=8)
    s = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=1e-9)
    x = x0.copy()
    u_seq = [1.0, -0.5, 2.0, 0.0]
    T = 0.5
    xs = x0
    for k, u in enumerate(u_seq):
        xs = s.advance((k + 1) * T, u)
        # exact ZOH propagation: x+ = e^{AT} x + A^{-1}(e^{AT}-I) b u
        E = expm(A * T)
        x = E @ x + np.linalg.solve(A, (E - np.eye(8)) @ b * u)
        assert np.max(np.abs(xs - x)) < 1e-4 * max(1.0, np.max(np.abs(x)))


def test_zoh_first_order_lag_exact():
    tau = 0.2

    def lag(t, x, u, p):
        return [(p * u - x[0]) / tau]

    s = ZohStepper(lag, 0.0, [0.0], 2.0, rtol=1e-6, atol=1e-8, state_as="list")
    y = 0.0
    tick = 0.05
    rng = np.random.default_rng(5)
    for k in range(200):
        u = float(rng.choice([0.0, 1.0, -1.0, 0.5]))
        x = s.advance((k + 1) * tick, u)
        y = 2.0 * u + (y - 2.0 * u) * math.exp(-tick / tau)
        assert x[0] == pytest.approx(y, abs=1e-6)  # measured 1.3e-7
    assert s.t == pytest.approx(200 * tick, abs=1e-12)


def test_never_steps_past_t_end():
    seen = []

    def rhs(t, x, u, p):
        seen.append(t)
        return [-x[0]]

    s = ZohStepper(rhs, 0.0, [1.0], None, rtol=1e-3, atol=1e-6, h0=10.0)
    s.advance(0.3, 0.0)
    assert max(seen) <= 0.3
    assert s.t == 0.3
    s.advance(0.7, 0.0)
    assert max(seen) <= 0.7


def test_nonfinite_derivative_raises_with_time():
    def rhs(t, x, u, p):
        return [float("nan") if t > 1.0 else -x[0]]

    s = ZohStepper(rhs, 0.0, [1.0], None, rtol=1e-4, atol=1e-8)
    s.advance(1.0, 0.0)
    with pytest.raises(FloatingPointError, match="t = 1"):
        s.advance(2.0, 0.0)
    assert np.all(np.isfinite(s.x))


def test_bad_arguments_are_clear_errors():
    f = lambda t, x, u, p: [-x[0]]  # noqa: E731
    with pytest.raises(ValueError, match="rtol"):
        ZohStepper(f, 0.0, [1.0], None, rtol=-1.0)
    with pytest.raises(ValueError, match="atol"):
        ZohStepper(f, 0.0, [1.0, 2.0], None, atol=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="x0"):
        ZohStepper(f, 0.0, [float("nan")], None)
    s = ZohStepper(f, 1.0, [1.0], None)
    with pytest.raises(ValueError, match="before"):
        s.advance(0.5, 0.0)


def test_a_state_at_rest_with_atol_inf_stays_out_of_the_error_norm():
    """The norm is an RMS over the states: k dormant states (derivative 0) counted in it would
    loosen the moving ones' control by sqrt(1 + k). With atol inf they are left out, and the
    integration takes the very steps of the problem without them (the same arithmetic on the
    moving state); with a finite atol it takes fewer, larger steps."""
    def lag(t, x, u, p):
        return [u - 30.0 * x[0] + 3.0 * math.cos(7.0 * t)]

    def lag_and_rest(t, x, u, p):
        return [u - 30.0 * x[0] + 3.0 * math.cos(7.0 * t), 0.0, 0.0, 0.0]

    alone = ZohStepper(lag, 0.0, [0.0], None, rtol=1e-6, atol=1e-8)
    out = ZohStepper(lag_and_rest, 0.0, [0.0, 1.0, 2.0, 3.0], None, rtol=1e-6,
                     atol=[1e-8, math.inf, math.inf, math.inf])
    diluted = ZohStepper(lag_and_rest, 0.0, [0.0, 1.0, 2.0, 3.0], None, rtol=1e-6, atol=1e-8)
    for k in range(1, 21):
        alone.advance(0.1 * k, 1.0)
        out.advance(0.1 * k, 1.0)
        diluted.advance(0.1 * k, 1.0)
    assert out.stats["steps"] == alone.stats["steps"]
    assert out.x[0] == pytest.approx(alone.x[0], rel=1e-12)
    assert list(out.x[1:]) == [1.0, 2.0, 3.0]
    assert diluted.stats["steps"] < alone.stats["steps"]
    with pytest.raises(ValueError, match="atol"):          # at least one state in the norm
        ZohStepper(lag, 0.0, [0.0], None, atol=math.inf)


# --------------------------------------------------------------------------- method properties
def _fixed_steps(f, x0, t_end, N, jac, autonomous=False):
    """N equal ROS34PW2 steps to t_end through the stepper's own loop: h0 = h_max = t_end / N and
    a tolerance no step can fail (rtol 1e3), a new Jacobian every step (jac_max_age 1)."""
    h = t_end / N
    s = ZohStepper(f, 0.0, x0, None, rtol=1e3, atol=1e3, jac=jac, h0=h, h_max=h, jac_max_age=1,
                   autonomous=autonomous)
    s.advance(t_end, 0.2)
    assert s.stats["steps"] == N and s.stats["rejected"] == 0
    return s


def _fixed_step_error(jac, N):
    """Global error at t = 1 of N fixed steps, Jacobian from `jac`."""
    def f(t, x, u, p):
        return [-x[0] * x[1] + math.sin(t), x[0] - 0.5 * x[1] ** 2 + u]

    ref = solve_ivp(lambda t, y: f(t, y, 0.2, None), (0.0, 1.0), [1.0, 0.5], method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    return np.abs(_fixed_steps(f, [1.0, 0.5], 1.0, N, jac).x - ref).max()


def test_w_method_order_with_wrong_jacobian():
    """W-method property: order 3 holds with a Jacobian that is plain wrong (so reuse is sound)."""
    exact = lambda t, x, u, p: [[-x[1], -x[0]], [1.0, -x[1]]]  # noqa: E731
    wrong = lambda t, x, u, p: [[0.3, 1.0], [-2.0, 0.1]]  # noqa: E731
    for jac in (exact, wrong):
        e1, e2 = _fixed_step_error(jac, 20), _fixed_step_error(jac, 80)
        observed = math.log(e1 / e2) / math.log(4.0)
        assert abs(observed - 3) < 0.25, (jac, observed)


def test_l_stable_one_huge_step():
    """R(inf) = 0: one step with h*lambda = -1e12 damps the stiff mode completely; the adaptive
    integrator also gets through a stiff decay to its equilibrium."""
    lam = -1e12
    s = _fixed_steps(lambda t, x, u, p: [lam * x[0]], [1.0], 1.0, 1, lambda t, x, u, p: [[lam]],
                     autonomous=True)
    assert abs(s.x[0]) < 1e-9
    s2 = ZohStepper(lambda t, x, u, p: [lam * (x[0] - u)], 0.0, [1.0], None, rtol=1e-3,
                    atol=1e-6)
    assert s2.advance(1.0, 2.0)[0] == pytest.approx(2.0, rel=1e-6)


def _pneumatic_like():
    """A stiff 3-state pneumatic chain: small volume fed through an orifice (reg_root) + piston."""
    from twin_numerics.regroot import reg_root
    RT, Pa = 287.0 * 293.15, 101325.0

    def rhs(t, x, u, p):
        p1, p2, v = x
        m1 = 0.02 * u * reg_root(4e5 - p1, 50.0)
        m2 = 0.05 * reg_root(p1 - p2, 50.0)
        m3 = 0.01 * reg_root(p2 - Pa, 50.0)
        return [RT / 0.01 * (m1 - m2), RT / 5.0 * (m2 - m3), ((p2 - Pa) * 1e-3 - 50.0 * v) / 100.0]
    return rhs, [Pa, Pa, 0.0], [1.0, 1.0, 1e-6]


def test_step_size_memory_across_calls():
    """Continuing across ticks keeps the step: far fewer rejections/steps than cold starts."""
    rhs, x0, atol = _pneumatic_like()
    warm = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    t1 = 3.0  # late transient: the 0.05 s tick, not accuracy, limits the step
    warm.advance(t1, 1.0)
    x1 = warm.x.copy()
    before = dict(warm.stats)
    cold_steps = cold_rej = cold_rhs = cold_jac = 0
    x_cold = x1
    for k in range(20):  # 20 ticks of 0.05 s, same u
        warm.advance(t1 + 0.05 * (k + 1), 1.0)
        c = ZohStepper(rhs, t1 + 0.05 * k, x_cold, None, rtol=1e-6, atol=atol, state_as="list")
        x_cold = c.advance(t1 + 0.05 * (k + 1), 1.0)
        cold_steps += c.stats["steps"]
        cold_rej += c.stats["rejected"]
        cold_rhs += c.stats["rhs_calls"]
        cold_jac += c.stats["jac_evals"]
    warm_steps = warm.stats["steps"] - before["steps"]
    warm_rej = warm.stats["rejected"] - before["rejected"]
    warm_jac = warm.stats["jac_evals"] - before["jac_evals"]
    warm_rhs = warm.stats["rhs_calls"] - before["rhs_calls"]
    assert warm_rej == 0 and warm_rej <= cold_rej
    assert warm_steps == 20  # one step per tick
    assert cold_steps >= 1.5 * warm_steps  # a cold start ramps its step up from the h0 estimate
    assert cold_rhs >= 2 * warm_rhs
    assert warm_jac <= 1 and cold_jac == 20  # the Jacobian is kept across calls with an unchanged u
    assert np.allclose(warm.x, x_cold, rtol=1e-5, atol=[10.0, 10.0, 1e-5])


def test_jacobian_refresh_on_input_change():
    rhs, x0, atol = _pneumatic_like()
    s = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol)
    s.advance(20.0, 1.0)
    j0 = s.stats["jac_evals"]
    s.advance(20.05, 1.0)
    assert s.stats["jac_evals"] == j0  # same u: reused
    s.advance(20.10, 0.999)
    assert s.stats["jac_evals"] >= j0 + 1  # changed u: recomputed
    s2 = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, jac_on_input_change=False)
    s2.advance(20.0, 1.0)
    j0 = s2.stats["jac_evals"]
    s2.advance(20.0 + 1e-4, 0.999)  # a short interval: no step-size-driven refresh either
    assert s2.stats["jac_evals"] == j0  # option off: kept


def test_the_first_step_after_an_input_change_uses_a_jacobian_of_the_new_input():
    """dx/dt = -u x in 0.01 s ticks (each one step, far inside the tolerance: no rejection, no
    stall refresh) with an analytic Jacobian that records the (t, u) it is evaluated at. After
    u changes at t = 0.05 s the tick's first call is the Jacobian of the new input at the tick's
    start (the default jac_on_input_change), not the stale one until its age (20 steps) runs out;
    with the option off there is none in that tick. Both agree with exp() within the tolerance."""
    for refresh in (True, False):
        calls = []

        def jac(t, x, u, p, calls=calls):
            calls.append((round(float(t), 12), float(u)))
            return [[-u]]

        s = ZohStepper(lambda t, x, u, p: [-u * x[0]], 0.0, [1.0], None, rtol=1e-4, atol=1e-10,
                       jac=jac, jac_on_input_change=refresh)
        for k in range(1, 6):
            s.advance(0.01 * k, 2.0)
        n = len(calls)
        x = s.advance(0.06, 3.0)
        assert x[0] == pytest.approx(math.exp(-2.0 * 0.05 - 3.0 * 0.01), rel=1e-5)
        assert calls[n:] == ([(0.05, 3.0)] if refresh else [])


def test_per_state_atol_and_list_state_agree_with_radau():
    rhs, x0, atol = _pneumatic_like()
    ref = solve_ivp(lambda t, y: rhs(t, y, 1.0, None), (0.0, 2.0), x0, method="Radau",
                    rtol=1e-10, atol=[1e-4, 1e-4, 1e-10], dense_output=True)
    for kw in ({}, {"state_as": "list"}):
        s = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, **kw)
        for k in range(40):
            x = s.advance(0.05 * (k + 1), 1.0)
            r = ref.sol(0.05 * (k + 1))
            assert np.all(np.abs(x - r) < 50 * (np.array(atol) + 1e-6 * np.abs(r))), (kw, k, x - r)
        for key in ("steps", "rejected", "rhs_calls", "jac_evals", "lu_decompositions"):
            assert s.stats[key] >= 0


def test_rhs_exception_in_trial_stage_is_a_rejection_not_a_crash():
    """math domain errors in a too-large trial step shrink the step; accepted states stay valid."""
    def rhs(t, x, u, p):
        return [-math.sqrt(x[0]) * 5.0 + 0.0 * u]  # raises ValueError for a negative trial state

    s = ZohStepper(rhs, 0.0, [1.0], None, rtol=1e-4, atol=1e-8, h0=1.0)
    x = s.advance(0.3, 0.0)
    exact = (1.0 - 2.5 * 0.3) ** 2  # sqrt(x) = 1 - 2.5 t
    assert x[0] == pytest.approx(exact, rel=1e-3)


def test_nan_in_a_trial_stage_does_not_poison_later_steps():
    """A trial stage that returns NaN is a rejection; the retried, smaller steps are clean (the
    stage work matrix keeps no NaN from the failed attempt)."""
    def rhs(t, x, u, p):
        return [float("nan") if x[0] < 0.0 else -math.sqrt(x[0]) * 5.0]

    s = ZohStepper(rhs, 0.0, [1.0], None, rtol=1e-4, atol=1e-8, h0=1.0)
    x = s.advance(0.3, 0.0)
    assert s.stats["rejected"] >= 1
    assert x[0] == pytest.approx((1.0 - 2.5 * 0.3) ** 2, rel=1e-3)


def test_provided_derivative_saves_one_rhs_call_and_changes_nothing():
    """provide_derivative(u, f(x)) between ticks: bit-identical states, one rhs call fewer per
    tick; a derivative handed over for another input is ignored (no wrong first stage)."""
    rhs, x0, atol = _pneumatic_like()
    plain = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    fed = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    for k in range(40):
        u = 1.0 if k < 20 else 0.5
        a = plain.advance(0.05 * (k + 1), u)
        b = fed.advance(0.05 * (k + 1), u)
        assert np.array_equal(a, b)
        fed.provide_derivative(u, rhs(fed.t, fed.x.tolist(), u, None))
    # 39 handed over; the one after tick 19 (u = 1) is dropped when tick 20 brings u = 0.5
    assert fed.stats["rhs_calls"] == plain.stats["rhs_calls"] - 38
    # the wrong input: ignored, the next advance evaluates f itself
    wrong = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    wrong.advance(0.05, 1.0)
    wrong.provide_derivative(0.5, [1e9, 1e9, 1e9])
    ref = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    ref.advance(0.05, 1.0)
    assert np.array_equal(wrong.advance(0.1, 0.5), ref.advance(0.1, 0.5))


def test_finite_difference_jacobian_matches_analytic():
    """The vectorised forward-difference Jacobian agrees with the analytic one."""
    def f(t, x, u, p):
        return [-x[0] * x[1] + u, x[0] - 0.5 * x[1] ** 2, math.sin(x[2]) * x[0]]

    def jac(t, x, u, p):
        return [[-x[1], -x[0], 0.0], [1.0, -x[1], 0.0], [math.sin(x[2]), 0.0, math.cos(x[2]) * x[0]]]

    x = [1.3, 0.7, 0.4]
    for state_as in ("array", "list"):
        s = ZohStepper(f, 0.0, x, None, atol=1e-9, state_as=state_as, autonomous=True)
        s.advance(1e-9, 0.2)                 # one step, with the Jacobian at x
        assert s.stats["jac_evals"] == 1
        np.testing.assert_allclose(s.jacobian, jac(0.0, x, 0.2, None), rtol=1e-6, atol=1e-7)


def _chain(t, x, u, p):
    """A stiff nonlinear chain: each derivative reads its own state and its two neighbours."""
    n = len(x)
    return [-(1.0 + 100.0 * i) * x[i] + 0.5 * (x[i - 1] if i else u) ** 2
            - 0.3 * math.sin(x[i + 1] if i + 1 < n else 0.0) for i in range(n)]


def _tridiagonal(n):
    return [[abs(i - j) <= 1 for j in range(n)] for i in range(n)]


def test_column_groups_share_no_row_and_a_dense_pattern_keeps_one_column_each():
    """Curtis-Powell-Reid grouping: a tridiagonal pattern needs 3 groups (every third column), no
    two columns of a group share a row, every column is in one group; dense: one per column."""
    n = 8
    groups = column_groups(_tridiagonal(n))
    assert groups == [[0, 3, 6], [1, 4, 7], [2, 5]]
    assert column_groups(np.ones((4, 4))) == [[0], [1], [2], [3]]
    P = np.array(_tridiagonal(n))
    assert sorted(j for g in groups for j in g) == list(range(n))
    for g in groups:
        assert (P[:, g].sum(axis=1) <= 1).all()


@pytest.mark.parametrize("state_as", ["array", "list"])
def test_a_sparse_difference_jacobian_is_the_dense_one_in_fewer_rhs_calls(state_as):
    """With the chain's tridiagonal pattern the difference Jacobian takes 3 rhs calls instead of
    8 and holds the same numbers: a row reads only its own column of a group, so each entry is
    the one-column difference evaluated on the same floats (the same code path, so exactly);
    the runs agree with a tight Radau solution as well."""
    n = 8
    x0 = [0.3 + 0.1 * i for i in range(n)]
    runs = {}
    for sparse in (False, True):
        s = ZohStepper(_chain, 0.0, x0, None, rtol=1e-8, atol=1e-10, state_as=state_as,
                       autonomous=True, jac_sparsity=_tridiagonal(n) if sparse else None)
        xs = [s.advance(0.1 * k, 0.2 + 0.05 * k) for k in range(1, 11)]
        runs[sparse] = (s, np.array(xs))
    dense, sparse = runs[False][0], runs[True][0]
    assert (dense.n_jac_groups, sparse.n_jac_groups) == (8, 3)
    np.testing.assert_array_equal(sparse.jacobian, dense.jacobian)
    np.testing.assert_array_equal(runs[True][1], runs[False][1])
    assert dense.stats["jac_evals"] == sparse.stats["jac_evals"] >= 1
    assert (dense.stats["rhs_calls"] - sparse.stats["rhs_calls"]
            == (8 - 3) * sparse.stats["jac_evals"])
    x, ref = list(x0), []
    for k in range(1, 11):
        u = 0.2 + 0.05 * k
        sol = solve_ivp(lambda t, y: _chain(t, y, u, None), (0.1 * (k - 1), 0.1 * k), x,
                        method="Radau", rtol=1e-11, atol=1e-13)
        x = sol.y[:, -1].tolist()
        ref.append(x)
    np.testing.assert_allclose(runs[True][1], ref, rtol=0, atol=2e-6)


def test_a_jac_sparsity_of_the_wrong_shape_is_refused():
    with pytest.raises(ValueError, match=r"jac_sparsity has shape \(2, 2\): accepted \(n, n\) = \(3, 3\)"):
        ZohStepper(_chain, 0.0, [0.1, 0.2, 0.3], None, jac_sparsity=[[1, 0], [0, 1]])


def test_aeromovel_simulator_outputs_hand_over_the_derivative_without_changing_the_run():
    """PlantSimulator.outputs() gives the stepper dx/dt of the same model evaluation: a run that
    reads the outputs every tick has bit-identical states and fewer rhs calls than one that
    does not."""
    from aeromovel_twin.model.plant import Inputs, outputs
    from aeromovel_twin.model.simulator import PlantSimulator

    u = Inputs(vp1=1.0, va1=1.0, ppu_mode="pull", blower_speed_radps=126.0)
    a, b = PlantSimulator(), PlantSimulator()
    for k in range(40):
        xa = a.advance(0.05 * (k + 1), u)
        xb = b.advance(0.05 * (k + 1), u)
        assert xa == xb
        assert b.outputs(u) == outputs(xb, u, b.p)
    assert b.stats["rhs_calls"] == a.stats["rhs_calls"] - 39


def _positioner_staircase():
    """A valve positioner's command: 2 % of stroke every 3 ticks of 0.05 s, 0.5 -> 0.8 and back."""
    ups = [0.5 + 0.02 * k for k in range(16)]
    levels = ups + ups[::-1]
    return [(0.05 * (i + 1), levels[(i // 3) % len(levels)]) for i in range(3 * len(levels))]


def test_small_input_moves_keep_the_jacobian_and_the_step_and_agree_with_radau():
    """jac_input_tol and h_input_change on a stiff chain driven by a positioner staircase: fewer
    Jacobians and rejections than a refresh at every move, and the same solution as Radau to the
    tolerance's scale (the W-method's order does not need the exact Jacobian)."""
    rhs, x0, atol = _pneumatic_like()
    settle = ZohStepper(rhs, 0.0, x0, None, rtol=1e-6, atol=atol, state_as="list")
    xs = settle.advance(3.0, 0.5)
    ticks = [(3.0 + t, u) for t, u in _positioner_staircase()]
    runs = {}
    for name, kw in (("refresh", {}), ("reuse", dict(jac_input_tol=0.1, h_input_change=True))):
        s = ZohStepper(rhs, 3.0, xs, None, rtol=1e-6, atol=atol, state_as="list", **kw)
        s.advance(3.0, 0.5)
        for t, u in ticks:
            s.advance(t, u)
        runs[name] = s
    # the reference: Radau across the same zero-order-hold intervals
    x, t0 = np.array(xs), 3.0
    for t, u in ticks:
        x = solve_ivp(lambda tt, y: rhs(tt, y, u, None), (t0, t), x, method="Radau",
                      rtol=1e-10, atol=[1e-4, 1e-4, 1e-10]).y[:, -1]
        t0 = t
    ref, scale = x, np.array(atol) + 1e-6 * np.abs(x)
    for s in runs.values():
        assert np.all(np.abs(s.x - ref) <= 30 * scale), (s.x - ref) / scale
    fast, base = runs["reuse"].stats, runs["refresh"].stats
    assert fast["jac_evals"] < 0.8 * base["jac_evals"], (fast, base)
    assert fast["rejected"] <= base["rejected"]
    assert fast["rhs_calls"] < base["rhs_calls"], (fast, base)
    # a move beyond the tolerance still refreshes the Jacobian
    s = runs["reuse"]
    j0 = s.stats["jac_evals"]
    s.advance(ticks[-1][0] + 0.05, 0.9)
    assert s.stats["jac_evals"] >= j0 + 1


def test_jac_input_tol_is_checked():
    rhs, x0, atol = _pneumatic_like()
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="jac_input_tol"):
            ZohStepper(rhs, 0.0, x0, None, atol=atol, jac_input_tol=bad)


@pytest.mark.parametrize("as_array", [False, True])
def test_a_bad_first_derivative_is_named_with_its_values(as_array):
    """f at the start of an advance: non-finite entries give FloatingPointError with the time and
    the values rhs returned; a wrong length, ValueError naming both lengths (list and array rhs)."""
    def bad(vals):
        return lambda t, x, u, p: np.array(vals) if as_array else list(vals)
    s = ZohStepper(bad([float("nan"), 0.0]), 0.0, [1.0, 2.0], None)
    with pytest.raises(FloatingPointError, match=r"non-finite derivative at t = 0 s: rhs returned \[nan, 0\.0\]"):
        s.advance(1.0, 0.0)
    s = ZohStepper(bad([1.0, 2.0, 3.0]), 0.0, [1.0, 2.0], None)
    with pytest.raises(ValueError, match="rhs returned 3 values: expected n = 2"):
        s.advance(1.0, 0.0)


def test_a_stiff_non_autonomous_problem_is_tolerance_proportional():
    """x' = -10 x + cos t (autonomous=False: the h g gamma_i h f_t term of the stages, f_t by a
    forward difference in t): the error at t = 10 s stays below the tolerance, and the step count
    grows as tol^(-1/3) (the embedded estimate is O(h^3)): 100^(1/3) = 4.6 from 1e-4 to 1e-6
    (measured 118 -> 600 steps: 5.1)."""
    f = lambda t, x, u, p: [-10.0 * x[0] + math.cos(t) + u]  # noqa: E731
    exact = (10.0 * math.cos(10.0) + math.sin(10.0)) / 101.0
    steps = {}
    for tol in (1e-4, 1e-6):
        s = ZohStepper(f, 0.0, [0.0], None, rtol=tol, atol=tol * 1e-3, autonomous=False)
        s.advance(10.0, 0.0)
        steps[tol] = s.stats["steps"]
        assert abs(s.x[0] - exact) < tol * abs(exact)      # measured 0.33 and 0.28 tol |x|
    assert 3.5 < steps[1e-6] / steps[1e-4] < 6.0
