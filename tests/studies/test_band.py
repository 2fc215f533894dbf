"""Uncertainty band: percentiles and the sensitivity ranking on tables with a known law, a
small real band on the incline, and the shipped Park City band file is valid."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from skeleton_exudyn.studies.band import band_summary, percentiles, run_band
from skeleton_exudyn.studies.sweep_file import SweepError, expand, load_sweep

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _table(n: int = 400, seed: int = 3) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    a, b, c = rng.uniform(0, 1, n), rng.uniform(10, 20, n), rng.uniform(-1, 1, n)
    finish = 50.0 + 3.0 * a + 0.1 * b + rng.normal(0.0, 0.05, n)  # c has no effect
    top = 32.0 - 2.0 * c + rng.normal(0.0, 0.05, n)
    df = pd.DataFrame(
        {
            "x.a": a,
            "x.b": b,
            "x.c": c,
            "finished": True,
            "stop_reason": "finish",
            "max_speed": top,
            "split.C1 in": 1.0 + 0.1 * a,
            "speed.C1 in": 12.0 + 0.0 * a,
            "split.finish": finish,
            "speed.finish": 30.0 + 0.0 * a,
            "sim_time": finish,
        }
    )
    df.loc[:9, ["finished", "stop_reason", "split.finish"]] = [False, "left_track", np.nan]
    return df


def test_percentiles_of_a_known_distribution():
    q = percentiles(np.arange(101.0))
    assert [q[k] for k in ("p5", "p25", "p50", "p75", "p95")] == [5.0, 25.0, 50.0, 75.0, 95.0]
    assert np.isnan(percentiles(np.array([np.nan]))["p50"])


def test_ranking_follows_the_known_law_and_stops_are_left_out():
    df = _table()
    s = band_summary(df, ["x.a", "x.b", "x.c"])
    assert s["runs"] == 400 and s["finished"] == 390
    assert s["stop_reasons"] == {"finish": 390, "left_track": 10}
    # finish = 50 + 3a + 0.1 b: sd contributions 3/sqrt(12) = 0.87 and 1/sqrt(12) = 0.29
    rank = s["sensitivity"]["finish_time"]["ranking"]
    assert [r["name"] for r in rank][:2] == ["x.a", "x.b"]
    total = np.hypot(3.0, 1.0) / np.sqrt(12.0)
    assert rank[0]["src"] == pytest.approx(3.0 / np.sqrt(12.0) / total, abs=0.03)
    assert rank[1]["src"] == pytest.approx(1.0 / np.sqrt(12.0) / total, abs=0.03)
    assert abs(rank[2]["src"]) < 0.03 and rank[0]["spearman"] > 0.8
    assert s["sensitivity"]["finish_time"]["r2"] > 0.99
    top = s["sensitivity"]["top_speed"]["ranking"]
    assert top[0]["name"] == "x.c" and top[0]["src"] < -0.99 and top[0]["spearman"] < -0.99
    # the stops (rows 0-9) have the smallest a: a leads the ranking of finishing
    df2 = df.copy()
    df2["x.a"] = np.where(df2["finished"], df2["x.a"] + 1.0, df2["x.a"])
    fails = band_summary(df2, ["x.a", "x.b", "x.c"])["sensitivity"]["finished"]["ranking"]
    assert fails[0]["name"] == "x.a" and fails[0]["src"] > 0
    fin = df[df["finished"]]["split.finish"]
    assert s["finish_time"]["p50"] == pytest.approx(float(np.median(fin)))
    assert s["points"]["C1 in"]["speed"]["p5"] == pytest.approx(12.0)


def test_band_file_must_sample(tmp_path):
    f = tmp_path / "grid.toml"
    f.write_text(
        f'[sweep]\nscene = "{SCENES / "straight_incline.toml"}"\nmode = "grid"\n'
        '[axes]\n"sled.cd" = [0.4, 0.5]\n',
        encoding="utf-8",
    )
    with pytest.raises(SweepError) as e:
        run_band(f, workers=0, progress=False)
    assert e.value.field == "sweep.mode"
    f2 = tmp_path / "lhs.toml"
    f2.write_text(
        f'[sweep]\nscene = "{SCENES / "straight_incline.toml"}"\nmode = "lhs"\nsamples = 4\n'
        '[axes]\n"sled.cd" = { dist = "uniform", low = 0.4, high = 0.5 }\n',
        encoding="utf-8",
    )
    with pytest.raises(SweepError) as e:
        run_band(f2, samples=1, workers=0, progress=False)
    assert e.value.field == "--samples"


def test_shipped_park_city_band_is_valid():
    spec = load_sweep(SCENES / "band" / "park_city_band.toml")
    assert spec.mode == "lhs" and spec.samples >= 200
    names = {a.name for a in spec.axes}
    assert {"track.c4_shift", "sled.mu_rear", "sled.cd"} <= names
    from dataclasses import replace

    runs = expand(replace(spec, samples=5))  # every sampled scene validated
    assert len(runs) == 5 and all(r.scene.track_knobs for r in runs)


def test_small_real_band_on_a_short_incline(tmp_path):
    pytest.importorskip("exudyn")
    (tmp_path / "short.toml").write_text(
        '[track]\nname = "short"\nstart_station = 35.0\nfinish_station = 90.0\n'
        '[[segment]]\nkind = "straight"\nlength = 100.0\n'
        "[elevation]\ntable = [[0.0, 10.0], [100.0, 0.0]]\n"
        '[[timing]]\nname = "p60"\nstation = 60.0\n',
        encoding="utf-8",
    )
    (tmp_path / "scene.toml").write_text(
        '[scene]\ntrack = "short.toml"\nduration = 20.0\n[start]\nstation = 35.0\n',
        encoding="utf-8",
    )
    f = tmp_path / "band.toml"
    f.write_text(
        '[sweep]\nscene = "scene.toml"\nname = "b"\nmode = "lhs"\nsamples = 4\nseed = 1\n'
        '[axes]\n"sled.cd" = { dist = "uniform", low = 0.3, high = 0.6 }\n'
        '"start.speed" = { dist = "uniform", low = 8.0, high = 12.0 }\n',
        encoding="utf-8",
    )
    s = run_band(f, workers=0, out=tmp_path / "out", progress=False)
    assert s["runs"] == 4 and s["finished"] == 4
    doc = json.loads((tmp_path / "out" / "band.json").read_text(encoding="utf-8"))
    assert doc["inputs"] == ["sled.cd", "start.speed"]
    q = doc["finish_time"]
    assert q["p5"] <= q["p25"] <= q["p50"] <= q["p75"] <= q["p95"]
    # a faster start reaches the finish sooner: the start speed leads the ranking
    rank = doc["sensitivity"]["finish_time"]["ranking"]
    assert rank[0]["name"] == "start.speed" and rank[0]["spearman"] == pytest.approx(-1.0)


def test_too_few_samples_for_the_unknowns_refused(tmp_path, capsys):
    from skeleton_exudyn.cli.main import main

    axes = "".join(
        f'"sled.{k}" = {{ dist = "uniform", low = 0.4, high = 0.5 }}\n'
        for k in ("cd", "cs_front", "cs_rear")
    )
    f = tmp_path / "few.toml"
    f.write_text(
        f'[sweep]\nscene = "{SCENES / "straight_incline.toml"}"\nmode = "lhs"\nsamples = 4\n'
        f"[axes]\n{axes}",
        encoding="utf-8",
    )
    assert main(["band", str(f), "--workers", "0"]) == 2  # the file's 4 < 3 + 2
    err = capsys.readouterr().err
    assert "few.toml" in err and "'sweep.samples'" in err and "at least 5 samples" in err
    assert main(["band", str(f), "--samples", "3", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "'--samples'" in err and "3 unknowns" in err and "Traceback" not in err


def test_band_with_no_finished_descent_says_so():
    import pandas as pd

    from skeleton_exudyn.studies.band import format_band

    df = pd.DataFrame(
        {
            "finished": [False, False, False],
            "stop_reason": ["left_track"] * 3,
            "sim_time": [3.0, 4.0, 5.0],
            "max_speed": [10.0, 11.0, 12.0],
            "split.p60": [float("nan")] * 3,
            "speed.p60": [float("nan")] * 3,
            "sled.cd": [0.3, 0.4, 0.5],
        }
    )
    s = band_summary(df, ["sled.cd"])
    assert s["finished"] == 0 and s["sensitivity"]["finish_time"]["ranking"] == []
    text = format_band(s)
    assert "no descent finished" in text and "nan" not in text
    assert "(stops: left_track 3)" in text and "{" not in text  # no Python repr
