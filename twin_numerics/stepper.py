"""ZohStepper: a stiff, error-controlled, linearly implicit one-step integrator for zero-order-hold inputs.

Default method: ROS34PW2,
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
Alternative ``method="ode23s"``: the modified Rosenbrock 2(3) pair of MATLAB's ode23s
(L. F. Shampine and M. W. Reichelt, "The MATLAB ODE Suite", SIAM J. Sci. Comput. 18(1):1-22, 1997,
sec. 3.1; 2 rhs calls per step with FSAL); its error estimate needs the exact Jacobian, so it takes a
new Jacobian every step by default.

The step size is remembered across advance() calls (no restart per controller tick), the LU of
W = I - h*gamma*J is reused while h and J are unchanged, and steps never pass t_end: the interval is
split into equal steps no longer than the remembered step.

Usage::

    s = ZohStepper(rhs, t0, x0, p, rtol=1e-6, atol=[1.0, 1.0, 1e-4, 1e-4])
    x = s.advance(t0 + 0.05, u)     # u held constant over the interval; returns a copy of the state
    s.t, s.x, s.stats

``s.provide_derivative(u, f)`` hands over f = rhs(t, x, u, p) at the current state when the caller
has evaluated it anyway (e.g. for the plant's outputs): the next advance() with the same u takes it
as its first stage, one rhs call fewer per interval.

``rhs(t, x, u, p)`` returns dx/dt as a sequence of floats (list, tuple or numpy array). ``x`` is
passed as a 1-D numpy float array by default, or as a list of Python floats with
``state_as="list"`` (faster for scalar ``math`` code: Python floats are ~2x faster than numpy scalars).
The rhs must not modify ``x``, and ``u`` must not be mutated in place between calls (pass a new
object, or call ``invalidate_jacobian()``). ``jac(t, x, u, p)`` (optional) returns the n x n matrix
d rhs / d x; without it, forward differences (n rhs calls).
"""
import math

import numpy as np
from scipy.linalg.lapack import dgetrf, dgetrs

from twin_numerics.jit import jitable

__all__ = ["ZohStepper"]

# ode23s constants (Shampine & Reichelt 1997, sec. 3.1): d = 1/(2 + sqrt 2), e32 = 6 + sqrt 2.
_D = 1.0 / (2.0 + math.sqrt(2.0))
_E32 = 6.0 + math.sqrt(2.0)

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
# transformed form (Hairer & Wanner II, eq. IV.7.25): A = alpha Gamma^-1, C = diag(1/g) - Gamma^-1,
# m = b Gamma^-1, and the error weights (b - bhat) Gamma^-1.
_R_GINV = np.linalg.inv(_R_GAMMA_IJ)
_R_A = np.tril(_R_ALPHA_IJ @ _R_GINV, -1)                       # rows: stage, cols: u_j weights
_R_C = np.tril(np.diag(np.full(4, 1.0 / _R_G)) - _R_GINV, -1)
_R_GC = _R_G * _R_C        # (I - h g J) u_i = h g f_i + g sum c_ij u_j  (both sides times h g)
_R_M = _R_B @ _R_GINV
_R_E = (_R_B - _R_BHAT) @ _R_GINV
_R_ALPHA = _R_ALPHA_IJ.sum(axis=1).tolist()   # stage times alpha_i
_R_GI = _R_GAMMA_IJ.sum(axis=1).tolist()      # gamma_i (f_t weights)
_R_GI[3] = 0.0                                # exactly 0 in the method (stiffly accurate), rounding
# the ROS34PW2 work matrix V (rows: u_1..u_4, x, f(stage), h f_t) and its coefficient rows
_ROW_X, _ROW_F, _ROW_T = 4, 5, 6
_R_ARG = np.zeros((4, 7))                     # stage arguments x + sum_j a_ij u_j
_R_ARG[:, :4] = _R_A
_R_ARG[:, _ROW_X] = 1.0
_R_RHS = np.zeros((4, 7))                     # right-hand sides: g c_ij u_j (+ h g f_i, h g g_i h f_t)
_R_RHS[:, :4] = _R_GC
_R_OUT = np.zeros((4, 7))                     # x_new = x + m u, err = e u, x_new, x (times rtol)
_R_OUT[0, :4] = _R_M
_R_OUT[0, _ROW_X] = 1.0
_R_OUT[1, :4] = _R_E
_R_OUT[2] = _R_OUT[0]
_R_OUT[3, _ROW_X] = 1.0
_R_GI_ARR = np.array(_R_GI[:3] + [0.0])
_EPS = np.finfo(float).eps
_JAC_SAME = 1e-3          # relative Frobenius change below which a stall refresh was useless
_JAC_REFRESH_FAC = 1.2  # refresh a stale Jacobian when the step cannot grow by more than this (measured)
_SQRT_EPS = math.sqrt(_EPS)
_ERR_EXPO = -1.0 / 3.0  # step-size exponent of both methods: the embedded estimate is O(h^3)


# -- the step-size rules, shared with the compiled copy of the loop (aeromovel_twin/model/integrator.py)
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


split_step = jitable(split_step)
accepted_step = jitable(accepted_step)
rejected_step = jitable(rejected_step)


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
        e.g. 1 Pa for pressures, 1e-4 m for positions.
    jac : optional ``jac(t, x, u, p) -> n x n`` analytic Jacobian; default forward differences.
    h0 : optional first step [s]; default an estimate from the initial derivative.
    h_max : optional largest step [s]; default unlimited (the advance() interval always clips).
    state_as : "array" (default) or "list": type of ``x`` handed to rhs/jac.
    jac_on_input_change : recompute the Jacobian when u changes between calls (default True).
    h_input_change : when u changes, start from no larger a step than the one proposed after the
        first accepted step following the previous input change (default False: the remembered
        step). A ZOH input that jumps every few ticks (a valve positioner) starts a fast transient
        each time; the remembered cruise step would be rejected several times over (each
        rejection with a stale Jacobian also refreshes it).
    jac_input_tol : with ``jac_on_input_change``, keep the Jacobian when every entry of a flat float
        input (tuple/list) is within ``jac_input_tol * max(1, |u_i|)`` of the input the Jacobian was
        evaluated for (default 0: any change refreshes it). ROS34PW2 only: a W-method keeps its
        order with an approximate Jacobian, and the error control and the stall rule still guard
        the step (a valve opening moved by a few per cent barely moves d f / d x).
        With False a changed u only refreshes f(x); the W-method tolerates the stale Jacobian, and a
        rejection or a stalled step size triggers the refresh (cheaper when u changes every tick by
        small amounts: 4.4 instead of 12 rhs calls per tick in benchmarks/numerics.py).
    autonomous : if True the rhs does not depend explicitly on t, and the df/dt term of the
        Rosenbrock formula is skipped (saves one rhs call per Jacobian). Default False (estimated by
        a forward difference in t with the Jacobian).
    jac_max_age : largest number of accepted steps a Jacobian is used for (default 20 for
        ros34pw2: with an unlimited age the error stays within tolerance but drifts systematically,
        see docs/model-notes.md (numerics); 1 for ode23s, whose error estimate needs the exact J).
    method : "ros34pw2" (default) or "ode23s" (module docstring).
    max_steps : largest number of step attempts in one advance() call (guard against stalls).

    Attributes: ``t`` [s], ``x`` (numpy array, do not modify), ``h`` (next proposed step, s),
    ``stats`` dict: steps, rejected, rhs_calls, jac_evals, lu_decompositions, advance_calls.
    """

    def __init__(self, rhs, t0, x0, p, *, rtol=1e-6, atol=1e-6, jac=None, h0=None, h_max=None,
                 state_as="array", jac_on_input_change=True, autonomous=False, max_steps=100000,
                 jac_max_age=None, method="ros34pw2", jac_input_tol=0.0, h_input_change=False):
        if not callable(rhs):
            raise TypeError("ZohStepper: rhs must be callable rhs(t, x, u, p)")
        if jac is not None and not callable(jac):
            raise TypeError("ZohStepper: jac must be callable jac(t, x, u, p) or None")
        self.rhs = rhs
        self.jac = jac
        self.p = p
        t0 = float(t0)
        if not math.isfinite(t0):
            raise ValueError(f"ZohStepper: t0 = {t0!r}: accepted a finite time in s")
        x = np.array(x0, dtype=float).ravel()
        if x.size == 0:
            raise ValueError("ZohStepper: x0 is empty: accepted n >= 1 states")
        if not np.all(np.isfinite(x)):
            raise ValueError(f"ZohStepper: x0 = {list(x)}: accepted finite values")
        n = x.size
        rtol = float(rtol)
        if not (rtol > 0.0 and math.isfinite(rtol)):
            raise ValueError(f"ZohStepper: rtol = {rtol!r}: accepted > 0")
        if rtol < 100 * _EPS:
            raise ValueError(f"ZohStepper: rtol = {rtol!r}: accepted >= {100 * _EPS:.1e}")
        a = np.array(atol, dtype=float).ravel()
        if a.size == 1:
            a = np.full(n, float(a[0]))
        if a.size != n:
            raise ValueError(f"ZohStepper: atol has {a.size} entries: accepted 1 or n = {n}")
        if not np.all((a > 0.0) & np.isfinite(a)):
            raise ValueError(f"ZohStepper: atol = {list(a)}: accepted > 0 per state")
        if h_max is not None:
            h_max = float(h_max)
            if not h_max > 0.0:
                raise ValueError(f"ZohStepper: h_max = {h_max!r}: accepted > 0 s")
        if h0 is not None:
            h0 = float(h0)
            if not h0 > 0.0:
                raise ValueError(f"ZohStepper: h0 = {h0!r}: accepted > 0 s")
        if state_as not in ("array", "list"):
            raise ValueError(f"ZohStepper: state_as = {state_as!r}: accepted 'array' or 'list'")
        self.n = n
        self.t = t0
        self.x = x
        self.rtol = rtol
        self.atol = a
        self.h_max = h_max if h_max is not None else math.inf
        self.h = h0  # next proposed step; None until estimated
        self.state_as = state_as
        self._as_list = state_as == "list"
        self.jac_on_input_change = bool(jac_on_input_change)
        jac_input_tol = float(jac_input_tol)
        if not (jac_input_tol >= 0.0 and math.isfinite(jac_input_tol)):
            raise ValueError(f"ZohStepper: jac_input_tol = {jac_input_tol!r}: accepted >= 0")
        if jac_input_tol > 0.0 and method != "ros34pw2":
            raise ValueError("ZohStepper: jac_input_tol > 0 needs a W-method (method='ros34pw2')")
        self.jac_input_tol = jac_input_tol
        self._u_jac = None       # the input the current Jacobian was evaluated for
        self.h_input_change = bool(h_input_change)
        self._h_change = None    # step proposed after the first accepted step after an input change
        self._after_change = False
        self.autonomous = bool(autonomous)
        self.max_steps = int(max_steps)
        if method not in ("ros34pw2", "ode23s"):
            raise ValueError(f"ZohStepper: method = {method!r}: accepted 'ros34pw2' or 'ode23s'")
        self.method = method
        if jac_max_age is None:
            jac_max_age = 20 if method == "ros34pw2" else 1
        self._step = self._step_ros34pw2 if method == "ros34pw2" else self._step_ode23s
        self._lu_rtol = 1e-6 if method == "ros34pw2" else 0.0
        self._expo = _ERR_EXPO
        self._F_new = None
        self.jac_max_age = int(jac_max_age)
        if self.jac_max_age < 1:
            raise ValueError(f"ZohStepper: jac_max_age = {jac_max_age!r}: accepted an int >= 1")
        self.stats = {"steps": 0, "rejected": 0, "rhs_calls": 0, "jac_evals": 0,
                      "lu_decompositions": 0, "advance_calls": 0}
        self._u = None
        self._have_u = False
        self._F0 = None          # f(t, x, u) at the current state for the current u
        self._J = None           # Jacobian (numpy n x n)
        self._dfdt = None        # df/dt estimate or None (autonomous)
        self._jac_fresh = False  # J evaluated at the current state
        self._jac_version = 0
        self._lu = None          # (lu, piv, h, jac_version)
        self._eye = np.eye(n)
        self._V = np.zeros((7, n))      # ROS34PW2 work matrix (see _step_ros34pw2)
        self._Bc = _R_RHS.copy()
        self._V_t = False               # row _ROW_T of V / column of _Bc nonzero
        self._Out = _R_OUT.copy()
        self._Out[2:] *= rtol           # the error scale's rtol folded into the output rows
        self._ones = np.ones(n)
        self._jac_age = 0
        self._stall_wait = 0      # accepted steps before the stall rule may refresh J again
        self._stall_backoff = 1
        self._J_stalled = None    # the Jacobian replaced by a stall refresh (to judge it)

    # ------------------------------------------------------------------ helpers
    def _f(self, t, x, u):
        self.stats["rhs_calls"] += 1
        # np.array(list, float) is ~5x faster than np.asarray(list, dtype=float) for n ~ 8
        return np.array(self.rhs(t, x.tolist() if self._as_list else x, u, self.p), float)

    def _eval_F0(self, u):
        self.stats["rhs_calls"] += 1
        self._set_F0(self.rhs(self.t, self.x.tolist() if self._as_list else self.x, u, self.p))

    def _set_F0(self, f):
        """Check and store f(t, x, u) at the current state (a list or array of n floats)."""
        if type(f) is list:
            # sum() of a float list is ~10x cheaper than numpy calls; inf/nan propagate into it
            if len(f) != self.n or not math.isfinite(sum(f)):
                self._bad_F0(f)
            self._F0 = np.array(f, float)
            return
        F0 = np.array(f, float)
        if F0.shape != (self.n,) or not math.isfinite(F0.sum()):
            self._bad_F0(F0)
        self._F0 = F0

    def _bad_F0(self, f):
        F0 = np.array(f, float).ravel()
        if F0.size != self.n:
            raise ValueError(f"ZohStepper: rhs returned {F0.size} values: expected n = {self.n}")
        if not np.all(np.isfinite(F0)):
            raise FloatingPointError(
                f"ZohStepper: non-finite derivative at t = {self.t:.9g} s: rhs returned {F0.tolist()} "
                f"for x = {self.x.tolist()}")
        self._F0 = F0      # finite entries whose sum overflowed

    def provide_derivative(self, u, f):
        """Hand over f = rhs(t, x, u, p) evaluated by the caller at the current state (``.t``,
        ``.x``) for the input ``u`` of the last ``advance()``, e.g. while computing the plant's
        outputs: the next ``advance()`` with the same ``u`` uses it as its first stage instead of
        calling rhs again. Ignored when ``u`` differs from the last input (the next advance
        evaluates f anew). ``f`` must be exactly what rhs returns there (not counted in stats)."""
        if self._have_u and self._F0 is None and _same(u, self._u):
            self._set_F0(f)

    def _eval_jac(self, u):
        t, x, F0 = self.t, self.x, self._F0
        self.stats["jac_evals"] += 1
        if self.jac is not None:
            xa = x.tolist() if self.state_as == "list" else x
            J = np.array(self.jac(t, xa, u, self.p), dtype=float)
            if J.shape != (self.n, self.n):
                raise ValueError(f"ZohStepper: jac returned shape {J.shape}: expected "
                                 f"({self.n}, {self.n})")
        else:
            # forward differences, one rhs call per column
            # forward differences, one rhs call per column: row j of X is x + d_j e_j
            n = self.n
            d = _SQRT_EPS * np.maximum(abs(x), 1000.0 * self.atol)
            X = x + np.diag(d)
            d = X.diagonal() - x           # exactly representable increments
            rhs, p = self.rhs, self.p
            rows = X.tolist() if self._as_list else X
            self.stats["rhs_calls"] += n
            Fd = np.array([rhs(t, rows[j], u, p) for j in range(n)], float)
            if Fd.shape != (n, n):
                raise ValueError(f"ZohStepper: rhs returned {Fd.shape[-1] if Fd.ndim > 1 else '?'} "
                                 f"values: expected n = {n}")
            J = ((Fd - F0) / d[:, None]).T
        if not np.all(np.isfinite(J)):
            raise FloatingPointError(
                f"ZohStepper: non-finite Jacobian at t = {t:.9g} s for x = {x.tolist()}")
        if self.autonomous:
            self._dfdt = None
        else:
            dt = _SQRT_EPS * max(abs(t), 1.0)
            self._dfdt = (self._f(t + dt, x, u) - F0) / dt
            if not np.all(np.isfinite(self._dfdt)):
                self._dfdt = None
        Jold = self._J_stalled
        if Jold is not None:
            # was the stall refresh worth it? If J barely changed, the step was limited by
            # accuracy, not by a stale J: back off (doubling) before the next stall refresh.
            self._J_stalled = None
            if np.linalg.norm(J - Jold) <= _JAC_SAME * np.linalg.norm(J):
                self._stall_backoff = min(2 * self._stall_backoff, self.jac_max_age)
                self._stall_wait = self._stall_backoff
            else:
                self._stall_backoff = 1
                self._stall_wait = 0
        self._J = J
        self._u_jac = self._u
        self._jac_fresh = True
        self._jac_age = 0
        self._jac_version += 1

    def _factor(self, h, g):
        """LU of W = I - h g J, cached while h and J are unchanged."""
        lu = self._lu
        if lu is not None and lu[3] == self._jac_version and (
                lu[2] == h or abs(lu[2] - h) <= self._lu_rtol * h):
            # ROS34PW2 is a W-method: W = I - h g A may use any A ~ J, and the LU made for a step
            # h' = h (1 + e) is W for A = (h'/h) J; e <= 1e-6 only absorbs the rounding of the
            # tick grid (k * 0.05 s). ode23s needs the exact matrix, so its tolerance is 0.
            return lu[0], lu[1]
        W = self._eye - (h * g) * self._J
        luf, piv, info = dgetrf(W)
        self.stats["lu_decompositions"] += 1
        if info != 0:
            raise np.linalg.LinAlgError(f"singular W = I - h d J (h = {h:.3g} s)")
        self._lu = (luf, piv, h, self._jac_version)
        return luf, piv

    def _initial_h(self, span):
        sc = self.atol + self.rtol * np.abs(self.x)
        d0 = math.sqrt(np.mean((self.x / sc) ** 2))
        d1 = math.sqrt(np.mean((self._F0 / sc) ** 2))
        if d0 < 1e-5 or d1 < 1e-5:
            h = 1e-6
        else:
            h = 0.01 * d0 / d1
        return min(h, span, self.h_max)

    def invalidate_jacobian(self):
        """Force a Jacobian (and f) re-evaluation at the next step, e.g. after mutating u or p."""
        self._jac_fresh = False
        self._J = None
        self._F0 = None

    # ------------------------------------------------------------------ one step, two methods
    def _errnorm(self, x, xn, err):
        sc = self.atol + self.rtol * np.maximum(np.abs(x), np.abs(xn))
        e = err / sc
        return math.sqrt(float(e.dot(e)) / self.n)

    def _step_ode23s(self, t, h, t_new, u):
        """One ode23s step (Shampine & Reichelt 1997, sec. 3.1); returns (x_new, error norm)."""
        x, F0, f = self.x, self._F0, self._f
        luf, piv = self._factor(h, _D)
        hdT = None if self._dfdt is None else (h * _D) * self._dfdt
        # (3.1) W k1 = F0 + h d T,  W = I - h d J
        k1 = dgetrs(luf, piv, F0 if hdT is None else F0 + hdT)[0]
        # (3.2) F1 = f(t + h/2, x + h/2 k1);  W (k2 - k1) = F1 - k1
        F1 = f(t + 0.5 * h, x + (0.5 * h) * k1, u)
        k2 = dgetrs(luf, piv, F1 - k1)[0] + k1
        # (3.3) x_new = x + h k2;  F2 = f(t + h, x_new)
        xn = x + h * k2
        F2 = f(t_new, xn, u)
        # (3.4) W k3 = F2 - e32 (k2 - F1) - 2 (k1 - F0) + h d T;  err = h/6 (k1 - 2 k2 + k3)
        r = F2 - _E32 * (k2 - F1) - 2.0 * (k1 - F0)
        k3 = dgetrs(luf, piv, r if hdT is None else r + hdT)[0]
        err = (h / 6.0) * (k1 - 2.0 * k2 + k3)
        self._F_new = F2 if math.isfinite(self._ones.dot(F2)) else None
        return xn, self._errnorm(x, xn, err)

    def _step_ros34pw2(self, t, h, t_new, u):
        """One ROS34PW2 step (Rang & Angermann 2005) in the transformed form of Hairer & Wanner II,
        eq. (IV.7.25) multiplied by h g:
            (I - h g J) u_i = h g f(t + alpha_i h, x + sum_j a_ij u_j) + g sum_j c_ij u_j
                              + h g gamma_i h f_t,
            x_new = x + sum_j m_j u_j,   err = sum_j (m_j - mhat_j) u_j.
        Returns (x_new, weighted RMS error norm).

        Hot path (n ~ 10: numpy's cost is per call, not per element): the stage vectors live in
        the rows of one work matrix V = [u_1..u_4, x, f_i, h f_t] (``_ROW_*``), so every right-hand
        side and stage argument above is a single row-vector product with a coefficient row
        (``_R_ARG``, ``_R_RHS``, ``_R_OUT``: the same coefficients), and each solve is one dgetrs."""
        luf, piv = self._factor(h, _R_G)
        hg = h * _R_G
        V = self._V
        V[_ROW_X] = self.x
        Bc = self._Bc
        Bc[:, _ROW_F] = hg
        dfdt = self._dfdt
        if dfdt is not None:
            V[_ROW_T] = dfdt
            Bc[:, _ROW_T] = (hg * h) * _R_GI_ARR
            self._V_t = True
        elif self._V_t:           # row and coefficients of h f_t to zero (autonomous: always)
            V[_ROW_T] = 0.0
            Bc[:, _ROW_T] = 0.0
            self._V_t = False
        V[_ROW_F] = self._F0
        V[0] = dgetrs(luf, piv, Bc[0].dot(V))[0]
        rhs, p, st = self.rhs, self.p, self.stats
        as_list = self._as_list
        Ac = _R_ARG
        for i in (1, 2, 3):
            xi = Ac[i].dot(V)
            st["rhs_calls"] += 1
            V[_ROW_F] = rhs(t + _R_ALPHA[i] * h, xi.tolist() if as_list else xi, u, p)
            V[i] = dgetrs(luf, piv, Bc[i].dot(V))[0]
        R = self._Out.dot(V)       # rows: x_new, err, rtol x_new, rtol x
        xn = R[0]
        A = abs(R[2:])
        e = R[1] / (np.maximum(A[0], A[1]) + self.atol)   # err / (atol + rtol max(|x|, |x_new|))
        return xn, math.sqrt(e.dot(e) / self.n)

    # ------------------------------------------------------------------ main
    def advance(self, t_end, u):
        """Integrate from self.t to t_end [s] with input u held constant; return a copy of x(t_end).

        Never steps past t_end. Raises FloatingPointError (naming the time) if the solution or the
        derivative becomes non-finite or the step size underflows.
        """
        t_end = float(t_end)
        if not math.isfinite(t_end):
            raise ValueError(f"ZohStepper.advance: t_end = {t_end!r}: accepted a finite time in s")
        if t_end < self.t:
            raise ValueError(f"ZohStepper.advance: t_end = {t_end!r} s is before t = {self.t!r} s")
        st = self.stats
        st["advance_calls"] += 1
        if not self._have_u or not _same(u, self._u):
            if self._have_u and self.jac_on_input_change and not (
                    self.jac_input_tol > 0.0 and self._J is not None
                    and _close(u, self._u_jac, self.jac_input_tol)):
                self._J = None
            if self._have_u and self.h_input_change:
                if self._h_change is not None and self.h is not None:
                    self.h = min(self.h, self._h_change)
                self._after_change = True
            self._F0 = None
            self._u = _freeze(u)
            self._have_u = True
        if t_end == self.t:
            return self.x.copy()
        if self._F0 is None:
            self._eval_F0(u)
        if self._J is None:
            self._eval_jac(u)
        if self.h is None:
            self.h = self._initial_h(t_end - self.t)

        attempts = 0
        fail_msg = None
        while True:
            t = self.t
            remaining = t_end - t
            if remaining <= 0.0:
                break
            hp = min(self.h, self.h_max)
            h, last = split_step(remaining, hp)
            h_min = 16.0 * _EPS * max(abs(t), 1e-3)
            if h < h_min and not last:
                raise FloatingPointError(
                    f"ZohStepper: step size underflow (h = {h:.3g} s) at t = {t:.9g} s"
                    + (f": {fail_msg}" if fail_msg else ""))
            attempts += 1
            if attempts > self.max_steps:
                raise FloatingPointError(
                    f"ZohStepper: more than {self.max_steps} step attempts in one advance() "
                    f"at t = {t:.9g} s (h = {h:.3g} s)")

            if self._F0 is None:
                self._eval_F0(u)
            if self._J is None:
                self._eval_jac(u)
            t_new = t_end if last else t + h
            try:
                xn, errn = self._step(t, h, t_new, u)
                # any non-finite stage value reaches err (all error weights are nonzero)
                ok = math.isfinite(errn) and math.isfinite(self._ones.dot(xn))
                if not ok:
                    fail_msg = "rhs or state non-finite in a trial step"
            except (ArithmeticError, ValueError) as exc:
                ok = False
                fail_msg = f"rhs raised {type(exc).__name__}: {exc}"
            if not ok:
                st["rejected"] += 1
                self._V[:4] = 0.0   # no non-finite stage value may linger in the work matrix
                if last and h < 16.0 * _EPS * max(abs(t), 1e-3):
                    raise FloatingPointError(
                        f"ZohStepper: cannot step at t = {t:.9g} s: {fail_msg}")
                self.h = 0.25 * h
                if not self._jac_fresh:
                    self._eval_jac(u)
                continue

            if errn <= 1.0:
                st["steps"] += 1
                self.t = t_new
                self.x = xn
                self._F0 = self._F_new  # FSAL (ode23s) or None (re-evaluated next step)
                self._jac_fresh = False
                self._jac_age += 1
                self.h, fac_raw = accepted_step(h, hp, errn, self._expo, self.h_max)
                if self._after_change:
                    self._after_change = False
                    self._h_change = self.h
                self._stall_wait -= 1
                if self._jac_age >= self.jac_max_age:
                    self._J = None  # re-evaluated lazily at the start of the next step
                elif fac_raw < _JAC_REFRESH_FAC and self._jac_age > 0 and self._stall_wait <= 0:
                    # the step cannot grow while using a stale Jacobian: the W-method may be
                    # losing stability/accuracy to the old J; refresh it (lazily, next step)
                    self._J_stalled = self._J
                    self._J = None
                if last:
                    break
            else:
                st["rejected"] += 1
                self.h = rejected_step(h, errn, self._expo)
                if not self._jac_fresh:
                    self._eval_jac(u)
        return self.x.copy()
