"""The DIC segmentation that integrates the shear relief back to a thickness (dic_method
"reconstruct"): properties on rendered images with known answers, and the options' error paths
(the contact footprint's edge: test_footprint_edge.py)."""

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.analysis.segment import match_instances, reconstruct_thickness, segment
from cellwet.synth.experiment import render_dic, thickness_map

PX = 0.8


def dic_frame(rng, cells, shape=(90, 240), delta_n=0.6):
    """A frame as the bundle's renderer draws it (45 deg shear, uneven background, shot and read
    noise) of elliptical domes (x_um, y_um, angle, elongation; 10 um diameter, ``delta_n`` um of
    optical path at the centre). Returns (image, true labels, optical thickness)."""
    c = pd.DataFrame({"cell": range(len(cells)), "x_um": [p[0] for p in cells], "y_um": [p[1] for p in cells]})
    opl, lab = thickness_map(shape, c, pixel_size_um=PX, origin_um=(0.0, 0.0), diameter_um=10.0,
                             angles=np.array([p[2] for p in cells]), elong=np.array([p[3] for p in cells]))
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    bg = 1 + 0.15 * np.sin(2 * np.pi * xx / shape[1]) + 0.1 * yy / shape[0]
    return render_dic(delta_n * opl, rng=rng, pixel_size_um=PX, background=bg), lab, opl


CELLS = [(40.0, 45.0, 0.3, 1.0), (140.0, 45.0, 0.2, 1.7)]  # a round cell and one 17 x 6 um


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reconstruction_recovers_each_cell_and_its_area(seed):
    """Integrating the relief gives each cell as one positive blob: one object per cell, matched
    with IoU >= 0.75 (measured 0.81-0.85 over seeds 0-4; the local-texture method 0.45-0.56, and it
    cut the round cell in two in 2 of 5 seeds), its area within 25% of the true footprint
    (measured +3% to +20%: the 0.6 um blur of the renderer and the 1 um smoothing widen the blob),
    and the reconstructed thickness is positive where the cell is thickest."""
    rng = np.random.default_rng(seed)
    img, truth, opl = dic_frame(rng, CELLS)
    lab = segment(img, modality="dic", pixel_size_um=PX, dic_method="reconstruct")
    r = match_instances(lab, truth)
    assert lab.max() == 2 and r["f1"] == 1.0 and r["mean_iou"] >= 0.75
    for j in (1, 2):
        got = lab[truth == j]
        ours = np.bincount(got[got > 0]).argmax()
        assert abs((lab == ours).sum() / (truth == j).sum() - 1) < 0.25
    o = reconstruct_thickness(img, pixel_size_um=PX)
    med = np.median(o)
    for j in (1, 2):
        core = (truth == j) & (opl > 0.9 * opl[truth == j].max())
        assert o[core].mean() > med + 10 * np.median(np.abs(o - med))


def test_texture_method_scores_lower_on_the_same_frames():
    """The local-texture method on the same three frames: mean IoU below the reconstruction's."""
    ious = {"reconstruct": [], "texture": []}
    for seed in range(3):
        img, truth, _ = dic_frame(np.random.default_rng(seed), CELLS)
        for m in ious:
            ious[m].append(match_instances(segment(img, modality="dic", pixel_size_um=PX, dic_method=m),
                                           truth)["mean_iou"])
    assert np.mean(ious["reconstruct"]) > np.mean(ious["texture"]) + 0.15


def test_the_shear_angle_matters_and_a_wrong_axis_is_refused():
    """Integrating along the wrong axis does worse: 15 degrees off (30 for the renderer's 45) lowers
    the IoU (measured 0.73-0.77 against 0.81-0.85). Across the relief (-45) or against it (225: the
    cells come out negative) the reconstruction lies more below the background than above it,
    which cells cannot do: refused in one line naming the option."""
    img, truth, _ = dic_frame(np.random.default_rng(3), CELLS)

    def iou_f1(angle):
        r = match_instances(segment(img, modality="dic", pixel_size_um=PX, shear_angle_deg=angle), truth)
        return r["mean_iou"], r["f1"]

    right, off = iou_f1(45.0), iou_f1(30.0)
    assert off[0] < right[0] - 0.03 and off[1] == 1.0
    for wrong in (-45.0, 225.0):
        with pytest.raises(CellwetError, match="shear_angle_deg = .*the shear direction is likely reversed"):
            segment(img, modality="dic", pixel_size_um=PX, shear_angle_deg=wrong)


def test_touching_cells_are_two_and_noise_is_none():
    """Two round cells 10.5 um apart (their footprints touch) are split at the saddle of the
    thickness; a frame of background and noise alone has no cell."""
    for seed in range(3):
        rng = np.random.default_rng(seed)
        img, truth, _ = dic_frame(rng, [(60.0, 45.0, 0.0, 1.0), (70.5, 45.0, 0.0, 1.0)])
        lab = segment(img, modality="dic", pixel_size_um=PX)
        assert lab.max() == 2 and match_instances(lab, truth)["f1"] == 1.0
        empty, _, _ = dic_frame(rng, [])
        assert segment(empty, modality="dic", pixel_size_um=PX).max() == 0


def test_the_caller_s_array_is_not_modified():
    img, _, _ = dic_frame(np.random.default_rng(4), CELLS)
    for a in (img, img.astype(np.float64)):
        before = a.copy()
        reconstruct_thickness(a, pixel_size_um=PX)
        segment(a, modality="dic", pixel_size_um=PX)
        np.testing.assert_array_equal(a, before)


def test_dic_options_are_checked():
    img = np.random.default_rng(0).poisson(2000, (40, 40)).astype(np.uint16)
    with pytest.raises(CellwetError, match="dic_method"):
        segment(img, modality="dic", pixel_size_um=PX, dic_method="fourier")
    with pytest.raises(CellwetError, match="shear_angle_deg"):
        segment(img, modality="dic", pixel_size_um=PX, shear_angle_deg=float("nan"))


def test_track_and_segment_take_the_dic_options(tmp_path, capsys):
    """--dic-method and --shear-angle-deg reach the segmentation (recorded in run.json); an option
    that would do nothing (another modality, another segmenter, a shear angle for the texture
    method) is refused in one line."""
    import json

    from cellwet.analysis.io import write_ome_tiff
    from cellwet.cli import main

    rng = np.random.default_rng(5)
    frames = [dic_frame(rng, [(40.0 + 2 * t, 45.0, 0.3, 1.0), (140.0 + 2 * t, 45.0, 0.2, 1.7)])[0]
              for t in range(8)]
    stack = tmp_path / "dic.ome.tif"
    write_ome_tiff(stack, np.stack(frames), axes="TYX", pixel_size_um=PX, frame_interval_s=15.0)

    def run(*args):
        return main([str(a) for a in args])

    assert run("segment", stack, "--out", tmp_path / "right") == 0
    assert "segmented 16 objects in 8 frames" in capsys.readouterr().out
    rj = json.loads((tmp_path / "right" / "run.json").read_text())
    assert rj["settings"]["dic_method"] == "reconstruct" and rj["settings"]["shear_angle_deg"] == 45.0
    assert run("segment", stack, "--shear-angle-deg", -45, "--out", tmp_path / "wrong") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the shear direction is likely reversed" in err[0] and not (tmp_path / "wrong").exists()
    assert run("track", stack, "--dic-method", "texture", "--out", tmp_path / "tex") == 0
    assert json.loads((tmp_path / "tex" / "run.json").read_text())["settings"]["dic_method"] == "texture"
    capsys.readouterr()
    for bad, words in ((["--modality", "phase", "--dic-method", "texture"], "an option of --modality dic"),
                       (["--dic-method", "texture", "--shear-angle-deg", "30"], "an option of --dic-method "
                        "reconstruct"),
                       (["--segmenter", str(tmp_path), "--dic-method", "texture"], "an option of the classical")):
        for cmd in ("track", "segment"):
            assert run(cmd, stack, *bad, "--out", tmp_path / "bad") == 2
            err = capsys.readouterr().err.strip()
            assert len(err.splitlines()) == 1 and words in err, err
            assert not (tmp_path / "bad").exists()
    with pytest.raises(SystemExit):  # argparse's own refusal
        run("segment", stack, "--shear-angle-deg", "nan", "--out", tmp_path / "bad")
    assert "--shear-angle-deg: expected a finite number, got 'nan'" in capsys.readouterr().err
