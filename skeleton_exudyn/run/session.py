"""The run session, the one track loader of a scene, and the headless run loop.

:func:`prepare_run` wires a scene: it loads the scene's track (:func:`load_scene_track`),
builds the stepper of the chosen backend and the run log's meta. :func:`run_scene` steps that
wiring with the scene's input source until the finish, the time limit or a physics stop,
writing the run log as it goes. Play uses the same wiring and the same :class:`RunSession`,
so a played run and a scripted run of the same inputs write the same log.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.core.errors import PhysicsError, SceneError
from skeleton_exudyn.core.inputs import InputSource, ScriptInput, Timeline, ZeroInput
from skeleton_exudyn.core.signals import Interrupted, stop_on_signals
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics, Stepper
from skeleton_exudyn.run.energy import EnergyLedger, energy_budget, input_power
from skeleton_exudyn.run.runlog import RunLogWriter, default_log_path, latest_log_path
from skeleton_exudyn.run.scene import Scene
from skeleton_exudyn.run.versions import versions
from skeleton_exudyn.solvers.base import check_at_rest, check_track_end


def load_track(name: str, *, progress: bool = False, knobs: dict[str, Any] | None = None):
    """The simulator's one way to a track: build it or read it from the cache.

    name : shipped track name or spec path.  knobs : geometry knobs of a ``[rules]`` track.
    """
    from track_builder.track import load_track as build_or_read

    return build_or_read(name, progress=progress, knobs=knobs)


def load_scene_track(scene: Scene, *, progress: bool = True):
    """Load (build or read from cache) the scene's track; unknown tracks are a SceneError."""
    from track_builder.errors import TrackSpecError
    from track_builder.track import resolve_track_path, shipped_tracks

    where = str(scene.path or "<scene>")
    try:
        resolve_track_path(scene.track)
    except (FileNotFoundError, ValueError) as e:
        raise SceneError(
            where,
            "scene.track",
            f"a shipped track name {shipped_tracks()} or an existing track spec file",
            scene.track,
        ) from e
    try:
        track = load_track(scene.track, progress=progress, knobs=scene.track_knobs)
    except TrackSpecError as e:
        if e.field.startswith("track.") and e.field[6:] in scene.track_knobs:
            raise SceneError(where, e.field, e.expected, e.got) from e
        raise
    check_start_on_track(scene, track)
    return track


def _track_candidates(meta: dict[str, Any]) -> list[str]:
    """Ways to find a log's track: as named, relative to the scene file, the shipped name."""
    out = []
    name = meta.get("track")
    if name:
        out.append(str(name))
        scene = meta.get("scene_path")
        if scene and not Path(str(name)).is_absolute():
            out.append(str(Path(scene).parent / str(name)))
    if meta.get("track_name"):
        out.append(str(meta["track_name"]))
    return list(dict.fromkeys(out))


def load_log_track(meta: dict[str, Any], progress: bool = False) -> tuple[Any, str]:
    """Load the track a run log's meta names, with the run's geometry knobs (see
    :func:`_track_candidates`): (track, "") or (None, a note saying why not)."""
    tried = _track_candidates(meta)
    if not tried:
        return None, "no track named in the log"
    errors = []
    for cand in tried:
        try:
            return load_track(cand, progress=progress, knobs=meta.get("track_knobs") or None), ""
        except Exception as e:  # any failure only means: try the next, else no track
            errors.append(f"{type(e).__name__}: {e}")
    return None, f"track {tried[0]!r} could not be loaded ({errors[0]})"


def check_start_on_track(scene: Scene, track) -> None:
    """SceneError naming ``start.station`` unless the start lies on the loaded track."""
    lo, hi = float(track.grid.s[0]), float(track.finish_station)
    if not lo <= scene.start.station < hi:
        raise SceneError(
            str(scene.path or "<scene>"),
            "start.station",
            f"a station on the track in [{lo:.1f}, {hi:.1f}) m",
            scene.start.station,
        )
    if getattr(scene.start, "state", None) is not None:
        return  # a full given state (section practice) is not placed by lateral
    surface, st = track.surface, scene.start.station
    w = np.linspace(surface.w_min, surface.w_max, 801)
    u = surface.evaluate(np.full_like(w, st), w).u
    ulo, uhi = float(np.min(u)), float(np.max(u))
    if not ulo <= scene.start.lateral <= uhi:
        raise SceneError(
            str(scene.path or "<scene>"),
            "start.lateral",
            f"a lateral offset on the section at station {st:g} m, in [{ulo:.2f}, {uhi:.2f}] m "
            "(+ left)",
            scene.start.lateral,
        )


def make_stepper(scene: Scene, track, **options: Any) -> Stepper:
    """The stepper of ``scene.solver.backend`` for this track (both share one constructor);
    ``options`` go to the backend's constructor (Exudyn's ``timers``, ``floor``: the bench's)."""
    if scene.solver.backend == "exudyn":
        from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper as cls
    else:
        from skeleton_exudyn.solvers.reference import ReferenceStepper as cls
    mesh = track.mesh if scene.solver.surface == "centroid" else None
    return cls(
        track.surface,
        scene.params,
        scene.start,
        scene.solver,
        mesh=mesh,
        finish_station=track.finish_station,
        **options,
    )


def make_input(scene: Scene, track, stepper: Stepper | None = None) -> InputSource:
    """The input source the scene asks for (script timelines, autopilot or none)."""
    spec = scene.inputs
    if spec.mode == "script":
        lim_a = scene.params.m_alpha_max if spec.clip else None
        lim_h = scene.params.m_hs_max if spec.clip else None
        return ScriptInput(Timeline(spec.m_alpha), Timeline(spec.m_hs), lim_a, lim_h)
    if spec.mode == "autopilot":
        return make_autopilot(scene, track, stepper)
    return ZeroInput()


def make_autopilot(scene: Scene, track, stepper: Stepper | None = None):
    """The autopilot with the scene's ``[inputs.autopilot]`` gains and target line; given
    the stepper it steers, it reads the centre of mass's surface record of its steps."""
    from skeleton_exudyn.control.autopilot import Autopilot

    return Autopilot(track, scene.params, scene.inputs.gains, scene.inputs.line, stepper=stepper)


def run_meta(scene: Scene, track, backend: str) -> dict[str, Any]:
    """The run log's ``meta``: everything needed to know what was run."""
    return {
        "scene": scene.raw,
        "scene_path": str(scene.path) if scene.path else None,
        "name": scene.name,
        "track": scene.track,
        "track_name": track.name,
        "track_hash": track.spec_hash,
        "track_knobs": dict(track.spec.knobs),
        "finish_station": track.finish_station,
        "timing_points": [[n, float(s)] for n, s in track.timing_points],
        "params": scene.params.as_dict(),
        "environment": asdict(scene.environment),
        "athlete": scene.athlete,
        "start_elevation": scene.start_elevation,
        "start": asdict(scene.start),
        "solver": {k: v for k, v in asdict(scene.solver).items() if k != "extra"},
        "backend": backend,
        "inputs": scene.inputs.as_meta(),
        "duration": scene.duration,
        "versions": versions(),
    }


def _speed(vel: np.ndarray) -> float:
    """|vel|, m/s: the same sqrt(v . v) as np.linalg.norm, without its per-call overhead."""
    return math.sqrt(float(vel.dot(vel)))


def stop_after_step(
    stepper: Stepper,
    state: SledState,
    diag: StepDiagnostics,
    prev_speed: float,
    *,
    finish_station: float | None,
    max_gap: float,
    duration: float,
    section_end: float | None = None,
) -> tuple[str, str] | None:
    """The run loop's stop rules after a step: (stop reason, message), or None to go on.

    In order: the practised section's end, the finish line, all runners more than
    ``max_gap`` m from the ice (``left_track``), past the track's end or at rest (the
    solvers' rules), the time limit ``duration`` s. prev_speed : m/s before the step.
    """
    if section_end is not None and diag.s >= section_end:
        return "section_end", f"reached the section end at s = {section_end:.1f} m"
    if finish_station is not None and diag.s >= finish_station:
        return "finish", f"crossed the finish at s = {finish_station:.1f} m"
    gap = float(np.min(np.abs(diag.gap))) if len(diag.gap) else 0.0
    if gap > max_gap:
        return "left_track", f"all runners {gap:.2f} m from the ice"
    try:
        check_track_end(getattr(stepper, "surface", None), state.pos, diag.s, state.t)
        check_at_rest(state.vel, prev_speed, state.t, diag.s)
    except PhysicsError as e:
        return e.reason, str(e)
    if state.t >= duration - 1e-9:
        return "time_limit", f"reached the time limit {duration:g} s"
    return None


@dataclass
class RunSession:
    """One run in progress: stepper + inputs + log, stepped by the caller (run loop or play).

    ``advance()`` takes one step with the inputs of ``input_source`` (or the moments given),
    records it and returns the stop reason when the run is over, else None.
    section_end : station (m) where a practised section ends (stop reason ``section_end``).
    coach : called with the log's arrays when the run closes; the keys it returns (ghost
    delta, section time, ...) join the result.
    """

    stepper: Stepper
    input_source: InputSource
    writer: RunLogWriter
    duration: float
    finish_station: float | None
    max_gap: float = 1.0
    timing_points: tuple[tuple[str, float], ...] = ()
    section_end: float | None = None
    coach: Callable[[dict[str, np.ndarray]], dict[str, Any]] | None = None

    def __post_init__(self) -> None:
        self.state, self.diag = self.stepper.reset()
        # the budget needs the steppers' per-channel powers (both backends report them)
        self.ledger = (
            EnergyLedger(self.diag.energy, self.diag.extra)
            if "power_drag" in self.diag.extra
            else None
        )
        if self.ledger is not None:
            self.diag.extra.update(self.ledger.add(0.0, self.diag.energy, self.diag.extra, 0.0))
        self.writer.append(self.state, self.diag, 0.0, 0.0)
        self.stop_reason: str | None = None
        self.stop_message = ""
        self.step_wall = 0.0
        self.loop_wall = 0.0  # inputs + stepping + logging, s
        self.input_wall = 0.0
        self.log_wall = 0.0
        self.steps = 0
        self.speed = _speed(self.state.vel)  # of the present state, m/s
        self.max_speed = self.speed
        self.moments = (0.0, 0.0)  # (M_alpha, M_HS) of the last step, N m

    @property
    def t(self) -> float:
        """Simulated time of the present state, s."""
        return self.state.t

    def advance(self, moments: tuple[float, float] | None = None) -> str | None:
        """One step; returns the stop reason if the run ended with it."""
        if self.stop_reason is not None:
            return self.stop_reason
        start = time.perf_counter()
        try:
            return self._advance(moments, start)
        finally:
            self.loop_wall += time.perf_counter() - start

    def _advance(self, moments: tuple[float, float] | None, start: float) -> str | None:
        ma, mh = (
            moments
            if moments is not None
            else self.input_source(self.state.t, self.state, self.diag)
        )
        t0 = time.perf_counter()
        self.input_wall += t0 - start
        try:
            state, diag = self.stepper.step(ma, mh)
        except PhysicsError as e:
            self.step_wall += time.perf_counter() - t0
            return self._stop(e.reason, str(e))
        self.step_wall += time.perf_counter() - t0
        if self.ledger is not None:
            diag.extra.update(
                self.ledger.add(
                    state.t - self.state.t,
                    diag.energy,
                    diag.extra,
                    input_power(self.state, ma, mh),
                )
            )
        prev_speed, self.speed = self.speed, _speed(state.vel)
        self.state, self.diag = state, diag
        self.moments = (ma, mh)
        self.steps += 1
        t1 = time.perf_counter()
        self.writer.append(state, diag, ma, mh)
        self.log_wall += time.perf_counter() - t1
        self.max_speed = max(self.max_speed, self.speed)
        end = stop_after_step(
            self.stepper,
            state,
            diag,
            prev_speed,
            finish_station=self.finish_station,
            max_gap=self.max_gap,
            duration=self.duration,
            section_end=self.section_end,
        )
        return None if end is None else self._stop(*end)

    def _stop(self, reason: str, message: str) -> str:
        self.stop_reason, self.stop_message = reason, message
        return reason

    def stop(self, reason: str, message: str) -> None:
        """End the run from outside (quit key, restart) unless it has ended already."""
        if self.stop_reason is None:
            self._stop(reason, message)

    def interrupt(self, cause: BaseException | None = None) -> None:
        """Mark the run as interrupted (Ctrl-C, SIGTERM/SIGHUP, window closed, quit key)."""
        how = f" ({cause.args[0]})" if isinstance(cause, Interrupted) else ""
        self.stop("interrupted", f"interrupted by the user{how}")

    def close(self, extra: dict[str, Any] | None = None) -> dict[str, Any]:
        """Write the final log with the result and return the result dictionary."""
        from skeleton_exudyn.run.results import at_stations, contact_counts, crossings

        arrays = self.writer.arrays()
        speeds = at_stations(
            arrays["t"],
            arrays["s"],
            [st for _, st in self.timing_points],
            np.linalg.norm(arrays["vel"], axis=1),
        )
        sim_time = float(self.state.t - arrays["t"][0])
        result = {
            "finished": self.stop_reason == "finish",
            "stop_reason": self.stop_reason or "interrupted",
            "stop_message": self.stop_message,
            "sim_time": sim_time,
            "wall_time": self.step_wall,
            "steps": self.steps,
            "realtime_factor": sim_time / self.step_wall if self.step_wall > 0 else math.inf,
            "loop_wall_time": self.loop_wall,
            "loop_realtime_factor": sim_time / self.loop_wall if self.loop_wall > 0 else math.inf,
            "loop_breakdown": {
                "inputs": self.input_wall,
                "stepping": self.step_wall,
                "log": self.log_wall,
            },
            "max_speed": self.max_speed,
            "final_s": float(self.diag.s),
            "final_t": float(self.state.t),
            "splits": {
                k: v for k, v in crossings(arrays, self.timing_points).items() if v is not None
            },
            "split_speeds": {
                n: float(v)
                for (n, _), v in zip(self.timing_points, speeds, strict=True)
                if np.isfinite(v)
            },
            "mean_iterations": float(np.mean(arrays["iterations"][1:])) if self.steps else 0.0,
            "contacts": contact_counts(
                arrays["lam"],
                arrays["gap"],
                arrays["beyond_wall"],
                body_wall_force=arrays.get("extra_wall_force"),
            ),
            "log": str(self.writer.path),
        }
        budget = (
            energy_budget(arrays, self.timing_points, float(self.stepper.params.mass))
            if self.ledger is not None
            else None
        )
        if budget is not None:
            result.update(budget)
        if self.coach is not None:
            result.update(self.coach(arrays))
        result.update(extra or {})
        self.writer.close(result)
        return result


@dataclass
class RunSetup:
    """A scene wired for running: its track, the backend's stepper and the run log's meta."""

    scene: Scene
    track: Any
    stepper: Stepper
    meta: dict[str, Any]

    @property
    def finish_station(self) -> float | None:
        """Station of the finish line if the run stops there (``stop.at_finish``), else None."""
        return self.track.finish_station if self.scene.stop.at_finish else None

    def session(
        self,
        path: str | Path,
        source: InputSource,
        meta: dict[str, Any] | None = None,
        *,
        section_end: float | None = None,
        coach: Callable[[dict[str, np.ndarray]], dict[str, Any]] | None = None,
        force: bool = False,
        unique: bool = False,
        latest: str | Path | None = None,
    ) -> RunSession:
        """A new run session from the start state, logging to ``path`` (meta: the setup's,
        updated by ``meta``); section_end, coach: see :class:`RunSession`; ``force``
        replaces an existing file at ``path``; ``unique`` (a default name) takes the next
        free name instead, and ``latest`` becomes a link to it (see :class:`RunLogWriter`)."""
        writer = RunLogWriter(
            path, dict(self.meta, **(meta or {})), force=force, unique=unique, latest=latest
        )
        return RunSession(
            self.stepper,
            source,
            writer,
            self.scene.duration,
            self.finish_station,
            self.scene.stop.max_gap,
            tuple(self.track.timing_points),
            section_end,
            coach,
        )


def prepare_run(scene: Scene, *, progress: bool = True, track=None) -> RunSetup:
    """Wire a scene: load its track (unless given), build the stepper, the log's meta."""
    track = track if track is not None else load_scene_track(scene, progress=progress)
    stepper = make_stepper(scene, track)
    return RunSetup(scene, track, stepper, run_meta(scene, track, stepper.backend))


def run_scene(
    scene: Scene,
    *,
    out: str | Path | None = None,
    progress: bool = True,
    input_source: InputSource | None = None,
    track=None,
    section_end: float | None = None,
    coach: Callable[[dict[str, np.ndarray]], dict[str, Any]] | None = None,
    force: bool = False,
    observer: Callable[[RunSession], None] | None = None,
    step_of_more: bool = False,
) -> dict[str, Any]:
    """Run a scene headless to its end; return the result dictionary (also in the log).

    step_of_more : the run is one step of a larger command (compare's two backends, the
    example descents, the section practice's start states): a stop signal ends that command
    too (:class:`~skeleton_exudyn.core.signals.Interrupted` raised once this run's log is
    closed), instead of returning an interrupted result the command would carry on past.

    observer : called with the session at the start and after every step (live telemetry);
    an object with ``stats()`` adds its keys to the result.

    section_end, coach : see :class:`RunSession` (section practice, ghost comparison).
    out : run-log path (default: the scene's ``[output] log``, else
    ``runs/<scene name>_<backend>_<UTC time>.npz``, a default name is never an existing
    one, and ``runs/<scene name>_<backend>.npz`` links to the newest); ``force`` replaces
    an existing file at ``out`` (see :func:`skeleton_exudyn.run.runlog.check_output`).
    """
    setup = prepare_run(scene, progress=progress, track=track)
    track, stepper = setup.track, setup.stepper
    source = input_source if input_source is not None else make_input(scene, track, stepper)
    path = Path(out or scene.log or default_log_path(scene.name, scene.solver.backend))
    latest = None if out or scene.log else latest_log_path(scene.name, scene.solver.backend)
    # Ctrl-C, SIGTERM and SIGHUP end the run at the next step boundary, the log kept; from
    # the log's creation on (the first step may compile for seconds)
    with stop_on_signals(raise_=False) as signals:
        session = setup.session(
            path,
            source,
            section_end=section_end,
            coach=coach,
            force=force,
            unique=out is None,
            latest=latest,
        )
        if observer is not None:
            observer(session)  # the start state
        bar = _progress(scene, track, progress)
        try:
            while not signals.requested and session.advance() is None:
                if observer is not None:
                    observer(session)
                if bar is not None and session.steps % 25 == 0:
                    bar.n = round(session.diag.s - scene.start.station, 1)
                    bar.set_postfix(
                        t=f"{session.t:.1f}s",
                        v=f"{3.6 * float(np.linalg.norm(session.state.vel)):.0f}km/h",
                        refresh=False,
                    )
                    bar.refresh()
            if signals.requested:
                session.interrupt(signals.interrupted())
        except KeyboardInterrupt as e:
            session.interrupt(e)
        finally:
            if bar is not None:
                bar.close()
            result = session.close(
                {
                    "backend": stepper.backend,
                    "contact": scene.solver.contact,
                    "dt": scene.solver.dt,
                    "scene": scene.name,
                    **(observer.stats() if hasattr(observer, "stats") else {}),
                }
            )
    if step_of_more and result.get("stop_reason") == "interrupted":
        raise signals.interrupted() or KeyboardInterrupt()
    return result


def _progress(scene: Scene, track, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    total = round(track.finish_station - scene.start.station, 1)
    return tqdm(
        total=total,
        unit="m",
        desc=f"{scene.name} [{scene.solver.backend}]",
        file=sys.stderr,
        leave=False,
        dynamic_ncols=True,
    )


__all__ = [
    "RunSession",
    "RunSetup",
    "check_start_on_track",
    "load_log_track",
    "load_scene_track",
    "load_track",
    "make_autopilot",
    "make_input",
    "make_stepper",
    "prepare_run",
    "run_meta",
    "run_scene",
    "stop_after_step",
    "SledState",
    "StepDiagnostics",
]
