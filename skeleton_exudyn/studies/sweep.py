"""Running a sweep: its runs in this process or as Dask tasks, into its results folder.

The sweep runner is split by concern: the sweep file and its runs
(:mod:`~skeleton_exudyn.studies.sweep_file`), one run on a worker with the per-process track
cache (:mod:`~skeleton_exudyn.studies.sweep_worker`), the Dask client
(:mod:`~skeleton_exudyn.studies.sweep_cluster`), the resumable results folder
(:mod:`~skeleton_exudyn.studies.sweep_store`) and the progress bar
(:mod:`~skeleton_exudyn.studies.sweep_progress`). This module drives them.

Python API (used by ``skeleton sweep``, the band, calibration and the line optimizer)::

    df = run_sweep("scenes/sweeps/park_city_randomized.toml", workers=2)
    df = run_batch(load_scene("scenes/straight_incline.toml"),
                   [{"sled.mu_rear": 0.01}, {"sled.mu_rear": 0.02}], workers=2)
    with sweep_client(workers=2) as client:           # one cluster for many batches
        for guess in guesses:
            df = run_batch(scene, guess, client=client, progress=False)

The rows (one per run, in the order of the given overrides) have the columns of
:data:`~skeleton_exudyn.studies.sweep_store.RESULT_COLUMNS` plus one per axis (its dotted
name), ``split.<point>`` (s from the run's start) and ``speed.<point>`` (m/s) per timing point
of the track. A run that raises or stops on a physics rule is a row with its ``stop_reason``
(``error``, ``worker_lost`` for a worker that died twice) and ``error``; the sweep goes on.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.signals import stop_on_signals
from skeleton_exudyn.run.scene import Scene, load_scene
from skeleton_exudyn.studies.sweep_cluster import dashboard_link, preload_plugin, sweep_client
from skeleton_exudyn.studies.sweep_file import (
    SweepError,
    SweepRun,
    SweepSpec,
    expand,
    load_sweep,
    make_runs,
)
from skeleton_exudyn.studies.sweep_progress import Progress, phase_times, stop_clock
from skeleton_exudyn.studies.sweep_store import (
    ResultStore,
    result_columns,
)
from skeleton_exudyn.studies.sweep_worker import execute_run, failed_fields, track_key, warm_up


def run_batch(
    base: Scene | str | Path,
    overrides: Sequence[Mapping[str, Any]],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    out: str | Path | None = None,
    keep_logs: bool = False,
    progress: bool = True,
    sweep_doc: Mapping[str, Any] | None = None,
):
    """Run ``base`` once per dict of dotted-field overrides and return the result table.

    base : a Scene or a scene file.  overrides : e.g. ``[{"sled.mu_rear": 0.01}, ...]``
    (validated before anything runs; SweepError naming the field).  workers : processes of
    the LocalCluster (default one per core; 0 runs in this process without Dask).
    scheduler : address of an existing cluster.  client : an open Dask client (see
    :func:`sweep_client`), reused across calls.  out : folder for results.parquet,
    results.csv and sweep.json (None: nothing written, logs never kept); rows already there
    are not run again.  Returns a pandas DataFrame, one row per distinct run, in input order;
    ``df.attrs`` holds ``runs``, ``done``, ``failed``, ``skipped``, ``wall_time`` (s),
    ``interrupted`` (bool), ``out``.
    """
    if not isinstance(base, Scene):
        base = load_scene(base)
    runs = make_runs(base, overrides)
    return _execute(
        runs,
        workers=workers,
        scheduler=scheduler,
        client=client,
        out=Path(out) if out is not None else None,
        keep_logs=keep_logs and out is not None,
        progress=progress,
        doc=dict(sweep_doc or {}),
        axes=list(_ordered(overrides)),
        where=str(base.path or "<scene>"),
    )


def _ordered(overrides: Sequence[Mapping[str, Any]]) -> Iterator[str]:
    seen: set[str] = set()
    for ov in overrides:
        for k in ov:
            if k not in seen:
                seen.add(k)
                yield k


def run_sweep(
    sweep: SweepSpec | str | Path,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | Path | None = None,
    progress: bool = True,
    client: Any = None,
):
    """Run a sweep file (or a loaded :class:`SweepSpec`) and return its result DataFrame.

    The output folder ``out`` (default ``sweeps/<name>/``) gets results.parquet, results.csv
    (rewritten as results come in) and sweep.json; a sweep run again into the same folder
    skips the runs already there. ``scheduler`` (or the file's) connects to an existing
    cluster; otherwise a LocalCluster of ``workers`` processes (default one per core) runs,
    unless an open ``client`` is given. See :func:`run_batch` for the rows and ``df.attrs``.
    """
    spec = sweep if isinstance(sweep, SweepSpec) else load_sweep(sweep)
    runs = expand(spec)
    folder = Path(out) if out is not None else Path("sweeps") / spec.name
    doc = {
        "name": spec.name,
        "sweep_file": str(spec.path) if spec.path else None,
        "sweep": spec.raw,
        "scene": str(spec.base.path) if spec.base.path else None,
        "mode": spec.mode,
    }
    return _execute(
        runs,
        workers=workers,
        scheduler=scheduler or spec.scheduler,
        client=client,
        out=folder,
        keep_logs=spec.keep_logs,
        progress=progress,
        doc=doc,
        axes=[a.name for a in spec.axes],
        where=spec.where,
    )


def _execute(
    runs: list[SweepRun],
    *,
    workers: int | None,
    scheduler: str | None,
    client: Any,
    out: Path | None,
    keep_logs: bool,
    progress: bool,
    doc: dict[str, Any],
    axes: Sequence[str],
    where: str,
):
    import pandas as pd

    t0 = time.perf_counter()
    if scheduler and client is None and runs:
        from skeleton_exudyn.run.dask_probe import check_scheduler

        check_scheduler(scheduler)  # before anything is built or written
    try:
        # on a cluster the geometry variants are built by the workers, in parallel
        in_process = workers == 0 and not scheduler and client is None
        points_ = prepare_tracks(runs, progress=progress, build_variants=in_process)
    except SceneError as e:
        if isinstance(e, SweepError) or e.field == "<file>":
            raise
        fld = e.field if any(e.field in r.overrides for r in runs) else f"<scene> {e.field}"
        raise SweepError(
            where, f"axes.{fld}" if not fld.startswith("<") else fld, e.expected, e.got
        ) from e
    columns = result_columns(axes, points_)
    store = ResultStore(out, columns, runs, doc) if out is not None else None
    have = store.existing() if store is not None else {}
    todo = [r for r in runs if r.run_id not in have]
    rows: dict[str, dict] = dict(have)
    log_dir = str((out / "logs").resolve()) if keep_logs and out is not None else None
    interrupted = False
    bar = Progress(len(todo), progress)
    clock = {"start": t0, "ready": math.nan, "end": math.nan, "ready_at": math.nan, "workers": 0}
    try:
        with stop_on_signals():
            if todo and workers == 0 and not scheduler and client is None:
                for sc in _representatives(todo):
                    warm_up(sc)
                clock.update(ready=time.perf_counter(), ready_at=time.time(), workers=1)
                for run in todo:
                    row = execute_run(run, log_dir, points_)
                    _accept(row, rows, store, bar)
                    if row["stop_reason"] == "interrupted":  # the run took the Ctrl-C
                        raise KeyboardInterrupt
                stop_clock(clock)
            elif todo:
                _on_dask(
                    todo, rows, store, bar, workers, scheduler, client, log_dir, points_, clock
                )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        stop_clock(clock)
        bar.close()
        if store is not None:
            store.write(rows, force=True)
            store.finish(phase_times(clock, len(todo)))
    new = [r for r in todo if r.run_id in rows]
    df = pd.DataFrame([rows[r.run_id] for r in runs if r.run_id in rows], columns=columns)
    df.attrs.update(
        runs=len(runs),
        done=len(new),
        failed=sum(1 for r in new if rows[r.run_id]["stop_reason"] not in ("finish", "time_limit")),
        skipped=len(have),
        wall_time=time.perf_counter() - t0,
        interrupted=interrupted,
        out=str(out) if out is not None else None,
        timing=phase_times(clock, len(todo)),
    )
    return df


def _representatives(runs: Sequence[SweepRun]) -> list[Scene]:
    """One scene per track name and backend: what a worker warms up before its first run
    (not one per geometry variant: a sweep over track knobs has hundreds)."""
    reps: dict[tuple, Scene] = {}
    for r in runs:
        reps.setdefault((r.scene.track, r.scene.solver.backend), r.scene)
    return list(reps.values())


def prepare_tracks(
    runs: Sequence[SweepRun], *, progress: bool = False, build_variants: bool = True
) -> list[str]:
    """Build (or read from the cache) the tracks the runs use, here, once, and check each
    run's start on it (SceneError before anything is submitted). Returns the timing points'
    names (the union over the tracks, in station order of the first).

    build_variants=False builds the first track only: the other geometry variants (a band
    or a sweep over track knobs) are validated as specs here (their knobs, layout and timing
    points, without the surface) and built by the workers in parallel, each run's start
    checked there again on its own track."""
    from skeleton_exudyn.run.session import check_start_on_track, load_scene_track

    groups: dict[tuple, list[SweepRun]] = {}
    for r in runs:  # in order of first use; one track held at a time
        groups.setdefault(track_key(r.scene), []).append(r)
    names: list[str] = []
    first = None
    for group in groups.values():
        if first is None or build_variants:
            tr = load_scene_track(group[0].scene, progress=progress)
            first = first or tr
            points_ = tr.timing_points
        else:
            tr, points_ = first, _variant_timing_points(group[0].scene)
        names += [n for n, _ in points_ if n not in names]
        for r in group:
            check_start_on_track(r.scene, tr)
    return names


def _variant_timing_points(scene: Scene) -> list[tuple[str, float]]:
    """The timing points of a scene's track variant from its validated spec (SceneError for
    a knob the rules refuse), without building its sections."""
    from track_builder.centerline import CenterLine
    from track_builder.errors import TrackSpecError
    from track_builder.layout import load_checked_spec
    from track_builder.track import resolve_track_path, timing_points

    try:
        spec = load_checked_spec(resolve_track_path(scene.track), knobs=scene.track_knobs)
    except TrackSpecError as e:
        if e.field.startswith("track.") and e.field[6:] in scene.track_knobs:
            raise SceneError(str(scene.path or "<scene>"), e.field, e.expected, e.got) from e
        raise
    return timing_points(spec, CenterLine(spec))


def _accept(row: dict, rows: dict[str, dict], store: ResultStore | None, bar: Progress) -> int:
    """Take one finished row; 1 if the run failed (a stop other than finish or time limit).

    A row stopped as ``interrupted`` (the worker got the Ctrl-C) is not kept, so a resumed
    sweep runs it again; a ``worker_lost`` row is kept and run again on resume.
    """
    reason = row.get("stop_reason")
    bad = int(reason not in ("finish", "time_limit", "interrupted"))
    if reason != "interrupted":
        rows[row["run_id"]] = row
        if store is not None:
            store.write(rows)
    bar.update(bad)
    return bad


def _on_dask(todo, rows, store, bar, workers, scheduler, client, log_dir, points_, clock) -> None:
    from distributed import as_completed

    ctx = contextlib.nullcontext(client) if client is not None else sweep_client(workers, scheduler)
    with ctx as cl:
        link = dashboard_link(cl, scheduler)
        if link:
            bar.note(f"Dask dashboard: {link}")
        from distributed import LocalCluster

        local = isinstance(getattr(cl, "cluster", None), LocalCluster)
        plugin = preload_plugin(_representatives(todo), local)
        cl.register_plugin(plugin, name="skeleton-sweep-preload")
        n = len(cl.scheduler_info()["workers"])
        clock.update(ready=time.perf_counter(), ready_at=time.time(), workers=n)
        bar.restart_clock()
        futures = {
            cl.submit(
                execute_run, r, log_dir, points_, key=f"run-{r.run_id}", retries=1, pure=False
            ): r
            for r in todo
        }
        try:
            for fut in as_completed(list(futures)):
                run = futures[fut]
                try:
                    row = fut.result()
                except Exception as e:  # the worker died twice (KilledWorker) or was lost
                    row = {"run_id": run.run_id, **run.overrides, "run_wall_time": math.nan}
                    row["started_at"] = math.nan
                    row.update(failed_fields("worker_lost", f"{type(e).__name__}: {e}", points_))
                    row["worker"] = ""
                _accept(row, rows, store, bar)
            stop_clock(clock)  # the last result is in; the cluster's shutdown is not counted
        except KeyboardInterrupt:
            cl.cancel(list(futures))
            raise
