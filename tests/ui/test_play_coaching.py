"""Racing a ghost in the play loop: live delta, ghost splits, sound, garbage collection."""

from __future__ import annotations

import gc

import numpy as np
import pygame
import pytest

from skeleton_exudyn.core.inputs import ScriptInput, Timeline
from skeleton_exudyn.run.runlog import RunLogWriter, read_runlog
from skeleton_exudyn.run.session import RunSession
from skeleton_exudyn.ui.pacing import FrameGC, LoopOptions
from skeleton_exudyn.ui.play import GhostRun, PlayLoop, attempt_path
from skeleton_exudyn.ui.sound import Sound
from tests.support.play_loop import META, SIZE, FakeClock, Scheduled, key
from tests.support.play_track import FINISH, TIMING, SlidingPoint


class Recording:
    """A renderer wrapper that keeps every view it was asked to draw."""

    def __init__(self, renderer) -> None:
        self.renderer, self.views = renderer, []

    def draw(self, surface, view) -> None:
        self.views.append(view)
        self.renderer.draw(surface, view)


def race(tmp_path, name, renderer, screen, hold=0.0, plan=None, **parts):
    """Slide from 30 m at 20 m/s to the finish at 8x; ``hold`` s standing still first."""
    stepper = SlidingPoint(start=30.0, speed=20.0)
    source = ScriptInput(Timeline([]), Timeline([]))
    path = tmp_path / f"{name}.npz"

    def new(attempt: int) -> RunSession:
        return RunSession(
            stepper,
            source,
            RunLogWriter(attempt_path(path, attempt), META),
            60.0,
            FINISH,
            1.0,
            TIMING,
        )

    if hold:
        real_step = stepper.step

        def held(ma, mh):
            if stepper.t < hold - 1e-9:  # stand at the start (the same law, delayed)
                stepper.t += stepper.dt
                return stepper._out()
            return real_step(ma, mh)

        stepper.step = held
    clock = FakeClock()
    pygame.event.clear()
    recorder = Recording(renderer)
    loop = PlayLoop(
        new,
        recorder,
        screen,
        source,
        timing=TIMING,
        options=LoopOptions(speed=8.0, fps=30.0, size=SIZE),
        events=Scheduled(plan or {}),
        clock=clock,
        sleep=clock.sleep,
        **parts,
    )
    return loop.run(), recorder.views, loop


@pytest.fixture(scope="module")
def own(tmp_path_factory, renderer, screen):
    folder = tmp_path_factory.mktemp("ghost")
    result, _, _ = race(folder, "ghost", renderer, screen)
    assert result["stop_reason"] == "finish"
    return read_runlog(result["log"])


def test_delta_is_zero_against_its_own_log(tmp_path, renderer, screen, own):
    sound = Sound()
    result, views, _ = race(
        tmp_path, "again", renderer, screen, ghost=GhostRun(own.arrays), sound=sound
    )
    deltas = [v.delta for v in views if v.delta is not None]
    assert len(deltas) > 30
    assert np.max(np.abs(deltas)) < 1e-9
    # the ghost rides where the sled is: inside the camera, so it is not drawn
    assert not renderer.ghost_drawn
    np.testing.assert_allclose(views[-1].ghost_pos, views[-1].pos, atol=1e-9)
    splits = views[-1].ghost_splits
    assert set(splits) == {n for n, _ in TIMING} and max(abs(d) for d in splits.values()) < 1e-9
    assert result["sound"] and result["beeps"] == len(TIMING)


def test_delta_is_half_a_second_behind_a_ghost_half_a_second_ahead(tmp_path, renderer, screen, own):
    result, views, _ = race(
        tmp_path, "late", renderer, screen, hold=0.5, ghost=GhostRun(own.arrays)
    )
    moving = [v for v in views if v.t > 0.6 and v.delta is not None]
    assert len(moving) > 20
    assert np.allclose([v.delta for v in moving], 0.5, atol=1e-6)
    assert all(d == pytest.approx(0.5, abs=1e-6) for d in moving[-1].ghost_splits.values())
    # the ghost is 0.5 s ahead: about 10 m at 20 m/s, in front of the camera
    ahead = moving[len(moving) // 2]
    fwd = ahead.ghost_pos - ahead.pos
    assert 8.0 < np.linalg.norm(fwd) < 30.0


def test_restart_races_the_ghost_again_from_the_start(tmp_path, renderer, screen, own):
    plan = {12: [key(pygame.K_r)]}
    result, views, loop = race(
        tmp_path, "restart", renderer, screen, plan=plan, ghost=GhostRun(own.arrays)
    )
    assert result["attempts"] == 2
    assert np.max(np.abs([v.delta for v in views if v.delta is not None])) < 1e-9


def test_garbage_collection_is_frozen_during_play_and_restored_after(tmp_path, renderer, screen):
    assert gc.isenabled()
    frozen = []

    class Probe(FrameGC):
        def idle(self, rest):
            frozen.append((gc.isenabled(), gc.get_freeze_count() > 0))
            super().idle(rest)

    result, _, _ = race(tmp_path, "gc", renderer, screen, frame_gc=Probe(every=5, budget=0.0))
    # from the first frame that stepped (set-up and compilation done) on
    assert frozen[0] == (True, False)
    assert len(frozen) > 10 and all(not on and is_frozen for on, is_frozen in frozen[1:])
    assert result["gc_collections"] >= len(frozen) // 5 - 1 > 0
    assert gc.isenabled() and gc.get_freeze_count() == 0
    assert result["fps"] == pytest.approx(30.0, rel=0.05)
    assert result["slow_frames"] == 0


def test_a_ghost_starting_farther_down_is_raced_from_its_start(tmp_path, renderer, screen, own):
    """A ghost log from 40 m on (the run starts at 30 m): the delta counts from the run's
    crossing of 40 m, where it equals the ghost; before that no delta is shown."""
    a = own.arrays
    keep = a["s"] >= 40.0
    first = int(np.argmax(keep))
    cut = {k: v[first:] for k, v in a.items() if hasattr(v, "__len__") and len(v) == len(a["t"])}
    result, views, _ = race(tmp_path, "later", renderer, screen, ghost=GhostRun(cut))
    before = [v for v in views if v.s < 40.0]
    after = [v for v in views if v.s > 41.0 and v.delta is not None]
    assert before and all(v.delta is None for v in before)
    assert len(after) > 20
    # the cut log's first row is a step past 40 m: within one step of the run there
    assert np.max(np.abs([v.delta for v in after])) < 0.011
