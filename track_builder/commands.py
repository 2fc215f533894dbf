"""``skeleton track build|info|export``: the command implementations.

Every command prints human text to stderr; with ``--json`` exactly one JSON object goes to
stdout. Errors (bad spec, unknown track) are raised and turned into exit code 2 by the CLI.
The geometry modules are imported inside the commands, so that the parser starts fast.
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _emit(args: argparse.Namespace, data: dict, lines: list[str]) -> None:
    if getattr(args, "json", False):
        print(json.dumps(data))
    else:
        print("\n".join(lines), file=sys.stderr)


def _fmt_summary(d: dict) -> list[str]:
    out = [
        f"track {d['name']}: {d['length']:.1f} m, drop {d['drop']:.1f} m, "
        f"{d['segments']} segments, {len(d['curves'])} curves, {d['sections']} sections, "
        f"{d['triangles']} triangles",
        f"  start {d['start_station']:.1f} m, finish {d['finish_station']:.1f} m; "
        f"max roll rate asked {d['max_roll_rate']:.2f} rad/s at s = "
        f"{d['max_roll_rate_station']:.1f} m",
        "  curve               dir    R m  turn deg  entry     arc start  arc end   exit    "
        " v_d m/s  roll rate rad/s",
    ]
    for c in d["curves"]:
        label = f"C{c['number']}" + (f" {c['name']}" if c["name"] else "")
        out.append(
            f"  {label:<19} {c['direction']:<5} {c['radius']:5.1f} {c['turn_deg']:7.0f}"
            f"  {c['s_entry']:8.1f} {c['s_arc_start']:9.1f} {c['s_arc_end']:9.1f} "
            f"{c['s_exit']:8.1f} {c['design_speed']:7.1f} {c['max_roll_rate']:8.2f}"
        )
    return out


def cmd_build(args: argparse.Namespace) -> int:
    """Build (or load from cache) a track; optional mesh export and preview PNG."""
    from track_builder.files import check_target
    from track_builder.track import load_track

    force = getattr(args, "force", False)
    for out in (args.export, args.preview):  # refused before the build, not after it
        if out:
            check_target(out, force=force)
    track = load_track(args.track, use_cache=not args.no_cache, progress=True)
    d = track.summary()
    lines = _fmt_summary(d) + [
        f"  built in {track.build_seconds:.2f} s"
        + (f", cache {track.cache_path}" if track.cache_path else "")
    ]
    if args.export:
        t0 = time.perf_counter()
        path = track.mesh.export(args.export, force=force)
        d["export"] = {
            "file": str(path),
            "triangles": int(track.mesh.n_triangles),
            "seconds": time.perf_counter() - t0,
        }
        d["triangles"] = int(track.mesh.n_triangles)
        lines.append(f"  mesh {track.mesh.n_triangles} triangles -> {path}")
    if args.preview:
        from track_builder.preview import write_preview

        d["preview"] = str(write_preview(track, args.preview, force=force))
        lines.append(f"  preview -> {d['preview']}")
    _emit(args, d, lines)
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    """Describe a track spec from its profile line (no sections, no mesh built)."""
    from track_builder.layout import load_checked_spec
    from track_builder.track import describe, resolve_track_path

    spec = load_checked_spec(resolve_track_path(args.track))
    d = describe(spec)
    _emit(args, d, _fmt_summary(d))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    """Build (or load) a track and write its triangle mesh to a file (.stl .obj .ply .glb)."""
    from track_builder.files import check_target
    from track_builder.track import load_track

    force = getattr(args, "force", False)
    check_target(args.file, force=force)
    track = load_track(args.track, progress=True)
    t0 = time.perf_counter()
    path = track.mesh.export(args.file, force=force)
    d = {
        "name": track.name,
        "file": str(path),
        "triangles": int(track.mesh.n_triangles),
        "sections": track.n_sections,
        "seconds": time.perf_counter() - t0,
    }
    _emit(args, d, [f"track {track.name}: {d['triangles']} triangles -> {path}"])
    return 0
