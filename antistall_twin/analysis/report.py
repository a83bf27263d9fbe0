"""The `antistall analyze` result as plain data: transfer functions, poles, conditions, cases.

``analyze(p, xis=None)`` returns a JSON-ready dict (floats, lists, bools; NaN -> None).
Top level: the derived simplified model (sign from (24)) at the plant's friction p.xi; the block
``paper_sign`` holds the same for the printed (40) sign, which is the one that reproduces fig. 5.
Each case (one per xi; default the paper's two: xi_low, xi_high) carries the derived H_p metrics at
top level and blocks ``paper_sign``, ``full_linear`` (5-state) and ``nonlinear`` (1 % step).
"""
import math

import numpy as np

from antistall_twin.model.linear import linearize
from antistall_twin.model.simplified import transfer_functions, second_order_metrics
from .conditions import conditions
from .quality import step_metrics, full_linear_step, nonlinear_step, metrics_from_data

__all__ = ["analyze", "jsonable", "format_text"]

_METRIC_KEYS = ("overshoot_pct", "rise_time_s", "settling_time_s", "peak_time_s", "opening_time_s",
                "aperiodic")


def jsonable(v):
    """Recursively convert numpy scalars/arrays and complex numbers; NaN/inf -> None."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (complex, np.complexfloating)):
        return [jsonable(float(v.real)), jsonable(float(v.imag))]
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def _poles(den):
    r = np.roots(den)
    return [[float(z.real), float(z.imag)] for z in sorted(r, key=lambda z: (z.real, z.imag))]


def _tf_block(tf):
    den = [float(c) for c in tf["den"]]
    poles, zeta, wn = second_order_metrics(den)
    return {"transfer_function": {"H_p": {"num": [float(c) for c in tf["num_p"]], "den": den},
                                  "H_H": {"num": [float(c) for c in tf["num_H"]], "den": den}},
            "K_D": float(tf["K_D"]), "poles": _poles(den), "damping_ratio": zeta,
            "natural_frequency_rad_s": wn,
            "stable": bool(den[0] > 0 and np.all(np.real(np.roots(den)) < 0))}


def _metrics(m):
    return {k: m[k] for k in _METRIC_KEYS}


def analyze(p, xis=None, nonlinear=True):
    """Analysis dict of parameter set ``p`` (see module docstring). ``xis`` [N s/m] or None."""
    lm = linearize(p)
    ss = lm.ss
    out = {"convention": "derived",
           "operating_point": {"p2_Pa": ss.u0[0], "p_H_Pa": ss.u0[1], "p_C_Pa": ss.p_C,
                               "p_A_Pa": ss.p_A, "p_B_Pa": ss.p_B, "x_m": ss.xf, "y_m": ss.y,
                               "Q1_m3_per_s": ss.Q[0]},
           "xi": p.xi}
    tfd = transfer_functions(p, "derived", lm=lm)
    out.update(_tf_block(tfd))
    out["conditions"] = conditions(p, convention="derived", lm=lm)
    tfp = transfer_functions(p, "paper", lm=lm)
    out["paper_sign"] = dict(_tf_block(tfp), conditions=conditions(p, convention="paper", lm=lm))
    cases = []
    for xi in (xis if xis else [p.xi_low, p.xi_high]):
        q = p.replace(xi=float(xi))
        lmq = linearize(q, ss=ss)
        case = {"xi": float(xi)}
        for conv, key in (("derived", None), ("paper", "paper_sign")):
            tf = transfer_functions(q, conv, lm=lmq)
            m = step_metrics(tf["H_p"])
            blk = {"transfer_function": {"num": [float(c) for c in tf["num_p"]],
                                         "den": [float(c) for c in tf["den"]]},
                   "poles": _poles(tf["den"]), "stable": m["stable"], **_metrics(m)}
            if key is None:
                case.update(blk)
            else:
                case[key] = blk
        T, yf, _ = full_linear_step(q, lm=lmq)
        ev = np.linalg.eigvals(lmq.A)
        case["full_linear"] = dict(_metrics(metrics_from_data(
            T, yf, aperiodic=bool(np.all(np.abs(ev.imag) < 1e-9 * np.abs(ev))))),
            stable=bool(np.all(ev.real < 0)), poles=[[float(z.real), float(z.imag)] for z in ev])
        if nonlinear:
            Tn, yn = nonlinear_step(q, T=T[::5])
            case["nonlinear"] = dict(_metrics(metrics_from_data(Tn, yn)), step_pct=1.0)
        cases.append(case)
    out["cases"] = cases
    return jsonable(out)


def _f(v, fmt="{:.4g}"):
    return "n/a" if v is None else fmt.format(v)


def format_text(r):
    """Readable text report of an ``analyze`` result."""
    L = []
    op = r["operating_point"]
    L.append("Anti-stall valve command system (Tudosie & Olteanu), simplified model (35)-(42)")
    L.append(f"operating point: p2* = {op['p2_Pa']:.0f} Pa, p_H = {op['p_H_Pa']:.0f} Pa, "
             f"p_C = {op['p_C_Pa']:.0f} Pa, p_B = {op['p_B_Pa']:.0f} Pa, x = {op['x_m'] * 1e6:.1f} um, "
             f"y = {op['y_m'] * 1e3:.3f} mm")
    for title, blk in (("derived sign (from (24), the physics)", r),
                       ("printed sign of (40)/(46)/(47) (reproduces fig. 5)", r["paper_sign"])):
        tf = blk["transfer_function"]
        L.append(f"\n[{title}]  xi = {_f(r['xi'])} N s/m")
        L.append(f"  H_p(s) num {[float(f'{c:.6g}') for c in tf['H_p']['num']]}  "
                 f"den {[float(f'{c:.6g}') for c in tf['H_p']['den']]}")
        L.append(f"  H_H(s) num {[float(f'{c:.6g}') for c in tf['H_H']['num']]}")
        L.append(f"  K_D = {_f(blk['K_D'])}  poles {[[float(f'{a:.4g}'), float(f'{b:.4g}')] for a, b in blk['poles']]}")
        L.append(f"  damping ratio {_f(blk['damping_ratio'])}, natural frequency "
                 f"{_f(blk['natural_frequency_rad_s'])} rad/s, stable: {blk['stable']}")
        c1, c2 = blk["conditions"]["condition_44"], blk["conditions"]["condition_47"]
        L.append(f"  (43)/(44) 1 - K_D = {_f(c1['lhs'])} > {_f(c1['rhs'])}: {c1['holds']}")
        L.append(f"  (46)/(47) xi = {_f(c2['lhs'])} > {_f(c2['rhs'])} N s/m: {c2['holds']}")
    L.append("\nstep response of ybar to a p2bar step (response time = 2 % settling; valve "
             "opening time t_90 = to 90 % of the final rod travel):")
    L.append(f"  {'xi [N s/m]':>11s} {'model':>22s} {'overshoot %':>11s} {'rise s':>8s} "
             f"{'settle s':>9s} {'t_90 s':>8s} aperiodic, judged by")
    hidden = False            # a complex pair whose overshoot the table shows as 0.00
    for c in r["cases"]:
        # (name, metrics, judged by the poles): the transfer functions and the 5-state model by
        # their poles (all real), the sampled non-linear run by its overshoot (quality.py)
        rows = [("H_p derived", c, True), ("H_p printed sign", c["paper_sign"], True),
                ("full linear 5-state", c["full_linear"], True)]
        if "nonlinear" in c:
            rows.append(("non-linear 1 % step", c["nonlinear"], False))
        for name, m, by_poles in rows:
            verdict = ("yes" if m["aperiodic"] else "no") + (
                (": real poles" if m["aperiodic"] else ": complex poles") if by_poles else
                (": overshoot < 0.1 %" if m["aperiodic"] else ": overshoot >= 0.1 %"))
            hidden |= by_poles and not m["aperiodic"] and (m["overshoot_pct"] or 0.0) < 0.005
            L.append(f"  {c['xi']:11.4g} {name:>22s} {_f(m['overshoot_pct'], '{:11.2f}')} "
                     f"{_f(m['rise_time_s'], '{:8.3f}')} {_f(m['settling_time_s'], '{:9.3f}')} "
                     f"{_f(m['opening_time_s'], '{:8.3f}')} {verdict}")
    if hidden:
        L.append("  note: 'no: complex poles' with overshoot 0.00: a pole pair so well damped that "
                 "its overshoot is below 0.005 % (docs/model-notes.md, step quality)")
    return "\n".join(L)
