"""PlantIntegrator: the plant's equations (``plant.model``) on twin_numerics' ROS34PW2 stepper,
compiled as one loop with numba (twin_numerics.jit).

It is ``twin_numerics.stepper.ZohStepper`` with the options PlantSimulator uses (method ROS34PW2,
autonomous, forward-difference Jacobian, ``jac_on_input_change`` with ``jac_input_tol``,
``h_input_change``, the stall rule, LU reuse across the rounding of the tick grid, the derivative
handed over by the outputs): the same coefficients (imported from twin_numerics.stepper), the same
acceptance, refresh and step-size rules, the same statistics. Why a second copy of the loop: numba
inlines the model only into a loop that names it as a global (a loop that takes the model as an
argument, or closes over it, is not cached on disk and would recompile in every process, ~15 s),
and with the loop compiled a closed-loop round trip spends ~0.2 instead of ~0.9 CPU-s in the plant
(docs/performance.md). ``test_compiled_plant_integrator_matches_the_python_stepper_step_for_step``
holds the two together on a closed-loop-like input sequence: the same steps, rejections, Jacobians
and LUs tick for tick through the propulsion; once a locking wheel makes the step control
sensitive, a decision at a near tie may flip on the last bit of the error estimate (LAPACK's LU
there, this kernel's LU here), and the two then take different, equally valid steps (within 15 %
in number, states a few error-scale units apart).

The Python side (``PlantIntegrator``) keeps what happens once per ``advance``: the input-change
rules, the first step size, and the error messages; the kernel returns a status code.
"""
from __future__ import annotations

import math

import numpy as np

from twin_numerics import stepper as _st
from twin_numerics.stepper import accepted_step, rejected_step, split_step
from twin_numerics.jit import jit, jitable

from .plant import model

__all__ = ["PlantIntegrator"]

# ROS34PW2 in the transformed form (twin_numerics.stepper: Rang & Angermann 2005, Hairer & Wanner
# II eq. IV.7.25), the same arrays
_G = _st._R_G
_A = np.ascontiguousarray(_st._R_A)          # a_ij, stage arguments
_GC = np.ascontiguousarray(_st._R_GC)        # g c_ij, right-hand sides
_M = np.ascontiguousarray(_st._R_M)          # x_new = x + sum m_j u_j
_E = np.ascontiguousarray(_st._R_E)          # err = sum e_j u_j
_EPS = _st._EPS
_SQRT_EPS = _st._SQRT_EPS
_JAC_SAME = _st._JAC_SAME
_JAC_REFRESH_FAC = _st._JAC_REFRESH_FAC
_LU_RTOL = 1e-6
_EXPO = _st._ERR_EXPO

# scalar slots (S, float64) and integer slots (I, int64) of the kernel's state
S_T, S_H, S_HCHANGE, S_LUH = range(4)
(I_HAVE_F0, I_HAVE_J, I_JAC_FRESH, I_JAC_AGE, I_STALL_WAIT, I_STALL_BACKOFF, I_HAVE_JST,
 I_HAVE_LU, I_LU_VER, I_JAC_VER, I_AFTER_CHANGE, I_STEPS, I_REJECTED, I_RHS, I_JACS, I_LUS,
 I_ADVANCE) = range(17)
N_I = 17

# kernel status codes
OK, BAD_F0, BAD_JAC, UNDERFLOW, MAX_STEPS, CANNOT_STEP, SINGULAR = range(7)


def _lu_factor(W, piv):
    """In-place LU with partial pivoting (LAPACK dgetrf's algorithm); False if singular."""
    n = W.shape[0]
    for k in range(n):
        p = k
        big = abs(W[k, k])
        for i in range(k + 1, n):
            a = abs(W[i, k])
            if a > big:
                big = a
                p = i
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for j in range(n):
                tmp = W[k, j]
                W[k, j] = W[p, j]
                W[p, j] = tmp
        inv = 1.0 / W[k, k]
        for i in range(k + 1, n):
            W[i, k] *= inv
            f = W[i, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    W[i, j] -= f * W[k, j]
    return True


_lu_factor = jitable(_lu_factor)


def _lu_solve(LU, piv, b):
    """Solve (P L U) y = b in place of b."""
    n = LU.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= LU[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= LU[i, j] * b[j]
        b[i] = s / LU[i, i]


_lu_solve = jitable(_lu_solve)


def _finite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


_finite = jitable(_finite)


def _eval_jac(X, U, C, F0, J, Jst, atol, jac_max_age, I):
    """Forward-difference Jacobian at X (ZohStepper._eval_jac, autonomous); False if non-finite."""
    n = X.shape[0]
    I[I_JACS] += 1
    I[I_RHS] += n
    xd = X.copy()
    for j in range(n):
        d = _SQRT_EPS * max(abs(X[j]), 1000.0 * atol[j])
        xj = X[j] + d
        d = xj - X[j]                  # exactly representable increment
        xd[j] = xj
        f = model(xd, U, C)[0]
        xd[j] = X[j]
        for i in range(n):
            J[i, j] = (f[i] - F0[i]) / d
    for i in range(n):
        for j in range(n):
            if not math.isfinite(J[i, j]):
                return False
    if I[I_HAVE_JST] == 1:
        # was the stall refresh worth it? If J barely changed, the step was limited by accuracy,
        # not by a stale J: back off (doubling) before the next stall refresh
        I[I_HAVE_JST] = 0
        if np.linalg.norm(J - Jst) <= _JAC_SAME * np.linalg.norm(J):
            I[I_STALL_BACKOFF] = min(2 * I[I_STALL_BACKOFF], jac_max_age)
            I[I_STALL_WAIT] = I[I_STALL_BACKOFF]
        else:
            I[I_STALL_BACKOFF] = 1
            I[I_STALL_WAIT] = 0
    I[I_HAVE_J] = 1
    I[I_JAC_FRESH] = 1
    I[I_JAC_AGE] = 0
    I[I_JAC_VER] += 1
    return True


_eval_jac = jitable(_eval_jac)


def _factor(h, J, LU, piv, S, I):
    """LU of W = I - h g J, reused while J is unchanged and h within 1e-6 of the LU's (the
    rounding of the tick grid; ZohStepper._factor); False if singular."""
    if I[I_HAVE_LU] == 1 and I[I_LU_VER] == I[I_JAC_VER] and (
            S[S_LUH] == h or abs(S[S_LUH] - h) <= _LU_RTOL * h):
        return True
    n = J.shape[0]
    hg = h * _G
    for i in range(n):
        for j in range(n):
            LU[i, j] = -hg * J[i, j]
        LU[i, i] += 1.0
    I[I_LUS] += 1
    I[I_HAVE_LU] = 0
    if not _lu_factor(LU, piv):
        return False
    I[I_HAVE_LU] = 1
    I[I_LU_VER] = I[I_JAC_VER]
    S[S_LUH] = h
    return True


_factor = jitable(_factor)


def _step(X, U, C, F0, LU, piv, h, atol, rtol, Kst, xn, I):
    """One ROS34PW2 step (ZohStepper._step_ros34pw2, autonomous): stages in the rows of Kst, the
    new state in xn; returns the weighted RMS error norm (nan if a stage is non-finite)."""
    n = X.shape[0]
    hg = h * _G
    arg = np.empty(n)
    b = np.empty(n)
    for i in range(n):
        b[i] = hg * F0[i]
    _lu_solve(LU, piv, b)
    Kst[0, :] = b
    for s in range(1, 4):
        for i in range(n):
            a = X[i]
            for j in range(s):
                a += _A[s, j] * Kst[j, i]
            arg[i] = a
        I[I_RHS] += 1
        f = model(arg, U, C)[0]
        for i in range(n):
            r = hg * f[i]
            for j in range(s):
                r += _GC[s, j] * Kst[j, i]
            b[i] = r
        _lu_solve(LU, piv, b)
        Kst[s, :] = b
    acc = 0.0
    for i in range(n):
        xi = X[i]
        e = 0.0
        for j in range(4):
            xi += _M[j] * Kst[j, i]
            e += _E[j] * Kst[j, i]
        xn[i] = xi
        sc = atol[i] + rtol * max(abs(X[i]), abs(xi))
        q = e / sc
        acc += q * q
    return math.sqrt(acc / n)


_step = jitable(_step)


def advance_kernel(t_end, U, C, X, F0, J, Jst, LU, piv, Kst, atol, rtol, h_max, jac_max_age,
                   max_steps, S, I):
    """Integrate X from S[S_T] to t_end with U held (ZohStepper.advance's loop). Returns a status
    code (OK or the failure); S, I, X, F0, J, LU are updated in place."""
    n = X.shape[0]
    xn = np.empty(n)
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
        if I[I_HAVE_F0] == 0:           # f and J at the step's start, when not known (lazily)
            I[I_RHS] += 1
            F0[:] = model(X, U, C)[0]
            if not _finite(F0):
                return BAD_F0
            I[I_HAVE_F0] = 1
        if I[I_HAVE_J] == 0:
            if not _eval_jac(X, U, C, F0, J, Jst, atol, jac_max_age, I):
                return BAD_JAC
        t_new = t_end if last else t + h
        if not _factor(h, J, LU, piv, S, I):
            return SINGULAR
        try:
            errn = _step(X, U, C, F0, LU, piv, h, atol, rtol, Kst, xn, I)
        except Exception:  # noqa: BLE001 - a trial stage the model refuses (NaN): rejected
            errn = math.nan
        ok = math.isfinite(errn) and _finite(xn)
        if not ok:
            I[I_REJECTED] += 1
            if last and h < 16.0 * _EPS * max(abs(t), 1e-3):
                return CANNOT_STEP
            S[S_H] = 0.25 * h
            if I[I_JAC_FRESH] == 0:
                if not _eval_jac(X, U, C, F0, J, Jst, atol, jac_max_age, I):
                    return BAD_JAC
            continue
        if errn <= 1.0:
            I[I_STEPS] += 1
            S[S_T] = t_new
            X[:] = xn
            I[I_HAVE_F0] = 0            # re-evaluated next step (no FSAL in ROS34PW2)
            I[I_JAC_FRESH] = 0
            I[I_JAC_AGE] += 1
            S[S_H], fac_raw = accepted_step(h, hp, errn, _EXPO, h_max)
            if I[I_AFTER_CHANGE] == 1:
                I[I_AFTER_CHANGE] = 0
                S[S_HCHANGE] = S[S_H]
            I[I_STALL_WAIT] -= 1
            if I[I_JAC_AGE] >= jac_max_age:
                I[I_HAVE_J] = 0         # re-evaluated lazily at the start of the next step
            elif fac_raw < _JAC_REFRESH_FAC and I[I_JAC_AGE] > 0 and I[I_STALL_WAIT] <= 0:
                # the step cannot grow while using a stale Jacobian: refresh it (lazily)
                Jst[:, :] = J
                I[I_HAVE_JST] = 1
                I[I_HAVE_J] = 0
            if last:
                break
        else:
            I[I_REJECTED] += 1
            S[S_H] = rejected_step(h, errn, _EXPO)
            if I[I_JAC_FRESH] == 0:
                if not _eval_jac(X, U, C, F0, J, Jst, atol, jac_max_age, I):
                    return BAD_JAC
    return OK


advance_kernel = jit(advance_kernel)


_MESSAGES = {
    BAD_F0: "non-finite derivative",
    BAD_JAC: "non-finite Jacobian",
    UNDERFLOW: "step size underflow",
    MAX_STEPS: "more than max_steps step attempts in one advance()",
    CANNOT_STEP: "cannot step: rhs or state non-finite in a trial step",
    SINGULAR: "singular W = I - h g J",
}


class PlantIntegrator:
    """The compiled ZohStepper(plant.rhs, ..., autonomous=True, jac_input_tol, h_input_change=True)
    of PlantSimulator: same interface (``advance``, ``provide_derivative``, ``t``, ``x``, ``h``,
    ``stats``), inputs as ``plant.input_tuple`` tuples, constants a ``CompiledPlant``.

    rtol [-]; atol per state (state units); h_max [s] or None; jac_max_age (default 20);
    jac_input_tol [-] (ZohStepper); max_steps per advance.
    """

    def __init__(self, compiled, t0, x0, *, rtol, atol, h_max=None, jac_max_age=None,
                 jac_input_tol=0.0, max_steps=100000):
        self.c = compiled
        self._C = compiled.record
        x = np.array(x0, dtype=np.float64).ravel()
        n = x.size
        if n == 0 or not np.all(np.isfinite(x)):
            raise ValueError(f"PlantIntegrator: x0 = {x.tolist()}: accepted n >= 1 finite values")
        a = np.array(atol, dtype=np.float64).ravel()
        if a.size == 1:
            a = np.full(n, float(a[0]))
        if a.size != n or not np.all((a > 0.0) & np.isfinite(a)):
            raise ValueError(f"PlantIntegrator: atol = {list(a)}: accepted n = {n} values > 0")
        rtol = float(rtol)
        if not (rtol >= 100 * _EPS and math.isfinite(rtol)):
            raise ValueError(f"PlantIntegrator: rtol = {rtol!r}: accepted >= {100 * _EPS:.1e}")
        self.n = n
        self.rtol = rtol
        self.atol = a
        self.h_max = math.inf if h_max is None else float(h_max)
        if not self.h_max > 0.0:
            raise ValueError(f"PlantIntegrator: h_max = {h_max!r}: accepted > 0 s")
        self.jac_max_age = 20 if jac_max_age is None else int(jac_max_age)
        if self.jac_max_age < 1:
            raise ValueError(f"PlantIntegrator: jac_max_age = {jac_max_age!r}: accepted an int >= 1")
        self.jac_input_tol = float(jac_input_tol)
        self.max_steps = int(max_steps)
        self._X = x
        self._F0 = np.zeros(n)
        self._J = np.zeros((n, n))
        self._Jst = np.zeros((n, n))
        self._LU = np.zeros((n, n))
        self._piv = np.zeros(n, dtype=np.int64)
        self._K = np.zeros((4, n))
        self._S = np.array([float(t0), math.nan, math.nan, math.nan])
        self._I = np.zeros(N_I, dtype=np.int64)
        self._I[I_STALL_BACKOFF] = 1
        self._u = None          # the input of the last advance (a tuple)
        # compile the kernel (or load it from numba's cache) now rather than inside the first
        # advance, so that a run's timing does not include it: with t_end = t it does nothing
        advance_kernel(self.t, (0.0,) * 10, self._C, self._X, self._F0, self._J, self._Jst,
                       self._LU, self._piv, self._K, self.atol, self.rtol, self.h_max,
                       self.jac_max_age, self.max_steps, self._S.copy(), self._I.copy())
        self._u_jac = None      # the input the Jacobian was evaluated for

    @property
    def t(self) -> float:
        """Time [s]."""
        return float(self._S[S_T])

    @property
    def x(self):
        """The state (numpy array; do not modify)."""
        return self._X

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

    def provide_derivative(self, u, f):
        """f = model at the current state for the input of the last advance (ZohStepper)."""
        if self._u is not None and self._I[I_HAVE_F0] == 0 and u == self._u:
            F = np.asarray(f, dtype=np.float64)
            if F.shape == (self.n,) and math.isfinite(F.sum()):
                self._F0[:] = F
                self._I[I_HAVE_F0] = 1

    def advance(self, t_end, u):
        """Integrate to t_end [s] with the input tuple u held; returns a copy of the state."""
        t_end = float(t_end)
        S, I = self._S, self._I
        if not math.isfinite(t_end):
            raise ValueError(f"PlantIntegrator.advance: t_end = {t_end!r}: accepted a finite time in s")
        if t_end < S[S_T]:
            raise ValueError(f"PlantIntegrator.advance: t_end = {t_end!r} s is before t = {S[S_T]!r} s")
        I[I_ADVANCE] += 1
        if self._u is None or u != self._u:
            if self._u is not None:
                if not (self.jac_input_tol > 0.0 and I[I_HAVE_J] == 1 and self._u_jac is not None
                        and _st._close(u, self._u_jac, self.jac_input_tol)):
                    I[I_HAVE_J] = 0
                if not math.isnan(S[S_HCHANGE]) and not math.isnan(S[S_H]):
                    S[S_H] = min(S[S_H], S[S_HCHANGE])
                I[I_AFTER_CHANGE] = 1
            I[I_HAVE_F0] = 0
            self._u = tuple(u)
        if t_end == S[S_T]:
            return self._X.copy()
        if math.isnan(S[S_H]):
            # the first step (ZohStepper._initial_h), from f at the start
            if I[I_HAVE_F0] == 0:
                I[I_RHS] += 1
                self._F0[:] = model(self._X, self._u, self._C)[0]
                I[I_HAVE_F0] = 1
            sc = self.atol + self.rtol * np.abs(self._X)
            d0 = math.sqrt(np.mean((self._X / sc) ** 2))
            d1 = math.sqrt(np.mean((self._F0 / sc) ** 2))
            h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5 or not math.isfinite(d1)) else 0.01 * d0 / d1
            S[S_H] = min(h, t_end - S[S_T], self.h_max)
        jacs = I[I_JACS]
        status = advance_kernel(t_end, self._u, self._C, self._X, self._F0, self._J, self._Jst,
                                self._LU, self._piv, self._K, self.atol, self.rtol, self.h_max,
                                self.jac_max_age, self.max_steps, S, I)
        if I[I_JACS] != jacs:
            self._u_jac = self._u
        if status != OK:
            raise FloatingPointError(
                f"PlantIntegrator: {_MESSAGES[status]} at t = {S[S_T]:.9g} s "
                f"(h = {S[S_H]:.3g} s) for x = {self._X.tolist()}")
        return self._X.copy()
