"""The reference solver on the sled: invariants, clean failures and agreement with Exudyn."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.core.errors import SolverFailure
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
from skeleton_exudyn.solvers.reference import ReferenceStepper
from track_builder.track import load_track

SLOPE = 0.1  # the straight_incline track


@pytest.fixture(scope="module")
def incline():
    return load_track("straight_incline", progress=False)


@pytest.fixture(scope="module")
def banked():
    return load_track("banked_curve", progress=False)


def run(cls, track, contact, seconds, *, dt=0.01, params=None, start=None, **extra) -> dict:
    """Step a stepper without steering; per-step arrays, index 0 = the reset state."""
    stepper = cls(
        track.surface,
        params or SledParams(),
        start or StartSpec(station=20.0, speed=11.0),
        SolverSpec(dt=dt, contact=contact, extra=extra),
    )
    rows = [stepper.reset()]
    for _ in range(round(seconds / dt)):
        rows.append(stepper.step(0.0, 0.0))
    out = {k: np.array([getattr(r[0], k) for r in rows]) for k in ("t", "pos", "quat", "vel")}
    out.update(
        {
            k: np.array([getattr(r[1], k) for r in rows])
            for k in ("lam", "gap", "energy", "iterations", "step_wall", "s")
        }
    )
    out["speed"] = np.linalg.norm(out["vel"], axis=1)
    out["roll"] = tm.yaw_pitch_roll(out["quat"])[:, 2]
    out["stepper"] = stepper
    return out


@pytest.mark.parametrize("contact", ["bilateral", "compliant"])
def test_incline_speed_agrees_with_exudyn(incline, contact):
    ref = run(ReferenceStepper, incline, contact, 2.0)
    exu = run(ExudynStepper, incline, contact, 2.0)
    assert ref["speed"][-1] > ref["speed"][0] + 1.5  # it did speed up down the slope
    np.testing.assert_allclose(ref["speed"], exu["speed"], rtol=1e-3)
    np.testing.assert_allclose(ref["pos"], exu["pos"], atol=1e-3)


def test_bilateral_constraints_held_and_normal_force_sum(incline):
    r = run(ReferenceStepper, incline, "bilateral", 1.0)
    model = r["stepper"].model
    it = r["stepper"].integrator
    assert np.max(np.abs(r["gap"])) <= 1e-12
    c, cq = model.constraint(it.x)
    assert np.max(np.abs(cq @ it.xd)) <= 1e-12
    assert abs(it.x[3:7] @ it.x[3:7] - 1.0) <= 1e-12 and abs(it.x[3:7] @ it.xd[3:7]) <= 1e-12
    # no acceleration normal to the plane: the normal forces carry m g cos(slope)
    weight = SledParams().mass * G * np.cos(np.arctan(SLOPE))
    np.testing.assert_allclose(r["lam"].sum(axis=1), weight, rtol=1e-7)


@pytest.mark.parametrize("contact", ["bilateral", "compliant"])
def test_energy_never_rises_and_steps_are_recorded(incline, contact):
    r = run(ReferenceStepper, incline, contact, 1.0)
    de = np.diff(r["energy"])
    assert np.all(de <= 1e-9 * np.abs(r["energy"][1:]))  # friction and drag only take
    assert np.all(r["iterations"][1:] >= 1) and r["iterations"][0] == 0
    assert np.all(r["iterations"][1:] <= 20)
    assert np.all(r["step_wall"][1:] > 0.0)


def test_same_inputs_same_outputs(incline):
    a = run(ReferenceStepper, incline, "bilateral", 0.3)
    b = run(ReferenceStepper, incline, "bilateral", 0.3)
    for k in ("pos", "quat", "vel", "lam", "iterations"):
        np.testing.assert_array_equal(a[k], b[k])


def test_newton_that_cannot_converge_stops_cleanly(incline):
    stepper = ReferenceStepper(
        incline.surface,
        SledParams(),
        StartSpec(station=20.0),
        SolverSpec(contact="bilateral", extra={"reference_max_iterations": 1}),
    )
    stepper.reset()
    with pytest.raises(SolverFailure) as info:
        stepper.step(0.0, 0.0)
    assert info.value.reason == "solver_failure"
    assert info.value.s == pytest.approx(20.0, abs=0.5)


def test_run_loop_turns_a_failure_into_a_stop_reason(tmp_path, incline, scenes_dir):
    from skeleton_exudyn.run.runlog import read_runlog
    from skeleton_exudyn.run.scene import load_scene
    from skeleton_exudyn.run.session import run_scene

    scene = load_scene(scenes_dir / "straight_incline.toml").with_overrides(
        backend="reference", duration=1.0
    )
    scene = replace(scene, solver=replace(scene.solver, extra={"reference_max_iterations": 1}))
    result = run_scene(scene, out=tmp_path / "fail.npz", progress=False, track=incline)
    assert result["stop_reason"] == "solver_failure" and result["steps"] == 0
    assert read_runlog(tmp_path / "fail.npz").result["stop_reason"] == "solver_failure"


CURVE_ENTRY = StartSpec(station=40.0, speed=20.0)  # 20 m before the clothoid into the helix


@pytest.mark.parametrize("weighting", ["thesis", "consistent"])
def test_banked_curve_roll_agrees_with_exudyn(banked, weighting):
    """Unsteered entry into the R = 25 m helix: the sled rolls up the outer wall.

    The same algorithm on both backends: the reference's event refinement off (with it the
    reference is closer to the converged path than Exudyn at dt = 0.01, see
    ``test_reference_events``)."""
    ref = run(
        ReferenceStepper,
        banked,
        "compliant",
        2.5,
        start=CURVE_ENTRY,
        reference_weighting=weighting,
        reference_event_substeps=1,
    )
    exu = run(ExudynStepper, banked, "compliant", 2.5, start=CURVE_ENTRY)
    assert np.degrees(np.abs(ref["roll"]).max()) > 30.0  # up on the wall
    assert np.degrees(np.max(np.abs(ref["roll"] - exu["roll"]))) <= 0.5
    # Exudyn's generalized-alpha at rho_inf = 0 is the consistent weighting: same numbers
    tol = 1e-3 if weighting == "consistent" else 2e-2
    assert np.max(np.linalg.norm(ref["pos"] - exu["pos"], axis=1)) <= tol


@pytest.mark.slow
@pytest.mark.parametrize("contact", ["bilateral", "compliant"])
def test_incline_agrees_at_small_step(incline, contact):
    ref = run(ReferenceStepper, incline, contact, 2.0, dt=0.001)
    exu = run(ExudynStepper, incline, contact, 2.0, dt=0.001)
    np.testing.assert_allclose(ref["speed"], exu["speed"], rtol=1e-3)


@pytest.mark.slow
def test_banked_curve_roll_agrees_at_small_step(banked):
    ref = run(ReferenceStepper, banked, "compliant", 2.5, dt=0.001, start=CURVE_ENTRY)
    exu = run(ExudynStepper, banked, "compliant", 2.5, dt=0.001, start=CURVE_ENTRY)
    assert np.degrees(np.max(np.abs(ref["roll"] - exu["roll"]))) <= 0.5


@pytest.mark.slow
@pytest.mark.parametrize("dt", [0.01, 0.001])
def test_park_city_thesis_scene_path_agrees(dt):
    """The thesis set-up (bilateral, no steering) until just before curve 1, where both
    backends stop (four bilateral points cannot follow the fillet)."""
    track = load_track("park_city", progress=False)
    start = StartSpec(station=35.0, speed=40.0 / 3.6)
    ref = run(
        ReferenceStepper, track, "bilateral", 2.0, dt=dt, params=SledParams.thesis(), start=start
    )
    exu = run(
        ExudynStepper, track, "bilateral", 2.0, dt=dt, params=SledParams.thesis(), start=start
    )
    assert ref["s"][-1] > 55.0
    assert np.max(np.linalg.norm(ref["pos"] - exu["pos"], axis=1)) <= 0.03


@pytest.mark.parametrize("signs", [(-1, -1, -1, -1), (-1, 1, 1, -1)])
def test_friction_split_and_sign_rule(incline, signs):
    """f + W lambda of the DAE is the model's total force with normal forces |lambda|,
    whatever the signs of lambda (step 2: mu lambda and C_s lambda made positive)."""
    from skeleton_exudyn.model.rigidbody import quadratic_velocity
    from skeleton_exudyn.solvers.reference import SledDAE

    stepper = ReferenceStepper(
        incline.surface, SledParams(), StartSpec(station=20.0), SolverSpec(contact="bilateral")
    )
    stepper.reset()
    dae = SledDAE(stepper.model, stepper.dt)
    x, xd = stepper.integrator.x.copy(), stepper.integrator.xd.copy()
    xd[1] += 0.8  # some lateral slip, so the cornering force is not zero
    lam = np.append(np.array(signs) * np.array([250.0, 300.0, 270.0, 310.0]), 0.0)
    ev = dae.evaluate(0.0, x, xd, lam)
    total = stepper.model.generalized_forces(x, xd, 0.0, 0.0, np.abs(lam[:4]))
    total[3:7] += quadratic_velocity(x[3:7], xd[3:7], SledParams().inertia)
    np.testing.assert_allclose(ev.force + ev.w @ lam, total, rtol=1e-12, atol=1e-9)
    assert np.linalg.norm(ev.w[:, :4]) > 0 and np.all(ev.w[:, 4] == 0)
