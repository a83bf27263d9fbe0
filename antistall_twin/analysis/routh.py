"""Routh-Hurwitz stability test (paper sec. 4) of a real polynomial a_n s^n + ... + a_0.

``routh_table(coeffs)`` builds the table (rows of the Routh array), ``routh(coeffs)`` gives the
verdict (stable iff every first-column entry is strictly positive after normalising a_n > 0; a zero
in the first column means a root on or right of the imaginary axis: not stable) and the number of
sign changes = number of roots in the open right half plane when the table is regular.
``routh_stable_np`` is the vectorised form over many polynomials (rows of a 2-D array).
"""
import numpy as np

__all__ = ["routh_table", "routh", "routh_stable_np"]


def routh_table(coeffs):
    """Routh array as a list of numpy rows (coefficients highest power first)."""
    a = np.asarray(coeffs, dtype=float)
    a = np.trim_zeros(a, "f")
    if a.size == 0:
        raise ValueError("routh_table: zero polynomial")
    if a[0] < 0:
        a = -a
    n = a.size - 1
    width = n // 2 + 1
    r0 = np.zeros(width)
    r1 = np.zeros(width)
    r0[: len(a[0::2])] = a[0::2]
    r1[: len(a[1::2])] = a[1::2]
    rows = [r0, r1]
    for _ in range(n - 1):
        prev2, prev = rows[-2], rows[-1]
        new = np.zeros(width)
        if prev[0] == 0.0:
            rows.append(new)      # singular table: verdict "not stable" (first-column zero)
            break
        for j in range(width - 1):
            new[j] = (prev[0] * prev2[j + 1] - prev2[0] * prev[j + 1]) / prev[0]
        rows.append(new)
    return rows[: n + 1]


def routh(coeffs):
    """Verdict dict: stable (bool), first_column (list), sign_changes (int), table (list of lists)."""
    rows = routh_table(coeffs)
    first = np.array([r[0] for r in rows])
    signs = np.sign(first)
    changes = int(np.sum(signs[1:] * signs[:-1] < 0))
    stable = bool(np.all(first > 0.0))
    return {"stable": stable, "first_column": first.tolist(), "sign_changes": changes,
            "table": [r.tolist() for r in rows]}


def routh_stable_np(coeffs):
    """Vectorised Routh verdict: coeffs (N, n+1) highest power first -> bool array (N,)."""
    a = np.asarray(coeffs, dtype=float)
    a = np.where(a[:, :1] < 0, -a, a)
    N, m = a.shape
    n = m - 1
    width = n // 2 + 1
    r0 = np.zeros((N, width))
    r1 = np.zeros((N, width))
    e = a[:, 0::2]
    o = a[:, 1::2]
    r0[:, : e.shape[1]] = e
    r1[:, : o.shape[1]] = o
    ok = r0[:, 0] > 0
    if n >= 1:
        ok &= r1[:, 0] > 0
    prev2, prev = r0, r1
    with np.errstate(divide="ignore", invalid="ignore"):
        for _ in range(n - 1):
            new = np.zeros((N, width))
            new[:, :-1] = (prev[:, :1] * prev2[:, 1:] - prev2[:, :1] * prev[:, 1:]) / prev[:, :1]
            ok &= new[:, 0] > 0
            prev2, prev = prev, new
    return ok & np.all(np.isfinite(a), axis=1)
