"""The synthetic experiment: the bundle regenerates byte for byte (from the committed model table),
a seed fixes the bytes, the truth is the model's, and the DIC segmentation floor on the bundle
against its true masks."""

import hashlib
from pathlib import Path

from cellwet.synth.experiment import SynthConfig, write_experiment

SUMS = Path(__file__).resolve().parents[2] / "synthetic_data" / "SHA256SUMS"


def test_bundled_experiment_regenerates_exactly(bundled):
    expected = dict(reversed(line.split("  ", 1)) for line in SUMS.read_text().splitlines())
    for rel, digest in expected.items():
        assert hashlib.sha256((bundled / rel).read_bytes()).hexdigest() == digest, rel


def test_synthetic_dic_segmentation_floor(bundled):
    """Measured on every 8th frame of the bundle (python3 -m cellwet.analysis.quality --synthetic DIR
    [--dic-method texture]): the default, the thickness reconstruction, F1 at IoU 0.5 = 0.86 and mean
    IoU 0.73 (0.84 / 0.72 on the earlier draw); the local-texture method F1 0.24, mean IoU 0.33
    (earlier draw), because it cuts the model's long smooth
    cells: DIC shows relief only where the thickness changes along the shear axis, so the rim of a
    flat cell has gaps and hole filling leaves crescents and pieces (docs/synthetic-experiment.md,
    "DIC segmentation"). Floors for regressions a little under the measured values."""
    from cellwet.analysis.quality import synthetic_dic_quality

    q = synthetic_dic_quality(bundled)
    assert q["frames"] > 100 and q["f1"] >= 0.80 and q["mean_iou"] >= 0.68
    t = synthetic_dic_quality(bundled, dic_method="texture")
    assert t["frames"] == q["frames"] and t["f1"] >= 0.22 and t["mean_iou"] >= 0.31


def test_bundle_truth_is_the_model(bundled):
    """truth/conditions.csv holds the committed model table's values; the cells are drawn around
    their condition's model speed with day and cell factors of mean 1, so their mean speed is the
    model's (the mean V_x inside the chamber window, ``true_mean_vx_um_per_s``, is up to 3% lower:
    a fast cell that starts near the far end has no two frames 45 s apart inside it); the true
    contact ratios scatter about the model's contact-length ratio; a condition whose model cell
    lacks a contact on one face has a confocal pair whose slice of that face shows no cell."""
    import pandas as pd

    from cellwet.synth.model_stage import read_table

    model = {(c.chamber_height_um, c.bottom_coating): c for c in read_table()}
    t = pd.read_csv(bundled / "truth" / "conditions.csv")
    cells = pd.read_csv(bundled / "truth" / "cells.csv")
    assert len(t) == 6
    for r in t.itertuples():
        m = model[(r.chamber_height_um, r.bottom_coating)]
        assert (r.model_speed_um_per_s, r.model_contact_length_bottom_um, r.model_effective_height_um,
                r.cache_key, r.preset) == (m.speed_um_per_s, m.contact_length_bottom_um,
                                           m.effective_height_um, m.cache_key, m.preset)
        v = cells[(cells.chamber_height_um == r.chamber_height_um) & (cells.bottom_coating == r.bottom_coating)]
        assert len(v) == 45 and abs(v.speed_um_per_s.mean() / m.speed_um_per_s - 1) < 1e-9
    contact = pd.read_csv(bundled / "truth" / "contact.csv")
    manifest = pd.read_csv(bundled / "manifest.csv")
    for (h, coat), m in model.items():
        c = contact[(contact.chamber_height_um == h) & (contact.bottom_coating == coat)]
        pairs = manifest[(manifest.kind == "confocal_top") & (manifest.chamber_height_um == h)
                         & (manifest.bottom_coating == coat)]
        assert len(pairs) == 3 and len(c) == 15  # 5 footprints x 3 days, also without a contact
        if m.contact_length_bottom_um > 0 and (m.contact_length_top_um or 0) > 0:
            assert abs(c.area_ratio_bottom_over_top.median()
                       - m.contact_ratio_bottom_over_top) < 0.05 * m.contact_ratio_bottom_over_top
        elif (m.contact_length_top_um or 0) > 0:  # no bottom contact: a bottom area of zero
            assert (c.area_bottom_um2 == 0).all() and (c.area_ratio_bottom_over_top == 0).all()
        else:  # no top contact: the ratio is undefined
            assert (c.area_top_um2 == 0).all() and c.area_ratio_bottom_over_top.isna().all()


def test_same_seed_same_bytes_different_seed_different(tmp_path):
    cfg = SynthConfig(heights_um=(5.0,), coatings=("PDMS",), lengths_um=(120.0,), days=1,
                      cells_per_chamber=3, n_frames=3, confocal_cells=2, confocal_time_points=1)
    a = write_experiment(tmp_path / "a", cfg, seed=7)["checksums"]
    b = write_experiment(tmp_path / "b", cfg, seed=7)["checksums"]
    c = write_experiment(tmp_path / "c", cfg, seed=8)["checksums"]
    assert a == b and a != c


def test_a_change_in_one_condition_redraws_that_condition_only(tmp_path):
    """Each movie, confocal pair and z-stack draws from its own stream (seed and name): when the
    simulator moves one condition's model speed, the other conditions' images stay byte-identical."""
    import dataclasses

    from cellwet.synth.model_stage import read_table

    cfg = SynthConfig(heights_um=(5.0, 10.0), coatings=("PDMS",), lengths_um=(120.0,), days=2,
                      cells_per_chamber=3, n_frames=3, confocal_cells=2, confocal_time_points=1)
    table = read_table()
    moved = [dataclasses.replace(m, speed_um_per_s=m.speed_um_per_s * 1.01)
             if (m.chamber_height_um, m.bottom_coating) == (5.0, "PDMS") else m for m in table]
    a = write_experiment(tmp_path / "a", cfg, seed=7, model=table)["checksums"]
    b = write_experiment(tmp_path / "b", cfg, seed=7, model=moved)["checksums"]
    changed = sorted(k for k in a if a[k] != b[k])
    assert changed == ["day1_L120_h5_PDMS_dic.ome.tif", "day2_L120_h5_PDMS_dic.ome.tif"]
    # heights and lengths given as integers name the same streams
    ints = dataclasses.replace(cfg, heights_um=(5, 10), lengths_um=(120,))
    assert write_experiment(tmp_path / "c", ints, seed=7, model=table)["checksums"] == a
