"""Cameras of the 3D view: the athlete's eye, a chase camera and a top view (numpy only).

A :class:`Camera` is an eye point, a forward and an up direction in frame N and a horizontal
field of view; it gives the OpenGL view and projection matrices and projects world points to
pixels with the same pinhole model (so tests can say where something must appear). The rigs
place the camera from a :class:`skeleton_exudyn.ui.render.ViewState` and the track's profile
line (:class:`TrackLine`): the eye camera follows the sled's frame B (eq. 4.1 head point), the
chase and top cameras follow the track's direction at the sled's station, so they do not
swing with every yaw of the sled.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from skeleton_exudyn.analysis.telemetry import rotation_matrices

CAMERAS = ("eye", "chase", "top")


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    eye : (3,) m, frame N.  forward, up : (3,) directions (up need not be orthogonal to
    forward).  fov : horizontal field of view, deg.  size : picture (width, height), px.
    near, far : clipping distances along forward, m.
    """

    eye: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    fov: float
    size: tuple[int, int]
    near: float = 0.05
    far: float = 400.0

    def basis(self) -> np.ndarray:
        """Rows right, up, back (OpenGL camera axes x, y, z) in frame N (worked out once
        per camera: a picture asks for it three times)."""
        b = self.__dict__.get("_basis")
        if b is None:
            f = np.asarray(self.forward, dtype=float)
            f = f / math.sqrt(f @ f)
            r = _cross(f, np.asarray(self.up, dtype=float))
            n = math.sqrt(r @ r)
            if n < 1e-9:  # up along forward: any perpendicular
                r = _cross(f, np.array([1.0, 0.0, 0.0] if abs(f[0]) < 0.9 else [0.0, 1.0, 0.0]))
                n = math.sqrt(r @ r)
            r = r / n
            b = np.stack([r, _cross(r, f), -f])
            object.__setattr__(self, "_basis", b)  # frozen: the cache is not a field
        return b.copy()

    def view_matrix(self) -> np.ndarray:
        """4x4 world -> camera (column-vector convention)."""
        b = self.basis()
        m = np.eye(4)
        m[:3, :3] = b
        m[:3, 3] = -b @ np.asarray(self.eye, dtype=float)
        return m

    @property
    def focal(self) -> float:
        """Focal length, px (same for x and y: square pixels)."""
        return 0.5 * self.size[0] / math.tan(math.radians(self.fov) / 2.0)

    def projection_matrix(self, flip_y: bool = True) -> np.ndarray:
        """4x4 OpenGL perspective; ``flip_y`` puts the picture's top row first in memory
        (what a pygame surface wants from a framebuffer read)."""
        w, h = self.size
        n, f = self.near, self.far
        p = np.zeros((4, 4))
        p[0, 0] = 2.0 * self.focal / w
        p[1, 1] = 2.0 * self.focal / h * (-1.0 if flip_y else 1.0)
        p[2, 2] = (f + n) / (n - f)
        p[2, 3] = 2.0 * f * n / (n - f)
        p[3, 2] = -1.0
        return p

    def sees(self, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """Which spheres (centres (n, 3), radii (n,), m, frame N) reach into the view
        frustum (between near and far, within the picture's four edges): (n,) bool."""
        cam = (np.asarray(centres, dtype=float) - np.asarray(self.eye, dtype=float)) @ (
            self.basis().T
        )
        r = np.asarray(radii, dtype=float)
        depth = -cam[:, 2]
        ok = (depth + r > self.near) & (depth - r < self.far)
        for half, axis in ((0.5 * self.size[0], 0), (0.5 * self.size[1], 1)):
            a = math.atan2(half, self.focal)  # half opening angle
            ca, sa = math.cos(a), math.sin(a)
            # distance inside each of the two side planes through the eye
            ok &= (sa * depth - ca * cam[:, axis] > -r) & (sa * depth + ca * cam[:, axis] > -r)
        return ok

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) (x right, y down from the top-left corner) and depth along
        forward (..., ) m of world points (..., 3); depth <= near means not drawn."""
        pts = np.asarray(points, dtype=float)
        cam = (pts - np.asarray(self.eye, dtype=float)) @ self.basis().T
        depth = -cam[..., 2]
        d = np.where(np.abs(depth) < 1e-9, 1e-9, depth)
        px = 0.5 * self.size[0] + self.focal * cam[..., 0] / d
        py = 0.5 * self.size[1] - self.focal * cam[..., 1] / d
        return np.stack([px, py], axis=-1), depth


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cross product of two 3-vectors (``np.cross`` without its axis handling)."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


class TrackLine:
    """The profile line of a section grid, for placing cameras and signs.

    points : (K, I, 3) section points, m; s : (K,) stations, m; w : (I,) lateral parameter.
    """

    def __init__(self, s: np.ndarray, w: np.ndarray, points: np.ndarray) -> None:
        self.s = np.asarray(s, dtype=float)
        self.centre = np.asarray(points, dtype=float)[:, int(np.argmin(np.abs(w))), :]
        self.right_top = np.asarray(points[:, 0, :], dtype=float)
        self.left_top = np.asarray(points[:, -1, :], dtype=float)

    def point(self, station: float) -> np.ndarray:
        """Profile-line point at ``station`` (linear between sections, held at the ends:
        ``np.interp`` per coordinate), m."""
        s = self.s
        if station <= s[0]:
            return self.centre[0].copy()
        if station >= s[-1]:
            return self.centre[-1].copy()
        k = int(np.searchsorted(s, station, side="right")) - 1
        c0, c1 = self.centre[k], self.centre[k + 1]
        return (c1 - c0) / (s[k + 1] - s[k]) * (station - s[k]) + c0

    def direction(self, station: float, back: float = 3.0, ahead: float = 3.0) -> np.ndarray:
        """Unit direction of the line from ``station - back`` to ``station + ahead``."""
        a, b = self.point(station - back), self.point(station + ahead)
        d = b - a
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])

    def minimap_xy(self) -> np.ndarray:
        """(K, 2) horizontal profile-line points, m."""
        return self.centre[:, :2]


def shake_offset(t: float, speed: float, amplitude: float) -> np.ndarray:
    """Camera shake (right, up) in m at sim time ``t``: a sum of incommensurate sines (so
    a replay shakes the same way), scaled by ``amplitude`` x (speed / 30 m/s)^2."""
    if amplitude <= 0.0:
        return np.zeros(2)
    k = amplitude * (speed / 30.0) ** 2
    x = math.sin(37.1 * t) * 0.6 + math.sin(61.7 * t + 1.3) * 0.4
    y = math.sin(43.3 * t + 0.7) * 0.6 + math.sin(71.9 * t + 2.1) * 0.4
    return k * np.array([x, y])


@dataclass
class CameraRig:
    """Places the cameras from a view state.

    eye_offset : head point in frame B (eq. 4.1's (0.5, 0, 0) plus the eyes' height above
    the centre of mass), m.  fov : athlete's-eye horizontal field of view, deg (chase and
    top use ``chase_fov``, ``top_fov``).  shake : camera-shake amplitude, m at 30 m/s.
    chase_back, chase_up : chase camera distance behind and above the sled, m.
    top_height : top camera height above the sled, m.  speed_fov : degrees the eye and
    chase cameras' field of view widens at 40 m/s (linear in speed; 0 = fixed).
    """

    fov: float = 90.0
    chase_fov: float = 70.0
    top_fov: float = 60.0
    shake: float = 0.0
    eye_offset: tuple[float, float, float] = (0.5, 0.0, 0.12)
    chase_back: float = 5.0
    chase_up: float = 1.8
    top_height: float = 32.0
    speed_fov: float = 0.0

    def camera(
        self,
        kind: str,
        line: TrackLine,
        size: tuple[int, int],
        t: float,
        pos: np.ndarray,
        quat: np.ndarray,
        vel: np.ndarray,
        s: float,
    ) -> Camera:
        """The camera ``kind`` (one of :data:`CAMERAS`) of a sled at ``pos`` (m), ``quat``
        (scalar first), ``vel`` (m/s) and station ``s`` (m) at time ``t`` (s)."""
        pos = np.asarray(pos, dtype=float)
        speed = float(np.linalg.norm(vel))
        if kind == "eye":
            rot = rotation_matrices(np.asarray(quat, dtype=float)[None])[0]
            eye = pos + rot @ np.asarray(self.eye_offset, dtype=float)
            fwd, up = rot[:, 0], rot[:, 2]
            fov = self.fov
        elif kind == "chase":
            d = line.direction(s, back=6.0, ahead=2.0)
            horiz = np.array([d[0], d[1], 0.0])
            horiz /= max(float(np.linalg.norm(horiz)), 1e-9)
            eye = pos - self.chase_back * d + np.array([0.0, 0.0, self.chase_up])
            target = pos + 2.5 * d + np.array([0.0, 0.0, 0.2])
            fwd, up = target - eye, np.array([0.0, 0.0, 1.0])
            fov = self.chase_fov
        elif kind == "top":
            d = line.direction(s, back=10.0, ahead=10.0)
            horiz = np.array([d[0], d[1], 0.0])
            horiz /= max(float(np.linalg.norm(horiz)), 1e-9)
            eye = pos + np.array([0.0, 0.0, self.top_height]) + 4.0 * horiz
            fwd, up = np.array([0.0, 0.0, -1.0]), horiz
            fov = self.top_fov
        else:
            raise ValueError(f"camera must be one of {CAMERAS}, got {kind!r}")
        if kind != "top":
            fov = min(fov + self.speed_fov * speed / 40.0, 150.0)
        cam = Camera(eye, fwd, up, fov, size)
        if self.shake > 0.0 and kind != "top":
            b = cam.basis()
            dx, dy = shake_offset(t, speed, self.shake)
            cam = Camera(eye + dx * b[0] + dy * b[1], fwd, up, fov, size)
        return cam
