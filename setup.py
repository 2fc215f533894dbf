"""Packages and package data of the install (the rest of the configuration: pyproject.toml).

The shipped scenes stay in the top-level ``scenes/`` folder of the source tree; installed,
they are the package data ``skeleton_exudyn/scenes`` (``skeleton_exudyn.run.scene`` finds
them in either place), so ``skeleton run park_city_autopilot`` works after any install, from
any folder. The shipped tracks are ``track_builder/tracks``.
"""

from setuptools import find_namespace_packages, setup

CODE = find_namespace_packages(include=["track_builder*", "skeleton_exudyn*"])
SCENES = ["skeleton_exudyn.scenes"] + [
    f"skeleton_exudyn.scenes.{p}" for p in find_namespace_packages(where="scenes")
]

setup(
    packages=[p for p in CODE + SCENES if "__pycache__" not in p],
    package_dir={"skeleton_exudyn.scenes": "scenes"},
    package_data={"track_builder.tracks": ["*.toml", "*.csv"], **{p: ["*.toml"] for p in SCENES}},
)
