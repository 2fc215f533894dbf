"""Sweeps on Dask: a grid on a 2-process LocalCluster, serial against cluster rows, resume after
an interruption, failing runs inside a sweep, bad sweep files, Parquet against CSV."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from skeleton_exudyn.cli.main import main
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.studies import sweep as sweep_mod
from skeleton_exudyn.studies.sweep import run_batch, run_sweep
from skeleton_exudyn.studies.sweep_cluster import sweep_client
from skeleton_exudyn.studies.sweep_file import SweepError, load_sweep, points
from skeleton_exudyn.studies.sweep_store import WALL_CLOCK_COLUMNS

pytest.importorskip("exudyn")
pytest.importorskip("distributed")

SCENES = Path(__file__).resolve().parents[2] / "scenes"
GRID = f"""
[sweep]
scene = "{SCENES / "straight_incline.toml"}"
mode = "grid"
[axes]
"scene.duration" = [1.0]
"sled.mu_rear" = [0.006, 0.012]
"start.speed" = {{ start = 10.0, stop = 12.0, num = 3 }}
"""


@pytest.fixture(scope="module")
def client():
    """One 2-process LocalCluster for the module (start-up and kernel warm-up cost seconds)."""
    with sweep_client(workers=2) as c:
        yield c


def _write(tmp_path: Path, text: str, name: str = "grid.toml") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _physics(df: pd.DataFrame) -> pd.DataFrame:
    return df.drop(columns=list(WALL_CLOCK_COLUMNS)).reset_index(drop=True)


def test_grid_on_two_processes_against_serial(tmp_path, client):
    """The 6-run grid on the 2-process cluster: one row per combination, both workers used,
    the sled slides farther from a higher start speed and less far with more rear friction,
    and the rows equal those of the same sweep run in this process bit for bit (apart from
    the wall-clock columns)."""
    spec = load_sweep(_write(tmp_path, GRID))
    ov = points(spec)
    df = run_batch(spec.base, ov, client=client, progress=False)
    assert len(df) == 6 and df.attrs["done"] == 6 and df.attrs["failed"] == 0
    assert df["worker"].nunique() == 2
    assert (df["stop_reason"] == "time_limit").all()
    assert np.allclose(df["sim_time"], 1.0, rtol=0, atol=1e-9)
    assert list(df["sled.mu_rear"]) == [0.006] * 3 + [0.012] * 3
    for mu, g in df.groupby("sled.mu_rear"):
        assert np.all(np.diff(g.sort_values("start.speed")["final_s"]) > 0.9), mu
    lo, hi = (
        df[df["sled.mu_rear"] == m].set_index("start.speed")["final_s"] for m in (0.006, 0.012)
    )
    assert (hi < lo).all()
    # 1D check: over 1 s on the 10 % incline the speed gain is below g sin(slope) * 1 s
    gain = df["max_speed"] - df["start.speed"]
    assert ((gain > 0.5) & (gain < 9.81 * math.sin(math.atan(0.1)))).all()
    serial = run_batch(spec.base, ov, workers=0, progress=False)
    assert serial["worker"].str.startswith("local:").all()
    pd.testing.assert_frame_equal(_physics(df), _physics(serial), check_exact=True)


def test_local_workers_keep_the_default_heap(client):
    # Dask's MALLOC_TRIM_THRESHOLD_ would make every variant's arrays fresh, page-faulted mmaps
    import os

    got = client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_"))
    assert len(got) == 2 and set(got.values()) == {None}
    assert set(client.run(lambda: os.environ.get("OPENBLAS_NUM_THREADS")).values()) == {"1"}


def test_folder_resume_after_an_interruption_and_tables_agree(tmp_path, client, monkeypatch):
    """Interrupted after 4 runs (Ctrl-C in the driver): those rows are on disk; the same sweep
    into the same folder skips them and runs the other 2; Parquet, CSV and the returned
    table agree, and sweep.json holds the sweep file, the run list and the versions."""
    path = _write(tmp_path, GRID)
    out = tmp_path / "out"
    real = sweep_mod.execute_run
    calls = []

    def stop_after_four(run, log_dir, pts):
        if len(calls) == 4:
            raise KeyboardInterrupt
        calls.append(run.run_id)
        return real(run, log_dir, pts)

    monkeypatch.setattr(sweep_mod, "execute_run", stop_after_four)
    first = run_sweep(path, workers=0, out=out, progress=False)
    assert first.attrs["interrupted"] and first.attrs["done"] == 4
    assert len(pd.read_parquet(out / "results.parquet")) == 4
    monkeypatch.setattr(sweep_mod, "execute_run", real)

    again = run_sweep(path, out=out, progress=False, client=client)
    assert (again.attrs["skipped"], again.attrs["done"], again.attrs["runs"]) == (4, 2, 6)
    assert not again.attrs["interrupted"]
    pq = pd.read_parquet(out / "results.parquet")
    csv = pd.read_csv(out / "results.csv")
    for c in ("log", "error"):  # empty text reads back as a missing value
        csv[c] = ["" if pd.isna(v) else v for v in csv[c]]
    assert list(pq["run_id"]) == list(again["run_id"]) and len(pq) == 6
    pd.testing.assert_frame_equal(pq, csv, check_dtype=False, check_exact=True)
    pd.testing.assert_frame_equal(pq, again.reset_index(drop=True), check_exact=True)
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["sweep"]["axes"]["sled.mu_rear"] == [0.006, 0.012]
    assert [r["run_id"] for r in meta["runs"]] == list(pq["run_id"])
    assert {"dask", "pyarrow", "exudyn", "numba"} <= set(meta["versions"])

    third = run_sweep(path, out=out, progress=False, workers=0)
    assert (third.attrs["skipped"], third.attrs["done"]) == (6, 0)


def test_failing_runs_are_rows_and_the_sweep_goes_on(tmp_path, client):
    """Start offsets across the straight: 1.0 m overturns on the wall (left_track), one
    Newton iteration cannot reach a tolerance of 1e-30 (solver_failure); every other run ends
    normally and every run has its row. A start off the section (2.0 m) is refused before any
    run. Sent to the running cluster by its scheduler address, as ``--scheduler`` does."""
    base = load_scene(SCENES / "straight_incline.toml")
    ov = [{"scene.duration": 1.0, "start.lateral": x} for x in (0.0, 1.0, -0.5)]
    ov.append({"scene.duration": 1.0, "solver.max_iterations": 1, "solver.newton_tol": 1e-30})
    address = client.scheduler.address  # as --scheduler: a client of its own on the cluster
    df = run_batch(base, ov, scheduler=address, progress=False)
    reasons = list(df["stop_reason"])
    assert reasons == ["time_limit", "left_track", "time_limit", "solver_failure"]
    assert df.attrs["failed"] == 2 and df.attrs["done"] == 4
    assert df.loc[1, "error"] == "" and "overturned" in df.loc[1, "stop_message"]
    with pytest.raises(SweepError, match="axes.start.lateral"):
        run_batch(base, [{"scene.duration": 1.0, "start.lateral": 2.0}], client=client)


BAD = [
    ('"sled.nope" = [1.0]', "axes.sled.nope"),
    ('"sled.mu_rear" = [-0.01, 0.01]', "axes.sled.mu_rear"),
    ('"nothing.at_all" = [1.0]', "axes.nothing.at_all"),
    ('"inputs.autopilot.k_zz" = [1.0]', "axes.inputs.autopilot.k_zz"),
    ('"start.station" = [20.0, 5000.0]', "axes.start.station"),
    ('"scene.track" = ["no_such_track"]', "axes.scene.track"),
    ('"sled.cd" = []', "axes.sled.cd"),
    ('"sled.cd" = [0.3, 0.3]', "axes.sled.cd"),
    ('"mu_rear" = [0.01]', "axes.mu_rear"),
    ('"sled.cd" = { start = 0.3, stop = 0.4, num = 0 }', "axes.sled.cd.num"),
    ('"sled.cd" = { start = 0.3, stop = 0.4 }', "axes.sled.cd"),
    ('"sled.cd" = { dist = "uniform", low = 0.3, high = 0.4 }', "axes.sled.cd"),
    ("", "axes"),
]
BAD_RANDOM = [
    ('"sled.cd" = { dist = "cauchy", low = 0.3, high = 0.4 }', "axes.sled.cd.dist"),
    ('"sled.cd" = { dist = "uniform", low = 0.4, high = 0.3 }', "axes.sled.cd.high"),
    ('"sled.cd" = { dist = "uniform", low = 0.3 }', "axes.sled.cd.high"),
    ('"sled.cd" = { dist = "loguniform", low = 0.0, high = 0.3 }', "axes.sled.cd.low"),
    ('"sled.cd" = { dist = "normal", mean = 0.3, sd = 0.0 }', "axes.sled.cd.sd"),
    (
        '"sled.cd" = { dist = "normal", mean = 0.3, sd = 0.1, high = 0.5, low = 0.6 }',
        "axes.sled.cd.high",
    ),
    ('"sled.cd" = { dist = "uniform", low = 0.3, high = 0.4, sd = 1.0 }', "axes.sled.cd.sd"),
    ('"sled.cd" = { dist = "normal", mean = -0.3, sd = 0.01 }', "axes.sled.cd"),
    ('"sled.cd" = { start = 0.3, stop = 0.4, num = 2 }', "axes.sled.cd"),
]
BAD_SWEEP = [
    ('mode = "fractal"', "sweep.mode"),
    ('mode = "random"\nsamples = 0', "sweep.samples"),
    ('mode = "lhs"\nsamples = -3', "sweep.samples"),
    ('mode = "random"', "sweep.samples"),
    ("samples = 5", "sweep.samples"),
    ("seed = -1", "sweep.seed"),
    ('keep_logs = "yes"', "sweep.keep_logs"),
    ("workers = 3", "sweep.workers"),
    ('name = "a/b"', "sweep.name"),
]


def _sweep_text(sweep_extra: str, axes: str, scene: str | None = None) -> str:
    scene = scene or str(SCENES / "straight_incline.toml")
    return f'[sweep]\nscene = "{scene}"\n{sweep_extra}\n[axes]\n{axes}\n'


@pytest.mark.parametrize("axes, fld", BAD)
def test_bad_grid_sweep_files_are_refused_naming_file_and_field(tmp_path, axes, fld):
    _refused(tmp_path, _sweep_text("", axes), fld)


@pytest.mark.parametrize("axes, fld", BAD_RANDOM)
def test_bad_random_sweep_files_are_refused_naming_file_and_field(tmp_path, axes, fld):
    _refused(tmp_path, _sweep_text('mode = "random"\nsamples = 4', axes), fld)


@pytest.mark.parametrize("extra, fld", BAD_SWEEP)
def test_bad_sweep_tables_are_refused_naming_file_and_field(tmp_path, extra, fld):
    _refused(tmp_path, _sweep_text(extra, '"sled.cd" = [0.3]'), fld)


def test_a_missing_scene_is_refused(tmp_path):
    _refused(tmp_path, _sweep_text("", '"sled.cd" = [0.3]', scene="nowhere.toml"), "sweep.scene")


def _refused(tmp_path: Path, text: str, fld: str) -> None:
    """Refused by the command line too: exit 2, the file and field named, nothing written."""
    path = _write(tmp_path, text, "bad.toml")
    out = tmp_path / "out"
    with pytest.raises(SweepError) as e:
        run_sweep(path, out=out, workers=0, progress=False)
    assert e.value.file == str(path) and e.value.field == fld, str(e.value)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "0", "--json"]) == 2
    assert not out.exists()


def test_random_and_lhs_samples_within_their_distributions(tmp_path):
    """Seeded and reproducible; uniform and log-uniform within bounds, a bounded normal
    truncated; LHS puts exactly one sample in each of the n strata of every axis."""
    axes = (
        '"sled.cd" = { dist = "uniform", low = 0.3, high = 0.45 }\n'
        '"sled.mu_rear" = { dist = "loguniform", low = 0.005, high = 0.02 }\n'
        '"start.lateral" = { dist = "normal", mean = 0.0, sd = 0.2, low = -0.1, high = 0.3 }\n'
        '"solver.contact" = ["compliant", "bilateral"]'
    )
    for mode in ("random", "lhs"):
        spec = load_sweep(
            _write(tmp_path, _sweep_text(f'mode = "{mode}"\nsamples = 40\nseed = 7', axes))
        )
        pts = pd.DataFrame(points(spec))
        assert pts.equals(pd.DataFrame(points(spec)))
        assert pts["sled.cd"].between(0.3, 0.45).all()
        assert pts["sled.mu_rear"].between(0.005, 0.02).all()
        assert pts["start.lateral"].between(-0.1, 0.3).all()
        assert set(pts["solver.contact"]) == {"compliant", "bilateral"}
        if mode == "lhs":
            strata = np.floor((pts["sled.cd"] - 0.3) / 0.15 * 40).astype(int)
            assert sorted(strata) == list(range(40))
            logs = np.log(pts["sled.mu_rear"] / 0.005) / np.log(4.0)
            assert sorted(np.floor(logs * 40).astype(int)) == list(range(40))


def test_command_line_json_and_kept_logs(tmp_path, capsys):
    """``skeleton sweep --json`` prints the contract's keys; with keep_logs every row names
    its run log, which holds that run (same stop reason and final station); run again the
    sweep skips every run."""
    text = GRID.replace("[0.006, 0.012]", "[0.006]").replace(
        'mode = "grid"', 'mode = "grid"\nkeep_logs = true'
    )
    path = _write(tmp_path, text)
    out = tmp_path / "cli"
    assert main(["sweep", str(path), "--workers", "0", "--out", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r) == {"runs", "done", "failed", "skipped", "wall_time", "out"}
    assert (r["runs"], r["done"], r["failed"], r["skipped"]) == (3, 3, 0, 0)
    from skeleton_exudyn.run.runlog import read_runlog

    for row in pd.read_parquet(out / "results.parquet").itertuples():
        assert Path(row.log) == (out / "logs" / f"{row.run_id}.npz").resolve()
        log = read_runlog(row.log)
        assert log.result["stop_reason"] == row.stop_reason
        assert log["s"][-1] == row.final_s
    assert main(["sweep", str(path), "--workers", "0", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["skipped"] == 3


def _exit_on_quarter(run, log_dir, pts, real=sweep_mod.execute_run):
    """A run that kills its worker process (start.lateral = 0.25); the others run normally."""
    import os

    if run.overrides.get("start.lateral") == 0.25:
        os._exit(3)
    return real(run, log_dir, pts)


@pytest.mark.slow
def test_a_run_that_kills_its_worker_is_tried_once_more_then_recorded(tmp_path, monkeypatch):
    """The run's worker dies, the task goes to the other worker, which dies too: the run is a
    ``worker_lost`` row, the other runs finish, and a resumed sweep runs that one again."""
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    base = load_scene(SCENES / "straight_incline.toml")
    ov = [{"scene.duration": 1.0, "start.lateral": x} for x in (0.0, 0.25, -0.25, 0.1)]
    out = tmp_path / "out"
    monkeypatch.setattr(sweep_mod, "execute_run", _exit_on_quarter)
    with sweep_client(workers=2) as c:
        df = run_batch(base, ov, client=c, out=out, progress=False)
    assert list(df["stop_reason"]) == ["time_limit", "worker_lost", "time_limit", "time_limit"]
    assert "KilledWorker" in df.loc[1, "error"]
    monkeypatch.setattr(sweep_mod, "execute_run", sweep_mod.execute_run.__defaults__[0])
    again = run_batch(base, ov, workers=0, out=out, progress=False)
    assert (again.attrs["skipped"], again.attrs["done"]) == (3, 1)
    assert list(again["stop_reason"]) == ["time_limit"] * 4


@pytest.mark.slow  # builds a Park City variant (minutes on a loaded machine)
def test_track_variants_are_left_to_the_workers(tmp_path, monkeypatch):
    """The driver builds the base track only: geometry variants are checked by range there
    and built where their runs run (here: in-process, as on a worker), out of the on-disk
    cache; the base track's timing point names are the variant's."""
    from skeleton_exudyn.run.scene import load_scene, track_spec
    from skeleton_exudyn.studies.sweep import prepare_tracks
    from skeleton_exudyn.studies.sweep_file import make_runs
    from skeleton_exudyn.studies.sweep_worker import execute_run
    from track_builder import cache
    from track_builder.centerline import CenterLine
    from track_builder.track import timing_points

    monkeypatch.setenv("SKELETON_CACHE", str(tmp_path / "cache"))
    base = load_scene(SCENES / "park_city_autopilot.toml")
    ov = [{"track.c4_shift": x, "scene.duration": 0.5} for x in (-10.0, 0.0, 15.0)]
    runs = make_runs(base, ov)
    names = prepare_tracks(runs, build_variants=False)
    assert len(cache.list_entries()) == 1  # the base track only
    assert "C4 in" in names
    variant = runs[2].resolved_scene()
    spec = track_spec(variant.track, variant.track_knobs)
    assert {n for n, _ in timing_points(spec, CenterLine(spec))} == set(names)
    row = execute_run(runs[2], None, names)
    assert row["stop_reason"] == "time_limit", row["error"]
    assert len(cache.list_entries()) == 1  # the variant was not stored
