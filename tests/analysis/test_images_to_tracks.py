"""Analysis on constructed images with known answers, on the real sets, and error paths."""


import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet import CellwetError
from cellwet.analysis import tracking
from cellwet.analysis.contact import contact_areas, z_profile
from cellwet.analysis.io import open_stack, write_ome_tiff
from cellwet.analysis.pipeline import TrackSettings, filter_and_measure, read_manifest, track_file
from cellwet.analysis.segment import match_instances, segment
from cellwet.synth.experiment import render_dic
from cellwet.analysis.quality import real_data_dir

# the real sets, brought in by hand (docs/analysis.md, "The real sets"): $CELLWET_REAL_DATA
REAL = real_data_dir()
HAVE_REAL = REAL is not None and REAL.is_dir()


def disc_stack(rng, positions_px, shape=(120, 200), radius_px=8):
    """DIC-like frames of discs at given positions (frames x cells x 2, in px)."""
    frames = []
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    for pos in positions_px:
        opl = np.zeros(shape)
        for x, y in pos:
            opl += np.sqrt(np.clip(1 - ((xx - x) ** 2 + (yy - y) ** 2) / radius_px ** 2, 0, None)) * 10
        frames.append(render_dic(opl, rng=rng, pixel_size_um=1.0, background=np.ones(shape)))
    return np.stack(frames)


def test_moving_discs_give_their_velocities(tmp_path, rng):
    n_t, dt, px = 20, 15.0, 0.8
    v_px = np.array([[0.6, 0.0], [1.2, 0.3], [-0.5, 0.1]])  # px per frame
    start = np.array([[40.0, 30.0], [30.0, 90.0], [160.0, 60.0]])
    pos = [start + t * v_px for t in range(n_t)]
    stack = disc_stack(rng, pos)
    path = tmp_path / "discs.ome.tif"
    write_ome_tiff(path, stack, axes="TYX", pixel_size_um=px, frame_interval_s=dt)
    settings = TrackSettings(cell_diameter_um=12.8, max_step_um=4.0, encounter_distance_um=5.0)
    tracks, info = track_file(path, settings=settings)
    assert info["pixel_size_um"] == pytest.approx(px) and info["frame_interval_s"] == pytest.approx(dt)
    assert tracks["particle"].nunique() == 3
    seg, cells = filter_and_measure(tracks, settings=settings, frame_interval_s=dt)
    assert len(cells) == 3
    true_vx = v_px[:, 0] * px / dt
    got = np.sort(cells["vx_um_per_s"].to_numpy())
    np.testing.assert_allclose(got, np.sort(true_vx), atol=0.003)
    # deterministic ids
    tracks2, _ = track_file(path, settings=settings)
    pd.testing.assert_frame_equal(tracks, tracks2)


def test_touching_discs_are_flagged_and_cut():
    # two cells approach and meet at frame 10, then part
    rows = []
    for t in range(20):
        d = abs(t - 10) * 2.0 + 4.0
        rows += [(t, 50 - d / 2, 50.0, 100, 1), (t, 50 + d / 2, 50.0, 100, 2)]
    det = pd.DataFrame(rows, columns=tracking.DETECTION_COLUMNS)
    tr = tracking.add_physical(tracking.link(det, search_range_px=5), pixel_size_um=1.0,
                               frame_interval_s=15.0)
    flagged = tracking.flag_encounters(tr, encounter_distance_um=10.0)
    assert flagged.loc[flagged.frame == 10, "encounter"].all()
    assert not flagged.loc[flagged.frame == 0, "encounter"].any()
    seg = tracking.cut_segments(flagged, min_frames=5)
    assert not seg["encounter"].any()
    assert seg.groupby("segment").size().min() > 5


def test_chamber_ends_are_excluded():
    df = pd.DataFrame({"x_um": [5.0, 35.0, 100.0, 195.0], "y_um": 0.0})
    kept = tracking.exclude_chamber_ends(df, chamber_x0_um=0.0, chamber_length_um=220.0, margin_um=30.0)
    assert kept["x_um"].tolist() == [35.0, 100.0]
    with pytest.raises(CellwetError, match="chamber_length_um"):
        tracking.exclude_chamber_ends(df, chamber_x0_um=0, chamber_length_um=50.0, margin_um=30.0)


def ellipse_image(shape, cells, px, rng):
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]] * px
    img = np.full(shape, 100.0)
    for cx, cy, r in cells:
        img += 1500 * (((xx - cx) ** 2 + (yy - cy) ** 2) < r ** 2)
    return rng.poisson(img).astype(np.uint16)


def test_known_contact_areas(rng):
    px = 0.25
    top = ellipse_image((240, 240), [(15, 15, 5.0), (40, 40, 6.0)], px, rng)
    bot = ellipse_image((240, 240), [(15, 15, 4.0), (40, 40, 6.0)], px, rng)
    df = contact_areas(top, bot, pixel_size_um=px).sort_values("x_um")
    np.testing.assert_allclose(df["area_top_um2"], [np.pi * 25, np.pi * 36], rtol=0.06)
    np.testing.assert_allclose(df["area_ratio_bottom_over_top"], [16 / 25, 1.0], atol=0.05)
    np.testing.assert_allclose(df["area_ratio_top_over_bottom"] * df["area_ratio_bottom_over_top"], 1.0)


def test_z_profile_is_normalised():
    z = np.stack([np.full((10, 10), v) for v in (5.0, 2.0, 9.0)])
    z[:, :2, :2] = 0
    prof = z_profile(z, mask=z[0] > 0)
    assert prof["normalised"].max() == pytest.approx(1.0)
    assert prof["normalised"].idxmax() == 2


def test_empty_frame_has_no_cells():
    assert segment(np.zeros((50, 50)), modality="dic", pixel_size_um=1.0).max() == 0


def _dic_frame(rng, cells):
    """A synthetic DIC frame (0.8 um/px, uneven background) with cells at (x_um, y_um)."""
    from cellwet.synth.experiment import thickness_map

    shape = (90, 200)
    c = pd.DataFrame({"cell": range(len(cells)), "x_um": [p[0] for p in cells],
                      "y_um": [p[1] for p in cells]})
    opl, _ = thickness_map(shape, c, pixel_size_um=0.8, origin_um=(0.0, 0.0), diameter_um=10.0,
                           angles=np.zeros(len(cells)), elong=np.ones(len(cells)))
    bg = 1 + 0.15 * np.sin(np.linspace(0, 6, shape[1]))[None, :] + np.zeros(shape)
    return render_dic(opl, rng=rng, pixel_size_um=0.8, background=bg)


def test_noise_alone_is_not_segmented_into_cells(rng):
    """Otsu splits any histogram: on background and noise alone it used to return ~150 objects."""
    assert segment(_dic_frame(rng, []), modality="dic", pixel_size_um=0.8).max() == 0
    assert segment(_dic_frame(rng, [(80.0, 36.0)]), modality="dic", pixel_size_um=0.8).max() == 1


def test_stack_whose_cells_leave_is_tracked(tmp_path, rng):
    """Frames with no cells give empty, typed detections (they once turned the table to objects)."""
    frames = [_dic_frame(rng, [(60.0 + 30 * t, 36.0)]) for t in range(3)] + \
        [_dic_frame(rng, []) for _ in range(3)]
    path = tmp_path / "leave.ome.tif"
    write_ome_tiff(path, np.stack(frames), axes="TYX", pixel_size_um=0.8, frame_interval_s=15.0)
    tracks, info = track_file(path, settings=TrackSettings(max_step_um=40.0))
    assert info["empty_frames"] == 3 and tracks["frame"].max() == 2
    assert tracks["particle"].nunique() == 1 and tracks["x_um"].dtype == float
    np.testing.assert_allclose(np.diff(tracks["x_um"]), 30.0, atol=1.0)


def test_metadata_conflict_and_missing_values_are_errors(tmp_path, rng):
    path = tmp_path / "s.ome.tif"
    write_ome_tiff(path, rng.integers(0, 100, (3, 20, 20), dtype=np.uint16), axes="TYX",
                   pixel_size_um=0.5, frame_interval_s=15.0)
    st = open_stack(path)
    assert st.axes == "TYX" and st.pixel_size_um == pytest.approx(0.5)
    with pytest.raises(CellwetError, match="pixel size"):
        open_stack(path, pixel_size_um=0.8)
    plain = tmp_path / "plain.tif"
    tifffile.imwrite(plain, rng.integers(0, 100, (3, 20, 20), dtype=np.uint16), photometric="minisblack")
    with pytest.raises(CellwetError, match="--pixel-size-um"):
        open_stack(plain)
    with pytest.raises(CellwetError, match="--frame-interval-s"):
        open_stack(plain, pixel_size_um=1.0, require_time=True)
    corrupt = tmp_path / "bad.tif"
    corrupt.write_bytes(b"not a tiff at all")
    with pytest.raises(CellwetError, match="bad.tif"):
        open_stack(corrupt, pixel_size_um=1.0)
    with pytest.raises(CellwetError, match="no such file"):
        open_stack(tmp_path / "missing.tif")


def test_manifest_errors(tmp_path):
    m = tmp_path / "manifest.csv"
    m.write_text("path,kind\nx.tif,dic\n")
    with pytest.raises(CellwetError, match="missing column"):
        read_manifest(m)
    m.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                 "frame_interval_s\nx.tif,dic,1,5,PDMS,220,0.8,15\n")
    with pytest.raises(CellwetError, match="x.tif"):
        read_manifest(m)
    m.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                 "frame_interval_s\nx.tif,brightfield,1,5,PDMS,220,0.8,15\n")
    with pytest.raises(CellwetError, match="kind"):
        read_manifest(m)


def test_instance_matching_scores():
    t = np.zeros((20, 20), int)
    t[2:8, 2:8] = 1
    t[10:18, 10:18] = 2
    assert match_instances(t, t)["f1"] == 1.0
    p = np.zeros_like(t)
    p[2:8, 2:8] = 1
    r = match_instances(p, t)
    assert r["precision"] == 1.0 and r["recall"] == 0.5


@pytest.mark.skipif(not HAVE_REAL, reason="real sets not present: set CELLWET_REAL_DATA "
                    "(docs/analysis.md, 'The real sets')")
def test_real_phase_contrast_segmentation_floor():
    """Measured (python3 -m cellwet.analysis.quality): T98G set2 F1 0.32 / mean IoU 0.40
    (d = 50 um); C2C12 F1 0.34 (d = 15 um)."""
    from cellwet.analysis.quality import real_phase_quality

    r = {q["set"]: q for q in real_phase_quality(REAL)}
    assert r["T98G set2"]["f1"] >= 0.25 and r["T98G set2"]["mean_iou"] >= 0.3
    assert r["C2C12 (10 frames)"]["f1"] >= 0.3


@pytest.mark.skipif(not HAVE_REAL, reason="real sets not present: set CELLWET_REAL_DATA "
                    "(docs/analysis.md, 'The real sets')")
def test_t98g_tracks_agree_with_usiigaci_reference():
    """Measured: detection recall 0.58, precision 0.76 within 30 px, 97% of the reference's
    frame-to-frame links reproduced (the reference is Usiigaci's automated output, in um)."""
    from cellwet.analysis.quality import t98g_track_agreement

    r = t98g_track_agreement(REAL)
    assert r["recall"] >= 0.5 and r["precision"] >= 0.6
    assert r["link_agreement"] >= 0.9


def test_contact_outlines_enclose_the_measured_area(rng):
    px = 0.25
    top = ellipse_image((160, 160), [(20, 20, 6.0)], px, rng)
    bot = ellipse_image((160, 160), [(20, 20, 4.0)], px, rng)
    pairs, lines = contact_areas(top, bot, pixel_size_um=px, with_outlines=True)
    for surface, r in (("top", 6.0), ("bottom", 4.0)):
        o = lines[lines.surface == surface]
        x, y = o.x_um.to_numpy(), o.y_um.to_numpy()
        shoelace = 0.5 * abs(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1)))
        assert shoelace == pytest.approx(np.pi * r * r, rel=0.08)
