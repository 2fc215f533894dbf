"""A stop signal during a run that is one step of a larger command (compare's backends, the
example descents, the section practice's start states) ends that command too: the run's log
is closed as interrupted and :class:`Interrupted` is raised, instead of an interrupted result
the command carried on past (``track example descents`` ran its next descent, ``compare`` its
second backend, the section practice cached a cut autopilot run as its start states)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from skeleton_exudyn.core.signals import Interrupted
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import load_scene
from skeleton_exudyn.run.session import run_scene

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def _signal_at_step(n: int):
    def observer(session) -> None:
        if session.steps == n:
            os.kill(os.getpid(), signal.SIGTERM)

    return observer


@pytest.mark.parametrize("step_of_more", [False, True])
def test_a_signal_ends_the_larger_command_only_when_asked(tmp_path: Path, step_of_more) -> None:
    scene = load_scene(SCENES / "straight_incline.toml").with_overrides(duration=1.0)
    out = tmp_path / "r.npz"
    kw = dict(out=out, progress=False, observer=_signal_at_step(5), step_of_more=step_of_more)
    if step_of_more:
        with pytest.raises(Interrupted) as e:
            run_scene(scene, **kw)
        assert e.value.signum == signal.SIGTERM
    else:
        assert run_scene(scene, **kw)["stop_reason"] == "interrupted"
    log = read_runlog(out)  # closed either way, cut at the signal
    assert log.result["stop_reason"] == "interrupted"
    assert 5 <= len(log["t"]) < 50
