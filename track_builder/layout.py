"""The layout check of a parsed track spec: how many sections it is built of, and a centre
line that does not run into itself.

It needs the assembled centre line (:mod:`track_builder.centerline`) and the section
spacing of the assembly (:mod:`track_builder.assembly`), both of which read a
:class:`~track_builder.spec.TrackSpec`; so it sits above the spec parser, not inside it
(the parser imports neither). :func:`load_checked_spec` is what every command that builds or
describes a track reads a spec with: the parser's field checks, then this one, before
anything is built.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from .assembly import CURVE_SECTIONS, STRAIGHT_SPACING
from .centerline import CenterLine
from .errors import TrackSpecError
from .spec import TrackSpec, load_spec, parse_spec

# Bounds of a buildable layout (each refused with the field, before anything is built):
# - at least 3 sections: the surface's derivatives along the track come from three-point
#   stencils (a one- or two-section track has none; 3 sections are 0.2 m of straight);
#   at most the spec's ``max_sections`` (``track_builder.spec.MAX_SECTIONS`` by default).
MIN_SECTIONS = 3
# - the centre line may not come within this distance of itself (in 3D: a helix's turns may
#   lie above each other) away from the same place: the outer width of a curve section with
#   its walls is about 3 m.
LAYOUT_CLEARANCE = 3.0  # m


def section_count(spec: TrackSpec) -> int:
    """Sections the assembly builds for ``spec``: 1 + 500 per curve + 10 per m of straight."""
    return 1 + sum(
        CURVE_SECTIONS if g.kind == "curve" else max(round(g.length / STRAIGHT_SPACING), 1)
        for g in spec.segments
    )


def check_layout(spec: TrackSpec) -> TrackSpec:
    """``spec`` if it is at least MIN_SECTIONS and at most ``spec.max_sections`` sections and
    its centre line stays LAYOUT_CLEARANCE m from itself (away from the same place); else
    TrackSpecError naming the spec's file and the field."""
    n = section_count(spec)
    if n < MIN_SECTIONS:
        raise TrackSpecError(
            spec.file,
            "segment",
            f"a track of at least {MIN_SECTIONS} sections (this one has {n}: "
            f"{spec.length:g} m; at least {(MIN_SECTIONS - 1) * STRAIGHT_SPACING:g} m of "
            "straight, or a curve)",
        )
    if n > spec.max_sections:
        raise TrackSpecError(
            spec.file,
            "track.max_sections",
            f"a track of at most {spec.max_sections} sections (this one needs {n}: "
            f"{spec.length:g} m; set [track] max_sections to build it, ~12 kB per section)",
        )
    line = CenterLine(spec, smooth_elevation=False)
    step = 0.5  # m between plan points
    st = np.linspace(spec.station0, spec.station_end, max(int(spec.length / step), 2) + 1)
    # 3D (a helix's turns lie apart in height), the table's linear elevation is close enough
    xy = np.column_stack([line.xy(st), line.table_elevation(st)])
    pairs = cKDTree(xy).query_pairs(LAYOUT_CLEARANCE, output_type="ndarray")
    if len(pairs):
        # within the neighbourhood the line is near itself anyway: only points farther apart
        # along the line than a half-turn of the clearance circle count
        far = np.abs(st[pairs[:, 0]] - st[pairs[:, 1]]) > math.pi * LAYOUT_CLEARANCE
        pairs = pairs[far]
    if len(pairs):
        d = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)
        i, j = pairs[int(np.argmin(d))]
        k1, k2 = (int(line.segment_index(np.array([st[m]]))[0]) for m in (i, j))
        raise TrackSpecError(
            spec.file,
            f"segment[{max(k1, k2)}]",
            f"a layout whose centre line stays {LAYOUT_CLEARANCE:g} m from itself (it crosses "
            "or runs into itself)",
            f"station {st[i]:.1f} m (segment[{k1}]) {d.min():.2f} m from station {st[j]:.1f} m "
            f"(segment[{k2}])",
        )
    return spec


def load_checked_spec(path: str | Path, knobs: dict | None = None) -> TrackSpec:
    """:func:`track_builder.spec.load_spec` (the file's fields), then :func:`check_layout`."""
    return check_layout(load_spec(path, knobs=knobs))


def parse_checked_spec(data: dict, file: str = "<spec>", base_dir: Path | None = None) -> TrackSpec:
    """:func:`track_builder.spec.parse_spec` (a spec as a dict), then :func:`check_layout`."""
    return check_layout(parse_spec(data, file, base_dir=base_dir))


__all__ = [
    "LAYOUT_CLEARANCE",
    "MIN_SECTIONS",
    "check_layout",
    "load_checked_spec",
    "parse_checked_spec",
    "section_count",
]
