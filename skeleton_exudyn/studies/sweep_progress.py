"""Progress of a sweep: the bar over its runs on stderr and the wall times of its phases."""

from __future__ import annotations

import math
import sys
import time


def stop_clock(clock: dict[str, float]) -> None:
    """Mark the end of the run phase (once)."""
    if "end_at" not in clock:
        clock.update(end=time.perf_counter(), end_at=time.time())


def phase_times(clock: dict[str, float], submitted: int) -> dict[str, float]:
    """Wall times of a sweep, s: ``startup`` (cluster start, track load and kernel warm-up on
    every worker), ``runs`` (first submission to last result), ``total``; ``workers``;
    ``runs_from`` / ``runs_to``, the run phase in Unix time (to set against ``started_at``)."""
    out = {
        "startup": clock["ready"] - clock["start"],
        "runs": clock["end"] - clock["ready"],
        "total": clock["end"] - clock["start"],
        "runs_from": clock["ready_at"],
        "runs_to": clock["end_at"],
    }
    out = {k: (None if math.isnan(v) else v) for k, v in out.items()}
    return dict(out, workers=clock["workers"], submitted=submitted)


class Progress:
    """A tqdm bar over runs on stderr (done, failed, runs/s, ETA), or nothing."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.failed = 0
        self.bar = None
        if enabled and total:
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True
            )
            self.bar.set_postfix(failed=0)

    def update(self, failed: int) -> None:
        self.failed += failed
        if self.bar is not None:
            if failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)

    def restart_clock(self) -> None:
        """Start runs/s and the ETA afresh (after the cluster's start-up and warm-up)."""
        if self.bar is not None:
            self.bar.reset(total=self.bar.total)
            self.bar.set_postfix(failed=self.failed)

    def note(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
