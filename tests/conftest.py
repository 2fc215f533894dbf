"""Shared test settings: headless pygame and matplotlib, the repository's scene folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

SCENES = Path(__file__).resolve().parents[1] / "scenes"


@pytest.fixture
def scenes_dir() -> Path:
    """The shipped scenes folder, independent of the working directory."""
    return SCENES
