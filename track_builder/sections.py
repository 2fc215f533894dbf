"""Transverse cross-sections (thesis 2.1.2): standard straight section, curve sections.

A section is a ``(80, 2)`` float array of (y, z) in the section plane, m: y along L (+ left),
z along U, the profile line at (0, 0) on the floor. Index layout (the same for every
section, symmetric; see :mod:`track_builder.grid`): i = 0 right wall top, ..., i = 39/40
either side of the floor centre, ..., i = 79 left wall top. Per side, outward from the
centre: ``N_FLOOR`` half-floor points, ``N_FILLET`` points on the 0.125 m quarter circle,
``N_WALL`` wall points; the last floor point is the fillet start (0.625 m), the last fillet
point the wall foot, the last wall point the wall top.

Standard straight section (Fig. 2.10): flat floor 1.25 m wide, 0.125 m quarter circles,
vertical side walls 0.475 m high above them (wall top 0.6 m above the floor).

Curve sections: 20 marked points per video frame (pixels, image y down). Points 1-4 are the
inner side wall (top to foot): the frame is rotated so 1-4 is vertical and scaled so
|1-4| = 0.475 m, and point 4 is put at the standard wall foot. The inner side is the
standard fillet and wall, points 5-8 the (flat) half floor up to the centre, and the outer
side a Bezier curve with control points 8 (moved to the floor end, 0.625 m), 9 (put on the
floor, so the wall leaves the floor tangentially) and 10-20 (20 = outer wall top), sampled
by arc length over the fillet + wall index range (parameter speed continuous at the floor
end, see :func:`outer_wall_fractions`).
The parametric generator produces the 20 points from the curve radius, design speed and
wall height.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .bezier import bernstein_matrix, bezier, bezier_at_arclength

N_POINTS = 80
N_FLOOR, N_FILLET, N_WALL = 10, 12, 18
N_SIDE = N_FLOOR + N_FILLET + N_WALL
HALF_FLOOR = 0.625  # m
FILLET_R = 0.125  # m
WALL = 0.475  # m, straight side wall above the fillet
FILLET_ARC = FILLET_R * math.pi / 2
OUTER_TOP_INCLINATION = math.radians(97.0)
G = 9.81

assert 2 * N_SIDE == N_POINTS


def _side_standard() -> tuple[np.ndarray, np.ndarray]:
    """Left half of the standard section outward from the centre: w (40,), (y, z) (40, 2)."""
    j = np.arange(N_FLOOR)
    wf = HALF_FLOOR * (j + 0.5) / (N_FLOOR - 0.5)
    phi = (np.arange(1, N_FILLET + 1) / N_FILLET) * (math.pi / 2)
    wr = HALF_FLOOR + FILLET_R * phi
    ww = HALF_FLOOR + FILLET_ARC + WALL * np.arange(1, N_WALL + 1) / N_WALL
    w = np.concatenate([wf, wr, ww])
    y = np.concatenate(
        [wf, HALF_FLOOR + FILLET_R * np.sin(phi), np.full(N_WALL, HALF_FLOOR + FILLET_R)]
    )
    z = np.concatenate(
        [np.zeros(N_FLOOR), FILLET_R * (1 - np.cos(phi)), FILLET_R + (ww - HALF_FLOOR - FILLET_ARC)]
    )
    return w, np.column_stack([y, z])


_W_SIDE, _YZ_SIDE = _side_standard()
W = np.concatenate([-_W_SIDE[::-1], _W_SIDE])  # (80,) the grid's shared parameter w, m


def _assemble(right_out: np.ndarray, left_out: np.ndarray) -> np.ndarray:
    """Section (80, 2) from its two halves given outward from the centre as (|y|, z)."""
    r = right_out[::-1] * np.array([-1.0, 1.0])
    return np.concatenate([r, left_out])


def standard_section() -> np.ndarray:
    """Standard straight section (80, 2), m."""
    return _assemble(_YZ_SIDE, _YZ_SIDE)


def normalize_marked(points_px: np.ndarray) -> np.ndarray:
    """Marked points (20, 2) in image pixels (y down) -> (20, 2) metric (q, z).

    q points from the inner wall toward the outer side, z up; |1-4| = 0.475 m with 1-4
    vertical, point 4 at the inner wall foot (q = -0.75, z = 0.125).
    """
    p = np.asarray(points_px, dtype=float).copy()
    if p.shape != (20, 2):
        raise ValueError(f"marked points must be (20, 2), got {p.shape}")
    p[:, 1] *= -1.0  # image y down -> up
    d = p[0] - p[3]  # foot -> top of the inner wall
    length = float(np.hypot(*d))
    if length <= 0:
        raise ValueError("marked points 1 and 4 coincide")
    ang = math.atan2(d[1], d[0]) - math.pi / 2  # rotate 1-4 onto +z
    c, s = math.cos(-ang), math.sin(-ang)
    p = (p - p[3]) @ np.array([[c, s], [-s, c]]) * (WALL / length)
    if np.mean(p[4:8, 0]) < 0:  # floor left of the wall in the image: mirror to inner = -q
        p[:, 0] *= -1.0
    return p + np.array([-(HALF_FLOOR + FILLET_R), FILLET_R])


def outer_control_points(marked_m: np.ndarray) -> np.ndarray:
    """Control points (13, 2) of the outer wall Bezier from normalized points 8-20."""
    ctrl = np.array(marked_m[7:20], dtype=float)
    ctrl[0] = (HALF_FLOOR, 0.0)
    ctrl[1] = (max(ctrl[1, 0], HALF_FLOOR + 0.02), 0.0)
    return ctrl


def bezier_length(ctrl: np.ndarray, n: int = 4000) -> float:
    """Arc length of a Bezier curve, m (fine polyline)."""
    p = bezier(ctrl, np.linspace(0.0, 1.0, n))
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1)))


def outer_wall_fractions(length: float) -> np.ndarray:
    """Arc-length fractions (30,) of the outer wall's points over the fillet + wall indices.

    The parameter speed |dP/dw| (m of arc per m of w) is 1 at the floor end, as on the
    floor, and ramps up with a smoothstep over the fillet's index range to the constant V
    that makes the points reach the top: so the speed is C1 across the floor-wall junction
    and the wall above is sampled uniformly.
    """
    t = _W_SIDE[N_FLOOR:] - HALF_FLOOR
    span, ramp = t[-1], FILLET_ARC

    def ramp_integral(x: np.ndarray) -> np.ndarray:  # int_0^x S(y / ramp) dy
        f = np.clip(x / ramp, 0.0, 1.0)
        return ramp * (f**3 - 0.5 * f**4) + np.clip(x - ramp, 0.0, None)

    v = max(1.0 + (length - span) / float(ramp_integral(np.array(span))), 0.2)
    sigma = t + (v - 1.0) * ramp_integral(t)
    return sigma / sigma[-1]


def curve_section(marked_m: np.ndarray, direction: str) -> np.ndarray:
    """Section (80, 2) of a curve from normalized marked points (20, 2) (q, z), m.

    direction "left": the inner side is the left (+y) side, the outer wall on the right.
    """
    ctrl = outer_control_points(marked_m)
    wall = bezier_at_arclength(ctrl, outer_wall_fractions(bezier_length(ctrl)))
    outer = np.concatenate([_YZ_SIDE[:N_FLOOR], wall])
    if direction == "left":
        return _assemble(outer, _YZ_SIDE)
    return _assemble(_YZ_SIDE, outer)


def section_from_pixels(points_px: np.ndarray, direction: str) -> np.ndarray:
    """Section (80, 2) from one video frame's 20 marked points in pixels."""
    return curve_section(normalize_marked(points_px), direction)


def equilibrium_roll(speed: float, curvature: float, slope: float = 0.0) -> float:
    """Roll angle of a sled settled in a curve, atan(v^2 |kappa| / (g cos slope)), rad."""
    return math.atan(speed**2 * abs(curvature) / (G * math.cos(slope)))


# m, radius of the outer wall's bowl from the floor up to vertical. 1.0 rather than a wider
# bowl: the ride height stays lower (0.625 m + R_w times the roll: 1.7-1.9 m from the centre
# at 2-4 g), so at a curve's exit the sled has less wall to come down while the section eases
# back to the straight's, and the cross-track pendulum is stiffer (omega^2 = g_n / R_w), so
# it follows the moving equilibrium of a clothoid more closely. Narrower bowls tilt the two
# runners' contact normals apart (+-b / R_w rad).
OUTER_WALL_RADIUS = 1.0
OUTER_LIP = 0.3  # m, height of the lip at the top that leans in to OUTER_TOP_INCLINATION


def _wall_shape(radius: float, design_speed: float, wall_height: float, n: int = 400) -> np.ndarray:
    """Target outer wall (n, 2) (q, z) from the floor end to the top, m.

    A bowl of constant radius (``OUTER_WALL_RADIUS``, less on low walls) from the floor
    (inclination 0) up to vertical, a vertical wall, and a lip over the top ``OUTER_LIP``
    leaning in to 97 degrees. The equilibrium roll atan(v^2 / (g R)) of any speed lies on
    the bowl, a short way out from the floor (R_w * roll of arc), where the bowl's curvature
    keeps the sled's lateral pendulum stiff (omega^2 = g / (R_w cos roll)); the vertical
    wall above it is the margin for a sled that is faster than the curve's design speed.
    ``radius`` and ``design_speed`` are checked against that margin by the tests.
    """
    rw = min(OUTER_WALL_RADIUS, wall_height - OUTER_LIP - 0.3)
    if rw <= 0.2:
        raise ValueError(f"wall_height {wall_height} m is too low for a curve wall")
    # curvature along the wall's arc length: 1/rw in the bowl up to 75 degrees, easing
    # linearly to 0 at vertical (so a degree-12 Bezier follows it without ripples), 0 up the
    # vertical wall, and a smooth lean-in over the lip
    ease = math.radians(15.0)
    bowl = rw * (math.pi / 2 - ease)
    taper = 2 * ease * rw
    lip_angle = OUTER_TOP_INCLINATION - math.pi / 2
    sig = np.linspace(0.0, bowl + taper + wall_height, n)
    kappa = np.where(sig < bowl, 1.0 / rw, np.clip(1.0 - (sig - bowl) / taper, 0.0, 1.0) / rw)
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * np.diff(sig))])
    ds = np.diff(sig)
    z = np.concatenate([[0.0], np.cumsum(ds * 0.5 * (np.sin(phi[1:]) + np.sin(phi[:-1])))])
    keep = z <= wall_height
    sig, phi, z = sig[keep], phi[keep], z[keep]
    lip = np.clip((z - (wall_height - OUTER_LIP)) / OUTER_LIP, 0.0, 1.0)
    phi = phi + lip_angle * lip * lip * (3 - 2 * lip)
    sig = np.linspace(0.0, sig[-1], n)
    phi = np.interp(sig, np.linspace(0.0, sig[-1], len(phi)), phi)
    ds = np.diff(sig)
    q = np.concatenate([[0.0], np.cumsum(ds * 0.5 * (np.cos(phi[1:]) + np.cos(phi[:-1])))])
    z = np.concatenate([[0.0], np.cumsum(ds * 0.5 * (np.sin(phi[1:]) + np.sin(phi[:-1])))])
    z *= wall_height / z[-1]
    return np.column_stack([HALF_FLOOR + q, z])


def parametric_marked_points(radius: float, design_speed: float, wall_height: float) -> np.ndarray:
    """The 20 marked points (20, 2) of a curve frame, normalized metric (q, z), m.

    1-4 the standard inner wall (top to foot), 5-8 the half floor from the inner fillet to
    the centre, 9-20 Bezier control points least-squares fitted to the target outer wall
    (control 8 at the floor end and 9 on the floor are fixed by the section rules).
    """
    target = _wall_shape(radius, design_speed, wall_height)
    seg = np.linalg.norm(np.diff(target, axis=0), axis=1)
    u = np.concatenate([[0.0], np.cumsum(seg)]) / seg.sum()
    b = bernstein_matrix(12, u)
    # unknowns: q of control 1; q, z of controls 2..12; control 12 pinned to the top
    top = target[-1]
    rhs = target - np.outer(b[:, 0], (HALF_FLOOR, 0.0)) - np.outer(b[:, 12], top)
    a_q = b[:, 1:12]
    a_z = b[:, 2:12]
    cq = np.linalg.lstsq(a_q, rhs[:, 0], rcond=None)[0]
    cz = np.linalg.lstsq(a_z, rhs[:, 1], rcond=None)[0]
    ctrl = np.zeros((13, 2))
    ctrl[0] = (HALF_FLOOR, 0.0)
    ctrl[1:12, 0] = cq
    ctrl[2:12, 1] = cz
    ctrl[12] = top
    inner_x = -(HALF_FLOOR + FILLET_R)
    wall = np.column_stack([np.full(4, inner_x), FILLET_R + WALL * np.linspace(1, 0, 4)])
    floor = np.column_stack([np.linspace(-HALF_FLOOR, 0.0, 4), np.zeros(4)])
    return np.concatenate([wall, floor, ctrl[1:]])


def parametric_section(
    radius: float, design_speed: float, wall_height: float, direction: str
) -> np.ndarray:
    """Section (80, 2) of a curve from the parametric generator, m."""
    return curve_section(parametric_marked_points(radius, design_speed, wall_height), direction)


def section_u(section: np.ndarray) -> np.ndarray:
    """Lateral arc length u (..., 80) of each point from the profile line, m, + left.

    section : (..., 80, 2). Polyline lengths corrected by those of the standard section,
    so u == w exactly on straights.
    """
    from .assembly_nb import polyline_cum_nb  # numba: loaded where sections are assembled

    sec = np.asarray(section, dtype=float)

    def cum(p: np.ndarray, idx: np.ndarray) -> np.ndarray:
        flat = np.ascontiguousarray(p.reshape(-1, p.shape[-2], 2))
        out = np.empty((flat.shape[0], len(idx)))
        polyline_cum_nb(flat, idx, out)
        return out.reshape(p.shape[:-2] + (len(idx),))

    std = standard_section()
    out = np.empty(sec.shape[:-1])
    for side, idx in ((1.0, np.arange(N_SIDE, N_POINTS)), (-1.0, np.arange(N_SIDE - 1, -1, -1))):
        out[..., idx] = side * (np.abs(W[idx]) + cum(sec, idx) - cum(std, idx))
    return out


def _half(side: str) -> np.ndarray:
    """Indices of one half outward from the centre."""
    return np.arange(N_SIDE, N_POINTS) if side == "left" else np.arange(N_SIDE - 1, -1, -1)


def wall_inclination(
    section: np.ndarray, side: str, u: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Inclination of one half from the centre outward: (u at segment midpoints, angle rad).

    Angle 0 = horizontal floor, pi/2 = vertical wall; side "left" or "right";
    u : the section's (80,) lateral arc lengths if already known.
    """
    sec = np.asarray(section, dtype=float)
    u = section_u(sec) if u is None else u
    idx = _half(side)
    d = np.diff(sec[idx], axis=0)
    out_sign = 1.0 if side == "left" else -1.0
    ang = np.arctan2(d[:, 1], out_sign * d[:, 0])
    return 0.5 * (u[idx][1:] + u[idx][:-1]), ang


def equilibrium_u_many(
    sections: np.ndarray, u: np.ndarray, curvature: np.ndarray, slope: np.ndarray, speed: float
) -> np.ndarray:
    """Equilibrium lateral position (K,) m on each of K sections for a sled at ``speed``.

    sections : (K, 80, 2); u : (K, 80) their lateral arc lengths; curvature : (K,) signed,
    1/m (> 0: left curve, outer wall on the right); slope : (K,) rad. The position is where
    the outer wall's inclination (at segment midpoints, interpolated) first reaches the
    equilibrium roll atan(v^2 |kappa| / (g cos slope)); clamped to the wall top when the
    wall is not that steep; 0 on straights.
    """
    return equilibrium_u_speeds(sections, u, curvature, slope, [speed])[0]


def equilibrium_u_speeds(
    sections: np.ndarray,
    u: np.ndarray,
    curvature: np.ndarray,
    slope: np.ndarray,
    speeds: Sequence[float] | np.ndarray,
) -> np.ndarray:
    """:func:`equilibrium_u_many` for each of V speeds (m/s): (V, K), m. The walls'
    inclinations are computed once for all speeds."""
    sec = np.asarray(sections, dtype=float)
    u = np.asarray(u, dtype=float)
    kappa = np.asarray(curvature, dtype=float)
    out = np.zeros((len(speeds), len(sec)))
    psis = [np.arctan(v * v * np.abs(kappa) / (G * np.cos(slope))) for v in speeds]
    for side, mask in (("right", kappa > 0), ("left", kappa < 0)):
        if not np.any(mask):
            continue
        idx = _half(side)
        d = np.diff(sec[mask][:, idx], axis=1)
        ang = np.arctan2(d[..., 1], (1.0 if side == "left" else -1.0) * d[..., 0])
        uh = u[mask][:, idx]
        um = 0.5 * (uh[:, 1:] + uh[:, :-1])
        rows = np.arange(len(ang))
        for j, psi in enumerate(psis):
            p = psi[mask][:, None]
            above = ang >= p
            k = np.where(above.any(axis=1), above.argmax(axis=1), -1)
            kk = np.clip(k, 1, ang.shape[1] - 1)
            f = np.clip(
                (p[:, 0] - ang[rows, kk - 1])
                / np.maximum(ang[rows, kk] - ang[rows, kk - 1], 1e-12),
                0.0,
                1.0,
            )
            val = um[rows, kk - 1] + f * (um[rows, kk] - um[rows, kk - 1])
            val = np.where(k == 0, um[:, 0], val)
            out[j, mask] = np.where(k < 0, uh[:, -1], val)  # -1: clamped to the wall top
    return out


def equilibrium_point(
    section: np.ndarray,
    speed: float,
    curvature: float,
    slope: float = 0.0,
    u: np.ndarray | None = None,
) -> tuple[float, float, float]:
    """Where the outer wall's inclination equals the equilibrium roll: (u, y, z), m.

    The outer side is the right one in a left curve (curvature > 0). Clamped to the wall
    top when the wall is not steep enough; (0, 0, 0) on a straight. u : the section's
    (80,) lateral arc lengths if already known.
    """
    if curvature == 0.0:
        return 0.0, 0.0, 0.0
    sec = np.asarray(section, dtype=float)
    side = "right" if curvature > 0 else "left"
    u_all = section_u(sec) if u is None else np.asarray(u, dtype=float)
    ueq = float(
        equilibrium_u_many(sec[None], u_all[None], np.array([curvature]), np.array([slope]), speed)[
            0
        ]
    )
    idx = _half(side)
    uh = u_all[idx] * (1.0 if side == "left" else -1.0)
    y = float(np.interp(abs(ueq), uh, sec[idx, 0]))
    z = float(np.interp(abs(ueq), uh, sec[idx, 1]))
    return ueq, y, z


def equilibrium_u(section: np.ndarray, speed: float, curvature: float, slope: float = 0.0) -> float:
    """Lateral position u (m, + left) where the outer wall's inclination is the roll a sled
    settles at, atan(v^2 |kappa| / (g cos slope)); see :func:`equilibrium_point`."""
    return equilibrium_point(section, speed, curvature, slope)[0]


def frames_sections(
    points_px: np.ndarray | None,
    direction: str,
    radius: float,
    design_speed: float,
    wall_height: float,
) -> np.ndarray:
    """Sections (F, 80, 2) of a curve's frames: from marked pixels, else parametric (F=1)."""
    if points_px is None:
        return parametric_section(radius, design_speed, wall_height, direction)[None]
    return np.stack([section_from_pixels(p, direction) for p in points_px])


def bezier_sections(frames: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Sections (len(u), 80, 2) interpolated between frames (F, 80, 2) by one Bezier."""
    if frames.shape[0] == 1:
        return np.repeat(frames, len(u), axis=0)
    return bezier(frames, u)
