"""Exudyn backend: steering, directional stability, floor and fillet crossing (both contacts)."""

from __future__ import annotations

import numpy as np
import pytest

from skeleton_exudyn.core.errors import PhysicsError
from skeleton_exudyn.core.params import G, SledParams
from skeleton_exudyn.core.specs import SolverSpec, StartSpec
from skeleton_exudyn.model.kinematics import rotation
from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
from tests.support.stepping import run
from tests.support.trough import FLOOR_HALF, trough_surface

CONTACTS = ["compliant", "bilateral"]


def _stepper(contact, params, slope=0.0, bank=0.0, **start):
    return ExudynStepper(
        trough_surface(slope, bank=bank),
        params,
        StartSpec(**{"speed": 11.0, **start}),
        SolverSpec(contact=contact),
    )


def _heading(quat: np.ndarray) -> float:
    x = rotation(quat)[:, 0]
    return float(np.arctan2(x[1], x[0]))


@pytest.mark.parametrize("contact", CONTACTS)
def test_m_alpha_ramp_yaws_left_and_saturates_near_100_nm(contact):
    """Thesis set-up on a flat straight, M_alpha ramped 0 -> 200 N m over 2 s (Fig. 4.5): the
    yaw acceleration is positive (left), grows with M_alpha while contacts 1 and 4 unload,
    and stops growing once they reach zero, near 100 N m."""
    ramp = 2.0
    r = run(
        _stepper(contact, SledParams.thesis()), 200, lambda t: (min(200.0, 200.0 * t / ramp), 0.0)
    )
    t = r["t"]
    m_alpha = np.minimum(200.0, 200.0 * (t - 0.01) / ramp).clip(0.0)
    acc = np.gradient(r["omega"][:, 2], t)
    on = (m_alpha > 10.0) & (m_alpha < 190.0)
    assert np.all(acc[on] > 0.0)
    # loads move from contacts 1, 4 to 2, 3
    lam = r["lam"]
    assert np.all(np.diff(lam[5:100, 0]) < 0) and np.all(np.diff(lam[5:100, 1]) > 0)
    # the unloaded pair reaches zero near 100 N m
    m_zero = m_alpha[np.argmax(lam[:, 0] <= 1.0)]
    assert 85.0 < m_zero < 115.0
    # the yaw acceleration grows up to there and not beyond
    # (compliant, thesis: no frame stiffness, so beyond that alpha runs away: judge the
    # saturation below 150 N m)
    window = (m_alpha > 10.0) & (m_alpha < 150.0)
    peak = m_alpha[np.argmax(np.where(window, acc, -np.inf))]
    top = acc[window].max()
    assert 80.0 < peak < 130.0
    assert acc[np.searchsorted(m_alpha, 50.0)] < 0.7 * top

    def slope(lo: float, hi: float) -> float:
        sel = (m_alpha > lo) & (m_alpha < hi)
        return float(np.polyfit(m_alpha[sel], acc[sel], 1)[0])

    # saturated: between 110 and 145 N m the yaw acceleration grows at less than a fifth of
    # its rate below 80 N m (measured: it falls slightly)
    assert slope(110.0, 145.0) < 0.2 * slope(20.0, 80.0)
    if contact == "bilateral":
        assert r["tension"][m_alpha > 120.0].min() == 2  # contacts 1 and 4 pull
    else:
        assert r["lam"].min() >= 0.0 and r["tension"].max() == 0


@pytest.mark.parametrize("contact", CONTACTS)
def test_head_moment_yaws_left(contact):
    r = run(_stepper(contact, SledParams()), 100, lambda t: (0.0, 10.0))
    assert np.all(r["omega"][5:, 2] > 0.0)
    assert _heading(r["quat"][-1]) > 0.0
    r = run(_stepper(contact, SledParams()), 100, lambda t: (0.0, -10.0))
    assert np.all(r["omega"][5:, 2] < 0.0)


@pytest.mark.parametrize("contact", CONTACTS)
def test_small_yaw_error_turns_back_into_the_direction_of_travel(contact):
    """The thesis law with the project's C_s rear 3.5 > front 1.5 on the 10 % incline, started
    with the body yawed 3 degrees off its velocity: the slip angle decays instead of growing.
    (Under the blade law's stiff runners the decay is slower and the bilateral Exudyn step,
    whose friction uses the last step's normal forces, fails to converge at 2.2 s.)"""
    params = SledParams(runner_law="thesis")
    r = run(_stepper(contact, params, slope=0.1, speed=15.0, heading=np.radians(3.0)), 300)
    slip = np.array(
        [_heading(q) - np.arctan2(v[1], v[0]) for q, v in zip(r["quat"], r["vel"], strict=True)]
    )
    assert slip[0] == pytest.approx(np.radians(3.0), rel=0.01)  # 3 deg in the incline plane
    assert np.max(np.abs(slip[-100:])) < 0.2 * slip[0]
    assert abs(_heading(r["quat"][-1])) < 0.2 * np.radians(3.0)


def test_floor_crossing_is_smooth_and_the_fillet_lifts_or_pulls():
    """On a 3-degree cross slope the sled slides 0.9 m across the floor over ~50 sections:
    the normal-force sum stays at its quasi-static value m g cos(slope) cos(bank) within 1 %
    and no runner end carries more than 5 % above a quarter of it. Reaching the fillet the
    compliant runners lift (a force drops to zero, none pulls) while the bilateral contacts go
    into tension and report it."""
    bank = np.radians(3.0)
    qs = SledParams().mass * G * np.cos(np.arctan(0.1)) * np.cos(bank)
    for contact in CONTACTS:
        st = _stepper(contact, SledParams(), slope=0.1, bank=bank, lateral=0.45)
        rows = [st.reset()]
        try:
            for _ in range(300):
                rows.append(st.step(0.0, 0.0))
        except PhysicsError:
            assert contact == "bilateral"  # the thesis contact cannot follow the fillet
        lam = np.array([d.lam for _, d in rows])
        cu = np.array([d.contact_u for _, d in rows])
        s = np.array([d.s for _, d in rows])
        u = np.array([d.u for _, d in rows])
        # the approach: every step before the first runner end reaches the fillet
        first = int(np.argmax(np.any(np.abs(cu) >= FLOOR_HALF - 0.03, axis=1)))
        assert first > 0
        floor = np.arange(len(rows)) < first
        assert np.ptp(u[floor]) > 0.85 and np.ptp(s[floor]) > 20.0
        assert np.max(np.abs(lam[floor].sum(axis=1) - qs)) < 0.01 * qs
        assert np.max(lam[floor]) < 1.05 * qs / 4
        fillet = ~floor
        assert np.any(fillet)
        tension = np.array([d.extra["tension"] for _, d in rows])
        if contact == "compliant":
            assert lam.min() >= 0.0 and tension.max() == 0
            assert np.any(lam[fillet].min(axis=1) == 0.0)  # a runner end lifts
            assert len(rows) == 301
        else:
            assert tension[fillet].max() >= 1 and lam[fillet].min() < -100.0
