"""The analytical model: closed forms against independent numerical solutions, and the rectangle
theory against the simulator's 2D Stokes solver."""

import numpy as np
import pytest

from cellwet.paper.check2d import RectangleCase, solve_case
from cellwet.theory import two_rectangles as tr
from cellwet.theory.rectangle import (
    carlsson_speed,
    decay_rate,
    dipole_speed,
    point_stress_speed,
    solve_carlsson_bvp,
)

NU, XI = 100.0, 5.0


@pytest.mark.parametrize("profile", [
    lambda x: -300 * np.exp(-((x - 7.0) / 0.6) ** 2),  # front band
    lambda x: -300 * np.exp(-((x - 7.0) / 0.6) ** 2) + 120 * np.exp(-((x + 6.0) / 1.0) ** 2),  # with rear
    lambda x: -50 * (1 + np.tanh(2 * x)) * np.cos(np.pi * x / 20) ** 2,  # smooth step, zero at ends
])
def test_closed_form_matches_bvp(profile):
    L, H = 20.0, 5.0
    x = np.linspace(-L / 2, L / 2, 40001)
    v_closed = carlsson_speed(x, profile(x), length_um=L, height_um=H, viscosity_pN_s_per_um=NU,
                              friction_Pa_s_per_um=XI)
    v_bvp, *_ = solve_carlsson_bvp(profile, length_um=L, height_um=H, viscosity_pN_s_per_um=NU,
                                   friction_Pa_s_per_um=XI, n=8000)
    assert v_bvp == pytest.approx(v_closed, rel=1e-5)


def test_point_stress_limit_and_inverse_height():
    L, lam_beta = 20.0, 500.0
    x = np.linspace(-L / 2, L / 2, 200001)
    w = 0.004  # the delta sits 5w inside the front, where sinh/sinh = 1 - 0.3%
    prof = -lam_beta * np.exp(-((x - (L / 2 - 5 * w)) / w) ** 2) / (w * np.sqrt(np.pi))
    for h in (4.0, 8.0):
        v = carlsson_speed(x, prof, length_um=L, height_um=h, viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
        assert v == pytest.approx(point_stress_speed(band_width_um=1.0, stress_pN_per_um=lam_beta,
                                                     viscosity_pN_s_per_um=NU, height_um=h), rel=0.01)


def test_viscous_limit_is_the_dipole():
    L, H = 10.0, 5.0
    x = np.linspace(-L / 2, L / 2, 20001)
    prof = -300 * np.exp(-((x - 3.0) / 0.6) ** 2)
    v = carlsson_speed(x, prof, length_um=L, height_um=H, viscosity_pN_s_per_um=1e6, friction_Pa_s_per_um=XI)
    assert v == pytest.approx(dipole_speed(x, prof, length_um=L, height_um=H, viscosity_pN_s_per_um=1e6), rel=1e-4)


def test_two_rectangles_corrected_s14_matches_finite_differences():
    L, h1, h2 = 10.0, 4.0, 7.0
    f = lambda x: -300 * np.exp(-((x - 8.0) / 0.5) ** 2)  # noqa: E731
    x = np.linspace(0, L, 20001)
    k = decay_rate(viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
    al = 1 / np.tanh(k * L / 2)
    va, pa = tr.front_boundary_terms(x, f(x), length_um=L, viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
    for beta in (0.3, 1.0, 2.0):
        kw = dict(h1_um=h1, h2_um=h2, beta=beta, kappa=k, alpha=al)
        fd = tr.speed_finite_differences(f, length_um=L, h1_um=h1, h2_um=h2, beta=beta,
                                         viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
        assert tr.speed_closed_form(va, pa, **kw) == pytest.approx(fd, rel=1e-4)
        assert tr.speed_from_linear_system(va, pa, **kw)[0] == pytest.approx(fd, rel=1e-4)
        if beta != 1.0:  # the printed S14 differs (sign slip), measured 15% at beta = 0.3
            assert abs(tr.speed_closed_form(va, pa, as_printed=True, **kw) / fd - 1) > 0.05
    # speed ~ 1 / average height for a very viscous cell (S15)
    big = 1e5
    k2 = decay_rate(viscosity_pN_s_per_um=big, friction_Pa_s_per_um=XI)
    al2 = 1 / np.tanh(k2 * L / 2)
    va2, pa2 = tr.front_boundary_terms(x, f(x), length_um=L, viscosity_pN_s_per_um=big, friction_Pa_s_per_um=XI)
    v_a = tr.speed_closed_form(va2, pa2, h1_um=2, h2_um=6, beta=1.0, kappa=k2, alpha=al2)
    v_b = tr.speed_closed_form(va2, pa2, h1_um=4, h2_um=4, beta=1.0, kappa=k2, alpha=al2)
    assert v_a == pytest.approx(v_b, rel=1e-3)


def test_2d_solver_agrees_with_rectangle_theory_coarse():
    """Coarse grid (dx = 0.5 um, eps = 1 um) so the test is fast; at dx = 0.25 um the measured
    2D/theory ratios are 1.06, 1.01, 0.99 for H = 4, 8, 12 um (README)."""
    r4 = solve_case(RectangleCase(height_um=4.0, dx_um=0.5), tol=1e-5)
    r8 = solve_case(RectangleCase(height_um=8.0, dx_um=0.5), tol=1e-5)
    assert r4["converged"] and r8["converged"]
    assert r4["ratio_2d_over_theory"] == pytest.approx(1.0, abs=0.12)
    assert r8["ratio_2d_over_theory"] == pytest.approx(1.0, abs=0.12)
    # v ~ 1/H at fixed band width
    assert r4["v_2d_um_per_s"] / r8["v_2d_um_per_s"] == pytest.approx(2.0, rel=0.12)


@pytest.mark.parametrize("argv, word", [
    (["theory", "two-rect", "--h1-um", "-4", "--h2-um", "8", "--beta", "0.5"], "h1_um"),
    (["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--beta", "-1"], "beta"),
    (["theory", "two-rect", "--h1-um", "4", "--h2-um", "8", "--beta", "0.5",
      "--friction-Pa-s-per-um", "0"], "friction"),
    (["theory", "point", "--height-um", "4", "--viscosity-pN-s-per-um", "0"], "viscosity"),
    (["theory", "check", "--dx-um", "-1", "--out", "OUT"], "dx_um"),
    (["synth", "--seed", "-1", "--out", "OUT"], "--seed"),
])
def test_bad_model_input_is_one_line_not_a_nan(argv, word, capsys, tmp_path):
    """These once printed NaN or a speed for a negative height, or a raw exception name."""
    from cellwet.cli import main

    rc = main([str(tmp_path / "o") if a == "OUT" else a for a in argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and word in err[0]
