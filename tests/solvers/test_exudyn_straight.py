"""Exudyn backend on a straight inclined channel: 1D ODE, normal forces, invariants, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from skeleton_exudyn.core.errors import LeftTrack, NonFiniteState, PhysicsError
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
from tests.support.stepping import run
from tests.support.trough import trough_surface

SLOPE = 0.1


def stepper(
    contact: str, params: SledParams | None = None, slope: float = SLOPE, **start
) -> ExudynStepper:
    start = {"station": 35.0, "speed": 11.0, **start}
    return ExudynStepper(
        trough_surface(slope),
        params or SledParams(),
        StartSpec(**start),
        SolverSpec(contact=contact),
    )


@pytest.fixture(scope="module", params=["compliant", "bilateral"])
def incline_run(request):
    return request.param, run(stepper(request.param), 2000)


def test_incline_speed_follows_the_1d_ode(incline_run):
    """m dv/dt = m g (sin - mu_avg cos) - 0.5 rho(z) C_D A v^2, mu_avg from the actual axle
    loads (friction below the centre of mass moves load forward), within 0.5 % over 20 s;
    rho(z) = rho_ref exp(-decay (z - z_ref)) along the descent (dz/dt = -v sin)."""
    contact, r = incline_run
    p = SledParams()
    th = np.arctan(SLOPE)
    lam = r["lam"][1:]
    front = float(np.mean(lam[:, :2].sum(axis=1) / lam.sum(axis=1)))
    assert 0.5 < front < 0.51  # the friction moment shifts a little load to the front
    mu = front * p.mu_front + (1 - front) * p.mu_rear
    k = 0.5 * p.air_density * p.cd * p.area
    assert p.air_density_decay > 0.0  # the density follows the altitude

    def rhs(t, y):
        rho_rel = np.exp(-p.air_density_decay * (y[1] - p.air_z_ref))
        return [
            G * (np.sin(th) - mu * np.cos(th)) - k * rho_rel / p.mass * y[0] ** 2,
            -y[0] * np.sin(th),
        ]

    sol = solve_ivp(
        rhs,
        (0.0, r["t"][-1]),
        [11.0, float(r["pos"][0, 2])],
        t_eval=r["t"],
        rtol=1e-10,
        atol=1e-10,
    )
    speed = np.linalg.norm(r["vel"], axis=1)
    assert r["t"][-1] == pytest.approx(20.0)
    assert np.max(np.abs(speed - sol.y[0]) / sol.y[0]) < 5e-3
    # it is in fact far closer than the 0.5 % asked
    assert abs(speed[-1] - sol.y[0, -1]) / sol.y[0, -1] < 1e-4


def test_incline_normal_force_sum_is_the_weight_normal(incline_run):
    contact, r = incline_run
    expected = SledParams().mass * G * np.cos(np.arctan(SLOPE))
    total = r["lam"].sum(axis=1)
    assert np.max(np.abs(total - expected)) / expected < 5e-3
    assert np.all(r["lam"] > 0) and np.all(r["tension"] == 0)


def test_incline_invariants(incline_run):
    """Unit quaternion, no drift off the centre line, energy never rising."""
    contact, r = incline_run
    assert np.max(np.abs(np.linalg.norm(r["quat"], axis=1) - 1.0)) < 1e-10
    assert np.max(np.abs(r["u"])) < 1e-6
    de = np.diff(r["energy"])
    assert np.all(de < 1e-6 * np.abs(r["energy"]).max())
    assert np.all(r["iterations"][1:] >= 1)


@pytest.mark.parametrize("contact", ["compliant", "bilateral"])
def test_same_inputs_give_identical_runs(contact):
    def inputs(t):
        return 80.0 * np.sin(3.0 * t), 5.0 * np.cos(2.0 * t)

    a = run(stepper(contact), 150, inputs)
    b = run(stepper(contact), 150, inputs)
    for key in a:
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize("contact", ["compliant", "bilateral"])
def test_energy_without_dissipation_is_conserved_to_the_integrator_tolerance(contact):
    """Frictionless, no drag, undamped frame: the energy (with the contact spring's potential
    for compliant) only falls by the integrator's numerical dissipation (rho_inf = 0) and the
    contact damping, and never rises."""
    p = SledParams(mu_front=0.0, mu_rear=0.0, cd=0.0, frame_damping=0.0)
    r = run(stepper(contact, p), 500)
    e = r["energy"]
    assert np.all(np.diff(e) < 1e-6 * np.abs(e).max())
    assert abs(e[-1] - e[0]) < 1e-3 * abs(e[0])


def test_non_finite_input_is_refused_with_a_typed_error():
    st = stepper("compliant")
    st.reset()
    with pytest.raises(NonFiniteState):
        st.step(float("nan"), 0.0)


def test_a_sled_over_a_low_wall_stops_with_left_track():
    """Heading 20 degrees off into a channel with 5 cm walls: a runner end passes the wall top
    and the compliant run stops with left_track (time and station given); the bilateral one
    stops with a typed error too (its runners cannot lift on the fillet), never NaN."""
    for contact, reasons in (
        ("compliant", {"left_track"}),
        ("bilateral", {"left_track", "solver_failure"}),
    ):
        st = ExudynStepper(
            trough_surface(SLOPE, wall=0.05),
            SledParams(),
            StartSpec(speed=10.0, heading=np.radians(20.0)),
            SolverSpec(contact=contact),
        )
        states = [st.reset()[0]]
        with pytest.raises(PhysicsError) as err:
            for _ in range(300):
                states.append(st.step(0.0, 0.0)[0])
        # every state up to the stop is finite (the stop is a typed error, not NaN)
        assert len(states) > 10
        assert np.all(np.isfinite([np.r_[x.pos, x.vel, x.quat] for x in states]))
        assert err.value.reason in reasons
        assert 0.0 < err.value.t < 3.0 and 35.0 < err.value.s < 80.0
        if contact == "compliant":
            assert isinstance(err.value, LeftTrack) and "wall top" in str(err.value)


def test_an_overturning_sled_stops_with_left_track():
    """Into a 0.8 m wall at 20 degrees and 12 m/s the sled bounces off and tips over: the run
    stops with left_track (overturned) instead of simulating a runner model on its side."""
    with pytest.raises(LeftTrack) as err:
        run(stepper("compliant", heading=np.radians(20.0), speed=12.0), 600)
    assert "overturned" in str(err.value)
