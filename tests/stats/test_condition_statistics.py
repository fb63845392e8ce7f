import warnings
from itertools import combinations
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps
from statsmodels.stats.multitest import multipletests

from cellwet import stats

# cells.csv of `cellwet analyze` on the bundled experiment (`cellwet synth --small --seed 2019`),
# the columns the statistics read: 290 DIC cells (360 um chambers) and 89 confocal cells, whose
# rows carry no chamber length (75 with a ratio: h = 7 um PDMS has none)
BUNDLED_CELLS = Path(__file__).with_name("bundled_cells.csv")
RATIO = "area_ratio_bottom_over_top"


def make_cells(rng, means, days=4, n=30, day_sd=0.0):
    rows = []
    for (h, coat), m in means.items():
        for d in range(days):
            off = rng.normal(0, day_sd)
            for v in rng.normal(m + off, 0.02, n):
                rows.append(dict(chamber_height_um=h, bottom_coating=coat, chamber_length_um=220.0,
                                 day=d, vx_um_per_s=v, area_ratio_bottom_over_top=np.nan))
    return pd.DataFrame(rows)


def test_summary_counts_and_sem(rng):
    cells = make_cells(rng, {(5.0, "PDMS"): 0.1})
    s = stats.summarize_conditions(cells)
    assert s["n_cells"].iloc[0] == 120 and s["n_days"].iloc[0] == 4
    v = cells["vx_um_per_s"]
    assert s["sem_vx_um_per_s"].iloc[0] == pytest.approx(v.std(ddof=1) / np.sqrt(120))


def test_tests_against_scipy_and_holm(rng):
    cells = make_cells(rng, {(5.0, "PDMS"): 0.10, (10.0, "PDMS"): 0.08})
    c = stats.compare_conditions(cells)
    a = cells[cells.chamber_height_um == 5.0].vx_um_per_s
    b = cells[cells.chamber_height_um == 10.0].vx_um_per_s
    assert c["p_t_welch_cells"].iloc[0] == pytest.approx(sps.ttest_ind(a, b, equal_var=False).pvalue)
    assert c["p_t_student_cells"].iloc[0] < 1e-10
    assert c["hedges_g_cells"].iloc[0] > 0
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])


def test_day_effects_are_not_mistaken_for_a_difference(rng):
    """Equal true means, big day-to-day offsets: the cell-level test is fooled more often than
    the replicate-level one (the SuperPlots argument)."""
    fooled_cells = fooled_days = 0
    for seed in range(20):
        r = np.random.default_rng(seed)
        cells = make_cells(r, {(5.0, "PDMS"): 0.1, (5.0, "PEG"): 0.1}, days=3, day_sd=0.02)
        c = stats.compare_conditions(cells)
        fooled_cells += c["p_t_welch_cells"].iloc[0] < 0.05
        fooled_days += c["p_t_day_means"].iloc[0] < 0.05
    assert fooled_days <= 3
    assert fooled_cells > fooled_days


def test_exact_rank_sum_on_three_days_against_three_is_at_least_0_1():
    """Completely separated day medians, 3 against 3: the exact two-sided p is 2/20 = 0.1, where
    the normal approximation (scipy.stats.ranksums) gives 0.0495."""
    a, b = [0.41, 0.45, 0.47], [0.90, 0.93, 0.95]
    assert stats.ranksum_exact_pvalue(a, b) == pytest.approx(0.1, rel=1e-12)
    assert stats.ranksum_exact_pvalue(b, a) == pytest.approx(0.1, rel=1e-12)
    assert stats.min_exact_ranksum_pvalue(3, 3) == pytest.approx(0.1, rel=1e-12)
    assert sps.ranksums(a, b).pvalue == pytest.approx(0.0495, abs=1e-4)
    assert stats.min_exact_ranksum_pvalue(4, 4) == pytest.approx(2 / 70)
    assert np.isnan(stats.ranksum_exact_pvalue([1.0], [2.0, 3.0])) and np.isnan(stats.min_exact_ranksum_pvalue(1, 3))


def test_holm_is_multipletests_over_the_finite_p_values():
    p = [0.01, np.nan, 0.04, 0.03, 0.2, np.nan, 0.001]
    adj = stats.holm(p)
    finite = [v for v in p if np.isfinite(v)]
    expect = iter(multipletests(finite, method="holm")[1])
    for v, a in zip(p, adj):
        assert np.isnan(a) if np.isnan(v) else a == pytest.approx(next(expect), rel=1e-12)
    assert stats.holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])  # m = 3, the NaNs not counted
    assert np.isnan(stats.holm([np.nan, np.nan])).all() and stats.holm([]) == []


def _bundled():
    return pd.read_csv(BUNDLED_CELLS)


def test_area_ratios_of_the_bundle_are_compared_by_height_and_coating():
    """The contact-ratio rank-sum tests on the bundle's cells (confocal rows without a chamber
    length, which once left these columns empty): one row per pair of height x coating
    conditions, each p-value and median what scipy gives on the same cells."""
    cells = _bundled()
    before = cells.copy()
    c = stats.compare_conditions(cells)
    pd.testing.assert_frame_equal(cells, before)  # the caller's frame untouched
    assert list(c.columns) == stats.COMPARISON_COLUMNS
    sp, rr = c[c.quantity == "vx_um_per_s"], c[c.quantity == RATIO]
    assert len(sp) == 15 and sp.index.max() < rr.index.min()  # speed rows first, as before
    assert sp[["median_ratio_a", "p_ranksum_ratio_cells", "p_ranksum_ratio_day_medians"]].isna().all().all()
    assert rr[["mean_vx_a_um_per_s", "p_t_welch_cells", "p_t_day_means", "p_mixed_model_day"]].isna().all().all()
    r = cells.dropna(subset=[RATIO])
    conds = sorted(r.groupby(["chamber_height_um", "bottom_coating"]).groups)
    assert len(conds) == 5 and len(rr) == 10
    for (a, b), row in zip(combinations(conds, 2), rr.itertuples()):
        assert row.condition_a == f"chamber_height_um={a[0]} | bottom_coating={a[1]}"
        assert row.condition_b == f"chamber_height_um={b[0]} | bottom_coating={b[1]}"
        ga = r[(r.chamber_height_um == a[0]) & (r.bottom_coating == a[1])]
        gb = r[(r.chamber_height_um == b[0]) & (r.bottom_coating == b[1])]
        assert (row.n_cells_a, row.n_cells_b, row.n_days_a, row.n_days_b) == (15, 15, 3, 3)
        assert row.median_ratio_a == pytest.approx(np.median(ga[RATIO]), rel=1e-12)
        assert row.median_ratio_b == pytest.approx(np.median(gb[RATIO]), rel=1e-12)
        assert row.p_ranksum_ratio_cells == pytest.approx(sps.ranksums(ga[RATIO], gb[RATIO]).pvalue, rel=1e-9)
        ma, mb = ga.groupby("day")[RATIO].median(), gb.groupby("day")[RATIO].median()
        assert row.p_ranksum_ratio_day_medians == pytest.approx(
            sps.mannwhitneyu(ma, mb, alternative="two-sided", method="exact").pvalue, rel=1e-12)
        assert row.min_p_exact_day_medians == pytest.approx(0.1)
    five = rr.iloc[0]  # h = 5 um: PDMS against PEG
    assert five.median_ratio_a == pytest.approx(0.9127, abs=1e-4)
    assert five.median_ratio_b == pytest.approx(0.4732, abs=1e-4)
    assert five.p_ranksum_ratio_cells == pytest.approx(3.07e-6, rel=0.01)  # 15 vs 15, separated
    assert five.p_ranksum_ratio_day_medians == pytest.approx(0.1)  # the floor for 3 vs 3 days
    np.testing.assert_allclose(rr.p_ranksum_ratio_cells_holm, stats.holm(rr.p_ranksum_ratio_cells.tolist()))
    np.testing.assert_allclose(sp.p_t_day_means_holm, multipletests(sp.p_t_day_means, method="holm")[1])
    assert (rr.p_ranksum_ratio_day_medians_holm == 1.0).all()


def test_the_mixed_model_is_anticonservative_on_three_days_and_its_warnings_are_kept():
    """7 um PDMS vs 10 um PEG on the bundle: the mixed model's Wald p is 20 orders of magnitude
    below the day-means t-test's (measured 2.3e-22 against 0.0067); every fit's warnings are in
    mixed_model_warnings (here the day variance on its boundary, 0), none raised."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning that escaped would raise here
        c = stats.compare_conditions(_bundled())
    sp = c[c.quantity == "vx_um_per_s"]
    row = sp[(sp.condition_a == "chamber_height_um=7.0 | bottom_coating=PDMS | chamber_length_um=360.0")
             & (sp.condition_b == "chamber_height_um=10.0 | bottom_coating=PEG | chamber_length_um=360.0")].iloc[0]
    assert row.p_t_day_means == pytest.approx(0.0067, abs=2e-4)
    assert row.p_mixed_model_day < 1e-15
    assert (sp.p_mixed_model_day < sp.p_t_day_means).all()
    assert sp.mixed_model_warnings.str.contains("ConvergenceWarning").all()
    assert (c[c.quantity == RATIO].mixed_model_warnings == "").all()


def test_mixed_model_fit_reports_warnings_and_failures_without_raising(rng):
    v = np.r_[rng.normal(0.1, 0.01, 20), rng.normal(0.2, 0.01, 20)]
    g, d = np.repeat([0, 1], 20), np.tile([1, 2], 20)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p, w = stats.mixed_model_fit(v, g, d)  # no day effect at all: the MLE on its boundary
        assert np.isfinite(p) and "ConvergenceWarning" in w
        p, w = stats.mixed_model_fit(np.ones(40), g, d)  # constant values: no fit
        assert np.isnan(p) and w
        assert stats.mixed_model_fit(v, g, np.ones(40)) == (pytest.approx(np.nan, nan_ok=True), "")
    assert stats.mixed_model_pvalue(v, g, d) == pytest.approx(stats.mixed_model_fit(v, g, d)[0])


def test_columns_are_fixed_when_nothing_compares():
    one = pd.DataFrame({"chamber_height_um": [5.0] * 2, "bottom_coating": ["PDMS"] * 2,
                        "chamber_length_um": [200.0] * 2, "day": [1, 2], "vx_um_per_s": [0.1, 0.2]})
    c = stats.compare_conditions(one)
    assert len(c) == 0 and list(c.columns) == stats.COMPARISON_COLUMNS
