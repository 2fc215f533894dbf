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


def test_the_install_carries_every_shipped_scene_and_track(monkeypatch) -> None:
    """setup.py's packages and package data hold each file of scenes/ (installed as
    skeleton_exudyn/scenes) and of track_builder/tracks (a non-editable install has no
    source tree to fall back on)."""
    import fnmatch

    pytest.importorskip("setuptools")
    from distutils.core import run_setup

    root = SOURCE_SCENES.parent
    monkeypatch.chdir(root)
    dist = run_setup(str(root / "setup.py"), stop_after="init")
    assert dist.package_dir == {"skeleton_exudyn.scenes": "scenes"}
    shipped = [
        ("skeleton_exudyn.scenes", p.relative_to(root / "scenes"))
        for p in (root / "scenes").rglob("*.toml")
    ]
    shipped += [
        ("track_builder", p.relative_to(root / "track_builder"))
        for p in (root / "track_builder" / "tracks").iterdir()
        if p.suffix in (".toml", ".csv")
    ]
    assert len(shipped) > 10
    for base, rel in shipped:
        package = ".".join((base, *rel.parent.parts))
        assert package in dist.packages, package
        assert any(fnmatch.fnmatch(rel.name, pat) for pat in dist.package_data.get(package, ())), (
            rel
        )
    assert "skeleton_exudyn.run" in dist.packages and "track_builder.importers" in dist.packages
    assert not [p for p in dist.packages if "__pycache__" in p]
