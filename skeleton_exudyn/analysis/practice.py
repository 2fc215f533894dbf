"""Ghost runs and section practice for ``skeleton run`` and ``skeleton play``.

A ghost is a run log read back (never re-simulated) and checked to be of the same track and
scene version (:func:`skeleton_exudyn.analysis.coaching.ghost_mismatch`); ``best`` is the
fastest finished run of the scene in the local history. Section practice starts at a timing
point with the state a logged run had there: the ghost's, the run given with ``--from-log``,
or else the log the caller's ``reference`` gives (``skeleton run`` and play: the scene's
autopilot run, :func:`skeleton_exudyn.studies.reference_run.reference_log`).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from skeleton_exudyn.analysis.coaching import (
    above_line,
    ghost_delta,
    ghost_mismatch,
    ghost_splits,
    resolve_point,
    sections_from_points,
    state_at_station,
    won_lost,
)
from skeleton_exudyn.core.errors import SkeletonError
from skeleton_exudyn.core.stepping import SledState
from skeleton_exudyn.run.history import best_run, history_path
from skeleton_exudyn.run.results import at_stations
from skeleton_exudyn.run.runlog import RunLog, read_runlog

BEST = "best"


def load_ghost(spec: str, meta: Mapping[str, Any], track: Any = None) -> RunLog:
    """The ghost's log: a path, or ``best`` (the history's fastest finished full run of this
    scene on this track). Refused (SkeletonError naming the file) when its track or scene
    version differs from ``meta`` (this run's meta). A real descent's recording (CSV) is
    placed on ``track`` by its timing points (see ``analysis.recording.recording_ghost``)."""
    from skeleton_exudyn.analysis.recording import is_recording, recording_ghost

    if is_recording(spec) and track is not None:
        return recording_ghost(spec, track)  # type: ignore[return-value]
    if spec == BEST:
        entry = best_run(str(meta.get("name")), str(meta.get("track")), meta.get("track_hash"))
        if entry is None:
            raise SkeletonError(
                f"--ghost best: no finished run of scene {meta.get('name')!r} on track "
                f"{meta.get('track')!r} in the history {history_path()} (finish a run first, "
                "or give --ghost RUN.npz)"
            )
        spec = entry["log"]
    log = read_runlog(spec)
    why = ghost_mismatch(log.meta, meta)
    if why:
        raise SkeletonError(f"{spec}: ghost refused, it is of another track or scene ({why})")
    return log


@dataclass(frozen=True)
class Section:
    """A practised section: from a timing point (station m) to another one (None: the end)."""

    name_from: str
    s_from: float
    name_to: str | None
    s_to: float | None
    source: str  # log the start state was taken from

    def as_dict(self) -> dict[str, Any]:
        return {
            "from": self.name_from,
            "to": self.name_to or "finish",
            "s_from": self.s_from,
            "s_to": self.s_to,
            "start_log": self.source,
        }


def plan_section(
    scene: Any,
    timing: Sequence[tuple[str, float]],
    name_from: str,
    name_to: str | None,
    source: RunLog,
) -> tuple[Any, Section]:
    """The scene started at timing point ``name_from`` with ``source``'s state there (time
    counted from 0), and the section to ``name_to`` (a bare curve name means its exit)."""
    s_from = resolve_point(name_from, timing)
    s_to = resolve_point(name_to, timing, end=True) if name_to else None
    if s_to is not None and not s_to > s_from:
        raise ValueError(
            f"--to {name_to} ({s_to:.1f} m) is not after --from {name_from} ({s_from:.1f} m)"
        )
    try:
        st = state_at_station(source.arrays, s_from)
    except ValueError as e:
        raise SkeletonError(f"{source.path}: no start state for --from {name_from}: {e}") from e
    state = SledState(
        0.0, st["pos"], st["quat"], st["vel"], st["omega"], st["alpha"], st["alpha_dot"]
    )
    start = replace(scene.start, station=s_from, state=state)
    section = Section(name_from, s_from, name_to, s_to, str(source.path))
    return replace(scene, start=start), section


def common_start(run_s0: float, ghost: Mapping[str, np.ndarray] | None) -> float:
    """Station (m) from which a run and its ghost are both timed: the later of their starts."""
    return run_s0 if ghost is None else max(run_s0, float(ghost["s"][0]))


def has_equilibrium_line(track: Any) -> bool:
    """True when ``track`` carries the section geometry the equilibrium line needs (a built
    :class:`track_builder.track.Track`: ``equilibrium_table`` and the centre line's
    curvature); an outline-only track (grid and centre-line positions) does not."""
    centerline = getattr(track, "centerline", None)
    return callable(getattr(track, "equilibrium_table", None)) and callable(
        getattr(centerline, "curvature", None)
    )


class Coach:
    """The coaching keys of a run's result, computed from its log arrays when it closes.

    ghost : the ghost's arrays (None: no ghost).  timing : (name, station m).  params : sled
    parameters (dict).  section : the practised section (None: a full run).
    track : for the equilibrium line in the won/lost causes; judged only when the track
    carries its section geometry (see :func:`has_equilibrium_line`), else not judged.
    """

    def __init__(
        self,
        ghost: Mapping[str, np.ndarray] | None,
        timing: Sequence[tuple[str, float]],
        params: Mapping[str, Any],
        section: Section | None = None,
        track: Any = None,
        finish: float | None = None,
    ) -> None:
        self.ghost, self.timing, self.params = ghost, list(timing), dict(params)
        self.section, self.track, self.finish = section, track, finish
        self._eq: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __call__(self, arrays: Mapping[str, np.ndarray]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        t, s = arrays["t"], arrays["s"]
        if self.section is not None:
            out["section"] = self.section.as_dict()
            if self.section.s_to is not None:
                (t_end,) = at_stations(t, s, [self.section.s_to])
                out["section_time"] = float(t_end - t[0]) if math.isfinite(t_end) else None
        if self.ghost is None:
            return out
        s0 = common_start(float(s[0]), self.ghost)
        out["ghost_delta"] = ghost_delta(arrays, self.ghost, s0)
        out["ghost_splits"] = ghost_splits(arrays, self.ghost, self.timing, s0)
        if "lam" in self.ghost:  # a recording's ghost has timing only: no won/lost causes
            out["won_lost"] = self.table(arrays, s0)
        return out

    def table(self, arrays: Mapping[str, np.ndarray], s0: float) -> list[dict[str, Any]]:
        """The won/lost rows over the stretch both runs covered (from s0, m)."""
        ends = [float(np.max(arrays["s"])), float(np.max(self.ghost["s"]))]
        ends += [x for x in (self.finish, self.section and self.section.s_to) if x]
        sections = sections_from_points(self.timing, s0, min(ends))
        lines = None
        if has_equilibrium_line(self.track):
            lines = (self.above_line(arrays), self.above_line(self.ghost))
        return won_lost(arrays, self.ghost, sections, self.params, lines)

    def above_line(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray:
        """Height above the track's equilibrium line per row, m (see coaching.above_line)."""
        from skeleton_exudyn.analysis.telemetry import speed

        if self._eq is None:
            speeds = np.arange(4.0, 44.0, 2.0)
            self._eq = (self.track.grid.s, speeds, self.track.equilibrium_table(speeds))
        s = np.asarray(arrays["s"], dtype=float)
        kappa = self.track.centerline.curvature(s)
        return above_line(s, arrays["u"], speed(arrays["vel"]), self._eq, kappa)


def print_coaching(result: Mapping[str, Any], out=None) -> None:
    """The coaching part of a result as text: section time, ghost delta and the won/lost
    table (its causes are estimates)."""
    from skeleton_exudyn.analysis.coaching import format_won_lost

    out = out or sys.stderr
    if result.get("section_time") is not None:
        sec = result.get("section", {})
        print(
            f"  section {sec.get('from')} -> {sec.get('to')}: {result['section_time']:.3f} s",
            file=out,
        )
    if result.get("ghost_delta") is not None:
        from skeleton_exudyn.analysis.coaching import nz

        print(f"  against the ghost: {nz(result['ghost_delta'], 3):+.3f} s (+ = behind)", file=out)
        for name, d in (result.get("ghost_splits") or {}).items():
            print(f"    {name:>10s} {d:+7.3f} s", file=out)
    rows = result.get("won_lost")
    if rows:
        print("  where time was won and lost (causes are estimates from the telemetry):", file=out)
        for line in format_won_lost(rows).splitlines():
            print(f"    {line}", file=out)


@dataclass
class CoachingSetup:
    """What ``--ghost``, ``--from``, ``--to`` and ``--from-log`` make of a run.

    scene : the scene to run (with the section's start state).  ghost : its log or None.
    section : the practised section or None.  coach : the result hook of the session.
    """

    scene: Any
    ghost: RunLog | None
    section: Section | None
    coach: Coach

    @property
    def section_end(self) -> float | None:
        return None if self.section is None else self.section.s_to

    def session_options(self) -> dict[str, Any]:
        """Keyword arguments of RunSession / run_scene."""
        return {"section_end": self.section_end, "coach": self.coach}


def coaching_setup(
    scene: Any,
    track: Any,
    *,
    ghost: str | None = None,
    point_from: str | None = None,
    point_to: str | None = None,
    from_log: str | None = None,
    reference: Callable[[], RunLog] | None = None,
) -> CoachingSetup:
    """Read the ghost, plan the section and build the result hook (see :class:`Coach`).

    reference : the log of the section's start state when neither a ghost nor ``from_log``
    gives one (None: such a section is refused)."""
    from skeleton_exudyn.run.session import run_meta

    if point_from is None and (point_to is not None or from_log is not None):
        raise ValueError("--to and --from-log need --from POINT (the section's start)")
    meta = run_meta(scene, track, scene.solver.backend)
    ghost_log = load_ghost(ghost, meta, track) if ghost else None
    section = None
    timing = list(track.timing_points)
    if point_from is not None:
        if from_log is not None:
            source = read_runlog(from_log)
            why = ghost_mismatch(source.meta, meta)
            if why:
                raise SkeletonError(
                    f"{from_log}: --from-log refused, another track or scene ({why})"
                )
        else:
            if ghost_log is not None and "vel" not in ghost_log.arrays:
                raise SkeletonError(
                    f"{ghost}: a recording has no sled state to start a section from "
                    "(give --from-log RUN.npz)"
                )
            if ghost_log is not None:
                source = ghost_log
            elif reference is not None:
                source = reference()
            else:
                raise SkeletonError(
                    f"--from {point_from}: no run to take the start state from "
                    "(give --ghost or --from-log RUN.npz)"
                )
        scene, section = plan_section(scene, timing, point_from, point_to, source)
    coach = Coach(
        None if ghost_log is None else ghost_log.arrays,
        timing,
        scene.params.as_dict(),
        section,
        track,
        track.finish_station if scene.stop.at_finish else None,
    )
    return CoachingSetup(scene, ghost_log, section, coach)


def record_history(
    result: Mapping[str, Any], log_path: str, input_kind: str, section: Section | None
) -> None:
    """Add a closed run to the local history; a history that cannot be written is one
    line on stderr (the run and its log stand)."""
    from skeleton_exudyn.run.history import history_entry, record_run

    try:
        meta = read_runlog(log_path).meta
        record_run(
            history_entry(result, meta, input_kind, None if section is None else section.as_dict())
        )
    except (OSError, SkeletonError) as e:
        print(f"skeleton: run not added to the history: {e}", file=sys.stderr)


def compare_logs(run: RunLog, ghost: RunLog, track: Any = None) -> dict[str, Any]:
    """Run against ghost from their logs alone (``skeleton report A.npz B.npz``):
    ``ghost_delta``, ``ghost_splits`` and the ``won_lost`` table (B is the ghost).

    The logs must be of the same track (spec hash); the timing points and sled parameters
    are the run's. track : for the equilibrium-line cause (None or an outline-only track: not
    judged).
    """
    a, b = run.meta, ghost.meta
    if a.get("track_hash") != b.get("track_hash"):
        raise SkeletonError(f"{ghost.path}: of another track than {run.path}; no won/lost table")
    timing = [(str(n), float(s)) for n, s in a.get("timing_points", [])]
    coach = Coach(ghost.arrays, timing, a.get("params", {}), None, track, a.get("finish_station"))
    return coach(run.arrays)
