"""The secant preconditioner of Newton-Krylov (cellwet.sim.secant): exact on the span of the pairs
it remembers, the identity elsewhere, and on a map with a few slow modes it lets a Newton solve
skip the GMRES iterations an earlier solve already spent on them."""

import numpy as np
import pytest

from cellwet.sim.newton import solve_fixed_point
from cellwet.sim.secant import SecantPreconditioner


def slow_mode_map(n=200, slow=(0.99, 0.97, 0.95, 0.9, 0.8, 0.7), fast=0.02, seed=3):
    """G(x) = M x + b with M = Q diag(mu) Q^T: a few multipliers near 1 (slow modes), the rest ``fast``."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    mu = np.full(n, fast)
    mu[:len(slow)] = slow
    m = (q * mu) @ q.T
    return m, q


def test_the_preconditioner_inverts_k_on_the_remembered_span_and_is_the_identity_elsewhere():
    rng = np.random.default_rng(0)
    n = 50
    m, q = slow_mode_map(n=n)
    k = np.eye(n) - m
    pre = SecantPreconditioner(10)
    s = rng.standard_normal((n, 6))
    for j in range(6):
        pre.record(s[:, j], k @ s[:, j])
    assert pre.freeze() == 6
    for j in range(6):  # P^{-1} (K s) = s for every remembered s
        assert np.allclose(pre.solve(k @ s[:, j]), s[:, j], atol=1e-10)
    r = rng.standard_normal(n)
    r -= s @ np.linalg.lstsq(s, r, rcond=None)[0]  # orthogonal to the span
    assert np.allclose(pre.solve(r), r, atol=1e-12)


def test_memory_zero_and_non_finite_pairs_leave_the_identity():
    pre = SecantPreconditioner(0)
    pre.record(np.ones(4), 2 * np.ones(4))
    assert pre.freeze() == 0
    r = np.arange(4.0)
    assert np.array_equal(pre.solve(r), r)
    other = SecantPreconditioner(5)
    other.record(np.ones(4), np.array([1.0, np.nan, 0.0, 0.0]))
    assert other.freeze() == 0
    with pytest.raises(ValueError, match="memory"):
        SecantPreconditioner(-1)


def test_only_the_most_recent_pairs_are_kept():
    pre = SecantPreconditioner(3)
    for j in range(5):
        e = np.zeros(8)
        e[j] = 1.0
        pre.record(e, 2 * e)
    assert pre.freeze() == 3
    first = np.zeros(8)
    first[0] = 1.0
    assert np.allclose(pre.solve(first), first)  # pair 0 aged out: the identity there
    last = np.zeros(8)
    last[4] = 2.0
    assert np.allclose(pre.solve(last), last / 2)  # pair 4 remembered: K^{-1}


def test_a_second_solve_with_the_remembered_slow_modes_needs_fewer_map_evaluations():
    n = 200
    m, q = slow_mode_map(n=n)
    x_star = np.sin(np.linspace(0, 3, n))

    def advance(b):
        return lambda x: (m @ x + b, 0.0)

    b1 = x_star - m @ x_star
    b2 = b1 + 0.05 * q[:, :6] @ np.ones(6)  # a neighbour: the same slow modes, another fixed point
    kw = dict(speed_tol=1.0, residual_tol=1e-8, max_newton=6, gmres_restart=30, forcing=1e-6)
    shared = SecantPreconditioner(40)
    first = solve_fixed_point(advance(b1), np.zeros(n), preconditioner=shared, **kw)
    assert first.converged
    assert np.allclose(first.x, x_star, atol=1e-6)
    cold = solve_fixed_point(advance(b2), first.x, preconditioner=SecantPreconditioner(0), **kw)
    warm = solve_fixed_point(advance(b2), first.x, preconditioner=shared, **kw)
    assert cold.converged and warm.converged
    assert np.allclose(warm.x, cold.x, atol=1e-6)
    # without memory GMRES finds the six slow modes again; with it they are known
    assert warm.map_evaluations <= cold.map_evaluations - 4, (warm.map_evaluations, cold.map_evaluations)


def test_a_pair_of_another_size_starts_the_memory_afresh():
    pre = SecantPreconditioner(5)
    pre.record(np.ones(4), 2 * np.ones(4))
    pre.record(np.ones(6), 2 * np.ones(6))  # another problem's: the first pair is dropped
    assert pre.freeze() == 1
    assert np.allclose(pre.solve(2 * np.ones(6)), np.ones(6))
    assert np.array_equal(pre.solve(np.arange(4.0)), np.arange(4.0))  # another size: the identity
    with pytest.raises(ValueError, match="entries"):
        pre.record(np.ones(3), np.ones(2))
