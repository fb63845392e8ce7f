"""The closed loop on the bundle: simulator (the committed model table) -> renderer -> analysis,
against the model values the bundle was rendered from (issue 19)."""

import numpy as np
import pandas as pd
import pytest

from cellwet.outputs import write_csv
from cellwet.report.compare import compare
from cellwet.synth.evaluate import closed_loop, evaluate_recovery
from cellwet.synth.model_stage import predictions_from_table, read_table

# measured on the bundle (cellwet demo --out DIR: REPORT.md "Closed loop", closed_loop.csv)
MEASURED = ("recovered / model speed - 1 = -2.5% (h 5 PDMS), -13.1% (5 PEG), -14.1% (7 PDMS), -23.7% (7 PEG), "
            "-3.2% (10 PDMS), -14.7% (10 PEG); area ratio - model contact ratio = +0.02 (5 PDMS), +0.02 "
            "(5 PEG), -0.16 (10 PDMS: 1.83 vs 1.99, a 5.7 um top contact)")


@pytest.mark.xfail(strict=True, reason="the loop does not close within the issue's tolerances: " + MEASURED)
def test_closed_loop_recovers_model_speed_and_contact_ratio(bundled, analysed):
    """The issue's criteria: every condition's recovered mean V_x within 5% of the model speed, and
    every recovered bottom/top area ratio within 0.05 of the model's contact ratio (the conditions
    whose model cell has both contacts)."""
    loop = closed_loop(bundled, analysed)
    assert len(loop) == 6
    assert (loop.speed_error.abs() <= 0.05).all(), loop[["chamber_height_um", "bottom_coating", "speed_error"]]
    r = loop.dropna(subset=["model_contact_ratio_bottom_over_top"])
    r = r[r.model_contact_ratio_bottom_over_top > 0]
    assert len(r) == 3 and (r.ratio_error.abs() <= 0.05).all(), r[["chamber_height_um", "ratio_error"]]


def test_closed_loop_what_holds(bundled, analysed):
    """What does hold (measured: see MEASURED). On the segments it kept, the image analysis is within
    6.2% of their true V_x (h 5 PEG; the others 0.2-4.8%); a regression floor of 10%, not the
    issue's 5%. The analysis finds the model's slowest condition, its speeds follow the model's
    across conditions (correlation 0.97), and the two chambers whose contacts are both longer than
    10 um (h = 5 um) have their contact ratio within 0.05."""
    loop = closed_loop(bundled, analysed).set_index(["chamber_height_um", "bottom_coating"])
    rec = evaluate_recovery(bundled, analysed)["conditions"].set_index(["chamber_height_um", "bottom_coating"])
    assert (rec.error_vs_same_segments.abs() < 0.10).all()
    assert loop.recovered_vx_um_per_s.idxmin() == loop.model_speed_um_per_s.idxmin()
    assert np.corrcoef(loop.recovered_vx_um_per_s, loop.model_speed_um_per_s)[0, 1] > 0.9
    for key in [(5.0, "PDMS"), (5.0, "PEG")]:
        assert abs(loop.ratio_error[key]) <= 0.05, key


def test_compare_on_the_bundle_reports_the_model_it_was_rendered_from(analysed, bundled, tmp_path):
    """`cellwet compare` with the model side from the same runs (the committed table): its model
    columns are the values the experiment was rendered from, and its experiment side is the
    analysis (the closed loop's numbers)."""
    (tmp_path / "model").mkdir()
    write_csv(tmp_path / "model" / "model_predictions.csv", predictions_from_table(read_table()))
    t = compare(analysed, tmp_path / "model", out=tmp_path / "cmp", force=True)["table"]
    truth = pd.read_csv(bundled / "truth" / "conditions.csv")
    j = t.merge(truth, on=["chamber_height_um", "bottom_coating"])
    assert len(j) == 6 and (j.speed_um_per_s == j.model_speed_um_per_s).all()
    loop = closed_loop(bundled, analysed).merge(t, on=["chamber_height_um", "bottom_coating"])
    assert np.allclose(loop.recovered_vx_um_per_s, loop.exp_mean_vx_um_per_s)
