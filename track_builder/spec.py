"""Track spec: a hand-writable TOML file describing one track, parsed and validated.

Format (every length in m, speed in m/s, angle in degrees; stations are plan arc length
along the profile line, i.e. the length of its horizontal projection, as in road design)::

    [track]
    name = "park_city"          # required
    station0 = 0.0              # station of the profile line's first point (default 0)
    start_station = 35.0        # where a run starts (default 35, the loading point)
    finish_station = 1335.0     # finish line (default: end of the line)
    heading0 = 0.0              # direction of the first segment, degrees from +X (default 0)
    origin = [0.0, 0.0]         # X, Y of the first point (default 0, 0)
    max_roll_rate = 1.5         # rad/s, the default clothoid rule's bound (default 1.5)

    [[segment]]                 # segments in order; straight, curve, straight, ..., straight
    kind = "straight"
    length = 50.0

    [[segment]]
    kind = "curve"
    name = "Sunny"              # optional
    length = 45.0               # whole curve segment: entry clothoid + arc + exit clothoid
    radius = 35.0               # arc radius
    direction = "left"          # left = centre of curvature on the left, heading increases
    clothoid_in = 10.0          # optional; default: the roll-rate rule (see below)
    clothoid_out = 10.0         # optional
    design_speed = 15.0         # speed the cross-section is banked for
    wall_height = 2.5           # outer wall top above the floor (parametric sections only)
    section = "parametric"      # or { csv = "curve1.csv", frames = [1, 2, 3] }

    [elevation]                 # elevation at the profile line, linearly interpolated
    table = [[-20.0, 2232.7], [0.0, 2232.257], ...]

    [[timing]]                  # named timing points; curve entries/exits are added
    name = "split1"             # automatically as "C1 in", "C1 out", ...
    station = 50.0

    [source]                    # optional, free-form: where an imported track's parts came
    kind = "alignment"          # from and the fit's errors (track_builder.importers); not
                                # read by the builder

Default clothoid length: long enough that a sled at the design speed is asked a roll rate of
at most ``max_roll_rate`` (1.5 rad/s unless the track sets it) and that it takes at least
1.2 s at the design speed (:func:`track_builder.banking.default_clothoid_length`).

The ``csv`` of a curve is an ImageJ results table of marked points (columns ``X``, ``Y`` in
pixels, image y downward, and ``Slice`` or ``Frame`` numbering the video frames); every frame
holds exactly 20 points in marking order (see :mod:`track_builder.sections`). Its path is
relative to the spec file. ``frames`` picks and orders the frames used (default: all).

Every problem raises :class:`~track_builder.errors.TrackSpecError` naming the file, the field
(``segment[3].radius``, segments counted from 0) and what was expected, before anything is built.
The parser checks the file's fields; the layout (the number of sections, a centre line that
does not run into itself) is checked on the parsed spec by
:func:`track_builder.layout.check_layout` (:func:`track_builder.layout.load_checked_spec`
does both), which needs the assembled centre line and so sits above this module.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .banking import default_clothoid_length
from .errors import TrackSpecError, clip_text, is_number_text
from .fields import Fields, is_finite_number
from .files import read_input_text, read_toml

N_MARKED = 20  # marked points per video frame (thesis section 2.1.2)

# Bounds of a buildable track (each refused with the field, before anything is built):
# - grade between elevation-table rows: sliding tracks stay below about 20 % (Park City's
#   maximum is 15 %, shared/data/park_city.md); 50 % (27 deg) leaves room for test tracks
#   and refuses a cliff (a 5 km drop over 1 mm).
MAX_GRADE = 0.5
# - sections: 10 per metre of straight and 500 per curve; each section costs ~12 kB of
#   surface arrays, so 50 000 sections (about 2.3 times Park City's 21 700) is ~0.6 GB.
#   A track needing more sets [track] max_sections.
MAX_SECTIONS = 50_000
# (the least sections and the clearance of the centre line from itself are checked on the
# parsed spec, by :func:`track_builder.layout.check_layout`, which builds its centre line)

_TRACK_KEYS = {
    "name",
    "station0",
    "start_station",
    "finish_station",
    "heading0",
    "origin",
    "max_roll_rate",
    "max_sections",
}
_STRAIGHT_KEYS = {"kind", "length", "name"}
_CURVE_KEYS = {
    "kind",
    "length",
    "name",
    "radius",
    "direction",
    "clothoid_in",
    "clothoid_out",
    "design_speed",
    "wall_height",
    "section",
}
_TOP_KEYS = {"track", "segment", "elevation", "timing", "rules", "source"}


@dataclass(frozen=True)
class SectionSource:
    """Where a curve's cross-sections come from.

    kind : "parametric" or "csv".
    csv : path of the marked-point CSV (kind "csv").
    frames : frame numbers used, in order.
    points : (F, 20, 2) float marked points per frame, image pixels (x right, y down).
    """

    kind: str = "parametric"
    csv: str | None = None
    frames: tuple[int, ...] = ()
    points: np.ndarray | None = field(default=None, compare=False)


@dataclass(frozen=True)
class SegmentSpec:
    """One profile-line segment. Curve-only fields are None on straights; m, m/s."""

    kind: str
    length: float
    name: str | None = None
    radius: float | None = None
    direction: str | None = None
    clothoid_in: float | None = None
    clothoid_out: float | None = None
    design_speed: float | None = None
    wall_height: float | None = None
    section: SectionSource | None = None

    @property
    def sign(self) -> float:
        """+1 for a left curve (heading increases), -1 for right, 0 for a straight."""
        if self.kind != "curve":
            return 0.0
        return 1.0 if self.direction == "left" else -1.0


@dataclass(frozen=True)
class TrackSpec:
    """A parsed, validated track spec (clothoid lengths resolved)."""

    file: str
    name: str
    station0: float
    start_station: float
    finish_station: float
    heading0: float  # rad
    origin: tuple[float, float]
    segments: tuple[SegmentSpec, ...]
    elevation: tuple[tuple[float, float], ...]
    timing: tuple[tuple[str, float], ...]
    max_roll_rate: float = 1.5  # rad/s, bound of the default clothoid rule
    max_sections: int = MAX_SECTIONS  # the most sections it may be built of (track.layout)
    knobs: dict = field(default_factory=dict, compare=False)  # geometry knobs (rules tracks)

    @property
    def length(self) -> float:
        """Profile-line length (plan arc length), m."""
        return float(sum(seg.length for seg in self.segments))

    @property
    def station_end(self) -> float:
        """Station of the profile line's end, m."""
        return self.station0 + self.length

    def normalized(self) -> dict:
        """JSON-able content that determines the built geometry (file paths left out)."""
        segs = []
        for seg in self.segments:
            d = asdict(seg)
            d.pop("section")
            if seg.section is not None:
                d["section"] = {
                    "kind": seg.section.kind,
                    "frames": list(seg.section.frames),
                    "points": None
                    if seg.section.points is None
                    else np.round(seg.section.points, 6).tolist(),
                }
            segs.append(d)
        return {
            "name": self.name,
            "station0": self.station0,
            "start": self.start_station,
            "finish": self.finish_station,
            "heading0": self.heading0,
            "origin": list(self.origin),
            "segments": segs,
            "elevation": [list(p) for p in self.elevation],
            "timing": [list(t) for t in self.timing],
        }

    def normalized_json(self) -> str:
        """The normalized spec as compact, key-sorted JSON (what the spec hash is taken of)."""
        return json.dumps(self.normalized(), sort_keys=True, separators=(",", ":"))


class _Checker:
    """The spec's checks of a table's keys, on the one field checker (:mod:`.fields`)."""

    def __init__(self, file: str) -> None:
        self.file = file
        self.f = Fields(file, TrackSpecError)

    def fail(self, fld: str, expected: str, got: object = None, *, show: bool = True):
        if show:
            self.f.fail(fld, expected, got)
        self.f.fail(fld, expected)

    def keys(self, table: object, allowed: set[str], where: str) -> dict:
        self.f.table(where, table)
        for k in table:
            if k not in allowed:
                self.fail(
                    f"{where}.{k}" if where else k, f"one of the known keys {sorted(allowed)}", k
                )
        return table

    def number(
        self,
        table: dict,
        key: str,
        where: str,
        *,
        positive: bool = False,
        default: float | None = None,
        required: bool = False,
    ) -> float | None:
        fld = f"{where}.{key}" if where else key
        if key not in table:
            if required:
                self.fail(fld, "a number (missing)", show=False)
            return default
        return self.f.positive(fld, table[key]) if positive else self.f.number(fld, table[key])

    def string(
        self,
        table: dict,
        key: str,
        where: str,
        *,
        required: bool = False,
        choices: tuple[str, ...] | None = None,
    ) -> str | None:
        fld = f"{where}.{key}" if where else key
        if key not in table:
            if required:
                self.fail(
                    fld,
                    "a string (missing)" if not choices else f"one of {list(choices)} (missing)",
                    show=False,
                )
            return None
        v = table[key]
        if choices:
            return self.f.choice(fld, v, choices)
        if not self.f.string(fld, v):
            self.fail(fld, "a non-empty string", v)
        return v


def load_spec(path: str | Path, knobs: dict | None = None) -> TrackSpec:
    """Read and validate a track spec TOML file; raises TrackSpecError on any problem.

    ``knobs`` set geometry knobs of a spec with a [rules] table (see track_builder.rules).
    """
    path = Path(path)
    data = read_toml(path, "track spec", error=TrackSpecError)  # regular file, 16 MB, UTF-8
    return parse_spec(data, path.name, base_dir=path.parent, knobs=knobs)


def parse_spec(
    data: dict,
    file: str = "<spec>",
    base_dir: Path | None = None,
    knobs: dict | None = None,
) -> TrackSpec:
    """Validate a spec given as a dict (as read from TOML); see the module docstring.

    A spec with a [rules] table gets its segments, the elevation beyond its data and the
    generated timing points from :func:`track_builder.rules.generate` (``knobs`` override
    the rules' knobs); it must not list segments itself.
    """
    c = _Checker(file)
    c.keys(data, _TOP_KEYS, "")
    if "source" in data and not isinstance(data["source"], dict):
        c.fail("source", "a table (where an imported track's parts came from)", data["source"])
    if "rules" in data:
        data, knobs = _expand_rules(c, data, knobs or {})
    elif knobs:
        k = next(iter(knobs))
        c.fail(f"track.{k}", "no geometry knobs: this track has no [rules] table", k)
    if "track" not in data:
        c.fail("track", "a [track] table (missing)", show=False)
    t = c.keys(data["track"], _TRACK_KEYS, "track")
    name = c.string(t, "name", "track", required=True)
    station0 = c.number(t, "station0", "track", default=0.0)
    start = c.number(t, "start_station", "track", default=35.0)
    finish = c.number(t, "finish_station", "track")
    heading0 = math.radians(c.number(t, "heading0", "track", default=0.0))
    max_sections = t.get("max_sections", MAX_SECTIONS)
    if isinstance(max_sections, bool) or not isinstance(max_sections, int) or max_sections < 2:
        c.fail("track.max_sections", "an integer >= 2", max_sections)
    max_rate = c.number(t, "max_roll_rate", "track", positive=True, default=1.5)
    origin = t.get("origin", [0.0, 0.0])
    if not (isinstance(origin, list) and len(origin) == 2 and all(map(is_finite_number, origin))):
        c.fail("track.origin", "a list of two numbers [X, Y]", origin)

    # segments
    raw_segs = data.get("segment")
    if not isinstance(raw_segs, list) or not raw_segs:
        c.fail("segment", "at least one [[segment]] table", raw_segs, show=raw_segs is not None)
    parsed: list[dict] = []
    for k, s in enumerate(raw_segs):
        where = f"segment[{k}]"
        if not isinstance(s, dict):
            c.fail(where, "a table", s)
        kind = c.string(s, "kind", where, required=True, choices=("straight", "curve"))
        c.keys(s, _CURVE_KEYS if kind == "curve" else _STRAIGHT_KEYS, where)
        d: dict = {
            "kind": kind,
            "length": c.number(s, "length", where, positive=True, required=True),
            "name": c.string(s, "name", where),
        }
        if kind == "curve":
            d["radius"] = c.number(s, "radius", where, positive=True, required=True)
            d["direction"] = c.string(
                s, "direction", where, required=True, choices=("left", "right")
            )
            d["design_speed"] = c.number(s, "design_speed", where, positive=True, required=True)
            d["clothoid_in"] = c.number(s, "clothoid_in", where, positive=True)
            d["clothoid_out"] = c.number(s, "clothoid_out", where, positive=True)
            d["section"] = _parse_section(c, s.get("section", "parametric"), where, base_dir)
            if d["section"].kind == "parametric":
                d["wall_height"] = c.number(s, "wall_height", where, positive=True, required=True)
                if d["wall_height"] <= 0.6:
                    c.fail(
                        f"{where}.wall_height",
                        "a number > 0.6 (above the straight wall top)",
                        s["wall_height"],
                    )
            elif "wall_height" in s:
                c.fail(
                    f"{where}.wall_height",
                    "no wall_height with a csv section (the marked frames give the wall)",
                    s["wall_height"],
                )
        parsed.append(d)
    for k, d in enumerate(parsed):
        want = "straight" if k % 2 == 0 else "curve"
        if d["kind"] != want:
            c.fail(
                f"segment[{k}].kind",
                f"'{want}' (segments alternate straight, curve, ..., straight: every curve "
                "is preceded and followed by a straight)",
                d["kind"],
            )
    if parsed[-1]["kind"] != "straight":
        c.fail(
            f"segment[{len(parsed) - 1}].kind",
            "'straight' (the line ends with a straight after the last curve)",
            "curve",
        )
    length = sum(d["length"] for d in parsed)
    end = station0 + length

    # elevation
    elev = _elevation_table(c, data)
    for j in range(1, len(elev)):
        grade = abs(elev[j][1] - elev[j - 1][1]) / (elev[j][0] - elev[j - 1][0])
        if grade > MAX_GRADE:
            c.fail(
                f"elevation.table[{j}]",
                f"a grade of at most {MAX_GRADE:.0%} from the previous row (a sliding track, "
                "not a cliff)",
                f"{grade:.3g} ({elev[j - 1][1]:g} m to {elev[j][1]:g} m over "
                f"{elev[j][0] - elev[j - 1][0]:g} m)",
            )
    if elev[0][0] > station0 + 1e-9 or elev[-1][0] < end - 1e-9:
        c.fail(
            "elevation.table",
            f"stations covering the profile line [{station0:g}, {end:g}]",
            f"[{elev[0][0]:g}, {elev[-1][0]:g}]",
        )

    if finish is None:
        finish = end
    if not station0 <= start < end:
        c.fail("track.start_station", f"a station in [{station0:g}, {end:g})", start)
    if not start < finish <= end + 1e-9:
        c.fail("track.finish_station", f"a station in ({start:g}, {end:g}]", finish)

    # resolve clothoids, check they fit
    st = np.array([p[0] for p in elev])
    zt = np.array([p[1] for p in elev])
    s_cursor = station0
    segs: list[SegmentSpec] = []
    for k, d in enumerate(parsed):
        if d["kind"] == "curve":
            a, b = s_cursor, s_cursor + d["length"]
            grid = np.linspace(a, b, 50)
            slope = np.max(np.abs(np.gradient(np.interp(grid, st, zt), grid)))
            rule = default_clothoid_length(
                d["radius"], d["design_speed"], math.atan(slope), max_rate=max_rate
            )
            for key in ("clothoid_in", "clothoid_out"):
                if d[key] is None:
                    d[key] = rule
            if d["clothoid_in"] + d["clothoid_out"] >= d["length"]:
                c.fail(
                    f"segment[{k}].length",
                    f"a length > clothoid_in + clothoid_out = "
                    f"{d['clothoid_in'] + d['clothoid_out']:.2f} (room for the arc)",
                    d["length"],
                )
        s_cursor += d["length"]
        segs.append(SegmentSpec(**d))

    # timing
    raw_t = data.get("timing", [])
    if not isinstance(raw_t, list):
        c.fail("timing", "a list of [[timing]] tables", raw_t)
    timing = []
    names = set()
    for j, tp in enumerate(raw_t):
        where = f"timing[{j}]"
        c.keys(tp, {"name", "station"}, where)
        nm = c.string(tp, "name", where, required=True)
        stn = c.number(tp, "station", where, required=True)
        if not station0 <= stn <= end:
            c.fail(f"{where}.station", f"a station in [{station0:g}, {end:g}]", stn)
        if nm in names:
            c.fail(f"{where}.name", "a name not used by another timing point", nm)
        if re.fullmatch(r"C\d+ (in|out)", nm):
            c.fail(
                f"{where}.name", "a name other than the automatic curve points 'C<n> in/out'", nm
            )
        names.add(nm)
        timing.append((nm, stn))
    spec = TrackSpec(
        file=file,
        name=name,
        station0=station0,
        start_station=start,
        finish_station=finish,
        heading0=heading0,
        origin=(float(origin[0]), float(origin[1])),
        segments=tuple(segs),
        elevation=elev,
        timing=tuple(timing),
        max_roll_rate=max_rate,
        max_sections=max_sections,
        knobs=dict(knobs or {}),
    )
    return spec


def _elevation_table(c: _Checker, data: dict) -> tuple[tuple[float, float], ...]:
    if "elevation" not in data:
        c.fail("elevation", "an [elevation] table (missing)", show=False)
    e = c.keys(data["elevation"], {"table"}, "elevation")
    table = e.get("table")
    if not isinstance(table, list) or len(table) < 2:
        c.fail(
            "elevation.table",
            "a list of at least two [station, elevation] pairs",
            table,
            show=table is not None,
        )
    for j, row in enumerate(table):
        if not (isinstance(row, list) and len(row) == 2 and all(map(is_finite_number, row))):
            c.fail(f"elevation.table[{j}]", "a pair [station, elevation] of numbers", row)
        if j and row[0] <= table[j - 1][0]:
            c.fail(
                f"elevation.table[{j}]",
                f"a station > {table[j - 1][0]} (strictly increasing)",
                row[0],
            )
    return tuple((float(a), float(b)) for a, b in table)


def _expand_rules(c: _Checker, data: dict, knobs: dict) -> tuple[dict, dict]:
    """The spec dict with the rule-generated segments, elevation and timing filled in, and
    the knob values used (every knob, defaults included)."""
    from .rules import KNOBS, check_knobs, generate

    if "segment" in data:
        c.fail("segment", "no [[segment]] tables in a spec with [rules] (they are generated)")
    rules = data["rules"]
    if not isinstance(rules, dict):
        c.fail("rules", "a table", rules)
    t = c.keys(data.get("track", {}), _TRACK_KEYS, "track")
    if "finish_station" not in t:
        c.fail("track.finish_station", "a number (required with [rules])", show=False)
    station0 = c.number(t, "station0", "track", default=0.0)
    start = c.number(t, "start_station", "track", default=35.0)
    finish = c.number(t, "finish_station", "track")
    max_rate = c.number(t, "max_roll_rate", "track", positive=True, default=1.5)
    elev = _elevation_table(c, data)
    check_knobs(knobs, c.file)
    segs, table, timing = generate(
        rules, [list(p) for p in elev], station0, start, finish, max_rate, c.file, knobs
    )
    out = dict(data)
    del out["rules"]
    out["segment"] = segs
    out["elevation"] = {"table": table}
    out["timing"] = list(data.get("timing", [])) + timing
    used = {k: float(rules.get(k, kn.default)) for k, kn in KNOBS.items()}
    used.update(knobs)
    return out, used


def _parse_section(c: _Checker, v: object, where: str, base_dir: Path | None) -> SectionSource:
    fld = f"{where}.section"
    if v == "parametric":
        return SectionSource()
    if not isinstance(v, dict):
        c.fail(fld, '"parametric" or a table { csv = "file.csv", frames = [...] }', v)
    c.keys(v, {"csv", "frames"}, fld)
    name = c.string(v, "csv", fld, required=True)
    frames = v.get("frames")
    if frames is not None and not (
        isinstance(frames, list)
        and frames
        and all(isinstance(f, int) and not isinstance(f, bool) for f in frames)
    ):
        c.fail(f"{fld}.frames", "a non-empty list of frame numbers (integers)", frames)
    folder = (base_dir or Path(".")).resolve()
    csv_path = (folder / name).resolve()  # relative to the spec file
    try:
        by_frame = read_marked_points(csv_path)
    except TrackSpecError as e:
        if csv_path.is_relative_to(folder):
            raise
        raise TrackSpecError(
            c.file,
            f"{fld}.csv",
            f"a marked-point CSV file ({e}); note: {clip_text(name)!r} leaves the spec's "
            f"folder {folder} (it resolves to {clip_text(csv_path, 80)})",
        ) from None
    if frames is None:
        frames = sorted(by_frame)
    for f in frames:
        if f not in by_frame:
            c.fail(f"{fld}.frames", f"frame numbers present in {name} {sorted(by_frame)}", f)
    if len(frames) < 1:
        c.fail(f"{fld}.frames", "at least one frame", frames)
    pts = np.stack([by_frame[f] for f in frames])
    return SectionSource(kind="csv", csv=name, frames=tuple(frames), points=pts)


def read_marked_points(path: str | Path) -> dict[int, np.ndarray]:
    """Read an ImageJ results CSV of marked points: {frame: (20, 2) pixel coordinates}.

    Columns ``X`` and ``Y`` are required; ``Slice`` (or ``Frame``) numbers the frames (all
    rows are frame 1 without it). Raises TrackSpecError naming the CSV file.
    """
    path = Path(path)
    fname = path.name
    text = read_input_text(path, "CSV", error=TrackSpecError)  # regular file, 16 MB, UTF-8
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as e:
        raise TrackSpecError(fname, "(file)", "a readable CSV file", str(e)) from None
    if not rows:
        raise TrackSpecError(fname, "(header)", "a header row with columns X and Y")
    header = [h.strip() for h in rows[0]]
    if "X" not in header or "Y" not in header:
        # never echo the file's text: the path may point at any file
        raise TrackSpecError(
            fname, "(header)", f"columns named X and Y (the first row has {len(header)} fields)"
        )
    ix, iy = header.index("X"), header.index("Y")
    ifr = next((header.index(n) for n in ("Slice", "Frame") if n in header), None)
    by_frame: dict[int, list] = {}
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            x, y = float(row[ix]), float(row[iy])
            fr = 1 if ifr is None else int(float(row[ifr]))
        except (ValueError, IndexError):
            bad = next(
                (
                    row[i] if i < len(row) else ""
                    for i in (ix, iy, ifr)
                    if i is not None and not is_number_text(row[i] if i < len(row) else "")
                ),
                "",
            )
            raise TrackSpecError(
                fname,
                f"row {r}",
                "numbers in columns X, Y" + ("" if ifr is None else f", {header[ifr]}"),
                clip_text(bad),
            ) from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise TrackSpecError(fname, f"row {r}", "finite X, Y", f"{x}, {y}")
        by_frame.setdefault(fr, []).append((x, y))
    if not by_frame:
        raise TrackSpecError(fname, "(rows)", "at least one frame of marked points")
    out = {}
    for fr, pts in sorted(by_frame.items()):
        if len(pts) != N_MARKED:
            raise TrackSpecError(fname, f"frame {fr}", f"{N_MARKED} marked points", len(pts))
        out[fr] = np.asarray(pts, dtype=float)
    return out
