"""synth -> analyze -> statistics -> report on the bundled synthetic experiment, and the demo: what
the image analysis recovers of the ground truth (opt-in: ``-m e2e``; the designed null over seeds:
``-m slow``). The default tier's end-to-end run is tests/workflows/test_small_chain.py."""

from pathlib import Path

import pandas as pd
import pytest

from cellwet import CellwetError
from cellwet.synth.experiment import SynthConfig, write_experiment
from cellwet.workflows.analyze import analyze_manifest


@pytest.mark.e2e
def test_end_to_end_recovers_area_ratios(bundled, analysed):
    """The median area ratio within 0.05 of the true median in every condition (all six have a
    bottom and a top contact under the unit reading). Measured on the bundle (seed 2019): within
    0.03 (docs/synthetic-experiment.md, "The closed loop")."""
    cond = pd.read_csv(analysed / "conditions.csv")
    tc = pd.read_csv(bundled / "truth" / "contact.csv").groupby(
        ["chamber_height_um", "bottom_coating"]).area_ratio_bottom_over_top.median().rename("t").reset_index()
    m = cond.merge(tc.dropna(subset=["t"]), on=["chamber_height_um", "bottom_coating"])
    assert len(m) == 6
    assert (m.median_area_ratio_bottom_over_top - m.t).abs().max() < 0.05


@pytest.mark.e2e
@pytest.mark.xfail(strict=True, reason="measured 2026-12-24 on the unit reading's bundle: the image analysis "
                   "is 8.4% / 7.1% below the kept segments' true V_x at 7 / 5 um PEG (within 2.4% elsewhere; "
                   "within 2.4% everywhere on the fast cells of the reading printed)")
def test_end_to_end_recovers_speeds_within_5_percent_of_the_kept_segments(bundled, analysed):
    """The image analysis within 5% of the true V_x of the segments it kept, in every condition."""
    from cellwet.synth.evaluate import evaluate_recovery

    m = evaluate_recovery(bundled, analysed)["conditions"]
    assert len(m) == 6 and (m.n_segments >= 15).all()
    assert m.error_vs_same_segments.abs().max() < 0.05


@pytest.mark.e2e
def test_the_bundle_design_keeps_most_cells_and_selects_none_by_speed(bundled, analysed, tmp_path):
    """On the small bundle (360 um, 5 min) the paper's filters on the true tracks keep 73% of the
    cells and the dropped ones are within 10% of the kept ones' speed. On the earlier design (220 um,
    41 frames 15 s apart, 20 cells) they keep fewer (50%, encounters over a longer movie); under the
    reading `printed`, whose cells crawled 4-8 times faster, that design dropped the fast cells (56%
    kept, the dropped 13.9% faster), but the unit reading's cells stay in the window and the dropped
    are 9% slower: with these speeds the protocol selects no fast cells (measured 2026-12-24)."""
    import dataclasses

    from cellwet.analysis.pipeline import TrackSettings
    from cellwet.synth.evaluate import _truth_tracks, evaluate_recovery, filter_selection, filtered_truth

    sel = evaluate_recovery(bundled, analysed)["selection"]
    assert 0.7 < sel["fraction_of_cells_kept"] < 0.95 and abs(sel["dropped_over_kept_speed"] - 1) < 0.1
    long_movie = dataclasses.replace(SynthConfig.small(), lengths_um=(220.0,), frame_interval_s=15.0,
                                     cells_per_chamber=20)
    write_experiment(tmp_path / "long", long_movie, seed=2019)
    filt = filtered_truth(_truth_tracks(tmp_path / "long"), pd.read_csv(tmp_path / "long" / "manifest.csv"),
                          settings=TrackSettings(), frame_interval_s=15.0)
    old = filter_selection(filt, pd.read_csv(tmp_path / "long" / "truth" / "cells.csv"))
    assert old["fraction_of_cells_kept"] < sel["fraction_of_cells_kept"]
    assert old["dropped_over_kept_speed"] < 1.0


@pytest.mark.e2e
def test_statistics_find_the_designed_height_effect(analysed):
    s = pd.read_csv(analysed / "stats.csv")
    s = s[s.quantity == "vx_um_per_s"]
    row = s[(s.condition_a.str.contains("height_um=5.0 \\| bottom_coating=PDMS"))
            & (s.condition_b.str.contains("height_um=10.0 \\| bottom_coating=PDMS"))].iloc[0]
    assert row.p_t_welch_cells < 1e-3 and row.p_mixed_model_day < 1e-3
    assert row.mean_vx_a_um_per_s > row.mean_vx_b_um_per_s
    assert (analysed / "report.md").exists() and (analysed / "superplot.png").exists()


@pytest.mark.slow
def test_designed_null_is_not_found_over_seeds(tmp_path):
    """Two conditions with the same model speed (PDMS and PEG at h = 7 um, null_condition=True: the
    PEG cells are drawn around the PDMS run's speed): the replicate-level tests find no
    difference in most seeds."""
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


@pytest.mark.e2e
def test_tracks_link_the_true_frame_to_frame_links(bundled, analysed):
    """Measured: 99.95% of the 6304 true links inside the filtered tracks are linked correctly (the
    local-texture DIC method: 99.8% of 1965; on the earlier dome bundle: all 4731)."""
    from cellwet.synth.evaluate import evaluate_recovery

    links = evaluate_recovery(bundled, analysed)["links"]
    assert links["true_links_in_filtered_tracks"] > 1000 and links["link_agreement_filtered"] >= 0.95


@pytest.mark.e2e
def test_raw_tracks_link_the_true_frame_to_frame_links(bundled):
    """Measured with the thickness reconstruction (the default): 99.4% of the 8276 true links with
    both ends detected in the raw tracks. With the local-texture DIC method it was 93.0% of 4121 (it
    cut and merged the model's long cells; the earlier dome bundle: 96.1% of 8977), which failed
    this test."""
    from cellwet.synth.evaluate import raw_link_agreement

    raw = raw_link_agreement(bundled)
    assert raw["true_links_with_both_ends_detected"] > 7000 and raw["link_agreement_raw"] >= 0.97


@pytest.mark.e2e
def test_demo_writes_one_report_with_the_truth_check(tmp_path):
    """The demo's chain with a short model side (draft, 5 s per chamber run): the experiment is
    rendered from those runs, so it is not the bundle, and the report says so."""
    from cellwet.workflows.demo import run_demo

    res = run_demo(tmp_path / "demo", preset="draft", prediction_max_time_s=5.0)
    text = Path(res["report"]).read_text()
    assert "## Model vs experiment" in text and "## Analysis vs ground truth" in text
    assert "## Closed loop: recovered vs model" in text
    assert "| 5 | PDMS |" in text and "`draft` chamber simulation" in text
    assert "does **not** match `synthetic_data/SHA256SUMS`" in text and res["table_differences"]
    loop = pd.read_csv(tmp_path / "demo" / "closed_loop.csv")
    truth = pd.read_csv(tmp_path / "demo" / "experiment" / "truth" / "conditions.csv")
    assert len(loop) == 6 and (loop.model_speed_um_per_s == truth.model_speed_um_per_s).all()
    assert (truth.preset == "draft").all()
    rec = pd.read_csv(tmp_path / "demo" / "analysis_vs_truth.csv")
    assert len(rec) == 6
    with pytest.raises(CellwetError, match="not empty"):
        run_demo(tmp_path / "demo")
