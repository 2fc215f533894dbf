"""The ``skeleton`` process from its first moment: stop signals before and after a command.

Loading the command line (NumPy, Numba, the track builder) takes seconds on a loaded machine,
and before :func:`skeleton_exudyn.cli.errors.run_command` installs its handlers a SIGTERM
killed the process (exit code -15, no word) and Ctrl-C printed a ``KeyboardInterrupt``
traceback; after the command, during the interpreter's exit (a sweep's cluster shutting
down), a SIGTERM killed it again. :func:`run` guards both ends: a stop signal there prints
one line and ends the process with exit code 130 at once, which is safe because nothing is
being written (before: nothing was opened yet; after: the command has closed its files).
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Sequence

EXIT_INTERRUPTED = 130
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


def run(argv: Sequence[str] | None = None) -> int:
    """``skeleton``: the command line loaded and run with the process's ends guarded; the
    command itself handles its signals (SIGINT back to Python's own handler for it, SIGTERM
    and SIGHUP as the command's block sets them)."""
    guard()
    from skeleton_exudyn.cli.main import main

    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return main(argv)
    finally:
        guard()
