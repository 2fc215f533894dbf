"""Event refinement of the reference solver: a step in which a compliant contact opens or
closes, and the steps of the contact's oscillation after a touchdown, are taken as substeps.

A sled dropped onto the 10 % straight with a pitch rate hops and lands about fifteen times
in 1.5 s: with the refinement the energy budget closes to 1 % at dt = 0.01 and the contact
damping and the path are those of a run at dt / 8 everywhere; without it the landings' own
discretisation error leaves a rest of several %. A run without contact events is unchanged,
bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.run.scene import scene_from_dict
from skeleton_exudyn.run.session import prepare_run, run_scene
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
from skeleton_exudyn.solvers.reference import EVENT_SUBSTEPS, ReferenceStepper
from tests.solvers.test_reference_sled import CURVE_ENTRY, run
from track_builder.track import load_track

LIFT = 0.04  # m: the start state raised off the ice
PITCH_RATE = 1.0  # rad/s about the world y axis: front and rear land at different times


def _scene(substeps: int, dt: float, duration: float = 1.5, lift: float = 0.0):
    sc = scene_from_dict(
        {
            "scene": {"track": "straight_incline", "duration": duration, "name": "hop"},
            "start": {"station": 20.0, "speed": 11.0},
            "solver": {"backend": "reference", "dt": dt, "reference_event_substeps": substeps},
        }
    )
    if not lift:
        return sc
    state = prepare_run(sc, progress=False).stepper.reset()[0]
    state.pos[2] += lift
    state.omega[1] += PITCH_RATE
    start = StartSpec(station=20.0, speed=11.0, state=state)
    return dataclasses.replace(sc, start=start)


def _run(tmp_path, substeps: int, dt: float, **kw):
    r = run_scene(
        _scene(substeps, dt, **kw), out=tmp_path / f"hop_{substeps}_{dt:g}.npz", progress=False
    )
    assert r["stop_reason"] == "time_limit", r["stop_message"]
    return r, read_runlog(r["log"])


def _touchdowns(log) -> int:
    gap = log["gap"]
    return int(np.sum((gap[1:] < 0.0) & (gap[:-1] >= 0.0)))


def test_budget_closes_across_landings(tmp_path):
    """Dropped 4 cm with a pitch rate: with the refinement the rest is within 1 % of the
    dissipated energy at dt = 0.01, without it above 2 % (the landings' error); log rows
    stay on the scene's time grid."""
    plain, plain_log = _run(tmp_path, 1, 0.01, lift=LIFT)
    refined, refined_log = _run(tmp_path, EVENT_SUBSTEPS, 0.01, lift=LIFT)
    assert _touchdowns(refined_log) >= 8
    assert np.isfinite(refined_log["extra_substeps"]).sum() >= 20  # steps taken as substeps
    share = {}
    for k, r in (("plain", plain), ("refined", refined)):
        assert r["energy_dissipated"] > 150.0
        share[k] = r["energy_budget"]["numerical"] / r["energy_dissipated"]
    assert abs(share["refined"]) <= 0.01, share
    assert share["plain"] > 0.02, share  # the scene does test the landings
    np.testing.assert_array_equal(refined_log["t"], plain_log["t"])


@pytest.mark.slow
def test_hop_matches_the_fine_run(tmp_path):
    """The same drop: the refined run's contact damping is the one of a run at dt / 8
    within 0.5 % (the unrefined run's misses what its rest holds), and its path's error
    against that run is a fifth of the unrefined run's or less."""
    fine, fine_log = _run(tmp_path, 1, 0.00125, lift=LIFT)
    plain, plain_log = _run(tmp_path, 1, 0.01, lift=LIFT)
    refined, refined_log = _run(tmp_path, EVENT_SUBSTEPS, 0.01, lift=LIFT)
    damping = fine["energy_budget"]["contact_damping"]
    assert refined["energy_budget"]["contact_damping"] == pytest.approx(damping, rel=5e-3)
    assert plain["energy_budget"]["contact_damping"] < 0.9 * damping
    fine_pos = fine_log["pos"][::8]
    err_plain = np.max(np.abs(plain_log["pos"] - fine_pos))
    err_refined = np.max(np.abs(refined_log["pos"] - fine_pos))
    assert err_refined <= 0.2 * err_plain, (err_refined, err_plain)


def test_no_contact_event_no_change(tmp_path):
    """On the straight incline the runners never lift: the run with the refinement is the
    run without it, every logged array bit for bit, and no step is refined."""
    _, off = _run(tmp_path, 1, 0.01, duration=3.0)
    _, on = _run(tmp_path, EVENT_SUBSTEPS, 0.01, duration=3.0)
    assert "extra_substeps" not in on.arrays
    assert set(on.arrays) == set(off.arrays)
    for k, v in off.arrays.items():
        if k != "step_wall":
            np.testing.assert_array_equal(on.arrays[k], v, err_msg=k)


def test_refinement_settings():
    """The refinement holds for one contact period after a touchdown (2 pi sqrt(m / 4 k)),
    is off for bilateral contacts (closed gaps) and with one substep, and a bad substep
    count is refused."""
    sc = _scene(EVENT_SUBSTEPS, 0.01)
    stepper = prepare_run(sc, progress=False).stepper
    assert isinstance(stepper, ReferenceStepper) and stepper._refine
    p = stepper.params
    period = 2.0 * np.pi * np.sqrt(p.mass / (4.0 * stepper.solver.contact_stiffness))
    assert stepper.contact_period() == pytest.approx(period)
    assert stepper._hold_steps == int(np.ceil(period / 0.01))
    bil = dataclasses.replace(sc.solver, contact="bilateral")
    track = prepare_run(sc, progress=False).track
    assert not ReferenceStepper(track.surface, p, sc.start, bil)._refine
    one = SolverSpec(dt=0.01, extra={"reference_event_substeps": 1})
    assert not ReferenceStepper(track.surface, p, sc.start, one)._refine
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="reference_event_substeps"):
            SolverSpec(dt=0.01, extra={"reference_event_substeps": bad})


def test_banked_curve_entry_closer_to_the_converged_path():
    """Unsteered entry into the R = 25 m helix (inner runner ends lift and land): at
    dt = 0.01 the refined reference (consistent weighting, Exudyn's algorithm) is nearer to
    Exudyn's own path at dt = 0.00125 than Exudyn at dt = 0.01 and than the unrefined
    reference, in roll and position (measured: 0.17 against 0.50 deg, 1.6 against 5.2 mm)."""
    banked = load_track("banked_curve", progress=False)
    common = {"start": CURVE_ENTRY}
    fine = run(ExudynStepper, banked, "compliant", 2.5, dt=0.00125, **common)
    coarse = run(ExudynStepper, banked, "compliant", 2.5, **common)
    plain, refined = (
        run(
            ReferenceStepper,
            banked,
            "compliant",
            2.5,
            reference_weighting="consistent",
            reference_event_substeps=n,
            **common,
        )
        for n in (1, EVENT_SUBSTEPS)
    )
    assert refined["stepper"].refined_steps > 0
    roll, pos = fine["roll"][::8], fine["pos"][::8]

    def err(r):
        return np.max(np.abs(r["roll"] - roll)), np.max(np.linalg.norm(r["pos"] - pos, axis=1))

    e_ref, e_exu, e_plain = err(refined), err(coarse), err(plain)
    assert e_ref[0] < 0.5 * e_exu[0] and e_ref[1] < 0.5 * e_exu[1], (e_ref, e_exu)
    assert e_ref[0] < 0.5 * e_plain[0] and e_ref[1] < 0.5 * e_plain[1], (e_ref, e_plain)
