"""Scene files (TOML): track, sled parameters, start state, solver settings, inputs, stops.

A scene is validated completely before anything runs: an unknown key, a wrong type or an
out-of-range value raises :class:`SceneError` naming the file, the field and what was
expected. Layout (every table and key optional except ``scene.track``)::

    [scene]   name, description, track (shipped name or path relative to the file), duration (s)
    [track]   geometry knobs of a track generated from rules (track_builder.rules.KNOBS), e.g.
              c4_shift = 10.0; each within the range its rule allows
    [athlete] preset = "men" | "women": the rule book's combined athlete + sled mass (115 kg,
              92 kg) with the body dimensions that go with it (``ATHLETE_PRESETS``)
    [sled]    preset = "project" | "thesis", then any SledParams field (SI units); the
              fields override the athlete preset (order: sled preset, athlete preset, fields)
    [calibrated]  "sled.field" = "what it was calibrated to" for calibrated values the scene
              sets (``skeleton params`` marks them)
    [environment]  temperature (degrees C at the track's start house, its station0,
              default -5), pressure (Pa there, default the standard atmosphere there), or
              air_density (kg/m^3, a uniform density; the thesis preset's default is its
              1.275): the air density along the track (see skeleton_exudyn.core.environment)
    [start]   station (m), speed (m/s) or speed_kmh, lateral (m, + left), heading (rad, + left)
    [solver]  backend, dt, rho_inf, contact, surface, contact_stiffness, contact_damping,
              friction_lambda, newton_tol, newton, max_iterations; for the reference also
              reference_weighting ("thesis" | "consistent"), reference_tol,
              reference_max_iterations, reference_floor_tol, reference_position_tol,
              reference_event_substeps (integer >= 1, 1 = no event refinement)
    [inputs]  mode = "script" | "autopilot" | "none"; m_alpha, m_hs = [[t, N m], ...] (sorted);
              clip (bool, clip to the sled's limits); [inputs.autopilot] gains and line
              (see :func:`skeleton_exudyn.control.autopilot.parse_options`). Shorthand for the
              mode alone: a top-level ``inputs = "autopilot"`` before the first table
    [stop]    at_finish (bool), max_gap (m: centre of mass farther from the ice = left track)
    [output]  log (run-log path, relative to the working directory)
    [controller]  game-controller mapping for play (axes, dead zone, scalings, key ramp)
    [sensors]     force-sensor input of play (transport, host, port, stream, calibration,
                  stall_after, decay; see skeleton_exudyn.core.sensors)
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from skeleton_exudyn.control.autopilot import AutopilotGains, parse_options
from skeleton_exudyn.core.controller import DeviceConfig
from skeleton_exudyn.core.environment import Environment
from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import ATHLETE_PRESETS, RUNNER_LAWS, SledParamError, SledParams
from skeleton_exudyn.core.sensors import SensorConfig
from skeleton_exudyn.core.specs import (
    REFERENCE_OPTIONS,
    SolverSpec,
    StartSpec,
    StopSpec,
)
from track_builder import files
from track_builder.errors import FieldError
from track_builder.fields import Fields, renamed

if TYPE_CHECKING:
    from track_builder.spec import TrackSpec

T = TypeVar("T")


@dataclass(frozen=True)
class InputSpec:
    """Steering inputs: mode "script" (timelines of (t s, N m) knots), "autopilot" or "none".

    ``autopilot`` is the scene's ``[inputs.autopilot]`` table as written (it goes into the
    run log's meta); ``gains`` and ``line`` are that table parsed once, when the scene is read.
    """

    mode: str = "none"
    m_alpha: tuple[tuple[float, float], ...] = ()
    m_hs: tuple[tuple[float, float], ...] = ()
    clip: bool = True
    autopilot: dict = field(default_factory=dict)
    gains: AutopilotGains = field(default_factory=AutopilotGains)
    line: tuple[np.ndarray, np.ndarray] | None = field(default=None, compare=False)

    def as_meta(self) -> dict[str, Any]:
        """The inputs as written in the scene (mode, timelines, clip, autopilot table)."""
        return {
            "mode": self.mode,
            "m_alpha": self.m_alpha,
            "m_hs": self.m_hs,
            "clip": self.clip,
            "autopilot": dict(self.autopilot),
        }


@dataclass(frozen=True)
class Scene:
    """A validated scene. ``path`` is the file it came from (None for scenes made in code)."""

    track: str
    name: str = "scene"
    description: str = ""
    duration: float = 120.0
    params: SledParams = field(default_factory=SledParams)
    start: StartSpec = field(default_factory=StartSpec)
    solver: SolverSpec = field(default_factory=SolverSpec)
    inputs: InputSpec = field(default_factory=InputSpec)
    stop: StopSpec = field(default_factory=StopSpec)
    log: str | None = None
    path: Path | None = None
    raw: dict = field(default_factory=dict)
    controller: DeviceConfig = field(default_factory=DeviceConfig)
    track_knobs: dict = field(default_factory=dict)
    environment: Environment = field(default_factory=Environment)
    athlete: str | None = None
    start_elevation: float | None = None
    sensors: SensorConfig | None = None  # [sensors]: play steers with the force sensors

    def with_overrides(
        self,
        *,
        backend: str | None = None,
        duration: float | None = None,
        dt: float | None = None,
        contact: str | None = None,
    ) -> Scene:
        """A copy with command-line overrides applied (validated like the file's values)."""
        where = str(self.path or "<command line>")
        changes = {"backend": backend, "dt": dt, "contact": contact}
        changes = {k: v for k, v in changes.items() if v is not None}
        solver = _spec(where, "solver", replace, self.solver, **changes)
        dur = self.duration if duration is None else _positive(where, "scene.duration", duration)
        _check_steps(where, dur, solver.dt, "solver.dt" if dt is not None else "scene.duration")
        return replace(self, solver=solver, duration=dur)


# Bounds of a meaningful scene besides those of its specs (``core.specs``: dt, start speed
# and heading), each refused with the file and field:
# - the steps of one run (duration / dt): 2 * 10^6 steps, 200 s at the smallest step
#   (``core.specs.MIN_DT``), ~5 minutes of stepping at ~0.15 ms a step.
MAX_STEPS = 2_000_000
# - input timelines and scene files: 100 000 knots (1000 s at 100 Hz) per timeline, 16 MB
#   per file; larger ones took gigabytes to parse and log.
MAX_KNOTS = 100_000
MAX_SCENE_BYTES = 16 << 20

INPUT_MODES = ("script", "autopilot", "none")
TABLES = {
    "track",
    "scene",
    "athlete",
    "sled",
    "environment",
    "start",
    "solver",
    "inputs",
    "stop",
    "output",
    "controller",
    "sensors",
    "calibrated",
}
AIR_FIELDS = ("air_density", "air_z_ref", "air_density_decay")  # set by [environment]


def _shipped_scenes() -> Path:
    """The folder of the shipped scenes: installed, the package data ``skeleton_exudyn/scenes``
    (``pyproject.toml`` maps the top-level ``scenes/`` there); in a source checkout or an
    editable install, that top-level ``scenes/`` beside the package."""
    package = Path(__file__).resolve().parents[1]
    installed = package / "scenes"
    return installed if installed.is_dir() else package.parent / "scenes"


SHIPPED_SCENES = _shipped_scenes()


def shipped_scene(ref: str | Path) -> Path | None:
    """The shipped scene file ``ref`` names, relative to :data:`SHIPPED_SCENES`, with or
    without ``.toml`` (``park_city_autopilot``, ``sweeps/park_city_randomized.toml``);
    None if there is none (or ``ref`` is absolute)."""
    ref = str(ref)
    if not ref or Path(ref).is_absolute():
        return None
    p = SHIPPED_SCENES / (ref if ref.endswith(".toml") else f"{ref}.toml")
    return p if p.is_file() else None


def resolve_scene_path(name_or_path: str | Path) -> Path:
    """``name_or_path`` if it is a file, else the shipped scene of that name if there is
    one, else the path as given (reading it then names it as missing)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    return shipped_scene(name_or_path) or path


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (or a shipped scene given by name, see
    :func:`resolve_scene_path`); raise SceneError naming file and field on bad input."""
    path = resolve_scene_path(path)
    raw = read_toml(path, "scene")
    return scene_from_dict(raw, str(path), base_dir=path.parent, path=path)


def read_toml(path: Path, kind: str, error: type[SceneError] = SceneError) -> dict[str, Any]:
    """The parsed TOML of a ``kind`` file ("scene", "sweep", "calibration"): the one input
    reader (:func:`track_builder.files.read_toml`: a regular file of at most 16 MB, UTF-8);
    ``error`` (field "<file>") for a missing, special, too large or invalid file."""
    return files.read_toml(path, kind, MAX_SCENE_BYTES, error)


def scene_from_dict(
    raw: dict[str, Any],
    where: str = "<scene>",
    *,
    base_dir: Path | None = None,
    path: Path | None = None,
) -> Scene:
    """Validate a scene given as nested dictionaries (the parsed TOML)."""
    _keys(where, "", raw, TABLES)
    sc = _table(where, raw, "scene")
    _keys(where, "scene", sc, {"name", "description", "track", "duration"})
    if "track" not in sc:
        raise SceneError(where, "scene.track", "a track name or path (required)")
    track = _str(where, "scene.track", sc["track"])
    if base_dir is not None and (track.endswith(".toml") or "/" in track):
        track = str((base_dir / track).resolve())
    name = _str(where, "scene.name", sc.get("name", path.stem if path else "scene"))
    description = _str(where, "scene.description", sc.get("description", ""))
    duration = _positive(where, "scene.duration", sc.get("duration", 120.0))

    knobs = _track_knobs(where, _table(where, raw, "track"))
    athlete = _athlete(where, _table(where, raw, "athlete"))
    sled_tab = _table(where, raw, "sled")
    params = _sled(where, sled_tab, athlete)
    environment = _environment(
        where, _table(where, raw, "environment"), sled_tab.get("preset") == "thesis"
    )
    start = _start(where, _table(where, raw, "start"))
    z_start = start_elevation(track, knobs)
    if z_start is not None:
        rho, z_ref, decay = environment.air(z_start)
        params = params.with_(air_density=rho, air_z_ref=z_ref, air_density_decay=decay)
    solver = _solver(where, _table(where, raw, "solver"))
    _check_steps(where, duration, solver.dt, "scene.duration")
    raw_inputs = raw.get("inputs", {})
    if isinstance(raw_inputs, str):  # shorthand: inputs = "autopilot" (before any table)
        raw_inputs = {"mode": raw_inputs}
    inputs = _inputs(where, _table(where, {"inputs": raw_inputs}, "inputs"))
    st = _table(where, raw, "stop")
    _keys(where, "stop", st, {"at_finish", "max_gap"})
    stop = _spec(
        where,
        "stop",
        StopSpec,
        at_finish=st.get("at_finish", StopSpec.at_finish),
        max_gap=st.get("max_gap", StopSpec.max_gap),
    )
    out = _table(where, raw, "output")
    _keys(where, "output", out, {"log"})
    log = _str(where, "output.log", out["log"]) if "log" in out else None
    controller = DeviceConfig.from_mapping(_table(where, raw, "controller"), where)
    sensors = None
    if "sensors" in raw:
        sensors = SensorConfig.from_mapping(_table(where, raw, "sensors"), where)
    _calibrated(where, raw)
    return Scene(
        track=track,
        name=name,
        description=description,
        duration=duration,
        params=params,
        start=start,
        solver=solver,
        inputs=inputs,
        stop=stop,
        log=log,
        path=path,
        raw=raw,
        track_knobs=knobs,
        controller=controller,
        sensors=sensors,
        environment=environment,
        athlete=athlete,
        start_elevation=z_start,
    )


def _calibrated(where: str, raw: dict[str, Any]) -> dict[str, str]:
    """The ``[calibrated]`` table: dotted field -> what its value was calibrated to (text);
    every field must be one the scene sets."""
    tab = _table(where, raw, "calibrated")
    for name, text in tab.items():
        fld = f"calibrated.{name}"
        table, _, key = str(name).partition(".")
        if not key or not isinstance(raw.get(table), dict) or key not in raw[table]:
            raise SceneError(where, fld, "a dotted field this scene sets, e.g. sled.cd", name)
        _str(where, fld, text)
    return tab


def apply_overrides(raw: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a raw scene dict with ``{"sled.mu_rear": 0.01, ...}`` set in it.

    A dotted name addresses a key inside nested tables (created when absent); nothing is
    validated here (``scene_from_dict`` does that, naming the dotted field). Setting
    ``start.speed`` drops ``start.speed_kmh`` and the reverse, so either can vary on a scene
    that gives the other; the shorthand ``inputs = "autopilot"`` becomes a table first.
    Raises SceneError (file "<overrides>") for a name that is not ``table.key`` or that runs
    through a value which is not a table.
    """
    out = copy.deepcopy(raw)
    if isinstance(out.get("inputs"), str):
        out["inputs"] = {"mode": out["inputs"]}
    for name, value in overrides.items():
        parts = name.split(".") if isinstance(name, str) else []
        if len(parts) < 2 or not all(parts):
            raise SceneError("<overrides>", str(name), "a dotted scene field such as sled.mu_rear")
        node = out
        for j, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise SceneError(
                    "<overrides>",
                    str(name),
                    f"a field inside a table ({'.'.join(parts[: j + 1])} is not a table)",
                )
        leaf = parts[-1]
        if parts[:-1] == ["start"] and leaf in ("speed", "speed_kmh"):
            node.pop("speed_kmh" if leaf == "speed" else "speed", None)
        node[leaf] = value
    return out


def scene_with_overrides(base: Scene, overrides: Mapping[str, Any]) -> Scene:
    """``base`` with dotted-field overrides applied to its raw TOML dict and validated again by
    the one scene parser (relative paths stay relative to the base scene's file)."""
    raw = apply_overrides(base.raw, overrides)
    where = str(base.path or "<scene>")
    base_dir = base.path.parent if base.path is not None else None
    return scene_from_dict(raw, where, base_dir=base_dir, path=base.path)


def _track_knobs(where: str, tab: dict[str, Any]) -> dict[str, float]:
    from track_builder.errors import TrackSpecError
    from track_builder.rules import check_knobs

    try:
        return check_knobs(tab, where)
    except TrackSpecError as e:
        raise SceneError(where, e.field, e.expected, e.got) from e


def start_elevation(track: str, knobs: dict[str, float] | None = None) -> float | None:
    """Elevation (m) of the track's start (the profile line at its ``station0``, the start
    house; the elevation table linearly interpolated), where ``[environment]`` gives the
    air's temperature and pressure; None when the track cannot be read (the run's track
    loading reports that as a scene error)."""
    import numpy as np

    try:
        spec = track_spec(track, knobs)
    except (ValueError, OSError):  # TrackSpecError is a ValueError
        return None
    table = np.asarray(spec.elevation, dtype=float)
    return float(np.interp(spec.station0, table[:, 0], table[:, 1]))


def track_spec(track: str, knobs: dict[str, float] | None = None) -> TrackSpec:
    """The parsed spec of a scene's track with its geometry knobs. The last few are kept in
    this process, keyed by the spec file's path, size and modification time and the knobs
    (not by the files the spec refers to), so that validating many scenes of one track, and
    building a variant's track after validating its scene, parse the spec once (a rules
    track's spec takes ~0.1 s of CPU). Raises TrackSpecError or OSError like
    ``load_checked_spec``."""
    from track_builder.track import resolve_track_path

    path = resolve_track_path(track)
    st = path.stat()
    return _parsed_spec(str(path), tuple(sorted((knobs or {}).items())), st.st_size, st.st_mtime_ns)


@functools.lru_cache(maxsize=8)
def _parsed_spec(path: str, knobs: tuple, _size: int, _mtime_ns: int) -> TrackSpec:
    from track_builder.layout import load_checked_spec

    return load_checked_spec(Path(path), knobs=dict(knobs) or None)


def _athlete(where: str, tab: dict[str, Any]) -> str | None:
    _keys(where, "athlete", tab, {"preset"})
    if "preset" not in tab:
        return None
    return _choice(where, "athlete.preset", tab["preset"], tuple(ATHLETE_PRESETS))


def _environment(where: str, tab: dict[str, Any], thesis: bool) -> Environment:
    _keys(where, "environment", tab, {"temperature", "pressure", "air_density"})
    if "air_density" in tab and ("temperature" in tab or "pressure" in tab):
        raise SceneError(
            where,
            "environment.air_density",
            "either a uniform air_density or temperature/pressure, not both",
        )
    if not tab and thesis:
        return Environment(air_density=1.275)  # the thesis's uniform density (chapter 4.3)
    temp = _number(where, "environment.temperature", tab.get("temperature", -5.0))
    if not -60.0 <= temp <= 50.0:
        raise SceneError(where, "environment.temperature", "degrees C in [-60, 50]", temp)
    pressure = None
    if "pressure" in tab:
        pressure = _positive(where, "environment.pressure", tab["pressure"])
        if not 3.0e4 <= pressure <= 1.1e5:
            raise SceneError(where, "environment.pressure", "Pa in [30000, 110000]", pressure)
    rho = None
    if "air_density" in tab:
        rho = _positive(where, "environment.air_density", tab["air_density"])
        if rho > 2.0:
            raise SceneError(where, "environment.air_density", "kg/m^3 in (0, 2]", rho)
    return Environment(temperature=temp, pressure=pressure, air_density=rho)


def _sled(where: str, tab: dict[str, Any], athlete: str | None = None) -> SledParams:
    names = set(SledParams.field_names()) - set(AIR_FIELDS)
    for k in AIR_FIELDS:
        if k in tab:
            raise SceneError(
                where, f"sled.{k}", "no such sled field: the air is set in [environment]"
            )
    _keys(where, "sled", tab, names | {"preset"})
    preset = tab.get("preset", "project")
    _choice(where, "sled.preset", preset, ("project", "thesis"))
    values: dict[str, float] = dict(ATHLETE_PRESETS[athlete]) if athlete else {}
    for k, v in tab.items():
        if k == "preset":
            continue
        if k == "runner_law":
            values[k] = _choice(where, "sled.runner_law", v, RUNNER_LAWS)
            continue
        values[k] = _number(where, f"sled.{k}", v)
    try:
        return SledParams.thesis(**values) if preset == "thesis" else SledParams(**values)
    except SledParamError as e:
        want = e.rule if e.name == "runner_law" else f"a number {e.rule}"
        raise SceneError(where, f"sled.{e.name}", want, e.value) from e
    except ValueError as e:  # a rule between fields: its text says which
        fieldname, _, rest = str(e).partition(" ")
        raise SceneError(where, f"sled.{fieldname}", rest) from e


def _spec(where: str, table: str, make: Callable[..., T], *args: Any, **values: Any) -> T:
    """``make(*args, **values)`` (a spec of ``core.specs``, which checks its own values);
    a value it refuses is named in the scene's file and table (``solver.dt``)."""
    try:
        return make(*args, **values)
    except FieldError as e:
        raise renamed(e, where, table, SceneError) from None


def _start(where: str, tab: dict[str, Any]) -> StartSpec:
    _keys(where, "start", tab, {"station", "speed", "speed_kmh", "lateral", "heading"})
    if "speed" in tab and "speed_kmh" in tab:
        raise SceneError(
            where, "start.speed_kmh", "either start.speed or start.speed_kmh, not both"
        )
    values = {k: tab[k] for k in ("station", "speed", "lateral", "heading") if k in tab}
    if "speed_kmh" not in tab:
        return _spec(where, "start", StartSpec, **values)
    kmh = _number(where, "start.speed_kmh", tab["speed_kmh"])
    try:
        return StartSpec(**values, speed=kmh / 3.6)
    except FieldError as e:  # the speed as written, in km/h
        if e.field != "speed":
            raise renamed(e, where, "start", SceneError) from None
        raise SceneError(where, "start.speed_kmh", e.expected, tab["speed_kmh"]) from None


def _solver(where: str, tab: dict[str, Any]) -> SolverSpec:
    _keys(where, "solver", tab, {*SolverSpec.field_names(), *REFERENCE_OPTIONS})
    values = {k: tab[k] for k in SolverSpec.field_names() if k in tab}
    extra = {k: tab[k] for k in REFERENCE_OPTIONS if k in tab}
    return _spec(where, "solver", SolverSpec, **values, extra=extra)


def _inputs(where: str, tab: dict[str, Any]) -> InputSpec:
    _keys(where, "inputs", tab, {"mode", "m_alpha", "m_hs", "clip", "autopilot"})
    has_script = "m_alpha" in tab or "m_hs" in tab
    mode = _choice(
        where, "inputs.mode", tab.get("mode", "script" if has_script else "none"), INPUT_MODES
    )
    timelines = {k: _timeline(where, f"inputs.{k}", tab.get(k, [])) for k in ("m_alpha", "m_hs")}
    auto = tab.get("autopilot", {})
    if not isinstance(auto, dict):
        raise SceneError(where, "inputs.autopilot", "a table of autopilot options", auto)
    # parsed (and refused) here, before any track is built or log written
    gains, line = parse_options(auto, where)
    return InputSpec(
        mode=mode,
        clip=_bool(where, "inputs.clip", tab.get("clip", True)),
        autopilot=dict(auto),
        gains=gains,
        line=line,
        **timelines,
    )


def _timeline(where: str, fieldname: str, v: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(v, list):
        raise SceneError(where, fieldname, "a list of [time s, value N m] pairs", v)
    if len(v) > MAX_KNOTS:
        raise SceneError(
            where, fieldname, f"at most {MAX_KNOTS} knots (1000 s at 100 Hz)", f"{len(v)} knots"
        )
    out = []
    for j, pair in enumerate(v):
        if not (isinstance(pair, list) and len(pair) == 2):
            raise SceneError(where, f"{fieldname}[{j}]", "a [time s, value N m] pair", pair)
        t = _nonneg(where, f"{fieldname}[{j}][0]", pair[0])
        out.append((t, _number(where, f"{fieldname}[{j}][1]", pair[1])))
        if j and out[j][0] < out[j - 1][0]:
            raise SceneError(
                where,
                f"{fieldname}[{j}][0]",
                f"times sorted in increasing order (>= {out[j - 1][0]})",
                t,
            )
    return tuple(out)


def _table(where: str, raw: dict[str, Any], name: str) -> dict[str, Any]:
    return Fields(where, SceneError).table(name, raw.get(name, {}))


def _keys(where: str, prefix: str, tab: dict[str, Any], allowed: set[str]) -> None:
    Fields(where, SceneError).keys(prefix, tab, allowed)


def _number(where: str, fieldname: str, v: Any) -> float:
    return Fields(where, SceneError).number(fieldname, v)


def _positive(where: str, fieldname: str, v: Any) -> float:
    return Fields(where, SceneError).positive(fieldname, v)


def _check_steps(where: str, duration: float, dt: float, fieldname: str) -> None:
    """At most :data:`MAX_STEPS` steps in a run (duration / dt)."""
    steps = duration / dt
    if steps > MAX_STEPS:
        raise SceneError(
            where,
            fieldname,
            f"at most {MAX_STEPS} steps per run (scene.duration {duration:g} s / solver.dt "
            f"{dt:g} s = {steps:.3g} steps): a shorter duration or a larger step",
        )


def _nonneg(where: str, fieldname: str, v: Any) -> float:
    return Fields(where, SceneError).nonneg(fieldname, v)


def _str(where: str, fieldname: str, v: Any) -> str:
    return Fields(where, SceneError).string(fieldname, v)


def _bool(where: str, fieldname: str, v: Any) -> bool:
    return Fields(where, SceneError).boolean(fieldname, v)


def _choice(where: str, fieldname: str, v: Any, options: tuple[str, ...]) -> str:
    return Fields(where, SceneError).choice(fieldname, v, options)
