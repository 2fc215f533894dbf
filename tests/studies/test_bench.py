"""``skeleton bench`` runs every case and reports consistent numbers (no timing asserted)."""

from __future__ import annotations

import pytest

pytest.importorskip("exudyn")


def test_bench_reports_every_case_and_the_steering_authority():
    from skeleton_exudyn.studies.bench import STEER_SPEEDS, run_bench

    res = run_bench(steps=10, backend="exudyn", quiet=True, descent=False)
    for name in ("straight", "curve", "park_city_start"):
        for contact in ("compliant", "bilateral"):
            r = res["cases"][f"{name}/{contact}/exudyn"]
            assert r["steps"] == 10 and r["iterations_per_step"] >= 1
            # realtime factor and per-step cost are two views of the same wall time
            assert r["realtime_factor"] == pytest.approx(0.01 / (1e-6 * r["us_per_step"]), rel=1e-9)
    for v in STEER_SPEEDS:
        rows = res["steering"][f"{v:g}"]
        # positive input yaws left (+) and moves the sled left (+ u); both inputs together
        # turn it faster than either alone
        for k in ("m_alpha", "m_hs", "both"):
            assert rows[k]["yaw_rate"] > 0 and rows[k]["lateral"] > 0
        assert rows["both"]["lateral"] > max(rows["m_alpha"]["lateral"], rows["m_hs"]["lateral"])


def _trough_stepper():
    from skeleton_exudyn.core.params import SledParams
    from skeleton_exudyn.core.specs import SolverSpec, StartSpec
    from skeleton_exudyn.solvers.exudyn_backend import ExudynStepper
    from tests.support.trough import trough_surface

    start = StartSpec(station=35.0, speed=11.0)
    return ExudynStepper(trough_surface(0.1), SledParams(), start, SolverSpec())


def test_the_force_kernel_timing_hook_leaves_the_run_as_it_was():
    """The bench's kernel timing evaluates at the current state only: the next step is the
    one a twin stepper takes without it, to the bit."""
    import numpy as np

    timed, twin = _trough_stepper(), _trough_stepper()
    for st in (timed, twin):
        st.reset()
        for _ in range(3):
            st.step(0.0, 0.0)
    us = timed.force_kernel_us(reps=20)
    assert np.isfinite(us) and us >= 0.0
    (a, _), (b, _) = timed.step(5.0, -2.0), twin.step(5.0, -2.0)
    for name in ("pos", "quat", "vel", "omega"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.alpha == b.alpha


def test_one_solve_dynamic_reads_the_inputs_before_every_step():
    st = _trough_stepper()
    st.reset()
    times = []
    calls, wall = st.solve_dynamic(20, lambda t: times.append(t) or (0.0, 0.0))
    assert calls == len(times) >= 20 and wall > 0.0
    assert times == sorted(times) and times[-1] <= 20 * st.dt + 1e-12
