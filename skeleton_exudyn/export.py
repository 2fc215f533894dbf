"""``skeleton export``: a run log as a table (CSV, Parquet) or as a 3D scene (GLB).

The table has one row per logged state (the initial state first) and one named column per
scalar, with its unit in the name, e.g. ``x [m]``, ``lam1 [N]``, plus derived columns
(speed, yaw/pitch/roll, their rates, G-load, lambda sum) computed by :mod:`telemetry`.
The GLB scene holds the track mesh (when the track named in the log can be loaded) and the
centre of mass's path as a line; it is rotated from the simulator's Z-up frame to glTF's
Y-up convention, so any viewer shows it upright.

Every output is checked to be producible before any is written, and each file is written to
a temporary name and renamed, so a failure leaves nothing partial.
"""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

from . import telemetry as tm
from .errors import SkeletonError
from .runlog import COLUMNS, RunLog, read_runlog

# unit and per-component names of every logged array
_UNITS: dict[str, tuple[str, tuple[str, ...] | None]] = {
    "t": ("s", None), "pos": ("m", ("x", "y", "z")), "quat": ("-", ("q0", "q1", "q2", "q3")),
    "vel": ("m/s", ("vx", "vy", "vz")), "omega": ("rad/s", ("omega_x", "omega_y", "omega_z")),
    "alpha": ("rad", None), "alpha_dot": ("rad/s", None), "lam": ("N", None),
    "delta": ("rad", None), "m_alpha": ("N m", None), "m_hs": ("N m", None), "s": ("m", None),
    "u": ("m", None), "iterations": ("-", None), "step_wall": ("s", None),
    "energy": ("J", None), "gap": ("m", None), "contact_s": ("m", None),
    "contact_u": ("m", None), "beyond_wall": ("-", None),
}
# Z-up (simulator) -> Y-up (glTF): rotate -90 degrees about X
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0],
                         [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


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


def _replace_atomically(path: Path, write) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_csv(log: RunLog, path: str | Path) -> dict[str, Any]:
    """One row per step, a header of named columns with units; floats at full precision."""
    names, _, cols = step_table(log)
    # shortest round-trip text of each float; integers and flags as integers
    text = [list(map(str, c.astype(int).tolist())) if c.dtype.kind in "iub"
            else list(map(repr, c.astype(float).tolist())) for c in cols]

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(names)
            w.writerows(zip(*text, strict=True))

    _replace_atomically(Path(path), write)
    return {"csv": str(path), "rows": len(log), "columns": len(names)}


class MissingDependency(SkeletonError, ImportError):
    """An optional library that the requested output needs is not installed."""


def _pyarrow():
    try:
        import pyarrow
        import pyarrow.parquet
    except ImportError as e:
        raise MissingDependency("Parquet export needs pyarrow, which is not installed: "
                                "pip install pyarrow (or pip install -e .[parquet])") from e
    return pyarrow


def write_parquet(log: RunLog, path: str | Path) -> dict[str, Any]:
    """The same table as Parquet; each field's unit is also in its field metadata."""
    pa = _pyarrow()
    names, units, cols = step_table(log)
    fields = [pa.field(n, pa.from_numpy_dtype(c.dtype), metadata={"unit": u})
              for n, u, c in zip(names, units, cols, strict=True)]
    table = pa.Table.from_arrays([pa.array(c) for c in cols],
                                 schema=pa.schema(fields, metadata={
                                     "meta": json.dumps(log.meta, default=str)}))
    _replace_atomically(Path(path), lambda tmp: pa.parquet.write_table(table, tmp))
    return {"parquet": str(path), "rows": len(log), "columns": len(names)}


def path_scene(log: RunLog, track: Any = None):
    """A trimesh Scene: the track mesh (if ``track`` is given) and the CM path as a line."""
    import trimesh

    scene = trimesh.Scene()
    if track is not None:
        scene.add_geometry(track.mesh.to_trimesh(), geom_name="track",
                           transform=Z_UP_TO_Y_UP)
    pos = np.asarray(log["pos"], dtype=float)
    if len(pos) < 2:
        pos = np.vstack([pos, pos])
    line = trimesh.load_path(pos)
    line.colors = np.array([[220, 30, 30, 255]] * len(line.entities), dtype=np.uint8)
    scene.add_geometry(line, geom_name="path", transform=Z_UP_TO_Y_UP)
    return scene


def write_glb(log: RunLog, path: str | Path, track: Any = None) -> dict[str, Any]:
    """Write :func:`path_scene` as a binary glTF."""
    data = path_scene(log, track).export(file_type="glb")
    _replace_atomically(Path(path), lambda tmp: Path(tmp).write_bytes(data))
    return {"glb": str(path), "track_mesh": track is not None, "path_points": len(log)}


def export(log_path: str | Path, *, csv_path: str | Path | None = None,
           parquet_path: str | Path | None = None, glb_path: str | Path | None = None,
           track: Any = None, load_track: bool = True) -> dict[str, Any]:
    """Export a run log to the given files; returns what was written.

    The log is read (RunLogError naming the file) and pyarrow checked before anything is
    written. ``track`` overrides loading the log's track for the GLB.
    """
    if not (csv_path or parquet_path or glb_path):
        raise ValueError("nothing to export: give --csv, --parquet and/or --glb")
    for p in (csv_path, parquet_path, glb_path):
        if p and Path(p).is_dir():
            raise ValueError(f"{p}: is a folder, expected a file path")
    log = read_runlog(log_path)
    if parquet_path:
        _pyarrow()
    out: dict[str, Any] = {"log": str(log_path)}
    note = ""
    if glb_path and track is None and load_track:
        from .report import load_log_track

        track, note = load_log_track(log.meta)
        note = note and f"{note}; GLB holds the path only"
    if csv_path:
        out.update(write_csv(log, csv_path))
    if parquet_path:
        out.update(write_parquet(log, parquet_path))
    if glb_path:
        out.update(write_glb(log, glb_path, track))
        out["note"] = note
    return out


def cmd_export(args) -> int:
    """``skeleton export RUN.npz [--csv FILE] [--parquet FILE] [--glb FILE] [--json]``."""
    out = export(args.log, csv_path=args.csv, parquet_path=args.parquet, glb_path=args.glb)
    if args.json:
        print(json.dumps(out))
    else:
        for key in ("csv", "parquet", "glb"):
            if key in out:
                print(f"{key}: {out[key]}", file=sys.stderr)
        if out.get("note"):
            print(f"note: {out['note']}", file=sys.stderr)
    return 0
