"""Exudyn backend on the banked_curve track (R = 25 m arc): equilibrium roll and normal load."""

from __future__ import annotations

import numpy as np
import pytest

from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.model.kinematics import rotation
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper

track_mod = pytest.importorskip("track_builder.track")

RADIUS = 25.0
STATION = 150.0  # m, inside the arc (101.6 .. 261.6 m)


@pytest.fixture(scope="module")
def surface():
    return track_mod.load_track("banked_curve").surface


def _circle_radius(xy: np.ndarray) -> float:
    """Radius (m) of the least-squares circle through points xy (n, 2)."""
    a = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    cx, cy, c = np.linalg.lstsq(a, (xy**2).sum(axis=1), rcond=None)[0]
    return float(np.sqrt(c + cx * cx + cy * cy))


@pytest.mark.parametrize("contact", ["compliant", "bilateral"])
@pytest.mark.parametrize("speed", [20.0, 25.0, 30.0])
def test_settled_roll_and_normal_load_in_the_banked_arc(surface, contact, speed):
    """Started in the arc at the wall height of the equilibrium bank, the sled settles at the
    roll atan(v^2 / (g R)) within 2 degrees (R = 25 m; within 1.5 degrees for the radius of
    its own path, which runs up the outer wall) and its normal-force sum is
    m sqrt(g^2 + (v^2/R)^2) within 3 % for the path radius.

    Project defaults except the runner toe (toe_per_alpha = 0): with the toe coupling the
    curve equilibrium oscillates (see the backend's notes); and the thesis runner law, whose
    soft lateral coefficients (1.5 / 3.5 per rad) let the unsteered sled slide to its
    equilibrium height. With the blade law's stiff runners (10 / 20) an unsteered sled holds
    the height its runners carry it to (4.6 degrees off at 20 m/s, held by lateral force)."""
    params = SledParams(toe_per_alpha=0.0, runner_law="thesis")
    roll_eq = np.arctan(speed**2 / (G * RADIUS))
    start = StartSpec(
        station=STATION, speed=speed, lateral=surface.lateral_at_bank(STATION, roll_eq)
    )
    st = ExudynStepper(surface, params, start, SolverSpec(contact=contact))
    st.reset()
    rows = [st.step(0.0, 0.0) for _ in range(250)]
    last = rows[-100:]
    roll = np.array([np.arccos(rotation(s.quat)[2, 2]) for s, _ in last])
    v = np.mean([np.linalg.norm(s.vel) for s, _ in last])
    r_path = _circle_radius(np.array([s.pos[:2] for s, _ in last]))
    assert RADIUS < r_path < RADIUS + 4.0
    assert abs(np.degrees(roll.mean() - roll_eq)) < 2.0
    assert abs(np.degrees(roll.mean() - np.arctan(v * v / (G * r_path)))) < 1.5
    assert np.degrees(roll.std()) < 1.0
    total = np.mean([d.lam.sum() for _, d in last])
    expected = params.mass * np.sqrt(G**2 + (v * v / r_path) ** 2)
    assert abs(total - expected) < 0.03 * expected
    assert all(d.extra["tension"] == 0 for _, d in rows)
