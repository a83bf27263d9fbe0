"""Routh-Hurwitz vs eigenvalues, closed-form conditions vs numeric boundary, fig. 4 maps."""
import numpy as np
import pytest

from antistall_twin.model import AntistallParams, linearize, transfer_functions
from antistall_twin.analysis.routh import routh, routh_stable_np
from antistall_twin.analysis.conditions import conditions
from antistall_twin.analysis.maps import stability_map_sc_xi, stability_map_d6_d8
from antistall_twin.analysis.sampling import random_sets


def _random_polys(rng, n, deg):
    """Polynomials from random roots (half stable, some near the axis) plus random coefficients."""
    out = []
    for i in range(n):
        if i % 2:
            out.append(np.concatenate([[rng.uniform(0.5, 2)], rng.normal(size=deg)]))
            continue
        roots = []
        while len(roots) < deg:
            re = rng.uniform(-3, 0.3 if i % 4 == 0 else -0.05)
            if deg - len(roots) >= 2 and rng.random() < 0.5:
                im = rng.uniform(0.1, 5)
                roots += [re + 1j * im, re - 1j * im]
            else:
                roots.append(re)
        out.append(np.real(np.poly(roots)) * rng.uniform(0.1, 10))
    return out


@pytest.mark.parametrize("deg", [2, 3, 4, 5, 6])
def test_routh_verdict_matches_eigenvalues(deg):
    rng = np.random.default_rng(deg)
    polys = _random_polys(rng, 300, deg)
    want = np.array([np.max(np.real(np.roots(c))) < 0 for c in polys])
    got = np.array([routh(c)["stable"] for c in polys])
    assert np.array_equal(got, want)
    assert np.array_equal(routh_stable_np(np.array(polys)), want)
    assert 0.2 < want.mean() < 0.8
    # sign changes = number of right-half-plane roots for regular tables
    for c in polys[:50]:
        r = routh(c)
        if all(v != 0 for v in r["first_column"]):
            assert r["sign_changes"] == int(np.sum(np.real(np.roots(c)) > 0))


@pytest.mark.parametrize("convention", ["paper", "derived"])
def test_closed_form_conditions_match_numeric_boundary(convention):
    """On random plausible sets and frictions around the closed-form bound (47), the verdict of
    conditions (44) & (47) equals 'all poles of the simplified model in the left half plane'."""
    rng = np.random.default_rng(5)
    n_unstable = n_total = 0
    for q, ss in random_sets(30, seed=21):
        lm = linearize(q, ss=ss)
        c = conditions(q, convention=convention, lm=lm)
        xi_min = c["condition_47"]["rhs"]
        for xi in np.concatenate([np.abs(xi_min) * rng.uniform(0.2, 2.0, 3), [0.0, q.xi]]):
            if abs(xi - xi_min) < 1e-6 * max(abs(xi_min), 1.0):
                continue
            cc = conditions(q, xi=xi, convention=convention, lm=lm)
            tf = transfer_functions(q.replace(xi=xi), convention, lm=lm)
            numeric = bool(np.all(np.real(np.roots(tf["den"])) < 0)) if tf["den"][0] > 0 else False
            if xi == 0.0:     # first-order limit: stable iff a1, a0 > 0
                numeric = tf["den"][1] > 0 and tf["den"][2] > 0
            closed = cc["condition_44"]["holds"] and cc["condition_47"]["holds"]
            assert closed == numeric, (convention, xi, xi_min)
            n_total += 1
            n_unstable += not numeric
    assert n_total > 100
    if convention == "paper":
        assert n_unstable > 10       # the printed sign has a real boundary
    else:
        assert n_unstable == 0       # derived: both conditions always hold


def test_condition_47_paper_form_equals_printed_expression():
    """Paper convention: xi_min = (S_C^2 - k_el beta V_C0) / (k_CA (1 - K_D)), printed (47)."""
    p = AntistallParams()
    lm = linearize(p)
    c = conditions(p, convention="paper", lm=lm)
    tf = transfer_functions(p, lm=lm)
    want = (p.S_C ** 2 - p.k_el * lm.k["C_C"]) / (lm.k["k_CA"] * (1 - tf["K_D"]))
    assert c["condition_47"]["rhs"] == pytest.approx(want, rel=1e-12)


def test_map_sc_xi_matches_pointwise_poles():
    p = AntistallParams()
    S = np.linspace(20e-4, 80e-4, 9)
    X = np.linspace(0.0, 1.5e5, 7)
    m = stability_map_sc_xi(p, S, X, "paper")
    assert m["stable"].any() and not m["stable"].all() and m["periodic"].any()
    for i, xi in enumerate(X[1:], start=1):
        for j, sc in enumerate(S):
            q = p.replace(S_C=sc, xi=xi, F0=p.F0)
            try:
                tf = transfer_functions(q, "paper")
            except ValueError:
                continue   # y0 at a stop: non-dimensional form undefined
            if not 0 < linearize(q).ss.y < p.y_max:
                continue
            r = np.roots(tf["den"])
            assert m["stable"][i, j] == bool(np.all(r.real < 0))
            if m["stable"][i, j]:
                assert m["periodic"][i, j] == bool(np.any(np.abs(r.imag) > 0))
    # the boundary curve: a point just above xi_min is stable, just below is not
    j = np.argmax(m["xi_min"] > 0)
    if m["xi_min"][j] > 0:
        q = p.replace(S_C=S[j])
        for f, want in ((1.02, True), (0.98, False)):
            tf = transfer_functions(q, "paper", xi=m["xi_min"][j] * f)
            assert bool(np.all(np.roots(tf["den"]).real < 0)) == want


def test_map_d6_d8_full_model_matches_eigenvalues():
    p = AntistallParams()
    d6 = np.geomspace(0.05e-3, 2e-3, 6)
    d8 = np.geomspace(0.3e-3, 3e-3, 5)
    m = stability_map_d6_d8(p, d6, d8, xi=0.0)
    q0 = p.replace(xi=0.0)
    for i, a in enumerate(d8):
        for j, b in enumerate(d6):
            lm = linearize(q0.replace(d6=b, d8=a))
            assert m["stable_full"][i, j] == bool(np.max(np.linalg.eigvals(lm.A).real) < 0)
    assert np.all(m["cond44"] > 0)
    # paper-sign simplified model at xi = 0 needs a large enough G (i.e. d8), never d6
    assert np.all(m["stable_simplified_paper"] == m["stable_simplified_paper"][:, :1])


def test_map_d6_d8_condition_44_is_1_minus_K_D_of_each_point():
    """fig. 4a's cond44 grid (k_4 rescaled along a d8 row, the dead end's reg_root slope ~ d6^2)
    equals 1 - K_D of conditions() evaluated at each (d6, d8) from its own linearisation."""
    p = AntistallParams()
    d6 = np.array([0.1e-3, 0.5e-3, 1.5e-3])
    d8 = np.array([0.5e-3, 2e-3])
    m = stability_map_d6_d8(p, d6, d8)
    for i, a in enumerate(d8):
        for j, b in enumerate(d6):
            c1 = conditions(p.replace(d6=b, d8=a))["condition_44"]
            assert m["cond44"][i, j] == pytest.approx(c1["lhs"], rel=1e-6), (a, b)


@pytest.mark.parametrize("convention", ["derived", "paper"])
def test_s_coefficient_of_the_characteristic_polynomial_vanishes_at_xi_min(convention):
    """(46)-(47): xi_min is where a1 = G xi / k_el + C_C + sigma S_C^2 / k_el of (40) changes sign."""
    from antistall_twin.analysis.conditions import characteristic_dimensional
    p = AntistallParams()
    lm = linearize(p)
    xi_min = conditions(p, convention=convention, lm=lm)["condition_47"]["rhs"]
    (a2, a1, a0), G, _ = characteristic_dimensional(p, lm, convention, xi_min)
    scale = abs(lm.k["C_C"]) + p.S_C ** 2 / p.k_el
    assert abs(a1) < 1e-9 * scale
    step = 0.01 * abs(xi_min) + 1.0
    assert characteristic_dimensional(p, lm, convention, xi_min + step)[0][1] > 0.0
    assert characteristic_dimensional(p, lm, convention, xi_min - step)[0][1] < 0.0
    assert a0 == G > 0.0 and a2 == pytest.approx(lm.k["C_C"] * xi_min / p.k_el)


def test_conditions_report_both_signs_of_42_and_the_analysis_its_operating_point():
    """The keys the text report and the JSON readers use, with values from their own sources."""
    from antistall_twin.analysis.report import analyze, format_text
    p = AntistallParams()
    c1 = conditions(p)["condition_44"]
    assert set(c1) == {"equation", "lhs", "rhs", "holds", "K_D", "G_m3_per_s_Pa",
                       "G_from_flows_m3_per_s_Pa", "lhs_printed_42", "holds_printed_42"}
    assert c1["holds_printed_42"] == (c1["lhs_printed_42"] > 0.0)
    r = analyze(p, nonlinear=False)
    ss = linearize(p).ss
    op = r["operating_point"]
    assert set(op) == {"p2_Pa", "p_H_Pa", "p_C_Pa", "p_A_Pa", "p_B_Pa", "x_m", "y_m", "Q1_m3_per_s"}
    assert op["Q1_m3_per_s"] == ss.Q[0] and op["p_C_Pa"] == ss.p_C
    # a metric that does not exist (e.g. no overshoot time) is printed as n/a, not as None
    r["cases"][0]["overshoot_pct"] = None
    text = format_text(r)
    assert "n/a" in text and "None" not in text


def test_routh_verdict_does_not_depend_on_the_sign_of_the_polynomial():
    """p(s) and -p(s) have the same roots: routh_stable_np normalises the leading coefficient."""
    polys = np.array([np.poly([-1.0, -2.0, -3.0]), np.poly([-1.0, 2.0, -3.0]),
                      np.poly([-0.5 + 2j, -0.5 - 2j, -4.0]).real])
    want = [True, False, True]
    assert list(routh_stable_np(polys)) == want
    assert list(routh_stable_np(-polys)) == want


def test_text_report_has_both_sign_sections_and_the_friction_of_condition_47():
    from antistall_twin.analysis.report import analyze, format_text
    p = AntistallParams()
    text = format_text(analyze(p, nonlinear=False))
    assert "[derived sign (from (24), the physics)]" in text
    assert "[printed sign of (40)/(46)/(47) (reproduces fig. 5)]" in text
    assert f"(46)/(47) xi = {p.xi:.4g} >" in text


def test_pressure_programme_profile_interpolates_between_its_first_two_points():
    from antistall_twin.model.inputs import PressureProgramme
    pp = PressureProgramme("profile", 2.0e5, times=[1.0, 3.0, 5.0], values=[2.0e5, 3.0e5, 2.5e5])
    assert pp(0.0) == 2.0e5 and pp(1.0) == 2.0e5
    assert pp(2.0) == pytest.approx(2.5e5) and pp(4.0) == pytest.approx(2.75e5) and pp(9.0) == 2.5e5


def test_pressure_programme_step_takes_its_final_value_at_t_start_itself():
    """mode step: p2_0 before t_start, p2_final from t_start on (a tick landing exactly on the
    step's time sees the new pressure)."""
    from antistall_twin.model.inputs import PressureProgramme
    pp = PressureProgramme("step", 5.0e5, p2_final=5.5e5, t_start=1.0)
    assert pp(0.0) == 5.0e5 and pp(1.0 - 1e-9) == 5.0e5
    assert pp(1.0) == 5.5e5 and pp(3.0) == 5.5e5


def test_text_report_gives_the_operating_points_spool_position_in_micrometres():
    """The operating point line prints x [m] in um (x 1e6, one decimal) and y [m] in mm (x 1e3),
    read back from the line and compared with the analysis's own values in m."""
    import re
    from antistall_twin.analysis.report import analyze, format_text
    r = analyze(AntistallParams(), nonlinear=False)
    op = r["operating_point"]
    (line,) = [ln for ln in format_text(r).splitlines() if ln.startswith("operating point:")]
    x_um = float(re.search(r"x = (-?[0-9.]+) um", line).group(1))
    y_mm = float(re.search(r"y = (-?[0-9.]+) mm", line).group(1))
    assert x_um == pytest.approx(op["x_m"] * 1e6, abs=0.05 + 1e-9)
    assert y_mm == pytest.approx(op["y_m"] * 1e3, abs=0.0005 + 1e-9)
    assert abs(op["x_m"]) * 1e6 > 1.0          # a value that a wrong factor cannot round to


def test_fig4a_says_what_its_star_marks(tmp_path, saved_figures):
    from antistall_twin.analysis.plots import plot_fig4a
    saved = saved_figures
    p = AntistallParams()
    plot_fig4a(p, str(tmp_path / "fig4a.png"), n=20)
    for ax in saved[0].axes[:2]:
        (star,) = [ln for ln in ax.get_lines() if ln.get_marker() == "*"]
        assert star.get_xdata()[0] == pytest.approx(p.d6 * 1e3)
        assert star.get_ydata()[0] == pytest.approx(p.d8 * 1e3)
        texts = [t.get_text() for t in ax.get_legend().get_texts()]
        assert texts == [f"design point d6 = {p.d6 * 1e3:.2f} mm, d8 = {p.d8 * 1e3:.2f} mm"]


# --- found by the sampled mutation run (docs/testing.md) ----------------------------------

def test_nonlinear_step_default_time_grid_is_the_linear_models_horizon():
    from antistall_twin.analysis.quality import horizon, nonlinear_step
    from antistall_twin.model import AntistallParams, linearize
    p = AntistallParams()
    T, y = nonlinear_step(p, n=200)
    T_ref = np.linspace(0.0, horizon(np.linalg.eigvals(linearize(p).A)), 200)
    assert np.array_equal(T, T_ref)
    T2, y2 = nonlinear_step(p, T=T_ref)
    assert np.array_equal(y, y2) and y[0] == 0.0 and np.all(np.isfinite(y))


@pytest.mark.parametrize("roots", [(1j, -1j), (-1.0, 1j, -1j), (-2.0, 0.0), (-1.0, -2.0, 3j, -3j)])
def test_routh_calls_a_root_on_the_imaginary_axis_not_stable(roots):
    """A root on the imaginary axis (s = 0, +-i omega) is not in the open left half plane: Routh's
    first column has a zero there, the verdict is 'not stable' (scalar and vectorised), as the
    roots themselves say (max Re = 0); the same polynomial with its roots moved 0.1 to the left
    is stable."""
    for shift, want in ((0.0, False), (-0.1, True)):
        c = np.real(np.poly([r + shift for r in roots]))
        assert routh(c)["stable"] is want
        assert bool(routh_stable_np(np.array([c]))[0]) is want


def test_fig4b_legend_names_the_shaded_band_of_the_papers_piston_areas(tmp_path, saved_figures):
    """fig. 4b's grey band is the paper's S_C range (30-50 cm^2): each panel's legend says so."""
    from antistall_twin.analysis.plots import plot_fig4b
    from antistall_twin.model import AntistallParams
    saved = saved_figures
    plot_fig4b(AntistallParams(), str(tmp_path / "fig4b.png"), n=40)
    for ax in saved[-1].axes:
        labels = [t.get_text() for t in ax.get_legend().get_texts()]
        assert "paper's S_C range, 30-50 cm^2" in labels
        (band,) = [h for h, lab in zip(*ax.get_legend_handles_labels()) if "30-50" in lab]
        x0, x1 = band.get_window_extent(), None
        x0, x1 = ax.transData.inverted().transform(x0.get_points())[:, 0]
        assert (x0, x1) == pytest.approx((30.0, 50.0), abs=1e-6)
