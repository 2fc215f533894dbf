"""Cloud points in the section planes: the outer wall height fit, the distance to a surface."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.spatial import cKDTree
from tqdm import tqdm

from ..assembly import CURVE_SECTIONS, curve_frames, section_shapes
from ..centerline import CenterLine
from ..track import Track
from .cloudread import iter_chunks

OUTLIER = 0.10  # m off the fitted surface: counted as an outlier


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


def curve_wall_fit(spec, line, j: int, pts: np.ndarray) -> tuple[float, float, int]:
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
