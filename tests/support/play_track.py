"""A synthetic banked track and a point-mass stepper for the play/replay tests (the track
itself is checked in tests/ui/test_play_track.py).

The track: a 10 % downhill straight, a banked left curve of radius 40 m turning 90 degrees,
and a straight again, with the standard cross-section (1.25 m floor, 0.125 m fillets, walls
0.475 m high) sampled at 80 points. The stepper slides a point along its profile line with
gravity, friction and drag along the track, and lets the steering moments move it across
the floor, so tests see exactly which moments reached the model.
"""

from __future__ import annotations

import numpy as np

from skeleton_exudyn.core.errors import LeftTrack
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from track_builder.grid import SectionGrid
from track_builder.synthetic import standard_profile_yz

G = 9.81
SLOPE = 0.10
RADIUS = 40.0
BANK = np.radians(15.0)
STRAIGHT1, CURVE_LEN, STRAIGHT2 = 60.0, RADIUS * np.pi / 2, 80.0


def section_profile(n: int = 80) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standard straight section: (w, lateral, height) of n points, right wall top first."""
    half_floor, r, wall = 0.625, 0.125, 0.475
    # one half, from the centre outwards: floor, fillet, wall up to 0.475 m
    total = half_floor + np.pi / 2 * r + (wall - r)
    m = n // 2
    w = (np.arange(m) + 0.5) * total / (m - 0.5)  # evenly spaced, last one at the wall top
    w_all = np.concatenate([-w[::-1], w])
    yz = standard_profile_yz(w_all, half_floor, r)
    return w_all, yz[:, 0], yz[:, 1]


def centre_frame(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Profile line point (n, 3), forward (n, 3), left (n, 3), up (n, 3) at stations s (n,)."""
    s = np.asarray(s, dtype=float)
    heading = np.clip((s - STRAIGHT1) / RADIUS, 0.0, np.pi / 2)
    in_curve = (s > STRAIGHT1) & (s < STRAIGHT1 + CURVE_LEN)
    x = np.where(s <= STRAIGHT1, s, STRAIGHT1 + RADIUS * np.sin(heading))
    y = np.where(s <= STRAIGHT1, 0.0, RADIUS * (1 - np.cos(heading)))
    after = s >= STRAIGHT1 + CURVE_LEN
    x = np.where(after, STRAIGHT1 + RADIUS, x)
    y = np.where(after, RADIUS + (s - STRAIGHT1 - CURVE_LEN), y)
    z = -SLOPE * s
    horiz = np.stack([np.cos(heading), np.sin(heading), np.zeros_like(s)], axis=1)
    fwd = horiz + np.array([0.0, 0.0, -SLOPE])
    fwd /= np.linalg.norm(fwd, axis=1, keepdims=True)
    left0 = np.stack([-np.sin(heading), np.cos(heading), np.zeros_like(s)], axis=1)
    up0 = np.cross(fwd, left0)
    bank = np.where(in_curve, BANK, 0.0)[:, None]
    # banking of a left curve lifts the outer (right) side: rotate left/up about forward
    left = np.cos(bank) * left0 - np.sin(bank) * up0
    up = np.sin(bank) * left0 + np.cos(bank) * up0
    return np.stack([x, y, z], axis=1), fwd, left, up


def make_grid(ds: float = 0.25) -> SectionGrid:
    """The synthetic track's section grid, sections every ``ds`` m."""
    s = np.arange(0.0, STRAIGHT1 + CURVE_LEN + STRAIGHT2, ds)
    w, lat, h = section_profile()
    c, _, left, up = centre_frame(s)
    pts = c[:, None, :] + lat[None, :, None] * left[:, None, :] + h[None, :, None] * up[:, None, :]
    u = np.broadcast_to(w, (len(s), len(w))).copy()
    return SectionGrid(s=s, w=w, points=pts, u=u, segment=np.zeros(len(s), dtype=int))


TIMING = (("T1", 50.0), ("T2", 100.0), ("T3", 150.0))
FINISH = 180.0


def frame_quat(fwd: np.ndarray, left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Euler parameters (scalar first) of the frame whose columns are fwd, left, up."""
    r = np.stack([fwd, left, up], axis=1)
    w = np.sqrt(max(1.0 + np.trace(r), 1e-12)) / 2
    return np.array(
        [
            w,
            (r[2, 1] - r[1, 2]) / (4 * w),
            (r[0, 2] - r[2, 0]) / (4 * w),
            (r[1, 0] - r[0, 1]) / (4 * w),
        ]
    )


class SlidingPoint:
    """A point of mass 115 kg sliding along the synthetic track (tests' stepper).

    Along the track: g sin(slope) - mu g - k v^2. Across it: the lateral velocity follows
    the steering, du/dt = 0.002 m/s per N m of M_alpha + 0.02 per N m of M_HS (+ left).
    Raises LeftTrack when |u| passes 0.6 m. Records every moment pair it was given.
    """

    backend = "sliding_point"

    def __init__(self, dt: float = 0.01, start: float = 10.0, speed: float = 11.0) -> None:
        self.dt, self.start, self.speed0 = dt, start, speed
        self.received: list[tuple[float, float]] = []
        self.reset()

    def _out(self) -> tuple[SledState, StepDiagnostics]:
        c, fwd, left, up = centre_frame(np.array([self.s]))
        pos = c[0] + self.u * left[0] + 0.125 * up[0]
        vel = self.v * fwd[0] + self.u_dot * left[0]
        state = SledState(
            self.t, pos, frame_quat(fwd[0], left[0], up[0]), vel, np.zeros(3), 0.0, 0.0
        )
        energy = 0.5 * 115.0 * float(vel @ vel) + 115.0 * G * float(pos[2])
        diag = StepDiagnostics(
            lam=np.full(4, 115.0 * G / 4),
            delta=np.zeros(4),
            iterations=1,
            step_wall=1e-5,
            energy=energy,
            s=self.s,
            u=self.u,
            gap=np.zeros(4),
        )
        return state, diag

    def reset(self) -> tuple[SledState, StepDiagnostics]:
        self.t, self.s, self.v, self.u, self.u_dot = 0.0, self.start, self.speed0, 0.0, 0.0
        return self._out()

    def step(self, m_alpha: float, m_hs: float) -> tuple[SledState, StepDiagnostics]:
        self.received.append((m_alpha, m_hs))
        acc = G * SLOPE - 0.01 * G - 0.004 * self.v**2
        self.v += acc * self.dt
        self.s += self.v * self.dt
        self.u_dot = 0.002 * m_alpha + 0.02 * m_hs
        self.u += self.u_dot * self.dt
        self.t = round(self.t + self.dt, 12)
        if abs(self.u) > 0.6:
            raise LeftTrack("ran up the wall", self.t, self.s)
        return self._out()
