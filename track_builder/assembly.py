"""Assembly (thesis 2.1.2-2.1.3): sections placed along the profile line -> SectionGrid.

Stations: a section every 0.1 m in straights, 500 per curve segment (clothoids included),
equally spaced. The 2D section shape along a curve segment is the thesis's Bezier
interpolation over the curve's frames (equally spaced over the segment) blended point-wise
with the standard section through the clothoids, ``(1 - b) straight + b curve``,
``b = S(|kappa| R)``, S the smoothstep: at both clothoid ends the shape is the standard
section with zero rate of change, so it is C1 in s across every junction. Each section is
then placed with the profile-line frame at its station:
``P(s, i) = C(s) + y_i(s) L(s) + z_i(s) U(s)`` (rotation by theta_d about Z, then theta_s,
then translation), with C the plan-exact, elevation-smoothed profile line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from .assembly_nb import place_nb
from .banking import smoothstep
from .centerline import CenterLine
from .grid import SectionGrid
from .sections import W, bezier_sections, frames_sections, section_u, standard_section

if TYPE_CHECKING:  # annotations only: spec validation builds a CenterLine
    from .spec import TrackSpec

STRAIGHT_SPACING = 0.1  # m between interpolated sections in straights
CURVE_SECTIONS = 500  # interpolated sections per curve segment


@dataclass(frozen=True)
class Assembled:
    """Assembly result: the grid plus the 2D shapes yz (K, 80, 2), m, it was placed from."""

    grid: SectionGrid
    yz: np.ndarray


def section_stations(spec: TrackSpec) -> tuple[np.ndarray, np.ndarray]:
    """Stations (K,) of the interpolated sections and the segment index (K,) of each."""
    s_list, seg_list = [], []
    a = spec.station0
    for j, seg in enumerate(spec.segments):
        n = (
            CURVE_SECTIONS
            if seg.kind == "curve"
            else max(int(round(seg.length / STRAIGHT_SPACING)), 1)
        )
        s = a + seg.length * np.arange(n) / n
        s_list.append(s)
        seg_list.append(np.full(n, j))
        a += seg.length
    s_list.append(np.array([a]))
    seg_list.append(np.array([len(spec.segments) - 1]))
    return np.concatenate(s_list), np.concatenate(seg_list)


def curve_frames(spec: TrackSpec) -> dict[int, np.ndarray]:
    """Frames (F, 80, 2) of every curve segment, keyed by segment index."""
    out = {}
    for j, seg in enumerate(spec.segments):
        if seg.kind == "curve":
            pts = None if seg.section is None or seg.section.kind != "csv" else seg.section.points
            out[j] = frames_sections(
                pts, seg.direction, seg.radius, seg.design_speed, seg.wall_height
            )
    return out


def section_shapes(
    spec: TrackSpec,
    line: CenterLine,
    s: np.ndarray,
    seg: np.ndarray,
    frames: dict[int, np.ndarray] | None = None,
) -> np.ndarray:
    """2D section shapes (len(s), 80, 2) at stations s of segments seg, m."""
    frames = curve_frames(spec) if frames is None else frames
    std = standard_section()
    yz = np.broadcast_to(std, (len(s),) + std.shape).copy()
    for j, fr in frames.items():
        m = seg == j
        if not np.any(m):
            continue
        sg = spec.segments[j]
        a = line.seg_start[j]
        u = np.clip((s[m] - a) / sg.length, 0.0, 1.0)
        shape = bezier_sections(fr, u)
        b = smoothstep(np.abs(line.curvature(s[m])) * sg.radius)[:, None, None]
        yz[m] = (1.0 - b) * std + b * shape
    return yz


def place_sections(line: CenterLine, s: np.ndarray, yz: np.ndarray) -> np.ndarray:
    """3D points (K, 80, 3), m: P = C(s) + y L(s) + z U(s)."""
    c = line.position(s)
    _, lv, uv = line.frame(s)
    out = np.empty(yz.shape[:2] + (3,))
    place_nb(c, lv, uv, np.ascontiguousarray(yz, dtype=float), out)
    return out


def assemble(spec: TrackSpec, line: CenterLine | None = None, progress: bool = False) -> Assembled:
    """Build the SectionGrid of a spec (a few seconds for a 1.3 km track)."""
    line = CenterLine(spec) if line is None else line
    s, seg = section_stations(spec)
    frames = curve_frames(spec)
    chunks = np.array_split(np.arange(len(s)), max(len(s) // 2000, 1))
    yz = np.empty((len(s), W.size, 2))
    pts = np.empty((len(s), W.size, 3))
    u = np.empty((len(s), W.size))
    bar = tqdm(
        chunks,
        desc=f"track {spec.name}",
        unit="chunk",
        delay=1.0,
        disable=not progress,
        leave=False,
    )
    for idx in bar:
        yz[idx] = section_shapes(spec, line, s[idx], seg[idx], frames)
        pts[idx] = place_sections(line, s[idx], yz[idx])
        u[idx] = section_u(yz[idx])
    grid = SectionGrid(s=s, w=W.copy(), points=pts, u=u, segment=seg.astype(np.int64))
    return Assembled(grid=grid, yz=yz)
