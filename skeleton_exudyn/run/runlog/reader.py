"""The one run-log reader: every member checked before it is loaded, then meta and result."""

from __future__ import annotations

import io
import json
import math
import os
import re
import stat
import struct
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

from skeleton_exudyn.core.errors import RunLogError
from skeleton_exudyn.core.params import RUNNER_LAWS
from skeleton_exudyn.run.runlog.schema import (
    COLUMNS,
    FORMAT,
    FORMATS_READ,
    MAX_JSON_BYTES,
    MAX_LOG_BYTES,
    REQUIRED,
    SEGMENTED,
)
from track_builder.files import open_input

_NUMERIC_KINDS = "biuf"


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
    if not names and meta.get("format") in SEGMENTED:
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
    _check_types(result, _RESULT_TYPES, "result", path)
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
