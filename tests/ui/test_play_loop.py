"""The play loop: pacing, logs equal to the headless run loop, hot-plug, pause, quit, restart."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame
import pytest

from skeleton_exudyn.core.controller import DeviceConfig
from skeleton_exudyn.core.inputs import ScriptInput, Timeline
from skeleton_exudyn.run.runlog import RunLogWriter, read_runlog
from skeleton_exudyn.run.session import RunSession
from skeleton_exudyn.ui.devices import GameController, KeyboardInput
from skeleton_exudyn.ui.pacing import FrameTimes, LoopOptions, Pacer
from skeleton_exudyn.ui.play import PlayLoop, attempt_path
from skeleton_exudyn.ui.render import Renderer
from tests.support.play_loop import META, SIZE, FakeClock, Scheduled, key, script
from tests.support.play_track import FINISH, TIMING, SlidingPoint, make_grid


def sessions(stepper, source, path, duration):
    def new(attempt: int) -> RunSession:
        return RunSession(
            stepper,
            source,
            RunLogWriter(attempt_path(path, attempt), META),
            duration,
            FINISH,
            1.0,
            TIMING,
        )

    return new


def play(
    stepper,
    source,
    path,
    renderer,
    screen,
    duration=3.0,
    plan=None,
    speed=1.0,
    fps=30.0,
    clock=None,
    **opts,
):
    clock = clock or FakeClock()
    pygame.event.clear()
    loop = PlayLoop(
        sessions(stepper, source, path, duration),
        renderer,
        screen,
        source,
        timing=TIMING,
        options=LoopOptions(speed=speed, fps=fps, size=SIZE, **opts),
        events=Scheduled(plan or {}),
        clock=clock,
        sleep=clock.sleep,
    )
    return loop.run(), loop


# -- pacing ------------------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [1.0, 0.25, 2.0])
def test_pacer_keeps_sim_time_with_the_wall_clock(speed):
    clock = FakeClock()
    dt, fps = 0.01, 60.0
    p = Pacer(dt, speed, clock=clock)
    sim = 0.0
    p.start(sim)
    for _ in range(300):
        sim += p.steps_due(sim) * dt
        p.frame_done(sim)
        clock.sleep(1.0 / fps)
    wall = clock.now - 1.0 / fps  # the last frame's steps ran before the last sleep
    assert speed * wall - dt < sim <= speed * wall + 1e-9
    assert p.late_frames == 0 and p.max_lag == 0.0 and p.frames == 300


def test_pacer_counts_late_frames_when_steps_cost_more_than_real_time():
    clock = FakeClock()
    dt = 0.01
    p = Pacer(dt, 1.0, clock=clock, late_after=0.02, resync_after=0.5, max_catchup=0.1)
    sim = 0.0
    p.start(sim)
    for _ in range(200):
        for _ in range(p.steps_due(sim)):
            sim += dt
            clock.sleep(0.015)  # each 10 ms step takes 15 ms of wall time
        p.frame_done(sim)
        clock.sleep(1.0 / 60)
    lags = np.array(p.lags)
    assert p.late_frames == int(np.count_nonzero(lags > p.late_after)) > 0
    assert p.max_lag == pytest.approx(lags.max())
    assert p.resyncs >= 1 and p.max_lag <= p.resync_after + 0.1 + 1e-9
    # each resync drops the lag: simulated time falls behind the wall clock, by design
    assert sim < clock.now


@pytest.mark.parametrize("spread", [False, True])
def test_a_slow_frame_is_caught_up_over_the_next_frames_when_spread(spread):
    clock = FakeClock()
    dt, fps = 0.01, 60.0
    p = Pacer(dt, 1.0, clock=clock, spread=spread)
    sim, steps = 0.0, []
    p.start(sim)
    for i in range(240):
        n = p.steps_due(sim)
        steps.append(n)
        sim += n * dt
        p.frame_done(sim)
        clock.sleep(0.070 if i == 120 else 1.0 / fps)  # one frame of 70 ms
    after = steps[121:]
    # 60 fps at 100 Hz: 1 or 2 steps a frame; the 70 ms frame leaves 7 steps due
    assert max(steps[10:121]) == 2
    if spread:
        assert max(after) == 3  # one more than the frames' mean period asks for
        assert sum(after[:8]) > 8 * 100 / fps  # the backlog shrinks frame by frame
    else:
        assert after[0] >= 7
    # either way the simulated time is back with the wall clock within half a second
    assert abs(sim - (clock.now - 1.0 / fps)) <= dt + 1e-9
    assert max(p.lags[160:]) == 0.0


def test_pacer_pause_stops_sim_time_and_resume_does_not_catch_up():
    clock = FakeClock()
    p = Pacer(0.01, 1.0, clock=clock)
    p.start(0.0)
    clock.sleep(0.5)
    assert p.steps_due(0.0) == 10  # capped at max_catchup = 0.1 s per frame
    p.pause()
    clock.sleep(2.0)
    assert p.steps_due(0.1) == 0
    p.resume(0.1)
    clock.sleep(0.05)
    assert p.steps_due(0.1) == 5


def test_loop_keeps_pace_at_1x_on_the_real_clock(tmp_path, renderer, screen):
    pygame.event.clear()
    new = sessions(SlidingPoint(), script(), tmp_path / "rt.npz", 1.0)
    loop = PlayLoop(
        new,
        renderer,
        screen,
        script(),
        timing=TIMING,
        options=LoopOptions(speed=1.0, fps=30.0, size=SIZE),
    )
    result = loop.run()
    assert result["stop_reason"] == "time_limit"
    assert result["sim_time"] == pytest.approx(1.0)
    assert 0 <= result["late_frames"] <= result["frames"]
    assert (result["late_frames"] == 0) == (result["max_lag"] <= 0.02)
    assert result["max_lag"] >= 0 and result["resyncs"] <= result["late_frames"]


# -- logs -----------------------------------------------------------------------------------


def test_played_log_equals_the_headless_run_loop(tmp_path, renderer, screen):
    ref = RunSession(
        SlidingPoint(), script(), RunLogWriter(tmp_path / "run.npz", META), 3.0, FINISH, 1.0, TIMING
    )
    while ref.advance() is None:
        pass
    ref_result = ref.close()
    result, _ = play(
        SlidingPoint(), script(), tmp_path / "play.npz", renderer, screen, duration=3.0, speed=0.5
    )
    a, b = read_runlog(tmp_path / "run.npz"), read_runlog(tmp_path / "play.npz")
    assert len(a) == len(b) == 301
    for name in a.arrays:
        if name != "step_wall":
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for k in ("stop_reason", "finished", "sim_time", "steps", "max_speed", "final_s", "splits"):
        assert b.result[k] == ref_result[k], k
    assert b.result["mode"] == "play" and b.result["frames"] >= 3.0 / 0.5 * 30 - 1
    assert result["logs"] == [str(tmp_path / "play.npz")]


def test_splits_and_finish_are_reached_and_logged(tmp_path, renderer, screen):
    stepper = SlidingPoint(start=30.0, speed=20.0)
    result, _ = play(
        stepper,
        ScriptInput(Timeline([]), Timeline([])),
        tmp_path / "f.npz",
        renderer,
        screen,
        duration=60.0,
        speed=8.0,
    )
    assert result["stop_reason"] == "finish" and result["finished"]
    log = read_runlog(tmp_path / "f.npz")
    assert list(result["splits"]) == ["T1", "T2", "T3"]
    for name, st in TIMING:
        t = result["splits"][name]
        i = np.searchsorted(log["t"], t)
        assert log["s"][i - 1] < st <= log["s"][i]


# -- inputs through the loop -----------------------------------------------------------------


class FakeJoystick:
    def __init__(self, instance_id: int, x1: float, x2: float) -> None:
        self.instance_id, self.axes = instance_id, {0: x1, 3: x2}

    def get_instance_id(self) -> int:
        return self.instance_id

    def get_numaxes(self) -> int:
        return 6

    def get_axis(self, i: int) -> float:
        return self.axes.get(i, 0.0)


def test_controller_inputs_reach_the_model_and_survive_unplug(tmp_path, renderer, screen):
    pads = {0: FakeJoystick(11, 0.0, 0.0), 1: FakeJoystick(12, 0.0, 0.0)}
    pad = GameController(DeviceConfig(dead_zone=0.0), open_joystick=pads.__getitem__)
    fps = 20.0  # frame k runs the steps of sim time (k-1)/20 .. k/20 at 1x
    plan = {
        1: [pygame.event.Event(pygame.JOYDEVICEADDED, device_index=0)],
        2: [
            pygame.event.Event(pygame.JOYAXISMOTION, instance_id=11, axis=0, value=-0.5),
            pygame.event.Event(pygame.JOYAXISMOTION, instance_id=11, axis=3, value=0.25),
        ],
        10: [pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=11)],
        20: [pygame.event.Event(pygame.JOYDEVICEADDED, device_index=1)],
        21: [pygame.event.Event(pygame.JOYAXISMOTION, instance_id=12, axis=0, value=1.0)],
    }
    stepper = SlidingPoint()
    result, _ = play(
        stepper, pad, tmp_path / "pad.npz", renderer, screen, duration=1.5, plan=plan, fps=fps
    )
    assert result["stop_reason"] == "time_limit"
    log = read_runlog(tmp_path / "pad.npz")
    received = np.array(stepper.received)
    np.testing.assert_array_equal(received[:, 0], log["m_alpha"][1:])
    np.testing.assert_array_equal(received[:, 1], log["m_hs"][1:])
    t = log["t"][1:] - 0.01  # start time of each step
    steer = (t >= 2 / fps - 1e-9) & (t < 9 / fps - 1e-9)
    np.testing.assert_allclose(received[steer], [[50.0, -2.5]] * int(steer.sum()))
    unplugged = (t >= 9 / fps - 1e-9) & (t < 20 / fps - 1e-9)
    assert unplugged.sum() > 50 and np.all(received[unplugged] == 0.0)
    after = t >= 21 / fps - 1e-9
    np.testing.assert_allclose(received[after], [[-100.0, 0.0]] * int(after.sum()))
    # the moments moved the sled: left (+u) while M_alpha = +50, right once it was -100
    assert log["u"][-1] < 0 < log["u"][int(np.argmax(t >= 9 / fps))]


def test_keyboard_through_the_loop_ramps(tmp_path, renderer, screen):
    kb = KeyboardInput(DeviceConfig(dead_zone=0.0, key_ramp=0.5))
    plan = {1: [key(pygame.K_d)]}
    stepper = SlidingPoint()
    play(stepper, kb, tmp_path / "kb.npz", renderer, screen, duration=1.0, plan=plan, fps=20)
    m_hs = np.array(stepper.received)[:, 1]
    ramp = m_hs[(m_hs < 0) & (m_hs > -10)]
    assert len(ramp) == 49  # 0.5 s at 0.01 s per step, exclusive ends
    np.testing.assert_allclose(np.diff(ramp), -10 * 0.01 / 0.5)
    assert m_hs[-1] == pytest.approx(-10.0)


def test_pause_holds_sim_time_and_quit_closes_the_log(tmp_path, renderer, screen):
    plan = {5: [key(pygame.K_p)], 25: [key(pygame.K_SPACE)], 30: [key(pygame.K_ESCAPE)]}
    clock = FakeClock()
    result, loop = play(
        SlidingPoint(),
        script(),
        tmp_path / "p.npz",
        renderer,
        screen,
        duration=10.0,
        plan=plan,
        fps=20.0,
        clock=clock,
    )
    assert result["stop_reason"] == "interrupted" and not result["finished"]
    # steps are due in frames 1-4 and, after the clock re-anchors on resume in frame 25,
    # in frames 26-29: 8 frames of 0.05 s; the 20 paused frames add nothing
    assert result["sim_time"] == pytest.approx(8 * 0.05)
    log = read_runlog(tmp_path / "p.npz")
    assert log.result["stop_reason"] == "interrupted" and len(log) == 41


def test_restart_starts_a_new_log_and_speed_keys_change_the_play_speed(tmp_path, renderer, screen):
    plan = {
        10: [key(pygame.K_r)],
        12: [key(pygame.K_MINUS), key(pygame.K_MINUS)],
        20: [key(pygame.K_EQUALS)],
        30: [key(pygame.K_q)],
    }
    result, _ = play(
        SlidingPoint(),
        script(),
        tmp_path / "r.npz",
        renderer,
        screen,
        duration=10.0,
        plan=plan,
        fps=20.0,
    )
    first, second = read_runlog(tmp_path / "r.npz"), read_runlog(tmp_path / "r_2.npz")
    assert first.result["stop_reason"] == "restarted"
    assert second.result["stop_reason"] == "interrupted" and result["attempts"] == 2
    assert second["t"][0] == 0.0 and len(first) == 10 * 5 + 1 - 5
    # the clock re-anchors on restart (frame 10) and on each speed change (12, 20); then
    # whole steps of 0.01 s: frame 11 at 1x (5), 13-19 at 0.25x (floor(7 * 1.25) = 8),
    # 21-29 at 0.5x (floor(9 * 2.5) = 22)
    assert second.result["play_speed"] == 0.5
    assert second.result["sim_time"] == pytest.approx((5 + 8 + 22) * 0.01)


class RecordingRenderer(Renderer):
    """Keeps the last view it drew."""

    def draw(self, surface, view):
        self.last_view = view
        super().draw(surface, view)


def test_splits_shown_live_match_the_logged_crossings(tmp_path, screen):
    timing = (("behind", 5.0),) + TIMING
    rec = RecordingRenderer.from_grid(SIZE, make_grid(), timing=timing, view_distance=30.0)
    new = lambda attempt: RunSession(  # noqa: E731
        SlidingPoint(start=30.0, speed=20.0),
        script(),
        RunLogWriter(tmp_path / "s.npz", META),
        60.0,
        FINISH,
        1.0,
        timing,
    )
    clock = FakeClock()
    loop = PlayLoop(
        new,
        rec,
        screen,
        script(),
        timing=timing,
        options=LoopOptions(speed=8.0, fps=20.0, size=SIZE),
        events=Scheduled({}),
        clock=clock,
        sleep=clock.sleep,
    )
    result = loop.run()
    shown = dict(rec.last_view.splits)
    assert "behind" not in shown and "behind" not in result["splits"]
    assert list(shown) == list(result["splits"]) == ["T1", "T2", "T3"]
    for name, t in shown.items():
        assert t == pytest.approx(result["splits"][name], abs=1e-12)


def test_each_slow_frame_is_put_down_to_the_part_that_grew_most():
    ft = FrameTimes()
    for i in range(200):
        physics, raster, steps = 0.002, 0.008, 2
        if i == 100:
            physics, steps = 0.015, 10  # a catch-up
        if i == 150:
            raster = 0.020  # a slow picture
        extra = 0.012 if i == 180 else 0.0  # time no part measured
        ft.frame.append(physics + raster + 0.001 + extra)
        ft.start.append(i / 60.0)
        ft.add_parts({"steps": steps, "physics": physics, "draw_raster": raster})
    ft.cpu.extend([0.005] * 199 + [0.025])
    ft.add_parts({"gc": 0.0})  # a part first seen late counts 0 in the frames before
    out = ft.stats()
    assert out["slow_frames"] == 3 and out["cpu_slow_frames"] == 1
    assert out["slow_causes"] == {"physics": 1, "draw_raster": 1, "unmeasured": 1}
    assert out["parts_ms_median"]["steps"] == 2.0 and out["parts_ms_median"]["physics"] == 2.0
    assert out["slow_parts_ms"]["steps"] == pytest.approx((10 + 2 + 2) / 3, abs=1e-3)
    assert out["slow_parts_ms"]["gc"] == 0.0
    # a frame in the first second is never slow
    ft.frame[10] = 1.0
    assert ft.stats()["slow_frames"] == 3
