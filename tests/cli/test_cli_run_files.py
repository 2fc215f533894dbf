"""skeleton run: never replaces what is not a run log, keeps default logs inside runs/, and
a full disk or a read-only folder is one line with exit code 2 and no .tmp left behind."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from skeleton_exudyn.cli.main import main
from skeleton_exudyn.run.runlog import read_runlog, writer


def _scene(tmp_path: Path, name: str = "short", extra: str = "") -> Path:
    p = tmp_path / "short.toml"
    p.write_text(
        f'[scene]\nname = "{name}"\ntrack = "straight_incline"\nduration = 0.05\n'
        "[start]\nstation = 20.0\nspeed = 11.0\n" + extra
    )
    return p


@pytest.mark.parametrize("target", ["scene", "text", "fifo", "folder"])
def test_run_refuses_to_replace(tmp_path: Path, target: str, capsys) -> None:
    scene = _scene(tmp_path)
    out = {"scene": scene, "text": tmp_path / "notes.npz"}.get(target, tmp_path / "x.npz")
    if target == "text":
        out.write_text("notes")
    elif target == "fifo":
        os.mkfifo(out)
    elif target == "folder":
        out.mkdir()
    before = out.read_text() if out.is_file() else None
    assert main(["run", str(scene), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(out) in err and "Traceback" not in err
    if before is not None:
        assert out.read_text() == before
    assert {"fifo": out.is_fifo, "folder": out.is_dir}.get(target, out.is_file)()


def test_force_replaces_a_file(tmp_path: Path) -> None:
    scene, out = _scene(tmp_path), tmp_path / "notes.npz"
    out.write_text("notes")
    assert main(["run", str(scene), "--out", str(out), "--quiet", "--force"]) == 0
    assert read_runlog(out).result["stop_reason"] == "time_limit"


def test_scene_name_cannot_leave_runs(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(_scene(tmp_path, name="../../escaped")), "--quiet"]) == 0
    log, latest = sorted((tmp_path / "runs").glob("*.npz"), key=lambda p: p.is_symlink())
    assert log.name.startswith("escaped_exudyn_") and latest.name == "escaped_exudyn.npz"
    assert os.readlink(latest) == log.name
    assert not list(tmp_path.parent.glob("escaped*")) and not list(tmp_path.glob("escaped*"))


def test_disk_full_is_one_line_exit_2_and_no_tmp(tmp_path: Path, monkeypatch, capsys) -> None:
    real_add = writer._ZipAppender.add

    def add(self, name, data):
        if name.startswith("segment"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out))
        return real_add(self, name, data)

    monkeypatch.setattr(writer._ZipAppender, "add", add)
    out = tmp_path / "full.npz"
    assert main(["run", str(_scene(tmp_path)), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines()[-1] == f"skeleton: error: {out}: no space left on the device"
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.skipif(os.geteuid() == 0, reason="root ignores file permissions")
def test_read_only_output_folder(tmp_path: Path, capsys) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["run", str(_scene(tmp_path)), "--out", str(ro / "a.npz"), "--quiet"]) == 2
        assert "permission denied" in capsys.readouterr().err
    finally:
        ro.chmod(0o700)


def test_permission_denied_on_scene_is_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    scene = _scene(tmp_path)
    real = os.open

    def denied(path, *a, **k):
        if Path(path) == scene:
            raise PermissionError(errno.EACCES, "Permission denied", str(path))
        return real(path, *a, **k)

    monkeypatch.setattr(os, "open", denied)  # root ignores chmod: simulate it
    assert main(["run", str(scene)]) == 2
    assert f"{scene}: permission denied" in capsys.readouterr().err
