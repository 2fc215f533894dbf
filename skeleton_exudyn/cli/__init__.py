"""The cli layer: the ``skeleton`` command line. ``main`` builds the parser from one module
per command (``run``, ``play`` (play and replay), ``report``, ``export``, ``compare``,
``bench``, ``runs``, ``sweep``, ``calibrate``, ...), each holding its parser, its handler and
its printing; handlers import the library inside, so the command starts fast.

Importing this package is light: ``run`` (the console script; ``main.main`` is the command
line itself) guards the stop signals of the process before it loads the command line
(:mod:`.startup`)."""

from __future__ import annotations

from typing import Any


def run() -> int:
    """The ``skeleton`` command of this process's arguments (exit code)."""
    from skeleton_exudyn.cli.startup import run

    return run()


def __getattr__(name: str) -> Any:
    if name == "build_parser":
        from skeleton_exudyn.cli.main import build_parser

        return build_parser
    raise AttributeError(name)


__all__ = ["build_parser", "run"]
