"""The CSV inputs of the importers (alignment, descents, timing): rows of a checked file,
the header's columns, a cell's number; each refusal a TrackSpecError naming the file and
the row or column."""

from __future__ import annotations

import csv
import hashlib
import math
from pathlib import Path

from ..errors import TrackSpecError, clip_text
from ..files import MAX_INPUT_BYTES, read_input_bytes


def csv_rows(
    path: str | Path, what: str, max_bytes: int = MAX_INPUT_BYTES
) -> tuple[list[list[str]], str]:
    """The rows of a UTF-8 CSV file (a regular file of at most ``max_bytes``) and its
    SHA-256."""
    path = Path(path)
    raw = read_input_bytes(path, what, max_bytes, TrackSpecError)
    try:
        text = raw.decode("utf-8-sig")  # a spreadsheet's byte-order mark is not a column
    except UnicodeDecodeError as e:
        raise TrackSpecError(
            path.name, "(file)", f"UTF-8 text ({what})", f"undecodable byte at position {e.start}"
        ) from None
    return list(csv.reader(text.splitlines())), hashlib.sha256(raw).hexdigest()


def header_columns(fname: str, rows: list[list[str]], need: tuple[str, ...]) -> dict[str, int]:
    """Column index by (lower-case) name of the header row, which must hold ``need``."""
    if not rows:
        raise TrackSpecError(fname, "(header)", f"a header row {','.join(need)}")
    header = [h.strip().lower() for h in rows[0]]
    for c in need:
        if c not in header:
            raise TrackSpecError(
                fname, "(header)", f"columns {', '.join(need)} (missing {c!r})", rows[0]
            )
    return {h: i for i, h in enumerate(header)}


def cell_number(fname: str, r: int, col: str, cell: str) -> float:
    """The finite number in row ``r``'s cell of column ``col``."""
    try:
        v = float(cell)
    except ValueError:
        raise TrackSpecError(fname, f"row {r}.{col}", "a number", clip_text(cell)) from None
    if not math.isfinite(v):
        raise TrackSpecError(fname, f"row {r}.{col}", "a finite number", cell)
    return v
