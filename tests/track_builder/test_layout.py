"""The layout check sits above the spec parser: the parser reads the fields, the layout check
refuses a centre line that runs into itself or too many sections, before anything is built."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from track_builder.errors import TrackSpecError
from track_builder.layout import check_layout, load_checked_spec, section_count
from track_builder.spec import MAX_SECTIONS, parse_spec
from track_builder.track import load_track

STRAIGHT = {"kind": "straight", "length": 60.0}
LOOP = {
    "track": {"name": "loop", "start_station": 10.0},
    # a 401 deg curve of radius 20 m at a 1 % grade: the line runs into itself 1.3 m higher
    "segment": [
        STRAIGHT,
        {
            "kind": "curve",
            "length": 140.0,
            "radius": 20.0,
            "direction": "left",
            "design_speed": 10.0,
            "wall_height": 1.5,
            "clothoid_in": 1.0,
            "clothoid_out": 1.0,
        },
        {"kind": "straight", "length": 100.0},
    ],
    "elevation": {"table": [[0.0, 300.0], [300.0, 297.0]]},
}


def test_the_parser_reads_a_loop_and_the_layout_check_refuses_it() -> None:
    spec = parse_spec(copy.deepcopy(LOOP), "loop.toml")  # every field is fine
    with pytest.raises(TrackSpecError) as info:
        check_layout(spec)
    assert info.value.file == "loop.toml" and info.value.field == "segment[1]"
    assert "runs into itself" in str(info.value)


def test_section_count_and_its_bounds() -> None:
    raw = copy.deepcopy(LOOP)
    raw["segment"] = [{"kind": "straight", "length": 0.1}]
    raw["elevation"] = {"table": [[0.0, 10.0], [0.1, 9.99]]}
    raw["track"]["start_station"] = 0.0
    short = parse_spec(raw, "short.toml")
    assert section_count(short) == 2
    with pytest.raises(TrackSpecError, match="at least 3 sections"):
        check_layout(short)
    raw["segment"] = [{"kind": "straight", "length": 100.0}]
    raw["elevation"] = {"table": [[0.0, 10.0], [100.0, 5.0]]}
    raw["track"]["max_sections"] = 500
    capped = parse_spec(raw, "capped.toml")
    assert capped.max_sections == 500 and section_count(capped) == 1001
    with pytest.raises(TrackSpecError) as info:
        check_layout(capped)
    assert info.value.field == "track.max_sections"
    assert parse_spec(copy.deepcopy(LOOP), "x.toml").max_sections == MAX_SECTIONS


def test_reading_a_track_to_build_it_checks_the_layout(tmp_path: Path) -> None:
    p = tmp_path / "loop.toml"
    seg = LOOP["segment"][1]
    curve = "".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in seg.items())
    p.write_text(
        '[track]\nname = "loop"\nstart_station = 10.0\n'
        '[[segment]]\nkind = "straight"\nlength = 60.0\n'
        f"[[segment]]\n{curve}"
        '[[segment]]\nkind = "straight"\nlength = 100.0\n'
        "[elevation]\ntable = [[0.0, 300.0], [300.0, 297.0]]\n"
    )
    for read in (load_checked_spec, lambda q: load_track(q, use_cache=False, progress=False)):
        with pytest.raises(TrackSpecError, match="runs into itself"):
            read(p)
