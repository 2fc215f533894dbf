"""The one reader and the one writer of files (track_builder.files): what they refuse, that
a temporary file is never opened through a link or on an existing name, all or nothing."""

from __future__ import annotations

import errno
import os
import threading
import time
from pathlib import Path

import pytest

from track_builder import files
from track_builder.files import (
    InputFileError,
    OutputError,
    OutputExistsError,
    Staging,
    check_target,
    read_input_text,
    read_json,
    read_toml,
    temp_name,
    write_atomic,
)


def _fixed_token(monkeypatch, token: str = "deadbeef") -> None:
    monkeypatch.setattr(files.secrets, "token_hex", lambda n: token)


# ------------------------------------------------------------------------------ writing


def test_a_link_at_the_temporary_name_is_never_followed(tmp_path: Path, monkeypatch) -> None:
    outside = tmp_path / "v" / "imp.txt"
    outside.parent.mkdir()
    outside.write_text("important")
    out = tmp_path / "o"
    out.mkdir()
    target = out / "r.npz"
    tokens = iter(["deadbeef", "cafef00d"])
    monkeypatch.setattr(files.secrets, "token_hex", lambda n: next(tokens))
    os.symlink(outside, out / ".r.npz.deadbeef.tmp")  # planted where the temp would go
    write_atomic(target, b"new data")
    assert outside.read_text() == "important"
    assert target.read_bytes() == b"new data"
    assert os.path.islink(out / ".r.npz.deadbeef.tmp")  # left alone, not replaced
    assert not (out / ".r.npz.cafef00d.tmp").exists()


def test_an_existing_target_is_refused_without_force(tmp_path: Path) -> None:
    target = tmp_path / "scene.toml"
    target.write_text("my scene")
    with pytest.raises(OutputExistsError, match=r"scene\.toml: exists; refusing.*--force"):
        write_atomic(target, "table")
    assert target.read_text() == "my scene"
    write_atomic(target, "table", force=True)
    assert target.read_text() == "table"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


def test_a_link_as_target_is_replaced_not_followed(tmp_path: Path) -> None:
    outside = tmp_path / "outside.txt"
    outside.write_text("keep")
    link = tmp_path / "out.csv"
    os.symlink(outside, link)
    with pytest.raises(OutputExistsError):
        write_atomic(link, "x")
    write_atomic(link, "x", force=True)
    assert outside.read_text() == "keep" and not link.is_symlink() and link.read_text() == "x"


def test_folders_fifos_and_devices_are_never_replaced(tmp_path: Path) -> None:
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    for p, words in ((fifo, "not a regular file"), (tmp_path, "is a folder")):
        with pytest.raises(OutputError, match=words):
            check_target(p, force=True)
    with pytest.raises(OutputError, match="not a regular file"):
        check_target("/dev/null", force=True)


def test_a_legal_255_byte_name_is_written(tmp_path: Path) -> None:
    for name in ("a" * 251 + ".npz", "é" * 125 + "x.csv"):  # 255 bytes (2-byte letters too)
        assert len(os.fsencode(name)) == 255
        target = tmp_path / name
        tmp = temp_name(target)
        assert len(os.fsencode(tmp.name)) <= 255 and tmp.parent == tmp_path
        write_atomic(target, b"ok")
        assert target.read_bytes() == b"ok"


def test_a_name_that_appears_meanwhile_is_not_replaced(tmp_path: Path) -> None:
    target = tmp_path / "r.csv"
    with pytest.raises(OutputExistsError, match="meanwhile"):
        with files.atomic_output(target) as fh:
            fh.write(b"mine")
            target.write_text("theirs")  # a second writer got there first
    assert target.read_text() == "theirs"
    assert [p.name for p in tmp_path.iterdir()] == ["r.csv"]


def test_staging_is_all_or_nothing(tmp_path: Path) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.glb"
    with pytest.raises(RuntimeError):
        with Staging() as st:
            st.open(a).write(b"a")
            st.open(b)
            raise RuntimeError("the mesh could not be built")
    assert list(tmp_path.iterdir()) == []
    b.write_text("there")
    with pytest.raises(OutputExistsError):  # checked at open, before anything is written
        with Staging() as st:
            st.open(a).write(b"a")
            st.open(b)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.glb"]


def test_a_full_disk_names_the_target_and_leaves_no_temporary(tmp_path: Path, monkeypatch):
    target = tmp_path / "track.glb"

    def full(fh):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    with pytest.raises(OSError) as info:
        write_atomic(target, full)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert list(tmp_path.iterdir()) == []


def test_the_temporary_gets_the_usual_permissions(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        write_atomic(tmp_path / "m.stl", b"solid")
    finally:
        os.umask(old)
    assert (tmp_path / "m.stl").stat().st_mode & 0o777 == 0o644


# ------------------------------------------------------------------------------ reading


def test_a_fifo_input_is_refused_at_once(tmp_path: Path) -> None:
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)
    done: list[BaseException] = []

    def read() -> None:
        try:
            read_toml(fifo, "track spec")
        except InputFileError as e:
            done.append(e)

    th = threading.Thread(target=read, daemon=True)
    t0 = time.perf_counter()
    th.start()
    th.join(5.0)
    if th.is_alive():  # unblock the hung reader before failing
        with open(fifo, "w"):
            pass
        pytest.fail("reading a FIFO hung")
    assert time.perf_counter() - t0 < 5.0
    assert "spec.toml: field '<file>': expected a regular track spec file" in str(done[0])


def test_dev_zero_and_folders_are_refused(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="/dev/zero: field '<file>'.*FIFO, device"):
        read_input_text("/dev/zero", "scene")
    with pytest.raises(InputFileError, match="got 'a folder'"):
        read_toml(tmp_path, "scene")
    with pytest.raises(InputFileError, match="no such file"):
        read_toml(tmp_path / "absent.toml", "scene")


def test_size_cap_utf8_and_syntax(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * 2000)
    with pytest.raises(InputFileError, match="at most 1,000 bytes, got '2,000 bytes'"):
        read_toml(big, "sweep", max_bytes=1000)
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b"name = '\xff'\n")
    with pytest.raises(InputFileError, match="UTF-8 text.*position 8"):
        read_toml(bad, "scene")
    bad.write_text("[x\n")
    with pytest.raises(InputFileError, match=r"bad\.toml: field '<file>': expected valid TOML"):
        read_toml(bad, "scene")
    js = tmp_path / "a.json"
    js.write_text("[1, 2")
    with pytest.raises(InputFileError, match="valid JSON"):
        read_json(js, "sweep.json")


def test_expect_type_names_file_and_field() -> None:
    with pytest.raises(InputFileError, match=r"f\.json: field 'runs\[1\]': expected an object"):
        files.expect_type("f.json", "runs[1]", 2, dict, "an object")
    with pytest.raises(InputFileError, match="expected a number, got True"):
        files.expect_type("f.json", "n", True, (int, float), "a number")
    assert files.expect_type("f.json", "n", 3, (int, float), "a number") == 3


def test_an_error_in_a_staging_folder_names_the_output(tmp_path) -> None:
    import errno

    from track_builder.files import named_in

    out, tmp = tmp_path / "rep", tmp_path / ".rep.1234.tmp"
    e = named_in(OSError(errno.ENOSPC, "No space", str(tmp / "a.png")), out, tmp)
    assert e.filename == str(out / "a.png")
    e = named_in(OSError(errno.ENOSPC, "No space"), out, tmp)  # a library's write: no name
    assert e.filename == str(out)
    elsewhere = str(tmp_path / "other.txt")
    assert named_in(OSError(errno.EACCES, "denied", elsewhere), out, tmp).filename == elsewhere


def test_the_article_follows_the_word(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="expected an alignment CSV file, got 'a folder'"):
        read_input_text(tmp_path, "alignment CSV")
    with pytest.raises(InputFileError, match="expected a scene file, got 'a folder'"):
        read_input_text(tmp_path, "scene")


def test_made_folders_that_stay_empty_are_removed_and_others_kept(tmp_path: Path) -> None:
    files.forget_made_folders()
    (tmp_path / "old").mkdir()
    files.make_folder(tmp_path / "old" / "a" / "b")
    files.make_folder(tmp_path / "c")
    (tmp_path / "c" / "kept.txt").write_text("x")
    files.make_folder(tmp_path / "old")  # exists already: not this call's
    removed = files.remove_made_folders()
    assert removed == [tmp_path / "old" / "a" / "b", tmp_path / "old" / "a"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c", "old"]
    assert list((tmp_path / "old").iterdir()) == []
    assert files.remove_made_folders() == []  # forgotten once removed


def test_a_finished_command_s_folders_are_forgotten(tmp_path: Path) -> None:
    files.forget_made_folders()
    files.make_folder(tmp_path / "out")
    files.forget_made_folders()
    assert files.remove_made_folders() == []
    assert (tmp_path / "out").is_dir()


def test_make_folder_over_a_file_is_an_os_error(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("x")
    files.forget_made_folders()
    with pytest.raises(FileExistsError):
        files.make_folder(tmp_path / "f")
    with pytest.raises(NotADirectoryError):
        files.make_folder(tmp_path / "f" / "sub")
    assert files.remove_made_folders() == []
    assert (tmp_path / "f").read_text() == "x"
