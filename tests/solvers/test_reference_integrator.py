"""Generalized-alpha DAE integrator of the reference solver on problems with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from skeleton_exudyn.core.errors import SolverFailure
from skeleton_exudyn.model.kinematics import g_local, rotation
from skeleton_exudyn.model.rigidbody import (
    ep_constraint,
    ep_convective,
    quadratic_velocity,
    quadratic_velocity_jacobians,
    rotational_energy,
    sled_mass_matrix,
)
from skeleton_exudyn.solvers.alpha import AlphaParameters, Evaluation, GeneralizedAlpha

G = 9.81


class Pendulum:
    """Planar pendulum as a DAE: point mass m at (x, y), C = (x^2 + y^2 - L^2) / 2."""

    n_coords, n_constraints = 2, 1

    def __init__(self, length: float = 1.0, mass: float = 2.0) -> None:
        self.length, self.mass = length, mass

    def constraints(self, x):
        return np.array([0.5 * (x @ x - self.length**2)]), x[None, :].copy()

    def evaluate(self, t, x, xd, lam):
        z = np.zeros((2, 2))
        return Evaluation(
            self.mass * np.eye(2),
            np.array([0.0, -self.mass * G]),
            z,
            z,
            x[None, :].copy(),
            np.array([xd @ xd]),
            np.zeros((2, 1)),
        )

    def start(self, theta0: float):
        L = self.length
        return np.array([L * np.sin(theta0), -L * np.cos(theta0)]), np.zeros(2)


class FrictionIncline:
    """Point mass on the plane z = -tan(theta) x with Coulomb friction mu |lambda| via W."""

    n_coords, n_constraints = 3, 1

    def __init__(self, theta: float, mu: float, mass: float = 115.0) -> None:
        self.theta, self.mu, self.mass = theta, mu, mass
        self.normal = np.array([np.sin(theta), 0.0, np.cos(theta)])

    def constraints(self, x):
        return np.array([self.normal @ x]), self.normal[None, :].copy()

    def evaluate(self, t, x, xd, lam):
        z = np.zeros((3, 3))
        v = np.linalg.norm(xd)
        direction = xd / v if v > 0 else np.zeros(3)
        sign = np.where(lam >= 0.0, 1.0, -1.0)  # step 2: mu * lambda made positive
        w = (-self.mu * sign[0] * direction)[:, None]
        return Evaluation(
            self.mass * np.eye(3),
            np.array([0.0, 0.0, -self.mass * G]),
            z,
            z,
            self.normal[None, :].copy(),
            np.zeros(1),
            w,
        )


class FreeBody:
    """Torque-free rigid body in Euler parameters with the normalization constraint."""

    n_coords, n_constraints = 7, 1

    def __init__(self, inertia=(2.0, 3.0, 5.0), mass: float = 10.0) -> None:
        self.inertia, self.mass = np.array(inertia), mass

    def constraints(self, x):
        c, ce = ep_constraint(x[3:])
        cx = np.zeros((1, 7))
        cx[0, 3:] = ce
        return np.array([c]), cx

    def evaluate(self, t, x, xd, lam):
        e, ed = x[3:], xd[3:]
        f = np.zeros(7)
        f[3:] = quadratic_velocity(e, ed, self.inertia)
        fx, fxd = np.zeros((7, 7)), np.zeros((7, 7))
        fx[3:, 3:], fxd[3:, 3:] = quadratic_velocity_jacobians(e, ed, self.inertia)
        _, cx = self.constraints(x)
        return Evaluation(
            sled_mass_matrix(e, self.mass, self.inertia, 1.0)[:7, :7],  # the rigid body's
            f,
            fx,
            fxd,
            cx,
            np.array([ep_convective(ed)]),
            np.zeros((7, 1)),
        )

    def momentum(self, x, xd):
        wb = g_local(x[3:]) @ xd[3:]
        return rotation(x[3:]) @ (self.inertia * wb)


def pendulum_angle(x):
    return np.arctan2(x[0], -x[1])


def exact_pendulum(theta0: float, t_end: float, length: float = 1.0) -> float:
    sol = solve_ivp(
        lambda t, y: [y[1], -G / length * np.sin(y[0])],
        (0, t_end),
        [theta0, 0.0],
        rtol=1e-12,
        atol=1e-13,
        method="DOP853",
    )
    return float(sol.y[0, -1])


def test_parameters_from_rho_inf():
    p = AlphaParameters.from_rho_inf(0.0)
    assert (p.alpha_m, p.alpha_f, p.gamma, p.beta) == (-1.0, 0.0, 1.5, 1.0)
    p = AlphaParameters.from_rho_inf(1.0)  # trapezoidal rule
    assert p.alpha_m == pytest.approx(0.5) and p.alpha_f == pytest.approx(0.5)
    assert p.gamma == pytest.approx(0.5) and p.beta == pytest.approx(0.25)
    for rho in (0.3, 0.7):
        p = AlphaParameters.from_rho_inf(rho)
        assert p.gamma == pytest.approx(0.5 - p.alpha_m + p.alpha_f)
        assert p.beta == pytest.approx(0.25 * (1 - p.alpha_m + p.alpha_f) ** 2)
    with pytest.raises(ValueError, match="rho_inf"):
        AlphaParameters.from_rho_inf(-0.1)


def test_initial_accelerations_solve_3_16():
    model = Pendulum()
    x0, xd0 = model.start(0.4)
    integ = GeneralizedAlpha(model, 0.01)
    integ.initialize(0.0, x0, xd0)
    # at rest: tangential acceleration g sin(theta); tension m g cos(theta) = lambda L (C_x = x)
    assert np.linalg.norm(integ.xdd) == pytest.approx(G * np.sin(0.4), rel=1e-12)
    assert integ.lam[0] * model.length == pytest.approx(model.mass * G * np.cos(0.4), rel=1e-12)


@pytest.mark.parametrize("rho_inf", [0.0, 0.5, 1.0])
def test_pendulum_period_energy_and_constraints(rho_inf):
    model, theta0, dt = Pendulum(), 0.8, 1e-3
    integ = GeneralizedAlpha(model, dt, rho_inf)
    integ.initialize(0.0, *model.start(theta0))
    e0 = -model.mass * G * model.length * np.cos(theta0)
    t, xs = [0.0], [integ.x[0]]
    worst_c = worst_v = worst_e = 0.0
    for _ in range(int(3.0 / dt)):
        rep, _ = integ.step()
        assert rep.iterations <= 20
        t.append(integ.t)
        xs.append(integ.x[0])
        c, cx = model.constraints(integ.x)
        worst_c = max(worst_c, abs(c[0]))
        worst_v = max(worst_v, abs(cx[0] @ integ.xd))
        e = 0.5 * model.mass * integ.xd @ integ.xd + model.mass * G * integ.x[1]
        worst_e = max(worst_e, abs(e - e0) / abs(e0))
    assert worst_c <= 1e-12 and worst_v <= 1e-12
    assert worst_e < 1e-5
    # period from the first two downward zero crossings of x (linear interpolation)
    t, xs = np.array(t), np.array(xs)
    i = np.nonzero((xs[:-1] > 0) & (xs[1:] <= 0))[0]
    tz = t[i] + (t[i + 1] - t[i]) * xs[i] / (xs[i] - xs[i + 1])
    period = 4 * np.sqrt(model.length / G) * ellipk(np.sin(theta0 / 2) ** 2)
    assert tz[1] - tz[0] == pytest.approx(period, rel=2e-5)


@pytest.mark.parametrize("rho_inf", [0.0, 0.6])
def test_second_order_convergence_in_dt(rho_inf):
    model, theta0, t_end = Pendulum(), 0.8, 1.0
    exact = exact_pendulum(theta0, t_end)
    errors = []
    for dt in (0.004, 0.002, 0.001):
        integ = GeneralizedAlpha(model, dt, rho_inf)
        integ.initialize(0.0, *model.start(theta0))
        for _ in range(round(t_end / dt)):
            integ.step()
        errors.append(abs(pendulum_angle(integ.x) - exact))
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.7) & (ratios < 4.5)), (errors, ratios)


@pytest.mark.parametrize("mu", [0.0, 0.012, 0.3])
def test_incline_with_coulomb_friction_exact(mu):
    theta, v0, dt = np.radians(10.0), 11.0, 0.01
    model = FrictionIncline(theta, mu)
    down = np.array([np.cos(theta), 0.0, -np.sin(theta)])
    integ = GeneralizedAlpha(model, dt, 0.0)
    integ.initialize(0.0, np.zeros(3), v0 * down)
    acc = G * (np.sin(theta) - mu * np.cos(theta))
    for _ in range(300):
        rep, _ = integ.step()
        v = v0 + acc * integ.t
        s = v0 * integ.t + 0.5 * acc * integ.t**2
        np.testing.assert_allclose(integ.xd, v * down, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(integ.x, s * down, rtol=1e-11, atol=1e-11)
        assert -integ.lam[0] == pytest.approx(model.mass * G * np.cos(theta), rel=1e-11)
    assert rep.iterations <= 3


def spin_up(model, weighting, dt, t_end=1.0):
    """Tumbling free body (spin near the intermediate axis): state after t_end."""
    e0 = np.array([0.9, 0.1, -0.3, 0.2])
    e0 /= np.linalg.norm(e0)
    x0 = np.concatenate([[0.0, 0.0, 1.0], e0])
    xd0 = np.concatenate([[1.0, 0.0, 0.0], g_local(e0).T @ TUMBLE / 4.0])
    integ = GeneralizedAlpha(model, dt, 0.0, weighting=weighting)
    integ.initialize(0.0, x0, xd0)
    return integ


TUMBLE = np.array([0.3, 4.0, 0.5])  # rad/s in B, near the intermediate axis


def euler_equations(inertia, t_end):
    sol = solve_ivp(
        lambda t, w: -np.cross(w, inertia * w) / inertia,
        (0.0, t_end),
        TUMBLE,
        rtol=1e-12,
        atol=1e-12,
        method="DOP853",
    )
    return sol.y[:, -1]


def test_free_rigid_body_momentum_and_unit_quaternion():
    model, dt = FreeBody(), 1e-3
    integ = spin_up(model, "consistent", dt)
    l0 = model.momentum(integ.x, integ.xd)
    k0 = rotational_energy(integ.x[3:], integ.xd[3:], model.inertia)
    for _ in range(1000):
        integ.step()
        assert abs(integ.x[3:] @ integ.x[3:] - 1.0) <= 1e-12
        assert abs(integ.x[3:] @ integ.xd[3:]) <= 1e-12
    # the tumbling has turned the body a lot: the momentum in N is still the same vector
    assert np.linalg.norm(model.momentum(integ.x, integ.xd) - l0) < 1e-5 * np.linalg.norm(l0)
    k1 = rotational_energy(integ.x[3:], integ.xd[3:], model.inertia)
    assert k1 <= k0 * (1 + 1e-9) and k1 > (1 - 1e-5) * k0
    np.testing.assert_allclose(integ.x[:3], [1.0, 0.0, 1.0], atol=1e-10)


@pytest.mark.parametrize("weighting, order", [("consistent", 2), ("thesis", 1)])
def test_rigid_body_order_of_each_weighting(weighting, order):
    """Body angular velocity against Euler's equations: the thesis's weighting of M x_ddot
    with a configuration-dependent M is first order, the consistent one second order."""
    model, t_end = FreeBody(), 0.5
    exact = euler_equations(model.inertia, t_end)
    errors = []
    for dt in (0.002, 0.001):
        integ = spin_up(model, weighting, dt)
        for _ in range(round(t_end / dt)):
            integ.step()
        errors.append(np.linalg.norm(g_local(integ.x[3:]) @ integ.xd[3:] - exact))
    assert errors[0] / errors[1] == pytest.approx(2.0**order, rel=0.12)


class StiffCubic:
    """A cubic spring of enormous stiffness whose Jacobian is not given: Newton diverges."""

    n_coords, n_constraints = 1, 0

    def constraints(self, x):
        return np.zeros(0), np.zeros((0, 1))

    def evaluate(self, t, x, xd, lam):
        z = np.zeros((1, 1))
        with np.errstate(over="ignore", invalid="ignore"):
            f = -1e9 * x**3
        return Evaluation(np.eye(1), f, z, z, np.zeros((0, 1)), np.zeros(0), np.zeros((1, 0)))


def test_newton_that_cannot_converge_raises_solver_failure():
    integ = GeneralizedAlpha(StiffCubic(), 0.01, 0.0)
    integ.initialize(0.0, np.array([0.01]), np.array([1.0]))
    with pytest.raises(SolverFailure) as info:
        integ.step()
    assert info.value.reason == "solver_failure"


def test_newton_stops_at_k_max():
    integ = GeneralizedAlpha(Pendulum(), 0.01, 0.0, max_iterations=1)
    integ.initialize(0.0, *Pendulum().start(1.0))
    with pytest.raises(SolverFailure, match="1 iterations"):
        integ.step()


class NoisyPendulum(Pendulum):
    """The pendulum with a deterministic force noise of relative size ``noise`` that changes
    with the last bits of the position, like the closest-point noise of the sled's surface."""

    def __init__(self, noise: float) -> None:
        super().__init__()
        self.noise = noise

    def evaluate(self, t, x, xd, lam):
        ev = super().evaluate(t, x, xd, lam)
        bits = np.frombuffer(np.ascontiguousarray(x).tobytes(), dtype=np.uint64)
        jitter = ((bits * np.uint64(2654435761)) % np.uint64(2001)).astype(float) / 1000 - 1
        ev.force = ev.force + self.noise * self.mass * G * jitter
        return ev


def test_noise_floor_is_accepted_and_reported():
    integ = GeneralizedAlpha(NoisyPendulum(1e-10), 0.01, 0.0)
    integ.initialize(0.0, *Pendulum().start(0.5))
    reports = [integ.step()[0] for _ in range(50)]
    assert any(r.at_floor for r in reports)
    assert all(r.residual <= 1e-6 for r in reports)
    assert all(r.at_floor == (r.residual > 1e-12) for r in reports)


def test_noise_above_the_floor_fails():
    integ = GeneralizedAlpha(NoisyPendulum(1e-4), 0.01, 0.0)
    integ.initialize(0.0, *Pendulum().start(0.5))
    with pytest.raises(SolverFailure, match="did not converge"):
        for _ in range(50):
            integ.step()
