"""OS errors, bad values and MemoryError become one line naming the path and exit code 2."""

from __future__ import annotations

import errno
import json
import os

import pytest

from skeleton_exudyn.cli.errors import error_message, run_command
from skeleton_exudyn.cli.main import main


def _raiser(exc: BaseException):
    def handler(args) -> int:
        raise exc

    return handler


class _Args:
    json = True


@pytest.mark.parametrize(
    "exc, words",
    [
        (OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/data/run.npz"), "no space left"),
        (PermissionError(errno.EACCES, "Permission denied", "/x/scene.toml"), "permission"),
        (OSError(errno.EROFS, "Read-only file system", "/ro/run.npz"), "read-only"),
        (IsADirectoryError(errno.EISDIR, "Is a directory", "/x/dir.toml"), "is a directory"),
        (MemoryError(), "out of memory"),
        (ValueError("bad value"), "bad value"),
    ],
)
def test_expected_errors_are_one_line_and_exit_2(exc, words, capsys) -> None:
    assert run_command(_raiser(exc), _Args()) == 2
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and err.startswith("skeleton: error: ")
    assert words in err
    if getattr(exc, "filename", None):
        assert exc.filename in err
    assert json.loads(out)["error"] in err


def test_interrupt_is_130(capsys) -> None:
    assert run_command(_raiser(KeyboardInterrupt()), _Args()) == 130


def test_a_bug_keeps_its_traceback() -> None:
    assert error_message(ZeroDivisionError()) is None
    with pytest.raises(ZeroDivisionError):
        run_command(_raiser(ZeroDivisionError()), _Args())


def test_directory_as_scene(tmp_path, capsys) -> None:
    d = tmp_path / "dir.toml"
    d.mkdir()
    assert main(["run", str(d)]) == 2
    assert str(d) in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["params", "--json"], ["runs"], ["params"]])
def test_output_whose_reader_went_away_is_one_line_and_exit_2(argv, tmp_path) -> None:
    import subprocess
    import sys

    read_end, write_end = os.pipe()
    os.close(read_end)  # the reader is gone before the command writes
    env = dict(os.environ, SKELETON_DATA=str(tmp_path))
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "skeleton_exudyn.cli", *argv],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            timeout=120,
        )
    finally:
        os.close(write_end)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "skeleton: error: <stdout>: closed by its reader, output cut short"
    ]


def test_an_error_line_starts_after_an_open_progress_bar(capsys) -> None:
    import io

    from tqdm import tqdm

    from skeleton_exudyn.cli.errors import run_command

    err = io.StringIO()

    def command(args):
        bar = tqdm(total=None, desc="read x.las", unit=" pts", file=err)
        bar.update(3)
        raise ValueError("x.las: field '(file)': expected a LAS file")

    class Args:
        json = False

    assert run_command(command, Args()) == 2
    assert err.getvalue().endswith("\n")  # the bar's line was ended before the message
    assert capsys.readouterr().err.startswith("skeleton: error: x.las")


def _raise_from(filename: str, exc: OSError) -> OSError:
    """The error as raised by code whose source file is ``filename``."""
    code = compile("def write():\n    raise exc\n", filename, "exec")
    scope: dict = {"exc": exc}
    exec(code, scope)
    try:
        scope["write"]()
    except OSError as e:
        return e
    raise AssertionError("not raised")


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EFBIG])
def test_a_full_disk_under_the_kernel_cache_names_the_cache(code, monkeypatch) -> None:
    # numba's cache writer raises without a file name; the message names the cache's folder
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/some/cache/numba/abc")
    e = _raise_from("/venv/site-packages/numba/core/caching.py", OSError(code, "x"))
    msg = error_message(e)
    assert msg.startswith("/some/cache/numba/abc (the compiled-kernel cache")
    assert ("no space left" if code == errno.ENOSPC else "file too large") in msg
    # the same error from elsewhere names no folder it cannot know
    other = _raise_from("/venv/site-packages/other/io.py", OSError(code, "x"))
    assert "kernel cache" not in error_message(other)
