"""Where run logs go: default and ``latest`` names, and the one ``--force`` rule for a log."""

from __future__ import annotations

import contextlib
import os
import re
import time
from pathlib import Path

from skeleton_exudyn.run.history import logged_paths
from track_builder.files import OutputError, busy, check_target, commit, temp_name


def safe_name(name: str) -> str:
    """A file-name stem from a scene name: letters, digits, ``._-`` kept, the rest ``_``;
    no ``..`` and no leading dot, so ``runs/<name>...`` stays inside ``runs/``."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name)
    stem = re.sub(r"\.{2,}", "_", stem).strip("._")
    return stem[:100] or "run"


def latest_log_path(name: str, suffix: str, folder: str | Path = "runs") -> Path:
    """``folder/<safe name>_<suffix>.npz``: a symbolic link to the newest default log of
    that scene and backend (see :func:`point_latest`)."""
    return Path(folder) / f"{safe_name(name)}_{safe_name(suffix)}.npz"


def point_latest(latest: Path, log: Path) -> None:
    """Make ``latest`` a relative symbolic link to ``log`` (same folder), atomically; only
    where nothing or a link is: a real file there (a log, anything) is left alone."""
    if os.path.lexists(latest) and not latest.is_symlink():
        return
    try:
        tmp = temp_name(latest, "link")
        os.symlink(log.name, tmp)  # fails on an existing name: never through a link
        commit(tmp, latest, replace=True)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def default_log_path(name: str, suffix: str, folder: str | Path = "runs") -> Path:
    """``folder/<safe name>_<suffix>_<UTC date and time>.npz`` (see :func:`safe_name`): a
    new name for every run (the writer adds ``-2``, ``-3``... if one exists already), so a
    default log is never replaced by the next run."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return Path(folder) / f"{safe_name(name)}_{safe_name(suffix)}_{stamp}.npz"


def check_output(path: str | Path, *, force: bool = False, what: str = "run log") -> bool:
    """The one ``--force`` rule for a log path (:func:`track_builder.files.check_target`):
    refuse a folder, a FIFO/device/socket, and (unless ``force``) any existing file; a log
    that the run history points to, or one another run is still writing, is never replaced,
    not even with ``force``. True if ``path`` exists (and may be replaced)."""
    path = Path(path)
    if path.is_file() and _in_history(path):
        raise OutputError(
            f"{path}: the run history points to this log (skeleton runs); refusing to "
            "replace it, give another --out"
        )
    exists = check_target(path, force=force, what=what)
    if exists and busy(path):
        raise OutputError(f"{path}: another run is writing this log now; refusing to replace it")
    return exists


def _in_history(path: Path) -> bool:
    return path.resolve() in logged_paths()


def unique_log_path(path: Path, attempt: int) -> Path:
    """The ``attempt``-th candidate name for a default log: ``path``, then ``STEM-2``..."""
    return path if attempt == 0 else path.with_name(f"{path.stem}-{attempt + 1}{path.suffix}")
