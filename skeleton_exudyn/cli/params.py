"""``skeleton params [SCENE] [--json]``: every parameter with its value, unit, range, source.

Without a scene: the product's defaults (the air at sea level, z = 0). With one: the values
the scene resolves to (presets, its fields, the air at its track's start elevation).
"""

from __future__ import annotations

import sys
from typing import Any

from skeleton_exudyn.cli.options import add_json_option, json_text
from skeleton_exudyn.core.environment import Environment
from skeleton_exudyn.core.params import ATHLETE_PRESETS, SledParams
from skeleton_exudyn.core.provenance import PROVENANCE, derived_quantities, parameter_table


def params_report(scene_path: str | None) -> dict[str, Any]:
    """The table for a scene file (or the defaults) as one JSON-able object."""
    if scene_path is None:
        params, env, z0, athlete, set_by = SledParams(), Environment(), None, None, {}
        solver = None  # the defaults
        head: dict[str, Any] = {"scene": None, "track": None, "start_elevation": None}
    else:
        from skeleton_exudyn.run.scene import load_scene

        scene = load_scene(scene_path)
        params, env, z0, athlete = (
            scene.params,
            scene.environment,
            scene.start_elevation,
            scene.athlete,
        )
        solver = scene.solver
        set_by = _set_by(scene.raw, athlete)
        head = {"scene": str(scene.path), "track": scene.track, "start_elevation": z0}
    table = parameter_table(
        params,
        environment=env,
        start_elevation=z0,
        solver=solver,
        athlete=athlete,
        set_by=set_by,
    )
    return dict(head, parameters=table, derived=derived_quantities(params, drop=104.0))


def _set_by(raw: dict[str, Any], athlete: str | None) -> dict[str, str]:
    out: dict[str, str] = {}
    sled = raw.get("sled", {})
    if sled.get("preset") == "thesis":
        for name in SledParams.field_names():
            out[f"sled.{name}"] = "thesis preset"
        out["environment.air_density"] = "thesis preset"
    if athlete:
        out["athlete.preset"] = "scene"
        for name in ATHLETE_PRESETS[athlete]:
            out[f"sled.{name}"] = "athlete preset"
    for table in ("sled", "environment", "solver"):
        for key in raw.get(table, {}):
            if key != "preset":
                out[f"{table}.{key}"] = "scene"
    ranges = {p.name: p.range for p in PROVENANCE}
    for name, text in raw.get("calibrated", {}).items():
        rng = ranges.get(name)
        src = f"[{rng[0]:g}, {rng[1]:g}]" if rng else "none"
        out[name] = f"calibrated to {text}, source range {src}"
    return out


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def format_table(report: dict[str, Any]) -> str:
    """The human table: name, value, unit, range, where set; sources below."""
    rows = report["parameters"]
    lines = []
    if report["scene"]:
        lines.append(
            f"scene {report['scene']} (track {report['track']}, start elevation "
            f"{_fmt(report['start_elevation'])} m)"
        )
    else:
        lines.append("product defaults (air at z = 0 m; give a scene for its track's air)")
    lines.append(f"{'name':26s} {'value':>12s} {'unit':9s} {'range':19s} set")
    for r in rows:
        rng = "-" if r["range"] is None else f"[{_fmt(r['range'][0])}, {_fmt(r['range'][1])}]"
        lines.append(f"{r['name']:26s} {_fmt(r['value']):>12s} {r['unit']:9s} {rng:19s} {r['set']}")
    d = report["derived"]
    lines.append(
        f"derived: C_D A {d['drag_area']:.4f} m^2 (sourced {d['sourced_drag_area']:.4f}), "
        f"air scale height {d['air_scale_height']:.0f} m, I = ({d['ixx']:.2f}, {d['iyy']:.2f}, "
        f"{d['izz']:.2f}) kg m^2, I_alpha {d['i_alpha']:.2f} kg m^2"
    )
    lines.append("")
    lines.append("sources:")
    for r in rows:
        lines.append(f"  {r['name']}: {r['source']}")
        if r["tuned"]:
            lines.append(f"      tuned: {r['tuned']}")
    return "\n".join(lines)


def add_params_parser(sub) -> None:
    """Register the ``params`` subcommand."""
    p = sub.add_parser("params", help="every parameter with its value, unit, range and source")
    p.add_argument("scene", nargs="?", help="scene file (TOML); default: the product's defaults")
    add_json_option(p)
    p.set_defaults(func=cmd_params)


def cmd_params(args) -> int:
    """Print the parameter table (one JSON object with --json)."""
    report = params_report(args.scene)
    if args.json:
        print(json_text(report))
    else:
        sys.stdout.write(format_table(report) + "\n")
    return 0
