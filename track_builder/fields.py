"""The one field checker of the project's input files: typed values out of parsed TOML/JSON.

:class:`Fields` is bound to one file (its name as the messages show it) and the error class
of that kind of file (:class:`~track_builder.errors.TrackSpecError` for track specs,
``SceneError`` for scenes, ``SweepError`` for sweeps, ...); every refusal is that error with
the project's one message ``FILE: field 'F': expected E, got G`` (see
:mod:`track_builder.errors`). The file is read by :mod:`track_builder.files`; this module
only checks the values found in it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, NoReturn

from track_builder.errors import _MISSING, FieldError


def is_number(v: Any) -> bool:
    """True for an int or float that is not a bool (NaN and inf included)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def is_finite_number(v: Any) -> bool:
    """True for a finite int or float that is not a bool."""
    return is_number(v) and math.isfinite(v)


class Fields:
    """Checks of the fields of one file: each method returns the value (as float, int, str
    or bool) or raises ``error(file, field, expected, got)``."""

    def __init__(self, file: str, error: type[FieldError] = FieldError) -> None:
        self.file, self.error = str(file), error

    def fail(self, field: str, expected: str, got: object = _MISSING) -> NoReturn:
        """Raise the file's error for ``field`` (``got`` left out of the message if not given)."""
        if got is _MISSING:
            raise self.error(self.file, field, expected)
        raise self.error(self.file, field, expected, got)

    def number(self, field: str, v: Any) -> float:
        """A finite number (a bool is no number), as float."""
        if not is_finite_number(v):
            self.fail(field, "a finite number", v)
        return float(v)

    def positive(self, field: str, v: Any) -> float:
        """A finite number > 0."""
        x = self.number(field, v)
        if x <= 0:
            self.fail(field, "a number > 0", v)
        return x

    def nonneg(self, field: str, v: Any) -> float:
        """A finite number >= 0."""
        x = self.number(field, v)
        if x < 0:
            self.fail(field, "a number >= 0", v)
        return x

    def within(self, field: str, v: Any, lo: float, hi: float, expected: str) -> float:
        """A finite number in [lo, hi]; ``expected`` says so in the file's words."""
        x = self.number(field, v)
        if not lo <= x <= hi:
            self.fail(field, expected, v)
        return x

    def integer(self, field: str, v: Any, minimum: int | None = None) -> int:
        """An int (not a bool), at least ``minimum`` when given."""
        if not isinstance(v, int) or isinstance(v, bool) or (minimum is not None and v < minimum):
            self.fail(field, "an integer" + (f" >= {minimum}" if minimum is not None else ""), v)
        return v

    def of_type(self, field: str, v: Any, types: type | tuple[type, ...], expected: str) -> Any:
        """``v`` if it is of ``types`` (a bool is not a number unless bool is one of them):
        the type check of a JSON field."""
        types = types if isinstance(types, tuple) else (types,)
        if (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
            self.fail(field, expected, v)
        return v

    def boolean(self, field: str, v: Any) -> bool:
        """true or false."""
        if not isinstance(v, bool):
            self.fail(field, "true or false", v)
        return v

    def string(self, field: str, v: Any) -> str:
        """A string."""
        if not isinstance(v, str):
            self.fail(field, "a string", v)
        return v

    def choice(self, field: str, v: Any, options: Iterable[str]) -> str:
        """One of ``options`` (the message lists them quoted)."""
        options = tuple(options)
        if not isinstance(v, str) or v not in options:
            self.fail(field, "one of " + ", ".join(repr(o) for o in options), v)
        return v

    def table(self, field: str, v: Any) -> dict[str, Any]:
        """A table (a dict)."""
        if not isinstance(v, dict):
            self.fail(field, "a table", v)
        return v

    def keys(self, prefix: str, table: dict[str, Any], allowed: Iterable[str]) -> None:
        """Every key of ``table`` (at dotted ``prefix``) is one of ``allowed``."""
        allowed = set(allowed)
        for k in table:
            if k not in allowed:
                full = f"{prefix}.{k}" if prefix else k
                self.fail(full, "one of " + ", ".join(sorted(allowed)) + " (unknown key)")


def renamed(error: FieldError, file: str, prefix: str, kind: type[FieldError]) -> FieldError:
    """``error`` (raised by a typed spec's own check, e.g. field 'dt' of ``SolverSpec``) as
    an error of the file it was read from: ``kind(file, "prefix.field", expected, got)``."""
    field = f"{prefix}.{error.field}" if prefix else error.field
    if error.got is None:
        return kind(file, field, error.expected)
    return kind(file, field, error.expected, error.got)


__all__ = ["Fields", "is_finite_number", "is_number", "renamed"]
