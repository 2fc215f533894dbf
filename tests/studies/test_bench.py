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
