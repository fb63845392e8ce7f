"""What ``cellwet track`` writes for other tools and what it reads from them: the object ``label``
per row of tracks.csv and the label stack ``labels.tif`` it refers to; tracking a user's own masks
(``--masks``, and the manifest's ``masks`` column); tracks.xml in TrackMate's format. Tiny
constructed stacks with known answers."""

import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet.analysis.io import open_stack, write_ome_tiff
from cellwet.cli import main
from cellwet.synth.experiment import render_dic

PX, DT = 0.8, 15.0
SHAPE = (100, 160)
N_T = 12


def run(*args) -> int:
    return main([str(a) for a in args])


# ------------------------------------------------------------------ segmented: label + labels.tif
def disc_movie(tmp_path):
    """Two DIC-like discs (radius 8 px) crossing a 100 x 160 frame over 10 frames."""
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    frames = []
    for t in range(10):
        opl = np.zeros(SHAPE)
        for x, y in ((40 + 1.3 * t, 30.0), (110 - 0.9 * t, 70.0)):
            opl += np.sqrt(np.clip(1 - ((xx - x) ** 2 + (yy - y) ** 2) / 8.0 ** 2, 0, None)) * 10
        frames.append(render_dic(opl, rng=rng, pixel_size_um=1.0, background=np.ones(SHAPE)))
    stack = tmp_path / "discs.ome.tif"
    write_ome_tiff(stack, np.stack(frames), axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    return stack


def test_label_column_points_into_labels_tif(tmp_path):
    stack = disc_movie(tmp_path)
    assert run("track", stack, "--out", tmp_path / "out", "--cell-diameter-um", 12.8) == 0
    tr = pd.read_csv(tmp_path / "out" / "tracks.csv")
    assert list(tr.columns) == ["frame", "x", "y", "particle", "t_s", "x_um", "y_um", "label", "area_px",
                                "source_label"]
    assert (tr.label == tr.particle + 1).all()  # one id per track in labels.tif
    assert len(tr) == 20 and tr.particle.nunique() == 2
    labels = tifffile.imread(tmp_path / "out" / "labels.tif")
    assert labels.shape == (10,) + SHAPE and labels.dtype == np.uint16
    at = labels[tr.frame, np.round(tr.y).astype(int), np.round(tr.x).astype(int)]
    np.testing.assert_array_equal(at, tr.label)
    assert (tr.label > 0).all()
    with open_stack(tmp_path / "out" / "labels.tif") as st:  # physical metadata travel with it
        assert st.pixel_size_um == pytest.approx(PX) and st.frame_interval_s == pytest.approx(DT)


def test_segment_writes_the_labels_track_masks_reads(tmp_path, capsys):
    stack = disc_movie(tmp_path)
    assert run("segment", stack, "--cell-diameter-um", 12.8, "--out", tmp_path / "seg") == 0
    assert "segmented 20 objects in 10 frames" in capsys.readouterr().out
    obj = pd.read_csv(tmp_path / "seg" / "objects.csv")
    labels = tifffile.imread(tmp_path / "seg" / "labels.tif")
    assert labels.shape == (10,) + SHAPE and len(obj) == 20
    assert obj.groupby("frame").size().eq(2).all()
    np.testing.assert_allclose(obj.x_um, obj.x * PX)
    np.testing.assert_allclose(obj.area_um2, obj.area_px * PX ** 2)
    for r in obj.itertuples():
        assert (labels[r.frame] == r.label).sum() == r.area_px
    # tracking segment's labels as --masks gives the same tracks as segmenting inside track
    assert run("track", stack, "--cell-diameter-um", 12.8, "--out", tmp_path / "direct") == 0
    assert run("track", stack, "--cell-diameter-um", 12.8, "--masks", tmp_path / "seg" / "labels.tif",
               "--out", tmp_path / "via_masks") == 0
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "via_masks" / "tracks.csv"),
                                  pd.read_csv(tmp_path / "direct" / "tracks.csv"))


# ------------------------------------------------------------------ bring your own masks
# three objects (an ellipse, a rectangle, a triangle) moving by whole pixels per frame, with ids a
# tracker might give (not sequential; one beyond uint16)
MOVES = {7: (1, 0), 42: (2, 1), 70000: (-1, 0)}  # px per frame (x, y)


def base_shapes():
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    return {7: ((xx - 50.5) / 7.0) ** 2 + ((yy - 20.0) / 4.5) ** 2 <= 1,
            42: (xx >= 55) & (xx <= 63) & (yy >= 40) & (yy <= 45),
            70000: (yy >= 70) & (yy <= 84) & (xx >= 110) & (xx - 110 <= (yy - 70))}


def known_masks():
    shapes = base_shapes()
    lab = np.zeros((N_T,) + SHAPE, dtype=np.uint32)
    for t in range(N_T):
        for k, m in shapes.items():
            dx, dy = MOVES[k]
            lab[t][np.roll(m, (t * dy, t * dx), axis=(0, 1))] = k
    return lab


def expected_centroids(lab):
    """(frame, label) -> (x, y) in px, as the mean of the object's pixel coordinates."""
    out = {}
    for t in range(lab.shape[0]):
        for k in np.unique(lab[t])[1:]:
            y, x = np.nonzero(lab[t] == k)
            out[(t, int(k))] = (x.mean(), y.mean())
    return out


@pytest.fixture
def masked(tmp_path):
    noise = np.random.default_rng(0).integers(90, 110, (N_T,) + SHAPE).astype(np.uint16)
    stack = tmp_path / "cells.ome.tif"
    write_ome_tiff(stack, noise, axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    lab = known_masks()
    tifffile.imwrite(tmp_path / "masks.tif", lab)
    return stack, tmp_path / "masks.tif", lab


def check_centroids(tr, lab):
    exp = expected_centroids(lab)
    assert len(tr) == len(exp) == 3 * N_T
    got = {(int(r.frame), int(r.source_label)): (r.x, r.y, r.x_um, r.y_um) for r in tr.itertuples()}
    assert set(got) == set(exp)
    for key, (x, y) in exp.items():
        gx, gy, gxu, gyu = got[key]
        assert gx == pytest.approx(x, abs=1e-9) and gy == pytest.approx(y, abs=1e-9)
        assert gxu == pytest.approx(x * PX, abs=1e-9) and gyu == pytest.approx(y * PX, abs=1e-9)
    assert tr.groupby("source_label").particle.nunique().eq(1).all()  # one track per object
    assert tr.groupby("particle").source_label.nunique().eq(1).all()
    assert (tr.label == tr.particle + 1).all()


def test_masks_are_tracked_with_their_exact_centroids(masked, tmp_path):
    stack, masks, lab = masked
    assert run("track", stack, "--masks", masks, "--out", tmp_path / "out") == 0
    tr = pd.read_csv(tmp_path / "out" / "tracks.csv")
    check_centroids(tr, lab)
    written = tifffile.imread(tmp_path / "out" / "labels.tif")
    # the masks' objects under their tracks' ids (particle + 1: 1..3, so uint16 though 70000 was given)
    assert written.dtype == np.uint16
    track_id = dict(zip(tr.source_label, tr.label))
    np.testing.assert_array_equal(written, np.vectorize(lambda v: track_id.get(v, 0))(lab))
    cells = pd.read_csv(tmp_path / "out" / "cells.csv").sort_values("vx_um_per_s")
    np.testing.assert_allclose(cells.vx_um_per_s, np.array([-1, 1, 2]) * PX / DT, atol=1e-12)


def test_masks_from_a_folder_of_frames_in_natural_order(masked, tmp_path):
    stack, _, lab = masked
    folder = tmp_path / "mask_frames"
    folder.mkdir()
    for t in range(N_T):  # t1 ... t12: natural order puts t10 after t9
        tifffile.imwrite(folder / f"mask_t{t + 1}.tif", lab[t])
    assert run("track", stack, "--masks", folder, "--out", tmp_path / "out") == 0
    check_centroids(pd.read_csv(tmp_path / "out" / "tracks.csv"), lab)


@pytest.mark.parametrize("bad, words", [
    (lambda lab: lab[:-1], "expected the stack's T x Y x X = 12 x 100 x 160"),
    (lambda lab: lab[:, :, :-4], "expected the stack's T x Y x X = 12 x 100 x 160"),
    (lambda lab: lab.astype(np.float32), "float32 image is not a label image"),
])
def test_bad_masks_are_refused_in_one_line(masked, tmp_path, capsys, bad, words):
    stack, _, lab = masked
    path = tmp_path / "bad_masks.tif"
    tifffile.imwrite(path, bad(lab))
    assert run("track", stack, "--masks", path, "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and words in err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("extra, words", [
    (["--shear-angle-deg", "30"], "--shear-angle-deg: an option of the segmentation, which --masks replaces"),
    (["--dic-method", "texture"], "--dic-method: an option of the segmentation, which --masks replaces"),
    (["--segmenter", "cellpose"], "--segmenter cellpose: the segmentation is replaced by --masks"),
])
def test_segmentation_options_with_masks_are_refused_not_ignored(masked, tmp_path, capsys, extra, words):
    """With --masks nothing is segmented: a segmentation option would do nothing and be recorded in
    run.json as if used, so it is refused in one line."""
    stack, masks, _ = masked
    assert run("track", stack, "--masks", masks, *extra, "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and not (tmp_path / "out").exists()


def test_track_stack_refuses_masks_with_a_segmenter(masked, tmp_path):
    """The library call refuses what the CLI refuses: masks and a segmenter other than the
    classical one (whose result the masks would silently replace)."""
    from cellwet import CellwetError
    from cellwet.analysis.pipeline import track_stack

    stack, masks, _ = masked
    with pytest.raises(CellwetError, match="--segmenter cellpose: the segmentation is replaced by --masks"):
        track_stack(str(stack), out=str(tmp_path / "out"), masks=str(masks), segmenter="cellpose")
    assert not (tmp_path / "out").exists()


def test_analyze_uses_the_manifest_masks_column(masked, tmp_path):
    stack, masks, lab = masked
    (tmp_path / "sub").mkdir()
    man = tmp_path / "sub" / "manifest.csv"
    man.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                   f"frame_interval_s,masks\n../{stack.name},dic,1,5,PDMS,128,,,../{masks.name}\n")
    assert run("analyze", man, "--out", tmp_path / "an") == 0
    cells = pd.read_csv(tmp_path / "an" / "cells.csv").sort_values("vx_um_per_s")
    assert len(cells) == 3
    np.testing.assert_allclose(cells.vx_um_per_s, np.array([-1, 1, 2]) * PX / DT, atol=1e-12)
    tr = pd.read_csv(tmp_path / "an" / "tracks.csv")
    assert len(tr) == 3 * N_T and set(tr.source_label) == set(MOVES)
    assert (tr.label == tr.particle + 1).all()
    exp = expected_centroids(lab)
    for r in tr.itertuples():  # the kept positions are the masks' centroids
        assert (r.x, r.y) == pytest.approx(exp[(r.frame, r.source_label)], abs=1e-9)
    man.write_text("path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,"
                   f"frame_interval_s,masks\n../{stack.name},dic,1,5,PDMS,128,,,../missing.tif\n")
    assert run("analyze", man, "--out", tmp_path / "an2") == 2


# ------------------------------------------------------------------ TrackMate XML
def test_tracks_xml_reads_back_as_trackmate(masked, tmp_path):
    import xml.etree.ElementTree as ET

    stack, _, lab = masked
    lab = lab.copy()
    lab[5][lab[5] == 42] = 0  # object 42 is missed in frame 5: the linker bridges the gap
    tifffile.imwrite(tmp_path / "gap.tif", lab)
    assert run("track", stack, "--masks", tmp_path / "gap.tif", "--out", tmp_path / "out") == 0
    tr = pd.read_csv(tmp_path / "out" / "tracks.csv")
    assert len(tr) == 3 * N_T - 1 and tr.particle.nunique() == 3

    root = ET.parse(tmp_path / "out" / "tracks.xml").getroot()
    assert root.tag == "TrackMate" and root.get("version")
    model = root.find("Model")
    assert model.get("spatialunits") == "micron" and model.get("timeunits") == "sec"
    all_spots = model.find("AllSpots")
    spots = {}
    for sif in all_spots.findall("SpotsInFrame"):
        for sp in sif.findall("Spot"):
            assert sp.get("FRAME") == sif.get("frame")
            assert sp.get("POSITION_Z") == "0" and sp.get("VISIBILITY") == "1"
            assert float(sp.get("RADIUS")) > 0 and sp.get("QUALITY") is not None and sp.get("name")
            spots[int(sp.get("ID"))] = (int(sp.get("FRAME")), float(sp.get("POSITION_X")),
                                        float(sp.get("POSITION_Y")), float(sp.get("POSITION_T")))
    assert int(all_spots.get("nspots")) == len(spots) == len(tr)
    # each spot is one row of tracks.csv, in um and s
    row_of = {}
    for sid, (f, x, y, t) in spots.items():
        hit = tr[(tr.frame == f) & np.isclose(tr.x_um, x, rtol=0, atol=1e-9)
                 & np.isclose(tr.y_um, y, rtol=0, atol=1e-9)]
        assert len(hit) == 1 and hit.t_s.iloc[0] == pytest.approx(t)
        row_of[sid] = hit.index[0]
    assert sorted(row_of.values()) == list(tr.index)
    # one track per particle, its edges linking the particle's consecutive spots
    tracks_el = model.find("AllTracks").findall("Track")
    assert len(tracks_el) == 3
    for el in tracks_el:
        edges = [(int(e.get("SPOT_SOURCE_ID")), int(e.get("SPOT_TARGET_ID"))) for e in el.findall("Edge")]
        pids = {tr.particle[row_of[s]] for e in edges for s in e}
        assert pids == {int(el.get("TRACK_ID"))} and el.get("name")
        rows = tr[tr.particle == int(el.get("TRACK_ID"))].sort_values("frame")
        assert len(edges) == len(rows) - 1
        chain = [(tr.frame[row_of[a]], tr.frame[row_of[b]]) for a, b in edges]
        assert sorted(chain) == list(zip(rows.frame[:-1], rows.frame[1:]))
        if tr.source_label[row_of[edges[0][0]]] == 42:
            assert (4, 6) in chain  # the bridged gap is one edge
    filtered = {int(e.get("TRACK_ID")) for e in model.find("FilteredTracks").findall("TrackID")}
    assert filtered == {int(el.get("TRACK_ID")) for el in tracks_el}
    img = root.find("Settings").find("ImageData")
    assert float(img.get("pixelwidth")) == pytest.approx(PX) == float(img.get("pixelheight"))
    assert float(img.get("timeinterval")) == pytest.approx(DT)
    assert (int(img.get("width")), int(img.get("height")), int(img.get("nframes"))) == (160, 100, N_T)


def test_trackmate_tree_leaves_the_table_alone_and_takes_an_empty_one():
    from cellwet.analysis.trackmate import trackmate_tree

    tr = pd.DataFrame({"frame": [1, 0, 0], "particle": [0, 0, 1], "x_um": [2.0, 1.0, 9.0],
                       "y_um": [0.5, 0.5, 3.0], "t_s": [15.0, 0.0, 0.0], "area_px": [50.0, 50.0, 20.0]})
    before = tr.copy()
    root = trackmate_tree(tr, pixel_size_um=0.5, frame_interval_s=15.0, frame_shape=(20, 30),
                          n_frames=2).getroot()
    pd.testing.assert_frame_equal(tr, before)
    assert root.find("Model/AllSpots").get("nspots") == "3"
    (track,) = root.findall("Model/AllTracks/Track")  # particle 1, one spot, makes no track
    (edge,) = track.findall("Edge")
    src = root.find(f".//Spot[@ID='{edge.get('SPOT_SOURCE_ID')}']")
    dst = root.find(f".//Spot[@ID='{edge.get('SPOT_TARGET_ID')}']")
    assert (src.get("FRAME"), dst.get("FRAME")) == ("0", "1")
    # RADIUS: the circle of the object's area, 50 px at 0.5 um
    assert float(src.get("RADIUS")) == pytest.approx(np.sqrt(50 * 0.25 / np.pi))
    empty = trackmate_tree(tr.iloc[0:0], pixel_size_um=0.5, frame_interval_s=15.0,
                           frame_shape=(20, 30), n_frames=2).getroot()
    assert empty.find("Model/AllSpots").get("nspots") == "0"
    assert empty.findall("Model/AllTracks/Track") == []


# ------------------------------------------------------------------ --linker laptrack
def test_laptrack_linker_gives_the_trackpy_tracks_on_known_masks(masked, tmp_path):
    pytest.importorskip("laptrack")
    stack, _, lab = masked
    lab = lab.copy()
    lab[5][lab[5] == 42] = 0  # a missed frame: both linkers bridge it (gap_frames = 2)
    lab[6:9][lab[6:9] == 7] = 0  # three missed frames: more than either bridges
    tifffile.imwrite(tmp_path / "gaps.tif", lab)
    out = {}
    for linker in ("trackpy", "laptrack"):
        assert run("track", stack, "--masks", tmp_path / "gaps.tif", "--linker", linker,
                   "--out", tmp_path / linker) == 0
        out[linker] = pd.read_csv(tmp_path / linker / "tracks.csv")
    lt = out["laptrack"]
    assert lt.particle.nunique() == 4  # 42 bridged, 7 split in two, 70000 whole
    assert lt[lt.source_label == 42].particle.nunique() == 1 and lt[lt.source_label == 7].particle.nunique() == 2
    pd.testing.assert_frame_equal(lt, out["trackpy"])
    import json

    assert json.loads((tmp_path / "laptrack" / "run.json").read_text())["settings"]["linker"] == "laptrack"


def test_laptrack_missing_is_one_line(masked, tmp_path, capsys, monkeypatch):
    import sys

    stack, masks, _ = masked
    monkeypatch.setitem(sys.modules, "laptrack", None)  # import laptrack -> ImportError
    assert run("track", stack, "--masks", masks, "--linker", "laptrack", "--out", tmp_path / "o") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'cellwet[laptrack]'" in err
    assert not (tmp_path / "o").exists()
