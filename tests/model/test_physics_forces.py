"""Force laws, generalized forces, their Jacobians and the energy of the sled model."""

from __future__ import annotations

import numpy as np
import pytest

from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.model.laws import (
    damping_ramp_nb,
    normal_law_nb,
    saturate_nb,
    smooth_max0_integral_nb,
    smooth_max0_nb,
)
from skeleton_exudyn.model.sled import SledModel
from tests.support.trough import (
    perturb,
    potential_gradient,
    random_state,
    tangent_projector,
    trough_surface,
)


@pytest.mark.parametrize("law", ["smax", "sat", "ramp"])
def test_scalar_laws_are_c1_with_exact_slopes(law):
    f = {
        "smax": lambda x: smooth_max0_nb(x, 20.0),
        "sat": lambda x: saturate_nb(x, 1.0, 0.1),
        "ramp": lambda x: damping_ramp_nb(x, 5e-4),
    }[law]
    span = {"smax": 60.0, "sat": 1.5, "ramp": 1e-3}[law]
    xs = np.linspace(-span, span, 2001)
    vals = np.array([f(x) for x in xs])
    h = span * 1e-7
    fd = np.array([(f(x + h)[0] - f(x - h)[0]) / (2 * h) for x in xs])
    top = np.max(np.abs(vals[:, 1]))
    assert np.allclose(vals[:, 1], fd, atol=1e-5 * top)
    # slope continuous: no jump between neighbours of the fine grid
    assert np.max(np.abs(np.diff(vals[:, 1]))) < 0.01 * top
    if law == "smax":
        assert f(-21.0) == (0.0, 0.0) and f(100.0) == (100.0, 1.0)
    if law == "sat":
        assert f(5.0)[0] == 1.0 and f(-5.0)[0] == -1.0 and f(0.5) == (0.5, 1.0)


def test_normal_law_is_one_sided_and_damped_only_in_contact():
    kn, cn = 2.8e5, 2000.0
    assert normal_law_nb(-0.01, -5.0, kn, cn, 5e-4, 20.0)[0] == 0.0  # lifted: no force
    assert normal_law_nb(1e-4, -5.0, kn, cn, 5e-4, 20.0)[0] == 0.0  # leaving: never pulls
    assert normal_law_nb(0.0, 0.0, kn, cn, 5e-4, 20.0)[0] == pytest.approx(5.0)  # blend
    n, _, dr = normal_law_nb(1e-3, 0.1, kn, cn, 5e-4, 20.0)
    assert n == pytest.approx(kn * 1e-3 + cn * 0.1)
    assert dr == pytest.approx(cn)


def test_spring_potential_is_the_integral_of_the_force():
    xs = np.linspace(-40.0, 80.0, 500)
    h = 1e-4
    for x in xs:
        d = (smooth_max0_integral_nb(x + h, 20.0) - smooth_max0_integral_nb(x - h, 20.0)) / (2 * h)
        assert d == pytest.approx(smooth_max0_nb(x, 20.0)[0], abs=1e-6)


@pytest.mark.parametrize("seed", [11, 12])
def test_normal_force_jacobians_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    surf = trough_surface()
    model = SledModel(SledParams(), surf)
    q, qd = random_state(rng, surf, model)
    # dN/dqd is exact for any state; dN/dq is exact at rest (no convective damping terms)
    n0, _, dnqd = model.normal_forces(q, qd)
    assert np.all(n0 > 0)
    h = 1e-6
    fd = np.column_stack(
        [
            (
                model.normal_forces(q, qd + h * np.eye(8)[j])[0]
                - model.normal_forces(q, qd - h * np.eye(8)[j])[0]
            )
            / (2 * h)
            for j in range(8)
        ]
    )
    assert np.allclose(dnqd, fd, rtol=1e-6, atol=1e-4)
    rest = np.zeros(8)
    _, dnq, _ = model.normal_forces(q, rest)
    fd = np.column_stack(
        [
            (
                model.normal_forces(perturb(q, j, h), rest)[0]
                - model.normal_forces(perturb(q, j, -h), rest)[0]
            )
            / (2 * h)
            for j in range(8)
        ]
    )
    p = tangent_projector(q)
    assert np.allclose(dnq @ p, fd @ p, rtol=1e-5, atol=1e-2)


@pytest.mark.parametrize("contact", ["compliant", "bilateral"])
def test_force_jacobians_match_finite_differences(contact):
    rng = np.random.default_rng(21)
    surf = trough_surface()
    model = SledModel(SledParams(), surf, contact=contact)
    q, qd = random_state(rng, surf, model)
    lam = np.array([300.0, 250.0, 270.0, 290.0]) if contact == "bilateral" else None
    args = (40.0, 5.0, lam)
    dq, dqd = model.force_jacobians(q, qd, *args)
    h = 1e-6
    eye = np.eye(8)
    fd_qd = np.column_stack(
        [
            (
                model.generalized_forces(q, qd + h * eye[j], *args)
                - model.generalized_forces(q, qd - h * eye[j], *args)
            )
            / (2 * h)
            for j in range(8)
        ]
    )
    # the velocity Jacobian has no geometric terms left out: it is exact
    assert np.allclose(dqd, fd_qd, rtol=1e-5, atol=1e-3)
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
    p = tangent_projector(q)
    err = np.linalg.norm((dq - fd_q) @ p) / np.linalg.norm(fd_q @ p)
    # main terms only (dJ/dq and dn/dq geometric terms left out)
    assert err < 0.02


def test_compliant_forces_are_bilateral_forces_plus_the_normal_force_term():
    """One law set: compliant Q = bilateral Q with lam = N, plus C_q^T N; and the friction
    matrix W gives the friction part (thesis eq. 3.12)."""
    rng = np.random.default_rng(31)
    surf = trough_surface()
    comp = SledModel(SledParams(), surf)
    bil = SledModel(SledParams(), surf, contact="bilateral")
    q, qd = random_state(rng, surf, comp)
    bil.reset_warm(q)
    n, _, _ = comp.normal_forces(q, qd)
    qc = comp.generalized_forces(q, qd, 30.0, -4.0)
    qb = bil.generalized_forces(q, qd, 30.0, -4.0, lam=n)
    _, cq = comp.constraint(q)
    assert np.allclose(qc, qb + cq.T @ n, atol=1e-9)
    w = bil.friction_matrix(q, qd)
    q0 = bil.generalized_forces(q, qd, 30.0, -4.0, lam=np.zeros(4))
    assert np.allclose(qb - q0, w @ n, atol=1e-9)
    # the thesis sign rule: friction uses |lambda|
    assert np.allclose(bil.generalized_forces(q, qd, 30.0, -4.0, lam=-n), qb, atol=1e-12)


def test_energy_gradient_is_minus_the_conservative_forces():
    """Without friction, drag and damping at rest, Q = -dE/dq (gravity, contact and frame
    springs are the potential of the energy)."""
    p = SledParams(mu_front=0.0, mu_rear=0.0, cs_front=0.0, cs_rear=0.0, cd=0.0, frame_damping=0.0)
    rng = np.random.default_rng(41)
    surf = trough_surface()
    model = SledModel(p, surf, contact_damping=0.0)
    q, _ = random_state(rng, surf, model)
    rest = np.zeros(8)
    qf = model.generalized_forces(q, rest, 0.0, 0.0)
    grad = potential_gradient(model, q)
    pr = tangent_projector(q)
    assert np.allclose(pr @ qf, -(pr @ grad), rtol=1e-5, atol=1e-3)


def test_steering_moments_have_the_design_signs():
    """Shifting load from contacts 1, 4 to 2, 3 (what M_alpha > 0 does) and M_HS > 0 both give
    a positive (leftward) yaw moment about the body z' axis. The load shift yaws through the
    difference of the rear and front friction (thesis: 0.012 vs 0.004); with equal
    coefficients (the sourced defaults) its friction moment is zero."""
    surf = trough_surface(0.0)
    yaw = {}
    for name, params in (("thesis", SledParams.thesis()), ("equal", SledParams())):
        model = SledModel(params, surf, contact="bilateral")
        yaw[name] = _load_shift_yaw(model)
    assert yaw["thesis"] > 0.0
    assert yaw["equal"] == pytest.approx(0.0, abs=1e-9)
    model = SledModel(SledParams.thesis(), surf, contact="bilateral")
    q = np.array([30.0, 0.0, 0.125, 1.0, 0.0, 0.0, 0.0, 0.0])
    qd = np.array([20.0, 0, 0, 0, 0, 0, 0, 0])
    mg4 = SledParams().mass * G / 4
    model.reset_warm(q)
    from skeleton_exudyn.model.kinematics import g_local

    q_hs = model.generalized_forces(q, qd, 0.0, 10.0, lam=np.full(4, mg4))
    q_0 = model.generalized_forces(q, qd, 0.0, 0.0, lam=np.full(4, mg4))
    assert (g_local(q[3:7]) @ (q_hs - q_0)[3:7] / 4.0)[2] == pytest.approx(10.0)


def _load_shift_yaw(model: SledModel) -> float:
    """Yaw moment (N m) about body z' of a 50 N load shift from contacts 1, 4 to 2, 3."""
    q = np.array([30.0, 0.0, 0.125, 1.0, 0.0, 0.0, 0.0, 0.0])
    qd = np.array([20.0, 0, 0, 0, 0, 0, 0, 0])
    model.reset_warm(q)
    w = model.friction_matrix(q, qd)
    mg4 = SledParams().mass * G / 4
    shift = 50.0
    lam = np.full(4, mg4) + shift * np.array([-1.0, 1.0, 1.0, -1.0])
    # yaw moment about z' from the generalized force on e: M_z' = (G_l Q_e) / 4 at e = (1,0,0,0)
    dq = w @ lam - w @ np.full(4, mg4)
    from skeleton_exudyn.model.kinematics import g_local

    return float((g_local(q[3:7]) @ dq[3:7] / 4.0)[2])
