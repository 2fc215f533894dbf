"""Import of a point cloud of the track surface (.ply, .las/.laz, .xyz) -> a track spec.

Formats: ``.ply`` vertices (read with trimesh), ``.las``/``.laz`` (laspy, read in chunks;
``.laz`` needs a LAZ backend such as lazrs), ``.xyz`` text with ``x y z`` per line
(whitespace separated, further columns ignored, ``#`` comments; read in chunks). Metres,
z up. The track runs from the higher end of the cloud to the lower.

Method (two passes over the points, each in chunks of ``CHUNK``; memory bounded by the
kept sample, ``SAMPLE`` points):

1. pass 1 keeps an evenly strided sample of the points (the stride doubles whenever the
   sample is full: deterministic, bounded);
2. the ends: the sample in 1 m voxels, connected (26-neighbours), the two ends of the
   ribbon by a double breadth-first sweep; the start is the higher one;
3. the profile line by marching 1 m steps from the start: in a 1 m slab across the
   predicted heading, the floor height is the median of the points near the centre, and
   the inner face of each side wall is the median lateral position of the points 0.2-0.5 m
   above the floor; the centre is 0.75 m (the standard section's half width between the
   wall faces) in from the wall nearer the centre (in a curve the inner side keeps the
   standard section, the outer wall runs out), or midway on a straight; a step without
   both walls is predicted from the last steps and not recorded (a hole);
4. the centres are fitted as an alignment (track_builder.importers.linefit and the
   elevation table of track_builder.importers.alignment);
5. per curve the outer wall height of the parametric section (the only free parameter of
   the builder's parametric section) by a bounded 1-D robust fit of the section to the
   sampled points in the curve, expressed in the fitted line's moving frame (y along L, z
   along U); then marked frames (the spec's csv sections, 4 per curve, their outer walls
   free: track_builder.importers.cloudframes) fitted to the same points, kept where they
   fit clearly better (RMS below ``FRAME_GAIN`` times the parametric one) and written to
   ``<out stem>_sections.csv`` beside the spec (both files or neither);
6. pass 2: every point's distance to the built surface in its section plane (points more
   than ``OUTLIER`` from it are counted as outliers and left out of the RMS).
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..centerline import CenterLine
from ..errors import TrackSpecError
from ..files import make_folder, open_input
from ..layout import parse_checked_spec
from ..spec import load_spec, parse_spec
from ..track import build_track
from .alignment import design_speed_rule, fit_elevation
from .cloudframes import FRAMES, fit_curve_frames, frames_csv_text
from .cloudprofile import find_ends, march_centres
from .cloudread import read_sample
from .cloudsection import curve_wall_fit, polyline_distance, section_coords, surface_residuals
from .linefit import fit_plan
from .specwrite import spec_dict, write_spec

# marked frames replace the parametric section where their RMS is below this share of its RMS
FRAME_GAIN = 0.9


def import_cloud(
    path: str | Path,
    out: str | Path,
    *,
    name: str | None = None,
    start: float | None = None,
    finish: float | None = None,
    preview: str | Path | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict:
    """Fit a track spec to a point cloud and write it to ``out`` (existing files refused
    unless ``force``); returns the report (m)."""
    from ..files import check_target

    path = Path(path)
    csv_name = f"{Path(out).stem}_sections.csv"
    # the --force rule for the sections CSV that may be written beside the spec, up front
    check_target(Path(out).with_name(csv_name), force=force, what="sections CSV")
    sample, total, stride = read_sample(path, progress=progress)
    a, b = find_ends(sample)
    centres = march_centres(sample, a, b, progress=progress)
    if len(centres) < 20:
        raise TrackSpecError(
            path.name, "(points)", "a track surface with a floor and two side walls", "none found"
        )
    st = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres[:, :2], axis=0), axis=1))])
    plan = fit_plan(st, centres[:, :2], noise=0.01, progress=progress)
    s0, s1 = plan.station0, plan.station0 + plan.length
    knots, zt, rz = fit_elevation(plan.stations, centres[:, 2], s0, s1, 5.0)
    curves = [
        {"design_speed": design_speed_rule(1 / abs(c.kappa)), "wall_height": 3.0}
        for c in plan.curves
    ]
    name = name or Path(out).stem
    spec_d = spec_dict(name, plan, (knots, zt), curves, start=start, finish=finish)
    spec = parse_checked_spec(spec_d | {"source": {}}, f"{name}.toml")
    line = CenterLine(spec)
    walls = []
    for j, g in enumerate(spec.segments):
        if g.kind == "curve":
            walls.append(curve_wall_fit(spec, line, j, sample))
    for c, (h, _, _) in zip(curves, walls, strict=True):
        c["wall_height"] = h
    spec_d = spec_dict(name, plan, (knots, zt), curves, start=start, finish=finish)
    frames, sections, notes = _fit_frames(spec_d, line, sample, csv_name, progress)
    if frames:
        spec_d = spec_dict(
            name, plan, (knots, zt), curves, start=start, finish=finish, sections=sections
        )
    sha = hashlib.sha256()
    with open_input(path, "point cloud", None, TrackSpecError) as fh:
        for blk in iter(lambda: fh.read(1 << 22), b""):
            sha.update(blk)
    rp = np.linalg.norm(plan.residuals, axis=1)
    source = {
        "kind": "cloud",
        "file": path.name,
        "sha256": sha.hexdigest(),
        "points": total,
        "sample_stride": stride,
        "plan": "profile line marched along the floor between the wall faces, fitted as "
        "straights, clothoids and arcs (track_builder.importers.cloud)",
        "elevation": "floor height at the line, table rows 5 m apart (least squares)",
        "plan_residual_rms_m": float(np.sqrt(np.mean(rp**2))),
        "elevation_residual_rms_m": float(np.sqrt(np.mean(rz**2))),
        "curves": [
            f"C{k + 1}: wall_height {c['wall_height']:.3f} m fitted to {n} points "
            f"({r * 100:.1f} cm RMS); {note}; design_speed {c['design_speed']:.2f} m/s "
            "from rule 4 (not in the surface: the sections do not depend on it)"
            for k, (c, (_, r, n), note) in enumerate(zip(curves, walls, notes, strict=True))
        ],
    }
    if frames:
        source["sections_csv"] = csv_name
    spec_d["source"] = source
    with tempfile.TemporaryDirectory() as tmp:
        if frames:  # the spec reads its csv sections beside it
            (Path(tmp) / csv_name).write_text(frames_csv_text(np.concatenate(frames)))
        tmp_spec = parse_spec(spec_d, f"{name}.toml", base_dir=Path(tmp))
        track = build_track(tmp_spec, progress=progress)
    surf = surface_residuals(track, path, progress=progress)
    source.update({k + "_m" if "residual" in k else k: v for k, v in surf.items()})
    header = (
        f"Track {name}: imported from the point cloud {path.name} "
        f"(skeleton track import cloud).\nSurface residual "
        f"{surf['surface_residual_rms'] * 100:.1f} cm RMS over {surf['surface_points']} points; "
        "see [source]."
    )
    if frames:
        _write_with_sections(spec_d, out, header, csv_name, np.concatenate(frames), force)
    else:
        write_spec(spec_d, out, header, force=force)
    rep = {
        "points": total,
        "sample": len(sample),
        "centres": len(centres),
        "plan_residual_rms": source["plan_residual_rms_m"],
        "plan_residual_max": float(rp.max()),
        "elevation_residual_rms": source["elevation_residual_rms_m"],
        "elevation_residual_max": float(np.abs(rz).max()),
        "curves": len(plan.curves),
        "length": plan.length,
        "wall_heights": [c["wall_height"] for c in curves],
        "spec": str(out),
        "name": name,
        "source": "cloud",
        "input": str(path),
        **surf,
    }
    if preview:
        rep["preview"] = str(
            _preview(load_spec(out), track, sample, centres, plan, rz, preview, force)
        )
    return rep


def _fit_frames(spec_d: dict, line, sample, csv_name: str, progress: bool) -> tuple:
    """Marked frames for every curve whose points they fit clearly better than the
    parametric section (RMS below ``FRAME_GAIN`` times the parametric one): (frames list,
    per-curve section entries for spec_dict (None = parametric), per-curve notes)."""
    spec = parse_spec(spec_d | {"source": {}}, "fit.toml")
    frames, sections, notes = [], [], []
    curve_idx = [j for j, g in enumerate(spec.segments) if g.kind == "curve"]
    for j in tqdm(curve_idx, desc="curve sections", unit=" curve", disable=not progress):
        fr, rms_f, rms_p, n = fit_curve_frames(spec, line, j, sample)
        if n >= 200 and rms_f < FRAME_GAIN * rms_p:
            first = FRAMES * len(frames) + 1
            frames.append(fr)
            sections.append({"csv": csv_name, "frames": list(range(first, first + FRAMES))})
            notes.append(
                f"section: {FRAMES} marked frames fitted to {n} points ({rms_f * 100:.2f} cm "
                f"RMS; the parametric section's {rms_p * 100:.2f} cm)"
            )
        else:
            sections.append(None)
            notes.append(
                f"section: parametric ({rms_p * 100:.2f} cm RMS; marked frames "
                f"{rms_f * 100:.2f} cm, not better by {(1 - FRAME_GAIN) * 100:.0f} %)"
            )
    return frames, sections, notes


def _write_with_sections(
    spec_d: dict, out: str | Path, header: str, csv_name: str, frames: np.ndarray, force: bool
) -> None:
    """The spec and its sections CSV beside it, both or neither (files.Staging)."""
    from ..files import Staging
    from .specwrite import checked_text

    out = Path(out)
    csv_text = frames_csv_text(frames)
    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / csv_name).write_text(csv_text)
        text, _ = checked_text(spec_d, Path(tmp) / out.name, header)
    make_folder(out.parent)
    with Staging(force=force) as stage:
        stage.open(out, text=True).write(text)
        stage.open(out.with_name(csv_name), text=True).write(csv_text)
        stage.commit()


def _preview(spec, track, sample, centres, plan, rz, path, force: bool = False) -> Path:
    from .preview import write_fit_preview

    line = track.centerline
    grid = track.grid
    secs = []
    picks = [0.5 * (c.s_arc_start + c.s_arc_end) for c in line.curves[:2]]
    picks.append(0.5 * (line.s0 + (line.curves[0].s_entry if line.curves else line.s_end)))
    for s in picks:
        kk = int(np.clip(np.searchsorted(grid.s, s), 0, len(grid.s) - 1))
        c = line.position(grid.s[kk : kk + 1])[0]
        near = sample[np.linalg.norm(sample - c, axis=1) < 6.0]
        k, y, z = section_coords(line, grid.s, near)
        m = np.abs(grid.s[k] - grid.s[kk]) < 0.5
        d = polyline_distance(track.yz[k[m]], y[m], z[m])
        secs.append((float(grid.s[kk]), np.column_stack([y[m], z[m]]), track.yz[kk], d))
    return write_fit_preview(
        line,
        path,
        xy=centres[:, :2],
        station=plan.stations,
        plan_residual=np.linalg.norm(plan.residuals, axis=1),
        z_residual=rz,
        title=f"{spec.name} (marched centres)",
        sections=secs,
        force=force,
    )
