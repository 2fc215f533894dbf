"""Both backends on the Park City descent with the autopilot in the loop: the same path."""

from __future__ import annotations

import pytest

from skeleton_exudyn.analysis.compare import compare_backends
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.studies.backends import run_backends


@pytest.mark.parametrize("dt", [0.01, pytest.param(0.001, marks=pytest.mark.slow)])
def test_park_city_first_seconds_agree(tmp_path, scenes_dir, dt: float) -> None:
    """Closed loop (the autopilot reads each backend's own state), 8 s from the 35 m mark
    through curves 1 and 2: Exudyn and the reference solver stay within a few centimetres."""
    runs = run_backends(
        scenes_dir / "park_city_autopilot.toml", tmp_path, duration=8.0, dt=dt, progress=False
    )
    assert [read_runlog(p).meta["backend"] for p in runs.logs] == ["exudyn", "reference"]
    c = compare_backends(runs)
    assert c["common_time"][1] == pytest.approx(8.0, abs=dt)
    d = c["differences"]
    assert d["position_m"]["max"] < 0.05
    assert d["lateral_u_m"]["max"] < 0.08
    assert d["speed_mps"]["max"] < 0.05
    assert all(abs(v) < 0.01 for v in c["split_differences"].values())
