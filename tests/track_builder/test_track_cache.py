"""Corrupt track-cache entries are detected when read, reported naming the entry, rebuilt and
replaced; the next load reads the replaced entry silently."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from track_builder import cache
from track_builder.track import load_track

TRACK = "straight_incline"


@pytest.fixture
def entry(tmp_path, monkeypatch) -> Path:
    monkeypatch.setenv("SKELETON_CACHE", str(tmp_path / "cache"))
    return load_track(TRACK, progress=False).cache_path


def _truncate(d: Path) -> None:
    g = d / "grid.npz"
    g.write_bytes(g.read_bytes()[: g.stat().st_size // 2])


def _bitflip(d: Path) -> None:
    g = d / "grid.npz"
    b = bytearray(g.read_bytes())
    b[len(b) // 2] ^= 0x10
    g.write_bytes(bytes(b))


def _nan_points(d: Path) -> None:
    # a bad build stored with a matching checksum: the finite check must catch it
    g = d / "grid.npz"
    with np.load(g) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["points"][3, 5, 2] = np.nan
    np.savez(g, **arrays)
    meta = json.loads((d / "meta.json").read_text())
    meta["grid_sha256"] = cache.file_sha256(g)
    (d / "meta.json").write_text(json.dumps(meta))


def _no_checksum(d: Path) -> None:
    meta = json.loads((d / "meta.json").read_text())
    del meta["grid_sha256"]
    (d / "meta.json").write_text(json.dumps(meta))


def _garbage_meta(d: Path) -> None:
    (d / "meta.json").write_bytes(b"\x00\xff garbage")


def _fifo(name: str):
    def damage(d: Path) -> None:  # a FIFO in the entry: reading it would wait forever
        (d / name).unlink()
        os.mkfifo(d / name)

    return damage


def _device_grid(d: Path) -> None:
    (d / "grid.npz").unlink()
    (d / "grid.npz").symlink_to("/dev/zero")  # would read until memory runs out


@pytest.mark.parametrize(
    "damage, words",
    [
        (_truncate, "does not match its checksum"),
        (_bitflip, "does not match its checksum"),
        (_nan_points, "non-finite"),
        (_no_checksum, "no checksum"),
        (_garbage_meta, "meta.json unreadable"),
        (_fifo("meta.json"), "FIFO"),
        (_fifo("grid.npz"), "FIFO"),
        (_device_grid, "FIFO, device"),
    ],
    ids=[
        "truncated",
        "bit-flipped",
        "nan-points",
        "no-checksum",
        "garbage-meta",
        "fifo-meta",
        "fifo-grid",
        "device-grid",
    ],
)
def test_bad_entry_is_rebuilt_and_replaced(entry: Path, damage, words, capsys) -> None:
    good = load_track(TRACK, progress=False).grid
    capsys.readouterr()
    damage(entry)
    with pytest.raises(cache.BadCacheEntry, match=words):
        cache.verify_entry(entry)
    track = load_track(TRACK, progress=False)  # rebuilt
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(entry) in err and words in err
    np.testing.assert_array_equal(track.grid.points, good.points)
    cache.verify_entry(entry)  # replaced by a good entry
    again = load_track(TRACK, progress=False)
    assert capsys.readouterr().err == "" and again.build_seconds < track.build_seconds
    assert not [p for p in entry.parent.iterdir() if p.name.startswith(".")]


def test_listing_an_entry_with_a_fifo_for_its_metadata_does_not_hang(entry: Path) -> None:
    _fifo("meta.json")(entry)
    listed: list = []
    worker = threading.Thread(target=lambda: listed.extend(cache.list_entries()), daemon=True)
    worker.start()
    worker.join(10.0)
    assert not worker.is_alive(), "cache.list_entries() blocked on a FIFO"
    assert [(e.path, e.name) for e in listed] == [(entry, "?")]


def test_a_full_disk_while_storing_names_the_entry_and_leaves_nothing(
    tmp_path, monkeypatch
) -> None:
    import errno

    monkeypatch.setenv("SKELETON_CACHE", str(tmp_path / "cache"))

    def full(*args, **kwargs):  # what zipfile raises on ENOSPC: no file name in the error
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(cache.np, "savez", full)
    with pytest.raises(OSError) as err:
        load_track(TRACK, progress=False)
    root = tmp_path / "cache" / "tracks"
    assert err.value.errno == errno.ENOSPC and str(err.value.filename).startswith(str(root))
    assert list(root.iterdir()) == []
