"""``skeleton compare SCENE | RUN_A.npz RUN_B.npz``: both backends on a scene, or two logs."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from skeleton_exudyn.cli.options import add_json_option, add_quiet_option, json_text, quiet


def add_compare_parser(sub) -> None:
    """Register the ``compare`` subcommand."""
    p = sub.add_parser("compare", help="run a scene on both backends, or compare two logs")
    p.add_argument("inputs", nargs="+", help="SCENE, or RUN_A.npz RUN_B.npz")
    p.add_argument("--out", help="output folder")
    p.add_argument("--duration", type=float, help="time limit of both runs, s (scene inputs)")
    p.add_argument("--dt", type=float, help="step size of both runs, s (scene inputs)")
    add_json_option(p)
    p.add_argument("--force", action="store_true", help="write into an existing --out folder")
    add_quiet_option(p)
    p.set_defaults(func=cmd_compare)


def cmd_compare(args: argparse.Namespace) -> int:
    """``skeleton compare SCENE | RUN_A.npz RUN_B.npz [--out DIR] [--duration] [--dt] [--json]``."""
    from skeleton_exudyn.analysis.compare import compare_backends, compare_files
    from skeleton_exudyn.studies.backends import run_backends

    inputs = list(args.inputs)
    if len(inputs) == 2 and all(str(p).endswith(".npz") for p in inputs):
        if args.duration is not None or args.dt is not None:
            raise ValueError("--duration and --dt apply to a scene, not to two run logs")
        result = compare_files(inputs[0], inputs[1], args.out, force=getattr(args, "force", False))
    elif len(inputs) == 1 and not str(inputs[0]).endswith(".npz"):
        runs = run_backends(
            inputs[0],
            args.out,
            duration=args.duration,
            dt=args.dt,
            progress=not quiet(args),
            force=getattr(args, "force", False),
        )
        result = compare_backends(runs)
    else:
        raise ValueError(
            "compare takes one scene file (SCENE.toml) or two run logs "
            f"(RUN_A.npz RUN_B.npz), got {' '.join(map(str, inputs))}"
        )
    if args.json:
        print(json_text(result))
    else:
        print_comparison(result)
    return 0


def print_comparison(c: dict[str, Any], file=None) -> None:
    """Side-by-side text of a comparison (stdout by default)."""
    out = file or sys.stdout
    a, b = c["a"], c["b"]
    for path in c.get("incomplete", []):
        print(f"note: {path}: incomplete run log (the run was killed: no result)", file=out)
    w = max(len(a["label"]), len(b["label"]), 10)
    row = f"{{:<24s}} {{:>{w}}} {{:>{w}}}"
    print(row.format("", a["label"], b["label"]), file=out)

    def fmt(v, spec=".3f"):
        return "-" if v is None else format(v, spec)

    for name, key, spec in (
        ("stop", "stop_reason", "s"),
        ("final t [s]", "final_t", ".3f"),
        ("final s [m]", "final_s", ".2f"),
        ("final speed [m/s]", "final_speed", ".4f"),
        ("step cost mean [us]", "step_us_mean", ".0f"),
        ("step cost max [us]", "step_us_max", ".0f"),
        ("realtime factor", "realtime_factor", ".1f"),
        ("slow steps (> dt)", "slow_steps", "d"),
        ("Newton iterations mean", "iterations_mean", ".2f"),
        ("Newton iterations max", "iterations_max", "d"),
    ):
        print(row.format(name, fmt(a.get(key), spec), fmt(b.get(key), spec)), file=out)
    t0, t1 = c["common_time"]
    print(
        f"\ndifferences B - A over t = {t0:.2f} .. {t1:.2f} s ({c['samples']} samples):", file=out
    )
    print(f"{'':<24s} {'max':>12s} {'rms':>12s} {'at end':>12s}", file=out)
    for name, s in c["differences"].items():
        print(f"{name:<24s} {s['max']:12.4g} {s['rms']:12.4g} {s['end']:12.4g}", file=out)
    if c["split_differences"]:
        print("\nsplit differences B - A [s]:", file=out)
        for name, d in c["split_differences"].items():
            print(f"  {name:>12s}  {d:+.5f}", file=out)
    ed = c.get("energy_difference")
    if ed:
        print("\nenergy taken, B - A [J] (whole runs):", file=out)
        for name, d in ed["channels"].items():
            print(f"  {name:>16s}  {d:+10.1f}", file=out)
        top = ed["largest_in_section"]
        msg = f"  most different: {ed['largest_channel']} over the run"
        if top is not None:
            msg += f"; {top['channel']} in {top['section']} ({top['difference']:+.1f} J)"
        print(msg, file=out)
    for p in c.get("plots", []):
        print(f"plot: {p}", file=out)
