"""The compiled reference step on the sled: second order in dt on a smooth stretch, and the
bilateral Park City descent to the finish on both backends."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import load_scene, scene_with_overrides
from skeleton_exudyn.run.session import load_scene_track, run_scene
from skeleton_exudyn.solvers.reference import ReferenceStepper
from track_builder.track import load_track

CLOTHOID = StartSpec(station=55.0, speed=20.0)  # into the clothoid before the R = 25 m helix


def _end_position(track, contact: str, weighting: str, dt: float, seconds: float) -> np.ndarray:
    stepper = ReferenceStepper(
        track.surface,
        SledParams(runner_law="thesis"),  # the orders and bounds were measured with it
        CLOTHOID,
        SolverSpec(dt=dt, contact=contact, extra={"reference_weighting": weighting}),
    )
    stepper.reset()
    for _ in range(round(seconds / dt)):
        state, _ = stepper.step(0.0, 0.0)
    return state.pos


@pytest.mark.parametrize(
    "contact, weighting", [("bilateral", "thesis"), ("compliant", "consistent")]
)
def test_second_order_in_dt_on_the_sled(contact, weighting):
    """Unsteered run into the banked curve's clothoid (0.9 s, smooth surface): the position
    error against dt / 16 falls fourfold per halving of dt (measured orders 1.97-2.07), for
    the bilateral gaps with their convective term differenced over the step too."""
    track = load_track("banked_curve", progress=False)
    seconds = 0.9
    ref = _end_position(track, contact, weighting, 0.000625, seconds)
    err = [
        float(np.max(np.abs(_end_position(track, contact, weighting, dt, seconds) - ref)))
        for dt in (0.01, 0.005, 0.0025)
    ]
    orders = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert err[0] < 1e-5  # m: a smooth stretch, the error is small already at dt = 0.01
    assert np.all(orders > 1.8), (err, orders)


def _bilateral_descents(tmp_path, dt: float) -> dict:
    """The full autopilot descent with bilateral runner contacts on both backends at dt (s):
    backend -> (run result, run log); both must reach the finish."""
    # the thesis's contact formulation with the thesis's runner law: under the blade law's
    # stiff runners the bilateral step's friction from the last step's normal forces is not
    # what this test checks (and was not measured)
    scene = scene_with_overrides(
        load_scene(Path(__file__).resolve().parents[2] / "scenes" / "park_city_autopilot.toml"),
        {"sled.runner_law": "thesis"},
    ).with_overrides(contact="bilateral", dt=dt)
    track = load_scene_track(scene, progress=False)
    runs = {}
    for backend in ("reference", "exudyn"):
        r = run_scene(
            scene.with_overrides(backend=backend),
            out=tmp_path / f"{backend}_{dt:g}.npz",
            track=track,
            progress=False,
        )
        assert r["finished"] and r["stop_reason"] == "finish", (backend, dt, r["stop_message"])
        runs[backend] = (r, read_runlog(r["log"]))
    return runs


@pytest.mark.slow
def test_bilateral_descent_finishes_on_both_backends(tmp_path):
    """The full autopilot descent with the thesis's bilateral runner contacts.

    Both backends reach the finish at dt = 0.01 and at dt = 0.001. Where they differ, at the
    violent wall-transition events (a runner crossing the sections' curvature jumps, normal
    forces up to 2.5 kN and tension), the two formulations of the contact (Exudyn:
    position-level constraints; here: acceleration level with corrections) part by
    discretization error, so the difference must shrink with dt: the largest position gap over
    the first 14 s and the finish-time gap at dt = 0.001 are less than half of those at
    dt = 0.01, and the finish times at dt = 0.001 lie within 0.1 s (measured with the thesis's
    friction and drag: 2.6 cm and 0.22 s at dt = 0.01, 0.063 s at dt = 0.001; with the sourced
    defaults 5.4 cm and 0.32 s at dt = 0.01).
    """
    gaps = {}
    for dt in (0.01, 0.001):
        runs = _bilateral_descents(tmp_path, dt)
        (ref, ref_log), (exu, exu_log) = runs["reference"], runs["exudyn"]
        n = round(14.0 / dt) + 1  # the first 14 s
        pos = float(np.max(np.linalg.norm(ref_log["pos"][:n] - exu_log["pos"][:n], axis=1)))
        fin = abs(ref["splits"]["finish"] - exu["splits"]["finish"])
        gaps[dt] = (pos, fin)
    (pos_c, fin_c), (pos_f, fin_f) = gaps[0.01], gaps[0.001]
    assert pos_f < 0.5 * pos_c, gaps
    assert fin_f < 0.5 * fin_c, gaps
    assert fin_f <= 0.1, gaps
