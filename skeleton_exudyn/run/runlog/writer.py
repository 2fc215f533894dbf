"""The run-log writer: rows collected while the run goes, the file a valid zip after each flush."""

from __future__ import annotations

import io
import json
import os
import struct
import time
import zlib
from pathlib import Path
from typing import IO, Any

import numpy as np

from skeleton_exudyn.core.errors import RunLogError
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from skeleton_exudyn.run.runlog.paths import check_output, point_latest, unique_log_path
from skeleton_exudyn.run.runlog.schema import COLUMNS, FORMAT, MAX_SEGMENTS
from track_builder.files import (
    OutputError,
    OutputExistsError,
    busy,
    commit,
    create_temp,
    lock_new,
    make_folder,
    named,
)

_ZIP_LIMIT = 0xFFFFFFFF - (64 << 20)


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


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
        make_folder(self.path.parent)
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
