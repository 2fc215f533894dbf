"""Window and renderer fixtures of the play and replay loop tests (320 x 180, synthetic track)."""

from __future__ import annotations

import pytest

from skeleton_exudyn.ui.render import Renderer
from skeleton_exudyn.ui.window import open_window
from tests.support.play_loop import SIZE
from tests.support.play_track import TIMING, make_grid


@pytest.fixture(scope="module")
def screen():
    """A headless pygame window of SIZE."""
    return open_window(SIZE)


@pytest.fixture(scope="module")
def renderer(screen):
    """The first-person renderer of the synthetic track, 40 m view distance."""
    return Renderer.from_grid(SIZE, make_grid(), timing=TIMING, view_distance=40.0)
