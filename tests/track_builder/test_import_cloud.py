"""Point-cloud import: a noisy scan (1.5 cm noise, outliers, holes, uneven density) of a known
track is fitted back: profile line within 5 cm, sections within 2 cm RMS (parametric walls
and a marked-frame wall outside the parametric family); bad files refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from track_builder.centerline import CenterLine
from track_builder.errors import TrackSpecError
from track_builder.importers.cloud import import_cloud
from track_builder.importers.cloudframes import frames_csv_text
from track_builder.importers.cloudread import iter_chunks, read_sample
from track_builder.importers.cloudtruth import sample_cloud
from track_builder.importers.truth import line_errors, surface_errors
from track_builder.spec import SectionSource, load_spec, read_marked_points
from track_builder.track import build_track, load_track, resolve_track_path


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


def test_parametric_curve_keeps_the_parametric_section(banked):
    # the banked curve's wall is the builder's parametric one: the marked frames do not fit
    # its points clearly better, so the import keeps the one-number section (no CSV)
    _, rec, _, cloud = banked
    assert rec.segments[1].section.kind == "parametric"
    assert not list(cloud.parent.glob("*_sections.csv"))


def test_frames_csv_reads_back_to_the_same_marked_points(tmp_path):
    from track_builder.sections import normalize_marked

    truth = load_spec(resolve_track_path("park_city")).segments[1].section.points
    marked = np.stack([normalize_marked(p) for p in truth])
    (tmp_path / "f.csv").write_text(frames_csv_text(marked))
    back = read_marked_points(tmp_path / "f.csv")
    assert sorted(back) == [1, 2, 3, 4]
    got = np.stack([normalize_marked(back[f]) for f in sorted(back)])
    assert np.max(np.abs(got - marked)) < 1e-4  # 0.1 mm pixels


def _marked_curve_track(d):
    """A short track whose curve has Park City curve 1's marked frames (a wide bowl, not
    the parametric family)."""
    import shutil

    shutil.copy(resolve_track_path("park_city").with_name("park_city_curve1.csv"), d)
    (d / "mc.toml").write_text(
        '[track]\nname = "mc"\nstart_station = 5.0\n\n'
        '[[segment]]\nkind = "straight"\nlength = 25.0\n\n'
        '[[segment]]\nkind = "curve"\nlength = 37.9\nradius = 35.0\ndirection = "left"\n'
        "clothoid_in = 17.1\nclothoid_out = 17.1\ndesign_speed = 14.17\n"
        'section = { csv = "park_city_curve1.csv" }\n\n'
        '[[segment]]\nkind = "straight"\nlength = 25.0\n\n'
        "[elevation]\ntable = [[0.0, 100.0], [90.0, 91.0]]\n"
    )
    return load_track(d / "mc.toml", progress=False)


def test_frames_fit_recovers_a_marked_frame_wall(tmp_path):
    # the fit alone, on the true line: noisy points of the curve (the cloud noise model),
    # from the parametric start to the wide bowl of the marked frames
    from track_builder.importers.cloudframes import fit_curve_frames
    from track_builder.importers.cloudsection import SurfaceIndex

    truth = _marked_curve_track(tmp_path)
    pts = np.concatenate(list(iter_chunks(sample_cloud(truth, tmp_path / "c.las", 40_000))))
    spec = truth.spec
    segs = list(spec.segments)
    segs[1] = dataclasses.replace(segs[1], section=SectionSource(), wall_height=2.3)
    start = dataclasses.replace(spec, segments=tuple(segs))
    fr, rms_f, rms_p, n = fit_curve_frames(start, truth.centerline, 1, pts)
    assert n > 1000 and rms_f < 0.02 < 0.04 < rms_p, (rms_f, rms_p)
    (tmp_path / "f.csv").write_text(frames_csv_text(fr))
    segs[1] = dataclasses.replace(
        segs[1],
        wall_height=None,
        section=SectionSource(
            "csv",
            "f.csv",
            (1, 2, 3, 4),
            np.stack(list(read_marked_points(tmp_path / "f.csv").values())),
        ),
    )
    fitted = build_track(dataclasses.replace(spec, segments=tuple(segs)))
    g = truth.grid
    ks = np.nonzero(g.segment == 1)[0][::5]
    d, _ = SurfaceIndex(fitted).distance(g.points[ks].reshape(-1, 3))
    assert np.sqrt(np.mean(d**2)) < 0.01, np.sqrt(np.mean(d**2))  # true surface to fitted


@pytest.fixture(scope="module")
def marked_curve(tmp_path_factory):
    """The marked-frame curve scanned with the cloud noise model and imported."""
    d = tmp_path_factory.mktemp("frames")
    truth = _marked_curve_track(d)
    cloud = sample_cloud(truth, d / "mc.las", 90_000, seed=5)
    rep = import_cloud(cloud, d / "mc_rec.toml", progress=False)
    return truth, load_spec(d / "mc_rec.toml"), rep, d


@pytest.mark.slow
def test_marked_frame_curve_sections_within_2cm(marked_curve):
    truth, rec, rep, d = marked_curve
    assert rec.segments[1].section.kind == "csv"
    assert (d / "mc_rec_sections.csv").is_file()
    assert len(rec.segments[1].section.frames) == 4
    err = surface_errors(truth, build_track(rec))
    assert err["section_rms_curves"] < 0.02, err
    assert line_errors(truth.centerline, CenterLine(rec))["line3d_max"] < 0.05
    # the parametric section (its best wall height) misses this bowl by far more
    par = load_spec(d / "mc_rec.toml")
    segs = list(par.segments)
    segs[1] = dataclasses.replace(segs[1], section=SectionSource(), wall_height=2.3)
    worse = surface_errors(truth, build_track(dataclasses.replace(par, segments=tuple(segs))))
    assert worse["section_rms_curves"] > 3 * err["section_rms_curves"], (worse, err)


def test_existing_sections_csv_refused_before_the_fit(tmp_path, banked):
    from track_builder.files import OutputExistsError

    (tmp_path / "o_sections.csv").write_text("keep me\n")
    with pytest.raises(OutputExistsError):
        import_cloud(banked[3], tmp_path / "o.toml", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o_sections.csv"]
