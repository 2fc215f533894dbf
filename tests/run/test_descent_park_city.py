"""Descents of the Park City track with the autopilot: the first four curves (CI), the whole
track on both backends, randomized starts and gains (slow), lift-off and landing."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import load_scene_track, run_scene

pytest.importorskip("exudyn")

G = 9.81


@pytest.fixture(scope="module")
def scene():
    return load_scene(Path(__file__).resolve().parents[2] / "scenes" / "park_city_autopilot.toml")


@pytest.fixture(scope="module")
def track(scene):
    return load_scene_track(scene, progress=False)


def _speed_at(log, station: float) -> float:
    speed = np.linalg.norm(log["vel"], axis=1)
    return float(np.interp(station, log["s"], speed))


def _frictionless_time(track, s_a: float, s_b: float, v_a: float) -> float:
    """Time (s) a frictionless point mass on the profile line needs from s_a to s_b when it
    passes s_a at v_a: v(s)^2 = v_a^2 + 2 g (z(s_a) - z(s)), t = integral ds / v."""
    s = np.linspace(s_a, s_b, 4001)
    z = track.centerline.elevation(s)
    v = np.sqrt(v_a**2 + 2.0 * G * (z[0] - z))
    return float(np.trapezoid(1.0 / v, s))


def test_first_four_curves_without_a_stop_and_energy_bounds(scene, track, tmp_path):
    """From the 35 m mark at 40 km/h through the exit of curve 4 at dt = 0.01 s: no stop,
    every runner compliant (no tension), and the sled slower than a frictionless point mass on
    the same profile: its speed at curve 1 below the frictionless speed from the start, its
    time from curve 1 to curve 4 above the frictionless time from its own curve-1 speed.
    (The competition's 9.127 s and 12.611 m/s are informative comparisons, not a test.)"""
    c1, c4 = track.curves[0], track.curves[3]
    r = run_scene(
        scene.with_overrides(duration=c4.s_exit / 16.0),
        out=tmp_path / "c4.npz",
        track=track,
        progress=False,
    )
    assert r["stop_reason"] == "time_limit", r["stop_message"]
    assert r["final_s"] > c4.s_exit
    log = read_runlog(r["log"])
    v_c1 = _speed_at(log, c1.s_entry)
    z0, z1 = track.centerline.elevation([scene.start.station, c1.s_entry])
    assert v_c1 < np.sqrt(scene.start.speed**2 + 2.0 * G * (z0 - z1))
    split = r["splits"]["C4 in"] - r["splits"]["C1 in"]
    assert split > _frictionless_time(track, c1.s_entry, c4.s_entry, v_c1)
    assert r["contacts"]["tension_steps"] == 0


# measured on the blade-law main descent (calibrated drag, top speed 37 m/s) at dt = 0.01 s:
# with its event refinement the reference backend's energy balance closes to 0.2 % (Exudyn
# 0.5 %), but the two backends' descents part by 0.12 s at the finish (against Exudyn's own
# descent at dt = 0.0025 the reference is 0.04 s early, Exudyn 0.08 s late: each backend's
# discretisation at the landings) and cornering slip differs by 3 %: known, open
BLADE_REFERENCE_AGREEMENT = pytest.mark.xfail(
    strict=True, reason="the backends' descents part by 0.12 s at dt 0.01 under the blade law"
)


@pytest.mark.slow
@pytest.mark.parametrize(
    "backend, dt",
    [
        ("exudyn", 0.01),
        ("reference", 0.01),
        ("exudyn", 0.001),
    ],
)
def test_whole_track(scene, track, tmp_path, backend: str, dt: float):
    """The README's main job: start to finish with the stop reason 'finish', slower than a
    frictionless point mass on the same profile from the same start speed, its top speed
    below the frictionless speed at the track's lowest point, and the mechanical energy's
    loss accounted for by the modelled forces within 1 % (energy budget)."""
    sc = scene.with_overrides(backend=backend, dt=dt)
    r = run_scene(sc, out=tmp_path / "full.npz", track=track, progress=False)
    assert r["finished"] and r["stop_reason"] == "finish", r["stop_message"]
    s0, s1 = scene.start.station, track.finish_station
    assert r["sim_time"] > _frictionless_time(track, s0, s1, scene.start.speed)
    z = track.centerline.elevation(np.linspace(s0, s1, 2001))
    assert r["max_speed"] < np.sqrt(scene.start.speed**2 + 2.0 * G * (z[0] - z.min()))
    assert abs(r["energy_budget"]["numerical"]) < 0.01 * r["energy_dissipated"]


@pytest.mark.slow
@BLADE_REFERENCE_AGREEMENT
def test_both_backends_agree_on_the_whole_descent(scene, track, tmp_path):
    """Exudyn and the reference solver on the full autopilot descent at dt = 0.01 s: finish
    times within 0.05 s, centres of mass within 0.5 m at every common instant, energy
    budgets within 1 % per channel above 1 kJ (measured: 15 ms, see the closing figures)."""
    logs, results = {}, {}
    for backend in ("exudyn", "reference"):
        sc = scene.with_overrides(backend=backend)
        results[backend] = run_scene(
            sc, out=tmp_path / f"{backend}.npz", track=track, progress=False
        )
        assert results[backend]["finished"], results[backend]["stop_message"]
        logs[backend] = read_runlog(results[backend]["log"])
    a, b = results["exudyn"], results["reference"]
    assert abs(a["splits"]["finish"] - b["splits"]["finish"]) < 0.05
    n = min(len(logs["exudyn"]), len(logs["reference"]))
    gap = np.linalg.norm(logs["exudyn"]["pos"][:n] - logs["reference"]["pos"][:n], axis=1)
    assert gap.max() < 0.5, (
        f"largest position difference {gap.max():.3f} m at t = {gap.argmax() * 0.01:.2f} s"
    )
    for key, value in a["energy_budget"].items():
        if abs(value) > 1000.0:
            assert b["energy_budget"][key] == pytest.approx(value, rel=0.01), key


@pytest.mark.slow
def test_randomized_descents(scene, track, tmp_path):
    """The shipped sweep of 100 descents (start speed 36-44 km/h, start lateral offset
    +-0.3 m, every autopilot gain at 0.8-1.2 times its default; seeded) on the sweep runner:
    every run finishes, each slower than a frictionless point mass on the profile from its own
    start speed and below that point mass's top speed. Prints the spread of finish times."""
    from skeleton_exudyn.studies.sweep import run_sweep

    sweep = Path(__file__).resolve().parents[2] / "scenes" / "sweeps" / "park_city_randomized.toml"
    df = run_sweep(sweep, out=tmp_path / "sweep", progress=False)
    assert len(df) == 100 and df.attrs["done"] == 100
    bad = df[~df["finished"]]
    assert bad.empty, bad[["run_id", "stop_reason", "stop_message", "final_s"]].to_string()
    s0, s1 = scene.start.station, track.finish_station
    z = track.centerline.elevation(np.linspace(s0, s1, 2001))
    for row in df.to_dict("records"):
        v0 = row["start.speed_kmh"] / 3.6
        assert row["sim_time"] > _frictionless_time(track, s0, s1, v0), row["run_id"]
        assert row["max_speed"] < np.sqrt(v0**2 + 2.0 * G * (z[0] - z.min())), row["run_id"]
    t = df["sim_time"]
    print(f"randomized descents: 100 of 100 finished in {t.min():.2f}-{t.max():.2f} s")


def test_lift_off_and_landing_in_a_banked_curve(scenes_dir, tmp_path):
    """At 30 m/s (above the R = 25 m curve's design speed) the runners lift off at the entry
    and exit and land again: every lift-off ends on the ice, the landings stay below 4 m g
    per runner end, no body point is left on the wall, and the run reaches the finish."""
    sc = load_scene(scenes_dir / "banked_curve.toml")
    sc = replace(sc, start=replace(sc.start, speed=30.0))
    r = run_scene(sc, out=tmp_path / "bc.npz", progress=False)
    assert r["finished"], r["stop_message"]
    log = read_runlog(r["log"])
    off = log["gap"] > 0.0
    landings = int(np.sum(off[:-1] & ~off[1:]))
    assert r["contacts"]["lift_off_steps"] > 10 and landings >= 3
    assert not off[-1].any()
    mg = log.meta["params"]["mass"] * 9.81
    assert log["lam"].max() < 4.0 * mg
    assert log["extra_wall_force"][-1] == 0.0


@pytest.mark.parametrize("a, survives", [(0.35, True), (0.175, False)])
def test_touching_a_side_wall_at_speed(tmp_path, a: float, survives: bool):
    """Unsteered at 20 m/s, 0.3 m left of the centre and heading 0.1 rad into the left wall of
    the straight: with the descent scenes' contact base (a = 0.35 m) the sled bounces off and
    slides on for 4 s without a runner leaving the ice; with the thesis's a = 0.175 m the
    wall's yaw kick spins it (body points slam the wall, runners off the ice for more than
    1 s of the 4; at 25 m/s it overturns). Thesis runner law: with the blade law's stiff
    runners the unsteered sled rides into the wall on its heading and the compliant Exudyn
    step fails to converge at 2.2 s (an open problem of the blade law)."""
    from skeleton_exudyn.run.scene import scene_from_dict

    sc = scene_from_dict(
        {
            "scene": {"track": "straight_incline", "duration": 4.0},
            "sled": {
                "a": a,
                "toe_from_input": 1.0,
                "bumper_stiffness": 2.8e5,
                "runner_law": "thesis",
            },
            "start": {"station": 20.0, "speed": 20.0, "lateral": 0.3, "heading": 0.1},
            "inputs": {"mode": "none"},
        }
    )
    r = run_scene(sc, out=tmp_path / "wall.npz", progress=False)
    log = read_runlog(r["log"])
    assert np.abs(log["contact_u"]).max() > 0.625  # a runner reaches the fillet of the wall
    if survives:
        assert r["stop_reason"] == "time_limit", r["stop_message"]
        assert r["contacts"]["lift_off_steps"] == 0
        assert log["lam"].max() < 0.5 * log.meta["params"]["mass"] * 9.81
    else:
        assert r["contacts"]["lift_off_steps"] > 100, r["contacts"]
