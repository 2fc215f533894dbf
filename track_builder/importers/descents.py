"""Import of recorded descents of an instrumented sled: IMU records + timing -> a track spec.

Inputs
------
One CSV per descent (UTF-8, one header row, at least 100 rows per second)::

    time,ax,ay,az,gx,gy,gz
    -10.000,0.392,0.004,9.803,0.0171,-0.0032,0.0094
    ...

``time`` s, 0 = the moment the sled starts moving; the rows before it (negative times, at
least ``MIN_REST`` s) are the sled held still before the push: they give the gyro offsets
and the start attitude. ``ax, ay, az`` the accelerometer's specific force, m/s^2, and
``gx, gy, gz`` the gyro's rates, rad/s, in the sled frame (x' forward, y' left, z' up; +9.81
on z' at rest on level ice), each the mean over the interval from its row to the next (what
a sensor's decimation filter gives, to within a sample). Extra columns are ignored.

One timing CSV (``--timing``) for all descents::

    descent,point,station,time[,speed]
    run1,Start,35.0,1.432,
    run1,I1,185.0,9.118,
    run1,Finish,1335.0,51.204,33.41

``descent`` the stem of a descent CSV's file name (rows of descents not imported are
skipped), ``point`` the timing point's name, ``station`` its station (plan arc length along
the profile line, m; the same for a point in every descent), ``time`` when the sled passed
it on that descent's clock, s; ``speed``
(optional) a speed trap's speed there, m/s. Each descent needs at least two points.

Known totals (optional): the elevations of the profile line at the first and the last
timing point (``start_elevation``, ``finish_elevation``, m) and the plan length between them
(``length``, m; checked against the timing stations).

Method (per descent, then fused)
--------------------------------
1. Attitude: the gyro offsets are the rows at rest (mean); the start attitude's roll and
   pitch from the mean specific force at rest (yaw 0: the descent's own frame); then the
   offset-corrected rates integrated (one rotation per row).
2. Speed and station by a Kalman filter and RTS smoother (filterpy) on the state
   (station s, speed v, along-track acceleration error b, start tilt error d (world x, y),
   1): the sled moves along its x' axis (no side slip), so
   dv/dt = f_x' - g (x'.z) - b + g (d x x').z. At rest the accelerometer's offset o is read
   as tilt (d), so there b = g (d x x').z (a pseudo-measurement); as the sled turns, the
   world-fixed tilt error projects differently on its direction and the timing points
   see it: d is estimated and taken off the attitude before the path is integrated (the
   elevation's error would otherwise grow with every turn). The station (of the profile line)
   advances as ds/dt = v_h + psi_dot u, v_h the horizontal speed, psi_dot the yaw rate about
   the vertical and u the sled's lateral offset from the line (+ left; the inner-outer
   travel difference in a curve). The timing points anchor s, the speed traps v; b is a
   random walk (it takes up the accelerometer's offset and the pitch error it leaves).
3. Where the sled rides in the section: the tilt of its z' axis across the track is the
   inclination of the wall under it; on the builder's parametric curve wall (a 1 m bowl
   from the floor's end, :mod:`track_builder.sections`, for every wall of at least 1.6 m)
   that gives the lateral offset and the height on the wall. The tilt's sign says which
   wall: a sled tilted to the left rides on the right wall. Below ``FLOOR_TILT`` the offset
   fades linearly to 0 (on the flat floor the tilt does not say where the sled is across
   it, within +-0.625 m).
4. The profile line: the sled's path (speed times its x' axis, integrated) less its offset
   in the section and its reference point's height above the ice (``imu_height``).
5. Fusion: every descent's line resampled 1 m apart on the stations all descents cover,
   rotated and shifted onto the first descent's (least squares, plan), elevations shifted to
   the known start elevation (or the first descent's) and, with a known finish elevation,
   tilted to it (the accelerometer offset's pitch error grows linearly along the track);
   the mean is the estimate, the spread over descents over sqrt(n) its uncertainty.
6. The fused line, smoothed over ``SMOOTH`` m, fitted as the builder's straights,
   clothoids and arcs and an elevation table (:mod:`track_builder.importers.linefit`, the
   alignment importer's fit); the line is continued straight ``EXTEND`` m beyond the data
   at both ends. A curve's design speed is the fused speed in its arc (median), its wall
   height rule 8 of the track rules (no IMU sees the wall above the sled), at least the
   highest point a descent reached plus 0.5 m.

What it cannot recover: the wall's height above the highest point a descent reached and
the inner wall (no sled goes there), where on the flat floor the sled ran (+-0.625 m), the
line's absolute heading and position (the descents' own frame: the first descent's start
heading is the x axis), and the absolute elevation and the elevation's linear trend without
the known totals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from ..errors import TrackSpecError
from ..sections import parametric_section, section_u, wall_inclination
from .csvrows import cell_number, csv_rows, header_columns

G = 9.81
COLUMNS = ("time", "ax", "ay", "az", "gx", "gy", "gz")
TIMING_COLUMNS = ("descent", "point", "station", "time")
MIN_RATE = 100.0  # rows per second
MIN_REST = 1.0  # s of rest rows before time 0
MAX_GAP_SAMPLES = 5.0  # a step longer than this many median steps is a gap in the record
MAX_DESCENT_BYTES = 256 << 20
FLOOR_TILT = math.radians(10.0)  # below it the offset fades to 0 (the floor)
REST_ACCEL_TOL = 1.5  # m/s^2: | |f| - g | at rest (offsets of 20 mg pass, a push does not)
REST_GYRO_TOL = math.radians(3.0)  # rad/s: |rate - offset| at rest
IMU_HEIGHT = 0.125  # m: the thesis sled's reference point above the runners (params.c)
GRID_STEP = 1.0  # m between fused stations
EXTEND = 5.0  # m of straight continued beyond the data at either end
SMOOTH = 2.0  # m, Gaussian smoothing of the fused line before the fit
FIT_STEP = 2.0  # m between the points the line is fitted to
FIT_NOISE = 0.2  # m, scale of the fit's soft-L1 loss (the fused line's error scale)
MERGE_GAP = 15.0  # m: curving runs of one sign closer than this are one curve (a clothoid)
WALL_MARGIN = 0.5  # m above the highest point a descent reached
# smoother noise: white along-track acceleration (the model's error: side slip, vibration,
# the sled's pitching over bumps), (m/s^2)/sqrt(Hz); station noise of the offset model,
# m/sqrt(s); random walk of the acceleration error, (m/s^2)/sqrt(s); timing point and speed
# trap errors (1 ms at 30 m/s plus the station, m; m/s)
Q_ACCEL = 0.05
Q_STATION = 0.02
Q_BIAS = 0.002
SIGMA_TIMING = 0.05
SIGMA_TRAP = 0.05
SIGMA_REST = 0.01  # m/s^2: the offset-tilt relation at rest (the rest's mean, model error)
TILT_PRIOR = 0.03  # rad: the start tilt error (an accelerometer offset of up to ~3 %g)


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
    """Read and check a descent CSV (module docstring); TrackSpecError names file and row."""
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


def _wall_lookup() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(inclination rad, lateral distance from the line m, height m) up one parametric wall
    (wall height >= 1.6 m: the same 1 m bowl; up to the vertical)."""
    sec = parametric_section(25.0, 25.0, 3.0, "left")  # outer wall on the right
    u = section_u(sec)
    um, ang = wall_inclination(sec, "right", u)
    idx = np.arange(len(sec) // 2 - 1, -1, -1)
    y = np.interp(np.abs(um), np.abs(u[idx]), -sec[idx, 0])
    z = np.interp(np.abs(um), np.abs(u[idx]), sec[idx, 1])
    keep = np.concatenate([[True], np.diff(np.maximum.accumulate(ang)) > 1e-9])
    keep &= ang <= math.pi / 2
    return np.maximum.accumulate(ang)[keep], y[keep], z[keep]


def attitude(d: Descent) -> tuple[Rotation, np.ndarray]:
    """Attitude (sled to world) at every row from time 0 on, and the gyro offsets (rad/s)."""
    rest = d.t < 0.0
    bg = d.gyro[rest].mean(axis=0)
    n = d.acc[rest].mean(axis=0)
    n = n / np.linalg.norm(n)
    pitch = -math.asin(float(np.clip(n[0], -1.0, 1.0)))
    roll = math.atan2(float(n[1]), float(n[2]))
    r0 = Rotation.from_euler("ZYX", [0.0, pitch, roll])
    i0 = int(np.argmax(~rest))
    t = d.t[i0:]
    w = d.gyro[i0:] - bg
    inc = Rotation.from_rotvec(w[:-1] * np.diff(t)[:, None]).as_quat()
    q = np.empty((len(t), 4))
    q[0] = r0.as_quat()
    # q_{k+1} = q_k * inc_k (body-frame increments), quaternions (x, y, z, w)
    for k in range(len(t) - 1):
        x1, y1, z1, w1 = q[k]
        x2, y2, z2, w2 = inc[k]
        q[k + 1] = (
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
        )
    return Rotation.from_quat(q), bg


def smooth_descent(d: Descent, *, imu_height: float = IMU_HEIGHT) -> dict[str, np.ndarray]:
    """Estimate one descent from time 0 on: time, station s and its sigma, speed v and its
    sigma, the line point under the sled (n, 3) in the descent's frame, the sled's lateral
    offset u (+ left) and height on the wall, all m, m/s (module docstring, steps 1-4)."""
    from filterpy.kalman import KalmanFilter

    rot, bg = attitude(d)
    i0 = int(np.argmax(d.t >= 0.0))
    t = d.t[i0:]
    f = d.acc[i0:]
    w = d.gyro[i0:] - bg
    m = rot.as_matrix()
    ex, ez = m[:, :, 0], m[:, :, 2]
    hfrac = np.hypot(ex[:, 0], ex[:, 1])
    heading = np.arctan2(ex[:, 1], ex[:, 0])
    left = np.column_stack([-np.sin(heading), np.cos(heading), np.zeros(len(t))])
    tilt = np.arctan2(np.einsum("ij,ij->i", ez, left), ez[:, 2])
    ang, wy, wz = _wall_lookup()
    a = np.abs(tilt)
    # on the floor the offset fades to 0 below FLOOR_TILT (the flat floor gives no tilt)
    fade = np.clip(a / FLOOR_TILT, 0.0, 1.0)
    u = -np.sign(tilt) * np.interp(a, ang, wy) * fade
    hw = np.interp(a, ang, wz) * fade
    yaw_rate = np.einsum("ijk,ik->ij", m, w)[:, 2]
    acc_along = f[:, 0] - G * ex[:, 2]
    dt = np.diff(t)

    # state: station, speed, along-track acceleration error, the start attitude's tilt
    # error (world x, y, rad: the accelerometer's offset read as tilt at rest), 1
    kf = KalmanFilter(dim_x=6, dim_z=1)
    first = d.marks[0]
    v_prior = (d.marks[1][1] - first[1]) / (d.marks[1][2] - first[2])
    kf.x = np.array([first[1] - v_prior * first[2], v_prior, 0.0, 0.0, 0.0, 1.0])
    kf.P = np.diag([100.0**2, 15.0**2, 0.5**2, TILT_PRIOR**2, TILT_PRIOR**2, 0.0])
    n = len(t)
    xs, ps = np.zeros((n, 6)), np.zeros((n, 6, 6))
    fs, qs = np.zeros((n, 6, 6)), np.zeros((n, 6, 6))
    fs[0] = np.eye(6)
    # at rest the tilt error is the offset over g, which is the acceleration error then
    h0 = np.array([[0.0, 0.0, 1.0, -G * ex[0, 1], G * ex[0, 0], 0.0]])
    meas: dict[int, list[tuple[np.ndarray, float, float]]] = {0: [(h0, 0.0, SIGMA_REST)]}
    for _, st, tm in d.marks:
        k = min(int(np.searchsorted(t, tm, side="right")) - 1, n - 1)
        hk = np.array([[1.0, hfrac[k] * (tm - t[k]), 0.0, 0.0, 0.0, 0.0]])
        meas.setdefault(k, []).append((hk, st, SIGMA_TIMING))
    for _, tm, sp in d.traps:
        k = min(int(np.searchsorted(t, tm, side="right")) - 1, n - 1)
        hk = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0]])
        meas.setdefault(k, []).append((hk, sp, SIGMA_TRAP))
    for k in range(n):
        if k > 0:
            h = dt[k - 1]
            j = k - 1
            fk = np.eye(6)
            fk[0, 1] = h * hfrac[j]
            fk[0, 5] = h * yaw_rate[j] * u[j]
            # dv/dt = f_x - g x'.z - b + g (tilt error x x').z
            fk[1, 2] = -h
            fk[1, 3] = h * G * ex[j, 1]
            fk[1, 4] = -h * G * ex[j, 0]
            fk[1, 5] = h * acc_along[j]
            qk = np.diag([Q_STATION**2 * h, Q_ACCEL**2 * h, Q_BIAS**2 * h, 0.0, 0.0, 0.0])
            kf.predict(F=fk, Q=qk)
            fs[k], qs[k] = fk, qk
        for hm, z, sig in meas.get(k, []):
            kf.update(np.array([z]), R=np.array([[sig**2]]), H=hm)
        xs[k], ps[k] = kf.x, kf.P
    xsm, psm, _, _ = kf.rts_smoother(xs, ps, fs, qs, inv=np.linalg.pinv)
    s, v = xsm[:, 0], np.maximum(xsm[:, 1], 0.0)
    tilt_err = np.array([xsm[0, 3], xsm[0, 4], 0.0])
    ex = ex - np.cross(tilt_err, ex)
    ez = ez - np.cross(tilt_err, ez)
    # the sled's path: its speed along its x' axis; the line point: less its offset in the
    # section (lateral u, height on the wall) and its reference point's height above the ice
    vel = v[:, None] * ex
    p = np.concatenate([np.zeros((1, 3)), np.cumsum(vel[:-1] * dt[:, None], axis=0)])
    line = p - u[:, None] * left - hw[:, None] * np.array([0.0, 0.0, 1.0]) - imu_height * ez
    return {
        "t": t,
        "s": s,
        "s_sigma": np.sqrt(np.maximum(psm[:, 0, 0], 0.0)),
        "v": v,
        "v_sigma": np.sqrt(np.maximum(psm[:, 1, 1], 0.0)),
        "bias": xsm[:, 2],
        "line": line,
        "u": u,
        "wall": hw,
        "yaw_rate": yaw_rate,
        "gyro_offset": bg,
        "tilt_error": tilt_err[:2],
    }


def rigid_plan_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation (2, 2) and shift (2,) taking src (n, 2) onto dst (n, 2), least squares
    (Kabsch: the SVD of the cross-covariance, no reflection)."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(u @ vt))
    r = (u @ np.diag([1.0, d]) @ vt).T
    return r, cd - r @ cs


def fuse(
    ests: list[dict[str, np.ndarray]],
    marks: tuple[tuple[str, float, float], ...],
    *,
    start_elevation: float | None = None,
    finish_elevation: float | None = None,
) -> dict[str, np.ndarray]:
    """Fuse the descents' estimates on a common station grid (module docstring, step 5):
    station, line xyz (mean), its plan and elevation sigma, speed, height on the wall and
    lateral offset (means and sigmas), and each descent's aligned line (k, n, 3)."""
    lo = max(math.ceil(float(e["s"][0])) for e in ests)
    hi = min(math.floor(float(e["s"][-1])) for e in ests)
    grid = np.arange(lo, hi + 1e-9, GRID_STEP)
    s_first, s_last = marks[0][1], marks[-1][1]
    lines, speeds, walls, lats = [], [], [], []
    for e in ests:
        s = np.maximum.accumulate(e["s"])
        keep = np.concatenate([[True], np.diff(s) > 1e-6])
        s = s[keep]
        lines.append(np.column_stack([np.interp(grid, s, e["line"][keep, i]) for i in range(3)]))
        speeds.append(np.interp(grid, s, e["v"][keep]))
        walls.append(np.interp(grid, s, e["wall"][keep]))
        lats.append(np.interp(grid, s, e["u"][keep]))
    ref = lines[0]
    for i, ln in enumerate(lines):
        r, sh = rigid_plan_fit(ln[:, :2], ref[:, :2])
        ln = ln.copy()
        ln[:, :2] = ln[:, :2] @ r.T + sh
        z0 = float(np.interp(s_first, grid, ln[:, 2]))
        # without a known start elevation the first timing point is at elevation 0
        ln[:, 2] += (start_elevation if start_elevation is not None else 0.0) - z0
        if finish_elevation is not None and s_last > s_first:
            z1 = float(np.interp(s_last, grid, ln[:, 2]))
            ln[:, 2] += (finish_elevation - z1) * (grid - s_first) / (s_last - s_first)
        lines[i] = ln
    stack = np.stack(lines)
    k = len(ests)
    mean = stack.mean(axis=0)
    spread = np.sqrt(((stack - mean) ** 2).sum(axis=0) / max(k - 1, 1))
    sq = math.sqrt(k)
    sp, wl, lt = np.stack(speeds), np.stack(walls), np.stack(lats)
    return {
        "station": grid,
        "xyz": mean,
        "plan_sigma": np.hypot(spread[:, 0], spread[:, 1]) / sq,
        "z_sigma": spread[:, 2] / sq,
        "speed": sp.mean(axis=0),
        "speed_sigma": sp.std(axis=0, ddof=1 if k > 1 else 0) / sq,
        "wall": wl.mean(axis=0),
        "wall_max": wl.max(axis=0),
        "wall_sigma": wl.std(axis=0, ddof=1 if k > 1 else 0) / sq,
        "lateral": lt.mean(axis=0),
        "lines": stack,
    }


def _extend(grid: np.ndarray, xyz: np.ndarray, extra: float) -> tuple[np.ndarray, np.ndarray]:
    """The line continued straight ``extra`` m at both ends (the direction of its end 5 m)."""
    n = max(int(round(extra / GRID_STEP)), 0)
    if n == 0:
        return grid, xyz
    k = min(5, len(grid) - 1)
    d0 = (xyz[0] - xyz[k]) / (grid[k] - grid[0])
    d1 = (xyz[-1] - xyz[-1 - k]) / (grid[-1] - grid[-1 - k])
    a = np.arange(n, 0, -1) * GRID_STEP
    b = np.arange(1, n + 1) * GRID_STEP
    g = np.concatenate([grid[0] - a, grid, grid[-1] + b])
    p = np.concatenate([xyz[0] + a[:, None] * d0, xyz, xyz[-1] + b[:, None] * d1])
    return g, p


def curve_parts(plan, fused: dict[str, np.ndarray]) -> list[dict]:
    """Per fitted curve: design speed (the fused speed in its arc, median), wall height
    (rule 8 from it, at least the highest point reached + WALL_MARGIN) and where from."""
    from .alignment import wall_rule

    out = []
    st = fused["station"]
    a = plan.station0
    for k, c in enumerate(plan.curves):
        a += plan.straights[k]
        in_arc = (st >= a + c.clothoid_in) & (st <= a + c.clothoid_in + c.arc)
        in_curve = (st >= a) & (st <= a + c.length)
        if not in_arc.any():
            in_arc = in_curve
        v = float(np.median(fused["speed"][in_arc])) if in_arc.any() else 20.0
        top = float(fused["wall_max"][in_curve].max()) if in_curve.any() else 0.0
        wall = max(wall_rule(v), top + WALL_MARGIN)
        out.append(
            {
                "design_speed": v,
                "design_speed_from": "the descents' speed in the arc (median)",
                "wall_height": wall,
                "wall_height_from": (
                    f"rule 8 from the design speed, at least the highest point reached "
                    f"({top:.2f} m) + {WALL_MARGIN:g} m"
                ),
                "sled_height_max": top,
            }
        )
        a += c.length
    return out


def fit_descents(
    paths: list[str | Path],
    timing: str | Path,
    *,
    start_elevation: float | None = None,
    finish_elevation: float | None = None,
    length: float | None = None,
    imu_height: float = IMU_HEIGHT,
) -> dict:
    """Read, smooth, fuse and fit: {"descents", "estimates", "fused", "plan", "table",
    "curves", "report"} (m, m/s)."""
    from .alignment import fit_elevation
    from .linefit import fit_plan

    descents = read_timing(timing, [read_descent(p) for p in paths])
    names = [d.name for d in descents]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise TrackSpecError("(command line)", "INPUT", "descent files of different names", dup)
    all_marks = sorted({(p, s) for d in descents for p, s, _ in d.marks}, key=lambda x: x[1])
    if length is not None:
        span = all_marks[-1][1] - all_marks[0][1]
        if abs(span - length) > 1.0:
            raise TrackSpecError(
                Path(timing).name,
                "station",
                f"the first and last timing points {length:g} m apart (--length)",
                f"{span:g} m",
            )
    ests = [smooth_descent(d, imu_height=imu_height) for d in descents]
    first = (all_marks[0][0], all_marks[0][1], 0.0)
    last = (all_marks[-1][0], all_marks[-1][1], 0.0)
    fused = fuse(
        ests,
        (first, last),
        start_elevation=start_elevation,
        finish_elevation=finish_elevation,
    )
    if len(fused["station"]) < 20:
        raise TrackSpecError(
            "(descents)", "station", "descents that share at least 20 m of track", len(fused)
        )
    g, p = _extend(fused["station"], fused["xyz"], EXTEND)
    # the fused line's wiggles shorter than a few metres (the offset's error where a
    # clothoid's section eases between the floor and the bowl) would read as short curves
    p = gaussian_filter1d(p, SMOOTH / GRID_STEP, axis=0, mode="nearest")
    # every FIT_STEP m (the fit's cost grows with the points; 2 m as a survey's)
    take = max(int(round(FIT_STEP / GRID_STEP)), 1)
    g, p = np.append(g[:-1:take], g[-1]), np.vstack([p[:-1:take], p[-1:]])
    plan = fit_plan(g, p[:, :2], noise=FIT_NOISE, merge_gap=MERGE_GAP)
    s0, s1 = plan.station0, plan.station0 + plan.length
    knots, zt, rz = fit_elevation(plan.stations, p[:, 2], s0, s1, robust=False)
    curves = curve_parts(plan, fused)
    rp = np.linalg.norm(plan.residuals, axis=1)
    lines = fused["lines"]
    per = []
    for d, e, ln in zip(descents, ests, lines, strict=True):
        dev = ln - fused["xyz"]
        per.append(
            {
                "descent": d.name,
                "points": len(d.marks),
                "speed_traps": len(d.traps),
                "gyro_offset_deg_s": [round(math.degrees(x), 4) for x in e["gyro_offset"]],
                "plan_from_fused_rms": float(np.sqrt(np.mean(np.sum(dev[:, :2] ** 2, axis=1)))),
                "elevation_from_fused_rms": float(np.sqrt(np.mean(dev[:, 2] ** 2))),
                "station_sigma_max": float(e["s_sigma"].max()),
            }
        )
    report = {
        "points": int(len(g)),
        "descents": len(descents),
        "plan_residual_rms": float(np.sqrt(np.mean(rp**2))),
        "plan_residual_max": float(rp.max()),
        "elevation_residual_rms": float(np.sqrt(np.mean(rz**2))),
        "elevation_residual_max": float(np.abs(rz).max()),
        "plan_sigma_rms": float(np.sqrt(np.mean(fused["plan_sigma"] ** 2))),
        "elevation_sigma_rms": float(np.sqrt(np.mean(fused["z_sigma"] ** 2))),
        "speed_sigma_rms": float(np.sqrt(np.mean(fused["speed_sigma"] ** 2))),
        "curves": len(plan.curves),
        "length": plan.length,
        "per_descent": per,
    }
    return {
        "descents": descents,
        "estimates": ests,
        "fused": fused,
        "plan": plan,
        "table": (knots, zt),
        "curves": curves,
        "report": report,
        "rz": rz,
        "marks": all_marks,
        "extended": (g, p),
    }


ESTIMATE_COLUMNS = (
    "station",
    "x",
    "y",
    "z",
    "plan_sigma",
    "z_sigma",
    "speed",
    "speed_sigma",
    "lateral",
    "wall_height",
    "wall_height_sigma",
)


def estimates_text(fused: dict[str, np.ndarray]) -> str:
    """CSV text of the fused estimates along the track (m, m/s; sigmas one standard
    deviation of the mean over descents)."""
    cols = (
        fused["station"],
        *fused["xyz"].T,
        fused["plan_sigma"],
        fused["z_sigma"],
        fused["speed"],
        fused["speed_sigma"],
        fused["lateral"],
        fused["wall"],
        fused["wall_sigma"],
    )
    lines = [",".join(ESTIMATE_COLUMNS)]
    lines += [",".join(f"{v:.4f}" for v in row) for row in zip(*cols, strict=True)]
    return "\n".join(lines) + "\n"
