"""Synthetic section grids with exactly known geometry, for tests and benchmarks.

The standard straight section (1.25 m floor, 0.125 m fillets, 0.475 m walls) sampled by arc
length, its exact profile and distance function, and paths to sweep it along (straight,
banked straight, banked arc, a wavy descent). No track spec is involved: a grid comes
straight from the formulas, so a test can compare the surface queries with the exact answer.
The profile takes other dimensions too (a wider floor, higher walls): every synthetic channel
of the tests is this one section shape (flat floor, quarter-circle fillets, vertical walls).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from track_builder.grid import SectionGrid

FLOOR_HALF = 0.625  # m, half width of the flat floor of the standard straight section
FILLET_R = 0.125  # m, radius of the quarter circle between floor and wall
WALL_H = 0.475  # m, height of the vertical wall above the fillet

Path = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


def standard_section(
    n_floor: int = 12, n_fillet: int = 12, n_wall: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """The standard straight section sampled by arc length, 2 (n_floor + n_fillet + n_wall) points.

    Returns w (I,) arc length from the centre, m, + left (i = 0 at the top of the right wall),
    and yz (I, 2) the section's (lateral + left, height above the floor) coordinates, m.
    Floor points are uniform across the centre; the fillet gets n_fillet intervals.
    """
    arc = 0.5 * np.pi * FILLET_R
    floor = FLOOR_HALF * (np.arange(1, n_floor + 1) - 0.5) / (n_floor - 0.5)
    fillet = FLOOR_HALF + arc * np.arange(1, n_fillet + 1) / n_fillet
    wall = FLOOR_HALF + arc + WALL_H * np.arange(1, n_wall + 1) / n_wall
    half = np.concatenate([floor, fillet, wall])
    w = np.concatenate([-half[::-1], half])
    return w, standard_profile_yz(w)


def standard_profile_yz(
    w: np.ndarray,
    floor_half: float = FLOOR_HALF,
    fillet_r: float = FILLET_R,
) -> np.ndarray:
    """Exact point (y, z) (n, 2), m, of the standard section at arc length w (n,), m, + left;
    ``floor_half`` and ``fillet_r`` (m) give another floor width or fillet (the wall, straight
    up from the fillet, is as high as ``w`` reaches)."""
    w = np.asarray(w, dtype=np.float64)
    a = np.abs(w)
    arc = 0.5 * np.pi * fillet_r
    y = np.where(a <= floor_half, a, 0.0)
    z = np.zeros_like(a)
    on_fillet = (a > floor_half) & (a <= floor_half + arc)
    phi = (a - floor_half) / fillet_r
    y = np.where(on_fillet, floor_half + fillet_r * np.sin(phi), y)
    z = np.where(on_fillet, fillet_r * (1.0 - np.cos(phi)), z)
    on_wall = a > floor_half + arc
    y = np.where(on_wall, floor_half + fillet_r, y)
    z = np.where(on_wall, fillet_r + (a - floor_half - arc), z)
    return np.column_stack([np.sign(w) * y, z])


def standard_profile_distance(y: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Unsigned distance, m, from section-plane points (y, z) to the exact standard profile."""
    a = np.abs(np.asarray(y, dtype=np.float64))
    z = np.asarray(z, dtype=np.float64)
    d_floor = np.hypot(np.maximum(a - FLOOR_HALF, 0.0), z)
    cy, cz = FLOOR_HALF, FILLET_R
    ang = np.arctan2(a - cy, cz - z)  # 0 at the bottom of the fillet, pi/2 at the wall
    r = np.hypot(a - cy, z - cz)
    inside = (a >= cy) & (z <= cz)
    d_arc = np.where(inside & (ang >= 0) & (ang <= 0.5 * np.pi), np.abs(r - FILLET_R), np.inf)
    wy = FLOOR_HALF + FILLET_R
    zc = np.clip(z, FILLET_R, FILLET_R + WALL_H)
    d_wall = np.hypot(a - wy, z - zc)
    return np.minimum(np.minimum(d_floor, d_arc), d_wall)


def straight_path(slope: float = 0.0, bank: float = 0.0) -> Path:
    """Straight line descending at ``slope`` (rad) along +X; sections perpendicular to it,
    turned by ``bank`` (rad) about the direction of travel (positive: the left side up)."""

    def path(s: np.ndarray):
        d = np.array([np.cos(slope), 0.0, -np.sin(slope)])
        up = np.array([np.sin(slope), 0.0, np.cos(slope)])
        y = np.array([0.0, 1.0, 0.0])
        left = np.cos(bank) * y + np.sin(bank) * up
        up = -np.sin(bank) * y + np.cos(bank) * up
        c = s[:, None] * d
        return c, np.tile(left, (len(s), 1)), np.tile(up, (len(s), 1))

    return path


def arc_path(radius: float, bank: float = 0.0, slope: float = 0.0) -> Path:
    """Left-turning circular arc of ``radius`` (m) around the origin's +Y side, sections banked
    by ``bank`` (rad, floor tilted up toward the outside) and descending at ``slope`` (rad)."""

    def path(s: np.ndarray):
        th = s / radius
        c = np.column_stack([radius * np.sin(th), radius * (1 - np.cos(th)), -s * np.tan(slope)])
        left = np.column_stack([-np.sin(th), np.cos(th), np.zeros_like(th)])
        up = np.tile([0.0, 0.0, 1.0], (len(s), 1))
        # bank: rotate (left, up) about the tangent so the outside (right) rises and the
        # floor normal tilts toward the centre of the curve
        cb, sb = np.cos(bank), np.sin(bank)
        return c, cb * left - sb * up, sb * left + cb * up

    return path


def wavy_path(amplitude: float = 8.0, wavelength: float = 120.0, slope: float = 0.08) -> Path:
    """A long descending line that swings left and right (plan y = A sin(2 pi x / L))."""

    def path(s: np.ndarray):
        # parameterize by x; s is close to arc length for gentle swings, which is all a
        # synthetic benchmark grid needs (s strictly increasing is what matters)
        x = s
        k = 2 * np.pi / wavelength
        y = amplitude * np.sin(k * x)
        dy = amplitude * k * np.cos(k * x)
        t = np.column_stack([np.ones_like(x), dy, -slope * np.ones_like(x)])
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        left = np.column_stack([-dy, np.ones_like(x), np.zeros_like(x)])
        left /= np.linalg.norm(left, axis=1, keepdims=True)
        up = np.cross(t, left)
        return np.column_stack([x, y, -slope * x]), left, up

    return path


def swept_grid(s: np.ndarray, w: np.ndarray, yz: np.ndarray, path: Path) -> SectionGrid:
    """SectionGrid of the section yz (I, 2) swept along ``path`` at stations s (K,), m."""
    s = np.asarray(s, dtype=np.float64)
    c, left, up = path(s)
    pts = (
        c[:, None, :]
        + yz[None, :, 0, None] * left[:, None, :]
        + yz[None, :, 1, None] * up[:, None, :]
    )
    u = np.broadcast_to(np.asarray(w, dtype=np.float64), (len(s), len(w))).copy()
    return SectionGrid(
        s=s,
        w=np.asarray(w, dtype=np.float64),
        points=pts,
        u=u,
        segment=np.zeros(len(s), dtype=np.int64),
    )


def standard_grid(n_sections: int = 200, ds: float = 0.25, path: Path | None = None) -> SectionGrid:
    """The standard straight section (80 points) swept along ``path`` (default: level line)."""
    w, yz = standard_section()
    return swept_grid(np.arange(n_sections) * ds, w, yz, path or straight_path())
