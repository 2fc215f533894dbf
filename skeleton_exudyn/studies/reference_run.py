"""The scene's autopilot run, kept in the cache: section practice's start states without a ghost.

A section (``--from POINT``) starts with the state a logged run had at that point: the
ghost's, the ``--from-log`` run's, or else this run, computed once per scene, track, backend,
step size and simulator version and kept under ``$SKELETON_CACHE/practice/`` (a damaged entry
is run again).
"""

from __future__ import annotations

import hashlib
import json
import sys
from dataclasses import replace
from typing import Any

from skeleton_exudyn import __version__
from skeleton_exudyn.core.errors import SkeletonError
from skeleton_exudyn.run.runlog import RunLog, read_runlog
from skeleton_exudyn.run.session import run_scene
from track_builder.cache import cache_root
from track_builder.files import commit, make_folder, temp_name


def _reference_key(scene: Any, track: Any) -> str:
    raw = {k: v for k, v in (scene.raw or {}).items() if k not in ("inputs", "output")}
    doc = json.dumps(
        [raw, track.spec_hash, scene.solver.backend, scene.solver.dt, __version__],
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(doc.encode()).hexdigest()[:20]


def reference_log(scene: Any, track: Any, *, progress: bool = False) -> RunLog:
    """An autopilot run of ``scene`` to its end (the start states of section practice when
    no ghost is given), run once and cached under ``$SKELETON_CACHE/practice/``."""
    folder = cache_root().parent / "practice"
    path = folder / f"{scene.name}_{_reference_key(scene, track)}.npz"
    if path.is_file():
        try:
            return read_runlog(path)
        except SkeletonError:
            pass  # a damaged cache entry is rebuilt
    make_folder(folder)
    if progress:
        print(
            f"section practice: one autopilot run of {scene.name} for the start states",
            file=sys.stderr,
        )
    auto = replace(scene, inputs=replace(scene.inputs, mode="autopilot"))
    tmp = temp_name(path, "part.npz")  # a fresh name the writer claims exclusively
    try:
        run_scene(auto, out=tmp, progress=progress, track=track, step_of_more=True)
        commit(tmp, path, replace=True)  # the program's own cache entry
    finally:
        tmp.unlink(missing_ok=True)
    return read_runlog(path)
