"""``skeleton play --input sensors`` headless, end to end with the sensor simulator on
127.0.0.1 (a faulty stream: NaN, missing channel, clock jump, drop-out), ``skeleton sensors
calibrate`` against a scripted calibration stream, bad device files, and live telemetry of
``skeleton run``. Streams last a few seconds at most; every wait is bounded."""

from __future__ import annotations

import json
import os
import socket
import threading
import time

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import numpy as np
import pytest

from skeleton_exudyn.cli.main import main
from skeleton_exudyn.core.sensor_profile import Fault, ForceProfile, calibration_profile
from skeleton_exudyn.core.sensors import default_mapping, read_calibration
from skeleton_exudyn.run.runlog import read_runlog
from skeleton_exudyn.ui.sensor_sim import UdpSender, stream_profile
from tests.conftest import SCENES
from tests.support.lockstep import LockstepReceiver
from tests.support.udp import JsonListener

SCENE = (SCENES / "straight_incline.toml").read_text()  # every test gives --duration

REST = (250.0, 250.0, 150.0, 150.0)
LEFT = (250.0, 400.0, 300.0, 150.0)  # steer left: D = 300 N -> 25.2 N m by default


@pytest.fixture(scope="module")
def scene():
    return SCENES / "straight_incline.toml"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Streaming:
    """The simulator in a thread, looping ``profile`` to 127.0.0.1:port until stopped."""

    def __init__(self, profile: ForceProfile, port: int, seconds: float = 120.0) -> None:
        self.stop = threading.Event()
        self.sender = UdpSender("127.0.0.1", port)
        self.thread = threading.Thread(
            target=stream_profile,
            args=(profile, [self.sender]),
            kwargs={"loop": True, "duration": seconds, "stop": self.stop.is_set},
            daemon=True,
        )

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.stop.set()
        self.thread.join(5.0)
        self.sender.close()


def faulty_profile() -> ForceProfile:
    """1.2 s loop: steer left, then NaN, steer, missing channel, steer, a drop-out of 0.5 s;
    the clock jumps by +20 s 0.25 s into each pass and back when the loop starts again."""
    t = np.array([0.0, 1.2])
    f = np.array([LEFT, LEFT])
    faults = (
        Fault("nan", 0.10, 0.15),
        Fault("missing", 0.30, 0.35),
        Fault("jump", 0.25, value=20.0),
        Fault("drop", 0.5, 1.0),
    )
    return ForceProfile(t, f, 100.0, 1.2, faults)


def test_play_with_a_faulty_sensor_stream_keeps_every_step(scene, tmp_path, capsys, monkeypatch):
    """The stream is in lockstep with the physics steps (``tests.support.lockstep``): real
    datagrams over 127.0.0.1, but on a virtual clock of one step per poll, so the faults hit
    the same steps however loaded the machine is."""
    port = free_port()
    out = tmp_path / "play.npz"
    receivers = []

    def lockstep(config):
        receivers.append(LockstepReceiver(config.host, config.port, faulty_profile(), 0.01))
        return receivers[-1]

    monkeypatch.setattr("skeleton_exudyn.ui.sensors.open_receiver", lockstep)
    code = main(
        [
            "play",
            str(scene),
            "--input",
            "sensors",
            "--sensor-udp",
            f"127.0.0.1:{port}",
            "--duration",
            "3",
            "--out",
            str(out),
            "--mute",
            "--json",
        ]
    )
    assert len(receivers) == 1 and receivers[0].polls == 300  # one poll per step
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    log = read_runlog(out)
    assert res["stop_reason"] == "time_limit"
    assert len(log["t"]) == res["steps"] + 1 == 301  # nothing lost from the run log
    ma = log["m_alpha"][1:]
    full = default_mapping().moments(LEFT)[0]
    assert np.isclose(ma, full).sum() > 20  # steered by the stream ...
    assert (ma == 0.0).sum() > 20  # ... neutral while it was bad or gone
    between = ma[(ma != 0) & ~np.isclose(ma, full)]
    assert np.all((between > 0) & (between < full))  # only the stall's fade lies between
    st = res["sensor_stream"]
    assert st["bad"] >= 1 and st["stalls"] >= 1 and st["reconnects"] >= 1
    messages = " | ".join(e["message"] for e in st["events"])
    assert "is nan" in messages and "missing channel 'knee_right'" in messages
    assert "stalled" in messages
    lat = res["input_latency_ms"]
    assert lat["n"] > 10 and 0 <= lat["median"] <= lat["p95"] <= lat["max"]
    assert res["frame_latency_ms"]["median"] >= lat["median"]
    assert log.meta["input"] == "sensors"


def test_calibrate_from_a_scripted_stream_writes_a_device_file_play_reads(scene, tmp_path, capsys):
    port = free_port()
    dev = tmp_path / "dev.json"
    prof = calibration_profile(REST, press=300.0, phase=1.0)
    with Streaming(prof, port, seconds=4.0):
        code = main(
            [
                "sensors",
                "calibrate",
                "--sensor-udp",
                f"127.0.0.1:{port}",
                "--out",
                str(dev),
                "--rest",
                "1",
                "--press",
                "1",
                "--json",
            ]
        )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    m = read_calibration(dev)
    assert np.allclose(m.rest, REST, atol=2.0)
    assert summary["measured"]["press_left_N"] == pytest.approx(600.0, abs=15)
    assert m.moments((250.0, 550.0, 450.0, 150.0))[0] == pytest.approx(100.0, abs=3)


def test_bad_device_file_is_exit_2_naming_file_and_field(scene, tmp_path, capsys):
    dev = tmp_path / "dev.json"
    dev.write_text(json.dumps({"format": "skeleton-sensor-calibration", "version": 7}))
    out = tmp_path / "never.npz"
    argv = ["play", str(scene), "--input", "sensors", "--sensor-calibration", str(dev)]
    code = main([*argv, "--duration", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and str(dev) in err and "version" in err
    assert "Traceback" not in err and not out.exists()


def test_run_sends_live_telemetry_rate_capped(scene, tmp_path, capsys):
    rx = JsonListener()
    try:
        wall = time.perf_counter()
        argv = ["run", str(scene), "--duration", "1", "--out", str(tmp_path / "run.npz")]
        code = main([*argv, "--telemetry", rx.url, "--json"])
        wall = time.perf_counter() - wall
        records = rx.records()
    finally:
        rx.close()
    assert code == 0
    res = json.loads(capsys.readouterr().out)
    tel = res["telemetry"]
    assert tel["sent"] == len(records) > 0
    assert tel["sent"] + tel["skipped"] == res["steps"]  # the start, each step but the last
    r = records[-1]
    for key in ("t", "s", "speed", "g", "load_lf", "load_rr", "m_alpha", "m_hs", "delta"):
        assert key in r
    t = np.array([x["t"] for x in records])
    assert np.all(np.diff(t) > 0) and r["speed"] > 10.0 and r["delta"] is None
    assert 0.5 < r["g"] < 1.5  # a straight incline: about cos(slope) g
    # the default cap, 60 records per wall second: the run is faster than real time
    assert tel["rate_cap_hz"] == 60.0 and tel["sent"] <= 60.0 * wall + 1


def test_telemetry_url_is_checked(scene, tmp_path, capsys):
    code = main(["run", str(scene), "--telemetry", "tcp://x:1", "--out", str(tmp_path / "r.npz")])
    assert code == 2 and "udp://HOST:PORT" in capsys.readouterr().err


def test_telemetry_rate_cap_on_a_fake_clock():
    from skeleton_exudyn.ui.telemetry_out import TelemetryOutlet

    now = [0.0]
    out = TelemetryOutlet("udp://127.0.0.1:9", rate=50.0, clock=lambda: now[0])
    built = []
    try:
        for i in range(1000):  # 1 s of offers at 1 kHz
            now[0] = i * 1e-3
            out.offer(lambda: built.append(1) or {"t": now[0]})
    finally:
        out.close()
    assert len(built) == out.sent + out.dropped and 50 <= out.sent <= 51  # 50 Hz over 1 s
    assert out.sent + out.skipped == 1000


@pytest.mark.parametrize(
    "table, field",
    [
        ('[sensors]\ncalibration = "missing.json"\n', "<file>"),
        ("[sensors]\nport = 70000\n", "sensors.port"),
        ('[sensors]\ntransport = "can"\n', "sensors.transport"),
    ],
)
def test_scene_sensors_table_is_checked_before_play(tmp_path, capsys, table, field):
    path = tmp_path / "s.toml"
    path.write_text(SCENE + table)
    out = tmp_path / "never.npz"
    assert main(["play", str(path), "--duration", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err and not out.exists()


def test_simulate_plays_a_recorded_csv_profile_into_udp(tmp_path, capsys):
    from skeleton_exudyn.ui.sensors import UdpReceiver

    prof = tmp_path / "rec.csv"
    rows = ["t,shoulder_left,shoulder_right,knee_left,knee_right,extra"]
    rows += [f"{100 + 0.01 * i:.2f},{250 + i},250,150,150,7" for i in range(30)]
    prof.write_text("\n".join(rows) + "\n")
    rx = UdpReceiver("127.0.0.1", 0)
    try:
        argv = ["sensors", "simulate", str(prof), "--udp", f"127.0.0.1:{rx.port}", "--json"]
        assert main(argv) == 0
        time.sleep(0.05)
        samples, bad = rx.poll()
    finally:
        rx.close()
    res = json.loads(capsys.readouterr().out)
    # 30 rows at the recording's own 100 Hz: every row once, one sample per 10 ms
    assert res["rate_hz"] == pytest.approx(100.0) and res["samples"] == len(samples) == 30
    assert not bad and [s.forces[0] for s in samples] == pytest.approx([250 + i for i in range(30)])
    bad_csv = tmp_path / "bad.csv"
    bad_csv.write_text("t,shoulder_left\n0,1\n")
    assert main(["sensors", "simulate", str(bad_csv), "--json"]) == 2
    assert "column shoulder_right" in capsys.readouterr().err
