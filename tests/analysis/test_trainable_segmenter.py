"""The segmenter a lab trains (``cellwet train-segmenter``, ``segment --segmenter``, ``track
--segmenter``): on constructed phase-contrast-like frames with known masks it learns to find and
separate touching cells; the model folder records what it was trained on; another pixel size is
rescaled, a far one refused; and on the real annotated sets (when present) the held-out F1 stays
above the floor measured when it was built."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet.analysis import trainable
from cellwet.analysis.io import write_ome_tiff
from cellwet.analysis.segment import match_instances
from cellwet.cli import main
from cellwet.analysis.quality import real_data_dir

# the real sets, brought in by hand (docs/analysis.md, "The real sets"): $CELLWET_REAL_DATA
REAL = real_data_dir()
HAVE_REAL = REAL is not None and REAL.is_dir()
SHAPE = (128, 160)


def run(*args) -> int:
    return main([str(a) for a in args])


def scene(rng, *, n=9, radius=7.0, scale=1, shift=(0, 0)):
    """A phase-contrast-like frame (dark cells with a bright halo on a noisy background) and its
    instance labels; cells in pairs that touch. ``scale`` renders the same scene at a finer pixel."""
    h, w = SHAPE[0] * scale, SHAPE[1] * scale
    yy, xx = np.mgrid[0:h, 0:w] / scale
    lab = np.zeros((h, w), np.uint16)
    img = np.full((h, w), 100.0)
    k = 0
    for j in range(n):
        cy, cx = 22 + 42 * (j // 3) + shift[1], 25 + 55 * (j % 3) + shift[0]
        for dx in (-radius * 0.92, radius * 0.92):  # two discs overlapping by 8% of a diameter
            k += 1
            r2 = (xx - cx - dx) ** 2 + (yy - cy) ** 2
            inside = (r2 <= radius ** 2) & (lab == 0)
            lab[inside] = k
            img -= 30 * np.exp(-r2 / (2 * (0.6 * radius) ** 2))
            img += 40 * np.exp(-(np.sqrt(r2) - radius) ** 2 / 2.0)
    return img + rng.normal(0, 4, img.shape), lab


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory):
    rng = np.random.default_rng(3)
    d = tmp_path_factory.mktemp("train")
    for i in range(2):
        img, lab = scene(rng, shift=(3 * i, 2 * i))
        tifffile.imwrite(d / f"img{i}.tif", img.astype(np.float32))
        tifffile.imwrite(d / f"lab{i}.tif", lab)
    out = d / "model"
    assert run("train-segmenter", "--images", d / "img0.tif", d / "img1.tif", "--masks", d / "lab0.tif",
               d / "lab1.tif", "--pixel-size-um", 1.0, "--out", out) == 0
    return out


def test_model_folder_records_its_training(model_dir):
    meta = json.loads((model_dir / "model.json").read_text())
    assert (model_dir / "model.joblib").is_file()
    assert meta["pixel_size_um"] == 1.0 and meta["classes"] == ["background", "interior", "boundary"]
    assert meta["smooth_px"] == 1.5 and meta["seed"] == 0 and meta["features"]["local_std"] is True
    assert meta["seed_threshold"] == 0.6 and meta["seed_fraction"] == 0.1 and meta["augment"] == 1
    assert "ridges" not in meta["features"] and "dog" not in meta["features"]  # options, off by default
    assert meta["features"]["function"] == "skimage.feature.multiscale_basic_features"
    assert [Path(t["image"]).name for t in meta["training"]] == ["img0.tif", "img1.tif"]
    import hashlib

    for t in meta["training"]:
        assert t["masks_sha256"] == hashlib.sha256(Path(t["masks"]).read_bytes()).hexdigest()
    assert meta["versions"]["scikit-learn"] and meta["versions"]["scikit-image"] and meta["versions"]["cellwet"]
    assert meta["median_cell_area_um2"] == pytest.approx(np.pi * 7 ** 2, rel=0.1)


def test_trained_model_finds_and_separates_touching_cells(model_dir, tmp_path):
    img, lab = scene(np.random.default_rng(11), shift=(5, 4))  # an unseen frame
    pred = trainable.predict_labels(trainable.load_model(model_dir), img, pixel_size_um=1.0)
    r = match_instances(pred, lab)
    assert r["n_true"] == 18 and r["f1"] >= 0.9, r  # 9 touching pairs, each split in two


def test_segment_and_track_take_the_model(model_dir, tmp_path, capsys):
    rng = np.random.default_rng(5)
    frames, labs = zip(*(scene(rng, shift=(t, 0)) for t in range(6)))
    stack = tmp_path / "movie.ome.tif"
    write_ome_tiff(stack, np.stack(frames).astype(np.float32), axes="TYX", pixel_size_um=1.0, frame_interval_s=10.0)
    assert run("segment", stack, "--segmenter", model_dir, "--out", tmp_path / "seg") == 0
    written = tifffile.imread(tmp_path / "seg" / "labels.tif")
    assert written.shape == (6,) + SHAPE
    assert np.mean([match_instances(written[t], labs[t])["f1"] for t in range(6)]) >= 0.9
    rj = json.loads((tmp_path / "seg" / "run.json").read_text())
    assert rj["settings"]["segmenter"] == str(model_dir.resolve())
    assert str((model_dir / "model.joblib").resolve()) in rj["input_sha256"]
    assert run("track", stack, "--segmenter", model_dir, "--cell-diameter-um", 14, "--out", tmp_path / "tr") == 0
    tr = pd.read_csv(tmp_path / "tr" / "tracks.csv")
    assert tr.groupby("frame").size().eq(18).all()
    # track's labels.tif holds the same objects as segment's under their track's id (particle + 1),
    # segment's under per-frame ids: per frame the same partition of the pixels, the ids mapped one
    # to one (background to background)
    tracked = tifffile.imread(tmp_path / "tr" / "labels.tif")
    assert tracked.shape == written.shape
    for t in range(len(written)):
        pairs = np.unique(np.stack([written[t].ravel(), tracked[t].ravel()]), axis=1)
        assert len(set(pairs[0])) == len(set(pairs[1])) == pairs.shape[1]  # a bijection of the ids
        assert [0, 0] in pairs.T.tolist()
        rows = tr[tr.frame == t]
        assert set(pairs[1]) - {0} == set(rows.label)
        # tracks.csv's source_label is the id segment gave the object in this frame
        assert dict(zip(rows.label, rows.source_label)) == {int(b): int(a) for a, b in pairs.T if b}
    # one id per track, particle + 1, the same in every frame
    np.testing.assert_array_equal(tr.label, tr.particle + 1)
    assert tr.groupby("particle").label.nunique().eq(1).all()
    assert tr.particle.nunique() == 18  # the cells shift by 1 px a frame: each is one track throughout


def test_another_pixel_size_is_rescaled_a_far_one_refused(model_dir, tmp_path, capsys):
    img, lab = scene(np.random.default_rng(12), scale=2, shift=(2, 1))  # the same cells at 0.5 um/px
    pred = trainable.predict_labels(trainable.load_model(model_dir), img, pixel_size_um=0.5)
    assert pred.shape == img.shape
    assert match_instances(pred, lab)["f1"] >= 0.9
    tifffile.imwrite(tmp_path / "fine.tif", img.astype(np.float32))
    assert run("segment", tmp_path / "fine.tif", "--pixel-size-um", 0.1, "--cell-diameter-um", 14,
               "--segmenter", model_dir, "--out", tmp_path / "x") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "trained at 1 um" in err and "pixel size 0.1 um" in err


def test_bad_model_folder_and_mismatched_training_files_are_one_line(model_dir, tmp_path, capsys):
    assert run("segment", model_dir / "model.json", "--segmenter", tmp_path, "--out", tmp_path / "x") == 2
    assert "not a model folder" in capsys.readouterr().err
    img, lab = scene(np.random.default_rng(1))
    tifffile.imwrite(tmp_path / "i.tif", img.astype(np.float32))
    tifffile.imwrite(tmp_path / "m.tif", lab[:, :-3])
    assert run("train-segmenter", "--images", tmp_path / "i.tif", "--masks", tmp_path / "m.tif",
               "--pixel-size-um", 1, "--out", tmp_path / "mdl") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "m.tif" in err and "expected the image's" in err
    assert run("train-segmenter", "--images", tmp_path / "i.tif", "--masks", tmp_path / "m.tif", tmp_path / "i.tif",
               "--pixel-size-um", 1, "--out", tmp_path / "mdl") == 2
    assert "1 --images but 2 --masks" in capsys.readouterr().err


def test_model_folder_from_before_local_std_and_distance_seeds_still_segments(model_dir, tmp_path):
    """A model.json written before the local-std features, the distance-transform seeds and the
    seed threshold (no ``local_std``, ``ridges``, ``markers``, ``h_fraction``, ``fill_holes``,
    ``seed_threshold``, ``augment``) loads and predicts with the old features (the forest would
    refuse a different feature count) and the old watershed (seeds at p_interior > 1/2)."""
    import shutil

    old = tmp_path / "old_model"
    shutil.copytree(model_dir, old)
    meta = json.loads((old / "model.json").read_text())
    for k in ("markers", "h_fraction", "fill_holes", "seed_threshold", "augment"):
        meta.pop(k)
    for k in ("local_std", "ridges"):
        meta["features"].pop(k, None)
    meta.update(smooth_px=1.0, seed_fraction=0.2)  # what that version wrote
    # a forest on the old features (the fixture's has the current default ones)
    img0, lab0 = scene(np.random.default_rng(3))
    f_old, meta_old = trainable.train([img0], [lab0], pixel_size_um=1.0, rng=np.random.default_rng(0),
                                      local_std=False, n_estimators=20)
    import joblib

    joblib.dump(f_old, old / "model.joblib")
    meta["features"] = {k: v for k, v in meta_old["features"].items() if k != "local_std"}
    (old / "model.json").write_text(json.dumps(meta))
    img, lab = scene(np.random.default_rng(11), shift=(5, 4))
    pred = trainable.predict_labels(trainable.load_model(old), img, pixel_size_um=1.0)
    assert match_instances(pred, lab)["f1"] >= 0.9
    # its watershed is the old one: seeds at p_interior > 1/2, the threshold it was trained with
    forest, m = trainable.load_model(old)
    p = trainable.probabilities(forest, m, img, pixel_size_um=1.0)
    old_way = trainable.labels_from_probabilities(p, meta=dict(m, seed_threshold=0.5))
    np.testing.assert_array_equal(trainable.labels_from_probabilities(p, meta=m), old_way)
    assert trainable.features(trainable.normalise(img), pixel_size_um=1.0,
                              feature_params=m["features"]).shape[-1] == f_old.n_features_in_


def test_distance_seeds_split_cells_whose_interiors_touch():
    """Two discs whose interior probabilities merge into one peanut: the connected-interior seeds
    give one cell, the h-maxima of the interior's distance transform two."""
    yy, xx = np.mgrid[0:60, 0:90]
    a = (yy - 30) ** 2 + (xx - 30) ** 2 <= 15 ** 2
    b = (yy - 30) ** 2 + (xx - 56) ** 2 <= 15 ** 2
    p = np.zeros((60, 90, 3), np.float32)
    p[..., 0] = 1
    p[a | b] = (0, 1, 0)
    ring = (a | b) & ~ndi_erode(a | b)
    p[ring] = (0, 0, 1)
    meta = dict(work_pixel_size_um=1.0, median_cell_area_um2=float(a.sum()), seed_fraction=0.2,
                min_area_fraction=0.2)
    assert trainable.labels_from_probabilities(p, meta=meta).max() == 1
    two = trainable.labels_from_probabilities(p, meta=dict(meta, markers="distance", h_fraction=0.2))
    assert two.max() == 2
    assert two[30, 30] != two[30, 56] and two[30, 30] > 0 and two[30, 56] > 0


def test_optional_features_and_augmented_copies():
    """Each feature family adds its planes only when its flag is on (a model without the flag
    computes what it was trained on); the augmented copies keep image and labels aligned."""
    img, lab = scene(np.random.default_rng(2))
    a = trainable.normalise(img)
    fp = dict(sigma_min_um=1.0, sigma_max_um=8.0, num_sigma=5, local_std=True)
    n0 = trainable.features(a, pixel_size_um=1.0, feature_params=fp).shape[-1]
    assert trainable.features(a, pixel_size_um=1.0, feature_params=dict(fp, dog=True)).shape[-1] == n0 + 4
    assert trainable.features(a, pixel_size_um=1.0, feature_params=dict(fp, ridges=True)).shape[-1] == n0 + 12
    copies = trainable.augmented(a, lab, np.random.default_rng(0), 4)
    assert len(copies) == 4 and copies[0][0] is a
    for b, m in copies[1:]:
        assert b.shape[0] * b.shape[1] == a.size and m.shape == b.shape
        assert sorted(np.unique(m)) == sorted(np.unique(lab))  # flips/rotations move, never mix, cells
        cy, cx = np.argwhere(m == 1).mean(axis=0).round().astype(int)
        assert m[cy, cx] == 1


def ndi_erode(m):
    from scipy import ndimage as ndi

    return ndi.binary_erosion(m, iterations=2)


def test_cross_validation_scores_each_fold_on_the_left_out_image():
    from cellwet.analysis.quality import cross_validate_trained, cv_summary

    rng = np.random.default_rng(4)
    imgs, labs = zip(*(scene(rng, shift=(2 * i, i)) for i in range(3)))
    cv = cross_validate_trained({"scenes": (list(imgs), list(labs), 1.0)}, train_grid=[dict(n_estimators=15)],
                                post_grid=[dict(markers="interior"), dict(markers="distance", seed_fraction=0.1)])
    assert len(cv) == 6 and sorted(cv["fold"].unique()) == [0, 1, 2]
    assert cv["f1"].min() >= 0.8, cv
    summary = cv_summary(cv)
    assert len(summary) == 2 and summary["mean"].is_monotonic_decreasing


# ------------------------------------------------------------------ the real sets: the fixed split
# Regression floors, not targets: the held-out F1 measured once with the current defaults
# (docs/analysis.md, `python3 -m cellwet.analysis.quality --trained`: T98G set 3 0.532, C2C12 frames
# 5-9 0.403; the defaults before seed threshold 0.6 / seed fraction 0.1 / smoothing 1.5 px measured
# 0.435 / 0.389) minus a margin of 0.03 for library-version differences in the random forest and the
# resampling; the split is fixed here (T98G: train sets 1 and 2, evaluate set 3; C2C12: train frames
# 0-4, evaluate 5-9), seed 0. Slow (about 2-3 min on the shared 2-core machine): opt in with -m slow.
T98G_MEASURED, C2C12_MEASURED = 0.532, 0.403
MARGIN = 0.03


@pytest.mark.slow
@pytest.mark.skipif(not HAVE_REAL, reason="real sets not present: set CELLWET_REAL_DATA "
                    "(docs/analysis.md, 'The real sets')")
def test_real_sets_held_out_f1_floors():
    from cellwet.analysis.quality import trained_segmenter_quality

    t98g, c2c12 = trained_segmenter_quality(REAL, seed=0)
    assert t98g["f1"] >= T98G_MEASURED - MARGIN, t98g
    assert c2c12["f1"] >= C2C12_MEASURED - MARGIN, c2c12
    assert t98g["f1"] > t98g["f1_classical"]  # the reason the trainable segmenter exists


def test_manifest_segmenter_column_selects_the_model(model_dir, tmp_path, capsys):
    rng = np.random.default_rng(8)
    frames = [scene(rng, shift=(t, 0))[0] for t in range(8)]
    write_ome_tiff(tmp_path / "movie.ome.tif", np.stack(frames).astype(np.float32), axes="TYX",
                   pixel_size_um=1.0, frame_interval_s=10.0)
    head = "path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,frame_interval_s,segmenter\n"
    man = tmp_path / "manifest.csv"
    man.write_text(head + f"movie.ome.tif,phase,1,5,PDMS,300,,,{model_dir}\n")
    (tmp_path / "c.toml").write_text("[phase]\ncell_diameter_um = 14\n[phase.filters]\nend_margin_um = 0\n"
                                     "encounter_distance_um = 5\n")
    assert run("analyze", man, "--config", tmp_path / "c.toml", "--out", tmp_path / "an") == 0
    tr = pd.read_csv(tmp_path / "an" / "tracks.csv")
    assert tr.groupby("frame").size().eq(18).all()  # every touching cell found and kept, in each frame
    rj = json.loads((tmp_path / "an" / "run.json").read_text())
    assert str((model_dir / "model.joblib").resolve()) in rj["input_sha256"]
    man.write_text(head + "movie.ome.tif,phase,1,5,PDMS,300,,,no_model\n")
    assert run("analyze", man, "--out", tmp_path / "an2") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "row 2: segmenter 'no_model': no such model folder" in err


def test_sample_budget_is_split_across_frames_and_classes_and_jobs_change_nothing():
    """``samples`` is the whole training sample: split evenly over the classes and frames (sum
    exact, remainders spread), so many frames cost no more fitting than few; ``jobs`` threads give
    the same forest."""
    plan = trainable.sample_plan(7, 100)
    assert plan.sum() == 100 and plan.shape == (7, 3) and plan.max() - plan.min() <= 1
    assert (trainable.sample_plan(82, 100_000).sum(axis=0) == [33334, 33333, 33333]).all()
    rng = np.random.default_rng(5)
    pairs = [scene(rng, shift=(i % 3, i % 2)) for i in range(6)]
    imgs, labs = [p[0] for p in pairs], [p[1] for p in pairs]
    kw = dict(pixel_size_um=1.0, samples=3000, n_estimators=12)
    f1, m1 = trainable.train(imgs, labs, rng=np.random.default_rng(0), jobs=1, **kw)
    f2, m2 = trainable.train(imgs, labs, rng=np.random.default_rng(0), jobs=2, **kw)
    assert m1["n_training_pixels"] <= 3000 and m1["samples"] == 3000 and m1["n_training_frames"] == 6
    p = trainable.probabilities(f1, m1, imgs[0], pixel_size_um=1.0)
    np.testing.assert_array_equal(p, trainable.probabilities(f2, m2, imgs[0], pixel_size_um=1.0))
    assert trainable.train(imgs[:2], labs[:2], rng=np.random.default_rng(0), pixel_size_um=1.0, samples=900,
                           n_estimators=5)[1]["n_training_pixels"] <= 900


def test_train_segmenter_takes_the_budget_and_jobs_as_parameters(tmp_path):
    """``pipeline.train_segmenter(samples=, jobs=)``, what ``--samples`` and ``--jobs`` pass: the
    budget reaches model.json, jobs change nothing, and values the command line refuses are refused
    in one line."""
    from cellwet import CellwetError
    from cellwet.analysis.pipeline import train_segmenter

    img, lab = scene(np.random.default_rng(3))
    tifffile.imwrite(tmp_path / "i.tif", img.astype(np.float32))
    tifffile.imwrite(tmp_path / "m.tif", lab)
    common = dict(pixel_size_um=1.0, seed=1)
    res = train_segmenter([tmp_path / "i.tif"], [tmp_path / "m.tif"], out=tmp_path / "a", samples=900, jobs=2,
                          **common)
    assert res["n_pixels"] <= 900
    meta = json.loads((tmp_path / "a" / "model.json").read_text())
    assert meta["samples"] == 900 and meta["n_training_pixels"] == res["n_pixels"]
    train_segmenter([tmp_path / "i.tif"], [tmp_path / "m.tif"], out=tmp_path / "b", samples=900, **common)
    p = [trainable.probabilities(*trainable.load_model(tmp_path / d), img, pixel_size_um=1.0) for d in "ab"]
    np.testing.assert_array_equal(p[0], p[1])
    default = train_segmenter([tmp_path / "i.tif"], [tmp_path / "m.tif"], out=tmp_path / "c", **common)
    assert json.loads((tmp_path / "c" / "model.json").read_text())["samples"] == trainable.DEFAULT_SAMPLES
    assert default["n_pixels"] > 900
    for kw, msg in ((dict(samples=2), "--samples: expected an integer >= 3"),
                    (dict(samples=1.5e4), "--samples: expected an integer >= 3"),
                    (dict(jobs=0), "--jobs: expected an integer >= 1"),
                    (dict(jobs=True), "--jobs: expected an integer >= 1")):
        with pytest.raises(CellwetError, match=msg):
            train_segmenter([tmp_path / "i.tif"], [tmp_path / "m.tif"], out=tmp_path / "x", **common, **kw)
    assert not (tmp_path / "x").exists()
    assert not hasattr(trainable, "training_options")


def test_pixel_size_from_the_file_and_the_budget_in_help_and_output(tmp_path, capsys):
    """Without --pixel-size-um the images' metadata gives it; a file without one is refused, and so
    is --pixel-size-um disagreeing with the metadata (as track refuses both); --help states the
    sample budget's default and the run says what it sampled."""
    rng = np.random.default_rng(3)
    img, lab = scene(rng)
    write_ome_tiff(tmp_path / "i.ome.tif", img.astype(np.float32)[None], axes="TYX", pixel_size_um=1.0)
    write_ome_tiff(tmp_path / "m.ome.tif", lab[None], axes="TYX", pixel_size_um=1.0)
    assert run("train-segmenter", "--images", tmp_path / "i.ome.tif", "--masks", tmp_path / "m.ome.tif",
               "--samples", 3000, "--jobs", 2, "--out", tmp_path / "mdl") == 0
    out = capsys.readouterr().out
    assert "at 1 um/px (from the file metadata)" in out and "budget --samples 3000" in out
    assert json.loads((tmp_path / "mdl" / "model.json").read_text())["pixel_size_um"] == 1.0
    assert run("train-segmenter", "--images", tmp_path / "i.ome.tif", "--masks", tmp_path / "m.ome.tif",
               "--pixel-size-um", 0.5, "--out", tmp_path / "mdl2") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "i.ome.tif" in err and "metadata" in err
    tifffile.imwrite(tmp_path / "bare.tif", img.astype(np.float32))
    assert run("train-segmenter", "--images", tmp_path / "bare.tif", "--masks", tmp_path / "m.ome.tif",
               "--out", tmp_path / "mdl3") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bare.tif" in err and "--pixel-size-um" in err
    with pytest.raises(SystemExit):
        main(["train-segmenter", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"(default {trainable.DEFAULT_SAMPLES:,})" in text and "--jobs" in text
