"""Stability maps like the paper's fig. 4, vectorised with numpy.

* ``stability_map_sc_xi``  (fig. 4b): the (S_C, xi) plane of the simplified model, closed-form
  coefficients a2, a1, a0 (antistall_twin.analysis.conditions) on the whole grid at once:
  stable (Routh: all > 0), periodic (discriminant a1^2 - 4 a2 a0 < 0), the boundary curves
  xi_min(S_C) (47) and xi_aper(S_C) (discriminant = 0, larger root in xi).
  Varying S_C changes the rod position y0 = clip((S_C (p_C0 - p_H) - F0)/k_el, 0, y_max) and so
  V_C = V_C0 + S_C y0; the pressures do not depend on S_C (dead-end A, static actuator).
* ``stability_map_d6_d8``  (fig. 4a): the (d6, d8) plane. d8 changes the steady state (one
  scipy root per d8 row, continued from the previous row); d6 only the dead-end conductance k_4,
  which enters the 5-state A matrix as a rank-one term, so the characteristic polynomial is affine in
  k_4 (two np.poly per row). Verdicts: the simplified model's conditions (both conventions) and the
  full 5-state model's Routh test, vectorised over the whole grid.
"""
import numpy as np

from antistall_twin.model.linear import coefficients, state_matrices
from antistall_twin.model.steady import steady_state
from antistall_twin.model.simplified import nondimensional, sign_of, simplified
from antistall_twin.model.linear import linearize
from .routh import routh_stable_np

__all__ = ["stability_map_sc_xi", "stability_map_d6_d8", "stability_map"]


def stability_map_sc_xi(p, S_C, xi, convention="derived"):
    """fig. 4b: arrays S_C [m^2] (nx), xi [N s/m] (ny) -> dict of (ny, nx) bool grids and curves."""
    sig = sign_of(convention)
    S = np.asarray(S_C, float)[None, :]
    X = np.asarray(xi, float)[:, None]
    lm = linearize(p)
    k = lm.k
    g = simplified(nondimensional(p, lm))
    G = k["k_CA"] * (1.0 - g["K_D"])
    pC0, pH0 = lm.ss.p_C, lm.ss.u0[1]
    y0 = np.clip((S * (pC0 - pH0) - p.F0) / p.k_el, 0.0, p.y_max)
    C_C = (p.V_C0 + S * y0) / (p.kappa * pC0)
    a2 = C_C * X / p.k_el
    a1 = G * X / p.k_el + C_C + sig * S ** 2 / p.k_el
    a0 = G + 0.0 * a1
    stable = (a2 >= 0) & (a1 > 0) & (a0 > 0)     # a2 = 0 (xi = 0): first order, Routh on a1, a0
    disc = a1 ** 2 - 4 * a2 * a0
    periodic = (disc < 0) & (a2 > 0)
    # curves over S_C: xi_min from a1 = 0; discriminant zero as a quadratic in xi:
    # (G xi/k + b)^2 - 4 C xi G / k = 0 with b = C_C + sig S^2/k  ->  (G/k)^2 xi^2 + (2 b G/k - 4 C G/k) xi + b^2
    s1 = S[0]
    C1 = C_C[0]
    b = C1 + sig * s1 ** 2 / p.k_el
    xi_min = -b * p.k_el / G
    A_ = (G / p.k_el) ** 2
    B_ = 2 * b * G / p.k_el - 4 * C1 * G / p.k_el
    D_ = B_ ** 2 - 4 * A_ * b ** 2
    with np.errstate(invalid="ignore"):
        xi_aper = np.where(D_ >= 0, (-B_ + np.sqrt(np.maximum(D_, 0))) / (2 * A_), np.nan)
    return {"S_C": np.asarray(S_C, float), "xi": np.asarray(xi, float), "stable": stable,
            "periodic": periodic & stable, "xi_min": xi_min, "xi_aperiodic": xi_aper,
            "convention": convention}


def _poly_batched(roots):
    """Monic polynomial coefficients (highest first) from roots (..., n) -> (..., n+1), real part."""
    shape = roots.shape[:-1]
    n = roots.shape[-1]
    c = np.zeros(shape + (n + 1,), complex)
    c[..., 0] = 1.0
    for j in range(n):
        c[..., 1:j + 2] = c[..., 1:j + 2] - roots[..., j, None] * c[..., 0:j + 1]
    return np.real(c)


def _fast_replace(p, **kw):
    """Copy of a validated parameter set with a few (already checked) fields changed."""
    import copy
    q = copy.copy(p)
    for name, v in kw.items():
        if not v > 0:
            raise ValueError(f"{name} = {v!r}: accepted > 0 m")
        object.__setattr__(q, name, float(v))
    return q


def stability_map_d6_d8(p, d6, d8, xi=None):
    """fig. 4a: arrays d6 (nx), d8 (ny) [m] -> dict of (ny, nx) grids.

    Keys: stable_full (5-state Routh), cond44 (1 - K_D, both conventions share it),
    stable_simplified_derived, stable_simplified_paper, d6, d8.
    """
    if xi is not None:
        p = p.replace(xi=float(xi))
    d6 = np.asarray(d6, float)
    d8 = np.asarray(d8, float)
    ny, nx = d8.size, d6.size
    cond44 = np.zeros((ny, nx))
    st_der = np.zeros((ny, nx), bool)
    st_pap = np.zeros((ny, nx), bool)
    guess = None
    mats = np.zeros((ny, 2, 5, 5))
    k4s = np.zeros((ny, nx))
    valid = np.ones(ny, bool)
    for i, dd8 in enumerate(d8):
        q = _fast_replace(p, d8=float(dd8))
        try:
            ss = steady_state(q, guess=guess)
        except Exception:  # noqa: BLE001 - no steady state: the row stays "not stable"
            cond44[i] = np.nan
            valid[i] = False
            continue
        span = ss.u0[0] - ss.u0[1]
        guess = ((ss.p_C - ss.u0[1]) / span, (ss.p_B - ss.u0[1]) / span)
        k = coefficients(q, ss)
        k4_unit = k["k_4C"] / q.d6 ** 2        # same reg_root slope at the dead end for every d6
        kk = dict(k)
        kk.update(k_4C=0.0, k_4A=0.0, k_CA=k["k_CA"] - k["k_4C"])
        A0, _, _, _ = state_matrices(q, ss, kk)
        kk.update(k_4C=1.0, k_4A=1.0, k_CA=kk["k_CA"] + 1.0)
        A1, _, _, _ = state_matrices(q, ss, kk)
        # A = A0 + k4 (A1 - A0) and A1 - A0 has rank 1 (k_4 only multiplies dp_C - dp_A), so the
        # characteristic polynomial is affine in k4: c(k4) = c(0) + k4 (c(1) - c(0)).
        k4 = k4_unit * d6 ** 2
        mats[i, 0] = A0
        mats[i, 1] = A1
        k4s[i] = k4
        # simplified: d6 cancels from (1 - K_D) k_CA = G (evaluated once per row)
        G = k["k_1C"] + k["k_5B"] * ((k["k_BC"] + k["k_3x"] * q.S_A / q.k_s)
                                      / (k["k_B"] + k["k_3x"] * q.S_B / q.k_s))
        kCA = k["k_CA"] - k["k_4C"] + k4
        cond44[i] = G / kCA
        C_C = k["C_C"]
        for sig, out in ((1.0, st_der), (-1.0, st_pap)):
            a1 = G * q.xi / q.k_el + C_C + sig * q.S_C ** 2 / q.k_el
            out[i] = (G > 0) & (a1 > 0)
    c = _poly_batched(np.linalg.eigvals(mats))          # (ny, 2, 6) char. polynomials
    coeffs = c[:, 0, None, :] + k4s[:, :, None] * (c[:, 1] - c[:, 0])[:, None, :]
    coeffs[~valid] = np.nan
    stable_full = routh_stable_np(coeffs.reshape(-1, 6)).reshape(ny, nx)
    return {"d6": d6, "d8": d8, "stable_full": stable_full, "cond44": cond44,
            "stable_simplified_derived": st_der, "stable_simplified_paper": st_pap}


def stability_map(p, plane="sc_xi", **kw):
    """Dispatch: plane 'sc_xi' (fig. 4b) or 'd6_d8' (fig. 4a)."""
    if plane == "sc_xi":
        return stability_map_sc_xi(p, **kw)
    if plane == "d6_d8":
        return stability_map_d6_d8(p, **kw)
    raise ValueError(f"plane = {plane!r}: accepted 'sc_xi' or 'd6_d8'")
