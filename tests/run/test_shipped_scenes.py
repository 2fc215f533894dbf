"""Shipped scenes are found in one place and by name, from any working folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.run.scene import (
    SHIPPED_SCENES,
    load_scene,
    resolve_scene_path,
    shipped_scene,
)

SOURCE_SCENES = Path(__file__).resolve().parents[2] / "scenes"


def test_the_shipped_folder_is_the_source_trees_scenes_folder_here() -> None:
    # in a source checkout (and an editable install); installed, skeleton_exudyn/scenes
    assert SHIPPED_SCENES == SOURCE_SCENES
    assert shipped_scene("park_city_autopilot") == SOURCE_SCENES / "park_city_autopilot.toml"
    assert shipped_scene("park_city_autopilot.toml") == shipped_scene("park_city_autopilot")
    assert shipped_scene("sweeps/park_city_randomized") is not None
    assert shipped_scene("no_such_scene") is None and shipped_scene("") is None
    assert shipped_scene(str(SOURCE_SCENES / "park_city.toml")) is None  # absolute: a path


def test_a_scene_is_loaded_by_name_from_another_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    scene = load_scene("straight_incline")
    assert scene.path == SOURCE_SCENES / "straight_incline.toml" and scene.track
    # a file of that name in the working folder is that file, not the shipped scene
    (tmp_path / "straight_incline.toml").write_text(
        "[scene]\nname = 'mine'\ntrack = 'straight_incline'\nduration = 1.0\n"
    )
    assert load_scene("straight_incline.toml").name == "mine"
    assert resolve_scene_path("straight_incline.toml") == Path("straight_incline.toml")
    assert os.getcwd() == str(tmp_path)


def test_an_unknown_name_is_reported_as_the_missing_file(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SceneError) as info:
        load_scene("no_such_scene")
    assert info.value.file == "no_such_scene" and info.value.field == "<file>"


def test_the_install_carries_every_package_shipped_scene_and_track() -> None:
    """pyproject.toml's listed packages are the tree's packages, and its package data hold
    each file of scenes/ (installed as skeleton_exudyn/scenes) and of track_builder/tracks
    (a non-editable install has no source tree to fall back on). The globs are expanded as
    setuptools expands them: from the package's folder, ``*`` not crossing a ``/``."""
    import glob

    from track_builder.files import read_toml

    root = SOURCE_SCENES.parent
    config = read_toml(root / "pyproject.toml")["tool"]["setuptools"]
    package_dir = config["package-dir"]
    assert package_dir == {"skeleton_exudyn.scenes": "scenes"}
    code = {
        ".".join(p.parent.relative_to(root).parts)
        for top in ("skeleton_exudyn", "track_builder")
        for p in (root / top).rglob("__init__.py")
    }
    assert sorted(config["packages"]) == sorted(code | {"skeleton_exudyn.scenes"})

    def data(package: str) -> set[str]:
        folder = root / package_dir.get(package, package.replace(".", "/"))
        patterns = config["package-data"][package]
        return {f for pat in patterns for f in glob.glob(pat, root_dir=folder)}

    scenes = {p.relative_to(root / "scenes").as_posix() for p in (root / "scenes").rglob("*.toml")}
    assert len(scenes) > 10 and any("/" in s for s in scenes)
    assert data("skeleton_exudyn.scenes") == scenes
    tracks = {
        f"tracks/{p.name}"
        for p in (root / "track_builder" / "tracks").iterdir()
        if p.suffix in (".toml", ".csv")
    }
    assert "tracks/park_city.toml" in tracks and data("track_builder") == tracks


def test_a_tracks_example_descents_come_from_its_shipped_scene() -> None:
    from skeleton_exudyn.studies.descent_imu import example_scene

    assert example_scene("park_city") == SHIPPED_SCENES / "park_city_autopilot.toml"
    assert example_scene("banked_curve") == SHIPPED_SCENES / "banked_curve.toml"
    with pytest.raises(SceneError, match="field 'track'"):
        example_scene("s_bend")
