"""One descent's estimate: gyro attitude, station and speed by an RTS smoother (steps 1-4)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from ..sections import parametric_section, section_u, wall_inclination
from .descentcsv import Descent, G

FLOOR_TILT = math.radians(10.0)  # below it the offset fades to 0 (the floor)
IMU_HEIGHT = 0.125  # m: the thesis sled's reference point above the runners (params.c)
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
    offset u (+ left) and height on the wall, all m, m/s (:mod:`.descents`, steps 1-4)."""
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
