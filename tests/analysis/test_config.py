"""``cellwet analyze --config FILE.toml``: the example configs of the top-level ``analysis/`` folder
parse and drive ``analyze`` on a small constructed experiment laid out as its example manifest
says (DIC, phase contrast with the lab's own masks, fluorescence); each kind is analysed with its
own settings, which run.json records with the config's sha256, the library versions, the command
line and every input's sha256; a typo in a config is refused in one line."""

import hashlib
import json
import shutil
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from cellwet.analysis.config import read_config
from cellwet.analysis.io import write_ome_tiff
from cellwet.analysis.pipeline import TrackSettings
from cellwet.analysis.provenance import settings_record
from cellwet.cli import main
from cellwet.synth.experiment import render_dic

EXAMPLES = Path(__file__).resolve().parents[2] / "analysis"
PX, DT, N_T = 0.65, 15.0, 14
SHAPE = (100, 170)
# the phase row's masks: two squares moving by whole pixels, so V_x is known exactly
SQUARES = {3: (60, 20, 1), 9: (120, 70, -1)}  # label: (x0, y0, px per frame)


def run(*args) -> int:
    return main([str(a) for a in args])


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def dic_movie(path, rng):
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    frames = []
    for t in range(N_T):
        opl = np.zeros(SHAPE)
        for x, y in ((60 + 1.3 * t, 30.0), (130 - 0.9 * t, 72.0)):
            opl += np.sqrt(np.clip(1 - ((xx - x) ** 2 + (yy - y) ** 2) / 8.0 ** 2, 0, None)) * 10
        frames.append(render_dic(opl, rng=rng, pixel_size_um=1.0, background=np.ones(SHAPE)))
    write_ome_tiff(path, np.stack(frames), axes="TYX", pixel_size_um=PX, frame_interval_s=DT)


def fluo_movie(path, rng):
    yy, xx = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    frames = []
    for t in range(N_T):
        img = np.full(SHAPE, 100.0)
        for x, y in ((62 + t, 28.0), (125 - t, 70.0)):
            img += 2000 * (((xx - x) ** 2 + (yy - y) ** 2) <= 8.0 ** 2)
        frames.append(img + rng.normal(0, 10, SHAPE))
    write_ome_tiff(path, np.stack(frames).astype(np.uint16), axes="TYX", pixel_size_um=PX, frame_interval_s=DT)


def square_masks():
    lab = np.zeros((N_T,) + SHAPE, np.uint16)
    for k, (x0, y0, v) in SQUARES.items():
        for t in range(N_T):
            lab[t, y0:y0 + 12, x0 + v * t:x0 + v * t + 12] = k
    return lab


@pytest.fixture
def experiment(tmp_path):
    """The example manifest, its images and masks built in a fresh folder."""
    rng = np.random.default_rng(2019)
    exp = tmp_path / "experiment"
    (exp / "images").mkdir(parents=True)
    (exp / "masks").mkdir()
    man = pd.read_csv(EXAMPLES / "example-manifest.csv")
    for r in man.itertuples():
        p = exp / r.path
        if r.kind == "dic":
            dic_movie(p, rng)
        elif r.kind == "fluorescence":
            fluo_movie(p, rng)
        else:
            write_ome_tiff(p, rng.integers(90, 110, (N_T,) + SHAPE).astype(np.uint16), axes="TYX",
                           pixel_size_um=PX, frame_interval_s=DT)
        if isinstance(r.masks, str):
            tifffile.imwrite(exp / r.masks, square_masks())
    shutil.copy(EXAMPLES / "example-manifest.csv", exp / "manifest.csv")
    return exp


@pytest.mark.parametrize("name", sorted(p.name for p in EXAMPLES.glob("*.toml")))
def test_every_example_config_parses(name):
    path = EXAMPLES / name
    cfg = read_config(path)
    doc = tomllib.loads(path.read_text())
    assert set(cfg["kinds"]) == set(doc) and cfg["sha256"] == sha(path)
    for kind, s in cfg["kinds"].items():  # each written value lands in the kind's settings
        assert s.modality == doc[kind].get("modality", kind)
        for key, field in (("search_range_um", "max_step_um"), ("memory_frames", "gap_frames"),
                           ("linker", "linker")):
            if key in doc[kind].get("linking", {}):
                assert getattr(s, field) == doc[kind]["linking"][key]
        for key, v in doc[kind].get("filters", {}).items():
            assert getattr(s, key) == v


def test_paper_protocol_is_the_default():
    assert read_config(EXAMPLES / "paper-protocol.toml")["kinds"]["dic"] == TrackSettings()


def phase_cells_exact(cells):
    ph = cells[cells.source == "phase"].sort_values("vx_um_per_s")
    np.testing.assert_allclose(ph.vx_um_per_s, np.array([-1, 1]) * PX / DT, atol=1e-12)


def test_paper_protocol_drives_analyze(experiment, tmp_path):
    cfg = EXAMPLES / "paper-protocol.toml"
    assert run("analyze", experiment / "manifest.csv", "--config", cfg, "--out", tmp_path / "an") == 0
    cells = pd.read_csv(tmp_path / "an" / "cells.csv")
    assert set(cells.source) == {"dic", "phase", "fluorescence"}
    assert cells.groupby("file").size().eq(2).all() and len(cells) == 8  # two cells per stack
    phase_cells_exact(cells)
    rj = json.loads((tmp_path / "an" / "run.json").read_text())
    assert rj["config"] == dict(path=str(cfg.resolve()), sha256=sha(cfg))
    assert rj["settings_by_kind"]["dic"] == settings_record(TrackSettings())
    assert rj["settings_by_kind"]["phase"] == settings_record(TrackSettings(modality="phase"))
    # provenance: libraries, the command line, the sha256 of every input
    for lib in ("numpy", "scipy", "pandas", "scikit-image", "opencv-python-headless", "tifffile", "trackpy"):
        assert rj["libraries"][lib]
    assert "analyze" in rj["command_line"]
    man = pd.read_csv(experiment / "manifest.csv")
    want = [experiment / "manifest.csv", cfg] + [experiment / p for p in man.path]
    want += [experiment / p for p in man.masks.dropna()]
    assert rj["input_sha256"] == {str(p.resolve()): sha(p) for p in want}


def test_each_kind_takes_its_own_settings(experiment, tmp_path):
    cfg = EXAMPLES / "fluorescence.toml"
    assert run("analyze", experiment / "manifest.csv", "--config", cfg, "--out", tmp_path / "an") == 0
    rj = json.loads((tmp_path / "an" / "run.json").read_text())
    fl, ph, dic = (rj["settings_by_kind"][k] for k in ("fluorescence", "phase", "dic"))
    assert (fl["linker"], fl["memory_frames"], fl["min_frames"], fl["lag_s"]) == ("laptrack", 3, 8, 60.0)
    assert (ph["linker"], ph["search_range_um"], ph["min_frames"]) == ("trackpy", 10.0, 8)
    assert dic == settings_record(TrackSettings())  # not in this config: the paper's protocol
    cells = pd.read_csv(tmp_path / "an" / "cells.csv")
    phase_cells_exact(cells)
    assert (cells[cells.source == "fluorescence"].n_frames > 8).all()
    # a filter in the config is applied, not only recorded: min_frames beyond the movie keeps no phase cell
    strict = tmp_path / "strict.toml"
    strict.write_text("[phase.filters]\nmin_frames = 20\n")
    assert run("analyze", experiment / "manifest.csv", "--config", strict, "--out", tmp_path / "an2") == 0
    cells2 = pd.read_csv(tmp_path / "an2" / "cells.csv")
    assert "phase" not in set(cells2.source) and {"dic", "fluorescence"} <= set(cells2.source)


def test_analyze_linker_replaces_every_kinds(experiment, tmp_path):
    assert run("analyze", experiment / "manifest.csv", "--linker", "laptrack", "--out", tmp_path / "an") == 0
    rj = json.loads((tmp_path / "an" / "run.json").read_text())
    assert {s["linker"] for s in rj["settings_by_kind"].values()} == {"laptrack"}
    assert rj["config"] is None
    phase_cells_exact(pd.read_csv(tmp_path / "an" / "cells.csv"))


@pytest.mark.parametrize("text, words", [
    ("[dic.linking]\nsearch_range = 8\n", "unknown key dic.linking.search_range"),
    ("[dic]\ncell_diameter = 10\n", "unknown key dic.cell_diameter"),
    ("[brightfield]\nmodality = 'dic'\n", "unknown key 'brightfield'"),
    ("[dic.filters]\nmin_frames = 2.5\n", "dic.filters.min_frames = 2.5; expected an integer >= 0"),
    ("[dic]\ncell_diameter_um = -3\n", "expected a positive number"),
    ("[dic]\nmodality = 'brightfield'\n", "modality 'brightfield'"),
    ("[dic.linking]\nlinker = 'nearest'\n", "'nearest'"),
    ("[dic]\nsegmenter = 'no_such_model'\n", "no such model folder"),
    ("[dic]\nsegmenter = 'cellpose'\n", "needs dic.cellpose_model"),
    ("[dic]\ncellpose_model = 'w.pth'\n", "dic.cellpose_model is only for dic.segmenter = 'cellpose'"),
    ("[dic\n", "not a valid TOML file"),
    ("[dic]\ndic_method = 'fourier'\n", "dic_method 'fourier'"),
    ("[dic]\nshear_angle_deg = 'diagonal'\n", "dic.shear_angle_deg = 'diagonal'; expected a number"),
    ("[phase]\ndic_method = 'texture'\n", "phase.dic_method is an option of modality 'dic', not 'phase'"),
    ("[dic]\ndic_method = 'texture'\nshear_angle_deg = 30\n", "dic.shear_angle_deg is an option of "
     "dic_method = 'reconstruct'"),
    ("[dic]\nsegmenter = 'cellpose'\nshear_angle_deg = 30\n", "dic.shear_angle_deg is an option of the "
     "classical segmenter, not of segmenter = 'cellpose'"),
])
def test_a_bad_config_is_one_line_naming_file_and_key(experiment, tmp_path, capsys, text, words):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert run("analyze", experiment / "manifest.csv", "--config", bad, "--out", tmp_path / "an") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err and words in err, err
    assert not (tmp_path / "an").exists()


def test_track_run_json_records_versions_command_and_hashes(experiment, tmp_path):
    stack = experiment / "images" / "day1_5um_PDMS_dic.ome.tif"
    assert run("track", stack, "--out", tmp_path / "tr") == 0
    rj = json.loads((tmp_path / "tr" / "run.json").read_text())
    assert rj["input_sha256"] == {str(stack.resolve()): sha(stack)}
    assert rj["libraries"]["trackpy"] and rj["libraries"]["tifffile"] and "track" in rj["command_line"]
