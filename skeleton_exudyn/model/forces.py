"""Forces, power and energy of the sled model: generalized forces Q with their Jacobians.

Two contact formulations share the contact geometry (``contact``):

- ``bilateral`` (thesis): C_k = 0 is a constraint, the normal force is its multiplier;
- ``compliant``: N_k = smax(k_n pen + c_n r(pen) pen_rate), pen = -C_k, one-sided and C1.

Friction per contact (normal force N_k: compliant N, bilateral |lambda_k|, thesis sign rule;
mu_k and C_s,k from the runner-ice law ``laws.runner_law_nb``, thesis constants or the blade
law): longitudinal -mu_k N_k sg(v_long) t_k and lateral -sat(C_s,k delta_k) N_k l_k with
the runner direction t_k, l_k = n_k x t_k and delta_k = atan2(v_lat, v_long). sg is a smooth
sign (|v_long| >> 5 cm/s gives 1, so a sled that stops does not get pushed backwards). Drag
at the centre of mass, gravity, M_alpha on alpha, M_HS about body z' and the frame torsion on
alpha complete Q. Each body contact point is one-sided and compliant in either runner
formulation (bumper stiffness and damping), with Coulomb friction -mu_body N v_t /
sqrt(|v_t|^2 + V_EPS^2) against the sliding velocity v_t in the tangent plane.

Units SI throughout; angles in rad.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skeleton_exudyn.model.kinematics import g_global_nb, g_local_nb
from skeleton_exudyn.model.laws import (
    SAT_BLEND,
    drag_factor_nb,
    normal_law_nb,
    runner_law_nb,
    saturate_nb,
    smooth_max0_integral_nb,
    smooth_max0_nb,
)
from skeleton_exudyn.model.layout import (
    LAW_THESIS,
    MODE_COMPLIANT,
    N_BODY,
    N_POWER,
    Bs,
    Prm,
    Pw,
    Sc,
)


@njit(cache=True)
def _add_jt_f(J, k, f, Q):
    """Q += J_k^T f (f (3,))."""
    for j in range(8):
        acc = 0.0
        for i in range(3):
            acc += J[k, i, j] * f[i]
        Q[j] += acc


@njit(cache=True)
def _add_jt_a_j(J, k, A, M):
    """M += J_k^T A J_k (A (3, 3))."""
    aj = np.zeros((3, 8))
    for i in range(3):
        for j in range(8):
            acc = 0.0
            for m in range(3):
                acc += A[i, m] * J[k, m, j]
            aj[i, j] = acc
    for r in range(8):
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += J[k, i, r] * aj[i, j]
            M[r, j] += acc


@njit(cache=True)
def forces_nb(
    q,
    qd,
    prm,
    m_alpha,
    m_hs,
    lam,
    mode,
    rot,
    gl,
    V,
    Nn,
    T,
    L,
    J,
    S,
    Q,
    dQq,
    dQqd,
    Nf,
    dNq,
    dNqd,
    W,
    want_jac,
):
    """Generalized applied forces Q (8,) and their main-term Jacobians dQ/dq, dQ/dqd (8, 8).

    mode MODE_COMPLIANT: normal forces from the compliant law (Nf, dNq, dNqd (4, 8) written);
    MODE_BILATERAL: the normal forces are the constraints' multipliers; friction uses |lam|.
    W (8, 4) = dQ_friction / dN_k (thesis eq. 3.12). Geometric terms (dJ/dq, dn/dq) are left
    out of the Jacobians (the friction's turn with the runner's yaw about n is kept): they
    are small against the stiffness and damping terms, and only Newton's convergence rate
    depends on them.
    """
    for i in range(8):
        Q[i] = 0.0
        for j in range(8):
            dQq[i, j] = 0.0
            dQqd[i, j] = 0.0
    m, g = prm[Prm.MASS], prm[Prm.G]
    Q[2] -= m * g
    # drag at the centre of mass, air density exponential in its altitude
    cd = drag_factor_nb(q, prm)
    sp = np.sqrt(qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2])
    for i in range(3):
        Q[i] -= cd * sp * qd[i]
    if want_jac and sp > 0.0:
        for i in range(3):
            for j in range(3):
                dQqd[i, j] -= cd * qd[i] * qd[j] / sp
            dQqd[i, i] -= cd * sp
            dQq[i, 2] += prm[Prm.AIR_DECAY] * cd * sp * qd[i]
    # alpha: steering moment and frame torsion
    Q[7] += m_alpha - prm[Prm.FRAME_K] * q[7] - prm[Prm.FRAME_C] * qd[7]
    dQq[7, 7] -= prm[Prm.FRAME_K]
    dQqd[7, 7] -= prm[Prm.FRAME_C]
    # head steering moment about body z': Q_e = G_l(e)^T (0, 0, M_hs), linear in e
    for j in range(4):
        Q[3 + j] += gl[2, j] * m_hs
    if want_jac:
        # G_l row 2 = 2 (-e3, e2, -e1, e0): d/de
        dQq[3, 6] -= 2.0 * m_hs
        dQq[4, 5] += 2.0 * m_hs
        dQq[5, 4] -= 2.0 * m_hs
        dQq[6, 3] += 2.0 * m_hs
    gg = np.zeros((3, 4))
    if want_jac:
        g_global_nb(q[3:7], gg)
    f = np.zeros(3)
    wf = np.zeros(3)
    a3 = np.zeros((3, 3))
    nj = np.zeros(8)
    wn = np.zeros(3)
    thesis = prm[Prm.LAW] == LAW_THESIS
    for k in range(4):
        vlong, vlat = S[k, Sc.VLONG], S[k, Sc.VLAT]
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += Nn[k, i] * J[k, i, j]
            nj[j] = acc
        if mode == MODE_COMPLIANT:
            pen = -S[k, Sc.DIST]
            nk, dnp, dnr = normal_law_nb(
                pen,
                S[k, Sc.PEN_RATE],
                prm[Prm.CONTACT_K],
                prm[Prm.CONTACT_C],
                prm[Prm.PEN_RAMP],
                prm[Prm.FORCE_BLEND],
            )
            for j in range(8):
                dNq[k, j] = -dnp * nj[j]
                dNqd[k, j] = -dnr * nj[j]
        else:
            nk = abs(lam[k])
            for j in range(8):
                dNq[k, j] = 0.0
                dNqd[k, j] = 0.0
        Nf[k] = nk
        mu, mu_n, mu_v, cs, cs_n, bound = runner_law_nb(prm, k, nk, vlong, vlat)
        ve2 = prm[Prm.V_EPS] * prm[Prm.V_EPS]
        vs = np.sqrt(vlong * vlong + ve2)
        sg = vlong / vs
        dsg = ve2 / (vs * vs * vs)
        sat, dsat = saturate_nb(cs * S[k, Sc.DELTA], bound, SAT_BLEND * bound)
        # friction per unit normal force (direction of W's column)
        for i in range(3):
            wf[i] = -mu * sg * T[k, i] - sat * L[k, i]
            f[i] = wf[i] * nk
        # W's column: d(friction)/dN, the law's load dependence included
        if thesis:
            for i in range(3):
                wn[i] = wf[i]
        else:
            lat_n = sat + dsat * cs_n * S[k, Sc.DELTA]
            for i in range(3):
                wn[i] = -(mu + mu_n) * sg * T[k, i] - lat_n * L[k, i]
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += J[k, i, j] * wn[i]
            W[j, k] = acc
        if mode == MODE_COMPLIANT:
            for i in range(3):
                f[i] += nk * Nn[k, i]
        _add_jt_f(J, k, f, Q)
        if not want_jac:
            continue
        if mode == MODE_COMPLIANT:
            # (J^T (n + wf)) (x) dN/dq and dN/dqd
            for r in range(8):
                col = W[r, k] + nj[r]
                for j in range(8):
                    dQq[r, j] += col * dNq[k, j]
                    dQqd[r, j] += col * dNqd[k, j]
        # yaw of the runner direction about n (body rotation, toe): t -> t + phi l,
        # l -> l - phi t, delta -> delta - phi; dphi/dq = (0, n^T G(e), +-toe)
        for i in range(3):
            f[i] = nk * (
                -mu * sg * L[k, i] + sat * T[k, i] + dsat * cs * L[k, i] - mu * dsg * vlat * T[k, i]
            )
        for r in range(8):
            acc = 0.0
            for i in range(3):
                acc += J[k, i, r] * f[i]
            for j in range(4):
                dphi = Nn[k, 0] * gg[0, j] + Nn[k, 1] * gg[1, j] + Nn[k, 2] * gg[2, j]
                dQq[r, 3 + j] += acc * dphi
            dtoe = prm[Prm.TOE] * (1.0 - prm[Prm.TOE_FROM_INPUT])
            dQq[r, 7] += acc * (dtoe if k < 2 else -dtoe)
        # velocity dependence of the friction directions: d delta/dv and d sg/dv
        v2 = vlong * vlong + vlat * vlat + 1e-12
        for i in range(3):
            dd_i = (vlong * L[k, i] - vlat * T[k, i]) / v2
            for m2 in range(3):
                a3[m2, i] = -nk * (mu * dsg * T[k, m2] * T[k, i] + dsat * cs * L[k, m2] * dd_i)
        if mu_v != 0.0:  # the law's speed dependence of mu (along the runner)
            for i in range(3):
                for m2 in range(3):
                    a3[m2, i] -= nk * mu_v * sg * T[k, m2] * T[k, i]
        _add_jt_a_j(J, k, a3, dQqd)


@njit(cache=True)
def body_forces_nb(prm, BV, BN, BJ, BS, Q, dQq, dQqd, want_jac):
    """Add the body contact points' normal and friction forces to Q (8,) and their main-term
    Jacobians to dQ/dq, dQ/dqd (8, 8); BS[:, Bs.FORCE] gets the normal forces, N."""
    kb, cb, mu = prm[Prm.BUMPER_K], prm[Prm.BUMPER_C], prm[Prm.MU_BODY]
    ve2 = prm[Prm.V_EPS] * prm[Prm.V_EPS]
    f = np.zeros(3)
    vt = np.zeros(3)
    a3 = np.zeros((3, 3))
    nj = np.zeros(8)
    for k in range(N_BODY):
        if BS[k, Bs.BEYOND] > 0.5:
            BS[k, Bs.FORCE] = 0.0
            continue
        nk, dnp, dnr = normal_law_nb(
            -BS[k, Bs.DIST], BS[k, Bs.PEN_RATE], kb, cb, prm[Prm.PEN_RAMP], prm[Prm.FORCE_BLEND]
        )
        BS[k, Bs.FORCE] = nk
        if nk <= 0.0 and dnp == 0.0 and dnr == 0.0:
            continue
        vn = 0.0
        for i in range(3):
            vn += BV[k, i] * BN[k, i]
        vt2 = 0.0
        for i in range(3):
            vt[i] = BV[k, i] - vn * BN[k, i]
            vt2 += vt[i] * vt[i]
        vs = np.sqrt(vt2 + ve2)
        # force per unit normal force: n - mu v_t / vs
        for i in range(3):
            f[i] = BN[k, i] - mu * vt[i] / vs
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += BJ[k, i, j] * f[i] * nk
            Q[j] += acc
        if not want_jac:
            continue
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += BN[k, i] * BJ[k, i, j]
            nj[j] = acc
        # dN/dq = -dN/dpen n^T J (pen = -gap), dN/dqd = -dN/dpen_rate n^T J
        for r in range(8):
            col = 0.0
            for i in range(3):
                col += BJ[k, i, r] * f[i]
            for j in range(8):
                dQq[r, j] -= col * dnp * nj[j]
                dQqd[r, j] -= col * dnr * nj[j]
        # friction direction: d(v_t / vs)/dv = (P - v_t v_t^T / vs^2) / vs, P = I - n n^T
        for i in range(3):
            for m2 in range(3):
                pij = (1.0 if i == m2 else 0.0) - BN[k, i] * BN[k, m2]
                a3[i, m2] = -mu * nk * (pij - vt[i] * vt[m2] / (vs * vs)) / vs
        _add_jt_a_j(BJ, k, a3, dQqd)


@njit(cache=True)
def power_channels_nb(q, qd, prm, m_alpha, m_hs, mode, S, Nf, BV, BN, BS, out):
    """Power of every non-conservative force at (q, qd), W, into out (N_POWER,).

    Uses the last evaluation's contact scalars S, runner normal forces Nf and body-point
    buffers. Each force's power is its force times the velocity of its point (Q . qd):
    drag rho(z) C_D A |v|^3 / 2; runner Coulomb mu N sg(v_long) v_long; cornering
    sat(C_s delta) N v_lat (front and rear ends; mu and C_s by ``runner_law_nb``); body-point
    Coulomb mu_b N |v_t|^2 / |v_t|_eps;
    the damping part of every compliant normal force (N - smax(k pen)) pen_rate (the spring
    part is the potential in energy_nb); frame damping c alpha_dot^2; and the athlete's input
    M_alpha alpha_dot + M_HS w_z' (energy put in, either sign).
    """
    for i in range(N_POWER):
        out[i] = 0.0
    sp = np.sqrt(qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2])
    out[Pw.DRAG] = drag_factor_nb(q, prm) * sp * sp * sp
    ve2 = prm[Prm.V_EPS] * prm[Prm.V_EPS]
    kn, blend = prm[Prm.CONTACT_K], prm[Prm.FORCE_BLEND]
    for k in range(4):
        vlong, vlat, nk = S[k, Sc.VLONG], S[k, Sc.VLAT], Nf[k]
        mu, _, _, cs, _, bound = runner_law_nb(prm, k, nk, vlong, vlat)
        out[Pw.RUNNER_FRICTION] += mu * nk * vlong * vlong / np.sqrt(vlong * vlong + ve2)
        sat, _ = saturate_nb(cs * S[k, Sc.DELTA], bound, SAT_BLEND * bound)
        out[Pw.CORNERING_FRONT if k < 2 else Pw.CORNERING_REAR] += sat * nk * vlat
        if mode == MODE_COMPLIANT:
            spring, _ = smooth_max0_nb(kn * -S[k, Sc.DIST], blend)
            out[Pw.DAMPING_RUNNERS] += (nk - spring) * S[k, Sc.PEN_RATE]
    kb = prm[Prm.BUMPER_K]
    if kb > 0.0:
        for k in range(N_BODY):
            nk = BS[k, Bs.FORCE]
            if BS[k, Bs.BEYOND] > 0.5 or nk <= 0.0:
                continue
            vn = 0.0
            for i in range(3):
                vn += BV[k, i] * BN[k, i]
            vt2 = 0.0
            for i in range(3):
                vt2 += (BV[k, i] - vn * BN[k, i]) ** 2
            out[Pw.BODY_FRICTION] += prm[Prm.MU_BODY] * nk * vt2 / np.sqrt(vt2 + ve2)
            spring, _ = smooth_max0_nb(kb * -BS[k, Bs.DIST], blend)
            out[Pw.DAMPING_BODY] += (nk - spring) * BS[k, Bs.PEN_RATE]
    out[Pw.FRAME_DAMPING] = prm[Prm.FRAME_C] * qd[7] * qd[7]
    gl = np.zeros((3, 4))
    g_local_nb(q[3:7], gl)
    wz = gl[2, 0] * qd[3] + gl[2, 1] * qd[4] + gl[2, 2] * qd[5] + gl[2, 3] * qd[6]
    out[Pw.INPUT] = m_alpha * qd[7] + m_hs * wz


@njit(cache=True)
def energy_nb(q, qd, prm, S, mode, BS):
    """Total energy, J: kinetic (translation, rotation, alpha), gravity (z = 0), frame spring
    and the potential of the spring part of the normal law of the compliant runner contacts
    and of the body contact points."""
    gl = np.zeros((3, 4))
    g_local_nb(q[3:7], gl)
    e = 0.5 * prm[Prm.MASS] * (qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2])
    inertia = (prm[Prm.IXX], prm[Prm.IYY], prm[Prm.IZZ])
    for i in range(3):
        w = 0.0
        for j in range(4):
            w += gl[i, j] * qd[3 + j]
        e += 0.5 * inertia[i] * w * w
    e += 0.5 * prm[Prm.I_ALPHA] * qd[7] * qd[7] + prm[Prm.MASS] * prm[Prm.G] * q[2]
    e += 0.5 * prm[Prm.FRAME_K] * q[7] * q[7]
    if mode == MODE_COMPLIANT:
        kn = prm[Prm.CONTACT_K]
        for k in range(4):
            e += smooth_max0_integral_nb(kn * -S[k, Sc.DIST], prm[Prm.FORCE_BLEND]) / kn
    kb = prm[Prm.BUMPER_K]
    if kb > 0.0:
        for k in range(N_BODY):
            if BS[k, Bs.BEYOND] < 0.5:
                e += smooth_max0_integral_nb(kb * -BS[k, Bs.DIST], prm[Prm.FORCE_BLEND]) / kb
    return e
