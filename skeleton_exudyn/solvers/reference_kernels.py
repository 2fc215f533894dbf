"""Compiled sled step of the reference solver (thesis 3.5.1), see :mod:`.reference`.

The whole sled step (Newmark expansions, Gauss-Newton position and one-step velocity
corrections, model evaluation, Newton loop with damping and the noise-floor rule) runs here
on the algebra of :mod:`.alpha_kernels`. The sled's physics comes from the model: its
compiled entry point :func:`skeleton_exudyn.model.entry_points.evaluate_nb` (kinematics,
forces, Jacobians and friction matrix into the model's work buffer, read back through the
named views of :mod:`skeleton_exudyn.model.layout`; ``sarr``, ``marr``, ``work`` are the
model's ``compiled.surface``, ``.mesh``, ``.work``) and the rigid-body terms of
:mod:`skeleton_exudyn.model.rigidbody`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skeleton_exudyn.model.entry_points import evaluate_nb
from skeleton_exudyn.model.layout import (
    Ctl,
    Sc,
    constraint_jacobian,
    control,
    force_jacobians,
    friction_matrix,
    friction_normal_forces,
    generalized_force,
    runner_scalars,
    warm_starts,
)
from skeleton_exudyn.model.rigidbody import (
    ep_constraint_nb,
    ep_convective_nb,
    quadratic_velocity_nb,
    sled_mass_matrix_nb,
)
from skeleton_exudyn.solvers.alpha_kernels import (
    NONFINITE_C,
    NONFINITE_RESIDUAL,
    NOT_CONVERGED,
    OK,
    PROJECTION,
    SINGULAR,
    Alg,
    Rep,
    inf_norm,
    matrix_nb,
    residual_nb,
    solve_nb,
    store_old_nb,
)

NX = 8  # sled coordinates (p, e, alpha)


@njit(cache=True, inline="always")
def _model(sarr, marr, work, q, qd, level, match_qd):
    """The model's evaluation (``model.entry_points.evaluate_nb``) into the work buffer: kinematics
    at (q, qd) unless cached, forces up to ``level`` (0 none, 1 Q, 2 Q and Jacobians)."""
    evaluate_nb(
        sarr[0], sarr[1], sarr[2], sarr[3], sarr[4],
        marr[0], marr[1], work, q, qd, np.int64(level), np.bool_(match_qd),
    )  # fmt: skip


@njit(cache=True)
def sled_constraints_nb(sarr, marr, work, bilateral, x, c, cx):
    """Constraints of the sled at x: the four gaps (m, bilateral only, from the model's
    kinematics) and the Euler-parameter normalization (last row); their Jacobian (m, 8)."""
    m = c.shape[0]
    for j in range(m):
        for i in range(NX):
            cx[j, i] = 0.0
    if bilateral:
        _model(sarr, marr, work, x, np.zeros(NX), 0, False)
        gaps, cq = runner_scalars(work), constraint_jacobian(work)
        for k in range(4):
            c[k] = gaps[k, Sc.DIST]
            for i in range(NX):
                cx[k, i] = cq[k, i]
    c[m - 1] = ep_constraint_nb(x[3:7], cx[m - 1, 3:7])


@njit(cache=True)
def project_positions_nb(sarr, marr, work, prm_a, x, c, cx):
    """Gauss-Newton onto C(x) = 0 with the pseudo-inverse ``C_x^T (C_x C_x^T)^-1``, in place.
    Returns (code, corrections); on OK cx holds C_x at the corrected x."""
    bilateral = prm_a[Alg.BILATERAL] > 0.5
    pmax = int(prm_a[Alg.PMAX])
    for it in range(pmax + 1):
        sled_constraints_nb(sarr, marr, work, bilateral, x, c, cx)
        if not np.all(np.isfinite(c)):
            return NONFINITE_C, it
        if inf_norm(c) <= prm_a[Alg.PTOL]:
            return OK, it
        if it == pmax:
            break
        if not _pinv_correct(cx, c, x):
            return SINGULAR, it
    return PROJECTION, pmax


@njit(cache=True)
def project_velocities_nb(cx, xd):
    """One-step correction onto C_x x_dot = 0 with the pseudo-inverse of C_x, in place."""
    v = np.empty(cx.shape[0])
    for i in range(cx.shape[0]):
        acc = 0.0
        for k in range(NX):
            acc += cx[i, k] * xd[k]
        v[i] = acc
    return _pinv_correct(cx, v, xd)


@njit(cache=True)
def _pinv_correct(cx, v, x):
    """x -= C_x^+ v with C_x^+ = C_x^T (C_x C_x^T)^-1 (full row rank); False if singular."""
    m = cx.shape[0]
    g = np.empty((m, m))
    y = np.empty(m)
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(NX):
                acc += cx[i, k] * cx[j, k]
            g[i, j] = acc
    if not solve_nb(g, v, y):
        return False
    for k in range(NX):
        acc = 0.0
        for j in range(m):
            acc += cx[j, k] * y[j]
        x[k] -= acc
    return True


@njit(cache=True)
def sled_evaluate_nb(sarr, marr, work, prm_a, x, xd, lam, mass, force, fx, fxd, conv, w):
    """All terms of 3.16 at (x, xd) with the multipliers lam of the current iterate.

    The model's kernel gives Q, dQ/dq, dQ/dqd (and, bilateral, W and the gaps' Jacobians);
    the friction leaves f and comes back as ``W diag(sgn lambda) lambda`` (sign rule, step 2
    of 3.5.1), multiplier k of a gap being minus its normal force; the convective terms of
    the gaps are a central difference of C_q along xd over the time step (``_gap_convective``;
    warm starts of the surface queries restored), the normalization's is 2 e_dot . e_dot; the
    inertia
    terms (mass matrix, quadratic velocity vector and its Jacobians) come from rigidbody.
    """
    bilateral = prm_a[Alg.BILATERAL] > 0.5
    normal = np.zeros(4)
    if bilateral:
        for k in range(4):
            normal[k] = -lam[k]
    friction_normals = friction_normal_forces(work)
    for k in range(4):
        friction_normals[k] = normal[k]
    control(work)[Ctl.FORCE_LEVEL] = 0.0  # the forces depend on the iterate's lambda
    _model(sarr, marr, work, x, xd, 2, True)
    q_applied = generalized_force(work)
    dq_dx, dq_dxd = force_jacobians(work)
    for i in range(NX):
        force[i] = q_applied[i]
        for j in range(NX):
            fx[i, j] = dq_dx[i, j]
            fxd[i, j] = dq_dxd[i, j]
    m = lam.shape[0]
    for i in range(NX):
        for j in range(m):
            w[i, j] = 0.0
    if bilateral:
        friction = friction_matrix(work)
        for i in range(NX):
            for k in range(4):
                wik = friction[i, k]
                force[i] -= wik * abs(normal[k])
                w[i, k] = wik if lam[k] >= 0.0 else -wik
        _gap_convective(sarr, marr, work, prm_a[Alg.H], x, xd, conv)
    conv[m - 1] = ep_convective_nb(xd[3:7])
    inertia = prm_a[Alg.INERTIA : Alg.INERTIA + 3]
    qv = np.empty(4)
    qe = np.empty((4, 4))
    qed = np.empty((4, 4))
    quadratic_velocity_nb(x[3:7], xd[3:7], inertia, qv, qe, qed)
    for i in range(4):
        force[3 + i] += qv[i]
        for j in range(4):
            fx[3 + i, 3 + j] += qe[i, j]
            fxd[3 + i, 3 + j] += qed[i, j]
    sled_mass_matrix_nb(x[3:7], prm_a[Alg.MASS], inertia, prm_a[Alg.IALPHA], mass)


@njit(cache=True)
def _gap_convective(sarr, marr, work, h, x, xd, conv):
    """(C_q xd)_q xd (4,) of the gaps, m/s^2: central difference of C_q along the step's own
    displacement, ``(C_q(x + h xd) - C_q(x - h xd)) xd / 2h`` with h the time step (s).

    Second order in h like the integrator, and continuous where the surface's curvature
    jumps (the track's sections are C1): over a displacement of 1 mm, as this term was taken
    before, a runner crossing such a jump (up to 12 1/m on the floor-to-wall transitions of
    the Park City sections) turned the term into a near-step of up to 40 m/s^2 within a
    fraction of a millimetre, which no Newton iterate could satisfy (the bilateral descent
    stopped at 4.1 s). The normals' noise of about 1e-12 gives about 1e-9 m/s^2 here.
    """
    scale = h
    warm = warm_starts(work)
    cq = constraint_jacobian(work)
    saved = warm.copy()
    xs = np.empty(NX)
    zero8 = np.zeros(NX)
    cp = np.empty((4, NX))
    for i in range(NX):
        xs[i] = x[i] + scale * xd[i]
    _model(sarr, marr, work, xs, zero8, 0, False)
    for k in range(4):
        for i in range(NX):
            cp[k, i] = cq[k, i]
    warm[:] = saved
    for i in range(NX):
        xs[i] = x[i] - scale * xd[i]
    _model(sarr, marr, work, xs, zero8, 0, False)
    warm[:] = saved
    for k in range(4):
        acc = 0.0
        for i in range(NX):
            acc += (cp[k, i] - cq[k, i]) * xd[i]
        conv[k] = acc / (2.0 * scale)


@njit(cache=True)
def _sled_residual(sarr, marr, work, prm_a, old, x_pred, xd_pred, xdd, lam, x, xd, ev, r):
    """Newmark expansions 3.17/3.18, corrections, evaluation and residual of one iterate.
    ev = (mass, force, fx, fxd, cx, conv, w, mw, cw, c, sizes). Returns (code, res, nproj)."""
    mass, force, fx, fxd, cx, conv, w, mw, cw, c, sizes = ev
    h = prm_a[Alg.H]
    bh2, gh = prm_a[Alg.BETA] * h * h, prm_a[Alg.GAMMA] * h
    for i in range(NX):
        x[i] = x_pred[i] + bh2 * xdd[i]
        xd[i] = xd_pred[i] + gh * xdd[i]
    code, nproj = project_positions_nb(sarr, marr, work, prm_a, x, c, cx)
    if code != OK:
        return code, np.inf, nproj
    if not project_velocities_nb(cx, xd):
        return SINGULAR, np.inf, nproj
    sled_evaluate_nb(sarr, marr, work, prm_a, x, xd, lam, mass, force, fx, fxd, conv, w)
    res = residual_nb(prm_a, mass, force, cx, conv, w, xdd, lam, old, r, mw, cw, sizes)
    return OK, res, nproj


@njit(cache=True)
def sled_step_nb(sarr, marr, work, prm_a, old, x, xd, xdd, lam, hist, report):
    """One step of 3.5.1 (steps 1-6) for the sled, in place on (x, xd, xdd, lam, old).

    hist (k_max + 1,) receives the scaled residual of every iterate, report (N_REPORT,) what
    the step did. Returns OK or the failure code; on failure the state is left unchanged.
    Newton control: a correction that does not decrease the scaled residual is halved (down
    to ``Alg.MIN_DAMP``) before a new one is computed; one that decreases it by less than half
    is followed (bilateral contact) by corrections with the finite-difference Jacobian of the
    whole residual map (corrections and convective terms included): the iteration matrix
    leaves out the
    convective terms' dependence on x, which is large where a runner crosses a jump of the
    surface curvature (module docstring of ``reference``).
    """
    n, m = NX, lam.shape[0]
    nm = n + m
    h = prm_a[Alg.H]
    beta, gamma = prm_a[Alg.BETA], prm_a[Alg.GAMMA]
    tol, floor_tol = prm_a[Alg.TOL], prm_a[Alg.FLOOR]
    kmax = int(prm_a[Alg.KMAX])
    bilateral = prm_a[Alg.BILATERAL] > 0.5
    x_pred = np.empty(n)
    xd_pred = np.empty(n)
    for i in range(n):
        x_pred[i] = x[i] + h * xd[i] + h * h * (0.5 - beta) * xdd[i]
        xd_pred[i] = xd[i] + h * (1.0 - gamma) * xdd[i]
    ev = (
        np.empty((n, n)),
        np.empty(n),
        np.empty((n, n)),
        np.empty((n, n)),
        np.empty((m, n)),
        np.empty(m),
        np.empty((n, m)),
        np.empty((n, n)),
        np.empty((m, n)),
        np.empty(m),
        np.empty(2),
    )
    mass, force, fx, fxd, cx, conv, w, mw, cw, c, sizes = ev
    z = np.empty(nm)  # iterate (xdd, lam)
    z[:n] = xdd
    z[n:] = lam
    base = np.empty(nm)
    d = np.zeros(nm)
    r = np.empty(nm)
    rhs = np.empty(nm)
    a = np.empty((nm, nm))
    xi = np.empty(n)
    xdi = np.empty(n)
    base_res = np.inf
    have_base = False
    theta = 1.0
    use_fd = False
    n_fd = 0
    res = np.inf
    best = np.inf
    report[Rep.FD] = 0.0
    for k in range(kmax + 1):
        code, res, nproj = _sled_residual(
            sarr, marr, work, prm_a, old, x_pred, xd_pred,
            z[:n], z[n:], xi, xdi, ev, r,
        )  # fmt: skip
        hist[k] = res
        report[Rep.ITER] = k
        report[Rep.RES] = res
        report[Rep.PROJ] = nproj
        report[Rep.SIZE_X] = sizes[0]
        report[Rep.SIZE_C] = sizes[1]
        if code != OK:
            return code
        if not np.isfinite(res):
            return NONFINITE_RESIDUAL
        at_floor = res > tol and k >= 2 and res <= floor_tol and res > 0.5 * best
        if res <= tol or at_floor:
            for i in range(n):
                x[i] = xi[i]
                xd[i] = xdi[i]
                xdd[i] = z[i]
            for j in range(m):
                lam[j] = z[n + j]
            store_old_nb(prm_a, mass, force, cx, conv, w, xdd, lam, old)
            report[Rep.FLOOR] = 1.0 if at_floor else 0.0
            report[Rep.FD] = n_fd
            return OK
        best = min(best, res)
        if k == kmax:
            break
        if have_base and res > base_res and theta > prm_a[Alg.MIN_DAMP]:
            # no decrease (a contact switching on or off between iterates): halve the
            # last correction instead of cycling between two states
            theta *= 0.5
            for i in range(nm):
                z[i] = base[i] + theta * d[i]
            continue
        if bilateral and have_base and res > 0.5 * base_res:
            use_fd = True
        # step 5: correction with the iteration matrix
        if use_fd:
            _fd_matrix(sarr, marr, work, prm_a, old, x_pred, xd_pred, z, ev, a)
            n_fd += 1
            # the evaluation buffers now hold a perturbed iterate: evaluate z again
            code, res, nproj = _sled_residual(
                sarr, marr, work, prm_a, old, x_pred, xd_pred,
                z[:n], z[n:], xi, xdi, ev, r,
            )  # fmt: skip
            if code != OK:
                return code
        else:
            matrix_nb(prm_a, fx, fxd, cx, w, mw, cw, a)
        for i in range(nm):
            rhs[i] = -r[i]
        if not solve_nb(a, rhs, d):
            return SINGULAR
        for i in range(nm):
            base[i] = z[i]
            z[i] += d[i]
        base_res, have_base, theta = res, True, 1.0
    report[Rep.FD] = n_fd
    return NOT_CONVERGED


@njit(cache=True)
def _fd_matrix(sarr, marr, work, prm_a, old, x_pred, xd_pred, z, ev, a):
    """Jacobian (n + m, n + m) of the whole residual map at z by central differences."""
    nm = z.shape[0]
    n = NX
    zp = z.copy()
    rp = np.empty(nm)
    rm = np.empty(nm)
    xi = np.empty(n)
    xdi = np.empty(n)
    warm = warm_starts(work)
    saved = warm.copy()
    for j in range(nm):
        eps = 1e-6 * max(1.0, abs(z[j]))
        zp[j] = z[j] + eps
        _sled_residual(
            sarr, marr, work, prm_a, old, x_pred, xd_pred,
            zp[:n], zp[n:], xi, xdi, ev, rp,
        )  # fmt: skip
        warm[:] = saved
        zp[j] = z[j] - eps
        _sled_residual(
            sarr, marr, work, prm_a, old, x_pred, xd_pred,
            zp[:n], zp[n:], xi, xdi, ev, rm,
        )  # fmt: skip
        warm[:] = saved
        zp[j] = z[j]
        for i in range(nm):
            a[i, j] = (rp[i] - rm[i]) / (2.0 * eps)
