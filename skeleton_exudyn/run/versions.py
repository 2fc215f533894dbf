"""Software versions recorded with results: the simulator's, Python's and named packages'."""

from __future__ import annotations

import importlib
import platform
from collections.abc import Sequence

from skeleton_exudyn import __version__

# what every run log records (``meta.versions``), in this order
RUN_PACKAGES = ("skeleton", "exudyn", "numpy", "numba", "python")


def versions(packages: Sequence[str] = RUN_PACKAGES) -> dict[str, str]:
    """``{name: version}`` for ``packages`` in their order: ``skeleton`` is this simulator,
    ``python`` the interpreter, any other name an importable package's ``__version__``; a
    package that is not installed is left out."""
    out = {}
    for name in packages:
        if name == "skeleton":
            version = __version__
        elif name == "python":
            version = platform.python_version()
        else:
            try:
                version = importlib.import_module(name).__version__
            except ImportError:
                continue
        out[name] = str(version)
    return out
