"""Run logs never replace what is not theirs: exclusive temporaries, the one --force rule,
new default names, one writer per path, logs the history points to; and the meta contract
(``json.loads(str(np.load(path)["meta"]))``) with the older formats still read."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest

from skeleton_exudyn.core.errors import RunLogError
from skeleton_exudyn.run import runlog
from skeleton_exudyn.run.history import history_entry, record_run
from skeleton_exudyn.run.runlog import RunLogWriter, default_log_path, read_runlog, writer
from tests.support.logs import META, row, write_log
from track_builder.files import OutputError, OutputExistsError


def test_a_link_at_the_old_temporary_name_is_not_written_through(tmp_path: Path) -> None:
    """Issue example: ``ln -s v/imp.txt o/r.npz.tmp`` turned v/imp.txt into a zip."""
    (tmp_path / "v").mkdir()
    (tmp_path / "o").mkdir()
    imp = tmp_path / "v" / "imp.txt"
    imp.write_text("important")
    os.symlink(imp, tmp_path / "o" / "r.npz.tmp")
    write_log(tmp_path / "o" / "r.npz", 30)
    assert imp.read_text() == "important"
    assert len(read_runlog(tmp_path / "o" / "r.npz")) == 30
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["r.npz", "r.npz.tmp"]


def test_a_255_byte_out_name_is_written(tmp_path: Path) -> None:
    path = tmp_path / ("r" * 251 + ".npz")
    write_log(path, 20)
    assert len(read_runlog(path)) == 20
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_a_second_writer_of_one_path_is_refused(tmp_path: Path) -> None:
    """Issue example: two runs with one --out both exited 0 and one log was lost."""
    path = tmp_path / "r.npz"
    first = write_log(path, 10, close=False)
    with pytest.raises(OutputExistsError, match="r.npz: exists"):
        RunLogWriter(path, dict(META))
    with pytest.raises(OutputError, match="another run is writing this log"):
        RunLogWriter(path, dict(META), force=True)
    first.append(*row(10), 0.0, 0.0)
    first.close({"stop_reason": "time_limit"})
    assert len(read_runlog(path)) == 11
    write_log(path, 5, force=True)  # once it is closed, --force may replace it
    assert len(read_runlog(path)) == 5


def test_default_names_are_new_for_every_run(tmp_path: Path) -> None:
    base = default_log_path("straight incline", "exudyn", tmp_path)
    assert base.name.startswith("straight_incline_exudyn_") and base.suffix == ".npz"
    paths = [write_log(base, 5 + j, unique=True).path for j in range(3)]
    assert [p.name for p in paths] == [base.name, f"{base.stem}-2.npz", f"{base.stem}-3.npz"]
    assert [len(read_runlog(p)) for p in paths] == [5, 6, 7]


def test_a_log_the_history_points_to_is_never_replaced(tmp_path: Path) -> None:
    """Issue example: the personal best's log was replaced by a slower run."""
    path = tmp_path / "best.npz"
    w = write_log(path, 12)
    result = {"finished": True, "sim_time": 50.0, "stop_reason": "finish", "log": str(path)}
    record_run(history_entry(result, w.meta, "autopilot"))
    for force in (False, True):
        with pytest.raises(OutputError, match="run history points to this log"):
            write_log(path, 3, force=force)
    assert len(read_runlog(path)) == 12


def test_a_full_disk_mid_run_names_the_log(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "r.npz"
    w = write_log(path, 60, close=False, flush_every=1000)

    def full(self, name, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(writer._ZipAppender, "add", full)
    with pytest.raises(OSError) as info:
        w.flush()
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(path)


def test_meta_and_result_load_as_json_strings_without_pickle(tmp_path: Path) -> None:
    path = tmp_path / "r.npz"
    write_log(path, 20)
    z = np.load(path)  # allow_pickle is False by default
    meta, result = json.loads(str(z["meta"])), json.loads(str(z["result"]))
    assert meta["format"] == runlog.FORMAT == "skeleton-runlog/3"
    assert result["stop_reason"] == "time_limit"
    cut = tmp_path / "cut.npz"
    write_log(cut, 120, close=False)  # the segmented file of a run still going
    assert json.loads(str(np.load(cut)["meta"]))["format"] == runlog.FORMAT


def _rewrite(src: Path, dst: Path, fmt: str, as_bytes: bool) -> None:
    with np.load(src) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["format"] = fmt
    result = str(arrays.pop("result"))
    if as_bytes:  # format 2: UTF-8 bytes in a uint8 array
        enc = {
            k: np.frombuffer(v.encode(), dtype=np.uint8)
            for k, v in (("meta", json.dumps(meta)), ("result", result))
        }
    else:
        enc = {"meta": np.array(json.dumps(meta)), "result": np.array(result)}
    np.savez(dst, **enc, **arrays)


def test_older_logs_are_read_and_a_newer_format_is_named(tmp_path: Path) -> None:
    write_log(tmp_path / "new.npz", 25)
    _rewrite(tmp_path / "new.npz", tmp_path / "v2.npz", "skeleton-runlog/2", as_bytes=True)
    old = read_runlog(tmp_path / "v2.npz")
    assert len(old) == 25 and old.result["stop_reason"] == "time_limit"
    np.testing.assert_array_equal(old["pos"], read_runlog(tmp_path / "new.npz")["pos"])
    _rewrite(tmp_path / "new.npz", tmp_path / "v9.npz", "skeleton-runlog/9", as_bytes=False)
    with pytest.raises(RunLogError, match="skeleton-runlog/9, written by a newer version"):
        read_runlog(tmp_path / "v9.npz")
    _rewrite(tmp_path / "new.npz", tmp_path / "odd.npz", "something-else", as_bytes=False)
    with pytest.raises(RunLogError, match="unknown run-log format 'something-else'"):
        read_runlog(tmp_path / "odd.npz")


def test_a_fifo_or_device_as_log_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "f.npz"
    os.mkfifo(fifo)
    for p in (fifo, Path("/dev/zero")):
        with pytest.raises(RunLogError, match="not a regular file"):
            read_runlog(p)


def test_the_plain_default_name_links_to_the_newest_log(tmp_path: Path) -> None:
    latest = runlog.latest_log_path("s", "exudyn", tmp_path)
    base = default_log_path("s", "exudyn", tmp_path)
    first = write_log(base, 5, unique=True, latest=latest).path
    second = write_log(base, 6, unique=True, latest=latest).path
    assert latest.is_symlink() and os.readlink(latest) == second.name
    assert len(read_runlog(latest)) == 6 and len(read_runlog(first)) == 5
    latest.unlink()
    latest.write_text("a file of the user's")  # not a link: left alone
    write_log(base, 7, unique=True, latest=latest)
    assert latest.read_text() == "a file of the user's"


@pytest.mark.parametrize(
    ("key", "value", "words"),
    [
        ("result", [], "'result' must be a JSON object, got list"),
        ("result", {"stop_reason": 5}, "result 'stop_reason' must be str, got int"),
        ("result", {"splits": {"C1 in": "x"}}, "result 'splits.C1 in' must be a number"),
        ("result", {"finished": 1}, "result 'finished' must be bool, got int"),
        ("meta", {"format": runlog.FORMAT, "params": []}, "meta 'params' must be dict"),
        ("meta", [1], "'meta' must be a JSON object, got list"),
    ],
)
def test_malformed_meta_or_result_names_the_field(tmp_path: Path, key, value, words) -> None:
    write_log(tmp_path / "a.npz", 10)
    with np.load(tmp_path / "a.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays[key] = np.array(json.dumps(value))
    np.savez(tmp_path / "b.npz", **arrays)
    with pytest.raises(RunLogError, match=words):
        read_runlog(tmp_path / "b.npz")
