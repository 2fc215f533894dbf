"""Import of a point cloud of the track surface (.ply, .las/.laz, .xyz) -> a track spec.

Formats: ``.ply`` vertices (read with trimesh), ``.las``/``.laz`` (laspy, read in chunks;
``.laz`` needs a LAZ backend such as lazrs), ``.xyz`` text with ``x y z`` per line
(whitespace separated, further columns ignored, ``#`` comments; read in chunks). Metres,
z up. The track runs from the higher end of the cloud to the lower.

Method (two passes over the points, each in chunks of ``CHUNK``; memory bounded by the
kept sample, ``SAMPLE`` points):

1. pass 1 keeps an evenly strided sample of the points (the stride doubles whenever the
   sample is full: deterministic, bounded);
2. the ends: the sample in 1 m voxels, connected (26-neighbours), the two ends of the
   ribbon by a double breadth-first sweep; the start is the higher one;
3. the profile line by marching 1 m steps from the start: in a 1 m slab across the
   predicted heading, the floor height is the median of the points near the centre, and
   the inner face of each side wall is the median lateral position of the points 0.2-0.5 m
   above the floor; the centre is 0.75 m (the standard section's half width between the
   wall faces) in from the wall nearer the centre (in a curve the inner side keeps the
   standard section, the outer wall runs out), or midway on a straight; a step without
   both walls is predicted from the last steps and not recorded (a hole);
4. the centres are fitted as an alignment (track_builder.importers.linefit and the
   elevation table of track_builder.importers.alignment);
5. per curve the outer wall height of the parametric section (the only free parameter of
   the builder's parametric section) by a bounded 1-D robust fit of the section to the
   sampled points in the curve, expressed in the fitted line's moving frame (y along L, z
   along U);
6. pass 2: every point's distance to the built surface in its section plane (points more
   than ``OUTLIER`` from it are counted as outliers and left out of the RMS).
"""

from __future__ import annotations

import hashlib
import io
import math
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree
from tqdm import tqdm

from ..assembly import CURVE_SECTIONS, curve_frames, section_shapes
from ..centerline import CenterLine
from ..errors import TrackSpecError
from ..files import open_input
from ..layout import parse_checked_spec
from ..spec import load_spec, parse_spec
from ..track import Track, build_track
from .alignment import design_speed_rule, fit_elevation
from .linefit import fit_plan
from .specwrite import spec_dict, write_spec

CHUNK = 1_000_000  # points per chunk read
SAMPLE = 1_500_000  # points kept for the line and section fit
STEP = 1.0  # m, marching step
WALL_FACE = 0.75  # m, inner face of the standard section's side wall from the centre
KAPPA_SIDE = 0.002  # 1/m: above this the marched line is in a curve (inner side known)
OUTLIER = 0.10  # m off the fitted surface: counted as an outlier
FORMATS = (".ply", ".las", ".laz", ".xyz", ".txt")


def iter_chunks(path: str | Path, chunk: int = CHUNK) -> Iterator[np.ndarray]:
    """Yield (n, 3) float64 chunks of the cloud's points; TrackSpecError on a bad file."""
    path = Path(path)
    fname = path.name
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise TrackSpecError(fname, "(file)", f"a point cloud {list(FORMATS)}", suffix)
    # a regular file (no FIFO, device or folder); clouds are large: no size cap
    open_input(path, "point cloud", None, TrackSpecError).close()
    if suffix in (".las", ".laz"):
        import laspy

        try:
            with laspy.open(path) as r:
                for pts in r.chunk_iterator(chunk):
                    yield np.column_stack([pts.x, pts.y, pts.z]).astype(float)
        except laspy.errors.LaspyException as e:
            raise TrackSpecError(fname, "(file)", "a LAS/LAZ file laspy can read", str(e)) from None
    elif suffix == ".ply":
        import trimesh

        try:
            obj = trimesh.load(path, process=False)
        except Exception as e:  # noqa: BLE001 - trimesh raises many kinds on a bad file
            raise TrackSpecError(fname, "(file)", "a PLY file trimesh can read", str(e)) from None
        v = np.asarray(getattr(obj, "vertices", np.zeros((0, 3))), dtype=float)
        for a in range(0, len(v), chunk):
            yield v[a : a + chunk]
    else:
        yield from _xyz_fast(path, chunk)


def _xyz_fast(path: Path, chunk: int) -> Iterator[np.ndarray]:
    """.xyz chunks by pandas' C parser; on a bad line, the line reader names the row."""
    import pandas as pd

    done = 0
    try:
        reader = pd.read_csv(
            path,
            sep=r"\s+",
            header=None,
            comment="#",
            usecols=[0, 1, 2],
            dtype=float,
            chunksize=chunk,
            engine="c",
        )
        for df in reader:
            a = df.to_numpy(dtype=float)
            if not np.isfinite(a).all():
                raise ValueError("non-finite value")
            done += len(a)
            yield a
    except (ValueError, IndexError, pd.errors.ParserError, UnicodeDecodeError):
        # find and name the bad row (the chunks before it were good)
        for k, a in enumerate(_xyz_chunks(path, chunk)):
            if k * chunk >= done:
                yield a


def _xyz_chunks(path: Path, chunk: int) -> Iterator[np.ndarray]:
    row = 0
    buf: list[list[float]] = []
    raw = open_input(path, "point cloud", None, TrackSpecError)
    with io.TextIOWrapper(raw, encoding="utf-8") as fh:
        try:
            for line in fh:
                row += 1
                t = line.split("#", 1)[0].split()
                if not t:
                    continue
                try:
                    xyz = [float(t[0]), float(t[1]), float(t[2])]
                except (ValueError, IndexError):
                    raise TrackSpecError(
                        path.name, f"row {row}", "three numbers x y z", line.strip()[:40]
                    ) from None
                if not all(map(math.isfinite, xyz)):
                    raise TrackSpecError(path.name, f"row {row}", "finite x y z", line.strip())
                buf.append(xyz)
                if len(buf) >= chunk:
                    yield np.array(buf)
                    buf = []
        except UnicodeDecodeError as e:
            raise TrackSpecError(
                path.name, f"row {row + 1}", "UTF-8 text", f"undecodable byte {e.start}"
            ) from None
    if buf:
        yield np.array(buf)


def read_sample(path: str | Path, cap: int = SAMPLE, progress: bool = True) -> tuple:
    """Pass 1: (sample (m, 3), number of points, stride): every stride-th point, m <= cap."""
    kept: list[np.ndarray] = []
    n_kept = 0
    stride = 1
    total = 0
    bar = tqdm(desc=f"read {Path(path).name}", unit=" pts", unit_scale=True, disable=not progress)
    for c in iter_chunks(path):
        bad = ~np.isfinite(c).all(axis=1)
        if bad.any():
            raise TrackSpecError(
                Path(path).name, f"point {total + int(np.argmax(bad))}", "finite x, y, z"
            )
        idx = np.arange(total, total + len(c))
        kept.append(c[idx % stride == 0])
        n_kept += len(kept[-1])
        total += len(c)
        while n_kept > cap:
            stride *= 2
            # the kept points are the multiples of the old stride, in order, from index 0:
            # every other one is a multiple of the new stride
            allp = np.concatenate(kept)[::2]
            kept = [allp]
            n_kept = len(allp)
        bar.update(len(c))
    bar.close()
    if total < 1000:
        raise TrackSpecError(Path(path).name, "(points)", "at least 1000 points", total)
    return np.concatenate(kept), total, stride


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


def section_coords(line: CenterLine, grid_s: np.ndarray, pts: np.ndarray) -> tuple:
    """(k, y, z): for points (n, 3) the nearest section index of grid_s and their
    coordinates in that section's plane (y along L, z along U), m."""
    c = line.position(grid_s)
    tree = cKDTree(c)
    _, k = tree.query(pts)
    d = pts - c[k]
    _, lv, uv = line.frame(grid_s[k])
    return k, np.einsum("ij,ij->i", d, lv), np.einsum("ij,ij->i", d, uv)


def polyline_distance(yz: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Distance (n,) of points (y, z) to their section polylines yz (n, 80, 2), m."""
    a = yz[:, :-1]
    e = yz[:, 1:] - a
    p = np.stack([y, z], axis=1)[:, None, :] - a
    ee = np.maximum(np.einsum("nij,nij->ni", e, e), 1e-12)
    t = np.clip(np.einsum("nij,nij->ni", p, e) / ee, 0.0, 1.0)
    q = p - t[..., None] * e
    return np.sqrt(np.min(np.einsum("nij,nij->ni", q, q), axis=1))


def _curve_wall_fit(spec, line, j: int, pts: np.ndarray) -> tuple[float, float, int]:
    """Outer wall height (m) of curve segment j fitted to the points in the curve, and the
    RMS (m) and number of points used.

    Two-sided robust (soft-L1, 2 cm) distance: the points on the outer side to the section,
    and the outer wall's vertices at 40 sections to the nearest point near that section, so
    a wall taller than the data costs as much as one lower."""
    seg = spec.segments[j]
    a, b = line.seg_start[j], line.seg_start[j + 1]
    s = a + (b - a) * np.arange(CURVE_SECTIONS + 1) / CURVE_SECTIONS
    k, y, z = section_coords(line, s, pts)
    outer = -1.0 if seg.direction == "left" else 1.0  # the outer wall's side (sign of y)
    keep = (k > 0) & (k < len(s) - 1) & (outer * y > 0.6) & (outer * y < 5.0) & (z > -0.5)
    k, y, z = k[keep], y[keep], z[keep]
    if len(k) < 50:
        return seg.wall_height, math.nan, int(len(k))
    if len(k) > 5000:
        sel = np.linspace(0, len(k) - 1, 5000).astype(int)
        k, y, z = k[sel], y[sel], z[sel]
    probe = np.unique(np.linspace(CURVE_SECTIONS * 0.3, CURVE_SECTIONS * 0.7, 40).astype(int))
    trees = {}
    for q in probe:
        m = np.abs(s[k] - s[q]) < 0.3
        if m.sum() >= 20:
            trees[q] = cKDTree(np.column_stack([y[m], z[m]]))
    half = np.arange(0, 40) if seg.direction == "left" else np.arange(40, 80)
    f = 0.02

    def soft(d: np.ndarray) -> float:
        return float(np.mean(2 * f * f * (np.sqrt(1 + (np.minimum(d, 0.3) / f) ** 2) - 1)))

    def cost(h: float) -> float:
        segs = list(spec.segments)
        segs[j] = replace(seg, wall_height=float(h))
        sp = replace(spec, segments=tuple(segs))
        fr = {j: curve_frames(sp)[j]}
        yz = section_shapes(sp, line, s, np.full(len(s), j), fr)
        c1 = soft(polyline_distance(yz[k], y, z))
        c2 = [soft(tr.query(yz[q, half])[0]) for q, tr in trees.items()]
        return c1 + (float(np.mean(c2)) if c2 else 0.0)

    res = minimize_scalar(cost, bounds=(1.0, 6.0), method="bounded", options={"xatol": 0.003})
    return float(res.x), math.sqrt(res.fun), int(len(k))


class SurfaceIndex:
    """Distance of points to a built track's surface: the nearest grid vertex (KD-tree over
    all section points) picks the section k and point i; the distance is then to the
    section polyline's segments i-3..i+2 in section k's plane (y along L, z along U)."""

    def __init__(self, track: Track) -> None:
        self.grid = track.grid
        self.yz = track.yz
        self.line = track.centerline
        k_n, i_n = self.grid.points.shape[:2]
        self.i_n = i_n
        self.tree = cKDTree(self.grid.points.reshape(-1, 3), balanced_tree=False)
        self.c = self.line.position(self.grid.s)
        _, self.lv, self.uv = self.line.frame(self.grid.s)

    def distance(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(distance (n,) m, section index (n,)) of points p (n, 3)."""
        _, j = self.tree.query(p)
        k, i = np.divmod(j, self.i_n)
        d = p - self.c[k]
        y = np.einsum("ij,ij->i", d, self.lv[k])
        z = np.einsum("ij,ij->i", d, self.uv[k])
        i0 = np.clip(i - 3, 0, self.i_n - 7)
        idx = i0[:, None] + np.arange(7)[None, :]
        yz = self.yz[k[:, None], idx]  # (n, 7, 2)
        return polyline_distance(yz, y, z), k


def surface_residuals(track: Track, path: str | Path, progress: bool = True) -> dict:
    """Pass 2: distance of every point to the built surface (SurfaceIndex), m."""
    index = SurfaceIndex(track)
    last = len(track.grid.s) - 1
    sq = 0.0
    n_in = n_out = 0
    hist = np.zeros(200)
    bar = tqdm(desc="surface error", unit=" pts", unit_scale=True, disable=not progress)
    for c in iter_chunks(path):
        for a in range(0, len(c), 200_000):
            dist, k = index.distance(c[a : a + 200_000])
            dist = dist[(k > 0) & (k < last)]  # beyond the ends: not on this surface
            good = dist <= OUTLIER
            sq += float(np.sum(dist[good] ** 2))
            n_in += int(good.sum())
            n_out += int((~good).sum())
            hist += np.histogram(np.minimum(dist, 0.2), 200, (0.0, 0.2))[0]
        bar.update(len(c))
    bar.close()
    cdf = np.cumsum(hist) / max(hist.sum(), 1)
    return {
        "surface_residual_rms": math.sqrt(sq / max(n_in, 1)),
        "surface_residual_p95": float(np.searchsorted(cdf, 0.95) * 0.001),
        "surface_points": n_in,
        "surface_outliers": n_out,
    }


def import_cloud(
    path: str | Path,
    out: str | Path,
    *,
    name: str | None = None,
    start: float | None = None,
    finish: float | None = None,
    preview: str | Path | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict:
    """Fit a track spec to a point cloud and write it to ``out`` (existing files refused
    unless ``force``); returns the report (m)."""
    path = Path(path)
    sample, total, stride = read_sample(path, progress=progress)
    a, b = find_ends(sample)
    centres = march_centres(sample, a, b, progress=progress)
    if len(centres) < 20:
        raise TrackSpecError(
            path.name, "(points)", "a track surface with a floor and two side walls", "none found"
        )
    st = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres[:, :2], axis=0), axis=1))])
    plan = fit_plan(st, centres[:, :2], noise=0.01)
    s0, s1 = plan.station0, plan.station0 + plan.length
    knots, zt, rz = fit_elevation(plan.stations, centres[:, 2], s0, s1, 5.0)
    curves = [
        {"design_speed": design_speed_rule(1 / abs(c.kappa)), "wall_height": 3.0}
        for c in plan.curves
    ]
    name = name or Path(out).stem
    spec_d = spec_dict(name, plan, (knots, zt), curves, start=start, finish=finish)
    spec = parse_checked_spec(spec_d | {"source": {}}, f"{name}.toml")
    line = CenterLine(spec)
    walls = []
    for j, g in enumerate(spec.segments):
        if g.kind == "curve":
            walls.append(_curve_wall_fit(spec, line, j, sample))
    for c, (h, _, _) in zip(curves, walls, strict=True):
        c["wall_height"] = h
    spec_d = spec_dict(name, plan, (knots, zt), curves, start=start, finish=finish)
    sha = hashlib.sha256()
    with open_input(path, "point cloud", None, TrackSpecError) as fh:
        for blk in iter(lambda: fh.read(1 << 22), b""):
            sha.update(blk)
    rp = np.linalg.norm(plan.residuals, axis=1)
    source = {
        "kind": "cloud",
        "file": path.name,
        "sha256": sha.hexdigest(),
        "points": total,
        "sample_stride": stride,
        "plan": "profile line marched along the floor between the wall faces, fitted as "
        "straights, clothoids and arcs (track_builder.importers.cloud)",
        "elevation": "floor height at the line, table rows 5 m apart (least squares)",
        "plan_residual_rms_m": float(np.sqrt(np.mean(rp**2))),
        "elevation_residual_rms_m": float(np.sqrt(np.mean(rz**2))),
        "curves": [
            f"C{k + 1}: wall_height {c['wall_height']:.3f} m fitted to {n} points "
            f"({r * 100:.1f} cm RMS); design_speed {c['design_speed']:.2f} m/s from rule 4 "
            "(not in the surface: the parametric section does not depend on it)"
            for k, (c, (_, r, n)) in enumerate(zip(curves, walls, strict=True))
        ],
    }
    spec_d["source"] = source
    tmp_spec = parse_spec(spec_d, f"{name}.toml")
    track = build_track(tmp_spec, progress=progress)
    surf = surface_residuals(track, path, progress=progress)
    source.update({k + "_m" if "residual" in k else k: v for k, v in surf.items()})
    header = (
        f"Track {name}: imported from the point cloud {path.name} "
        f"(skeleton track import cloud).\nSurface residual "
        f"{surf['surface_residual_rms'] * 100:.1f} cm RMS over {surf['surface_points']} points; "
        "see [source]."
    )
    write_spec(spec_d, out, header, force=force)
    rep = {
        "points": total,
        "sample": len(sample),
        "centres": len(centres),
        "plan_residual_rms": source["plan_residual_rms_m"],
        "plan_residual_max": float(rp.max()),
        "elevation_residual_rms": source["elevation_residual_rms_m"],
        "elevation_residual_max": float(np.abs(rz).max()),
        "curves": len(plan.curves),
        "length": plan.length,
        "wall_heights": [c["wall_height"] for c in curves],
        "spec": str(out),
        "name": name,
        "source": "cloud",
        "input": str(path),
        **surf,
    }
    if preview:
        rep["preview"] = str(
            _preview(load_spec(out), track, sample, centres, plan, rz, preview, force)
        )
    return rep


def _preview(spec, track, sample, centres, plan, rz, path, force: bool = False) -> Path:
    from .preview import write_fit_preview

    line = track.centerline
    grid = track.grid
    secs = []
    picks = [0.5 * (c.s_arc_start + c.s_arc_end) for c in line.curves[:2]]
    picks.append(0.5 * (line.s0 + (line.curves[0].s_entry if line.curves else line.s_end)))
    for s in picks:
        kk = int(np.clip(np.searchsorted(grid.s, s), 0, len(grid.s) - 1))
        c = line.position(grid.s[kk : kk + 1])[0]
        near = sample[np.linalg.norm(sample - c, axis=1) < 6.0]
        k, y, z = section_coords(line, grid.s, near)
        m = np.abs(grid.s[k] - grid.s[kk]) < 0.5
        d = polyline_distance(track.yz[k[m]], y[m], z[m])
        secs.append((float(grid.s[kk]), np.column_stack([y[m], z[m]]), track.yz[kk], d))
    return write_fit_preview(
        line,
        path,
        xy=centres[:, :2],
        station=plan.stations,
        plan_residual=np.linalg.norm(plan.residuals, axis=1),
        z_residual=rz,
        title=f"{spec.name} (marched centres)",
        sections=secs,
        force=force,
    )
