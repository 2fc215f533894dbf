"""The polling AsyncVectorEnv worker: gymnasium's batches unchanged, its pipe's waiting."""

from __future__ import annotations

import multiprocessing as mp
import threading
import time
from functools import partial

import numpy as np
import pytest
from gymnasium.vector import AsyncVectorEnv

from skeleton_exudyn.envs.handover import PollingPipe, polling_worker
from tests.envs.vector_cases import make_banked, roll


def test_polling_worker_gives_the_default_workers_batches_bitwise() -> None:
    # episodes of 0.2 s = 5 steps: the 7 steps cross a truncation and the next-step autoreset
    fns = [partial(make_banked, 0.2)] * 2
    actions = np.random.default_rng(8).uniform(-1, 1, size=(7, 2, 2)).astype(np.float32)
    got = roll(AsyncVectorEnv(fns, worker=polling_worker(150)), actions, seed=3)
    want = roll(AsyncVectorEnv(fns), actions, seed=3)
    assert any(row[3].all() for row in want[1:])
    for g, w in zip(got, want, strict=True):
        for a, b in zip(g, w, strict=True):
            np.testing.assert_array_equal(a, b)


def test_polling_pipe_polls_then_waits_and_refuses_bad_spins() -> None:
    a, b = mp.Pipe()
    pipe = PollingPipe(b, spin=1e-4)
    a.send("ready")
    assert pipe.recv() == "ready"  # already there: no polling
    timer = threading.Timer(0.05, a.send, args=("late",))
    t0 = time.perf_counter()
    timer.start()
    assert pipe.recv() == "late"  # longer than the spin: it falls back to waiting
    assert time.perf_counter() - t0 >= 0.04
    assert pipe.poll(0) is False  # the connection's own methods pass through
    for bad in (-1, float("inf"), float("nan"), "200"):
        with pytest.raises(ValueError, match="spin_us"):
            polling_worker(bad)
