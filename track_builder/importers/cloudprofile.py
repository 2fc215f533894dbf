"""The profile line of a cloud: its two ends, then floor centres marched between the wall faces."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree
from tqdm import tqdm

STEP = 1.0  # m, marching step
WALL_FACE = 0.75  # m, inner face of the standard section's side wall from the centre
KAPPA_SIDE = 0.002  # 1/m: above this the marched line is in a curve (inner side known)


def find_ends(pts: np.ndarray, voxel: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The two ends of the ribbon (3D points, m), higher first: voxels, double BFS sweep."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    v = np.floor(pts / voxel).astype(np.int64)
    keys, inv, counts = np.unique(v, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    good = counts[inv] >= 3  # lone outliers do not join voxels
    keys_ok = counts >= 3
    index = {tuple(k): j for j, k in enumerate(keys) if keys_ok[j]}
    rows, cols = [], []
    offs = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if a or b or c]
    for k, j in index.items():
        for o in offs:
            m = index.get((k[0] + o[0], k[1] + o[1], k[2] + o[2]))
            if m is not None:
                rows.append(j)
                cols.append(m)
    n = len(keys)
    g = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)).tocsr()
    _, lab = connected_components(g, directed=False)
    sizes = np.bincount(lab[keys_ok], minlength=lab.max() + 1)
    big = int(np.argmax(sizes))
    start = int(np.nonzero((lab == big) & keys_ok)[0][0])

    def far(a: int) -> tuple[int, np.ndarray]:
        order, pred = breadth_first_order(g, a, directed=False)
        depth = np.full(n, -1)
        depth[a] = 0
        for j in order[1:]:
            depth[j] = depth[pred[j]] + 1
        return int(np.argmax(depth)), depth

    a, _ = far(start)
    b, depth = far(a)
    centre = np.zeros((n, 3))
    np.add.at(centre, inv[good], pts[good])
    centre /= np.maximum(counts, 1)[:, None]
    near_a = depth <= 3  # voxels near each end (depth from a)
    near_b = (depth >= depth[b] - 3) & (depth >= 0)
    pa = centre[near_a & keys_ok].mean(axis=0)
    pb = centre[near_b & keys_ok].mean(axis=0)
    # the track runs from the higher end
    return (pa, pb) if pa[2] >= pb[2] else (pb, pa)


def _centre_in_slab(
    pts: np.ndarray,
    c: np.ndarray,
    th: float,
    grade: float,
    kappa: float = 0.0,
    half: float = 0.5 * STEP,
) -> tuple[np.ndarray, float] | None:
    """Floor centre (x, y, z) near c in the slab (+-half m) across heading th (rad), with
    the line's curvature kappa (1/m) there, or None (a hole, or no floor between walls)."""
    t = np.array([math.cos(th), math.sin(th)])
    lv = np.array([-t[1], t[0]])
    d = pts[:, :2] - c[:2]
    along = d @ t
    lat = d @ lv
    z = pts[:, 2] - c[2] - grade * along
    m = (np.abs(along) < half) & (np.abs(lat) < 2.5) & (np.abs(z) < 1.5)
    along, lat, z = along[m], lat[m], z[m]
    floor = np.abs(lat) < 0.4
    if floor.sum() < 10 or abs(float(np.median(along[floor]))) > 0.3:
        return None  # no floor here, or only at one side of the slab (the cloud's end)
    zf = float(np.median(z[floor]))
    h = z - zf
    # each side wall's face: lateral position (median) in a low and a high band
    faces = {}
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        out = sgn * lat > 0.55
        lo = out & (h > 0.17) & (h < 0.3)
        hi = out & (h > 0.4) & (h < 0.55)
        if lo.sum() >= 3 and hi.sum() >= 3:
            a, b = float(np.median(lat[lo])), float(np.median(lat[hi]))
            faces[side] = (0.5 * (a + b), abs(a - b))  # (face, lean over the band)
    vertical = {k: f for k, (f, lean) in faces.items() if lean < 0.05}
    if abs(kappa) > KAPPA_SIDE:
        # in a curve the inner wall (the side of the centre of curvature) is the standard
        # vertical one; the outer wall runs out, and in a clothoid it is still nearly vertical
        inner = "left" if kappa > 0 else "right"
        if inner not in vertical:
            return None
        off = vertical[inner] - WALL_FACE if inner == "left" else vertical[inner] + WALL_FACE
        limit = 0.3
    elif not vertical:
        return None
    else:
        wl, wr = vertical.get("left"), vertical.get("right")
        if wl is not None and wr is not None:
            lean = faces["right"][1] - faces["left"][1]
            if abs(lean) < 0.015:
                off = 0.5 * (wl + wr)  # a straight (or a wall that barely runs out yet)
            else:
                # a curve begins: the outer wall leans out (whatever the prediction's error)
                off = wl - WALL_FACE if lean > 0 else wr + WALL_FACE
        elif wl is not None:
            off = wl - WALL_FACE
        else:
            off = wr + WALL_FACE
        # one wall alone may be the outer one where the inner lies in a hole: trust it only
        # when it agrees with the prediction
        limit = 0.08 if len(vertical) == 1 else 0.3
    if abs(off) > limit:  # no 1 m step moves the line sideways that much
        return None
    q = c[:2] + off * lv
    return np.array([q[0], q[1], c[2] + zf]), len(vertical)


def _march(tree, pts, c, th, grade, progress: bool, what: str) -> list[np.ndarray]:
    """Floor centres marched in 1 m steps from c along heading th (rad) until the data ends."""
    out: list[np.ndarray] = []
    misses = 0
    max_steps = int(3 * np.ptp(pts[:, :2], axis=0).sum() + 100)
    bar = tqdm(desc=what, unit=" m", disable=not progress, leave=False)
    kappa = 0.0
    for _ in range(max_steps):
        loc = pts[tree.query_ball_point(c, 3.0)]
        guess, found = c, False
        for _ in range(2):
            r = _centre_in_slab(loc, guess, th, grade, kappa) if len(loc) else None
            if r is None:
                break
            guess, found = r[0], True
        if not found and len(loc):  # few points: a wider slab
            r = _centre_in_slab(loc, c, th, grade, kappa, 1.5 * STEP)
            if r is not None:
                guess, found = r[0], True
        r = (guess, 0) if found else None
        if r is None:
            misses += 1
            if misses * STEP > 8.0 or len(loc) < 20:  # the end (or a hole > 8 m)
                break
        else:
            misses = 0
            c = r[0]
            out.append(c.copy())
        if len(out) >= 8 and misses == 0:
            # heading, curvature and grade from a quadratic through the last 8 centres
            # (one centre's error moves the prediction little)
            q = np.array(out[-8:])
            u = np.concatenate(
                [[0.0], np.cumsum(np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1))]
            )
            h0 = math.atan2(*(q[-1, 1::-1] - q[0, 1::-1]))
            rot = np.array([[math.cos(h0), math.sin(h0)], [-math.sin(h0), math.cos(h0)]])
            loc2 = (q[:, :2] - q[0, :2]) @ rot.T  # x along the chord, y across
            a2, a1, _ = np.polyfit(loc2[:, 0], loc2[:, 1], 2)
            x_end = loc2[-1, 0]
            slope = 2 * a2 * x_end + a1
            th = h0 + math.atan(slope)
            kappa = 2 * a2 / (1 + slope * slope) ** 1.5
            grade = float(np.polyfit(u, q[:, 2], 1)[0])
        # step on, along the arc the last steps curved
        mid = th + 0.5 * kappa * STEP
        c = c + np.array([STEP * math.cos(mid), STEP * math.sin(mid), grade * STEP])
        th = th + kappa * STEP
        bar.update(1)
    bar.close()
    return out


def march_centres(
    pts: np.ndarray, start: np.ndarray, end: np.ndarray, progress: bool = True
) -> np.ndarray:
    """Profile-line points (n, 3), m: marched from near the start end towards the lower end,
    then from the first of them back to the start end."""
    tree = cKDTree(pts)
    # first heading: towards the points 5-10 m along the ribbon from the start
    near = pts[tree.query_ball_point(start, 10.0)]
    far = near[np.linalg.norm(near - start, axis=1) > 5.0]
    d = (far.mean(axis=0) if len(far) else end) - start
    th = math.atan2(d[1], d[0])
    grade = d[2] / max(math.hypot(d[0], d[1]), 1e-6)
    c = start.copy()
    # settle onto the floor: the start estimate may lie on a wall
    for _ in range(5):
        loc = pts[tree.query_ball_point(c, 3.0)]
        r = _centre_in_slab(loc, c, th, grade)
        if r is not None:
            c = r[0]
    fwd = _march(tree, pts, c, th, grade, progress, "profile line")
    if len(fwd) < 6:
        return np.array(fwd)
    q = np.array(fwd[:6])
    dq = q[0] - q[5]
    back = _march(
        tree,
        pts,
        q[0] + 0.2 * dq,
        math.atan2(dq[1], dq[0]),
        dq[2] / max(math.hypot(dq[0], dq[1]), 1e-6),
        progress,
        "profile line (start)",
    )
    return np.array(back[::-1] + fwd)
