"""The typed run specs check their own values once, and a scene names them in its file."""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import pytest

from skeleton_exudyn.core.errors import SceneError
from skeleton_exudyn.core.params import SledParams
from skeleton_exudyn.core.provenance import parameter_table
from skeleton_exudyn.core.specs import MAX_DT, MIN_DT, SolverSpec, StartSpec, StopSpec
from skeleton_exudyn.run.scene import load_scene
from track_builder.errors import FieldError


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: SolverSpec(dt=0.0), "dt"),
        (lambda: SolverSpec(dt=MIN_DT / 2), "dt"),
        (lambda: SolverSpec(dt=2 * MAX_DT), "dt"),
        (lambda: SolverSpec(dt=float("nan")), "dt"),
        (lambda: SolverSpec(contact="glue"), "contact"),
        (lambda: SolverSpec(friction_lambda="iterated"), "friction_lambda"),
        (lambda: SolverSpec(newton="quasi"), "newton"),
        (lambda: SolverSpec(backend="matlab"), "backend"),
        (lambda: SolverSpec(surface="mesh"), "surface"),
        (lambda: SolverSpec(rho_inf=1.5), "rho_inf"),
        (lambda: SolverSpec(contact_stiffness=0.0), "contact_stiffness"),
        (lambda: SolverSpec(contact_damping=-1.0), "contact_damping"),
        (lambda: SolverSpec(max_iterations=True), "max_iterations"),
        (lambda: SolverSpec(extra={"reference_tol": 0.0}), "reference_tol"),
        (lambda: SolverSpec(extra={"reference_wieghting": "thesis"}), "reference_wieghting"),
        (lambda: SolverSpec(extra={"numerical_jacobian": 1}), "numerical_jacobian"),
        (lambda: replace(SolverSpec(), dt=-0.01), "dt"),
        (lambda: StartSpec(speed=0.0), "speed"),
        (lambda: StartSpec(speed=70.0), "speed"),
        (lambda: StartSpec(heading=0.6), "heading"),
        (lambda: StartSpec(station=float("inf")), "station"),
        (lambda: StartSpec(state="a state"), "state"),
        (lambda: StopSpec(max_gap=0.0), "max_gap"),
        (lambda: StopSpec(at_finish=1), "at_finish"),
    ],
)
def test_a_spec_made_in_code_refuses_a_bad_value_naming_the_field(make, field: str) -> None:
    with pytest.raises(FieldError) as info:
        make()
    assert info.value.field == field
    assert str(info.value).startswith(info.value.file + f": field '{field}': expected ")


def test_defaults_are_valid_and_numbers_are_stored_as_float() -> None:
    s = SolverSpec(contact_stiffness=280000, dt=1 / 100, extra={"reference_tol": 1})
    assert isinstance(s.contact_stiffness, float) and s.contact_stiffness == 2.8e5
    assert s.extra == {"reference_tol": 1.0} and isinstance(s.extra["reference_tol"], float)
    assert asdict(SolverSpec()) == asdict(SolverSpec(**asdict(SolverSpec())))
    start = StartSpec(station=20, speed=11)
    assert (type(start.station), type(start.speed)) == (float, float)
    assert StopSpec().max_gap == 1.0


@pytest.mark.parametrize(
    ("table", "field", "expected"),
    [
        ("[solver]\ndt = 0.2\n", "solver.dt", "a step of at most 0.05 s"),
        ("[solver]\nfriction_lambda = 'iterated'\n", "solver.friction_lambda", "one of "),
        ("[solver]\ncontact_damping = -3\n", "solver.contact_damping", "a number >= 0"),
        ("[start]\nspeed_kmh = 300.0\n", "start.speed_kmh", "a start speed of at most 60"),
        ("[start]\nspeed_kmh = -5\n", "start.speed_kmh", "a number > 0"),
        ("[start]\nheading = 1\n", "start.heading", "a heading within"),
        ("[stop]\nat_finish = 'yes'\n", "stop.at_finish", "true or false"),
    ],
)
def test_a_scene_names_the_spec_check_in_its_file_and_table(
    tmp_path: Path, table: str, field: str, expected: str
) -> None:
    p = tmp_path / "s.toml"
    p.write_text("[scene]\ntrack = 'straight_incline'\n" + table)
    with pytest.raises(SceneError) as info:
        load_scene(p)
    assert info.value.field == field and info.value.file == str(p)
    assert f"{p}: field '{field}': expected {expected}" in str(info.value)
    if field == "start.speed_kmh":  # the value as written (km/h), not the m/s it became
        assert info.value.got == float(table.split("= ")[1])


def test_parameter_table_reads_the_contact_law_of_the_solver_spec() -> None:
    def contact(table: list[dict]) -> tuple:
        values = {e["name"]: e["value"] for e in table}
        return values["solver.contact_stiffness"], values["solver.contact_damping"]

    d = SolverSpec()
    assert contact(parameter_table(SledParams())) == (d.contact_stiffness, d.contact_damping)
    soft = SolverSpec(contact_stiffness=1.0e5, contact_damping=500.0)
    assert contact(parameter_table(SledParams(), solver=soft)) == (1.0e5, 500.0)
