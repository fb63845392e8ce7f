import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from cellwet import stats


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
