"""First-person view: eq. 4.1 camera, projection, depth order, and a picture of the track."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame
import pytest

from skeleton_exudyn.ui.render import FLOOR, Renderer, ViewState, head_position
from skeleton_exudyn.ui.window import open_window
from tests.support.play_track import TIMING, SlidingPoint, make_grid

SIZE = (640, 360)


@pytest.fixture(scope="module")
def screen():
    return open_window(SIZE)


@pytest.fixture(scope="module")
def renderer(screen):
    return Renderer.from_grid(SIZE, make_grid(), timing=TIMING)


def yaw_quat(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def view_at(station: float, **kw) -> ViewState:
    state, diag = SlidingPoint(start=station).reset()
    return ViewState(t=state.t, pos=state.pos, quat=state.quat, vel=state.vel, s=diag.s, **kw)


def test_head_is_half_a_metre_ahead_along_body_x():
    p = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(head_position(p, yaw_quat(0.0)), [1.5, 2.0, 3.0])
    np.testing.assert_allclose(head_position(p, yaw_quat(np.pi / 2)), [1.0, 2.5, 3.0], atol=1e-12)
    pitch_down = np.array([np.cos(0.1), 0.0, np.sin(0.1), 0.0])  # 0.2 rad about y'
    np.testing.assert_allclose(
        head_position(p, pitch_down), p + 0.5 * np.array([np.cos(0.2), 0.0, -np.sin(0.2)])
    )


def test_projection_puts_ahead_at_the_centre_left_to_the_left_and_up_above(renderer):
    eye, rot = np.zeros(3), np.eye(3)
    pts = np.array([[10.0, 0, 0], [10.0, 1.0, 0], [10.0, 0, 1.0], [20.0, 1.0, 0]])
    px, depth = renderer.project(pts, eye, rot)
    cx, cy = SIZE[0] / 2, SIZE[1] / 2
    np.testing.assert_allclose(px[0], [cx, cy])
    assert px[1, 0] < cx and px[1, 1] == pytest.approx(cy)
    assert px[2, 1] < cy and px[2, 0] == pytest.approx(cx)
    # twice as far -> half the offset from the centre (pinhole camera)
    assert cx - px[3, 0] == pytest.approx((cx - px[1, 0]) / 2)
    np.testing.assert_allclose(depth, [10, 10, 10, 20])
    # a yawed camera sees a point on its own x' axis at the centre
    rot90 = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    px2, _ = renderer.project(np.array([[0.0, 10.0, 0.0]]), eye, rot90)
    np.testing.assert_allclose(px2[0], [cx, cy])


def test_drawn_columns_follow_the_section_within_the_error_bound():
    grid = make_grid()
    cols = Renderer.columns(grid.points, max_error=0.003, max_span=0.6)
    assert cols[0] == 0 and cols[-1] == 79 and {1, 78} <= set(cols)
    assert len(cols) < 40  # flat floor and straight walls take few
    floor = np.abs(grid.w[cols]) < 0.6
    assert 2 <= floor.sum() <= 4
    # every dropped point lies within the bound of the chord between its drawn neighbours
    pts = grid.points[::40]
    worst = 0.0
    for a, b in zip(cols[:-1], cols[1:], strict=True):
        p0, p1 = pts[:, a], pts[:, b]
        d = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1, keepdims=True)
        for i in range(a + 1, b):
            v = pts[:, i] - p0
            off = v - np.einsum("kj,kj->k", v, d)[:, None] * d
            worst = max(worst, float(np.linalg.norm(off, axis=1).max()))
    assert worst < 0.003


def test_quads_are_painted_far_to_near_and_all_in_front(renderer):
    scr, col, dist = renderer.quads(view_at(62.0))
    assert len(dist) > 200
    assert np.all(np.diff(dist) <= 1e-12)
    assert np.all(dist > 0) and np.all((col >= 0) & (col <= 255.0 + 1e-9))


def test_frame_shows_the_track_and_is_saved_to_png(renderer, screen, tmp_path):
    renderer.draw(screen, view_at(20.0, m_alpha=40.0, m_hs=-5.0, splits=[("T1", 3.2)]))
    path = tmp_path / "frame.png"
    pygame.image.save(screen, str(path))
    img = pygame.surfarray.array3d(pygame.image.load(str(path))).astype(int)  # (W, H, 3)
    flat = img.reshape(-1, 3)
    colours = {tuple(c) for c in flat[::7]}
    assert len(colours) > 50
    # lower middle: mostly ice (bright, bluish white, close to the floor colour when lit)
    w, h = SIZE
    patch = img[w // 3 : 2 * w // 3, int(0.6 * h) : int(0.8 * h)].reshape(-1, 3)
    ice = (patch.min(axis=1) > 150) & (patch[:, 2] >= patch[:, 0])
    assert ice.mean() > 0.9
    assert np.abs(patch.mean(axis=0) - FLOOR).max() < 60
    # the top middle is sky, darker and bluer than the ice
    sky = img[w // 2 - 20 : w // 2 + 20, 5:40].reshape(-1, 3).mean(axis=0)
    assert sky[2] > sky[0] + 40 and sky.sum() < patch.mean(axis=0).sum()


def test_walls_are_shaded_apart_from_the_floor(renderer, screen):
    renderer.show_map = False
    try:
        renderer.draw(screen, view_at(20.0))
    finally:
        renderer.show_map = True
    img = pygame.surfarray.array3d(screen).astype(float)
    w, h = SIZE
    floor = img[w // 2, int(0.75 * h)]
    left_wall, right_wall = img[int(0.04 * w), int(0.3 * h)], img[int(0.96 * w), int(0.3 * h)]
    for wall in (left_wall, right_wall):
        assert floor.sum() - wall.sum() > 60
    assert np.abs(left_wall - right_wall).sum() > 15  # lit from one side


def test_late_status_is_drawn_in_red(renderer, screen):
    def red_pixels(late: bool) -> int:
        renderer.draw(screen, view_at(20.0, late=late, lag=0.120))
        img = pygame.surfarray.array3d(screen).astype(int)
        region = img[SIZE[0] - 330 :, SIZE[1] - 60 :]
        return int(
            np.count_nonzero((region[..., 0] > 180) & (region[..., 1] < 80) & (region[..., 2] < 80))
        )

    assert red_pixels(False) == 0 and red_pixels(True) > 30


def test_bad_grid_shape_is_refused():
    with pytest.raises(ValueError, match="points must be"):
        Renderer((64, 48), np.arange(3.0), np.arange(4.0), np.zeros((3, 5, 3)))
