"""Stop signals at the ends of the ``skeleton`` process (:mod:`skeleton_exudyn.cli.startup`):
while the command line loads and after the command, one line and exit code 130."""

from __future__ import annotations

import importlib
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from skeleton_exudyn.cli import startup

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP])
def test_a_signal_while_the_command_line_loads_is_one_line_and_130(sig: int) -> None:
    # the guard is what the process runs under until the command line is loaded: a signal
    # sent then (here: by the process itself, right after the guard) ends it at once
    code = (
        "import os, signal\n"
        "from skeleton_exudyn.cli import startup\n"
        "startup.guard()\n"
        f"os.kill(os.getpid(), {int(sig)})\n"
        "import time; time.sleep(30)\n"
        "print('not reached')\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 130
    assert proc.stdout == ""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert lines == [f"skeleton: interrupted ({signal.Signals(sig).name})"]


def test_the_command_runs_with_python_s_own_ctrl_c_and_the_exit_is_guarded(monkeypatch) -> None:
    seen = {}

    def command(argv):
        seen["sigint"] = signal.getsignal(signal.SIGINT)
        seen["argv"] = argv
        return 0

    monkeypatch.setattr(importlib.import_module("skeleton_exudyn.cli.main"), "main", command)
    before = {s: signal.getsignal(s) for s in startup._GUARDED}
    try:
        assert startup.run(["x"]) == 0
        after = {s: signal.getsignal(s) for s in startup._GUARDED}
    finally:
        for s, h in before.items():
            signal.signal(s, h)
    assert seen == {"sigint": signal.default_int_handler, "argv": ["x"]}
    assert set(after.values()) == {startup._stop_now}


def test_a_signal_inside_a_compiled_module_s_import_is_an_interruption(capsys) -> None:
    from skeleton_exudyn.cli.errors import EXIT_INTERRUPTED, run_command
    from skeleton_exudyn.core.signals import Interrupted

    def command(args):
        try:
            raise Interrupted(signal.SIGTERM)
        except Interrupted as e:  # what CPython makes of it inside an extension's init
            raise ImportError("initialization failed") from e

    assert run_command(command, None) == EXIT_INTERRUPTED
    assert capsys.readouterr().err == "skeleton: interrupted (SIGTERM)\n"


def _handler_after_package_import(argv0: str, orig: list[str] | None) -> str:
    """Which SIGTERM handler a fresh process has right after ``import skeleton_exudyn``,
    with ``sys.argv[0]`` (and ``sys.orig_argv``) as the interpreter sets them."""
    code = (
        "import signal, sys\n"
        f"sys.argv[0] = {argv0!r}\n"
        + (f"sys.orig_argv = {orig!r}\n" if orig is not None else "")
        + "import skeleton_exudyn\n"
        "assert 'numba' not in sys.modules\n"
        "h = signal.getsignal(signal.SIGTERM)\n"
        "print(getattr(h, '__name__', h))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.strip()


def test_the_command_is_guarded_from_the_package_s_first_line() -> None:
    # `python -m skeleton_exudyn.cli` (argv[0] is "-m" while Python locates the module) and
    # the console script: guarded before the package's jit-cache set-up and every import
    exe = sys.executable
    assert _handler_after_package_import("-m", [exe, "-m", "skeleton_exudyn.cli"]) == "_stop_now"
    assert _handler_after_package_import(
        "-m", [exe, "-X", "utf8", "-m", "skeleton_exudyn.cli"]
    ) == ("_stop_now")
    assert _handler_after_package_import("/venv/bin/skeleton", None) == "_stop_now"


def test_a_program_importing_the_package_keeps_its_own_signals() -> None:
    exe = sys.executable
    dfl = str(int(signal.SIG_DFL))
    assert _handler_after_package_import("-m", [exe, "-m", "other.tool"]) in (
        "Handlers.SIG_DFL",
        dfl,
    )
    assert _handler_after_package_import("train.py", None) in ("Handlers.SIG_DFL", dfl)
    assert _handler_after_package_import("/usr/bin/skeleton-viewer", None) in (
        "Handlers.SIG_DFL",
        dfl,
    )
