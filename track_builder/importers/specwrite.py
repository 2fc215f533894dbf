"""Writing an imported track as an ordinary spec TOML (with a ``[source]`` table).

The spec text is parsed back with :func:`track_builder.layout.parse_checked_spec` (every
check of a hand-written spec applies) before anything is written, then written whole through
:func:`track_builder.files.write_atomic` (the one ``--force`` rule): a refused import
leaves nothing behind.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path

from ..errors import TrackSpecError
from ..files import loads_toml, make_folder, write_atomic
from ..layout import parse_checked_spec
from ..spec import TrackSpec
from .linefit import PlanFit


def _val(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, numbers.Real):
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"non-finite value {v} in a spec")
        return repr(round(v, 6))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_val(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def toml_text(spec: dict, header: str = "") -> str:
    """TOML text of a spec dict: [track], [[segment]], [elevation], [[timing]], [source]."""
    out = [f"# {ln}" if ln else "#" for ln in header.splitlines()]
    out.append("")
    out.append("[track]")
    out += [f"{k} = {_val(v)}" for k, v in spec["track"].items()]
    for seg in spec["segment"]:
        out += ["", "[[segment]]"] + [f"{k} = {_val(v)}" for k, v in seg.items()]
    out += ["", "[elevation]", "table = ["]
    out += [f"  [{_val(float(a))}, {_val(float(b))}]," for a, b in spec["elevation"]["table"]]
    out.append("]")
    for t in spec.get("timing", []):
        out += ["", "[[timing]]"] + [f"{k} = {_val(v)}" for k, v in t.items()]
    src = spec.get("source")
    if src:
        out += ["", "[source]"]
        out += [f"{k} = {_val(v)}" for k, v in src.items() if not isinstance(v, list)]
        for k, v in src.items():
            if isinstance(v, list):
                out.append(f"{k} = [")
                out += [f"  {_val(x)}," for x in v]
                out.append("]")
    return "\n".join(out) + "\n"


def spec_dict(
    name: str,
    plan: PlanFit,
    table: tuple,
    curves: list[dict],
    *,
    start: float | None = None,
    finish: float | None = None,
    source: dict | None = None,
    sections: list[object] | None = None,
) -> dict:
    """The spec dict of a fitted line: plan segments, elevation table, per-curve design
    speed and wall height (``curves``), optional section per curve (``sections``: a table
    ``{csv = ...}`` or None for parametric)."""
    s0 = plan.station0
    segs: list[dict] = []
    for k, c in enumerate(plan.curves):
        segs.append({"kind": "straight", "length": round(plan.straights[k], 4)})
        cin, arc, cout = (round(v, 4) for v in (c.clothoid_in, c.arc, c.clothoid_out))
        seg = {
            "kind": "curve",
            "length": round(cin + arc + cout, 4),
            "radius": round(1.0 / abs(c.kappa), 4),
            "direction": "left" if c.kappa > 0 else "right",
            "clothoid_in": cin,
            "clothoid_out": cout,
            "design_speed": round(curves[k]["design_speed"], 3),
        }
        sec = sections[k] if sections else None
        if sec is None:
            seg["section"] = "parametric"
            seg["wall_height"] = round(curves[k]["wall_height"], 3)
        else:
            seg["section"] = sec
        segs.append(seg)
    segs.append({"kind": "straight", "length": round(plan.straights[-1], 4)})
    end = s0 + sum(g["length"] for g in segs)
    if start is None:
        start = 35.0 if s0 <= 35.0 < end - 10.0 else s0
    track = {
        "name": name,
        "station0": s0,
        "start_station": start,
        "finish_station": end if finish is None else finish,
        "heading0": math.degrees(plan.heading0),
        "origin": [plan.origin[0], plan.origin[1]],
    }
    st, zt = table
    # the table must cover the line after rounding of the lengths
    st = [float(v) for v in st]
    st[0] = min(st[0], s0) - 1.0e-3
    st[-1] = max(st[-1], s0 + sum(g["length"] for g in segs)) + 1.0e-3
    return {
        "track": track,
        "segment": segs,
        "elevation": {"table": [[a, float(b)] for a, b in zip(st, zt, strict=True)]},
        "source": source or {},
    }


def write_spec(spec: dict, out: str | Path, header: str = "", *, force: bool = False) -> TrackSpec:
    """Write the spec TOML to ``out`` once its text parses as a track spec; returns it. An
    existing ``out`` is refused (OutputExistsError naming it) unless ``force``."""
    out = Path(out)
    text, parsed = checked_text(spec, out, header)
    make_folder(out.parent)
    write_atomic(out, text, force=force, what="track spec")
    return parsed


def checked_text(spec: dict, out: str | Path, header: str = "") -> tuple[str, TrackSpec]:
    """The spec's TOML text and the spec it parses to (every check of a hand-written spec,
    as if read from ``out``); nothing is written."""
    out = Path(out)
    text = toml_text(spec, header)
    data = loads_toml(text, out.name, TrackSpecError)
    return text, parse_checked_spec(data, out.name, base_dir=out.parent)
