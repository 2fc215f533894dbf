"""Synthetic straight channels (troughs) for the model and solver tests.

``trough_surface`` builds a straight inclined channel (floor, fillet arcs, vertical walls)
as a SectionGrid and the product's Surface through it, so every test uses the product's
closest-point kernel. The section is ``track_builder.synthetic``'s shape (flat floor,
quarter-circle fillets, vertical walls) swept along its (banked) straight path, with this
channel's own dimensions and sampling: a 1.4 m floor, 0.8 m of wall above each fillet
(the standard section has 1.25 m and 0.475 m) and dense fillet sampling; the model and
solver tests' states and tolerances were set on this channel. ``random_state``, ``perturb``
and ``tangent_projector`` serve the finite-difference checks of the model's Jacobians.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from skeleton_exudyn.model.sled import SledModel
from track_builder.grid import SectionGrid
from track_builder.surface import Surface
from track_builder.synthetic import standard_profile_yz, straight_path, swept_grid

FLOOR_HALF = 0.7  # m, half width of the flat floor
FILLET = 0.125  # m, fillet radius
WALL = 0.8  # m, straight wall height above the fillet


def _profile_w(
    wall: float = WALL, n_floor: int = 40, n_fillet: int = 14, n_wall: int = 6
) -> np.ndarray:
    """Cross-section parameter w (arc length from the centre, + left), dense at the fillets."""
    arc = 0.5 * np.pi * FILLET
    floor = np.linspace(0.0, FLOOR_HALF, n_floor // 2 + 1)
    fillet = FLOOR_HALF + np.linspace(0.0, arc, n_fillet + 1)[1:]
    straight = FLOOR_HALF + arc + np.linspace(0.0, wall, n_wall + 1)[1:]
    half = np.concatenate([floor, fillet, straight])
    return np.concatenate([-half[:0:-1], half])


def trough_grid(
    slope: float = 0.1,
    length: float = 700.0,
    ds: float = 0.5,
    wall: float = WALL,
    bank: float = 0.0,
) -> SectionGrid:
    """Straight channel falling ``slope`` (rise/run) along +X, sections every ``ds`` m;
    ``wall`` m of straight wall above each fillet; the section turned by ``bank`` rad about
    the track direction (positive: the left side up)."""
    s = np.arange(0.0, length + 0.5 * ds, ds)
    w = _profile_w(wall)
    yz = standard_profile_yz(w, FLOOR_HALF, FILLET)
    return swept_grid(s, w, yz, straight_path(np.arctan(slope), bank))


_CACHE: dict = {}


def trough_surface(slope: float = 0.1, wall: float = WALL, bank: float = 0.0) -> Surface:
    """Cached Surface of ``trough_grid(slope, wall=wall, bank=bank)``."""
    key = (slope, wall, bank)
    if key not in _CACHE:
        _CACHE[key] = Surface(trough_grid(slope, wall=wall, bank=bank))
    return _CACHE[key]


def random_state(
    rng: np.random.Generator, surface: Surface, model: SledModel, speed: float = 10.0
) -> tuple[np.ndarray, np.ndarray]:
    """A sled state near the floor with a random small attitude and random velocities."""
    th = np.arctan(0.1)
    e = Rotation.from_euler("xyz", rng.normal(0, 0.002, 3)).as_quat()  # scalar last
    base = Rotation.from_euler("y", th)
    e = (base * Rotation.from_quat(e)).as_quat()
    q = np.zeros(8)
    q[3:7] = np.roll(e, 1)
    s0 = 30.0
    q[:3] = [s0 * np.cos(th), rng.normal(0, 0.1), -s0 * np.sin(th)]
    q[:3] += model.params.c * np.array([np.sin(th), 0.0, np.cos(th)])
    q[:3] -= 0.003 * np.array([np.sin(th), 0.0, np.cos(th)])
    q[7] = rng.normal(0, 0.002)
    qd = rng.normal(0, 0.2, 8)
    qd[:3] += speed * np.array([np.cos(th), 0.0, -np.sin(th)])
    qd[3:7] -= (qd[3:7] @ q[3:7]) * q[3:7]
    model.reset_warm(q)
    return q, qd


def perturb(q: np.ndarray, j: int, h: float) -> np.ndarray:
    """q with coordinate j moved by h; Euler parameters renormalized (a tangent move)."""
    out = q.copy()
    out[j] += h
    out[3:7] /= np.linalg.norm(out[3:7])
    return out


def tangent_projector(q: np.ndarray) -> np.ndarray:
    """Projector (8, 8) onto the coordinates' tangent space (Euler parameters kept unit)."""
    e = q[3:7]
    p = np.eye(8)
    p[3:7, 3:7] -= np.outer(e, e)
    return p


def potential_gradient(model: SledModel, q: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """Central-difference gradient (8,) of the model's potential energy at rest at q, J per
    coordinate unit (m or 1)."""
    rest = np.zeros(8)
    return np.array(
        [
            (model.energy(perturb(q, j, h), rest) - model.energy(perturb(q, j, -h), rest)) / (2 * h)
            for j in range(8)
        ]
    )
