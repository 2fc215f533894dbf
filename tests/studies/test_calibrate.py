"""Calibration from timing data: synthetic targets from the simulator itself (known parameters
plus noise) are recovered within the stated uncertainty; a pair the targets cannot tell apart
is reported; bad calibration files are refused naming file and field."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.run.scene import load_scene, scene_with_overrides
from skeleton_exudyn.run.session import load_scene_track, run_scene
from skeleton_exudyn.studies.calibrate import calibrate
from skeleton_exudyn.studies.calibration_file import (
    CalibrationError,
    calibration_from_dict,
    load_calibration,
)

pytest.importorskip("exudyn")

TRACK = """
[track]
name = "calib_incline"
start_station = 35.0
finish_station = 640.0
[[segment]]
kind = "straight"
length = 650.0
[elevation]
table = [[0.0, 100.0], [650.0, 48.0]]
[[timing]]
name = "p60"
station = 60.0
[[timing]]
name = "p200"
station = 200.0
[[timing]]
name = "p450"
station = 450.0
"""

SCENE = """
[scene]
name = "calib_incline"
track = "calib_incline.toml"
duration = 31.0
[start]
station = 35.0
speed = 5.0
[solver]
dt = 0.02
rho_inf = 0.0
contact = "compliant"
"""

POINTS = ("p60", "p200", "p450")
TRUE = {"sled.mu_rear": 0.010, "sled.cd": 0.45}


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("calib")
    (d / "calib_incline.toml").write_text(TRACK, encoding="utf-8")
    (d / "scene.toml").write_text(SCENE, encoding="utf-8")
    return d


@pytest.fixture(scope="module")
def truth(folder) -> dict:
    """Times and speeds at the timing points of a run with the true parameters."""
    scene = scene_with_overrides(load_scene(folder / "scene.toml"), TRUE)
    track = load_scene_track(scene, progress=False)
    r = run_scene(scene, out=folder / "truth.npz", track=track, progress=False)
    assert r["stop_reason"] == "time_limit"
    log = np.load(folder / "truth.npz")
    speed = np.linalg.norm(log["vel"], axis=1)
    stations = dict(track.timing_points)
    return {p: (r["splits"][p], float(np.interp(stations[p], log["s"], speed))) for p in POINTS}


def _write(folder: Path, name: str, doc: str) -> Path:
    p = folder / name
    p.write_text(doc, encoding="utf-8")
    return p


def test_synthetic_targets_recovered_within_the_stated_uncertainty(folder, truth):
    rng = np.random.default_rng(12)
    sd_t, sd_v = 0.01, 0.02
    lines = [
        "[calibrate]",
        'scene = "scene.toml"',
        "budget = 60",
        "[fit]",
        '"sled.mu_rear" = { low = 0.004, high = 0.02, start = 0.006 }',
        '"sled.cd" = { low = 0.25, high = 0.7, start = 0.3 }',
    ]
    for p, (t, v) in truth.items():
        lines += [
            "[[target]]",
            f'point = "{p}"',
            f"time = {t + rng.normal(0.0, sd_t)!r}",
            f"speed = {v + rng.normal(0.0, sd_v)!r}",
            f"time_sd = {sd_t}",
            f"speed_sd = {sd_v}",
        ]
    spec = load_calibration(_write(folder, "fit2.toml", "\n".join(lines) + "\n"))
    res = calibrate(spec, workers=0)
    assert res.runs <= 60
    for name, true in TRUE.items():
        sd = res.uncertainty[name]
        assert 0.0 < sd < 0.2 * true  # informative: the targets pin the value down
        assert abs(res.fitted[name] - true) < 3.0 * sd, (name, res.fitted[name], true, sd)
    # residuals are simulated - measured, of the size of the noise (chi2 ~ number of values)
    assert set(res.residuals) == {f"{p} {k}" for p in POINTS for k in ("time", "speed")}
    assert res.cost < 4.0 * len(res.residuals)
    assert not any("cannot tell apart" in w or "told apart" in w for w in res.warnings)
    # the JSON contract
    doc = json.loads(json.dumps(res.as_json()))
    assert {"fitted", "uncertainty", "residuals", "runs", "warnings"} <= set(doc)


def test_front_and_rear_friction_from_one_time_are_reported_unidentifiable(folder, truth):
    t, _v = truth["p450"]
    doc = f"""
[calibrate]
scene = "scene.toml"
budget = 14
[fit]
"sled.mu_front" = {{ low = 0.002, high = 0.02, start = 0.006 }}
"sled.mu_rear" = {{ low = 0.002, high = 0.02, start = 0.006 }}
[[target]]
point = "p450"
time = {t!r}
sd = 0.01
"""
    spec = load_calibration(_write(folder, "pair.toml", doc))
    steps: list[dict] = []
    res = calibrate(spec, workers=0, on_step=steps.append)
    assert res.runs <= 14
    assert steps[0]["iteration"] == 0 and len(steps) == len(res.history)
    runs = [s["runs"] for s in steps]
    assert runs == sorted(runs) and [s["chi2"] for s in steps] == sorted(
        [s["chi2"] for s in steps], reverse=True
    )
    pair = [w for w in res.warnings if "sled.mu_front" in w and "sled.mu_rear" in w]
    assert pair, res.warnings
    # only the combination is fitted: the time itself is matched
    assert abs(res.residuals["p450 time"]) < 0.05


GOOD = {
    "calibrate": {"scene": "scene.toml"},
    "fit": {"sled.cd": {"low": 0.2, "high": 0.6}},
    "target": [{"point": "p60", "time": 2.0, "sd": 0.1}],
}


def _bad(edit):
    doc = json.loads(json.dumps(GOOD))
    edit(doc)
    return doc


@pytest.mark.parametrize(
    "doc, field",
    [
        (_bad(lambda d: d.update(extra={})), "extra"),
        (_bad(lambda d: d.pop("calibrate")), "calibrate"),
        (_bad(lambda d: d["calibrate"].update(scene="nowhere.toml")), "calibrate.scene"),
        (_bad(lambda d: d["calibrate"].update(budget=1)), "calibrate.budget"),
        (_bad(lambda d: d["calibrate"].update(budget=2.5)), "calibrate.budget"),
        (_bad(lambda d: d["calibrate"].update(colour="red")), "calibrate.colour"),
        (_bad(lambda d: d.update(fit={})), "fit"),
        (
            _bad(lambda d: d["fit"].update({"sled.cd": {"low": 0.5, "high": 0.2}})),
            "fit.sled.cd.high",
        ),
        (_bad(lambda d: d["fit"]["sled.cd"].pop("low")), "fit.sled.cd.low"),
        (_bad(lambda d: d["fit"]["sled.cd"].update(start=0.9)), "fit.sled.cd.start"),
        (_bad(lambda d: d["fit"]["sled.cd"].update(step=0.1)), "fit.sled.cd.step"),
        (_bad(lambda d: d["fit"].update({"sled.wings": {"low": 0, "high": 1}})), "fit.sled.wings"),
        (_bad(lambda d: d["fit"].update({"sled.mass": {"low": -5, "high": 1}})), "fit.sled.mass"),
        (_bad(lambda d: d.update(target=[])), "target"),
        (_bad(lambda d: d["target"][0].pop("sd")), "target[0].sd"),
        (_bad(lambda d: d["target"][0].update(sd=-1.0)), "target[0].sd"),
        (_bad(lambda d: d["target"][0].update(time="fast")), "target[0].time"),
        (_bad(lambda d: d["target"][0].pop("time")), "target[0].time"),
        (_bad(lambda d: d["target"][0].update({"from": "p60", "to": "p200"})), "target[0].point"),
        (_bad(lambda d: d["target"][0].update(speed=12.0)), "target[0].sd"),
        (_bad(lambda d: d["target"][0].update(when=1)), "target[0].when"),
        (
            _bad(lambda d: d["target"].append({"from": "p60", "time": 1.0, "sd": 0.1})),
            "target[1].point",
        ),
        (_bad(lambda d: d["target"][0].update(sd=1e-300)), "target[0].sd"),
        (
            _bad(lambda d: d["target"].append({"from": "p60", "to": "p60", "time": 1.0, "sd": 1})),
            "target[1].to",
        ),
    ],
)
def test_bad_calibration_fields_are_named(folder, doc, field):
    with pytest.raises(CalibrationError) as e:
        calibration_from_dict(doc, "bad.toml", base_dir=folder)
    assert e.value.field == field and "bad.toml" in str(e.value)


def test_unknown_timing_point_refused_before_any_run(folder):
    doc = _bad(lambda d: d["target"][0].update(point="C9 in"))
    spec = calibration_from_dict(doc, "bad.toml", base_dir=folder)
    with pytest.raises(CalibrationError) as e:
        calibrate(spec, workers=0)
    assert e.value.field == "target[0].point"
    assert not list(folder.glob("runs"))


def test_shipped_park_city_calibration_file_is_valid():
    path = Path(__file__).resolve().parents[2] / "scenes" / "calibrate" / "park_city_times.toml"
    spec = load_calibration(path)
    labels = {t.label for t in spec.targets}
    assert any("C4 in" in lb for lb in labels)
    assert spec.base.track == "park_city"


def test_cli_refuses_a_bad_file_with_exit_2_and_one_json_object(folder, capsys):
    from skeleton_exudyn.cli.main import main

    bad = _write(folder, "cli_bad.toml", '[calibrate]\nscene = "scene.toml"\n[fit]\n')
    assert main(["calibrate", str(bad), "--json"]) == 2
    out, _err = capsys.readouterr()
    doc = json.loads(out)
    assert "cli_bad.toml" in doc["error"] and "'fit'" in doc["error"]


@pytest.mark.slow
def test_park_city_synthetic_split_times_recovered(tmp_path):
    """The first four curves of Park City with the autopilot: the loading speed and the drag
    coefficient behind a synthetic curve-1 speed and split times (plus noise) are recovered
    within 3 sd."""
    scenes = Path(__file__).resolve().parents[2] / "scenes"
    base = load_scene(scenes / "park_city_autopilot.toml")
    true = {"start.speed": 11.8, "sled.cd": 0.5}
    scene = scene_with_overrides(base, {**true, "scene.duration": 17.0})
    track = load_scene_track(scene, progress=False)
    r = run_scene(scene, out=tmp_path / "truth.npz", track=track, progress=False)
    log = np.load(tmp_path / "truth.npz")
    speed = np.linalg.norm(log["vel"], axis=1)
    v_c1 = float(np.interp(track.curves[0].s_entry, log["s"], speed))
    rng = np.random.default_rng(5)
    doc = {
        "calibrate": {"scene": str(scenes / "park_city_autopilot.toml"), "budget": 40},
        "fit": {
            "start.speed": {"low": 10.5, "high": 13.0, "start": 11.111},
            "sled.cd": {"low": 0.3, "high": 0.7, "start": 0.38},
        },
        "target": [
            {"point": "C1 in", "speed": v_c1 + rng.normal(0, 0.05), "sd": 0.05},
            {"point": "C3 in", "time": r["splits"]["C3 in"] + rng.normal(0, 0.02), "sd": 0.02},
            {
                "from": "C1 in",
                "to": "C4 in",
                "time": r["splits"]["C4 in"] - r["splits"]["C1 in"] + rng.normal(0, 0.02),
                "sd": 0.02,
            },
            {"point": "C4 out", "time": r["splits"]["C4 out"] + rng.normal(0, 0.02), "sd": 0.02},
        ],
    }
    spec = calibration_from_dict(doc, "park_city_synthetic.toml")
    spec = replace(spec, base=scene_with_overrides(base, {"scene.duration": 17.0}))
    res = calibrate(spec, workers=0)
    for name, v in true.items():
        assert abs(res.fitted[name] - v) < 3.0 * res.uncertainty[name], (
            name,
            res.fitted,
            res.uncertainty,
        )


def test_finish_time_target_on_a_track_without_a_finish_timing_point():
    from skeleton_exudyn.studies.calibration_file import Target

    t = Target("finish time", "time", "finish", 48.0, 0.1)
    assert t.simulated({"finished": True, "sim_time": 47.5}) == 47.5
    assert np.isnan(t.simulated({"finished": False, "sim_time": 30.0}))
    assert t.simulated({"split.finish": 47.25, "finished": True, "sim_time": 47.5}) == 47.25
    split = Target("a -> b", "split", "b", 2.0, 0.1, start="a")
    assert split.simulated({"split.a": 1.0, "split.b": 3.5}) == 2.5
    assert np.isnan(split.simulated({"split.a": 1.0}))


def test_cli_degenerate_targets_exit_2_naming_file_and_field(folder, capsys):
    from skeleton_exudyn.cli.main import main

    for body, field in (
        ('[[target]]\npoint = "p60"\ntime = 2.0\nsd = 1e-300\n', "'target[0].sd'"),
        ('[[target]]\nfrom = "p60"\nto = "p60"\ntime = 2.0\nsd = 0.1\n', "'target[0].to'"),
    ):
        bad = _write(
            folder,
            "degenerate.toml",
            '[calibrate]\nscene = "scene.toml"\n[fit]\n"sled.cd" = { low = 0.2, high = 0.6 }\n'
            + body,
        )
        assert main(["calibrate", str(bad)]) == 2
        err = capsys.readouterr().err
        assert "degenerate.toml" in err and field in err and "Traceback" not in err


def test_interrupted_calibration_reports_no_fit(folder, truth, capsys, monkeypatch):
    """A stop signal inside a batch (the sweep runner returns the rows it has, marked
    interrupted): exit 130, no fitted values, the best point so far said to be one."""
    from skeleton_exudyn.cli.main import main
    from skeleton_exudyn.studies import sweep

    real = sweep.run_batch
    calls = []

    def interrupted_second_batch(*a, **kw):
        df = real(*a, **kw)
        calls.append(len(df))
        if len(calls) == 2:
            df.attrs["interrupted"] = True
        return df

    monkeypatch.setattr(sweep, "run_batch", interrupted_second_batch)
    t60 = truth["p60"][0]
    doc = _write(
        folder,
        "interrupt.toml",
        '[calibrate]\nscene = "scene.toml"\nbudget = 20\n[fit]\n'
        '"sled.cd" = { low = 0.2, high = 0.6, start = 0.4 }\n'
        f'[[target]]\npoint = "p60"\ntime = {t60}\nsd = 0.05\n',
    )
    assert main(["calibrate", str(doc), "--workers", "0"]) == 130
    out, err = capsys.readouterr()
    assert len(calls) == 2
    assert "calibration:" not in out and "+-" not in out  # no fit reported
    lines = [ln for ln in err.splitlines() if ln.startswith("skeleton:")]
    assert len(lines) == 1 and "no fit" in lines[0] and "best point so far" in lines[0]
    assert "sled.cd = 0.4" in lines[0] and "not converged" in lines[0]
    calls.clear()
    assert main(["calibrate", str(doc), "--workers", "0", "--json"]) == 130
    got = json.loads(capsys.readouterr().out)
    assert got["interrupted"] and got["fit"] is None
    assert got["best_so_far"]["values"] == {"sled.cd": 0.4}
