"""The phase-field update (paper Eq. S1, with docs/model.md, "Readings at a glance" applied):

``dphi/dt = -u . grad(phi) + Gamma (eps lap(phi) - G'(phi)/eps + c eps |grad phi|)``,
``c = -div(grad phi / |grad phi|)``.

``eps lap(phi) + c eps |grad phi| = eps n.(Hess phi).n`` (docs/model.md, "Readings at a glance"):
the relaxation keeps the tanh profile along the normal without curvature-driven motion. We
evaluate the normal second derivative directly,

``n.H.n = (phi_x^2 phi_xx + 2 phi_x phi_y phi_xy + phi_y^2 phi_yy) / (|grad phi|^2 + floor)``,

which is stable where the spectral ``div(grad phi/|grad phi|)`` is noise.

Schemes: ``explicit`` is forward Euler (the paper); ``semi_implicit`` adds and subtracts
``Gamma eps lap(phi)``, treating it implicitly:
``phi_hat^{n+1} = phi_hat^n + dt R_hat^n / (1 + dt Gamma eps k^2)``, which has the same steady
states and damps the stiff diffusive modes. "Same steady states" holds for a cell at rest on the
grid: a cell travelling through it at V has ``phi^{n+1} - phi^n = -V dt phi_x``, which the filter
changes, so in the lab frame the travelling state carries a time-step error in the modes with
``dt Gamma eps k^2 >~ 1`` (the fine rows at a face); advanced in the co-moving frame
(:meth:`cellwet.sim.model.CellModel.frame_velocity`) the travelling state is at rest and exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cellwet.sim.geometry import double_well_derivative
from cellwet.sim.grid import Grid


@dataclass
class PhiDerivatives:
    """Spectral derivatives of phi computed once per step and shared by all terms."""

    phi_x: np.ndarray
    phi_y: np.ndarray
    phi_xx: np.ndarray
    phi_xy: np.ndarray
    phi_yy: np.ndarray

    @property
    def laplacian(self) -> np.ndarray:
        return self.phi_xx + self.phi_yy


def phi_derivatives(grid: Grid, phi: np.ndarray) -> PhiDerivatives:
    """First and second derivatives of phi from one transform (five inverse ones)."""
    h = grid.hat(phi)
    # second derivatives use the full wavenumbers (Nyquist kept), first ones drop it
    phi_s = grid.real(grid.iky * h)
    return PhiDerivatives(
        phi_x=grid.dx_of_hat(h),
        phi_y=phi_s if grid.metric is None else grid.metric * phi_s,
        phi_xx=grid.real(-grid.kx2 * h),
        phi_xy=grid.dxy_of_hat(h),
        phi_yy=grid.dyy_of_hat(h, phi_s),
    )


def normal_second_derivative(d: PhiDerivatives, floor: float) -> np.ndarray:
    """n.(Hess phi).n with a floor under |grad phi|^2."""
    g2 = d.phi_x ** 2 + d.phi_y ** 2
    num = d.phi_x ** 2 * d.phi_xx + 2.0 * d.phi_x * d.phi_y * d.phi_xy + d.phi_y ** 2 * d.phi_yy
    return num / (g2 + floor)


def phi_rate(phi: np.ndarray, d: PhiDerivatives, ux: np.ndarray, uy: np.ndarray, *,
             relaxation_um_per_s: float, interface_width_um: float, floor: float) -> np.ndarray:
    """R = -u.grad(phi) + Gamma (eps n.H.n - G'(phi)/eps)."""
    eps = interface_width_um
    relax = eps * normal_second_derivative(d, floor) - double_well_derivative(phi) / eps
    return -(ux * d.phi_x + uy * d.phi_y) + relaxation_um_per_s * relax


class PhiStepper:
    """Advance phi by one step of the chosen scheme.

    ``semi_implicit`` solves ``(1 - dt Gamma eps lap) (phi^{n+1} - phi^n) = dt R^n``. On uniform
    rows ``lap`` is diagonal in Fourier space. On mapped rows it is the mapped Laplacian
    ``d_xx + d_yy`` itself, diagonal in k_x and a dense ``ny x ny`` matrix in y per k_x (inverted
    once, applied once per step): a constant-coefficient bound in s would damp the cell's own
    interface wherever the rows are wider than the finest, and the travelling cell with it (the
    steady speed fell by 11% with the bound ``k_x^2 + max(m)^2 k_s^2``).
    """

    def __init__(self, grid: Grid, *, scheme: str, dt_s: float, relaxation_um_per_s: float,
                 interface_width_um: float):
        self.grid = grid
        self.scheme = scheme
        self.dt = dt_s
        c = dt_s * relaxation_um_per_s * interface_width_um
        self.filter = 1.0 / (1.0 + c * grid.k2)
        self._solver = None
        if grid.metric is not None and scheme == "semi_implicit":
            self._solver = grid.helmholtz_solver(1.0, c)

    def step(self, phi: np.ndarray, rate: np.ndarray, *, shift_hat: np.ndarray | None = None
             ) -> np.ndarray:
        """phi^{n+1}; with ``shift_hat`` (uniform rows) the result translated by that spectral
        multiplier, ``phi^{n+1} = F^-1[S (phi_hat^n + filter dt R_hat^n)]`` (the face sweep)."""
        g = self.grid
        if shift_hat is not None:
            if self._solver is not None:
                raise ValueError("a spectral shift needs uniform rows")
            if self.scheme == "explicit":
                return g.real(shift_hat * g.hat(phi + self.dt * rate))
            return g.real(shift_hat * (g.hat(phi) + self.filter * g.hat(self.dt * rate)))
        if self.scheme == "explicit":
            return phi + self.dt * rate
        if self._solver is None:
            return phi + g.real(self.filter * g.hat(self.dt * rate))
        return phi + self._solver.solve(self.dt * rate)
