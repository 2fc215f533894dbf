"""A worker for ``gymnasium.vector.AsyncVectorEnv`` that waits for its next command by polling
before it sleeps.

    from gymnasium.vector import AsyncVectorEnv
    from skeleton_exudyn.envs.handover import polling_worker

    envs = AsyncVectorEnv([make_env] * 2, worker=polling_worker(200))

Each ``AsyncVectorEnv`` step sends one message to each worker process and one back. Between
them a worker waits for the other workers and the main process (typically 0.05-0.3 ms); with
gymnasium's own worker it sleeps in the pipe's ``read``. On the 2-core virtual machine of this
project's figures a sleep and its wake-up cost 0.05-0.08 ms of CPU, and an env step right
after a 100 us sleep cost about 13 % more CPU than one without (cold caches); where idle
virtual cores halt at once (the ``haltpoll`` cpuidle driver with ``guest_halt_poll_ns`` = 0,
as there) the wake-up also waits for the host. ``polling_worker(us)`` polls the pipe for up
to ``us`` microseconds first, giving the core up (``sched_yield``) between polls so that the
main process, woken on the same core, runs at once; only a longer wait sleeps. The commands, the
environment and the batches are gymnasium's own worker's (it is called with the polling pipe),
so the results are the same as with the default worker. The cost is CPU: a worker spins for up
to ``us`` per hand-over, which on a machine shared with other work takes from it.
"""

from __future__ import annotations

import os
import time
from functools import partial
from typing import Any

from gymnasium.vector.async_vector_env import _async_worker


class PollingPipe:
    """A ``multiprocessing`` connection whose ``recv`` polls for up to ``spin`` s, yielding the
    core between polls, before it blocks; everything else is the connection's."""

    def __init__(self, conn: Any, spin: float) -> None:
        self._conn, self._spin = conn, float(spin)

    def recv(self) -> Any:
        """The next message (polled for first, then waited for)."""
        conn = self._conn
        if not conn.poll(0):
            end = time.perf_counter() + self._spin
            while time.perf_counter() < end and not conn.poll(0):
                os.sched_yield()
        return conn.recv()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._conn, name)


def _polling_worker(
    index: int,
    env_fn: Any,
    pipe: Any,
    parent_pipe: Any,
    shared_memory: Any,
    error_queue: Any,
    autoreset_mode: Any,
    semaphore: Any = None,
    *,
    spin: float,
) -> None:
    _async_worker(
        index,
        env_fn,
        PollingPipe(pipe, spin),
        parent_pipe,
        shared_memory,
        error_queue,
        autoreset_mode,
        semaphore,
    )


def polling_worker(spin_us: float = 200.0):
    """The ``worker=`` for ``AsyncVectorEnv``: gymnasium's worker with a pipe that polls for
    up to ``spin_us`` microseconds (>= 0; 0 = gymnasium's worker's waiting) before it sleeps."""
    if not (isinstance(spin_us, int | float) and 0 <= spin_us < float("inf")):
        raise ValueError(f"spin_us must be a number >= 0 (microseconds), got {spin_us!r}")
    return partial(_polling_worker, spin=1e-6 * float(spin_us))


__all__ = ["PollingPipe", "polling_worker"]
