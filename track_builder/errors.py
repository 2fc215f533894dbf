"""Typed errors of the track builder, and the one message format of a bad field.

:class:`FieldError` is the base of every "this file's field is wrong" error of the project:
track specs here, scenes, sweep and calibration files in the simulator
(``skeleton_exudyn.core.errors.SceneError`` builds on it). Its message is always
``FILE: field 'FIELD': expected EXPECTED, got GOT`` (``, got ...`` only when a value was
given), and the parts are kept as attributes.
"""

from __future__ import annotations

_MISSING = object()


def clip_text(value: object, limit: int = 40) -> str:
    """A value for an error message: its text cut to ``limit`` characters (a value may be a
    whole list, or a line of whatever file a path pointed at)."""
    text = str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_number_text(text: str) -> bool:
    """True if ``float(text)`` parses."""
    try:
        float(text)
    except ValueError:
        return False
    return True


class FieldError(ValueError):
    """A field of a file is missing or has a bad value: file, field, expected, got."""

    def __init__(self, file: str, field: str, expected: str, got: object = _MISSING) -> None:
        self.file, self.field, self.expected = str(file), field, expected
        self.got = None if got is _MISSING else got
        super().__init__(field_message(self.file, field, expected, got))


def field_message(file: str, field: str, expected: str, got: object = _MISSING) -> str:
    """``FILE: field 'FIELD': expected EXPECTED[, got GOT]`` (got shown when given)."""
    msg = f"{file}: field '{field}': expected {expected}"
    if got is not _MISSING:
        msg += f", got {clip_text(repr(_plain(got)), 80)}"  # cut: a value may be a whole list
    return msg


def _plain(value: object) -> object:
    """A NumPy scalar as the Python number it holds (its repr reads ``np.float64(7.9)``)."""
    item = getattr(value, "item", None)
    return item() if callable(item) and getattr(value, "ndim", None) == 0 else value


class TrackSpecError(FieldError):
    """A track spec (or a file it names) is malformed, e.g.
    ``park_city.toml: field 'segment[3].radius': expected a number > 0, got -5``."""
