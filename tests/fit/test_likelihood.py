"""Days are the replicates: the datum is the mean of day means, its error the SEM over days."""

import numpy as np
import pandas as pd
from scipy import stats

from cellwet.fit.likelihood import condition_data, log_likelihood_terms, total_sd


def test_day_means_are_the_replicates_not_cells():
    cells = pd.DataFrame(dict(day=[1, 1, 1, 2, 3, 3], chamber_height_um=5.0, bottom_coating="PDMS",
                              vx_um_per_s=[0.1, 0.2, 0.3, 0.5, 0.1, 0.3],
                              area_ratio_bottom_over_top=[1.0, 2.0, 9.0, 1.5, np.nan, 1.1]))
    data, excluded = condition_data(cells, ["vx_um_per_s", "contact_ratio_bottom_over_top"])
    v = data[data["observable"] == "vx_um_per_s"].iloc[0]
    day_means = np.array([0.2, 0.5, 0.2])
    assert v["n_days"] == 3 and v["n_cells"] == 6
    assert np.isclose(v["mean"], day_means.mean())
    assert np.isclose(v["sem"], day_means.std(ddof=1) / np.sqrt(3))
    r = data[data["observable"] == "contact_ratio_bottom_over_top"].iloc[0]
    day_medians = np.array([2.0, 1.5, 1.1])
    assert np.isclose(r["mean"], day_medians.mean()) and r["day_statistic"] == "median"
    one_day = cells[cells["day"] == 1]
    data, excluded = condition_data(one_day, ["vx_um_per_s"], min_days=2)
    assert data.empty and excluded[0]["reason"].startswith("1 day(s) < min_days = 2")


def test_the_likelihood_terms():
    sd = total_sd(2.0, 0.3, model_relative_error=0.1, loo_rmse=0.1, discrepancy_relative=0.05)
    assert np.isclose(sd, np.sqrt(0.09 + 0.04 + 0.01 + 0.01))
    y, m, s = 1.0, np.array([[1.2], [0.7]]), np.array([[0.3], [0.4]])
    assert np.allclose(log_likelihood_terms([y], m, s, [4], form="normal"), stats.norm.logpdf(y, m, s))
    assert np.allclose(log_likelihood_terms([y], m, s, [4], form="student_t"), stats.t.logpdf(y, 3, m, s))
