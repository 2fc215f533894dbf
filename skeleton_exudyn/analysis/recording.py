"""Recordings of real descents beside simulated runs (``skeleton report REAL.csv SIM.npz``,
or ``REAL.xdf``: the sled's LSL streams as LabRecorder writes them, see
:func:`read_recording_xdf`).

Recording CSV (one row per sample of the sled's sensor package, times increasing)::

    time,ax,ay,az,gx,gy,gz,shoulder_left,shoulder_right,knee_left,knee_right,timing_point
    0.000,0.41,0.02,9.79,0.001,0.000,0.002,251.0,248.3,149.2,150.8,Start
    0.010,0.43,0.01,9.80,0.001,0.000,0.002,251.2,248.1,149.0,151.0,

time : s (any origin).  ax, ay, az : accelerometer, m/s^2, body frame (x' forward, y' left,
z' up), the specific force an accelerometer reads (+9.81 on z' at rest on level ice).
gx, gy, gz : body angular rates, rad/s.  Forces : N, as the sensor stream's channels.
timing_point : the name of the track's timing point the sled passed at that row's time
(the timing eye's time; empty on other rows). Names are the track's (``Start``, ``C1 in``,
..., ``Finish``).

Alignment: the recording is placed on the track by its timing points: the station of each
timing point the sled passed is known from the track, and between two timing points the
station is interpolated linearly in time (the mean speed of that stretch). Times are
counted from the first timing point the recording and the simulated run both passed, so
splits compare like with like. The normal load in g is ``az / g`` (the same quantity as the
simulator's :func:`~skeleton_exudyn.analysis.telemetry.g_load_normal`: specific force
along the body normal); the steering moments are the recorded forces through the sensor
mapping (the default mapping, or a calibration file).
"""

from __future__ import annotations

import csv
import io
import math
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import G
from skeleton_exudyn.core.sensors import CHANNELS, SensorMapping, default_mapping
from track_builder.files import (
    check_folder_target,
    make_folder,
    make_temp_dir,
    named_in,
    open_input,
    publish_dir,
)

NUMERIC = ("time", "ax", "ay", "az", "gx", "gy", "gz", *CHANNELS)
MAX_RECORDING_BYTES = 256 << 20
RECORDING_SUFFIXES = (".csv", ".xdf")
IMU_CHANNELS = 6  # ax ay az (m/s^2) gx gy gz (rad/s), body frame


def is_recording(path: str | Path) -> bool:
    """True for a path a recording is read from (by its suffix)."""
    return Path(path).suffix.lower() in RECORDING_SUFFIXES


@dataclass(frozen=True)
class Recording:
    """A real descent: time (s), body accelerations (m/s^2), rates (rad/s), forces (N) and
    the timing points passed, (name, time s)."""

    path: str
    t: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray
    forces: np.ndarray
    marks: tuple[tuple[str, float], ...]

    @property
    def g_load(self) -> np.ndarray:
        """Normal load, g (specific force along the body z' axis over g)."""
        return self.acc[:, 2] / G

    def moments(self, mapping: SensorMapping) -> np.ndarray:
        """(n, 2) steering moments (M_alpha, M_HS), N m, of the recorded forces."""
        return np.array([mapping.moments(f) for f in self.forces])


def read_recording(path: str | Path) -> Recording:
    """Read a recording, CSV or XDF (see the module docstring); SceneError naming file,
    line and column (or stream) on bad input."""
    where = str(path)
    p = Path(path)
    # the one input reader: a regular file (no FIFO, device, folder) of at most the cap
    raw = open_input(p, "recording (CSV or XDF)", MAX_RECORDING_BYTES, SceneError)
    if p.suffix.lower() == ".xdf":
        raw.close()
        return read_recording_xdf(p)
    rows, marks = [], []
    try:
        with io.TextIOWrapper(raw, encoding="utf-8", newline="") as fh:
            reader = csv.DictReader(fh)
            header = reader.fieldnames or []
            for col in (*NUMERIC, "timing_point"):
                if col not in header:
                    raise SceneError(where, f"column {col}", "a column of this name (header)")
            for line, row in enumerate(reader, start=2):
                vals = []
                for col in NUMERIC:
                    try:
                        v = float(row[col])
                    except (TypeError, ValueError):
                        raise SceneError(
                            where, f"line {line} {col}", "a number", row[col]
                        ) from None
                    if not math.isfinite(v):
                        raise SceneError(where, f"line {line} {col}", "a finite number", row[col])
                    vals.append(v)
                rows.append(vals)
                name = (row["timing_point"] or "").strip()
                if name:
                    marks.append((name, vals[0]))
    except UnicodeDecodeError as e:
        raise SceneError(where, "<file>", f"UTF-8 text (undecodable byte at {e.start})") from None
    if len(rows) < 2:
        raise SceneError(where, "<file>", "at least two sample rows", len(rows))
    a = np.asarray(rows)
    if np.any(np.diff(a[:, 0]) <= 0):
        i = int(np.argmax(np.diff(a[:, 0]) <= 0)) + 3
        raise SceneError(where, f"line {i} time", "times increasing from row to row")
    names = [n for n, _ in marks]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise SceneError(where, "column timing_point", "each timing point once", dup)
    return Recording(where, a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:11], tuple(marks))


def _xdf_stream(streams: list, kind: str, where: str, channels: int | None) -> dict:
    found = [st for st in streams if st["info"]["type"][0] == kind]
    if len(found) != 1:
        raise SceneError(
            where, f"stream type {kind}", "exactly one stream of this type", len(found)
        )
    st = found[0]
    n = int(st["info"]["channel_count"][0])
    if channels is not None and n != channels:
        raise SceneError(where, f"stream type {kind}", f"{channels} channels", n)
    if len(st["time_stamps"]) < (2 if channels else 0):
        raise SceneError(
            where, f"stream type {kind}", "at least two samples", len(st["time_stamps"])
        )
    return st


def read_recording_xdf(path: Path) -> Recording:
    """An XDF file of the sled's LSL streams (LabRecorder): one ``Force`` stream (4
    channels in the sensor stream's order), one ``IMU`` stream (ax ay az gx gy gz) and one
    ``Markers`` stream (the timing points' names), on LSL's synchronised clock (pyxdf).
    The forces are interpolated onto the IMU's sample times."""
    import pyxdf

    where = str(path)
    try:
        streams, _ = pyxdf.load_xdf(str(path), synchronize_clocks=True, dejitter_timestamps=False)
    except Exception as e:  # noqa: BLE001 - pyxdf raises many kinds on a broken file
        raise SceneError(where, "<file>", f"an XDF file ({type(e).__name__}: {e})") from None
    force = _xdf_stream(streams, "Force", where, len(CHANNELS))
    imu = _xdf_stream(streams, "IMU", where, IMU_CHANNELS)
    markers = _xdf_stream(streams, "Markers", where, None)
    t = np.asarray(imu["time_stamps"], dtype=float)
    motion = np.asarray(imu["time_series"], dtype=float)
    tf = np.asarray(force["time_stamps"], dtype=float)
    fv = np.asarray(force["time_series"], dtype=float)
    for name, arr in (("IMU", motion), ("Force", fv)):
        if not np.all(np.isfinite(arr)):
            raise SceneError(where, f"stream type {name}", "finite samples")
    if np.any(np.diff(t) <= 0) or np.any(np.diff(tf) <= 0):
        raise SceneError(where, "time_stamps", "increasing sample times")
    forces = np.column_stack([np.interp(t, tf, fv[:, i]) for i in range(len(CHANNELS))])
    marks = tuple(
        (str(v[0]), float(ts))
        for v, ts in zip(markers["time_series"], markers["time_stamps"], strict=True)
    )
    names = [n for n, _ in marks]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise SceneError(where, "stream type Markers", "each timing point once", dup)
    return Recording(where, t, motion[:, :3], motion[:, 3:], forces, marks)


def align(rec: Recording, timing: Sequence[tuple[str, float]]) -> np.ndarray:
    """Station of every row, m: linear in time between the recording's timing points at
    the track's stations; nan before the first and after the last point."""
    stations = {str(n): float(s) for n, s in timing}
    known = [(t, stations[n]) for n, t in rec.marks if n in stations]
    unknown = [n for n, _ in rec.marks if n not in stations]
    if unknown:
        raise SceneError(
            rec.path,
            "column timing_point",
            f"timing points of the track {sorted(stations)}",
            unknown[0],
        )
    if len(known) < 2:
        raise SceneError(rec.path, "column timing_point", "at least two timing points", len(known))
    tk, sk = np.array(known).T
    if np.any(np.diff(sk) <= 0):
        raise SceneError(rec.path, "column timing_point", "timing points in track order")
    s = np.interp(rec.t, tk, sk)
    s[(rec.t < tk[0]) | (rec.t > tk[-1])] = np.nan
    return s


def _split_table(
    real: Mapping[str, float], sim: Mapping[str, float], order: Sequence[str]
) -> list[dict[str, Any]]:
    common = [n for n in order if n in real and n in sim]
    if not common:
        return []
    r0, s0 = real[common[0]], sim[common[0]]
    rows = []
    for n in common:
        a, b = real[n] - r0, sim[n] - s0
        rows.append({"point": n, "real": a, "sim": b, "sim_minus_real": b - a})
    return rows


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"mean": None, "max": None, "min": None}
    return {"mean": float(x.mean()), "max": float(x.max()), "min": float(x.min())}


def compare_recording(
    rec: Recording, sim: Any, mapping: SensorMapping | None = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """Summary and series of a recording beside a simulated run log (``sim``: a RunLog).

    Returns (summary, series): the split table (times from the first common timing point,
    s), g-load and steering statistics over the stretch both covered, and the per-row
    arrays the figure draws (station, g, M_alpha, M_HS of each).
    """
    from skeleton_exudyn.analysis.telemetry import g_load_normal
    from skeleton_exudyn.run.results import crossings

    timing = [(str(n), float(s)) for n, s in sim.meta.get("timing_points", [])]
    params = sim.meta.get("params", {})
    mapping = mapping or default_mapping(
        params.get("b", 0.18), params.get("m_alpha_max", 100.0), params.get("m_hs_max", 10.0)
    )
    s_real = align(rec, timing)
    a = sim.arrays
    g_sim = g_load_normal(a["t"], a["vel"], a["quat"]) if len(a["t"]) > 2 else np.ones(len(a["t"]))
    m_real = rec.moments(mapping)
    sim_splits = {k: v for k, v in crossings(a, timing).items() if v is not None}
    real_splits = dict(rec.marks)
    table = _split_table(real_splits, sim_splits, [n for n, _ in timing])
    lo = max(np.nanmin(s_real), float(a["s"][0]))
    hi = min(np.nanmax(s_real), float(a["s"][-1]))
    in_real = (s_real >= lo) & (s_real <= hi)
    in_sim = (a["s"] >= lo) & (a["s"] <= hi)
    summary = {
        "real": rec.path,
        "sim": str(sim.path),
        "mapping": mapping.source,
        "common_stations": [float(lo), float(hi)],
        "splits": table,
        "delta_final": table[-1]["sim_minus_real"] if len(table) > 1 else None,
        "g_load": {"real": _stats(rec.g_load[in_real]), "sim": _stats(g_sim[in_sim])},
        "m_alpha": {"real": _stats(m_real[in_real, 0]), "sim": _stats(a["m_alpha"][in_sim])},
        "m_hs": {"real": _stats(m_real[in_real, 1]), "sim": _stats(a["m_hs"][in_sim])},
        "samples": int(len(rec.t)),
        "rate_hz": float(1.0 / np.median(np.diff(rec.t))),
    }
    series = {
        "s_real": s_real,
        "g_real": rec.g_load,
        "ma_real": m_real[:, 0],
        "mh_real": m_real[:, 1],
        "s_sim": a["s"],
        "g_sim": g_sim,
        "ma_sim": a["m_alpha"],
        "mh_sim": a["m_hs"],
    }
    return summary, series


def draw_comparison(summary: dict[str, Any], series: dict[str, np.ndarray], path: Path) -> None:
    """One figure: g-load, M_alpha and M_HS by station, and the split deltas."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 11), sharex=True)
    for ax, key, label in (
        (axes[0], "g", "normal load, g"),
        (axes[1], "ma", "M_alpha, N m"),
        (axes[2], "mh", "M_HS, N m"),
    ):
        ax.plot(series["s_real"], series[f"{key}_real"], lw=0.8, label="real (recording)")
        ax.plot(series["s_sim"], series[f"{key}_sim"], lw=0.8, label="simulated")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right")
    rows = summary["splits"]
    st = dict(series.get("stations", {}))
    xs = [st.get(r["point"], np.nan) for r in rows]
    axes[3].plot(xs, [r["sim_minus_real"] for r in rows], "o-")
    for x, r in zip(xs, rows, strict=True):
        axes[3].annotate(r["point"], (x, r["sim_minus_real"]), fontsize=7, rotation=45)
    axes[3].axhline(0.0, color="k", lw=0.5)
    axes[3].set_ylabel("sim - real, s (+ = sim slower)")
    axes[3].set_xlabel("station, m")
    axes[3].grid(alpha=0.3)
    fig.suptitle(f"{Path(summary['real']).name} (real) vs {Path(summary['sim']).name} (sim)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def report_recording(
    real: str | Path,
    sim: str | Path,
    out: str | Path | None = None,
    calibration: str | None = None,
    *,
    force: bool = False,
) -> dict[str, Any]:
    """``skeleton report REAL.csv SIM.npz``: the comparison's summary.json and figure in
    ``out`` (default ``<real stem>_vs_<sim stem>`` beside the recording); every file is read
    and checked before anything is written. A non-empty ``out`` is refused unless ``force``
    (:func:`track_builder.files.check_folder_target`)."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    from skeleton_exudyn.core.sensors import read_calibration
    from skeleton_exudyn.run.runlog import read_runlog

    out = Path(out) if out else Path(real).with_name(f"{Path(real).stem}_vs_{Path(sim).stem}")
    replace = check_folder_target(out, force=force, what="recording report")
    rec = read_recording(real)
    log = read_runlog(sim)
    params = log.meta.get("params", {})
    mapping = None
    if calibration:
        mapping = read_calibration(
            calibration, params.get("m_alpha_max", 100.0), params.get("m_hs_max", 10.0)
        )
    summary, series = compare_recording(rec, log, mapping)
    series["stations"] = {str(n): float(s) for n, s in log.meta.get("timing_points", [])}  # type: ignore[assignment]
    make_folder(out.parent)
    tmp = make_temp_dir(out)  # the folder gets its files only once all are written
    try:
        draw_comparison(summary, series, tmp / "real_vs_sim.png")
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
        publish_dir(tmp, out, ["real_vs_sim.png", "summary.json"], replace=replace)
    except OSError as e:
        raise named_in(e, out, tmp) from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    summary["out"] = str(out)
    summary["figures"] = ["real_vs_sim.png"]
    return summary


@dataclass(frozen=True)
class RecordingGhost:
    """A real descent as the ``--ghost`` of play or run: its timing by station (``t``,
    ``s``: the delta by station and at every timing point), drawn on the track's centre line
    (``pos``, ``quat``: the recording has no position). Not a run log: it has no sled state,
    so no won/lost table and no section start (``--from``) come from it."""

    path: str
    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]


def _heading_quats(pos: np.ndarray) -> np.ndarray:
    """Quaternions (scalar first) of yaw and pitch along a path (n, 3), roll 0."""
    d = np.gradient(pos, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    pitch = np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))  # nose down positive (R = Rz Ry)
    cy, sy, cp, sp = np.cos(yaw / 2), np.sin(yaw / 2), np.cos(pitch / 2), np.sin(pitch / 2)
    return np.column_stack([cy * cp, -sy * sp, cy * sp, sy * cp])


def recording_ghost(path: str | Path, track: Any, height: float = 0.2) -> RecordingGhost:
    """The ghost of a recording on ``track`` (its timing points place it; ``height``: m
    above the ice of the section's middle where the ghost is drawn)."""
    rec = read_recording(path)
    s = align(rec, track.timing_points)
    ok = np.isfinite(s)
    t, s = rec.t[ok], s[ok]
    w_mid = float(np.median(track.grid.w))
    pos = np.array([track.grid.point_at(float(x), w_mid) for x in s]) + np.array([0, 0, height])
    quat = _heading_quats(pos) if len(pos) > 1 else np.array([[1.0, 0, 0, 0]])
    meta = {"recording": str(path), "track": getattr(track, "name", None)}
    return RecordingGhost(str(path), meta, {"t": t, "s": s, "pos": pos, "quat": quat})
