"""Reports from a real short run (Exudyn backend, straight 10 % incline, 9.5 s)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import trimesh

from skeleton_exudyn.analysis import telemetry as tm
from skeleton_exudyn.analysis.export import export
from skeleton_exudyn.analysis.report import RUN_FIGURES, build_report
from skeleton_exudyn.run.runlog import read_runlog

SCENES = Path(__file__).resolve().parents[2] / "scenes"
G = 9.81


@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    pytest.importorskip("exudyn")
    from skeleton_exudyn.run.scene import load_scene
    from skeleton_exudyn.run.session import run_scene

    d = tmp_path_factory.mktemp("real")
    scene = load_scene(SCENES / "straight_incline.toml").with_overrides(duration=9.5)
    result = run_scene(scene, out=d / "incline.npz", progress=False)
    return d, Path(result["log"]), result


def test_report_of_a_real_run(real_run):
    d, log_path, result = real_run
    summary = build_report([log_path], d / "report")
    for name in [f"{f.name}.png" for f in RUN_FIGURES] + ["overview.png", "summary.json"]:
        assert (d / "report" / name).stat().st_size > 0, name
    r = summary["runs"][0]
    log = read_runlog(log_path)
    assert r["track_outline"] is True and r["track_note"] == ""
    assert r["stop_reason"] == result["stop_reason"] == "time_limit"
    assert r["steps"] == result["steps"] == len(log) - 1
    slow = log["step_wall"][1:] > log.dt
    assert r["computation"]["slow_share"] == pytest.approx(slow.mean())
    # on a straight incline the runners carry the weight's component along the body normal
    # and the sled feels cos(slope) g normal to the ice
    slope = np.arctan(0.10)
    mass = log.meta["params"]["mass"]
    assert r["lambda_weight"]["mean_weight_body_normal"] == pytest.approx(
        mass * G * np.cos(slope), rel=1e-4
    )
    assert r["lambda_weight"]["mean_lambda_sum"] == pytest.approx(
        mass * G * np.cos(slope), rel=2e-3
    )
    assert r["g_load"]["mean"] == pytest.approx(np.cos(slope), rel=2e-3)
    assert r["angles_deg"]["pitch_mean"] == pytest.approx(np.degrees(slope), abs=0.05)
    # the run's own splits (written by the run loop) agree with the report's
    assert "100 m" in result["splits"]
    t, s = log["t"], log["s"]
    i = int(np.argmax(s >= 135.0))
    want = t[i - 1] + (135.0 - s[i - 1]) / (s[i] - s[i - 1]) * (t[i] - t[i - 1])
    assert r["splits"]["100 m"] == pytest.approx(want, abs=1e-12)
    for name, t in result["splits"].items():
        assert r["splits"][name] == pytest.approx(t, abs=1e-12)


def test_export_of_a_real_run_with_the_track_mesh(real_run):
    d, log_path, _ = real_run
    out = export(log_path, csv_path=d / "incline.csv", glb_path=d / "incline.glb")
    assert out["track_mesh"] is True and out["rows"] == len(read_runlog(log_path))
    scene = trimesh.load(d / "incline.glb", file_type="glb", force="scene")
    kinds = sorted(type(g).__name__ for g in scene.geometry.values())
    assert kinds == ["Path3D", "Trimesh"]


def test_g_load_matches_the_normal_forces_on_a_banked_curve(tmp_path):
    """Newton's law along the ice normal: m (a - g) . n = sum of the runner normal forces.

    Friction and drag lie (nearly) in the ice plane, so the G-load derived from the logged
    velocities and orientation must agree with the logged normal forces wherever all four
    runners are on the ice; the finite-difference acceleration only blurs short transients.
    """
    pytest.importorskip("exudyn")
    from skeleton_exudyn.run.scene import load_scene
    from skeleton_exudyn.run.session import run_scene

    scene = load_scene(SCENES / "banked_curve.toml").with_overrides(duration=2.5)
    # runners only: a body point touching the wall would carry part of the load; the thesis
    # runner law, whose soft side forces leave fewer sharp transients for the finite
    # difference to blur (blade law: 90th percentile 0.099 instead of below 0.08)
    scene = replace(scene, params=replace(scene.params, bumper_stiffness=0.0, runner_law="thesis"))
    assert scene.params.toe_from_input == 1.0  # the descent set-up
    log = read_runlog(run_scene(scene, out=tmp_path / "bc.npz", progress=False)["log"])
    mass = log.meta["params"]["mass"]
    on_ice = np.all(log["gap"] < 0, axis=1)
    assert on_ice.sum() > 100
    err = (
        tm.g_load_normal(log["t"], log["vel"], log["quat"]) * mass * G - tm.lambda_sum(log["lam"])
    ) / (mass * G)
    assert np.median(np.abs(err[on_ice])) < 1e-3
    # on the 1 m bowl of the outer wall the two runners' tangent planes are tilted about
    # +-10 degrees from body z', so about sin(10 deg) of the cornering force shows up along z'
    assert np.percentile(np.abs(err[on_ice]), 90) < 0.08
    assert tm.g_load_normal(log["t"], log["vel"], log["quat"]).max() > 1.2  # it does corner
