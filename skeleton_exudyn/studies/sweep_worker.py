"""The worker side of a sweep: the per-process track cache, the kernel warm-up and one run's row."""

from __future__ import annotations

import collections
import math
import os
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from skeleton_exudyn.run.scene import Scene
from skeleton_exudyn.studies.sweep_file import SweepRun

_TRACKS: collections.OrderedDict[tuple, Any] = collections.OrderedDict()
_TRACKS_KEPT = 4  # tracks kept per process (a sweep over geometry knobs has many variants)
_WARM: set[tuple[str, str]] = set()
_LOCK = threading.Lock()


def track_key(scene: Scene) -> tuple:
    """What identifies a scene's track: its name or path and its geometry knobs."""
    return (scene.track, tuple(sorted(scene.track_knobs.items())))


def worker_track(scene: Scene):
    """The track of a scene, loaded once per process (from the on-disk cache, built only if
    absent) with its closest-point surface ready; later runs reuse it (the last few kept)."""
    key = track_key(scene)
    with _LOCK:
        tr = _TRACKS.get(key)
        if tr is None:
            from track_builder.track import load_track

            tr = load_track(scene.track, progress=False, knobs=scene.track_knobs)
            tr.surface  # noqa: B018  (built once here, not in the first run)
            _TRACKS[key] = tr
            while len(_TRACKS) > _TRACKS_KEPT:
                _TRACKS.popitem(last=False)
        _TRACKS.move_to_end(key)
        return tr


def warm_up(scene: Scene) -> None:
    """Load the scene's track and take a few steps of it in this process, so the compiled
    kernels and the backend are loaded before the first timed run (once per process)."""
    key = (scene.track, scene.solver.backend)
    if key in _WARM:
        return
    from skeleton_exudyn.run.session import run_scene

    track = worker_track(scene)
    short = replace(scene, duration=5 * scene.solver.dt, log=None)
    with tempfile.TemporaryDirectory(prefix="skeleton-warm-", dir=_scratch()) as tmp:
        run_scene(short, out=Path(tmp) / "warm.npz", track=track, progress=False)
    _WARM.add(key)


def execute_run(run: SweepRun, log_dir: str | None, timing_points: Sequence[str]) -> dict:
    """Run one sweep run here and return its result row (never raises for a run's failure)."""
    from skeleton_exudyn.run.session import check_start_on_track, run_scene

    t0, started = time.perf_counter(), time.time()
    row: dict[str, Any] = {"run_id": run.run_id, **run.overrides}
    try:
        track = worker_track(run.scene)
        check_start_on_track(run.scene, track)
        if log_dir is not None:
            Path(log_dir).mkdir(parents=True, exist_ok=True)
            # the sweep's own logs folder (a foreign folder was refused): a run redone after
            # an interruption replaces its own earlier log
            r = run_scene(
                run.scene,
                out=Path(log_dir) / f"{run.run_id}.npz",
                track=track,
                progress=False,
                force=True,
            )
        else:
            with tempfile.TemporaryDirectory(prefix="skeleton-run-", dir=_scratch()) as tmp:
                r = run_scene(run.scene, out=Path(tmp) / "run.npz", track=track, progress=False)
            r["log"] = ""
        row.update(_result_fields(r, timing_points))
        row["error"] = ""
    except Exception as e:  # a run's failure is a row, never a crashed sweep
        row.update(failed_fields("error", f"{type(e).__name__}: {e}", timing_points))
    row["run_wall_time"] = time.perf_counter() - t0
    row["started_at"] = started
    row["worker"] = _worker_name()
    return row


def _scratch() -> str | None:
    """Where a log that is not kept is written while its run goes: memory-backed /dev/shm
    where there is one (the log's periodic rewrites cost no disk I/O), else the temp folder."""
    shm = "/dev/shm"
    return shm if os.path.isdir(shm) and os.access(shm, os.W_OK) else None


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _result_fields(r: dict[str, Any], points_: Sequence[str]) -> dict[str, Any]:
    c = r.get("contacts", {})
    out = {
        "stop_reason": r["stop_reason"],
        "stop_message": r["stop_message"],
        "finished": bool(r["finished"]),
        "sim_time": float(r["sim_time"]),
        "max_speed": float(r["max_speed"]),
        "final_s": float(r["final_s"]),
        "steps": int(r["steps"]),
        "mean_iterations": float(r["mean_iterations"]),
        "lift_off_steps": int(c.get("lift_off_steps", 0)),
        "tension_steps": int(c.get("tension_steps", 0)),
        "wall_steps": int(c.get("wall_steps", 0)),
        "body_wall_steps": int(c.get("body_wall_steps", 0)),
        "realtime_factor": float(r["realtime_factor"]),
        "wall_time": float(r["wall_time"]),
        "loop_wall_time": float(r.get("loop_wall_time", math.nan)),
        "log": str(r.get("log") or ""),
    }
    splits, speeds = r.get("splits", {}), r.get("split_speeds", {})
    for p in points_:
        out[f"split.{p}"] = float(splits.get(p, math.nan))
        out[f"speed.{p}"] = float(speeds.get(p, math.nan))
    return out


def failed_fields(reason: str, message: str, points_: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "stop_reason": reason,
        "stop_message": message,
        "finished": False,
        "log": "",
        "error": message,
    }
    for k in ("sim_time", "max_speed", "final_s", "mean_iterations", "realtime_factor"):
        out[k] = math.nan
    for k in ("steps", "lift_off_steps", "tension_steps", "wall_steps", "body_wall_steps"):
        out[k] = 0
    out["wall_time"] = out["loop_wall_time"] = math.nan
    for p in points_:
        out[f"split.{p}"] = math.nan
        out[f"speed.{p}"] = math.nan
    return out
