"""The rectangle theory against the simulator's 2D Stokes solver (cellwet theory check)."""

import pytest

from cellwet.paper.check2d import RectangleCase, solve_case


def test_2d_solver_agrees_with_rectangle_theory_coarse():
    """Coarse grid (dx = 0.5 um, eps = 1 um) so the test is fast; at dx = 0.25 um the measured
    2D/theory ratios are 1.06, 1.01, 0.99 for H = 4, 8, 12 um (docs/theory.md)."""
    r4 = solve_case(RectangleCase(height_um=4.0, dx_um=0.5), tol=1e-5)
    r8 = solve_case(RectangleCase(height_um=8.0, dx_um=0.5), tol=1e-5)
    assert r4["converged"] and r8["converged"]
    assert r4["ratio_2d_over_theory"] == pytest.approx(1.0, abs=0.12)
    assert r8["ratio_2d_over_theory"] == pytest.approx(1.0, abs=0.12)
    # v ~ 1/H at fixed band width
    assert r4["v_2d_um_per_s"] / r8["v_2d_um_per_s"] == pytest.approx(2.0, rel=0.12)
