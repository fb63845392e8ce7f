"""The statistics of ``cellwet analyze`` on the bundled synthetic experiment (opt-in: ``-m e2e``;
the default tier checks the same on a cached copy of its cells, tests/stats/bundled_cells.csv):
stats.csv's contact-ratio rank-sum tests and medians are scipy's on cells.csv, and report.md
states them."""

from itertools import combinations

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

RATIO = "area_ratio_bottom_over_top"


def check_bundled_statistics(analysed) -> None:
    """The checks, on an analysis folder of the bundle (callable without pytest)."""
    s = pd.read_csv(analysed / "stats.csv")
    cells = pd.read_csv(analysed / "cells.csv")
    rr = s[s.quantity == RATIO].reset_index(drop=True)
    r = cells.dropna(subset=[RATIO])
    conds = sorted(r.groupby(["chamber_height_um", "bottom_coating"]).groups)
    # every condition of the unit reading's bundle has a bottom and a top contact (the reading
    # `printed`'s had none at h = 7 um PDMS: 5 conditions, 10 pairs)
    assert len(conds) == 6 and len(rr) == 15
    for (a, b), row in zip(combinations(conds, 2), rr.itertuples()):
        ga = r[(r.chamber_height_um == a[0]) & (r.bottom_coating == a[1])][[RATIO, "day"]]
        gb = r[(r.chamber_height_um == b[0]) & (r.bottom_coating == b[1])][[RATIO, "day"]]
        assert row.condition_a == f"chamber_height_um={a[0]} | bottom_coating={a[1]}"
        assert (row.n_cells_a, row.n_cells_b) == (len(ga), len(gb))
        assert row.median_ratio_a == pytest.approx(np.median(ga[RATIO]), rel=1e-9)
        assert row.median_ratio_b == pytest.approx(np.median(gb[RATIO]), rel=1e-9)
        assert row.p_ranksum_ratio_cells == pytest.approx(sps.ranksums(ga[RATIO], gb[RATIO]).pvalue, rel=1e-6)
        ma, mb = ga.groupby("day")[RATIO].median(), gb.groupby("day")[RATIO].median()
        assert row.p_ranksum_ratio_day_medians == pytest.approx(
            sps.mannwhitneyu(ma, mb, alternative="two-sided", method="exact").pvalue, rel=1e-9)
    pdms_peg_5 = rr.iloc[0]
    # PDMS touches both faces (model ratio 1.00), PEG lifts off the weak bottom (0.73)
    assert pdms_peg_5.median_ratio_a > 1.2 * pdms_peg_5.median_ratio_b
    assert pdms_peg_5.p_ranksum_ratio_cells < 1e-4 and pdms_peg_5.p_ranksum_ratio_day_medians == pytest.approx(0.1)
    sp = s[s.quantity == "vx_um_per_s"]
    assert len(sp) == 15 and sp.p_t_day_means.notna().all() and sp.p_mixed_model_day.notna().all()
    text = (analysed / "report.md").read_text()
    assert "exact Wilcoxon rank-sum (Mann-Whitney U) test on the day medians" in text
    assert "With 3 vs 3 days the smallest p this test can give is 0.1" in text
    assert f"{len(rr)} comparison(s)" in text and "anticonservative" in text


@pytest.mark.e2e
def test_bundled_contact_ratio_tests_are_scipys_and_reported(analysed):
    check_bundled_statistics(analysed)
