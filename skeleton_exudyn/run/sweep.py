"""Parameter sweeps: many runs of one scene with some fields varied, as Dask tasks.

A sweep file (TOML)::

    [sweep]
    scene = "../park_city_autopilot.toml"  # relative to this file, or a shipped scene's name
    name = "my_sweep"                      # default: the file's stem; output sweeps/<name>/
    mode = "grid"                          # "grid" | "random" | "lhs" (Latin hypercube)
    samples = 100                          # random, lhs: number of runs
    seed = 2026                            # random, lhs (default 0)
    keep_logs = false                      # keep every run log in <out>/logs/
    scheduler = "tcp://host:8786"          # optional: an existing Dask cluster
    max_runs = 10000                       # refuse more runs than this (default 10000)

    [axes]                                 # dotted scene fields
    "sled.mu_rear" = [0.006, 0.012]                       # a list (every mode)
    "start.speed" = { start = 10.0, stop = 12.0, num = 3 }  # a grid (grid mode)
    "sled.cd" = { dist = "uniform", low = 0.3, high = 0.45 } # random, lhs; also "loguniform"
    "start.lateral" = { dist = "normal", mean = 0.0, sd = 0.1, low = -0.3, high = 0.3 }

Grid mode runs every combination of the axes' values; random and lhs draw ``samples`` points
of the unit hypercube (seeded ``numpy`` generator, or ``scipy.stats.qmc.LatinHypercube``) and
map each coordinate through its axis's inverse distribution (a normal with bounds is truncated;
a list axis picks one of its values). Every generated scene is validated by the scene parser
before anything runs; errors name the sweep file and the field.

Python API (used by ``skeleton sweep`` and by calibration)::

    df = run_sweep("scenes/sweeps/park_city_randomized.toml", workers=2)
    df = run_batch(load_scene("scenes/straight_incline.toml"),
                   [{"sled.mu_rear": 0.01}, {"sled.mu_rear": 0.02}], workers=2)
    with sweep_client(workers=2) as client:           # one cluster for many batches
        for guess in guesses:
            df = run_batch(scene, guess, client=client, progress=False)

The rows (one per run, in the order of the given overrides) have the columns of
:data:`RESULT_COLUMNS` plus one per axis (its dotted name), ``split.<point>`` (s from the
run's start) and ``speed.<point>`` (m/s) per timing point of the track. A run that raises or
stops on a physics rule is a row with its ``stop_reason`` (``error``, ``worker_lost`` for a
worker that died twice) and ``error``; the sweep goes on.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import hashlib
import io
import itertools
import json
import math
import os
import platform
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.signals import stop_on_signals
from skeleton_exudyn.run.scene import (
    Scene,
    load_scene,
    read_toml,
    scene_with_overrides,
    shipped_scene,
)
from track_builder.fields import Fields
from track_builder.files import (
    expect_type,
    open_input,
    read_input_text,
    read_json,
    write_atomic,
)

MODES = ("grid", "random", "lhs")
DISTS = ("uniform", "normal", "loguniform")
SWEEP_KEYS = {"scene", "name", "mode", "samples", "seed", "keep_logs", "scheduler", "max_runs"}
MAX_RUNS = 10_000  # runs of one sweep unless its file allows more ([sweep] max_runs)

WALL_CLOCK_COLUMNS = (
    "realtime_factor",
    "wall_time",
    "loop_wall_time",
    "run_wall_time",
    "started_at",
    "worker",
)
"""Columns that depend on the machine and its load, not on the physics."""

RESULT_COLUMNS = (
    "run_id",
    "stop_reason",
    "stop_message",
    "finished",
    "sim_time",
    "max_speed",
    "final_s",
    "steps",
    "mean_iterations",
    "lift_off_steps",
    "tension_steps",
    "wall_steps",
    "body_wall_steps",
    *WALL_CLOCK_COLUMNS,
    "log",
    "error",
)
"""Fixed columns of a result row. ``sim_time`` s (the finish time when ``finished``),
``max_speed`` m/s, ``final_s`` m, ``*_steps`` contact counts (steps with a lifted runner, a
runner in tension, a contact beyond the wall top, the body on a wall), ``realtime_factor`` =
sim_time / ``wall_time`` (stepping alone, s), ``loop_wall_time`` s of the run loop (inputs,
stepping, logging; NaN where the run result does not report it), ``run_wall_time`` s of the
whole run on its worker (set-up, loop, final log), ``started_at`` when it started there
(Unix time, s), ``worker`` the worker's address."""

RERUN_REASONS = ("interrupted", "worker_lost")
"""Rows with these stop reasons are not kept: a resumed sweep runs them again."""


class SweepError(SceneError):
    """A sweep file is malformed: names the sweep file, the field and what was expected."""


@dataclass(frozen=True)
class Axis:
    """One varied field. ``kind``: "list" (``values``), "grid" (``values`` from start, stop,
    num) or "dist" (``dist`` with ``low``/``high`` bounds, ``mean``/``sd`` for a normal)."""

    name: str
    kind: str
    values: tuple = ()
    dist: str | None = None
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    sd: float | None = None

    def from_unit(self, u: np.ndarray) -> list[Any]:
        """Map points of [0, 1) to axis values (inverse distribution, or a list pick)."""
        u = np.asarray(u, dtype=float)
        if self.kind != "dist":
            idx = np.minimum((u * len(self.values)).astype(int), len(self.values) - 1)
            return [self.values[i] for i in idx]
        if self.dist == "uniform":
            x = self.low + u * (self.high - self.low)
        elif self.dist == "loguniform":
            lo, hi = math.log(self.low), math.log(self.high)
            x = np.exp(lo + u * (hi - lo))
        else:
            from scipy.stats import truncnorm

            a = -np.inf if self.low is None else (self.low - self.mean) / self.sd
            b = np.inf if self.high is None else (self.high - self.mean) / self.sd
            x = truncnorm.ppf(u, a, b, loc=self.mean, scale=self.sd)
        return [float(v) for v in x]


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file (see the module docstring). ``base`` is the base scene."""

    name: str
    base: Scene
    mode: str = "grid"
    axes: tuple[Axis, ...] = ()
    samples: int | None = None
    seed: int = 0
    keep_logs: bool = False
    scheduler: str | None = None
    path: Path | None = None
    raw: dict = field(default_factory=dict)

    @property
    def where(self) -> str:
        return str(self.path or "<sweep>")


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: its overrides, the validated scene and its id (scene hash)."""

    run_id: str
    overrides: dict
    scene: Scene


# --- the sweep file -------------------------------------------------------------------------


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file; SweepError naming the file and field on bad input."""
    path = Path(path)
    raw = read_toml(path, "sweep", SweepError)
    return sweep_from_dict(raw, str(path), base_dir=path.parent, path=path)


def sweep_from_dict(
    raw: dict[str, Any],
    where: str = "<sweep>",
    *,
    base_dir: Path | None = None,
    path: Path | None = None,
) -> SweepSpec:
    """Validate a sweep given as nested dictionaries (the parsed TOML)."""
    for k in raw:
        if k not in ("sweep", "axes"):
            raise SweepError(where, k, "one of axes, sweep (unknown table)")
    sw = raw.get("sweep")
    if not isinstance(sw, dict):
        raise SweepError(where, "sweep", "a [sweep] table with at least 'scene'", sw)
    for k in sw:
        if k not in SWEEP_KEYS:
            raise SweepError(
                where, f"sweep.{k}", "one of " + ", ".join(sorted(SWEEP_KEYS)) + " (unknown key)"
            )
    if "scene" not in sw:
        raise SweepError(where, "sweep.scene", "a scene file (required)")
    base = _base_scene(where, sw["scene"], base_dir)
    mode = sw.get("mode", "grid")
    if mode not in MODES:
        raise SweepError(where, "sweep.mode", "one of " + ", ".join(map(repr, MODES)), mode)
    samples = sw.get("samples")
    if mode == "grid":
        if samples is not None:
            raise SweepError(where, "sweep.samples", "no sample count in grid mode", samples)
    elif isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise SweepError(
            where, "sweep.samples", f"an integer >= 1 (required in {mode} mode)", samples
        )
    seed = Fields(where, SweepError).integer("sweep.seed", sw.get("seed", 0), 0)
    keep = Fields(where, SweepError).boolean("sweep.keep_logs", sw.get("keep_logs", False))
    sched = sw.get("scheduler")
    if sched is not None and (not isinstance(sched, str) or not sched):
        raise SweepError(where, "sweep.scheduler", "a scheduler address such as tcp://host:8786")
    name = sw.get("name", path.stem if path else "sweep")
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise SweepError(where, "sweep.name", "a folder name (no '/')", name)
    axes_raw = raw.get("axes", {})
    if not isinstance(axes_raw, dict) or not axes_raw:
        raise SweepError(where, "axes", "a table of at least one dotted scene field", axes_raw)
    max_runs = Fields(where, SweepError).integer("sweep.max_runs", sw.get("max_runs", MAX_RUNS), 1)
    if samples is not None and samples > max_runs:
        raise SweepError(where, "sweep.samples", _too_many(max_runs), samples)
    axes = tuple(_axis(where, k, v, mode, max_runs) for k, v in axes_raw.items())
    if mode == "grid":
        count = math.prod(len(a.values) for a in axes)  # counted before any run is built
        if count > max_runs:
            raise SweepError(where, "axes", _too_many(max_runs), f"{count} combinations")
    spec = SweepSpec(
        name=name,
        base=base,
        mode=mode,
        axes=axes,
        samples=samples,
        seed=seed,
        keep_logs=keep,
        scheduler=sched,
        path=path,
        raw=raw,
    )
    expand(spec)  # every generated scene validated before anything runs
    return spec


def _base_scene(where: str, ref: Any, base_dir: Path | None) -> Scene:
    if not isinstance(ref, str) or not ref:
        raise SweepError(where, "sweep.scene", "a scene file path or a shipped scene's name", ref)
    cands = [Path(ref)] if Path(ref).is_absolute() else [(base_dir or Path.cwd()) / ref]
    cands.append(shipped_scene(ref))
    for c in cands:
        if c is not None and c.is_file():
            try:
                return load_scene(c.resolve())
            except SceneError as e:
                raise SweepError(where, "sweep.scene", f"a valid scene ({e})", ref) from e
    raise SweepError(
        where, "sweep.scene", "an existing scene file (relative to the sweep file) or name", ref
    )


def _num(where: str, fld: str, v: Any) -> float:
    return Fields(where, SweepError).number(fld, v)


def _too_many(max_runs: int) -> str:
    return f"at most {max_runs} runs (set [sweep] max_runs to allow more)"


def _axis(where: str, name: str, v: Any, mode: str, max_runs: int = MAX_RUNS) -> Axis:
    fld = f"axes.{name}"
    parts = name.split(".")
    if len(parts) < 2 or not all(parts):
        raise SweepError(where, fld, "a dotted scene field such as sled.mu_rear")
    if isinstance(v, list):
        if not v:
            raise SweepError(where, fld, "a non-empty list of values", v)
        if len({json.dumps(x, sort_keys=True) for x in v}) != len(v):
            raise SweepError(where, fld, "distinct values", v)
        return Axis(name, "list", tuple(v))
    if not isinstance(v, dict):
        raise SweepError(where, fld, "a list, {start, stop, num} or {dist, ...}", v)
    if "dist" in v:
        if mode == "grid":
            raise SweepError(where, fld, "a list or {start, stop, num} in grid mode", v)
        return _dist_axis(where, name, v)
    if set(v) != {"start", "stop", "num"}:
        raise SweepError(where, fld, "a grid { start, stop, num } (or a dist table)", v)
    if mode != "grid":
        raise SweepError(where, fld, f"a list or {{dist, ...}} in {mode} mode", v)
    start, stop = _num(where, f"{fld}.start", v["start"]), _num(where, f"{fld}.stop", v["stop"])
    num = Fields(where, SweepError).integer(f"{fld}.num", v["num"], 1)
    if num > max_runs:
        raise SweepError(where, f"{fld}.num", _too_many(max_runs), num)
    if num > 1 and start == stop:
        raise SweepError(where, f"{fld}.stop", "a value other than start when num > 1", stop)
    return Axis(name, "grid", tuple(float(x) for x in np.linspace(start, stop, num)))


def _dist_axis(where: str, name: str, v: dict[str, Any]) -> Axis:
    fld = f"axes.{name}"
    dist = v["dist"]
    if dist not in DISTS:
        raise SweepError(where, f"{fld}.dist", "one of " + ", ".join(map(repr, DISTS)), dist)
    need = {"uniform": {"low", "high"}, "loguniform": {"low", "high"}, "normal": {"mean", "sd"}}
    allowed = need[dist] | ({"low", "high"} if dist == "normal" else set()) | {"dist"}
    for k in v:
        if k not in allowed:
            raise SweepError(
                where, f"{fld}.{k}", f"one of {', '.join(sorted(allowed))} for dist {dist!r}"
            )
    for k in sorted(need[dist]):
        if k not in v:
            raise SweepError(where, f"{fld}.{k}", f"a number (required for dist {dist!r})")
    vals = {k: _num(where, f"{fld}.{k}", x) for k, x in v.items() if k != "dist"}
    lo, hi = vals.get("low"), vals.get("high")
    if lo is not None and hi is not None and lo >= hi:
        raise SweepError(where, f"{fld}.high", f"a number > low = {lo:g}", hi)
    if dist == "loguniform" and lo <= 0:
        raise SweepError(where, f"{fld}.low", "a number > 0 for dist 'loguniform'", lo)
    if dist == "normal" and vals["sd"] <= 0:
        raise SweepError(where, f"{fld}.sd", "a number > 0", vals["sd"])
    return Axis(name, "dist", (), dist, lo, hi, vals.get("mean"), vals.get("sd"))


def points(spec: SweepSpec) -> list[dict[str, Any]]:
    """The sweep's override dicts (dotted field -> value), in run order."""
    names = [a.name for a in spec.axes]
    if spec.mode == "grid":
        return [dict(zip(names, combo, strict=True)) for combo in _grid(spec.axes)]
    n, d = spec.samples or 0, len(spec.axes)
    if spec.mode == "random":
        unit = np.random.default_rng(spec.seed).random((n, d))
    else:
        from scipy.stats import qmc

        unit = qmc.LatinHypercube(d=d, rng=np.random.default_rng(spec.seed)).random(n)
    cols = [a.from_unit(unit[:, j]) for j, a in enumerate(spec.axes)]
    return [{name: cols[j][i] for j, name in enumerate(names)} for i in range(n)]


def _grid(axes: Sequence[Axis]) -> Iterator[tuple]:
    return itertools.product(*(a.values for a in axes))


def expand(spec: SweepSpec) -> list[SweepRun]:
    """The validated runs of a sweep (duplicates of one scene dropped); SweepError naming the
    sweep file and the axis for a value the scene refuses."""
    return make_runs(spec.base, points(spec), where=spec.where)


def make_runs(
    base: Scene,
    overrides: Sequence[Mapping[str, Any]],
    *,
    where: str | None = None,
) -> list[SweepRun]:
    """Validated runs of ``base`` with each dict of dotted-field overrides applied.

    Errors are SweepErrors naming ``where`` (default: the base scene) and ``axes.<field>``.
    """
    where = where or str(base.path or "<scene>")
    runs: list[SweepRun] = []
    seen: set[str] = set()
    for ov in overrides:
        ov = {k: _plain(v) for k, v in ov.items()}
        try:
            scene = scene_with_overrides(base, ov)
        except SceneError as e:
            fld = e.field if e.field in ov else _first_prefix(e.field, ov)
            raise SweepError(
                where, f"axes.{fld}", f"a value the scene accepts ({e.field}: {e.expected})", e.got
            ) from e
        rid = run_id(scene)
        if rid not in seen:
            seen.add(rid)
            runs.append(SweepRun(rid, ov, scene))
    return runs


def _first_prefix(fieldname: str, ov: Mapping[str, Any]) -> str:
    for k in ov:
        if fieldname.startswith(k) or k.startswith(fieldname):
            return k
    return ", ".join(ov) or fieldname


def _plain(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def run_id(scene: Scene) -> str:
    """Hash of everything that defines a run: the scene's fields after overrides, with its
    track resolved (16 hex digits of sha256). Independent of where the scene file lies, so a
    sweep folder resumes after the project moved."""
    doc = {"scene": scene.raw, "track": scene.track}
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# --- worker side ----------------------------------------------------------------------------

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
        row.update(_failed_fields("error", f"{type(e).__name__}: {e}", timing_points))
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


def _failed_fields(reason: str, message: str, points_: Sequence[str]) -> dict[str, Any]:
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


def _preload_plugin(scenes: Sequence[Scene], local: bool):
    from distributed import WorkerPlugin

    class SweepPreload(WorkerPlugin):
        """Loads the sweep's tracks and warms the kernels once per worker process. On a
        local cluster the workers also ignore Ctrl-C: the terminal sends it to every process
        of the group, and the driver alone stops the sweep and closes the cluster."""

        def __init__(self, scenes: Sequence[Scene], local: bool) -> None:
            self.scenes, self.local = list(scenes), local

        async def setup(self, worker) -> None:
            if self.local and threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)
            await asyncio.to_thread(self._warm)  # off the worker's event loop

        def _warm(self) -> None:
            for sc in self.scenes:
                warm_up(sc)

    return SweepPreload(scenes, local)


# --- driver side ----------------------------------------------------------------------------


@contextlib.contextmanager
def sweep_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Any]:
    """A Dask client: on the cluster at ``scheduler`` if given, else on a new LocalCluster of
    ``workers`` single-threaded worker processes (default: one per core). Closed on exit."""
    import logging

    from distributed import Client, LocalCluster

    if scheduler:
        from skeleton_exudyn.run.dask_probe import check_scheduler

        check_scheduler(scheduler)
        client = Client(scheduler, timeout="20s")
        try:
            yield client
        finally:
            client.close()
        return
    import dask

    n = workers or os.cpu_count() or 1
    # a task whose worker dies is tried once more elsewhere, then reported (KilledWorker)
    # and a worker holds only the task it runs, so a dying worker takes no queued task with it
    cfg = {
        "distributed.scheduler.allowed-failures": 1,
        "distributed.scheduler.worker-saturation": 1.0,
    }
    # a stop signal during the start-up is held until the cluster is up and then closes it:
    # raised inside distributed's start-up it leaves half-started workers, whose atexit
    # handlers print tracebacks
    cluster = client = None
    try:
        with stop_on_signals(raise_=False) as held:
            with dask.config.set(cfg):
                cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":0",  # a free port: other clusters may hold 8787
                    silence_logs=logging.ERROR,
                )
            client = Client(cluster)
        if held.requested:
            raise held.interrupted()
    except BaseException:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        raise
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def _page_answers(url: str, timeout: float = 2.0) -> bool:
    """True if an HTTP GET of ``url`` answers 200 within ``timeout`` s."""
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=timeout) as r:  # noqa: S310 (http link)
            return r.status == 200
    except (OSError, ValueError):
        return False


def _has_dashboard() -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return True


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
    store = _Store(out, columns, runs, doc) if out is not None else None
    have = store.existing() if store is not None else {}
    todo = [r for r in runs if r.run_id not in have]
    rows: dict[str, dict] = dict(have)
    log_dir = str((out / "logs").resolve()) if keep_logs and out is not None else None
    interrupted = False
    bar = _Progress(len(todo), progress)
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
                _stop_clock(clock)
            elif todo:
                _on_dask(
                    todo, rows, store, bar, workers, scheduler, client, log_dir, points_, clock
                )
    except KeyboardInterrupt:
        interrupted = True
    finally:
        _stop_clock(clock)
        bar.close()
        if store is not None:
            store.write(rows, force=True)
            store.finish(_timing(clock, len(todo)))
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
        timing=_timing(clock, len(todo)),
    )
    return df


def _representatives(runs: Sequence[SweepRun]) -> list[Scene]:
    """One scene per track name and backend: what a worker warms up before its first run
    (not one per geometry variant: a sweep over track knobs has hundreds)."""
    reps: dict[tuple, Scene] = {}
    for r in runs:
        reps.setdefault((r.scene.track, r.scene.solver.backend), r.scene)
    return list(reps.values())


def _stop_clock(clock: dict[str, float]) -> None:
    """Mark the end of the run phase (once)."""
    if "end_at" not in clock:
        clock.update(end=time.perf_counter(), end_at=time.time())


def _timing(clock: dict[str, float], submitted: int) -> dict[str, float]:
    """Wall times of a sweep, s: ``startup`` (cluster start, track load and kernel warm-up on
    every worker), ``runs`` (first submission to last result), ``total``; ``workers``;
    ``runs_from`` / ``runs_to``, the run phase in Unix time (to set against ``started_at``)."""
    out = {
        "startup": clock["ready"] - clock["start"],
        "runs": clock["end"] - clock["ready"],
        "total": clock["end"] - clock["start"],
        "runs_from": clock["ready_at"],
        "runs_to": clock["end_at"],
    }
    out = {k: (None if math.isnan(v) else v) for k, v in out.items()}
    return dict(out, workers=clock["workers"], submitted=submitted)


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


def result_columns(axes: Sequence[str], timing_points: Sequence[str]) -> list[str]:
    """Column order of a result table: id, axes, outcome, splits and speeds, the rest."""
    head, tail = list(RESULT_COLUMNS[:8]), list(RESULT_COLUMNS[8:])
    per_point = [f"split.{p}" for p in timing_points] + [f"speed.{p}" for p in timing_points]
    return head[:1] + list(axes) + head[1:] + per_point + tail


class _Store:
    """The output folder: results.parquet + results.csv (rewritten atomically at most every
    ``every`` seconds and at the end) and sweep.json (written once, before the first run)."""

    def __init__(
        self,
        out: Path,
        columns: list[str],
        runs: Sequence[SweepRun],
        doc: dict[str, Any],
        every: float = 2.0,
    ) -> None:
        self.out, self.columns, self.runs, self.every = out, columns, runs, every
        self.order = {r.run_id: i for i, r in enumerate(runs)}
        self.last = 0.0
        self.doc = dict(
            doc,
            runs=[{"run_id": r.run_id, **r.overrides} for r in runs],
            columns=columns,
            versions=versions(),
        )

    def existing(self) -> dict[str, dict]:
        """Rows of this sweep already in the folder (to skip). A folder holding runs or rows
        that are not this sweep's is refused (SweepError), never rewritten: judged from
        sweep.json and from the results tables themselves (sweep.json may be gone)."""
        meta = self.out / "sweep.json"
        table = self.out / "results.parquet"
        old = read_sweep_meta(meta) if os.path.lexists(meta) else None
        if old is not None:
            self.doc["timing"] = list(old.get("timing", []))
            self._refuse_foreign({r["run_id"] for r in old["runs"]}, meta)
        rows = self._table_rows(table)
        self._refuse_foreign({r.get("run_id") for r in rows}, table)
        csv_table = self.out / "results.csv"
        if os.path.lexists(csv_table) and not rows:
            self._refuse_foreign(_csv_run_ids(csv_table), csv_table)
        self.out.mkdir(parents=True, exist_ok=True)
        _atomic_text(meta, json.dumps(self.doc, indent=1, default=str))
        keep = {}
        for rec in rows:
            rid = rec.get("run_id")
            if rid in self.order and rec.get("stop_reason") not in RERUN_REASONS:
                keep[rid] = {k: _from_table(v) for k, v in rec.items()}
        return keep

    def _refuse_foreign(self, ids: set, where: Path) -> None:
        foreign = ids - set(self.order)
        if foreign:
            raise SweepError(
                str(where),
                "run_id",
                f"runs of this sweep only (the folder holds {len(foreign)} runs this sweep "
                "does not have; it is not rewritten: choose another --out)",
            )

    @staticmethod
    def _table_rows(table: Path) -> list[dict]:
        if not os.path.lexists(table):
            return []
        import pandas as pd

        try:
            with open_input(table, "results table", None, SweepError) as fh:
                df = pd.read_parquet(fh)
        except SweepError:
            raise
        except Exception as e:  # pyarrow raises its own types for a damaged file
            raise SweepError(str(table), "<file>", f"a readable results table ({e})") from e
        if "run_id" not in df.columns:
            raise SweepError(str(table), "run_id", "a column of run ids (a sweep's results)")
        return df.to_dict("records")

    def finish(self, timing: dict[str, float]) -> None:
        """Add the wall times of this pass to sweep.json (one entry per pass over the folder)."""
        self.doc.setdefault("timing", []).append(timing)
        _atomic_text(self.out / "sweep.json", json.dumps(self.doc, indent=1, default=str))

    def write(self, rows: dict[str, dict], force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self.last < self.every:
            return
        self.last = now
        import pandas as pd

        ordered = sorted(rows.values(), key=lambda r: self.order.get(r["run_id"], len(self.order)))
        df = pd.DataFrame(ordered, columns=self.columns)
        _atomic(self.out / "results.parquet", lambda fh: df.to_parquet(fh, index=False))
        _atomic(self.out / "results.csv", df.to_csv(index=False))


def _from_table(v: Any) -> Any:
    return v.item() if isinstance(v, np.generic) else v


def _atomic(path: Path, write) -> None:
    """Replace a file of the sweep's own folder (checked by ``existing``) atomically."""
    write_atomic(path, write, force=True)


def _atomic_text(path: Path, text: str) -> None:
    _atomic(path, text)


MAX_RESULTS_CSV_BYTES = 1 << 30  # a results table or sweep.json of ~10^6 runs


def _csv_run_ids(path: Path) -> set:
    """The run ids of a results.csv (its ``run_id`` column)."""
    import csv

    text = read_input_text(path, "results table", MAX_RESULTS_CSV_BYTES, SweepError)
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or "run_id" not in rows[0]:
        raise SweepError(str(path), "run_id", "a column of run ids (a sweep's results)")
    j = rows[0].index("run_id")
    return {r[j] for r in rows[1:] if len(r) > j}


def read_sweep_meta(path: Path) -> dict[str, Any]:
    """The sweep.json of a results folder, checked by type (SweepError naming the file and
    field): an object with ``runs`` (objects with a string ``run_id``), and if present
    ``columns`` (strings), ``timing`` (objects)."""
    doc = read_json(path, "sweep.json", MAX_RESULTS_CSV_BYTES, SweepError)
    expect_type(path, "<top level>", doc, dict, "a JSON object", SweepError)
    runs = expect_type(path, "runs", doc.get("runs"), list, "a list of runs", SweepError)
    for j, r in enumerate(runs):
        expect_type(path, f"runs[{j}]", r, dict, "an object with a run_id", SweepError)
        expect_type(path, f"runs[{j}].run_id", r.get("run_id"), str, "a string", SweepError)
    for key, types, what in (("columns", str, "a string"), ("timing", dict, "an object")):
        items = expect_type(path, key, doc.get(key, []), list, "a list", SweepError)
        for j, v in enumerate(items):
            expect_type(path, f"{key}[{j}]", v, types, what, SweepError)
    for key in ("name", "scene"):
        if key in doc:
            expect_type(path, key, doc[key], (str, type(None)), "a string", SweepError)
    return doc


def versions() -> dict[str, str]:
    """Software versions recorded beside a sweep's results."""
    import dask
    import distributed
    import numba
    import pandas
    import pyarrow
    import scipy

    from skeleton_exudyn import __version__

    out = {
        "skeleton": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "dask": dask.__version__,
        "distributed": distributed.__version__,
        "pandas": pandas.__version__,
        "pyarrow": pyarrow.__version__,
    }
    try:
        import exudyn

        out["exudyn"] = exudyn.__version__
    except ImportError:  # pragma: no cover
        pass
    return out


def _accept(row: dict, rows: dict[str, dict], store: _Store | None, bar: _Progress) -> int:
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


class _Progress:
    """A tqdm bar over runs on stderr (done, failed, runs/s, ETA), or nothing."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.failed = 0
        self.bar = None
        if enabled and total:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True
            )
            self.bar.set_postfix(failed=0)

    def update(self, failed: int) -> None:
        self.failed += failed
        if self.bar is not None:
            if failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)

    def restart_clock(self) -> None:
        """Start runs/s and the ETA afresh (after the cluster's start-up and warm-up)."""
        if self.bar is not None:
            self.bar.reset(total=self.bar.total)
            self.bar.set_postfix(failed=self.failed)

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _on_dask(todo, rows, store, bar, workers, scheduler, client, log_dir, points_, clock) -> None:
    from distributed import as_completed

    ctx = contextlib.nullcontext(client) if client is not None else sweep_client(workers, scheduler)
    with ctx as cl:
        link = getattr(cl, "dashboard_link", None)
        # only a link that answers: without bokeh (here or on the cluster's scheduler) the
        # scheduler's web server runs but its status page does not exist
        if link and (scheduler or _has_dashboard()) and _page_answers(link):
            bar.note(f"Dask dashboard: {link}")
        from distributed import LocalCluster

        local = isinstance(getattr(cl, "cluster", None), LocalCluster)
        plugin = _preload_plugin(_representatives(todo), local)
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
                    row.update(_failed_fields("worker_lost", f"{type(e).__name__}: {e}", points_))
                    row["worker"] = ""
                _accept(row, rows, store, bar)
            _stop_clock(clock)  # the last result is in; the cluster's shutdown is not counted
        except KeyboardInterrupt:
            cl.cancel(list(futures))
            raise
