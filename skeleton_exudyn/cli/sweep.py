"""``skeleton sweep`` and ``skeleton sweep-report``: batches of runs on Dask and their report."""

from __future__ import annotations

import argparse
import sys

from skeleton_exudyn.cli.options import (
    add_json_option,
    add_runner_options,
    json_text,
    runner_options,
)


def add_parsers(sub) -> None:
    """Register ``sweep`` and ``sweep-report`` on the ``skeleton`` subparsers."""
    p = sub.add_parser("sweep", help="run a parameter sweep (many runs) on Dask")
    p.add_argument("sweep", help="sweep file (TOML)")
    add_runner_options(p)
    p.add_argument("--out", help="output folder (default: sweeps/<name>/)")
    add_json_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    r = sub.add_parser("sweep-report", help="figures and sensitivities of a sweep's results")
    r.add_argument("folder", help="a sweep's output folder (results.parquet, sweep.json)")
    r.add_argument("--out", help="figure folder (default: <folder>/report)")
    add_json_option(r, "print the summary as one JSON object")
    r.add_argument("--force", action="store_true", help="write into an existing --out folder")
    r.set_defaults(func=cmd_sweep_report)


def cmd_sweep(args: argparse.Namespace) -> int:
    """Run the sweep; 0 when every run has its row, 130 when interrupted (rows kept)."""
    from skeleton_exudyn.studies.sweep import run_sweep
    from skeleton_exudyn.studies.sweep_file import SweepError, load_sweep

    runner = runner_options(args, SweepError)
    spec = load_sweep(args.sweep)
    df = run_sweep(
        spec,
        **runner,
        out=args.out,
        progress=not (args.quiet or args.json),
    )
    a = df.attrs
    summary = {k: a[k] for k in ("runs", "done", "failed", "skipped", "wall_time", "out")}
    if args.json:
        print(json_text(summary))
    else:
        print(
            f"{spec.name}: {a['runs']} runs, {a['done']} done ({a['failed']} failed), "
            f"{a['skipped']} already there, {a['wall_time']:.1f} s; results in {a['out']}"
        )
    if a["interrupted"]:
        print(
            "skeleton: sweep interrupted; finished rows kept, run it again to resume",
            file=sys.stderr,
        )
        return 130
    return 0


def cmd_sweep_report(args: argparse.Namespace) -> int:
    """Write the sweep report's PNG files and summary.json."""
    from skeleton_exudyn.analysis.sweep_report import format_summary, sweep_report

    summary = sweep_report(args.folder, out=args.out, force=getattr(args, "force", False))
    if args.json:
        print(json_text(summary))
    else:
        print(format_summary(summary))
        print(f"sweep report written to {summary['out']}")
    return 0
