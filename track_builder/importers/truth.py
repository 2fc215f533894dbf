"""Ground truth for the importers: data sampled from a track whose geometry is known, and
the errors of a reconstruction against it.

Noise model of a sampled alignment (a total-station / RTK survey of the profile line):
independent Gaussian errors of 10 mm horizontally per axis, 15 mm vertically (RTK GNSS
specifications are about 8 mm + 1 ppm horizontal, 15 mm + 1 ppm vertical; a total station
does better), 20 mm on the station (chainage), 0.5 degree on a bank reading.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..centerline import CenterLine
from ..files import atomic_output, make_folder

ALIGNMENT_NOISE = {"xy": 0.010, "z": 0.015, "station": 0.020, "bank_deg": 0.5}  # m, m, m, deg


def sample_alignment(
    line: CenterLine,
    path: str | Path,
    *,
    spacing: float = 2.0,
    noise: dict | None = None,
    seed: int = 0,
    bank: bool = True,
    force: bool = False,
) -> Path:
    """Write an alignment CSV sampled from ``line`` every ``spacing`` m with Gaussian noise
    (``ALIGNMENT_NOISE`` unless given; standard deviations); an existing file at ``path`` is
    refused unless ``force`` (:func:`track_builder.files.atomic_output`). Returns the path."""
    nz = dict(ALIGNMENT_NOISE if noise is None else noise)
    rng = np.random.default_rng(seed)
    s = np.arange(line.s0, line.s_end + 1e-9, spacing)
    p = line.position(s)
    n = len(s)
    cols = {
        "station": s + rng.normal(0.0, nz["station"], n),
        "x": p[:, 0] + rng.normal(0.0, nz["xy"], n),
        "y": p[:, 1] + rng.normal(0.0, nz["xy"], n),
        "z": p[:, 2] + rng.normal(0.0, nz["z"], n),
    }
    cols["station"] = np.maximum.accumulate(cols["station"])
    if bank:
        cols["bank_deg"] = np.degrees(line.bank_asked(s)) + rng.normal(0.0, nz["bank_deg"], n)
    path = Path(path)
    make_folder(path.parent)
    with atomic_output(path, force=force, text=True, what="alignment CSV") as fh:
        w = csv.writer(fh)
        w.writerow(list(cols))
        for row in zip(*cols.values(), strict=True):
            w.writerow([f"{v:.4f}" for v in row])
    return path


def line_errors(truth: CenterLine, recon: CenterLine, step: float = 0.25) -> dict:
    """Errors of a reconstructed profile line against the truth, m (and 1/m): for every
    truth point (every ``step`` m over the stretch both lines cover) the nearest point of
    the reconstruction; its plan and elevation offsets, 3D distance, and the curvature
    difference there. Keys ``*_rms``, ``*_max``."""
    sr = np.arange(recon.s0, recon.s_end, 0.02)
    pr = recon.position(sr)
    st = np.arange(truth.s0, truth.s_end, step)
    pt = truth.position(st)
    _, j = cKDTree(pr).query(pt)  # in 3D: a helix's turns lie above each other
    inside = (j > 0) & (j < len(sr) - 1)  # beyond the reconstruction's ends: not compared
    st, pt, j = st[inside], pt[inside], j[inside]
    # refine to the foot of the perpendicular on the local segment
    th = recon.heading(sr[j])
    d = pt[:, :2] - pr[j, :2]
    along = d[:, 0] * np.cos(th) + d[:, 1] * np.sin(th)
    sf = sr[j] + along
    pf = recon.position(sf)
    plan = np.linalg.norm(pt[:, :2] - pf[:, :2], axis=1)
    dz = pt[:, 2] - pf[:, 2]
    d3 = np.hypot(plan, dz)
    dk = truth.curvature(st) - recon.curvature(sf)
    out = {"compared_m": float(st[-1] - st[0]) if len(st) else 0.0}
    for k, v in (("plan", plan), ("elevation", np.abs(dz)), ("line3d", d3), ("curvature", dk)):
        out[f"{k}_rms"] = float(np.sqrt(np.mean(v**2)))
        out[f"{k}_max"] = float(np.max(np.abs(v)))
    return out


def surface_errors(truth_track, recon_track, every: int = 7) -> dict:
    """Cross-section error of a reconstructed track, m: the distance of the true surface's
    grid points (every ``every``-th section, off the ends) to the reconstructed surface
    (:class:`track_builder.importers.cloudsection.SurfaceIndex`); RMS, 95th percentile, max, and
    the RMS over the curves' sections only."""
    from .cloudsection import SurfaceIndex

    g = truth_track.grid
    ks = np.arange(every, g.n_sections - every, every)
    pts = g.points[ks].reshape(-1, 3)
    dist, k = SurfaceIndex(recon_track).distance(pts)
    last = recon_track.grid.n_sections - 1
    on = (k > 0) & (k < last)
    curve = np.repeat(np.isin(g.segment[ks], [c.segment for c in truth_track.curves]), g.w.size)
    d, dc = dist[on], dist[on & curve]
    return {
        "section_rms": float(np.sqrt(np.mean(d**2))),
        "section_p95": float(np.percentile(d, 95)),
        "section_max": float(d.max()),
        "section_rms_curves": float(np.sqrt(np.mean(dc**2))) if len(dc) else 0.0,
    }


def aligned_line_errors(truth: CenterLine, recon_spec, step: float = 0.25) -> dict:
    """:func:`line_errors` of a reconstruction given in its own plan frame (descents: the
    first descent's start heading is the x axis): the reconstruction rotated and shifted
    onto the truth first (least squares over the stations both cover, 1 m apart; plan only,
    elevations as they are). Adds ``rotation_deg`` and ``shift_m`` of that fit."""
    import dataclasses
    import math

    from .descentfuse import rigid_plan_fit

    recon = CenterLine(recon_spec)
    s = np.arange(max(truth.s0, recon.s0), min(truth.s_end, recon.s_end), 1.0)
    r, shift = rigid_plan_fit(recon.xy(s), truth.xy(s))
    ang = math.atan2(r[1, 0], r[0, 0])
    origin = r @ np.asarray(recon_spec.origin, dtype=float) + shift
    moved = dataclasses.replace(
        recon_spec,
        origin=(float(origin[0]), float(origin[1])),
        heading0=recon_spec.heading0 + ang,
    )
    out = line_errors(truth, CenterLine(moved), step)
    out["rotation_deg"] = math.degrees(ang)
    out["shift_m"] = float(np.linalg.norm(shift))
    return out
