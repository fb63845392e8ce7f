"""One label id per track in ``cellwet track``'s labels.tif (``particle + 1``, as napari, TrackMate and
the Cell Tracking Challenge keep them), TrackMate's ``Settings`` in tracks.xml, and the library
calls that replaced hand-written loops (``regionprops_table``; the top/bottom matching by
``contingency_table`` and ``linear_sum_assignment``). Small constructed stacks, fixed seeds."""

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
import tifffile
from scipy import ndimage as ndi

from cellwet import CellwetError
from cellwet.analysis import contact, tracking
from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main
from cellwet.synth.experiment import render_dic

PX, DT = 0.8, 15.0


def run(*args) -> int:
    return main([str(a) for a in args])


def dic_cells(tmp_path):
    """Six DIC discs (radius 7 px) in one band of rows, drifting past each other: a segmentation
    numbers them in raster order, which changes between frames."""
    rng = np.random.default_rng(30)
    shape = (120, 200)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    n = 6
    x0, y0 = np.linspace(20, 180, n), rng.uniform(40, 80, n)
    vx, vy = rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n)
    frames = []
    for t in range(10):
        opl = np.zeros(shape)
        for i in range(n):
            r2 = ((xx - x0[i] - vx[i] * t) ** 2 + (yy - y0[i] - vy[i] * t) ** 2) / 7.0 ** 2
            opl += np.sqrt(np.clip(1 - r2, 0, None)) * 10
        frames.append(render_dic(opl, rng=rng, pixel_size_um=1.0, background=np.ones(shape)))
    stack = tmp_path / "dic.ome.tif"
    write_ome_tiff(stack, np.stack(frames), axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    return stack


def raster_masks(tmp_path):
    """Three rectangles, two of them swapping their order of rows, labelled per frame in raster
    order (``ndi.label``, as a per-frame segmentation numbers them), over a noise stack."""
    shape, n_t = (80, 100), 12
    lab = np.zeros((n_t,) + shape, dtype=np.uint16)
    for t in range(n_t):
        m = np.zeros(shape, dtype=bool)
        m[10 + 3 * t:20 + 3 * t, 15:27] = True  # moves down
        m[45 - 3 * t:55 - 3 * t, 55:67] = True  # moves up: passes the first's rows at t = 6
        m[60:70, 80:90] = True  # still
        lab[t] = ndi.label(m)[0]
    noise = np.random.default_rng(0).integers(90, 110, lab.shape).astype(np.uint16)
    stack = tmp_path / "noise.ome.tif"
    write_ome_tiff(stack, noise, axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    tifffile.imwrite(tmp_path / "masks.tif", lab)
    return stack, tmp_path / "masks.tif", lab


def check_one_id_per_track(out, n_tracks: int):
    tr = pd.read_csv(out / "tracks.csv")
    labels = tifffile.imread(out / "labels.tif")
    assert tr.particle.nunique() == n_tracks
    # the finding: the detected ids (source_label) change between frames for some track ...
    assert tr.groupby("particle").source_label.nunique().gt(1).any()
    # ... labels.tif's do not: one per track, particle + 1
    assert tr.groupby("particle").label.nunique().eq(1).all()
    np.testing.assert_array_equal(tr.label, tr.particle + 1)
    for f in range(labels.shape[0]):  # every object of labels.tif is a row of its frame
        rows = tr[tr.frame == f]
        assert set(np.unique(labels[f])) - {0} == set(rows.label)
    for r in tr.itertuples():  # each track's region: its row's centroid and area
        ys, xs = np.nonzero(labels[r.frame] == r.label)
        assert xs.mean() == pytest.approx(r.x, abs=1e-9) and ys.mean() == pytest.approx(r.y, abs=1e-9)
        assert len(xs) == r.area_px
    return tr, labels


def test_segmented_labels_keep_one_id_per_track(tmp_path):
    stack = dic_cells(tmp_path)
    assert run("track", stack, "--cell-diameter-um", 11.2, "--out", tmp_path / "out") == 0
    tr, _ = check_one_id_per_track(tmp_path / "out", n_tracks=6)
    assert len(tr) == 60


def test_masks_keep_one_id_per_track_and_their_own_as_source_label(tmp_path):
    stack, masks, lab = raster_masks(tmp_path)
    assert run("track", stack, "--masks", masks, "--out", tmp_path / "out") == 0
    tr, labels = check_one_id_per_track(tmp_path / "out", n_tracks=3)
    at = lab[tr.frame, np.round(tr.y).astype(int), np.round(tr.x).astype(int)]
    np.testing.assert_array_equal(at, tr.source_label)  # the masks' ids, per frame
    assert labels.dtype == np.uint16 and labels.shape == lab.shape


def ome_description(path) -> str | None:
    import ome_types

    with tifffile.TiffFile(path) as tf:
        return ome_types.from_xml(tf.ome_metadata).images[0].description


def test_labels_tif_says_what_its_ids_are(tmp_path):
    """track's and segment's labels.tif carry the OME Description of their ids; the writer's
    ``description`` reads back as written (escaped in the XML), none without it."""
    from cellwet.analysis.pipeline import SEGMENT_LABELS_DESCRIPTION, TRACK_LABELS_DESCRIPTION

    stack, masks, lab = raster_masks(tmp_path)
    assert run("track", stack, "--masks", masks, "--out", tmp_path / "tr") == 0
    assert ome_description(tmp_path / "tr" / "labels.tif") == TRACK_LABELS_DESCRIPTION
    assert TRACK_LABELS_DESCRIPTION == "label = particle + 1 of tracks.csv; 0 = background"
    assert run("segment", stack, "--out", tmp_path / "seg") == 0
    assert ome_description(tmp_path / "seg" / "labels.tif") == SEGMENT_LABELS_DESCRIPTION
    assert SEGMENT_LABELS_DESCRIPTION == "per-frame object ids; not linked"
    text = 'ids < 65536 & "per track"'
    write_ome_tiff(tmp_path / "d.ome.tif", lab, axes="TYX", pixel_size_um=PX, description=text)
    assert ome_description(tmp_path / "d.ome.tif") == text
    np.testing.assert_array_equal(tifffile.imread(tmp_path / "d.ome.tif"), lab)
    write_ome_tiff(tmp_path / "n.ome.tif", lab, axes="TYX", pixel_size_um=PX)
    assert ome_description(tmp_path / "n.ome.tif") is None
    # the labels still open as a stack with their physical metadata
    from cellwet.analysis.io import open_stack

    with open_stack(tmp_path / "tr" / "labels.tif") as st:
        assert (st.axes, st.pixel_size_um, st.frame_interval_s) == ("TYX", PX, DT)


def test_relabel_leaves_its_input_alone_and_drops_unlisted_ids():
    lab = np.array([[0, 5, 5], [9, 0, 70000]], dtype=np.uint32)
    lab.flags.writeable = False  # a read-only frame (a memory map) is read, never written
    tracks = pd.DataFrame({"frame": [0, 0, 1], "particle": [3, 0, 1], "label": [5, 70000, 5]})
    before = tracks.copy()
    lt = tracking.label_by_track(tracks)
    pd.testing.assert_frame_equal(tracks, before)
    assert list(lt.label) == [4, 1, 2] and list(lt.source_label) == [5, 70000, 5]
    out = tracking.relabel_by_track(lab, lt, frame=0)
    np.testing.assert_array_equal(out, [[0, 4, 4], [0, 0, 1]])  # 9 is in no row: dropped
    np.testing.assert_array_equal(lab, [[0, 5, 5], [9, 0, 70000]])
    empty = tracking.label_by_track(tracks.iloc[0:0])
    assert empty.label.dtype == np.int64 and empty.source_label.dtype == np.int64
    with pytest.raises(CellwetError, match="track 0 holds two objects in frame 0"):
        tracking.label_by_track(pd.DataFrame({"frame": [0, 0], "particle": [0, 0], "label": [1, 2]}))


# ------------------------------------------------------------------ TrackMate Settings
def test_tracks_xml_settings_as_trackmate_writes_them(tmp_path):
    """Settings' elements in TrackMate 7's order, with its attribute names (as in a file TrackMate
    7.11.1 wrote), and the values of this run."""
    stack, masks, lab = raster_masks(tmp_path)
    assert run("track", stack, "--masks", masks, "--out", tmp_path / "out") == 0
    root = ET.parse(tmp_path / "out" / "tracks.xml").getroot()
    settings = root.find("Settings")
    assert [e.tag for e in settings] == ["ImageData", "BasicSettings", "DetectorSettings", "InitialSpotFilter",
                                         "SpotFilterCollection", "TrackerSettings", "TrackFilterCollection"]
    img = settings.find("ImageData").attrib
    assert list(img) == ["filename", "folder", "width", "height", "nslices", "nframes", "pixelwidth",
                         "pixelheight", "voxeldepth", "timeinterval"]
    assert img["filename"] == stack.name and img["folder"] == str(stack.parent.resolve()) + "/"
    assert (img["width"], img["height"], img["nslices"], img["nframes"]) == ("100", "80", "1", "12")
    assert float(img["pixelwidth"]) == float(img["pixelheight"]) == PX and float(img["voxeldepth"]) == 1.0
    assert float(img["timeinterval"]) == DT
    basic = settings.find("BasicSettings").attrib
    assert basic == dict(xstart="0", xend="99", ystart="0", yend="79", zstart="0", zend="0", tstart="0",
                         tend="11")
    assert settings.find("DetectorSettings").attrib == dict(DETECTOR_NAME="LABEL_IMAGE_DETECTOR",
                                                            TARGET_CHANNEL="1", SIMPLIFY_CONTOURS="false")
    tracker = settings.find("TrackerSettings")
    assert tracker.attrib == dict(TRACKER_NAME="SIMPLE_SPARSE_LAP_TRACKER", CUTOFF_PERCENTILE="0.9",
                                  ALTERNATIVE_LINKING_COST_FACTOR="1.05", BLOCKING_VALUE="Infinity")
    assert [e.tag for e in tracker] == ["Linking", "GapClosing", "TrackSplitting", "TrackMerging"]
    assert all([c.tag for c in e] == ["FeaturePenalties"] for e in tracker)
    # track's search range: max(8 um, 0.8 cell diameters of 10 um); 2 missing frames bridged
    assert tracker.find("Linking").attrib == dict(LINKING_MAX_DISTANCE="8.0")
    assert tracker.find("GapClosing").attrib == dict(ALLOW_GAP_CLOSING="true", GAP_CLOSING_MAX_DISTANCE="8.0",
                                                     MAX_FRAME_GAP="3")
    assert tracker.find("TrackSplitting").attrib == dict(ALLOW_TRACK_SPLITTING="false",
                                                         SPLITTING_MAX_DISTANCE="8.0")
    assert tracker.find("TrackMerging").attrib == dict(ALLOW_TRACK_MERGING="false", MERGING_MAX_DISTANCE="8.0")
    assert "linked by trackpy" in root.find("Log").text
    # TRACK_ID + 1 is the track's id in labels.tif
    tr = pd.read_csv(tmp_path / "out" / "tracks.csv")
    assert {int(t.get("TRACK_ID")) + 1 for t in root.iter("Track")} == set(tr.label)


# ------------------------------------------------------------------ library equivalents
def _regionprops_loop(labels, frame):
    """The loop ``detect`` ran before ``regionprops_table``, kept as the reference."""
    from skimage import measure

    props = measure.regionprops(labels)
    return pd.DataFrame({"frame": np.full(len(props), frame, dtype=np.int64),
                         "x": np.array([r.centroid[1] for r in props], dtype=float),
                         "y": np.array([r.centroid[0] for r in props], dtype=float),
                         "area_px": np.array([r.area for r in props], dtype=float),
                         "label": np.array([r.label for r in props], dtype=np.int64)},
                        columns=tracking.DETECTION_COLUMNS)


def test_regionprops_table_gives_the_loop_s_tables_exactly():
    rng = np.random.default_rng(11)
    for k, dtype in enumerate((np.int32, np.uint16, np.uint32, np.int64)):
        lab = ndi.label(ndi.gaussian_filter(rng.random((60, 90)), 3) > 0.52)[0].astype(dtype)
        before = lab.copy()
        got = tracking.detect(lab, k)
        pd.testing.assert_frame_equal(got, _regionprops_loop(lab, k), check_exact=True)
        m = contact.measure_objects(lab, pixel_size_um=0.25)
        np.testing.assert_array_equal(m[["x_um", "y_um"]].to_numpy(), got[["x", "y"]].to_numpy() * 0.25)
        np.testing.assert_array_equal(m.area_um2.to_numpy(), got.area_px.to_numpy() * 0.25 ** 2)
        np.testing.assert_array_equal(lab, before)
    empty = contact.measure_objects(np.zeros((8, 8), np.int32), pixel_size_um=0.25)
    assert list(empty.columns) == contact.MEASURE_COLUMNS and empty.label.dtype == np.int64
    assert all(d == np.float64 for d in empty.dtypes.iloc[1:])
    assert tracking.detect(np.zeros((8, 8), np.int32), 3).dtypes.to_dict() == \
        _regionprops_loop(np.zeros((8, 8), np.int32), 3).dtypes.to_dict()


def test_top_bottom_matching_is_one_to_one_of_greatest_total_overlap():
    """Top 1 overlaps bottom 1 by 100 px and bottom 2 by 50; top 2 overlaps bottom 1 only (90 px).
    The greedy matching (top by top, greatest overlap first) paired 1-1 and left top 2 and bottom 2
    alone; the assignment of greatest total overlap pairs 1-2 and 2-1 (140 px against 100)."""
    t = np.zeros((40, 60), np.int32)
    b = np.zeros((40, 60), np.int32)
    t[5:15, 5:20], t[20:30, 5:14] = 1, 2
    b[5:15, 5:15], b[20:30, 5:14], b[5:15, 15:20] = 1, 1, 2
    tb = (t.copy(), b.copy())
    m = contact.match_top_bottom(t, b, pixel_size_um=1.0, max_distance_um=3.0)
    np.testing.assert_array_equal(t, tb[0])
    np.testing.assert_array_equal(b, tb[1])
    assert list(m.columns) == contact.MATCH_COLUMNS
    assert list(zip(m.label_top, m.label_bottom)) == [(1, 2), (2, 1)]
    np.testing.assert_allclose(m.area_ratio_bottom_over_top, [50 / 150, 190 / 90])
    # no overlap: the nearest centroids within max_distance_um, one to one; the rest alone
    t2, b2 = np.zeros((40, 60), np.int32), np.zeros((40, 60), np.int32)
    t2[5:10, 5:10], t2[5:10, 40:45] = 1, 2
    b2[5:10, 12:17], b2[30:35, 40:45] = 1, 2
    m = contact.match_top_bottom(t2, b2, pixel_size_um=1.0, max_distance_um=10.0)
    assert list(zip(m.label_top, m.label_bottom)) == [(1, 1), (2, 0), (0, 2)]
    assert m.area_ratio_bottom_over_top.iloc[1] == 0 and np.isnan(m.area_ratio_bottom_over_top.iloc[2])
    empty = contact.match_top_bottom(t2 * 0, b2 * 0, pixel_size_um=1.0)
    assert list(empty.columns) == contact.MATCH_COLUMNS and len(empty) == 0
    assert empty.label_top.dtype == int and empty.x_um.dtype == float


def test_border_labels_are_clear_border_s():
    """``border_labels`` is kept by hand (two lines, 0.06 ms on 1024 x 1024 against clear_border's
    9 ms, which relabels the image first); it names the labels clear_border clears."""
    from skimage.segmentation import clear_border

    rng = np.random.default_rng(5)
    for _ in range(5):
        lab = ndi.label(ndi.gaussian_filter(rng.random((50, 70)), 2.5) > 0.52)[0]
        assert contact.border_labels(lab) == {int(v) for v in np.unique(lab[clear_border(lab) != lab])}


def test_the_optional_area_checks_flag_a_merge_below_the_median_limit():
    """A track of one cell (area 245 px) merged with a neighbour for two frames (382 px, 1.56x: under
    the default 1.6x limit, the case of docs/investigations/2026-12-24-slow-peg-speed-error.md)."""
    import pandas as pd

    from cellwet.analysis.tracking import flag_encounters

    area = [245, 246, 244, 382, 383, 245, 247, 246]
    t = pd.DataFrame({"particle": 0, "frame": range(8), "x_um": [10.0 * i for i in range(8)], "y_um": 0.0,
                      "area_px": area})
    assert not flag_encounters(t, encounter_distance_um=12.0)["encounter"].any()
    flagged = flag_encounters(t, encounter_distance_um=12.0, merge_area_factor=1.3, min_area_factor=1 / 1.3,
                              area_jump_factor=1.3)["encounter"].to_numpy()
    assert flagged.tolist() == [False, False, False, True, True, True, False, False]
    assert t["area_px"].tolist() == area  # the caller's frame is not modified
