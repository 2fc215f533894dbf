"""A curve's cross-sections fitted to cloud points as marked frames (the spec's csv sections).

The builder's parametric section has one free number (the outer wall's height); a real
curve's wall need not follow its 1 m bowl. A csv section is what the spec offers beyond
it: ``FRAMES`` frames of 20 marked points, equally spaced over the curve segment and
interpolated along it by one Bezier (:mod:`track_builder.assembly`). Of the 20 points only
the outer wall's are free (points 1-8 are the standard inner wall and floor, see
:mod:`track_builder.sections`): point 9's lateral position and points 10-20, 23 numbers
per frame. They are fitted by robust least squares (soft-L1, scale ``SCALE``) to the
points' distances to the built sections in the fitted line's moving frame, plus the
distances of the outer wall's vertices at stations along the curve to the nearest points
(so a wall that runs past the data costs as much as one that stops short), starting from
the parametric fit.

The frames are written as an ImageJ-style CSV (``X``, ``Y`` in "pixels" of 0.1 mm, image
y down, ``Slice`` the frame), which :func:`track_builder.spec.read_marked_points` reads
back to the same section.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from ..assembly import CURVE_SECTIONS
from ..banking import smoothstep
from ..bezier import bernstein_matrix
from ..sections import (
    FILLET_R,
    HALF_FLOOR,
    N_FLOOR,
    N_SIDE,
    curve_section,
    parametric_marked_points,
    standard_section,
)
from .cloudsection import OUTLIER, section_coords

FRAMES = 4  # frames per fitted curve (the thesis marked 4 video frames of Park City's curve 1)
SCALE = 0.02  # m, soft-L1 scale of the fit (the scan noise is 1-2 cm)
MAX_POINTS = 6000  # points per curve used by the fit (evenly strided)
PX_PER_M = 10_000.0  # the CSV's pixel: 0.1 mm
_ORIGIN_PX = (20_000.0, 80_000.0)  # pixel position of the inner wall foot (keeps X, Y > 0)


def _marked(free: np.ndarray, base: np.ndarray) -> np.ndarray:
    """Normalized marked points (20, 2) from the 23 free numbers of one frame."""
    m = base.copy()
    m[8, 0] = free[0]
    m[9:20] = free[1:].reshape(11, 2)
    return m


def _free(marked: np.ndarray) -> np.ndarray:
    return np.concatenate([[marked[8, 0]], marked[9:20].ravel()])


def _foot(yz: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple:
    """Nearest point of polylines yz (n, m, 2) to points (y, z): (distance (n,), segment
    index (n,), position t on it (n,), unit vector foot -> point (n, 2))."""
    ay, az = yz[:, :-1, 0], yz[:, :-1, 1]
    ey, ez = yz[:, 1:, 0] - ay, yz[:, 1:, 1] - az
    py, pz = y[:, None] - ay, z[:, None] - az
    t = np.clip((py * ey + pz * ez) / np.maximum(ey * ey + ez * ez, 1e-12), 0.0, 1.0)
    qy, qz = py - t * ey, pz - t * ez
    d2 = qy * qy + qz * qz
    i = np.argmin(d2, axis=1)
    r = np.arange(len(y))
    d = np.sqrt(d2[r, i])
    unit = np.column_stack([qy[r, i], qz[r, i]]) / np.maximum(d, 1e-9)[:, None]
    return d, i, t[r, i], unit


def fit_curve_frames(
    spec, line, j: int, pts: np.ndarray, n_frames: int = FRAMES
) -> tuple[np.ndarray, float, float, int]:
    """Marked frames (n_frames, 20, 2) (normalized metric q, z, m) of curve segment j fitted
    to the points pts (n, 3), starting from the parametric section of the segment's
    ``wall_height``; the RMS (m, distances counted up to ``OUTLIER``) of the points'
    distances to the fitted sections and to the parametric one, and the number of points.

    The Jacobian is the chain rule through the section vertices: a point's distance moves
    with the normal component of its foot point's vertices, and each vertex with the
    frames' free numbers (the derivative of a frame's section by its free numbers by finite
    differences, renewed for the second of two least-squares rounds)."""
    seg = spec.segments[j]
    a, b = line.seg_start[j], line.seg_start[j + 1]
    s = a + (b - a) * np.arange(CURVE_SECTIONS + 1) / CURVE_SECTIONS
    k, y, z = section_coords(line, s, pts)
    outer = -1.0 if seg.direction == "left" else 1.0
    keep = (k > 0) & (k < len(s) - 1) & (outer * y > 0.4) & (outer * y < 5.0) & (z > -0.5)
    k, y, z = k[keep], y[keep], z[keep]
    if len(k) > MAX_POINTS:
        sel = np.linspace(0, len(k) - 1, MAX_POINTS).astype(int)
        k, y, z = k[sel], y[sel], z[sel]
    base = parametric_marked_points(seg.radius, seg.design_speed, seg.wall_height)
    # the outer half of the section, from the floor centre out (the data's side)
    if seg.direction == "left":
        half = np.arange(N_SIDE - 1, -1, -1)
    else:
        half = np.arange(N_SIDE, 2 * N_SIDE)
    wall = half[N_FLOOR:]  # its fillet and wall vertices
    # probes: the outer wall's vertices at stations along the curve, against the nearest
    # points within 0.3 m of that station (the data's extent up the wall)
    probes = []
    for q in np.linspace(0, CURVE_SECTIONS, 41).astype(int)[1:-1]:
        m = np.abs(s[k] - s[q]) < 0.3
        if m.sum() >= 20:
            pq = np.column_stack([y[m], z[m]])
            probes.append((q, cKDTree(pq), pq))
    w_probe = np.sqrt(len(k) / max(len(probes) * len(wall), 1))
    # neighbouring frames alike: the end frames weigh little in the blended sections (the
    # clothoids ease to the standard section), so the data alone leave them loose; a
    # 10 cm difference in every free number costs as much as all points 1 cm further off
    n_reg = 23 * (n_frames - 1)
    w_reg = 0.1 * np.sqrt(len(k) / max(n_reg, 1))
    reg_jac = w_reg * (np.eye(n_reg, 23 * n_frames) - np.eye(n_reg, 23 * n_frames, 23))
    u = np.clip((s - a) / seg.length, 0.0, 1.0)
    blend = smoothstep(np.abs(line.curvature(s)) * seg.radius)  # (S,) curve share
    wf = bernstein_matrix(n_frames - 1, u) * blend[:, None]  # (S, F) weight of each frame
    std = standard_section()

    def frame_sections(x: np.ndarray) -> np.ndarray:
        return np.stack(
            [
                curve_section(_marked(x[f * 23 : (f + 1) * 23], base), seg.direction)
                for f in range(n_frames)
            ]
        )

    def shapes(fr: np.ndarray) -> np.ndarray:
        # as track_builder.assembly.section_shapes: (1 - b) standard + b Bezier over frames
        return (1.0 - blend)[:, None, None] * std + np.einsum("sf,fij->sij", wf, fr)

    def frame_jacobian(x: np.ndarray) -> np.ndarray:
        """d section (F, 80, 2) / d free (23): (F, 80, 2, 23), forward differences."""
        out = np.empty((n_frames, 80, 2, 23))
        h = 1e-4
        for f in range(n_frames):
            xf = x[f * 23 : (f + 1) * 23]
            if f and np.array_equal(xf, x[:23]):  # the start: every frame the same
                out[f] = out[0]
                continue
            s0 = curve_section(_marked(xf, base), seg.direction)
            for c in range(23):
                xp = xf.copy()
                xp[c] += h
                out[f, ..., c] = (curve_section(_marked(xp, base), seg.direction) - s0) / h
        return out

    state: dict = {}

    def resid(x: np.ndarray) -> np.ndarray:
        yz = shapes(frame_sections(x))
        d1, i1, t1, n1 = _foot(yz[k][:, half], y, z)
        parts, feet = [d1], []
        for q, tr, _ in probes:
            d2, nn = tr.query(yz[q, wall])
            feet.append((q, nn, d2))
            parts.append(w_probe * np.minimum(d2, 0.5))
        parts.append(w_reg * (x[:-23] - x[23:]))
        state.update(x=x.copy(), yz=yz, foot=(i1, t1, n1), probes=feet)
        return np.concatenate(parts)

    def jac(x: np.ndarray) -> np.ndarray:
        if not np.array_equal(state.get("x"), x):
            resid(x)
        js = state["js"]  # (F, 80, 2, 23)
        i1, t1, n1 = state["foot"]
        v0, v1 = half[i1], half[i1 + 1]
        rows = []
        # point -> section: d distance = -unit . d foot; foot = (1-t) V_i + t V_i+1
        g = -(
            (1 - t1)[None, :, None] * np.einsum("nc,fncp->fnp", n1, js[:, v0])
            + t1[None, :, None] * np.einsum("nc,fncp->fnp", n1, js[:, v1])
        )  # (F, n, 23)
        rows.append(np.concatenate(list(g * wf[k].T[:, :, None]), axis=1))
        # probe vertex -> nearest point: d distance = unit . d vertex
        yz = state["yz"]
        for (q, nn, d2), (_, _, pq) in zip(state["probes"], probes, strict=True):
            un = (yz[q, wall] - pq[nn]) / np.maximum(d2, 1e-9)[:, None]
            gv = np.einsum("vc,fvcp->fvp", un, js[:, wall]) * wf[q][:, None, None]
            gv = np.where((d2 < 0.5)[None, :, None], gv, 0.0)
            rows.append(w_probe * np.concatenate(list(gv), axis=1))
        rows.append(reg_jac)
        # as a sparse matrix: lsmr's products then skip the threaded BLAS, which costs far
        # more than it gains on a (n, 92) matrix when the cores are busy
        return csr_matrix(np.concatenate(rows, axis=0))

    x = np.tile(_free(base), n_frames)
    # a box for the free numbers only (control points of a fitted Bezier lie off the curve)
    lo = np.tile(np.concatenate([[HALF_FLOOR + 0.02], np.tile([-5.0, -3.0], 11)]), n_frames)
    hi = np.tile(np.concatenate([[3.0], np.tile([8.0, 10.0], 11)]), n_frames)
    x = np.clip(x, lo + 1e-6, hi - 1e-6)
    rms0 = _rms(resid(x)[: len(k)])
    for _ in range(2):
        state["js"] = frame_jacobian(x)
        res = least_squares(
            resid,
            x,
            jac=jac,
            bounds=(lo, hi),
            loss="soft_l1",
            f_scale=SCALE,
            max_nfev=30,
            tr_solver="lsmr",
        )
        x = res.x
    frames = np.stack([_marked(x[f * 23 : (f + 1) * 23], base) for f in range(n_frames)])
    return frames, _rms(resid(x)[: len(k)]), rms0, int(len(k))


def _rms(d: np.ndarray) -> float:
    """RMS (m) of distances, each counted up to ``OUTLIER`` (an outlier weighs no more)."""
    return float(np.sqrt(np.mean(np.minimum(d, OUTLIER) ** 2)))


def frames_csv_text(frames: np.ndarray) -> str:
    """ImageJ-style CSV (`` ,X,Y,Slice``) of normalized marked frames (F, 20, 2), pixels of
    1 / PX_PER_M m, image y down; read back by :func:`track_builder.spec.read_marked_points`
    and :func:`track_builder.sections.normalize_marked` to the same points."""
    foot = np.array([-(HALF_FLOOR + FILLET_R), FILLET_R])  # point 4, the inner wall foot
    rows = [" ,X,Y,Slice"]
    n = 0
    for f, m in enumerate(frames, start=1):
        px = (m - foot) * PX_PER_M
        for x, yv in zip(px[:, 0] + _ORIGIN_PX[0], _ORIGIN_PX[1] - px[:, 1], strict=True):
            n += 1
            rows.append(f"{n},{x:.1f},{yv:.1f},{f}")
    return "\n".join(rows) + "\n"
