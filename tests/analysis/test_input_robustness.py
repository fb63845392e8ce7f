"""Real-world files read right or refused in one line (issue 17): frame order, byte order,
channels and series, plain stacks of 3 or 4 planes, truncation, compression, metadata sources,
NaN frames, implausible scales and manifests that would count cells twice."""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet import CellwetError
from cellwet.analysis.io import frame_files, open_stack, write_ome_tiff
from cellwet.analysis.pipeline import (TrackSettings, contact_table, filter_and_measure,
                                       read_manifest, track_file)
from cellwet.synth.experiment import render_dic

PX, DT = 0.8, 15.0
V_PX = np.array([[0.9, 0.0], [1.5, 0.3], [-0.8, 0.1]])  # px per frame
START = np.array([[40.0, 30.0], [30.0, 80.0], [130.0, 55.0]])
# what tifffile.imwrite(path, array) does today with a (3|4, Y, X) array (it warns that it will
# change): RGB planes, with its shape in the description
PLAIN_DEFAULT = dict(photometric="rgb", planarconfig="separate")
SETTINGS = TrackSettings(cell_diameter_um=12.8, max_step_um=4.0, encounter_distance_um=5.0, lag_s=DT)


def disc_movie(n_t=12, shape=(100, 170), seed=7):
    """DIC-like frames of three discs moving at V_PX (px/frame), uint16."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    frames = []
    for t in range(n_t):
        opl = np.zeros(shape)
        for x, y in START + t * V_PX:
            opl += np.sqrt(np.clip(1 - ((xx - x) ** 2 + (yy - y) ** 2) / 64.0, 0, None)) * 10
        f = render_dic(opl, rng=rng, pixel_size_um=1.0, background=np.ones(shape))
        frames.append(f.astype(np.uint16))
    return np.stack(frames)


@pytest.fixture(scope="module")
def movie():
    return disc_movie()


@pytest.fixture(scope="module")
def reference(movie, tmp_path_factory):
    p = tmp_path_factory.mktemp("ref") / "ref.ome.tif"
    write_ome_tiff(p, movie, axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    tracks, info = track_file(p, settings=SETTINGS)
    return tracks


def true_vx_sorted():
    return np.sort(V_PX[:, 0] * PX / DT)


def measured_vx(tracks):
    _, cells = filter_and_measure(tracks, settings=SETTINGS, frame_interval_s=DT)
    return np.sort(cells["vx_um_per_s"].to_numpy())


def same_tracks(a, b):
    cols = ["frame", "x", "y", "particle"]
    pd.testing.assert_frame_equal(a[cols].reset_index(drop=True), b[cols].reset_index(drop=True))


def test_reference_movie_gives_the_true_velocities(reference):
    assert reference["particle"].nunique() == 3
    np.testing.assert_allclose(measured_vx(reference), true_vx_sorted(), atol=0.004)


# ------------------------------------------------------------------------------- frame order
def test_folder_of_frames_is_read_in_natural_order(movie, reference, tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for t, f in enumerate(movie):
        tifffile.imwrite(d / f"cells_t{t + 1}.tif", f, photometric="minisblack")
    files = frame_files(d)
    assert [f.name for f in files[:3]] == ["cells_t1.tif", "cells_t2.tif", "cells_t3.tif"]
    assert files[-1].name == "cells_t12.tif"
    tracks, info = track_file(d, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    same_tracks(tracks, reference)
    np.testing.assert_allclose(measured_vx(tracks), true_vx_sorted(), atol=0.004)
    st = open_stack(d, pixel_size_um=PX)
    np.testing.assert_array_equal(st.frame(9), movie[9])  # t10 is the tenth frame, not the second


@pytest.mark.parametrize("names, word", [
    (["a_t1.tif", "a_t2.tif", "b_t3.tif"], "different name patterns"),
    (["c_t01.tif", "c_t1.tif", "c_t2.tif"], "same frame number"),
    (["p1_t1.tif", "p2_t1.tif", "p1_t2.tif"], "2 numbers"),
    (["first.tif", "second.tif"], "different name patterns"),
])
def test_a_folder_of_ambiguous_order_is_refused(tmp_path, names, word):
    for n in names:
        tifffile.imwrite(tmp_path / n, np.zeros((8, 8), np.uint8), photometric="minisblack")
    with pytest.raises(CellwetError, match=word):
        open_stack(tmp_path, pixel_size_um=1.0)


def test_a_folder_with_a_frame_of_another_size_is_refused(tmp_path):
    for t in range(3):
        tifffile.imwrite(tmp_path / f"f{t}.tif", np.zeros((20, 20), np.uint16), photometric="minisblack")
    tifffile.imwrite(tmp_path / "f3.tif", np.zeros((20, 21), np.uint16), photometric="minisblack")
    with pytest.raises(CellwetError, match=r"f3\.tif: frame 3 is 20x21"):
        open_stack(tmp_path, pixel_size_um=1.0)


# ------------------------------------------------------------------------------- byte order
def test_big_endian_tiff_gives_the_same_tracks(movie, reference, tmp_path):
    p = tmp_path / "be.tif"
    tifffile.imwrite(p, movie, byteorder=">", photometric="minisblack")
    st = open_stack(p, pixel_size_um=PX)
    np.testing.assert_array_equal(st.frame(5), movie[5])
    assert st.frame(5).dtype.byteorder in ("=", "|", "<" if np.little_endian else ">")
    tracks, _ = track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    same_tracks(tracks, reference)


# ------------------------------------------------------------------------------- channels
def test_rgb_stack_needs_a_channel_and_gives_that_channels_tracks(movie, reference, tmp_path):
    rng = np.random.default_rng(1)
    other = rng.integers(0, 65535, movie.shape, dtype=np.uint16)
    rgb = np.stack([other, movie, other[::-1]], axis=-1)  # (T, Y, X, 3), cells in channel 1
    p = tmp_path / "rgb.tif"
    tifffile.imwrite(p, rgb, photometric="rgb")
    with pytest.raises(CellwetError, match=r"3 colour samples; pass --channel 0\.\.2"):
        track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    st = open_stack(p, pixel_size_um=PX, channel=1)
    assert st.axes == "TYX" and st.n_frames == 12 and st.frame_shape == movie.shape[1:]
    tracks, info = track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT, channel=1)
    same_tracks(tracks, reference)
    assert info["channel"] == 1 and info["n_channels"] == 3
    with pytest.raises(CellwetError, match="--channel 3"):
        open_stack(p, pixel_size_um=PX, channel=3)


def test_grey_saved_as_rgb_is_read_as_one_channel(movie, tmp_path):
    p = tmp_path / "grey_rgb.tif"
    tifffile.imwrite(p, np.repeat(movie[..., None], 3, axis=-1), photometric="rgb")
    st = open_stack(p, pixel_size_um=PX)
    assert st.n_frames == 12 and st.channel == 0
    np.testing.assert_array_equal(st.frame(11), movie[11])


def test_imagej_composite_channels_need_a_channel(tmp_path):
    data = np.stack([np.full((10, 12), 5, np.uint8), np.full((10, 12), 9, np.uint8)])
    p = tmp_path / "two.tif"
    tifffile.imwrite(p, data, imagej=True, metadata={"axes": "CYX", "mode": "composite"})
    with pytest.raises(CellwetError, match="2 channels"):
        open_stack(p, pixel_size_um=1.0)
    assert open_stack(p, pixel_size_um=1.0, channel=1).frame(0).max() == 9


@pytest.mark.parametrize("n", [3, 4])
def test_plain_stacks_of_3_and_4_planes_are_frames(movie, tmp_path, n):
    """tifffile stores a plain (3|4, Y, X) array as RGB planes: they are a movie's frames."""
    p = tmp_path / f"m{n}.tif"
    tifffile.imwrite(p, movie[:n], **PLAIN_DEFAULT)
    tracks, info = track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    assert info["n_frames"] == n and sorted(tracks["frame"].unique()) == list(range(n))
    st = open_stack(p, pixel_size_um=PX)
    np.testing.assert_array_equal(st.frame(n - 1), movie[n - 1])
    # the positions advance by V_PX per frame
    t0 = tracks[tracks.frame == 0].sort_values("x")
    t1 = tracks[tracks.frame == n - 1].sort_values("x")
    np.testing.assert_allclose(np.sort(t1.x.to_numpy() - t0.x.to_numpy()),
                               np.sort((n - 1) * V_PX[:, 0]), atol=0.6)


def test_plain_confocal_stack_of_3_time_points_is_measured_at_each(tmp_path):
    yy, xx = np.mgrid[0:80, 0:80]
    top, bot = [], []
    for t in range(3):
        cx = 25 + 10 * t
        top.append(np.where((xx - cx) ** 2 + (yy - 40) ** 2 < 8 ** 2, 1000, 10).astype(np.uint16))
        bot.append(np.where((xx - cx) ** 2 + (yy - 40) ** 2 < 12 ** 2, 1000, 10).astype(np.uint16))
    tifffile.imwrite(tmp_path / "top.tif", np.stack(top), **PLAIN_DEFAULT)
    tifffile.imwrite(tmp_path / "bot.tif", np.stack(bot), **PLAIN_DEFAULT)
    pairs = contact_table(tmp_path / "top.tif", tmp_path / "bot.tif", pixel_size_um=0.5)
    assert sorted(pairs["time_point"].unique()) == [0, 1, 2]
    np.testing.assert_allclose(pairs["area_ratio_bottom_over_top"], (12 / 8) ** 2, rtol=0.15)


def test_plain_4d_array_is_refused(tmp_path):
    p = tmp_path / "q.tif"
    tifffile.imwrite(p, np.zeros((2, 3, 8, 8), np.uint8), photometric="minisblack")
    with pytest.raises(CellwetError, match="cannot tell time from z"):
        open_stack(p, pixel_size_um=1.0)


def test_several_series_need_a_series(movie, tmp_path):
    p = tmp_path / "multi.tif"
    with tifffile.TiffWriter(p) as w:
        w.write(np.zeros((2, 10, 10), np.uint16), photometric="minisblack")
        w.write(movie[:5], photometric="minisblack")
    with pytest.raises(CellwetError, match=r"2 series.*--series 0\.\.1"):
        open_stack(p, pixel_size_um=PX)
    st = open_stack(p, pixel_size_um=PX, series=1)
    assert st.n_frames == 5
    np.testing.assert_array_equal(st.frame(4), movie[4])


# ------------------------------------------------------------------------------- truncation
@pytest.mark.parametrize("kw", [dict(photometric="minisblack"), dict(imagej=True),
                                dict(photometric="minisblack", compression="zlib"),
                                dict(ome=True, photometric="minisblack")])
def test_truncated_files_are_reported_as_truncated(movie, tmp_path, kw):
    p = tmp_path / "full.tif"
    tifffile.imwrite(p, movie, **kw)
    data = p.read_bytes()
    cut = tmp_path / "cut.tif"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(CellwetError, match="cut.tif.*(truncated|corrupt)"):
        track_file(cut, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)


# ------------------------------------------------------------------------------- compression
@pytest.mark.parametrize("compression", ["lzw", "zstd", "zlib"])
def test_compressed_stacks_give_identical_tracks_through_one_open_file(movie, reference, tmp_path,
                                                                       monkeypatch, compression):
    p = tmp_path / f"{compression}.tif"
    tifffile.imwrite(p, movie, photometric="minisblack", compression=compression)
    opened = []
    real = tifffile.TiffFile

    class Counting(real):
        def __init__(self, *a, **k):
            opened.append(a[0] if a else k.get("arg"))
            super().__init__(*a, **k)

    monkeypatch.setattr(tifffile, "TiffFile", Counting)
    tracks, _ = track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    same_tracks(tracks, reference)
    assert len(opened) == 1


# ------------------------------------------------------------------------------- metadata
def test_ome_per_plane_delta_t_gives_the_frame_interval(tmp_path):
    p = tmp_path / "dt.ome.tif"
    tifffile.imwrite(p, np.zeros((4, 16, 16), np.uint16), ome=True, photometric="minisblack",
                     metadata={"axes": "TYX", "PhysicalSizeX": 0.5, "PhysicalSizeY": 0.5,
                               "Plane": {"DeltaT": [0.0, 0.2, 0.4, 0.6], "DeltaTUnit": ["min"] * 4}})
    st = open_stack(p, require_time=True)
    assert st.frame_interval_s == pytest.approx(12.0) and st.frame_interval_source == "OME Plane DeltaT"
    assert st.pixel_size_um == pytest.approx(0.5) and st.pixel_size_source == "OME PhysicalSizeX"
    irregular = tmp_path / "irr.ome.tif"
    tifffile.imwrite(irregular, np.zeros((4, 16, 16), np.uint16), ome=True, photometric="minisblack",
                     metadata={"axes": "TYX", "PhysicalSizeX": 0.5,
                               "Plane": {"DeltaT": [0.0, 10.0, 30.0, 40.0]}})
    with pytest.raises(CellwetError, match="irregular"):
        open_stack(irregular)


def test_imagej_and_metaseries_calibration_with_their_source(tmp_path):
    ij = tmp_path / "ij.tif"
    tifffile.imwrite(ij, np.zeros((5, 16, 16), np.uint16), imagej=True, resolution=(1 / 0.65, 1 / 0.65),
                     metadata={"unit": "um", "finterval": 0.5, "tunit": "min", "axes": "TYX"})
    st = open_stack(ij, require_time=True)
    assert st.pixel_size_um == pytest.approx(0.65) and "ImageJ" in st.pixel_size_source
    assert st.frame_interval_s == pytest.approx(30.0) and st.frame_interval_source == "ImageJ finterval"
    assert st.info()["pixel_size_source"] == st.pixel_size_source
    nm = tmp_path / "nm.tif"
    tifffile.imwrite(nm, np.zeros((16, 16), np.uint16), imagej=True, resolution=(1 / 650, 1 / 650),
                     metadata={"unit": "nm"})
    assert open_stack(nm).pixel_size_um == pytest.approx(0.65)
    uncal = tmp_path / "uncal.tif"
    tifffile.imwrite(uncal, np.zeros((16, 16), np.uint16), imagej=True, metadata={"unit": "pixel"})
    with pytest.raises(CellwetError, match="no pixel size"):
        open_stack(uncal)
    ms = tmp_path / "ms.tif"
    desc = ('<MetaData><prop id="Description" type="string" value=""/><PlaneInfo>'
            '<prop id="spatial-calibration-x" type="float" value="0.325"/>'
            '<prop id="spatial-calibration-y" type="float" value="0.325"/>'
            '<prop id="spatial-calibration-units" type="string" value="um"/></PlaneInfo>'
            '<SetInfo></SetInfo></MetaData>')
    tifffile.imwrite(ms, np.zeros((16, 16), np.uint16), software="MetaSeries", description=desc,
                     metadata=None)
    st = open_stack(ms)
    assert st.pixel_size_um == pytest.approx(0.325) and st.pixel_size_source.startswith("MetaSeries")
    given = open_stack(ms, pixel_size_um=0.325)
    assert given.pixel_size_source.startswith("--pixel-size-um (agrees with MetaSeries")
    with pytest.raises(CellwetError, match="MetaSeries"):
        open_stack(ms, pixel_size_um=0.5)


def test_vendor_formats_name_the_missing_extra(tmp_path):
    p = tmp_path / "scan.czi"
    p.write_bytes(b"ZISRAWFILE" + bytes(100))
    # without bioio: the extra named; with bioio but no CZI plugin: the plugin named
    with pytest.raises(CellwetError, match=r"scan\.czi: (Zeiss CZI.*cellwet\[vendor\]|bioio cannot "
                                           r"read it.*bioio-czi)"):
        open_stack(p)


# ------------------------------------------------------------------------------- values
def test_nan_frame_is_named_by_file_and_frame(movie, tmp_path):
    data = movie.astype(np.float32)
    data[7, 10, 10] = np.nan
    p = tmp_path / "nan.tif"
    tifffile.imwrite(p, data, photometric="minisblack")
    with pytest.raises(CellwetError, match=r"nan\.tif, frame 7: 1 pixel\(s\) hold NaN") as e:
        track_file(p, settings=SETTINGS, pixel_size_um=PX, frame_interval_s=DT)
    assert str(e.value).count("frame 7") == 1
    top = tmp_path / "top.tif"
    tifffile.imwrite(top, data[7], photometric="minisblack")
    tifffile.imwrite(tmp_path / "bot.tif", movie[7], photometric="minisblack")
    with pytest.raises(CellwetError, match=r"top\.tif, frame 0: 1 pixel"):
        contact_table(top, tmp_path / "bot.tif", pixel_size_um=PX)


@pytest.mark.parametrize("px, word", [(1e-4, "more than the"), (20.0, "expected at least 3 px")])
def test_implausible_pixel_size_is_refused_naming_it(movie, tmp_path, px, word):
    p = tmp_path / "m.tif"
    tifffile.imwrite(p, movie[:4], photometric="minisblack")
    with pytest.raises(CellwetError, match=f"pixel size {px:g} um .*--pixel-size-um.*{word}"):
        track_file(p, settings=SETTINGS, pixel_size_um=px, frame_interval_s=DT)


@pytest.mark.parametrize("key, value", [("cell_diameter_um", float("inf")), ("lag_s", float("nan")),
                                        ("cell_diameter_um", 0.0)])
def test_non_finite_settings_are_refused_naming_the_option(key, value):
    with pytest.raises(CellwetError, match=f"--{key.replace('_', '-')}"):
        TrackSettings(**{key: value})
    with pytest.raises(CellwetError, match="--pixel-size-um"):
        open_stack(Path(__file__), pixel_size_um=float("inf"))


# ------------------------------------------------------------------------------- manifests
def _manifest(tmp_path, rows, header="path,kind,day,chamber_height_um,bottom_coating,"
              "chamber_length_um,pixel_size_um,frame_interval_s"):
    m = tmp_path / "manifest.csv"
    m.write_text(header + "\n" + "\n".join(rows) + "\n")
    return m


def test_manifest_listing_a_file_twice_is_refused(movie, tmp_path):
    write_ome_tiff(tmp_path / "a.ome.tif", movie[:6], axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    shutil.copy(tmp_path / "a.ome.tif", tmp_path / "copy.ome.tif")
    write_ome_tiff(tmp_path / "b.ome.tif", movie[6:], axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    ok = _manifest(tmp_path, ["a.ome.tif,dic,1,5,PDMS,,,", "b.ome.tif,dic,1,5,PDMS,,,"])
    assert len(read_manifest(ok)) == 2
    twice = _manifest(tmp_path, ["a.ome.tif,dic,1,5,PDMS,,,", "b.ome.tif,dic,1,5,PDMS,,,",
                                 "./a.ome.tif,dic,2,5,PDMS,,,"])
    with pytest.raises(CellwetError, match="rows 2 and 4: the same file"):
        read_manifest(twice)
    copy = _manifest(tmp_path, ["a.ome.tif,dic,1,5,PDMS,,,", "copy.ome.tif,dic,2,5,PDMS,,,"])
    with pytest.raises(CellwetError, match="rows 2 and 3: copies of the same data"):
        read_manifest(copy)


@pytest.mark.parametrize("row, word", [
    ("a.tif,dic,1,-5,PDMS,,,", "row 2: chamber_height_um = -5"),
    ("a.tif,dic,1,inf,PDMS,,,", "row 2: chamber_height_um = inf"),
    ("a.tif,dic,1,,PDMS,,,", "row 2: chamber_height_um"),
    ("a.tif,dic,,5,PDMS,,,", "row 2: day is empty"),
    (",dic,1,5,PDMS,,,", "row 2: path is empty"),
    ("a.tif,dic,1,5,,,,", "row 2: bottom_coating is empty"),
    ("a.tif,dic,1,5,PDMS,0,,", "row 2: chamber_length_um = 0"),
    ("a.tif,dic,1,5,PDMS,,-0.5,", "row 2: pixel_size_um = -0.5"),
])
def test_manifest_bad_rows_are_named(tmp_path, row, word):
    tifffile.imwrite(tmp_path / "a.tif", np.zeros((2, 8, 8), np.uint8), photometric="minisblack")
    with pytest.raises(CellwetError, match=word.replace("(", r"\(")):
        read_manifest(_manifest(tmp_path, [row]))


def test_empty_manifest_and_empty_file_are_named(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(CellwetError, match="empty.csv: the file is empty"):
        read_manifest(empty)
    with pytest.raises(CellwetError, match="holds no rows"):
        read_manifest(_manifest(tmp_path, []))


def test_manifest_channel_column_chooses_the_channel(movie, tmp_path):
    rgb = np.stack([np.zeros_like(movie), movie, np.full_like(movie, 7)], axis=-1)
    tifffile.imwrite(tmp_path / "rgb.tif", rgb, photometric="rgb")
    head = ("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
            "frame_interval_s,channel")
    m = read_manifest(_manifest(tmp_path, [f"rgb.tif,dic,1,5,PDMS,,{PX},{DT},1"], header=head))
    assert m["channel"].tolist() == [1]
    from cellwet.workflows.analyze import _analyze_dic_row

    tracks, _, _, info = _analyze_dic_row(m.to_dict("records")[0], SETTINGS)
    assert info["channel"] == 1 and tracks["particle"].nunique() == 3
    from cellwet.workflows.analyze import analyze_manifest

    res = analyze_manifest(str(tmp_path / "manifest.csv"), out=str(tmp_path / "an"), settings=SETTINGS)
    assert res["n_cells"] == 3 and (tmp_path / "an" / "report.md").exists()
    with pytest.raises(CellwetError, match="row 2: channel = '-1'|row 2: channel = -1"):
        read_manifest(_manifest(tmp_path, [f"rgb.tif,dic,1,5,PDMS,,{PX},{DT},-1"], header=head))


def test_bioio_reader_keeps_cellwets_own_checks(movie, tmp_path):
    """The vendor path (bioio), exercised on an OME-TIFF through bioio-ome-tiff when installed."""
    pytest.importorskip("bioio")
    pytest.importorskip("bioio_ome_tiff")
    import warnings

    warnings.simplefilter("ignore", DeprecationWarning)  # bioio-ome-tiff's own, inside pytest's catch
    from cellwet.analysis.io import _settle_physical, open_with_bioio

    p = tmp_path / "v.ome.tif"
    write_ome_tiff(p, movie[:5], axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    st = open_with_bioio(p)
    assert st.axes == "TYX" and st.n_frames == 5 and st.pixel_size_um == pytest.approx(PX)
    assert st.pixel_size_source == "bioio physical_pixel_sizes"
    np.testing.assert_array_equal(st.frame(4), movie[4])
    with pytest.raises(CellwetError, match="pixel size"):
        _settle_physical(st, 0.5, None, require_time=False, require_pixel=True)
    rgb = tmp_path / "c.ome.tif"
    tifffile.imwrite(rgb, np.stack([movie[:3], movie[:3] // 2]), ome=True, photometric="minisblack",
                     metadata={"axes": "CTYX", "PhysicalSizeX": PX, "PhysicalSizeY": PX})
    with pytest.raises(CellwetError, match="2 channels; pass --channel"):
        open_with_bioio(rgb)
    np.testing.assert_array_equal(open_with_bioio(rgb, channel=1).frame(2), movie[2] // 2)


def test_manifest_from_excel_with_a_bom_and_capital_kind(movie, tmp_path):
    write_ome_tiff(tmp_path / "a.ome.tif", movie[:6], axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    m = tmp_path / "excel.csv"
    m.write_bytes(("\ufeffpath,kind,day,chamber_height_um,bottom_coating,chamber_length_um,"
                   "pixel_size_um,frame_interval_s\na.ome.tif,DIC,1,5,PDMS,,,\n").encode("utf-8"))
    assert read_manifest(m)["kind"].tolist() == ["dic"]
    semi = tmp_path / "semi.csv"
    semi.write_text("path;kind;day\na.ome.tif;dic;1\n")
    with pytest.raises(CellwetError, match="';'- or tab-separated"):
        read_manifest(semi)


def test_cells_of_a_row_without_chamber_length_are_not_dropped_from_the_statistics():
    """A manifest's chamber_length_um is optional: its cells once vanished from conditions.csv,
    days.csv and stats.csv (pandas drops NaN group keys)."""
    from cellwet import stats

    c = pd.DataFrame({"chamber_height_um": [5.0] * 6, "bottom_coating": ["PDMS"] * 6,
                      "chamber_length_um": [np.nan] * 3 + [200.0] * 3, "day": [1, 2, 3] * 2,
                      "vx_um_per_s": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]})
    cond = stats.summarize_conditions(c).sort_values("mean_vx_um_per_s")
    assert cond["n_cells"].tolist() == [3, 3]
    np.testing.assert_allclose(cond["mean_vx_um_per_s"], [0.2, 0.5])
    assert stats.summarize_days(c)["n_cells"].sum() == 6
    cmp = stats.compare_conditions(c)
    assert len(cmp) == 1 and sorted([cmp.n_cells_a[0], cmp.n_cells_b[0]]) == [3, 3]
    # a confocal-only condition (no speeds, no length) is still not compared
    conf = pd.DataFrame({"chamber_height_um": [5.0] * 2, "bottom_coating": ["PDMS"] * 2,
                         "chamber_length_um": [np.nan] * 2, "day": [1, 2], "vx_um_per_s": [np.nan] * 2,
                         "area_ratio_bottom_over_top": [1.2, 1.4]})
    assert len(stats.compare_conditions(pd.concat([c.iloc[3:], conf], ignore_index=True))) == 0
