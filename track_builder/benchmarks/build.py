"""Benchmark of the track build: spec parse, profile line, assembly, cache write and read.

Run: ``python -m track_builder.benchmarks.build [TRACK ...] [--repeat 3] [--json]``
(default: every shipped track). Uses a temporary cache folder, so nothing is left behind.
Prints the best of ``--repeat`` runs per stage, in seconds (single process).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

from track_builder.assembly import assemble
from track_builder.cache import load_entry, store_entry
from track_builder.centerline import CenterLine
from track_builder.layout import load_checked_spec
from track_builder.track import load_track, resolve_track_path, shipped_tracks, spec_hash


def bench_track(name: str, repeat: int = 3) -> dict:
    """Best-of-repeat timings (s) of each build stage of one track."""
    path = resolve_track_path(name)
    best: dict[str, float] = {}

    def clock(key: str, fn):
        t0 = time.perf_counter()
        out = fn()
        best[key] = min(best.get(key, float("inf")), time.perf_counter() - t0)
        return out

    for _ in range(repeat):
        spec = clock("parse_spec", lambda: load_checked_spec(path))
        line = clock("centerline", lambda spec=spec: CenterLine(spec))
        a = clock("assemble", lambda spec=spec, line=line: assemble(spec, line))
        with tempfile.TemporaryDirectory() as tmp:
            old = os.environ.get("SKELETON_CACHE")
            os.environ["SKELETON_CACHE"] = tmp
            try:
                h = spec_hash(spec)
                clock("cache_write", lambda h=h, a=a: store_entry(h, a.grid, a.yz, {}))
                clock("cache_read", lambda h=h: load_entry(h))
                clock("load_track_cold", lambda: load_track(path, use_cache=False, progress=False))
                clock("load_track_cached", lambda: load_track(path, progress=False))
            finally:
                if old is None:
                    os.environ.pop("SKELETON_CACHE", None)
                else:
                    os.environ["SKELETON_CACHE"] = old
    return {
        "track": spec.name,
        "sections": a.grid.n_sections,
        "triangles": (a.grid.n_sections - 1) * 2 * (a.grid.n_points - 1),
        **best,
    }


def main(argv: list[str] | None = None) -> int:
    """Command line of the build benchmark; returns the exit code."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("tracks", nargs="*")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    rows = [bench_track(t, args.repeat) for t in (args.tracks or shipped_tracks())]
    if args.json:
        print(json.dumps(rows))
        return 0
    keys = [
        "parse_spec",
        "centerline",
        "assemble",
        "cache_write",
        "cache_read",
        "load_track_cold",
        "load_track_cached",
    ]
    print(f"{'track':<17}{'sections':>9}{'triangles':>10} " + " ".join(f"{k:>17}" for k in keys))
    for r in rows:
        print(
            f"{r['track']:<17}{r['sections']:>9}{r['triangles']:>10} "
            + " ".join(f"{r[k]:>17.3f}" for k in keys)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
