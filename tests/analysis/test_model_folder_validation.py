"""Issue 29: model folders and training inputs are not trusted, and a T x Z x Y x X stack is read
at a chosen z slice or projection. Each refusal is one line naming the file and the key or option
(exit 2); a valid model folder segments as before; ``--z`` / ``--z-project`` give the expected
plane and are recorded in run.json."""

import json
import shutil

import joblib
import numpy as np
import pytest
import tifffile
from PIL import Image

from cellwet.analysis import trainable
from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main

from test_trainable_segmenter import scene


def run(*args) -> int:
    return main([str(a) for a in args])


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    return err


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A model folder of train-segmenter (defaults, seed 0) and an unseen frame."""
    rng = np.random.default_rng(3)
    d = tmp_path_factory.mktemp("m29")
    img, lab = scene(rng)
    tifffile.imwrite(d / "img.tif", img.astype(np.float32))
    tifffile.imwrite(d / "lab.tif", lab)
    assert run("train-segmenter", "--images", d / "img.tif", "--masks", d / "lab.tif", "--pixel-size-um", 1,
               "--out", d / "model") == 0
    test, _ = scene(np.random.default_rng(11), shift=(5, 4))
    tifffile.imwrite(d / "test.tif", test.astype(np.float32))
    return d


def edited(trained, tmp_path, edit):
    m = tmp_path / "edited"
    shutil.copytree(trained / "model", m)
    meta = json.loads((m / "model.json").read_text())
    edit(meta)
    (m / "model.json").write_text(json.dumps(meta))
    return m


def test_a_valid_model_folder_segments_as_the_unchecked_model_did(trained, tmp_path):
    """The checks leave a valid folder's result as it was: the labels equal those of the forest and
    model.json used directly (no validation), pixel for pixel."""
    assert run("segment", trained / "test.tif", "--pixel-size-um", 1, "--segmenter", trained / "model",
               "--out", tmp_path / "s") == 0
    written = tifffile.imread(tmp_path / "s" / "labels.tif")
    forest = joblib.load(trained / "model" / "model.joblib")
    meta = json.loads((trained / "model" / "model.json").read_text())
    direct = trainable.predict_labels((forest, meta), tifffile.imread(trained / "test.tif"), pixel_size_um=1.0)
    assert direct.max() == 18
    np.testing.assert_array_equal(written.reshape(direct.shape), direct)


def _set(path, value):
    def edit(meta):
        d = meta
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value
    return edit


@pytest.mark.parametrize("key, value, expected", [
    ("median_cell_area_um2", -3, "expected a positive number, got -3"),
    ("median_cell_area_um2", "3", 'expected a positive number, got "3"'),
    ("median_cell_area_um2", None, "expected a positive number, got null"),
    ("pixel_size_um", -0.5, "expected a positive number, got -0.5"),
    ("work_pixel_size_um", 0.25, "expected at least pixel_size_um"),
    ("seed_fraction", "0.1", "expected a number from 0 to 1"),
    ("min_area_fraction", -1, "expected a number from 0 to 1"),
    ("smooth_px", None, "expected a number >= 0, got null"),
    ("seed_threshold", 1.5, "expected a number between 0 and 1"),
    ("markers", "blobs", 'expected "interior" or "distance"'),
    ("fill_holes", "yes", "expected true or false"),
    ("features.num_sigma", 2.5, "expected an integer >= 1, got 2.5"),
    ("features.sigma_min_um", None, "expected a positive number, got null"),
    ("features.sigma_max_um", 0.5, "expected at least features.sigma_min_um"),
    ("features.intensity", False, "expected true"),
    ("forest.n_estimators", 0, "expected an integer >= 1"),
])
def test_a_wrong_value_in_model_json_is_refused_naming_the_file_and_key(trained, tmp_path, capsys, key, value,
                                                                        expected):
    m = edited(trained, tmp_path, _set(key.split("."), value))
    assert run("segment", trained / "test.tif", "--pixel-size-um", 1, "--segmenter", m, "--out", tmp_path / "o") == 2
    err = one_line(capsys)
    assert f"{m / 'model.json'}: key {key}: {expected}" in err, err
    assert not (tmp_path / "o").exists()


def test_unknown_missing_and_mismatched_keys_are_refused(trained, tmp_path, capsys):
    m = edited(trained, tmp_path, _set(["seed_fracton"], 0.1))
    assert run("segment", trained / "test.tif", "--pixel-size-um", 1, "--segmenter", m, "--out", tmp_path / "o") == 2
    err = one_line(capsys)
    assert f"{m / 'model.json'}: unknown key seed_fracton" in err
    shutil.rmtree(m)
    m = edited(trained, tmp_path, lambda meta: meta.pop("median_cell_area_um2"))
    assert run("segment", trained / "test.tif", "--pixel-size-um", 1, "--segmenter", m, "--out", tmp_path / "o") == 2
    assert "model.json: key median_cell_area_um2 is missing" in one_line(capsys)
    # feature settings that no longer match the saved forest (25 features: 5 scales, local std)
    for edit, n in ((_set(["features", "local_std"], False), 20), (_set(["features", "dog"], True), 29),
                    (_set(["features", "num_sigma"], 4), 20)):
        shutil.rmtree(m)
        m = edited(trained, tmp_path, edit)
        assert run("track", trained / "test.tif", "--pixel-size-um", 1, "--frame-interval-s", 5, "--segmenter", m,
                   "--out", tmp_path / "o") == 2
        err = one_line(capsys)
        assert f"{m / 'model.json'}: key features: its settings give {n} features per pixel" in err, err
        assert "trained on 25" in err


def test_model_json_edited_after_a_load_is_checked_again(trained, tmp_path):
    m = edited(trained, tmp_path, lambda meta: None)
    trainable.load_model(m)
    meta = json.loads((m / "model.json").read_text())
    meta["median_cell_area_um2"] = -3
    (m / "model.json").write_text(json.dumps(meta))
    with pytest.raises(Exception, match="key median_cell_area_um2: expected a positive number, got -3"):
        trainable.load_model(m)


def test_a_forest_that_never_saw_a_class_is_refused(trained, tmp_path, capsys):
    from sklearn.ensemble import RandomForestClassifier

    m = edited(trained, tmp_path, lambda meta: None)
    rng = np.random.default_rng(0)
    forest = RandomForestClassifier(n_estimators=2, random_state=0).fit(rng.normal(size=(40, 25)),
                                                                        np.arange(40) % 2)
    joblib.dump(forest, m / "model.joblib")
    assert run("segment", trained / "test.tif", "--pixel-size-um", 1, "--segmenter", m, "--out", tmp_path / "o") == 2
    err = one_line(capsys)
    assert f"{m / 'model.joblib'}: the forest knows the classes [0, 1]" in err


def test_n_features_counts_what_features_computes():
    a = trainable.normalise(scene(np.random.default_rng(2))[0])
    for n in (1, 2, 5):
        for extra in ({}, dict(local_std=True), dict(dog=True), dict(ridges=True),
                      dict(local_std=True, dog=True, ridges=True)):
            fp = dict(sigma_min_um=1.0, sigma_max_um=8.0, num_sigma=n, **extra)
            assert trainable.features(a, pixel_size_um=1.0, feature_params=fp).shape[-1] == trainable.n_features(fp)


# ------------------------------------------------------------------ training inputs
@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    img, lab = scene(np.random.default_rng(3))
    tifffile.imwrite(d / "img.tif", img.astype(np.float32))
    tifffile.imwrite(d / "lab.tif", lab)
    tifffile.imwrite(d / "neg.tif", np.where(lab > 0, -lab.astype(np.int32), 0).astype(np.int32))
    tifffile.imwrite(d / "empty.tif", np.zeros_like(lab))
    lab15 = np.where(lab <= 15, lab, 0).astype(np.uint8)
    Image.fromarray(lab15).save(d / "lab.jpg", quality=90)
    tifffile.imwrite(d / "labjpeg.tif", lab15, compression="jpeg")
    nan = img.astype(np.float32)
    nan[5, 7] = np.nan
    tifffile.imwrite(d / "nan.tif", nan)
    dot = np.zeros_like(lab)
    dot[40, 40] = 1
    tifffile.imwrite(d / "dot.tif", dot)
    tifffile.imwrite(d / "u16.tif", np.clip(img, 0, None).astype(np.uint16))
    # cells tiling the whole frame: no background pixel to learn from
    yy, xx = np.mgrid[0:lab.shape[0], 0:lab.shape[1]]
    tifffile.imwrite(d / "tiles.tif", (1 + yy // 16 * 10 + xx // 16).astype(np.uint16))
    return d


@pytest.mark.parametrize("images, masks, extra, expected", [
    ("img.tif", "neg.tif", [], "neg.tif: labels range -18..0; expected ids 0 (background)"),
    ("img.tif", "empty.tif", [], "empty.tif: the masks hold no objects"),
    ("img.tif", "lab.jpg", [], "lab.jpg: a label image saved as JPEG, a lossy format"),
    ("img.tif", "labjpeg.tif", [], "labjpeg.tif: a label image saved as JPEG-compressed TIFF, a lossy format"),
    ("nan.tif", "lab.tif", [], "nan.tif: 1 pixel(s) hold NaN or infinite values"),
    ("img.tif", "dot.tif", [], "expected at least 3 px: check the pixel size or the masks (DIR/dot.tif"),
    ("u16.tif", "u16.tif", [], "u16.tif: the label image is the image itself"),
    ("img.tif", "tiles.tif", [], "tiles.tif: the masks hold no background (0, around the cells) pixels"),
    ("img.tif", "lab.tif", ["--pixel-size-um", "1e4"], "--pixel-size-um 10000: the masks' median cell spans"),
    ("img.tif", "lab.tif", ["--pixel-size-um", "1e-4"], "--pixel-size-um 0.0001: the masks' median cell spans"),
])
def test_bad_training_inputs_are_refused_naming_the_file_or_option(inputs, tmp_path, capsys, images, masks,
                                                                  extra, expected):
    px = [] if "--pixel-size-um" in extra else ["--pixel-size-um", 1]
    assert run("train-segmenter", "--images", inputs / images, "--masks", inputs / masks, *px, *extra,
               "--out", tmp_path / "m") == 2
    err = one_line(capsys)
    assert expected.replace("DIR/", f"{inputs}/") in err, err
    assert not (tmp_path / "m").exists()


def test_a_negative_seed_is_refused_naming_the_option(inputs, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        run("train-segmenter", "--images", inputs / "img.tif", "--masks", inputs / "lab.tif", "--pixel-size-um", 1,
            "--seed", -1, "--out", tmp_path / "m")
    assert e.value.code == 2
    assert "argument --seed: expected an integer >= 0, got '-1'" in one_line(capsys)


def test_track_refuses_the_masks_train_segmenter_refuses(inputs, tmp_path, capsys):
    """Strictness parity: the same validators refuse a lossy or negative label image in track --masks."""
    img = tifffile.imread(inputs / "img.tif")
    write_ome_tiff(tmp_path / "movie.ome.tif", np.stack([img, img]), axes="TYX", pixel_size_um=1.0,
                   frame_interval_s=5.0)
    lab = tifffile.imread(inputs / "lab.tif")
    for name, data, kw, expected in (
            ("jpeg.tif", np.stack([lab, lab]).astype(np.uint8), dict(compression="jpeg"),
             "jpeg.tif: a label image saved as JPEG-compressed TIFF, a lossy format"),
            ("neg.tif", -np.stack([lab, lab]).astype(np.int32), {}, "neg.tif, frame 0: labels range -18..0")):
        tifffile.imwrite(tmp_path / name, data, photometric="minisblack", **kw)
        assert run("track", tmp_path / "movie.ome.tif", "--masks", tmp_path / name, "--out", tmp_path / "o") == 2
        assert expected in one_line(capsys)


# ------------------------------------------------------------------ T x Z x Y x X stacks
def disc_hyperstack(n_t=3, n_z=3, shape=(64, 72)):
    """uint16 T x Z x Y x X: in z slice k, one bright disc per time point at a k-dependent place
    (so each slice and projection has its own labels)."""
    rng = np.random.default_rng(29)
    yy, xx = np.mgrid[0:shape[0], 0:shape[1]]
    a = rng.normal(100, 3, (n_t, n_z) + shape)
    for t in range(n_t):
        for k in range(n_z):
            for cy, cx in ((16 + 14 * k, 14 + 4 * t), (40, 50 - 12 * k + 3 * t)):
                a[t, k][(yy - cy) ** 2 + (xx - cx) ** 2 <= 6 ** 2] += 1500
    return np.clip(a, 0, None).astype(np.uint16)


@pytest.fixture(scope="module")
def hyper(tmp_path_factory):
    d = tmp_path_factory.mktemp("tzyx")
    data = disc_hyperstack()
    tifffile.imwrite(d / "hyper.tif", data, imagej=True, resolution=(1.0, 1.0),
                     metadata={"axes": "TZYX", "unit": "um", "finterval": 10.0})
    tifffile.imwrite(d / "plain.tif", data, photometric="minisblack")
    return d, data


def _segment(path, out, *opts):
    assert run("segment", path, "--modality", "fluorescence", "--pixel-size-um", 1, *opts, "--out", out) == 0
    return tifffile.imread(out / "labels.tif")


@pytest.mark.parametrize("opts, plane", [(["--z", "1"], lambda a: a[:, 1]), (["--z", "2"], lambda a: a[:, 2]),
                                         (["--z-project", "max"], lambda a: a.max(axis=1)),
                                         (["--z-project", "mean"], lambda a: a.mean(axis=1).astype(np.float32))])
def test_z_options_segment_the_expected_plane(hyper, tmp_path, opts, plane):
    d, data = hyper
    ref = tmp_path / "plane.tif"
    tifffile.imwrite(ref, plane(data), photometric="minisblack")
    expected = _segment(ref, tmp_path / "ref")
    assert expected.shape == (3, 64, 72) and expected.max() >= 2
    for src in ("hyper.tif", "plain.tif"):  # an ImageJ hyperstack; a plain 4D array read as T x Z
        got = _segment(d / src, tmp_path / src, *opts)
        np.testing.assert_array_equal(got, expected)
        rj = json.loads((tmp_path / src / "run.json").read_text())
        z = int(opts[1]) if opts[0] == "--z" else None
        zp = opts[1] if opts[0] == "--z-project" else None
        assert (rj["input"]["z"], rj["input"]["z_project"], rj["input"]["z_slices"]) == (z, zp, 3)


def test_track_reads_the_chosen_z_slice_and_records_it(hyper, tmp_path):
    d, data = hyper
    assert run("track", d / "hyper.tif", "--modality", "fluorescence", "--z", 0, "--out", tmp_path / "t") == 0
    rj = json.loads((tmp_path / "t" / "run.json").read_text())
    assert rj["input"]["plane"] == "z slice 0 of 3" and rj["input"]["axes"] == "TZYX"
    ref = tmp_path / "z0.tif"
    tifffile.imwrite(ref, data[:, 0], photometric="minisblack")
    np.testing.assert_array_equal(tifffile.imread(tmp_path / "t" / "labels.tif"), _segment(ref, tmp_path / "r"))


@pytest.mark.parametrize("src, opts, expected", [
    ("hyper.tif", [], "hyper.tif: holds 3 z slices per time point (axes TZYX); choose one with --z 0..2 or a "
     "projection with --z-project max|mean"),
    ("plain.tif", [], "plain.tif: holds 3 z slices per time point (axes TZYX; the file names no axes: read as T x Z)"),
    ("hyper.tif", ["--z", "3"], "hyper.tif: --z 3: the file holds 3 z slices per time point (0..2"),
    ("hyper.tif", ["--z", "1", "--z-project", "max"], "--z 1 and --z-project max: give one of them"),
    ("frames.tif", ["--z", "0"], "frames.tif: --z 0: the file holds one plane per time point (axes TYX)"),
])
def test_z_choices_that_do_not_fit_are_refused_naming_the_file(hyper, tmp_path, capsys, src, opts, expected):
    d, data = hyper
    if src == "frames.tif":
        tifffile.imwrite(d / src, data[:, 0], photometric="minisblack")
    for cmd, timing in (("segment", []), ("track", ["--frame-interval-s", 10])):
        assert run(cmd, d / src, "--modality", "fluorescence", "--pixel-size-um", 1, *timing, *opts,
                   "--out", tmp_path / cmd) == 2
        assert expected in one_line(capsys)


def test_z_options_are_in_the_help_with_their_defaults(capsys):
    for cmd in ("track", "segment"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        out = " ".join(capsys.readouterr().out.split())
        assert "--z INDEX" in out and "--z-project {max,mean}" in out and "(default: none" in out


# ------------------------------------------------------------------ the manifest's z and z_project
MANIFEST_HEAD = "path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,frame_interval_s"


@pytest.fixture(scope="module")
def zmovie(tmp_path_factory):
    """An 8-frame ImageJ T x Z x Y x X hyperstack (long enough for kept segments), its plain 4D copy
    and its z slice 1 alone as a T x Y x X stack."""
    d = tmp_path_factory.mktemp("mz")
    data = disc_hyperstack(n_t=8)
    tifffile.imwrite(d / "hyper.tif", data, imagej=True, resolution=(1.0, 1.0),
                     metadata={"axes": "TZYX", "unit": "um", "finterval": 10.0})
    tifffile.imwrite(d / "plain.tif", data, photometric="minisblack")
    tifffile.imwrite(d / "frames.tif", data[:, 1], photometric="minisblack")
    return d


def _manifest(d, rows, extra=("z", "z_project")) -> str:
    man = d / "manifest.csv"
    man.write_text("\n".join([MANIFEST_HEAD + "," + ",".join(extra)]
                             + [f"{p},{k},1,5,PDMS,360,1,10,{','.join(map(str, rest))}" for p, k, *rest in rows])
                   + "\n")
    return man


def test_manifest_z_columns_choose_the_plane_as_track_does(zmovie, tmp_path):
    d = tmp_path
    for f in ("hyper.tif", "plain.tif"):
        shutil.copy(zmovie / f, d / f)
    man = _manifest(d, [("hyper.tif", "fluorescence", 1, ""), ("plain.tif", "fluorescence", "", "MAX")])
    assert run("analyze", man, "--out", d / "an") == 0
    inputs = json.loads((d / "an" / "run.json").read_text())["inputs"]
    assert [(i["z"], i["z_project"], i["z_slices"], i["plane"]) for i in inputs] == [
        (1, None, 3, "z slice 1 of 3"), (None, "max", 3, "max projection of 3 z slices")]
    # the same objects as track --z 1 / --z-project max of the same file
    for i, opts in ((0, ["--z", 1]), (1, ["--z-project", "max"])):
        out = d / f"track{i}"
        assert run("track", inputs[i]["path"], "--modality", "fluorescence", "--pixel-size-um", 1,
                   "--frame-interval-s", 10, *opts, "--out", out) == 0
        assert json.loads((out / "run.json").read_text())["input"]["n_detections"] == inputs[i]["n_detections"]
    tracks = json.loads((d / "track0" / "run.json").read_text())["input"]
    assert tracks["plane"] == "z slice 1 of 3"


@pytest.mark.parametrize("rows, expected", [
    ([("hyper.tif", "fluorescence", "a", "")], "row 2: z = 'a'; expected an integer >= 0"),
    ([("hyper.tif", "fluorescence", 1.5, "")], "row 2: z = '1.5'; expected an integer >= 0"),
    ([("hyper.tif", "fluorescence", -1, "")], "row 2: z = '-1'; expected an integer >= 0"),
    ([("hyper.tif", "fluorescence", "", "median")], "row 2: z_project = 'median'; expected max or mean"),
    ([("hyper.tif", "fluorescence", 1, "max")], "row 2: z = 1 and z_project = max: give one of them"),
    ([("frames.tif", "fluorescence", "", ""), ("hyper.tif", "zstack", 0, "")],
     "row 3: z given for a zstack row; expected it only on dic/phase/fluorescence rows"),
    ([("hyper.tif", "fluorescence", "", "")], "row 2: {d}/hyper.tif: holds 3 z slices per time point (axes TZYX); "
     "choose one in the manifest's column z (0..2) or a projection in its column z_project (max or mean)"),
    ([("plain.tif", "fluorescence", "", "")], "row 2: {d}/plain.tif: holds 3 z slices per time point (axes TZYX; "
     "the file names no axes: read as T x Z); choose one in the manifest's column z"),
    ([("hyper.tif", "fluorescence", 3, "")], "row 2: {d}/hyper.tif: z = 3: the file holds 3 z slices per time "
     "point (0..2, axes TZYX)"),
    ([("frames.tif", "fluorescence", 0, "")], "row 2: {d}/frames.tif: z = 0: the file holds one plane per time "
     "point (axes TYX); the manifest's columns z and z_project (leave them empty for this row) choose"),
])
def test_manifest_z_choices_that_do_not_fit_name_the_manifest_row_and_column(zmovie, tmp_path, capsys, rows,
                                                                              expected):
    man = _manifest(zmovie, rows)
    assert run("analyze", man, "--out", tmp_path / "an") == 2
    err = one_line(capsys)
    assert f"manifest {man}, " + expected.format(d=zmovie) in err, err
    assert not (tmp_path / "an").exists()


def test_manifest_z_with_masks_is_refused(zmovie, tmp_path, capsys):
    tifffile.imwrite(tmp_path / "masks.tif", np.zeros((8, 64, 72), np.uint16))
    man = _manifest(zmovie, [("hyper.tif", "fluorescence", "", "mean", tmp_path / "masks.tif")],
                    extra=("z", "z_project", "masks"))
    assert run("analyze", man, "--out", tmp_path / "an") == 2
    assert (f"manifest {man}, row 2: z_project given with masks: it chooses the plane to segment, and the "
            "masks replace the segmentation") in one_line(capsys)
