"""One scene run on both backends with the same inputs: the logs ``skeleton compare SCENE`` reads.

Exudyn first, then the reference solver, each with the scene's inputs (script, autopilot
reading its own backend's state, or none), ``duration`` and ``dt`` overriding the scene's;
the track is loaded once for both. The comparison itself is made from the two logs
(:func:`skeleton_exudyn.analysis.compare.compare_backends`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import load_scene_track, run_scene
from track_builder.files import check_folder_target, make_folder

BACKENDS = ("exudyn", "reference")


@dataclass(frozen=True)
class BackendRuns:
    """The logs of one scene, one per backend (in ``backends`` order), written into ``out``;
    ``track`` is the loaded track (for the plots' outline)."""

    scene: str
    out: Path
    backends: tuple[str, ...]
    logs: tuple[Path, ...]
    track: Any


def run_backends(
    scene_path: str | Path,
    out: str | Path | None = None,
    *,
    duration: float | None = None,
    dt: float | None = None,
    progress: bool = True,
    force: bool = False,
) -> BackendRuns:
    """Run a scene on both backends, the logs into ``out`` (default ``compare/<scene
    name>``). A non-empty ``out`` is refused unless ``force``
    (:func:`track_builder.files.check_folder_target`)."""
    base = load_scene(scene_path)
    out = Path(out or Path("compare") / base.name)
    check_folder_target(out, force=force, what="comparison")
    make_folder(out)
    track = None
    logs = []
    for backend in BACKENDS:
        scene = base.with_overrides(backend=backend, duration=duration, dt=dt)
        if track is None:
            track = load_scene_track(scene, progress=progress)
        path = out / f"{base.name}_{backend}.npz"
        result = run_scene(
            scene, out=path, progress=progress, track=track, force=force, step_of_more=True
        )
        logs.append(Path(result["log"]))
    return BackendRuns(base.name, out, BACKENDS, tuple(logs), track)
