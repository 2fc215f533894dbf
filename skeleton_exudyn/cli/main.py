"""The ``skeleton`` command line.

Every subcommand that produces a result accepts ``--json`` and then prints exactly one JSON
object on stdout; human-readable text goes to stderr. Each subcommand lives in its own
module of this package (parser and handler); heavy modules (exudyn, pygame, matplotlib) are
imported inside the handler that needs them, so the command starts fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from skeleton_exudyn.cli.band import add_parser as add_band_parser
from skeleton_exudyn.cli.bench import add_bench_parser
from skeleton_exudyn.cli.cache import add_cache_parser
from skeleton_exudyn.cli.calibrate import add_parser as add_calibrate_parser
from skeleton_exudyn.cli.compare import add_compare_parser
from skeleton_exudyn.cli.errors import run_command
from skeleton_exudyn.cli.export import add_export_parser
from skeleton_exudyn.cli.optimize import add_parser as add_optimize_parser
from skeleton_exudyn.cli.params import add_params_parser
from skeleton_exudyn.cli.play import add_play_parser, add_replay_parser
from skeleton_exudyn.cli.report import add_report_parser
from skeleton_exudyn.cli.run import add_run_parser
from skeleton_exudyn.cli.runs import add_runs_parser
from skeleton_exudyn.cli.sensors import add_parser as add_sensors_parser
from skeleton_exudyn.cli.sweep import add_parsers as add_sweep_parsers
from track_builder.cli import add_track_parser
from track_builder.importers.commands import register_example

# the subcommands in the order of ``skeleton --help``
SUBCOMMANDS = (
    add_track_parser,
    add_run_parser,
    add_play_parser,
    add_replay_parser,
    add_report_parser,
    add_export_parser,
    add_compare_parser,
    add_bench_parser,
    add_runs_parser,
    add_sweep_parsers,
    add_calibrate_parser,
    add_band_parser,
    add_optimize_parser,
    add_params_parser,
    add_sensors_parser,
    add_cache_parser,
)


def _example_descents(args, spec):  # the simulator's example data (track example descents)
    from skeleton_exudyn.studies.descent_imu import make_example

    return make_example(args, spec)


register_example("descents", _example_descents)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser of ``skeleton``."""
    from skeleton_exudyn import __version__

    # the docstring's first line, without its reST markup
    description = __doc__.splitlines()[0].replace("``", "")
    parser = argparse.ArgumentParser(prog="skeleton", description=description)
    parser.add_argument("--version", action="version", version=f"skeleton {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: parse, dispatch; expected errors become one line and exit code 2."""
    args = build_parser().parse_args(argv)
    return run_command(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
