"""``skeleton track build|info|export|import|example``: argument parsing (light to import)
and dispatch."""

from __future__ import annotations

import argparse

from track_builder.commands import cmd_build, cmd_export, cmd_info
from track_builder.files import count_arg
from track_builder.importers.commands import cmd_example, cmd_import


def seed_arg(text: str) -> int:
    """An argparse ``type=`` for a noise seed: a whole number >= 0, exactly as written (NumPy's
    refusal of ``-1`` named no option)."""
    try:
        seed = int(text)
    except ValueError:
        seed = -1
    if seed < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}")
    return seed


def add_track_parser(sub) -> None:
    """Register the ``track`` subcommand group on an argparse subparsers object."""
    p = sub.add_parser("track", help="build, inspect and export tracks")
    tsub = p.add_subparsers(dest="track_command", required=True)
    b = tsub.add_parser("build", help="build (or load from cache) a track")
    b.add_argument("track", help="shipped track name or path to a track spec (TOML)")
    b.add_argument("--export", help="write the mesh to FILE (.stl .obj .ply .glb)")
    b.add_argument("--preview", help="write a preview PNG")
    b.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    b.add_argument("--no-cache", action="store_true", help="rebuild even if cached")
    b.add_argument("--force", action="store_true", help="replace existing --export/--preview")
    b.set_defaults(func=cmd_build)
    i = tsub.add_parser("info", help="print what a track spec holds")
    i.add_argument("track", help="shipped track name or path to a track spec (TOML)")
    i.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    i.set_defaults(func=cmd_info)
    e = tsub.add_parser("export", help="export the mesh to a file")
    e.add_argument("track", help="shipped track name or path to a track spec (TOML)")
    e.add_argument("file", help="mesh file to write (.stl .obj .ply .glb)")
    e.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    e.add_argument("--force", action="store_true", help="replace an existing file")
    e.set_defaults(func=cmd_export)
    m = tsub.add_parser("import", help="fit a track spec to an alignment CSV or a point cloud")
    m.add_argument(
        "kind",
        choices=("alignment", "cloud", "descents"),
        help="what the input is: a surveyed alignment CSV, a point cloud or recorded descents",
    )
    m.add_argument(
        "input",
        nargs="+",
        help="alignment CSV, point cloud (.ply .las .laz .xyz), or descent CSVs (IMU records)",
    )
    m.add_argument("--timing", help="descents: the timing CSV (descent,point,station,time)")
    m.add_argument(
        "--start-elevation", type=float, help="descents: known elevation at the first timing point"
    )
    m.add_argument(
        "--finish-elevation", type=float, help="descents: known elevation at the last timing point"
    )
    m.add_argument(
        "--length",
        type=float,
        help="descents: known length from the first to the last timing point",
    )
    m.add_argument("--out", required=True, help="track spec (TOML) to write")
    m.add_argument("--name", help="track name (default: the spec file's stem)")
    m.add_argument("--start", type=float, help="start station, m (default 35 when on the line)")
    m.add_argument("--finish", type=float, help="finish station, m (default: the line's end)")
    m.add_argument("--preview", help="write a PNG of the fit over the data")
    m.add_argument("--force", action="store_true", help="replace an existing --out/--preview")
    m.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    m.set_defaults(func=cmd_import)
    x = tsub.add_parser("example", help="write example data sampled from a shipped track")
    x.add_argument("track", help="shipped track name or spec path (the truth)")
    x.add_argument(
        "kind",
        choices=("alignment", "cloud", "descents"),
        help="which kind of data to sample (descents: simulated runs with a BMI088 IMU)",
    )
    x.add_argument(
        "--descents",
        type=count_arg(1, 100),
        default=3,
        help="descents: how many, 1-100 (default 3)",
    )
    x.add_argument("--out", required=True, help="folder for the data")
    x.add_argument(
        "--points",
        type=count_arg(1000, 100_000_000),
        default=2_000_000,
        help="cloud points, 1e3-1e8 (default 2e6; an import needs 1000)",
    )
    x.add_argument(
        "--format",
        choices=("ply", "las", "laz", "xyz"),
        default="ply",
        help="point-cloud file format (default ply)",
    )
    x.add_argument(
        "--seed", type=seed_arg, default=0, help="seed of the sampling noise (default 0)"
    )
    x.add_argument("--force", action="store_true", help="replace an existing data file")
    x.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    x.set_defaults(func=cmd_example)
