"""Run logs: one self-contained ``.npz`` per run, written as the run goes, and the one reader.

Writing (format ``skeleton-runlog/3``). While the run goes the file is a valid, uncompressed
zip that only grows: ``meta`` first (the run's JSON, written once), then one
``segment.NNNNNN`` member per flush (a structured array of the rows since the last flush),
each flush appending the new member and a fresh zip directory after it. A flush costs the
new rows plus the directory (about 60 bytes per segment), not the whole log. ``close``
compacts the file into the final layout (one array per column, ``meta`` and ``result`` as
0-d unicode arrays of JSON text, so ``json.loads(str(np.load(path)["meta"]))`` reads them,
without pickle), written to an exclusive temporary file and atomically renamed (see
:mod:`track_builder.files`), so the final log is what
``np.load`` shows as ``t``, ``pos``, ... A run cut short (Ctrl-C, SIGTERM, an error) still
closes the log with its ``stop_reason``; a run killed (SIGKILL, power) leaves the segments
of every flush but the one in progress, which :func:`read_runlog` reads (it rebuilds the
member list from the zip's local headers, with their CRCs, if the directory is cut off)
and reports as ``incomplete``. At most one flush interval (``flush_every`` steps or
``flush_seconds`` of wall time) is lost.

Arrays (N rows, one per recorded state, the initial state first):
``t, pos(N,3), quat(N,4) scalar first, vel(N,3), omega(N,3) in N, alpha, alpha_dot,
lam(N,4) normal force (+ compression), delta(N,4), m_alpha, m_hs, s, u, iterations,
step_wall, energy, gap(N,4), contact_s(N,4), contact_u(N,4), beyond_wall(N,4)``, optional
``extra_<name>`` (N,) diagnostics, plus ``meta`` (JSON object: scene, parameters, backend,
solver settings, track hash, versions) and ``result`` (JSON object: stop_reason, finished,
splits, ...; absent while running).

Reading: :func:`read_runlog` is the one reader every command uses. It checks, before
loading any array, the size of every member and the shape and dtype in its ``.npy`` header
(numeric only, never pickles; the rows of every array equal to those of ``t``; at most
``MAX_LOG_BYTES`` in all), then that ``t`` is finite and increasing and that ``meta`` is a
JSON object with the expected types. Logs of the older formats are read too:
``skeleton-runlog/2`` (meta and result as UTF-8 bytes in a ``uint8`` array) and
``skeleton-runlog/1`` (meta as a unicode array, rewritten whole at each flush); a newer
format is refused with a message saying so.

Writing follows the one ``--force`` rule (:func:`check_output`): a folder, a FIFO or device
is never replaced, an existing file only with ``force``, and never a log the run history
points to or one another run is writing (the writer holds a lock on its file). A default
name (``unique``) is never an existing one: the next free ``STEM-2``, ``-3``, ... is taken,
and ``latest`` (``runs/<scene>_<backend>.npz``) becomes a link to it.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import stat
import struct
import time
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from skeleton_exudyn.core.errors import RunLogError
from skeleton_exudyn.core.params import RUNNER_LAWS
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from track_builder.files import (
    OutputError,
    OutputExistsError,
    busy,
    check_target,
    commit,
    create_temp,
    lock_new,
    named,
    open_input,
    temp_name,
)

FORMAT = "skeleton-runlog/3"
FORMATS_READ = ("skeleton-runlog/1", "skeleton-runlog/2", FORMAT)
_SEGMENTED = ("skeleton-runlog/2", FORMAT)  # written by segments while the run goes

# name -> per-row shape (() for scalars) and dtype
COLUMNS: dict[str, tuple[tuple[int, ...], str]] = {
    "t": ((), "f8"),
    "pos": ((3,), "f8"),
    "quat": ((4,), "f8"),
    "vel": ((3,), "f8"),
    "omega": ((3,), "f8"),
    "alpha": ((), "f8"),
    "alpha_dot": ((), "f8"),
    "lam": ((4,), "f8"),
    "delta": ((4,), "f8"),
    "m_alpha": ((), "f8"),
    "m_hs": ((), "f8"),
    "s": ((), "f8"),
    "u": ((), "f8"),
    "iterations": ((), "i4"),
    "step_wall": ((), "f8"),
    "energy": ((), "f8"),
    "gap": ((4,), "f8"),
    "contact_s": ((4,), "f8"),
    "contact_u": ((4,), "f8"),
    "beyond_wall": ((4,), "?"),
}
REQUIRED = (
    "t",
    "pos",
    "quat",
    "vel",
    "omega",
    "alpha",
    "alpha_dot",
    "lam",
    "delta",
    "m_alpha",
    "m_hs",
    "s",
    "u",
    "iterations",
    "step_wall",
    "energy",
)

# A log larger than this (uncompressed, all arrays) is refused before loading: a 1-hour run
# at dt = 0.01 is ~150 MB, so 4 GiB is ~25 hours of run, and far below what a forged header
# (4e12 rows) or a compressed member that expands to gigabytes would ask for.
MAX_LOG_BYTES = 4 << 30
MAX_JSON_BYTES = 64 << 20  # meta or result text
# zip without zip64: at most 65535 members and 4 GiB of offsets. Segments are merged into
# one when their count reaches MAX_SEGMENTS (18 h of 1 s flushes; a rewrite, once).
MAX_SEGMENTS = 65000
_ZIP_LIMIT = 0xFFFFFFFF - (64 << 20)
_NUMERIC_KINDS = "biuf"


# ---------------------------------------------------------------------------- output paths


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
    from skeleton_exudyn.run.history import logged_paths

    return path.resolve() in logged_paths()


def unique_log_path(path: Path, attempt: int) -> Path:
    """The ``attempt``-th candidate name for a default log: ``path``, then ``STEM-2``..."""
    return path if attempt == 0 else path.with_name(f"{path.stem}-{attempt + 1}{path.suffix}")


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


# ------------------------------------------------------------------------------ writing


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(a, order="C"), allow_pickle=False)
    return buf.getvalue()


def _json_array(obj: dict[str, Any]) -> np.ndarray:
    """JSON text as a 0-d unicode array: ``json.loads(str(z["meta"]))`` reads it back, and
    ``np.load`` loads it without pickle."""
    return np.array(json.dumps(obj, default=_jsonable, separators=(",", ":")))


_DOS_DATE = 0x21  # 1980-01-01, a fixed stamp: the same run gives the same bytes


class _ZipAppender:
    """An uncompressed zip written member by member, the directory rewritten after each.

    Each ``add`` writes the new member where the previous directory began, then the whole
    directory and end record after it, in one ``write``; the file is a valid zip after
    every ``add`` returns. Killed during an ``add``, the members before it stay intact
    (their local headers and CRCs are what :func:`_scan_local_headers` reads back).
    """

    def __init__(self, fh: IO[bytes]) -> None:
        self.fh, self.end, self.count = fh, 0, 0
        self.directory = bytearray()

    def add(self, name: str, data: bytes) -> int:
        """Append one member; returns the bytes written (member + directory)."""
        nb = name.encode()
        size = len(data)
        if self.end + size + len(self.directory) > _ZIP_LIMIT:
            raise RunLogError(f"{name}: run log would exceed 4 GiB (the zip limit)")
        crc = zlib.crc32(data)
        local = struct.pack(
            "<IHHHHHIIIHH", 0x04034B50, 20, 0, 0, 0, _DOS_DATE, crc, size, size, len(nb), 0
        )
        entry = struct.pack(
            "<IHHHHHHIIIHHHHHII",
            0x02014B50,
            20,
            20,
            0,
            0,
            0,
            _DOS_DATE,
            crc,
            size,
            size,
            len(nb),
            0,
            0,
            0,
            0,
            0,
            self.end,
        )
        offset = self.end
        self.directory += entry + nb
        self.count += 1
        self.end = offset + len(local) + len(nb) + size
        eocd = struct.pack(
            "<IHHHHIIH",
            0x06054B50,
            0,
            0,
            self.count,
            self.count,
            len(self.directory),
            self.end,
            0,
        )
        blob = b"".join((local, nb, data, self.directory, eocd))
        self.fh.seek(offset)
        self.fh.write(blob)
        self.fh.flush()  # to the OS: survives the process being killed
        return len(blob)


def _column_slices() -> dict[str, slice]:
    out, at = {}, 0
    for k, (shape, _dt) in COLUMNS.items():
        width = int(np.prod(shape, dtype=int))
        out[k] = slice(at, at + width) if shape else slice(at, at + 1)
        at += width
    return out


_SLICES = _column_slices()
_WIDTH = sum(sl.stop - sl.start for sl in _SLICES.values())


def _at(name: str) -> int | slice:
    """A column's place in a row: an int for a scalar (faster to assign), else a slice."""
    sl = _SLICES[name]
    return sl if COLUMNS[name][0] else sl.start


_T = _at("t")
_POS = _at("pos")
_QUAT = _at("quat")
_VEL = _at("vel")
_OMEGA = _at("omega")
_ALPHA = _at("alpha")
_ALPHA_DOT = _at("alpha_dot")
_LAM = _at("lam")
_DELTA = _at("delta")
_M_ALPHA = _at("m_alpha")
_M_HS = _at("m_hs")
_S = _at("s")
_U = _at("u")
_ITERATIONS = _at("iterations")
_STEP_WALL = _at("step_wall")
_ENERGY = _at("energy")
_GAP = _at("gap")
_CONTACT_S = _at("contact_s")
_CONTACT_U = _at("contact_u")
_BEYOND_WALL = _at("beyond_wall")


class _RowBuffer:
    """The rows of a run in two preallocated float64 blocks (grown by doubling): the fixed
    columns side by side (integer and bool columns as exact float values) and the
    ``extra_*`` diagnostics, NaN where a row lacks one. Appending a row is one slice
    assignment per column and one for all extras (a few us, instead of a list append per
    field and a conversion of every list at each flush)."""

    def __init__(self, capacity: int = 256) -> None:
        self.n = 0
        self.base = np.empty((capacity, _WIDTH))
        self.extra = np.full((capacity, 0), np.nan)
        self.names: tuple[str, ...] = ()  # extra columns, in order of first appearance
        self.index: dict[str, int] = {}

    def _grow(self) -> None:
        cap = 2 * len(self.base)
        base = np.empty((cap, _WIDTH))
        base[: self.n] = self.base[: self.n]
        extra = np.full((cap, len(self.names)), np.nan)
        extra[: self.n] = self.extra[: self.n]
        self.base, self.extra = base, extra

    def _add_extras(self, i: int, extra: dict[str, float]) -> None:
        """Slow path: the row's extras differ from the columns known so far."""
        new = [name for name in extra if name not in self.index]
        if new:
            for name in new:
                self.index[name] = len(self.names)
                self.names += (name,)
            grown = np.full((len(self.base), len(self.names)), np.nan)
            grown[:, : self.extra.shape[1]] = self.extra
            self.extra = grown
        row = self.extra[i]
        for name, value in extra.items():
            row[self.index[name]] = float(value)

    def add(self, state: SledState, diag: StepDiagnostics, m_alpha: float, m_hs: float) -> int:
        """Store one row; returns the number of rows."""
        i = self.n
        if i == len(self.base):
            self._grow()
        row = self.base[i]
        row[_T] = state.t
        row[_POS] = state.pos
        row[_QUAT] = state.quat
        row[_VEL] = state.vel
        row[_OMEGA] = state.omega
        row[_ALPHA] = state.alpha
        row[_ALPHA_DOT] = state.alpha_dot
        row[_LAM] = diag.lam
        row[_DELTA] = diag.delta
        row[_M_ALPHA] = m_alpha
        row[_M_HS] = m_hs
        row[_S] = diag.s
        row[_U] = diag.u
        row[_ITERATIONS] = diag.iterations
        row[_STEP_WALL] = diag.step_wall
        row[_ENERGY] = diag.energy
        row[_GAP] = diag.gap
        row[_CONTACT_S] = diag.contact_s
        row[_CONTACT_U] = diag.contact_u
        row[_BEYOND_WALL] = diag.beyond_wall
        extra = diag.extra
        if tuple(extra) == self.names:
            if extra:
                self.extra[i] = list(extra.values())
        else:
            self._add_extras(i, extra)
        self.n = i + 1
        return self.n

    def arrays(self, start: int = 0) -> dict[str, np.ndarray]:
        """Rows ``start:`` as arrays with the documented shapes and dtypes (copies)."""
        base = self.base[start : self.n]
        rows = len(base)
        out = {}
        for k, (shape, dt) in COLUMNS.items():
            out[k] = base[:, _SLICES[k]].astype(dt).reshape((rows,) + shape)
        for j, name in enumerate(self.names):
            out[f"extra_{name}"] = self.extra[start : self.n, j].copy()
        return out


class RunLogWriter:
    """Collects rows and keeps ``path`` a readable log at all times (see module docstring).

    path : the ``.npz`` to write (checked by :func:`check_output`; ``force`` replaces a file
    that is not a run log).  meta : JSON-able dictionary stored once.  flush_every : steps;
    flush_seconds : wall time, s (whichever comes first).
    """

    def __init__(
        self,
        path: str | Path,
        meta: dict[str, Any],
        flush_every: int = 200,
        flush_seconds: float = 1.0,
        *,
        force: bool = False,
        unique: bool = False,
        latest: str | Path | None = None,
    ) -> None:
        self.path = Path(path)
        self._latest = Path(latest) if latest is not None else None
        # unique (a default name): never an existing name, the next free STEM-2, -3, ...;
        # else the --force rule of check_output
        self._replace = False if unique else check_output(self.path, force=force)
        self._unique = unique
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.meta = dict(meta, format=FORMAT)
        self.result: dict[str, Any] = {}
        self.flush_every, self.flush_seconds = flush_every, flush_seconds
        self._rows = _RowBuffer()
        self._flushed = 0  # rows already in segments
        self._last_flush = time.perf_counter()
        self.closed = False
        self.bytes_written = 0  # by flushes since the start (the benchmark's measure)
        self._fh: IO[bytes] | None = None
        self._zip: _ZipAppender | None = None
        self._start_file()

    def _start_file(self, segment: np.ndarray | None = None) -> None:
        """A new file holding ``meta`` (and one segment), atomically in place of ``path``:
        the first time claimed as a new name (or replacing what check_output allowed), later
        (a merge of the segments) replacing the writer's own file."""
        tmp, fd = create_temp(self.path)
        fh = os.fdopen(fd, "w+b")
        lock_new(fh)  # held while the run writes: a second writer of this path is refused
        try:
            z = _ZipAppender(fh)
            self.bytes_written += z.add("meta.npy", _npy_bytes(_json_array(self.meta)))
            if segment is not None:
                self.bytes_written += z.add("segment.000001.npy", _npy_bytes(segment))
            if self._fh is not None or self._replace:
                if self._fh is None and busy(self.path):
                    raise OutputError(
                        f"{self.path}: another run is writing this log now; refusing to replace it"
                    )
                commit(tmp, self.path, replace=True)
            else:
                self._claim(tmp)
        except BaseException as e:
            fh.close()
            _unlink_quietly(tmp)
            if isinstance(e, OSError):
                raise named(e, self.path) from None
            raise
        if self._fh is not None:
            self._fh.close()
        self._fh, self._zip = fh, z

    def _claim(self, tmp: Path) -> None:
        """Move the first file onto a name that does not exist (exit 2 if it exists, or
        the next free default name)."""
        base = self.path
        for attempt in range(10000):
            self.path = unique_log_path(base, attempt) if self._unique else base
            try:
                commit(tmp, self.path, replace=False)
                if self._latest is not None and self._latest.parent == self.path.parent:
                    point_latest(self._latest, self.path)
                return
            except OutputExistsError:
                if not self._unique:
                    raise
        raise OutputError(f"{base}: no free log name beside it")  # pragma: no cover

    def __len__(self) -> int:
        return self._rows.n

    def append(self, state: SledState, diag: StepDiagnostics, m_alpha: float, m_hs: float) -> None:
        """Record one state with the inputs that were applied over the step leading to it."""
        n = self._rows.add(state, diag, m_alpha, m_hs)
        if (
            n - self._flushed >= self.flush_every
            or time.perf_counter() - self._last_flush > self.flush_seconds
        ):
            self.flush()

    def arrays(self, start: int = 0) -> dict[str, np.ndarray]:
        """The rows from ``start`` on as arrays with the documented shapes."""
        return self._rows.arrays(start)

    def _segment(self, start: int) -> np.ndarray:
        cols = self.arrays(start)
        dtype = [(k, COLUMNS[k][1], COLUMNS[k][0]) if k in COLUMNS else (k, "f8") for k in cols]
        seg = np.empty(len(cols["t"]), dtype=dtype)
        for k, v in cols.items():
            seg[k] = v
        return seg

    def flush(self) -> None:
        """Append the rows since the last flush as one segment (a few kB, not the log)."""
        n = len(self)
        if n > self._flushed and self._zip is not None:
            if self._zip.count >= MAX_SEGMENTS:
                self._start_file(self._segment(0))  # merge every segment into one
            else:
                name = f"segment.{self._zip.count:06d}.npy"
                try:
                    seg = _npy_bytes(self._segment(self._flushed))
                    self.bytes_written += self._zip.add(name, seg)
                except OSError as e:  # a full disk mid-run: say which log
                    raise named(e, self.path) from None
            self._flushed = n
        self._last_flush = time.perf_counter()

    def close(self, result: dict[str, Any]) -> None:
        """Store the run's result and compact the file into one array per column."""
        self.result = dict(result)
        try:
            self.flush()
            tmp, fd = create_temp(self.path)
        except OSError as e:
            raise named(e, self.path) from None
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(
                    fh,
                    meta=_json_array(self.meta),
                    result=_json_array(self.result),
                    **self.arrays(),
                )
            commit(tmp, self.path, replace=True)  # the writer's own file (its lock held until here)
        except BaseException as e:
            _unlink_quietly(tmp)  # the segmented log (every row) stays as it was
            if isinstance(e, OSError):
                raise named(e, self.path) from None
            raise
        finally:
            if self._fh is not None:
                self._fh.close()
                self._fh = None
        self.closed = True


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


# ------------------------------------------------------------------------------ reading


@dataclass
class RunLog:
    """A run log read back: ``arrays`` by name, ``meta`` and ``result`` dictionaries."""

    path: Path
    arrays: dict[str, np.ndarray]
    meta: dict[str, Any]
    result: dict[str, Any]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __len__(self) -> int:
        return len(self.arrays["t"])

    @property
    def incomplete(self) -> bool:
        """True if the run never closed its log (killed): no result, no stop reason."""
        return "stop_reason" not in self.result

    @property
    def dt(self) -> float:
        """Step size of the run, s (from the meta, else from the time column)."""
        dt = (self.meta.get("solver") or {}).get("dt")
        if dt:
            return float(dt)
        t = self.arrays["t"]
        return float(np.median(np.diff(t))) if len(t) > 1 else float("nan")


class _Members:
    """The members of a zip by name: uncompressed size and a reader of the bytes."""

    def __init__(self, fh: IO[bytes], path: Path) -> None:
        self.fh, self.path = fh, path
        try:
            self.zip: zipfile.ZipFile | None = zipfile.ZipFile(fh)
            self.sizes = {i.filename: i.file_size for i in self.zip.infolist()}
        except zipfile.BadZipFile:
            # no readable directory: a log killed while a flush was appending a segment
            self.zip = None
            self.spans = _scan_local_headers(fh, path)
            self.sizes = {k: v[1] for k, v in self.spans.items()}
        if not self.sizes:
            raise RunLogError(f"{path}: not a run log of this simulator (not a zip archive)")

    def open(self, name: str) -> IO[bytes]:
        if self.zip is not None:
            return self.zip.open(name)
        offset, size = self.spans[name]
        self.fh.seek(offset)
        return io.BytesIO(self.fh.read(size))


def _scan_local_headers(fh: IO[bytes], path: Path) -> dict[str, tuple[int, int]]:
    """name -> (data offset, size) of the intact stored members, read from their local
    headers in order until the first damaged one (CRC checked)."""
    spans: dict[str, tuple[int, int]] = {}
    size_total = os.fstat(fh.fileno()).st_size
    pos = 0
    while pos + 30 <= size_total:
        fh.seek(pos)
        head = fh.read(30)
        if head[:4] != b"PK\x03\x04":
            break
        _, _, flags, method, _, _, crc, csize, usize, nlen, elen = struct.unpack(
            "<IHHHHHIIIHH", head
        )
        if method != 0 or flags & 0x08 or csize != usize:
            break  # only stored members with sizes up front can be read back this way
        name = fh.read(nlen).decode("utf-8", "replace")
        start = pos + 30 + nlen + elen
        if start + csize > size_total or csize > MAX_LOG_BYTES:
            break
        fh.seek(start)
        if zlib.crc32(fh.read(csize)) != crc:
            break
        spans[name] = (start, csize)
        pos = start + csize
    return spans


def _header(members: _Members, name: str, path: Path) -> tuple[tuple[int, ...], np.dtype, int]:
    """(shape, dtype, header bytes) of an ``.npy`` member, from its header only."""
    with members.open(name) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            hbytes = fh.tell()
        except (ValueError, OSError, EOFError) as e:
            raise RunLogError(f"{path}: array '{name[:-4]}' has no valid .npy header ({e})") from e
    if fortran:
        raise RunLogError(f"{path}: array '{name[:-4]}' is Fortran-ordered (not written here)")
    return tuple(shape), dtype, hbytes


def _check_dtype(dtype: np.dtype, what: str, path: Path) -> None:
    parts = [dtype.fields[f][0] for f in dtype.names] if dtype.names else [dtype]
    for d in parts:
        if d.base.kind not in _NUMERIC_KINDS or d.hasobject:
            raise RunLogError(f"{path}: array '{what}' has dtype {d}, expected numbers")


def _load(members: _Members, name: str) -> np.ndarray:
    with members.open(name) as fh:
        return np.lib.format.read_array(fh, allow_pickle=False)


def _json_member(members: _Members, key: str, path: Path) -> Any:
    name = f"{key}.npy"
    if members.sizes[name] > MAX_JSON_BYTES:
        raise RunLogError(f"{path}: '{key}' is larger than {MAX_JSON_BYTES >> 20} MB")
    shape, dtype, _ = _header(members, name, path)
    if dtype.kind == "u" and dtype.itemsize == 1 and len(shape) == 1:
        text = _load(members, name).tobytes().decode("utf-8")
    elif dtype.kind == "U" and shape == ():  # format 1
        text = str(_load(members, name))
    else:
        raise RunLogError(f"{path}: '{key}' is not JSON text (dtype {dtype}, shape {shape})")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as e:
        raise RunLogError(f"{path}: '{key}' is not valid JSON ({e})") from e


def read_runlog(path: str | Path, *, max_bytes: int = MAX_LOG_BYTES) -> RunLog:
    """Read and validate a run log (module docstring); RunLogError naming the file, the
    array or meta field and what was expected, or an OSError naming the file."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise RunLogError(f"{path}: no such run log") from None
    if stat.S_ISDIR(st.st_mode):
        raise RunLogError(f"{path}: is a folder, expected a run log file (.npz)")
    if not stat.S_ISREG(st.st_mode):
        raise RunLogError(f"{path}: not a regular file (a FIFO, device or socket)")
    try:
        with open_input(path, "run log", None) as fh:  # no FIFO swapped in after the stat
            return _read(fh, path, max_bytes)
    except (zipfile.BadZipFile, EOFError, UnicodeDecodeError, zlib.error) as e:
        raise RunLogError(f"{path}: not a readable run log ({e})") from e
    except OSError as e:
        if e.filename is None:
            e.filename = str(path)
        raise


def _read(fh: IO[bytes], path: Path, max_bytes: int) -> RunLog:
    members = _Members(fh, path)
    if "meta.npy" not in members.sizes:
        raise RunLogError(f"{path}: not a run log of this simulator (no 'meta')")
    total = sum(members.sizes.values())
    if total > max_bytes:
        raise RunLogError(
            f"{path}: {total / 1e9:.2f} GB of arrays uncompressed, more than the "
            f"{max_bytes / 1e9:.2f} GB a run log may hold"
        )
    meta = _json_member(members, "meta", path)
    _check_meta(meta, path)
    result: dict[str, Any] = {}
    if "result.npy" in members.sizes:
        result = _json_member(members, "result", path)
        _check_result(result, path)
    names = [n for n in members.sizes if n.endswith(".npy") and n not in ("meta.npy", "result.npy")]
    headers = {n: _header(members, n, path) for n in names}
    for n, (shape, dtype, hbytes) in headers.items():
        _check_dtype(dtype, n[:-4], path)
        need = math.prod(shape) * dtype.itemsize
        if need > max_bytes:
            raise RunLogError(
                f"{path}: array '{n[:-4]}' claims shape {shape} ({need / 1e9:.3g} GB), more "
                f"than a run log may hold"
            )
        if need + hbytes > members.sizes[n]:
            raise RunLogError(f"{path}: array '{n[:-4]}' is cut short (header shape {shape})")
    segments = sorted(n for n in names if n.startswith("segment."))
    if not names and meta.get("format") in _SEGMENTED:
        raise RunLogError(f"{path}: run log holds no steps (cut short before its first flush)")
    if segments:
        arrays = _join_segments(members, segments, headers, path)
    else:
        arrays = _columns(members, names, headers, path)
    _check_arrays(arrays, path)
    return RunLog(path, arrays, meta, result)


def _columns(members: _Members, names: list[str], headers: dict, path: Path) -> dict:
    missing = [k for k in REQUIRED if f"{k}.npy" not in headers]
    if missing:
        raise RunLogError(f"{path}: run log lacks arrays {missing}")
    n = headers["t.npy"][0][0] if headers["t.npy"][0] else -1
    for name in names:
        key, shape = name[:-4], headers[name][0]
        want = (n,) + COLUMNS[key][0] if key in COLUMNS else (n,)
        if shape != want:
            raise RunLogError(f"{path}: array '{key}' has shape {shape}, expected {want}")
    return {name[:-4]: _load(members, name) for name in names}


def _join_segments(members: _Members, segments: list[str], headers: dict, path: Path) -> dict:
    parts = []
    for name in segments:
        shape, dtype, _ = headers[name]
        fields = dtype.names or ()
        missing = [k for k in REQUIRED if k not in fields]
        if len(shape) != 1 or missing:
            raise RunLogError(f"{path}: segment '{name[:-4]}' lacks columns {missing}")
        for k in fields:
            want = COLUMNS[k][0] if k in COLUMNS else ()
            if dtype.fields[k][0].shape != want:
                raise RunLogError(
                    f"{path}: column '{k}' of '{name[:-4]}' has row shape "
                    f"{dtype.fields[k][0].shape}, expected {want}"
                )
        parts.append(_load(members, name))
    return join_segments(parts)


def join_segments(parts: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Columns of consecutive segments (structured arrays) joined; a column missing from a
    segment (an extra diagnostic that began later or ended earlier) is NaN there."""
    names = list(dict.fromkeys(k for p in parts for k in p.dtype.names))
    out = {}
    for k in names:
        cols = []
        for p in parts:
            if k in p.dtype.names:
                cols.append(p[k])
            else:
                cols.append(np.full(len(p), np.nan))
        out[k] = np.concatenate(cols)
    return out


def _check_arrays(arrays: dict[str, np.ndarray], path: Path) -> None:
    t = arrays["t"]
    if len(t) == 0:
        raise RunLogError(f"{path}: run log holds no steps")
    if not np.all(np.isfinite(t)):
        raise RunLogError(f"{path}: array 't' holds non-finite times")
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        j = int(np.argmin(np.diff(t) > 0)) + 1
        raise RunLogError(f"{path}: array 't' is not increasing (row {j}: {t[j]} after {t[j - 1]})")


# meta key -> accepted JSON types (None allowed only where listed)
_META_TYPES: dict[str, tuple[type, ...]] = {
    "format": (str,),
    "name": (str,),
    "track": (str,),
    "track_name": (str,),
    "track_hash": (str,),
    "backend": (str,),
    "scene_path": (str, type(None)),
    "finish_station": (int, float, type(None)),
    "duration": (int, float),
    "params": (dict,),
    "start": (dict,),
    "solver": (dict,),
    "inputs": (dict,),
    "versions": (dict,),
    "scene": (dict,),
    "timing_points": (list,),
    "mode": (str,),
    "input": (str,),
    "play_speed": (int, float),
    "assist": (int, float),
}


# result key -> accepted JSON types (the fields commands read back)
_RESULT_TYPES: dict[str, tuple[type, ...]] = {
    "stop_reason": (str,),
    "stop_message": (str,),
    "finished": (bool,),
    "sim_time": (int, float),
    "steps": (int,),
    "splits": (dict,),
    "log": (str, type(None)),
}


def _check_types(doc: dict, types_of: dict[str, tuple[type, ...]], what: str, path: Path) -> None:
    """Each listed key present in ``doc`` has one of its JSON types (a bool is no number)."""
    for key, types in types_of.items():
        v = doc.get(key)
        if key in doc and (not isinstance(v, types) or isinstance(v, bool) and bool not in types):
            names = "/".join("null" if t is type(None) else t.__name__ for t in types)
            raise RunLogError(f"{path}: {what} '{key}' must be {names}, got {type(v).__name__}")


def _check_result(result: Any, path: Path) -> None:
    if not isinstance(result, dict):
        raise RunLogError(f"{path}: 'result' must be a JSON object, got {type(result).__name__}")
    for key, types in _RESULT_TYPES.items():
        v = result.get(key)
        if key in result and (
            not isinstance(v, types) or isinstance(v, bool) and bool not in types
        ):
            names = "/".join("null" if t is type(None) else t.__name__ for t in types)
            raise RunLogError(f"{path}: result '{key}' must be {names}, got {type(v).__name__}")
    for k, v in result.get("splits", {}).items():
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            raise RunLogError(f"{path}: result 'splits.{k}' must be a number, got {v!r:.40}")


def _check_meta(meta: Any, path: Path) -> None:
    if not isinstance(meta, dict):
        raise RunLogError(f"{path}: 'meta' must be a JSON object, got {type(meta).__name__}")
    fmt = meta.get("format")
    if fmt not in FORMATS_READ:
        m = re.fullmatch(r"skeleton-runlog/(\d+)", fmt) if isinstance(fmt, str) else None
        if m and int(m.group(1)) > int(FORMAT.rsplit("/", 1)[1]):
            raise RunLogError(
                f"{path}: run log of format {fmt}, written by a newer version of the "
                f"simulator; this version reads up to {FORMAT}: update skeleton to read it"
            )
        raise RunLogError(f"{path}: unknown run-log format {fmt!r}, expected one of {FORMATS_READ}")
    _check_types(meta, _META_TYPES, "meta", path)
    for j, tp in enumerate(meta.get("timing_points", [])):
        if not (
            isinstance(tp, list)
            and len(tp) == 2
            and isinstance(tp[0], str)
            and isinstance(tp[1], (int, float))
        ):
            raise RunLogError(f"{path}: meta 'timing_points[{j}]' must be [name, station]")
    dt = meta.get("solver", {}).get("dt")
    if dt is not None and not (isinstance(dt, (int, float)) and dt > 0):
        raise RunLogError(f"{path}: meta 'solver.dt' must be a number > 0, got {dt!r}")
    for k, v in meta.get("params", {}).items():
        if k == "runner_law":
            if v is not None and v not in RUNNER_LAWS:
                laws = ", ".join(RUNNER_LAWS)
                raise RunLogError(f"{path}: meta 'params.{k}' must be one of {laws}, got {v!r:.40}")
        elif v is not None and not isinstance(v, (int, float)):
            raise RunLogError(f"{path}: meta 'params.{k}' must be a number, got {v!r:.40}")
