"""Typed errors of the track builder."""

from __future__ import annotations

_MISSING = object()


class TrackSpecError(ValueError):
    """A track spec (or a file it names) is malformed.

    Names the file, the field and what was expected, e.g.
    ``park_city.toml: segment[3].radius: expected a number > 0, got -5``.
    """

    def __init__(self, file: str, field: str, expected: str, got: object = _MISSING) -> None:
        self.file, self.field, self.expected = str(file), field, expected
        self.got = None if got is _MISSING else got
        msg = f"{self.file}: {field}: expected {expected}"
        if got is not _MISSING:
            msg += f", got {got!r}"
        super().__init__(msg)
