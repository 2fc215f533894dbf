"""The energy-loss budget of a run: the logged change of mechanical energy equals minus the
integrated dissipation of every modelled force (plus the athlete's input) within 1 % of the
dissipated energy; the channels against independent integrals; sections."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.core.params import G
from skeleton_exudyn.run.energy import TOTAL_KEYS, sections
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import run_scene

pytest.importorskip("exudyn")
SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _run(name: str, backend: str, duration: float, tmp_path):
    sc = load_scene(SCENES / f"{name}.toml").with_overrides(backend=backend, duration=duration)
    r = run_scene(sc, out=tmp_path / f"{name}_{backend}.npz", progress=False)
    assert r["stop_reason"] in ("time_limit", "finish"), r["stop_message"]
    return r, read_runlog(r["log"])


def _check_balance(r, log) -> None:
    b = r["energy_budget"]
    dissipated = r["energy_dissipated"]
    e = log["energy"]
    # the logged mechanical-energy change against the integrated channels, independently
    physical = sum(b[k] for k in TOTAL_KEYS if k != "numerical")
    assert dissipated > 500.0
    assert abs((e[0] - e[-1]) + b["input"] - physical) <= 0.01 * dissipated
    assert abs(b["numerical"]) <= 0.01 * dissipated
    for k in TOTAL_KEYS:
        if k != "numerical":
            assert b[k] >= 0.0, k
    # sections add up to the run
    secs = r["energy_budget_sections"]
    for k in TOTAL_KEYS:
        assert sum(s[k] for s in secs.values()) == pytest.approx(b[k], rel=1e-9, abs=1e-6)


@pytest.mark.parametrize("backend", ["exudyn", "reference"])
def test_straight_incline_budget(backend, tmp_path):
    """On the 10 % straight: only drag and runner friction; drag equals the integral of
    rho(z) C_D A |v|^3 / 2 over the log, runner friction mu m g cos(slope) times the distance
    (both within 0.5 %), and the balance closes."""
    r, log = _run("straight_incline", backend, 5.0, tmp_path)
    _check_balance(r, log)
    b = r["energy_budget"]
    p = log.meta["params"]
    v = np.linalg.norm(log["vel"], axis=1)
    k = 0.5 * p["cd"] * p["width"] * p["depth"] * p["air_density"]
    k = k * np.exp(-p["air_density_decay"] * (log["pos"][:, 2] - p["air_z_ref"]))
    pw = k * v**3
    assert b["drag"] == pytest.approx(
        np.sum(0.5 * (pw[1:] + pw[:-1]) * np.diff(log["t"])), rel=5e-3
    )
    dist = float(np.sum(np.linalg.norm(np.diff(log["pos"], axis=0), axis=1)))
    mu = 0.5 * (p["mu_front"] + p["mu_rear"])
    friction = mu * p["mass"] * G * np.cos(np.arctan(0.1)) * dist
    assert b["runner_friction"] == pytest.approx(friction, rel=5e-3)
    assert b["cornering_slip"] < 1e-6 * b["drag"] and b["body"] == 0.0
    assert list(r["energy_budget_sections"]) == ["straight"]


@pytest.mark.parametrize("backend", ["exudyn", "reference"])
def test_banked_curve_budget(backend, tmp_path):
    """The R = 25 m banked curve with the autopilot: cornering slip and body contact appear
    in the curve's section, and the balance closes."""
    r, log = _run("banked_curve", backend, 8.0, tmp_path)
    _check_balance(r, log)
    secs = r["energy_budget_sections"]
    assert "C1" in secs and "S0-1" in secs
    assert secs["C1"]["cornering_slip"] > 3.0 * secs["S0-1"]["cornering_slip"]
    lost = r["energy_time_lost"]
    assert lost["drag"] > lost["runner_friction"] > 0.0


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["exudyn", "reference"])
def test_park_city_first_fifteen_seconds_budget(backend, tmp_path):
    r, log = _run("park_city_autopilot", backend, 15.0, tmp_path)
    _check_balance(r, log)
    assert {"S0-1", "C1", "S1-2", "C4"} <= set(r["energy_budget_sections"])


def test_section_names_from_timing_points():
    tp = [("start", 0.0), ("C1 in", 50.0), ("C1 out", 94.0), ("C2 in", 102.0), ("C2 out", 150.0)]
    tp += [("C3 in", 150.0), ("C3 out", 200.0), ("finish", 300.0)]
    names = [(n, lo, hi) for n, lo, hi in sections(tp)]
    assert [n for n, _, _ in names] == ["S0-1", "C1", "S1-2", "C2", "C3", "S3-F"]
    assert names[1][1:] == (50.0, 94.0) and names[-1][1] == 200.0
    assert [n for n, _, _ in sections([("start", 0.0)])] == ["straight"]


def test_time_lost_estimate_against_a_run_without_friction(tmp_path):
    """On the straight incline the first-order time lost to runner friction (carried to the
    end with the drag's relaxation) matches the time by which a frictionless run reaches the
    same final station earlier, within 5 %."""
    from skeleton_exudyn.run.scene import scene_from_dict

    def incline(name: str, **sled):
        sc = scene_from_dict(
            {
                "scene": {"track": "straight_incline", "duration": 8.0, "name": name},
                "sled": sled,
                "start": {"station": 20.0, "speed": 11.0},
            }
        )
        return run_scene(sc, out=tmp_path / f"{name}.npz", progress=False)

    ref = incline("ref")
    free = read_runlog(incline("free", mu_front=0.0, mu_rear=0.0)["log"])
    s_end = ref["final_s"]
    actual = ref["final_t"] - float(np.interp(s_end, free["s"], free["t"]))
    estimate = ref["energy_time_lost"]["runner_friction"]
    assert actual > 0.05
    assert estimate == pytest.approx(actual, rel=0.05)
