"""Benchmark of the run-log writer: time and bytes written per flush, for runs of given length.

``python -m skeleton_exudyn.run.runlog_bench [--minutes 1 60] [--dt 0.01] [--writer FILE]
[--json]`` appends synthetic rows (one per step of ``dt`` s) and measures the flushes at the
end of the run (the most expensive ones: a writer that rewrites the file pays for the whole
log there), the mean over the run where that is affordable, the cost of an append that does
not flush, and the time of ``close``. Bytes are those passed to ``write`` (``wchar`` of
``/proc/self/io``; the file size where that is missing). ``--writer`` loads another
writer module (``run/runlog/writer.py`` of another tree, or an earlier ``runlog.py``) to
compare with; it needs ``RunLogWriter(path, meta, flush_every, flush_seconds)`` with
``append``, ``flush`` and ``close``.
"""

from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from skeleton_exudyn.core.stepping import SledState, StepDiagnostics

FLUSH_ROWS = 200  # rows per flush, the writer's default flush_every


def _wchar() -> int | None:
    try:
        for line in Path("/proc/self/io").read_text().splitlines():
            if line.startswith("wchar:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _rows(n: int, dt: float):
    """n synthetic (state, diagnostics) rows, a sled sliding at 20 m/s."""
    rng = np.random.default_rng(0)
    for j in range(n):
        t = j * dt
        st = SledState(
            t,
            np.array([20.0 * t, 0.1 * np.sin(t), -2.0 * t]),
            np.array([1.0, 0.0, 0.0, 0.0]),
            np.array([20.0, 0.1 * np.cos(t), -2.0]),
            rng.normal(0, 0.01, 3),
            0.0,
            0.0,
        )
        dg = StepDiagnostics(
            rng.normal(280, 5, 4), rng.normal(0, 0.01, 4), 2, 1e-4, 1e5 - t, 20.0 * t, 0.0
        )
        yield st, dg


def _measure_flush(writer: Any, path: Path, rows) -> tuple[float, int]:
    for st, dg in rows:
        writer.append(st, dg, 0.0, 0.0)
    w0, size0 = _wchar(), path.stat().st_size if path.exists() else 0
    t0 = time.perf_counter()
    writer.flush()
    dt = time.perf_counter() - t0
    w1 = _wchar()
    written = (w1 - w0) if w0 is not None and w1 is not None else path.stat().st_size - size0
    return dt, written


def bench_writer(
    cls: type, minutes: float, dt: float = 0.01, repeats: int = 3, timed_minutes: float = 10.0
) -> dict:
    """Flush time (s) and bytes per flush at the end of a ``minutes`` run, and more (above).

    Flushes every FLUSH_ROWS rows for the first ``timed_minutes`` of the run (timed one by
    one), then once for the rest (a rewriting writer gets too slow to flush a whole hour)."""
    n = int(round(minutes * 60.0 / dt))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.npz"
        meta = {"track": "bench", "name": "bench", "solver": {"dt": dt}, "backend": "bench"}
        rows = _rows(n + repeats * FLUSH_ROWS, dt)
        w = cls(path, meta, flush_every=10**12, flush_seconds=1e12)
        timed = min(n, int(60.0 * timed_minutes / dt))
        flush_times, flush_bytes, append_times = [], [], []
        for j, (st, dg) in enumerate(itertools.islice(rows, n)):
            t0 = time.perf_counter()
            w.append(st, dg, 0.0, 0.0)
            append_times.append(time.perf_counter() - t0)
            if (j + 1) % FLUSH_ROWS == 0 and j < timed:
                ft, fb = _measure_flush(w, path, [])
                flush_times.append(ft)
                flush_bytes.append(fb)
        if n > timed:
            w.flush()  # bring the file up to the end of the run once
        end = [
            _measure_flush(w, path, [next(rows) for _ in range(FLUSH_ROWS)]) for _ in range(repeats)
        ]
        t0 = time.perf_counter()
        w.close({"stop_reason": "time_limit"})
        close_s = time.perf_counter() - t0
        size = path.stat().st_size
    return {
        "minutes": minutes,
        "rows": n,
        "flush_s_end": min(e[0] for e in end),  # min of repeats: the machine is shared
        "bytes_per_flush_end": int(statistics.median(e[1] for e in end)),
        "timed_minutes": min(minutes, timed_minutes),
        "flush_s_mean_timed": float(np.mean(flush_times)) if flush_times else None,
        "flush_s_max_timed": float(np.max(flush_times)) if flush_times else None,
        "bytes_per_flush_mean_timed": float(np.mean(flush_bytes)) if flush_bytes else None,
        "append_us_median": 1e6 * statistics.median(append_times),
        "close_s": close_s,
        "file_bytes": size,
    }


def load_writer(path: str | None) -> type:
    """RunLogWriter of this package, or of the writer module file at ``path``."""
    if path is None:
        from skeleton_exudyn.run.runlog import RunLogWriter

        return RunLogWriter
    spec = importlib.util.spec_from_file_location("runlog_under_test", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod.RunLogWriter


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m skeleton_exudyn.run.runlog_bench")
    p.add_argument("--minutes", type=float, nargs="+", default=[1.0, 60.0])
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--writer", help="another writer module to measure (default: this package's)")
    p.add_argument(
        "--timed-minutes",
        type=float,
        default=10.0,
        help="flush every 200 rows (and time each flush) for this much of the run",
    )
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    cls = load_writer(args.writer)
    results = [
        bench_writer(cls, m, args.dt, timed_minutes=args.timed_minutes) for m in args.minutes
    ]
    if args.json:
        print(json.dumps({"writer": args.writer or "skeleton_exudyn.run.runlog", "runs": results}))
        return 0
    for r in results:
        print(
            f"{r['minutes']:g} min ({r['rows']} rows): flush at the end "
            f"{1e3 * r['flush_s_end']:.2f} ms, "
            f"{r['bytes_per_flush_end'] / 1e3:.1f} kB written per flush; append "
            f"{r['append_us_median']:.1f} us; close {r['close_s']:.2f} s; file "
            f"{r['file_bytes'] / 1e6:.1f} MB",
            file=sys.stderr,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
