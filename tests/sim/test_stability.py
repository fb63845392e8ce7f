"""The stability analysis (cellwet.sim.stability) on a known linear case: the step map of the 1D
heat equation u_t = D u_xx on a periodic box, whose multipliers over T are exp(-D k^2 T)."""

import numpy as np
import pytest

from cellwet import CellwetError
from cellwet.sim.stability import growth_rates, leading_eigenvalues


def heat_map(*, n: int, length: float, diffusion: float, dt: float, steps: int):
    """Exact spectral steps u_hat *= exp(-D k^2 dt), ``steps`` of them (T = steps dt); v = 0."""
    k = 2 * np.pi * np.fft.rfftfreq(n, d=length / n)
    decay = np.exp(-diffusion * k ** 2 * dt)

    def advance(u):
        h = np.fft.rfft(u)
        for _ in range(steps):
            h = h * decay
        return np.fft.irfft(h, n=n), 0.0

    return advance


def test_arnoldi_finds_the_heat_equations_growth_rates():
    n, length, D, dt, steps = 64, 10.0, 0.05, 0.1, 20
    T = dt * steps
    advance = heat_map(n=n, length=length, diffusion=D, dt=dt, steps=steps)
    u_star = np.zeros(n)  # the steady state (any constant is one)
    spec = leading_eigenvalues(advance, u_star, period_s=T, count=5)
    k = 2 * np.pi * np.array([0, 1, 1, 2, 2]) / length
    np.testing.assert_allclose(spec.growth_rate_per_s, -D * k ** 2, atol=1e-5)
    np.testing.assert_allclose(np.abs(spec.mu), np.exp(-D * k ** 2 * T), rtol=1e-5)
    assert np.abs(spec.mu.imag).max() < 1e-8
    # the k = 0 mode is the constant
    v0 = spec.vectors[:, 0].real
    assert np.ptp(v0) < 1e-6 * np.abs(v0).max()
    assert spec.map_evaluations < 200


def test_growth_rates_and_refusals():
    assert growth_rates(np.array([np.e, 1.0]), period_s=2.0).tolist() == [0.5, 0.0]
    assert growth_rates(np.array([0.0]), period_s=1.0)[0] == -np.inf
    with pytest.raises(CellwetError, match="stability"):
        leading_eigenvalues(lambda u: (u, 0.0), np.zeros(4), period_s=1.0, count=4)
