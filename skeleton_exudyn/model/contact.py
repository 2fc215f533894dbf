"""Contact kinematics of the sled model: runner ends and body points on the track surface.

Contacts k = 0..3 are 1 left-front, 2 right-front, 3 left-rear, 4 right-rear, at body
positions

    b_k(alpha) = (sx_k a cos(alpha/2), sy_k b, -c + sz_k a sin(alpha/2)),
    sx = (+, +, -, -), sy = (+, -, +, -), sz = (+, -, -, +),

so a positive alpha lifts contacts 1 and 4 and presses 2 and 3 (Fig. 3.4).

Per contact, the track surface's closest point c_k with normal n_k (out of the ice) gives the
gap C_k = (p_k - c_k) . n_k and its exact gradient C_q = n_k^T J_k with J_k = dp_k/dq (3, 8)
(rotation part -R b~ G_local, zero along e). The runner direction t_k is body x' turned by
the effective steer psi_k and projected on the tangent plane, l_k = n_k x t_k.

Body contact (extension, off in ``SledParams.thesis()``): four rigid points of the sled
body, (+-bumper_x, +-bumper_y, bumper_z) in frame B (sx, sy as above), where the frame's
side bumpers and the athlete touch a wall.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from skeleton_exudyn.model.kinematics import g_local_nb, rotation_nb
from skeleton_exudyn.model.layout import N_BODY, Bs, Prm, Sc, body_views, common_views, runner_views
from skeleton_exudyn.model.surface_access import surface_query_nb
from track_builder.surface import OUT_BEYOND, OUT_NORMAL, OUT_POINT, OUT_S, OUT_U, OUT_W

SX = np.array([1.0, 1.0, -1.0, -1.0])
SY = np.array([1.0, -1.0, 1.0, -1.0])
SZ = np.array([1.0, -1.0, -1.0, 1.0])

BODY_SKIP_GAP = 0.01  # m: a body point this far off the ice (by the last query, less the
# distance moved since: the distance to a surface changes by at most the distance moved) has
# no contact force, so its surface query is skipped


@njit(cache=True)
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True)
def _body_rate(gl, qd, wb):
    """Angular velocity in frame B, w_B = G_local e_dot (rad/s), into wb (3,)."""
    for i in range(3):
        acc = 0.0
        for j in range(4):
            acc += gl[i, j] * qd[3 + j]
        wb[i] = acc


@njit(cache=True)
def _point_kinematics(q, qd, rot, gl, wb, bk, dbk, tmp, mt, p, v, jac):
    """Position p, velocity v and Jacobian jac = dp/dq (3, 8) of the body point b (frame B).

    p = r + R b; v = r_dot + R (w_B x b + b' alpha_dot); jac = [I3, -R b~ G_l, R b'] with
    dbk = b' = db/dalpha (zero for points that do not move with alpha). tmp, mt: buffers.
    """
    _cross(wb, bk, tmp)
    for i in range(3):
        tmp[i] += dbk[i] * qd[7]
    for i in range(3):
        pi = q[i]
        vi = qd[i]
        for j in range(3):
            pi += rot[i, j] * bk[j]
            vi += rot[i, j] * tmp[j]
        p[i] = pi
        v[i] = vi
    # b~ G_l: rows (b~)_i . G_l columns; b~ = [[0,-b2,b1],[b2,0,-b0],[-b1,b0,0]]
    for j in range(4):
        mt[0, j] = -bk[2] * gl[1, j] + bk[1] * gl[2, j]
        mt[1, j] = bk[2] * gl[0, j] - bk[0] * gl[2, j]
        mt[2, j] = -bk[1] * gl[0, j] + bk[0] * gl[1, j]
    for i in range(3):
        for j in range(8):
            jac[i, j] = 0.0
        jac[i, i] = 1.0
        for j in range(4):
            acc = 0.0
            for m in range(3):
                acc += rot[i, m] * mt[m, j]
            jac[i, 3 + j] = -acc
        acc = 0.0
        for m in range(3):
            acc += rot[i, m] * dbk[m]
        jac[i, 7] = acc


@njit(cache=True)
def contact_kinematics_nb(sarr, marr, smode, q, qd, work):
    """Positions, velocities, Jacobians and surface frames of the four runner ends.

    The surface query is ``surface_query_nb(sarr, marr, smode, ...)``; warm (4, 2) holds the
    (s, w) start of each contact and is updated. Outputs (4, ...): P, V points/velocities
    (m, m/s), Nn normals, Cc closest points, T, L runner and lateral directions in the tangent
    plane, J (4, 3, 8) = dp/dq, S scalars (see S_* layout), Cq (4, 8) = n^T J: views of
    the work buffer (Wk layout).
    """
    prm, warm, rot, gl, qout = common_views(work)
    P, V, Nn, Cc, T, L, J, S, Cq = runner_views(work)
    e = q[3:7]
    rotation_nb(e, rot)
    g_local_nb(e, gl)
    a, b, c, toe = prm[Prm.A], prm[Prm.B], prm[Prm.C], prm[Prm.TOE]
    alpha = q[7]
    ca, sa = np.cos(0.5 * alpha), np.sin(0.5 * alpha)
    wb = np.zeros(3)
    _body_rate(gl, qd, wb)
    bk = np.zeros(3)
    dbk = np.zeros(3)
    tmp = np.zeros(3)
    mt = np.zeros((3, 4))
    for k in range(4):
        sx, sy, sz = SX[k], SY[k], SZ[k]
        bk[0] = sx * a * ca
        bk[1] = sy * b
        bk[2] = -c + sz * a * sa
        dbk[0] = -0.5 * sx * a * sa
        dbk[1] = 0.0
        dbk[2] = 0.5 * sz * a * ca
        _point_kinematics(q, qd, rot, gl, wb, bk, dbk, tmp, mt, P[k], V[k], J[k])
        it = surface_query_nb(
            sarr, marr, smode, P[k, 0], P[k, 1], P[k, 2], warm[k, 0], warm[k, 1], qout
        )
        dist = 0.0
        for i in range(3):
            Cc[k, i] = qout[OUT_POINT + i]
            Nn[k, i] = qout[OUT_NORMAL + i]
        for i in range(3):
            dist += (P[k, i] - Cc[k, i]) * Nn[k, i]
        warm[k, 0] = qout[OUT_S]
        warm[k, 1] = qout[OUT_W]
        # runner direction: body x' turned by psi about z', projected on the tangent plane
        # effective steer: toe times the twist, passive (alpha) and/or the input's static
        # twist M_alpha / k_frame (Prm.STEER, set per evaluation), shares 1 - f and f
        f_in = prm[Prm.TOE_FROM_INPUT]
        twist = (1.0 - f_in) * alpha + f_in * prm[Prm.STEER]
        psi = toe * twist if k < 2 else -toe * twist
        cp, sp = np.cos(psi), np.sin(psi)
        dn = 0.0
        for i in range(3):
            tmp[i] = rot[i, 0] * cp + rot[i, 1] * sp
            dn += tmp[i] * Nn[k, i]
        nt = 0.0
        for i in range(3):
            tmp[i] -= dn * Nn[k, i]
            nt += tmp[i] * tmp[i]
        nt = np.sqrt(nt)
        for i in range(3):
            T[k, i] = tmp[i] / nt
        L[k, 0] = Nn[k, 1] * T[k, 2] - Nn[k, 2] * T[k, 1]
        L[k, 1] = Nn[k, 2] * T[k, 0] - Nn[k, 0] * T[k, 2]
        L[k, 2] = Nn[k, 0] * T[k, 1] - Nn[k, 1] * T[k, 0]
        vlong = 0.0
        vlat = 0.0
        vn = 0.0
        for i in range(3):
            vlong += V[k, i] * T[k, i]
            vlat += V[k, i] * L[k, i]
            vn += V[k, i] * Nn[k, i]
        S[k, Sc.DIST] = dist
        S[k, Sc.S] = qout[OUT_S]
        S[k, Sc.W] = qout[OUT_W]
        S[k, Sc.U] = qout[OUT_U]
        S[k, Sc.BEYOND] = qout[OUT_BEYOND]
        S[k, Sc.DELTA] = np.arctan2(vlat, vlong)
        S[k, Sc.VLONG] = vlong
        S[k, Sc.VLAT] = vlat
        S[k, Sc.ITER] = it
        S[k, Sc.PEN_RATE] = -vn
        for j in range(8):
            Cq[k, j] = Nn[k, 0] * J[k, 0, j] + Nn[k, 1] * J[k, 1, j] + Nn[k, 2] * J[k, 2, j]


@njit(cache=True)
def body_kinematics_nb(sarr, marr, smode, q, qd, work):
    """Positions BP, velocities BV, surface normals BN, Jacobians BJ (4, 3, 8) and the BS
    scalars of the four body contact points; warm rows 4..7 are their (s, w) starts.

    bref (4, 4): position and gap of each point at its last query. A point whose last gap,
    less the distance it moved since, exceeds BODY_SKIP_GAP is not queried (it is off the
    ice: no force); its gap is that lower bound and its next query starts from the runner
    end on the same side. Returns the number of queries skipped. Arrays: views of the work
    buffer (Wk layout); rot and gl from the runner kinematics of the same q.
    """
    prm, warm, rot, gl, qout = common_views(work)
    BP, BV, BN, BJ, BS, bref = body_views(work)
    wb = np.zeros(3)
    _body_rate(gl, qd, wb)
    bk = np.zeros(3)
    zero3 = np.zeros(3)  # body points do not move with alpha
    tmp = np.zeros(3)
    mt = np.zeros((3, 4))
    skipped = 0
    for k in range(N_BODY):
        bk[0] = SX[k] * prm[Prm.BUMPER_X]
        bk[1] = SY[k] * prm[Prm.BUMPER_Y]
        bk[2] = prm[Prm.BUMPER_Z]
        _point_kinematics(q, qd, rot, gl, wb, bk, zero3, tmp, mt, BP[k], BV[k], BJ[k])
        moved = 0.0
        for i in range(3):
            moved += (BP[k, i] - bref[k, i]) ** 2
        bound = bref[k, 3] - np.sqrt(moved)
        if bound > BODY_SKIP_GAP:
            BS[k, Bs.DIST] = bound
            BS[k, Bs.PEN_RATE] = 0.0
            BS[k, Bs.BEYOND] = 0.0
            BS[k, Bs.ITER] = 0.0
            warm[4 + k, 0] = warm[k, 0]
            warm[4 + k, 1] = warm[k, 1] + SY[k] * (prm[Prm.BUMPER_Y] - prm[Prm.B])
            skipped += 1
            continue
        it = surface_query_nb(
            sarr, marr, smode, BP[k, 0], BP[k, 1], BP[k, 2], warm[4 + k, 0], warm[4 + k, 1], qout
        )
        warm[4 + k, 0] = qout[OUT_S]
        warm[4 + k, 1] = qout[OUT_W]
        dist = 0.0
        vn = 0.0
        for i in range(3):
            BN[k, i] = qout[OUT_NORMAL + i]
            dist += (BP[k, i] - qout[OUT_POINT + i]) * qout[OUT_NORMAL + i]
            vn += BV[k, i] * qout[OUT_NORMAL + i]
        BS[k, Bs.DIST] = dist
        BS[k, Bs.PEN_RATE] = -vn
        BS[k, Bs.BEYOND] = qout[OUT_BEYOND]
        BS[k, Bs.ITER] = it
        for i in range(3):
            bref[k, i] = BP[k, i]
        # a point past the wall top or whose query failed is queried again next time
        bref[k, 3] = dist if (qout[OUT_BEYOND] < 0.5 and it >= 0) else -1.0
    return skipped
