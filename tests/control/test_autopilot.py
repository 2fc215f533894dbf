"""Autopilot: signs and limits of the command, the target line, and a steered banked curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.control.autopilot import Autopilot, AutopilotGains, read_line
from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.core.stepping import SledState, StepDiagnostics
from skeleton_exudyn.run.scene import scene_from_dict
from track_builder.track import load_track

# the sled set-up of the descent scenes: long contact base, runner steer from the input,
# body contact
DESCENT_SLED = {
    "a": 0.35,
    "toe_from_input": 1.0,
    "bumper_stiffness": 2.8e5,
    "bumper_damping": 2000.0,
    "mu_body": 0.15,
}


@pytest.fixture(scope="module")
def curve():
    return load_track("banked_curve", progress=False)


def state_at(track, s: float, u: float, speed: float, yaw: float = 0.0) -> SledState:
    """A sled at station s, lateral u, moving along the track, body turned by yaw (+ left)."""
    c = track.surface.closest(track.centerline.position(np.array([s])))
    w = np.interp(u, track.grid.u[np.searchsorted(track.grid.s, s)], track.grid.w)
    p = track.surface.evaluate(np.array([s]), np.array([w]))
    n, t = p.normal[0], p.t_s[0]
    lat = np.cross(n, t)
    x = np.cos(yaw) * t + np.sin(yaw) * lat
    y = np.cross(n, x)
    from skeleton_exudyn.model.kinematics import from_matrix

    quat = from_matrix(np.column_stack([x, y, n]))
    assert c.s[0] == pytest.approx(s, abs=0.5)
    return SledState(0.0, p.point[0] + 0.3 * n, quat, speed * t, np.zeros(3), 0.0, 0.0)


def diag() -> StepDiagnostics:
    return StepDiagnostics(np.full(4, 282.0), np.zeros(4), 0, 0.0, 0.0, 0.0, 0.0)


def test_steers_back_toward_the_line_with_both_inputs(straight) -> None:
    params = SledParams()
    for u, sign in ((0.4, -1.0), (-0.4, 1.0)):
        ap = Autopilot(straight, params)
        # a sled left of the floor centre is steered right (negative), and vice versa;
        # the first step turns the body, so look at the sign of the moments
        ma, mh = ap(0.0, state_at(straight, 100.0, u, 20.0), diag())
        assert np.sign(ma) == sign and np.sign(mh) == sign
        assert abs(ma) <= params.m_alpha_max and abs(mh) <= params.m_hs_max


def test_heading_error_is_corrected_and_the_command_saturates(straight) -> None:
    params = SledParams(runner_law="thesis")  # the fixed-gain law (blade: scheduled)
    ap = Autopilot(straight, params)
    ma, mh = ap(0.0, state_at(straight, 100.0, 0.0, 20.0, yaw=0.3), diag())
    # body 0.3 rad left of its direction of travel: full right steering, at the limits
    assert ma == pytest.approx(-params.m_alpha_max) and mh == pytest.approx(-params.m_hs_max)
    ma, _ = ap(0.0, state_at(straight, 100.0, 0.0, 20.0, yaw=-0.3), diag())
    assert ma == pytest.approx(params.m_alpha_max)


def test_target_is_the_equilibrium_line_in_the_arc(curve) -> None:
    ap = Autopilot(curve, SledParams(), AutopilotGains(smoothing=0.0))
    arc = 0.5 * (curve.curves[0].s_arc_start + curve.curves[0].s_arc_end)
    for v in (20.0, 25.0, 30.0):
        assert ap.target(arc, v) == pytest.approx(curve.equilibrium_u(arc, v), abs=0.02)
    assert ap.target(20.0, 25.0) == 0.0  # the floor centre on the straight
    # higher speed, higher on the outer (right, u < 0) wall of this left curve
    assert ap.target(arc, 30.0) < ap.target(arc, 20.0) < -0.625


def test_user_line_file(tmp_path: Path, straight) -> None:
    f = tmp_path / "line.csv"
    f.write_text("station,u\n0,0.0\n200,0.3\n")
    s, u = read_line(f)
    ap = Autopilot(straight, SledParams(), line=(s, u))
    assert ap.target(100.0, 20.0) == pytest.approx(0.15)
    f.write_text("station,u\n0,0\n0,1\n")
    with pytest.raises(SceneError, match="station"):
        read_line(f)


@pytest.mark.parametrize("speed", [20.0, 25.0, 30.0])
def test_autopilot_takes_the_banked_curve(speed: float) -> None:
    """Entry clothoid, 160 m of R = 25 m arc and the exit at 20-30 m/s: the sled stays on
    the ice and near the equilibrium line the whole way."""
    sc = scene_from_dict(
        {
            "scene": {"track": "banked_curve", "duration": 16.0},
            "sled": DESCENT_SLED,
            "start": {"station": 20.0, "speed": speed},
            "inputs": {"mode": "autopilot"},
        }
    )
    from skeleton_exudyn.run.session import load_scene_track, make_input, make_stepper

    track = load_scene_track(sc, progress=False)
    stepper = make_stepper(sc, track)
    pilot = make_input(sc, track, stepper)
    state, dg = stepper.reset()
    err = []
    while dg.s < track.curves[0].s_exit + 20.0:
        state, dg = stepper.step(*pilot(state.t, state, dg))
        err.append(pilot.last["u"] - pilot.last["u_star"])
    err = np.abs(np.array(err))
    # 30 m/s is above the curve's design speed (25): the sled swings wider at entry and exit
    assert err.max() < (1.2 if speed <= 25.0 else 1.6)
    assert np.sqrt(np.mean(err**2)) < (0.45 if speed <= 25.0 else 0.6)


def test_stepper_record_and_own_query_give_the_same_command(curve) -> None:
    """The autopilot reuses the stepper's surface record of the centre of mass; its own
    query of the same point gives the same command (to the query's tolerance)."""
    from skeleton_exudyn.core.specs import SolverSpec, StartSpec
    from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper

    params = SledParams(**DESCENT_SLED)
    st = ExudynStepper(curve.surface, params, StartSpec(speed=20.0), SolverSpec())
    state, d = st.reset()
    shared, own = Autopilot(curve, params, stepper=st), Autopilot(curve, params)
    for _ in range(150):
        cmd = shared(state.t, state, d)
        np.testing.assert_allclose(own(state.t, state, d), cmd, rtol=0, atol=1e-6)
        state, d = st.step(*cmd)
    assert shared.last["s"] == pytest.approx(own.last["s"], abs=1e-9)
