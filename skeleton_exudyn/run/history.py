"""Personal bests and run history: a small local file in the user's data folder.

One JSON file, ``history.json``, in ``$SKELETON_DATA`` or else ``$XDG_DATA_HOME/skeleton``
(default ``~/.local/share/skeleton``), holds one entry per finished or stopped run of
``skeleton run`` and ``skeleton play``: scene, track, track hash, date (UTC, ISO 8601),
finished, sim_time (s), splits (point -> s), stop_reason, input kind, log path and, for
section practice, the section. The file is replaced atomically (written to an exclusive
temporary file in the same folder, flushed to disk, then renamed: track_builder.files), so
a crash mid-write leaves the previous history intact. A file that cannot be read as a
history (not JSON, not a regular file, an entry of the wrong shape or type, e.g.
``"log": 5``) is reported in one line naming it and renamed to
``history.json.bad`` (not fatal: the history starts afresh).

The fastest finished full run (not a section) of a scene on a track whose log still exists
is that scene's personal best and the default ghost (``--ghost best``).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TextIO

from track_builder.files import InputFileError, make_folder, read_json, write_atomic

FORMAT = "skeleton-history/1"
FILE = "history.json"
MAX_HISTORY_BYTES = 64 << 20  # ~200 000 entries
ENTRY_KEYS = ("scene", "track", "date", "finished", "sim_time", "splits", "input", "log")


def data_dir() -> Path:
    """The user's data folder of the simulator (created on first write)."""
    env = os.environ.get("SKELETON_DATA")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_DATA_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".local" / "share"
    return base / "skeleton"


def history_path() -> Path:
    """Path of the run-history file in the data folder."""
    return data_dir() / FILE


def _valid_entry(e: Any) -> bool:
    if not isinstance(e, dict) or any(k not in e for k in ENTRY_KEYS):
        return False
    return (
        isinstance(e["scene"], str)
        and isinstance(e["track"], str)
        and isinstance(e["date"], str)
        and isinstance(e["finished"], bool)
        and isinstance(e["sim_time"], (int, float))
        and not isinstance(e["sim_time"], bool)
        and isinstance(e["splits"], dict)
        and all(isinstance(v, (int, float)) for v in e["splits"].values())
        and isinstance(e["input"], str)
        and isinstance(e["log"], str)
        and isinstance(e.get("section"), (dict, type(None)))
        and isinstance(e.get("track_hash"), (str, type(None)))
        and isinstance(e.get("stop_reason", ""), str)
    )


def _set_aside(path: Path, why: str, err: TextIO) -> None:
    bad = path.with_name(path.name + ".bad")
    n = 2
    while bad.exists():
        bad = path.with_name(f"{path.name}.bad{n}")
        n += 1
    try:
        os.replace(path, bad)
        print(f"skeleton: history file {path} unreadable ({why}); moved to {bad}", file=err)
    except OSError as e:
        print(f"skeleton: history file {path} unreadable ({why}); could not move it: {e}", file=err)


def load_history(path: Path | None = None, err: TextIO | None = None) -> list[dict[str, Any]]:
    """All history entries (oldest first); [] when there is no file. A bad file is reported
    on ``err`` (default stderr) and set aside as ``.bad``."""
    path = path or history_path()
    err = err or sys.stderr
    if not os.path.lexists(path):
        return []
    try:
        doc = read_json(path, "history", MAX_HISTORY_BYTES)
    except InputFileError as e:
        _set_aside(path, f"{e.expected}, got {e.got}" if e.got else e.expected, err)
        return []
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        _set_aside(path, f"not a {FORMAT} file", err)
        return []
    runs = doc.get("runs")
    if not isinstance(runs, list) or not all(_valid_entry(e) for e in runs):
        _set_aside(path, "malformed entries", err)
        return []
    return runs


def logged_paths(path: Path | None = None) -> set[Path]:
    """The (resolved) log paths the history points to: logs no run may replace."""
    runs = load_history(path)
    return {Path(e["log"]).resolve() for e in runs if e["log"]}


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """Hold an exclusive lock on ``path``'s lock file (two runs finishing together)."""
    make_folder(path.parent)
    lock = path.with_name(path.name + ".lock")
    # never opened (or created) through a symbolic link planted at the lock's name
    flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(lock, flags, 0o666)
    except OSError as e:
        if e.filename is None:
            e.filename = str(lock)
        raise
    with os.fdopen(fd, "w") as fh:
        try:
            import fcntl

            fcntl.flock(fh, fcntl.LOCK_EX)
        except (ImportError, OSError):  # no flock (non-POSIX): best effort
            pass
        yield


def history_entry(
    result: Mapping[str, Any],
    meta: Mapping[str, Any],
    input_kind: str,
    section: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The history entry of a run from its result and its log's meta."""
    log = result.get("log")
    return {
        "scene": str(meta.get("name") or ""),
        "track": str(meta.get("track") or ""),
        "track_hash": meta.get("track_hash"),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "finished": bool(result.get("finished", False)),
        "sim_time": float(result.get("sim_time", 0.0)),
        "splits": {str(k): float(v) for k, v in (result.get("splits") or {}).items()},
        "stop_reason": str(result.get("stop_reason", "")),
        "input": str(input_kind),
        "log": str(Path(log).resolve()) if log else "",
        "section": dict(section) if section else None,
    }


def record_run(entry: Mapping[str, Any], path: Path | None = None) -> Path:
    """Append one entry to the history file (atomically); return the file's path.

    OSError (a read-only data folder, a full disk) propagates to the caller.
    """
    path = path or history_path()
    with _locked(path):
        runs = load_history(path)
        runs.append(dict(entry))
        text = json.dumps({"format": FORMAT, "runs": runs}, indent=1)
        write_atomic(path, text, force=True, durable=True, what="history")
    return path


def runs_of(
    entries: list[dict[str, Any]], track: str | None = None, scene: str | None = None
) -> list[dict[str, Any]]:
    """Entries of one track and/or scene."""
    return [
        e
        for e in entries
        if (track is None or e["track"] == track) and (scene is None or e["scene"] == scene)
    ]


def best_run(
    scene: str, track: str, track_hash: str | None = None, path: Path | None = None
) -> dict[str, Any] | None:
    """The fastest finished full run of ``scene`` on ``track`` (same track hash when given)
    whose log still exists; None when there is none."""
    best = None
    for e in runs_of(load_history(path), track, scene):
        if not e["finished"] or e.get("section") or not e["log"] or not Path(e["log"]).is_file():
            continue
        if track_hash is not None and e.get("track_hash") not in (None, track_hash):
            continue
        if best is None or e["sim_time"] < best["sim_time"]:
            best = e
    return best
