"""On-disk cache of built tracks: ``$SKELETON_CACHE/tracks/<spec_hash>/``.

An entry holds ``grid.npz`` (the SectionGrid arrays and the 2D section shapes, uncompressed)
and ``meta.json`` (build metadata and ``grid_sha256``, the SHA-256 of ``grid.npz``). It is
written to a temporary directory beside it and renamed into place, so a failed or
interrupted build leaves no entry.

Every read verifies the entry: the checksum, the arrays' shapes (SectionGrid's checks),
finite values and increasing stations. A bad entry (truncated, bit-flipped, NaN points, or
written before checksums) is reported in one line on stderr naming its folder, and
:func:`store_entry` replaces it: the bad folder is renamed aside, the rebuilt one renamed
into place (each rename atomic), then the bad one deleted. No entry is ever left that
fails the checks, so one corrupt file cannot break every later run.

An entry may also hold arrays derived from the grid that are costly to recompute on every
load (the surface's node derivatives, the equilibrium-line table): ``<name>.npy`` with
``<name>.json`` beside it (the key of the code and inputs that made it, its shape, dtype and
CRC-32). A derived array whose key, shape, dtype or CRC does not match is ignored and
recomputed, so a code change or a damaged file costs time, never a wrong result.

The cache is bounded: after a store, the least recently used entries (by the folder's
modification time, touched on every read) are removed until the whole is at most
``$SKELETON_CACHE_MAX_MB`` (default 4096 MB; the Park City entry takes about 60 MB), so a
band or sweep over hundreds of geometry variants cannot fill the disk. A temporary folder
carries its writer's process id (``.tmp-<hash>-<pid>-*``); one whose process is gone (a
build killed outright) is removed by the next process that opens the cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .files import named_in, open_input, read_json, write_atomic
from .grid import SectionGrid

_ARRAYS = ("s", "w", "points", "u", "segment")
DEFAULT_MAX_MB = 4096.0
# a temporary or set-aside folder of the cache: .tmp-<hash12>-<pid>-<random>
_SCRATCH = re.compile(r"^\.(tmp|bad|evict)-[0-9a-f]{1,12}-(\d+)-")
_STALE_AGE = 24 * 3600.0  # s: scratch folders without a pid (older versions) are removed after


MAX_META_BYTES = 64 << 20  # meta.json holds the normalized spec


class BadCacheEntry(Exception):
    """A cache entry failed verification (the message says how)."""


def cache_root() -> Path:
    """Folder of cached tracks (created on demand): $SKELETON_CACHE/tracks."""
    base = os.environ.get("SKELETON_CACHE") or os.path.join(Path.home(), ".cache", "skeleton")
    return Path(base) / "tracks"


def entry_path(spec_hash: str) -> Path:
    """Cache folder of the track whose spec has this hash."""
    return cache_root() / spec_hash


def file_sha256(path: Path) -> str:
    """Hex SHA-256 of a regular file's bytes (a FIFO or device is refused, not read)."""
    with open_input(path, "cache grid", None) as fh:
        return _sha256(fh)


def _sha256(fh) -> str:
    h = hashlib.sha256()
    for block in iter(lambda: fh.read(1 << 20), b""):
        h.update(block)
    return h.hexdigest()


def verify_entry(d: Path) -> tuple[SectionGrid, np.ndarray, dict]:
    """(grid, yz, meta) of the entry in folder ``d``; BadCacheEntry if it fails a check."""
    try:
        meta = read_json(d / "meta.json", "cache metadata", MAX_META_BYTES)
    except (OSError, ValueError) as e:
        raise BadCacheEntry(f"meta.json unreadable ({e})") from e
    if not isinstance(meta, dict):
        raise BadCacheEntry(f"meta.json holds a {type(meta).__name__}, expected an object")
    want = meta.get("grid_sha256")
    if not isinstance(want, str):
        raise BadCacheEntry("no checksum (written by an older version)")
    try:
        # one descriptor for the checksum and the arrays: a regular file (a FIFO planted in
        # the entry would hang the read), and the bytes loaded are the bytes checked
        with open_input(d / "grid.npz", "cache grid", None) as fh:
            if _sha256(fh) != want:
                raise BadCacheEntry("grid.npz does not match its checksum (truncated or altered)")
            fh.seek(0)
            with np.load(fh, allow_pickle=False) as z:
                arrays = {k: z[k] for k in _ARRAYS}
                yz = z["yz"]
        grid = SectionGrid(**arrays)
    except BadCacheEntry:
        raise
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise BadCacheEntry(f"grid.npz unreadable ({e})") from e
    for name, a in (*arrays.items(), ("yz", yz)):
        if a.dtype.kind not in "biuf" or not np.all(np.isfinite(a)):
            raise BadCacheEntry(f"array '{name}' holds non-finite or non-numeric values")
    if yz.ndim != 3 or yz.shape[0] != len(grid.s) or yz.shape[2] != 2:
        raise BadCacheEntry(f"array 'yz' has shape {yz.shape}, expected ({len(grid.s)}, n, 2)")
    if len(grid.s) < 2 or not np.all(np.diff(grid.s) > 0):
        raise BadCacheEntry("stations 's' are not increasing")
    return grid, yz, meta


def load_entry(spec_hash: str) -> tuple[SectionGrid, np.ndarray, dict] | None:
    """(grid, yz (K, 80, 2), meta) of a cached build, or None if absent or bad (a bad entry
    is reported in one line on stderr and replaced by the next :func:`store_entry`)."""
    remove_stale()
    d = entry_path(spec_hash)
    if not d.exists():
        return None
    try:
        hit = verify_entry(d)
        try:
            os.utime(d)  # last use, for the least-recently-used bound
        except OSError:
            pass
        return hit
    except BadCacheEntry as e:
        print(
            f"skeleton: warning: track cache entry {d} is bad: {e}; rebuilding it", file=sys.stderr
        )
        return None


def store_entry(spec_hash: str, grid: SectionGrid, yz: np.ndarray, meta: dict) -> Path:
    """Write an entry atomically; returns its folder. A valid existing entry is kept (built
    concurrently by someone else); one that fails :func:`verify_entry` is replaced."""
    root = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    final = root / spec_hash
    tmp = Path(tempfile.mkdtemp(prefix=_scratch_prefix("tmp", spec_hash), dir=root))
    try:
        np.savez(tmp / "grid.npz", yz=yz, **{k: getattr(grid, k) for k in _ARRAYS})
        meta = dict(meta, grid_sha256=file_sha256(tmp / "grid.npz"))
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True), encoding="utf-8")
        if final.exists():
            try:
                verify_entry(final)
                shutil.rmtree(tmp, ignore_errors=True)  # a good entry appeared meanwhile
                return final
            except BadCacheEntry:
                aside = Path(tempfile.mkdtemp(prefix=_scratch_prefix("bad", spec_hash), dir=root))
                try:
                    os.rename(final, aside / "entry")
                except FileNotFoundError:
                    pass  # someone else moved it
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / "meta.json").exists():
                raise
            shutil.rmtree(tmp, ignore_errors=True)  # built concurrently by someone else
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise named_in(e, final, tmp) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    for bad in root.glob(f".bad-{spec_hash[:12]}-*"):
        shutil.rmtree(bad, ignore_errors=True)
    enforce_limit(keep=final)
    return final


def _derived_info(path: Path) -> dict | None:
    """The description of a derived array (``key``, ``shape``, ``dtype``, ``crc32``), None if
    absent; a malformed one is reported in one line and None (the array is rebuilt)."""
    if not os.path.lexists(path):
        return None
    try:
        info = read_json(path, "cache metadata", MAX_META_BYTES)
        ok = (
            isinstance(info, dict)
            and isinstance(info.get("key"), str)
            and isinstance(info.get("shape"), list)
            and all(isinstance(n, int) and not isinstance(n, bool) for n in info["shape"])
            and isinstance(info.get("dtype"), str)
            and isinstance(info.get("crc32"), int)
        )
        why = "" if ok else "not an object with key, shape, dtype and crc32"
    except ValueError as e:
        why = str(e)
    if why:
        print(
            f"skeleton: warning: track cache file {path} is bad ({why}); rebuilding it",
            file=sys.stderr,
        )
        return None
    return info


def _scratch_prefix(kind: str, spec_hash: str) -> str:
    return f".{kind}-{spec_hash[:12]}-{os.getpid()}-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True  # exists, owned by someone else
    return True


def remove_stale() -> list[Path]:
    """Remove the cache's scratch folders whose writing process is gone (a build killed
    outright); returns what was removed. Never touches a live process's folder."""
    root = cache_root()
    removed: list[Path] = []
    try:
        names = os.listdir(root)
    except OSError:
        return removed
    now = time.time()
    for name in names:
        if not name.startswith((".tmp-", ".bad-", ".evict-")):
            continue
        d = root / name
        m = _SCRATCH.match(name)
        if m is not None:
            stale = not _alive(int(m.group(2))) and int(m.group(2)) != os.getpid()
        else:
            try:
                stale = now - d.stat().st_mtime > _STALE_AGE
            except OSError:
                continue
        if stale:
            shutil.rmtree(d, ignore_errors=True)
            removed.append(d)
    return removed


@dataclass(frozen=True)
class CacheEntry:
    """One cached track: folder, track name, bytes on disk, last use (Unix time)."""

    path: Path
    name: str
    size: int
    last_used: float


def _tree_size(d: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(d):
        for f in files:
            try:
                total += os.lstat(os.path.join(dirpath, f)).st_size
            except OSError:
                pass
    return total


def list_entries() -> list[CacheEntry]:
    """The cache's entries, least recently used first."""
    root = cache_root()
    out: list[CacheEntry] = []
    try:
        names = sorted(os.listdir(root))
    except OSError:
        return out
    for n in names:
        d = root / n
        if n.startswith(".") or not d.is_dir():
            continue
        try:
            meta = read_json(d / "meta.json", "cache metadata", MAX_META_BYTES)
            name = meta.get("name") if isinstance(meta, dict) else None
            last = d.stat().st_mtime
        except (OSError, ValueError):
            name, last = None, 0.0
        out.append(CacheEntry(d, name if isinstance(name, str) else "?", _tree_size(d), last))
    out.sort(key=lambda e: e.last_used)
    return out


def max_cache_bytes() -> float:
    """The cache's size bound, bytes: ``$SKELETON_CACHE_MAX_MB`` (default 4096) MB."""
    raw = os.environ.get("SKELETON_CACHE_MAX_MB")
    try:
        mb = float(raw) if raw else DEFAULT_MAX_MB
    except ValueError:
        mb = DEFAULT_MAX_MB
    return max(mb, 0.0) * 1e6


def remove_entry(d: Path) -> None:
    """Remove one entry: renamed aside first (atomic, a reader sees it or nothing), then
    deleted."""
    aside = Path(tempfile.mkdtemp(prefix=_scratch_prefix("evict", d.name), dir=d.parent))
    try:
        os.rename(d, aside / "entry")
    except OSError:
        pass  # gone already
    shutil.rmtree(aside, ignore_errors=True)


def prune(max_bytes: float, keep: Path | None = None) -> list[CacheEntry]:
    """Remove least recently used entries until the cache holds at most ``max_bytes``
    (``keep``, the entry just written, is never removed). Returns the removed entries."""
    entries = list_entries()
    total = sum(e.size for e in entries)
    removed: list[CacheEntry] = []
    for e in entries:
        if total <= max_bytes:
            break
        if keep is not None and e.path == keep:
            continue
        remove_entry(e.path)
        total -= e.size
        removed.append(e)
    return removed


def enforce_limit(keep: Path | None = None) -> None:
    """Apply the size bound (see the module docstring); one line per removed entry."""
    for e in prune(max_cache_bytes(), keep=keep):
        print(
            f"skeleton: track cache over {max_cache_bytes() / 1e6:.0f} MB: removed the least "
            f"recently used entry {e.path.name[:12]} ({e.name}, {e.size / 1e6:.0f} MB)",
            file=sys.stderr,
        )


def load_derived(entry: Path, name: str, key: str) -> np.ndarray | None:
    """The derived array ``name`` of a cache entry if it was stored under ``key`` and its
    shape, dtype and CRC-32 check out; None otherwise (absent, stale or damaged)."""
    info = _derived_info(entry / f"{name}.json")
    if info is None or info["key"] != key:
        return None
    try:
        with open_input(entry / f"{name}.npy", "cache array", None) as fh:
            a = np.load(fh, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None
    if (
        list(a.shape) != info.get("shape")
        or a.dtype.str != info.get("dtype")
        or zlib.crc32(a.data) != info.get("crc32")
    ):
        return None
    return a


def store_derived(entry: Path, name: str, key: str, array: np.ndarray) -> None:
    """Store a derived array in a cache entry under ``key`` (replacing an older one): the
    ``.npy`` and then its ``.json`` are each written beside and renamed into place, so a
    reader sees the old pair, no pair, or the new pair. Failure to write is not an error
    (the array is recomputed next time)."""
    a = np.ascontiguousarray(array)
    info = {"key": key, "shape": list(a.shape), "dtype": a.dtype.str, "crc32": zlib.crc32(a.data)}
    try:
        (entry / f"{name}.json").unlink(missing_ok=True)  # no stale description meanwhile
        write_atomic(
            entry / f"{name}.npy", lambda fh: np.save(fh, a, allow_pickle=False), force=True
        )
        write_atomic(entry / f"{name}.json", json.dumps(info), force=True)
    except (OSError, ValueError):
        pass
