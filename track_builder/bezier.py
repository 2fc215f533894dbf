"""Bezier curves (thesis appendix B) evaluated with Bernstein matrices, vectorized.

``C(u) = sum_i B_{i,n}(u) p_i`` with ``B_{i,n}(u) = n! / (i! (n-i)!) u^i (1-u)^(n-i)``.
Bernstein values are computed in log space so degrees of several thousand stay finite.
"""

from __future__ import annotations

import numpy as np
from scipy.special import gammaln, xlog1py, xlogy


def bernstein_matrix(n: int, u: np.ndarray) -> np.ndarray:
    """Bernstein basis of degree n at parameters u: (len(u), n + 1), rows sum to 1."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)[:, None]
    if n == 0:
        return np.ones((u.shape[0], 1))
    return _bernstein(n, np.arange(n + 1, dtype=float)[None, :], u)


def _bernstein(n: int, i: np.ndarray, u: np.ndarray) -> np.ndarray:
    """B_{i,n}(u) for indices i (1, m) and parameters u (N, 1) in [0, 1]: (N, m).

    ``exp(log C(n, i) + i log u + (n - i) log(1 - u))`` with the logarithms of u taken once
    per parameter: ``xlogy(i, u)`` is ``i * log(u)`` (0 for i = 0), and ``xlog1py(n - i, -u)``
    is ``(n - i) * log1p(-u)``, the same products.
    """
    logc = gammaln(n + 1) - gammaln(i + 1) - gammaln(n - i + 1)
    with np.errstate(invalid="ignore"):  # 0 * -inf at u = 0 or 1: set to 0 below
        a = i * xlogy(1.0, u)
        b = (n - i) * xlog1py(1.0, -u)
    a[:, i[0] == 0.0] = 0.0
    b[:, i[0] == n] = 0.0
    return np.exp(logc + a + b)


def bezier(ctrl: np.ndarray, u: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Bezier curve (or its derivative d^k C / du^k, k <= 2) at parameters u in [0, 1].

    ctrl : (n + 1, ...) control points; returns (len(u), ...).
    """
    p = np.asarray(ctrl, dtype=float)
    n = p.shape[0] - 1
    flat = p.reshape(n + 1, -1)
    factor = 1.0
    for _ in range(deriv):
        if flat.shape[0] == 1:
            flat = np.zeros_like(flat)
            break
        flat = np.diff(flat, axis=0)
        factor *= flat.shape[0]
    m = flat.shape[0] - 1
    u = np.atleast_1d(np.asarray(u, dtype=float))
    out = factor * _banded_product(m, u, flat)
    return out.reshape((len(u),) + p.shape[1:])


def _banded_product(n: int, u: np.ndarray, flat: np.ndarray, block: int = 256) -> np.ndarray:
    """Bernstein matrix (len(u), n + 1) @ flat, skipping the negligible basis values.

    B_{i,n}(u) is a binomial probability; beyond n u +- (12 sigma + 40) it is below 1e-30
    (Chernoff bound), so each block of parameters only needs a window of columns.
    """
    if n <= 300:
        return bernstein_matrix(n, u) @ flat
    uc = np.clip(u, 0.0, 1.0)
    order = np.argsort(uc)
    out = np.empty((len(u), flat.shape[1]))
    for a in range(0, len(u), block):
        idx = order[a : a + block]
        ub = uc[idx]
        sig = np.sqrt(n * ub * (1 - ub))
        lo = int(max(np.floor(np.min(n * ub - 12 * sig)) - 40, 0))
        hi = int(min(np.ceil(np.max(n * ub + 12 * sig)) + 40, n))
        b = _bernstein(n, np.arange(lo, hi + 1, dtype=float)[None, :], ub[:, None])
        out[idx] = b @ flat[lo : hi + 1]
    return out


def bezier_at_arclength(ctrl: np.ndarray, fractions: np.ndarray, n_fine: int = 4000) -> np.ndarray:
    """Points (len(fractions), d) of a Bezier curve at the given fractions of its arc length.

    Arc length from a fine polyline (relative error ~1e-7), points evaluated exactly.
    """
    uf = np.linspace(0.0, 1.0, n_fine)
    pf = bezier(ctrl, uf)
    seg = np.linalg.norm(np.diff(pf, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    u = np.interp(np.asarray(fractions, dtype=float) * cum[-1], cum, uf)
    return bezier(ctrl, u)
