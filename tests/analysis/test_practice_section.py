"""Section practice and ghosts on a real (short) run: the section starts at the ghost's
state at the timing point, its time matches the full run's split, foreign ghosts are refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skeleton_exudyn.analysis.coaching import state_at_station
from skeleton_exudyn.analysis.practice import coaching_setup
from skeleton_exudyn.cli.main import main
from skeleton_exudyn.core.errors import SkeletonError
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import load_scene_track, make_stepper, run_scene
from skeleton_exudyn.studies.reference_run import reference_log
from tests.support.practice import timed_banked_curve


@pytest.fixture(scope="module")
def timed(tmp_path_factory):
    """The banked-curve scene on a copy of its track with two timing points on the entry
    straight (T1 at 70 m, T2 at 100 m), 4.5 s long; and its full run."""
    folder = tmp_path_factory.mktemp("practice")
    timed_banked_curve(folder)
    scene = load_scene(folder / "scene.toml")
    track = load_scene_track(scene, progress=False)
    full = run_scene(scene, out=folder / "full.npz", progress=False, track=track)
    return folder, scene, track, full


def test_section_starts_at_the_ghost_state_and_its_time_is_the_split(timed):
    folder, scene, track, full = timed
    assert full["splits"]["T2"] > full["splits"]["T1"] > 0
    setup = coaching_setup(scene, track, ghost=full["log"], point_from="T1", point_to="T2")
    ghost_state = state_at_station(read_runlog(full["log"]).arrays, 70.0)
    state, diag = make_stepper(setup.scene, track).reset()
    assert state.t == 0.0
    np.testing.assert_allclose(state.pos, ghost_state["pos"], atol=1e-9)
    np.testing.assert_allclose(state.vel, ghost_state["vel"], atol=1e-9)
    np.testing.assert_allclose(state.omega, ghost_state["omega"], atol=1e-9)
    np.testing.assert_allclose(state.quat, ghost_state["quat"], atol=1e-9)
    assert diag.s == pytest.approx(70.0, abs=1e-3)

    result = run_scene(
        setup.scene,
        out=folder / "section.npz",
        progress=False,
        track=track,
        **setup.session_options(),
    )
    assert result["stop_reason"] == "section_end"
    assert result["final_s"] >= 100.0
    split = full["splits"]["T2"] - full["splits"]["T1"]
    assert result["section_time"] == pytest.approx(split, abs=scene.solver.dt)
    assert abs(result["ghost_delta"]) <= scene.solver.dt
    assert abs(result["ghost_splits"]["T2"]) <= scene.solver.dt
    assert result["section"]["from"] == "T1" and result["section"]["to"] == "T2"
    logged = read_runlog(result["log"]).result
    assert logged["section_time"] == result["section_time"]


def test_cli_section_run_exits_0_and_records_the_history(timed, capsys, monkeypatch, tmp_path):
    folder, _, _, full = timed
    monkeypatch.setenv("SKELETON_DATA", str(tmp_path / "data"))
    out = tmp_path / "cli.npz"
    args = ["run", str(folder / "scene.toml"), "--from", "T1", "--to", "T2", "--from-log"]
    code = main(args + [full["log"], "--out", str(out), "--json"])
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert result["stop_reason"] == "section_end" and result["section_time"] > 0
    assert main(["runs", "--json"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)["runs"]
    assert entry["section"]["from"] == "T1" and entry["log"] == str(out.resolve())


def test_a_ghost_of_another_scene_version_is_refused(timed, capsys, tmp_path):
    folder, _, _, full = timed
    with np.load(full["log"]) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(arrays.pop("meta").tobytes())
    meta["params"]["mass"] = 92.0
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, meta=np.array(json.dumps(meta)), **arrays)
    code = main(["run", str(folder / "scene.toml"), "--ghost", str(foreign), "--json"])
    assert code == 2
    err = capsys.readouterr().err
    assert str(foreign) in err and "ghost refused" in err and "mass" in err


def test_unknown_point_and_to_without_from_are_bad_input(timed, capsys):
    folder, _, _, _ = timed
    assert main(["run", str(folder / "scene.toml"), "--from", "C99", "--json"]) == 2
    assert "unknown timing point 'C99'" in capsys.readouterr().err
    assert main(["run", str(folder / "scene.toml"), "--to", "T2", "--json"]) == 2
    assert "need --from" in capsys.readouterr().err


def test_without_a_ghost_the_start_state_comes_from_a_cached_autopilot_run(
    timed, tmp_path, monkeypatch
):
    folder, scene, track, _ = timed
    monkeypatch.setenv("SKELETON_CACHE", str(tmp_path / "cache"))
    reference = lambda: reference_log(scene, track)  # noqa: E731 - what skeleton run passes
    setup = coaching_setup(scene, track, point_from="T1", point_to="T2", reference=reference)
    (cached,) = (tmp_path / "cache" / "practice").glob("*.npz")
    assert setup.section.source == str(cached)
    assert read_runlog(cached).meta["inputs"]["mode"] == "autopilot"
    stamp = cached.stat().st_mtime_ns
    again = coaching_setup(scene, track, point_from="T1", reference=reference)
    assert again.section.source == str(cached) and cached.stat().st_mtime_ns == stamp
    assert again.section.s_to is None  # without --to the section runs to the end
    np.testing.assert_array_equal(setup.scene.start.state.pos, again.scene.start.state.pos)


def test_a_section_without_ghost_log_or_reference_run_is_refused(timed):
    _, scene, track, _ = timed
    with pytest.raises(SkeletonError, match="no run to take the start state from"):
        coaching_setup(scene, track, point_from="T1")
