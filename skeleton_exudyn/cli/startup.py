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

import signal
from collections.abc import Sequence

from skeleton_exudyn.core.startup_guard import (  # noqa: F401 - the guard's parts, re-exported
    _GUARDED,
    EXIT_INTERRUPTED,
    _stop_now,
    guard,
    guard_if_command_line,
    is_command_line,
)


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
