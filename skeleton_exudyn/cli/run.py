"""``skeleton run SCENE``: run a scene headless, write its run log, print the result."""

from __future__ import annotations

import argparse
import sys
from contextlib import nullcontext
from typing import Any

from skeleton_exudyn.cli.options import add_json_option, json_text, quiet
from skeleton_exudyn.core.errors import exit_code


def add_run_parser(sub) -> None:
    """Register the ``run`` subcommand."""
    p = sub.add_parser("run", help="run a scene headless and write its run log")
    p.add_argument(
        "scene", help="scene file (TOML) or a shipped scene's name (park_city_autopilot)"
    )
    p.add_argument("--backend", choices=["exudyn", "reference"], help="override the scene")
    p.add_argument("--duration", type=float, help="time limit, s (overrides the scene)")
    p.add_argument("--dt", type=float, help="step size, s (overrides the scene)")
    p.add_argument("--contact", choices=["compliant", "bilateral"], help="override the scene")
    p.add_argument("--out", help="run log path (.npz); default from the scene")
    add_json_option(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_coaching_options(p)
    add_telemetry_options(p)
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=cmd_run)


def add_telemetry_options(p) -> None:
    """``--telemetry udp://HOST:PORT | lsl://NAME`` and ``--telemetry-rate`` of run and play."""
    p.add_argument(
        "--telemetry",
        metavar="URL",
        help="live state out: udp://HOST:PORT (one JSON object per datagram; PlotJuggler's "
        "UDP JSON source, port 9870) or lsl://NAME",
    )
    p.add_argument(
        "--telemetry-rate", type=float, default=60.0, help="records per second at most (60)"
    )


def telemetry_from_args(args: argparse.Namespace):
    """The TelemetryOutlet of ``--telemetry`` (None without it)."""
    if not getattr(args, "telemetry", None):
        return None
    from skeleton_exudyn.ui.telemetry_out import TelemetryOutlet

    return TelemetryOutlet(args.telemetry, args.telemetry_rate)


def add_coaching_options(p) -> None:
    """Ghost and section-practice options of run and play."""
    p.add_argument(
        "--ghost",
        metavar="RUN.npz|best",
        help="compare with this run log (best: the fastest finished run in the history)",
    )
    p.add_argument(
        "--from",
        dest="point_from",
        metavar="POINT",
        help="practise a section: start at this timing point (C7 = 'C7 in') with the state "
        "the ghost, --from-log or the scene's autopilot run had there",
    )
    p.add_argument(
        "--to",
        dest="point_to",
        metavar="POINT",
        help="end the section at this timing point (C10 = 'C10 out'; default: the finish)",
    )
    p.add_argument(
        "--from-log", metavar="RUN.npz", help="take the section's start state from this log"
    )


def coaching_from_args(args: argparse.Namespace, scene: Any, track: Any, progress: bool):
    """The CoachingSetup of the --ghost, --from, --to and --from-log options."""
    from skeleton_exudyn.analysis.practice import coaching_setup
    from skeleton_exudyn.studies.reference_run import reference_log

    return coaching_setup(
        scene,
        track,
        ghost=args.ghost,
        point_from=args.point_from,
        point_to=args.point_to,
        from_log=args.from_log,
        reference=lambda: reference_log(scene, track, progress=progress),
    )


def cmd_run(args: argparse.Namespace) -> int:
    """``skeleton run SCENE [--backend] [--duration] [--dt] [--contact] [--out] [--json]``."""
    from skeleton_exudyn.analysis.practice import print_coaching, record_history
    from skeleton_exudyn.run.runlog import check_output
    from skeleton_exudyn.run.scene import load_scene
    from skeleton_exudyn.run.session import load_scene_track, run_scene

    scene = load_scene(args.scene).with_overrides(
        backend=args.backend, duration=args.duration, dt=args.dt, contact=args.contact
    )
    progress = not (args.quiet or args.json)
    force = getattr(args, "force", False)
    # the output is checked before the track is built: nothing runs that cannot be kept
    # (a default name is a new one, see run_scene)
    if args.out:
        check_output(args.out, force=force)
    from skeleton_exudyn.run.first_compile import KernelCompile, warm_kernels

    # a first run compiles on the second core while the track is built (None once cached)
    with KernelCompile.start(scene, progress=not quiet(args)) or nullcontext() as started:
        track = load_scene_track(scene, progress=progress)
        compile_time = warm_kernels(scene, track, progress=not quiet(args), started=started)
    setup = coaching_from_args(args, scene, track, progress)
    outlet = telemetry_from_args(args)
    observer = None
    if outlet is not None:
        from skeleton_exudyn.ui.telemetry_out import SessionTelemetry

        observer = SessionTelemetry(outlet, setup.ghost.arrays if setup.ghost else None)
    try:
        result = run_scene(
            setup.scene,
            out=args.out,
            progress=progress,
            track=track,
            force=force,
            observer=observer,
            **setup.session_options(),
        )
    finally:
        if outlet is not None:
            outlet.close()
    record_history(result, result["log"], setup.scene.inputs.mode, setup.section)
    result["compile_time"] = compile_time  # s, not in the realtime factors
    if args.json:
        print(json_text(result))
    else:
        print_result(result)
        print_coaching(result, sys.stdout)
    return exit_code(result["stop_reason"])


def print_result(r: dict[str, Any]) -> None:
    """The result of a run as a few lines on stdout (the progress bar is on stderr)."""
    out = sys.stdout
    steps = f"{r['steps']} step" + ("" if r["steps"] == 1 else "s")
    print(
        f"{r['scene']}: {r['stop_reason']} after {r['sim_time']:.2f} s simulated "
        f"({steps}, {r['wall_time']:.2f} s stepping, "
        f"realtime x{r['realtime_factor']:.1f}; whole loop {r['loop_wall_time']:.2f} s, "
        f"x{r['loop_realtime_factor']:.1f})",
        file=out,
    )
    print(f"  {r['stop_message']}", file=out)
    if r.get("compile_time"):
        print(
            f"  kernels compiled first in {r['compile_time']:.1f} s, alongside the track's "
            "loading (once after an install; not in the realtime factors)",
            file=out,
        )
    print(
        f"  top speed {3.6 * r['max_speed']:.1f} km/h, final station {r['final_s']:.1f} m, "
        f"mean Newton iterations {r['mean_iterations']:.2f}",
        file=out,
    )
    for name, t in r["splits"].items():
        print(f"  {name:>12s}  {t:8.3f} s", file=out)
    print(f"  log: {r['log']}", file=out)
