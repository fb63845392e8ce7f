"""Coverage of the fit's 95% intervals on the analytic model (slow: ~15-30 s on 2 cores)."""

import pytest

from cellwet.fit import parse_fit_config
from cellwet.fit.coverage import coverage_study
from cellwet.fit.forward import analytic_forward


@pytest.mark.slow
def test_the_95_percent_intervals_cover_the_truth_90_to_99_percent_of_the_time(fit_doc, truth):
    cfg = parse_fit_config(fit_doc)
    conditions = [(h, c) for h in (5.0, 10.0) for c in ("PDMS", "PEG")]
    r = coverage_study(cfg, analytic_forward(), truth, conditions, n_replicates=24, seed=0)
    assert 0.90 <= r["coverage"] <= 0.99, r
