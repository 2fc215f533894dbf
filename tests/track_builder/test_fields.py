"""The one field checker: every refusal is ``FILE: field 'F': expected E, got G``."""

from __future__ import annotations

import pytest

from track_builder.errors import FieldError, TrackSpecError
from track_builder.fields import Fields, renamed


@pytest.mark.parametrize(
    ("check", "value", "expected"),
    [
        (lambda f, v: f.number("x", v), True, "a finite number"),
        (lambda f, v: f.number("x", v), float("nan"), "a finite number"),
        (lambda f, v: f.number("x", v), "1.0", "a finite number"),
        (lambda f, v: f.positive("x", v), 0, "a number > 0"),
        (lambda f, v: f.nonneg("x", v), -1e-9, "a number >= 0"),
        (lambda f, v: f.within("x", v, 0.0, 1.0, "a number in [0, 1]"), 1.5, "a number in [0, 1]"),
        (lambda f, v: f.integer("x", v, 1), 0, "an integer >= 1"),
        (lambda f, v: f.integer("x", v), 2.0, "an integer"),
        (lambda f, v: f.boolean("x", v), 1, "true or false"),
        (lambda f, v: f.string("x", v), 3, "a string"),
        (lambda f, v: f.choice("x", v, ("a", "b")), "c", "one of 'a', 'b'"),
        (lambda f, v: f.choice("x", v, ("a", "b")), ["a"], "one of 'a', 'b'"),
        (lambda f, v: f.table("x", v), [1], "a table"),
        (lambda f, v: f.of_type("x", v, (int, float), "a number"), False, "a number"),
    ],
)
def test_a_bad_value_names_file_field_expected_and_got(check, value, expected: str) -> None:
    with pytest.raises(TrackSpecError) as info:
        check(Fields("t.toml", TrackSpecError), value)
    assert str(info.value) == f"t.toml: field 'x': expected {expected}, got {value!r}"


def test_good_values_come_back_typed() -> None:
    f = Fields("t.toml")
    assert f.number("x", 3) == 3.0 and isinstance(f.number("x", 3), float)
    assert f.positive("x", 0.5) == 0.5 and f.nonneg("x", 0) == 0.0
    assert f.integer("x", 4, 1) == 4 and f.boolean("x", False) is False
    assert f.choice("x", "a", ("a", "b")) == "a" and f.of_type("x", True, bool, "b") is True


def test_unknown_keys_are_named_with_their_table() -> None:
    with pytest.raises(FieldError) as info:
        Fields("s.toml").keys("solver", {"dt": 0.01, "colour": 1}, {"dt"})
    assert info.value.field == "solver.colour" and "unknown key" in str(info.value)


def test_a_spec_check_is_renamed_into_the_file_it_was_read_from() -> None:
    with pytest.raises(FieldError) as info:
        Fields("SolverSpec").positive("dt", -1.0)
    e = renamed(info.value, "scene.toml", "solver", TrackSpecError)
    assert isinstance(e, TrackSpecError)
    assert str(e) == "scene.toml: field 'solver.dt': expected a number > 0, got -1.0"
