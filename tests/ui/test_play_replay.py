"""Replay of a run log: interpolation between rows, play speed, pause, seek, screenshot."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pygame
import pytest

from skeleton_exudyn.cli.main import main
from skeleton_exudyn.run.runlog import RunLogWriter, read_runlog
from skeleton_exudyn.run.session import RunSession
from skeleton_exudyn.ui.pacing import LoopOptions
from skeleton_exudyn.ui.replay import LogPlayback, ReplayLoop
from tests.support.play_loop import META, SIZE, FakeClock, Scheduled, key, script
from tests.support.play_track import FINISH, TIMING, SlidingPoint


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay") / "run.npz"
    session = RunSession(
        SlidingPoint(start=40.0, speed=15.0),
        script(),
        RunLogWriter(path, META),
        12.0,
        FINISH,
        1.0,
        TIMING,
    )
    while session.advance() is None:
        pass
    session.close()
    return read_runlog(path)


def replay(log, renderer, screen, plan=None, **opts):
    clock = FakeClock()
    pygame.event.clear()
    loop = ReplayLoop(
        LogPlayback(log),
        renderer,
        screen,
        options=LoopOptions(fps=20.0, size=SIZE, **opts),
        events=Scheduled(plan or {}),
        clock=clock,
        sleep=clock.sleep,
    )
    return loop.run(), loop


def test_playback_is_the_log_at_its_rows_and_between_them(log):
    pb = LogPlayback(log)
    for i in (0, 7, len(log) - 1):
        v = pb.view(float(log["t"][i]))
        np.testing.assert_allclose(v.pos, log["pos"][i])
        np.testing.assert_allclose(v.quat, log["quat"][i] / np.linalg.norm(log["quat"][i]))
        assert v.s == pytest.approx(log["s"][i])
    t_mid = 0.5 * (log["t"][10] + log["t"][11])
    v = pb.view(t_mid)
    np.testing.assert_allclose(v.pos, 0.5 * (log["pos"][10] + log["pos"][11]))
    assert np.linalg.norm(v.quat) == pytest.approx(1.0)
    assert v.m_alpha == log["m_alpha"][11]  # the moment applied over that step
    assert pb.view(-5.0).t == log["t"][0] and pb.view(1e9).t == log["t"][-1]


def test_playback_shows_splits_once_passed(log):
    pb = LogPlayback(log)
    names = [n for n, _ in pb.splits]
    assert len(names) >= 2
    assert names == [n for n, st in TIMING if st <= log["s"].max()]
    t1 = dict(pb.splits)["T1"]
    assert pb.view(t1 - 0.01).splits == []
    assert [n for n, _ in pb.view(t1 + 0.01).splits] == ["T1"]


def test_replay_runs_at_the_play_speed_to_the_end(log, renderer, screen, tmp_path):
    shot = tmp_path / "end.png"
    result, loop = replay(log, renderer, screen, speed=2.0, screenshot=shot)
    shown = np.array(loop.shown)
    np.testing.assert_allclose(np.diff(shown)[:-1], 2.0 / 20.0)
    assert result["replay_time"] == pytest.approx(log["t"][-1]) and not result["quit"]
    img = pygame.surfarray.array3d(pygame.image.load(str(shot)))
    assert len({tuple(c) for c in img.reshape(-1, 3)[::11]}) > 20


def test_replay_pause_seek_and_wall_time_limit(log, renderer, screen):
    plan = {
        10: [key(pygame.K_p)],
        12: [key(pygame.K_RIGHT)],
        14: [key(pygame.K_LEFT), key(pygame.K_LEFT)],
        16: [key(pygame.K_p)],
    }
    result, loop = replay(log, renderer, screen, max_wall=1.2)
    shown = np.array(loop.shown)
    assert result["quit"] and len(shown) == 24  # 1.2 s of wall time at 20 frames/s
    result, loop = replay(log, renderer, screen, plan=plan, max_wall=1.2)
    shown = np.array(loop.shown)
    paused_at = shown[9]  # the key acts before frame 10 advances
    assert shown[10] == pytest.approx(paused_at) and shown[11] == pytest.approx(paused_at)
    assert shown[12] == pytest.approx(paused_at + 5.0)
    assert shown[14] == pytest.approx(max(paused_at - 5.0, log["t"][0]))
    assert shown[15] == pytest.approx(shown[14])
    assert shown[16] == pytest.approx(shown[15] + 0.05)  # resumed
    assert shown[17] == pytest.approx(shown[16] + 0.05)


def test_replay_duration_is_log_time_from_its_start_at_any_speed(log, renderer, screen):
    """--duration means simulated (log) seconds in replay as in run and play: 2 s of the log
    at play speed 4 are 0.5 wall s (10 frames at 20 per s, plus the first)."""
    t0 = float(log["t"][0])
    for speed in (1.0, 4.0):
        result, loop = replay(log, renderer, screen, speed=speed, duration=2.0)
        assert result["replay_time"] == pytest.approx(t0 + 2.0) and not result["quit"]
        assert result["replay_end"] == pytest.approx(t0 + 2.0)
        n = round(2.0 / (speed * 0.05)) + 1  # one more when the summed steps fall short
        assert n <= result["frames"] <= n + 1
    result, _ = replay(log, renderer, screen, speed=8.0, duration=1e6)  # longer than the log
    assert result["replay_time"] == pytest.approx(log["t"][-1])


@pytest.mark.parametrize("option", ["--duration", "--max-wall"])
def test_replay_limits_must_be_positive(log, option, capsys):
    assert main(["replay", str(log.path), option, "0", "--json"]) == 2
    assert option in capsys.readouterr().out


def test_replay_of_a_missing_or_foreign_file_is_a_clear_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "none.npz")]) == 2
    assert "no such run log" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, x=np.zeros(3))
    assert main(["replay", str(bad), "--json"]) == 2
    out = capsys.readouterr().out
    assert out.count("{") == 1 and "not a run log" in out
