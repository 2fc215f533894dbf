"""Geometry of the 3D view, as numpy arrays ready for a vertex buffer (no OpenGL here).

* :class:`TrackGeometry`: the builder's section grid (the same points the 1.7 M-triangle mesh
  of ``track_builder.mesh`` is made of), thinned across the section where the chord stays
  within a few cm (:meth:`skeleton_exudyn.ui.render.Renderer.columns`), plus a concrete wall
  top (coping) and an outer wall face on each side. Every vertex carries its station s and
  lateral parameter w, so the shader tells floor, wall, lip and coping apart and streams the
  ice texture with the track. :meth:`TrackGeometry.window` gives the triangle indices of a
  window of sections around the sled, dense near it and sparser far away (level of detail),
  so the triangles drawn per frame stay bounded whatever the track's length.
* :func:`sled_mesh`: a sled with a prone athlete (helmet, torso, arms, legs) in frame B.
* :func:`sign_quads`: curve-number boards at each curve's entry and banners over the start,
  the intermediate timing points and the finish.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from skeleton_exudyn.ui.camera import Camera
from skeleton_exudyn.ui.render import Renderer

COPING = 0.30  # m, width of the concrete wall top beside the ice
OUTER = 1.0  # m, height of the outer wall face below the top
SIDE_COLUMNS = 4  # columns beside the ice on each side: outer face, coping (two normals), top
CURVE_POINT = re.compile(r"^C\d+ (in|out)$")


def line_points(timing: Sequence[tuple[str, float]]) -> list[tuple[str, float]]:
    """The timing points drawn as lines across the ice: start, intermediates and finish
    (the builder's per-curve "C<n> in/out" points are shown by the curve signs instead)."""
    return [(str(n), float(s)) for n, s in timing if not CURVE_POINT.match(str(n))]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


@dataclass
class TrackGeometry:
    """Vertices of the drawn track.

    vertices : (K, C, 8) float32 per section and column: position (m), unit normal, s, w.
    s : (K,) stations, m.  w_top : (w of the right wall top, w of the left wall top).
    """

    vertices: np.ndarray
    s: np.ndarray
    w_top: tuple[float, float]
    centres: np.ndarray | None = None
    radii: np.ndarray | None = None

    def __post_init__(self) -> None:
        # a bounding sphere per section (centre (K, 3), radius (K,), m): what the frustum
        # test of :meth:`window` checks
        if self.centres is None:
            p = self.vertices[:, :, 0:3].astype(float)
            self.centres = 0.5 * (p.min(axis=1) + p.max(axis=1))
            self.radii = np.linalg.norm(p - self.centres[:, None, :], axis=2).max(axis=1)

    @classmethod
    def from_grid(
        cls,
        s: np.ndarray,
        w: np.ndarray,
        points: np.ndarray,
        max_error: float = 0.03,
        max_span: float = 0.5,
    ) -> TrackGeometry:
        """Geometry of a section grid: ``points`` (K, I, 3) m at stations ``s`` (K,) and
        parameter ``w`` (I,); columns thinned to within ``max_error`` m (``max_span`` m at
        most between two drawn points)."""
        points = np.asarray(points, dtype=float)
        s = np.asarray(s, dtype=float)
        w = np.asarray(w, dtype=float)
        cols = Renderer.columns(points, max_error, max_span)
        p = points[:, cols, :]
        wc = w[cols]
        # vertex normals: d/ds x d/dw (the mesh's winding: out of the ice)
        dk = np.gradient(p, axis=0)
        di = np.gradient(p, axis=1)
        n = _unit(np.cross(dk, di))
        z = np.array([0.0, 0.0, 1.0])
        centre = p[:, int(np.argmin(np.abs(wc))), :]

        def side(top: np.ndarray, sign: float) -> list[tuple[np.ndarray, np.ndarray, float]]:
            out = top - centre
            out[:, 2] = 0.0
            out = _unit(out)
            cop = top + COPING * out
            base = cop - OUTER * z
            up = np.broadcast_to(z, top.shape)
            wt = wc[0] if sign < 0 else wc[-1]
            # from the outer bottom in to the ice's top (right side order)
            return [
                (base, out, wt + sign * (COPING + OUTER)),
                (cop, out, wt + sign * (COPING + 1e-3)),
                (cop, up, wt + sign * COPING),
                (top, up, wt + sign * 1e-3),
            ]

        right = side(p[:, 0, :], -1.0)
        left = side(p[:, -1, :], +1.0)[::-1]
        pos = [c[0] for c in right] + [p[:, i, :] for i in range(len(cols))]
        pos += [c[0] for c in left]
        nor = [np.asarray(c[1]) for c in right] + [n[:, i, :] for i in range(len(cols))]
        nor += [np.asarray(c[1]) for c in left]
        ww = [c[2] for c in right] + list(wc) + [c[2] for c in left]
        K, C = len(s), len(pos)
        v = np.empty((K, C, 8), dtype=np.float32)
        v[:, :, 0:3] = np.stack(pos, axis=1)
        v[:, :, 3:6] = np.stack(nor, axis=1)
        v[:, :, 6] = s[:, None]
        v[:, :, 7] = np.asarray(ww)[None, :]
        return cls(vertices=v, s=s, w_top=(float(wc[0]), float(wc[-1])))

    @property
    def columns(self) -> int:
        """Vertices per section."""
        return self.vertices.shape[1]

    def _blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """The vertices as (K, ice columns, 8) and (K, side columns, 8) blocks (made once)."""
        if self.__dict__.get("_ice_v") is None:
            C = self.columns
            self._ice_v = np.ascontiguousarray(self.vertices[:, SIDE_COLUMNS : C - SIDE_COLUMNS])
            side = np.r_[0:SIDE_COLUMNS, C - SIDE_COLUMNS : C]
            self._side_v = np.ascontiguousarray(self.vertices[:, side])
            self._tri_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        return self._ice_v, self._side_v

    def _templates(self, R: int) -> tuple[np.ndarray, np.ndarray]:
        """Triangles per band of ``R`` rows, (R - 1, m, 3) uint32, of the ice's block and of
        the side block (offset past the ice's vertices): per side the outer face (quad 0)
        and the coping's top (quad 2); quad 1 joins the coping's two normals (zero width)
        and the middle quad joins the two sides. Made once per ``R``."""
        t = self._tri_cache.get(R)
        if t is None:
            nc = self.columns - 2 * SIDE_COLUMNS
            ns = 2 * SIDE_COLUMNS
            ice = grid_triangles(R, nc).reshape(R - 1, -1, 3)
            side = grid_triangles(R, ns).reshape(R - 1, ns - 1, 2, 3)[:, [0, 2, ns - 4, ns - 2]]
            side = np.ascontiguousarray(side.reshape(R - 1, -1, 3)) + np.uint32(R * nc)
            t = self._tri_cache[R] = (ice, side)
        return t

    def rows(
        self, station: float, behind: float = 30.0, ahead: float = 160.0, base: float = 0.3
    ) -> np.ndarray:
        """Section indices drawn around ``station`` (m), ``behind`` m back to ``ahead`` m on:
        every ``base`` m within 16 m of the sled, the spacing doubling with each doubling of
        the distance (2-4 % of it). The picked stations lie on fixed lattices (multiples of
        the spacing), so the same sections stay picked while the sled moves and the ice
        does not swim."""
        picks = [np.array([station])]
        d0, step = 0.0, base
        while d0 < max(ahead, behind):
            d1 = 16.0 if d0 == 0.0 else 2.0 * d0
            for lo, hi, limit in ((d0, d1, ahead), (-d1, -d0, behind)):
                if (lo >= 0 and lo >= limit) or (lo < 0 and -hi >= limit):
                    continue
                lo, hi = max(lo, -behind), min(hi, ahead)
                k0, k1 = np.ceil((station + lo) / step), np.floor((station + hi) / step)
                picks.append(np.arange(k0, k1 + 1) * step)
                picks.append(np.array([station + lo, station + hi]))
            d0, step = d1, 2.0 * step
        idx = np.searchsorted(self.s, np.concatenate(picks))
        return np.unique(np.clip(idx, 0, len(self.s) - 1))

    def window(
        self, station: float, camera: Camera | None = None, **kwargs: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The drawn window around ``station``: vertices (V, 8) float32 of the sections
        :meth:`rows` picks, and triangle indices (n, 3) uint32 into them (two triangles per
        quad between consecutive picked sections), the ice's first (see
        :meth:`window_parts`). With a ``camera`` (in the geometry's frame) only the bands
        between two picked sections it can see are kept (a sphere around each band against
        its frustum)."""
        verts, tris, _ = self.window_parts(station, camera=camera, **kwargs)
        return verts, tris

    def window_parts(
        self, station: float, camera: Camera | None = None, **kwargs: float
    ) -> tuple[np.ndarray, np.ndarray, int]:
        """:meth:`window` in two parts, for two draws with their own shaders: vertices,
        triangles, and how many of the triangles are the ice's (the first ones; the rest
        are the wall tops and outer faces). The vertex array holds the ice's columns of
        every kept section first, then the side columns: each part's indices span its own
        vertices only (the software rasteriser shades every vertex in an indexed draw's
        index range). The zero-width quads where a wall top meets the ice (the same points
        with the two normals) are left out. A compact vertex array per frame."""
        rows = self.rows(station, **kwargs)
        seen = np.ones(max(len(rows) - 1, 0), dtype=bool)
        if len(rows) > 1 and camera is not None:
            c, r = self.centres[rows], self.radii[rows]
            gap = np.linalg.norm(c[1:] - c[:-1], axis=1)
            seen = camera.sees(0.5 * (c[1:] + c[:-1]), np.maximum(r[1:], r[:-1]) + 0.5 * gap)
            keep = np.zeros(len(rows), dtype=bool)
            keep[:-1] |= seen
            keep[1:] |= seen
            kept = np.nonzero(keep)[0]
            # the bands between consecutive kept rows: drawn when seen (then the two rows
            # are neighbours); kept rows with a gap between them are not joined
            seen = seen[kept[:-1]]
            rows = rows[kept]
        R = len(rows)
        ice_v, side_v = self._blocks()
        verts = np.concatenate([ice_v[rows].reshape(-1, 8), side_v[rows].reshape(-1, 8)])
        if R < 2:
            return verts, np.zeros((0, 3), dtype=np.uint32), 0
        ice_t, side_t = self._templates(R)
        ice = ice_t[seen].reshape(-1, 3)
        side = side_t[seen].reshape(-1, 3)
        tris = np.concatenate([ice, side])
        return verts, tris, len(ice)


def line_strips(
    geometry: TrackGeometry,
    lines: Sequence[tuple[str, float]],
    colours: Sequence[Sequence[float]],
    half_width: float = 0.2,
    lift: float = 0.015,
) -> np.ndarray:
    """Timing lines as painted strips across the ice: (n, 9) float32 rows of
    position (m, the geometry's frame), normal and colour, ``lift`` m above the surface along
    its normal, ``2 half_width`` m wide along the track (drawn as geometry: a per-pixel test
    against every line cost the software rasteriser more than the whole track)."""
    rows_out = []
    # the ice only (not the wall tops, outer faces)
    inner = slice(SIDE_COLUMNS, geometry.columns - SIDE_COLUMNS)
    for (_, st), col in zip(lines, colours, strict=True):
        k = np.searchsorted(geometry.s, [st - half_width, st + half_width])
        k = np.clip(k, 0, len(geometry.s) - 1)
        if k[0] == k[1]:
            continue
        v = geometry.vertices[k][:, inner].astype(float)  # (2, C', 8)
        pos = v[..., 0:3] + lift * v[..., 3:6]
        nrm = v[..., 3:6]
        tris = grid_triangles(2, pos.shape[1])
        p, n = pos.reshape(-1, 3)[tris.reshape(-1)], nrm.reshape(-1, 3)[tris.reshape(-1)]
        c = np.broadcast_to(np.asarray(col, dtype=float), p.shape)
        rows_out.append(np.concatenate([p, n, c], axis=1))
    if not rows_out:
        return np.zeros((0, 9), dtype=np.float32)
    return np.concatenate(rows_out).astype(np.float32)


def grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Triangle indices (2 (rows-1) (cols-1), 3) uint32 of a rows x cols vertex grid (row
    major), the mesh's winding: (v00, v10, v11) and (v00, v11, v01)."""
    if rows < 2 or cols < 2:
        return np.zeros((0, 3), dtype=np.uint32)
    a = np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None, :]
    b = a + cols
    tri = np.empty((rows - 1, cols - 1, 2, 3), dtype=np.uint32)
    tri[..., 0, 0], tri[..., 0, 1], tri[..., 0, 2] = a, b, b + 1
    tri[..., 1, 0], tri[..., 1, 1], tri[..., 1, 2] = a, b + 1, a + 1
    return tri.reshape(-1, 3)


def _box(x0, x1, y0, y1, z0, z1, colour) -> list[tuple]:
    """Triangles (pos, normal, colour) of an axis-aligned box in frame B."""
    c = np.array(
        [[x, y, z] for x in (x0, x1) for y in (y0, y1) for z in (z0, z1)], dtype=float
    )  # index 4 ix + 2 iy + iz
    out = []
    for idx, nrm in Renderer._GHOST_FACES:  # the 2D view's box faces, same corner order
        q = c[list(idx)]
        for tri in ((0, 1, 2), (0, 2, 3)):
            for j in tri:
                out.append((q[j], nrm, colour))
    return out


SUIT = (0.80, 0.10, 0.12)  # the athlete's race suit
HELMET = (0.95, 0.80, 0.10)
SLED = (0.20, 0.22, 0.26)
RUNNER = (0.75, 0.77, 0.80)
SKIN = (0.15, 0.15, 0.18)  # gloves and shoes


def sled_mesh(c: float = 0.125) -> np.ndarray:
    """A sled with a prone, head-first athlete, (n, 9) float32 rows of position (m, frame B:
    x' forward, z' up, origin at the centre of mass), normal and colour. ``c`` : height of the
    centre of mass above the runners' contact line, m (thesis: 0.125)."""
    r = -c  # runner bottom
    parts = []
    # runners and the sled's pan
    for y in (-0.17, 0.17):
        parts += _box(-0.55, 0.55, y - 0.012, y + 0.012, r, r + 0.035, RUNNER)
    parts += _box(-0.58, 0.58, -0.20, 0.20, r + 0.035, r + 0.075, SLED)
    parts += _box(0.58, 0.64, -0.18, 0.18, r + 0.035, r + 0.065, SLED)  # front bumper
    base = r + 0.075
    # athlete lying on the sled, head first
    parts += _box(-0.30, 0.50, -0.19, 0.19, base, base + 0.20, SUIT)  # torso
    parts += _box(-0.55, -0.30, -0.17, 0.17, base, base + 0.17, SUIT)  # hips
    parts += _box(0.52, 0.80, -0.12, 0.12, base + 0.02, base + 0.24, HELMET)  # helmet
    for y in (-0.22, 0.22):  # arms along the body
        parts += _box(-0.35, 0.35, y - 0.05, y + 0.05, base - 0.02, base + 0.08, SUIT)
        parts += _box(-0.45, -0.33, y - 0.045, y + 0.045, base - 0.03, base + 0.05, SKIN)
    for y in (-0.10, 0.10):  # legs off the back of the sled, shoes
        parts += _box(-1.35, -0.55, y - 0.07, y + 0.07, base + 0.01, base + 0.14, SUIT)
        parts += _box(-1.52, -1.35, y - 0.06, y + 0.06, base + 0.00, base + 0.12, SKIN)
    rows = np.array([[*p, *n, *col] for p, n, col in parts], dtype=np.float32)
    return rows


@dataclass(frozen=True)
class Sign:
    """A board in frame N: centre (3,), right and up half-extents (3,), m; its text."""

    text: str
    centre: np.ndarray
    half_right: np.ndarray
    half_up: np.ndarray
    kind: str  # "curve" or "line"


def _frame_at(line, station: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Horizontal forward and left of the profile line at ``station``, and its point."""
    d = line.direction(station, back=1.0, ahead=1.0)
    f = np.array([d[0], d[1], 0.0])
    f /= max(float(np.linalg.norm(f)), 1e-9)
    left = np.array([-f[1], f[0], 0.0])
    return f, left, line.point(station)


def make_signs(
    line, curves: Sequence, timing: Sequence[tuple[str, float]], s_max: float
) -> list[Sign]:
    """Boards of a track: a curve sign standing on the outer wall at each curve's entry
    (facing the oncoming sled), and a banner across the track over each timing line.

    line : :class:`skeleton_exudyn.ui.camera.TrackLine`.  curves : objects with ``label``,
    ``s_entry`` and ``direction`` ("left"/"right").  timing : (name, station m) of the lines.
    """
    signs: list[Sign] = []
    for c in curves:
        st = float(c.s_entry)
        if not 0.0 <= st <= s_max:
            continue
        f, left, p = _frame_at(line, st)
        k = int(np.clip(np.searchsorted(line.s, st), 0, len(line.s) - 1))
        # outer wall: the right wall of a left curve
        top = line.right_top[k] if c.direction == "left" else line.left_top[k]
        out = top - p
        out[2] = 0.0
        out /= max(float(np.linalg.norm(out)), 1e-9)
        centre = top + 0.55 * out + np.array([0.0, 0.0, 0.85])
        signs.append(
            Sign(
                c.label,
                centre,
                -left * 1.6,  # faces up-track: its right is the track's right
                np.array([0.0, 0.0, 0.5]),
                "curve",
            )
        )
    for name, st in line_points(timing):
        if not 0.0 <= st <= s_max:
            continue
        f, left, p = _frame_at(line, st)
        k = int(np.clip(np.searchsorted(line.s, st), 0, len(line.s) - 1))
        width = float(np.linalg.norm(line.left_top[k] - line.right_top[k]))
        top_z = max(line.left_top[k][2], line.right_top[k][2])
        centre = p.copy()
        centre[2] = top_z + 1.9
        signs.append(
            Sign(
                name.upper(),
                centre,
                -left * (0.5 * width + 0.4),
                np.array([0.0, 0.0, 0.35]),
                "line",
            )
        )
    return signs
