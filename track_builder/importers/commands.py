"""``skeleton track import|example``: the command implementations (see track_builder.cli).

The result to stdout (human text, or with ``--json`` one JSON object); progress on stderr.
Bad data raises TrackSpecError (file and row/field), which the CLI turns into exit code 2.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path

from ..errors import TrackSpecError


def _emit(args: argparse.Namespace, data: dict, lines: list[str]) -> None:
    if getattr(args, "json", False):
        print(json.dumps(data))
    else:
        print("\n".join(lines))


def _peak_mb() -> float:
    """Peak resident memory of this process so far, MB (Linux ru_maxrss is in kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cmd_import(args: argparse.Namespace) -> int:
    """Fit a track spec to an alignment CSV or a point cloud and write it to --out."""
    t0 = time.perf_counter()
    if args.kind == "descents":
        return _import_descents(args, t0)
    if len(args.input) != 1:
        raise TrackSpecError(
            "(command line)", "INPUT", f"one {args.kind} file", f"{len(args.input)} files"
        )
    from ..files import check_target

    force = getattr(args, "force", False)
    # the one --force rule, before the fit: an existing --out/--preview refused (exit 2)
    check_target(args.out, force=force, what="track spec")
    if args.preview:
        check_target(args.preview, force=force, what="preview")
    kw = {"name": args.name, "start": args.start, "finish": args.finish, "force": force}
    if args.kind == "alignment":
        from . import import_alignment

        rep = import_alignment(args.input[0], args.out, preview=args.preview, **kw)
    else:
        from .cloud import import_cloud

        rep = import_cloud(args.input[0], args.out, preview=args.preview, **kw)
    rep["seconds"] = time.perf_counter() - t0
    rep["peak_memory_mb"] = _peak_mb()
    lines = [
        f"imported {args.kind} {args.input[0]} -> {args.out}: {rep['length']:.1f} m, "
        f"{rep['curves']} curve{'' if rep['curves'] == 1 else 's'} from {rep['points']} points "
        f"in {rep['seconds']:.1f} s "
        f"(peak memory {rep['peak_memory_mb']:.0f} MB)",
        f"  plan residual {rep['plan_residual_rms'] * 100:.1f} cm RMS "
        f"(max {rep['plan_residual_max'] * 100:.1f}), elevation "
        f"{rep['elevation_residual_rms'] * 100:.1f} cm RMS "
        f"(max {rep['elevation_residual_max'] * 100:.1f})",
    ]
    if "surface_residual_rms" in rep:
        lines.append(
            f"  surface residual {rep['surface_residual_rms'] * 100:.1f} cm RMS over "
            f"{rep['surface_points']} points ({rep['surface_outliers']} beyond 10 cm left out)"
        )
    if rep.get("preview"):
        lines.append(f"  preview -> {rep['preview']}")
    lines.append(f"  build it: skeleton track build {args.out} --export mesh.ply")
    _emit(args, rep, lines)
    return 0


def _import_descents(args: argparse.Namespace, t0: float) -> int:
    from ..files import check_target
    from . import import_descents

    if not getattr(args, "timing", None):
        raise TrackSpecError("(command line)", "--timing", "the timing CSV of the descents")
    force = getattr(args, "force", False)
    out = Path(args.out)
    check_target(out, force=force, what="track spec")
    check_target(out.with_name(out.stem + "_estimates.csv"), force=force, what="estimates")
    if args.preview:
        check_target(args.preview, force=force, what="preview")
    rep = import_descents(
        args.input,
        out,
        timing=args.timing,
        name=args.name,
        start=args.start,
        finish=args.finish,
        start_elevation=args.start_elevation,
        finish_elevation=args.finish_elevation,
        length=args.length,
        preview=args.preview,
        force=force,
    )
    rep["seconds"] = time.perf_counter() - t0
    rep["peak_memory_mb"] = _peak_mb()
    lines = [
        f"imported {rep['descents']} descents -> {args.out}: {rep['length']:.1f} m, "
        f"{rep['curves']} curves in {rep['seconds']:.1f} s "
        f"(peak memory {rep['peak_memory_mb']:.0f} MB)",
        f"  fused line: plan sigma {rep['plan_sigma_rms'] * 100:.0f} cm RMS, elevation sigma "
        f"{rep['elevation_sigma_rms'] * 100:.0f} cm RMS, speed sigma "
        f"{rep['speed_sigma_rms']:.2f} m/s RMS; fit residual plan "
        f"{rep['plan_residual_rms'] * 100:.1f} cm RMS",
        f"  estimates along the track -> {rep['estimates']}",
    ]
    if rep.get("preview"):
        lines.append(f"  preview -> {rep['preview']}")
    lines.append(f"  build it: skeleton track build {args.out} --export mesh.ply")
    _emit(args, rep, lines)
    return 0


# makers of example data that need more than the track builder (``descents``: simulated
# runs), registered by the package that has them: kind -> function(args, spec) -> dict
EXAMPLE_MAKERS: dict = {}


def register_example(kind: str, maker) -> None:
    """Register the maker of ``skeleton track example TRACK kind`` data."""
    EXAMPLE_MAKERS[kind] = maker


def cmd_example(args: argparse.Namespace) -> int:
    """Write example data sampled from a shipped track (with noise) and say how to import it."""
    from ..centerline import CenterLine
    from ..files import check_target
    from ..spec import load_spec
    from ..track import resolve_track_path
    from .truth import ALIGNMENT_NOISE, sample_alignment

    spec = load_spec(resolve_track_path(args.track))
    out = Path(args.out)
    name = spec.name
    force = getattr(args, "force", False)
    if args.kind == "descents":
        maker = EXAMPLE_MAKERS.get("descents")
        if maker is None:
            raise TrackSpecError(
                "(command line)", "kind", "alignment or cloud (descents need the simulator)"
            )
        d = maker(args, spec)
        _emit(
            args, d, [f"descents of {name} ({d['imu']}) -> {args.out}", f"  import: {d['command']}"]
        )
        return 0
    if args.kind == "alignment":
        path = out / f"{name}_alignment.csv"
        check_target(path, force=force, what="alignment CSV")
        data = sample_alignment(CenterLine(spec), path, seed=args.seed, force=force)
        noise = ALIGNMENT_NOISE
    else:
        from ..track import load_track
        from .cloudtruth import CLOUD_NOISE, sample_cloud

        path = out / f"{name}_cloud.{args.format}"
        check_target(path, force=force, what="point cloud")  # before the track is built
        track = load_track(args.track, progress=True)
        data = sample_cloud(track, path, args.points, args.seed, force=force)
        noise = CLOUD_NOISE
    spec_out = out / f"{name}_from_{args.kind}.toml"
    cmd = (
        f"skeleton track import {args.kind} {data} --out {spec_out} "
        f"--finish {spec.finish_station:g} --preview {out / (spec_out.stem + '.png')}"
    )
    d = {"track": name, "kind": args.kind, "data": str(data), "noise": noise, "command": cmd}
    said = ", ".join(f"{k}={v}" for k, v in noise.items())
    _emit(args, d, [f"{args.kind} of {name} (noise: {said}) -> {data}", f"  import: {cmd}"])
    return 0
