"""The report's build: every log read, the figures rendered into a staging folder, published."""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from skeleton_exudyn.analysis.practice import compare_logs
from skeleton_exudyn.analysis.report.figures import (
    COMPARE_FIGURES,
    RUN_FIGURES,
    Figure,
    render_figure,
    render_overview,
)
from skeleton_exudyn.analysis.report.summary import (
    Run,
    compare_summary,
    load_run,
    summarize,
    summary_lines,
    track_info,
)
from skeleton_exudyn.core.errors import SkeletonError
from skeleton_exudyn.run.runlog import RunLog
from track_builder.files import (
    check_folder_target,
    make_folder,
    make_temp_dir,
    named_in,
    publish_dir,
)


def won_lost_summary(run: RunLog, ghost: RunLog, track: Any = None) -> dict[str, Any] | None:
    """Where run B won and lost time against run A, per section (causes are estimates);
    None when the two logs are of different tracks."""
    try:
        return compare_logs(run, ghost, track)
    except SkeletonError:
        return None


def build_report(
    logs: Sequence[str | Path],
    out: str | Path | None = None,
    *,
    track: Any = None,
    load_track: bool = True,
    progress: bool = False,
    force: bool = False,
) -> dict[str, Any]:
    """Write the figures and ``summary.json`` for one run log, or two to compare.

    logs : one or two run-log paths (every log is read before anything is written).
    out : output folder (default ``<first log stem>_report`` beside it).
    track : a Track-like object to use instead of loading ``meta["track"]``.
    load_track : False draws without the track unless ``track`` is given.
    force : write into an existing non-empty ``out`` (else refused, see
    :func:`track_builder.files.check_folder_target`).
    Returns the summary (also written to ``summary.json``).
    """
    import matplotlib

    matplotlib.use("Agg")
    if not 1 <= len(logs) <= 2:
        raise ValueError(f"report takes one run log or two to compare, got {len(logs)}")
    labels = [Path(p).stem for p in logs]
    if len(logs) == 2 and labels[0] == labels[1]:
        labels = [f"A {labels[0]}", f"B {labels[1]}"]
    out = Path(out) if out else Path(logs[0]).with_name(Path(logs[0]).stem + "_report")
    replace = check_folder_target(out, force=force, what="report")
    runs = [load_run(p, lab) for p, lab in zip(logs, labels, strict=True)]
    info = track_info(runs[0].log, track, load=load_track, progress=progress)

    summary: dict[str, Any] = {"runs": [summarize(r, info) for r in runs], "comparison": None}
    if len(runs) == 2:
        summary["comparison"] = compare_summary(runs[0], runs[1], info)
        summary["won_lost"] = won_lost_summary(runs[1].log, runs[0].log, info.track)

    jobs: list[tuple[Figure, list[Run], str]] = []
    prefixes = [""] if len(runs) == 1 else ["a_", "b_"]
    for pre, r in zip(prefixes, runs, strict=True):
        jobs += [(f, [r], pre + f.name) for f in RUN_FIGURES]
    if len(runs) == 2:
        jobs += [(f, runs, f.name) for f in COMPARE_FIGURES]

    make_folder(out.parent)
    tmp = make_temp_dir(out)
    bar = None
    try:
        if progress:
            bar = tqdm(
                total=len(jobs) + len(prefixes) + (len(runs) == 2),
                unit="fig",
                desc="report",
                file=sys.stderr,
                leave=False,
            )
        files = []
        for fig, rr, stem in jobs:
            render_figure(fig, rr, info, tmp / f"{stem}.png")
            files.append(f"{stem}.png")
            if bar is not None:
                bar.update()
        pages = [
            (
                [f"{pre}{f.name}.png" for f in RUN_FIGURES],
                f"{pre}overview.png",
                f"Run report - {r.label}",
                summary_lines(rs),
            )
            for pre, r, rs in zip(prefixes, runs, summary["runs"], strict=True)
        ]
        if len(runs) == 2:
            pages.append(
                (
                    [f"{f.name}.png" for f in COMPARE_FIGURES],
                    "compare_overview.png",
                    f"Comparison - {runs[1].label} vs {runs[0].label}",
                    (),
                )
            )
        for pngs, name, title, text in pages:
            note = f"\n{info.note}" if info.note else ""
            render_overview([tmp / p for p in pngs], tmp / name, title + note, text=text)
            files.append(name)
            if bar is not None:
                bar.update()
        if bar is not None:
            bar.close()
        publish(tmp, out, files, summary, replace=replace)
    except OSError as e:
        raise named_in(e, out, tmp) from None
    finally:
        if bar is not None:
            bar.close()  # also when interrupted: no half-drawn bar before the last line
        shutil.rmtree(tmp, ignore_errors=True)
    return summary


def publish(
    tmp: Path, out: Path, files: Sequence[str], summary: dict[str, Any], *, replace: bool = False
) -> None:
    """Move the rendered ``files`` and ``summary.json`` (with ``out`` and ``figures`` added)
    from the staging folder ``tmp`` into ``out``: the folder gets files only once all of them
    were rendered (:func:`track_builder.files.publish_dir`; ``replace``: an existing folder's
    files may be replaced, as ``--force`` allowed)."""
    summary["out"] = str(out)
    summary["figures"] = list(files)
    (tmp / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False))
    publish_dir(tmp, out, [*files, "summary.json"], replace=replace)
