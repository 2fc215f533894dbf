"""The ``Track``: a built track (profile line, section grid, lazy surface and mesh).

>>> from track_builder.track import load_track
>>> track = load_track("park_city")          # shipped name or path to a TOML spec
>>> track.grid.points.shape                  # (K, 80, 3)
>>> track.centerline.position([35.0])        # (1, 3)
"""

from __future__ import annotations

import hashlib
import math
import time
from functools import cached_property
from pathlib import Path

import numpy as np

from . import __version__
from .assembly import assemble
from .cache import load_derived, load_entry, store_derived, store_entry
from .centerline import CenterLine, CurveInfo, curve_roll_rate, max_roll_rate
from .errors import TrackSpecError
from .grid import SectionGrid
from .layout import load_checked_spec
from .sections import N_POINTS, equilibrium_point, equilibrium_u_speeds
from .spec import TrackSpec

BUILDER_VERSION = f"{__version__}+geom10"  # bump whenever the built geometry changes
TRACKS_DIR = Path(__file__).parent / "tracks"

__all__ = [
    "Track",
    "CurveInfo",
    "load_track",
    "build_track",
    "describe",
    "spec_hash",
    "shipped_tracks",
    "resolve_track_path",
    "max_roll_rate",
]


def shipped_tracks() -> list[str]:
    """Names of the tracks shipped in track_builder/tracks."""
    return sorted(p.stem for p in TRACKS_DIR.glob("*.toml"))


def resolve_track_path(name_or_path: str | Path) -> Path:
    """A shipped track's spec path for a bare name, else the given path."""
    p = Path(name_or_path)
    if p.suffix == "" and len(p.parts) == 1 and (TRACKS_DIR / f"{p}.toml").exists():
        return TRACKS_DIR / f"{p}.toml"
    if not p.exists():
        raise TrackSpecError(
            str(name_or_path),
            "(file)",
            f"a shipped track name {shipped_tracks()} or an existing TOML file",
        )
    return p


def spec_hash(spec: TrackSpec) -> str:
    """sha256 of the normalized spec plus the builder version (hex)."""
    h = hashlib.sha256(spec.normalized_json().encode())
    h.update(BUILDER_VERSION.encode())
    return h.hexdigest()


def _equilibrium_key(speeds: np.ndarray) -> str:
    """Key of an equilibrium table: the speeds and the code of the sections and the centre
    line (the equilibrium law, curvature and slope)."""
    h = hashlib.sha256(np.ascontiguousarray(speeds, dtype=float).tobytes())
    here = Path(__file__).parent
    for module in ("sections.py", "centerline.py"):
        h.update((here / module).read_bytes())
    return h.hexdigest()[:32]


class Track:
    """A built track. Stations s in m along the profile line, lateral u in m (+ left)."""

    def __init__(
        self,
        spec: TrackSpec,
        grid: SectionGrid,
        yz: np.ndarray,
        centerline: CenterLine | None = None,
        cache_path: Path | None = None,
        build_seconds: float = 0.0,
    ) -> None:
        self.spec = spec
        self.name: str = spec.name
        self.spec_hash: str = spec_hash(spec)
        self.centerline: CenterLine = centerline or CenterLine(spec)
        self.grid: SectionGrid = grid
        self.yz = yz  # (K, 80, 2) section shapes in the section plane, m
        self.length: float = spec.length
        self.start_station: float = spec.start_station
        self.finish_station: float = spec.finish_station
        self.cache_path: Path | None = cache_path
        self.build_seconds: float = build_seconds
        self.curves: list[CurveInfo] = self.centerline.curves
        z = self.centerline.elevation([spec.station0, spec.finish_station])
        self.drop: float = float(z[0] - z[1])  # m, line start (the start house) to finish
        self.timing_points: list[tuple[str, float]] = timing_points(spec, self.centerline)
        self._equilibrium_tables: dict[bytes, np.ndarray] = {}  # speeds -> equilibrium_table

    def __repr__(self) -> str:
        return (
            f"Track({self.name!r}, length={self.length:.1f} m, drop={self.drop:.1f} m, "
            f"{len(self.curves)} curves, {self.grid.n_sections} sections)"
        )

    @cached_property
    def surface(self):
        """Smooth surface with closest-point queries (track_builder.surface.Surface).

        A cached track keeps the surface's node table (values and derivatives) in its cache
        entry: 0.4-0.7 s of CPU to compute for Park City's 10980 x 80 nodes, a read and a
        check of its 112 MB to load.
        """
        from .surface import Surface, derivatives_key

        if self.cache_path is None:
            return Surface(self.grid)
        key = derivatives_key()
        stored = load_derived(self.cache_path, "surface_derivatives", key)
        if stored is not None:
            try:
                return Surface(self.grid, stored)
            except ValueError:
                pass  # not this grid's table: recomputed and stored again
        surface = Surface(self.grid)
        store_derived(self.cache_path, "surface_derivatives", key, surface.D)
        return surface

    @cached_property
    def mesh(self):
        """Triangle mesh (track_builder.mesh.TrackMesh)."""
        from .mesh import TrackMesh

        return TrackMesh.from_grid(self.grid)

    @property
    def n_sections(self) -> int:
        """Number of sections of the track's grid."""
        return self.grid.n_sections

    @property
    def n_triangles(self) -> int:
        """Triangles of the mesh between consecutive sections: (K - 1) * 2 * (I - 1)."""
        return (self.grid.n_sections - 1) * 2 * (self.grid.n_points - 1)

    def _between(self, s: float) -> tuple[int, float]:
        gs = self.grid.s
        k = int(np.clip(np.searchsorted(gs, s) - 1, 0, len(gs) - 2))
        return k, float(np.clip((s - gs[k]) / (gs[k + 1] - gs[k]), 0.0, 1.0))

    def section_yz(self, s: float) -> np.ndarray:
        """2D section (80, 2) at station s (m), linear between the grid's sections."""
        k, f = self._between(s)
        return (1.0 - f) * self.yz[k] + f * self.yz[k + 1]

    def section_u(self, s: float) -> np.ndarray:
        """Lateral arc lengths u (80,) of the section at station s (m), linear in s."""
        k, f = self._between(s)
        return (1.0 - f) * self.grid.u[k] + f * self.grid.u[k + 1]

    def equilibrium_point(self, s: float, speed: float) -> tuple[float, float, float]:
        """(u, y, z) in m on the outer wall at station s where a sled at speed (m/s)
        settles: wall inclination = atan(v^2 |kappa| / (g cos slope)). (0, 0, 0) on straights.
        """
        kappa = float(self.centerline.curvature(s)[0])
        if kappa == 0.0:
            return 0.0, 0.0, 0.0
        slope = float(self.centerline.slope(s)[0])
        return equilibrium_point(self.section_yz(s), speed, kappa, slope, self.section_u(s))

    def equilibrium_u(
        self,
        section_or_station: float | np.ndarray,
        speed: float,
        curvature: float | None = None,
        slope: float = 0.0,
    ) -> float:
        """Lateral position u (m, + left) of the equilibrium line at a station, or on a
        given section (80, 2) with its signed curvature (1/m)."""
        if np.ndim(section_or_station) == 0:
            return self.equilibrium_point(float(section_or_station), speed)[0]
        if curvature is None:
            raise ValueError("curvature is required when a section array is given")
        return equilibrium_point(np.asarray(section_or_station), speed, curvature, slope)[0]

    def equilibrium_table(self, speeds: np.ndarray) -> np.ndarray:
        """Equilibrium line u (V, K), m, at the grid's stations for each speed (V,) in m/s.

        Computed once per track and speed list (about 0.15-0.3 s for Park City's 20 speeds,
        paid by every autopilot built on the track otherwise) and kept in the track's cache
        entry under the speeds and the code that computes it; a fresh copy is returned each
        call.
        """
        speeds = np.asarray(speeds, dtype=float)
        table = self._equilibrium_tables.get(speeds.tobytes())
        if table is None:
            key = _equilibrium_key(speeds)
            name = f"equilibrium_{key[:16]}"
            if self.cache_path is not None:
                table = load_derived(self.cache_path, name, key)
            if table is None:
                kappa = self.centerline.curvature(self.grid.s)
                slope = self.centerline.slope(self.grid.s)
                table = equilibrium_u_speeds(
                    self.yz, self.grid.u, kappa, slope, [float(v) for v in speeds]
                )
                if self.cache_path is not None:
                    store_derived(self.cache_path, name, key, table)
            self._equilibrium_tables[speeds.tobytes()] = table
        return table.copy()

    def max_roll_rate(self) -> tuple[float, float]:
        """Largest roll rate the sections ask at the design speeds, rad/s, and its station."""
        return max_roll_rate(self.centerline)

    def curve_roll_rates(self) -> list[tuple[float, float]]:
        """Per curve: (max roll rate asked, rad/s; station, m)."""
        return [curve_roll_rate(self.centerline, c) for c in self.curves]

    def summary(self) -> dict:
        """JSON-able description of the built track (no mesh built)."""
        d = describe(self.spec, self.centerline)
        d.update(
            spec_hash=self.spec_hash,
            sections=self.n_sections,
            triangles=self.n_triangles,
            build_seconds=self.build_seconds,
            cache_path=None if self.cache_path is None else str(self.cache_path),
        )
        return d


def timing_points(spec: TrackSpec, line: CenterLine) -> list[tuple[str, float]]:
    """Named timing points (spec's [[timing]] plus "C<n> in"/"C<n> out"), by station."""
    tp = [(f"C{c.number} in", c.s_entry) for c in line.curves]
    tp += [(f"C{c.number} out", c.s_exit) for c in line.curves]
    tp += [(n, float(s)) for n, s in spec.timing]
    return sorted(tp, key=lambda t: (t[1], t[0]))


def describe(spec: TrackSpec, line: CenterLine | None = None) -> dict:
    """JSON-able description of a spec from its profile line alone (nothing assembled)."""
    from .assembly import section_stations

    line = CenterLine(spec) if line is None else line
    n_sec = len(section_stations(spec)[0])
    rate, at = max_roll_rate(line)
    z = line.elevation([spec.station0, spec.finish_station])
    tp = timing_points(spec, line)
    curves = []
    for c in line.curves:
        r, rs = curve_roll_rate(line, c)
        curves.append(
            {
                "number": c.number,
                "name": c.name,
                "direction": c.direction,
                "radius": c.radius,
                "s_entry": c.s_entry,
                "s_arc_start": c.s_arc_start,
                "s_arc_end": c.s_arc_end,
                "s_exit": c.s_exit,
                "clothoid_in": c.s_arc_start - c.s_entry,
                "clothoid_out": c.s_exit - c.s_arc_end,
                "turn_deg": math.degrees(c.turn),
                "design_speed": c.design_speed,
                "max_roll_rate": r,
                "max_roll_rate_station": rs,
            }
        )
    return {
        "name": spec.name,
        "spec_hash": spec_hash(spec),
        "length": spec.length,
        "station0": spec.station0,
        "start_station": spec.start_station,
        "finish_station": spec.finish_station,
        "drop": float(z[0] - z[1]),
        "segments": len(spec.segments),
        "curves_count": len(line.curves),
        "sections": n_sec,
        "triangles": (n_sec - 1) * 2 * (N_POINTS - 1),
        "max_roll_rate": rate,
        "max_roll_rate_station": at,
        "elevation_smoothing_error": line.elevation_error_at_table(),
        "curves": curves,
        "timing_points": [[n, float(s)] for n, s in tp],
    }


def build_track(spec: TrackSpec, progress: bool = False) -> Track:
    """Build a Track from a parsed spec without touching the cache."""
    t0 = time.perf_counter()
    line = CenterLine(spec)
    a = assemble(spec, line, progress=progress)
    return Track(spec, a.grid, a.yz, line, None, time.perf_counter() - t0)


def load_track(
    name_or_path: str | Path,
    *,
    use_cache: bool = True,
    progress: bool = True,
    knobs: dict | None = None,
) -> Track:
    """Load a shipped track by name (track_builder/tracks/<name>.toml) or a spec by path.

    Builds it (and stores it in the cache) unless a cached build of the same spec hash
    exists and use_cache is True. ``knobs`` set the geometry knobs of a track generated
    from rules (see track_builder.rules). Raises TrackSpecError for a bad spec before building.
    """
    spec = load_checked_spec(resolve_track_path(name_or_path), knobs=knobs)
    h = spec_hash(spec)
    t0 = time.perf_counter()
    if use_cache:
        hit = load_entry(h)
        if hit is not None:
            grid, yz, _meta = hit
            from .cache import entry_path

            return Track(spec, grid, yz, None, entry_path(h), time.perf_counter() - t0)
    track = build_track(spec, progress=progress)
    meta = {
        "name": spec.name,
        "spec_hash": h,
        "builder_version": BUILDER_VERSION,
        "build_seconds": track.build_seconds,
        "sections": track.n_sections,
        "spec": spec.normalized(),
    }
    track.cache_path = store_entry(h, track.grid, track.yz, meta)
    return track
