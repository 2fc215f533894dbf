"""Scene files: every bad field is refused with the file and the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.run.scene import load_scene

GOOD = """
[scene]
name = "t"
track = "straight_incline"
duration = 5.0

[sled]
mass = 110.0

[start]
station = 20.0
speed_kmh = 40.0

[solver]
dt = 0.005
contact = "bilateral"

[inputs]
m_alpha = [[0.0, 0.0], [1.0, 50.0]]
m_hs = [[0.5, -5.0]]
"""

SCENES = Path(__file__).resolve().parents[2] / "scenes"


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "scene.toml"
    p.write_text(text)
    return p


def test_good_scene_parses_with_units(tmp_path: Path) -> None:
    sc = load_scene(write(tmp_path, GOOD))
    assert sc.track == "straight_incline"
    assert sc.params.mass == 110.0 and sc.params.b == SledParams().b
    assert sc.start.speed == pytest.approx(40.0 / 3.6)
    assert sc.solver.dt == 0.005 and sc.solver.contact == "bilateral"
    assert sc.inputs.mode == "script" and sc.inputs.m_alpha[1] == (1.0, 50.0)


def test_thesis_preset_keeps_thesis_values(tmp_path: Path) -> None:
    sc = load_scene(write(tmp_path, '[scene]\ntrack = "x"\n[sled]\npreset = "thesis"\n'))
    assert sc.params.cs_front == sc.params.cs_rear == 2.5
    assert sc.params.frame_stiffness == 0.0 and sc.params.toe_per_alpha == 0.0


BAD = [
    ("[scene]\ntrack = 'x'\ncolour = 'red'\n", "scene.colour"),
    ("[scene]\ntrack = 'x'\n[wheels]\nn = 4\n", "wheels"),
    ("[scene]\nname = 'no track'\n", "scene.track"),
    ("[scene]\ntrack = 3\n", "scene.track"),
    ("[scene]\ntrack = 'x'\nduration = -1\n", "scene.duration"),
    ("[scene]\ntrack = 'x'\n[sled]\nmass = 0\n", "sled.mass"),
    ("[scene]\ntrack = 'x'\n[sled]\nmass = -5.0\n", "sled.mass"),
    ("[scene]\ntrack = 'x'\n[sled]\nmass = 'heavy'\n", "sled.mass"),
    ("[scene]\ntrack = 'x'\n[sled]\nwingspan = 2.0\n", "sled.wingspan"),
    ("[scene]\ntrack = 'x'\n[sled]\npreset = 'bob'\n", "sled.preset"),
    ("[scene]\ntrack = 'x'\n[sled]\nmu_rear = -0.1\n", "sled.mu_rear"),
    ("[scene]\ntrack = 'x'\n[solver]\ndt = 0\n", "solver.dt"),
    ("[scene]\ntrack = 'x'\n[solver]\ndt = -0.01\n", "solver.dt"),
    ("[scene]\ntrack = 'x'\n[solver]\ndt = true\n", "solver.dt"),
    ("[scene]\ntrack = 'x'\n[solver]\nbackend = 'matlab'\n", "solver.backend"),
    ("[scene]\ntrack = 'x'\n[solver]\ncontact = 'glue'\n", "solver.contact"),
    ("[scene]\ntrack = 'x'\n[solver]\nrho_inf = 1.5\n", "solver.rho_inf"),
    ("[scene]\ntrack = 'x'\n[solver]\nmax_iterations = 2.5\n", "solver.max_iterations"),
    ("[scene]\ntrack = 'x'\n[solver]\nnewton = 'quasi'\n", "solver.newton"),
    ("[scene]\ntrack = 'x'\n[solver]\nnewton_tol = 0\n", "solver.newton_tol"),
    (
        "[scene]\ntrack = 'x'\n[solver]\nreference_weighting = 'best'\n",
        "solver.reference_weighting",
    ),
    ("[scene]\ntrack = 'x'\n[solver]\nreference_tol = -1.0\n", "solver.reference_tol"),
    ("[scene]\ntrack = 'x'\n[start]\nspeed = 10.0\nspeed_kmh = 36.0\n", "start.speed_kmh"),
    ("[scene]\ntrack = 'x'\n[start]\nspeed = 0\n", "start.speed"),
    (
        "[scene]\ntrack = 'x'\n[inputs]\nm_alpha = [[1.0, 0.0], [0.5, 10.0]]\n",
        "inputs.m_alpha[1][0]",
    ),
    ("[scene]\ntrack = 'x'\n[inputs]\nm_hs = [[1.0, 0.0, 3.0]]\n", "inputs.m_hs[0]"),
    ("[scene]\ntrack = 'x'\n[inputs]\nm_hs = 5\n", "inputs.m_hs"),
    ("[scene]\ntrack = 'x'\n[inputs]\nmode = 'telepathy'\n", "inputs.mode"),
    ("[scene]\ntrack = 'x'\n[inputs]\nautopilot = 3\n", "inputs.autopilot"),
    ("[scene]\ntrack = 'x'\n[inputs.autopilot]\nomega = 2.0\n", "inputs.autopilot.omega"),
    ("[scene]\ntrack = 'x'\n[inputs.autopilot]\nk_u = 'high'\n", "inputs.autopilot.k_u"),
    ("[scene]\ntrack = 'x'\n[inputs.autopilot]\nk_v = -1.0\n", "inputs.autopilot.k_v"),
    ("[scene]\ntrack = 'x'\n[inputs.autopilot]\nassist = 1.5\n", "inputs.autopilot.assist"),
    (
        "[scene]\ntrack = 'x'\n[inputs.autopilot]\nline = 'no_such_line.csv'\n",
        "inputs.autopilot.line",
    ),
    ("[scene]\ntrack = 'x'\n[stop]\nmax_gap = 0\n", "stop.max_gap"),
    ("[scene]\ntrack = 'x'\n[track]\nwidth = 2.0\n", "track.width"),
    ("[scene]\ntrack = 'x'\n[track]\nc4_shift = 50.0\n", "track.c4_shift"),
    ("[scene]\ntrack = 'x'\n[track]\ng_limit = 'high'\n", "track.g_limit"),
    ("[scene]\ntrack = 'x'\n[output]\nlog = 7\n", "output.log"),
    ("[scene\ntrack = 'x'\n", "<file>"),
]


@pytest.mark.parametrize(("text", "field"), BAD)
def test_bad_field_is_named(tmp_path: Path, text: str, field: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.field == field
    assert str(path) in str(info.value) and f"'{field}'" in str(info.value)


def test_a_sled_value_out_of_its_range_names_the_rule_and_the_value(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace("mass = 110.0", "mass = -5.0"))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.field == "sled.mass"
    assert info.value.expected == "a number > 0" and info.value.got == -5.0
    assert str(info.value).endswith("field 'sled.mass': expected a number > 0, got -5.0")


def test_missing_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(SceneError, match="<file>"):
        load_scene(tmp_path / "nope.toml")


def test_overrides_are_validated(tmp_path: Path) -> None:
    sc = load_scene(write(tmp_path, GOOD))
    assert sc.with_overrides(dt=0.001, backend="reference").solver.dt == 0.001
    with pytest.raises(SceneError, match="solver.dt"):
        sc.with_overrides(dt=-1.0)
    with pytest.raises(SceneError, match="solver.backend"):
        sc.with_overrides(backend="matlab")


def test_shipped_scenes_are_valid() -> None:
    files = sorted(SCENES.glob("*.toml"))
    assert files, "no scenes shipped"
    for f in files:
        load_scene(f)


def test_unknown_track_and_start_beyond_the_track_are_refused(tmp_path: Path) -> None:
    from skeleton_exudyn.run.session import load_scene_track

    path = write(tmp_path, "[scene]\ntrack = 'atlantis'\n")
    with pytest.raises(SceneError) as info:
        load_scene_track(load_scene(path), progress=False)
    assert info.value.field == "scene.track" and str(path) in str(info.value)
    path = write(tmp_path, "[scene]\ntrack = 'straight_incline'\n[start]\nstation = 5000.0\n")
    with pytest.raises(SceneError) as info:
        load_scene_track(load_scene(path), progress=False)
    assert info.value.field == "start.station" and "5000" in str(info.value)
    assert not list(tmp_path.glob("*.npz"))  # nothing written
    # geometry knobs need a track generated from rules
    path = write(tmp_path, "[scene]\ntrack = 'straight_incline'\n[track]\nc4_shift = 5.0\n")
    with pytest.raises(SceneError) as info:
        load_scene_track(load_scene(path), progress=False)
    assert info.value.field == "track.c4_shift" and "no [rules]" in str(info.value)


def test_autopilot_options_and_line_relative_to_the_scene(tmp_path: Path) -> None:
    (tmp_path / "line.csv").write_text("station,u\n0,0.0\n300,0.2\n")
    path = write(
        tmp_path,
        "[scene]\ntrack = 'straight_incline'\n[inputs]\nmode = 'autopilot'\n"
        "[inputs.autopilot]\nk_u = 0.3\nline = 'line.csv'\n",
    )
    sc = load_scene(path)
    gains, line = sc.inputs.gains, sc.inputs.line
    assert gains.k_u == 0.3 and line is not None and line[1][-1] == 0.2
    assert sc.inputs.autopilot == {"k_u": 0.3, "line": "line.csv"}  # as written, for the meta


def test_inputs_shorthand_names_the_mode(tmp_path: Path) -> None:
    path = write(tmp_path, "inputs = 'autopilot'\n[scene]\ntrack = 'straight_incline'\n")
    assert load_scene(path).inputs.mode == "autopilot"
    path = write(tmp_path, "inputs = 'telepathy'\n[scene]\ntrack = 'straight_incline'\n")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert info.value.field == "inputs.mode"
