"""Initial state of a run: the sled put on the ice at a start, or a given state made consistent.

Thesis section 4.3.1: the centre of mass above the surface point of the start, the body
frame along the track, the runner contacts satisfied (bilateral) or at their static
penetration (compliant), the velocity projected onto the contacts.
"""

from __future__ import annotations

import numpy as np

from skeleton_exudyn.core.params import G
from skeleton_exudyn.core.specs import StartSpec
from skeleton_exudyn.model.layout import MODE_BILATERAL
from skeleton_exudyn.model.sled import SledModel
from track_builder.surface import OUT_NORMAL, OUT_POINT, OUT_S, OUT_TS, OUT_W


def static_gap(
    model: SledModel, normal: np.ndarray, speed: float = 0.0, kappa_s: float = 0.0
) -> float:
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
    omega_s = 0.5 * np.array(
        [rate[2, 1] - rate[1, 2], rate[0, 2] - rate[2, 0], rate[1, 0] - rate[0, 1]]
    )
    ds_dt = speed / max(float(np.linalg.norm(ev.point[1] - ev.point[0]) / (2 * h)), 1e-9)
    return omega_s * ds_dt


def initial_state(model: SledModel, surface, start: StartSpec) -> tuple[np.ndarray, np.ndarray]:
    """Initial (q0, qd0) (8,) at ``start`` (StartSpec), section 4.3.1.

    The centre of mass is put c above the surface point at (start.station, start.lateral),
    body z' along the normal, x' along the track tangent turned by start.heading; a
    Gauss-Newton iteration (pseudo-inverse) moves q onto the contacts (bilateral: C = 0;
    compliant: the static penetration under weight and centripetal load) and the unit
    quaternion. The velocity, start.speed along the track tangent with the angular velocity
    of the track frame along s (zero on a straight, v / R about the curve axis in an arc),
    is projected (pseudo-inverse) onto C_q qd = 0, e . e_dot = 0.
    """
    if start.state is not None:
        return given_state(model, start.state)
    from skeleton_exudyn.model.kinematics import from_matrix, g_global

    evaluate = getattr(surface, "evaluate", None)
    grid = getattr(surface, "grid", None)
    w0 = start.lateral
    if evaluate is not None:
        w0 = surface.w_at_lateral(start.station, start.lateral)
        guess = np.asarray(evaluate(np.array([start.station]), np.array([w0])).point)[0]
    elif grid is not None:
        guess = grid.point_at(start.station, start.lateral)
    else:
        guess = np.array([start.station, start.lateral, 0.0])
    out = model.surface_point(guess, start.station, w0)
    c, n, ts = (
        out[OUT_POINT : OUT_POINT + 3],
        out[OUT_NORMAL : OUT_NORMAL + 3],
        out[OUT_TS : OUT_TS + 3],
    )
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
    kappa = (
        float(np.asarray(evaluate(np.array([out[OUT_S]]), np.array([out[OUT_W]])).kappa_s)[0])
        if evaluate is not None
        else 0.0
    )
    target = static_gap(model, n, start.speed, kappa)
    q[:3] = c + n * (model.params.c - target)
    model.reset_warm(q)
    model.set_cm_warm(out[OUT_S], out[OUT_W])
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
    tc, nc = outc[OUT_TS : OUT_TS + 3], outc[OUT_NORMAL : OUT_NORMAL + 3]
    tc = tc - (tc @ nc) * nc
    tc /= np.linalg.norm(tc)
    qd = np.zeros(8)
    qd[:3] = start.speed * tc
    omega = _track_rotation_rate(surface, float(outc[OUT_S]), float(outc[OUT_W]), start.speed)
    qd[3:7] = g_global(q[3:7]).T @ omega / 4.0
    _, cq = model.constraint(q)
    a = np.vstack([cq, np.concatenate([np.zeros(3), q[3:7], [0.0]])])
    qd -= np.linalg.pinv(a) @ (a @ qd)
    model.invalidate()
    return q, qd


def given_state(model: SledModel, state) -> tuple[np.ndarray, np.ndarray]:
    """(q0, qd0) (8,) of a given state (SledState: pos m, quat, vel m/s, omega rad/s in N,
    alpha rad, alpha_dot rad/s), e.g. interpolated from a run log.

    The quaternion is normalised and its rate made consistent with omega and e . e_dot = 0.
    Bilateral contacts: the position is moved onto C = 0 and the velocity projected onto
    C_q qd = 0 (pseudo-inverse, as in :func:`initial_state`), since an interpolated state is
    slightly off the constraints; a compliant state is used as it is (its penetration and
    normal velocity are part of the state).
    """
    from skeleton_exudyn.model.kinematics import g_global

    q = np.zeros(8)
    q[:3] = np.asarray(state.pos, dtype=float)
    e = np.asarray(state.quat, dtype=float)
    norm = float(np.linalg.norm(e))
    if not (np.all(np.isfinite(q[:3])) and np.isfinite(norm) and norm > 0.5):
        raise ValueError(f"given start state is not usable: pos {state.pos}, quat {state.quat}")
    q[3:7] = e / norm
    q[7] = float(state.alpha)
    qd = np.zeros(8)
    qd[:3] = np.asarray(state.vel, dtype=float)
    qd[3:7] = g_global(q[3:7]).T @ np.asarray(state.omega, dtype=float) / 4.0
    qd[7] = float(state.alpha_dot)
    model.reset_warm(q)
    model.cm_query(q)
    if model.mode == MODE_BILATERAL:
        for _ in range(30):
            dist, cq = model.constraint(q)
            r = np.concatenate([dist, [q[3:7] @ q[3:7] - 1.0]])
            if np.max(np.abs(r)) < 1e-12:
                break
            a = np.vstack([cq, np.concatenate([np.zeros(3), 2.0 * q[3:7], [0.0]])])
            q -= np.linalg.pinv(a) @ r
        else:
            raise ValueError("given start state could not be put on the runner constraints")
        q[3:7] /= np.linalg.norm(q[3:7])
        _, cq = model.constraint(q)
        a = np.vstack([cq, np.concatenate([np.zeros(3), q[3:7], [0.0]])])
        qd -= np.linalg.pinv(a) @ (a @ qd)
    model.invalidate()
    return q, qd
