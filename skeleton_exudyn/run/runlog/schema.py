"""The run-log format: its version names, the per-step columns and the size limits."""

from __future__ import annotations

FORMAT = "skeleton-runlog/3"
FORMATS_READ = ("skeleton-runlog/1", "skeleton-runlog/2", FORMAT)
SEGMENTED = ("skeleton-runlog/2", FORMAT)  # written by segments while the run goes

# name -> per-row shape (() for scalars) and dtype
COLUMNS: dict[str, tuple[tuple[int, ...], str]] = {
    "t": ((), "f8"),
    "pos": ((3,), "f8"),
    "quat": ((4,), "f8"),
    "vel": ((3,), "f8"),
    "omega": ((3,), "f8"),
    "alpha": ((), "f8"),
    "alpha_dot": ((), "f8"),
    "lam": ((4,), "f8"),
    "delta": ((4,), "f8"),
    "m_alpha": ((), "f8"),
    "m_hs": ((), "f8"),
    "s": ((), "f8"),
    "u": ((), "f8"),
    "iterations": ((), "i4"),
    "step_wall": ((), "f8"),
    "energy": ((), "f8"),
    "gap": ((4,), "f8"),
    "contact_s": ((4,), "f8"),
    "contact_u": ((4,), "f8"),
    "beyond_wall": ((4,), "?"),
}
REQUIRED = (
    "t",
    "pos",
    "quat",
    "vel",
    "omega",
    "alpha",
    "alpha_dot",
    "lam",
    "delta",
    "m_alpha",
    "m_hs",
    "s",
    "u",
    "iterations",
    "step_wall",
    "energy",
)

# A log larger than this (uncompressed, all arrays) is refused before loading: a 1-hour run
# at dt = 0.01 is ~150 MB, so 4 GiB is ~25 hours of run, and far below what a forged header
# (4e12 rows) or a compressed member that expands to gigabytes would ask for.
MAX_LOG_BYTES = 4 << 30
MAX_JSON_BYTES = 64 << 20  # meta or result text
# zip without zip64: at most 65535 members and 4 GiB of offsets. Segments are merged into
# one when their count reaches MAX_SEGMENTS (18 h of 1 s flushes; a rewrite, once).
MAX_SEGMENTS = 65000
