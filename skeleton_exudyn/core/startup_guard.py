"""The ``skeleton`` process's stop signals from the package's first line (before any import
of weight): :func:`guard_if_command_line` is called by ``skeleton_exudyn/__init__.py`` and
guards the signals only when this process is the ``skeleton`` command, never in a program
that imports the package. Standard library only, so it costs nothing; the command line's own
guard around the command is :mod:`skeleton_exudyn.cli.startup`."""

from __future__ import annotations

import os
import signal
import sys

EXIT_INTERRUPTED = 130
_MODULE = "skeleton_exudyn.cli"
_GUARDED = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


def _stop_now(signum: int, frame: object) -> None:
    try:
        name = signal.Signals(signum).name
    except ValueError:
        name = f"signal {signum}"
    try:
        sys.stderr.write(f"\nskeleton: interrupted ({name})\n")
        sys.stderr.flush()
    finally:
        os._exit(EXIT_INTERRUPTED)


def guard() -> None:
    """Every stop signal ends the process with one line and exit code 130 (see above)."""
    for s in _GUARDED:
        signal.signal(s, _stop_now)


def is_command_line() -> bool:
    """True if this process is the ``skeleton`` command (the console script, or ``python -m
    skeleton_exudyn.cli`` while its module is being located), not a program that imports
    the package."""
    argv0 = sys.argv[0] if sys.argv else ""
    if argv0 == "-m":  # what Python sets while it locates the -m module
        orig = list(getattr(sys, "orig_argv", ()))
        return "-m" in orig and orig[orig.index("-m") + 1 : orig.index("-m") + 2] == [_MODULE]
    return os.path.basename(argv0).removesuffix(".exe") == "skeleton"


def guard_if_command_line() -> None:
    """:func:`guard`, in the ``skeleton`` command only: called by the package's first line,
    so the window in which a stop signal still kills the process unguarded is the
    interpreter's own start (see the module's docstring)."""
    if is_command_line():
        guard()
