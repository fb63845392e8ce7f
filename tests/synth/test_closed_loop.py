"""The closed loop on the bundle: simulator (the committed model table) -> renderer -> analysis,
against the model values the bundle was rendered from (issue 19)."""

import numpy as np
import pandas as pd

from cellwet.outputs import write_csv
from cellwet.report.compare import compare
from cellwet.synth.evaluate import closed_loop, evaluate_recovery
from cellwet.synth.model_stage import predictions_from_table, read_table

# measured on the bundle (cellwet demo --out DIR: REPORT.md "Closed loop", closed_loop.csv;
# docs/synthetic-experiment.md "The closed loop"), DIC segmented by the thickness reconstruction
# (the default), contact footprints to the membrane located by the profile fit (the default)
MEASURED = ("recovered / model speed - 1 = -3.4% (h 5 PDMS), -0.2% (5 PEG), -1.8% (7 PDMS), +1.5% (7 PEG), "
            "+0.4% (10 PDMS), -3.5% (10 PEG); area ratio - model contact ratio = +0.001 (5 PDMS), +0.004 "
            "(5 PEG), 0 (7 PEG and 10 PEG: no bottom contact, ratio 0), +0.027 (10 PDMS: 2.227 vs 2.201; "
            "+0.13 with the rim's ridge as the edge, +0.25 low with the paper's threshold on an earlier draw)")


def test_closed_loop_recovers_the_model_speed_within_5_percent(bundled, analysed):
    """The issue's speed criterion: every condition's recovered mean V_x within 5% of the model
    speed it was rendered from (measured: see MEASURED; on this bundle, seed 2019; other seeds draw
    other cells: docs/synthetic-experiment.md)."""
    loop = closed_loop(bundled, analysed)
    assert len(loop) == 6
    assert (loop.speed_error.abs() <= 0.05).all(), loop[["chamber_height_um", "bottom_coating", "speed_error"]]


def test_closed_loop_recovers_the_model_contact_ratio_within_0_05(bundled, analysed):
    """The issue's ratio criterion: every recovered bottom/top area ratio within 0.05 of the model's
    contact ratio (the conditions whose model ratio is defined: a top contact; 0 where the cell has
    no bottom contact). Measured: see MEASURED; the h = 10 um PDMS top footprint is 5.4 um long,
    where an edge 0.16 um off the membrane (the rim's ridge) moved the ratio by 0.13."""
    loop = closed_loop(bundled, analysed)
    r = loop.dropna(subset=["model_contact_ratio_bottom_over_top"])
    assert len(r) == 5 and (r.ratio_error.abs() <= 0.05).all(), r[["chamber_height_um", "ratio_error"]]


def test_closed_loop_what_holds(bundled, analysed):
    """What else holds (measured: see MEASURED). The paper's filters on the true tracks are within
    3% of the model speed in each condition (the bundle's design: a 360 um chamber and a 5 min movie,
    so a cell of the model's speed stays in the window; the filters on the earlier 220 um / 10 min
    design are up to 13.1% low): a perfect image analysis would close the speed loop within 5%. On
    the segments it kept, the image analysis is within 2.5% of their true V_x (the local-texture DIC
    method was within 7.4%); a regression floor of 5%. It finds the model's slowest condition, its
    speeds follow the model's across conditions (correlation 0.998), and a face without contact
    gives a ratio of 0 (the ratios' closeness: the test above)."""
    loop = closed_loop(bundled, analysed).set_index(["chamber_height_um", "bottom_coating"])
    rec = evaluate_recovery(bundled, analysed)["conditions"].set_index(["chamber_height_um", "bottom_coating"])
    assert ((rec.true_filtered_vx_um_per_s / loop.model_speed_um_per_s - 1).abs() < 0.05).all()
    assert (rec.error_vs_same_segments.abs() < 0.05).all()
    assert loop.recovered_vx_um_per_s.idxmin() == loop.model_speed_um_per_s.idxmin()
    assert np.corrcoef(loop.recovered_vx_um_per_s, loop.model_speed_um_per_s)[0, 1] > 0.95
    for key in [(7.0, "PEG"), (10.0, "PEG")]:  # the model cell has no bottom contact
        assert loop.model_contact_ratio_bottom_over_top[key] == 0 and loop.recovered_area_ratio[key] == 0, key
    assert np.isnan(loop.recovered_area_ratio[(7.0, "PDMS")])  # no top contact: undefined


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
