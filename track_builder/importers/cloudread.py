"""Point clouds (.ply, .las/.laz, .xyz) read in chunks, and a bounded evenly strided sample."""

from __future__ import annotations

import io
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..errors import TrackSpecError
from ..files import open_input

CHUNK = 1_000_000  # points per chunk read
SAMPLE = 1_500_000  # points kept for the line and section fit
FORMATS = (".ply", ".las", ".laz", ".xyz", ".txt")


def iter_chunks(path: str | Path, chunk: int = CHUNK) -> Iterator[np.ndarray]:
    """Yield (n, 3) float64 chunks of the cloud's points; TrackSpecError on a bad file."""
    path = Path(path)
    fname = path.name
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise TrackSpecError(fname, "(file)", f"a point cloud {list(FORMATS)}", suffix)
    # a regular file (no FIFO, device or folder); clouds are large: no size cap
    open_input(path, "point cloud", None, TrackSpecError).close()
    if suffix in (".las", ".laz"):
        import laspy

        try:
            with laspy.open(path) as r:
                for pts in r.chunk_iterator(chunk):
                    yield np.column_stack([pts.x, pts.y, pts.z]).astype(float)
        except (laspy.errors.LaspyException, ValueError, EOFError, IndexError) as e:
            # a cut or garbled file comes out of laspy's NumPy reads as a bare ValueError
            raise TrackSpecError(fname, "(file)", "a LAS/LAZ file laspy can read", str(e)) from None
    elif suffix == ".ply":
        import trimesh

        try:
            obj = trimesh.load(path, process=False)
        except Exception as e:  # noqa: BLE001 - trimesh raises many kinds on a bad file
            raise TrackSpecError(fname, "(file)", "a PLY file trimesh can read", str(e)) from None
        v = np.asarray(getattr(obj, "vertices", np.zeros((0, 3))), dtype=float)
        for a in range(0, len(v), chunk):
            yield v[a : a + chunk]
    else:
        yield from _xyz_fast(path, chunk)


def _xyz_fast(path: Path, chunk: int) -> Iterator[np.ndarray]:
    """.xyz chunks by pandas' C parser; on a bad line, the line reader names the row."""
    import pandas as pd

    done = 0
    try:
        reader = pd.read_csv(
            path,
            sep=r"\s+",
            header=None,
            comment="#",
            usecols=[0, 1, 2],
            dtype=float,
            chunksize=chunk,
            engine="c",
        )
        for df in reader:
            a = df.to_numpy(dtype=float)
            if not np.isfinite(a).all():
                raise ValueError("non-finite value")
            done += len(a)
            yield a
    except (ValueError, IndexError, pd.errors.ParserError, UnicodeDecodeError):
        # find and name the bad row (the chunks before it were good)
        for k, a in enumerate(_xyz_chunks(path, chunk)):
            if k * chunk >= done:
                yield a


def _xyz_chunks(path: Path, chunk: int) -> Iterator[np.ndarray]:
    row = 0
    buf: list[list[float]] = []
    raw = open_input(path, "point cloud", None, TrackSpecError)
    with io.TextIOWrapper(raw, encoding="utf-8") as fh:
        try:
            for line in fh:
                row += 1
                t = line.split("#", 1)[0].split()
                if not t:
                    continue
                try:
                    xyz = [float(t[0]), float(t[1]), float(t[2])]
                except (ValueError, IndexError):
                    raise TrackSpecError(
                        path.name, f"row {row}", "three numbers x y z", line.strip()[:40]
                    ) from None
                if not all(map(math.isfinite, xyz)):
                    raise TrackSpecError(path.name, f"row {row}", "finite x y z", line.strip())
                buf.append(xyz)
                if len(buf) >= chunk:
                    yield np.array(buf)
                    buf = []
        except UnicodeDecodeError as e:
            raise TrackSpecError(
                path.name, f"row {row + 1}", "UTF-8 text", f"undecodable byte {e.start}"
            ) from None
    if buf:
        yield np.array(buf)


def read_sample(path: str | Path, cap: int = SAMPLE, progress: bool = True) -> tuple:
    """Pass 1: (sample (m, 3), number of points, stride): every stride-th point, m <= cap."""
    kept: list[np.ndarray] = []
    n_kept = 0
    stride = 1
    total = 0
    bar = tqdm(desc=f"read {Path(path).name}", unit=" pts", unit_scale=True, disable=not progress)
    for c in iter_chunks(path):
        bad = ~np.isfinite(c).all(axis=1)
        if bad.any():
            raise TrackSpecError(
                Path(path).name, f"point {total + int(np.argmax(bad))}", "finite x, y, z"
            )
        idx = np.arange(total, total + len(c))
        kept.append(c[idx % stride == 0])
        n_kept += len(kept[-1])
        total += len(c)
        while n_kept > cap:
            stride *= 2
            # the kept points are the multiples of the old stride, in order, from index 0:
            # every other one is a multiple of the new stride
            allp = np.concatenate(kept)[::2]
            kept = [allp]
            n_kept = len(allp)
        bar.update(len(c))
    bar.close()
    if total < 1000:
        raise TrackSpecError(Path(path).name, "(points)", "at least 1000 points", total)
    return np.concatenate(kept), total, stride
