"""Point clouds sampled from a built track's true surface (the importers' ground truth).

Noise model (a terrestrial laser scan or drone photogrammetry of the ice): points uniform
over the surface's area with a density that varies along the track by a factor 0.3-1.7
(a sine of 150 m wavelength: scanner stations far apart), Gaussian noise of 15 mm
standard deviation in each axis (photogrammetry reaches 2-4 cm, a scanner a few mm),
0.5 % outliers 0.1-1.0 m off the surface (snow, people, rails), and holes: one
3 m x 1.5 m patch without points every 60 m, on alternate sides (occlusion). Written in
chunks, so 10^7 points need little memory.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..files import atomic_output, check_target, make_folder, write_atomic

CLOUD_NOISE = {
    "sigma_m": 0.015,
    "outlier_fraction": 0.005,
    "outlier_offset_m": [0.1, 1.0],
    "density_factor": [0.3, 1.7],
    "holes": "3 m x 1.5 m every 60 m",
}
CHUNK = 500_000


def _sample_chunk(grid, cum_area: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """n points uniform by weight over the grid's quads (bilinear), plus noise, outliers,
    holes (points in holes dropped, so fewer than n come back)."""
    k_n, i_n = grid.points.shape[:2]
    cell = np.searchsorted(cum_area, rng.random(n) * cum_area[-1])
    k, i = np.divmod(cell, i_n - 1)
    a, b = rng.random(n)[:, None], rng.random(n)[:, None]
    p = grid.points
    pts = (1 - a) * ((1 - b) * p[k, i] + b * p[k, i + 1]) + a * (
        (1 - b) * p[k + 1, i] + b * p[k + 1, i + 1]
    )
    s = grid.s[k] + a[:, 0] * (grid.s[k + 1] - grid.s[k])
    u = grid.u[k, i] + b[:, 0] * (grid.u[k, i + 1] - grid.u[k, i])
    # holes: 3 m along x 1.5 m across, every 60 m, left and right in turn
    ph = np.mod(s - grid.s[0], 60.0)
    side = np.where(np.mod(np.floor((s - grid.s[0]) / 60.0), 2) == 0, 1.0, -1.0)
    hole = (ph > 30.0) & (ph < 33.0) & (side * u > 0.3) & (side * u < 1.8)
    pts = pts[~hole]
    m = len(pts)
    pts = pts + rng.normal(0.0, CLOUD_NOISE["sigma_m"], (m, 3))
    out = rng.random(m) < CLOUD_NOISE["outlier_fraction"]
    off = rng.uniform(*CLOUD_NOISE["outlier_offset_m"], out.sum()) * rng.choice([-1, 1], out.sum())
    d = rng.normal(size=(out.sum(), 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts[out] += d * off[:, None]
    return pts


def sample_cloud(
    track, path: str | Path, n_points: int, seed: int = 0, *, force: bool = False
) -> Path:
    """Write about n_points points sampled from track's surface to path (.ply .las .laz .xyz),
    with the noise model of this module; returns the path. The file appears whole or not at
    all; an existing one is refused unless ``force`` (:func:`track_builder.files.atomic_output`)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".ply", ".las", ".laz", ".xyz"):
        raise ValueError(f"unknown cloud format {suffix}")
    check_target(path, force=force, what="point cloud")
    make_folder(path.parent)
    grid = track.grid
    p = grid.points
    # quad areas (K-1, I-1), times the density factor along the track
    e1 = p[1:, :-1] - p[:-1, :-1]
    e2 = p[:-1, 1:] - p[:-1, :-1]
    area = np.linalg.norm(np.cross(e1, e2), axis=-1)
    lo, hi = CLOUD_NOISE["density_factor"]
    dens = 0.5 * (lo + hi) + 0.5 * (hi - lo) * np.sin(2 * np.pi * (grid.s[:-1] - grid.s[0]) / 150)
    cum = np.cumsum((area * dens[:, None]).ravel())
    rng = np.random.default_rng(seed)
    chunks = [CHUNK] * (n_points // CHUNK) + ([n_points % CHUNK] if n_points % CHUNK else [])
    bar = tqdm(chunks, desc=f"cloud {path.name}", unit="chunk", leave=False)
    if suffix == ".ply":
        import trimesh

        pts = np.concatenate([_sample_chunk(grid, cum, n, rng) for n in bar])
        write_atomic(path, trimesh.PointCloud(pts).export(file_type="ply"), force=force)
    elif suffix in (".las", ".laz"):
        import laspy

        header = laspy.LasHeader(point_format=0, version="1.2")
        header.scales = np.array([0.001, 0.001, 0.001])
        header.offsets = np.floor(p.reshape(-1, 3).min(axis=0))
        with (
            atomic_output(path, force=force) as fh,
            laspy.open(
                fh, mode="w", header=header, do_compress=suffix == ".laz", closefd=False
            ) as w,
        ):
            for n in bar:
                c = _sample_chunk(grid, cum, n, rng)
                rec = laspy.ScaleAwarePointRecord.zeros(len(c), header=header)
                rec.x, rec.y, rec.z = c[:, 0], c[:, 1], c[:, 2]
                w.write_points(rec)
    else:
        with atomic_output(path, force=force, text=True) as fh:
            for n in bar:
                np.savetxt(fh, _sample_chunk(grid, cum, n, rng), fmt="%.4f")
    return path
