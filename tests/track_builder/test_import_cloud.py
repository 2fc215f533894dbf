"""Point-cloud import: a noisy scan (1.5 cm noise, outliers, holes, uneven density) of a known
track is fitted back: profile line within 5 cm, sections within 2 cm RMS; bad files refused."""

from __future__ import annotations

import numpy as np
import pytest

from track_builder.centerline import CenterLine
from track_builder.errors import TrackSpecError
from track_builder.importers.cloud import import_cloud
from track_builder.importers.cloudread import iter_chunks, read_sample
from track_builder.importers.cloudtruth import sample_cloud
from track_builder.importers.truth import line_errors, surface_errors
from track_builder.spec import load_spec
from track_builder.track import build_track, load_track


@pytest.fixture(scope="module")
def banked(tmp_path_factory):
    d = tmp_path_factory.mktemp("cloud")
    truth = load_track("banked_curve", progress=False)
    cloud = sample_cloud(truth, d / "bc.las", 250_000, seed=2)
    rep = import_cloud(cloud, d / "bc.toml", progress=False)
    return truth, load_spec(d / "bc.toml"), rep, cloud


def test_profile_line_within_5cm(banked):
    truth, rec, _, _ = banked
    err = line_errors(truth.centerline, CenterLine(rec))
    assert err["compared_m"] > 0.97 * (truth.centerline.s_end - truth.centerline.s0)
    assert err["line3d_max"] < 0.05, err


def test_sections_within_2cm_rms(banked):
    truth, rec, rep, _ = banked
    err = surface_errors(truth, build_track(rec))
    assert err["section_rms"] < 0.02 and err["section_rms_curves"] < 0.02, err
    # against the points: the scan's noise (15 mm per axis), outliers counted apart
    assert 0.010 < rep["surface_residual_rms"] < 0.025
    assert 0 < rep["surface_outliers"] < 0.02 * rep["points"]
    assert rec.segments[1].direction == "left"
    assert rec.segments[1].radius == pytest.approx(25.0, rel=0.01)


def test_formats_read_the_same_points(tmp_path, banked):
    truth = banked[0]
    a = sample_cloud(truth, tmp_path / "c.xyz", 3000, seed=4)
    b = sample_cloud(truth, tmp_path / "c.ply", 3000, seed=4)
    pa = np.concatenate(list(iter_chunks(a)))
    pb = np.concatenate(list(iter_chunks(b)))
    assert pa.shape == pb.shape == (len(pa), 3)
    assert np.max(np.abs(pa - pb)) < 1e-4  # .xyz is written to 0.1 mm


def test_sample_is_bounded_and_strided(tmp_path, banked):
    c = sample_cloud(banked[0], tmp_path / "c.xyz", 5000, seed=1)
    full = np.concatenate(list(iter_chunks(c)))
    s, total, stride = read_sample(c, cap=1000, progress=False)
    assert total == len(full) and len(s) <= 1000 and stride == 8
    assert np.array_equal(s, full[::stride])


@pytest.mark.parametrize(
    "name, text, field",
    [
        ("bad.xyz", "1 2 3\n1 2 x\n", "row 2"),
        ("bad.xyz", "1 2 3\n1 2\n", "row 2"),
        ("bad.xyz", "1 2 3\n1 inf 2\n", "row 2"),
        ("few.xyz", "1 2 3\n" * 50, "(points)"),
        ("bad.las", "not a las file", "(file)"),
        ("bad.ply", "not a ply file", "(file)"),
        ("bad.pcd", "1 2 3\n", "(file)"),
    ],
)
def test_bad_cloud_named(tmp_path, name, text, field):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(TrackSpecError) as e:
        import_cloud(f, tmp_path / "out.toml", progress=False)
    assert e.value.file == name and e.value.field == field
    assert not (tmp_path / "out.toml").exists()


def test_cli_cloud_exit_2_on_bad_file(tmp_path, capsys):
    from skeleton_exudyn.cli.main import main

    f = tmp_path / "bad.xyz"
    f.write_text("0 0 0\nzero 0 0\n")
    assert main(["track", "import", "cloud", str(f), "--out", str(tmp_path / "o.toml")]) == 2
    assert "bad.xyz" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.xyz"]


@pytest.mark.slow
def test_s_bend_cloud_right_and_left_curves(tmp_path):
    truth = load_track("s_bend", progress=False)
    cloud = sample_cloud(truth, tmp_path / "sb.xyz", 400_000, seed=3)
    import_cloud(cloud, tmp_path / "sb.toml", progress=False)
    rec = load_spec(tmp_path / "sb.toml")
    assert [g.direction for g in rec.segments if g.kind == "curve"] == ["left", "right"]
    assert line_errors(truth.centerline, CenterLine(rec))["line3d_max"] < 0.05
    err = surface_errors(truth, build_track(rec))
    assert err["section_rms"] < 0.02 and err["section_rms_curves"] < 0.02, err
