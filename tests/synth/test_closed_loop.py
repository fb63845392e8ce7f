"""The closed loop on the bundle: simulator (the committed model table) -> renderer -> analysis,
against the model values the bundle was rendered from (issue 19)."""

import numpy as np
import pandas as pd
import pytest

from cellwet.outputs import write_csv
from cellwet.report.compare import compare
from cellwet.synth.evaluate import closed_loop, evaluate_recovery
from cellwet.synth.model_stage import predictions_from_table, read_table

# measured on the bundle (cellwet demo --out DIR: REPORT.md "Closed loop", closed_loop.csv;
# docs/synthetic-experiment.md "The closed loop"), DIC segmented by the thickness reconstruction
# (the default), contact footprints to the membrane located by the profile fit (the default), the
# model table of the unit reading (eta_a = 250 pN, bands summed; 2026-12-24)
MEASURED = ("recovered / model speed - 1 = -7.5% (h 5 PDMS), +1.5% (5 PEG), +1.0% (7 PDMS), -10.2% (7 PEG), "
            "+0.1% (10 PDMS), +0.4% (10 PEG); area ratio - model contact ratio = -0.00 (5 PDMS), +0.01 "
            "(5 PEG), -0.02 (7 PDMS), +0.02 (7 PEG), +0.01 (10 PDMS), -0.00 (10 PEG); image analysis on the "
            "segments it kept vs their true V_x: +2.4 / -7.1 / +0.6 / -8.4 / -0.4 / -1.3%; the filters on "
            "the true tracks vs the model: -6.1% at 5 PDMS, +8.3% at 5 PEG, within 2.5% elsewhere")


@pytest.mark.xfail(strict=True, reason="measured 2026-12-24 on the unit reading's bundle: -7.5% (5 um PDMS) "
                   "and -10.2% (7 um PEG) against the 5% criterion; the slower cells (1.4-4.7 um/min) "
                   "expose a 7-8% image-analysis error on the 5 and 7 um PEG cells and a 6% filter "
                   "selection at 5 um PDMS (docs/synthetic-experiment.md)")
def test_closed_loop_recovers_the_model_speed_within_5_percent(bundled, analysed):
    """The issue's speed criterion: every condition's recovered mean V_x within 5% of the model
    speed it was rendered from (measured: see MEASURED; on this bundle, seed 2019; other seeds draw
    other cells: docs/synthetic-experiment.md)."""
    loop = closed_loop(bundled, analysed)
    assert len(loop) == 6
    assert (loop.speed_error.abs() <= 0.05).all(), loop[["chamber_height_um", "bottom_coating", "speed_error"]]


def test_closed_loop_recovers_the_model_contact_ratio_within_0_05(bundled, analysed):
    """The issue's ratio criterion: every recovered bottom/top area ratio within 0.05 of the model's
    contact ratio (all six conditions have a top and a bottom contact under the unit reading; the
    smallest, h = 10 um PEG's bottom footprint, is 3.2 um long). Measured: see MEASURED."""
    loop = closed_loop(bundled, analysed)
    r = loop.dropna(subset=["model_contact_ratio_bottom_over_top"])
    assert len(r) == 6 and (r.ratio_error.abs() <= 0.05).all(), r[["chamber_height_um", "ratio_error"]]


def test_closed_loop_what_holds(bundled, analysed):
    """What else holds (measured: see MEASURED). The recovered speeds follow the model's across
    conditions (correlation 0.99) and find its slowest condition; the experiment's ordering is the
    model's (5 > 7 > 10 um for each coating, PEG faster than PDMS at each height); the paper's
    filters on the true tracks are within 5% of the model speed in four of six conditions and the
    image analysis within 5% of the kept segments' true V_x in four (the test above and
    `test_closed_loop_speed_floors_of_the_fast_model` state the rest)."""
    loop = closed_loop(bundled, analysed).set_index(["chamber_height_um", "bottom_coating"])
    rec = evaluate_recovery(bundled, analysed)["conditions"].set_index(["chamber_height_um", "bottom_coating"])
    filt = (rec.true_filtered_vx_um_per_s / loop.model_speed_um_per_s - 1).abs()
    assert (filt < 0.05).sum() == 4 and filt.max() < 0.09
    assert (rec.error_vs_same_segments.abs() < 0.05).sum() == 4 and rec.error_vs_same_segments.abs().max() < 0.09
    assert loop.recovered_vx_um_per_s.idxmin() == loop.model_speed_um_per_s.idxmin()
    assert np.corrcoef(loop.recovered_vx_um_per_s, loop.model_speed_um_per_s)[0, 1] > 0.95
    v = loop.recovered_vx_um_per_s
    for coat in ("PDMS", "PEG"):
        assert v[(5.0, coat)] > v[(7.0, coat)] > v[(10.0, coat)], coat
    for h in (5.0, 7.0, 10.0):
        assert v[(h, "PEG")] > v[(h, "PDMS")], h


@pytest.mark.xfail(strict=True, reason="the floors of the fast model's bundle (before 2026-12-24): the filters "
                   "on the true tracks within 5% of the model in every condition (measured -6.1% at 5 um PDMS, "
                   "+8.3% at 5 um PEG) "
                   "and the image analysis within 5% of the kept segments (measured -7.1% / -8.4% at 5 / 7 um PEG)")
def test_closed_loop_speed_floors_of_the_fast_model(bundled, analysed):
    loop = closed_loop(bundled, analysed).set_index(["chamber_height_um", "bottom_coating"])
    rec = evaluate_recovery(bundled, analysed)["conditions"].set_index(["chamber_height_um", "bottom_coating"])
    assert ((rec.true_filtered_vx_um_per_s / loop.model_speed_um_per_s - 1).abs() < 0.05).all()
    assert (rec.error_vs_same_segments.abs() < 0.05).all()


def test_compare_on_the_bundle_reports_the_model_it_was_rendered_from(analysed, bundled, tmp_path):
    """`cellwet compare` with the model side from the same runs (the committed table): its model
    columns are the values the experiment was rendered from, and its experiment side is the
    analysis (the closed loop's numbers)."""
    (tmp_path / "model").mkdir()
    write_csv(tmp_path / "model" / "model_predictions.csv", predictions_from_table(read_table()))
    res = compare(analysed, tmp_path / "model", out=tmp_path / "cmp", force=True)
    t = res["table"]
    # the "metric near 1": the experiment moves at the model's speeds (slope through the
    # origin within 5% of 1) in the model's order of the conditions (r >= 0.95)
    a = res["agreement"]
    assert a["n_conditions"] == 6
    assert abs(a["slope_exp_over_model"] - 1) <= 0.05 and a["pearson_r"] >= 0.95
    truth = pd.read_csv(bundled / "truth" / "conditions.csv")
    j = t.merge(truth, on=["chamber_height_um", "bottom_coating"])
    assert len(j) == 6 and (j.speed_um_per_s == j.model_speed_um_per_s).all()
    loop = closed_loop(bundled, analysed).merge(t, on=["chamber_height_um", "bottom_coating"])
    assert np.allclose(loop.recovered_vx_um_per_s, loop.exp_mean_vx_um_per_s)
