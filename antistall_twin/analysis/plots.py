"""PNG figures of the anti-stall analysis (matplotlib, Agg backend): fig. 4a, fig. 4b, fig. 5, Bode.

Functions take a parameter set and an output path and return the path written.
"""
import os

import numpy as np

__all__ = ["plot_fig4a", "plot_fig4b", "plot_fig5", "plot_bode", "write_all", "S_C_DISPLAY"]

#: the piston area S_C as the figures show it: cm^2, the paper's unit ("(30 ÷ 50) cm^2", its fig. 4b),
#: the parameter itself in m^2 (actuator.S_C); fig. 4b here and sweep-plot's maps (DISPLAY_UNITS of
#: the sweep hook) use this one pair (unit, factor from m^2)
S_C_DISPLAY = ("cm^2", 1e4)


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(plt, fig, title, path):
    """The figure's title, layout, PNG at 110 dpi; closed. Returns ``path``."""
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_fig4a(p, path, n=200):
    """fig. 4a: stability in the (d6, d8) plane (full 5-state model; simplified conditions)."""
    from .maps import stability_map_d6_d8
    plt = _plt()
    d6 = np.linspace(0.05e-3, 2.0e-3, n)
    d8 = np.linspace(0.2e-3, 3.0e-3, n)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    for ax, xi, title in ((axes[0], p.xi_low, "xi_low"), (axes[1], 0.0, "xi = 0 (frictionless)")):
        m = stability_map_d6_d8(p, d6, d8, xi=xi)
        D6, D8 = np.meshgrid(d6 * 1e3, d8 * 1e3)
        ax.contourf(D6, D8, m["stable_full"].astype(float), levels=[-0.5, 0.5, 1.5],
                    colors=["#f4a6a6", "#bfe3bf"])
        cs = ax.contour(D6, D8, m["cond44"], levels=6, colors="k", linewidths=0.6)
        ax.clabel(cs, fontsize=7, fmt="%.2f")
        if not m["stable_simplified_paper"].all():
            ax.contour(D6, D8, m["stable_simplified_paper"].astype(float), levels=[0.5],
                       colors="r", linestyles="--")
        ax.plot([p.d6 * 1e3], [p.d8 * 1e3], "k*", ms=10,
                label=f"design point d6 = {p.d6 * 1e3:.2f} mm, d8 = {p.d8 * 1e3:.2f} mm")
        ax.legend(fontsize=7, loc="upper right", framealpha=0.85)
        ax.set_xlabel("d6 [mm]")
        ax.set_ylabel("d8 [mm]")
        ax.set_title(f"{title}: green = full model stable;\n"
                     "contours: 1 - K_D of (43) (normalised by k_CA, never < 0);\n"
                     "red dashed: printed-sign boundary (if any)", fontsize=9)
    return _save(plt, fig, "fig. 4a: (d6, d8) plane", path)


def plot_fig4b(p, path, n=300):
    """fig. 4b: (S_C, xi) plane, stable/unstable and periodic/aperiodic, both sign conventions."""
    from .maps import stability_map_sc_xi
    plt = _plt()
    S = np.linspace(10e-4, 80e-4, n)
    X = np.linspace(0.0, 2.5 * p.xi_high, n)
    unit, k = S_C_DISPLAY
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, conv in zip(axes, ("paper", "derived")):
        m = stability_map_sc_xi(p, S, X, conv)
        code = np.where(m["stable"], np.where(m["periodic"], 1.0, 2.0), 0.0)
        SS, XX = np.meshgrid(S * k, X)
        ax.contourf(SS, XX, code, levels=[-0.5, 0.5, 1.5, 2.5],
                    colors=["#f4a6a6", "#ffe08a", "#bfe3bf"])
        ax.plot(S * k, m["xi_min"], "r-", label="xi_min (47)")
        ax.plot(S * k, m["xi_aperiodic"], "b--", label="discriminant = 0")
        ax.plot([p.S_C * k] * 2, [p.xi_low, p.xi_high], "ko", label="fig. 5 cases")
        ax.axvspan(30e-4 * k, 50e-4 * k, color="k", alpha=0.06,
                   label="paper's S_C range, 30-50 cm^2")
        ax.set_ylim(0, X[-1])
        ax.set_xlabel(f"S_C [{unit}]")
        ax.set_ylabel("xi [N s/m]")
        ax.set_title(f"{conv} sign: red unstable, yellow periodic, green aperiodic", fontsize=9)
        ax.legend(fontsize=7, loc="upper left")
    return _save(plt, fig, "fig. 4b: (S_C, xi) plane of the simplified model", path)


def step_curves(p, xis=None):
    """Step responses used by fig. 5: {xi: {name: (T, ybar)}}."""
    from antistall_twin.model.simplified import transfer_functions
    from .quality import tf_step, full_linear_step, nonlinear_step
    xis = xis or [p.xi_low, p.xi_high]
    out = {}
    for xi in xis:
        T, yf, _ = full_linear_step(p, xi)
        Tp, yp = tf_step(transfer_functions(p, "paper", xi=xi)["H_p"], T)
        _, yd = tf_step(transfer_functions(p, "derived", xi=xi)["H_p"], T)
        Tn, yn = nonlinear_step(p, xi, T=T[::8])
        out[xi] = {"H_p printed sign (40)": (Tp, yp), "H_p derived": (T, yd),
                   "full linear 5-state": (T, yf), "non-linear, 1 % step": (Tn, yn)}
    return out


def plot_fig5(p, path, xis=None, curves=None):
    """fig. 5: ybar step responses for the friction cases, linear and non-linear together."""
    plt = _plt()
    curves = curves or step_curves(p, xis)
    fig, axes = plt.subplots(1, len(curves), figsize=(5.5 * len(curves), 4.2), squeeze=False)
    styles = {"H_p printed sign (40)": "r-", "H_p derived": "b-", "full linear 5-state": "g--",
              "non-linear, 1 % step": "k."}
    for ax, (xi, cs) in zip(axes[0], curves.items()):
        for name, (T, y) in cs.items():
            ax.plot(T, y, styles.get(name, "-"), ms=2, label=name)
        ax.set_xlim(0, min(T[-1], 8.0))
        ax.set_xlabel("t [s]")
        ax.set_ylabel("ybar / p2bar (unit step)")
        ax.set_title(f"xi = {xi:.4g} N s/m", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return _save(plt, fig, "fig. 5: rod step response to a p2* step", path)


def plot_bode(p, path, xis=None):
    """Bode plot of H_p (40), derived and printed sign, for the friction cases."""
    from antistall_twin.model.simplified import transfer_functions
    plt = _plt()
    xis = xis or [p.xi_low, p.xi_high]
    w = np.logspace(-2, 3, 600)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for xi in xis:
        for conv, ls in (("derived", "-"), ("paper", "--")):
            tf = transfer_functions(p, conv, xi=xi)
            H = np.polyval(tf["num_p"], 1j * w) / np.polyval(tf["den"], 1j * w)
            a1.semilogx(w, 20 * np.log10(np.abs(H)), ls, label=f"{conv}, xi={xi:.3g}")
            a2.semilogx(w, np.degrees(np.unwrap(np.angle(H))), ls)
    a1.set_ylabel("|H_p| [dB]")
    a2.set_ylabel("phase [deg]")
    a2.set_xlabel("omega [rad/s]")
    a1.grid(alpha=0.3, which="both")
    a2.grid(alpha=0.3, which="both")
    a1.legend(fontsize=7)
    return _save(plt, fig, "Bode plot of H_p(s) = ybar / p2bar", path)


def write_all(p, outdir, xis=None, curves=None):
    """Write fig4a.png, fig4b.png, fig5.png, bode_hp.png into ``outdir``; return the paths."""
    os.makedirs(outdir, exist_ok=True)
    return [plot_fig4a(p, os.path.join(outdir, "fig4a.png")),
            plot_fig4b(p, os.path.join(outdir, "fig4b.png")),
            plot_fig5(p, os.path.join(outdir, "fig5.png"), xis, curves),
            plot_bode(p, os.path.join(outdir, "bode_hp.png"), xis)]
