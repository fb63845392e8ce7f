"""Bifurcations located on cases with known answers (cellwet.sim.bifurcation): the pitchfork of the
Chafee-Infante equation u_t = u_xx + lam u - u^3 (Dirichlet on (0, pi)), whose trivial state loses
stability where lam equals the first eigenvalue of -d_xx (1 in the continuum, (4/h^2) sin^2(h/2) for the
scheme), with a branch u ~ sqrt(4 (lam - lam_c) / 3) sin x born there; the Hopf bifurcation of the
normal form z' = (mu + i omega) z - |z|^2 z at mu = 0; and the regula falsi itself."""

import math

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim.bifurcation import crossing_kind, fold_on_branch, locate_crossing, stability_changes
from cellwet.sim.newton import solve_fixed_point
from cellwet.sim.stability import leading_eigenvalues

N = 47
H = math.pi / (N + 1)
X = H * np.arange(1, N + 1)
LAP = (np.diag(-2.0 * np.ones(N)) + np.diag(np.ones(N - 1), 1) + np.diag(np.ones(N - 1), -1)) / H ** 2
TAU = 0.1
STEP = np.linalg.inv(np.eye(N) - TAU * LAP)
LAM_C = 4.0 / H ** 2 * math.sin(H / 2) ** 2  # the scheme's first eigenvalue of -d_xx


def chafee_infante(lam):
    return lambda u: (STEP @ (u + TAU * (lam * u - u ** 3)), 0.0)


def leading_rate(lam):
    spec = leading_eigenvalues(chafee_infante(lam), np.zeros(N), period_s=TAU, count=2)
    return float(spec.growth_rate_per_s[0]), complex(spec.mu[0])


def test_the_trivial_state_loses_stability_at_the_first_eigenvalue():
    calls = []

    def sigma(lam):
        calls.append(lam)
        return leading_rate(lam)[0]

    c = locate_crossing(sigma, 0.5, 1.6, lam_tol=1e-6)
    assert c.converged
    assert c.lam == pytest.approx(LAM_C, abs=1e-6)
    assert abs(LAM_C - 1.0) < 1e-3  # the scheme's value is the continuum's to its h^2
    assert c.sigma_low < 0 < c.sigma_high
    # sigma is linear in ln(1 + tau lam) here: the secant converges in far fewer steps than bisection's 21
    assert c.evaluations == len(calls) - 2 <= 8
    assert crossing_kind(leading_rate(LAM_C + 0.1)[1], odd=True) == "pitchfork"


def test_a_branch_of_the_predicted_amplitude_is_born_at_the_pitchfork():
    lam = LAM_C + 0.05
    seed = 0.3 * np.sin(X)  # near the predicted branch (Newton from nearer 0 finds the trivial root)
    res = solve_fixed_point(chafee_infante(lam), seed, speed_tol=1.0, residual_tol=1e-12, max_newton=30)
    assert res.converged
    amplitude = float(res.x @ np.sin(X) / (np.sin(X) @ np.sin(X)))
    # a (lam - lam_c) - (3/4) a^3 = 0 to leading order in the amplitude
    assert amplitude == pytest.approx(math.sqrt(4 * (lam - LAM_C) / 3), rel=0.03)
    # below the pitchfork the same start decays to the trivial state
    res = solve_fixed_point(chafee_infante(LAM_C - 0.05), seed, speed_tol=1.0, residual_tol=1e-12, max_newton=30)
    assert res.converged and np.abs(res.x).max() < 1e-8


OMEGA = 2.0
T_MAP = 0.5
DECAY = np.linspace(1.0, 3.0, 10)  # ten stable directions beside the oscillator


def hopf_map(mu):
    """The time-T flow of z' = (mu + i omega) z - |z|^2 z, w' = -DECAY w by RK4 (x = (Re z, Im z, w))."""
    def rhs(x):
        z = x[0] + 1j * x[1]
        dz = (mu + 1j * OMEGA) * z - abs(z) ** 2 * z
        return np.concatenate([[dz.real, dz.imag], -DECAY * x[2:]])

    def advance(x):
        y, dt = np.array(x, dtype=float), T_MAP / 50
        for _ in range(50):
            k1 = rhs(y)
            k2 = rhs(y + 0.5 * dt * k1)
            k3 = rhs(y + 0.5 * dt * k2)
            k4 = rhs(y + dt * k3)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return y, 0.0

    return advance


def test_a_complex_pair_crosses_at_the_hopf_point_with_the_cycle_period():
    def spec(mu):
        return leading_eigenvalues(hopf_map(mu), np.zeros(12), period_s=T_MAP, count=2)

    c = locate_crossing(lambda mu: float(spec(mu).growth_rate_per_s[0]), -0.3, 0.2, lam_tol=1e-7)
    assert c.converged and abs(c.lam) < 1e-7
    s = spec(0.05)
    assert s.growth_rate_per_s[0] == pytest.approx(0.05, abs=1e-6)
    assert crossing_kind(s.mu[0]) == "hopf"
    assert 2 * math.pi * T_MAP / abs(np.angle(s.mu[0])) == pytest.approx(2 * math.pi / OMEGA, rel=1e-6)


def test_the_kinds_of_crossing():
    assert crossing_kind(1.02) == "fold or branch point"
    assert crossing_kind(1.02, odd=True) == "pitchfork"
    assert crossing_kind(-1.01) == "period doubling"
    assert crossing_kind(0.9 + 0.5j, odd=True) == "hopf"


def test_the_regula_falsi_keeps_its_bracket_and_reports_a_failed_evaluation():
    root = 0.37

    def sigma(lam):
        return math.tanh(3 * (lam - root)) + 0.5 * (lam - root) ** 2

    c = locate_crossing(sigma, 0.0, 2.0, lam_tol=1e-8)
    assert c.converged and c.lam == pytest.approx(root, abs=1e-8)
    assert all(0.0 <= lam <= 2.0 for lam, _s in c.history)
    assert c.lam_low <= c.lam <= c.lam_high
    assert c.evaluations < 20  # bisection needs 28 for the same bracket

    def failing(lam):
        if 0.3 < lam < 1.0:
            raise CellwetError("no steady state here")
        return sigma(lam)

    c = locate_crossing(failing, 0.0, 2.0, lam_tol=1e-6)
    assert not c.converged and "no steady state here" in c.message
    assert c.lam_low <= root <= c.lam_high  # what it has is still a bracket of the zero
    with pytest.raises(CellwetError, match="same sign"):
        locate_crossing(sigma, 1.0, 2.0, lam_tol=1e-6)
    with pytest.raises(CellwetError, match="lam_tol"):
        locate_crossing(sigma, 0.0, 2.0, lam_tol=0.0)
    c = locate_crossing(sigma, 0.0, 2.0, lam_tol=1e-12, max_evaluations=3)
    assert not c.converged and c.evaluations == 3 and "3 evaluations" in c.message


def test_sign_changes_skip_missing_values_and_follow_lam():
    lam = [6.0, 4.0, 5.0, 7.0, 8.0]
    sigma = [0.1, -0.2, float("nan"), 0.05, -0.01]
    assert stability_changes(lam, sigma) == [(1, 0), (3, 4)]


def test_a_fold_from_three_points_of_a_parabola():
    c = np.linspace(0.0, 2.0, 9)
    lam = 3.0 - 2.0 * (c - 1.1) ** 2
    lam_f, c_f, k = fold_on_branch(lam, c)
    assert lam_f == pytest.approx(3.0, abs=1e-12) and c_f == pytest.approx(1.1, abs=1e-12)
    assert fold_on_branch(c, c) is None  # lam monotonic: no fold
    with pytest.raises(CellwetError, match="1D arrays"):
        fold_on_branch(lam, c[:-1])


def test_a_jump_of_the_test_function_is_told_from_a_smooth_zero():
    # sigma jumps from -0.11 to +0.10 at 4.705 (as the printed chamber's odd rate at 256 columns)
    def jumping(h):
        return -0.11 + 0.001 * (h - 4.0) if h < 4.705 else 0.10 + 0.14 * (h - 4.705)

    c = locate_crossing(jumping, 4.0, 5.0, lam_tol=0.05)
    assert c.converged and c.jump and c.lam_low < 4.705 < c.lam_high
    assert "a jump of the test function" in c.message
    smooth = locate_crossing(lambda h: 0.35 * (h - 4.6), 4.0, 5.0, lam_tol=0.05)
    assert smooth.converged and not smooth.jump and "jump" not in smooth.message
