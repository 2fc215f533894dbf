"""Recorded descents' IMU record and timing CSVs read and checked (format: descents.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TrackSpecError
from .csvrows import cell_number, csv_rows, header_columns

G = 9.81
COLUMNS = ("time", "ax", "ay", "az", "gx", "gy", "gz")
TIMING_COLUMNS = ("descent", "point", "station", "time")
MIN_RATE = 100.0  # rows per second
MIN_REST = 1.0  # s of rest rows before time 0
MAX_GAP_SAMPLES = 5.0  # a step longer than this many median steps is a gap in the record
MAX_DESCENT_BYTES = 256 << 20
REST_ACCEL_TOL = 1.5  # m/s^2: | |f| - g | at rest (offsets of 20 mg pass, a push does not)
REST_GYRO_TOL = math.radians(3.0)  # rad/s: |rate - offset| at rest


@dataclass(frozen=True)
class Descent:
    """One descent: file, name (stem), time (n,) s, specific force (n, 3) m/s^2, rates
    (n, 3) rad/s, sha256, timing marks (point, station m, time s) and speed traps
    (station m, time s, speed m/s)."""

    file: str
    name: str
    t: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray
    sha256: str
    marks: tuple[tuple[str, float, float], ...] = ()
    traps: tuple[tuple[float, float, float], ...] = ()


def read_descent(path: str | Path) -> Descent:
    """Read and check a descent CSV (:mod:`.descents`); TrackSpecError names file and row."""
    path = Path(path)
    fname = path.name
    rows, sha = csv_rows(path, "descent CSV", MAX_DESCENT_BYTES)
    cols = header_columns(fname, rows, COLUMNS)
    vals, line_of = [], []
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        out = []
        for c in COLUMNS:
            i = cols[c]
            out.append(cell_number(fname, r, c, row[i].strip() if i < len(row) else ""))
        vals.append(out)
        line_of.append(r)
    if len(vals) < 2:
        raise TrackSpecError(fname, "(rows)", "at least two rows of samples", len(vals))
    a = np.asarray(vals)
    t = a[:, 0]
    dt = np.diff(t)
    if np.any(dt <= 0):
        j = int(np.argmax(dt <= 0)) + 1
        raise TrackSpecError(
            fname, f"row {line_of[j]}.time", f"a time > {t[j - 1]:g} (times increasing)", t[j]
        )
    step = float(np.median(dt))
    if step > 1.0 / MIN_RATE * 1.001:
        raise TrackSpecError(
            fname, "time", f"at least {MIN_RATE:g} rows per second", f"{1.0 / step:.1f}"
        )
    if np.any(dt > MAX_GAP_SAMPLES * step):
        j = int(np.argmax(dt > MAX_GAP_SAMPLES * step)) + 1
        raise TrackSpecError(
            fname,
            f"row {line_of[j]}.time",
            f"at most {MAX_GAP_SAMPLES:g} sample steps after row {line_of[j - 1]} (a gap)",
            f"{dt[j - 1]:.4f} s",
        )
    rest = t < 0.0
    if not rest.any() or -t[0] < MIN_REST:
        raise TrackSpecError(
            fname,
            "time",
            f"at least {MIN_REST:g} s of rest rows before time 0 (the sled held still)",
            f"{max(-t[0], 0.0):.2f} s",
        )
    if t[-1] <= 0.0:
        raise TrackSpecError(fname, "time", "rows after time 0 (the descent)", t[-1])
    acc, gyro = a[:, 1:4], a[:, 4:7]
    fmag = np.linalg.norm(acc[rest], axis=1)
    bad = np.abs(fmag - G) > REST_ACCEL_TOL
    wbad = np.linalg.norm(gyro[rest] - gyro[rest].mean(axis=0), axis=1) > REST_GYRO_TOL
    for mask, col, exp, got in (
        (bad, "ax", f"|a| within {REST_ACCEL_TOL:g} m/s^2 of g at rest (time < 0)", fmag),
        (wbad, "gx", "rates steady at rest (time < 0): the sled held still", None),
    ):
        if mask.any():
            j = int(np.argmax(mask))
            raise TrackSpecError(
                fname,
                f"row {line_of[j]}.{col}",
                exp,
                f"{got[j]:.3f}" if got is not None else "moving",
            )
    return Descent(fname, path.stem, t, acc, gyro, sha)


def read_timing(path: str | Path, descents: list[Descent]) -> list[Descent]:
    """Read the timing CSV and attach its marks and traps to the descents (by name)."""
    path = Path(path)
    fname = path.name
    rows, _ = csv_rows(path, "timing CSV")
    cols = header_columns(fname, rows, TIMING_COLUMNS)
    by_name = {d.name: d for d in descents}
    marks: dict[str, list] = {d.name: [] for d in descents}
    traps: dict[str, list] = {d.name: [] for d in descents}
    station_of: dict[str, tuple[float, int]] = {}
    for r, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue

        def cell(c: str, row: list[str] = row) -> str:
            i = cols.get(c)
            return row[i].strip() if i is not None and i < len(row) else ""

        name, point = cell("descent"), cell("point")
        if not name:
            raise TrackSpecError(fname, f"row {r}.descent", "a descent's name (its CSV's stem)")
        if name not in by_name:
            continue  # a descent not imported this time (one timing file for a day's runs)
        if not point:
            raise TrackSpecError(fname, f"row {r}.point", "a timing point's name", point)
        st = cell_number(fname, r, "station", cell("station"))
        tm = cell_number(fname, r, "time", cell("time"))
        d = by_name[name]
        t_end = d.t[-1] + MAX_GAP_SAMPLES * float(d.t[-1] - d.t[-2])
        if not (0.0 <= tm <= t_end):
            raise TrackSpecError(
                fname,
                f"row {r}.time",
                f"a time within {name}'s descent [0, {t_end:g}] s",
                tm,
            )
        if point in station_of and abs(station_of[point][0] - st) > 1e-6:
            raise TrackSpecError(
                fname,
                f"row {r}.station",
                f"station {station_of[point][0]:g} of {point!r} (as in row {station_of[point][1]})",
                st,
            )
        station_of.setdefault(point, (st, r))
        if any(p == point for p, _, _ in marks[name]):
            raise TrackSpecError(fname, f"row {r}.point", "each point once per descent", point)
        marks[name].append((point, st, tm))
        sp = cell("speed")
        if sp:
            v = cell_number(fname, r, "speed", sp)
            if not (0.0 < v < 60.0):
                raise TrackSpecError(fname, f"row {r}.speed", "a speed in (0, 60) m/s", v)
            traps[name].append((st, tm, v))
    out = []
    for d in descents:
        m = sorted(marks[d.name], key=lambda x: x[2])
        if len(m) < 2:
            raise TrackSpecError(
                fname, "descent", f"at least two timing points for {d.name!r}", len(m)
            )
        stn = [x[1] for x in m]
        if any(b <= a for a, b in zip(stn, stn[1:], strict=False)):
            raise TrackSpecError(
                fname,
                "station",
                f"stations increasing with the times in {d.name!r}",
                [f"{p}@{t:g}s={s:g}m" for p, s, t in m],
            )
        out.append(
            Descent(d.file, d.name, d.t, d.acc, d.gyro, d.sha256, tuple(m), tuple(traps[d.name]))
        )
    return out
