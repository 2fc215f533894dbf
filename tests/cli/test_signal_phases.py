"""A stop signal at any phase of a command ends it with exit code 130, one line and nothing
left behind: during a track build (no ``.tmp-*`` in the cache), during a report (no staging
folder), during a sweep's cluster start-up (no tracebacks from distributed's exit handlers)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _env(cache: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT), SKELETON_CACHE=str(cache))
    env.update(SDL_VIDEODRIVER="dummy", SDL_AUDIODRIVER="dummy", MPLBACKEND="Agg")
    return env


def _start(args: list[str], cwd: Path, cache: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "skeleton_exudyn.cli", *args]
    return subprocess.Popen(
        cmd, env=_env(cache), cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def _when(cond: Callable[[], bool], proc: subprocess.Popen, timeout: float = 120.0) -> None:
    """Wait until ``cond()`` holds while the process runs, then freeze the process (SIGSTOP)
    and check ``cond()`` again: the signal that :func:`_stopped` sends is then delivered in
    the phase however slow or loaded the machine is (a short phase, e.g. the store of a
    track build, can otherwise end between the check and the signal)."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        if cond():
            proc.send_signal(signal.SIGSTOP)
            _wait_stopped(proc)
            if cond():
                return
            proc.send_signal(signal.SIGCONT)  # passed the phase meanwhile: not this time
        if proc.poll() is not None:
            raise AssertionError(f"ended before the phase: {proc.stderr.read().decode()}")
        time.sleep(0.02)
    proc.kill()
    raise AssertionError("the phase never started")


def _wait_stopped(proc: subprocess.Popen) -> None:
    """Until the kernel reports the process stopped (state T in /proc/PID/stat)."""
    for _ in range(500):
        try:
            state = Path(f"/proc/{proc.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            return
        if state in ("T", "t"):
            return
        time.sleep(0.01)


def _stopped(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> str:
    """Send ``sig`` to the process :func:`_when` froze in its phase, let it go on, and check
    how it ended: exit code 130, no traceback, one ``skeleton: ... interrupted`` last line."""
    proc.send_signal(sig)  # pending while the process is stopped
    proc.send_signal(signal.SIGCONT)
    _, err = proc.communicate(timeout=120)
    text = err.decode()
    assert proc.returncode == 130, text
    assert "Traceback" not in text
    lines = [ln for ln in text.splitlines() if ln.strip() and "\r" not in ln]
    # one line: "skeleton: interrupted (SIGTERM)", or the command's own (a sweep: "skeleton:
    # sweep interrupted; finished rows kept, ...")
    assert lines[-1].startswith("skeleton: ") and "interrupted" in lines[-1], text
    return text


@pytest.mark.parametrize(
    "sig", [signal.SIGTERM, pytest.param(signal.SIGINT, marks=pytest.mark.slow)]
)
def test_signal_during_track_build_leaves_no_temporary_folder(tmp_path: Path, sig: int) -> None:
    cache = tmp_path / "cache"
    proc = _start(["track", "build", "park_city"], tmp_path, cache)
    root = cache / "tracks"
    _when(lambda: root.is_dir() and any(p.name.startswith(".tmp-") for p in root.iterdir()), proc)
    _stopped(proc, sig)
    assert list(root.iterdir()) == []


@pytest.mark.slow
def test_sigkill_scratch_is_removed_by_the_next_run(tmp_path: Path) -> None:
    cache = tmp_path / "cache"
    proc = _start(["track", "build", "park_city"], tmp_path, cache)
    root = cache / "tracks"
    _when(lambda: root.is_dir() and any(p.name.startswith(".tmp-") for p in root.iterdir()), proc)
    proc.kill()
    proc.wait(timeout=60)
    assert [p.name[:5] for p in root.iterdir()] == [".tmp-"]
    later = _start(["track", "build", "straight_incline"], tmp_path, cache)
    assert later.wait(timeout=120) == 0
    assert not [p for p in root.iterdir() if p.name.startswith(".")]


def test_sigterm_during_report_leaves_no_staging_folder(tmp_path: Path) -> None:
    cache = Path(os.environ.get("SKELETON_CACHE") or tmp_path / "cache")
    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nname = "s"\ntrack = "straight_incline"\nduration = 3.0\n')
    log = tmp_path / "s.npz"
    run = _start(["run", str(scene), "--out", str(log), "--quiet"], tmp_path, cache)
    assert run.wait(timeout=300) == 0, run.stderr.read().decode()
    out = tmp_path / "rep" / "r"
    proc = _start(["report", str(log), "--out", str(out)], tmp_path, cache)
    stage = tmp_path / "rep"
    # the report's staging folder is a hidden name beside --out (track_builder.files.temp_name)
    _when(lambda: stage.is_dir() and any(p.name.startswith(".") for p in stage.iterdir()), proc)
    _stopped(proc)
    assert not stage.exists()  # the staging folder gone, and the folder the report made for it


@pytest.mark.slow  # a cluster start on a loaded 2-core machine takes half a minute
def test_sigterm_during_cluster_start_up_is_one_line(tmp_path: Path) -> None:
    cache = Path(os.environ.get("SKELETON_CACHE") or tmp_path / "cache")
    (tmp_path / "base.toml").write_text(
        '[scene]\nname = "b"\ntrack = "straight_incline"\nduration = 0.5\n'
    )
    sweep = tmp_path / "sw.toml"
    sweep.write_text('[sweep]\nscene = "base.toml"\n[axes]\n"sled.mu_rear" = [0.01, 0.02]\n')
    proc = _start(["sweep", str(sweep), "--workers", "1", "--out", "o"], tmp_path, cache)
    first = tmp_path / "o" / "results.parquet"  # written when the first run is back
    # a worker process is up and no run is back yet: the cluster is starting (not closing)
    _when(lambda: _dask_started(proc) and not first.exists(), proc)
    text = _stopped(proc)
    assert "distributed" not in text


def _dask_started(proc: subprocess.Popen) -> bool:
    """True once the process has started a worker process of the cluster (Linux /proc; the
    children of every thread: distributed spawns its workers from its event-loop thread)."""
    try:
        kids = [
            k
            for task in Path(f"/proc/{proc.pid}/task").iterdir()
            for k in (task / "children").read_text().split()
        ]
        return any(b"multiprocessing" in Path(f"/proc/{k}/cmdline").read_bytes() for k in kids)
    except OSError:
        return False
