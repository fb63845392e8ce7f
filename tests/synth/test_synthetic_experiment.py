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
    """Measured on every 8th frame of the bundle (python3 -m cellwet.analysis.quality
    --synthetic DIR): F1 at IoU 0.5 = 0.17, mean IoU 0.29. The cells are now the model's
    cross-sections (14-28 um long, flat where they fill the chamber), not 10 um domes (F1 0.62,
    mean IoU 0.44 on those): the segmentation's masks are a pixel or two wider than these thin
    cells and it cuts the long ones (docs/synthetic-experiment.md). A floor for regressions on
    this bundle, not a target."""
    from cellwet.analysis.quality import synthetic_dic_quality

    q = synthetic_dic_quality(bundled)
    assert q["frames"] > 100 and q["f1"] >= 0.14 and q["mean_iou"] >= 0.26


def test_bundle_truth_is_the_model(bundled):
    """truth/conditions.csv holds the committed model table's values; the cells are drawn around
    their condition's model speed with day and cell factors of mean 1, so their mean speed is the
    model's (the mean V_x inside the chamber window, ``true_mean_vx_um_per_s``, is up to 3% lower:
    a fast cell that starts near the far end has no two frames 45 s apart inside it); the true
    contact ratios scatter about the model's contact-length ratio; a condition whose model cell
    lacks a contact has no confocal pair."""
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
        assert len(v) == 60 and abs(v.speed_um_per_s.mean() / m.speed_um_per_s - 1) < 1e-9
    contact = pd.read_csv(bundled / "truth" / "contact.csv")
    manifest = pd.read_csv(bundled / "manifest.csv")
    for (h, coat), m in model.items():
        c = contact[(contact.chamber_height_um == h) & (contact.bottom_coating == coat)]
        pairs = manifest[(manifest.kind == "confocal_top") & (manifest.chamber_height_um == h)
                         & (manifest.bottom_coating == coat)]
        if m.contact_length_bottom_um > 0 and (m.contact_length_top_um or 0) > 0:
            assert len(pairs) == 3 and abs(c.area_ratio_bottom_over_top.median()
                                           - m.contact_ratio_bottom_over_top) < 0.05 * m.contact_ratio_bottom_over_top
        else:
            assert len(pairs) == 0 and len(c) == 0


def test_same_seed_same_bytes_different_seed_different(tmp_path):
    cfg = SynthConfig(heights_um=(5.0,), coatings=("PDMS",), lengths_um=(120.0,), days=1,
                      cells_per_chamber=3, n_frames=3, confocal_cells=2, confocal_time_points=1)
    a = write_experiment(tmp_path / "a", cfg, seed=7)["checksums"]
    b = write_experiment(tmp_path / "b", cfg, seed=7)["checksums"]
    c = write_experiment(tmp_path / "c", cfg, seed=8)["checksums"]
    assert a == b and a != c
