"""Fusion of the descents' estimates on a common station grid: mean and spread (step 5)."""

from __future__ import annotations

import math

import numpy as np

GRID_STEP = 1.0  # m between fused stations


def rigid_plan_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (2, 2) and shift (2,) taking src (n, 2) onto dst (n, 2), least squares
    (Kabsch: the SVD of the cross-covariance, no reflection)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(u @ vt))
    r = (u @ np.diag([1.0, d]) @ vt).T
    return r, cd - r @ cs


def fuse(
    ests: list[dict[str, np.ndarray]],
    marks: tuple[tuple[str, float, float], ...],
    *,
    start_elevation: float | None = None,
    finish_elevation: float | None = None,
) -> dict[str, np.ndarray]:
    """Fuse the descents' estimates on a common station grid (:mod:`.descents`, step 5):
    station, line xyz (mean), its plan and elevation sigma, speed, height on the wall and
    lateral offset (means and sigmas), the gyro's curvature (mean, 1/m), and each descent's
    aligned line (k, n, 3)."""
    lo = max(math.ceil(float(e["s"][0])) for e in ests)
    hi = min(math.floor(float(e["s"][-1])) for e in ests)
    grid = np.arange(lo, hi + 1e-9, GRID_STEP)
    s_first, s_last = marks[0][1], marks[-1][1]
    lines, speeds, walls, lats, kappas = [], [], [], [], []
    for e in ests:
        s = np.maximum.accumulate(e["s"])
        keep = np.concatenate([[True], np.diff(s) > 1e-6])
        s = s[keep]
        lines.append(np.column_stack([np.interp(grid, s, e["line"][keep, i]) for i in range(3)]))
        speeds.append(np.interp(grid, s, e["v"][keep]))
        walls.append(np.interp(grid, s, e["wall"][keep]))
        lats.append(np.interp(grid, s, e["u"][keep]))
        kappas.append(np.interp(grid, s, e["kappa"][keep]))
    ref = lines[0]
    for i, ln in enumerate(lines):
        r, sh = rigid_plan_fit(ln[:, :2], ref[:, :2])
        ln = ln.copy()
        ln[:, :2] = ln[:, :2] @ r.T + sh
        z0 = float(np.interp(s_first, grid, ln[:, 2]))
        # without a known start elevation the first timing point is at elevation 0
        ln[:, 2] += (start_elevation if start_elevation is not None else 0.0) - z0
        if finish_elevation is not None and s_last > s_first:
            z1 = float(np.interp(s_last, grid, ln[:, 2]))
            ln[:, 2] += (finish_elevation - z1) * (grid - s_first) / (s_last - s_first)
        lines[i] = ln
    stack = np.stack(lines)
    k = len(ests)
    mean = stack.mean(axis=0)
    spread = np.sqrt(((stack - mean) ** 2).sum(axis=0) / max(k - 1, 1))
    sq = math.sqrt(k)
    sp, wl, lt = np.stack(speeds), np.stack(walls), np.stack(lats)
    return {
        "station": grid,
        "xyz": mean,
        "plan_sigma": np.hypot(spread[:, 0], spread[:, 1]) / sq,
        "z_sigma": spread[:, 2] / sq,
        "speed": sp.mean(axis=0),
        "speed_sigma": sp.std(axis=0, ddof=1 if k > 1 else 0) / sq,
        "wall": wl.mean(axis=0),
        "wall_max": wl.max(axis=0),
        "wall_sigma": wl.std(axis=0, ddof=1 if k > 1 else 0) / sq,
        "lateral": lt.mean(axis=0),
        "kappa": np.mean(kappas, axis=0),
        "lines": stack,
    }
