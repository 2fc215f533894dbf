"""Descents import without the simulator: an analytic IMU record of a sled accelerating down
a straight incline is turned back into its speed, stations and grade; bad records and
timing files are refused naming the file and row or field (exit 2, nothing written).
The ground truth from simulated descents is in tests/studies/test_descent_imu.py."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import tomllib
from scipy.spatial.transform import Rotation

from track_builder.errors import TrackSpecError
from track_builder.importers import import_descents
from track_builder.importers.descentcsv import Descent, read_descent, read_timing
from track_builder.importers.descentsmooth import smooth_descent
from track_builder.spec import load_spec

G = 9.81
GRADE = math.radians(6.0)  # nose down
ACCEL = 0.4  # m/s^2 along the track
V0 = 10.0
RATE = 200.0
S_START = 2.0  # station where the sled starts moving


def straight_record(path: Path, duration: float = 12.0, rest: float = 2.0) -> dict:
    """Write an exact IMU CSV of the straight descent; returns its truth (v, s of t)."""
    dt = 1.0 / RATE
    t = np.arange(-rest, duration, dt)
    rot = Rotation.from_euler("ZYX", [0.3, GRADE, 0.0])  # heading 0.3 rad
    f_rest = rot.inv().apply([0.0, 0.0, G])
    ex = rot.apply([1.0, 0.0, 0.0])
    f_move = rot.inv().apply(ACCEL * ex + np.array([0.0, 0.0, G]))
    acc = np.where((t < 0)[:, None], f_rest, f_move)
    gyro = np.zeros_like(acc)
    with path.open("w") as fh:
        fh.write("time,ax,ay,az,gx,gy,gz,extra\n")
        for row in zip(t, *acc.T, *gyro.T, strict=True):
            fh.write(",".join(f"{v:.6f}" for v in row) + ",x\n")
    return {
        "v": lambda tt: V0 + ACCEL * tt,
        "s": lambda tt: S_START + math.cos(GRADE) * (V0 * tt + 0.5 * ACCEL * tt * tt),
    }


def timing_csv(path: Path, names: list[str], truth: dict, times=(0.5, 4.0, 8.0, 11.5)) -> Path:
    with path.open("w") as fh:
        fh.write("descent,point,station,time,speed\n")
        for nm in names:
            for k, tm in enumerate(times):
                sp = f"{truth['v'](tm):.2f}" if k == len(times) - 1 else ""
                fh.write(f"{nm},P{k},{truth['s'](tm):.3f},{tm:.3f},{sp}\n")
    return path


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    d = tmp_path_factory.mktemp("straight")
    truth = straight_record(d / "run1.csv")
    straight_record(d / "run2.csv")
    timing_csv(d / "timing.csv", ["run1", "run2"], truth)
    return d, truth


def test_speed_and_station_recovered(record):
    d, truth = record
    (desc,) = read_timing(d / "timing.csv", [read_descent(d / "run1.csv")])
    e = smooth_descent(desc)
    tt = e["t"]
    assert np.max(np.abs(e["v"] - truth["v"](tt))) < 0.05
    assert np.max(np.abs(e["s"] - truth["s"](tt))) < 0.1
    # uncertainty: smallest at the timing points, and it brackets the error
    assert e["s_sigma"].min() < 0.06
    assert np.all(np.abs(e["s"] - truth["s"](tt)) < 4 * e["s_sigma"] + 0.02)
    # the line under the sled falls at the grade (the sled's reference point 0.125 m up)
    ln = e["line"]
    drop = -(ln[-1, 2] - ln[0, 2]) / np.hypot(*(ln[-1, :2] - ln[0, :2]))
    assert drop == pytest.approx(math.tan(GRADE), rel=1e-3)
    assert np.max(np.abs(e["u"])) < 1e-6  # no tilt across: on the floor


def test_import_writes_spec_and_estimates(record, tmp_path):
    d, truth = record
    top = 100.0
    length = truth["s"](11.5) - truth["s"](0.5)
    rep = import_descents(
        [d / "run1.csv", d / "run2.csv"],
        tmp_path / "t.toml",
        timing=d / "timing.csv",
        start_elevation=top,
        finish_elevation=top - math.tan(GRADE) * length,
        length=length,
    )
    spec = load_spec(tmp_path / "t.toml")
    assert [g.kind for g in spec.segments] == ["straight"]
    src = tomllib.loads((tmp_path / "t.toml").read_text())["source"]
    assert src["kind"] == "descents" and src["estimates"] == "t_estimates.csv"
    assert "not the method's own error" in src["sigma_covers"]
    assert src["files"] == ["run1.csv", "run2.csv"]
    assert (tmp_path / "t_estimates.csv").is_file()
    assert rep["descents"] == 2 and rep["plan_residual_rms"] < 0.01
    assert [n for n, _ in spec.timing] == ["P0", "P1", "P2", "P3"]
    est = np.genfromtxt(tmp_path / "t_estimates.csv", delimiter=",", names=True)
    s = est["station"]
    # the speed along the stations: v^2 = v0^2 + 2 a (s - s0) / cos(grade)
    v_true = np.sqrt(V0**2 + 2 * ACCEL * (s - S_START) / math.cos(GRADE))
    assert np.max(np.abs(est["speed"] - v_true)) < 0.05
    z_true = top - math.tan(GRADE) * (s - truth["s"](0.5))
    assert np.max(np.abs(est["z"] - z_true)) < 0.02


def test_known_length_must_match_the_stations(record, tmp_path):
    d, _ = record
    with pytest.raises(TrackSpecError, match="timing.csv.*--length"):
        import_descents([d / "run1.csv"], tmp_path / "t.toml", timing=d / "timing.csv", length=5)
    assert not list(tmp_path.iterdir())


def _bad(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    return p


REST = "".join(f"{-1.0 + k * 0.01:.2f},0,0,9.81,0,0,0\n" for k in range(100))


@pytest.mark.parametrize(
    "text, field",
    [
        ("time,ax,ay,az,gx,gy\n0,0,0,9.81,0,0\n", "(header)"),
        ("time,ax,ay,az,gx,gy,gz\n" + REST + "0.00,0,0,abc,0,0,0\n", "row 102.az"),
        ("time,ax,ay,az,gx,gy,gz\n" + REST + "0.00,0,0,nan,0,0,0\n", "row 102.az"),
        ("time,ax,ay,az,gx,gy,gz\n" + REST + "-0.5,0,0,9.81,0,0,0\n", "row 102.time"),
        ("time,ax,ay,az,gx,gy,gz\n" + REST + "0.5,0,0,9.81,0,0,0\n", "row 102.time"),
        (
            "time,ax,ay,az,gx,gy,gz\n"
            + "".join(f"{k * 0.02:.2f},0,0,9.81,0,0,0\n" for k in range(99)),
            "time",
        ),
        (
            "time,ax,ay,az,gx,gy,gz\n"
            + REST.replace("-0.50,0,0,9.81", "-0.50,0,0,12.5")
            + "0.00,0,0,9.81,0,0,0\n0.01,0,0,9.81,0,0,0\n",
            "row 52.ax",
        ),
        (
            "time,ax,ay,az,gx,gy,gz\n" + REST + "0.00,0,0,9.81,0,0,0\n" + "0.01,0,0,9.81,0,0,0\n",
            None,
        ),
    ],
    ids=["header", "number", "nan", "order", "gap", "rate", "not-at-rest", "good"],
)
def test_bad_descent_refused_naming_row(tmp_path, text, field):
    p = _bad(tmp_path, text)
    if field is None:
        assert read_descent(p).t[-1] == pytest.approx(0.01)
        return
    with pytest.raises(TrackSpecError) as e:
        read_descent(p)
    assert e.value.file == "bad.csv" and e.value.field == field, str(e.value)


@pytest.mark.parametrize(
    "rows, field",
    [
        (",P0,1,1,\n", "row 2.descent"),
        ("run1,P0,1,x,\n", "row 2.time"),
        ("run1,P0,1,99,\n", "row 2.time"),
        ("run1,P0,1,1,\nrun1,P1,2,2,\nrun2,P0,3,1,\n", "row 4.station"),
        ("run1,P0,1,1,\nrun1,P0,1,2,\n", "row 3.point"),
        ("run1,P0,1,1,\nrun1,P1,2,2,200\n", "row 3.speed"),
        ("run1,P0,5,1,\nrun1,P1,2,2,\n", "station"),
        ("run1,P0,1,1,\n", "descent"),
    ],
    ids=["no-descent", "number", "late", "station", "twice", "speed", "order", "too-few"],
)
def test_bad_timing_refused_naming_row(record, tmp_path, rows, field):
    d, _ = record
    p = tmp_path / "timing.csv"
    p.write_text("descent,point,station,time,speed\n" + rows)
    descents = [read_descent(d / "run1.csv"), read_descent(d / "run2.csv")]
    with pytest.raises(TrackSpecError) as e:
        read_timing(p, descents[:1] if field == "descent" else descents)
    assert e.value.file == "timing.csv" and e.value.field == field, str(e.value)


def test_cli_bad_record_exit_2_nothing_written(record, tmp_path):
    d, _ = record
    bad = _bad(tmp_path, "time,ax,ay,az,gx,gy,gz\n" + REST + "0.00,0,0,abc,0,0,0\n")
    out = tmp_path / "out" / "t.toml"
    cmd = [sys.executable, "-m", "skeleton_exudyn.cli", "track", "import", "descents"]
    r = subprocess.run(
        [*cmd, str(bad), "--timing", str(d / "timing.csv"), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    assert "bad.csv" in r.stderr and "row 102.az" in r.stderr
    assert "Traceback" not in r.stderr
    assert not out.parent.exists() or not list(out.parent.iterdir())
    r = subprocess.run(
        [*cmd, str(d / "run1.csv"), "--out", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "--timing" in r.stderr


def circle_descent(offset: np.ndarray, turns: float = 1.5) -> tuple[Descent, float, float]:
    """An exact IMU record (100 rows/s) of a sled upright on a level circle (radius R m, speed
    V m/s, turning left; the lateral runner force holds it on the circle), its
    accelerometer reading ``offset`` (sled frame, m/s^2) too; timing every 1/8 turn.
    Returns the descent, R and V."""
    r, v, dt = 30.0, 10.0, 0.01
    duration = turns * 2 * math.pi * r / v
    t = np.arange(-2.0, duration, dt)
    moving = t >= 0
    f = np.where(moving[:, None], [0.0, v * v / r, G], [0.0, 0.0, G]) + offset
    gyro = np.where(moving[:, None], [0.0, 0.0, v / r], [0.0, 0.0, 0.0])
    tm = np.arange(0.25, duration - 0.1, 2 * math.pi * r / v / 8)
    marks = tuple((f"P{k}", float(v * x), float(x)) for k, x in enumerate(tm))
    return Descent("c.csv", "c", t, f, gyro, "", marks), r, v


def test_accelerometer_offset_seen_as_the_sled_turns():
    from track_builder.importers.descentsmooth import attitude

    offset = np.array([0.15, -0.2, 0.1])  # ~2 % g: read as a 1.2 / 0.9 degree tilt at rest
    d, r, v = circle_descent(offset)
    rot, _ = attitude(d)
    # the levelled start attitude's error (world frame): the offset read as tilt at rest
    true_tilt = rot[0].as_rotvec()[:2]
    assert np.degrees(np.abs(true_tilt)).min() > 0.8
    e = smooth_descent(d)
    # the no-slip bounds see the tilt error and the offsets as the heading turns
    assert np.degrees(np.abs(e["tilt_error"] - true_tilt)).max() < 0.05
    assert np.allclose(e["accel_offset"], offset, atol=0.01)
    # the path stays level (uncorrected, a 1.2 degree tilt would move it 0.6 m up and down)
    z = e["path"][:, 2]
    assert np.ptp(z) < 0.05
    # a circle of the radius (least-squares fit: x^2 + y^2 = 2 a x + 2 b y + c) and speed
    x, y = e["path"][:, 0], e["path"][:, 1]
    a, b, c = np.linalg.lstsq(np.column_stack([2 * x, 2 * y, np.ones_like(x)]), x * x + y * y)[0]
    assert math.sqrt(c + a * a + b * b) == pytest.approx(r, abs=0.1)
    assert np.allclose(e["v"], v, atol=0.05)


def test_import_reads_only_its_inputs(record, tmp_path, monkeypatch):
    """The reconstruction never sees a truth: every file it opens is one of its inputs or
    its own output, and the shipped tracks cannot be found while it runs."""
    import builtins
    import io
    import os

    import track_builder.track as track_mod

    d, _ = record
    opened: list[Path] = []
    real_open, real_io_open, real_os_open = builtins.open, io.open, os.open

    def spy(real):
        def wrapped(file, *a, **k):
            if isinstance(file, (str, Path)):
                opened.append(Path(file).resolve())
            return real(file, *a, **k)

        return wrapped

    def no_tracks(*_a, **_k):
        raise AssertionError("the import looked up a shipped track")

    monkeypatch.setattr(builtins, "open", spy(real_open))
    monkeypatch.setattr(io, "open", spy(real_io_open))
    monkeypatch.setattr(os, "open", spy(real_os_open))
    monkeypatch.setattr(track_mod, "resolve_track_path", no_tracks)
    import_descents([d / "run1.csv", d / "run2.csv"], tmp_path / "t.toml", timing=d / "timing.csv")
    allowed = {d.resolve(), tmp_path.resolve()}
    outside = [p for p in opened if not any(p.is_relative_to(a) for a in allowed)]
    assert (d / "run1.csv").resolve() in opened and (d / "timing.csv").resolve() in opened
    assert not [p for p in outside if p.suffix in (".csv", ".toml", ".npz")], outside
