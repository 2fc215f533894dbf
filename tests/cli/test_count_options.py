"""Count options (points, descents) are whole numbers within bounds, refused by the parser
(exit code 2, one line naming the option) before anything is built or written:
``track example --points -5`` wrote a 5.9 MB cloud, ``--points 0`` ended in NumPy's "need
at least one array to concatenate", ``--descents 100000`` ran for hours."""

from __future__ import annotations

import argparse

import pytest

from skeleton_exudyn.cli.main import build_parser
from track_builder.files import count_arg


def test_a_count_is_a_whole_number_within_its_bounds() -> None:
    count = count_arg(1000, 10**8)
    assert count("2e6") == 2_000_000 and count("1000") == 1000
    for bad in ("999", "-5", "0", "1e12", "nan", "inf", "1500.5", "many", ""):
        with pytest.raises(argparse.ArgumentTypeError, match=r"whole number in \[1000, 1e\+08\]"):
            count(bad)


@pytest.mark.parametrize(
    "option",
    [
        ["--points", "-5"],
        ["--points", "0"],
        ["--descents", "100000"],
        ["--descents", "0"],
        ["--seed", "-1"],
        ["--seed", "x"],
    ],
)
def test_track_example_refuses_a_bad_count_before_it_starts(tmp_path, capsys, option) -> None:
    out = tmp_path / "ex"
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(
            ["track", "example", "straight_incline", "cloud", "--out", str(out), *option]
        )
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"argument {option[0]}: expected a whole number" in err, err
    assert not out.exists()


def test_a_seed_is_kept_exactly_as_written() -> None:
    args = build_parser().parse_args(
        [
            "track",
            "example",
            "straight_incline",
            "alignment",
            "--out",
            "x",
            "--seed",
            "12345678901234567891",
        ]
    )
    assert args.seed == 12345678901234567891
