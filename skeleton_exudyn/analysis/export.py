"""``skeleton export``: a run log as a table (CSV, Parquet) or as a 3D scene (GLB).

The table has one row per logged state (the initial state first) and one named column per
scalar, with its unit in the name, e.g. ``x [m]``, ``lam1 [N]``, plus derived columns
(speed, yaw/pitch/roll, their rates, G-load, lambda sum) computed by :mod:`telemetry`.
The GLB scene holds the track mesh (when the track named in the log can be loaded) and the
centre of mass's path as a line; it is rotated from the simulator's Z-up frame to glTF's
Y-up convention, so any viewer shows it upright.

Every output is first written to an exclusive temporary file beside it; only when all of
them are complete are they moved into place (:class:`track_builder.files.Staging`), so a
failure (a corrupt log, pyarrow missing, a track mesh that cannot be built, a full disk)
leaves nothing partial. An existing output is replaced only with ``force`` (``--force``).
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.core.errors import SkeletonError
from skeleton_exudyn.run.runlog import (
    COLUMNS,
    OutputError,
    RunLog,
    check_output,
    read_runlog,
)
from track_builder.files import Staging, make_folder, named

# unit and per-component names of every logged array
_UNITS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "t": ("s", None),
    "pos": ("m", ("x", "y", "z")),
    "quat": ("-", ("q0", "q1", "q2", "q3")),
    "vel": ("m/s", ("vx", "vy", "vz")),
    "omega": ("rad/s", ("omega_x", "omega_y", "omega_z")),
    "alpha": ("rad", None),
    "alpha_dot": ("rad/s", None),
    "lam": ("N", None),
    "delta": ("rad", None),
    "m_alpha": ("N m", None),
    "m_hs": ("N m", None),
    "s": ("m", None),
    "u": ("m", None),
    "iterations": ("-", None),
    "step_wall": ("s", None),
    "energy": ("J", None),
    "gap": ("m", None),
    "contact_s": ("m", None),
    "contact_u": ("m", None),
    "beyond_wall": ("-", None),
}
# Z-up (simulator) -> Y-up (glTF): rotate -90 degrees about X
Z_UP_TO_Y_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def step_table(log: RunLog) -> tuple[list[str], list[str], list[np.ndarray]]:
    """The log as named columns: (names, units, columns), each column (n,).

    Names are ``"<name> [<unit>]"``; logged arrays come first in the log's order, then the
    derived quantities.
    """
    names: list[str] = []
    units: list[str] = []
    cols: list[np.ndarray] = []

    def add(name: str, unit: str, col: np.ndarray) -> None:
        names.append(f"{name} [{unit}]")
        units.append(unit)
        cols.append(np.asarray(col))

    for key, (shape, _) in COLUMNS.items():
        if key not in log.arrays:
            continue
        arr = log[key]
        unit, comps = _UNITS[key]
        if shape == ():
            add(key, unit, arr)
            continue
        for j in range(shape[0]):
            add(comps[j] if comps else f"{key}{j + 1}", unit, arr[:, j])
    d = tm.derived(log)
    add("speed", "m/s", d["speed"])
    for j, n in enumerate(("yaw", "pitch", "roll")):
        add(n, "rad", d["ypr"][:, j])
    for j, n in enumerate(("yaw_rate", "pitch_rate", "roll_rate")):
        add(n, "rad/s", d["ypr_rate"][:, j])
    add("g_load", "g", d["g_load"])
    add("lam_sum", "N", d["lam_sum"])
    return names, units, cols


def check_export_output(path: str | Path, log_path: str | Path, *, force: bool = False) -> None:
    """Refuse an export path that is a folder, a FIFO/device, the log being exported, or
    (unless ``force``) any existing file (the one ``--force`` rule, see
    :func:`skeleton_exudyn.run.runlog.check_output`; a log the run history points to never)."""
    path = Path(path)
    if path.exists() and path.resolve() == Path(log_path).resolve():
        raise OutputError(f"{path}: is the run log being exported; give another file name")
    check_output(path, force=force, what="export")


def _commit(jobs: list[tuple[Path, Callable[[IO[bytes]], None]]], force: bool) -> None:
    """Write every file to its exclusive temporary first, then move them all in; on any
    failure nothing appears (:class:`track_builder.files.Staging`)."""
    with Staging(force=force) as staging:
        for path, write in jobs:
            make_folder(path.parent)
            fh = staging.open(path)
            try:
                write(fh)
            except OSError as e:
                raise named(e, path) from None
        staging.commit()


Table = tuple[list[str], list[str], list[np.ndarray]]


def _csv_job(table: Table) -> Callable[[IO[bytes]], None]:
    names, _, cols = table
    # shortest round-trip text of each float; integers and flags as integers
    text = [
        list(map(str, c.astype(int).tolist()))
        if c.dtype.kind in "iub"
        else list(map(repr, c.astype(float).tolist()))
        for c in cols
    ]

    def write(fh: IO[bytes]) -> None:
        wrapper = io.TextIOWrapper(fh, encoding="utf-8", newline="")
        w = csv.writer(wrapper)
        w.writerow(names)
        w.writerows(zip(*text, strict=True))
        wrapper.flush()
        wrapper.detach()

    return write


class MissingDependency(SkeletonError, ImportError):
    """An optional library that the requested output needs is not installed."""


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as e:
        raise MissingDependency(
            "Parquet export needs pyarrow, a dependency of skeleton that is not installed "
            "in this environment: pip install pyarrow"
        ) from e
    return pyarrow


def _parquet_job(table: Table, meta: dict[str, Any]) -> Callable[[IO[bytes]], None]:
    pa = _pyarrow()
    names, units, cols = table
    fields = [
        pa.field(n, pa.from_numpy_dtype(c.dtype), metadata={"unit": u})
        for n, u, c in zip(names, units, cols, strict=True)
    ]
    pq = pa.Table.from_arrays(
        [pa.array(c) for c in cols],
        schema=pa.schema(fields, metadata={"meta": json.dumps(meta, default=str)}),
    )
    return lambda fh: pa.parquet.write_table(pq, fh)


def path_scene(log: RunLog, track: Any = None):
    """A trimesh Scene: the track mesh (if ``track`` is given) and the CM path as a line."""
    import trimesh

    scene = trimesh.Scene()
    if track is not None:
        scene.add_geometry(track.mesh.to_trimesh(), geom_name="track", transform=Z_UP_TO_Y_UP)
    pos = np.asarray(log["pos"], dtype=float)
    if len(pos) < 2:
        pos = np.vstack([pos, pos])
    line = trimesh.load_path(pos)
    line.colors = np.array([[220, 30, 30, 255]] * len(line.entities), dtype=np.uint8)
    scene.add_geometry(line, geom_name="path", transform=Z_UP_TO_Y_UP)
    return scene


def _glb_job(log: RunLog, track: Any) -> Callable[[IO[bytes]], None]:
    return lambda fh: fh.write(path_scene(log, track).export(file_type="glb"))


def export(
    log_path: str | Path,
    *,
    csv_path: str | Path | None = None,
    parquet_path: str | Path | None = None,
    glb_path: str | Path | None = None,
    track: Any = None,
    load_track: bool = True,
    force: bool = False,
) -> dict[str, Any]:
    """Export a run log to the given files; returns what was written.

    The log is read (RunLogError naming the file) and pyarrow checked before anything is
    written; all files appear together or not at all. ``track`` overrides loading the log's
    track for the GLB.
    """
    if not (csv_path or parquet_path or glb_path):
        raise ValueError("nothing to export: give --csv, --parquet and/or --glb")
    for p in (csv_path, parquet_path, glb_path):
        if p:
            check_export_output(p, log_path, force=force)
    log = read_runlog(log_path)
    out: dict[str, Any] = {"log": str(log_path), "incomplete": log.incomplete}
    jobs: list[tuple[Path, Callable[[IO[bytes]], None]]] = []
    table = step_table(log)
    n_cols = len(table[0])
    if csv_path:
        jobs.append((Path(csv_path), _csv_job(table)))
        out.update({"csv": str(csv_path), "rows": len(log), "columns": n_cols})
    if parquet_path:
        jobs.append((Path(parquet_path), _parquet_job(table, log.meta)))
        out.update({"parquet": str(parquet_path), "rows": len(log), "columns": n_cols})
    if glb_path:
        note = ""
        if track is None and load_track:
            from skeleton_exudyn.run.session import load_log_track

            track, note = load_log_track(log.meta)
            note = note and f"{note}; GLB holds the path only"
        jobs.append((Path(glb_path), _glb_job(log, track)))
        out.update(
            {
                "glb": str(glb_path),
                "track_mesh": track is not None,
                "path_points": len(log),
                "note": note,
            }
        )
    _commit(jobs, force)
    return out
