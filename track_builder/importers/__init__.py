"""Importers: track specs from a team's data (a surveyed alignment, a scan's point cloud,
recorded descents of an instrumented sled).

Each importer fits the builder's own parts (straights, clothoids, arcs, the elevation
table, curve sections) to the data and writes an ordinary spec TOML whose ``[source]`` table
says where each part came from and the fit's error (see :func:`import_alignment`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..files import make_folder
from .alignment import fit_alignment, read_alignment
from .specwrite import spec_dict, write_spec


def import_alignment(
    path: str | Path,
    out: str | Path,
    *,
    name: str | None = None,
    start: float | None = None,
    finish: float | None = None,
    preview: str | Path | None = None,
    force: bool = False,
    progress: bool = True,
) -> dict:
    """Fit an alignment CSV and write the spec to ``out`` (and a fit preview PNG to
    ``preview``; existing files refused unless ``force``); returns the fit report (m).
    ``progress``: the plan fit's bar on stderr."""
    data = read_alignment(path)
    fit = fit_alignment(data, progress=progress)
    plan, rep = fit["plan"], fit["report"]
    source = {
        "kind": "alignment",
        "file": data.file,
        "sha256": data.sha256,
        "points": rep["points"],
        "plan": "fitted straights, clothoids and arcs (track_builder.importers.linefit)",
        "elevation": "fitted table, rows 5 m apart (least squares)",
        "plan_residual_rms_m": rep["plan_residual_rms"],
        "plan_residual_max_m": rep["plan_residual_max"],
        "elevation_residual_rms_m": rep["elevation_residual_rms"],
        "elevation_residual_max_m": rep["elevation_residual_max"],
        "curves": [
            f"C{k + 1}: design_speed {c['design_speed']:.2f} m/s from {c['design_speed_from']}; "
            f"wall_height {c['wall_height']:.2f} m from {c['wall_height_from']}"
            for k, c in enumerate(fit["curves"])
        ],
    }
    name = name or Path(out).stem
    spec = spec_dict(
        name, plan, fit["table"], fit["curves"], start=start, finish=finish, source=source
    )
    header = (
        f"Track {name}: imported from the alignment {data.file} "
        f"(skeleton track import alignment).\nFit residuals: plan "
        f"{rep['plan_residual_rms'] * 100:.1f} cm RMS, elevation "
        f"{rep['elevation_residual_rms'] * 100:.1f} cm RMS; see [source]."
    )
    written = write_spec(spec, out, header, force=force)
    rep = dict(rep)
    if preview:
        from ..centerline import CenterLine
        from .preview import write_fit_preview

        rep["preview"] = str(
            write_fit_preview(
                CenterLine(written),
                preview,
                xy=data.xyz[:, :2],
                station=plan.stations,
                plan_residual=np.linalg.norm(plan.residuals, axis=1),
                z_residual=fit["rz"],
                title=name,
                force=force,
            )
        )
    rep.update({"spec": str(out), "name": name, "source": "alignment", "input": str(path)})
    rep["design_speeds"] = [c["design_speed"] for c in fit["curves"]]
    return rep


def import_descents(
    paths: list[str | Path],
    out: str | Path,
    *,
    timing: str | Path,
    name: str | None = None,
    start: float | None = None,
    finish: float | None = None,
    start_elevation: float | None = None,
    finish_elevation: float | None = None,
    length: float | None = None,
    preview: str | Path | None = None,
    progress: bool = True,
    force: bool = False,
) -> dict:
    """Estimate a track from recorded descents (IMU CSVs + the timing CSV, see
    :mod:`track_builder.importers.descents`) and write the spec to ``out`` with the fused
    estimates beside it (``<out stem>_estimates.csv``), both or neither; returns the report."""
    import re

    from ..files import Staging
    from .descents import estimates_text, fit_descents
    from .specwrite import checked_text

    out = Path(out)
    fit = fit_descents(
        paths,
        timing,
        start_elevation=start_elevation,
        finish_elevation=finish_elevation,
        length=length,
        progress=progress,
    )
    plan, rep, fused = fit["plan"], fit["report"], fit["fused"]
    est_path = out.with_name(out.stem + "_estimates.csv")
    ds = fit["descents"]
    source = {
        "kind": "descents",
        "files": [d.file for d in ds],
        "sha256": [d.sha256 for d in ds],
        "timing": Path(timing).name,
        "estimates": est_path.name,
        "plan": "fused descents (IMU + timing, RTS smoother; the tilt mapped on the fitted "
        "curves' blended sections in a second pass) fitted as straights, clothoids and arcs "
        "on the timing-anchored stations, to the points and the curvature "
        "(track_builder.importers.descents, linefit.fit_plan_anchored)",
        "elevation": (
            "the strapdown velocity's vertical, integrated, "
            + (
                f"anchored to the known elevations {start_elevation:g} / {finish_elevation:g} m"
                if start_elevation is not None and finish_elevation is not None
                else (
                    f"anchored to the known start elevation {start_elevation:g} m"
                    if start_elevation is not None
                    else "relative: 0 at the first timing point (no known elevations)"
                )
            )
        ),
        "frame": "the first descent's start heading is the x axis",
        "plan_residual_rms_m": rep["plan_residual_rms"],
        "elevation_residual_rms_m": rep["elevation_residual_rms"],
        "plan_sigma_rms_m": rep["plan_sigma_rms"],
        "elevation_sigma_rms_m": rep["elevation_sigma_rms"],
        "speed_sigma_rms_m_s": rep["speed_sigma_rms"],
        "sigma_covers": (
            "the sensors' noise and offsets and the runs' differences (spread over the "
            "descents / sqrt(n)); not the method's own error, the same in every descent "
            "(the section shape assumed for the tilt, the runners' no-slip bounds)"
        ),
        "curves": [
            f"C{k + 1}: design_speed {c['design_speed']:.2f} m/s from {c['design_speed_from']}; "
            f"wall_height {c['wall_height']:.2f} m from {c['wall_height_from']}"
            for k, c in enumerate(fit["curves"])
        ],
    }
    name = name or out.stem
    s_end = plan.station0 + plan.length
    marks = [(p, s) for p, s in fit["marks"] if plan.station0 <= s <= s_end]
    if finish is None:
        finish = min(fit["marks"][-1][1], s_end)
    if start is None:
        start = max(fit["marks"][0][1], plan.station0)
    spec = spec_dict(
        name, plan, fit["table"], fit["curves"], start=start, finish=finish, source=source
    )
    spec["timing"] = [
        {"name": p, "station": s} for p, s in marks if not re.fullmatch(r"C\d+ (in|out)", p)
    ]
    header = (
        f"Track {name}: estimated from {len(ds)} recorded descents "
        f"(skeleton track import descents).\nFused line: plan sigma "
        f"{rep['plan_sigma_rms'] * 100:.0f} cm RMS, elevation sigma "
        f"{rep['elevation_sigma_rms'] * 100:.0f} cm RMS; estimates along the track in "
        f"{est_path.name}; see [source]."
    )
    text, written = checked_text(spec, out, header)
    make_folder(out.parent)
    with Staging(force=force) as stage:
        stage.open(out, text=True).write(text)
        stage.open(est_path, text=True).write(estimates_text(fused))
        stage.commit()
    rep = dict(rep)
    if preview:
        from ..centerline import CenterLine
        from .preview import write_fit_preview

        g, p = fit["extended"]
        line = CenterLine(written)
        rep["preview"] = str(
            write_fit_preview(
                line,
                preview,
                xy=p[:, :2],
                station=plan.stations,
                plan_residual=np.linalg.norm(plan.residuals, axis=1),
                z_residual=fit["rz"],
                title=f"{name} (from {len(ds)} descents)",
                descents=(fused["station"], fused["lines"], fused["xyz"]),
                force=force,
            )
        )
    rep.update(
        {
            "spec": str(out),
            "estimates": str(est_path),
            "name": name,
            "source": "descents",
            "input": [str(p) for p in paths],
        }
    )
    rep["design_speeds"] = [c["design_speed"] for c in fit["curves"]]
    rep["sled_height_max"] = [c["sled_height_max"] for c in fit["curves"]]
    return rep
