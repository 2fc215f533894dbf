"""Import of a surveyed alignment: a CSV of the profile line -> an ordinary track spec.

Format (UTF-8 CSV, one header row; metres, z up)::

    station,x,y,z[,bank_deg][,wall_height]
    0.0,0.000,0.000,100.000
    2.0,2.000,0.001,99.920,0.0
    ...

``station`` is the plan arc length along the line (as in the spec), strictly increasing, at
most ``MAX_GAP`` m between rows; it needs only be roughly right (the fit re-projects every
point on the fitted line). ``bank_deg`` (optional) is the roll the section asks at the
design speed, degrees (its size is used; 0 on straights); ``wall_height`` (optional) the
outer wall top above the floor in curves, m.

What comes from where: the plan (straights, clothoids, arcs) and the elevation table are
fitted to the points; a curve's design speed comes from ``bank_deg`` in its arc
(v = sqrt(g R cos(slope) tan(bank)), the bank rule of :mod:`track_builder.banking`
inverted) or, without it, from the radius rule of the track rules (total load 4 g at the
design speed, rule 4 of :mod:`track_builder.rules`); the wall height from ``wall_height`` or
rule 8 (2.2 m at <= 20 m/s to 4.0 m at >= 35 m/s). Every such choice is written into the
spec's ``[source]`` table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import make_lsq_spline
from scipy.spatial import cKDTree

from ..errors import TrackSpecError, clip_text
from ..layout import LAYOUT_CLEARANCE
from ..spec import MAX_GRADE
from .csvrows import cell_number, csv_rows, header_columns
from .linefit import PlanFit, fit_plan

MAX_GAP = 10.0  # m between stations: clothoids of 10-40 m need a few points each
MIN_ROWS = 10
G = 9.81
G_LIMIT = 4.0  # g, total load at the design speed (rules.py KNOBS["g_limit"] default)
WALL_MIN, WALL_MAX = 2.2, 4.0  # m, rule 8 of track_builder.rules (park_city.toml)
KNOT_SPACING = 5.0  # m between elevation-table rows fitted to the points
COLUMNS = ("station", "x", "y", "z")
OPTIONAL = ("bank_deg", "wall_height")


@dataclass(frozen=True)
class Alignment:
    """Rows of an alignment CSV: stations (n,), xyz (n, 3), optional bank (n,) deg and wall
    height (n,) m (NaN where a row leaves it empty); file name and SHA-256."""

    file: str
    station: np.ndarray
    xyz: np.ndarray
    bank_deg: np.ndarray | None
    wall_height: np.ndarray | None
    sha256: str


def read_alignment(path: str | Path) -> Alignment:
    """Read and check an alignment CSV; TrackSpecError names the file and row on any problem."""
    path = Path(path)
    fname = path.name
    # the one input reader: a regular file (no FIFO, device or folder), at most 16 MB
    rows, sha = csv_rows(path, "alignment CSV")
    cols = header_columns(fname, rows, COLUMNS)
    header = list(cols)
    for h in header:
        if h not in COLUMNS + OPTIONAL:
            raise TrackSpecError(
                fname, f"(header).{clip_text(h)}", f"one of the columns {list(COLUMNS + OPTIONAL)}"
            )
    vals: dict[str, list[float]] = {h: [] for h in header}
    line_of: list[int] = []
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        for h, i in cols.items():
            cell = row[i].strip() if i < len(row) else ""
            if cell == "" and h in OPTIONAL:
                vals[h].append(math.nan)
                continue
            vals[h].append(cell_number(fname, r, h, cell))
        line_of.append(r)
    n = len(line_of)
    if n < MIN_ROWS:
        raise TrackSpecError(fname, "(rows)", f"at least {MIN_ROWS} rows of points", n)
    s = np.array(vals["station"])
    xyz = np.column_stack([vals["x"], vals["y"], vals["z"]])
    rows_no = np.array(line_of)
    ds = np.diff(s)
    dxy = np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1)
    grade = np.abs(np.diff(xyz[:, 2])) / np.where(ds > 0, ds, 1.0)
    # row checks between neighbours: (bad step mask, column, expected, got) for step j-1 -> j
    checks = (
        (
            ds <= 0,
            "station",
            lambda j: (
                f"a station > {s[j - 1]:g} (row {rows_no[j - 1]}; stations strictly increasing)"
            ),
            lambda j: s[j],
        ),
        (
            ds > MAX_GAP,
            "station",
            lambda j: (
                f"at most {MAX_GAP:g} m after row {rows_no[j - 1]} (station "
                f"{s[j - 1]:g}): a gap in the survey"
            ),
            lambda j: s[j],
        ),
        (
            dxy > 1.2 * ds + 0.1,
            "x",
            lambda j: (
                f"a point about {ds[j - 1]:.2f} m (the station step) from row "
                f"{rows_no[j - 1]} in plan: the line jumps"
            ),
            lambda j: f"{dxy[j - 1]:.2f} m",
        ),
        (
            grade > MAX_GRADE,
            "z",
            lambda j: (
                f"a grade of at most {MAX_GRADE:.0%} from row {rows_no[j - 1]} (a sliding track)"
            ),
            lambda j: f"{grade[j - 1]:.3g}",
        ),
    )
    for bad, column, expected, got in checks:
        if bad.any():
            j = int(np.argmax(bad)) + 1
            raise TrackSpecError(fname, f"row {rows_no[j]}.{column}", expected(j), got(j))
    pairs = cKDTree(xyz).query_pairs(LAYOUT_CLEARANCE, output_type="ndarray")
    if len(pairs):
        pairs = pairs[np.abs(s[pairs[:, 0]] - s[pairs[:, 1]]) > math.pi * LAYOUT_CLEARANCE]
    if len(pairs):
        d = np.linalg.norm(xyz[pairs[:, 0]] - xyz[pairs[:, 1]], axis=1)
        i, j = sorted(pairs[int(np.argmin(d))])
        raise TrackSpecError(
            fname,
            f"row {rows_no[j]}",
            f"a line that stays {LAYOUT_CLEARANCE:g} m from itself (it runs into itself)",
            f"{d.min():.2f} m from row {rows_no[i]} (station {s[i]:g})",
        )
    bank = np.array(vals["bank_deg"]) if "bank_deg" in vals else None
    if bank is not None and np.nanmax(np.abs(bank), initial=0.0) >= 85.0:
        j = int(np.nanargmax(np.abs(bank)))
        raise TrackSpecError(fname, f"row {rows_no[j]}.bank_deg", "|bank| < 85 degrees", bank[j])
    wall = np.array(vals["wall_height"]) if "wall_height" in vals else None
    if wall is not None:
        badw = np.nonzero(np.isfinite(wall) & ((wall <= 0.6) | (wall > 10.0)))[0]
        if len(badw):
            j = badw[0]
            raise TrackSpecError(
                fname, f"row {rows_no[j]}.wall_height", "a height in (0.6, 10] m", wall[j]
            )
    return Alignment(fname, s, xyz, bank, wall, sha)


def fit_elevation(
    s: np.ndarray,
    z: np.ndarray,
    s0: float,
    s1: float,
    spacing: float = KNOT_SPACING,
    *,
    robust: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Elevation table (stations, elevations) on [s0, s1], linear between rows ``spacing``
    m apart, least-squares fitted to (s, z) with points beyond 4 robust sigmas left out of a
    second pass (``robust``; off for an already smooth line); and the residuals
    z - table(s), m."""
    n = max(int(math.ceil((s1 - s0) / spacing)), 1)
    knots = np.linspace(s0, s1, n + 1)
    # every interval needs points (Schoenberg-Whitney): merge empty ones
    counts = np.histogram(s, knots)[0]
    knots = np.concatenate([[knots[0]], knots[1:-1][counts[:-1] > 0], [knots[-1]]])
    order = np.argsort(s)
    s, z = s[order], z[order]
    keep = (s >= s0) & (s <= s1)
    for _ in range(2 if robust else 1):
        t = np.concatenate([[knots[0]], knots, [knots[-1]]])
        spl = make_lsq_spline(s[keep], z[keep], t, k=1)
        r = z - spl(np.clip(s, s0, s1))
        mad = 1.4826 * np.median(np.abs(r[keep] - np.median(r[keep])))
        keep = keep & (np.abs(r) <= max(4.0 * mad, 1e-3))
    return knots, spl(knots), z - spl(np.clip(s, s0, s1))


def design_speed_from_bank(bank_deg: float, kappa: float, slope: float) -> float:
    """Design speed (m/s) at which the arc asks ``bank_deg``: the inverse of
    :func:`track_builder.banking.bank_angle` at f = 1."""
    return math.sqrt(G * math.cos(slope) * math.tan(math.radians(abs(bank_deg))) / abs(kappa))


def design_speed_rule(radius: float) -> float:
    """Design speed (m/s) of rule 4 (total load G_LIMIT g): v^2 = g R sqrt(G_LIMIT^2 - 1)."""
    return math.sqrt(G * radius * math.sqrt(G_LIMIT**2 - 1.0))


def wall_rule(speed: float) -> float:
    """Outer wall height (m) of rule 8: WALL_MIN at <= 20 m/s to WALL_MAX at >= 35 m/s."""
    return WALL_MIN + (WALL_MAX - WALL_MIN) * min(max((speed - 20.0) / 15.0, 0.0), 1.0)


def curve_sections(
    plan: PlanFit,
    slope_at,
    bank_deg: np.ndarray | None,
    wall_height: np.ndarray | None,
) -> list[dict]:
    """Per fitted curve: design speed, wall height and where each came from (the points'
    re-projected stations pick the rows inside the curve's arc / the whole curve)."""
    out = []
    st = plan.stations
    a = plan.station0
    for k, c in enumerate(plan.curves):
        a += plan.straights[k]
        arc0, arc1 = a + c.clothoid_in, a + c.clothoid_in + c.arc
        mid = 0.5 * (arc0 + arc1)
        slope = float(slope_at(mid))
        in_arc = (st >= arc0) & (st <= arc1)
        d: dict = {}
        b = bank_deg[in_arc] if bank_deg is not None else np.array([])
        b = b[np.isfinite(b)]
        if len(b):
            d["design_speed"] = design_speed_from_bank(float(np.median(np.abs(b))), c.kappa, slope)
            d["design_speed_from"] = f"bank_deg of {len(b)} rows in the arc (median)"
        else:
            d["design_speed"] = design_speed_rule(1.0 / abs(c.kappa))
            d["design_speed_from"] = f"rule 4: total load {G_LIMIT:g} g (no bank_deg in the arc)"
        in_curve = (st >= a) & (st <= a + c.length)
        w = wall_height[in_curve] if wall_height is not None else np.array([])
        w = w[np.isfinite(w)]
        if len(w):
            d["wall_height"] = float(np.max(w))
            d["wall_height_from"] = f"wall_height of {len(w)} rows (max)"
        else:
            d["wall_height"] = wall_rule(d["design_speed"])
            d["wall_height_from"] = "rule 8 from the design speed"
        out.append(d)
        a += c.length
    return out


def fit_alignment(
    data: Alignment, *, knot_spacing: float = KNOT_SPACING, progress: bool = False
) -> dict:
    """Fit an alignment: {"plan": PlanFit, "table": (stations, elevations), "curves": [...],
    "report": {...}} (residuals in m); ``progress``: the plan fit's bar on stderr."""
    plan = fit_plan(data.station, data.xyz[:, :2], progress=progress)
    s0, s1 = plan.station0, plan.station0 + plan.length
    knots, zt, rz = fit_elevation(plan.stations, data.xyz[:, 2], s0, s1, knot_spacing)

    def slope_at(x: float) -> float:
        return math.atan(
            float(np.interp(x, 0.5 * (knots[1:] + knots[:-1]), np.diff(zt) / np.diff(knots)))
        )

    curves = curve_sections(plan, slope_at, data.bank_deg, data.wall_height)
    rp = np.linalg.norm(plan.residuals, axis=1)
    report = {
        "points": int(len(data.station)),
        "plan_residual_rms": float(np.sqrt(np.mean(rp**2))),
        "plan_residual_max": float(rp.max()),
        "elevation_residual_rms": float(np.sqrt(np.mean(rz**2))),
        "elevation_residual_max": float(np.abs(rz).max()),
        "curves": len(plan.curves),
        "length": plan.length,
    }
    return {"plan": plan, "table": (knots, zt), "curves": curves, "report": report, "rz": rz}
