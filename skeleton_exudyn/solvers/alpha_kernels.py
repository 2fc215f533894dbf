"""Compiled generalized-alpha algebra (thesis 3.5.1): residual 3.19, iteration matrix, solve.

The residual with its scaling, the step-n terms it keeps, the Newton iteration matrix and a
small dense solve, shared by the Python :class:`~skeleton_exudyn.solvers.alpha.GeneralizedAlpha`
(any ``DAEModel``) and the compiled sled step of :mod:`.reference_kernels`.

Array conventions: n coordinates, m constraints (sled: n = 8; m = 5 bilateral, 1
compliant). ``prm_a`` (N_ALG,) holds the algorithm's settings (``Alg`` slots); ``old`` the
step-n terms of 3.19 (layout of :func:`old_layout`); a step's report has the ``Rep`` slots.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skeleton_exudyn.model.layout import block_layout, slot_layout

# algorithm settings (prm_a): Newmark/alpha parameters, step (s), tolerances, limits, the
# weighting, the smallest damping of a correction; the sled's contact mode and inertia
Alg, N_ALG = block_layout(
    "Alg",
    (
        ("AM", 1),
        ("AF", 1),
        ("BETA", 1),
        ("GAMMA", 1),
        ("H", 1),
        ("TOL", 1),
        ("FLOOR", 1),
        ("KMAX", 1),
        ("PTOL", 1),
        ("PMAX", 1),
        ("CONSISTENT", 1),
        ("MIN_DAMP", 1),
        ("BILATERAL", 1),
        ("MASS", 1),
        ("IALPHA", 1),
        ("INERTIA", 3),  # principal inertia about body x', y', z', kg m^2
    ),
)
Alg.__doc__ = "Slots of the generalized-alpha settings vector ``prm_a``."

# step outcome codes of the compiled step
OK, NOT_CONVERGED, NONFINITE_RESIDUAL, SINGULAR, PROJECTION, NONFINITE_C = range(6)
# a step's report: iterations, final scaled residual, projections, at floor, force-row and
# constraint-row sizes, fd Jacobians used
Rep, N_REPORT = slot_layout("Rep", ("ITER", "RES", "PROJ", "FLOOR", "SIZE_X", "SIZE_C", "FD"))
Rep.__doc__ = "Slots of a step's report (``sled_step_nb``)."


@njit(cache=True)
def old_layout(n, m):
    """Offsets and size of the step-n buffer for n, m: F (n,) and CV (m,) the step-n parts of
    the force and constraint rows of 3.19, FS and CVS their sizes (1 each), MN (n * n) and
    CXN (m * n) M_n and C_x,n row-major, XDDN (n,) x_ddot_n; then the total size."""
    f = 0
    cv = f + n
    fs = cv + m
    cvs = fs + 1
    mn = cvs + 1
    cxn = mn + n * n
    xddn = cxn + m * n
    return f, cv, fs, cvs, mn, cxn, xddn, xddn + n


# ------------------------------------------------------------------ small dense algebra


@njit(cache=True)
def solve_nb(a, b, out):
    """Solve a x = b (k, k) by Gaussian elimination with partial pivoting into out; a and b
    are left unchanged. Returns False when a pivot vanishes or the result is not finite."""
    k = a.shape[0]
    lu = a.copy()
    x = b.copy()
    for c in range(k):
        p = c
        big = abs(lu[c, c])
        for r in range(c + 1, k):
            if abs(lu[r, c]) > big:
                big = abs(lu[r, c])
                p = r
        if not big > 0.0:
            return False
        if p != c:
            for j in range(k):
                tmp = lu[c, j]
                lu[c, j] = lu[p, j]
                lu[p, j] = tmp
            tmp = x[c]
            x[c] = x[p]
            x[p] = tmp
        piv = lu[c, c]
        for r in range(c + 1, k):
            fac = lu[r, c] / piv
            if fac != 0.0:
                for j in range(c + 1, k):
                    lu[r, j] -= fac * lu[c, j]
                x[r] -= fac * x[c]
    for c in range(k - 1, -1, -1):
        acc = x[c]
        for j in range(c + 1, k):
            acc -= lu[c, j] * out[j]
        out[c] = acc / lu[c, c]
        if not np.isfinite(out[c]):
            return False
    return True


@njit(cache=True)
def inf_norm(v):
    """max |v_i|."""
    acc = 0.0
    for i in range(v.shape[0]):
        if abs(v[i]) > acc:
            acc = abs(v[i])
    return acc


@njit(cache=True)
def _absprod(a, v):
    """Largest row of |A| |v|: the size of the terms summed in A v (its rounding scale)."""
    best = 0.0
    for i in range(a.shape[0]):
        acc = 0.0
        for j in range(a.shape[1]):
            acc += abs(a[i, j]) * abs(v[j])
        if acc > best:
            best = acc
    return best


@njit(cache=True)
def _absprod_t_minus(cx, w, v):
    """Largest row of |C_x^T - W| |v| without forming the matrix."""
    best = 0.0
    for i in range(cx.shape[1]):
        acc = 0.0
        for j in range(cx.shape[0]):
            acc += abs(cx[j, i] - w[i, j]) * abs(v[j])
        if acc > best:
            best = acc
    return best


@njit(cache=True)
def _size(total):
    # all terms exactly zero: the residual is then exactly zero too; avoid 0/0
    return total if total > 0.0 else 1.0


# ------------------------------------------------------------------ residual and matrix


@njit(cache=True)
def store_old_nb(prm_a, mass, force, cx, conv, w, xdd, lam, old):
    """The step-n terms of 3.19 (fixed during the next step's iteration) into ``old``."""
    n, m = xdd.shape[0], lam.shape[0]
    o_f, o_cv, o_fs, o_cvs, o_mn, o_cxn, o_xddn, _ = old_layout(n, m)
    am, af = prm_a[Alg.AM], prm_a[Alg.AF]
    thesis = prm_a[Alg.CONSISTENT] < 0.5
    for i in range(n):
        acc = -force[i]
        for j in range(m):
            acc += (cx[j, i] - w[i, j]) * lam[j]
        old[o_f + i] = af * acc
        if thesis:
            acc = 0.0
            for j in range(n):
                acc += mass[i, j] * xdd[j]
            old[o_f + i] += am * acc
    fs = af * (_absprod_t_minus(cx, w, lam) + inf_norm(force))
    cvs = af * inf_norm(conv)
    for j in range(m):
        old[o_cv + j] = af * conv[j]
        if thesis:
            acc = 0.0
            for i in range(n):
                acc += cx[j, i] * xdd[i]
            old[o_cv + j] += am * acc
    if thesis:
        fs += abs(am) * _absprod(mass, xdd)
        cvs += abs(am) * _absprod(cx, xdd)
    old[o_fs] = fs
    old[o_cvs] = cvs
    for i in range(n):
        old[o_xddn + i] = xdd[i]
        for j in range(n):
            old[o_mn + i * n + j] = mass[i, j]
        for j in range(m):
            old[o_cxn + j * n + i] = cx[j, i]


@njit(cache=True)
def residual_nb(prm_a, mass, force, cx, conv, w, xdd, lam, old, r, mw, cw, sizes):
    """Residual 3.19 (n + m,) into r at the iterate (xdd, lam) and its scaled maximum.

    Also writes the matrices that multiply x_ddot_{n+1}, ``M_w`` (n, n) and ``C_w`` (m, n)
    (thesis weighting: M_{n+1}, C_x; consistent: the alpha_f averages), and the sizes of the
    force and constraint rows into sizes (2,). See the module docstring of ``reference``.
    """
    n, m = xdd.shape[0], lam.shape[0]
    o_f, o_cv, o_fs, o_cvs, o_mn, o_cxn, o_xddn, _ = old_layout(n, m)
    am, af = prm_a[Alg.AM], prm_a[Alg.AF]
    one_m, one_f = 1.0 - am, 1.0 - af
    acc_v = np.empty(n)
    size_acc = np.empty(n)
    if prm_a[Alg.CONSISTENT] < 0.5:
        for i in range(n):
            acc_v[i] = one_m * xdd[i]
            size_acc[i] = one_m * abs(xdd[i])
            for j in range(n):
                mw[i, j] = mass[i, j]
            for j in range(m):
                cw[j, i] = cx[j, i]
    else:
        for i in range(n):
            acc_v[i] = one_m * xdd[i] + am * old[o_xddn + i]
            size_acc[i] = one_m * abs(xdd[i]) + abs(am) * abs(old[o_xddn + i])
            for j in range(n):
                mw[i, j] = one_f * mass[i, j] + af * old[o_mn + i * n + j]
            for j in range(m):
                cw[j, i] = one_f * cx[j, i] + af * old[o_cxn + j * n + i]
    free = np.empty(n)  # |f| / diag M: the acceleration scale of the applied forces
    for i in range(n):
        free[i] = abs(force[i]) / mass[i, i] if mass[i, i] > 0.0 else 0.0
    rx = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += mw[i, j] * acc_v[j]
        lam_t = -force[i]
        for j in range(m):
            lam_t += (cx[j, i] - w[i, j]) * lam[j]
        r[i] = acc + one_f * lam_t + old[o_f + i]
        rx = max(rx, abs(r[i]))
    rc = 0.0
    for j in range(m):
        acc = 0.0
        for i in range(n):
            acc += cw[j, i] * acc_v[i]
        r[n + j] = acc + one_f * conv[j] + old[o_cv + j]
        rc = max(rc, abs(r[n + j]))
    size_x = _absprod(mw, size_acc) + one_f * (_absprod_t_minus(cx, w, lam) + inf_norm(force))
    size_x += old[o_fs]
    size_c = _absprod(cw, size_acc) + one_f * inf_norm(conv) + old[o_cvs] + _absprod(cw, free)
    sizes[0] = size_x
    sizes[1] = size_c
    res = rx / _size(size_x)
    if m > 0:
        res = max(res, rc / _size(size_c))
    return res


@njit(cache=True)
def matrix_nb(prm_a, fx, fxd, cx, w, mw, cw, a):
    """Newton iteration matrix (n + m, n + m) of step 5 of 3.5.1 plus the force Jacobians
    through the Newmark expansions: ``(1 - alpha_m) M_w - (1 - alpha_f)(beta h^2 f_x +
    gamma h f_x_dot)``, ``(1 - alpha_f)(C_x^T - W)``, ``(1 - alpha_m) C_w``, 0."""
    n, m = fx.shape[0], cx.shape[0]
    am, af, h = prm_a[Alg.AM], prm_a[Alg.AF], prm_a[Alg.H]
    one_m, one_f = 1.0 - am, 1.0 - af
    bh2, gh = prm_a[Alg.BETA] * h * h, prm_a[Alg.GAMMA] * h
    for i in range(n):
        for j in range(n):
            a[i, j] = one_m * mw[i, j] - one_f * (bh2 * fx[i, j] + gh * fxd[i, j])
        for j in range(m):
            a[i, n + j] = one_f * (cx[j, i] - w[i, j])
            a[n + j, i] = one_m * cw[j, i]
    for j in range(m):
        for k in range(m):
            a[n + j, n + k] = 0.0
