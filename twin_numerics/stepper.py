"""ZohStepper: a stiff, error-controlled, linearly implicit one-step integrator for zero-order-hold inputs.

Method: ROS34PW2,
    J. Rang and L. Angermann, "New Rosenbrock W-methods of order 3 for partial differential algebraic
    equations of index 1", BIT Numer. Math. 45:761-787, 2005 (method ROS34PW2),
a 4-stage Rosenbrock-W method of order 3 with an embedded order-2 error estimate, L-stable and
stiffly accurate. Being a W-method, its orders hold with an approximate Jacobian, so the Jacobian is
REUSED across accepted steps and across advance() calls. It is re-evaluated only
  * at the first step, and after a rejected step that used a stale Jacobian,
  * when the error controller has to shrink the step while using a stale Jacobian (the old J is then
    costing stability or accuracy; measured on Robertson's problem in docs/model-notes.md (numerics)),
  * when the input u differs from the previous call's (option ``jac_on_input_change``, default True),
  * after ``jac_max_age`` accepted steps (default 20).
The step size is remembered across advance() calls (no restart per controller tick), the LU of
W = I - h*gamma*J is reused while J is unchanged and h within 1e-6 of the LU's (the rounding of
the tick grid), and steps never pass t_end: the interval is split into equal steps no longer than
the remembered step.

ONE loop (``_loop``) does the integration for every model: a closure over the model's rhs (and
optional Jacobian), written in the subset of Python numba compiles. With ``compiled=True`` (the rhs
a ``twin_numerics.jit.jitable`` function on float arrays, e.g. the Aeromovel plant) and numba there,
the closure is compiled with the rhs inlined and cached on disk (``twin_numerics.jit.compiled``);
otherwise (the anti-stall twin, any Python rhs, or no numba) the very same closure runs as Python.
The class ``ZohStepper`` keeps what happens once per ``advance``: the checks, the input-change
rules, the first step size and the error messages; the loop returns a status code.

Usage::

    s = ZohStepper(rhs, t0, x0, p, rtol=1e-6, atol=[1.0, 1.0, 1e-4, 1e-4])
    x = s.advance(t0 + 0.05, u)     # u held constant over the interval; returns a copy of the state
    s.t, s.x, s.stats

``s.provide_derivative(u, f)`` hands over f = rhs(t, x, u, p) at the current state when the caller
has evaluated it anyway (e.g. for the plant's outputs): the next advance() with the same u takes it
as its first stage, one rhs call fewer per interval.

``rhs(t, x, u, p)`` returns dx/dt as a sequence of n floats (list, tuple or numpy array; a float64
array when compiled). ``x`` is passed as a 1-D float64 array (do not modify it), or as a list of
Python floats with ``state_as="list"`` (for scalar ``math`` code; not with ``compiled``). ``u`` must
not be mutated in place between calls (pass a new object, or call ``invalidate_jacobian()``).
``jac(t, x, u, p)`` (optional) returns the n x n matrix d rhs / d x; without it, forward
differences (n rhs calls).
"""
import math

import numpy as np

from twin_numerics import jit

__all__ = ["ZohStepper", "column_groups", "split_step", "accepted_step", "rejected_step"]

# ROS34PW2 (Rang & Angermann, BIT 45:761-787, 2005): 4 stages, order 3 (embedded 2), L-stable,
# stiffly accurate, W-method (orders hold for any approximate Jacobian). Coefficients as published,
# in the classical form k_i = h f(x + sum alpha_ij k_j) + h J sum gamma_ij k_j:
_R_G = 4.3586652150845900e-01
_R_ALPHA_IJ = np.array([[0.0, 0.0, 0.0, 0.0],
                        [8.7173304301691801e-01, 0.0, 0.0, 0.0],
                        [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
                        [0.0, 0.0, 1.0, 0.0]])
_R_GAMMA_IJ = np.array([[_R_G, 0.0, 0.0, 0.0],
                        [-8.7173304301691801e-01, _R_G, 0.0, 0.0],
                        [-9.0338057013044082e-01, 5.4180672388095326e-02, _R_G, 0.0],
                        [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, _R_G]])
_R_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, _R_G])
_R_BHAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])
# transformed form (Hairer & Wanner II, eq. IV.7.25) multiplied by h g, in the stage vectors
# u_i = h g (Gamma k)_i:  (I - h g J) u_i = h g f(t + alpha_i h, x + sum_j a_ij u_j)
#                                           + g sum_j c_ij u_j + h g gamma_i h f_t,
#                         x_new = x + sum_j m_j u_j,   err = sum_j e_j u_j,
# with A = alpha Gamma^-1, C = diag(1/g) - Gamma^-1, m = b Gamma^-1, e = (b - bhat) Gamma^-1.
# As tuples of floats: constants to numba, Python floats to Python.
_GINV = np.linalg.inv(_R_GAMMA_IJ)
_A = tuple(tuple(r) for r in np.tril(_R_ALPHA_IJ @ _GINV, -1).tolist())             # a_ij
_GC = tuple(tuple(r) for r in (_R_G * np.tril(np.diag(np.full(4, 1.0 / _R_G)) - _GINV, -1)).tolist())  # g c_ij
_M = tuple((_R_B @ _GINV).tolist())                                                 # m_j
_E = tuple(((_R_B - _R_BHAT) @ _GINV).tolist())                                     # e_j
_ALPHA = tuple(_R_ALPHA_IJ.sum(axis=1).tolist())                                    # alpha_i
_GI = tuple(_R_GAMMA_IJ.sum(axis=1).tolist()[:3]) + (0.0,)   # gamma_i (f_t weights); gamma_4 = 0
#                                     exactly in the method (stiffly accurate), not rounding

_EPS = float(np.finfo(float).eps)
_SQRT_EPS = math.sqrt(_EPS)
_ERR_EXPO = -1.0 / 3.0    # step-size exponent: the embedded estimate is O(h^3)
_JAC_SAME = 1e-3          # relative Frobenius change below which a stall refresh was useless
_JAC_REFRESH_FAC = 1.2    # refresh a stale Jacobian when the step cannot grow by more than this (measured)
_LU_RTOL = 1e-6           # an LU made for h serves h (1 +- 1e-6): the rounding of the tick grid

# the loop's state: scalar slots (S, float64) and integer slots (I, int64)
S_T, S_H, S_HCHANGE, S_LUH = range(4)
(I_HAVE_F0, I_HAVE_J, I_JAC_FRESH, I_JAC_AGE, I_STALL_WAIT, I_STALL_BACKOFF, I_HAVE_JST,
 I_HAVE_LU, I_LU_VER, I_JAC_VER, I_AFTER_CHANGE, I_HAVE_DFDT, I_STEPS, I_REJECTED, I_RHS, I_JACS,
 I_LUS, I_ADVANCE) = range(18)
N_I = 18

# the loop's status codes
OK, BAD_F0, BAD_JAC, UNDERFLOW, MAX_STEPS, CANNOT_STEP, SINGULAR = range(7)
_MESSAGES = {
    BAD_JAC: "non-finite Jacobian",
    UNDERFLOW: "step size underflow",
    MAX_STEPS: "more step attempts than max_steps in one advance()",
    CANNOT_STEP: "cannot step: rhs or state non-finite in a trial step",
    SINGULAR: "singular W = I - h g J",
}


# -- the step-size rules
def split_step(remaining, hp):
    """(h, last): the rest of the interval, remaining [s], in equal steps no longer than hp [s];
    last when one step finishes it."""
    nsub = math.ceil(remaining / hp - 1e-9)
    if nsub <= 1:
        return remaining, True
    return remaining / nsub, False


def accepted_step(h, hp, errn, expo, h_max):
    """(next proposed step [s], the raw growth factor) after an accepted step h of error norm errn
    (hp: the remembered step it was cut from, expo: -1/order of the estimate)."""
    fac = 5.0 if errn < 1e-10 else min(5.0, max(0.2, 0.8 * errn ** expo))
    fac_raw = fac
    if 1.0 <= fac <= 1.2:
        fac = 1.0  # keep h: the LU of W can be reused
    h_next = h * fac
    if h < hp * (1.0 - 1e-12) and fac >= 1.0:
        h_next = max(h_next, hp)  # a clipped step does not shrink the memory
    return min(h_next, h_max), fac_raw


def rejected_step(h, errn, expo):
    """The next trial step [s] after a step h rejected with error norm errn > 1."""
    return h * min(0.5, max(0.1, 0.8 * errn ** expo))


# -- linear algebra and the method's combinations (n ~ 10: loops, no temporaries)
def lu_factor(W, piv):
    """In-place LU with partial pivoting of W (LAPACK dgetrf's algorithm); False if singular."""
    n = len(W)
    for k in range(n):
        p = k
        big = abs(W[k][k])
        for i in range(k + 1, n):
            a = abs(W[i][k])
            if a > big:
                big = a
                p = i
        piv[k] = p
        if big == 0.0:
            return False
        Wk = W[k]                       # row views: one index per element (cheaper as Python)
        if p != k:
            Wp = W[p]
            for j in range(n):
                tmp = Wk[j]
                Wk[j] = Wp[j]
                Wp[j] = tmp
        inv = 1.0 / Wk[k]
        for i in range(k + 1, n):
            Wi = W[i]
            Wi[k] *= inv
            f = Wi[k]
            if f != 0.0:
                for j in range(k + 1, n):
                    Wi[j] -= f * Wk[j]
    return True


def lu_solve(LU, piv, b):
    """Solve (P L U) y = b in place of b (LU, piv from ``lu_factor``)."""
    n = len(LU)
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        row = LU[i]
        s = b[i]
        for j in range(i):
            s -= row[j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        row = LU[i]
        s = b[i]
        for j in range(i + 1, n):
            s -= row[j] * b[j]
        b[i] = s / row[i]


def _finite(v):
    for i in range(len(v)):
        if not math.isfinite(v[i]):
            return False
    return True


def _finite2(J):
    for i in range(len(J)):
        if not _finite(J[i]):
            return False
    return True


def _factor(h, J, LU, piv, S, I):
    """LU of W = I - h g J into LU, reused while J is unchanged and h within _LU_RTOL of the LU's
    (ROS34PW2 is a W-method: the LU made for h' = h (1 + e) is W for A = (h'/h) J); False if
    singular."""
    if I[I_HAVE_LU] == 1 and I[I_LU_VER] == I[I_JAC_VER] and (
            S[S_LUH] == h or abs(S[S_LUH] - h) <= _LU_RTOL * h):
        return True
    n = len(J)
    hg = h * _R_G
    for i in range(n):
        Li = LU[i]
        Ji = J[i]
        for j in range(n):
            Li[j] = -hg * Ji[j]
        Li[i] += 1.0
    I[I_LUS] += 1
    I[I_HAVE_LU] = 0
    if not lu_factor(LU, piv):
        return False
    I[I_HAVE_LU] = 1
    I[I_LU_VER] = I[I_JAC_VER]
    S[S_LUH] = h
    return True


def _stage(LU, piv, f, K, s, hg, hght, dfdt, I):
    """Stage s: u_s from (I - h g J) u_s = h g f + sum_j g c_sj u_j (+ h g gamma_s h f_t), into
    row s of K (f: the rhs at the stage argument; hght = h g h, used when I[I_HAVE_DFDT])."""
    b = K[s]
    n = len(b)
    for i in range(n):
        b[i] = hg * f[i]
    for j in range(s):
        c = _GC[s][j]
        Kj = K[j]
        for i in range(n):
            b[i] += c * Kj[i]
    if I[I_HAVE_DFDT] == 1 and _GI[s] != 0.0:
        c = hght * _GI[s]
        for i in range(n):
            b[i] += c * dfdt[i]
    lu_solve(LU, piv, b)


def _stage_argument(X, K, s, arg):
    """arg = x + sum_{j < s} a_sj u_j."""
    n = len(X)
    for i in range(n):
        arg[i] = X[i]
    for j in range(s):
        c = _A[s][j]
        Kj = K[j]
        for i in range(n):
            arg[i] += c * Kj[i]


def _combine(X, K, atol, rtol, xn):
    """x_new = x + sum m_j u_j into xn; returns the weighted RMS norm of err = sum e_j u_j
    (scale atol + rtol max(|x|, |x_new|); nan if a stage is non-finite) over the states whose atol
    is finite: a state known to stay at rest (atol inf) neither counts nor dilutes the mean."""
    n = len(X)
    K0, K1, K2, K3 = K[0], K[1], K[2], K[3]
    m0, m1, m2, m3 = _M[0], _M[1], _M[2], _M[3]
    e0, e1, e2, e3 = _E[0], _E[1], _E[2], _E[3]
    acc = 0.0
    m = 0
    for i in range(n):
        xi = X[i]
        xn_i = xi + m0 * K0[i] + m1 * K1[i] + m2 * K2[i] + m3 * K3[i]
        e = e0 * K0[i] + e1 * K1[i] + e2 * K2[i] + e3 * K3[i]
        xn[i] = xn_i
        a = atol[i]
        if a < math.inf:            # an atol of inf: a state left out of the norm (at rest)
            q = e / (a + rtol * max(abs(xi), abs(xn_i)))
            acc += q * q
            m += 1
    return math.sqrt(acc / m)


def _judge_stall_refresh(J, Jst, I, jac_max_age):
    """After a Jacobian made by the stall rule: if it barely differs from the one it replaced (the
    step was limited by accuracy, not by a stale J), back off (doubling) before the next stall
    refresh; otherwise allow the next one at once."""
    I[I_HAVE_JST] = 0
    dd = 0.0
    nn = 0.0
    for i in range(len(J)):
        Ji = J[i]
        Jsti = Jst[i]
        for j in range(len(Ji)):
            dd += (Ji[j] - Jsti[j]) ** 2
            nn += Ji[j] ** 2
    if math.sqrt(dd) <= _JAC_SAME * math.sqrt(nn):
        I[I_STALL_BACKOFF] = min(2 * I[I_STALL_BACKOFF], jac_max_age)
        I[I_STALL_WAIT] = I[I_STALL_BACKOFF]
    else:
        I[I_STALL_BACKOFF] = 1
        I[I_STALL_WAIT] = 0


def _accept(h, hp, errn, t_new, xn, X, J, Jst, h_max, jac_max_age, S, I):
    """Book an accepted step: state, step-size memory, the Jacobian's age and the stall rule."""
    I[I_STEPS] += 1
    S[S_T] = t_new
    X[:] = xn
    I[I_HAVE_F0] = 0            # re-evaluated at the next step (ROS34PW2 has no FSAL)
    I[I_JAC_FRESH] = 0
    I[I_JAC_AGE] += 1
    S[S_H], fac_raw = accepted_step(h, hp, errn, _ERR_EXPO, h_max)
    if I[I_AFTER_CHANGE] == 1:
        I[I_AFTER_CHANGE] = 0
        S[S_HCHANGE] = S[S_H]
    I[I_STALL_WAIT] -= 1
    if I[I_JAC_AGE] >= jac_max_age:
        I[I_HAVE_J] = 0         # re-evaluated lazily at the start of the next step
    elif fac_raw < _JAC_REFRESH_FAC and I[I_JAC_AGE] > 0 and I[I_STALL_WAIT] <= 0:
        # the step cannot grow while using a stale Jacobian: the W-method may be losing
        # stability/accuracy to the old J; refresh it (lazily, next step)
        for i in range(len(J)):
            Jst[i][:] = J[i]
        I[I_HAVE_JST] = 1
        I[I_HAVE_J] = 0


def _no_jac(t, x, u, p):
    return np.zeros((len(x), len(x)))


for _f in (split_step, accepted_step, rejected_step, lu_factor, lu_solve, _finite, _finite2,
           _factor, _stage, _stage_argument, _combine, _judge_stall_refresh, _accept, _no_jac):
    jit.jitable(_f)
del _f


def _loop(rhs, jac):
    """The integration loop over ``rhs(t, x, u, p)`` (and ``jac``, or forward differences): one
    closure per model, compiled by ``twin_numerics.jit.compiled`` or run as Python."""

    def advance(t_end, U, P, X, F0, J, Jst, dfdt, LU, piv, K, xn, arg, atol, rtol, h_max,
                jac_max_age, max_steps, use_jac, autonomous, col_group, n_groups, SP, S, I):
        """Integrate X from S[S_T] to t_end with U held (the module docstring's rules). Returns a
        status code (OK or the failure); X, F0, J, Jst, dfdt, LU, piv, K, xn, arg (work), S, I
        updated in place. Vectors and matrices (rows) are float64 arrays compiled, lists as Python
        (indexed alike: ``A[i][j]``). ``col_group[j]`` (< ``n_groups``) is the group of column j
        for the forward differences, ``SP[i][j]`` 1.0 where d f_i / d x_j may be nonzero."""
        n = len(X)
        attempts = 0
        while True:
            t = S[S_T]
            remaining = t_end - t
            if remaining <= 0.0:
                break
            hp = min(S[S_H], h_max)
            h, last = split_step(remaining, hp)
            if h < 16.0 * _EPS * max(abs(t), 1e-3) and not last:
                return UNDERFLOW
            attempts += 1
            if attempts > max_steps:
                return MAX_STEPS
            if I[I_HAVE_F0] == 0:           # f at the step's start, when not known (lazily)
                I[I_RHS] += 1
                F0[:] = rhs(t, X, U, P)
                if not _finite(F0):
                    return BAD_F0
                I[I_HAVE_F0] = 1
            if I[I_HAVE_J] == 0:            # the Jacobian, when not known (lazily)
                I[I_JACS] += 1
                if use_jac:
                    Jr = jac(t, X, U, P)
                    for i in range(n):
                        J[i][:] = Jr[i]
                else:
                    # forward differences, one rhs call per group of columns that share no row of
                    # the sparsity pattern SP (Curtis, Powell & Reid 1974): a row reads only its
                    # own column of the group, so each entry is the one-column difference itself
                    I[I_RHS] += n_groups
                    arg[:] = X
                    for g in range(n_groups):
                        for j in range(n):
                            if col_group[j] == g:
                                # the increment's floor: 1000 atol, or 1 for a state out of the norm
                                arg[j] = X[j] + _SQRT_EPS * max(
                                    abs(X[j]), 1000.0 * atol[j] if atol[j] < math.inf else 1.0)
                        fj = rhs(t, arg, U, P)
                        for j in range(n):
                            if col_group[j] == g:
                                d = arg[j] - X[j]   # the exactly representable increment
                                arg[j] = X[j]
                                for i in range(n):
                                    J[i][j] = (fj[i] - F0[i]) / d if SP[i][j] != 0.0 else 0.0
                if not _finite2(J):
                    return BAD_JAC
                I[I_HAVE_DFDT] = 0
                if not autonomous:          # df/dt by a forward difference in t, with J
                    dt = _SQRT_EPS * max(abs(t), 1.0)
                    I[I_RHS] += 1
                    ft = rhs(t + dt, X, U, P)
                    for i in range(n):
                        dfdt[i] = (ft[i] - F0[i]) / dt
                    if _finite(dfdt):
                        I[I_HAVE_DFDT] = 1
                if I[I_HAVE_JST] == 1:
                    _judge_stall_refresh(J, Jst, I, jac_max_age)
                I[I_HAVE_J] = 1
                I[I_JAC_FRESH] = 1
                I[I_JAC_AGE] = 0
                I[I_JAC_VER] += 1
            t_new = t_end if last else t + h
            if not _factor(h, J, LU, piv, S, I):
                return SINGULAR
            hg = h * _R_G
            try:                            # one ROS34PW2 step: the stages in the rows of K
                _stage(LU, piv, F0, K, 0, hg, hg * h, dfdt, I)
                for s in range(1, 4):
                    _stage_argument(X, K, s, arg)
                    I[I_RHS] += 1
                    _stage(LU, piv, rhs(t + _ALPHA[s] * h, arg, U, P), K, s, hg, hg * h, dfdt, I)
                errn = _combine(X, K, atol, rtol, xn)
            except Exception:  # noqa: BLE001 - a trial stage the rhs refuses: a rejection
                errn = math.nan
            if not (math.isfinite(errn) and _finite(xn)):
                I[I_REJECTED] += 1
                if last and h < 16.0 * _EPS * max(abs(t), 1e-3):
                    return CANNOT_STEP
                S[S_H] = 0.25 * h
                if I[I_JAC_FRESH] == 0:
                    I[I_HAVE_J] = 0
            elif errn <= 1.0:
                _accept(h, hp, errn, t_new, xn, X, J, Jst, h_max, jac_max_age, S, I)
                if last:
                    break
            else:
                I[I_REJECTED] += 1
                S[S_H] = rejected_step(h, errn, _ERR_EXPO)
                if I[I_JAC_FRESH] == 0:
                    I[I_HAVE_J] = 0         # rejected with a stale Jacobian: refresh it
        return OK

    return advance


def _freeze(u):
    """A private copy of the input for change detection."""
    if isinstance(u, np.ndarray):
        return u.copy()
    if isinstance(u, list):
        return tuple(u)
    if isinstance(u, dict):
        return dict(u)
    return u


def _same(a, b):
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        try:
            return bool(np.array_equal(a, b))
        except Exception:  # noqa: BLE001 - incomparable inputs count as changed
            return False
    try:
        return bool(a == b)
    except Exception:  # noqa: BLE001
        return False


def _close(a, b, tol):
    """True when the flat float inputs a and b (floats, or tuples/lists of the same length) differ by at
    most tol * max(1, |a_i|, |b_i|) in every entry; anything else counts as not close."""
    if type(a) is float and type(b) is float:
        a, b = (a,), (b,)
    if type(a) not in (tuple, list) or type(b) not in (tuple, list) or len(a) != len(b):
        return False
    try:
        for ai, bi in zip(a, b):
            d = abs(ai - bi)
            if not d <= tol * max(1.0, abs(ai), abs(bi)):     # nan: not close
                return False
    except TypeError:
        return False
    return True


def _seq(v):
    """A numpy result as a (nested) list of Python floats; anything else as it is."""
    return v.tolist() if isinstance(v, np.ndarray) else v


def _python_fn(f, as_list, result=_seq):
    """f (the rhs, or the jac with ``result`` _rows) for the loop as Python (state and results
    lists of Python floats): x handed over as the list itself (``as_list``) or as a float64
    array, the result as a (nested) list."""
    if f is None:
        return None
    if as_list:
        return lambda t, x, u, p: result(f(t, x, u, p))
    return lambda t, x, u, p: result(f(t, np.array(x), u, p))


def _rows(J):
    """A Jacobian (any n x n sequence) as a list of row lists of Python floats."""
    return np.array(J, dtype=np.float64).tolist()


def _require(ok, what, accepted):
    """ZohStepper's argument check: ValueError ``ZohStepper: <what>: accepted <accepted>``."""
    if not ok:
        raise ValueError(f"ZohStepper: {what}: accepted {accepted}")


def column_groups(pattern):
    """Columns of a sparsity pattern (n x n, nonzero where d f_i / d x_j may be nonzero) in groups
    of which no two share a row, greedily, the densest column first (Curtis, Powell & Reid 1974):
    [[j, ...], ...], each group sorted. A dense pattern gives one group per column, in order."""
    P = np.asarray(pattern) != 0
    n = P.shape[1]
    groups, rows = [], []
    for j in sorted(range(n), key=lambda j: (-int(P[:, j].sum()), j)):
        for g, used in zip(groups, rows):
            if not (used & P[:, j]).any():
                g.append(j)
                used |= P[:, j]
                break
        else:
            groups.append([j])
            rows.append(P[:, j].copy())
    groups = [sorted(g) for g in groups]
    return sorted(groups)


class ZohStepper:
    """Stiff Rosenbrock-W (ROS34PW2) integrator that keeps step size and Jacobian between ZOH intervals.

    Parameters
    ----------
    rhs : callable ``rhs(t, x, u, p) -> sequence of n floats`` (dx/dt, state units per s).
    t0 : float, initial time [s].
    x0 : sequence of n floats, initial state (model units).
    p : any, model parameters passed through to rhs/jac.
    rtol : float, relative tolerance [-] (> 0).
    atol : float or sequence of n floats, absolute tolerance per state [state units] (> 0),
        e.g. 1 Pa for pressures, 1e-4 m for positions; inf for a state the model keeps at rest
        (it is left out of the error norm, which is an RMS over the others: dormant states would
        dilute it).
    jac : optional ``jac(t, x, u, p) -> n x n`` analytic Jacobian; default forward differences.
    h0 : optional first step [s]; default an estimate from the initial derivative.
    h_max : optional largest step [s]; default unlimited (the advance() interval always clips).
    state_as : "array" (default) or "list": type of ``x`` handed to rhs/jac.
    jac_on_input_change : recompute the Jacobian when u changes between calls (default True).
        With False a changed u only refreshes f(x); the W-method tolerates the stale Jacobian, and a
        rejection or a stalled step size triggers the refresh (cheaper when u changes every tick by
        small amounts: benchmarks/numerics.py).
    jac_input_tol : with ``jac_on_input_change``, keep the Jacobian when every entry of a flat float
        input (tuple/list) is within ``jac_input_tol * max(1, |u_i|)`` of the input the Jacobian was
        evaluated for (default 0: any change refreshes it). A W-method keeps its order with an
        approximate Jacobian, and the error control and the stall rule still guard the step (a
        valve opening moved by a few per cent barely moves d f / d x).
    h_input_change : when u changes, start from no larger a step than the one proposed after the
        first accepted step following the previous input change (default False: the remembered
        step). A ZOH input that jumps every few ticks (a valve positioner) starts a fast transient
        each time; the remembered cruise step would be rejected several times over.
    autonomous : if True the rhs does not depend explicitly on t, and the df/dt term of the
        Rosenbrock formula is skipped (saves one rhs call per Jacobian). Default False (estimated by
        a forward difference in t with the Jacobian).
    jac_max_age : largest number of accepted steps a Jacobian is used for (default 20: with an
        unlimited age the error stays within tolerance but drifts systematically, see
        docs/model-notes.md (numerics)).
    max_steps : largest number of step attempts in one advance() call (guard against stalls).
    jac_sparsity : optional n x n booleans, True where d rhs_i / d x_j may be nonzero (every
        dependence the rhs's code has: a missing one gives an approximate Jacobian, which the
        W-method tolerates at the price of smaller steps). Without ``jac``, the forward
        differences then perturb groups of columns that share no row (``column_groups``): one
        rhs call per group instead of per column, the same Jacobian. Default: dense.
    compiled : rhs (and jac) are ``twin_numerics.jit.jitable`` functions that index their state
        and return float64 arrays (u and p: types numba takes, e.g. a float tuple and a numpy
        record array): with numba the loop is compiled with them inlined (cached on disk) and x is
        a float64 array; without it the same loop runs as Python and x is a list of floats.

    Attributes: ``t`` [s], ``x`` (numpy array, do not modify), ``h`` (next proposed step, s, or
    None before the first), ``n_jac_groups`` (rhs calls per difference Jacobian), ``stats`` dict:
    steps, rejected, rhs_calls, jac_evals, lu_decompositions, advance_calls.
    """

    def __init__(self, rhs, t0, x0, p, *, rtol=1e-6, atol=1e-6, jac=None, h0=None, h_max=None,
                 state_as="array", jac_on_input_change=True, autonomous=False, max_steps=100000,
                 jac_max_age=None, jac_input_tol=0.0, h_input_change=False, jac_sparsity=None,
                 compiled=False):
        if not callable(rhs):
            raise TypeError("ZohStepper: rhs must be callable rhs(t, x, u, p)")
        if jac is not None and not callable(jac):
            raise TypeError("ZohStepper: jac must be callable jac(t, x, u, p) or None")
        t0 = float(t0)
        _require(math.isfinite(t0), f"t0 = {t0!r}", "a finite time in s")
        x = np.array(x0, dtype=np.float64).ravel()
        _require(x.size > 0, "x0 is empty", "n >= 1 states")
        _require(np.all(np.isfinite(x)), f"x0 = {list(x)}", "finite values")
        n = x.size
        rtol = float(rtol)
        _require(rtol > 0.0 and math.isfinite(rtol), f"rtol = {rtol!r}", "> 0")
        _require(rtol >= 100 * _EPS, f"rtol = {rtol!r}", f">= {100 * _EPS:.1e}")
        a = np.array(atol, dtype=np.float64).ravel()
        if a.size == 1:
            a = np.full(n, float(a[0]))
        _require(a.size == n, f"atol has {a.size} entries", f"1 or n = {n}")
        _require(np.all(a > 0.0) and np.any(np.isfinite(a)), f"atol = {list(a)}",
                 "> 0 per state (inf: a state at rest, left out of the error norm; at least one "
                 "finite)")
        h_max = math.inf if h_max is None else float(h_max)
        _require(h_max > 0.0, f"h_max = {h_max!r}", "> 0 s")
        if h0 is not None:
            h0 = float(h0)
            _require(h0 > 0.0, f"h0 = {h0!r}", "> 0 s")
        _require(state_as in ("array", "list"), f"state_as = {state_as!r}", "'array' or 'list'")
        if compiled and state_as != "array":
            raise ValueError("ZohStepper: compiled=True takes state_as='array' (numba's arrays)")
        jac_input_tol = float(jac_input_tol)
        _require(jac_input_tol >= 0.0 and math.isfinite(jac_input_tol),
                 f"jac_input_tol = {jac_input_tol!r}", ">= 0")
        jac_max_age = 20 if jac_max_age is None else int(jac_max_age)
        _require(jac_max_age >= 1, f"jac_max_age = {jac_max_age!r}", "an int >= 1")
        if jac_sparsity is None:
            SP = np.ones((n, n))
        else:
            SP = np.array(jac_sparsity, dtype=bool)
            if SP.shape != (n, n):
                raise ValueError(f"ZohStepper: jac_sparsity has shape {SP.shape}: accepted "
                                 f"(n, n) = ({n}, {n})")
            SP = SP.astype(np.float64)
        groups = column_groups(SP)
        col_group = np.zeros(n, dtype=np.int64)
        for g, cols in enumerate(groups):
            col_group[cols] = g
        self.n_jac_groups = len(groups)
        #: the loop runs compiled (numba): float64 arrays; else as Python: lists of Python floats
        self._arrays = bool(compiled) and jit.ENABLED
        if not self._arrays:
            rhs = _python_fn(rhs, state_as == "list" or compiled)
            jac = _python_fn(jac, state_as == "list" or compiled, _rows)
        self._rhs = rhs
        self._use_jac = jac is not None
        jac = jac if jac is not None else _no_jac
        #: the loop (a numba dispatcher when compiled with numba, else the Python closure)
        self.loop = jit.compiled(_loop, rhs, jac) if compiled else _loop(rhs, jac)
        self.p = p
        self.n = n
        self.rtol = rtol
        self.atol = a
        self.h_max = h_max
        self.jac_on_input_change = bool(jac_on_input_change)
        self.jac_input_tol = jac_input_tol
        self.h_input_change = bool(h_input_change)
        self.autonomous = bool(autonomous)
        self.jac_max_age = jac_max_age
        self.max_steps = int(max_steps)
        S0 = [t0, math.nan if h0 is None else h0, math.nan, math.nan]
        if self._arrays:
            vec, mat = (lambda: np.zeros(n)), (lambda rows: np.zeros((rows, n)))
            self._X, self._atol_w = x, a
            self._col_group, self._SP = col_group, SP
            self._piv = np.zeros(n, dtype=np.int64)
            self._S, self._I = np.array(S0), np.zeros(N_I, dtype=np.int64)
        else:
            vec, mat = (lambda: [0.0] * n), (lambda rows: [[0.0] * n for _ in range(rows)])
            self._X, self._atol_w = x.tolist(), a.tolist()
            self._col_group, self._SP = col_group.tolist(), SP.tolist()
            self._piv = [0] * n
            self._S, self._I = S0, [0] * N_I
        self._F0, self._dfdt, self._xn, self._arg = vec(), vec(), vec(), vec()
        self._J, self._Jst, self._LU, self._K = mat(n), mat(n), mat(n), mat(4)
        self._I[I_STALL_BACKOFF] = 1
        self._u = None
        self._have_u = False
        self._u_jac = None        # the input the Jacobian was evaluated for

    @property
    def t(self) -> float:
        """Time [s]."""
        return float(self._S[S_T])

    @property
    def x(self):
        """The state (numpy array; do not modify)."""
        return self._X if self._arrays else np.array(self._X)

    @property
    def jacobian(self):
        """The Jacobian the loop holds (a copy; the last one evaluated)."""
        return np.array(self._J)

    @property
    def h(self):
        """The next proposed step [s] (None before the first advance)."""
        h = self._S[S_H]
        return None if math.isnan(h) else float(h)

    @property
    def stats(self) -> dict:
        I = self._I
        return {"steps": int(I[I_STEPS]), "rejected": int(I[I_REJECTED]),
                "rhs_calls": int(I[I_RHS]), "jac_evals": int(I[I_JACS]),
                "lu_decompositions": int(I[I_LUS]), "advance_calls": int(I[I_ADVANCE])}

    def _checked_f(self, f):
        """f (a sequence or array) as a float array of n finite entries; else the error naming it."""
        F = np.array(f, dtype=np.float64).ravel()
        if F.size != self.n:
            raise ValueError(f"ZohStepper: rhs returned {F.size} values: expected n = {self.n}")
        if not math.isfinite(F.sum()) and not np.all(np.isfinite(F)):
            raise FloatingPointError(
                f"ZohStepper: non-finite derivative at t = {self.t:.9g} s: rhs returned "
                f"{F.tolist()} for x = {self.x.tolist()}")
        return F

    def provide_derivative(self, u, f):
        """Hand over f = rhs(t, x, u, p) evaluated by the caller at the current state (``.t``,
        ``.x``) for the input ``u`` of the last ``advance()``, e.g. while computing the plant's
        outputs: the next ``advance()`` with the same ``u`` uses it as its first stage instead of
        calling rhs again. Ignored when ``u`` differs from the last input (the next advance
        evaluates f anew). ``f`` must be exactly what rhs returns there (not counted in stats)."""
        if self._have_u and self._I[I_HAVE_F0] == 0 and (u is self._u or _same(u, self._u)):
            F0 = self._F0
            if len(f) != self.n:
                self._checked_f(f)                      # raises naming the lengths
            if self._arrays:
                F0[:] = f
                # finite unless an entry is not (or above 1e154: then the exact check below);
                # the cheapest reduction numpy has for 20 entries
                total = F0.dot(F0)
            else:
                F0[:] = _seq(f)
                total = sum(F0)
            if not math.isfinite(total) and not np.all(np.isfinite(F0)):
                self._checked_f(f)                      # raises naming the values
            self._I[I_HAVE_F0] = 1

    def invalidate_jacobian(self):
        """Force a Jacobian (and f) re-evaluation at the next step, e.g. after mutating u or p."""
        self._I[I_HAVE_J] = 0
        self._I[I_HAVE_F0] = 0

    def prepare(self, u):
        """Compile the loop (or load it from numba's cache) for inputs of u's type now, rather
        than in the first ``advance``; nothing else changes."""
        self.loop(self.t, u, self.p, self._X, self._F0, self._J, self._Jst, self._dfdt, self._LU,
                  self._piv, self._K, self._xn, self._arg, self._atol_w, self.rtol, self.h_max,
                  self.jac_max_age, self.max_steps, self._use_jac, self.autonomous,
                  self._col_group, self.n_jac_groups, self._SP, self._S.copy(), self._I.copy())

    def _initial_h(self, span):
        """The first step [s]: 1 % of |x| / |f| in the error scale's norm (Hairer & Wanner I,
        II.4), 1e-6 s when either is tiny; at most the interval and h_max."""
        on = np.isfinite(self.atol)                # the states in the error norm
        x, f = np.asarray(self._X, float)[on], np.asarray(self._F0, float)[on]
        sc = self.atol[on] + self.rtol * np.abs(x)
        d0 = math.sqrt(np.mean((x / sc) ** 2))
        d1 = math.sqrt(np.mean((f / sc) ** 2))
        h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        return min(h, span, self.h_max)

    def advance(self, t_end, u):
        """Integrate from self.t to t_end [s] with input u held constant; return a copy of x(t_end).

        Never steps past t_end. Raises FloatingPointError (naming the time) if the solution or the
        derivative becomes non-finite or the step size underflows.
        """
        t_end = float(t_end)
        S, I = self._S, self._I
        if not math.isfinite(t_end):
            raise ValueError(f"ZohStepper.advance: t_end = {t_end!r}: accepted a finite time in s")
        if t_end < S[S_T]:
            raise ValueError(f"ZohStepper.advance: t_end = {t_end!r} s is before t = {S[S_T]!r} s")
        I[I_ADVANCE] += 1
        if u is not self._u and (not self._have_u or not _same(u, self._u)):
            if self._have_u:
                if self.jac_on_input_change and not (
                        self.jac_input_tol > 0.0 and I[I_HAVE_J] == 1
                        and _close(u, self._u_jac, self.jac_input_tol)):
                    I[I_HAVE_J] = 0
                if self.h_input_change:
                    if not (math.isnan(S[S_HCHANGE]) or math.isnan(S[S_H])):
                        S[S_H] = min(S[S_H], S[S_HCHANGE])
                    I[I_AFTER_CHANGE] = 1
            I[I_HAVE_F0] = 0
            self._u = _freeze(u)
            self._have_u = True
        if t_end == S[S_T]:
            return np.array(self._X)
        if I[I_HAVE_F0] == 0 and (math.isnan(S[S_H]) or I[I_RHS] == 0):
            # the first derivative here, checked with a message that names it, for the first step
            I[I_RHS] += 1
            F = self._checked_f(self._rhs(S[S_T], self._X, self._u, self.p))
            self._F0[:] = F if self._arrays else F.tolist()
            I[I_HAVE_F0] = 1
        if math.isnan(S[S_H]):
            S[S_H] = self._initial_h(t_end - S[S_T])
        jacs = I[I_JACS]
        status = self.loop(t_end, self._u, self.p, self._X, self._F0, self._J, self._Jst,
                               self._dfdt, self._LU, self._piv, self._K, self._xn, self._arg,
                               self._atol_w, self.rtol,
                               self.h_max, self.jac_max_age, self.max_steps, self._use_jac,
                               self.autonomous, self._col_group, self.n_jac_groups, self._SP, S, I)
        if I[I_JACS] != jacs:
            self._u_jac = self._u
        if status == BAD_F0:
            self._checked_f(self._rhs(S[S_T], self._X, self._u, self.p))    # raises with the values
        if status != OK:
            raise FloatingPointError(
                f"ZohStepper: {_MESSAGES.get(status, 'non-finite derivative')} at t = {S[S_T]:.9g} s "
                f"(h = {S[S_H]:.3g} s) for x = {self.x.tolist()}")
        return np.array(self._X)
