"""The analytical model: closed forms against independent numerical solutions."""

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.theory import two_rectangles as tr
from cellwet.theory.rectangle import (carlsson_speed, decay_rate, dipole_speed, point_stress_speed,
                                      solve_carlsson_bvp)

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


def test_two_rectangle_speeds_of_the_command_are_s14_and_s15_of_its_band():
    kw = dict(length_um=10.0, band_width_um=1.0, stress_pN_per_um=250.0, viscosity_pN_s_per_um=NU,
              friction_Pa_s_per_um=XI)
    x = np.linspace(0.0, 10.0, 4001)
    stress = tr.front_band_stress(x, length_um=10.0, band_width_um=1.0, stress_pN_per_um=250.0)
    assert stress.argmin() == 3200 and stress.min() == -250.0  # the peak two widths behind the front
    k = decay_rate(viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
    va, pa = tr.front_boundary_terms(x, stress, length_um=10.0, viscosity_pN_s_per_um=NU, friction_Pa_s_per_um=XI)
    for beta in (0.5, 1.0, 2.0):
        v = tr.two_rectangle_speeds(h1_um=4.0, h2_um=8.0, beta=beta, **kw)
        # S14 is the algebra of S12 and the closure: the same as solving them as a linear system
        direct = tr.speed_from_linear_system(va, pa, h1_um=4.0, h2_um=8.0, beta=beta, kappa=k,
                                             alpha=1 / np.tanh(5.0 * k))[0]
        assert v["s14_corrected_um_per_s"] == pytest.approx(direct, rel=1e-12)
        printed_off = abs(v["s14_as_printed_um_per_s"] / v["s14_corrected_um_per_s"] - 1)
        assert printed_off > 0.05 if beta != 1.0 else printed_off < 1e-12
    with pytest.raises(CellwetError, match="band_width_um"):
        tr.two_rectangle_speeds(h1_um=4.0, h2_um=8.0, beta=0.5, **{**kw, "band_width_um": 0.0})
