"""Several environments per worker process: one hand-over carries several env steps.

``gymnasium.vector.AsyncVectorEnv`` runs one environment per process, so every env step pays
one hand-over between processes (pickling the action and the results, two pipe messages, the
worker's wake-up), which costs about a quarter of a descent env step's CPU (see
:mod:`skeleton_exudyn.envs.bench`). :class:`GroupedVectorEnv` is a ``gymnasium.vector.VectorEnv``
of ``len(env_fns)`` environments in ``processes`` worker processes: each worker holds a
contiguous group of them and steps its group one after another on one message, so the
hand-over's cost is shared by the group. The batch it returns is what ``AsyncVectorEnv`` of the
same ``env_fns`` returns (same order, same next-step autoreset: the step after an episode's end
resets that environment, with reward 0 and ``terminated = truncated = False``; infos merged
with ``VectorEnv._add_info``), so it can stand in for it.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space


def _worker(pipe, env_fns: Sequence[Callable[[], gym.Env]]) -> None:
    """A worker's loop: make its group of envs, then answer ``reset`` / ``step`` / ``close``."""
    try:
        envs = [fn() for fn in env_fns]
        done = [False] * len(envs)
        pipe.send(("ok", (envs[0].observation_space, envs[0].action_space, envs[0].metadata)))
        while True:
            cmd, data = pipe.recv()
            if cmd == "reset":
                seeds, options = data
                out = [e.reset(seed=s, options=options) for e, s in zip(envs, seeds, strict=True)]
                done = [False] * len(envs)
                pipe.send(("ok", out))
            elif cmd == "step":
                out = []
                for j, (e, a) in enumerate(zip(envs, data, strict=True)):
                    if done[j]:  # next-step autoreset, as AsyncVectorEnv's default
                        obs, info = e.reset()
                        out.append((obs, 0.0, False, False, info))
                        done[j] = False
                    else:
                        obs, r, term, trunc, info = e.step(a)
                        out.append((obs, r, term, trunc, info))
                        done[j] = bool(term or trunc)
                pipe.send(("ok", out))
            elif cmd == "close":
                for e in envs:
                    e.close()
                pipe.send(("ok", None))
                return
            else:
                raise ValueError(f"unknown command {cmd!r}")
    except KeyboardInterrupt:
        return
    except BaseException:  # reported to the main process, which raises it
        pipe.send(("error", traceback.format_exc()))


class GroupedVectorEnv(VectorEnv):
    """``len(env_fns)`` environments in ``processes`` worker processes (contiguous groups of
    ``ceil(n / processes)`` or one fewer), stepped in order within a group.

    env_fns : functions that make the environments (picklable for ``context="spawn"``).
    processes : worker processes (1 .. n).  context : multiprocessing start method (None:
    Python's default).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        env_fns: Sequence[Callable[[], gym.Env]],
        processes: int,
        context: str | None = None,
    ) -> None:
        n = len(env_fns)
        if n < 1:
            raise ValueError("env_fns must hold at least one environment")
        if not 1 <= processes <= n:
            raise ValueError(f"processes must be 1 .. {n} (the environments), got {processes!r}")
        self.num_envs = n
        bounds = np.linspace(0, n, processes + 1).round().astype(int)
        self._slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        ctx = mp.get_context(context)
        self._pipes, self.processes = [], []
        try:
            for sl in self._slices:
                parent, child = ctx.Pipe()
                p = ctx.Process(target=_worker, args=(child, list(env_fns[sl])), daemon=True)
                p.start()
                child.close()
                self._pipes.append(parent)
                self.processes.append(p)
            spaces = self._gather()[0]
        except BaseException:
            self.close()
            raise
        self.single_observation_space, self.single_action_space, env_meta = spaces
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self.metadata = dict(env_meta, autoreset_mode=AutoresetMode.NEXT_STEP)
        self.render_mode = None

    def _gather(self) -> list[Any]:
        """Every worker's answer, in order; a worker's exception is raised here."""
        answers = []
        for pipe in self._pipes:
            try:
                status, payload = pipe.recv()
            except EOFError as e:
                raise RuntimeError("a GroupedVectorEnv worker process ended") from e
            if status != "ok":
                raise RuntimeError(f"a GroupedVectorEnv worker failed:\n{payload}")
            answers.append(payload)
        return answers

    def _merged(self, rows: list[tuple]) -> tuple[list, dict[str, Any]]:
        infos: dict[str, Any] = {}
        for i, row in enumerate(rows):
            infos = self._add_info(infos, row[-1], i)
        return rows, infos

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every environment; an int ``seed`` seeds environment i with ``seed + i``."""
        n = self.num_envs
        if seed is None or isinstance(seed, int):
            seeds = [None if seed is None else seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed must be an int or {n} seeds, got {len(seeds)}")
        for pipe, sl in zip(self._pipes, self._slices, strict=True):
            pipe.send(("reset", (seeds[sl], options)))
        rows, infos = self._merged([r for group in self._gather() for r in group])
        obs = np.stack([r[0] for r in rows])
        return obs, infos

    def step(self, actions) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """One step of every environment (autoreset on the step after an episode's end)."""
        actions = np.asarray(actions)
        for pipe, sl in zip(self._pipes, self._slices, strict=True):
            pipe.send(("step", actions[sl]))
        rows, infos = self._merged([r for group in self._gather() for r in group])
        return (
            np.stack([r[0] for r in rows]),
            np.array([r[1] for r in rows], dtype=np.float64),
            np.array([r[2] for r in rows], dtype=np.bool_),
            np.array([r[3] for r in rows], dtype=np.bool_),
            infos,
        )

    def close_extras(self, **kwargs: Any) -> None:
        """Close the environments and end the workers (``close()`` calls it once)."""
        for pipe in self._pipes:
            try:
                pipe.send(("close", None))
                pipe.recv()
            except (OSError, EOFError):
                pass
        for p in self.processes:
            p.join(timeout=5)
            if p.is_alive():
                p.terminate()
        for pipe in self._pipes:
            pipe.close()


__all__ = ["GroupedVectorEnv"]
