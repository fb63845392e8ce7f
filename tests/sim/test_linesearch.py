"""The Newton solvers' backtracking line search (cellwet.sim.linesearch)."""

import numpy as np

from cellwet.sim.linesearch import backtrack


def test_the_longest_fraction_that_lowers_the_merit_is_taken():
    # m(lam) = |1 - 4 lam| + 0.5 from merit 1.0: 1 and 1/2 raise it (3.5, 1.5), 1/4 lowers it to 0.5
    tried = []

    def trial(lam):
        tried.append(lam)
        return abs(1.0 - 4.0 * lam) + 0.5, lam

    assert backtrack(trial, 1.0) == (0.25, 0.5)
    assert tried == [1.0, 0.5, 0.25]  # stops at the first that lowers it: each trial is one map


def test_no_fraction_that_lowers_the_merit_gives_none_and_a_non_finite_merit_never_passes():
    assert backtrack(lambda lam: (2.0, lam), 1.0) is None
    assert backtrack(lambda lam: (np.nan, lam), 1.0) is None
    # a NaN at the full step is skipped, not taken: the half step is
    assert backtrack(lambda lam: (np.nan if lam == 1.0 else 0.5, lam), 1.0) == (0.5, 0.5)
