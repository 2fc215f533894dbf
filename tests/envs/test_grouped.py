"""GroupedVectorEnv: the same batches as gymnasium's vector envs of the same environments."""

from __future__ import annotations

from functools import partial

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import SyncVectorEnv

from skeleton_exudyn.envs.grouped import GroupedVectorEnv
from tests.envs.vector_cases import make_banked as _make
from tests.envs.vector_cases import roll


def test_grouped_steps_are_the_sync_vector_envs_bitwise() -> None:
    # 3 envs in 2 processes (groups of 2 and 1); episodes of 0.2 s = 5 steps, so the 8 steps
    # cross an end (truncation) and the next-step autoreset
    fns = [partial(_make, 0.2)] * 3
    actions = np.random.default_rng(5).uniform(-1, 1, size=(8, 3, 2)).astype(np.float32)
    grouped = GroupedVectorEnv(fns, processes=2)
    assert grouped.num_envs == 3 and grouped.observation_space.shape == (3, 14)
    assert [sl.stop - sl.start for sl in grouped._slices] == [2, 1]
    got = roll(grouped, actions, seed=11)  # closes it
    want = roll(SyncVectorEnv(fns), actions, seed=11)
    assert any(row[3].all() for row in want[1:])  # the truncation is in the run
    for g, w in zip(got, want, strict=True):
        assert len(g) == len(w)
        for a, b in zip(g, w, strict=True):
            np.testing.assert_array_equal(a, b)


def test_grouped_refuses_bad_sizes_and_reports_a_failing_worker() -> None:
    with pytest.raises(ValueError, match="processes"):
        GroupedVectorEnv([partial(_make, 0.2)], processes=2)
    with pytest.raises(ValueError, match="at least one"):
        GroupedVectorEnv([], processes=1)
    with pytest.raises(RuntimeError, match="control_period"):
        GroupedVectorEnv(
            [
                partial(
                    gym.make, "skeleton_exudyn.envs:Skeleton-BankedCurve-v0", control_period=0.015
                )
            ],
            processes=1,
        )
