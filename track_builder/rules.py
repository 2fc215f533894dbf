"""Rule-generated geometry: the part of a track that no data describes, from stated rules.

A track spec with a ``[rules]`` table lists no ``[[segment]]`` tables: its segments, the
elevation beyond the last data station and the ``split2`` timing point are generated here,
from the data fields of ``[rules]`` (what is known) and a few named knobs (what is chosen).
The rules are fixed before anything is simulated; a knob moves the unknown geometry within
the limits its rule allows, so a sweep can sample it (a scene sets them as ``track.<knob>``).

Rules (each is also written next to its field in the shipped spec, ``# rule:``):

1. Curves 1-3: the data radii; curve 1 starts after ``first_straight``, curve 3 at
   ``curve3_entry``; the two straights between them are ``early_straight`` long; curves 1
   and 2 turn by the same angle, which fills the room left, and curve 3 turns by it too.
2. The straights before curve 4 total ``straights_to_c4`` (the section count), plus
   ``c4_shift`` on the one before curve 4 (how far the count can be off).
3. Design speed of every curve: a point mass from the start station at the start speed
   (``start_speed``), with the sourced runner friction ``mu`` (on the total normal load,
   curvature included), drag area ``cda`` and air density ``air_density``, mass ``mass``;
   the speed at the middle of the curve. Not the simulated sled's own parameters.
4. Radius of curves beyond the data: the total load at the design speed equals
   ``g_limit`` g: R = v^2 / (g sqrt(g_limit^2 - 1)), clamped to [``radius_min``,
   ``radius_max``].
5. Clothoids of curves 1-3: the spec's default roll-rate rule (``track.max_roll_rate``) at
   the design speed.
6. Curves 4 to the last share the length left by the straights (``straight_length``;
   ``alley_straight`` between the curves of ``alley``; ``finish_straight`` after the last
   curve to the finish) so that each takes the same time at its design speed; each of its
   clothoids takes ``clothoid_share`` of its length. (The default clothoid rule, at least
   1.2 s per clothoid, cannot hold here: 12 curves at 28-37 m/s would need about 940 m of
   clothoids alone, more than the line has between curve 4 and the finish straight.) The
   share's range stops at 0.375: below about 0.36 (a roll rate above about 3.9 rad/s at the
   design speed) the simulated sled is thrown off the track at curve 4's exit (4 of 5
   sampled descents below 0.36 left the track, all 9 above 0.375 finished).
7. Elevation: the data table up to its last station; its last gradient (``steep_gradient``)
   continues to the middle of curve 4 (plus ``steep_shift``), then one constant gradient
   down to ``finish_drop`` below station 0 at the exit of the last curve; the finish straight
   and out-run are level (``finish_gradient``), as the fastest stretch is the one into the
   finish straight. Each change of gradient is spread linearly over ``transition`` m.
8. Directions alternate, curve 1 ``first_direction``; outer walls rise linearly with the
   design speed from ``wall_min`` (at 20 m/s and below) to ``wall_max`` (35 m/s and above).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .banking import default_clothoid_length
from .errors import TrackSpecError

G = 9.81


@dataclass(frozen=True)
class Knob:
    """A chosen quantity of the rules: default, the range its rule allows, unit, meaning."""

    default: float
    low: float
    high: float
    unit: str
    doc: str


# The knobs a scene or sweep may set (track.<name>) and the spec may set in [rules].
KNOBS: dict[str, Knob] = {
    "c4_shift": Knob(0.0, -20.0, 20.0, "m", "shift of curve 4's entry (section count error)"),
    "early_straight": Knob(10.0, 5.0, 11.0, "m", "each straight between curves 1-2 and 2-3"),
    "straight_length": Knob(8.0, 3.0, 20.0, "m", "each straight between curves 4-15"),
    "alley_straight": Knob(3.0, 3.0, 8.0, "m", "each straight inside Albert's Alley"),
    "finish_straight": Knob(100.0, 60.0, 150.0, "m", "last curve exit to the finish"),
    "g_limit": Knob(4.0, 3.5, 5.0, "g", "total load at the design speed (radius rule)"),
    "clothoid_share": Knob(0.4, 0.375, 0.45, "-", "each clothoid's share of curves 4-15"),
    "steep_shift": Knob(0.0, -50.0, 100.0, "m", "end of the steep start past curve 4 entry"),
    "mu": Knob(0.0042, 0.0033, 0.0051, "-", "runner friction of the design-speed estimate"),
    "cda": Knob(0.055, 0.045, 0.08, "m^2", "drag area of the design-speed estimate"),
}

# Fields of [rules] that are data or fixed parts of a rule (not sampled).
_FIXED = {
    "first_straight": 50.0,
    "curve3_entry": 160.0,
    "straights_to_c4": 80.0,
    "curves": 15,
    "finish_drop": 104.0,
    "out_run": 50.0,
    "steep_gradient": 0.15,
    "transition": 40.0,
    "finish_gradient": 0.0,
    "radius_min": 15.0,
    "radius_max": 50.0,
    "start_speed": 40.0 / 3.6,
    "mass": 115.0,
    "air_density": 1.0,
    "wall_min": 2.2,
    "wall_max": 4.0,
    "first_direction": "left",
}
_LISTS = {"data_radii", "alley", "names", "curve1_section"}
RULE_KEYS = set(KNOBS) | set(_FIXED) | _LISTS


def check_knobs(knobs: dict, file: str, prefix: str = "track") -> dict[str, float]:
    """Validate knob values (names and ranges); returns them as floats."""
    out = {}
    for k, v in knobs.items():
        fld = f"{prefix}.{k}"
        if k not in KNOBS:
            raise TrackSpecError(file, fld, f"one of the geometry knobs {sorted(KNOBS)}", k)
        kn = KNOBS[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TrackSpecError(file, fld, f"a number in [{kn.low:g}, {kn.high:g}] {kn.unit}", v)
        if not kn.low <= v <= kn.high:
            raise TrackSpecError(
                file, fld, f"a number in [{kn.low:g}, {kn.high:g}] {kn.unit} ({kn.doc})", v
            )
        out[k] = float(v)
    return out


@dataclass
class _Curve:
    number: int
    radius: float
    speed: float
    clothoid: float = 0.0
    length: float = 0.0
    entry: float = 0.0


def generate(
    rules: dict,
    data_elevation: list,
    station0: float,
    start_station: float,
    finish_station: float,
    max_roll_rate: float,
    file: str,
    knobs: dict | None = None,
) -> tuple[list[dict], list[list[float]], list[dict]]:
    """Segments (spec dicts), the full elevation table and the generated timing points.

    ``rules`` is the spec's [rules] table, ``data_elevation`` its [elevation] table (data
    only), ``knobs`` overrides from a scene. Raises TrackSpecError naming ``rules.<field>``
    when the rules leave no room (e.g. a curve shorter than its clothoids).
    """
    r = _settings(rules, file, knobs or {})
    n = r["curves"]
    radii = list(r["data_radii"])
    if n < len(radii) + 1:
        raise TrackSpecError(file, "rules.curves", f"an integer > {len(radii)}", n)
    alley = r["alley"]
    names = {int(k): v for k, v in r["names"].items()}
    z0 = float(np.interp(station0, *np.array(data_elevation).T))
    s_data_end, z_data_end = data_elevation[-1]
    s_exit_last = finish_station - r["finish_straight"]
    z_exit_last = z0 - r["finish_drop"] + r["finish_gradient"] * r["finish_straight"]

    curves = [_Curve(k + 1, radii[k] if k < len(radii) else 30.0, 20.0) for k in range(n)]
    straights = [r["first_straight"], r["early_straight"], r["early_straight"]]
    straights.append(r["straights_to_c4"] - 2 * r["early_straight"] + r["c4_shift"])
    for k in range(4, n):  # straight after curve k (1-based), before curve k + 1
        straights.append(r["alley_straight"] if alley[0] <= k < alley[1] else r["straight_length"])
    straights.append(r["finish_straight"] + r["out_run"])
    if straights[3] <= 0:
        raise TrackSpecError(file, "rules.c4_shift", "a shift that leaves a straight > 0")

    elev = list(map(list, data_elevation))
    grad = r["steep_gradient"]
    for _ in range(12):  # fixed point: geometry <-> design speeds
        table = np.array(elev)
        for c in curves[:3]:
            grid = np.linspace(c.entry, c.entry + max(c.length, 1.0), 50)
            zz = np.interp(grid, table[:, 0], table[:, 1])
            slope = math.atan(float(np.max(np.abs(np.gradient(zz, grid)))))
            c.clothoid = default_clothoid_length(c.radius, c.speed, slope, max_rate=max_roll_rate)
        # rule 1: curves 1-2 by one turn angle filling the room to curve 3's entry
        room = r["curve3_entry"] - r["first_straight"] - 2 * r["early_straight"]
        c1, c2, c3 = curves[:3]
        turn = (room - c1.clothoid - c2.clothoid) / (c1.radius + c2.radius)
        for c in (c1, c2, c3):
            c.length = c.radius * turn + c.clothoid
        # rule 6: curves 4.. share what the straights leave: each takes the same time at
        # its design speed, its clothoids `clothoid_share` of it each
        c4_entry = r["curve3_entry"] + c3.length + straights[3]
        rest = s_exit_last - c4_entry - sum(straights[4:-1])
        late = curves[3:]
        period = rest / sum(c.speed for c in late)
        for c in late:
            c.length = period * c.speed
            c.clothoid = math.floor(10.0 * r["clothoid_share"] * c.length) / 10.0
        s = station0
        for k, c in enumerate(curves):
            s += straights[k]
            c.entry = s
            s += c.length
        c4 = curves[3]
        # rule 7: elevation
        knee = c4_entry + 0.5 * c4.length + r["steep_shift"]
        z_knee = z_data_end - r["steep_gradient"] * (knee - s_data_end)
        rows, grad = _profile(knee, z_knee, r, s_data_end, s_exit_last, z_exit_last)
        elev = list(map(list, data_elevation)) + rows
        # rule 3 and 4: design speeds, then radii beyond the data
        speeds = _point_mass(np.array(elev), curves, straights, station0, start_station, r)
        for c, v in zip(curves, speeds, strict=True):
            c.speed = v
            if c.number > len(radii):
                rad = v**2 / (G * math.sqrt(r["g_limit"] ** 2 - 1.0))
                c.radius = min(max(rad, r["radius_min"]), r["radius_max"])

    for c in curves:
        if c.length - 2 * c.clothoid <= 0.5:
            fld = "early_straight" if c.number <= 3 else "straight_length"
            raise TrackSpecError(
                file,
                f"rules.{fld}",
                f"straights that leave curve {c.number} room for an arc beyond its clothoids "
                f"({c.length:.1f} m for 2 x {c.clothoid:.1f} m)",
            )
    if not 0.0 < grad < r["steep_gradient"]:
        raise TrackSpecError(
            file, "rules.steep_shift", "a steep section that leaves a gradient in (0, max) after"
        )
    segs: list[dict] = []
    direction = r["first_direction"]
    for k, c in enumerate(curves):
        segs.append({"kind": "straight", "length": round(straights[k], 1)})
        v = c.speed
        wall = r["wall_min"] + (r["wall_max"] - r["wall_min"]) * min(max((v - 20) / 15, 0), 1)
        seg = {
            "kind": "curve",
            "length": round(c.length, 1),  # 0.1 m: the straights' section spacing
            "radius": round(c.radius, 3),
            "direction": direction,
            "design_speed": round(v, 2),
            "clothoid_in": c.clothoid,
            "clothoid_out": c.clothoid,
        }
        if c.number in names:
            seg["name"] = names[c.number]
        if c.number == 1 and r["curve1_section"]:
            seg["section"] = dict(r["curve1_section"])
        else:
            seg["section"] = "parametric"
            seg["wall_height"] = round(wall, 2)
        segs.append(seg)
        direction = "right" if direction == "left" else "left"
    # the last straight takes the rounding of the others: the line ends where the table does
    last = finish_station + r["out_run"] - station0 - sum(sg["length"] for sg in segs)
    segs.append({"kind": "straight", "length": round(last, 1)})
    timing = []
    if n >= 6:  # thesis 5.1.1: the second split is at the entry of curve 6 (segment 11)
        s6 = station0 + sum(sg["length"] for sg in segs[:11])
        timing.append({"name": "split2", "station": round(s6, 6)})
    return segs, elev, timing


def _settings(rules: dict, file: str, knobs: dict) -> dict:
    """The [rules] table with defaults filled in and the knobs applied, validated."""
    for k in rules:
        if k not in RULE_KEYS:
            raise TrackSpecError(file, f"rules.{k}", f"one of the known keys {sorted(RULE_KEYS)}")
    r: dict = {k: kn.default for k, kn in KNOBS.items()}
    r.update(_FIXED)
    r.update({"data_radii": [], "alley": [6, 10], "names": {}, "curve1_section": None})
    r.update(check_knobs({k: v for k, v in rules.items() if k in KNOBS}, file, "rules"))
    for k, dflt in _FIXED.items():
        if k not in rules:
            continue
        v = rules[k]
        if isinstance(dflt, str):
            if v not in ("left", "right"):
                raise TrackSpecError(file, f"rules.{k}", "'left' or 'right'", v)
        elif k == "curves":
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TrackSpecError(file, f"rules.{k}", "an integer >= 1", v)
        elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise TrackSpecError(file, f"rules.{k}", "a number", v)
        elif v < 0 or (v == 0 and k not in ("finish_gradient",)):
            raise TrackSpecError(file, f"rules.{k}", "a number > 0", v)
        r[k] = v
    dr = rules.get("data_radii", [])
    if not (isinstance(dr, list) and len(dr) == 3 and all(_num(x) and x > 0 for x in dr)):
        raise TrackSpecError(file, "rules.data_radii", "three radii > 0 (curves 1-3), m", dr)
    r["data_radii"] = [float(x) for x in dr]
    al = rules.get("alley", [6, 10])
    if not (isinstance(al, list) and len(al) == 2 and all(isinstance(x, int) for x in al)):
        raise TrackSpecError(file, "rules.alley", "[first, last] curve numbers", al)
    r["alley"] = al
    nm = rules.get("names", {})
    if not isinstance(nm, dict) or not all(
        k.isdigit() and isinstance(v, str) and v for k, v in nm.items()
    ):
        raise TrackSpecError(file, "rules.names", "a table {curve number = name}", nm)
    r["names"] = nm
    if "curve1_section" in rules:
        r["curve1_section"] = rules["curve1_section"]
    r.update(check_knobs(knobs, file))
    r["_file"] = file
    return r


def _num(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _profile(knee, z_knee, r, s_data_end, s_exit, z_exit) -> tuple[list[list[float]], float]:
    """Elevation rows every 10 m after the data and the constant gradient of the middle part.

    The gradient (downhill +) is ``steep_gradient`` up to the knee, changes linearly over
    ``transition`` m centred on it to the constant g, which holds until ``transition`` m
    before the last curve's exit, changes linearly to ``finish_gradient`` there and holds to
    the end of the line. Changes spread over tens of metres keep the vertical curvature of
    the smoothed line small (a step in gradient at a segment junction would be a bump of
    several g). g is solved so that the exit of the last curve lies at ``z_exit``.
    """
    g0, gf, tr = r["steep_gradient"], r["finish_gradient"], r["transition"]
    a, b = knee - 0.5 * tr, knee + 0.5 * tr
    c, e = s_exit - tr, s_exit
    if not (s_data_end <= a and b < c):
        raise TrackSpecError(
            r["_file"], "rules.steep_shift", "a steep start ending between the data and the finish"
        )
    # drop from s_data_end to e = const + g * coef
    const = g0 * (a - s_data_end) + 0.5 * g0 * tr + 0.5 * gf * tr
    coef = 0.5 * tr + (c - b) + 0.5 * tr
    g = (z_knee + g0 * (knee - s_data_end) - z_exit - const) / coef
    # z_knee was taken at the steep gradient: recompute from the data end
    z_start = z_knee + g0 * (knee - s_data_end)
    breaks = np.array([s_data_end, a, b, c, e, e + 1e4])
    grads = np.array([g0, g0, g, g, gf, gf])
    s_end = s_exit + r["finish_straight"] + r["out_run"]
    st = np.unique(np.concatenate([np.arange(s_data_end + 10.0, s_end, 10.0), [s_end]]))
    fine = np.linspace(s_data_end, s_end, int((s_end - s_data_end) / 0.05) + 1)
    gf_fine = np.interp(fine, breaks, grads)
    z_fine = z_start - np.concatenate(
        [[0.0], np.cumsum(0.5 * (gf_fine[1:] + gf_fine[:-1]) * np.diff(fine))]
    )
    zs = np.interp(st, fine, z_fine)
    return [[round(float(s), 3), round(float(z), 4)] for s, z in zip(st, zs, strict=True)], float(g)


def _point_mass(
    elev: np.ndarray, curves: list[_Curve], straights: list[float], s0, s_start, r
) -> list[float]:
    """Design speeds (m/s) at the middle of each curve: a point mass from the start.

    m v dv/ds = m g sin(theta) - mu N - rho CdA v^2 / 2, N = m sqrt((g cos theta)^2 +
    (v^2 kappa)^2), with kappa = 1/R on the curve (clothoids: linear ramp) and theta the
    slope of the elevation table; explicit steps of 0.5 m on v^2 (stable at these sizes).
    """
    ds = 0.5
    bounds = []
    s = s0
    for k, c in enumerate(curves):
        s += straights[k]
        bounds.append((s, s + c.length, c))
        s += c.length
    end = s + straights[-1]
    grid = np.arange(s_start, end, ds)
    z = np.interp(grid, elev[:, 0], elev[:, 1])
    slope = np.arctan(-np.gradient(z, grid))
    kappa = np.zeros_like(grid)
    for a, b, c in bounds:
        f = np.clip(np.minimum(grid - a, b - grid) / c.clothoid, 0.0, 1.0)
        inside = (grid >= a) & (grid <= b)
        kappa[inside] = f[inside] / c.radius
    m, mu, k_d = r["mass"], r["mu"], 0.5 * r["air_density"] * r["cda"]
    # the step loop on Python floats (the same IEEE operations as on array elements, ~3x
    # faster than indexing numpy arrays element by element)
    sl, kap = slope.tolist(), kappa.tolist()
    v = [float(r["start_speed"] ** 2)]
    for i in range(len(grid) - 1):
        n = math.sqrt((G * math.cos(sl[i])) ** 2 + (v[i] * kap[i]) ** 2)
        acc = G * math.sin(sl[i]) - mu * n - k_d * v[i] / m
        v.append(max(v[i] + 2.0 * acc * ds, 1.0))
    v2 = np.array(v)
    out = []
    for a, b, _c in bounds:
        out.append(float(math.sqrt(np.interp(0.5 * (a + b), grid, v2))))
    return out


__all__ = ["KNOBS", "Knob", "RULE_KEYS", "check_knobs", "generate"]
