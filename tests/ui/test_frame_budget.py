"""The render scale chosen before a picture, from its predicted cost (no OpenGL)."""

from __future__ import annotations

import pytest

from skeleton_exudyn.ui.frame_budget import ScalePicker

SCALES = (1.0, 0.75, 0.5)


def cost(scale: float, triangles: int) -> float:
    """A software rasteriser's picture, ms: 14 ms of pixels at scale 1, 0.4 us a triangle."""
    return 14.0 * scale**2 + 0.4e-3 * triangles


def drive(picker: ScalePicker, tris: list[int], scale: float = 1.0) -> list[tuple]:
    """Pictures with these triangle counts: (scale chosen, cost) of each."""
    out = []
    for n in tris:
        scale = picker.choose(scale, n)
        c = cost(scale, n)
        picker.observe(scale, n, c)
        out.append((scale, c))
    return out


def test_the_scale_drops_before_a_picture_with_more_triangles_would_miss_the_budget():
    picker = ScalePicker(SCALES, budget_ms=12.0)
    # triangles vary around 6000 (the slope is learnt from them), then jump to 12000 in
    # one picture (a curve comes into view): 0.75 costs 7.9 + 4.8 = 12.7 ms there
    tris = [6000 + (i % 7) * 300 for i in range(400)] + [12000] * 50
    shots = drive(picker, tris, scale=0.75)
    assert picker.k == pytest.approx(0.4e-3, rel=0.1)
    assert [s for s, _ in shots[:400]] == [0.75] * 400  # 7.9 + 2.4..3.1 ms: inside 12
    assert cost(0.75, 12000) > 12.0  # drawn at the old scale it would miss the budget
    assert shots[400][0] == 0.5  # the jump is met at once, before it is drawn
    assert all(c <= 12.0 for _, c in shots)


def test_from_full_scale_only_the_first_picture_misses_the_budget():
    shots = drive(ScalePicker(SCALES, budget_ms=12.0), [6000 + (i % 7) * 300 for i in range(200)])
    assert shots[0][0] == 1.0 and shots[0][1] > 12.0
    assert all(c <= 12.0 for _, c in shots[1:]) and shots[-1][0] in (0.75, 0.5)


def test_the_scale_goes_back_up_only_after_the_hold_and_with_margin():
    picker = ScalePicker(SCALES, budget_ms=12.0, hold=30)
    shots = drive(picker, [12000] * 40 + [1000] * 200)
    scales = [s for s, _ in shots]
    first_up = next(i for i in range(40, len(scales)) if scales[i] > scales[i - 1])
    assert first_up - 40 <= 30 and scales[first_up] == 0.75
    # 0.75 with 1000 triangles is predicted at 8.3 ms (under 0.7 x 12); 1.0 at 14.4: it
    # stays at 0.75
    assert scales[-1] == 0.75 and all(c <= 12.0 for _, c in shots[first_up:])


def test_an_unseen_scale_is_estimated_in_proportion_to_its_pixels():
    picker = ScalePicker(SCALES, budget_ms=12.0)
    assert picker.predict(1.0, 5000) is None and picker.choose(1.0, 5000) == 1.0
    picker.observe(1.0, 0, 16.0)
    assert picker.predict(0.5, 0) == pytest.approx(4.0)
    assert picker.predict(0.75, 0) == pytest.approx(9.0)
    with pytest.raises(ValueError, match="largest first"):
        ScalePicker((0.5, 1.0))


def test_one_picture_stretched_by_other_programs_does_not_move_the_scale():
    picker = ScalePicker(SCALES, budget_ms=12.0)
    drive(picker, [6000 + (i % 7) * 300 for i in range(100)], scale=0.75)
    picker.observe(0.75, 6000, 60.0)  # descheduled for 50 ms
    assert picker.choose(0.75, 6000) == 0.75
    for _ in range(5):  # a lasting slowdown does
        picker.observe(0.75, 6000, 30.0)
    assert picker.choose(0.75, 6000) == 0.5


def test_an_overestimated_slope_does_not_make_more_pixels_look_cheap():
    picker = ScalePicker(SCALES, budget_ms=12.0, hold=5)
    picker.k = 2.0e-3  # 5 x the true slope, as a noisy fit might give
    for _ in range(20):  # steady 10 ms pictures at 3/4 with 10 000 triangles
        assert picker.choose(0.75, 10000) == 0.75
        picker.observe(0.75, 10000, 10.0)
    # the cost without the triangles' part reads -10 ms; scaled by the pixels it would say
    # scale 1 costs 2 ms. The whole cost scaled says 17.8 ms: stay at 3/4.
    assert picker.predict(1.0, 10000) > 12.0
    assert picker.choose(0.75, 10000) == 0.75


def split_cost(scale: float, triangles: int) -> tuple[float, float]:
    """A picture with a part that does not grow with the pixels (vertex work, upload, the
    scale to the window: 4 ms and 0.1 us a triangle) and one that does (8 ms at scale 1):
    (cost ms, the pixels' part ms)."""
    px = 8.0 * scale**2
    return 4.0 + 0.1e-3 * triangles + px, px


def test_a_step_up_scales_only_the_pixels_part_when_the_pictures_tell_it():
    picker = ScalePicker(SCALES, budget_ms=12.0, hold=30)
    scale, shots = 0.5, []
    for _ in range(200):
        scale = picker.choose(scale, 5000)
        c, px = split_cost(scale, 5000)
        picker.observe(scale, 5000, c, pixel_ms=px)
        shots.append((scale, c))
    scales = [s for s, _ in shots]
    # at 1/2: 4.5 + 2 ms. The whole cost scaled would say 3/4 costs 14.6 ms; the pixels'
    # part scaled says 4.5 + 2 x 2.25 = 9.0 (under 0.85 x 12): up after the hold
    assert scales[:30] == [0.5] * 30 and scales[-1] == 0.75
    assert all(c <= 12.0 for _, c in shots)
    # scale 1 from 3/4: 4.5 + 4.5 x 1.78 = 12.5 ms, over the margin: no step up
    assert picker.predict(1.0, 5000) == pytest.approx(12.5)
    assert 1.0 not in scales


def test_without_the_pixels_part_a_step_up_is_the_whole_cost_scaled():
    picker = ScalePicker(SCALES, budget_ms=12.0, hold=5)
    for _ in range(40):
        c, _ = split_cost(0.5, 5000)
        assert picker.choose(0.5, 5000) == 0.5  # 6.5 x 2.25 = 14.6 ms at 3/4
        picker.observe(0.5, 5000, c)
    assert picker.predict(0.75, 5000) == pytest.approx(6.5 * 2.25)
    with pytest.raises(ValueError, match="pixel_ms"):
        picker.observe(0.5, 5000, 8.0, pixel_ms=9.0)
