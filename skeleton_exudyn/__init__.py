"""Skeleton sled simulator: Exudyn sled physics, reference solver, scenes, play, logs, reports.

Layers, each importing only the ones before it: core, model, solvers, control, run,
analysis, ui, cli (see the README's Architecture section)."""

__version__ = "0.1.0"

from skeleton_exudyn.core.startup_guard import guard_if_command_line as _guard

_guard()  # the ``skeleton`` command's stop signals, before any import of weight

from track_builder.jitcache import configure as _configure_jit_cache  # noqa: E402 - after the guard

_configure_jit_cache()  # before any kernel module is imported (see jitcache)
