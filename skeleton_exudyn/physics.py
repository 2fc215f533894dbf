"""The sled model (thesis chapter 3): the one source of truth both solvers call.

Coordinates ``q = (x, y, z, e0, e1, e2, e3, alpha)`` (8,): centre of mass in N (m), Euler
parameters B -> N (scalar first) and the runner angle alpha (rad). Contacts k = 0..3 are
1 left-front, 2 right-front, 3 left-rear, 4 right-rear, at body positions

    b_k(alpha) = (sx_k a cos(alpha/2), sy_k b, -c + sz_k a sin(alpha/2)),
    sx = (+, +, -, -), sy = (+, -, +, -), sz = (+, -, -, +),

so a positive alpha lifts contacts 1 and 4 and presses 2 and 3 (Fig. 3.4).

Per contact, the track surface's closest point c_k with normal n_k (out of the ice) gives the
gap C_k = (p_k - c_k) . n_k and its exact gradient C_q = n_k^T J_k with J_k = dp_k/dq (3, 8)
(rotation part -R b~ G_local, zero along e). Two contact formulations share this geometry:

- ``bilateral`` (thesis): C_k = 0 is a constraint, the normal force is its multiplier;
- ``compliant``: N_k = smax(k_n pen + c_n r(pen) pen_rate), pen = -C_k, one-sided and C1.

Friction per contact (normal force N_k: compliant N, bilateral |lambda_k|, thesis sign rule):
longitudinal -mu_k N_k sg(v_long) t_k and lateral -sat(C_s,k delta_k) N_k l_k with the runner
direction t_k (body x' turned by the effective steer psi_k, projected on the tangent plane),
l_k = n_k x t_k and delta_k = atan2(v_lat, v_long). sg is a smooth sign (|v_long| >> 5 cm/s
gives 1, so a sled that stops does not get pushed backwards). Drag at the centre of mass,
gravity, M_alpha on alpha, M_HS about body z' and the frame torsion on alpha complete Q.

Body contact (extension, off in ``SledParams.thesis()``): four rigid points of the sled
body, (+-bumper_x, +-bumper_y, bumper_z) in frame B (sx, sy as above), where the frame's
side bumpers and the athlete touch a wall. Each is one-sided and compliant in either
runner formulation: the same closest-point query and normal law (bumper stiffness and
damping), Coulomb friction -mu_body N v_t / sqrt(|v_t|^2 + V_EPS^2) against the sliding
velocity v_t in the tangent plane.

Units SI throughout; angles in rad.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from numba import njit

from track_builder.surface import OUT_DIST

from .errors import LeftTrack, NonFiniteState
from .kinematics import g_global_nb, g_local_nb, rotation_nb
from .params import G, SledParams

NQ = 8
SX = np.array([1.0, 1.0, -1.0, -1.0])
SY = np.array([1.0, -1.0, 1.0, -1.0])
SZ = np.array([1.0, -1.0, -1.0, 1.0])

PEN_RAMP = 5.0e-4   # m: contact damping ramps in over the first 0.5 mm of penetration
FORCE_BLEND = 20.0  # N: half width of the quadratic blend of the normal-force smooth max
V_EPS = 0.05        # m/s: speed scale of the smooth sign of the longitudinal friction
SAT_BLEND = 0.1     # fraction of the lateral saturation bound used for its C1 blend

# parameter vector layout of the kernels
(P_M, P_G, P_IXX, P_IYY, P_IZZ, P_IA, P_A, P_B, P_C, P_MUF, P_MUR, P_CSF, P_CSR, P_SAT,
 P_DRAG, P_KF, P_CF, P_TOE, P_KN, P_CN, P_RAMP, P_BLEND, P_VEPS, P_BX, P_BY, P_BZ, P_BK, P_BC,
 P_BMU, P_TOEIN, P_STEER) = range(31)
N_PRM = 31

# per-contact scalar layout (S array, (4, N_SC))
(S_DIST, S_S, S_W, S_U, S_BEYOND, S_DELTA, S_VLONG, S_VLAT, S_ITER, S_PEN_RATE) = range(10)
N_SC = 10

# per-body-point scalar layout (BS array, (4, N_BS)): gap (m), penetration rate (m/s),
# normal force (N), clamped at the wall top (1/0), query iterations
(B_DIST, B_PEN_RATE, B_FORCE, B_BEYOND, B_ITER) = range(5)
N_BS = 5
N_BODY = 4  # body contact points: left-front, right-front, left-rear, right-rear

MODE_COMPLIANT, MODE_BILATERAL = 0, 1

# layout of the flat work buffer of the fused kernel (offsets in float64)
_SIZES = (("ROT", 9), ("GL", 12), ("P", 12), ("V", 12), ("N", 12), ("C", 12), ("T", 12),
          ("L", 12), ("J", 96), ("S", 4 * N_SC), ("QOUT", 20), ("Q", 8), ("DQQ", 64),
          ("DQQD", 64), ("NF", 4), ("DNQ", 32), ("DNQD", 32), ("W", 32), ("CQ", 32),
          ("BP", 12), ("BV", 12), ("BN", 12), ("BJ", 96), ("BS", 4 * N_BS))
_OFF = {}
_o = 0
for _name, _n in _SIZES:
    _OFF[_name] = _o
    _o += _n
WORK_SIZE = _o
(O_ROT, O_GL, O_P, O_V, O_N, O_C, O_T, O_L, O_J, O_S, O_QOUT, O_Q, O_DQQ, O_DQQD, O_NF, O_DNQ,
 O_DNQD, O_W, O_CQ, O_BP, O_BV, O_BN, O_BJ, O_BS) = (_OFF[name] for name, _ in _SIZES)


# ---------------------------------------------------------------- scalar laws (C1)

@njit(cache=True)
def smooth_max0_nb(x: float, eps: float) -> tuple[float, float]:
    """max(0, x) with a quadratic blend over |x| < eps: value and derivative."""
    if x <= -eps:
        return 0.0, 0.0
    if x >= eps:
        return x, 1.0
    return (x + eps) * (x + eps) / (4.0 * eps), (x + eps) / (2.0 * eps)


@njit(cache=True)
def smooth_max0_integral_nb(x: float, eps: float) -> float:
    """Integral of smooth_max0 from -inf to x (potential of the spring part)."""
    if x <= -eps:
        return 0.0
    if x < eps:
        return (x + eps) ** 3 / (12.0 * eps)
    return 2.0 * eps * eps / 3.0 + 0.5 * (x * x - eps * eps)


@njit(cache=True)
def damping_ramp_nb(pen: float, width: float) -> tuple[float, float]:
    """Damping weight r(pen) rising 0 -> 1 over pen in [0, width] (smoothstep), and r'."""
    if pen <= 0.0:
        return 0.0, 0.0
    if pen >= width:
        return 1.0, 0.0
    f = pen / width
    return f * f * (3.0 - 2.0 * f), 6.0 * f * (1.0 - f) / width


@njit(cache=True)
def saturate_nb(x: float, bound: float, blend: float) -> tuple[float, float]:
    """x limited to |x| <= bound, C1 (quadratic blend over bound -+ blend): value, slope."""
    ax = abs(x)
    sg = 1.0 if x >= 0.0 else -1.0
    lo = bound - blend
    if ax <= lo:
        return x, 1.0
    if ax >= bound + blend:
        return sg * bound, 0.0
    d = ax - lo
    return sg * (ax - d * d / (4.0 * blend)), 1.0 - d / (2.0 * blend)


@njit(cache=True)
def normal_law_nb(pen: float, pen_rate: float, kn: float, cn: float, ramp: float,
                  blend: float) -> tuple[float, float, float]:
    """Compliant normal force N (N) and its partials dN/dpen, dN/dpen_rate."""
    r, dr = damping_ramp_nb(pen, ramp)
    x = kn * pen + cn * r * pen_rate
    n, dn = smooth_max0_nb(x, blend)
    return n, dn * (kn + cn * dr * pen_rate), dn * cn * r


# ---------------------------------------------------------------- contact kinematics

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


_KERNELS: dict = {}


def kinematics_kernel(query):
    """The fused kinematics + forces kernel compiled for one surface query kernel.

    The query is bound at compile time (passed as an argument, numba would type it again on
    every call, about 7 us). One kernel per query function, built once per process.
    """
    kern = _KERNELS.get(query)
    if kern is None:
        kern = _KERNELS[query] = _kinematics_factory(query)
    return kern


def _kinematics_factory(query):
    @njit(cache=True)
    def contact_kinematics_nb(arrays, q, qd, prm, warm, rot, gl, P, V, Nn, Cc, T, L, J, S, qout,
                              Cq):
        """Positions, velocities, Jacobians and surface frames of the four runner ends.

        query(arrays, x0, x1, x2, s0, w0, out) -> int is the surface's closest-point kernel;
        warm (4, 2) holds the (s, w) start of each contact and is updated. Outputs (4, ...):
        P, V points/velocities (m, m/s), Nn normals, Cc closest points, T, L runner and lateral
        directions in the tangent plane, J (4, 3, 8) = dp/dq, S scalars (see S_* layout).
        """
        e = q[3:7]
        rotation_nb(e, rot)
        g_local_nb(e, gl)
        a, b, c, toe = prm[P_A], prm[P_B], prm[P_C], prm[P_TOE]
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
            it = query(arrays, P[k, 0], P[k, 1], P[k, 2], warm[k, 0], warm[k, 1], qout)
            dist = 0.0
            for i in range(3):
                Cc[k, i] = qout[i]
                Nn[k, i] = qout[3 + i]
            for i in range(3):
                dist += (P[k, i] - Cc[k, i]) * Nn[k, i]
            warm[k, 0] = qout[12]
            warm[k, 1] = qout[13]
            # runner direction: body x' turned by psi about z', projected on the tangent plane
            # effective steer: toe times the twist, passive (alpha) and/or the input's static
            # twist M_alpha / k_frame (P_STEER, set per evaluation), shares 1 - f and f
            twist = (1.0 - prm[P_TOEIN]) * alpha + prm[P_TOEIN] * prm[P_STEER]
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
            S[k, S_DIST] = dist
            S[k, S_S] = qout[12]
            S[k, S_W] = qout[13]
            S[k, S_U] = qout[14]
            S[k, S_BEYOND] = qout[16]
            S[k, S_DELTA] = np.arctan2(vlat, vlong)
            S[k, S_VLONG] = vlong
            S[k, S_VLAT] = vlat
            S[k, S_ITER] = it
            S[k, S_PEN_RATE] = -vn
            for j in range(8):
                Cq[k, j] = Nn[k, 0] * J[k, 0, j] + Nn[k, 1] * J[k, 1, j] + Nn[k, 2] * J[k, 2, j]

    @njit(cache=True)
    def body_kinematics_nb(arrays, q, qd, prm, warm, rot, gl, BP, BV, BN, BJ, BS, qout):
        """Positions BP, velocities BV, surface normals BN, Jacobians BJ (4, 3, 8) and the
        BS scalars of the four body contact points; warm rows 4..7 are their (s, w) starts."""
        wb = np.zeros(3)
        _body_rate(gl, qd, wb)
        bk = np.zeros(3)
        zero3 = np.zeros(3)  # body points do not move with alpha
        tmp = np.zeros(3)
        mt = np.zeros((3, 4))
        for k in range(N_BODY):
            bk[0] = SX[k] * prm[P_BX]
            bk[1] = SY[k] * prm[P_BY]
            bk[2] = prm[P_BZ]
            _point_kinematics(q, qd, rot, gl, wb, bk, zero3, tmp, mt, BP[k], BV[k], BJ[k])
            it = query(arrays, BP[k, 0], BP[k, 1], BP[k, 2], warm[4 + k, 0], warm[4 + k, 1],
                       qout)
            warm[4 + k, 0] = qout[12]
            warm[4 + k, 1] = qout[13]
            dist = 0.0
            vn = 0.0
            for i in range(3):
                BN[k, i] = qout[3 + i]
                dist += (BP[k, i] - qout[i]) * qout[3 + i]
                vn += BV[k, i] * qout[3 + i]
            BS[k, B_DIST] = dist
            BS[k, B_PEN_RATE] = -vn
            BS[k, B_BEYOND] = qout[16]
            BS[k, B_ITER] = it

    @njit(cache=True)
    def evaluate_fused_nb(arrays, q, qd, prm, ctl, lam, work, warm):
        """One call for the hot path: ctl = (m_alpha, m_hs, mode, want_jac, do_kin,
        do_forces); every output lands in views of the flat ``work`` buffer (WORK_* layout),
        so the Python side passes 8 arguments instead of 30."""
        rot = work[O_ROT:O_ROT + 9].reshape((3, 3))
        gl = work[O_GL:O_GL + 12].reshape((3, 4))
        P = work[O_P:O_P + 12].reshape((4, 3))
        V = work[O_V:O_V + 12].reshape((4, 3))
        Nn = work[O_N:O_N + 12].reshape((4, 3))
        Cc = work[O_C:O_C + 12].reshape((4, 3))
        T = work[O_T:O_T + 12].reshape((4, 3))
        L = work[O_L:O_L + 12].reshape((4, 3))
        J = work[O_J:O_J + 96].reshape((4, 3, 8))
        S = work[O_S:O_S + 4 * N_SC].reshape((4, N_SC))
        qout = work[O_QOUT:O_QOUT + 20]
        BV = work[O_BV:O_BV + 12].reshape((4, 3))
        BN = work[O_BN:O_BN + 12].reshape((4, 3))
        BJ = work[O_BJ:O_BJ + 96].reshape((4, 3, 8))
        BS = work[O_BS:O_BS + 4 * N_BS].reshape((4, N_BS))
        body = prm[P_BK] > 0.0
        if ctl[4] > 0.5:
            contact_kinematics_nb(arrays, q, qd, prm, warm, rot, gl, P, V, Nn, Cc, T, L, J, S,
                                  qout, work[O_CQ:O_CQ + 32].reshape((4, 8)))
            if body:
                body_kinematics_nb(arrays, q, qd, prm, warm, rot, gl,
                                   work[O_BP:O_BP + 12].reshape((4, 3)), BV, BN, BJ, BS, qout)
        if ctl[5] > 0.5:
            forces_nb(q, qd, prm, ctl[0], ctl[1], lam, int(ctl[2]), rot, gl, V, Nn, T, L, J, S,
                      work[O_Q:O_Q + 8], work[O_DQQ:O_DQQ + 64].reshape((8, 8)),
                      work[O_DQQD:O_DQQD + 64].reshape((8, 8)), work[O_NF:O_NF + 4],
                      work[O_DNQ:O_DNQ + 32].reshape((4, 8)),
                      work[O_DNQD:O_DNQD + 32].reshape((4, 8)),
                      work[O_W:O_W + 32].reshape((8, 4)), ctl[3] > 0.5)
            if body:
                body_forces_nb(prm, BV, BN, BJ, BS, work[O_Q:O_Q + 8],
                               work[O_DQQ:O_DQQ + 64].reshape((8, 8)),
                               work[O_DQQD:O_DQQD + 64].reshape((8, 8)), ctl[3] > 0.5)

    return evaluate_fused_nb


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
def forces_nb(q, qd, prm, m_alpha, m_hs, lam, mode, rot, gl, V, Nn, T, L, J, S,
              Q, dQq, dQqd, Nf, dNq, dNqd, W, want_jac):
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
    m, g = prm[P_M], prm[P_G]
    Q[2] -= m * g
    # drag at the centre of mass
    cd = prm[P_DRAG]
    sp = np.sqrt(qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2])
    for i in range(3):
        Q[i] -= cd * sp * qd[i]
    if want_jac and sp > 0.0:
        for i in range(3):
            for j in range(3):
                dQqd[i, j] -= cd * qd[i] * qd[j] / sp
            dQqd[i, i] -= cd * sp
    # alpha: steering moment and frame torsion
    Q[7] += m_alpha - prm[P_KF] * q[7] - prm[P_CF] * qd[7]
    dQq[7, 7] -= prm[P_KF]
    dQqd[7, 7] -= prm[P_CF]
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
    for k in range(4):
        mu = prm[P_MUF] if k < 2 else prm[P_MUR]
        cs = prm[P_CSF] if k < 2 else prm[P_CSR]
        vlong, vlat = S[k, S_VLONG], S[k, S_VLAT]
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += Nn[k, i] * J[k, i, j]
            nj[j] = acc
        if mode == MODE_COMPLIANT:
            pen = -S[k, S_DIST]
            nk, dnp, dnr = normal_law_nb(pen, S[k, S_PEN_RATE], prm[P_KN], prm[P_CN],
                                         prm[P_RAMP], prm[P_BLEND])
            for j in range(8):
                dNq[k, j] = -dnp * nj[j]
                dNqd[k, j] = -dnr * nj[j]
        else:
            nk = abs(lam[k])
            for j in range(8):
                dNq[k, j] = 0.0
                dNqd[k, j] = 0.0
        Nf[k] = nk
        ve2 = prm[P_VEPS] * prm[P_VEPS]
        vs = np.sqrt(vlong * vlong + ve2)
        sg = vlong / vs
        dsg = ve2 / (vs * vs * vs)
        sat, dsat = saturate_nb(cs * S[k, S_DELTA], prm[P_SAT], SAT_BLEND * prm[P_SAT])
        # friction per unit normal force (direction of W's column)
        for i in range(3):
            wf[i] = -mu * sg * T[k, i] - sat * L[k, i]
            f[i] = wf[i] * nk
        for j in range(8):
            acc = 0.0
            for i in range(3):
                acc += J[k, i, j] * wf[i]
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
            f[i] = nk * (-mu * sg * L[k, i] + sat * T[k, i] + dsat * cs * L[k, i]
                         - mu * dsg * vlat * T[k, i])
        for r in range(8):
            acc = 0.0
            for i in range(3):
                acc += J[k, i, r] * f[i]
            for j in range(4):
                dphi = Nn[k, 0] * gg[0, j] + Nn[k, 1] * gg[1, j] + Nn[k, 2] * gg[2, j]
                dQq[r, 3 + j] += acc * dphi
            dtoe = prm[P_TOE] * (1.0 - prm[P_TOEIN])
            dQq[r, 7] += acc * (dtoe if k < 2 else -dtoe)
        # velocity dependence of the friction directions: d delta/dv and d sg/dv
        v2 = vlong * vlong + vlat * vlat + 1e-12
        for i in range(3):
            dd_i = (vlong * L[k, i] - vlat * T[k, i]) / v2
            for m2 in range(3):
                a3[m2, i] = -nk * (mu * dsg * T[k, m2] * T[k, i] + dsat * cs * L[k, m2] * dd_i)
        _add_jt_a_j(J, k, a3, dQqd)


@njit(cache=True)
def body_forces_nb(prm, BV, BN, BJ, BS, Q, dQq, dQqd, want_jac):
    """Add the body contact points' normal and friction forces to Q (8,) and their main-term
    Jacobians to dQ/dq, dQ/dqd (8, 8); BS[:, B_FORCE] gets the normal forces, N."""
    kb, cb, mu = prm[P_BK], prm[P_BC], prm[P_BMU]
    ve2 = prm[P_VEPS] * prm[P_VEPS]
    f = np.zeros(3)
    vt = np.zeros(3)
    a3 = np.zeros((3, 3))
    nj = np.zeros(8)
    for k in range(N_BODY):
        if BS[k, B_BEYOND] > 0.5:
            BS[k, B_FORCE] = 0.0
            continue
        nk, dnp, dnr = normal_law_nb(-BS[k, B_DIST], BS[k, B_PEN_RATE], kb, cb, prm[P_RAMP],
                                     prm[P_BLEND])
        BS[k, B_FORCE] = nk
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
def energy_nb(q, qd, prm, S, mode, BS):
    """Total energy, J: kinetic (translation, rotation, alpha), gravity (z = 0), frame spring
    and the potential of the spring part of the normal law of the compliant runner contacts
    and of the body contact points."""
    gl = np.zeros((3, 4))
    g_local_nb(q[3:7], gl)
    e = 0.5 * prm[P_M] * (qd[0] * qd[0] + qd[1] * qd[1] + qd[2] * qd[2])
    for i in range(3):
        w = 0.0
        for j in range(4):
            w += gl[i, j] * qd[3 + j]
        e += 0.5 * prm[P_IXX + i] * w * w
    e += 0.5 * prm[P_IA] * qd[7] * qd[7] + prm[P_M] * prm[P_G] * q[2]
    e += 0.5 * prm[P_KF] * q[7] * q[7]
    if mode == MODE_COMPLIANT:
        kn = prm[P_KN]
        for k in range(4):
            e += smooth_max0_integral_nb(kn * -S[k, S_DIST], prm[P_BLEND]) / kn
    kb = prm[P_BK]
    if kb > 0.0:
        for k in range(N_BODY):
            if BS[k, B_BEYOND] < 0.5:
                e += smooth_max0_integral_nb(kb * -BS[k, B_DIST], prm[P_BLEND]) / kb
    return e


# ---------------------------------------------------------------- surface access

def surface_kernel(surface, mode: str = "smooth"):
    """The numba query kernel and its array tuple of a track surface.

    ``mode`` "smooth": ``closest_point_nb`` (closest point on the bicubic surface);
    "centroid": ``centroid_lookup_nb`` (the thesis's nearest triangle centroid).
    Both share the signature ``f(arrays, x0, x1, x2, s0, w0, out) -> int``.
    """
    name = "closest_point_nb" if mode == "smooth" else "centroid_lookup_nb"
    fn = getattr(surface, name, None)
    if fn is None:
        fn = getattr(sys.modules[type(surface).__module__], name, None)
    if fn is None:
        raise ValueError(f"surface {type(surface).__name__} has no {name} kernel")
    arrays = getattr(surface, "centroid_arrays" if mode == "centroid" else "arrays", None)
    if arrays is None:
        arrays = surface.arrays
    return fn, arrays


# ---------------------------------------------------------------- the model

@dataclass
class Contacts:
    """Kinematics of the four runner ends at one (q, qd); arrays (4, ...) in frame N.

    p, v : points (m) and velocities (m/s).  n : surface normals (out of the ice).
    c : closest surface points, m.  dist : signed gaps (p - c) . n, m (+ above the ice).
    J : (4, 3, 8) dp/dq.  t, l : runner and lateral directions in the tangent plane.
    delta : slip angles, rad.  v_long, v_lat : m/s.  s, w, u : surface coordinates, m.
    beyond : bool, the closest point was clamped at the wall top.
    """

    p: np.ndarray
    v: np.ndarray
    n: np.ndarray
    c: np.ndarray
    dist: np.ndarray
    J: np.ndarray
    t: np.ndarray
    l: np.ndarray
    delta: np.ndarray
    v_long: np.ndarray
    v_lat: np.ndarray
    s: np.ndarray
    w: np.ndarray
    u: np.ndarray
    beyond: np.ndarray


def param_vector(params: SledParams, contact_stiffness: float,
                 contact_damping: float) -> np.ndarray:
    """The kernels' parameter vector (N_PRM,) from SledParams and the contact law."""
    prm = np.zeros(N_PRM)
    ixx, iyy, izz = params.inertia
    prm[[P_M, P_G, P_IXX, P_IYY, P_IZZ, P_IA]] = (params.mass, G, ixx, iyy, izz,
                                                  params.i_alpha)
    prm[[P_A, P_B, P_C]] = params.a, params.b, params.c
    prm[[P_MUF, P_MUR, P_CSF, P_CSR, P_SAT]] = (params.mu_front, params.mu_rear,
                                                 params.cs_front, params.cs_rear,
                                                 params.lateral_saturation)
    prm[P_DRAG] = 0.5 * params.cd * params.area * params.air_density
    prm[[P_KF, P_CF, P_TOE]] = params.frame_stiffness, params.frame_damping, params.toe_per_alpha
    prm[[P_KN, P_CN]] = contact_stiffness, contact_damping
    prm[[P_RAMP, P_BLEND, P_VEPS]] = PEN_RAMP, FORCE_BLEND, V_EPS
    prm[[P_BX, P_BY, P_BZ]] = params.bumper_x, params.bumper_y, params.bumper_z
    prm[[P_BK, P_BC, P_BMU]] = params.bumper_stiffness, params.bumper_damping, params.mu_body
    prm[P_TOEIN] = params.toe_from_input
    return prm


def body_points(params: SledParams, alpha: float = 0.0) -> np.ndarray:
    """Runner-end positions b_k(alpha) (4, 3) in frame B, m."""
    a, b, c = params.a, params.b, params.c
    return np.column_stack([SX * a * np.cos(alpha / 2), SY * b,
                            -c + SZ * a * np.sin(alpha / 2)])


class SledModel:
    """The sled on one track surface: contact geometry, force laws, Jacobians, energy.

    params : SledParams.  surface : track surface with a closest-point kernel
    (``track_builder.surface.Surface``).  contact : "compliant" or "bilateral".
    surface_mode : "smooth" or "centroid".  contact_stiffness (N/m), contact_damping (N s/m):
    compliant law per runner end. Evaluations are cached on (q, qd): value and Jacobian
    calls at the same state share one kinematics evaluation.
    """

    nq: int = NQ

    def __init__(self, params: SledParams, surface, *, contact: str = "compliant",
                 surface_mode: str = "smooth", contact_stiffness: float = 2.8e5,
                 contact_damping: float = 2000.0, mesh=None) -> None:
        if contact not in ("compliant", "bilateral"):
            raise ValueError(f"contact must be 'compliant' or 'bilateral', got {contact!r}")
        if surface_mode not in ("smooth", "centroid"):
            raise ValueError(f"surface_mode must be 'smooth' or 'centroid', got {surface_mode!r}")
        if not contact_stiffness > 0 or not contact_damping >= 0:
            raise ValueError("contact_stiffness must be > 0 and contact_damping >= 0")
        self.params, self.surface, self.mesh = params, surface, mesh
        self.contact, self.surface_mode = contact, surface_mode
        self.mode = MODE_COMPLIANT if contact == "compliant" else MODE_BILATERAL
        self.contact_stiffness, self.contact_damping = contact_stiffness, contact_damping
        self.prm = param_vector(params, contact_stiffness, contact_damping)
        self.query, self.arrays = surface_kernel(mesh if surface_mode == "centroid"
                                                 and mesh is not None else surface,
                                                 surface_mode)
        self._kernel = kinematics_kernel(self.query)
        self.warm = np.zeros((4 + N_BODY, 2))  # (s, w) starts: runner ends, then body points
        self._cm_warm = np.zeros(2)
        # work buffers (no allocation in the hot path): named views of one flat array
        self._work = np.zeros(WORK_SIZE)
        wk = self._work

        def view(name: str, shape: tuple[int, ...]) -> np.ndarray:
            o = _OFF[name]
            return wk[o:o + int(np.prod(shape))].reshape(shape)

        self._rot, self._gl = view("ROT", (3, 3)), view("GL", (3, 4))
        self._P, self._V, self._N = view("P", (4, 3)), view("V", (4, 3)), view("N", (4, 3))
        self._C, self._T, self._L = view("C", (4, 3)), view("T", (4, 3)), view("L", (4, 3))
        self._J, self._S = view("J", (4, 3, 8)), view("S", (4, N_SC))
        self._qout = view("QOUT", (20,))
        self._Q, self._dQq = view("Q", (8,)), view("DQQ", (8, 8))
        self._dQqd, self._Nf = view("DQQD", (8, 8)), view("NF", (4,))
        self._dNq, self._dNqd = view("DNQ", (4, 8)), view("DNQD", (4, 8))
        self._W, self._Cq = view("W", (8, 4)), view("CQ", (4, 8))
        self._BP, self._BS = view("BP", (4, 3)), view("BS", (4, N_BS))
        self._ctl = np.zeros(6)
        self._kin_key: bytes | None = None
        self._force_key: tuple | None = None
        self.kin_evaluations = 0

    # -- kinematics ---------------------------------------------------------
    def reset_warm(self, q: np.ndarray) -> None:
        """Start the contact and CM queries from the station of the centre of mass."""
        q = np.asarray(q, dtype=np.float64)
        s, w = self._start_guess(q[:3])
        self.warm[:, 0], self.warm[:, 1] = s, w
        self.warm[:4, 1] += SY * self.params.b
        self.warm[4:, 1] += SY * self.params.bumper_y
        self._cm_warm[:] = s, w
        self._kin_key = None
        self._force_key = None

    def _start_guess(self, x: np.ndarray) -> tuple[float, float]:
        seed = getattr(self.surface, "seed", None)
        if seed is not None:
            sw = np.asarray(seed(np.asarray(x, dtype=np.float64).reshape(1, 3)))[0]
            return float(sw[0]), float(sw[1])
        grid = getattr(self.surface, "grid", None)
        if grid is None:
            return float(self._cm_warm[0]), float(self._cm_warm[1])
        d = np.linalg.norm(grid.points - x, axis=2)
        k, i = np.unravel_index(int(np.argmin(d)), d.shape)
        return float(grid.s[k]), float(grid.w[i])

    def _kin(self, q: np.ndarray, qd: np.ndarray) -> None:
        key = q.tobytes() + qd.tobytes()
        if key == self._kin_key:
            return
        ctl = self._ctl
        ctl[4], ctl[5] = 1.0, 0.0
        self._kernel(self.arrays, q, qd, self.prm, ctl, _ZERO4, self._work, self.warm)
        self._kin_key = key
        self._force_key = None
        self.kin_evaluations += 1

    def evaluate(self, q: np.ndarray, qd: np.ndarray, m_alpha: float = 0.0,
                 m_hs: float = 0.0, lam: np.ndarray | None = None,
                 want_jac: bool = True) -> None:
        """Evaluate kinematics and forces into the internal buffers (cached on inputs)."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        lam_arr = _ZERO4 if lam is None else np.ascontiguousarray(lam, dtype=np.float64)
        kin_key = q.tobytes() + qd.tobytes()
        key = (m_alpha, m_hs, lam_arr.tobytes(), want_jac)
        do_kin = kin_key != self._kin_key
        if not do_kin and key == self._force_key:
            return
        steer = (m_alpha / self.params.frame_stiffness
                 if self.params.frame_stiffness > 0.0 and self.prm[P_TOEIN] > 0.0 else 0.0)
        if steer != self.prm[P_STEER]:
            # the runner directions follow the input: kinematics must be evaluated again
            self.prm[P_STEER] = steer
            self._kin_key = None
            do_kin = True
        ctl = self._ctl
        ctl[0], ctl[1], ctl[2] = m_alpha, m_hs, self.mode
        ctl[3], ctl[4], ctl[5] = float(want_jac), float(do_kin), 1.0
        self._kernel(self.arrays, q, qd, self.prm, ctl, lam_arr, self._work, self.warm)
        if do_kin:
            self._kin_key = kin_key
            self.kin_evaluations += 1
        self._force_key = key

    def contacts(self, q: np.ndarray, qd: np.ndarray) -> Contacts:
        """Contact kinematics (copies) at (q, qd); updates ``warm``."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        self._kin(q, qd)
        S = self._S
        return Contacts(p=self._P.copy(), v=self._V.copy(), n=self._N.copy(), c=self._C.copy(),
                        dist=S[:, S_DIST].copy(), J=self._J.copy(), t=self._T.copy(),
                        l=self._L.copy(), delta=S[:, S_DELTA].copy(),
                        v_long=S[:, S_VLONG].copy(), v_lat=S[:, S_VLAT].copy(),
                        s=S[:, S_S].copy(), w=S[:, S_W].copy(), u=S[:, S_U].copy(),
                        beyond=S[:, S_BEYOND] > 0.5)

    def constraint(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gaps C (4,) in m and their gradient C_q (4, 8) = n_k^T J_k."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        self._kin(q, _ZERO8 if self._kin_key is None else self._cached_qd(q))
        return self._S[:, S_DIST].copy(), self._Cq.copy()

    def _cached_qd(self, q: np.ndarray) -> np.ndarray:
        # reuse the cached evaluation when q matches (its qd does not change C or C_q)
        key = self._kin_key
        if key is not None and key[:64] == q.tobytes():
            return np.frombuffer(key[64:], dtype=np.float64)
        return _ZERO8

    def constraint_fast(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`constraint`, returning the internal buffers (valid until the next call)."""
        self._kin(q, self._cached_qd(q))
        return self._S[:, S_DIST], self._Cq

    def constraint_gamma(self, q: np.ndarray, qd: np.ndarray, h: float = 1e-6) -> np.ndarray:
        """Convective term (C_q qd)_q qd (4,), m/s^2: central difference of C_q along qd."""
        q = np.asarray(q, dtype=np.float64)
        qd = np.asarray(qd, dtype=np.float64)
        warm = self.warm.copy()
        scale = h / max(1.0, float(np.linalg.norm(qd)))
        _, cp = self.constraint(q + scale * qd)
        self.warm[:] = warm
        _, cm = self.constraint(q - scale * qd)
        self.warm[:] = warm
        self._kin_key = None
        return (cp - cm) @ qd / (2.0 * scale)

    # -- forces -------------------------------------------------------------
    def normal_forces(self, q: np.ndarray, qd: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Compliant normal forces N (4,) in N and dN/dq, dN/dqd (4, 8)."""
        if self.mode != MODE_COMPLIANT:
            raise ValueError("normal_forces is defined for the compliant contact only")
        self.evaluate(q, qd)
        return self._Nf.copy(), self._dNq.copy(), self._dNqd.copy()

    def generalized_forces(self, q: np.ndarray, qd: np.ndarray, m_alpha: float, m_hs: float,
                           lam: np.ndarray | None = None) -> np.ndarray:
        """All applied generalized forces Q (8,): N on x, y, z; N m on e and alpha.

        For ``bilateral`` the friction uses |lam| (4,), lam = normal force (+ compression).
        """
        self._check_lam(lam)
        self.evaluate(q, qd, m_alpha, m_hs, lam, want_jac=False)
        return self._Q.copy()

    def force_jacobians(self, q: np.ndarray, qd: np.ndarray, m_alpha: float, m_hs: float,
                        lam: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """dQ/dq and dQ/dqd (8, 8), main terms (no dJ/dq, dn/dq geometric terms)."""
        self._check_lam(lam)
        self.evaluate(q, qd, m_alpha, m_hs, lam)
        return self._dQq.copy(), self._dQqd.copy()

    def friction_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """W (8, 4) = dQ_friction / dN_k (thesis eq. 3.12), friction directions at (q, qd)."""
        self.evaluate(q, qd, 0.0, 0.0, _ONE4 if self.mode == MODE_BILATERAL else None,
                      want_jac=False)
        return self._W.copy()

    def last_scalars(self) -> np.ndarray:
        """Per-contact scalars (4, N_SC) of the last kinematics evaluation (a view; S_* layout)."""
        return self._S

    def contact_normals(self) -> np.ndarray:
        """Surface normals (4, 3) at the runners' closest points, last evaluation (a view)."""
        return self._work[O_N:O_N + 12].reshape((4, 3))

    def normal_force_values(self) -> np.ndarray:
        """Normal forces (4,) of the last evaluation, N (compliant law, or |lam|)."""
        return self._Nf.copy()

    def body_contact(self) -> dict[str, np.ndarray]:
        """Body contact points of the last evaluation (copies): ``points`` (4, 3) m in N,
        ``gap`` (4,) m, ``force`` (4,) N normal force (zero without body contact)."""
        bs = self._BS
        return {"points": self._BP.copy(), "gap": bs[:, B_DIST].copy(),
                "force": bs[:, B_FORCE].copy() if self.prm[P_BK] > 0.0 else np.zeros(4)}

    def body_contact_extra(self) -> dict[str, float]:
        """Per-step diagnostics of the body contact (last evaluation): ``wall_force`` (sum
        of the body points' normal forces, N) and ``wall_contacts`` (points in contact)."""
        force = self.body_contact()["force"]
        return {"wall_force": float(force.sum()),
                "wall_contacts": float(np.count_nonzero(force > 0.0))}

    def _check_lam(self, lam) -> None:
        if self.mode == MODE_BILATERAL and lam is None:
            raise ValueError("bilateral contact: pass lam (4,), the normal forces, N")

    # -- energy and stations -------------------------------------------------
    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic + gravity + frame spring (+ compliant contact spring) energy, J (z = 0)."""
        q = np.ascontiguousarray(q, dtype=np.float64)
        qd = np.ascontiguousarray(qd, dtype=np.float64)
        if self.mode == MODE_COMPLIANT or self.prm[P_BK] > 0.0:
            self._kin(q, qd)
        return float(energy_nb(q, qd, self.prm, self._S, self.mode, self._BS))

    def surface_point(self, x: np.ndarray, s0: float, w0: float) -> np.ndarray:
        """Closest-point query record (20,) of point x (3,) started at (s0, w0)."""
        out = np.zeros(20)
        self.query(self.arrays, float(x[0]), float(x[1]), float(x[2]), float(s0), float(w0),
                   out)
        return out

    def cm_station(self, q: np.ndarray) -> tuple[float, float]:
        """Station s and lateral u (m) of the centre of mass projected on the surface."""
        out = self.cm_query(q)
        return float(out[12]), float(out[14])

    def cm_query(self, q: np.ndarray) -> np.ndarray:
        """Closest-point record (20,) of the centre of mass (warm-started; see the kernel)."""
        out = self.surface_point(np.asarray(q[:3]), self._cm_warm[0], self._cm_warm[1])
        self._cm_warm[:] = out[12], out[13]
        return out


_ZERO4 = np.zeros(4)
_ONE4 = np.ones(4)
_ZERO8 = np.zeros(8)


# ---------------------------------------------------------------- initial state

def static_gap(model: SledModel, normal: np.ndarray, speed: float = 0.0,
               kappa_s: float = 0.0) -> float:
    """Gap (m, negative = penetration) of each runner end carrying a quarter of the normal
    load m (g n_z + v^2 kappa_s) (weight plus centripetal term of a path of normal
    curvature kappa_s, 1/m) for the compliant contact; 0 for bilateral."""
    if model.mode == MODE_BILATERAL:
        return 0.0
    load = model.params.mass * max(G * float(normal[2]) + speed * speed * kappa_s, 0.0) / 4.0
    return -load / model.contact_stiffness


def _track_rotation_rate(surface, s: float, w: float, speed: float) -> np.ndarray:
    """Angular velocity (3,) in N, rad/s, of the surface frame (t_s, t_w, n) carried along s
    at fixed w at ``speed`` m/s: what a sled following the track turns at."""
    if getattr(surface, "evaluate", None) is None:
        return np.zeros(3)
    h = 0.05
    ev = surface.evaluate(np.array([s - h, s + h]), np.array([w, w]))
    frames = [np.column_stack([ev.t_s[i], ev.t_w[i], ev.normal[i]]) for i in range(2)]
    rate = (frames[1] - frames[0]) / (2 * h) @ (0.5 * (frames[0] + frames[1])).T
    omega_s = 0.5 * np.array([rate[2, 1] - rate[1, 2], rate[0, 2] - rate[2, 0],
                              rate[1, 0] - rate[0, 1]])
    ds_dt = speed / max(float(np.linalg.norm(ev.point[1] - ev.point[0]) / (2 * h)), 1e-9)
    return omega_s * ds_dt


def initial_state(model: SledModel, surface, start) -> tuple[np.ndarray, np.ndarray]:
    """Initial (q0, qd0) (8,) at ``start`` (StartSpec), section 4.3.1.

    The centre of mass is put c above the surface point at (start.station, start.lateral),
    body z' along the normal, x' along the track tangent turned by start.heading; a
    Gauss-Newton iteration (pseudo-inverse) moves q onto the contacts (bilateral: C = 0;
    compliant: the static penetration under weight and centripetal load) and the unit
    quaternion. The velocity, start.speed along the track tangent with the angular velocity
    of the track frame along s (zero on a straight, v / R about the curve axis in an arc),
    is projected (pseudo-inverse) onto C_q qd = 0, e . e_dot = 0.
    """
    from .kinematics import from_matrix, g_global

    evaluate = getattr(surface, "evaluate", None)
    grid = getattr(surface, "grid", None)
    w0 = start.lateral
    if evaluate is not None:
        w0 = _w_of_u(surface, start.station, start.lateral)
        guess = np.asarray(evaluate(np.array([start.station]), np.array([w0])).point)[0]
    elif grid is not None:
        guess = _grid_point(grid, start.station, start.lateral)
    else:
        guess = np.array([start.station, start.lateral, 0.0])
    out = model.surface_point(guess, start.station, w0)
    c, n, ts = out[0:3], out[3:6], out[6:9]
    ts = ts - (ts @ n) * n
    ts /= np.linalg.norm(ts)
    ys = np.cross(n, ts)
    ch, sh = np.cos(start.heading), np.sin(start.heading)
    xb = ch * ts + sh * ys
    yb = np.cross(n, xb)
    rot = np.column_stack([xb, yb, n])
    q = np.zeros(8)
    q[3:7] = from_matrix(rot)
    # normal curvature of the path along s from the smooth surface (the centroid lookup's
    # record holds a face index in that slot)
    kappa = (float(np.asarray(evaluate(np.array([out[12]]), np.array([out[13]])).kappa_s)[0])
             if evaluate is not None else 0.0)
    target = static_gap(model, n, start.speed, kappa)
    q[:3] = c + n * (model.params.c - target)
    model.reset_warm(q)
    model._cm_warm[:] = out[12], out[13]
    for _ in range(30):
        dist, cq = model.constraint(q)
        e = q[3:7]
        r = np.concatenate([dist - target, [e @ e - 1.0]])
        if np.max(np.abs(r)) < 1e-12:
            break
        a = np.vstack([cq, np.concatenate([np.zeros(3), 2.0 * e, [0.0]])])
        q -= np.linalg.pinv(a) @ r
    else:
        raise ValueError(f"initial position did not converge at station {start.station} m")
    q[3:7] /= np.linalg.norm(q[3:7])
    # velocity along the track tangent at the centre of mass, projected
    outc = model.cm_query(q)
    tc = outc[6:9] - (outc[6:9] @ outc[3:6]) * outc[3:6]
    tc /= np.linalg.norm(tc)
    qd = np.zeros(8)
    qd[:3] = start.speed * tc
    omega = _track_rotation_rate(surface, float(outc[12]), float(outc[13]), start.speed)
    qd[3:7] = g_global(q[3:7]).T @ omega / 4.0
    _, cq = model.constraint(q)
    a = np.vstack([cq, np.concatenate([np.zeros(3), q[3:7], [0.0]])])
    qd -= np.linalg.pinv(a) @ (a @ qd)
    model._kin_key = None
    return q, qd


def lateral_at_bank(surface, s: float, bank: float, side: str = "right") -> float:
    """Lateral u (m) on the ``side`` wall at station s where the surface normal is tilted by
    ``bank`` rad from vertical (e.g. the equilibrium atan(v^2 / (g R)) of a curve)."""
    if side not in ("left", "right"):
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    w = (np.linspace(surface.w_min, 0.0, 2000) if side == "right"
         else np.linspace(0.0, surface.w_max, 2000))
    ev = surface.evaluate(np.full_like(w, s), w)
    tilt = np.arccos(np.clip(ev.normal[:, 2], -1.0, 1.0))
    return float(ev.u[np.argmin(np.abs(tilt - bank))])


def _w_of_u(surface, s: float, u: float) -> float:
    """Section parameter w (m) of the point at lateral arc length u (m) at station s."""
    w = np.linspace(surface.w_min, surface.w_max, 1601)
    us = np.asarray(surface.evaluate(np.full_like(w, s), w).u)
    if not (us[0] <= u <= us[-1]):
        raise ValueError(f"start lateral {u} m lies outside the section "
                         f"[{us[0]:.3f}, {us[-1]:.3f}] m at station {s} m")
    return float(np.interp(u, us, w))


def _grid_point(grid, s: float, w: float) -> np.ndarray:
    """Bilinear interpolation of the section grid points at (s, w), m."""
    ks = int(np.clip(np.searchsorted(grid.s, s) - 1, 0, len(grid.s) - 2))
    iw = int(np.clip(np.searchsorted(grid.w, w) - 1, 0, len(grid.w) - 2))
    fs = float(np.clip((s - grid.s[ks]) / (grid.s[ks + 1] - grid.s[ks]), 0.0, 1.0))
    fw = float(np.clip((w - grid.w[iw]) / (grid.w[iw + 1] - grid.w[iw]), 0.0, 1.0))
    p = grid.points
    return ((1 - fs) * ((1 - fw) * p[ks, iw] + fw * p[ks, iw + 1])
            + fs * ((1 - fw) * p[ks + 1, iw] + fw * p[ks + 1, iw + 1]))


MAX_CM_DISTANCE = 1.0  # m: centre of mass farther than this from the surface = left the track
MIN_UPRIGHT = 0.5  # cos of the largest angle between body z' and the surface normal (60 deg)


def model_for_solver(params: SledParams, surface, solver, mesh=None) -> SledModel:
    """The sled model a stepper runs for a scene's ``[solver]`` table (validated here once).

    solver : SolverSpec (contact, surface, contact law, friction_lambda, dt > 0 s).
    """
    if solver.contact not in ("compliant", "bilateral"):
        raise ValueError(f"solver.contact must be compliant or bilateral: {solver.contact!r}")
    if solver.friction_lambda not in ("last_step", "iterate"):
        raise ValueError("solver.friction_lambda must be 'last_step' or 'iterate', got "
                         f"{solver.friction_lambda!r}")
    if not (np.isfinite(solver.dt) and solver.dt > 0):
        raise ValueError(f"solver.dt must be > 0, got {solver.dt!r}")
    return SledModel(params, surface, contact=solver.contact, surface_mode=solver.surface,
                     mesh=mesh, contact_stiffness=solver.contact_stiffness,
                     contact_damping=solver.contact_damping)


class SledStepperBase:
    """What both steppers hold: surface, sled parameters, start and solver specs, the model.

    surface : track surface.  params : SledParams.  start : StartSpec.  solver : SolverSpec
    (dt in s).  mesh : triangle mesh for the centroid mode.  finish_station : m.
    """

    def __init__(self, surface, params: SledParams, start, solver, *, mesh=None,
                 finish_station: float | None = None) -> None:
        self.surface, self.params, self.start, self.solver = surface, params, start, solver
        self.mesh, self.finish_station = mesh, finish_station
        self.dt = float(solver.dt)
        self.model = model_for_solver(params, surface, solver, mesh)


def check_step(q: np.ndarray, qd: np.ndarray, lam: np.ndarray, energy: float,
               beyond: np.ndarray, cm: np.ndarray, normals: np.ndarray, t: float,
               s: float) -> None:
    """The stop rules both backends apply after a step (raise PhysicsError subclasses).

    Non-finite state or forces; a contact past the wall top; body z' more than 60 deg from
    the mean surface normal under the four runners (overturned); the centre of mass more
    than MAX_CM_DISTANCE m from the surface. cm : surface query record of the centre of
    mass; normals : (4, 3) normals at the runners' closest points. The runners' normals, not
    the one under the centre of mass: next to a straight's vertical side wall the point
    closest to the centre of mass can be on the wall while the sled sits upright on the floor.
    """
    total = float(q @ q + qd @ qd + lam @ lam + energy)
    if not np.isfinite(total):
        raise NonFiniteState("state or normal forces not finite", t, s)
    if beyond.any():
        k = int(np.argmax(beyond)) + 1
        raise LeftTrack(f"contact {k} beyond the wall top", t, s)
    e0, e1, e2, e3 = q[3], q[4], q[5], q[6]
    zb = np.array([2.0 * (e1 * e3 + e0 * e2), 2.0 * (e2 * e3 - e0 * e1),
                   e0 * e0 - e1 * e1 - e2 * e2 + e3 * e3])  # body z' (third column of R)
    n = normals.sum(axis=0)
    tilt = float(zb @ n) / max(float(np.linalg.norm(n)), 1e-12)
    if tilt < MIN_UPRIGHT:
        deg = float(np.degrees(np.arccos(max(-1.0, tilt))))
        raise LeftTrack(f"sled overturned (body z' {deg:.0f} deg from the surface normal "
                        "under the runners)", t, s)
    if not abs(cm[OUT_DIST]) <= MAX_CM_DISTANCE:
        raise LeftTrack(f"centre of mass {cm[OUT_DIST]:.2f} m from the surface", t, s)
