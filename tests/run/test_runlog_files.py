"""Run-log files: one reader that validates before loading, a writer that appends segments,
survives being killed mid-flush, and never replaces what is not a run log."""

from __future__ import annotations

import errno
import json
import os
import zipfile
from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.core.errors import RunLogError
from skeleton_exudyn.run import runlog
from skeleton_exudyn.run.runlog import (
    OutputError,
    RunLogWriter,
    check_output,
    default_log_path,
    read_runlog,
    safe_name,
    writer,
)
from tests.support.logs import DT, META, row, write_log


def _contiguous(log) -> None:
    np.testing.assert_allclose(log["t"], DT * np.arange(len(log)), atol=1e-12)


# ------------------------------------------------------------------ writer: the file format


def test_closed_log_is_one_array_per_column_with_json_string_meta(tmp_path: Path) -> None:
    write_log(tmp_path / "a.npz", 120)
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:
        assert z["t"].shape == (120,) and z["pos"].shape == (120, 3)
        assert z["meta"].dtype.kind == "U" and z["meta"].shape == ()  # a JSON string
        assert json.loads(str(z["meta"]))["format"] == runlog.FORMAT
        assert json.loads(str(z["result"]))["stop_reason"] == "time_limit"
        assert not any(n.startswith("segment") for n in z.files)
    log = read_runlog(tmp_path / "a.npz")
    assert not log.incomplete and log.result["stop_reason"] == "time_limit"
    _contiguous(log)


def test_flush_appends_a_segment_instead_of_rewriting(tmp_path: Path) -> None:
    w = write_log(tmp_path / "a.npz", 1000, close=False, flush_every=100)
    sizes = []
    for _ in range(3):
        before = w.bytes_written
        for j in range(len(w), len(w) + 100):
            w.append(*row(j), 0.0, 0.0)
        sizes.append(w.bytes_written - before)
    # one segment of 100 rows + the zip directory each time, whatever the log's length
    row_bytes = 100 * np.dtype([(k, d, s) for k, (s, d) in runlog.COLUMNS.items()]).itemsize
    assert all(row_bytes < b < row_bytes + 4000 for b in sizes), sizes
    log = read_runlog(tmp_path / "a.npz")  # readable between flushes, with every flushed row
    assert log.incomplete and len(log) == 1300
    _contiguous(log)


def test_killed_mid_flush_loses_at_most_the_flush_in_progress(tmp_path: Path) -> None:
    path = tmp_path / "a.npz"
    write_log(path, 250, close=False, flush_every=50)  # segments of 50 rows: 250 flushed
    data = path.read_bytes()
    cut = tmp_path / "cut.npz"
    z = zipfile.ZipFile(path)
    last = max(z.infolist(), key=lambda i: i.header_offset)
    data_end = last.header_offset + 30 + len(last.filename) + last.compress_size
    # a kill while the last segment was being written: every cut inside it or the directory
    for end in range(
        last.header_offset + 1, len(data), max(1, (len(data) - last.header_offset) // 23)
    ):
        cut.write_bytes(data[:end])
        log = read_runlog(cut)
        whole = end >= data_end  # the segment itself was written, its directory not (all)
        assert log.incomplete and len(log) == (250 if whole else 200)
        _contiguous(log)


def test_extra_columns_starting_late_are_nan_before(tmp_path: Path) -> None:
    w = RunLogWriter(tmp_path / "x.npz", dict(META), flush_every=3, flush_seconds=1e9)
    for j in range(8):
        st, dg = row(j)
        dg.extra = {"wall_force": float(j)} if j >= 4 else {}
        w.append(st, dg, 0.0, 0.0)
    col = read_runlog(tmp_path / "x.npz")["extra_wall_force"]  # from the segments
    assert len(col) == 6 and np.isnan(col[:4]).all() and list(col[4:]) == [4.0, 5.0]


def test_format_1_logs_are_still_read(tmp_path: Path) -> None:
    n = 20
    arrays = {k: np.zeros((n,) + shape, dtype=dt) for k, (shape, dt) in runlog.COLUMNS.items()}
    arrays["t"] = DT * np.arange(n)
    meta = dict(META, format="skeleton-runlog/1")
    np.savez(
        tmp_path / "v1.npz",
        meta=np.array(json.dumps(meta)),
        result=np.array(json.dumps({"stop_reason": "finish"})),
        **arrays,
    )
    log = read_runlog(tmp_path / "v1.npz")
    assert len(log) == n and log.result["stop_reason"] == "finish" and log.dt == DT


# ------------------------------------------------------------------ reader: bad logs


def _tampered(tmp_path: Path, name: str, **changes) -> Path:
    write_log(tmp_path / "good.npz", 30)
    with np.load(tmp_path / "good.npz", allow_pickle=False) as z:
        src = {k: z[k] for k in z.files}
    for k, v in changes.items():
        src[k] = v
    p = tmp_path / f"{name}.npz"
    np.savez(p, **src)
    return p


def _meta(**changes) -> np.ndarray:
    m = dict(META, format=runlog.FORMAT, **changes)
    return np.frombuffer(json.dumps(m).encode(), dtype=np.uint8)


BAD_LOGS = [
    (
        "meta_list",
        {"meta": np.frombuffer(b"[1, 2]", dtype=np.uint8)},
        "'meta' must be a JSON object",
    ),
    ("solver_null", {"meta": _meta(solver=None)}, "meta 'solver' must be dict"),
    ("params_text", {"meta": _meta(params={"mass": "heavy"})}, "meta 'params.mass'"),
    ("timing_bad", {"meta": _meta(timing_points=[[1, 2, 3]])}, "timing_points[0]"),
    ("pos_n2", {"pos": np.zeros((30, 2))}, "'pos' has shape (30, 2), expected (30, 3)"),
    ("quat_1d", {"quat": np.zeros(30)}, "'quat' has shape (30,), expected (30, 4)"),
    ("lam_n2", {"lam": np.zeros((30, 2))}, "'lam' has shape (30, 2), expected (30, 4)"),
    ("rows_differ", {"s": np.zeros(29)}, "'s' has shape (29,), expected (30,)"),
    ("strings", {"s": np.array(["x"] * 30)}, "'s' has dtype <U1, expected numbers"),
    ("nan_t", {"t": np.where(np.arange(30) == 3, np.nan, DT * np.arange(30))}, "non-finite"),
    ("reversed_t", {"t": DT * np.arange(30)[::-1]}, "'t' is not increasing"),
    ("no_steps", {k: np.zeros((0,) + s, d) for k, (s, d) in runlog.COLUMNS.items()}, "no steps"),
]


@pytest.mark.parametrize("name, changes, words", BAD_LOGS, ids=[c[0] for c in BAD_LOGS])
def test_bad_logs_are_refused_naming_file_and_array(tmp_path, name, changes, words) -> None:
    p = _tampered(tmp_path, name, **changes)
    with pytest.raises(RunLogError) as info:
        read_runlog(p)
    assert str(p) in str(info.value) and words in str(info.value)


def test_header_claiming_4e12_rows_is_refused_before_loading(tmp_path: Path) -> None:
    src = _tampered(tmp_path, "src")
    p = tmp_path / "hdr.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(p, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "pos.npy":
                hdr = "{'descr': '<f8', 'fortran_order': False, 'shape': (4000000000000, 3), }"
                hdr = hdr.ljust(117) + "\n"
                data = b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr.encode()
            zout.writestr(item.filename, data)
    with pytest.raises(RunLogError, match=r"'pos' claims shape \(4000000000000, 3\)"):
        read_runlog(p)


def test_member_expanding_beyond_the_limit_is_refused_before_loading(tmp_path: Path) -> None:
    src = _tampered(tmp_path, "src")
    p = tmp_path / "bomb.npz"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(p, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            zout.writestr(item.filename, zin.read(item))
        zout.writestr("extra_bomb.npy", bytes(20 << 20))  # 20 MB of zeros, ~20 kB packed
    assert p.stat().st_size < 1 << 20
    with pytest.raises(RunLogError, match="GB of arrays uncompressed"):
        read_runlog(p, max_bytes=10 << 20)


@pytest.mark.parametrize("kind", ["text", "truncated", "folder", "fifo", "missing"])
def test_unusable_files_are_run_log_errors(tmp_path: Path, kind: str) -> None:
    p = tmp_path / "x.npz"
    if kind == "text":
        p.write_text("hello")
    elif kind == "truncated":
        write_log(p, 30)
        p.write_bytes(p.read_bytes()[:200])
    elif kind == "folder":
        p.mkdir()
    elif kind == "fifo":
        os.mkfifo(p)
    with pytest.raises(RunLogError, match=str(p)):
        read_runlog(p)


# ------------------------------------------------------------------ output paths


def test_safe_names_stay_in_the_folder() -> None:
    for name in ("../..", "../../etc/x", "/abs/path", "..", ".hidden", "a/b", "ok-name_1.2"):
        p = default_log_path(name, "exudyn")
        assert p.parent == Path("runs") and ".." not in p.name and not p.name.startswith(".")
    assert safe_name("ok-name_1.2") == "ok-name_1.2" and safe_name("") == "run"


def test_refuses_to_overwrite_what_is_not_a_run_log(tmp_path: Path) -> None:
    notes = tmp_path / "notes.npz"
    notes.write_text("my notes")
    with pytest.raises(OutputError, match="exists; refusing to overwrite.*--force"):
        RunLogWriter(notes, dict(META))
    assert notes.read_text() == "my notes"
    write_log(notes, 5, force=True)  # --force replaces it
    assert len(read_runlog(notes)) == 5
    with pytest.raises(OutputError, match="exists; refusing"):  # a run log too: one rule
        write_log(notes, 7)
    assert len(read_runlog(notes)) == 5
    write_log(notes, 7, force=True)
    assert len(read_runlog(notes)) == 7


def test_refuses_folders_and_fifos_even_with_force(tmp_path: Path) -> None:
    fifo = tmp_path / "f.npz"
    os.mkfifo(fifo)
    (tmp_path / "d.npz").mkdir()
    for p, words in ((fifo, "not a regular file"), (tmp_path / "d.npz", "is a folder")):
        with pytest.raises(OutputError, match=words):
            check_output(p, force=True)
    assert fifo.is_fifo()


def test_disk_full_at_close_leaves_no_tmp_and_the_rows_so_far(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "a.npz"
    w = write_log(path, 120, close=False, flush_every=50)

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path) + ".tmp")

    monkeypatch.setattr(writer.np, "savez", full)
    with pytest.raises(OSError) as info:
        w.close({"stop_reason": "time_limit"})
    assert info.value.errno == errno.ENOSPC
    assert not list(tmp_path.glob("*.tmp"))
    log = read_runlog(path)  # the segments written before the disk filled
    assert log.incomplete and len(log) == 120


def test_disk_full_at_start_leaves_nothing(tmp_path: Path, monkeypatch) -> None:
    def full(self, name, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer._ZipAppender, "add", full)
    with pytest.raises(OSError):
        RunLogWriter(tmp_path / "a.npz", dict(META))
    assert list(tmp_path.iterdir()) == []
