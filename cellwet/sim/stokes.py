"""Semi-implicit Fourier spectral solve of the Stokes equation (paper Eq. S2):

``div[nu phi (grad u + grad u^T)] - xi(r) u + F = 0``,  ``xi(r) = xi_d + xi_s chi``,

written ``L u = F`` with ``L u = -div[nu phi (grad u + grad u^T)] + xi u``, a symmetric positive
definite operator (for xi_d > 0). Two solvers share one spectral preconditioner, the inverse of the
constant-coefficient operator ``L0 = xi0 - nu phitilde (lap + a grad div)``, diagonal in Fourier
space:

* ``richardson``: the paper's fixed-point iteration ``L0 u_{k+1} = (L0 - L) u_k + F``. Its fixed
  point is the full equation by construction (docs/model.md, "Readings at a glance": the printed right-hand side is
  consistent only with this splitting). It converges for ``phitilde >= max(phi)`` and
  ``xi0 >= max(xi)``; the paper uses ``a = 0`` (Laplacian only) and stops when
  ``max|u_{k+1}-u_k| / max|u_k| < tol``.
* ``cg``: preconditioned conjugate gradients on the same SPD system, stopping when the relative
  residual ``||F - L u|| / ||F|| < tol``.

Both report the relative residual of the full equation on exit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellwet.sim.grid import Grid


@dataclass
class StokesResult:
    ux: np.ndarray
    uy: np.ndarray
    iterations: int
    residual: float  # ||F - L u||_2 / ||F||_2
    converged: bool


class StokesOperator:
    """``L u = -div[nu phi (grad u + grad u^T)] + xi u`` for a frozen phi."""

    def __init__(self, grid: Grid, viscosity: np.ndarray, drag: np.ndarray):
        self.grid = grid
        self.viscosity = viscosity  # nu * phi, pN s/um
        self.drag = drag  # xi(r), pN s/um^3

    def apply(self, ux: np.ndarray, uy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = self.grid
        ux_hat, uy_hat = g.hat(ux), g.hat(uy)
        dxux = g.dx_of_hat(ux_hat)
        dyux = g.dy_of_hat(ux_hat)
        dxuy = g.dx_of_hat(uy_hat)
        dyuy = g.dy_of_hat(uy_hat)
        eta = self.viscosity
        div_x, div_y = g.tensor_divergence(2.0 * eta * dxux, eta * (dyux + dxuy), 2.0 * eta * dyuy)
        return self.drag * ux - div_x, self.drag * uy - div_y


class SpectralPreconditioner:
    """Inverse of ``L0 = xi0 - nu phitilde (lap + a grad div)`` in Fourier space.

    Per wavevector k: transverse modes get ``1/(xi0 + nu phitilde k^2)``, longitudinal ones
    ``1/(xi0 + (1 + a) nu phitilde k^2)``. On rows mapped to the faces ``k^2`` is the bound
    ``k_x^2 + max(m)^2 k_s^2`` (:attr:`Grid.k2_bound`), so the fixed-point iteration still
    contracts where the rows are finest.
    """

    def __init__(self, grid: Grid, *, xi0: float, nu_phitilde: float, grad_div: float):
        self.grid = grid
        kx = (grid.ikx / 1j).real
        ky = (grid.iky / 1j).real * grid.metric_max
        kx, ky = np.broadcast_arrays(kx, ky)
        k2 = kx ** 2 + ky ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            self.lxx = np.where(k2 > 0, kx * kx / k2, 0.0)
            self.lxy = np.where(k2 > 0, kx * ky / k2, 0.0)
            self.lyy = np.where(k2 > 0, ky * ky / k2, 0.0)
        # the Laplacian includes the Nyquist modes the derivatives drop; on mapped rows its bound
        k2_full = grid.k2_bound
        self.t = 1.0 / (xi0 + nu_phitilde * k2_full)
        self.l = 1.0 / (xi0 + (1.0 + grad_div) * nu_phitilde * k2_full)

    def apply_hat(self, rx_hat: np.ndarray, ry_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # P = T t + Lg l with T = I - Lg
        d = self.l - self.t
        zx = self.t * rx_hat + d * (self.lxx * rx_hat + self.lxy * ry_hat)
        zy = self.t * ry_hat + d * (self.lxy * rx_hat + self.lyy * ry_hat)
        return zx, zy

    def apply(self, rx: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g = self.grid
        zx, zy = self.apply_hat(g.hat(rx), g.hat(ry))
        return g.real(zx), g.real(zy)


# without a grad-div term the longitudinal modes need phitilde >= 2 (1 and 1.5 diverge on 8x rows)
MAPPED_ROWS_PHITILDE = 2.0


class MappedRowsPreconditioner:
    """Inverse of ``L0 = xi0 - nu phitilde lap`` on mapped rows, component by component, with the
    rows' own Laplacian (:class:`cellwet.sim.grid.HelmholtzSolver`).

    The spectral preconditioner's bound ``k_x^2 + max(m)^2 k_s^2`` keeps the iteration contracting
    where the rows are finest but makes its steps up to ``max(m)^2`` times too short where they
    are wide, so the fixed-point iteration's relative change passes its tolerance after one sweep
    with the residual still large (11% on 384 rows refined 8x; docs/performance.md).
    """

    def __init__(self, grid: Grid, *, xi0: float, nu_phitilde: float):
        self._solver = grid.helmholtz_solver(xi0, nu_phitilde)

    def apply(self, rx: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._solver.solve(rx, ry)


def _dot(a: np.ndarray, b: np.ndarray) -> float:
    """sum(a b) of two real fields, by numpy's own reduction: ``np.vdot`` goes through OpenBLAS,
    whose threads took 1-15 ms per call at 256 x 256 on the shared 2-core machine (against 0.05 ms
    for this; measured, docs/performance.md), which was a third of a ``paper`` step."""
    return float(np.multiply(a, b).sum())


def _norm(ax: np.ndarray, ay: np.ndarray) -> float:
    return float(np.sqrt(_dot(ax, ax) + _dot(ay, ay)))


def relative_residual(op: StokesOperator, ux, uy, fx, fy) -> float:
    """||F - L u||_2 / ||F||_2 of the full equation."""
    lx, ly = op.apply(ux, uy)
    fn = _norm(fx, fy)
    return _norm(fx - lx, fy - ly) / fn if fn > 0 else _norm(lx, ly)


def solve_cg(op: StokesOperator, fx, fy, ux0, uy0, precond: SpectralPreconditioner, *,
             tol: float, max_iter: int) -> StokesResult:
    """Preconditioned conjugate gradients for ``L u = F``, warm-started from u0.

    On mapped rows L is self-adjoint in the inner product weighted by the row Jacobian ``Y'``,
    so CG runs on ``Y' L u = Y' F`` (symmetric in the plain inner product); the stopping test
    is then on the weighted residual."""
    jac = op.grid.jacobian

    def apply(ax, ay):
        lx_, ly_ = op.apply(ax, ay)
        return (lx_, ly_) if jac is None else (jac * lx_, jac * ly_)

    if jac is not None:
        fx, fy = jac * fx, jac * fy
    fn = _norm(fx, fy)
    ux, uy = ux0.copy(), uy0.copy()
    if fn == 0.0:
        return StokesResult(np.zeros_like(fx), np.zeros_like(fy), 0, 0.0, True)
    lx, ly = apply(ux, uy)
    rx, ry = fx - lx, fy - ly
    res = _norm(rx, ry) / fn
    if res < tol:
        return StokesResult(ux, uy, 0, res, True)
    zx, zy = precond.apply(rx, ry)
    px, py = zx.copy(), zy.copy()
    rz = _dot(rx, zx) + _dot(ry, zy)
    it = 0
    for it in range(1, max_iter + 1):
        qx, qy = apply(px, py)
        pq = _dot(px, qx) + _dot(py, qy)
        alpha = rz / pq
        ux += alpha * px
        uy += alpha * py
        rx -= alpha * qx
        ry -= alpha * qy
        res = _norm(rx, ry) / fn
        if res < tol:
            break
        zx, zy = precond.apply(rx, ry)
        rz_new = _dot(rx, zx) + _dot(ry, zy)
        beta = rz_new / rz
        rz = rz_new
        px = zx + beta * px
        py = zy + beta * py
    return StokesResult(ux, uy, it, res, res < tol)


def solve_richardson(op: StokesOperator, fx, fy, ux0, uy0, precond: SpectralPreconditioner, *,
                     tol: float, max_iter: int) -> StokesResult:
    """The paper's semi-implicit iteration ``L0 u_{k+1} = (L0 - L) u_k + F`` with its stopping rule
    ``max|u_{k+1} - u_k| / max|u_k| < tol`` or ``max_iter`` iterations.

    The residual reported is that of the last iterate before its update (computed anyway by the
    sweep), an upper estimate of the final one that costs no extra operator application."""
    ux, uy = ux0.copy(), uy0.copy()
    converged = False
    it = 0
    fn = _norm(fx, fy)
    res = 0.0
    for it in range(1, max_iter + 1):
        lx, ly = op.apply(ux, uy)
        rx, ry = fx - lx, fy - ly
        res = _norm(rx, ry) / fn if fn > 0 else _norm(rx, ry)
        dx, dy = precond.apply(rx, ry)
        ux += dx
        uy += dy
        change = max(np.abs(dx).max(), np.abs(dy).max())
        scale = max(np.abs(ux).max(), np.abs(uy).max())
        if scale == 0.0 or change / scale < tol:
            converged = True
            break
    return StokesResult(ux, uy, it, res, converged)
