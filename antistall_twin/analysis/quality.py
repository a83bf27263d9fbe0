"""Step-response quality (paper section 5, fig. 5): python-control step_info on the transfer
function H_p (40), on the full 5-state linear model and on a small-step non-linear simulation.

"Response time" in this project = the 2 % settling time (control.step_info SettlingTime with
SettlingTimeThreshold = 0.02): the time after which the response stays within 2 % of its final value.
Rise time: 10 % -> 90 % (step_info default). Overshoot in % of the final value.
"Valve opening time" t_90 (``opening_time_s``, :func:`opening_time`): the time from the p2* step
until the rod first reaches 90 % of its final travel (y_s + 0.9 (y_f - y_s)), the designer's
"how long until the valve is open" (unlike the 2 % settling time, it ignores the slow creep at
the end of an aperiodic response).
"""
import math

import numpy as np

from antistall_twin.model.linear import linearize
from antistall_twin.model.steady import steady_state
from antistall_twin.model.nonlinear import rhs

__all__ = ["step_metrics", "metrics_from_data", "nonlinear_step",
           "full_linear_step", "tf_step", "horizon", "opening_time", "SETTLING", "OPENING"]

SETTLING = 0.02
#: fraction of the final travel at which the valve counts as open (t_90)
OPENING = 0.9


def opening_time(T, y, y_start=None, y_final=None, fraction=OPENING):
    """Valve opening time t_90 [s]: from T[0] (the step) to the first sample where the response
    has covered ``fraction`` of its travel y_start -> y_final (default: first and last sample),
    linearly interpolated between samples; None when there is no travel or it is never reached."""
    T = np.asarray(T, float)
    y = np.asarray(y, float)
    y0 = float(y[0]) if y_start is None else float(y_start)
    yf = float(y[-1]) if y_final is None else float(y_final)
    travel = yf - y0
    if y.size < 2 or not abs(travel) > 1e-12 * max(abs(yf), abs(y0), 1e-300):
        return None
    frac = (y - y0) / travel
    hit = np.nonzero(frac >= fraction)[0]
    if hit.size == 0:
        return None
    i = int(hit[0])
    if i == 0:
        return 0.0
    f0, f1 = frac[i - 1], frac[i]
    return float(T[i - 1] + (T[i] - T[i - 1]) * (fraction - f0) / (f1 - f0) - T[0])


def _clean(info, y_final):
    return {
        "overshoot_pct": float(info["Overshoot"]),
        "rise_time_s": float(info["RiseTime"]),
        "settling_time_s": float(info["SettlingTime"]),
        "peak_time_s": float(info["PeakTime"]),
        "peak": float(info["Peak"]),
        "steady_state_value": float(y_final),
    }


def horizon(poles, factor=12.0, t_min=1.0, t_max=200.0):
    """Simulation horizon [s]: ``factor`` times the slowest stable time constant of ``poles``."""
    re = [-np.real(z) for z in np.atleast_1d(poles) if np.real(z) < 0]
    if not re:
        return t_min * 10
    return float(min(max(factor / min(re), t_min), t_max))


def tf_step(H, T=None, n=4000):
    """Unit step response (T [s], y) of a python-control system."""
    import control
    if T is None:
        T = np.linspace(0.0, horizon(control.poles(H)), n)
    resp = control.step_response(H, T)
    return np.asarray(resp.time), np.squeeze(np.asarray(resp.outputs))


def metrics_from_data(T, y, aperiodic=None):
    """step_info metrics of sampled step-response data (T [s], y) with 2 % settling.

    ``aperiodic``: given (from the poles) or judged from the data (no overshoot above 0.1 %).
    """
    import control
    T = np.asarray(T, float)
    y = np.asarray(y, float)
    info = control.step_info(y, T=T, SettlingTimeThreshold=SETTLING)
    out = _clean(info, y[-1])
    out["opening_time_s"] = opening_time(T, y)
    out["aperiodic"] = bool(out["overshoot_pct"] < 0.1) if aperiodic is None else bool(aperiodic)
    return out


def step_metrics(H, T=None):
    """Metrics of a system's unit step: overshoot_pct, rise_time_s, settling_time_s (2 %),
    peak_time_s, opening_time_s (t_90 of its final value), aperiodic (all poles real), poles, stable."""
    import control
    poles = np.asarray(control.poles(H))
    stable = bool(np.all(np.real(poles) < 0))
    aperiodic = bool(np.all(np.abs(np.imag(poles)) <= 1e-9 * np.maximum(1.0, np.abs(poles))))
    if not stable:
        return {"overshoot_pct": math.nan, "rise_time_s": math.nan, "settling_time_s": math.nan,
                "peak_time_s": math.nan, "peak": math.nan, "steady_state_value": math.nan,
                "opening_time_s": math.nan, "aperiodic": aperiodic, "stable": False, "poles": poles}
    if T is None:
        T = np.linspace(0.0, horizon(poles), 6000)
    info = control.step_info(H, T=T, SettlingTimeThreshold=SETTLING)
    out = _clean(info, info["SteadyStateValue"])
    Ts, ys = tf_step(H, T)
    out["opening_time_s"] = opening_time(Ts, ys, 0.0, info["SteadyStateValue"])
    out.update(aperiodic=aperiodic, stable=True, poles=poles)
    return out


def full_linear_step(p, xi=None, T=None, lm=None):
    """(T, ybar) response of the 5-state linearised model: ybar = (dy/y0) for a unit p2bar step."""
    import control
    if xi is not None:
        p = p.replace(xi=float(xi))
    if lm is None:
        lm = linearize(p)
    y0 = lm.ss.x0[3]
    p20 = lm.ss.u0[0]
    sys = control.ss(lm.A, lm.B[:, :1] * p20, lm.C[4:5, :] / y0, np.zeros((1, 1)))
    if T is None:
        T = np.linspace(0.0, horizon(np.linalg.eigvals(lm.A)), 4000)
    resp = control.step_response(sys, T)
    return np.asarray(resp.time), np.squeeze(np.asarray(resp.outputs)), sys


def nonlinear_step(p, xi=None, step=0.01, T=None, n=1500, rtol=1e-8):
    """Small step of the non-linear model: p2* -> p2_0 (1 + step) at t = 0 from the steady state.

    Returns (T [s], ybar) with ybar = (y - y0) / (y0 * step), comparable to H_p's unit step.
    Integrated with twin_numerics.stepper.ZohStepper (ZOH input, one advance per sample).
    """
    from twin_numerics.stepper import ZohStepper
    if xi is not None:
        p = p.replace(xi=float(xi))
    ss = steady_state(p)
    if T is None:
        lm = linearize(p, ss=ss)
        T = np.linspace(0.0, horizon(np.linalg.eigvals(lm.A)), n)
    u = (ss.u0[0] * (1.0 + step), ss.u0[1])
    atol = [1e-3, 1e-3, 1e-3, 1e-10, 1e-9]
    st = ZohStepper(rhs, 0.0, ss.x0, p, rtol=rtol, atol=atol, autonomous=True)
    ys = np.empty(len(T))
    ys[0] = ss.x0[3]
    for i in range(1, len(T)):
        ys[i] = st.advance(float(T[i]), u)[3]
    y0 = ss.x0[3]
    return np.asarray(T), (ys - y0) / (y0 * step)
