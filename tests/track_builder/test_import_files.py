"""The writers of ``skeleton track import`` and ``skeleton track example`` keep the one
``--force`` rule (an existing file or a symbolic link at the target refused with exit 2
naming it, before any fit or sampling, nothing written; with ``--force`` replaced, a link
never written through), and their readers take regular files only."""

from __future__ import annotations

import os

import numpy as np
import pytest

from skeleton_exudyn.cli.main import main
from track_builder.centerline import CenterLine
from track_builder.errors import TrackSpecError
from track_builder.files import OutputExistsError
from track_builder.importers.alignment import read_alignment
from track_builder.importers.cloudread import iter_chunks
from track_builder.importers.cloudtruth import sample_cloud
from track_builder.importers.truth import sample_alignment
from track_builder.spec import load_spec
from track_builder.track import load_track, resolve_track_path


def _names(d):
    return sorted(p.name for p in d.iterdir())


def test_track_example_refuses_an_existing_data_file_then_force_replaces(tmp_path, capsys):
    argv = ["track", "example", "banked_curve", "alignment", "--out", str(tmp_path)]
    assert main(argv) == 0
    data = tmp_path / "banked_curve_alignment.csv"
    first = data.read_bytes()
    data.write_text("mine\n")
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{data}: exists" in err and "--force" in err and "Traceback" not in err
    assert data.read_text() == "mine\n" and _names(tmp_path) == [data.name]
    assert main([*argv, "--force"]) == 0
    assert data.read_bytes() == first  # same seed, same file
    assert _names(tmp_path) == [data.name]


@pytest.fixture(scope="module")
def alignment_csv(tmp_path_factory):
    d = tmp_path_factory.mktemp("align")
    line = CenterLine(load_spec(resolve_track_path("banked_curve")))
    return sample_alignment(line, d / "a.csv", seed=3)


@pytest.mark.parametrize("target", ["out", "preview"])
def test_track_import_refuses_a_link_at_its_outputs_before_the_fit(
    alignment_csv, tmp_path, capsys, target
):
    keep = tmp_path / "keep.txt"
    keep.write_text("mine\n")
    out, png = tmp_path / "t.toml", tmp_path / "t.png"
    (out if target == "out" else png).symlink_to(keep)
    argv = ["track", "import", "alignment", str(alignment_csv), "--out", str(out)]
    argv += ["--preview", str(png)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    link = out if target == "out" else png
    assert f"{link}: exists" in err and "Traceback" not in err
    assert keep.read_text() == "mine\n" and _names(tmp_path) == sorted(["keep.txt", link.name])
    assert main([*argv, "--force"]) == 0
    assert "imported alignment" in capsys.readouterr().out  # the result on stdout
    assert keep.read_text() == "mine\n" and not link.is_symlink()
    assert load_spec(out).name == "t" and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert _names(tmp_path) == ["keep.txt", "t.png", "t.toml"]


def test_write_spec_refuses_an_existing_spec(alignment_csv, tmp_path):
    from track_builder.importers import import_alignment

    out = tmp_path / "t.toml"
    out.write_text("mine\n")
    with pytest.raises(OutputExistsError, match="t.toml: exists"):
        import_alignment(alignment_csv, out)
    assert out.read_text() == "mine\n" and _names(tmp_path) == ["t.toml"]
    import_alignment(alignment_csv, out, force=True)
    assert load_spec(out).name == "t"


@pytest.mark.parametrize("suffix", [".xyz", ".las", ".laz", ".ply"])
def test_sample_cloud_writes_whole_files_under_the_force_rule(tmp_path, suffix):
    track = load_track("banked_curve", progress=False)
    path = tmp_path / f"c{suffix}"
    sample_cloud(track, path, 2000, seed=1)
    pts = np.concatenate(list(iter_chunks(path)))
    assert 1800 < len(pts) <= 2000 and pts.shape[1] == 3 and np.isfinite(pts).all()  # holes
    before = path.read_bytes()
    with pytest.raises(OutputExistsError, match=f"c{suffix}: exists"):
        sample_cloud(track, path, 10, seed=2)
    assert path.read_bytes() == before
    sample_cloud(track, path, 1000, seed=2, force=True)
    assert 900 < len(np.concatenate(list(iter_chunks(path)))) <= 1000
    assert _names(tmp_path) == [path.name]


@pytest.mark.parametrize("name", ["a.csv", "c.xyz", "c.las", "c.ply"])
def test_import_readers_refuse_a_fifo_at_once(tmp_path, name):
    fifo = tmp_path / name
    os.mkfifo(fifo)
    with pytest.raises(TrackSpecError, match="a FIFO, device or socket"):
        if name.endswith(".csv"):
            read_alignment(fifo)
        else:
            next(iter_chunks(fifo))
