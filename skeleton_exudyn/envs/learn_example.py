"""A baseline learning example on the environment (not part of the tests; minutes of CPU).

    python -m skeleton_exudyn.envs.learn_example [--env Skeleton-ParkCity-v0]
        [--iterations 15] [--directions 4] [--line BEST_LINE.csv] [--ppo STEPS]

Trains a linear policy a = clip(M (obs - mean) / std) with augmented random search (ARS V1-t,
Mania, Guy and Recht 2018, "Simple random search of static linear policies is competitive
for reinforcement learning"; numpy only): per iteration ``directions`` random perturbations of
M, each run as +/- on one episode from a fixed start (``start_noise=0``), M moved along the
best ones' reward differences. With ``--ppo STEPS`` and stable-baselines3 installed (an
optional extra, not a dependency of the product) it trains PPO for that many steps instead.

At the end it prints the trained policy's finish time on one deterministic episode beside
the default autopilot's (``skeleton run`` of the same scene) and, with ``--line``, the
autopilot following that line (e.g. ``skeleton optimize``'s ``best_line.csv``), and what the
training cost: episodes, environment steps (control periods), wall and CPU time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from skeleton_exudyn.envs.descent import OBS_NAMES

COUNT = {"episodes": 0, "steps": 0}  # what the training used


def episode(env, policy, seed: int = 0) -> tuple[float, dict[str, Any]]:
    """Return and last info of one episode of ``policy(obs) -> action``."""
    obs, info = env.reset(seed=seed)
    total, done = 0.0, False
    COUNT["episodes"] += 1
    while not done:
        obs, r, term, trunc, info = env.step(policy(obs))
        COUNT["steps"] += 1
        total += r
        done = term or trunc
    return total, info


def ars(
    env, iterations: int, directions: int, step: float, noise: float, rng
) -> Callable[[np.ndarray], np.ndarray]:
    """ARS V1-t on a linear policy; returns the trained policy (observations normalised by
    the mean and std of what the episodes saw)."""
    n = len(OBS_NAMES)
    m = np.zeros((2, n))
    seen: list[np.ndarray] = []
    mean, std = np.zeros(n), np.ones(n)

    def policy_of(mat):
        def act(obs):
            seen.append(np.asarray(obs, dtype=float))
            return np.clip(mat @ ((obs - mean) / std), -1, 1).astype(np.float32)

        return act

    for it in range(iterations):
        deltas = rng.standard_normal((directions, 2, n))
        plus = np.array([episode(env, policy_of(m + noise * d))[0] for d in deltas])
        minus = np.array([episode(env, policy_of(m - noise * d))[0] for d in deltas])
        keep = np.argsort(-np.maximum(plus, minus))[: max(1, directions // 2)]
        sd = float(np.std(np.concatenate([plus[keep], minus[keep]]))) or 1.0
        m = m + step / (len(keep) * sd) * np.einsum(
            "k,kij->ij", plus[keep] - minus[keep], deltas[keep]
        )
        obs = np.array(seen)
        mean, std = obs.mean(axis=0), np.maximum(obs.std(axis=0), 1e-3)
        r, info = episode(env, policy_of(m))
        print(
            f"iteration {it + 1}: return {r:.1f}, s {info['s']:.0f} m, {info['stop_reason']}",
            file=sys.stderr,
        )
    return lambda obs: np.clip(m @ ((obs - mean) / std), -1, 1).astype(np.float32)


def ppo(env, steps: int):
    """PPO of stable-baselines3 (optional extra); its deterministic policy."""
    from stable_baselines3 import PPO

    model = PPO("MlpPolicy", env, verbose=0, seed=0)
    model.learn(total_timesteps=steps)
    return lambda obs: model.predict(obs, deterministic=True)[0]


def reference_times(scene, line: str | None) -> dict[str, float | None]:
    """Finish times of the default autopilot and (``line``) the autopilot on that line, s."""
    from skeleton_exudyn.run.scene import scene_with_overrides
    from skeleton_exudyn.run.session import run_scene

    out: dict[str, float | None] = {}
    cases = {"autopilot": {"inputs.mode": "autopilot"}}
    if line:
        cases["line"] = {
            "inputs.mode": "autopilot",
            "inputs.autopilot.line": str(Path(line).resolve()),
        }
    with tempfile.TemporaryDirectory() as tmp:
        for name, ov in cases.items():
            r = run_scene(
                scene_with_overrides(scene, ov), out=Path(tmp) / f"{name}.npz", progress=False
            )
            out[name] = float(r["splits"].get("finish", r["sim_time"])) if r["finished"] else None
    return out


def main(argv: list[str] | None = None) -> int:
    """Train, then print the finish times (one JSON object on stdout)."""
    p = argparse.ArgumentParser(prog="python -m skeleton_exudyn.envs.learn_example")
    p.add_argument("--env", default="Skeleton-ParkCity-v0")
    p.add_argument("--scene", help="scene file (default: the env id's)")
    p.add_argument("--iterations", type=int, default=15)
    p.add_argument("--directions", type=int, default=4)
    p.add_argument("--step", type=float, default=0.02)
    p.add_argument("--noise", type=float, default=0.03)
    p.add_argument("--line", help="an autopilot line CSV to compare with")
    p.add_argument("--ppo", type=int, help="train stable-baselines3 PPO for this many steps")
    args = p.parse_args(argv)
    kw: dict[str, Any] = {"start_noise": 0.0}
    if args.scene:
        kw["scene"] = args.scene
    env = gym.make(f"skeleton_exudyn.envs:{args.env}", **kw)
    rng = np.random.default_rng(0)
    wall, cpu = time.perf_counter(), time.process_time()
    if args.ppo:
        policy = ppo(env, args.ppo)
    else:
        policy = ars(env, args.iterations, args.directions, args.step, args.noise, rng)
    train = {  # PPO steps the env itself: its count is the budget it was given
        "train_episodes": None if args.ppo else COUNT["episodes"],
        "train_env_steps": args.ppo if args.ppo else COUNT["steps"],
        "train_wall_s": round(time.perf_counter() - wall, 1),
        "train_cpu_s": round(time.process_time() - cpu, 1),
    }
    _, info = episode(env, policy)
    result = {
        "env": args.env,
        "agent": "ppo" if args.ppo else "ars",
        "finished": info["finished"],
        "finish_time": info["finish_time"],
        "stop_reason": info["stop_reason"],
        "final_s": info["s"],
        "control_period": env.unwrapped.control_period,
        **train,
        **{f"{k}_time": v for k, v in reference_times(env.unwrapped.scene, args.line).items()},
    }
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
