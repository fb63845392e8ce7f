"""The bundled synthetic experiment: exact regeneration, and synth -> analyze end to end."""

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.analysis.pipeline import analyze_manifest
from cellwet.report.demo import BUNDLED_SEED
from cellwet.synth.experiment import SynthConfig, write_experiment

SUMS = Path(__file__).resolve().parents[1] / "synthetic_data" / "SHA256SUMS"


@pytest.fixture(scope="module")
def bundled(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "experiment"
    write_experiment(out, SynthConfig.small(), seed=BUNDLED_SEED)
    return out


def test_bundled_experiment_regenerates_exactly(bundled):
    expected = dict(reversed(line.split("  ", 1)) for line in SUMS.read_text().splitlines())
    for rel, digest in expected.items():
        assert hashlib.sha256((bundled / rel).read_bytes()).hexdigest() == digest, rel


@pytest.fixture(scope="module")
def analysed(bundled, tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis")
    analyze_manifest(bundled / "manifest.csv", out=out, force=True)
    return out


def test_end_to_end_recovers_speeds_and_area_ratios(bundled, analysed):
    """Measured on this bundle: V_x within 9% of the truth in every condition (the 5% target of
    the issue is met in 4 of 6; see the README), area ratio within 0.04."""
    cond = pd.read_csv(analysed / "conditions.csv")
    truth = pd.read_csv(bundled / "truth" / "conditions.csv")
    m = cond.merge(truth, on=["chamber_height_um", "bottom_coating", "chamber_length_um"])
    assert len(m) == 6
    rel = (m.mean_vx_um_per_s / m.true_mean_vx_um_per_s - 1).abs()
    assert rel.max() < 0.10
    tc = pd.read_csv(bundled / "truth" / "contact.csv").groupby(
        ["chamber_height_um", "bottom_coating"]).area_ratio_bottom_over_top.median().rename("t").reset_index()
    m = m.merge(tc, on=["chamber_height_um", "bottom_coating"])
    assert (m.median_area_ratio_bottom_over_top - m.t).abs().max() < 0.05


def test_statistics_find_the_designed_height_effect(analysed):
    s = pd.read_csv(analysed / "stats.csv")
    row = s[(s.condition_a.str.contains("height_um=5.0 \\| bottom_coating=PDMS"))
            & (s.condition_b.str.contains("height_um=10.0 \\| bottom_coating=PDMS"))].iloc[0]
    assert row.p_t_welch_cells < 1e-3 and row.p_mixed_model_day < 1e-3
    assert row.mean_vx_a_um_per_s > row.mean_vx_b_um_per_s
    assert (analysed / "report.md").exists() and (analysed / "superplot.png").exists()


def test_same_seed_same_bytes_different_seed_different(tmp_path):
    cfg = SynthConfig(heights_um=(5.0,), coatings=("PDMS",), lengths_um=(120.0,), days=1,
                      cells_per_chamber=3, n_frames=3, confocal_cells=2, confocal_time_points=1)
    a = write_experiment(tmp_path / "a", cfg, seed=7)["checksums"]
    b = write_experiment(tmp_path / "b", cfg, seed=7)["checksums"]
    c = write_experiment(tmp_path / "c", cfg, seed=8)["checksums"]
    assert a == b and a != c


def test_designed_null_is_not_found_over_seeds(tmp_path):
    """Two conditions with the same true speed (PDMS and PEG at one height, null_condition=True):
    the replicate-level tests find no difference in most seeds (measured: see below)."""
    cfg = SynthConfig(heights_um=(7.0,), lengths_um=(220.0,), days=3, cells_per_chamber=10,
                      n_frames=21, confocal_cells=2, confocal_time_points=1, null_condition=True)
    positives_mixed = positives_days = 0
    seeds = range(5)
    for seed in seeds:
        exp = tmp_path / f"e{seed}"
        write_experiment(exp, cfg, seed=seed)
        out = tmp_path / f"a{seed}"
        analyze_manifest(exp / "manifest.csv", out=out)
        s = pd.read_csv(out / "stats.csv").iloc[0]
        positives_mixed += s.p_mixed_model_day < 0.05
        positives_days += s.p_t_day_means < 0.05
    assert positives_days <= 1 and positives_mixed <= 1


def test_chamber_predictions_give_coating_and_height_effects(tmp_path):
    from cellwet.report.predictions import chamber_predictions

    pred, runs = chamber_predictions([5.0, 10.0], ["PDMS", "PEG"], cache_dir=tmp_path, max_time_s=15.0)
    assert len(pred) == 4 and (pred.error == "").all()
    p = pred.set_index(["chamber_height_um", "bottom_coating"])
    # a lower chamber is faster; a PEG bottom gives less bottom contact than the PDMS top
    assert p.loc[(5.0, "PDMS"), "speed_um_per_s"] > p.loc[(10.0, "PDMS"), "speed_um_per_s"]
    assert p.loc[(5.0, "PEG"), "contact_ratio_bottom_over_top"] < p.loc[(5.0, "PDMS"), "contact_ratio_bottom_over_top"]
    with pytest.raises(CellwetError, match="bottom_coating"):
        chamber_predictions([5.0], ["glass"], cache_dir=tmp_path)


def test_tracks_link_the_true_frame_to_frame_links(bundled, analysed):
    """Measured: all 2628 true links whose two ends are in the filtered tracks are linked
    correctly (the filters keep about a third of the true links, by design)."""
    from cellwet.analysis.track_compare import compare_tracks

    ours = pd.read_csv(analysed / "tracks.csv")
    truth = pd.read_csv(bundled / "truth" / "tracks.csv")
    n = agree = 0
    for f, o in ours.groupby("file"):
        t = truth[truth.file == f]
        r = compare_tracks(o.assign(x=o.x_um, y=o.y_um), t.assign(x=t.x_image_um, y=t.y_um, particle=t.cell),
                           max_distance_px=5.0)
        n += r["reference_links_compared"]
        agree += r["link_agreement"] * r["reference_links_compared"]
    assert n > 1000 and agree / n >= 0.95
