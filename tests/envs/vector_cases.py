"""What the vector-env tests share: a short banked-curve env and a recorded roll of a vector env."""

from __future__ import annotations

import gymnasium as gym

from tests.conftest import SCENES


def make_banked(duration: float) -> gym.Env:
    """The banked-curve env with episodes of ``duration`` s."""
    return gym.make(
        "skeleton_exudyn.envs:Skeleton-BankedCurve-v0",
        scene=str(SCENES / "banked_curve.toml"),
        duration=duration,
    )


def roll(venv, actions, seed: int) -> list:
    """Reset ``venv`` with ``seed``, step it with ``actions``; every batch (observations,
    rewards, terminated, truncated, info ``t`` and ``stop_reason``); ``venv`` is closed."""
    try:
        obs, info = venv.reset(seed=seed)
        out = [(obs, info["t"])]
        for a in actions:
            obs, r, term, trunc, info = venv.step(a)
            out.append((obs, r, term, trunc, info.get("t"), info.get("stop_reason")))
        return out
    finally:
        venv.close()
