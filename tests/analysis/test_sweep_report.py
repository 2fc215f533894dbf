"""Sweep report on synthetic result tables: the least-squares sensitivities recover a known
linear law, failures land on the right curve, every figure and the summary are written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from skeleton_exudyn.analysis.sweep_report import curve_label, sensitivity, sweep_report
from skeleton_exudyn.cli.main import main
from skeleton_exudyn.studies.sweep_file import SweepError

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _folder(tmp_path: Path, n: int = 40, fail_at=(100.0, 350.0, 30.0, float("nan"))) -> Path:
    """A sweep folder whose finish time is exactly 50 + 400 mu + 20 cd - 0.5 v0 (s)."""
    rng = np.random.default_rng(3)
    mu = rng.uniform(0.006, 0.018, n)
    cd = rng.uniform(0.3, 0.45, n)
    v0 = rng.uniform(10.0, 12.0, n)
    t = 50.0 + 400.0 * mu + 20.0 * cd - 0.5 * v0
    rows = []
    for i in range(n):
        failed = i < len(fail_at)
        rows.append(
            {
                "run_id": f"r{i:03d}",
                "sled.mu_rear": mu[i],
                "sled.cd": cd[i],
                "start.speed": v0[i],
                "solver.contact": "compliant",
                "stop_reason": ("error" if np.isnan(fail_at[i]) else "left_track")
                if failed
                else "finish",
                "finished": not failed,
                "sim_time": 5.0 if failed else t[i],
                "max_speed": 20.0 + i * 0.1,
                "final_s": fail_at[i] if failed else 400.0,
            }
        )
    folder = tmp_path / "sw"
    folder.mkdir()
    pd.DataFrame(rows).to_parquet(folder / "results.parquet")
    meta = {
        "name": "synthetic",
        "scene": str(SCENES / "banked_curve.toml"),
        "runs": [
            {
                k: r[k]
                for k in ("run_id", "sled.mu_rear", "sled.cd", "start.speed", "solver.contact")
            }
            for r in rows
        ],
    }
    (folder / "sweep.json").write_text(json.dumps(meta))
    return folder


def test_sensitivities_recover_a_linear_law_and_failures_by_curve(tmp_path):
    folder = _folder(tmp_path)
    s = sweep_report(folder)
    out = folder / "report"
    assert set(s["figures"]) == {
        "finish_time.png",
        "top_speed.png",
        "finish_vs_parameters.png",
        "failures_by_curve.png",
    }
    for f in [*s["figures"], "summary.json"]:
        assert (out / f).stat().st_size > 0
    assert json.loads((out / "summary.json").read_text()) == s
    assert s["varied"] == [
        "sled.mu_rear",
        "sled.cd",
        "start.speed",
    ]  # the constant text axis is out
    sens = s["sensitivity"]
    assert sens["runs"] == 36 and sens["r2"] == pytest.approx(1.0, abs=1e-12)
    p = sens["parameters"]
    for name, b in (("sled.mu_rear", 400.0), ("sled.cd", 20.0), ("start.speed", -0.5)):
        assert p[name]["per_unit"] == pytest.approx(b, rel=1e-9)
        assert p[name]["per_10_percent"] == pytest.approx(0.1 * b * p[name]["mean"], rel=1e-12)
        span = p[name]["high"] - p[name]["low"]
        assert p[name]["per_10_percent_of_range"] == pytest.approx(0.1 * b * span, rel=1e-12)
        assert p[name]["stderr_per_unit"] < 1e-6 * abs(b)
    assert s["failures_by_curve"] == {"C1": 1, "after C1": 1, "before C1": 1, "no steps (error)": 1}
    assert s["stop_reasons"] == {"finish": 36, "left_track": 3, "error": 1}
    assert s["finish_time"]["count"] == 36


def test_sensitivity_standard_errors_against_the_textbook_formula():
    """Noisy samples: slope and its standard error equal those of simple linear regression."""
    rng = np.random.default_rng(1)
    x = rng.uniform(0.0, 1.0, 50)
    y = 3.0 + 2.0 * x + rng.normal(0.0, 0.1, 50)
    s = sensitivity(x.reshape(-1, 1), y, ["x"])["parameters"]["x"]
    xm = x - x.mean()
    b = float(xm @ (y - y.mean()) / (xm @ xm))
    resid = y - (y.mean() + b * xm)
    se = float(np.sqrt(resid @ resid / (50 - 2) / (xm @ xm)))
    assert s["per_unit"] == pytest.approx(b, rel=1e-10)
    assert s["stderr_per_unit"] == pytest.approx(se, rel=1e-10)
    assert sensitivity(x[:1].reshape(1, 1), y[:1], ["x"])["parameters"] == {}
    exact = sensitivity(x[:2].reshape(2, 1), y[:2], ["x"])
    assert exact["parameters"]["x"]["stderr_per_unit"] is None and "exact fit" in exact["note"]


def test_curve_labels():
    curves = [(1, 60.0, 100.0), (2, 150.0, 200.0)]
    assert [curve_label(s, curves) for s in (10.0, 60.0, 120.0, 175.0, 300.0)] == [
        "before C1",
        "C1",
        "after C1",
        "C2",
        "after C2",
    ]


def test_command_line_and_a_folder_without_results(tmp_path, capsys):
    folder = _folder(tmp_path)
    assert main(["sweep-report", str(folder), "--out", str(tmp_path / "rep"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["finished"] == 36
    with pytest.raises(SweepError, match="results.parquet"):
        sweep_report(tmp_path / "nothing")
    assert main(["sweep-report", str(tmp_path / "nothing")]) == 2
    assert not (tmp_path / "nothing" / "report").exists()
