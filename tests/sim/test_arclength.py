"""Pseudo-arclength continuation (cellwet.sim.arclength) on a branch with a known fold: the 1D Bratu
problem u'' + lam e^u = 0 on (0, 1), u(0) = u(1) = 0, whose lower branch of solutions turns at
lam_c = 3.513830719 (u(1/2) = 1.1868 there: theta = sqrt(2 lam) cosh(theta/4) has a
double root) into an upper, unstable branch. The map is one
semi-implicit step of u_t = u'' + lam e^u, whose fixed points are the solutions."""

import numpy as np
import pytest
from scipy.optimize import fsolve

from cellwet import CellwetError
from cellwet.sim.arclength import BranchPoint, continue_branch, correct
from cellwet.sim.bifurcation import fold_on_branch
from cellwet.sim.newton import solve_fixed_point
from cellwet.sim.stability import leading_eigenvalues

N = 63
H = 1.0 / (N + 1)
A = (np.diag(-2.0 * np.ones(N)) + np.diag(np.ones(N - 1), 1) + np.diag(np.ones(N - 1), -1)) / H ** 2
TAU = 0.05
STEP = np.linalg.inv(np.eye(N) - TAU * A)


def bratu_map(u, lam):
    return STEP @ (u + TAU * lam * np.exp(u)), 0.0


def discrete_fold():
    """The scheme's own fold: A u + lam e^u = 0 with a null vector of A + lam diag(e^u)."""
    def eqs(y):
        u, p, lam = y[:N], y[N:2 * N], y[-1]
        return np.concatenate([A @ u + lam * np.exp(u), A @ p + lam * np.exp(u) * p, [p @ p / N - 1.0]])
    s = np.sin(np.pi * np.arange(1, N + 1) * H)
    y = fsolve(eqs, np.concatenate([1.4 * s, np.sqrt(2) * s, [3.5]]), xtol=1e-12)
    return y[-1], y[:N].max()


def start(lam):
    res = solve_fixed_point(lambda u: bratu_map(u, lam), np.zeros(N), speed_tol=1.0, residual_tol=1e-10,
                            max_newton=20)
    assert res.converged
    return BranchPoint(res.x, lam, 0.0, 0.0, 0, res.map_evaluations)


@pytest.fixture(scope="module")
def branch():
    return continue_branch(bratu_map, start(0.5), start(0.7), ds=0.15, ds_max=0.15, steps=80, lam_bounds=(0.0, 5.0),
                           residual_tol=1e-9, stop=lambda a, b: "upper branch reached" if b.x.max() > 4.0 else None)


def test_the_branch_turns_at_the_bratu_fold(branch):
    lam = np.array([p.lam for p in branch.points])
    umax = np.array([p.x.max() for p in branch.points])
    assert branch.stopped == "upper branch reached"
    k = int(np.argmax(lam))
    assert 0 < k < len(lam) - 1  # lam rises, turns, falls: the fold was passed, not jumped
    assert np.all(np.diff(umax) > 0)  # u(1/2) grows monotonically along the arclength
    # the fold by a parabola through the three points around the largest lam, in u(1/2)
    lam_fold, u_fold, k_fold = fold_on_branch(lam, umax)
    assert k_fold == k
    exact, u_at_fold = discrete_fold()
    assert abs(lam_fold - exact) < 2e-3
    assert abs(exact - 3.513830719) < 1e-3  # the scheme's fold is the continuum one to its h^2
    assert abs(u_fold - u_at_fold) < 0.05
    assert abs(u_at_fold - 1.1868) < 2e-3


def test_every_point_of_the_branch_solves_the_steady_equation(branch):
    for p in branch.points:
        assert np.abs(A @ p.x + p.lam * np.exp(p.x)).max() < 1e-6 / TAU


def test_stability_changes_at_the_fold(branch):
    lam = np.array([p.lam for p in branch.points])
    k = int(np.argmax(lam))
    lower, upper = branch.points[max(1, k - 4)], branch.points[min(len(lam) - 1, k + 4)]
    for point, grows in ((lower, False), (upper, True)):
        spec = leading_eigenvalues(lambda u, lam=point.lam: bratu_map(u, lam), point.x, period_s=TAU, count=2)
        assert (spec.growth_rate_per_s[0] > 0) == grows
    # the multiplier of largest modulus at lam = 0.5 against a dense eigensolve of dG/du
    p = branch.points[0]
    jac = STEP @ (np.eye(N) + TAU * p.lam * np.diag(np.exp(p.x)))
    mu = np.linalg.eigvals(jac)
    spec = leading_eigenvalues(lambda u: bratu_map(u, p.lam), p.x, period_s=TAU, count=2)
    assert spec.mu[0].real == pytest.approx(mu[np.argmax(np.abs(mu))].real, rel=1e-5)


def test_a_failed_corrector_is_reported_and_bad_steps_refused():
    p0 = start(0.5)
    point, message = correct(bratu_map, p0.x, 50.0, (np.zeros(N), 1.0), lam_scale=1.0, residual_tol=1e-9,
                             max_newton=2)
    assert point is None and "Newton" in message
    with pytest.raises(CellwetError, match="ds"):
        continue_branch(bratu_map, p0, start(0.7), ds=0.0, steps=3, lam_bounds=(0, 5))
