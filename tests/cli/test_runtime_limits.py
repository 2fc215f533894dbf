"""Unbounded resources refused before they are taken: a sweep's run count (counted before any
run is built), the solver step and the steps of a run, and a scheduler address that is
refused, silent or not Dask (one line naming the address, exit 2, nothing written)."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import pytest

from skeleton_exudyn.cli.main import main
from skeleton_exudyn.run import dask_probe
from skeleton_exudyn.run.dask_probe import SchedulerError, check_scheduler

SCENE = '[scene]\nname = "lim"\ntrack = "straight_incline"\nduration = 0.05\n'


def _sweep(tmp: Path, body: str, sweep_extra: str = "") -> Path:
    (tmp / "base.toml").write_text(SCENE)
    p = tmp / "big.toml"
    p.write_text(f'[sweep]\nscene = "base.toml"\n{sweep_extra}[axes]\n{body}')
    return p


def _err(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err


GRID3 = "".join(
    f'"{f}" = {{ start = 0.001, stop = 0.01, num = 1000 }}\n'
    for f in ("sled.mu_rear", "sled.mu_front", "sled.cd")
)


def test_a_billion_run_grid_is_refused_before_it_is_built(tmp_path: Path, capsys) -> None:
    t0 = time.perf_counter()
    code = main(["sweep", str(_sweep(tmp_path, GRID3)), "--out", str(tmp_path / "o")])
    assert code == 2
    err = _err(capsys)
    assert "big.toml" in err and "'axes'" in err and "1000000000 combinations" in err
    assert "max_runs" in err
    assert time.perf_counter() - t0 < 10  # nothing of the 10^9 runs was built
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "extra, body, field",
    [
        ("", '"sled.mu_rear" = { start = 0.001, stop = 0.01, num = 10000000000 }\n', "num"),
        (
            'mode = "random"\nsamples = 20000\n',
            '"sled.mu_rear" = { dist = "uniform", low = 0.001, high = 0.01 }\n',
            "sweep.samples",
        ),
        ("max_runs = 0\n", '"sled.mu_rear" = [0.01]\n', "sweep.max_runs"),
    ],
)
def test_other_oversized_sweeps(tmp_path: Path, capsys, extra: str, body: str, field: str) -> None:
    assert main(["sweep", str(_sweep(tmp_path, body, extra)), "--out", str(tmp_path / "o")]) == 2
    err = _err(capsys)
    assert "big.toml" in err and field in err


def test_max_runs_overrides_the_cap(tmp_path: Path) -> None:
    from skeleton_exudyn.studies.sweep_file import SweepError, load_sweep

    body = '"sled.mu_rear" = { start = 0.001, stop = 0.01, num = 3 }\n'
    body += '"start.speed" = { start = 5.0, stop = 6.0, num = 4 }\n'
    with pytest.raises(SweepError, match="at most 10 runs"):
        load_sweep(_sweep(tmp_path, body, "max_runs = 10\n"))
    assert len(load_sweep(_sweep(tmp_path, body, "max_runs = 12\n")).axes) == 2


@pytest.mark.parametrize(
    "argv, field, what",
    [
        (["--dt", "1e-9"], "'solver.dt'", "at least 0.0001 s"),
        (["--duration", "1e6"], "'scene.duration'", "steps per run"),
        (["--dt", "0.0001", "--duration", "300"], "'solver.dt'", "3e+06 steps"),
    ],
)
def test_step_bounds(tmp_path: Path, capsys, argv: list[str], field: str, what: str) -> None:
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE)
    assert main(["run", str(scene), *argv, "--out", str(tmp_path / "r.npz")]) == 2
    err = _err(capsys)
    assert str(scene) in err and field in err and what in err
    assert not (tmp_path / "r.npz").exists()


def test_step_bound_in_the_scene_file(tmp_path: Path, capsys) -> None:
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.replace("0.05", "50000.0") + "[solver]\ndt = 0.01\n")
    assert main(["run", str(scene), "--out", str(tmp_path / "r.npz")]) == 2
    assert "'scene.duration'" in _err(capsys)


# --- the scheduler address ------------------------------------------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def listener():
    """A listening socket that never answers (a stopped scheduler)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    yield s
    s.close()


def test_refused_connection_is_one_line_and_writes_nothing(tmp_path: Path, capsys) -> None:
    addr = f"tcp://127.0.0.1:{_free_port()}"
    sweep = _sweep(tmp_path, '"sled.mu_rear" = [0.01, 0.02]\n')
    t0 = time.perf_counter()
    code = main(["sweep", str(sweep), "--scheduler", addr, "--out", str(tmp_path / "o")])
    assert code == 2 and time.perf_counter() - t0 < 10
    err = _err(capsys)
    assert addr in err and "connection refused" in err
    assert not (tmp_path / "o").exists()


def test_silent_socket_times_out(tmp_path: Path, capsys, listener, monkeypatch) -> None:
    monkeypatch.setattr(dask_probe, "ANSWER_TIMEOUT", 1.0)
    addr = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    sweep = _sweep(tmp_path, '"sled.mu_rear" = [0.01, 0.02]\n', f'scheduler = "{addr}"\n')
    t0 = time.perf_counter()
    assert main(["sweep", str(sweep), "--out", str(tmp_path / "o")]) == 2
    assert time.perf_counter() - t0 < 8
    err = _err(capsys)
    assert addr in err and "no answer within 1 s" in err
    assert not (tmp_path / "o").exists()


def test_a_service_that_is_not_dask(listener) -> None:
    def serve() -> None:
        conn, _ = listener.accept()
        conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")
        time.sleep(0.5)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    addr = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
    with pytest.raises(SchedulerError, match="not a Dask scheduler") as e:
        check_scheduler(addr, 2.0, 2.0)
    assert addr in str(e.value) and "memory" not in str(e.value)


def test_a_real_scheduler_passes() -> None:
    import asyncio

    from distributed import Scheduler

    async def probe() -> None:
        async with Scheduler(port=0, dashboard_address=None) as sch:
            loop = asyncio.get_running_loop()
            await loop.run_in_executor(None, check_scheduler, sch.address, 5.0, 5.0)

    asyncio.run(probe())


@pytest.mark.parametrize("addr", ["tcp://:8786", "tcp://host:port"])
def test_malformed_address(addr: str) -> None:
    with pytest.raises(SchedulerError, match="not a scheduler address"):
        check_scheduler(addr)
