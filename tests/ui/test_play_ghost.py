"""The ghost sled in the first-person view: drawn where it is in sight, never behind the
camera; the live delta on the HUD."""

from __future__ import annotations

import tempfile

import numpy as np
import pygame
import pytest

from skeleton_exudyn.analysis.telemetry import rotation_matrices
from skeleton_exudyn.ui.render import AHEAD, BEHIND, Renderer, ViewState, head_position
from tests.support.play_track import TIMING, SlidingPoint, make_grid

SIZE = (480, 270)


@pytest.fixture(scope="module")
def renderer(screen):
    r = Renderer.from_grid(SIZE, make_grid(), timing=TIMING, view_distance=60.0)
    r.show_map = False  # the map shows the ghost too: keep it out of the pixel checks
    return r


@pytest.fixture(scope="module")
def screen():
    from skeleton_exudyn.ui.window import open_window

    return open_window(SIZE)


def pose(station: float, lateral: float = 0.0):
    sp = SlidingPoint(start=station)
    sp.u = lateral
    state, diag = sp._out()
    return state, diag


def frame(renderer, screen, station: float, ghost_station: float | None, **kw) -> np.ndarray:
    """Draw the view at ``station`` (with the ghost at ``ghost_station``), save it as a PNG
    like ``--screenshot`` does and return the saved picture's pixels (x, y, rgb)."""
    state, diag = pose(station)
    ghost = {}
    if ghost_station is not None:
        g, _ = pose(ghost_station)
        ghost = {"ghost_pos": g.pos, "ghost_quat": g.quat}
    view = ViewState(t=0.0, pos=state.pos, quat=state.quat, vel=state.vel, s=diag.s, **ghost, **kw)
    renderer.draw(screen, view)
    with tempfile.TemporaryDirectory() as folder:
        path = f"{folder}/frame.png"
        pygame.image.save(screen, path)
        return pygame.surfarray.array3d(pygame.image.load(path)).copy()


def test_a_ghost_ahead_is_drawn_where_it_projects(renderer, screen):
    plain = frame(renderer, screen, 20.0, None)
    shown = frame(renderer, screen, 20.0, 28.0)
    assert renderer.ghost_drawn
    state, _ = pose(20.0)
    g, _ = pose(28.0)
    eye = head_position(state.pos, state.quat, renderer.eye_offset)
    rot = rotation_matrices(state.quat[None])[0]
    scr, depth = renderer.project(g.pos[None], eye, rot)
    px, py = (int(round(v)) for v in scr[0])
    assert depth[0] == pytest.approx(7.5, abs=0.3)  # 8 m ahead, the eye 0.5 m forward
    assert 0 <= px < SIZE[0] and 0 <= py < SIZE[1]
    before, after = plain[px, py].astype(int), shown[px, py].astype(int)
    # translucent blue over the white ice: red drops, the pixel turns bluer
    assert after[0] < before[0] - 40
    assert after[2] - after[0] > before[2] - before[0] + 20
    # only a small area changes: the ghost, not the whole picture
    changed = np.any(plain != shown, axis=2)
    assert 20 < changed.sum() < 0.2 * SIZE[0] * SIZE[1]
    ys, xs = np.nonzero(changed.T)
    assert xs.min() <= px <= xs.max() and ys.min() <= py <= ys.max()


@pytest.mark.parametrize("ghost_station", [15.0, 20.0, 19.0])
def test_a_ghost_behind_or_at_the_camera_is_not_drawn(renderer, screen, ghost_station):
    plain = frame(renderer, screen, 20.0, None)
    shown = frame(renderer, screen, 20.0, ghost_station)
    assert not renderer.ghost_drawn
    np.testing.assert_array_equal(plain, shown)


def test_delta_is_written_in_the_colour_of_its_sign(renderer, screen):
    base = frame(renderer, screen, 20.0, None)
    for delta, colour in ((0.42, BEHIND), (-0.42, AHEAD)):
        img = frame(renderer, screen, 20.0, None, delta=delta)
        diff = np.any(img != base, axis=2)
        assert diff.any()
        pixels = img[diff]
        near = np.all(np.abs(pixels.astype(int) - np.array(colour)) < 30, axis=1)
        assert near.sum() > 20, delta
