"""Surface modes, friction-lambda modes and the bench command of the Exudyn backend."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper

track_mod = pytest.importorskip("track_builder.track")


@pytest.fixture(scope="module")
def straight():
    return track_mod.load_track("straight_incline")


def _run(track, steps: int, **solver):
    st = ExudynStepper(
        track.surface, SledParams(), StartSpec(speed=11.0), SolverSpec(**solver), mesh=track.mesh
    )
    st.reset()
    rows = [st.step(0.0, 0.0) for _ in range(steps)]
    return rows


@pytest.mark.parametrize("contact", ["compliant", "bilateral"])
def test_centroid_lookup_agrees_with_the_smooth_surface_on_a_straight(straight, contact):
    """Straight along the trough no facet edge is crossed: the thesis's nearest-centroid
    contact gives the smooth surface's motion and the weight normal as normal load."""
    smooth = _run(straight, 200, contact=contact, surface="smooth")
    centroid = _run(straight, 200, contact=contact, surface="centroid")
    v_s = np.linalg.norm(smooth[-1][0].vel)
    v_c = np.linalg.norm(centroid[-1][0].vel)
    assert v_c == pytest.approx(v_s, rel=1e-6)
    slope = np.arctan(0.1)
    weight_normal = SledParams().mass * G * np.cos(slope)
    assert np.allclose([d.lam.sum() for _, d in centroid], weight_normal, rtol=1e-4)


def test_friction_lambda_modes_agree_on_the_incline(straight):
    """Friction on last step's multipliers or on the current Newton iterate: the same motion
    to far below the 1D-ODE tolerance (the iterate needs more Newton iterations). Newton is
    converged tightly here so that the comparison is of the two friction inputs alone."""
    tight = {"contact": "bilateral", "newton_tol": 1e-8}
    last = _run(straight, 300, friction_lambda="last_step", **tight)
    it = _run(straight, 300, friction_lambda="iterate", **tight)
    assert np.allclose(last[-1][0].pos, it[-1][0].pos, atol=1e-6)
    assert np.mean([d.iterations for _, d in it]) >= np.mean([d.iterations for _, d in last])


def test_bench_prints_one_json_object(capsys):
    import argparse

    from skeleton_exudyn.cli.bench import cmd_bench

    args = argparse.Namespace(
        steps=10, backend="exudyn", json=True, duration=0.5, no_cases=False, out=None
    )
    assert cmd_bench(args) == 0
    out = capsys.readouterr().out
    res = json.loads(out)
    assert res["steps"] == 10
    for case in ("straight", "curve", "park_city_start"):
        for contact in ("compliant", "bilateral"):
            r = res["cases"][f"{case}/{contact}/exudyn"]
            assert r["steps"] == 10 and r["iterations_per_step"] >= 1
            assert r["realtime_factor"] == pytest.approx(0.01 / (1e-6 * r["us_per_step"]), rel=1e-9)
            floor = res["cases"][f"{case}/{contact}/exudyn_floor"]
            assert 1 <= floor["steps"] <= 10  # until the unsteered floor model drifts off
    assert set(res["friction_lambda"]) == {"straight", "curve"}
    for contact in ("compliant", "bilateral"):
        run = res["descent"]["runs"][f"exudyn/{contact}"]
        assert run["steps"] == 50 and run["stop_reason"] == "time_limit"
        # the loop holds the stepping, the stepping the user functions
        assert run["loop_us"] >= run["step_us"] >= run["breakdown_us"]["user_functions"] > 0
        assert run["floor_ratio"] > 0 and run["iterations_per_step"] >= 1
    assert res["descent"]["startup"]["seconds_to_first_step"] > 0
