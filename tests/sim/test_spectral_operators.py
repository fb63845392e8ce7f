"""The fast spectral Stokes operator against a slow, readable reference assembled from Fourier
differentiation matrices, and the solvers' fixed points against the full equation."""

import numpy as np
import scipy.linalg

from cellwet.sim.grid import Grid, NumpyFFT, ScipyFFT
from cellwet.sim.model import CellModel
from cellwet.sim.params import PhysicalParams, preset
from cellwet.sim.phasefield import phi_derivatives
from cellwet.sim.stokes import StokesOperator, relative_residual, solve_cg, solve_richardson


def fourier_diff_matrix(n: int, length: float) -> np.ndarray:
    """Periodic spectral first-derivative matrix (even n, Nyquist mode dropped):
    D_ij = (pi/L) (-1)^(i-j) cot(pi (i-j) / n), D_ii = 0."""
    d = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if i != j:
                d[i, j] = 0.5 * (-1) ** (i - j) / np.tan(np.pi * (i - j) / n) * 2 * np.pi / length
    return d


def reference_operator(phi_visc, drag, lx, ly):
    ny, nx = phi_visc.shape
    dx1, dy1 = fourier_diff_matrix(nx, lx), fourier_diff_matrix(ny, ly)
    dx = np.kron(np.eye(ny), dx1)  # index = iy * nx + ix
    dy = np.kron(dy1, np.eye(nx))
    eta = np.diag(phi_visc.ravel())
    xi = np.diag(drag.ravel())
    # L u = xi u - div(eta (grad u + grad u^T))
    lxx = xi - (dx @ (2 * eta) @ dx + dy @ eta @ dy)
    lxy = -(dy @ eta @ dx)
    lyx = -(dx @ eta @ dy)
    lyy = xi - (dy @ (2 * eta) @ dy + dx @ eta @ dx)
    return np.block([[lxx, lxy], [lyx, lyy]])


def test_fft_backends_agree(rng):
    a = rng.standard_normal((16, 24))
    g1 = Grid(24, 16, 3.0, 2.0, fft=NumpyFFT())
    g2 = Grid(24, 16, 3.0, 2.0, fft=ScipyFFT())
    np.testing.assert_allclose(g1.laplacian(a), g2.laplacian(a), atol=1e-12)


def test_spectral_derivative_exact_for_resolved_modes():
    g = Grid(32, 16, 4.0, 2.0)
    f = np.sin(2 * np.pi * 3 * g.X / 4.0) * np.cos(2 * np.pi * g.Y / 2.0)
    fx, fy = g.gradient(f)
    np.testing.assert_allclose(fx, (2 * np.pi * 3 / 4.0) * np.cos(2 * np.pi * 3 * g.X / 4.0)
                               * np.cos(2 * np.pi * g.Y / 2.0), atol=1e-10)


def test_spectral_operator_matches_assembled_reference(rng):
    nx, ny, lx, ly = 16, 12, 8.0, 6.0
    g = Grid(nx, ny, lx, ly)
    phi = 0.5 * (1 + np.tanh(3 * (2.5 - np.hypot(g.X - 4, g.Y - 3)) / 1.0))
    drag = 0.05 + 5 * (g.Y < 1.5)
    op = StokesOperator(g, 100 * phi, drag)
    big = reference_operator(100 * phi, drag, lx, ly)
    ux, uy = rng.standard_normal((2, ny, nx))
    fx, fy = op.apply(ux, uy)
    ref = big @ np.concatenate([ux.ravel(), uy.ravel()])
    np.testing.assert_allclose(np.concatenate([fx.ravel(), fy.ravel()]), ref, rtol=1e-9, atol=1e-8)
    # the reference is symmetric positive definite: the CG solver's premise
    np.testing.assert_allclose(big, big.T, atol=1e-8)
    assert scipy.linalg.eigvalsh(big).min() > 0
    # solve with the dense reference and with both spectral solvers
    rhs = rng.standard_normal((2, ny, nx))
    u_ref = np.linalg.solve(big, rhs.reshape(-1)).reshape(2, ny, nx)
    model = CellModel(PhysicalParams(), preset("draft"))
    from cellwet.sim.stokes import SpectralPreconditioner

    pc = SpectralPreconditioner(g, xi0=float(drag.max()), nu_phitilde=100.0, grad_div=1.0)
    z = np.zeros((ny, nx))
    cg = solve_cg(op, rhs[0], rhs[1], z, z, pc, tol=1e-10, max_iter=5000)
    assert cg.converged
    np.testing.assert_allclose(cg.ux, u_ref[0], rtol=1e-6, atol=1e-7 * np.abs(u_ref).max())
    # the paper's fixed-point iteration (phitilde = 2, Laplacian only): its fixed point is the
    # full equation (one sweep from the exact solution leaves it there) and sweeps reduce the residual
    pc2 = SpectralPreconditioner(g, xi0=float(drag.max()), nu_phitilde=200.0, grad_div=0.0)
    one = solve_richardson(op, rhs[0], rhs[1], u_ref[0], u_ref[1], pc2, tol=0.0, max_iter=1)
    np.testing.assert_allclose(one.ux, u_ref[0], atol=1e-8 * np.abs(u_ref).max())
    r10 = solve_richardson(op, rhs[0], rhs[1], z, z, pc2, tol=0.0, max_iter=10).residual
    r1000 = solve_richardson(op, rhs[0], rhs[1], z, z, pc2, tol=0.0, max_iter=1000).residual
    assert r1000 < 0.5 * r10  # converges, slowly (docs/model.md, "Readings at a glance")
    del model


def test_stokes_residual_small_against_forces_on_a_cell():
    model = CellModel(PhysicalParams(adhesion_pN=20.0), preset("draft"))
    st = model.initial_state()
    d = phi_derivatives(model.grid, st.phi)
    fx, fy, _ = model.forces(st.phi, d, 0.0, model.grid.lx_um / 2)
    op = model.operator(st.phi)
    z = np.zeros_like(fx)
    res = solve_cg(op, fx, fy, z, z, model.precond, tol=1e-6, max_iter=5000)
    assert res.converged
    assert relative_residual(op, res.ux, res.uy, fx, fy) < 1e-6
