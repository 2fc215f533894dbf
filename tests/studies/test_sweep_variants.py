"""Geometry variants of a sweep (a band over track knobs): their knobs checked by range where
the sweep is read, each variant's spec parsed once, where its run runs, and its track built
there out of the on-disk cache."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import track_builder.layout
from skeleton_exudyn.run import scene as scene_mod
from skeleton_exudyn.run.scene import load_scene, scene_with_overrides, track_spec
from skeleton_exudyn.studies.sweep_file import SweepError, make_runs, run_id

ROOT = Path(__file__).resolve().parents[2]
SCENES = ROOT / "scenes"


@pytest.fixture
def parses(monkeypatch):
    """The track spec files parsed from here on (an empty spec memo first)."""
    seen: list[tuple[str, dict | None]] = []
    real = track_builder.layout.load_checked_spec

    def counting(path, knobs=None):
        seen.append((Path(path).name, knobs))
        return real(path, knobs=knobs)

    scene_mod._parsed_spec.cache_clear()
    monkeypatch.setattr(track_builder.layout, "load_checked_spec", counting)
    yield seen
    scene_mod._parsed_spec.cache_clear()


def test_variants_keep_the_base_track_here_and_resolve_to_the_scene_of_their_knobs(parses):
    base = load_scene(SCENES / "park_city_autopilot.toml")
    parses.clear()
    ov = [
        {"track.c4_shift": x, "sled.cd": cd} for x, cd in ((-10.0, 0.5), (0.0, 0.55), (15.0, 0.6))
    ]
    runs = make_runs(base, ov)
    # the base spec is parsed once for every scene (read with the base scene above); of the
    # variants only the first is parsed here, in full
    assert [k for _, k in parses] == [{"c4_shift": -10.0}]
    for r, o in zip(runs, ov, strict=True):
        assert r.scene.track_knobs == base.track_knobs
        assert r.scene.params.cd == o["sled.cd"]
        assert r.geometry == {"track.c4_shift": o["track.c4_shift"]}
    parses.clear()
    full = scene_with_overrides(base, ov[2])
    assert runs[2].resolved_scene() == full  # the scene the run would have had before
    assert runs[2].run_id == run_id(full)  # so a results folder from before still resumes
    # the variant's spec, parsed by its scene's validation, serves its track build
    assert track_spec(full.track, full.track_knobs) is track_spec(full.track, full.track_knobs)
    assert [k for _, k in parses] == [{"c4_shift": 15.0}]


@pytest.mark.parametrize(
    ("axis", "value", "expected"),
    [
        ("track.c4_shift", 999.0, "a number in"),
        ("track.no_such_knob", 1.0, "one of the geometry knobs"),
    ],
)
def test_a_knob_the_rules_refuse_is_refused_before_anything_runs(axis, value, expected):
    base = load_scene(SCENES / "park_city_autopilot.toml")
    ok = {"track.c4_shift": 0.0}
    with pytest.raises(SweepError, match=expected) as e:
        make_runs(base, [ok, {axis: value}], where="band.toml")
    assert e.value.field == f"axes.{axis}" and "band.toml" in str(e.value)


def test_the_spec_memo_follows_the_file(tmp_path):
    src = ROOT / "track_builder" / "tracks" / "straight_incline.toml"
    path = tmp_path / "incline.toml"
    shutil.copy(src, path)
    first = track_spec(str(path))
    assert track_spec(str(path)) is first
    path.write_text(path.read_text() + "\n# edited\n")
    again = track_spec(str(path))
    assert again is not first and again == first  # parsed anew, same content
