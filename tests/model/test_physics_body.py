"""Body contact points (side bumpers / athlete) against the track wall: law, Jacobians,
energy, and a sled pushed sideways into a straight's wall."""

from __future__ import annotations

import numpy as np
import pytest

from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.model.kinematics import rotation
from skeleton_exudyn.model.sled import SledModel
from skeleton_exudyn.model.start import initial_state
from skeleton_exudyn.solvers import exudyn_backend as backend
from tests.support.trough import (
    perturb,
    potential_gradient,
    random_state,
    tangent_projector,
    trough_surface,
)

# body points raised to 5 cm above the centre of mass, so that against the channel's
# vertical wall (above the 0.125 m fillet) they meet a flat face
BODY = dict(bumper_stiffness=2.8e5, bumper_damping=2000.0, bumper_z=0.05)


def _against_right_wall(model: SledModel) -> tuple[np.ndarray, np.ndarray]:
    """A sled on the level channel with its right body points a few mm into the right wall,
    slightly rolled and yawed, moving 10 m/s along and 1 m/s towards the wall."""
    q = np.array([30.0, -0.603, 0.124, 1.0, 0.002, -0.003, 0.0005, 0.001])
    q[3:7] /= np.linalg.norm(q[3:7])
    qd = np.array([10.0, -1.0, -0.02, 0.0, 0.01, -0.02, 0.03, 0.0])
    qd[3:7] -= (qd[3:7] @ q[3:7]) * q[3:7]
    model.reset_warm(q)
    return q, qd


def _body_part(q, qd, on: SledModel, off: SledModel) -> np.ndarray:
    return on.generalized_forces(q, qd, 0.0, 0.0) - off.generalized_forces(q, qd, 0.0, 0.0)


def test_body_points_touch_the_wall_only_when_there():
    surf = trough_surface(0.0)
    model = SledModel(SledParams(**BODY), surf)
    q, qd = _against_right_wall(model)
    model.evaluate(q, qd)
    bc = model.body_contact()
    # right points (2, 4) in the fillet, left ones well above the floor and off the wall
    assert np.all(bc["gap"][[1, 3]] < 0.0) and np.all(bc["gap"][[0, 2]] > 0.05)
    assert np.all(bc["force"][[1, 3]] > 0.0) and np.all(bc["force"][[0, 2]] == 0.0)
    extra = model.body_contact_extra()
    assert extra["wall_contacts"] == 2.0
    assert extra["wall_force"] == pytest.approx(bc["force"].sum())
    # the thesis set-up has no body contact: same state, no force
    thesis = SledModel(SledParams.thesis(), surf)
    thesis.reset_warm(q)
    thesis.evaluate(q, qd)
    assert np.all(thesis.body_contact()["force"] == 0.0)
    assert thesis.body_contact_extra()["wall_force"] == 0.0


def test_body_force_pushes_off_the_wall_and_friction_opposes_sliding():
    surf = trough_surface(0.0)
    on = SledModel(SledParams(**BODY), surf)
    off = SledModel(SledParams(**{**BODY, "bumper_stiffness": 0.0}), surf)
    q, qd = _against_right_wall(on)
    off.reset_warm(q)
    f = _body_part(q, qd, on, off)
    assert f[1] > 0.0  # away from the right wall (+y)
    assert f[0] < 0.0  # friction against the 10 m/s forward slide
    n = on.body_contact()["force"].sum()
    assert -f[0] == pytest.approx(SledParams().mu_body * n, rel=0.05)


def test_body_force_jacobians_match_finite_differences():
    surf = trough_surface(0.0)
    on = SledModel(SledParams(**BODY), surf)
    off = SledModel(SledParams(**{**BODY, "bumper_stiffness": 0.0}), surf)
    q, qd = _against_right_wall(on)
    off.reset_warm(q)
    h = 1e-6
    eye = np.eye(8)
    dq_on, dqd_on = on.force_jacobians(q, qd, 0.0, 0.0)
    dq_off, dqd_off = off.force_jacobians(q, qd, 0.0, 0.0)
    dq, dqd = dq_on - dq_off, dqd_on - dqd_off
    fd_qd = np.column_stack(
        [
            (_body_part(q, qd + h * eye[j], on, off) - _body_part(q, qd - h * eye[j], on, off))
            / (2 * h)
            for j in range(8)
        ]
    )
    # velocity Jacobian: normal damping and friction direction, no geometric terms: exact
    assert np.allclose(dqd, fd_qd, rtol=1e-5, atol=1e-2)
    fd_q = np.column_stack(
        [
            (_body_part(perturb(q, j, h), qd, on, off) - _body_part(perturb(q, j, -h), qd, on, off))
            / (2 * h)
            for j in range(8)
        ]
    )
    p = tangent_projector(q)
    err = np.linalg.norm((dq - fd_q) @ p) / np.linalg.norm(fd_q @ p)
    assert err < 0.05  # main terms (normal stiffness); dJ/dq and dn/dq left out


def test_body_spring_is_the_potential_of_its_normal_force():
    """Without friction and damping, at rest, Q = -dE/dq holds with the body points in
    contact: the energy carries their spring potential."""
    p = SledParams(
        mu_front=0.0,
        mu_rear=0.0,
        cs_front=0.0,
        cs_rear=0.0,
        cd=0.0,
        frame_damping=0.0,
        mu_body=0.0,
        bumper_stiffness=2.8e5,
        bumper_damping=0.0,
        bumper_z=0.05,
    )
    surf = trough_surface(0.0)
    model = SledModel(p, surf, contact_damping=0.0)
    q, _ = _against_right_wall(model)
    rest = np.zeros(8)
    model.evaluate(q, rest)
    assert model.body_contact()["force"].sum() > 100.0
    qf = model.generalized_forces(q, rest, 0.0, 0.0)
    grad = potential_gradient(model, q)
    pr = tangent_projector(q)
    assert np.allclose(pr @ qf, -(pr @ grad), rtol=1e-5, atol=1e-2)


@pytest.mark.parametrize("v_lat", [2.0, 3.0])
def test_sled_pushed_sideways_into_the_wall_bounces_off_upright(monkeypatch, v_lat):
    """10 m/s along a level-floored 10 % channel, 0.45 m right of the centre, v_lat m/s
    towards the right wall: the body points take the impact, the sled comes back off the
    wall upright, and the total energy never rises."""

    def pushed(model, surface, start):
        q, qd = initial_state(model, surface, start)
        qd[1] -= v_lat
        return q, qd

    monkeypatch.setattr(backend, "initial_state", pushed)
    st = backend.ExudynStepper(
        trough_surface(0.1),
        SledParams(bumper_stiffness=2.8e5),
        StartSpec(station=35.0, speed=10.0, lateral=-0.45),
        SolverSpec(contact="compliant"),
    )
    state, diag = st.reset()
    energy, roll, vy, wall = [diag.energy], [], [], []
    for _ in range(150):
        state, diag = st.step(0.0, 0.0)
        energy.append(diag.energy)
        roll.append(np.degrees(np.arcsin(rotation(state.quat)[2, 1])))
        vy.append(state.vel[1])
        wall.append(diag.extra["wall_force"])
    wall = np.array(wall)
    assert wall.max() > 1000.0  # the body took the impact
    first = int(np.argmax(wall > 0.0))
    assert np.max(vy[first:]) > 0.2  # and the sled came back off the wall
    assert np.max(np.abs(roll)) < 35.0  # upright
    assert diag.u > -0.55  # away from the wall at the end
    e = np.array(energy)
    assert np.all(np.diff(e) < 5e-4 * abs(e[0]))
    assert e[-1] < e[0] - 0.2 * abs(e[0])  # the impact and sliding dissipate


def test_input_driven_toe_turns_the_runners_by_the_inputs_static_twist():
    """toe_from_input = 1: the runner directions turn by +-toe M_alpha / k_frame (front +,
    rear -) whatever alpha is; 0: by +-toe alpha (passive), whatever the input."""
    surf = trough_surface(0.0)
    q = np.array([30.0, 0.0, 0.124, 1.0, 0.0, 0.0, 0.0, 0.004])
    qd = np.array([10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    for share in (0.0, 1.0):
        p = SledParams(toe_from_input=share)
        model = SledModel(p, surf)
        model.reset_warm(q)
        m_alpha = 60.0
        model.evaluate(q, qd, m_alpha, 0.0)
        t = model._T.copy()
        yaw = np.arctan2(t[:, 1], t[:, 0])
        twist = m_alpha / p.frame_stiffness if share else q[7]
        np.testing.assert_allclose(
            yaw, p.toe_per_alpha * twist * np.array([1, 1, -1, -1]), atol=1e-9
        )
    with pytest.raises(ValueError, match="toe_from_input"):
        SledParams(toe_from_input=1.5)


@pytest.mark.parametrize("share", [0.0, 1.0])
def test_force_jacobians_with_input_driven_toe_match_finite_differences(share):
    rng = np.random.default_rng(22)
    surf = trough_surface()
    model = SledModel(SledParams(toe_from_input=share), surf)
    q, qd = random_state(rng, surf, model)
    args = (40.0, 5.0)
    dq, _ = model.force_jacobians(q, qd, *args)
    h = 1e-6
    fd_q = np.column_stack(
        [
            (
                model.generalized_forces(perturb(q, j, h), qd, *args)
                - model.generalized_forces(perturb(q, j, -h), qd, *args)
            )
            / (2 * h)
            for j in range(8)
        ]
    )
    # the alpha column: passive toe turns the friction with alpha, input-driven toe does not
    np.testing.assert_allclose(
        dq[:, 7], fd_q[:, 7], rtol=0.02, atol=0.02 * np.abs(fd_q[:, 7]).max() + 1e-6
    )
