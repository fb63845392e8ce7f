"""The analysis as Python calls (``cellwet.analysis.track``, ``segment``, ``contact``;
``cellwet.workflows.analyze.analyze``):
each returns the tables its command writes, with the same columns (and, for ``track``, ``segment``
and ``contact``, the same values as the command's files), writes nothing without ``out=``, and
leaves the modules ``cellwet.analysis.segment`` / ``contact`` usable as before. Tiny constructed
inputs: squares moving by whole pixels (tracked from their masks) and flat-topped footprints."""

import inspect

import numpy as np
import pandas as pd
import pytest
import tifffile

import cellwet.analysis as analysis
from cellwet.analysis import contact, segment, track
from cellwet.workflows.analyze import analyze
from cellwet.analysis.io import write_ome_tiff
from cellwet.cli import main

PX, DT, N_T = 1.0, 15.0, 10
SHAPE = (60, 120)


def run(*args) -> int:
    return main([str(a) for a in args])


def listing(folder):
    return sorted(p.relative_to(folder) for p in folder.rglob("*"))


def square_movie(tmp_path):
    """A fluorescence-like movie of two 10 px squares moving +1 and -1 px per frame, and its masks."""
    rng = np.random.default_rng(3)
    lab = np.zeros((N_T,) + SHAPE, np.uint16)
    for t in range(N_T):
        lab[t, 10:20, 20 + t:30 + t] = 1
        lab[t, 40:50, 90 - t:100 - t] = 2
    img = (100 + 1500 * (lab > 0) + rng.normal(0, 5, lab.shape)).astype(np.uint16)
    write_ome_tiff(tmp_path / "movie.ome.tif", img, axes="TYX", pixel_size_um=PX, frame_interval_s=DT)
    tifffile.imwrite(tmp_path / "masks.tif", lab)
    return tmp_path / "movie.ome.tif", tmp_path / "masks.tif"


def footprints(tmp_path):
    """A top / bottom pair of two time points: footprints of radius 5 and 6 um (top) and 4 and 6 um."""
    rng = np.random.default_rng(5)
    px = 0.25
    yy, xx = np.mgrid[0:160, 0:200] * px
    pair = []
    for cells in ([(12, 15, 5.0), (35, 22, 6.0)], [(12, 15, 4.0), (35, 22, 6.0)]):
        img = np.full(yy.shape, 100.0)
        for cx, cy, r in cells:
            img = img + 1500 * (((xx - cx) ** 2 + (yy - cy) ** 2) < r ** 2)
        pair.append(np.stack([rng.poisson(img) for _ in range(2)]).astype(np.uint16))
    for name, a in zip(("top", "bottom"), pair):
        write_ome_tiff(tmp_path / f"{name}.ome.tif", a, axes="TYX", pixel_size_um=px, frame_interval_s=60.0)
    return tmp_path / "top.ome.tif", tmp_path / "bottom.ome.tif"


def assert_same_table(api_table, path):
    """The call's table is the command's file: same columns in the same order, same values."""
    cli = pd.read_csv(path)
    assert list(api_table.columns) == list(cli.columns)
    pd.testing.assert_frame_equal(api_table.reset_index(drop=True), cli, check_dtype=False, atol=1e-9)


def test_track_returns_the_commands_tables_and_writes_nothing(tmp_path):
    stack, masks = square_movie(tmp_path)
    before = listing(tmp_path)
    res = track(stack, masks=masks, modality="fluorescence", lag_s=DT)
    assert listing(tmp_path) == before  # no file written without out=
    assert list(res.tracks.columns) == ["frame", "x", "y", "particle", "t_s", "x_um", "y_um", "label", "area_px",
                                        "source_label"]
    assert res.tracks.groupby("particle").size().eq(N_T).all() and res.tracks["particle"].nunique() == 2
    np.testing.assert_allclose(np.sort(res.cells["vx_um_per_s"]), [-PX / DT, PX / DT], atol=1e-12)
    assert run("track", stack, "--masks", masks, "--modality", "fluorescence", "--lag-s", DT,
               "--out", tmp_path / "cli") == 0
    assert_same_table(res.tracks, tmp_path / "cli" / "tracks.csv")
    assert_same_table(res.cells, tmp_path / "cli" / "cells.csv")
    # out= writes what the command writes and returns the same tables
    written = track(stack, masks=masks, modality="fluorescence", lag_s=DT, out=tmp_path / "api")
    assert sorted(p.name for p in (tmp_path / "api").iterdir()) == sorted(p.name for p in (tmp_path / "cli").iterdir())
    pd.testing.assert_frame_equal(written.tracks, pd.read_csv(tmp_path / "cli" / "tracks.csv"))


def test_the_calls_are_keyword_only(tmp_path):
    stack, masks = square_movie(tmp_path)
    with pytest.raises(TypeError):
        track(stack, "fluorescence")
    for fn in (track, segment, contact, analyze):
        params = list(inspect.signature(fn).parameters.values())
        first_keyword = 2 if fn is contact else 1
        assert all(p.kind is p.KEYWORD_ONLY for p in params[first_keyword:]), fn
        assert "out" in inspect.signature(fn).parameters
        name = fn.__name__.rsplit(".", 1)[-1]
        assert "Examples" in (analysis.api.__dict__.get(name, fn).__doc__ or "")


def test_segment_returns_objects_csv_and_the_labels(tmp_path):
    stack, _ = square_movie(tmp_path)
    before = listing(tmp_path)
    objects, labels = segment(stack, modality="fluorescence", cell_diameter_um=10.0)
    assert listing(tmp_path) == before
    assert list(objects.columns) == ["frame", "x", "y", "label", "area_px", "x_um", "y_um", "area_um2"]
    assert labels.shape == (N_T,) + SHAPE and objects.groupby("frame").size().eq(2).all()
    assert run("segment", stack, "--modality", "fluorescence", "--out", tmp_path / "cli") == 0
    assert_same_table(objects, tmp_path / "cli" / "objects.csv")
    np.testing.assert_array_equal(labels, tifffile.imread(tmp_path / "cli" / "labels.tif"))


def test_contact_returns_the_commands_tables(tmp_path):
    top, bottom = footprints(tmp_path)
    before = listing(tmp_path)
    res = contact(top, bottom)
    assert listing(tmp_path) == before
    assert list(res.cells.columns) == ["cell", "x_um", "y_um", "n_time_points", "area_top_um2", "area_bottom_um2",
                                       "area_ratio_bottom_over_top", "area_ratio_top_over_bottom"]
    np.testing.assert_allclose(np.sort(res.cells["area_ratio_bottom_over_top"]), [16 / 25, 1.0], atol=0.06)
    assert run("contact", top, bottom, "--out", tmp_path / "cli") == 0
    for name in ("contact", "cells", "outlines"):
        assert_same_table(getattr(res, name), tmp_path / "cli" / f"{name}.csv")


def test_analyze_returns_cells_conditions_days_stats_tracks(tmp_path):
    stack, masks = square_movie(tmp_path)
    top, bottom = footprints(tmp_path)
    (tmp_path / "manifest.csv").write_text(
        "path,kind,day,chamber_height_um,bottom_coating,chamber_length_um,pixel_size_um,frame_interval_s,masks,"
        "sample\n"
        f"{stack.name},fluorescence,1,5,PDMS,400,,,{masks.name},\n"
        f"{top.name},confocal_top,1,5,PDMS,,,,,a\n"
        f"{bottom.name},confocal_bottom,1,5,PDMS,,,,,a\n")
    (tmp_path / "c.toml").write_text("[fluorescence]\nlag_s = 15.0\n[fluorescence.filters]\nend_margin_um = 0\n")
    before = listing(tmp_path)
    res = analyze(tmp_path / "manifest.csv", config=tmp_path / "c.toml")
    assert listing(tmp_path) == before
    assert run("analyze", tmp_path / "manifest.csv", "--config", tmp_path / "c.toml", "--out", tmp_path / "cli") == 0
    for name in ("cells", "conditions", "days", "stats", "tracks"):
        assert list(getattr(res, name).columns) == list(pd.read_csv(tmp_path / "cli" / f"{name}.csv").columns), name
    assert res.cells["vx_um_per_s"].notna().sum() == 2 and res.cells["area_ratio_bottom_over_top"].notna().sum() == 2


def test_the_modules_named_segment_and_contact_still_work():
    from cellwet.analysis import contact as contact_module
    from cellwet.analysis.contact import contact_areas
    from cellwet.analysis.segment import segment as segment_frame

    assert contact_module.contact_areas is contact_areas and analysis.segment.segment is segment_frame
    assert "footprint_edge" in inspect.signature(contact).parameters
