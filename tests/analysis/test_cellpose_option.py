"""``--segmenter cellpose --cellpose-model PATH``: the plumbing, with a mocked cellpose package (no
weights can be downloaded here and none ship with a wheel): the weights file and the cell diameter
in pixels reach the model, its masks become labels.tif and the tracks; without the package, the
weights file or the option, one line saying which (exit 2)."""

import sys
import types

import numpy as np
import pandas as pd
import pytest
import tifffile
from scipy import ndimage as ndi

from cellwet.analysis import cellpose_seg
from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main

PX = 0.5


def run(*args) -> int:
    return main([str(a) for a in args])


@pytest.fixture
def fake_cellpose(monkeypatch):
    """A stand-in ``cellpose.models.CellposeModel``: records its weights file and each eval's
    diameter, and labels the pixels above the image's mean."""
    calls = {"init": [], "eval": []}

    class CellposeModel:
        def __init__(self, pretrained_model=None, gpu=False, **kw):
            calls["init"].append(dict(pretrained_model=pretrained_model, gpu=gpu))

        def eval(self, x, diameter=None, **kw):
            calls["eval"].append(dict(shape=x.shape, diameter=diameter))
            return ndi.label(x > x.mean())[0], None, None

    pkg = types.ModuleType("cellpose")
    pkg.models = types.ModuleType("cellpose.models")
    pkg.models.CellposeModel = CellposeModel
    monkeypatch.setitem(sys.modules, "cellpose", pkg)
    monkeypatch.setitem(sys.modules, "cellpose.models", pkg.models)
    cellpose_seg._model.cache_clear()
    yield calls
    cellpose_seg._model.cache_clear()


@pytest.fixture
def movie(tmp_path):
    frames = np.full((5, 60, 90), 10.0)
    for t in range(5):
        frames[t, 20:32, 10 + 2 * t:22 + 2 * t] = 200  # one square moving 2 px per frame
        frames[t, 40:50, 60:70] = 200  # one still
    path = tmp_path / "m.ome.tif"
    write_ome_tiff(path, frames.astype(np.float32), axes="TYX", pixel_size_um=PX, frame_interval_s=10.0)
    weights = tmp_path / "cyto3_weights"
    weights.write_bytes(b"not a real network")
    return path, weights, frames


def test_cellpose_masks_become_the_labels_and_tracks(fake_cellpose, movie, tmp_path):
    path, weights, frames = movie
    assert run("track", path, "--segmenter", "cellpose", "--cellpose-model", weights, "--cell-diameter-um", 6,
               "--out", tmp_path / "tr") == 0
    assert fake_cellpose["init"] == [dict(pretrained_model=str(weights.resolve()), gpu=False)]  # loaded once
    assert [c["diameter"] for c in fake_cellpose["eval"]] == [6 / PX] * 5  # the diameter in pixels
    labels = tifffile.imread(tmp_path / "tr" / "labels.tif")
    np.testing.assert_array_equal(labels > 0, frames > frames.mean(axis=(1, 2), keepdims=True))
    tr = pd.read_csv(tmp_path / "tr" / "tracks.csv")
    assert len(tr) == 10 and tr.particle.nunique() == 2
    moving = tr[tr.y < 30].sort_values("frame")
    np.testing.assert_allclose(np.diff(moving.x), 2.0)
    import json

    rj = json.loads((tmp_path / "tr" / "run.json").read_text())
    assert rj["settings"]["segmenter"] == "cellpose" and rj["settings"]["cellpose_model"] == str(weights.resolve())
    assert str(weights.resolve()) in rj["input_sha256"]


def test_config_selects_cellpose_for_a_kind(fake_cellpose, movie, tmp_path):
    path, weights, _ = movie
    (tmp_path / "manifest.csv").write_text(
        "path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,frame_interval_s\n"
        f"{path.name},fluorescence,1,5,PDMS,200,,\n")
    (tmp_path / "c.toml").write_text(f"[fluorescence]\nsegmenter = 'cellpose'\ncellpose_model = '{weights.name}'\n"
                                     "cell_diameter_um = 6\n[fluorescence.filters]\nmin_frames = 2\n"
                                     "end_margin_um = 0\n")
    assert run("analyze", tmp_path / "manifest.csv", "--config", tmp_path / "c.toml", "--out", tmp_path / "an") == 0
    assert len(fake_cellpose["eval"]) == 5
    cells = pd.read_csv(tmp_path / "an" / "cells.csv")
    assert set(cells.source) == {"fluorescence"} and len(cells) == 2


@pytest.mark.parametrize("case, words", [
    ("no package", "the cellpose package is not installed (pip install 'cellwet[cellpose]')"),
    ("no weights file", "weights file not found"),
    ("no option", "needs --cellpose-model PATH"),
])
def test_missing_cellpose_or_weights_is_one_line(fake_cellpose, movie, tmp_path, capsys, monkeypatch, case, words):
    path, weights, _ = movie
    args = ["segment", path, "--segmenter", "cellpose", "--out", tmp_path / "s"]
    if case == "no package":
        monkeypatch.setitem(sys.modules, "cellpose", None)  # import cellpose raises ImportError
        monkeypatch.setitem(sys.modules, "cellpose.models", None)
        args += ["--cellpose-model", weights]
    elif case == "no weights file":
        args += ["--cellpose-model", tmp_path / "missing.pth"]
    assert run(*args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "s").exists() and fake_cellpose["eval"] == []


def test_cellpose_model_without_cellpose_segmenter_is_refused(movie, tmp_path, capsys):
    path, weights, _ = movie
    assert run("segment", path, "--cellpose-model", weights, "--out", tmp_path / "s") == 2
    assert "--cellpose-model: only with --segmenter cellpose" in capsys.readouterr().err
