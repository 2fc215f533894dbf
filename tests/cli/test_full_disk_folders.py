"""A command that cannot write its output (the disk full) leaves no folder behind: every
writer makes its folders through the file kit, which removes those still empty when the
command does not finish. The full disk is the process's file-size limit set to 0 bytes
(``RLIMIT_FSIZE``; Python ignores SIGXFSZ, so every write of a byte fails with EFBIG, as
ENOSPC would), for the command's process only."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.logs import write_log

ROOT = Path(__file__).resolve().parents[2]


def _no_bytes() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))


def _on_a_full_disk(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "skeleton_exudyn.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        preexec_fn=_no_bytes,
    )


@pytest.mark.parametrize(
    "command",
    [
        ["export", "LOG", "--csv", "new/a/b/run.csv"],
        ["report", "LOG", "--out", "new/a/rep"],
        ["track", "example", "straight_incline", "alignment", "--out", "new/a/b"],
        pytest.param(["export", "LOG", "--parquet", "new/a/r.parquet"], marks=pytest.mark.slow),
        pytest.param(["compare", "LOG", "LOG", "--out", "new/a/cmp"], marks=pytest.mark.slow),
        pytest.param(
            ["sweep", "SWEEP", "--workers", "1", "--out", "new/a/sw"], marks=pytest.mark.slow
        ),
    ],
    ids=["export-csv", "report", "track-example", "export-parquet", "compare", "sweep"],
)
def test_a_full_disk_leaves_no_new_folder(tmp_path: Path, command: list[str]) -> None:
    write_log(tmp_path / "r.npz", 60)
    sweep = tmp_path / "sw.toml"
    sweep.write_text(
        f'[sweep]\nscene = "{ROOT / "scenes" / "straight_incline.toml"}"\nmode = "grid"\n'
        '[axes]\n"scene.duration" = [0.2]\n"start.speed" = [8.0, 11.0]\n'
    )
    given = {"LOG": str(tmp_path / "r.npz"), "SWEEP": str(sweep)}
    proc = _on_a_full_disk([given.get(a, a) for a in command], tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert [ln for ln in proc.stderr.splitlines() if ln.startswith("skeleton: error:")], proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz", "sw.toml"]
