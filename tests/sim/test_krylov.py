"""GMRES without the extra product (cellwet.sim.krylov): exact where Krylov theory says, and its
residual the true one."""

import numpy as np
import pytest
from scipy.sparse.linalg import LinearOperator
from scipy.sparse.linalg import gmres as scipy_gmres

from cellwet.sim.krylov import gmres


class Counted:
    def __init__(self, a):
        self.a = a
        self.calls = 0

    def __call__(self, v):
        self.calls += 1
        return self.a @ v


def _symmetric(rng, eigenvalues, n=120):
    q = np.linalg.qr(rng.standard_normal((n, n)))[0]
    return q @ np.diag(eigenvalues) @ q.T


def test_four_distinct_eigenvalues_are_solved_exactly_in_four_products():
    # I - J of a step map: the identity but for three slow modes; the minimal polynomial has degree 4
    rng = np.random.default_rng(1)
    d = np.ones(120)
    d[:3] = (0.05, 0.2, 0.5)
    a = Counted(_symmetric(rng, d))
    b = rng.standard_normal(120)
    res = gmres(a, b, rtol=1e-10)
    assert res.converged
    assert res.products == a.calls == 4
    assert np.linalg.norm(a.a @ res.x - b) / np.linalg.norm(b) < 1e-10


def test_fewer_products_than_scipy_for_the_same_solve():
    rng = np.random.default_rng(2)
    d = np.ones(120)
    d[:5] = (0.02, 0.1, 0.3, 0.6, 0.8)
    a = _symmetric(rng, d)
    b = rng.standard_normal(120)
    ours, theirs = Counted(a), Counted(a)
    for rtol in (1e-1, 1e-3):
        ours.calls = theirs.calls = 0
        res = gmres(ours, b, rtol=rtol, restart=30)
        xs, _ = scipy_gmres(LinearOperator(a.shape, matvec=theirs), b, rtol=rtol, atol=0.0, restart=30, maxiter=1)
        # scipy 1.17: 6 and 8 products, for 4 and 6 iterations
        assert ours.calls == res.products <= theirs.calls - 1
        assert np.linalg.norm(res.x - xs) <= 1e-8 * np.linalg.norm(xs)


def test_the_reported_residual_is_the_true_one_and_meets_the_tolerance():
    rng = np.random.default_rng(3)
    a = np.eye(80) + 0.4 * rng.standard_normal((80, 80)) / np.sqrt(80)  # non-normal
    b = rng.standard_normal(80)
    for rtol in (1e-1, 1e-3, 1e-6):
        res = gmres(Counted(a), b, rtol=rtol, restart=80)
        true = np.linalg.norm(b - a @ res.x) / np.linalg.norm(b)
        assert res.converged
        assert true <= rtol * (1 + 1e-8)
        assert res.relative_residual == pytest.approx(true, rel=1e-6)


def test_restarts_continue_from_the_residual_without_a_product_of_their_own():
    rng = np.random.default_rng(4)
    a = np.diag(np.linspace(0.2, 1.0, 60)) + 0.02 * np.triu(rng.standard_normal((60, 60)), 1)
    b = rng.standard_normal(60)
    one = gmres(Counted(a), b, rtol=1e-8, restart=8, max_restarts=1)
    assert not one.converged and one.products == 8
    cnt = Counted(a)
    many = gmres(cnt, b, rtol=1e-8, restart=8, max_restarts=40)
    assert many.converged
    assert cnt.calls == many.products <= 8 * 40
    assert np.linalg.norm(b - a @ many.x) / np.linalg.norm(b) <= 1e-8 * (1 + 1e-6)
    assert many.relative_residual == pytest.approx(np.linalg.norm(b - a @ many.x) / np.linalg.norm(b), rel=1e-4)


def test_a_zero_right_hand_side_costs_nothing_and_a_start_costs_one_product():
    a = Counted(np.eye(5) * 2.0)
    res = gmres(a, np.zeros(5), rtol=1e-6)
    assert res.products == 0 and a.calls == 0 and not np.any(res.x)
    x0 = np.ones(5)
    res = gmres(a, 2.0 * np.ones(5), rtol=1e-12, x0=x0)
    assert res.converged and res.products == 1  # b - A x0 = 0: x0 is the answer
    np.testing.assert_array_equal(x0, np.ones(5))


def test_a_non_finite_product_ends_the_solve_with_the_iterate_before_it():
    d = np.ones(30)
    d[:4] = (0.1, 0.3, 0.5, 0.7)
    a = _symmetric(np.random.default_rng(5), d, n=30)
    calls = []

    def matvec(v):
        calls.append(1)
        return a @ v if len(calls) < 3 else np.full(v.size, np.nan)

    b = np.random.default_rng(6).standard_normal(30)
    res = gmres(matvec, b, rtol=1e-10)
    assert not res.converged
    assert np.isfinite(res.x).all()
    # the two good products' iterate: better than none, and its residual as reported
    true = np.linalg.norm(b - a @ res.x) / np.linalg.norm(b)
    assert true < 1.0
    assert res.relative_residual == pytest.approx(true, rel=1e-6)


def test_a_singular_operator_reports_its_least_squares_residual_not_convergence():
    # b has a part outside A's range: no x solves it; the Krylov space becomes invariant after two
    # products, and the honest residual is that part, 1/sqrt(2)
    a = Counted(np.diag([1.0, 0.0]))
    res = gmres(a, np.ones(2), rtol=1e-6, max_restarts=3)
    assert not res.converged
    assert res.relative_residual == pytest.approx(np.sqrt(0.5), rel=1e-9)
    assert np.linalg.norm(np.ones(2) - a.a @ res.x) / np.sqrt(2) == pytest.approx(np.sqrt(0.5), rel=1e-9)
    assert a.calls == 2  # no restart from an invariant space
    # nearly singular, within reach: solved, and the residual the true one
    d = np.diag([1e-10, 1.0])
    b = np.array([1.0, 5e-15])
    res = gmres(Counted(d), b, rtol=1e-10)
    true = np.linalg.norm(b - d @ res.x) / np.linalg.norm(b)
    assert res.relative_residual == pytest.approx(true, rel=1e-3, abs=1e-14)


def test_a_start_that_is_not_the_answer_costs_one_product_and_is_improved_on():
    rng = np.random.default_rng(7)
    d = np.ones(40)
    d[:3] = (0.1, 0.4, 0.7)
    a = _symmetric(rng, d, n=40)
    b = rng.standard_normal(40)
    x0 = rng.standard_normal(40)
    cnt = Counted(a)
    res = gmres(cnt, b, rtol=1e-10, x0=x0)
    assert res.converged and cnt.calls == res.products == 1 + 4
    assert np.linalg.norm(b - a @ res.x) / np.linalg.norm(b) <= 1e-10 * (1 + 1e-6)


def test_a_right_hand_side_that_is_not_finite_is_not_solved_and_costs_nothing():
    for bad in (np.array([np.inf, 1.0]), np.array([np.nan, 1.0])):
        a = Counted(np.eye(2))
        res = gmres(a, bad, rtol=1e-6)
        assert not res.converged and a.calls == 0 and np.isnan(res.relative_residual)


def test_bad_cycle_sizes_are_refused():
    with pytest.raises(ValueError, match="restart = 0"):
        gmres(lambda v: v, np.ones(3), rtol=1e-3, restart=0)
    with pytest.raises(ValueError, match="max_restarts = 0"):
        gmres(lambda v: v, np.ones(3), rtol=1e-3, max_restarts=0)
